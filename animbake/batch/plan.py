"""Turn batch jobs into tasks: render frame chunks, assembly tasks, resume checks.

Input -> output example (2 workers, default chunking)::

    render fox.glb -o out/fox.gif --fps 24          (49 frames)
    -> t0000  render fox.glb -o out/.fox.gif.1a2b3c4d.frames/f_########.png --fps 24
              --frames 1-9                           (chunk 1/6)
       ...
       t0005  render ... --frames 46-49             (chunk 6/6)
       t0006  assemble out/fox.gif from the 49 PNG frames (after t0000..t0005)

A ``--contact-sheet`` is its own task: the same command line without ``-o``
(the render command picks and tiles the sheet's frames).

A chunk renders the same frames, with the same camera, as the whole render
(the render camera never depends on the chunk), so the frames of a PNG
sequence go straight to their final names and animated/video outputs are
assembled once from lossless PNG frames: the bytes equal those of one
``animbake render`` of the whole job.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
from dataclasses import dataclass, field

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..io.container import source_files
from ..rendering.frames import frame_name, frame_ranges
from ..rendering.job import SHEET_FRAMES, RenderJob, default_output, plan_times, sheet_pick
from ..rendering.output import check_gif_fps, output_kind
from .jobs import Job

#: Options of each known command that name files it writes / reads.
OUTPUTS = {"render": ("output", "contact_sheet", "save_camera"), "bake": ("output", "vertices", "poses", "vat"),
           "curves": ("output",), "info": ()}
INPUTS = ("model", "baked", "load_camera", "source", "target")


@dataclass
class Task:
    """One unit of work for a worker (plain data: it travels to other processes).

    Attributes
    ----------
    id : str
        ``t0000``...; unique in the batch.
    job : int
        Index of the job it belongs to.
    where : str
        The job's origin (``jobs.txt:3``) and the part (``chunk 2/4``), for messages.
    kind : str
        ``command`` (run ``argv`` as ``animbake argv``) or ``assemble``.
    argv : list[str]
        The command line, without ``animbake`` (what a user would type to run the
        task alone; the worker runs ``command``, built from it).
    inputs, outputs : list[str]
        Files read / written; a task whose outputs all exist and are newer than
        every input is skipped (resume).
    frames : int
        Frames it renders (1 for tasks that render none), for progress.
    deps : list[str]
        Tasks that must finish first.
    spec : dict
        What an ``assemble`` task writes (see :mod:`animbake.batch.assemble`).
    cwd : str
        The folder relative paths are resolved against (the client's).
    """

    id: str
    job: int
    where: str
    kind: str
    argv: list = field(default_factory=list)
    inputs: list = field(default_factory=list)
    outputs: list = field(default_factory=list)
    frames: int = 1
    deps: list = field(default_factory=list)
    spec: dict = field(default_factory=dict)
    cwd: str = ""
    skipped: bool = False
    #: outputs that may or may not be written (VAT normals), reported when they exist
    optional: list = field(default_factory=list)
    #: a folder of chunk frames the assembly task removes when done
    scratch: str | None = None
    #: what a worker runs for a ``command`` task: the command's object of the
    #: public API (:mod:`animbake.api`), built from ``argv`` by the batch's main
    #: process; ``argv`` stays the task's command line as a user would type it
    command: object = None
    #: the presentation options of ``argv`` (``as_json``, ``quiet``): what the
    #: task prints on stdout, not what it does
    show: dict = field(default_factory=dict)


def replace_option(argv: list[str], names: tuple[str, ...], value: str | None,
                   flag: bool = False) -> list[str]:
    """``argv`` without any occurrence of the options ``names`` (``-o X``, ``-oX``,
    ``--output X``, ``--output=X``; a ``flag`` takes no value), then ``names[0]
    value`` appended unless ``value`` is None."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        if a == "--":
            out.extend(argv[i:])
            break
        if a in names:
            i += 1 if flag else 2
            continue
        if any(a.startswith(n + "=") for n in names if n.startswith("--")) or any(
                a.startswith(n) and len(a) > len(n) for n in names if len(n) == 2):
            i += 1
            continue
        out.append(a)
        i += 1
    if value is not None:
        out += [names[0], value]
    return out


def _files(params: dict, names) -> list[str]:
    return [params[k] for k in names if isinstance(params.get(k), str) and params[k]]


#: Options of render that set the fitted orbit camera: a chunk that loads the
#: shot's camera file drops them (the file holds their effect). (name, is a flag)
ORBIT_OPTIONS = ((("--yaw",), False), (("--pitch",), False), (("--distance",), False),
                 (("--zoom",), False), (("--margin",), False), (("--turntable",), True),
                 (("--fit",), False))


def command_outputs(command: str, params: dict) -> tuple[list[str], list[str]]:
    """(required, optional) output files of one command from its parsed options."""
    if command == "bake" and not any(params.get(k) for k in OUTPUTS["bake"]) and \
            isinstance(params.get("model"), str):
        # the command's own default, named so that collisions and resume see it
        params["output"] = os.path.basename(os.path.splitext(params["model"])[0]) + \
            "_baked.glb"
    names = OUTPUTS.get(command, ("output",))
    req, opt = [], []
    for k in names:
        p = params.get(k)
        if not isinstance(p, str) or not p:
            continue
        if command == "bake" and k == "vat":
            stem = os.path.splitext(p)[0]
            req += [p, stem + ".json"]
            opt.append(stem + "_normals.png")
        elif command == "bake" and k == "output" and p.lower().endswith(".gltf"):
            req += [p, os.path.splitext(p)[0] + ".bin"]
        else:
            req.append(p)
    return req, opt


def default_chunk(total_frames: int, workers: int) -> int:
    """Frames per chunk: about :data:`defaults.BATCH_TASKS_PER_WORKER` tasks per
    worker, never under :data:`defaults.BATCH_MIN_CHUNK` frames."""
    per = math.ceil(total_frames / max(1, workers * defaults.BATCH_TASKS_PER_WORKER))
    return max(defaults.BATCH_MIN_CHUNK, per)


@dataclass
class _Render:
    nums: list
    times: list
    kind: str
    size: tuple


def _render_plan(params: dict, load_model) -> _Render | None:
    """Frames of a render job, or None when it runs as one task (a still, no -o,
    or a job the command itself will reject: its error is then the task's)."""
    if params.get("time_") is not None:
        return None
    if not params.get("output") and not params.get("contact_sheet"):
        # the command's own default, named explicitly so chunks and resume know it
        params["output"] = default_output(params["model"])
    out = params.get("output")
    if not out:
        return None
    try:
        m = load_model(params["model"])
        times, nums = plan_times(m, RenderJob(
            output=out, contact_sheet=params.get("contact_sheet"), fps=params["fps"],
            animation=params["animation"], start=params.get("start"), end=params.get("end"),
            frames=params.get("frames")))
        kind = output_kind(out, len(nums))
        w, h = (int(x) for x in str(params.get("size", "0x0")).lower().split("x"))
    except UsageError:
        raise  # the job's own options are wrong (--fps inf, --start past the end)
    except (AnimbakeError, ValueError, KeyError):
        return None
    # what the render checks once it knows the output kind, checked before any chunk runs
    if kind == "video" and (w % 2 or h % 2):
        raise UsageError(f"--size {w}x{h}: H.264 needs even width and height")
    if kind == "animated" and out.lower().endswith(".gif"):
        check_gif_fps(params["fps"])
    if kind == "still":
        return None
    return _Render(list(nums), [float(t) for t in times], kind, (w, h))


def plan(jobs: list[Job], parse, load_model, workers: int, chunk: int | None,
         cwd: str | None = None) -> list[Task]:
    """Tasks of the batch, in job order (chunks then their assembly).

    Parameters
    ----------
    jobs : list[Job]
    parse : callable
        ``parse(job) -> dict``: the job's options as the command parses them
        (raises :class:`UsageError` naming the job for a bad command line).
    load_model : callable
        ``load_model(path) -> Model`` (the render frame count needs the model).
    workers : int
        Workers the batch runs on (default chunking aims at all of them busy).
    chunk : int or None
        Frames per render chunk; None picks :func:`default_chunk`.
    """
    cwd = cwd or os.getcwd()
    parsed = [(job, parse(job)) for job in jobs]
    renders = _render_plans(parsed, load_model)
    if chunk is None:
        chunk = default_chunk(sum(len(r.nums) for r in renders.values()), workers)
    tasks: list[Task] = []

    def add(**kw) -> Task:
        t = Task(id=f"t{len(tasks):04d}", cwd=cwd, **kw)
        tasks.append(t)
        return t

    for i, (job, params) in enumerate(parsed):
        inputs = _inputs(params, load_model)
        r = renders.get(i)
        if r is None or len(r.nums) <= chunk:
            _whole_task(add, i, job, params, inputs, r)
        else:
            _chunked_tasks(add, i, job, params, inputs, r, chunk)
    _add_after(tasks, jobs)
    _check_collisions(tasks, jobs)
    _check_inputs(tasks, jobs)
    return tasks


def _render_plans(parsed: list, load_model) -> dict[int, _Render]:
    """The frames of every render job that may be chunked, by job number;
    a job's bad options raise :class:`UsageError` naming the job."""
    renders = {}
    for i, (job, params) in enumerate(parsed):
        if job.command == "render":
            try:
                r = _render_plan(params, load_model)
            except UsageError as e:
                raise UsageError(f"{job.where}: {e}") from None
            if r is not None:
                renders[i] = r
    return renders


def _whole_task(add, i: int, job: Job, params: dict, inputs: list,
                r: _Render | None) -> None:
    """Job ``i`` as one command task (any command; a render of one chunk)."""
    req, opt = command_outputs(job.command, params)
    frames = len(r.nums) if r is not None else 1
    if r is not None and r.kind == "sequence":  # the frames, not the pattern
        req = [frame_name(params["output"], n) for n in r.nums] + req[1:]
    add(job=i, where=job.where, kind="command", argv=job.argv(), inputs=inputs,
        outputs=req, optional=opt, frames=frames)


def _chunked_tasks(add, i: int, job: Job, params: dict, inputs: list, r: _Render,
                   chunk: int) -> None:
    """A render job split into chunks of ``chunk`` frames: its camera task, the
    chunks, its contact sheet, and (but for an image sequence, which the chunks
    write in place) the assembly of the frames into the output."""
    chunks = [r.nums[k:k + chunk] for k in range(0, len(r.nums), chunk)]
    out, sheet = params["output"], params.get("contact_sheet")
    base = replace_option(list(job.argv()), ("-o", "--output"), out)
    base = replace_option(base, ("--contact-sheet",), None)
    base = replace_option(base, ("--frames",), None)
    if r.kind == "sequence":
        pattern, scratch = out, None
    else:
        digest = hashlib.sha1("\0".join(job.argv()).encode()).hexdigest()[:10]
        d, name = os.path.split(out)
        scratch = os.path.join(d, f".{name}.{digest}.frames")
        pattern = os.path.join(scratch, "f_########.png")
        base = replace_option(base, ("-o", "--output"), pattern)
    ids = []
    cam_task, load_cam = _camera_task(add, i, job, params, inputs, out)
    if load_cam:  # every chunk loads the one camera: none refits it
        base = _load_camera(base, load_cam)
    for c, nums in enumerate(chunks, 1):
        argv = base + ["--frames", frame_ranges(nums)]
        outs = [frame_name(pattern, n) for n in nums]
        t = add(job=i, where=f"{job.where} chunk {c}/{len(chunks)}", kind="command",
                argv=argv, inputs=inputs, outputs=outs, frames=len(nums),
                deps=[cam_task.id] if cam_task else [])
        ids.append(t.id)
    if sheet:
        _sheet_task(add, i, job, params, inputs, r, sheet)
    if r.kind == "sequence":
        return
    spec = {"kind": r.kind, "output": out, "fps": params["fps"], "size": r.size,
            "level": params.get("png_compression"),
            "frames": [(n, t, frame_name(pattern, n)) for n, t in zip(r.nums, r.times)]}
    add(job=i, where=f"{job.where} assemble", kind="assemble", inputs=inputs,
        outputs=[out], frames=0, deps=ids, spec=spec, scratch=scratch)


def _sheet_task(add, i: int, job: Job, params: dict, inputs: list, r: _Render,
                sheet: str) -> None:
    """The contact sheet of a chunked render: its own render of the frames it
    shows (the render command picks and tiles them; chunks never see
    ``--contact-sheet``)."""
    argv = replace_option(list(job.argv()), ("-o", "--output"), None)
    argv = replace_option(argv, ("--save-camera",), None)
    if not params.get("frames"):
        # exactly the frames the whole render's sheet shows (picked from the
        # frames of its output: a looping GIF draws its last frame once)
        argv += ["--frames", frame_ranges(sheet_pick(r.nums))]
    # the sheet fits its own camera, as the whole render's sheet does (its
    # bytes equal that sheet's); it is one task, so one fit
    n = len(r.nums) if params.get("frames") else min(SHEET_FRAMES, len(r.nums))
    add(job=i, where=f"{job.where} contact sheet", kind="command", argv=argv,
        inputs=inputs, outputs=[sheet], frames=n)


def _camera_task(add, i: int, job: Job, params: dict, inputs: list, out: str):
    """The camera task of a chunked render: fits the shot's camera once and
    writes it (to ``--save-camera``, or a private file), so every chunk loads
    it instead of fitting again. Returns (task or None, file the chunks load
    or None). None when the job has its own camera (``--camera``,
    ``--load-camera``)."""
    if params.get("camera") is not None or params.get("load_camera"):
        return None, params.get("load_camera")
    cam = params.get("save_camera")
    private = not cam
    if private:
        digest = hashlib.sha1("\0".join(job.argv()).encode()).hexdigest()[:10]
        d, name = os.path.split(out)
        # never a frame pattern (####, %04d) in its name: it names one file
        name = re.sub(r"#+|%0?\d*d", "", name).strip(".") or "shot"
        cam = os.path.join(d, f".{name}.{digest}.camera.json")
    argv = replace_option(list(job.argv()), ("-o", "--output"), None)
    # (--fit frame fits the frames asked for: the camera task keeps --frames)
    drop = (("--contact-sheet",), ("--save-camera",)) + \
        ((("--frames",),) if params.get("fit") != "frame" else ())
    for names in drop:
        argv = replace_option(argv, names, None)
    argv += ["--save-camera", cam, "--camera-only"]
    t = add(job=i, where=f"{job.where} camera", kind="command", argv=argv, inputs=inputs,
            outputs=[cam], frames=0, scratch=cam if private else None)
    t.spec = {"camera": cam}
    return t, cam


def _load_camera(argv: list[str], cam: str) -> list[str]:
    """A chunk's command line that loads ``cam`` (the orbit options are in it)."""
    for names, flag in ORBIT_OPTIONS:
        argv = replace_option(argv, names, None, flag=flag)
    argv = replace_option(argv, ("--save-camera",), None)
    return replace_option(argv, ("--load-camera",), cam)


def _add_after(tasks: list[Task], jobs: list[Job]) -> None:
    """A job with ``after`` waits for every task of those jobs."""
    by_job: dict[int, list[str]] = {}
    for t in tasks:
        by_job.setdefault(t.job, []).append(t.id)
    for t in tasks:
        for a in jobs[t.job].after:
            t.deps = t.deps + [d for d in by_job.get(a, []) if d not in t.deps]


def _key(cwd: str, p: str) -> str:
    """One file however it is named: absolute, symlinked folders resolved."""
    return os.path.normcase(os.path.realpath(os.path.join(cwd, p)))


def _waits_for(jobs: list[Job], j: int, k: int) -> bool:
    """Whether job ``j`` waits (through ``after``, transitively) for job ``k``."""
    seen, stack = set(), list(jobs[j].after)
    while stack:
        a = stack.pop()
        if a == k:
            return True
        if a not in seen:
            seen.add(a)
            stack.extend(jobs[a].after)
    return False


def _check_inputs(tasks: list[Task], jobs: list[Job]) -> None:
    """Refuse a job that reads what another job writes, unless it waits for it."""
    writes: dict[str, tuple[int, str]] = {}
    for t in tasks:
        for p in t.outputs + t.optional:
            writes.setdefault(_key(t.cwd, p), (t.job, p))
    for t in tasks:
        for p in t.inputs:
            w = writes.get(_key(t.cwd, p))
            if w is not None and w[0] != t.job and not _waits_for(jobs, t.job, w[0]):
                raise UsageError(f"{jobs[t.job].where} reads {p}, which {jobs[w[0]].where} "
                                 "writes; in a JSON or YAML jobs file give the reading job "
                                 f"after: {_number(jobs, w[0])}, or run them as two batches")


def _number(jobs: list[Job], k: int) -> int:
    return k + 1


def _inputs(params: dict, load_model) -> list[str]:
    files = _files(params, INPUTS)
    if params.get("model"):
        try:
            files += [f for f in source_files(load_model(params["model"])) if f not in files]
        except (AnimbakeError, UsageError, OSError):
            pass  # the command reports the broken model when it runs
    return files


def _check_collisions(tasks: list[Task], jobs: list[Job]) -> None:
    seen: dict[str, Task] = {}
    for t in tasks:
        for p in t.outputs + t.optional:
            key = _key(t.cwd, p)
            o = seen.get(key)
            if o is not None and o.job != t.job:
                raise UsageError(f"{jobs[o.job].where} and {jobs[t.job].where} both write {p}")
            seen[key] = t


def _mtime(p: str) -> int | None:
    try:
        return os.stat(p).st_mtime_ns
    except OSError:
        return None


def up_to_date(task: Task) -> bool:
    """All outputs exist and each is newer than every input (a task without
    outputs never is)."""
    if not task.outputs:
        return False
    outs = [_mtime(os.path.join(task.cwd, p)) for p in task.outputs]
    if any(m is None for m in outs):
        return False
    ins = [m for m in (_mtime(os.path.join(task.cwd, p)) for p in task.inputs) if m is not None]
    return not ins or min(outs) > max(ins)


def mark_skipped(tasks: list[Task]) -> None:
    """Resume: mark finished tasks. An assembled output that is up to date skips
    its chunks too; otherwise each chunk is judged by its own frames."""
    by_id = {t.id: t for t in tasks}
    for t in tasks:
        if t.kind == "assemble" and up_to_date(t):
            t.skipped = True
            for d in t.deps:
                by_id[d].skipped = True
    for t in tasks:
        if not t.skipped and t.kind == "command" and "camera" not in t.spec and up_to_date(t):
            t.skipped = True
    for t in tasks:  # a camera task is needed while one task that loads it runs
        if "camera" in t.spec and not t.skipped:
            users = [u for u in tasks if t.id in u.deps]
            t.skipped = bool(users) and all(u.skipped for u in users)
