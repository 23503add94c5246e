"""Option values given as text (the command line, batch job lines) or as
Python values (the API), parsed by one rule each.

>>> keyword_or_positive("source", "--fps", {"source": None})
>>> keyword_or_positive("24", "--fps", {"source": None})
24.0
>>> size("640x360")
(640, 360)
>>> fraction("5%", "--margin")
0.05
"""

from __future__ import annotations

import math
import re

from .errors import UsageError


def keyword_or_positive(spec, option: str, keywords: dict):
    """A positive finite number, or one of ``keywords`` (name -> the value it stands for).

    Raises
    ------
    UsageError
        Naming the option and what it accepts, e.g.
        ``--fps 'abc': give a positive number or 'source'``.
    """
    if isinstance(spec, str):
        word = spec.strip().lower()
        if word in keywords:
            return keywords[word]
    words = " or ".join(f"'{k}'" for k in keywords)
    try:
        v = float(spec)
    except (TypeError, ValueError):
        raise UsageError(f"{option} {spec!r}: give a positive number or {words}") from None
    if not (math.isfinite(v) and v > 0):
        raise UsageError(f"{option} {spec}: must be a positive number (or {words})")
    return v


def size(spec) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` text, or a ``(width, height)`` pair, as two ints."""
    if isinstance(spec, (tuple, list)) and len(spec) == 2 and \
            all(isinstance(v, int) and not isinstance(v, bool) for v in spec):
        return int(spec[0]), int(spec[1])
    m = re.fullmatch(r"\s*(\d{1,9})\s*[xX]\s*(\d{1,9})\s*", spec if isinstance(spec, str) else "")
    if not m:
        raise UsageError(f"--size {spec!r}: use WIDTHxHEIGHT, e.g. 512x512")
    return int(m.group(1)), int(m.group(2))


def fraction(spec, option: str) -> float | None:
    """A fraction (``0.05``) or a percentage (``"5%"``); None stays None.
    The range is the caller's to check."""
    if spec is None:
        return None
    if isinstance(spec, (int, float)) and not isinstance(spec, bool):
        return float(spec)
    s = str(spec).strip()
    try:
        return float(s[:-1]) / 100 if s.endswith("%") else float(s)
    except ValueError:
        raise UsageError(f"{option} {spec!r}: use a fraction of the frame (0.05) or a "
                         "percentage (5%)") from None
