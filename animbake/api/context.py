"""The state a public call runs in, with nothing but the standard library
(the command line imports it at start-up): whether the command line is the
caller, and where warnings go.
"""

from __future__ import annotations

import contextlib
import contextvars
import warnings

from ..errors import AnimbakeNote, AnimbakeWarning

_CLI: contextvars.ContextVar = contextvars.ContextVar("animbake_cli", default=False)
_BUCKETS: contextvars.ContextVar = contextvars.ContextVar("animbake_buckets", default=())


def warn(message: str, kind: str | None = None) -> None:
    """Raise an :class:`AnimbakeWarning` (the ``warn`` callable library code takes)."""
    _emit(AnimbakeWarning(message, kind))


def note(message: str, kind: str | None = None) -> None:
    """Raise an :class:`AnimbakeNote`: advice, not a problem."""
    _emit(AnimbakeNote(message, kind))


def _emit(w: AnimbakeWarning) -> None:
    for bucket in _BUCKETS.get():
        bucket.append(w)
    warnings.warn(w, stacklevel=3)


@contextlib.contextmanager
def collected():
    """Collect the warnings and notes raised inside the block into a list
    (they still go through :mod:`warnings` as well)."""
    bucket: list[AnimbakeWarning] = []
    token = _BUCKETS.set(_BUCKETS.get() + (bucket,))
    try:
        yield bucket
    finally:
        _BUCKETS.reset(token)


@contextlib.contextmanager
def command_line():
    """Run public functions as the command line does: error messages keep
    the option names (``--fps 0``), as the user typed them."""
    token = _CLI.set(True)
    try:
        yield
    finally:
        _CLI.reset(token)
