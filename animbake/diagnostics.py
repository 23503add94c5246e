"""Warnings and notes said once per kind, with a count.

A command collects everything it has to say in one :class:`Diagnostics`;
the CLI prints each kind once (``warning: <first message> (N times)``) and
``--json`` outputs carry :meth:`Diagnostics.as_list`, since a script that
reads JSON cannot see stderr. Library code never prints: it takes a ``warn``
callable (``warn(message, kind=None)``), usually ``diagnostics.warn``.

>>> d = Diagnostics()
>>> for c in range(3):
...     d.warn(f"animations[0].channels[{c}]: path 'pointer' is not supported")
>>> d.as_list()[0]["count"]
3
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Callable

_INDEX = re.compile(r"\[\d+\]")
_NUMBER = re.compile(r"(?<![A-Za-z_])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?")


def kind_of(message: str) -> str:
    """The kind of a message: the message with its indices and numbers blanked.

    ``"animations[0].channels[12]: node 3 ..."`` and
    ``"animations[1].channels[4]: node 7 ..."`` are one kind.
    """
    return _NUMBER.sub("#", _INDEX.sub("[]", message))


@dataclass
class _Entry:
    level: str
    message: str  # the first message of this kind
    count: int = 0
    said: int = 0  # how many of count have been printed


@dataclass
class Diagnostics:
    """Warnings and notes of one command, grouped by kind.

    Parameters
    ----------
    sink : callable(str) or None
        Prints one line (the CLI passes ``click.echo(..., err=True)``); None
        collects without printing.
    quiet : bool
        Collect, but print nothing (``--quiet`` and ``--json``).
    """

    sink: Callable[[str], None] | None = None
    quiet: bool = False
    _entries: dict = field(default_factory=dict)

    def warn(self, message: str, kind: str | None = None) -> None:
        """Record a warning; ``kind`` defaults to :func:`kind_of` the message."""
        self._add("warning", message, kind)

    def note(self, message: str, kind: str | None = None) -> None:
        """Record a note: advice, not a problem (``note: ...``)."""
        self._add("note", message, kind)

    def _add(self, level: str, message: str, kind: str | None) -> None:
        key = (level, kind or kind_of(message))
        e = self._entries.get(key)
        if e is None:
            e = self._entries[key] = _Entry(level, message)
        e.count += 1

    def extend(self, messages, kind: str | None = None) -> None:
        """Record several warnings (e.g. a loaded model's ``warnings``)."""
        for m in messages:
            self.warn(m, kind)

    def flush(self) -> None:
        """Print every kind with occurrences not yet printed, once each."""
        for e in self._entries.values():
            new = e.count - e.said
            if new <= 0:
                continue
            if self.sink is not None and not self.quiet:
                if e.said == 0:
                    more = f" ({e.count} times)" if e.count > 1 else ""
                    self.sink(f"{e.level}: {e.message}{more}")
                else:
                    self.sink(f"{e.level}: {new} more like: {e.message}")
            e.said = e.count

    def as_list(self) -> list[dict]:
        """``[{"level", "kind", "message", "count"}]`` in first-seen order, for JSON."""
        return [{"level": e.level, "kind": k[1], "message": e.message, "count": e.count}
                for k, e in self._entries.items()]

    @property
    def warning_count(self) -> int:
        return sum(e.count for e in self._entries.values() if e.level == "warning")
