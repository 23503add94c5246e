"""The worker threads of the compiled kernels: one pool per process.

The C kernels (``skin/_lbs.c``, ``skeleton/_world.c``, ``anim/_interp.c``,
``bake/_refine.c``) release the GIL and run disjoint ranges of frames or
tracks on these threads. One pool serves them all: the kernels never run
nested, and every thread reserves address space, which RLIMIT_AS counts.
A forked child (a batch worker) starts without the parent's threads, so its
pool is made again on first use.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor

_POOL: ThreadPoolExecutor | None = None


def threads() -> int:
    """Worker threads: ``ANIMBAKE_THREADS`` or the cores this process may use."""
    env = os.environ.get("ANIMBAKE_THREADS")
    if env:
        return max(1, int(env))
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def pool() -> ThreadPoolExecutor:
    """The process's worker pool (made on first use, with :func:`threads` workers)."""
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(threads(), thread_name_prefix="animbake")
    return _POOL


def _forget_pool() -> None:
    # a forked child has the pool object but none of its threads
    global _POOL
    _POOL = None


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)
