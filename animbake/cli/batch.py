"""``animbake batch JOBS`` / ``animbake batch --each GLOB -- COMMAND ...``."""

from __future__ import annotations

import importlib
import json
import os
import sys
import time
import warnings

import click

from ..diagnostics import Diagnostics
from ..errors import AnimbakeError, UsageError
from .options import diagnostics, json_opt, note, quiet_opt, set_quiet, warn


def run_task(task) -> dict:
    """The function every worker runs (picklable by reference for both executors)."""
    from ..batch.worker import run
    return run(task, run_command)


def command_for(argv: list[str]):
    """(command object of the public API, presentation options) of one task's
    command line, parsed by the command's own options: what the worker runs."""
    from ..api.bake import BakeCommand
    from ..api.inspect import CurvesCommand, InfoCommand
    from ..api.render import RenderCommand
    from ..api.retarget import RetargetCommand
    from ..api.attach import AttachCommand
    from . import cli
    from .options import PRESENTATION, command_of
    classes = {"bake": BakeCommand, "render": RenderCommand, "retarget": RetargetCommand,
               "attach": AttachCommand, "curves": CurvesCommand, "info": InfoCommand}
    name = argv[0]
    ctx = cli.get_command(None, name).make_context(name, list(argv[1:]))
    params = dict(ctx.params)
    extra = {}
    if name == "render":  # as the command says it: only when -a was not given
        extra["animation_note"] = ctx.get_parameter_source("animation") == \
            click.core.ParameterSource.DEFAULT
    show = {k: params[k] for k in PRESENTATION if k in params}
    return command_of(classes[name], params, **extra), show


def run_command(command, show: dict) -> dict:
    """Run one command object in this process, as the command line would (its
    messages name the options), and return what happened as data.

    Returns
    -------
    dict
        ``exit_code`` (0, 1 bad input, 2 usage, 3 a bug), ``error`` (the
        message, or None), ``warnings`` (``warning: ...``/``note: ...`` lines),
        ``report`` (the command's report: a dict, or None when it failed) and
        ``stdout`` (what the command prints there: ``--json`` reports, ``info``).
    """
    from ..api.context import collected, command_line
    from ..api.inspect import InfoCommand
    from ..errors import AnimbakeNote, AnimbakeWarning
    t0 = time.perf_counter()
    code, error, value = 0, None, None
    with command_line(), collected() as said, warnings.catch_warnings():
        warnings.simplefilter("ignore", AnimbakeWarning)  # collected: the batch says them
        try:
            value = command.run()
        except UsageError as e:
            code, error = 2, str(e)
        except AnimbakeError as e:
            code, error = 1, str(e)
        except MemoryError:
            code, error = 1, "out of memory"
        except Exception as e:  # a bug: this task fails and says so, the batch goes on
            code, error = 3, f"internal error: {type(e).__name__}: {e} (please report)"
    # grouped once per kind with a count, as the command prints them when run alone
    lines: list[str] = []
    grouped = Diagnostics(sink=lines.append)
    for w in said:
        (grouped.note if isinstance(w, AnimbakeNote) else grouped.warn)(str(w), w.kind)
    grouped.flush()
    report = None if code else _report(value)
    out = ""
    if code == 0 and show.get("as_json"):
        if isinstance(command, InfoCommand):
            from .info import dumps, with_machine
            out = dumps(with_machine(report)) + "\n"
        else:
            doc = dict(report, seconds=time.perf_counter() - t0, warnings=lines)
            out = json.dumps(doc, indent=2) + "\n"
    elif code == 0 and isinstance(command, InfoCommand) and not show.get("quiet"):
        from ..description import format_text
        out = format_text(report, None) + "\n"
    return {"exit_code": code, "error": error, "warnings": lines, "report": report,
            "stdout": out}


def _report(value) -> dict:
    """A command's result as plain data (what ``--json`` prints)."""
    if isinstance(value, dict):
        return value
    if isinstance(value, int):  # curves: the channels plotted
        return {"channels": value}
    cam = getattr(value, "camera", None)  # render
    return {"files": list(value.files), "frames": value.frames, "samples": value.samples,
            "camera": cam.to_json() if cam is not None else None}


def parse_job(job) -> dict:
    """A job's options as its command parses them; a bad line is a usage error naming it."""
    from . import cli
    cmd = cli.get_command(None, job.command)
    if cmd is None:
        names = [c for c in cli.list_commands(None) if c != "batch"]
        raise UsageError(f"{job.where}: unknown command {job.command!r} "
                         f"(one of {', '.join(names)})")
    try:
        ctx = cmd.make_context(job.command, list(job.args))
    except click.exceptions.Exit:
        raise UsageError(f"{job.where}: --help/--version are not jobs") from None
    except click.UsageError as e:
        raise UsageError(f"{job.where}: {e.format_message()}") from None
    return dict(ctx.params)


