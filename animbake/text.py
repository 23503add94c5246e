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
