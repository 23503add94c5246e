"""Per-process model cache for batch workers.

A batch worker runs many tasks of the same files (the frame chunks of one
render, a bake and a render of one model); each file is read once per
process. Commands load through :func:`load`, which reads straight through
(:func:`animbake.io.load`) unless :func:`enable` was called, as batch workers
do. A file is known by ``(realpath, size, mtime_ns)``, so a file rewritten
between tasks is read again.
"""

from __future__ import annotations

import os
from collections import OrderedDict

from .. import defaults
from ..io import load as _read
from ..model import Model

_CACHE: "OrderedDict[tuple, Model]" = OrderedDict()
_LIMIT = 0
#: Loads served from the cache and loads that read the file, in this process.
stats = {"hits": 0, "reads": 0}


def enable(limit: int = defaults.BATCH_MODEL_CACHE) -> None:
    """Keep up to ``limit`` models (least recently used dropped first); 0 turns caching off."""
    global _LIMIT
    _LIMIT = max(0, int(limit))
    _trim()


def clear() -> None:
    _CACHE.clear()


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
    key = _key(path) if _LIMIT else None
    if key is None:
        stats["reads"] += 1
        return _read(path)
    m = _CACHE.get(key)
    if m is not None:
        _CACHE.move_to_end(key)
        stats["hits"] += 1
        return m
    stats["reads"] += 1
    m = _read(path)
    _CACHE[key] = m
    _trim()
    return m


def _trim() -> None:
    while len(_CACHE) > _LIMIT:
        _CACHE.popitem(last=False)