#: batch's own options that may follow the command of ``--each GLOB -- COMMAND
#: ARGS...`` (taken by batch when the command has no option of that name).
BATCH_OPTIONS = {"--workers": True, "--chunk": True, "--scheduler": True, "--force": False,
                 "--each-animation": False, "--json": False, "--quiet": False, "-q": False}


def _command_options(name: str) -> set[str]:
    from . import cli
    cmd = cli.get_command(None, name)
    if cmd is None:
        return set()
    return {o for p in cmd.params for o in getattr(p, "opts", []) + getattr(p, "secondary_opts", [])}


#: The API command of each job command whose ``check()`` validates every option
#: that needs no model (module, class).
CHECKED = {"render": ("..api.render", "RenderCommand"), "bake": ("..api.bake", "BakeCommand")}


def check_job(job) -> dict:
    """A job checked with its command's own option rules, as if it ran alone,
    without running it; returns its parsed options.

    The job's command object (:mod:`animbake.api`) is built from its parsed
    options and checked (``check()``: every value that needs no model); the
    command also runs in :func:`animbake.modelcache.checking_only` mode, so
    every check it makes before it reads the model applies too (and creates
    no folder). An error names the job.
    """
    from .. import fsutil, modelcache
    from . import cli
    from .options import command_of
    params = parse_job(job)
    cmd = cli.get_command(None, job.command)
    diag = diagnostics()
    quiet = diag.quiet
    token = fsutil.CREATE_FOLDERS.set(False)
    try:
        if job.command in CHECKED:
            mod, name = CHECKED[job.command]
            cls = getattr(importlib.import_module(mod, __package__), name)
            command_of(cls, dict(params)).check()
        with modelcache.checking_only():
            ctx = cmd.make_context(job.command, list(job.args))
            with ctx:
                try:
                    cmd.invoke(ctx)
                except modelcache.ChecksPassed:
                    pass
    except click.UsageError as e:
        raise UsageError(f"{job.where}: {e.format_message()}") from None
    except UsageError as e:
        raise UsageError(f"{job.where}: {e}") from None
    except AnimbakeError as e:
        raise AnimbakeError(f"{job.where}: {e}") from None
    finally:
        fsutil.CREATE_FOLDERS.reset(token)
        diag.quiet = quiet
    return params


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _late_int(name: str, v: str, given):
    if given is not None:
        _twice(name)
    return int(v)


def _twice(name: str):
    raise UsageError(f"{name}: given twice (before and after the command)")


def _animations(path: str) -> list[str]:
    from ..modelcache import load
    return [c.name for c in load(path).clips]


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.argument("args", nargs=-1, type=click.UNPROCESSED, metavar="JOBS | -- COMMAND ARGS...")
@click.option("--each", "each", metavar="GLOB",
              help="One job per matching file (** recurses): the command after -- with "
                   "{model}, {stem}, {dir} (and {anim}, {anim_index}) filled in.")
@click.option("--each-animation", is_flag=True,
              help="With --each: one job per animation of each file ({anim} in the names).")
@click.option("--chunk", type=int, default=None, metavar="N",
              help="Frames per render chunk [default: enough chunks to keep every worker "
                   "busy].")
@click.option("--workers", type=int, default=None, metavar="N",
              help="Local worker processes [default: the CPU count].")
@click.option("--scheduler", default=None, metavar="tcp://HOST:PORT|local",
              help="Run on a Dask distributed cluster (animbake[dask]); 'local' starts a "
                   "LocalCluster of --workers processes.")
@click.option("--force", is_flag=True, help="Run tasks whose outputs are already up to date.")
@json_opt
@quiet_opt
def batch(args, each, each_animation, chunk, workers, scheduler, force, as_json, quiet):
    """Run many animbake commands in parallel: a JOBS file (one command line per
    line, or a JSON/YAML list of {command, args}), or a template over files."""
    from .. import modelcache as cache
    from ..batch.jobs import expand_template, read_jobs
    from ..batch.plan import mark_skipped, plan
    from ..batch.run import make_executor, report
    from ..fsutil import check_cwd

    check_cwd()
    o = dict(each_animation=each_animation, chunk=chunk, workers=workers,
             scheduler=scheduler, force=force, as_json=as_json, quiet=quiet)
    if each and args:
        args = _late_options(tuple(args), o)
    _check_options(each, o)
    set_quiet(o["quiet"] or o["as_json"])
    t0 = time.perf_counter()
    cache.enable()
    if each:
        jobs = expand_template(each, tuple(args), o["each_animation"], _animations)
    else:
        if len(args) != 1:
            raise UsageError("give one JOBS file, or --each GLOB -- COMMAND ARGS...")
        jobs = read_jobs(args[0])
    for job in jobs:  # every job is checked, with its command's own rules, before any runs
        check_job(job)
    executor = make_executor(o["scheduler"], o["workers"] or _cpus(), run_task)
    try:
        tasks = plan(jobs, parse_job, cache.load, executor.workers, o["chunk"])
        for t in tasks:  # what the workers run: the API's command objects, not argv
            if t.kind == "command":
                t.command, t.show = command_for(t.argv)
        if not o["force"]:
            mark_skipped(tasks)
        results = _run(tasks, executor, talk=not o["quiet"] and not o["as_json"])
        where = getattr(executor, "name", "local")
        nw = executor.workers
    finally:
        executor.close()
    for t in tasks:
        for w in results[t.id]["warnings"]:
            level, _, msg = w.partition(": ")
            (note if level == "note" else warn)(f"{t.where}: {msg}")
    rep = report(tasks, results, len(jobs), nw, where, time.perf_counter() - t0)
    _say_results(tasks, results, rep, len(jobs), f"{nw} {where}", o)


