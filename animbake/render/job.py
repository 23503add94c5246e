"""``animbake render``: evaluate, draw every requested frame, write outputs.

Input -> output example::

    Fox.glb -a Run --fps 24 -o run.gif --contact-sheet run.png
    -> run.gif  (28 frames at 24 fps, 512x512)
       run.png  (12 frames tiled, numbered and timed)
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation, selection_times
from ..model import Model
from .frames import parse_frames
from .output import (AnimatedWriter, SequenceWriter, VideoWriter, contact_sheet, output_kind,
                     write_png)
from .renderer import Renderer, RenderOptions

NAMED_COLORS = {"black": (0, 0, 0), "white": (1, 1, 1), "gray": (0.5, 0.5, 0.5),
                "grey": (0.5, 0.5, 0.5), "dark": (0.16, 0.17, 0.19),
                "green": (0, 1, 0), "blue": (0, 0, 1), "red": (1, 0, 0)}

#: Frames a contact sheet shows when no --frames are given.
SHEET_FRAMES = 12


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


@dataclass
class RenderResult:
    files: list
    frames: int


def plan_times(model: Model, job: RenderJob) -> tuple[np.ndarray, list[int]]:
    """Times and frame numbers to render."""
    if job.time is not None:
        if job.frames is not None:
            raise UsageError("--time and --frames cannot be combined")
        if not math.isfinite(job.time):
            raise UsageError("--time must be a finite number")
        return np.array([job.time], np.float64), [1]
    grid = selection_times(model, job.animation, job.fps, job.start, job.end)
    if job.frames is not None:
        nums = parse_frames(job.frames, grid.size)
    elif job.output is None and job.contact_sheet is not None:
        k = min(SHEET_FRAMES, grid.size)
        nums = sorted({int(round(x)) for x in np.linspace(1, grid.size, k)})
    else:
        nums = list(range(1, grid.size + 1))
    return grid[np.asarray(nums) - 1], nums


def run(model: Model, job: RenderJob, inputs=(), progress=None,
        plan: tuple[np.ndarray, list[int]] | None = None) -> RenderResult:
    """Render and write everything the job asks for; returns the files written."""
    if job.output is None and job.contact_sheet is None:
        raise UsageError("nothing to write: give -o OUTPUT and/or --contact-sheet PNG")
    if job.contact_sheet is not None and not job.contact_sheet.lower().endswith(".png"):
        raise UsageError(f"--contact-sheet {job.contact_sheet}: the sheet is a .png")
    if not (math.isfinite(job.fps) and job.fps > 0):
        raise UsageError(f"--fps {job.fps:g}: must be a positive number")
    times, nums = plan if plan is not None else plan_times(model, job)
    kind = output_kind(job.output, len(nums)) if job.output else None
    o = job.options
    if kind == "video" and (o.width % 2 or o.height % 2):
        raise UsageError(f"--size {o.width}x{o.height}: H.264 needs even width and height")
    ev = Evaluation.create(model, job.animation, times)
    renderer = Renderer(model, ev, o)
    writer = None
    files: list[str] = []
    sheet: list = []
    try:
        if kind == "sequence":
            writer = SequenceWriter(job.output, inputs)
        elif kind == "animated":
            writer = AnimatedWriter(job.output, job.fps, inputs)
        elif kind == "video":
            writer = VideoWriter(job.output, job.fps, (o.width, o.height), inputs)
        for k, n in enumerate(nums):
            px = renderer.render(k)
            if kind == "still":
                write_png(job.output, px, inputs)
                files.append(job.output)
            elif writer is not None:
                writer.add(n, px)
            if job.contact_sheet is not None:
                sheet.append((n, float(times[k]), px))
            if progress:
                progress(1)
        if writer is not None:
            files.extend(writer.close())
            writer = None
        if job.contact_sheet is not None:
            contact_sheet(job.contact_sheet, sheet, inputs)
            files.append(job.contact_sheet)
    except BaseException as e:
        if isinstance(writer, VideoWriter):
            writer.abort(e)
        raise
    finally:
        renderer.release()
    return RenderResult(files, len(nums))
