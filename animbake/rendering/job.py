"""``animbake render``: evaluate, draw every requested frame, write outputs.

Input -> output example::

    Fox.glb -a Run --fps 24 -o run.gif --contact-sheet run.png
    -> run.gif  (28 frames at 24 fps, 512x512)
       run.png  (12 frames tiled, numbered and timed)

As a library (a render farm's worker renders one chunk per call; the GL
context is made once per process and reused)::

    job = RenderJob(output="f/walk_####.png", animation="Walk", frames="1-50")
    shot, bounds = shot_camera(model, job)      # once per shot, or --load-camera
    run(model, job, shot=(shot, bounds))        # byte-identical to the full render
"""

from __future__ import annotations

import json
import math
import os
import re
from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..anim.properties import sample_clip_properties
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation, clip_range, frame_times
from ..fsutil import read_side_file
from ..model import Model
from ..sidefiles import parse_json
from .camera import ShotCamera
from .frames import is_pattern, parse_frames
from .fit import add_clip_vertices
from .muxers import check_gif_fps
from .options import RenderOptions, fit_accumulator, fit_camera
from .output import (ANIMATED, AnimatedWriter, EncodePool, SequenceWriter, VideoWriter, contact_sheet,
                     gif_delay_note, output_kind, write_bytes, encode_png)

NAMED_COLORS = {"black": (0, 0, 0), "white": (1, 1, 1), "gray": (0.5, 0.5, 0.5),
                "grey": (0.5, 0.5, 0.5), "dark": (0.16, 0.17, 0.19),
                "green": (0, 1, 0), "blue": (0, 0, 1), "red": (1, 0, 0)}

#: Frames a contact sheet shows when no --frames are given.
SHEET_FRAMES = 12

#: ``--fit`` choices (the first is the default).
FITS = ("clip", "frame")


def parse_color(spec: str) -> tuple[float, float, float, float]:
    """``transparent``, a name, ``#rgb``, ``#rrggbb[aa]`` or ``r,g,b[,a]`` (0-1 or 0-255)."""
    s = spec.strip().lower()
    if s == "transparent":
        return (0.0, 0.0, 0.0, 0.0)
    if s in NAMED_COLORS:
        return (*NAMED_COLORS[s], 1.0)
    m = re.fullmatch(r"#?([0-9a-f]{3}|[0-9a-f]{6}|[0-9a-f]{8})", s)
    if m:
        h = m.group(1)
        if len(h) == 3:
            h = "".join(c * 2 for c in h)
        v = [int(h[i:i + 2], 16) / 255 for i in range(0, len(h), 2)]
        return tuple(v + [1.0] * (4 - len(v)))
    parts = s.split(",")
    try:
        v = [float(p) for p in parts]
    except ValueError:
        v = []
    if len(v) in (3, 4) and all(math.isfinite(x) and x >= 0 for x in v):
        if max(v) > 1:
            v = [x / 255 for x in v]
        if max(v) <= 1:
            return tuple(v + [1.0] * (4 - len(v)))
    raise UsageError(f"--background {spec!r}: use a name, #rrggbb, r,g,b or transparent")


@dataclass
class RenderJob:
    """What to render and where (defaults shared with the CLI)."""

    output: str | None = None
    contact_sheet: str | None = None
    fps: float = defaults.FPS
    animation: str = defaults.ANIMATION
    start: float | None = None
    end: float | None = None
    frames: str | None = None
    time: float | None = None
    options: RenderOptions = field(default_factory=RenderOptions)
    #: write the camera used as JSON / use a camera saved that way
    save_camera: str | None = None
    load_camera: str | None = None
    #: PNG zlib level 0-9 (frames, stills, sequences, APNG, the sheet)
    png_compression: int = defaults.PNG_COMPRESSION
    #: writer threads encoding frames while the next ones render (0: inline)
    threads: int = defaults.ENCODE_THREADS
    #: what the automatic camera frames: "clip" (the whole selected clip, so
    #: every chunk of a shot gets the same camera) or "frame" (only the
    #: frames rendered: thumbnails, posters)
    fit: str = "clip"


