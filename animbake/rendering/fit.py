"""The points the shot camera is fitted to: the clip's vertices, found cheaply.

The fit (:class:`animbake.rendering.camera.FitAccumulator`) depends only on the
extremes of a few linear functions of the points (their support along the
fit's directions, :meth:`FitAccumulator.support_keys`). Deforming every
vertex at every sample of a long clip costs more than the still it frames,
so the points are found in two passes:

1. **coarse**: every vertex, deformed by the compiled deformer at a few of
   the fit's sample times (at most ``defaults.CAMERA_COARSE_POINTS``
   positions); the ``defaults.CAMERA_CANDIDATES`` vertices highest along
   each support direction, over those times, are the candidates;
2. **fine**: only the candidates, deformed at every sample time, are added
   to the accumulator (exactly, in float64).

A mesh small enough (vertices x samples at most ``CAMERA_COARSE_POINTS``)
goes straight to the fine pass with every vertex. Both passes are plain
numpy over (frames, vertices) blocks; the deformation is the compiled
kernel's (morph targets, then linear blend skinning, or the node's matrix).

Input -> output example (a 60k-vertex character, 333 samples)::

    add_clip_vertices(acc, lambda t: Evaluation.create(model, "0", t), times)
    # coarse: 16 samples x 60,000 vertices; fine: 333 samples x <= 768 vertices
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .. import defaults
from ..deformed import raise_not_finite
from ..evaluate import Evaluation
from ..oracles import lbs as cpu  # morph and rigid: plain numpy (the deformer's own)
from ..skin.compiled import skin as lbs
from ..skin.weights import primitive_weights
from .camera import FitAccumulator

#: Frames evaluated at once (bounds the evaluation's memory).
_BLOCK = 64


def _positions(ev: Evaluation, inst, prim, pi: int, idx: np.ndarray | None) -> np.ndarray:
    """(F, n, 3) float32 world positions of vertices ``idx`` (None: all) of one primitive.

    The same deformation as :func:`animbake.skin.deformer.deform` (morph, then LBS
    by the compiled kernel, or the node's world matrix), on a vertex subset.
    """
    f = ev.times.size
    base = prim.positions if idx is None else prim.positions[idx]
    deltas = prim.targets.positions if prim.targets.count else None
    if deltas is not None and idx is not None:
        deltas = deltas[:, idx]
    wts = ev.morph_weights(inst)
    with np.errstate(all="ignore"):  # overflow is checked just below
        pos = base if deltas is None or wts is None or deltas.shape[0] == 0 else \
            cpu.morph(base, deltas, wts, f)
        if inst.skin is not None and prim.joints is not None:
            joints = prim.joints if idx is None else prim.joints[idx]
            weights = primitive_weights(prim)
            if idx is not None:
                weights = weights[idx]
            p, _, bad = lbs(np.ascontiguousarray(pos), None, np.ascontiguousarray(joints),
                            np.ascontiguousarray(weights), ev.skin_matrices(inst.skin))
            if bad is not None:
                vertex = int(bad[1] if idx is None else idx[bad[1]])
                raise_not_finite(ev.times, f"positions of node {inst.node} primitive {pi}, "
                                 "vertex", bad[0], vertex)
        else:
            p, _ = cpu.rigid(pos, None, ev.world[:, inst.node])
            # (the compiled skinning checks its own output: only the rigid path here)
            bad = np.argwhere(~np.isfinite(p).all(axis=2))
            if bad.size:
                f0, j = (int(v) for v in bad[0])
                raise_not_finite(ev.times, f"positions of node {inst.node} primitive {pi}, "
                                 "vertex", f0, int(j if idx is None else idx[j]))
    return p


def _primitives(ev: Evaluation):
    for inst in ev.instances:
        for pi, prim in enumerate(ev.model.meshes[inst.mesh].primitives):
            if prim.vertex_count:
                yield inst, pi, prim


def add_clip_vertices(acc: FitAccumulator, evaluate: Callable[[np.ndarray], Evaluation],
                      times: np.ndarray) -> None:
    """Add the drawn vertices of every primitive at ``times`` (S,) to ``acc``.

    ``evaluate(times)`` returns the :class:`Evaluation` of those times. The
    vertices added are the candidates of the coarse pass (module doc), or
    every vertex of a small mesh.
    """
    times = np.asarray(times, np.float64)
    if times.size == 0:
        return
    first = evaluate(times[:1])
    prims = list(_primitives(first))
    if not prims:
        return
    verts = sum(p.vertex_count for _, _, p in prims)
    if verts * times.size <= defaults.CAMERA_COARSE_POINTS:
        cand = [None] * len(prims)
    else:
        cand = _candidates(acc, evaluate, times, len(prims), verts)
    for i in range(0, times.size, _BLOCK):
        ev = evaluate(times[i:i + _BLOCK])
        for (inst, pi, prim), idx in zip(_primitives(ev), cand):
            acc.add(_positions(ev, inst, prim, pi, idx).reshape(-1, 3))


def _candidates(acc: FitAccumulator, evaluate, times: np.ndarray, nprims: int,
                verts: int) -> list[np.ndarray]:
    """Per primitive, the (n,) int64 vertex indices that may limit the fit.

    Every vertex at ``CAMERA_COARSE_POINTS // verts`` of ``times`` (evenly
    spread, the first and last included); along each support direction the
    ``CAMERA_CANDIDATES`` vertices with the highest values over those times.
    """
    coarse_n = max(2, min(times.size, defaults.CAMERA_COARSE_POINTS // max(verts, 1)))
    coarse = times[np.unique(np.round(np.linspace(0, times.size - 1, coarse_n)).astype(int))]
    keys = np.ascontiguousarray(acc.support_keys().T, np.float32)  # (K, 3)
    best: list[np.ndarray | None] = [None] * nprims
    for i in range(0, coarse.size, _BLOCK):
        ev = evaluate(coarse[i:i + _BLOCK])
        for j, (inst, pi, prim) in enumerate(_primitives(ev)):
            p = _positions(ev, inst, prim, pi, None)            # (F, V, 3)
            s = (keys @ p.reshape(-1, 3).T).reshape(len(keys), p.shape[0], -1).max(axis=1)
            best[j] = s if best[j] is None else np.maximum(best[j], s)  # (K, V)
    m = defaults.CAMERA_CANDIDATES
    out = []
    for s in best:
        if s.shape[1] <= m:
            out.append(np.arange(s.shape[1]))
            continue
        top = np.argpartition(-s, m - 1, axis=1)[:, :m]          # (K, m)
        out.append(np.unique(top))
    return out
