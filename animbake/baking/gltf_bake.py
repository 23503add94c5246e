"""``animbake bake -o``: re-export a model with its animations baked.

Input -> output example::

    Fox.glb --fps 30 --tolerance 0.1% -o fox_baked.glb
    -> fox_baked.glb: the same nodes, meshes, skins, materials and textures;
       animations Survey, Walk, Run resampled at 30 fps (LINEAR), keys
       reduced while the measured world-space error stays <= 0.1% of the
       bounding-box diagonal; a report of keys, error, bytes and time.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import defaults
from ..anim.select import select_clips
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation, frame_times
from ..io.writer import write_model
from ..model import Model
from ..capacity import check_memory
from ..text import printable
from .compress import write_meshopt
from .measure import vertex_subset
from .pointer_tracks import reduce_tracks
from .reduce import INTERPOLATIONS, ReduceOptions, disjoint, reduce_clip, reduce_together
from .resample import clip_grid
from ..skin.deformer import deform

METRICS = ("vertices", "joints")


@dataclass
class BakeOptions:
    """Options of :func:`bake_gltf` (the CLI reuses these defaults)."""

    #: Candidate keys: None ("source") keeps the source's key times; a number
    #: resamples every channel onto that frame grid first.
    fps: float | None = None
    #: Animations to bake, each kept as its own animation: None (every animation,
    #: the bound held by each alone), INDEX, NAME, or "all" (every animation, the
    #: bound held by them played together on one timeline).
    animation: str | None = None
    #: Error bound: model units ("0.5") or percent of the bbox diagonal ("1%").
    tolerance: str = "0"
    #: Where the error is measured: "vertices" (skinned, morphed) or "joints"
    #: (and points offset from them).
    error_metric: str = defaults.REDUCE_METRIC
    #: "auto", "linear" or "cubic" (see :class:`~animbake.baking.reduce.ReduceOptions`).
    interpolation: str = "auto"
    #: Normalised int16 rotations / uint16 weights where the error budget allows.
    quantize: bool = False
    #: Drop non-root translation tracks within the tolerance of the rest offset.
    rotation_only: bool = False
    #: Resample STEP channels onto the grid instead of keeping their keys.
    step_as_linear: bool = False
    #: Keep skin weights as they are instead of renormalising them on write.
    keep_weights: bool = False
    #: "meshopt": write EXT_meshopt_compression, its quantisation within the
    #: tolerance (baking/compress.py); None writes plain buffers.
    compress: str | None = None
    #: warn(message, kind) for warnings.
    warn: Callable | None = None
    #: With --fps N: keep every grid key (no reduction at tolerance 0), for
    #: engines that want one key per frame.
    keep_grid: bool = False


def model_diagonal(model: Model) -> float:
    """Bounding-box diagonal of the drawn vertices and the nodes over all clips.

    Measured at 10 fps on the measuring subset of vertices (per joint its
    heaviest and farthest vertex, the bind-pose extremes, per morph target its
    largest delta, a spread), not on every vertex of every frame. 0 when there
    is nothing to measure (no node).
    """
    if model.rig.count == 0:
        return 0.0
    sub = vertex_subset(model)
    # broken clips cannot be evaluated (hostile input): they are not measured
    clips = [c for c in model.clips if not c.broken] or [None]
    lo = np.full(3, np.inf)
    hi = np.full(3, -np.inf)
    for clip in clips:
        t = frame_times(clip.start, clip.end, 10) if clip is not None else np.zeros(1)
        for s in range(0, t.size, 256):
            ev = Evaluation.from_clip(sub, clip, t[s:s + 256])
            parts = [ev.world[:, :, :3, 3]]
            for inst in ev.instances:
                for d in deform(ev, inst, normals=False):
                    if d.positions.size:
                        parts.append(d.positions)
            for p in parts:  # (F, P, 3): the extremes of each coordinate
                if p.size:
                    lo = np.minimum(lo, p.min(axis=(0, 1)))
                    hi = np.maximum(hi, p.max(axis=(0, 1)))
    if not np.isfinite(lo).all():
        return 0.0
    return float(np.linalg.norm(hi - lo))


def parse_tolerance(spec: str, model: Model, warn=None) -> tuple[float, str]:
    """(tolerance in model units, how it was given)."""
    s = str(spec).strip()
    pct = s.endswith("%")
    try:
        v = float(s[:-1] if pct else s)
    except ValueError:
        raise UsageError(f"--tolerance {spec!r}: give a distance or a percentage "
                            "(e.g. 0.5 or 1%)") from None
    if not math.isfinite(v) or v < 0:
        raise UsageError(f"--tolerance {spec!r}: must be zero or positive")
    if pct:
        with np.errstate(all="ignore"):
            d = model_diagonal(model)
            t = v / 100.0 * d
        if not math.isfinite(t):
            raise AnimbakeError(f"--tolerance {spec}: the model's extent overflows; give "
                                "the tolerance in model units")
        if d == 0.0 and v > 0:
            if warn:
                warn(f"--tolerance {s}: the model has no extent to take a percentage of "
                     "(no vertices and no nodes apart); the tolerance acts as 0",
                     kind="tolerance-zero")
        return t, s
    return v, s


@dataclass
class BakeReport:
    output: str
    animations: list = field(default_factory=list)
    keys_before: dict = field(default_factory=dict)
    keys_after: dict = field(default_factory=dict)
    #: measured against the source on every vertex (or joint probe), at every
    #: source key, candidate (grid) time, output key and output-key midpoint.
    max_error: float = 0.0
    p99_error: float = 0.0
    tolerance: float = 0.0
    error_metric: str = defaults.REDUCE_METRIC
    fps: str = "source"
    #: what the bound holds for: "together" (the animations played at once, one
    #: check over the merged timeline), "per animation", or "one animation"
    bound: str = "one animation"
    #: why the bound is per animation where "all" was asked for (else "")
    bound_note: str = ""
    #: with --fps N at tolerance 0: the grid reduced to the keys that change the
    #: result ("reduced"), kept whole (--keep-grid: "kept"), or "" (no grid)
    grid: str = ""
    #: whole files
    bytes_before: int = 0
    bytes_after: int = 0
    #: animation data only (key times and values of the evaluated channels)
    animation_bytes_before: int = 0
    animation_bytes_after: int = 0
    #: output channels per interpolation, e.g. {"LINEAR": 120, "CUBICSPLINE": 30}
    interpolation: dict = field(default_factory=dict)
    quantized_channels: int = 0
    rotation_only_bytes_saved: int = 0
    weights_renormalized: int = 0
    seconds: float = 0.0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def check_grid_memory(clip, frames: int) -> None:
    """Refuse resampling ``clip`` onto ``frames`` grid frames when its tracks cannot fit."""
    values = 0
    for c in clip.channels:
        per_key = c.values.size // max(1, c.times.size)
        values += per_key // 3 if c.interpolation == "CUBICSPLINE" else per_key
    need = int(frames) * values * 8 * defaults.REDUCE_TRACK_COPIES
    name = f"animation {clip.index}" + (f" ({printable(clip.name)!r})" if clip.name else "")
    check_memory(need, f"resampling {name} onto {frames} frames ({values} values per frame)",
                 "lower --fps, or use --fps source (the source's own key times)")


def _check_options(opts: BakeOptions) -> None:
    """Usage errors in ``opts``."""
    if opts.error_metric not in METRICS:
        raise UsageError(f"--error-metric {opts.error_metric!r}: use vertices or joints")
    if opts.interpolation not in INTERPOLATIONS:
        raise UsageError(f"--interpolation {opts.interpolation!r}: use auto, linear or cubic")
    if opts.fps is not None and not (math.isfinite(opts.fps) and opts.fps > 0):
        raise UsageError(f"--fps {opts.fps:g}: must be a positive number or 'source'")
    if opts.keep_grid and opts.fps is None:
        raise UsageError("--keep-grid needs --fps N (the grid whose every key is kept)")


def _reductions(model: Model, clips: list, opts: BakeOptions, tol: float,
                rep: BakeReport) -> list:
    """[(clip, ReduceResult)]: every clip alone, or with ``animation="all"`` the
    clips as they play together (one search over the merged timeline) where no
    two drive the same node property. Sets ``rep.bound`` and ``rep.bound_note``."""
    # with --compress the reduction gets its share of the budget, the quantisation the rest
    share = defaults.COMPRESS_REDUCE_SHARE if opts.compress else 1.0
    ro = ReduceOptions(tolerance=tol * share, metric=opts.error_metric, fps=opts.fps,
                       interpolation=opts.interpolation, quantize=opts.quantize,
                       rotation_only=opts.rotation_only, step_as_linear=opts.step_as_linear,
                       keep_grid=opts.keep_grid, warn=opts.warn)
    for clip in clips:
        if opts.fps is not None:
            # a usage error for too many frames, and a clean refusal of what cannot fit,
            # before any work (allocation before validation)
            check_grid_memory(clip, clip_grid(clip, opts.fps).size)
    rep.bound = "one animation" if len(clips) <= 1 else "per animation"
    if opts.animation == "all" and len(clips) > 1:
        if disjoint(clips):
            rep.bound = "together"
            return list(zip(clips, reduce_together(model, clips, ro)))
        rep.bound_note = ("the animations drive the same node properties, so played together "
                          "the later ones override the earlier: each is held alone")
    # values that overflow raise a clean error from the reduction's own evaluations
    return [(clip, reduce_clip(model, clip, ro)) for clip in clips]


def bake_gltf(model: Model, opts: BakeOptions, output: str, inputs=()) -> BakeReport:
    """Reduce every selected animation and write the model; returns what was done (measured)."""
    t0 = time.perf_counter()
    _check_options(opts)
    clips = select_clips(model, "all" if opts.animation is None else opts.animation)
    tol, _ = parse_tolerance(opts.tolerance, model, opts.warn)
    if opts.keep_grid and tol > 0:
        raise UsageError("--keep-grid keeps every grid key: it takes no --tolerance")
    rep = BakeReport(output=output, tolerance=tol, error_metric=opts.error_metric,
                     fps="source" if opts.fps is None else f"{opts.fps:g}")
    before = dict.fromkeys(("translation", "rotation", "scale", "weights"), 0)
    after = dict(before)
    replaced, quant = {}, {}
    mx, p99 = 0.0, 0.0
    grid_keys = 0
    for clip, red in _reductions(model, clips, opts, tol, rep):
        replaced[clip.index] = red.clip
        # KHR_animation_pointer material/camera/light tracks: their own tolerances
        red.clip.properties, pointer_report = reduce_tracks(clip.properties, tol > 0)
        quant[clip.index] = red.quantized
        for p in before:
            before[p] += red.keys_before[p]
            after[p] += red.keys_after[p]
        grid_keys += sum(red.keys_candidate.values())
        kinds = {}
        for k in red.interpolation.values():
            kinds[k] = kinds.get(k, 0) + 1
            rep.interpolation[k] = rep.interpolation.get(k, 0) + 1
        rep.animation_bytes_before += red.bytes_before
        rep.animation_bytes_after += red.bytes_after
        rep.rotation_only_bytes_saved += red.rotation_only_bytes_saved
        rep.quantized_channels += sum(q is not None for q in red.quantized)
        mx = max(mx, red.max_error)
        p99 = max(p99, red.p99_error)
        rep.animations.append(_animation_entry(clip, red, kinds, pointer_report))
    if opts.fps is not None:
        rep.grid = "kept" if opts.keep_grid else \
            ("reduced" if sum(after.values()) < grid_keys else "")
    if opts.compress == "meshopt":  # the measured error is the decoded output's
        wr, mx = write_meshopt(model, output, replaced, inputs, tol,
                               renormalize_weights=not opts.keep_weights, quantized=quant)
    elif opts.compress is not None:
        raise UsageError(f"--compress {opts.compress!r}: use meshopt")
    else:
        wr = write_model(model, output, replaced, inputs,
                         renormalize_weights=not opts.keep_weights, quantized=quant)
    rep.keys_before, rep.keys_after = before, after
    rep.max_error = mx
    # the largest per-animation 99th percentile (an upper bound of the pooled one)
    rep.p99_error = p99
    rep.bytes_before, rep.bytes_after = wr.bytes_before, wr.bytes_after
    rep.weights_renormalized = wr.weights_renormalized
    rep.seconds = time.perf_counter() - t0
    return rep


def _animation_entry(clip, red, kinds: dict, pointer_report: dict) -> dict:
    """The report's entry of one animation."""
    return {
        "index": clip.index, "name": clip.name, "start": clip.start, "end": clip.end,
        "keys_before": red.keys_before, "keys_candidate": red.keys_candidate,
        "keys_after": red.keys_after, "max_error": red.max_error,
        "p99_error": red.p99_error, "floor": red.floor, "check_times": red.check_times,
        "check_seconds": red.check_seconds,
        "animation_bytes_before": red.bytes_before,
        "animation_bytes_after": red.bytes_after,
        "interpolation": kinds, "channels": red.interpolation,
        "quantized": {k: q for k, q in zip(red.interpolation, red.quantized) if q},
        "rotation_only_tracks": red.rotation_only_tracks,
        "rotation_only_bytes_saved": red.rotation_only_bytes_saved,
        "rounds": red.rounds, "pointer_tracks": pointer_report}


