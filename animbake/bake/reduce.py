"""Keyframe reduction under an error bound measured where a viewer sees it.

Input -> output example::

    61 LINEAR rotation keys of a slowly turning hip, --tolerance 0.5 (cm)
    -> 7 keys; max world-space error of every joint and of points offset
       from the joints 0.41, measured after the reduction

The error of a pose is the world-space distance, per frame, between the
source and the reduced animation at

* every node's origin, and three points offset from it along its local
  axes by its bone length (a small rotation error at the hips moves the
  hand far; offset points catch twist that joint origins alone miss), in the
  spirit of ozz-animation's and ACL's hierarchical error metrics; plus the
  morph-target displacement of morphed meshes; or
* with ``metric="vertices"``, the skinned vertices themselves.

Each track is simplified (Ramer-Douglas-Peucker on the grid samples) with a
local tolerance derived from ``T`` and how far the track's effect reaches
down the hierarchy. The whole clip is then evaluated and the error measured;
if it exceeds ``T`` the local tolerances are halved and the reduction rerun,
so the reported error is always measured, never estimated.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..anim.interp import evaluate, slerp_pairs
from ..errors import AnimbakeError
from ..evaluate import Evaluation
from ..model import Channel, Clip, Model

#: Halvings of the local tolerances tried before keeping every key.
MAX_ROUNDS = 12
#: Doublings tried after a first round that is already within the bound.
MAX_LOOSEN = 2


@dataclass
class ReduceOptions:
    """Options of :func:`reduce_clip`."""

    #: World-space error bound in model units (0 = keep every frame).
    tolerance: float = 0.0
    #: "joints" (joints and points offset from them) or "vertices" (skinned vertices).
    metric: str = "joints"


@dataclass
class ReduceResult:
    clip: Clip
    #: (F, P) float64 errors measured at the grid after the reduction.
    errors: np.ndarray
    keys_before: dict = field(default_factory=dict)
    keys_after: dict = field(default_factory=dict)
    rounds: int = 0


# -- per-track simplification ---------------------------------------------

def _interp_errors(times, values, a, b, path):
    """Errors at keys a+1..b-1 of interpolating keys a and b."""
    t = times[a + 1:b]
    u = (t - times[a]) / (times[b] - times[a])
    if path == "rotation":
        q = slerp_pairs(np.repeat(values[a:a + 1], len(u), 0),
                        np.repeat(values[b:b + 1], len(u), 0), u)
        d = np.abs(np.einsum("ij,ij->i", q, values[a + 1:b]))
        return 2 * np.arccos(np.clip(d, -1.0, 1.0))
    v = values[a] * (1 - u)[:, None] + values[b] * u[:, None]
    return np.linalg.norm(v - values[a + 1:b], axis=1)


def _distance(path, x, y):
    if path == "rotation":
        d = np.abs(np.einsum("ij,j->i", x, y))
        return 2 * np.arccos(np.clip(d, -1.0, 1.0))
    return np.linalg.norm(x - y, axis=1)


def simplify(times: np.ndarray, values: np.ndarray, path: str, tol: float) -> np.ndarray:
    """Indices of the keys to keep so that interpolation stays within ``tol``.

    Parameters
    ----------
    times : (K,) float64; values : (K, C) float64
    tol : distance (rotation: angle in radians) allowed at every key

    Returns
    -------
    (M,) int64 sorted, always including the first and last key.
    """
    k = len(times)
    if k <= 2:
        return np.arange(k)
    keep = np.zeros(k, bool)
    keep[0] = keep[-1] = True
    stack = [(0, k - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        e = _interp_errors(times, values, a, b, path)
        i = int(np.argmax(e))
        if e[i] > tol:
            m = a + 1 + i
            keep[m] = True
            stack.append((a, m))
            stack.append((m, b))
    return np.flatnonzero(keep)


def _simplify_step(values: np.ndarray, path: str, tol: float) -> np.ndarray:
    """STEP keys: drop keys that repeat the previous kept value."""
    keep = [0]
    for i in range(1, len(values)):
        if _distance(path, values[i:i + 1], values[keep[-1]])[0] > tol:
            keep.append(i)
    return np.asarray(keep)


# -- reach of each node: how far an error travels ---------------------------

def _bone_lengths(model: Model) -> np.ndarray:
    """(N,) local length per node: farthest child offset or mesh half-extent."""
    rig = model.rig
    n = rig.count
    length = np.zeros(n)
    for c in range(n):
        p = rig.parents[c]
        if p >= 0:
            length[p] = max(length[p], float(np.linalg.norm(rig.matrix[c, :3, 3])))
    for i in range(n):
        mi = model.node_mesh[i]
        if mi >= 0 and model.node_skin[i] < 0:
            for prim in model.meshes[mi].primitives:
                if prim.vertex_count:
                    ext = prim.positions.max(0) - prim.positions.min(0)
                    length[i] = max(length[i], float(np.linalg.norm(ext)) / 2)
    for i in rig.order:  # leaves inherit their parent's length
        if length[i] == 0 and rig.parents[i] >= 0:
            length[i] = length[rig.parents[i]]
    length[length == 0] = 1.0
    return length


def probe_points(model: Model, world: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """World positions of every node's origin and its three offset points.

    Returns (F, N * 4, 3) float64.
    """
    f, n = world.shape[:2]
    local = np.zeros((n, 4, 4))
    local[:, :, 3] = 1.0
    for a in range(3):
        local[:, a + 1, a] = lengths
    pts = np.einsum("fnij,nkj->fnki", world[..., :3, :], local)
    return pts.reshape(f, n * 4, 3)


def _morph_points(model: Model, ev: Evaluation) -> np.ndarray:
    """(F, X, 3) morph displacement of morphed vertices, world-scaled (metric 'joints')."""
    out = []
    for inst in model.instances():
        w = ev.pose.weights.get(inst.node)
        if w is None:
            continue
        scale = np.linalg.norm(ev.world[:, inst.node, :3, :3], axis=1).max(1)  # (F,)
        for prim in model.meshes[inst.mesh].primitives:
            d = prim.targets.positions
            if d is None:
                continue
            disp = np.einsum("ft,tvc->fvc", w, d.astype(np.float64))
            out.append(disp * scale[:, None, None])
    if not out:
        return np.zeros((ev.times.size, 0, 3))
    return np.concatenate(out, 1)


def measure_points(ev: Evaluation, metric: str, lengths: np.ndarray) -> np.ndarray:
    """Points whose distance between two evaluations is the error. (F, P, 3) float64."""
    model = ev.model
    world = ev.world
    if metric == "vertices":
        parts = [d.positions.astype(np.float64) for inst in ev.instances
                 for d in ev.deform_cpu(inst, normals=False)]
        if not parts:
            return np.zeros((ev.times.size, 0, 3))
        return np.concatenate(parts, 1)
    return np.concatenate([probe_points(model, world, lengths), _morph_points(model, ev)], 1)


def _reach(model: Model, ref_world: np.ndarray, ref_pts: np.ndarray, lengths) -> np.ndarray:
    """(N,) world distance from each node's origin to its farthest descendant probe."""
    rig = model.rig
    n = rig.count
    f = ref_world.shape[0]
    pts = ref_pts[:, :n * 4].reshape(f, n, 4, 3)
    reach = np.zeros(n)
    desc = {i: [i] for i in range(n)}
    for i in reversed(rig.order):
        p = rig.parents[i]
        if p >= 0:
            desc[p] = desc[p] + desc[i]
    for i in range(n):
        o = ref_world[:, i, :3, 3][:, None, None, :]
        d = np.linalg.norm(pts[:, desc[i]] - o, axis=-1)
        reach[i] = float(d.max()) if d.size else lengths[i]
    return np.maximum(reach, 1e-9)