@dataclass
class RenderResult:
    files: list
    frames: int
    #: MSAA samples actually used
    samples: int = 0
    #: the camera of the shot (None with --camera: the file's camera)
    camera: ShotCamera | None = None
    #: warnings and notes raised while rendering (also raised through :mod:`warnings`)
    warnings: list = field(default_factory=list)
    #: how the samples were taken: "msaa", "supersample" or "none"
    antialias: str = "none"


def default_output(model_path: str) -> str:
    """``<stem>_frames/<stem>_####.png`` in the current folder (never beside the input)."""
    stem = os.path.splitext(os.path.basename(model_path))[0] or "render"
    return os.path.join(f"{stem}_frames", f"{stem}_####.png")


def _finite(name: str, v, lo=None, hi=None, lo_open=False, what="a number") -> None:
    if v is None:
        return
    ok = isinstance(v, (int, float)) and math.isfinite(v)
    if ok and lo is not None:
        ok = v > lo if lo_open else v >= lo
    if ok and hi is not None:
        ok = v <= hi
    if not ok:
        rng = ""
        if lo is not None or hi is not None:
            left = "(" if lo_open else "["
            rng = f" in {left}{'-inf' if lo is None else f'{lo:g}'}, " \
                  f"{'inf' if hi is None else f'{hi:g}'}]"
        raise UsageError(f"{name} {v!r}: must be {what}{rng}")


def check_job(job: RenderJob) -> None:
    """Refuse out-of-range and contradicting options (:class:`UsageError`, exit 2).

    Every float option must be finite and in range; an option that the
    rest of the command makes meaningless is an error, never ignored.
    """
    o = job.options
    if not (1 <= o.width <= 16384 and 1 <= o.height <= 16384):
        raise UsageError(f"--size {o.width}x{o.height}: each side must be 1..16384")
    _finite("--fps", job.fps, 0, defaults.MAX_FPS, lo_open=True)
    _finite("--time", job.time, what="a finite time in seconds")
    _finite("--start", job.start, what="a finite time in seconds")
    _finite("--end", job.end, what="a finite time in seconds")
    _finite("--yaw", o.yaw, -36000, 36000, what="an angle in degrees")
    _finite("--pitch", o.pitch, -90, 90, what="an angle in degrees")
    _finite("--distance", o.distance, 0, 1e12, lo_open=True)
    _finite("--zoom", o.zoom, 0, 1000, lo_open=True)
    _finite("--margin", o.margin, 0, 0.45, what="a fraction of the frame")
    if not (isinstance(job.png_compression, int) and 0 <= job.png_compression <= 9):
        raise UsageError(f"--png-compression {job.png_compression}: must be an integer 0-9")
    if job.fit not in FITS:
        raise UsageError(f"--fit {job.fit}: choose {' or '.join(FITS)}")
    if job.fit == "frame" and (o.camera is not None or job.load_camera is not None):
        given = "--camera" if o.camera is not None else "--load-camera"
        raise UsageError(f"--fit frame fits the automatic camera: {given} cannot be combined "
                         "with it")
    if job.time is not None and job.frames is not None:
        raise UsageError("--time and --frames cannot be combined")
    if job.time is not None and (job.start is not None or job.end is not None):
        raise UsageError("--time renders one still: --start/--end cannot be combined with it")
    orbit = [n for n, v in (("--yaw", o.yaw), ("--pitch", o.pitch), ("--distance", o.distance),
                            ("--zoom", o.zoom), ("--margin", o.margin)) if v is not None]
    if o.turntable:
        orbit.append("--turntable")
    if o.camera is not None and orbit:
        raise UsageError(f"--camera {o.camera} looks through the file's camera: "
                         f"{', '.join(orbit)} cannot be combined with it")
    if job.load_camera is not None and (orbit or o.camera is not None):
        given = orbit + (["--camera"] if o.camera is not None else [])
        raise UsageError(f"--load-camera uses the saved camera as is: {', '.join(given)} "
                         "cannot be combined with it")
    if job.save_camera is not None and o.camera is not None:
        raise UsageError("--save-camera saves the orbit camera; with --camera the file's "
                         "camera is used (nothing to save)")
    if o.distance is not None and o.zoom is not None:
        raise UsageError("--distance sets the eye distance: --zoom cannot be combined with it")
    if o.turntable and job.time is not None:
        raise UsageError("--turntable orbits over the frames: with --time (one still) use "
                         "--yaw for the angle")
    if o.background[3] < 1.0 and job.output and job.output.lower().endswith(".mp4"):
        raise UsageError("--background transparent: H.264 .mp4 has no alpha; use .webp, "
                         ".apng, .gif or a PNG sequence, or an opaque --background")
    for opt, path in (("--contact-sheet", job.contact_sheet), ("--save-camera", job.save_camera)):
        if path is not None and is_pattern(path):
            raise UsageError(f"{opt} {path}: one file; a frame-number pattern (#### or %d) "
                             "only names PNG sequences (-o)")
    if job.contact_sheet is not None and not job.contact_sheet.lower().endswith(".png"):
        raise UsageError(f"--contact-sheet {job.contact_sheet}: the sheet is a .png")
    if job.save_camera is not None and not job.save_camera.lower().endswith(".json"):
        raise UsageError(f"--save-camera {job.save_camera}: the camera file is a .json")


