"""What this machine can hold: memory available to the process, free disk.

Every command checks a request against these before allocating or writing,
so one that cannot fit is refused at once, with the size it needs.
"""

from __future__ import annotations

import os
import shutil

from . import defaults
from .errors import AnimbakeError, UsageError


def available_memory() -> int | None:
    """Bytes this process may still allocate: the least of the system's
    available memory, the cgroup's limit and RLIMIT_AS (None if unknown)."""
    cands = []
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    cands.append(int(line.split()[1]) * 1024)
    except OSError:
        pass
    try:
        with open("/sys/fs/cgroup/memory.max") as f:
            lim = f.read().strip()
        if lim != "max":
            with open("/sys/fs/cgroup/memory.current") as f:
                cands.append(int(lim) - int(f.read().strip()))
    except (OSError, ValueError):
        pass
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
        if soft != resource.RLIM_INFINITY:
            with open("/proc/self/status") as f:
                vm = next(int(ln.split()[1]) * 1024 for ln in f if ln.startswith("VmSize:"))
            cands.append(soft - vm)
    except (OSError, ValueError, StopIteration, ImportError):
        pass
    return max(0, min(cands)) if cands else None


def check_memory(need: int, what: str, advice: str) -> None:
    """Refuse at once, before allocating, a request that cannot fit in memory.

    ``need`` bytes may take at most ``defaults.MEMORY_FRACTION`` of
    :func:`available_memory`; the error names both sizes and ``advice``.
    Requests under ``defaults.MEMORY_CHECK_MIN_BYTES`` always pass.
    """
    if need < defaults.MEMORY_CHECK_MIN_BYTES:
        return
    avail = available_memory()
    if avail is not None and need > avail * defaults.MEMORY_FRACTION:
        raise AnimbakeError(f"{what} needs {human(need)}, but {human(avail)} of memory is "
                            f"available; {advice}")


def disk_free(path: str) -> tuple[int, str]:
    """(free bytes, folder) of the file system an output path will be written on.

    A path ending with a separator is a folder output; missing folders are
    walked up to the first one that exists.
    """
    d = os.path.dirname(os.path.abspath(path.rstrip("/" + os.sep) or "."))
    if path.endswith(("/", os.sep)):
        d = os.path.abspath(path)
    while d and not os.path.exists(d):
        d = os.path.dirname(d)
    return shutil.disk_usage(d).free, d


def human(n: float) -> str:
    """Bytes as a short human string: ``1536`` -> ``'1.5 KiB'``."""
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} TiB"