def _late_options(args: tuple, o: dict) -> tuple:
    """batch's own options after the command (``--each G -- render {model} ...
    --workers 2``), taken into ``o`` when the command has no option of that
    name; returns the command's arguments without them."""
    from ..batch.jobs import take_batch_options
    args, late = take_batch_options(args, _command_options(args[0]), BATCH_OPTIONS)
    for name, v in late.items():
        key = name.lstrip("-").replace("-", "_")
        try:
            if name in ("--workers", "--chunk"):
                o[key] = _late_int(name, v, o[key])
            elif name == "--scheduler":
                o[key] = v if o[key] is None else _twice(name)
            elif name in ("--json", "-q", "--quiet"):
                o["as_json" if name == "--json" else "quiet"] = True
            else:  # --force, --each-animation
                o[key] = True
        except ValueError:
            raise UsageError(f"{name} {v!r}: not an integer") from None
    return args


def _check_options(each, o: dict) -> None:
    """batch's own options, checked before any job is read."""
    from ..batch.run import check_address
    from ..capacity import check_workers
    if o["workers"] is not None and o["workers"] < 1:
        raise UsageError(f"--workers {o['workers']}: must be >= 1")
    if o["chunk"] is not None and o["chunk"] < 1:
        raise UsageError(f"--chunk {o['chunk']}: must be >= 1")
    if o["workers"] is not None and o["scheduler"] not in (None, "local"):
        raise UsageError("--workers applies to local workers and --scheduler local; a "
                         "cluster has its own")
    if o["each_animation"] and not each:
        raise UsageError("--each-animation needs --each")
    if o["scheduler"] not in (None, "local"):
        check_address(o["scheduler"])
    else:
        check_workers(o["workers"] or _cpus())


def _run(tasks, executor, talk: bool) -> dict:
    """Run the tasks, with a progress bar on a terminal."""
    from ..batch.run import run_tasks
    if not (talk and sys.stderr.isatty()):
        return run_tasks(tasks, executor)
    total = sum(max(1, t.frames) for t in tasks)
    count = {"tasks": 0, "frames": 0}
    frames_all = sum(t.frames for t in tasks)

    def status(_=None):
        return f"{count['tasks']}/{len(tasks)} tasks, {count['frames']}/{frames_all} frames"

    with click.progressbar(length=total, label="batch", file=sys.stderr,
                           item_show_func=status, show_pos=False) as bar:
        def done(t, r):
            count["tasks"] += 1
            count["frames"] += t.frames
            bar.update(max(1, t.frames), t)
        return run_tasks(tasks, executor, done)


def _say_results(tasks, results: dict, rep: dict, njobs: int, workers: str, o: dict) -> None:
    """The report (``--json``), the commands' stdout in job order, the summary
    with the files written, and one ``error:`` line per failed task."""
    from ..batch.run import files_written
    from ..text import printable
    if o["as_json"]:
        click.echo(json.dumps(dict(rep, warnings=diagnostics().as_list()), indent=2))
    else:
        # what the commands print on stdout (info, --json reports), in job order
        for t in tasks:
            if results[t.id]["stdout"]:
                click.echo(results[t.id]["stdout"], nl=False)
    if not o["quiet"] and not o["as_json"]:
        click.echo(f"batch: {njobs} job(s), {len(tasks)} task(s): {rep['ok']} done, "
                   f"{rep['skipped']} skipped, {rep['failed']} failed in {rep['seconds']:.1f} s "
                   f"on {workers} worker(s)", err=True)
        for line in files_written(tasks, results):
            click.echo(f"  {printable(line)}", err=True)
    failed = [t for t in tasks if results[t.id]["status"] == "failed"]
    if failed:
        if not o["as_json"]:
            for t in failed:
                click.echo(f"error: {printable(t.where)}: {printable(results[t.id]['error'])}",
                           err=True)
        raise AnimbakeError(f"{len(failed)} of {len(tasks)} task(s) failed")
