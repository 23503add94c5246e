"""A looping GIF/WebP/APNG leaves out the last frame when it repeats the first;
``--progress lines`` writes ``progress: N/M frames`` lines for farm managers' logs."""

import io
import re
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from animbake.rendering.progress import ProgressLines
from gltfbuild import Builder, box_mesh
from helpers import SAMPLES, run_with_tty_stderr

FOX = SAMPLES / "Fox.glb"
SMALL = ["--size", "48x48", "--samples", "0"]


def _swing(path, back: bool):
    """A bar that swings 0 -> 90 degrees about z over 1 s, and back to 0 (``back``)."""
    b = Builder()
    box_mesh(b, 0.1, 1.0)
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    s = np.sin(np.pi / 4)
    q = [[0, 0, 0, 1], [0, 0, s, s]] + ([[0, 0, 0, 1]] if back else [])
    t = [0, 0.5, 1.0] if back else [0, 1.0]
    b.animation([(0, "rotation", t, q, "LINEAR")], "swing")
    return b.save(path)


def _frames(path):
    im = Image.open(path)
    out = []
    for k in range(im.n_frames):
        im.seek(k)
        out.append(np.asarray(im.convert("RGBA")))
    return out


@pytest.mark.parametrize("ext", ["gif", "webp", "apng"])
def test_a_looping_clip_drops_the_repeated_last_frame(ext, run_cli, tmp_path, gl):
    loop = _swing(tmp_path / "loop.glb", back=True)
    # the grid: 0, .25, .5, .75, 1.0 s; frame 5 (t = 1 s) is frame 1 again
    code, _, err = run_cli("render", loop, "--fps", "4", *SMALL, "-o", tmp_path / "f_#.png")
    assert code == 0, err
    assert (tmp_path / "f_5.png").read_bytes() == (tmp_path / "f_1.png").read_bytes(), \
        "the clip's end pose must render as its first frame"
    code, _, err = run_cli("render", loop, "--fps", "4", *SMALL, "-o", tmp_path / f"a.{ext}")
    assert code == 0, err
    got = _frames(tmp_path / f"a.{ext}")
    assert len(got) == 4, f"{ext}: {len(got)} frames, the repeated last one kept"
    assert f"note: -o {tmp_path / f'a.{ext}'}: the clip ends in the pose it starts with" in err \
        and "4 frames" in err, err
    if ext != "webp":  # lossless: frame k is the PNG sequence's frame k + 1
        for k, im in enumerate(got):
            ref = np.asarray(Image.open(tmp_path / f"f_{k + 1}.png").convert("RGBA"))
            if ext == "apng":
                assert np.array_equal(im, ref), f"frame {k + 1} differs"
    # explicit --frames are kept as asked, and so is a clip that does not loop
    code, _, err = run_cli("render", loop, "--fps", "4", "--frames", "1-5", *SMALL,
                           "-o", tmp_path / f"b.{ext}")
    assert code == 0 and len(_frames(tmp_path / f"b.{ext}")) == 5 and "ends in the pose" \
        not in err, err
    one_way = _swing(tmp_path / "oneway.glb", back=False)
    code, _, err = run_cli("render", one_way, "--fps", "4", *SMALL, "-o", tmp_path / f"c.{ext}")
    assert code == 0 and len(_frames(tmp_path / f"c.{ext}")) == 5 and "ends in the pose" \
        not in err, err


def test_mp4_and_turntables_keep_every_frame(run_cli, tmp_path, gl):
    import imageio_ffmpeg
    loop = _swing(tmp_path / "loop.glb", back=True)
    code, _, err = run_cli("render", loop, "--fps", "4", *SMALL, "-o", tmp_path / "a.mp4")
    assert code == 0, err
    assert imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "a.mp4"))[0] == 5  # no loop
    code, _, err = run_cli("render", loop, "--fps", "4", "--turntable", *SMALL,
                           "-o", tmp_path / "t.gif")
    assert code == 0 and Image.open(tmp_path / "t.gif").n_frames == 5, err  # a new angle


def test_progress_lines_are_throttled_to_one_a_second():
    now = [0.0]
    out = io.StringIO()
    p = ProgressLines(10, out, clock=lambda: now[0])
    for dt in (0.1, 0.2, 0.3, 0.5, 0.1, 0.2, 0.9, 0.1, 0.1, 0.1):
        now[0] += dt
        p.update(1)
    # t = .1 (first), .1+.2+.3+.5 = 1.1 (a second later), 2.3 (the next), the last
    assert out.getvalue().splitlines() == ["progress: 1/10 frames", "progress: 4/10 frames",
                                           "progress: 7/10 frames", "progress: 10/10 frames"]


def test_progress_option_on_a_pipe_and_a_terminal(tmp_path, gl):
    base = [sys.executable, "-m", "animbake", "render", str(FOX), "-a", "Survey", "--fps", "12",
            *SMALL]
    r = subprocess.run([*base, "--progress", "lines", "-o", str(tmp_path / "a" / "f_####.png")],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("progress:")]
    assert lines and all(re.fullmatch(r"progress: \d+/42 frames", ln) for ln in lines), lines
    assert lines[0] == "progress: 1/42 frames" and lines[-1] == "progress: 42/42 frames"
    counts = [int(ln.split()[1].split("/")[0]) for ln in lines]
    assert counts == sorted(set(counts)), "lines out of order or repeated"
    # auto on a pipe (today's logs): no progress at all; none: none on a terminal either
    r = subprocess.run([*base, "-o", str(tmp_path / "b" / "f_####.png")], capture_output=True,
                       text=True)
    assert r.returncode == 0 and "progress:" not in r.stderr and "rendering" not in r.stderr
    code, err = run_with_tty_stderr([*base, "--progress", "none", "-o",
                                     tmp_path / "c" / "f_####.png"])
    assert code == 0 and "rendering" not in err and "progress:" not in err, err
    code, err = run_with_tty_stderr([*base, "--progress", "lines", "-o",
                                     tmp_path / "d" / "f_####.png"])
    assert code == 0 and "progress: 42/42 frames" in err and "rendering" not in err, err