def cpu_count() -> int:
    """CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def open_files_limit() -> int | None:
    """The soft RLIMIT_NOFILE (``ulimit -n``), or None if unknown or unlimited."""
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
    except (ImportError, OSError, ValueError):
        return None
    return None if soft == resource.RLIM_INFINITY else int(soft)


def max_workers() -> tuple[int, str]:
    """(most batch worker processes this machine can run, what bounds it).

    Each worker needs :data:`defaults.BATCH_WORKER_BYTES` of memory (within
    ``MEMORY_FRACTION`` of what is available) and
    :data:`defaults.BATCH_WORKER_FDS` open files of the main process; more
    than :data:`defaults.BATCH_WORKERS_PER_CPU` per CPU only wait for each
    other.
    """
    cpus = cpu_count()
    bounds = [(cpus * defaults.BATCH_WORKERS_PER_CPU,
               f"{defaults.BATCH_WORKERS_PER_CPU} per CPU, {cpus} CPU(s)")]
    avail = available_memory()
    if avail is not None:
        n = int(avail * defaults.MEMORY_FRACTION) // defaults.BATCH_WORKER_BYTES
        bounds.append((n, f"{human(defaults.BATCH_WORKER_BYTES)} each in {human(avail)} of "
                          "available memory"))
    nofile = open_files_limit()
    if nofile is not None:
        n = (nofile - defaults.BATCH_BASE_FDS) // defaults.BATCH_WORKER_FDS
        bounds.append((n, f"{defaults.BATCH_WORKER_FDS} open files each within the limit of "
                          f"{nofile} (ulimit -n)"))
    n, why = min(bounds, key=lambda b: b[0])
    return max(0, n), why


def check_workers(n: int, option: str = "--workers") -> None:
    """Refuse more workers than :func:`max_workers` (a usage error, exit 2),
    and any at all when the open-files limit leaves room for none (exit 1)."""
    cap, why = max_workers()
    if cap < 1:
        raise AnimbakeError(f"{option} {n}: no worker can start ({why}); raise the limit "
                            "(ulimit -n) or free memory")
    if n > cap:
        raise UsageError(f"{option} {n}: this machine can run at most {cap} worker(s) "
                         f"({why})")


#: Thread-count variables of the BLAS and OpenMP libraries numpy may load.
#: animbake uses no BLAS threads (its kernels have their own pool), and each
#: BLAS thread reserves buffers that an address-space limit counts.
BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")


def address_space_limit() -> int | None:
    """The soft RLIMIT_AS (``ulimit -v``) in bytes, or None when unlimited."""
    try:
        import resource
        soft, _ = resource.getrlimit(resource.RLIMIT_AS)
    except (ImportError, OSError, ValueError):
        return None
    return None if soft == resource.RLIM_INFINITY else int(soft)


def limit_threads_under_rlimit() -> None:
    """Under ``ulimit -v``, one BLAS/OpenMP thread (variables the user set are
    kept). Must run before numpy is imported; a no-op after."""
    import sys
    if "numpy" in sys.modules or address_space_limit() is None:
        return
    for k in BLAS_THREAD_VARS:
        os.environ.setdefault(k, "1")


def _vm_size() -> int | None:
    try:
        with open("/proc/self/status") as f:
            return next(int(ln.split()[1]) * 1024 for ln in f if ln.startswith("VmSize:"))
    except (OSError, StopIteration, ValueError):
        return None


def check_library_fits(module: str, what: str, exercise: str = "") -> None:
    """Under ``ulimit -v``, refuse to import a large native library that
    cannot fit in what is left of the address space (a native library that
    runs out of memory while it loads crashes the process instead of raising).

    A child process (under the same limit) imports ``module``, runs the
    ``exercise`` statements (a typical first use) and reports how much
    address space that took; this process must have that much left.
    Without a limit, or once ``module`` is imported, nothing is checked.
    """
    import subprocess
    import sys
    limit = address_space_limit()
    if limit is None or module in sys.modules:
        return
    code = ("import sys\n"
            "def vm():\n"
            "    return next(int(l.split()[1]) * 1024 for l in open('/proc/self/status') "
            "if l.startswith('VmSize:'))\n"
            f"a = vm()\nimport {module}\n{exercise}\nprint(vm() - a)\n")
    try:
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           timeout=120)
        need = int(p.stdout.strip()) if p.returncode == 0 else None
    except (OSError, ValueError, subprocess.SubprocessError):
        need = None
    here = _vm_size()
    if need is None:
        raise AnimbakeError(f"{what} cannot be loaded within the address-space limit of "
                            f"{human(limit)} (ulimit -v); raise the limit")
    need = int(need * defaults.NATIVE_LIBRARY_MARGIN)  # what using it takes beyond loading
    if here is not None and here + need > limit:
        raise AnimbakeError(f"{what} needs {human(need)} of address space and "
                            f"{human(max(0, limit - here))} is left under the limit of "
                            f"{human(limit)} (ulimit -v); raise the limit")


def address_space_note() -> str:
    """Why memory ran out, for an error line: names ``ulimit -v`` when it is set."""
    limit = address_space_limit()
    if limit is None:
        return "out of memory"
    return f"out of address space under the limit of {human(limit)} (ulimit -v); raise it"


def check_headroom(what: str) -> None:
    """Under ``ulimit -v``, refuse to go on with less than
    :data:`defaults.MIN_ADDRESS_HEADROOM` of address space left.

    Native libraries (OpenBLAS, Mesa, pxr) that run out of address space end
    the process with their own message, or crash; a command that starts
    with too little room is refused while it still can say so.
    """
    limit = address_space_limit()
    here = _vm_size() if limit is not None else None
    if here is None:
        return
    left = limit - here
    if left < defaults.MIN_ADDRESS_HEADROOM:
        raise AnimbakeError(f"{what}: {human(max(0, left))} of address space is left under "
                            f"the limit of {human(limit)} (ulimit -v); animbake needs at "
                            f"least {human(defaults.MIN_ADDRESS_HEADROOM)} more to work on "
                            "it; raise the limit")
