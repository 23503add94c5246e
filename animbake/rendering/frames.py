"""Farm-style frame lists and output name patterns.

Frames are numbered from 1 on the ``--fps`` grid: frame n is at
``start + (n - 1) / fps`` (the last one clamped to the clip's end), as in
Blender's default scene range.
"""

from __future__ import annotations

import re

from ..errors import UsageError

_RANGE = re.compile(r"^(\d+)(?:-(\d+)(?:[x:](\d+))?)?$")


def parse_frames(spec: str, last: int) -> list[int]:
    """Parse ``1-100``, ``1-100x2``, ``1-3,5,7-20:2`` into sorted unique frame numbers.

    Parameters
    ----------
    spec : str
    last : int, the highest valid frame number (frames are 1 .. last)
    """
    out: set[int] = set()
    for part in spec.replace(" ", "").split(","):
        m = _RANGE.match(part)
        if not m:
            raise UsageError(f"--frames {spec!r}: cannot read {part!r} "
                                "(use e.g. 1-100, 1-100x2, 1-3,5,7-20:2)")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) else a
        step = int(m.group(3)) if m.group(3) else 1
        if step < 1 or b < a:
            raise UsageError(f"--frames {spec!r}: {part!r} is an empty range")
        if a < 1 or b > last:
            raise UsageError(f"--frames {spec!r}: {part!r} is outside frames 1-{last}")
        out.update(range(a, b + 1, step))
    return sorted(out)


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
