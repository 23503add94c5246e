"""Rendering: PNG frames and stills, GIF/WebP/APNG, MP4 and contact sheets.

:class:`RenderCommand` is ``animbake render`` as data; :func:`render` is the
same for scripts::

    >>> r = animbake.render("Fox.glb", "fox.gif", animation="Run", fps=24)
    >>> r.files, r.frames
    (['fox.gif'], 18)
    >>> animbake.render(m, "still.png", time=0.5, size=(256, 256)).camera.to_json()["yaw"]
    30.0
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from .. import defaults
from ..errors import UsageError
from ..evaluate import animation_note
from ..rendering.job import (RenderJob, RenderResult, default_output, parse_color,
                             plan_times)
from ..rendering.options import RenderOptions  # no OpenGL until frames are drawn
from .common import ModelLike, collected, inputs_of, load, note, public, warn
from ..values import fraction, size as parse_size

_D = RenderOptions()


@dataclass
class RenderCommand:
    """``animbake render``: what to draw and where (defaults shared with the CLI)."""

    model: ModelLike
    output: str | None = None
    contact_sheet: str | None = None
    fps: float = defaults.FPS
    animation: str | int = defaults.ANIMATION
    start: float | None = None
    end: float | None = None
    frames: str | None = None
    time: float | None = None
    size: str | tuple = (_D.width, _D.height)
    samples: int = _D.samples
    antialias: str = _D.antialias
    background: str = "dark"
    yaw: float | None = None
    pitch: float | None = None
    distance: float | None = None
    zoom: float | None = None
    margin: str | float | None = None
    turntable: bool = False
    fit: str = "clip"
    camera: str | None = None
    save_camera: str | None = None
    load_camera: str | None = None
    #: fit the shot's camera and write it to save_camera; render nothing
    camera_only: bool = False
    png_compression: int = defaults.PNG_COMPRESSION
    encode_threads: int = defaults.ENCODE_THREADS
    grid: bool = False
    skinning: str = "lbs"
    #: "file" (the scene's KHR_lights_punctual lights), "default" (the review
    #: lights) or None (file when the scene places lights)
    lights: str | None = None
    #: say which animation plays when the file has several that belong together
    animation_note: bool = True

    def job(self) -> RenderJob:
        """The render job, every value checked that needs no model."""
        w, h = parse_size(self.size)
        opts = RenderOptions(width=w, height=h, samples=self.samples, antialias=self.antialias,
                             background=parse_color(self.background), yaw=self.yaw,
                             pitch=self.pitch, distance=self.distance, zoom=self.zoom,
                             margin=fraction(self.margin, "--margin"),
                             turntable=self.turntable, camera=self.camera, grid=self.grid,
                             skinning=self.skinning, lights=self.lights)
        output = self.output
        if self.camera_only and (self.save_camera is None or output or self.contact_sheet):
            raise UsageError("--camera-only writes the --save-camera file only: give "
                             "--save-camera CAMERA.json, and no -o or --contact-sheet")
        if output is None and self.contact_sheet is None and not self.camera_only:
            path = os.fspath(self.model) if isinstance(self.model, (str, os.PathLike)) else \
                getattr(self.model, "path", "")
            if not path:
                raise UsageError("nothing to write: give -o OUTPUT and/or --contact-sheet PNG")
            output = default_output(path)
        return RenderJob(output=output, contact_sheet=self.contact_sheet, fps=self.fps,
                         animation=str(self.animation), start=self.start, end=self.end,
                         frames=self.frames, time=self.time, options=opts,
                         save_camera=self.save_camera, load_camera=self.load_camera,
                         png_compression=self.png_compression, threads=self.encode_threads,
                         fit=self.fit)

    def check(self) -> "RenderCommand":
        from ..rendering.job import check_job
        check_job(self.job())
        return self

    def run(self, progress=None, before=None) -> RenderResult:
        """Load the model, render and write; returns the files written.

        ``progress(n)`` is called with 1 per frame drawn; ``before(model,
        frames)`` once the plan is known (a progress bar's length).
        """
        from ..rendering.job import run
        job = self.job()
        with collected() as said:
            m = load(self.model)
            if not m.instances():
                warn(f"{m.path or 'the model'}: the default scene draws no mesh; the images "
                     "will be empty")
            if self.animation_note:
                msg = animation_note(m, job.animation)
                if msg:
                    note(msg, kind="animation-all")
            if self.camera_only:  # the shot's camera, as every render of the job fits it
                from ..rendering.job import check_job, save_camera, shot_camera
                check_job(job)
                cam = shot_camera(m, job, warn)[0]
                save_camera(self.save_camera, cam, inputs_of(m))
                res = RenderResult([self.save_camera], 0, 0, cam)
                res.warnings = [str(w) for w in said]
                return res
            plan = plan_times(m, job)
            if before is not None:
                before(m, len(plan[1]))
            res = run(m, job, inputs=inputs_of(m), progress=progress, plan=plan, warn=warn,
                      note=note)
        res.warnings = [str(w) for w in said]
        return res


@public
def render(model: ModelLike, output: str | os.PathLike | None, *,
           animation: str | int = defaults.ANIMATION, fps: float = defaults.FPS,
           frames: str | None = None, time: float | None = None,
           size: tuple[int, int] = (_D.width, _D.height), camera: str | None = None,
           contact_sheet: str | None = None, start: float | None = None,
           end: float | None = None, samples: int = _D.samples, background: str = "dark",
           yaw: float | None = None, pitch: float | None = None,
           distance: float | None = None, zoom: float | None = None,
           margin: float | str | None = None, turntable: bool = False,
           save_camera: str | None = None, load_camera: str | None = None,
           grid: bool = False, skinning: str = "lbs", lights: str | None = None,
           png_compression: int = defaults.PNG_COMPRESSION, fit: str = "clip",
           antialias: str = _D.antialias) -> RenderResult:
    """Render ``model``'s animation (``animbake render``).

    Parameters
    ----------
    output : str or None
        ``frames/walk_####.png`` (or ``%04d``), one ``.png`` (with ``time``, or
        one frame), ``.gif``, ``.webp``, ``.apng`` or ``.mp4``; None with a
        ``contact_sheet`` only.
    frames : str, optional
        Frame numbers from 1: ``"1-100"``, ``"1-100x2"``, ``"1-3,5"``.
    time : float, optional
        One still at this time in seconds.
    size : (width, height)
    camera : NAME or INDEX, optional
        A camera of the file instead of the fitted orbit.
    fit : ``"clip"`` or ``"frame"``
        What the fitted camera frames: the whole clip (every chunk of a shot
        gets one camera) or only the frames rendered (thumbnails, posters).
    antialias : ``"auto"``, ``"msaa"`` or ``"supersample"``
        How the samples are taken (auto: MSAA on a GPU, supersampled on a
        software OpenGL such as llvmpipe).
    lights : "file", "default" or None
        The file's KHR_lights_punctual lights, or the review lights; None:
        the file's when its scene places any.

    Returns
    -------
    RenderResult
        ``.files`` written, ``.frames`` drawn, ``.samples`` (MSAA used),
        ``.camera`` (the shot camera; None with a file camera) and
        ``.warnings`` (the messages raised as warnings meanwhile).
    """
    c = RenderCommand(model, output=None if output is None else os.fspath(output),
                      contact_sheet=contact_sheet, fps=fps, animation=animation, start=start,
                      end=end, frames=frames, time=time, size=size, samples=samples,
                      background=background, yaw=yaw, pitch=pitch, distance=distance,
                      zoom=zoom, margin=margin, turntable=turntable, camera=camera,
                      save_camera=save_camera, load_camera=load_camera, grid=grid,
                      skinning=skinning, lights=lights, png_compression=png_compression,
                      fit=fit, antialias=antialias, animation_note=False)
    return c.run()
