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

from .errors import UsageError

_POOL: ThreadPoolExecutor | None = None


#: the environment variable that sets the worker threads
ENV = "ANIMBAKE_THREADS"
#: the most threads it may ask for
MAX_THREADS = 1024


def parse_threads(value: str | None) -> int | None:
    """The thread count ``ANIMBAKE_THREADS=value`` asks for (None or empty:
    None, all the cores this process may use).

    Raises
    ------
    UsageError
        Unless the value is a whole number from 1 to :data:`MAX_THREADS`.
    """
    if value is None or value.strip() == "":
        return None
    v = value.strip()
    if not (v.isascii() and v.isdigit() and 1 <= int(v) <= MAX_THREADS):
        raise UsageError(f"{ENV}={value!r}: must be a whole number of threads from 1 to "
                         f"{MAX_THREADS} (unset: every core this process may use)")
    return int(v)


def threads() -> int:
    """Worker threads: ``ANIMBAKE_THREADS`` or the cores this process may use."""
    n = parse_threads(os.environ.get(ENV))
    if n is not None:
        return n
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