def reduce_clip(model: Model, source: Clip, resampled: Clip, grid: np.ndarray,
                opts: ReduceOptions) -> ReduceResult:
    """Reduce ``resampled`` (a clip of :func:`resample_clip`) under ``opts.tolerance``.

    The error is measured against ``source`` at the grid times.

    Raises
    ------
    AnimbakeError
        When the model's values are so large that the error cannot be
        measured in floating point.
    """
    with np.errstate(all="ignore"):  # extreme values are caught by the check below
        res = _reduce_clip(model, source, resampled, grid, opts)
    if not np.isfinite(res.errors).all():
        raise AnimbakeError(f"animation {source.index}: values too large to measure the "
                            "reduction error in floating point")
    return res


def _reduce_clip(model: Model, source: Clip, resampled: Clip, grid: np.ndarray,
                 opts: ReduceOptions) -> ReduceResult:
    lengths = _bone_lengths(model)
    ref_ev = Evaluation.from_clip(model, source, grid)
    ref_world = ref_ev.world
    ref = measure_points(ref_ev, opts.metric, lengths)
    before = _count(resampled)
    jpts = ref if opts.metric == "joints" else probe_points(model, ref_world, lengths)
    reach = _reach(model, ref_world, jpts, lengths)
    parent_scale = np.ones(model.rig.count)
    for i, p in enumerate(model.rig.parents):
        if p >= 0:
            parent_scale[i] = float(np.linalg.norm(ref_world[:, p, :3, :3], axis=1).max())
    morph_gain = _morph_gain(model, ref_world)
    tol = float(opts.tolerance)
    rounds = 0

    def attempt(scale):
        nonlocal rounds
        rounds += 1
        local = scale * tol
        clip = _keep_span(_reduce_tracks(model, resampled, local, reach, parent_scale,
                                         morph_gain), resampled)
        errors = np.linalg.norm(
            measure_points(Evaluation.from_clip(model, clip, grid), opts.metric, lengths) - ref,
            axis=-1)
        ok = errors.size == 0 or errors.max() <= tol
        return clip, errors, ok

    # the local tolerances are bounds, usually loose: halve them until the
    # measured error is within T, then try looser ones while it stays within T
    scale = 1.0
    clip, errors, ok = attempt(scale)
    while not ok and rounds < MAX_ROUNDS:
        scale *= 0.5
        clip, errors, ok = attempt(scale)
    if not ok:
        clip, errors, ok = attempt(0.0)
    elif tol > 0 and rounds == 1:
        for _ in range(MAX_LOOSEN):
            scale *= 2.0
            c2, e2, ok2 = attempt(scale)
            if not ok2 or _total(c2) >= _total(clip):
                break
            clip, errors = c2, e2
    return ReduceResult(clip, errors, before, _count(clip), rounds)


