"""The model loader every command uses, with a per-process cache for batch workers.

Every model a command reads goes through :func:`load`, which also registers
the model's files (the glTF, its external buffers and images) with
:func:`animbake.fsutil.protect`, so that no output of the command can
replace them. A batch worker runs many tasks of the same files (the frame chunks of one
render, a bake and a render of one model); each file is read once per
process. Commands load through :func:`load`, which reads straight through
(:func:`animbake.io.load`) unless :func:`enable` was called, as batch workers
do. A file is known by ``(realpath, size, mtime_ns)``, so a file rewritten
between tasks is read again.
"""

from __future__ import annotations

import contextlib
import contextvars
import os
from collections import OrderedDict

from . import defaults
from .errors import AnimbakeError
from .fsutil import protect
from .io import load as _read
from .io.container import source_files
from .model import Model
from .capacity import check_headroom

_CACHE: "OrderedDict[tuple, Model]" = OrderedDict()
#: the files of each cached model (the glTF, its buffers and images)
_FILES: dict[tuple, tuple[str, ...]] = {}
_LIMIT = 0
#: Loads served from the cache and loads that read the file, in this process.
stats = {"hits": 0, "reads": 0}


class ChecksPassed(Exception):
    """Raised by :func:`load` in :func:`checking_only` mode: the command's
    option checks, which all come before it reads the model, have passed."""


_CHECK_ONLY: contextvars.ContextVar = contextvars.ContextVar("animbake_check_only",
                                                             default=False)


@contextlib.contextmanager
def checking_only():
    """Run a command's option checks only: its first :func:`load` raises
    :class:`ChecksPassed` (a batch checks every job this way before any runs)."""
    token = _CHECK_ONLY.set(True)
    try:
        yield
    finally:
        _CHECK_ONLY.reset(token)


def enable(limit: int = defaults.BATCH_MODEL_CACHE) -> None:
    """Keep up to ``limit`` models (least recently used dropped first); 0 turns caching off."""
    global _LIMIT
    _LIMIT = max(0, int(limit))
    _trim()


def clear() -> None:
    _CACHE.clear()
    _FILES.clear()


def _key(path: str):
    try:
        st = os.stat(path)
    except OSError:
        return None  # the reader reports the missing or unreadable file
    return (os.path.realpath(path), st.st_size, st.st_mtime_ns)


def load(path: str) -> Model:
    """:func:`animbake.io.load`, served from the cache when caching is on.

    The cached :class:`~animbake.model.Model` is shared by later tasks: no
    stage modifies a model in place.
    """
    if _CHECK_ONLY.get():
        raise ChecksPassed(path)
    key = _key(path) if _LIMIT else None
    if key is None:
        stats["reads"] += 1
        m = _read(path)
        _protect(m, path)
        return m
    m = _CACHE.get(key)
    if m is not None:
        _CACHE.move_to_end(key)
        stats["hits"] += 1
        protect(_FILES.get(key, (path,)), path)
        return m
    stats["reads"] += 1
    m = _read(path)
    _CACHE[key] = m
    _FILES[key] = _protect(m, path)
    _trim()
    return m


def _protect(m: Model, path: str) -> tuple[str, ...]:
    check_headroom(path)  # under ulimit -v: refused while it can still be said
    try:
        files = (path,) + tuple(source_files(m))
    except (AnimbakeError, OSError):
        files = (path,)  # an unresolvable URI was already reported by the reader
    protect(files, path)
    return files


def _trim() -> None:
    while len(_CACHE) > _LIMIT:
        key, _ = _CACHE.popitem(last=False)
        _FILES.pop(key, None)