def shot_range(model: Model, job: RenderJob) -> tuple[float, float]:
    """The clip range the shot's camera is made from: the whole selected clip.

    Never depends on --frames, --time or --start/--end, except for a still
    model (no animation, or one of zero length), whose range is the one
    asked for (a turntable of a still model orbits over --start..--end).
    """
    s0, e0 = clip_range(model, job.animation)
    if e0 > s0:
        return s0, e0
    s = s0 if job.start is None else job.start
    e = s if job.end is None else job.end
    return s, max(e, s)


def plan_times(model: Model, job: RenderJob) -> tuple[np.ndarray, list[int]]:
    """Times and frame numbers to render (``--time``, ``--start``/``--end`` checked)."""
    check_job(job)
    s0, e0 = clip_range(model, job.animation)
    animated = e0 > s0
    slack = defaults.CLIP_END_SLACK
    what = f"the selected animation runs {s0:g}-{e0:g} s"
    if job.time is not None:
        if animated and not (s0 - slack <= job.time <= e0 + slack):
            raise UsageError(f"--time {job.time:g}: outside the clip ({what})")
        return np.array([job.time], np.float64), [1]
    grid = _grid(model, job)
    if job.frames is not None:
        nums = parse_frames(job.frames, grid.size)
    elif job.output is None and job.contact_sheet is not None:
        nums = sheet_pick(list(range(1, grid.size + 1)))
    else:
        nums = list(range(1, grid.size + 1))
        if loop_repeats_first_frame(model, job, grid):
            nums = nums[:-1]
    return grid[np.asarray(nums) - 1], nums


def _grid(model: Model, job: RenderJob) -> np.ndarray:
    """(F,) float64 frame grid of --start..--end (checked against the clip) at --fps."""
    s0, e0 = clip_range(model, job.animation)
    slack = defaults.CLIP_END_SLACK
    what = f"the selected animation runs {s0:g}-{e0:g} s"
    start = s0 if job.start is None else job.start
    end = e0 if job.end is None else job.end
    if e0 > s0:
        if not (s0 - slack <= start <= e0 + slack):
            raise UsageError(f"--start {start:g}: outside the clip ({what})")
        if end > e0 + slack:
            raise UsageError(f"--end {end:g}: past the clip's end ({what})")
    return frame_times(start, end, job.fps)


def loop_repeats_first_frame(model: Model, job: RenderJob, grid: np.ndarray) -> bool:
    """True when a looping output's last frame would repeat its first.

    GIF, WebP and APNG play in a loop: when the frames run over the whole
    clip (no --frames, --time or --turntable) and the pose at the clip's end
    equals the pose at its start (every world matrix, morph weight and
    animated property within ``defaults.LOOP_POSE_TOLERANCE``, matrices
    relative to the scene's size), the last
    frame is the first one again, shown twice in a row at every loop; the
    plan leaves it out. ``grid`` is the (F,) float64 frame grid.
    """
    if job.frames is not None or job.time is not None or job.options.turntable or \
            job.output is None or os.path.splitext(job.output)[1].lower() not in ANIMATED:
        return False
    s0, e0 = clip_range(model, job.animation)
    slack = defaults.CLIP_END_SLACK
    if grid.size < 3 or not (e0 > s0 and abs(grid[0] - s0) <= slack and
                             abs(grid[-1] - e0) <= slack):
        return False
    ev = Evaluation.create(model, job.animation, np.array([grid[0], grid[-1]]))
    w = ev.world
    tol = defaults.LOOP_POSE_TOLERANCE * max(1.0, float(np.abs(w[..., :3, 3]).max()))
    if not np.allclose(w[0], w[1], rtol=0, atol=tol):
        return False
    if not all(np.allclose(wt[0], wt[1], rtol=0, atol=defaults.LOOP_POSE_TOLERANCE)
               for wt in ev.pose.weights.values()):
        return False
    # KHR_animation_pointer: animated materials, cameras and lights must loop too
    props = sample_clip_properties(ev.clip, ev.times)
    return all(np.allclose(v[0], v[1], rtol=defaults.LOOP_POSE_TOLERANCE,
                           atol=defaults.LOOP_POSE_TOLERANCE) for v in props.values())