def _pointer_lines(r: BakeReport) -> list[str]:
    """The report's line on KHR_animation_pointer material/camera/light tracks."""
    tracks = [t for a in r.animations for t in a.get("pointer_tracks", {}).values()]
    if not tracks:
        return []
    before = sum(t["keys_before"] for t in tracks)
    after = sum(t["keys_after"] for t in tracks)
    return [f"  pointer tracks (materials, cameras, lights): {len(tracks)}, keys {before} -> "
            f"{after} (each within its property's tolerance)"]


def format_report(r: BakeReport) -> str:
    lines = [f"wrote {r.output}: {len(r.animations)} animation(s) baked in {r.seconds:.2f}s "
             f"(keys: {r.fps}, error metric: {r.error_metric})",
             f"  {'path':<12} {'keys before':>12} {'after':>10}"]
    for p in ("translation", "rotation", "scale", "weights"):
        if r.keys_before.get(p) or r.keys_after.get(p):
            lines.append(f"  {p:<12} {r.keys_before[p]:>12} {r.keys_after[p]:>10}")
    lines.append(f"  error against the source (measured): max {r.max_error:.6g}, "
                 f"99th percentile {r.p99_error:.6g} (tolerance {r.tolerance:.6g}, "
                 + {"together": f"all {len(r.animations)} animations played together: one "
                                "check over the merged timeline",
                    "per animation": "per animation: each measured alone"
                                     + ("" if r.bound_note else "; --animation all bounds "
                                        "them played together")}.get(r.bound, "one animation")
                 + ")")
    if r.bound_note:
        lines.append(f"  note: {r.bound_note}")
    if r.grid == "reduced":
        lines.append(f"  keys: the {r.fps} fps grid reduced to the keys that change the "
                     "result (--keep-grid keeps every grid key)")
    elif r.grid == "kept":
        lines.append(f"  keys: every {r.fps} fps grid key kept (--keep-grid)")
    interp = ", ".join(f"{k} {v}" for k, v in sorted(r.interpolation.items())) or "-"
    lines.append(f"  channels: {interp}" + (f"; {r.quantized_channels} quantised"
                                             if r.quantized_channels else ""))
    lines.append(f"  animation bytes: {r.animation_bytes_before} -> {r.animation_bytes_after}"
                 + (f" (--rotation-only saved {r.rotation_only_bytes_saved})"
                    if r.rotation_only_bytes_saved else ""))
    lines.append(f"  file bytes: {r.bytes_before} -> {r.bytes_after}")
    lines += _pointer_lines(r)
    if r.weights_renormalized:
        lines.append(f"  skin weights renormalised: {r.weights_renormalized} vertices")
    for a in r.animations:
        lines.append(f"  [{a['index']}] {printable(a['name'] or '-')}: "
                     f"{sum(a['keys_before'].values())} -> {sum(a['keys_after'].values())} keys, "
                     f"max error {a['max_error']:.3g}")
    return "\n".join(lines)
