"""Run batch tasks on local worker processes or a Dask cluster.

The local executor is the standard library's process pool; the cluster one
is Dask distributed (``animbake[dask]``), which also reschedules the tasks of
a worker that dies. Either way a task runs in a long-lived worker process
that keeps its GL context and models (:mod:`animbake.batch.worker`).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import multiprocessing
import os
import re
import socket
import time
import uuid
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as _wait
from concurrent.futures.process import BrokenProcessPool

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..fsutil import remove_stale_temps
from ..capacity import check_workers
from .plan import Task
from .worker import PARENT_VAR

#: A task running on a worker that dies is run again, this many times at most
#: (Dask's own default for ``distributed.scheduler.allowed-failures``).
MAX_WORKER_DEATHS = 3


class WorkerLost(Exception):
    """The worker running a task died (it may be run again)."""


#: Thread-count variables a worker gets: Mesa's llvmpipe (software OpenGL) and
#: the BLAS libraries otherwise each start one thread per CPU in every worker.
THREAD_VARS = ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def worker_env(workers: int) -> dict[str, str]:
    """Environment for ``workers`` workers sharing this machine's CPUs: each gets
    its share of threads (variables the user set are left as they are)."""
    try:
        cpus = len(os.sched_getaffinity(0))
    except AttributeError:
        cpus = os.cpu_count() or 1
    n = str(max(1, cpus // max(1, workers)))
    return {k: n for k in THREAD_VARS if k not in os.environ}


def _init_local(parent: int):
    from .. import modelcache as cache
    from .worker import watch_parent
    cache.enable()
    watch_parent(parent)  # never outlive the batch's main process


def _emfile(e: OSError) -> AnimbakeError:
    from ..capacity import open_files_limit
    lim = open_files_limit()
    return AnimbakeError(f"cannot start the batch's workers: too many open files (the limit "
                         f"is {lim if lim is not None else 'unknown'}, ulimit -n); raise it or "
                         "use fewer --workers")


class LocalExecutor:
    """``workers`` spawned processes (``concurrent.futures``); a pool broken by a
    dead worker is replaced and the lost tasks are run again."""

    name = "local"

    def __init__(self, workers: int, fn):
        self.workers, self.fn = workers, fn
        # spawned workers inherit the environment: set it for the pool's lifetime
        self._env = worker_env(workers)
        os.environ.update(self._env)
        try:
            self._pool = self._new()
        except OSError as e:
            self.close()
            raise _emfile(e) if e.errno == errno.EMFILE else e

    def _new(self):
        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_local, initargs=(os.getpid(),))

    def submit(self, task: Task):
        try:
            try:
                return self._pool.submit(self.fn, task)
            except BrokenProcessPool:
                self._pool.shutdown(wait=False, cancel_futures=True)
                self._pool = self._new()
                return self._pool.submit(self.fn, task)
        except OSError as e:
            if e.errno == errno.EMFILE:
                raise _emfile(e) from None
            raise

    def wait(self, futures):
        return _wait(futures, return_when=FIRST_COMPLETED).done

    def result(self, future) -> dict:
        try:
            return future.result()
        except BrokenProcessPool:
            raise WorkerLost("a worker process died") from None

    def close(self):
        try:
            pool = getattr(self, "_pool", None)
            if pool is not None:
                pool.shutdown(wait=True, cancel_futures=True)
        finally:
            for k in self._env:
                os.environ.pop(k, None)


class DaskExecutor:
    """Tasks on Dask distributed: ``address`` ``tcp://HOST:PORT`` (an existing
    scheduler) or ``local`` (a ``LocalCluster`` of ``workers`` processes, one
    thread each)."""

    name = "dask"

    def __init__(self, address: str, workers: int, fn):
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise AnimbakeError("--scheduler needs Dask distributed: pip install "
                                "'animbake[dask]'") from None
        self.fn, self.cluster = fn, None
        self._token = uuid.uuid4().hex[:8]
        try:
            if address == "local":
                env = dict(worker_env(workers), **{PARENT_VAR: str(os.getpid())})
                # the workers watch this process (the module's dask_setup): no orphans
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                            processes=True, dashboard_address=None,
                                            silence_logs=logging.ERROR, env=env,
                                            preload=["animbake.batch.worker"])
                self.client = Client(self.cluster)
            else:
                probe_scheduler(address)
                self.client = Client(address, timeout=defaults.BATCH_CONNECT_TIMEOUT)
        except AnimbakeError:
            self.close()
            raise
        except (OSError, TimeoutError) as e:
            self.close()
            raise AnimbakeError(f"--scheduler {address}: cannot connect ({e})") from None
        except (ValueError, TypeError, MemoryError, EOFError) as e:
            # an answer that is no Dask message (a junk frame, an HTTP reply read as one)
            self.close()
            raise AnimbakeError(f"--scheduler {address}: the server did not answer as a Dask "
                                f"scheduler ({type(e).__name__})") from None
        self.workers = max(1, len(self.client.scheduler_info().get("workers", {})) or workers)

    def submit(self, task: Task):
        return self.client.submit(self.fn, task, pure=False,
                                  key=f"animbake-{task.id}-{self._token}-{uuid.uuid4().hex[:6]}")

    def wait(self, futures):
        from distributed import wait
        return wait(list(futures), return_when="FIRST_COMPLETED").done

    def result(self, future) -> dict:
        from distributed.scheduler import KilledWorker
        try:
            return future.result()
        except KilledWorker as e:
            raise AnimbakeError(f"workers died {MAX_WORKER_DEATHS} times running it "
                                f"({e})") from None

    def close(self):
        c = getattr(self, "client", None)
        if c is not None:
            c.close()
        if getattr(self, "cluster", None) is not None:
            self.cluster.close()


_ADDRESS = re.compile(r"tcp://(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9._-]+):(\d{1,5})")


def check_address(address: str) -> tuple[str, int]:
    """(host, port) of ``tcp://HOST:PORT``; any other form is a usage error."""
    m = _ADDRESS.fullmatch(address)
    if m is None or not 1 <= int(m.group(2)) <= 65535:
        raise UsageError(f"--scheduler {address}: use tcp://HOST:PORT (a Dask scheduler; "
                         "PORT 1-65535) or local (a LocalCluster on this machine)")
    return m.group(1).strip("[]"), int(m.group(2))