def _morph_gain(model: Model, world: np.ndarray) -> dict:
    """node -> world displacement per unit of weight error.

    |sum_t dw_t d_t| <= |dw|_2 * sqrt(sum_t max|d_t|^2) (Cauchy-Schwarz), and the
    simplifier bounds |dw|_2.
    """
    gain = {}
    for inst in model.instances():
        s = float(np.linalg.norm(world[:, inst.node, :3, :3], axis=1).max())
        g = 0.0
        for prim in model.meshes[inst.mesh].primitives:
            if prim.targets.positions is not None:
                g = max(g, float(np.sqrt((np.linalg.norm(prim.targets.positions, axis=2)
                                          .max(1) ** 2).sum())))
        gain[inst.node] = max(g * s, 1e-9)
    return gain


def _reduce_tracks(model, clip: Clip, tol: float, reach, parent_scale, morph_gain) -> Clip:
    rig = model.rig
    out = []
    for ch in clip.channels:
        n = ch.node
        if ch.path == "translation":
            t = tol / parent_scale[n]
            rest = rig.translation[n]
        elif ch.path == "rotation":
            t = tol / reach[n]
            rest = rig.rotation[n]
        elif ch.path == "scale":
            t = tol / reach[n]
            rest = rig.scale[n]
        else:
            t = tol / morph_gain.get(n, 1.0)
            rest = None
        v = ch.values
        if ch.interpolation == "CUBICSPLINE":  # not produced by resampling; keep as is
            out.append(ch)
            continue
        # float32 round-off is no change: it does not survive writing
        t = max(t, defaults.BAKE_EQUAL_EPS * max(1.0, float(np.abs(v).max())))
        # constant track: one key; equal to the rest pose: dropped
        dev = _distance(ch.path, v, v[0])
        if dev.max() <= t:
            if rest is not None and _distance(ch.path, v[:1], rest)[0] <= t and \
                    not rig.has_matrix[n]:
                continue
            out.append(Channel(n, ch.path, ch.interpolation, ch.times[:1], v[:1], ch.sampler))
            continue
        if tol == 0.0:  # tolerance 0 keeps every frame (only constant tracks shrink)
            idx = np.arange(ch.times.size)
        elif ch.interpolation == "STEP":
            idx = _simplify_step(v, ch.path, t)
        else:
            idx = simplify(ch.times, v, ch.path, t)
        out.append(Channel(n, ch.path, ch.interpolation, ch.times[idx], v[idx], ch.sampler))
    return Clip(clip.name, clip.index, out, list(clip.skipped))


def _keep_span(clip: Clip, full: Clip) -> Clip:
    """Keep the clip's start and end times: a reduced clip must not get shorter."""
    if not full.channels:
        return clip
    start, end = full.start, full.end
    if clip.channels and clip.start <= start and clip.end >= end:
        return clip
    if not clip.channels:
        # every track was the rest pose: keep the first one as a constant with
        # keys at start and end, so the animation and its duration survive
        ch = full.channels[0]
        v = evaluate(ch.interpolation, ch.path, ch.times, ch.values, np.array([start, end]))
        return Clip(clip.name, clip.index,
                    [Channel(ch.node, ch.path, "LINEAR" if ch.interpolation != "STEP" else "STEP",
                             np.array([start, end]), v, ch.sampler)], list(clip.skipped))
    chans = list(clip.channels)
    # extend the longest channel with its own (clamped) values at start/end
    i = max(range(len(chans)), key=lambda k: chans[k].times[-1] - chans[k].times[0])
    ch = chans[i]
    t, v = ch.times, ch.values
    if t[0] > start:
        t, v = np.concatenate([[start], t]), np.concatenate([v[:1], v])
    if t[-1] < end:
        t, v = np.concatenate([t, [end]]), np.concatenate([v, v[-1:]])
    chans[i] = Channel(ch.node, ch.path, ch.interpolation, t, v, ch.sampler)
    return Clip(clip.name, clip.index, chans, list(clip.skipped))


def _total(clip: Clip) -> int:
    return int(sum(ch.times.size for ch in clip.channels))


def _count(clip: Clip) -> dict:
    out = {"translation": 0, "rotation": 0, "scale": 0, "weights": 0}
    for ch in clip.channels:
        out[ch.path] += int(ch.times.size)
    return out
