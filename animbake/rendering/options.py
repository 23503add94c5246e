"""What to draw and from where: :class:`RenderOptions` and the shot camera's fit.

No OpenGL here: planning a render (frame lists, outputs, the camera) imports
this module, never the renderer.
"""

from __future__ import annotations

from dataclasses import dataclass

from .. import defaults
from ..evaluate import Evaluation
from ..skin.deformer import deform
from . import camera as C


@dataclass
class RenderOptions:
    """Options of :class:`Renderer` (the CLI reuses these defaults)."""

    #: Image width and height in pixels.
    width: int = 512
    height: int = 512
    #: MSAA samples: 0 or 1 = off, else a power of two (above what the GL
    #: offers: its most, with a warning).
    samples: int = 4
    #: Background as sRGB RGBA in [0, 1]; alpha 0 = transparent.
    background: tuple = (0.16, 0.17, 0.19, 1.0)
    #: Orbit angles in degrees (None = the defaults, ``camera.YAW``/``PITCH``)
    #: and distance/zoom (None = fitted to the clip's projected vertices).
    yaw: float | None = None
    pitch: float | None = None
    distance: float | None = None
    zoom: float | None = None
    #: Fraction of the frame left free on each side by the automatic framing
    #: (None = ``defaults.CAMERA_MARGIN``).
    margin: float | None = None
    #: One full orbit over the frames rendered.
    turntable: bool = False
    #: glTF camera by name or index (None = orbit camera).
    camera: str | None = None
    #: Draw a ground grid under the model (makes root motion visible).
    grid: bool = False
    #: Deform on the CPU and upload vertices every frame instead of skinning
    #: in the vertex shader (for comparison; slower).
    cpu_skinning: bool = False
    #: Anti-aliasing method at ``samples`` per pixel: "auto" (MSAA on a GPU, the
    #: software path on a software rasteriser), "msaa" or "supersample" (see
    #: :mod:`animbake.rendering.antialias`).
    antialias: str = "auto"
    #: "lbs" or "dqs": dual-quaternion skinning (skin/dqs.py, shaders/dqs.glsl).
    skinning: str = "lbs"
    #: "file": the scene's KHR_lights_punctual lights; "default": the review
    #: lights; None: "file" when the scene places lights, else "default".
    lights: str | None = None


def fit_accumulator(opts: RenderOptions) -> C.FitAccumulator:
    """An empty :class:`camera.FitAccumulator` for the orbit options of ``opts``."""
    return C.FitAccumulator(opts.width / opts.height,
                            C.YAW if opts.yaw is None else opts.yaw,
                            C.PITCH if opts.pitch is None else opts.pitch,
                            defaults.CAMERA_MARGIN if opts.margin is None else opts.margin,
                            turntable=opts.turntable)


def fit_camera(acc: C.FitAccumulator, opts: RenderOptions, start: float,
               period: float) -> C.ShotCamera:
    return acc.camera((opts.width, opts.height), 1.0 if opts.zoom is None else opts.zoom,
                      opts.distance, start, period)


def add_clip_points(acc: C.FitAccumulator, ev: Evaluation) -> None:
    """Add every drawn vertex of every frame of ``ev`` (CPU deformation) to ``acc``."""
    for inst in ev.instances:
        for d in deform(ev, inst, normals=False):
            if d.positions.shape[1]:
                acc.add(d.positions.reshape(-1, 3))