def probe_scheduler(address: str, timeout: float | None = None) -> None:
    """Check that ``address`` answers as a Dask scheduler, within ``timeout``
    seconds for the whole exchange (connect and its first bytes).

    A Dask comm sends its handshake as soon as the connection is made, so a
    server that accepts and stays silent, or answers as HTTP, is refused here
    with what answered, instead of waiting forever inside the client.
    """
    host, port = check_address(address)
    timeout = defaults.BATCH_HANDSHAKE_TIMEOUT if timeout is None else timeout
    t0 = time.monotonic()
    try:
        sock = socket.create_connection((host, port), timeout=timeout)
    except socket.timeout:
        raise AnimbakeError(f"--scheduler {address}: no connection within {timeout:g} s"
                            ) from None
    except OSError as e:
        raise AnimbakeError(f"--scheduler {address}: cannot connect "
                            f"({e.strerror or e})") from None
    try:
        sock.settimeout(max(0.05, timeout - (time.monotonic() - t0)))
        try:
            head = sock.recv(16)
        except socket.timeout:
            raise AnimbakeError(f"--scheduler {address}: the server accepted the connection "
                                f"but sent nothing in {timeout:g} s (not a Dask scheduler?)"
                                ) from None
        except OSError as e:
            raise AnimbakeError(f"--scheduler {address}: the connection failed "
                                f"({e.strerror or e})") from None
    finally:
        sock.close()
    if not head:
        raise AnimbakeError(f"--scheduler {address}: the server closed the connection "
                            "without a word (not a Dask scheduler?)")
    if head.startswith((b"HTTP/", b"<")):
        raise AnimbakeError(f"--scheduler {address}: an HTTP server answered, not a Dask "
                            "scheduler (give the scheduler's tcp:// port, not the dashboard)")
    # a Dask frame header: a little-endian uint64 count of frames, then their lengths
    if len(head) >= 8 and int.from_bytes(head[:8], "little") > 1 << 16:
        raise AnimbakeError(f"--scheduler {address}: the server's answer is not a Dask "
                            "message")


def _skipped(t: Task) -> dict:
    return {"id": t.id, "status": "skipped", "exit_code": 0, "error": None, "warnings": [],
            "stdout": "", "seconds": 0.0, "worker": None, "outputs": list(t.outputs)}


def _failed(t: Task, msg: str, t0: float | None = None) -> dict:
    return {"id": t.id, "status": "failed", "exit_code": 1, "error": msg, "warnings": [],
            "stdout": "", "seconds": 0.0 if t0 is None else time.perf_counter() - t0,
            "worker": None, "outputs": []}


