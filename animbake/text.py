"""Text that is safe to print: names and URIs from a file are data.

A file can hold any string in a name or a URI: ANSI escapes, NUL, a
``\\r\\nerror:`` that would forge an output line, lone surrogates that
cannot be encoded, or thousands of characters. Everything animbake prints
for a person goes through :func:`printable`.

>>> printable("Hips\\x1b[31m\\r\\nerror: fake")
'Hips\\\\x1b[31m\\\\r\\\\nerror: fake'
>>> len(shorten("a" * 5000))
120
"""

from __future__ import annotations

import re
import unicodedata

#: Longest string echoed whole in a message; longer ones are cut with an ellipsis.
MAX_ECHO = 120


def printable(s: str, limit: int | None = None) -> str:
    """``s`` with control characters, lone surrogates and other unprintable
    code points escaped (``\\x1b``, ``\\r``, ``\\ud800``), cut to ``limit``."""
    out = []
    for ch in str(s):
        o = ord(ch)
        if ch == "\\":
            out.append(ch)
        elif 0xD800 <= o <= 0xDFFF or unicodedata.category(ch) in ("Cc", "Cf", "Cs", "Co",
                                                                    "Cn", "Zl", "Zp"):
            out.append(repr(ch)[1:-1] if o > 0xFF or ch in "\r\n\t" else f"\\x{o:02x}")
        else:
            out.append(ch)
    text = "".join(out)
    return shorten(text, limit) if limit else text


def shorten(s: str, limit: int = MAX_ECHO) -> str:
    """``s`` cut to ``limit`` characters with a middle ellipsis (``…``)."""
    if len(s) <= limit:
        return s
    head = (limit - 1) * 2 // 3
    tail = limit - 1 - head
    return s[:head] + "…" + s[len(s) - tail:]


#: Longest run of non-space characters kept whole in a message line (a quoted
#: value, a path); longer runs keep their start, an ellipsis and their length.
MAX_RUN = 100


def clip_line(s: str, limit: int = 500) -> str:
    """A message line of at most about ``limit`` characters: each run of more
    than :data:`MAX_RUN` non-space characters (a 5 MB joint name) becomes its
    first 60 characters, ``…`` and ``(N characters)``; a line still too long
    is cut the same way.

    >>> clip_line("no joint named " + "J" * 5000)[-17:]
    '(5000 characters)'
    """
    if len(s) <= limit:
        return s
    t = _RUN.sub(lambda m: f"{m.group(0)[:60]}… ({len(m.group(0))} characters)", s)
    if len(t) > limit:
        t = f"{t[:limit - 30]}… ({len(s)} characters)"
    return t


_RUN = re.compile(r"\S{%d,}" % (MAX_RUN + 1))
