"""Baking: a reduced glTF, a vertex cache, pose arrays, a vertex animation texture.

:class:`BakeCommand` is the ``animbake bake`` command as data: every output
it may write in one run, checked before any work (:meth:`BakeCommand.check`)
and run by :meth:`BakeCommand.run`. The functions below are the same
command with one output, for scripts::

    >>> r = animbake.bake("Fox.glb", "fox_baked.glb", tolerance="0.1%")
    >>> r.keys_after["rotation"], r.max_error <= r.tolerance
    (1030, True)
    >>> v = animbake.vertices(m, np.linspace(0, 1, 31), animation="Walk")
    >>> v["node1_prim0"].shape          # (frames, vertices, 3) float32
    (31, 1728, 3)
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..baking.gltf_bake import BakeOptions, BakeReport
from ..baking.vertex_cache import (VertexCacheOptions, VertexCacheReport,
                                     bake_vertex_cache)
from ..errors import UsageError
from ..evaluate import Evaluation, animation_note, selection_times
from .common import ModelLike, inputs_of, load, note, public, warn
from ..values import keyword_or_positive

_B = BakeOptions()

#: bake -o options that mean nothing for the other outputs (refused there, never ignored)
_GLTF_ONLY = {"tolerance": "--tolerance", "error_metric": "--error-metric",
              "interpolation": "--interpolation", "quantize": "--quantize",
              "rotation_only": "--rotation-only", "step_as_linear": "--step-as-linear",
              "keep_weights": "--keep-weights", "compress": "--compress",
              "keep_grid": "--keep-grid"}


@dataclass
class PosesReport:
    """What :func:`bake_poses` wrote."""

    file: str
    frames: int
    animated_nodes: int

    def as_dict(self) -> dict:
        return {"file": self.file, "frames": self.frames, "animated_nodes": self.animated_nodes}


@dataclass
class VatReport:
    """What :func:`bake_vat` wrote (the texture and its JSON metadata)."""

    files: list
    frames: int
    #: the layout (docs/vertex-cache.md): V, texture width and height, rows per frame
    vertices: int = 0
    width: int = 0
    height: int = 0
    rows_per_frame: int = 1

    def as_dict(self) -> dict:
        return {"files": list(self.files), "frames": self.frames, "vertices": self.vertices,
                "width": self.width, "height": self.height,
                "rows_per_frame": self.rows_per_frame}


@dataclass
class BakeCommand:
    """``animbake bake``: what to read and every output to write.

    ``None`` means "the default": ``fps`` is the source's keys for
    ``output`` and :data:`animbake.defaults.FPS` for the others; ``animation``
    is ``all`` for ``output`` and ``0`` for the others.
    """

    model: ModelLike
    output: str | None = None
    vertices: str | None = None
    poses: str | None = None
    vat: str | None = None
    #: VAT texels per row (None: at most defaults.VAT_MAX_WIDTH, as few rows as fit)
    vat_width: int | None = None
    fps: float | str | None = None
    animation: str | int | None = None
    start: float | None = None
    end: float | None = None
    tolerance: str | float | None = None
    error_metric: str | None = None
    interpolation: str | None = None
    quantize: bool = False
    rotation_only: bool = False
    step_as_linear: bool = False
    keep_weights: bool = False
    compress: str | None = None
    keep_grid: bool = False
    device: str = "auto"
    skinning: str = "lbs"
    #: filled by :meth:`check`: (fps of output: None = source keys, fps of the others)
    _fps: tuple = field(default=(None, defaults.FPS), init=False, repr=False, compare=False)

    def outputs(self) -> list[str]:
        """The files this command writes, in the order it writes them."""
        return [p for p in (self.output, self.vertices, self.poses, self.vat) if p]

    def check(self) -> "BakeCommand":
        """Every check that needs no model: option values, combinations and
        output names, so a bad one never follows a good write. Returns self."""
        if not self.outputs():
            if not isinstance(self.model, (str, os.PathLike)):
                raise UsageError("nothing to write: give -o, --vertices, --poses or --vat")
            # the command's default: ./<stem>_baked.glb (never beside the input)
            self.output = os.path.basename(os.path.splitext(os.fspath(self.model))[0]) + \
                "_baked.glb"
        gltf = self.output is not None
        if self.fps is None:
            self._fps = (None, defaults.FPS)
        else:
            v = keyword_or_positive(self.fps, "--fps", {"source": None})
            if v is None and not gltf:
                raise UsageError("--fps source applies to -o only; --vertices, --poses and "
                                 "--vat need a number of frames per second")
            self._fps = (v, defaults.FPS if v is None else v)
        if not gltf:
            for name, flag in _GLTF_ONLY.items():
                if getattr(self, name) not in (None, False):
                    raise UsageError(f"{flag} applies to -o (the baked glTF) only")
        else:
            if self.compress not in (None, "meshopt"):
                raise UsageError(f"--compress {self.compress!r}: use meshopt")
            if self.keep_grid and self._fps[0] is None:
                raise UsageError("--keep-grid needs --fps N (the grid whose every key is kept)")
            if self.step_as_linear and self._fps[0] is None:
                raise UsageError("--step-as-linear needs --fps N (a grid to resample STEP "
                                 "channels onto); with the source's key times STEP keys stay "
                                 "as they are")
            if self.start is not None or self.end is not None:
                raise UsageError("--start/--end apply to --vertices/--poses/--vat; -o bakes "
                                 "whole clips")
        # each output's modules are imported only when it is asked for: a vertex cache
        # (run thousands of times by batch scripts) stays light
        if self.vertices is not None:
            from ..baking.vertex_cache import cache_format
            cache_format(self.vertices)
        if self.poses is not None:
            from ..baking.vertex_cache import check_npz_path
            check_npz_path("--poses", self.poses)
        if self.vat is not None:
            from ..baking.vat import check_vat_path, vat_layout
            check_vat_path(self.vat)
            if self.vat_width is not None:
                vat_layout(1, 1, self.vat_width)  # a bad width fails before any work
        elif self.vat_width is not None:
            raise UsageError("--vat-width applies to --vat only")
        if self.output is not None:
            from ..io.writer import check_model_path
            check_model_path(self.output)
        outs = self.outputs()
        if len(set(outs)) != len(outs):
            raise UsageError("two outputs name the same file")
        return self

    def run(self, say=None) -> dict:
        """Load the model and write every output; returns the report
        (``bake --json`` without ``seconds`` and ``warnings``): a dict with
        ``gltf``, ``vertices``, ``poses`` and ``vat`` for the outputs written.

        ``say(line)``, if given, gets one human-readable line (or block) per
        output as it is written.
        """
        self.check()
        m = load(self.model)
        inputs = inputs_of(m)
        report: dict = {}
        if self.output is not None:
            r = _bake_gltf(m, self, inputs)
            report["gltf"] = r.as_dict()
            if say:
                from ..baking.gltf_bake import format_report
                say(format_report(r))
        anim = "0" if self.animation is None else str(self.animation)
        fps = self._fps[1]
        if self.animation is None and (self.vertices or self.poses or self.vat):
            msg = animation_note(m, anim)  # e.g. CesiumMan: animation 0 moves 1 node of 19
            if msg:
                note(msg)
        if self.vertices:
            r, why = _bake_vertices(m, self, anim, fps, inputs)
            report["vertices"] = dict(r.as_dict(), device_reason=why, skinning=self.skinning)
            if say:
                say(f"wrote {self.vertices}: {r.frames} frames x {r.vertices} vertices in "
                    f"{r.primitives} primitive(s) ({r.device}: {why})")
        if self.poses or self.vat:
            times = selection_times(m, anim, fps, self.start, self.end)
            ev = Evaluation.create(m, anim, times)
            if self.poses:
                from ..baking.poses import pose_arrays
                from ..baking.vertex_cache import write_npz
                arr = pose_arrays(ev)
                write_npz(self.poses, arr, inputs=inputs)
                p = PosesReport(self.poses, int(times.size), int(arr["nodes"].size))
                report["poses"] = p.as_dict()
                if say:
                    say(f"wrote {self.poses}: {p.frames} frames, {p.animated_nodes} animated "
                        f"nodes, {len(m.skins)} skin(s)")
            if self.vat:
                from ..baking.vat import write_vat
                vr = write_vat(self.vat, ev, fps, inputs=inputs, warn=warn,
                               skinning=self.skinning, width=self.vat_width)
                lay = vr.layout
                report["vat"] = VatReport(vr.files, lay.frames, lay.vertices, lay.width,
                                          lay.height, lay.rows_per_frame).as_dict()
                if say:
                    say(f"wrote {', '.join(vr.files)}: {lay.width}x{lay.height} texels "
                        f"({lay.vertices} vertices in {lay.rows_per_frame} row(s) per frame, "
                        f"{lay.frames} frames)")
        return report


def _bake_gltf(m, c: BakeCommand, inputs) -> BakeReport:
    from ..baking.gltf_bake import bake_gltf
    opts = BakeOptions(
        fps=c._fps[0], animation=None if c.animation is None else str(c.animation),
        tolerance=_B.tolerance if c.tolerance is None else str(c.tolerance),
        error_metric=c.error_metric or _B.error_metric,
        interpolation=c.interpolation or _B.interpolation, quantize=c.quantize,
        rotation_only=c.rotation_only, step_as_linear=c.step_as_linear,
        keep_weights=c.keep_weights, compress=c.compress, keep_grid=c.keep_grid, warn=warn)
    return bake_gltf(m, opts, c.output, inputs=inputs)


def _bake_vertices(m, c: BakeCommand, anim: str, fps: float, inputs):
    from ..baking.vertex_cache import write_vertex_cache
    from ..gl.context import choose_device
    dev, why = choose_device(c.device)
    r = write_vertex_cache(m, VertexCacheOptions(
        fps=fps, animation=anim, start=c.start, end=c.end, device=dev, warn=warn,
        skinning=c.skinning), c.vertices, inputs=inputs)
    return r, why


@public
def bake(model: ModelLike, output: str | os.PathLike, *, animation: str | int | None = None,
         fps: float | str = "source", tolerance: str | float = _B.tolerance,
         error_metric: str = _B.error_metric, interpolation: str = _B.interpolation,
         quantize: bool = False, rotation_only: bool = False, step_as_linear: bool = False,
         keep_weights: bool = False, keep_grid: bool = False,
         compress: str | None = None) -> BakeReport:
    """Write ``model`` with its animations reduced under an error bound (``bake -o``).

    Parameters
    ----------
    model : path, bytes or Model
    output : str
        ``.glb``, or ``.gltf`` (with a ``.bin`` beside it).
    animation : None, INDEX, NAME or "all"
        The animations to bake, each kept as its own: None every animation,
        the bound held by each alone; "all" every animation, the bound held
        by them played together (one check over the merged timeline).
    fps : "source" or float
        Candidate keys: the source's own key times, or a frame grid.
    tolerance : str or float
        The error bound, in model units (``0.5``) or percent of the bounding-box
        diagonal (``"0.1%"``); 0 keeps every key that matters.
    compress : None or "meshopt"
        EXT_meshopt_compression on the animation and geometry buffers, the
        bound measured on what a decoder reads back (docs/compression.md).
    error_metric, interpolation, quantize, rotation_only, step_as_linear, keep_weights, keep_grid
        As the options of ``animbake bake -o`` (docs/bake-gltf.md).

    Returns
    -------
    BakeReport
        Keys before and after per path, the measured error, bytes;
        ``.as_dict()`` equals the ``gltf`` part of ``bake --json``.
    """
    c = BakeCommand(model, output=os.fspath(output), animation=animation, fps=fps,
                    tolerance=tolerance, error_metric=error_metric,
                    interpolation=interpolation, quantize=quantize,
                    rotation_only=rotation_only, step_as_linear=step_as_linear,
                    keep_weights=keep_weights, keep_grid=keep_grid, compress=compress).check()
    m = load(c.model)
    return _bake_gltf(m, c, inputs_of(m))


@public
def bake_vertices(model: ModelLike, output: str | os.PathLike, *, animation: str | int = 0,
                  fps: float = defaults.FPS, start: float | None = None,
                  end: float | None = None, device: str = "auto",
                  skinning: str = "lbs") -> VertexCacheReport:
    """Write a vertex cache (``bake --vertices``): world-space positions per frame,
    streamed in bounded memory to ``OUT.npz``, ``DIR/`` (one ``.npy`` per array)
    or ``OUT.usdc|.usda|.usd``.

    Returns
    -------
    VertexCacheReport
        ``.as_dict()`` is the ``vertices`` part of ``bake --json`` (without the
        device's reason).
    """
    c = BakeCommand(model, vertices=os.fspath(output), animation=animation, fps=fps,
                 start=start, end=end, device=device, skinning=skinning).check()
    m = load(c.model)
    return _bake_vertices(m, c, str(animation), c._fps[1], inputs_of(m))[0]


@public
def bake_poses(model: ModelLike, output: str | os.PathLike, *, animation: str | int = 0,
               fps: float = defaults.FPS, start: float | None = None,
               end: float | None = None) -> PosesReport:
    """Write pose arrays (``bake --poses``, ``.npz``): local TRS and joint world
    matrices per frame."""
    c = BakeCommand(model, poses=os.fspath(output), animation=animation, fps=fps,
                 start=start, end=end)
    return PosesReport(**c.run()["poses"])


@public
def bake_vat(model: ModelLike, output: str | os.PathLike, *, animation: str | int = 0,
             fps: float = defaults.FPS, start: float | None = None, end: float | None = None,
             skinning: str = "lbs", width: int | None = None) -> VatReport:
    """Write a vertex animation texture (``bake --vat``): a 16-bit PNG and its JSON.
    ``width``: texels per row (``--vat-width``; default at most 8192, vertices
    wrapping onto further rows of each frame)."""
    c = BakeCommand(model, vat=os.fspath(output), animation=animation, fps=fps, start=start,
                 end=end, skinning=skinning, vat_width=width)
    return VatReport(**c.run()["vat"])


@public
def vertices(model: ModelLike, times, animation: str | int = 0, *, device: str = "auto",
             skinning: str = "lbs") -> dict[str, np.ndarray]:
    """Deformed vertices at ``times``, in memory.

    Parameters
    ----------
    model : path, bytes or Model
    times : (F,) array_like of float
        Seconds; any order, any spacing.
    animation : INDEX, NAME or "all"
    device : "auto", "cpu" or "gpu"
    skinning : "lbs" or "dqs"

    Returns
    -------
    dict
        Keyed and valued exactly as ``bake --vertices`` writes them:
        ``"times"`` (F,) float64, and ``"node{N}_prim{P}"`` (F, V, 3) float32
        world-space positions of every drawn primitive.
    """
    from ..gl.context import choose_device
    m = load(model)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    if t.size == 0 or not np.isfinite(t).all():
        raise UsageError("times: give one or more finite times in seconds")
    if np.abs(t).max() > defaults.MAX_SECONDS:
        raise UsageError(f"times: must be within +-{defaults.MAX_SECONDS:g} s")
    if t.size > defaults.MAX_FRAMES:
        raise UsageError(f"times: {t.size} frames; the limit is {defaults.MAX_FRAMES}")
    dev, _ = choose_device(device)
    return bake_vertex_cache(m, VertexCacheOptions(animation=str(animation), device=dev,
                                                   skinning=skinning, warn=warn), times=t)