def run_tasks(tasks: list[Task], executor, on_done=None) -> dict[str, dict]:
    """Run every task not marked skipped, each once its ``deps`` are done.

    A failing task does not stop the others; a task whose dependency failed
    fails without running. ``on_done(task, result)`` is called as each ends.
    Returns ``{task id: result}`` (see :func:`animbake.batch.worker.execute`).
    """
    results: dict[str, dict] = {}
    by_id = {t.id: t for t in tasks}
    deaths = {t.id: 0 for t in tasks}

    def finish(t, r):
        results[t.id] = r
        if on_done:
            on_done(t, r)

    for t in tasks:
        if t.skipped:
            finish(t, _skipped(t))
    waiting = [t for t in tasks if not t.skipped]
    inflight: dict = {}
    started: dict[str, float] = {}
    try:
        while waiting or inflight:
            still = []
            for t in waiting:
                deps = [results.get(d) for d in t.deps]
                if any(r is None for r in deps):
                    still.append(t)
                elif any(r["status"] == "failed" for r in deps):
                    bad = next(by_id[d].where for d, r in zip(t.deps, deps)
                               if r["status"] == "failed")
                    what = "not assembled" if t.kind == "assemble" else "not run"
                    finish(t, _failed(t, f"{what}: {bad} failed"))
                else:
                    started.setdefault(t.id, time.perf_counter())
                    inflight[executor.submit(t)] = t
            waiting = still
            if not inflight:
                continue
            for f in executor.wait(inflight):
                t = inflight.pop(f)
                try:
                    r = executor.result(f)
                except WorkerLost as e:
                    deaths[t.id] += 1
                    if deaths[t.id] >= MAX_WORKER_DEATHS:
                        finish(t, _failed(t, f"{e} {deaths[t.id]} times while running it",
                                          started[t.id]))
                    else:
                        waiting.append(t)
                    continue
                except AnimbakeError as e:
                    finish(t, _failed(t, str(e), started[t.id]))
                    continue
                except Exception as e:  # e.g. a task the cluster could not run or return
                    finish(t, _failed(t, f"internal error: {type(e).__name__}: {e}",
                                      started[t.id]))
                    continue
                finish(t, r)
    finally:
        # a worker killed mid-write leaves its temporary file: never a finished-looking
        # one, and only those of dead animbake processes are removed (never by pattern)
        for t in tasks:
            for p in t.outputs + t.optional:
                remove_stale_temps(os.path.join(t.cwd, p))
        _remove_private_cameras(tasks, results)
    return results


def _remove_private_cameras(tasks: list[Task], results: dict) -> None:
    """Remove a shot's private camera file once every task that loads it is done,
    and an assembled output's chunk folder once it is empty (its frames are
    removed by name by the assembly, stale temporary files above)."""
    for t in tasks:
        if t.kind == "assemble" and t.scratch and \
                results.get(t.id, {}).get("status") in ("ok", "skipped"):
            with contextlib.suppress(OSError):
                os.rmdir(os.path.join(t.cwd, t.scratch))
    for t in tasks:
        if "camera" not in t.spec or not t.scratch:
            continue
        users = [u for u in tasks if t.id in u.deps]
        if all(results.get(u.id, {}).get("status") in ("ok", "skipped") for u in users):
            with contextlib.suppress(FileNotFoundError):
                os.unlink(os.path.join(t.cwd, t.scratch))


def make_executor(scheduler: str | None, workers: int, fn):
    if scheduler not in (None, "local"):
        check_address(scheduler)
    else:
        check_workers(workers)
    if scheduler is None:
        return LocalExecutor(workers, fn)
    return DaskExecutor(scheduler, workers, fn)


def report(tasks: list[Task], results: dict[str, dict], jobs: int, workers: int,
           executor: str, seconds: float) -> dict:
    """The batch's ``--json`` report (without ``warnings``): one entry per task in
    plan order, then the counts."""
    rows = [dict(results[t.id], where=t.where, job=t.job, kind=t.kind, argv=t.argv,
                 frames=t.frames) for t in tasks]
    n = {s: sum(1 for r in rows if r["status"] == s) for s in ("ok", "skipped", "failed")}
    return {"tasks": rows, "jobs": jobs, **n, "workers": workers, "executor": executor,
            "seconds": seconds}


def files_written(tasks: list[Task], results: dict[str, dict]) -> list[str]:
    """One line per job that wrote files, for the summary: ``WHERE: wrote A, B``
    (a run of more than 4 files, like a PNG sequence, as ``FIRST .. LAST (N files)``).
    Chunk frames of an assembled output and private camera files are not listed."""
    lines = []
    for job in sorted({t.job for t in tasks}):
        ts = [t for t in tasks if t.job == job]
        scratch = [os.path.join(t.cwd, t.scratch) for t in ts if t.scratch]
        files: list[str] = []
        for t in ts:
            r = results.get(t.id, {})
            if r.get("status") != "ok":
                continue
            for p in r.get("outputs", []):
                ap = os.path.join(t.cwd, p)
                if any(ap == s or ap.startswith(s + os.sep) for s in scratch):
                    continue
                if p not in files:
                    files.append(p)
        if not files:
            continue
        where = ts[0].where.split(" chunk ")[0].split(" camera")[0]
        shown = ", ".join(files) if len(files) <= 4 else \
            f"{files[0]} .. {files[-1]} ({len(files)} files)"
        lines.append(f"{where}: wrote {shown}")
    return lines
