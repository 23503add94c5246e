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

import numpy as np

from .. import defaults
from ..anim.select import select_clips
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation, frame_times
from ..io.writer import write_model
from ..model import Model
from ..text import printable
from .reduce import ReduceOptions, reduce_clip
from .resample import ResampleOptions, resample_clip

METRICS = ("joints", "vertices")


@dataclass
class BakeOptions:
    """Options of :func:`bake_gltf` (the CLI reuses these defaults)."""

    #: Frames per second of the grid.
    fps: float = defaults.FPS
    #: Animations to bake, each kept as its own animation: INDEX, NAME or all.
    animation: str = "all"
    #: Error bound: model units ("0.5") or percent of the bbox diagonal ("1%").
    tolerance: str = "0"
    #: Where the error is measured: "joints" (and points offset from them) or "vertices".
    error_metric: str = "joints"
    #: Resample STEP channels onto the grid instead of keeping their keys.
    step_as_linear: bool = False
    #: Keep skin weights as they are instead of renormalising them on write.
    keep_weights: bool = False


def model_diagonal(model: Model) -> float:
    """Bounding-box diagonal of the drawn vertices over all clips (or of the nodes)."""
    pts = []
    playable = [c for c in model.clips if not c.broken]  # broken ones cannot be evaluated
    clip_times = [(str(c.index), frame_times(c.start, c.end, 10)) for c in playable] or \
        [(None, np.zeros(1))]
    for sel, t in clip_times:
        ev = Evaluation.create(model, sel, t)
        for inst in ev.instances:
            for d in ev.deform_cpu(inst, normals=False):
                if d.positions.size:
                    pts.append(d.positions.reshape(-1, 3))
        pts.append(ev.world[:, :, :3, 3].reshape(-1, 3))
    p = np.concatenate(pts, 0)
    return float(np.linalg.norm(p.max(0) - p.min(0)))


def parse_tolerance(spec: str, model: Model) -> tuple[float, str]:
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
            t = v / 100.0 * model_diagonal(model)
        if not math.isfinite(t):
            raise AnimbakeError(f"--tolerance {spec}: the model's extent overflows; give "
                                "the tolerance in model units")
        return t, s
    return v, s


@dataclass
class BakeReport:
    output: str
    animations: list = field(default_factory=list)
    keys_before: dict = field(default_factory=dict)
    keys_after: dict = field(default_factory=dict)
    max_error: float = 0.0
    p99_error: float = 0.0
    tolerance: float = 0.0
    bytes_before: int = 0
    bytes_after: int = 0
    weights_renormalized: int = 0
    seconds: float = 0.0

    def as_dict(self) -> dict:
        return dict(self.__dict__)


def bake_gltf(model: Model, opts: BakeOptions, output: str, inputs=()) -> BakeReport:
    """Resample, reduce and write; returns what was done (measured)."""
    t0 = time.perf_counter()
    if opts.error_metric not in METRICS:
        raise UsageError(f"--error-metric {opts.error_metric!r}: use joints or vertices")
    if not (math.isfinite(opts.fps) and opts.fps > 0):
        raise UsageError(f"--fps {opts.fps:g}: must be a positive number")
    clips = select_clips(model, opts.animation)
    tol, _ = parse_tolerance(opts.tolerance, model)
    rep = BakeReport(output=output, tolerance=tol)
    before = {"translation": 0, "rotation": 0, "scale": 0, "weights": 0}
    after = dict(before)
    replaced = {}
    errs = []
    for clip in clips:
        res, grid = resample_clip(clip, ResampleOptions(opts.fps, opts.step_as_linear))
        Evaluation.create(model, str(clip.index), grid)  # a clean error if values overflow
        red = reduce_clip(model, clip, res, grid, ReduceOptions(tol, opts.error_metric))
        replaced[clip.index] = red.clip
        src_keys = {p: int(sum(c.times.size for c in clip.channels if c.path == p))
                    for p in before}
        for p in before:
            before[p] += src_keys[p]
            after[p] += red.keys_after[p]
        e = red.errors.reshape(-1)
        errs.append(e)
        rep.animations.append({
            "index": clip.index, "name": clip.name, "start": clip.start, "end": clip.end,
            "frames": int(grid.size), "keys_before": src_keys, "keys_resampled": red.keys_before,
            "keys_after": red.keys_after,
            "max_error": float(e.max()) if e.size else 0.0,
            "p99_error": float(np.percentile(e, 99)) if e.size else 0.0,
            "rounds": red.rounds})
    wr = write_model(model, output, replaced, inputs, renormalize_weights=not opts.keep_weights)
    allerr = np.concatenate(errs) if errs else np.zeros(0)
    rep.keys_before, rep.keys_after = before, after
    rep.max_error = float(allerr.max()) if allerr.size else 0.0
    rep.p99_error = float(np.percentile(allerr, 99)) if allerr.size else 0.0
    rep.bytes_before, rep.bytes_after = wr.bytes_before, wr.bytes_after
    rep.weights_renormalized = wr.weights_renormalized
    rep.seconds = time.perf_counter() - t0
    return rep


def format_report(r: BakeReport) -> str:
    lines = [f"{r.output}: {len(r.animations)} animation(s) baked in {r.seconds:.2f}s",
             f"  {'path':<12} {'keys before':>12} {'after':>10}"]
    for p in ("translation", "rotation", "scale", "weights"):
        if r.keys_before.get(p) or r.keys_after.get(p):
            lines.append(f"  {p:<12} {r.keys_before[p]:>12} {r.keys_after[p]:>10}")
    lines.append(f"  error (measured): max {r.max_error:.6g}, 99th percentile {r.p99_error:.6g}"
                 f" (tolerance {r.tolerance:.6g})")
    lines.append(f"  bytes: {r.bytes_before} -> {r.bytes_after}")
    if r.weights_renormalized:
        lines.append(f"  skin weights renormalised: {r.weights_renormalized} vertices")
    for a in r.animations:
        lines.append(f"  [{a['index']}] {printable(a['name']) or '-'}: {a['frames']} frames, "
                     f"{sum(a['keys_before'].values())} -> {sum(a['keys_after'].values())} keys, "
                     f"max error {a['max_error']:.3g}")
    return "\n".join(lines)
