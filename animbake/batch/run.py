"""Run batch tasks on local worker processes or a Dask cluster.

The local executor is the standard library's process pool; the cluster one
is Dask distributed (``animbake[dask]``), which also reschedules the tasks of
a worker that dies. Either way a task runs in a long-lived worker process
that keeps its GL context and models (:mod:`animbake.batch.worker`).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import time
import uuid
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor
from concurrent.futures import wait as _wait
from concurrent.futures.process import BrokenProcessPool

from .. import defaults
from ..errors import AnimbakeError, UsageError
from .assemble import remove_stale_parts
from .plan import Task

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


def _init_local():
    from . import cache
    cache.enable()


class LocalExecutor:
    """``workers`` spawned processes (``concurrent.futures``); a pool broken by a
    dead worker is replaced and the lost tasks are run again."""

    name = "local"

    def __init__(self, workers: int, fn):
        self.workers, self.fn = workers, fn
        # spawned workers inherit the environment: set it for the pool's lifetime
        self._env = worker_env(workers)
        os.environ.update(self._env)
        self._pool = self._new()

    def _new(self):
        return ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("spawn"),
                                   initializer=_init_local)

    def submit(self, task: Task):
        try:
            return self._pool.submit(self.fn, task)
        except BrokenProcessPool:
            self._pool.shutdown(wait=False, cancel_futures=True)
            self._pool = self._new()
            return self._pool.submit(self.fn, task)

    def wait(self, futures):
        return _wait(futures, return_when=FIRST_COMPLETED).done

    def result(self, future) -> dict:
        try:
            return future.result()
        except BrokenProcessPool:
            raise WorkerLost("a worker process died") from None

    def close(self):
        try:
            self._pool.shutdown(wait=True, cancel_futures=True)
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
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1,
                                            processes=True, dashboard_address=None,
                                            silence_logs=logging.ERROR,
                                            env=worker_env(workers))
                self.client = Client(self.cluster)
            else:
                self.client = Client(address, timeout=defaults.BATCH_CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as e:
            self.close()
            raise AnimbakeError(f"--scheduler {address}: cannot connect ({e})") from None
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
        if self.cluster is not None:
            self.cluster.close()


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
                    finish(t, _failed(t, f"not assembled: {bad} failed"))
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
        # a worker killed mid-write leaves its temporary file: never a finished-looking one
        outs = [os.path.join(t.cwd, p) for t in tasks for p in t.outputs + t.optional]
        remove_stale_parts(outs)
    return results


def make_executor(scheduler: str | None, workers: int, fn):
    if scheduler is None:
        return LocalExecutor(workers, fn)
    if scheduler != "local" and "://" not in scheduler:
        raise UsageError(f"--scheduler {scheduler}: use tcp://HOST:PORT or local")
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