def loop_note(job: RenderJob, frames: int) -> str:
    """What the report says when :func:`loop_repeats_first_frame` left a frame out."""
    return (f"-o {job.output}: the clip ends in the pose it starts with, so its last frame "
            f"(the first again) is left out and the loop plays seamlessly: {frames} frames")


def sheet_pick(nums: list[int]) -> list[int]:
    """``SHEET_FRAMES`` frame numbers spread evenly over ``nums`` (all when fewer)."""
    if len(nums) <= SHEET_FRAMES:
        return list(nums)
    idx = np.round(np.linspace(0, len(nums) - 1, SHEET_FRAMES)).astype(int)
    return [nums[i] for i in sorted(set(idx.tolist()))]


def camera_times(model: Model, job: RenderJob) -> np.ndarray:
    """(S,) float64 times the automatic camera is fitted at.

    ``--fit clip`` (the default): the whole clip at 60 Hz, never depending on
    --fps, --frames, --time or --start/--end. ``--fit frame``: the times of
    the frames rendered. Capped at ``defaults.CAMERA_MAX_SAMPLES`` (and
    ``CAMERA_MAX_POINTS`` vertex positions, ``CAMERA_MAX_POINTS_TURNTABLE``
    for a turntable), evenly spread, for long clips or big meshes.
    """
    if job.fit == "frame":
        grid = np.unique(plan_times(model, job)[0])
        s, e = float(grid[0]), float(grid[-1])
    else:
        s, e = shot_range(model, job)
        grid = frame_times(s, e, defaults.CAMERA_SAMPLE_FPS)
    nverts = sum(p.vertex_count for i in model.instances() for p in model.meshes[i.mesh].primitives)
    budget = defaults.CAMERA_MAX_POINTS_TURNTABLE if job.options.turntable else \
        defaults.CAMERA_MAX_POINTS
    cap = min(defaults.CAMERA_MAX_SAMPLES, max(2, budget // max(nverts, 1)))
    if grid.size > cap:
        grid = grid[np.unique(np.round(np.linspace(0, grid.size - 1, cap)).astype(int))] \
            if job.fit == "frame" else np.linspace(s, e, cap)
    return grid


def shot_camera(model: Model, job: RenderJob, warn=None
                ) -> tuple[ShotCamera | None, tuple[np.ndarray, np.ndarray]]:
    """The camera of the shot and the clip's world bounds ((3,), (3,) float64).

    Computed from the model and the whole selected clip (never from the
    frames asked for), or read from ``--load-camera``. The camera is None
    with ``--camera`` (the file's camera, placed per frame). ``--fit frame``
    fits the frames asked for instead (:func:`camera_times`).
    """
    o = job.options
    need_fit = o.camera is None and job.load_camera is None
    acc = fit_accumulator(o)
    if need_fit or o.grid:
        add_clip_vertices(acc, lambda t: Evaluation.create(model, job.animation, t),
                          camera_times(model, job))
    bounds = acc.bounds()
    if o.camera is not None:
        return None, bounds
    if job.load_camera is not None:
        return load_camera(job.load_camera, (o.width, o.height), warn), bounds
    s, e = shot_range(model, job)
    frames = frame_times(s, e, job.fps).size
    return fit_camera(acc, o, s, frames / job.fps), bounds


def load_camera(path: str, size: tuple[int, int], warn=None) -> ShotCamera:
    """Read and validate a ``--save-camera`` JSON file."""
    # a regular file only (a FIFO never blocks), size capped, the side-file JSON rules
    where = f"--load-camera {path}"
    raw = read_side_file(path, where, defaults.MAX_SIDE_FILE_BYTES)
    cam = ShotCamera.from_json(parse_json(raw, where), where)
    w, h = cam.size
    if warn is not None and abs(w / h - size[0] / size[1]) > 1e-6:
        warn(f"--load-camera {path}: made for {w}x{h}, rendering {size[0]}x{size[1]}; the "
             "vertical field of view is kept, so the horizontal framing differs",
             kind="camera-aspect")
    return cam


def save_camera(path: str, cam: ShotCamera, inputs=()) -> None:
    write_bytes(path, (json.dumps(cam.to_json(), indent=2) + "\n").encode(), inputs)


def run(model: Model, job: RenderJob, inputs=(), progress=None,
        plan: tuple[np.ndarray, list[int]] | None = None, warn=None, note=None,
        shot: tuple | None = None) -> RenderResult:
    """Render and write everything the job asks for; returns the files written.

    ``shot`` is :func:`shot_camera`'s result; pass it to render several
    chunks of one shot without refitting. ``warn``/``note`` take
    ``(message, kind=None)``.
    """
    check_job(job)
    if job.output is None and job.contact_sheet is None:
        raise UsageError("nothing to write: give -o OUTPUT and/or --contact-sheet PNG")
    times, nums = plan if plan is not None else plan_times(model, job)
    kind = output_kind(job.output, len(nums)) if job.output else None
    looped = kind == "animated" and note is not None and job.frames is None and \
        job.time is None and loop_repeats_first_frame(model, job, _grid(model, job))
    o = job.options
    if kind == "video" and (o.width % 2 or o.height % 2):
        raise UsageError(f"--size {o.width}x{o.height}: H.264 needs even width and height")
    if kind == "animated" and job.output.lower().endswith(".gif"):
        check_gif_fps(job.fps)
    cam, bounds = shot if shot is not None else shot_camera(model, job, warn)
    ev = Evaluation.create(model, job.animation, times)
    # OpenGL only when drawing: planning, checking and the camera fit stay GL-free
    from .renderer import Renderer
    renderer = Renderer(model, ev, o, bounds=bounds, shot=cam, warn=warn)
    sheet_nums = set(nums) if job.frames is not None or job.output is None else \
        set(sheet_pick(nums))
    level = job.png_compression
    pool = EncodePool(job.threads)
    writer = None
    files: list[str] = []
    sheet: list = []
    try:
        if kind == "sequence":
            writer = SequenceWriter(job.output, inputs, level, pool, total=len(nums))
        elif kind == "animated":
            writer = AnimatedWriter(job.output, job.fps, inputs, len(nums), pool, level)
        elif kind == "video":
            writer = VideoWriter(job.output, job.fps, (o.width, o.height), inputs, len(nums))
        for k, n in enumerate(nums):
            px = renderer.render(k)
            if kind == "still":
                write_bytes(job.output, encode_png(px, level), inputs)
                files.append(job.output)
            elif writer is not None:
                writer.add(n, px)
            if job.contact_sheet is not None and n in sheet_nums:
                sheet.append((n, float(times[k]), px))
            if progress:
                progress(1)
        if writer is not None:
            files.extend(writer.close())
            if looped:  # said once the file is written, never before an error
                note(loop_note(job, len(nums)), kind="loop-frame")
            msg = gif_delay_note(job.fps) if job.output.lower().endswith(".gif") else None
            if msg and note is not None:
                note(msg, kind="gif-delays")
        if job.contact_sheet is not None:
            contact_sheet(job.contact_sheet, sheet, inputs, level=level)
            files.append(job.contact_sheet)
        if job.save_camera is not None and cam is not None:
            save_camera(job.save_camera, cam, inputs)
            files.append(job.save_camera)
    except BaseException as e:
        if writer is not None:
            writer.abort(e)
        if isinstance(writer, SequenceWriter) and isinstance(e, AnimbakeError):
            raise type(e)(f"{e}; {writer.written_note()}") from None
        raise
    finally:
        pool.close()
        renderer.release()
    return RenderResult(files, len(nums), renderer.samples, cam,
                        antialias=renderer.target.method)
