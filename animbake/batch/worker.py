"""Run one task in a worker process (a local worker or a Dask worker).

Every task of a process runs on one thread, the process's GL thread, so the
headless OpenGL context (made current on the thread that created it) and the
loaded models (:mod:`animbake.modelcache`) serve every later task. Tasks of
one process therefore run one after another, whatever threads the worker has.
"""

from __future__ import annotations

import os
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor

from .. import modelcache as cache
from ..errors import AnimbakeError, UsageError
from ..fsutil import clear_protected
from .plan import Task

_GL_THREAD: ThreadPoolExecutor | None = None
_LOCK = threading.Lock()

#: The batch's main process id, in the environment of the workers it starts.
PARENT_VAR = "ANIMBAKE_BATCH_PARENT"
#: Seconds between two looks at the batch's main process.
WATCH_PERIOD = 0.5
_WATCHING = False


def watch_parent(pid: int | None = None) -> None:
    """Exit this worker process when the batch's main process is gone.

    A worker the main process started (the local pool, a ``LocalCluster``)
    must not outlive it: killed with ``kill -9``, the main process cleans up
    nothing. A daemon thread looks every :data:`WATCH_PERIOD` s whether the
    process ``pid`` (default: ``$ANIMBAKE_BATCH_PARENT``) still lives and is
    still this process's parent, and ends the process at once otherwise (its
    temporary files are removed by the next run over the outputs). Workers
    of a remote cluster, which the batch did not start, are never watched.
    """
    global _WATCHING
    if pid is None:
        try:
            pid = int(os.environ.get(PARENT_VAR, ""))
        except ValueError:
            return
    ppid = os.getppid()
    if _WATCHING or pid <= 0 or ppid != pid:
        return
    _WATCHING = True

    def watch():
        while True:
            time.sleep(WATCH_PERIOD)
            if os.getppid() != ppid or not _alive(pid):
                os._exit(1)

    threading.Thread(target=watch, name="animbake-watch-parent", daemon=True).start()


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def dask_setup(worker=None) -> None:
    """Dask preload hook (``--scheduler local`` starts its workers with this
    module preloaded): watch the batch's main process."""
    watch_parent()


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def run(task: Task, runner) -> dict:
    """Run ``task`` on this process's GL thread; returns its result (see :func:`execute`)."""
    global _GL_THREAD
    with _LOCK:
        if _GL_THREAD is None:
            _GL_THREAD = ThreadPoolExecutor(1, thread_name_prefix="animbake-gl")
    return _GL_THREAD.submit(execute, task, runner).result()


def execute(task: Task, runner) -> dict:
    """Run one task here and now.

    Parameters
    ----------
    task : Task
    runner : callable
        ``runner(command, show) -> dict`` runs a command object of the public
        API in this process (``exit_code``, ``error``, ``warnings``,
        ``stdout``, ``report``: see :func:`animbake.cli.batch.run_command`).

    Returns
    -------
    dict
        ``id``, ``status`` (``ok`` or ``failed``), ``exit_code``, ``error``
        (the ``error:`` line, without the prefix), ``warnings`` (lines),
        ``stdout``, ``report`` (the command's report as data, or None),
        ``seconds``, ``worker`` (``host:pid``) and ``outputs`` (the files that
        exist afterwards), ``models_read`` (model files this worker process has
        read so far, all tasks together).
    """
    cache.enable()
    clear_protected()  # the files a task reads are protected for that task only
    t0 = time.perf_counter()
    old = os.getcwd()
    r = {"exit_code": 0, "error": None, "warnings": [], "stdout": "", "report": None}
    try:
        os.chdir(task.cwd)
    except OSError as e:
        return _result(task, dict(r, exit_code=1, error=(
            f"{task.cwd}: cannot enter the batch's folder ({e.strerror}); shared storage "
            "must have the same path on every worker")), t0)
    try:
        if task.kind == "command":
            r = runner(task.command, task.show)
        else:
            from .assemble import assemble
            try:
                assemble(task.spec, task.inputs, task.scratch)
            except UsageError as e:
                r.update(exit_code=2, error=str(e))
            except AnimbakeError as e:
                r.update(exit_code=1, error=str(e))
            except MemoryError:
                r.update(exit_code=1, error="out of memory")
            except Exception as e:  # a bug: this task fails and says so, the batch goes on
                r.update(exit_code=3, error=f"internal error: {type(e).__name__}: {e} "
                         "(please report)")
    finally:
        os.chdir(old)
    return _result(task, r, t0)


def _result(task: Task, r: dict, t0: float) -> dict:
    code = int(r["exit_code"])
    outputs = [p for p in task.outputs + task.optional
               if os.path.exists(os.path.join(task.cwd, p))]
    return {"id": task.id, "status": "ok" if code == 0 else "failed", "exit_code": code,
            "error": r["error"] if r["error"] or code == 0 else f"exit code {code}",
            "warnings": list(r["warnings"]), "stdout": r["stdout"], "report": r["report"],
            "seconds": time.perf_counter() - t0, "worker": worker_name(), "outputs": outputs,
            # files this worker process has read so far (the rest came from its cache)
            "models_read": cache.stats["reads"]}
