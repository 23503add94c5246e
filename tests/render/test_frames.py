"""--frames follows fileseq's frame-list grammar: checked against fileseq itself."""

import fileseq
import pytest

from animbake.errors import UsageError
from animbake.rendering.frames import frame_order, frame_ranges, parse_frames

#: the shorthand fileseq's README documents (https://pypi.org/project/fileseq/),
#: with the frames the grammar gives
DOCUMENTED = {
    "1-10": list(range(1, 11)),                                   # standard
    "1-10,10-20": list(range(1, 21)),                             # comma delimited
    "1-100x5": list(range(1, 101, 5)),                            # chunked
    "1-100y5": [f for f in range(1, 101) if (f - 1) % 5],         # filled
}

SPECS = ["1", "1-10", "1-10x2", "1-10x3", "1-10y3", "1-10:3", "1-10:1", "1-100:3", "1-100:7",
         "10-1", "10-1x2", "10-1y3", "10-1:3", "5-1y2", "3-1:2", "1-10x20", "1-10y20",
         "1-3,5,7-20:2", "1-10x2,2-10x2", "1-10y3,1-10", "4,2,2", "1,1-3", "01-05",
         "1-10, 20", " 1-3", "5-5", "1-20:4,30", "20-30x3,1-5"]


@pytest.mark.parametrize("spec", SPECS)
def test_same_frames_in_the_same_order_as_fileseq(spec):
    want = [int(f) for f in fileseq.FrameSet(spec)]
    assert frame_order(spec, 200) == want, spec
    assert parse_frames(spec, 200) == sorted(want), spec


def test_documented_examples():
    for spec, want in DOCUMENTED.items():
        assert frame_order(spec, 100) == want, spec
    # README: FrameSet("1-100:8"): first frame 1, last frame 98
    got = frame_order("1-100:8", 100)
    assert (got[0], got[-1]) == (1, 98)
    # "Staggered: 1-100:3 (1-100x3, 1-100x2, 1-100)"
    got = frame_order("1-100:3", 100)
    passes = [list(range(1, 101, 3)), list(range(1, 101, 2)), list(range(1, 101))]
    want, seen = [], set()
    for p in passes:
        want += [f for f in p if not (f in seen or seen.add(f))]
    assert got == want and sorted(got) == list(range(1, 101))
    # the README's list: 18 frames (fileseq's reading), not 11 (":" as a step)
    assert len(parse_frames("1-3,5,7-20:2", 20)) == 18


@pytest.mark.parametrize("spec,says", [
    ("0-3", "numbered from 1"), ("-1", "numbered from 1"), ("-5--1", "numbered from 1"),
    ("1-10x0", "step must be 1 or more"), ("1-10:0", "step must be 1 or more"),
    ("1-10y0", "step must be 1 or more"), ("1-10x-2", "step must be 1 or more"),
    ("1.5", "subframes"), ("1-10x2.5", "subframes"), ("a", "cannot read"),
    ("1x2", "cannot read"), ("", "cannot read"), ("1-10y1", "selects no frame"),
    ("1-99", "outside frames 1-10"), ("5,11", "outside frames 1-10"),
])
def test_refused_with_a_clear_error(spec, says):
    with pytest.raises(UsageError) as e:
        parse_frames(spec, 10)
    msg = str(e.value)
    assert msg.startswith(f"--frames {spec!r}") and says in msg, msg


def test_frame_ranges_round_trips():
    nums = parse_frames("1-3,5,7-20:2", 20)
    assert parse_frames(frame_ranges(nums), 20) == nums


def test_render_cli_refuses_frame_zero(run_cli, tmp_path):
    from helpers import SAMPLES, assert_clean_error
    code, o, err = run_cli("render", SAMPLES / "Fox.glb", "-a", "Walk", "--frames", "0-3",
                           "-o", tmp_path / "f_####.png", "--size", "32x32")
    assert_clean_error(code, o, err, "numbered from 1", 2)
    assert not list(tmp_path.iterdir())
