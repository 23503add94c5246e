"""Farm-style frame lists and output name patterns.

Frames are numbered from 1 on the ``--fps`` grid: frame n is at
``start + (n - 1) / fps`` (the last one clamped to the clip's end), as in
Blender's default scene range.
"""

from __future__ import annotations

import re

from ..errors import UsageError

#: one item of a frame list (fileseq's grammar, whole frames): ``N``, ``A-B``,
#: ``A-BxN`` (chunked: every Nth), ``A-ByN`` (filled: the frames ``xN`` leaves
#: out) or ``A-B:N`` (staggered: ``xN``, then ``x(N-1)``, ... ``x1``, each frame
#: once); ``A`` may be above ``B`` (a descending range)
_RANGE = re.compile(r"^(-?\d+)(?:-(-?\d+)(?:([xy:])(-?\d+))?)?$")
_DECIMAL = re.compile(r"\d\.\d")
_EXAMPLES = "e.g. 1-100, 1-100x2, 1-100y4, 1-100:3, 1-3,5,7-20"


def _item(spec: str, part: str) -> list[int]:
    """The frames of one comma-separated item, in fileseq's order."""
    m = _RANGE.match(part)
    if not m:
        why = "subframes are not supported" if _DECIMAL.search(part) else f"use {_EXAMPLES}"
        raise UsageError(f"--frames {spec!r}: cannot read {part!r} ({why})")
    a = int(m.group(1))
    b = int(m.group(2)) if m.group(2) is not None else a
    kind, n = m.group(3), int(m.group(4)) if m.group(4) is not None else 1
    if n < 1:
        raise UsageError(f"--frames {spec!r}: {part!r}: the step must be 1 or more")
    if min(a, b) < 1:
        raise UsageError(f"--frames {spec!r}: {part!r}: frames are numbered from 1")
    d = 1 if b >= a else -1
    every = list(range(a, b + d, d))
    if kind is None or kind == "x":
        return every[::n]
    if kind == "y":
        skip = set(every[::n])
        return [f for f in every if f not in skip]
    out, seen = [], set()            # ":" staggered
    for k in range(n, 0, -1):
        for f in every[::k]:
            if f not in seen:
                seen.add(f)
                out.append(f)
    return out


def frame_order(spec: str, last: int) -> list[int]:
    """The frames of a farm frame list in the order the list gives them, each once.

    The grammar and the order are fileseq's (``FrameSet``), for whole frames from
    1: items separated by commas, each ``N``, ``A-B``, ``A-BxN`` (every Nth frame
    from A), ``A-ByN`` (the frames ``A-BxN`` leaves out) or ``A-B:N`` (every
    frame, in passes: ``A-BxN``, then ``A-Bx(N-1)``, ... ``A-B``, without
    repeats; ``1-10:3`` is 1,4,7,10,3,5,9,2,6,8). A frame listed twice keeps its
    first place.

    Parameters
    ----------
    spec : str
    last : int, the highest valid frame number (frames are 1 .. last)

    Raises
    ------
    UsageError
        An item that does not read, a step below 1, a frame below 1 or above
        ``last``, a list that selects no frame.
    """
    out: list[int] = []
    seen: set[int] = set()
    for part in spec.replace(" ", "").split(","):
        if not part and out:
            continue                  # "1-3," as fileseq: a trailing comma adds nothing
        frames = _item(spec, part)
        if frames and max(frames) > last:
            raise UsageError(f"--frames {spec!r}: {part!r} is outside frames 1-{last}")
        for f in frames:
            if f not in seen:
                seen.add(f)
                out.append(f)
    if not out:
        raise UsageError(f"--frames {spec!r}: selects no frame")
    return out


def parse_frames(spec: str, last: int) -> list[int]:
    """The frames of a farm frame list (:func:`frame_order`), in time order: what a
    render draws (a video or GIF runs forward whatever order the list gives)."""
    return sorted(frame_order(spec, last))


_HASHES = re.compile(r"#+")
_PRINTF = re.compile(r"%0?(\d*)d")


def is_pattern(path: str) -> bool:
    return bool(_HASHES.search(path) or _PRINTF.search(path))


def frame_name(pattern: str, n: int) -> str:
    """``walk_####.png`` or ``walk_%04d.png`` with frame ``n``."""
    m = _HASHES.search(pattern)
    if m:
        s, e = m.span()
        return pattern[:s] + str(n).zfill(e - s) + pattern[e:]
    m = _PRINTF.search(pattern)
    if m:
        width = int(m.group(1) or 0)
        s, e = m.span()
        return pattern[:s] + str(n).zfill(width) + pattern[e:]
    return pattern


def frame_ranges(nums) -> str:
    """``[1, 2, 3, 5, 7, 8]`` -> ``"1-3,5,7-8"``: the inverse of :func:`parse_frames`
    (an exact ``--frames`` list)."""
    out, nums = [], sorted(nums)
    i = 0
    while i < len(nums):
        j = i
        while j + 1 < len(nums) and nums[j + 1] == nums[j] + 1:
            j += 1
        out.append(str(nums[i]) if i == j else f"{nums[i]}-{nums[j]}")
        i = j + 1
    return ",".join(out)
