"""``bake -o --compress meshopt``: write EXT_meshopt_compression within the bound.

Input -> output example::

    Fox.glb, reduced clips, tolerance 0.011 (model units)
    -> tries precisions from coarse to fine (rotations 12 -> 16 bits,
       positions 14 -> 18 bits, ...), writes each, decodes it as any reader
       would, and keeps the first whose error against the source -- measured
       on every vertex at 60 fps and at every key -- is within the tolerance;
       the last rung is exact geometry and 16-bit rotations, then everything
       exact.

The error is always measured on what a decoder reads back, so the
quantisation of the filters is inside the reported figure.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from ..evaluate import Evaluation, frame_times
from ..io import load
from ..io.meshopt_write import MeshoptOptions
from ..io.writer import WriteReport, write_model
from ..model import Model
from ..skin.deformer import make_deformer

#: (rotation bits, float mantissa bits, position, texcoord, weight, normal bits),
#: coarse to fine; None is exact
LADDER = [(12, 16, 14, 12, 8, 10), (14, 18, 14, 12, 10, 12), (16, 20, 16, 14, 12, 14),
          (16, 23, 18, 16, 14, 16), (16, 23, None, None, None, None),
          (None, 23, None, None, None, None)]

#: frames per second of the check (on top of every key of source and output)
CHECK_FPS = 60.0
#: the check measures every PROBE-th time of each clip first (early exit), then the rest
PROBE = 16


def decoded_error(source: Model, out: Model, indices: list[int], out_indices: list[int],
                  remap: dict | None = None, chunk: int = 128,
                  stop_above: float = float("inf")) -> float:
    """Largest distance of any drawn vertex between ``source`` and the decoded
    output ``out``, over the 60 fps grid and the key times of each clip.

    Both models have the same drawn primitives; ``remap`` gives, for a
    primitive whose vertices the writer merged or reordered, the output
    vertex of each source vertex (:attr:`WriteReport.vertex_remap`). The
    measurement stops once the error is over ``stop_above`` (a precision
    that fails needs no exact figure)."""
    worst = 0.0
    out, maps = _aligned(out, _vertex_maps(source, out, remap or {}))
    grids = []
    for i, j in zip(indices, out_indices):
        src, dec = source.clips[i], out.clips[j]
        parts = [frame_times(src.start, src.end, CHECK_FPS)]
        parts += [c.times for c in src.channels] + [c.times for c in dec.channels]
        t = np.unique(np.concatenate(parts))
        grids.append((src, dec, t[(t >= src.start) & (t <= src.end)]))
    # every PROBE-th time of every clip first: a precision that fails is
    # usually seen there, before the rest of the grid is deformed
    probe = [(src, dec, t[::PROBE]) for src, dec, t in grids]
    rest = [(src, dec, np.delete(t, np.s_[::PROBE])) for src, dec, t in grids]
    with make_deformer("cpu", source) as ds, make_deformer("cpu", out) as do:
        for src, dec, t in probe + rest:
            for s in range(0, t.size, chunk):
                tt = t[s:s + chunk]
                a = [p.positions for _, prims in ds.deform(Evaluation.from_clip(source, src, tt),
                                                             normals=False) for p in prims]
                b = [p.positions for _, prims in do.deform(Evaluation.from_clip(out, dec, tt),
                                                             normals=False) for p in prims]
                for x, y, mp in zip(a, b, maps):
                    if x.size:
                        worst = max(worst, _max_distance(x, y, mp))
                if worst > stop_above:
                    return worst
    return worst


def _aligned(out: Model, maps: list) -> tuple[Model, list]:
    """``out`` with every remapped primitive without morph targets given the
    vertices of the source, in its order (vertex k: the output's ``mp[k]``),
    and the maps left (None where aligned).

    Skinning works vertex by vertex, so the aligned primitive deforms to
    exactly the output's deformed positions at the source's vertices: one
    gather of the attributes instead of one of every frame's positions."""
    out = copy.copy(out)
    out.meshes = list(out.meshes)
    left = []
    k = 0
    done: set[int] = set()  # meshes aligned (an instance after the first: already)
    for inst in out.instances():
        first = inst.mesh not in done
        done.add(inst.mesh)
        if first:
            mesh = out.meshes[inst.mesh] = copy.copy(out.meshes[inst.mesh])
            mesh.primitives = list(mesh.primitives)
        mesh = out.meshes[inst.mesh]
        for p, prim in enumerate(mesh.primitives):
            mp = maps[k]
            k += 1
            if mp is None or prim.targets.count:
                left.append(mp)
                continue
            if not first:
                left.append(None)
                continue
            take = (lambda a: None if a is None else np.ascontiguousarray(a[mp]))
            mesh.primitives[p] = dataclasses.replace(
                prim, positions=take(prim.positions), normals=take(prim.normals),
                tangents=take(prim.tangents), texcoords=[take(t) for t in prim.texcoords],
                colors=take(prim.colors), joints=take(prim.joints), weights=take(prim.weights),
                indices=None)  # the check deforms vertices and draws nothing
            left.append(None)
    return out, left


def _max_distance(x: np.ndarray, y: np.ndarray, mp: np.ndarray | None) -> float:
    """Largest distance between ``x[f, k]`` and ``y[f, mp[k]]`` (``y[f, k]``
    when ``mp`` is None), exactly as float64 would give it.

    x : (F, V, 3) float32, y : (F, V', 3) float32, mp : (V,) int64 or None.
    The squared distances are first taken in float32 (a relative error
    under 1e-6); the frames whose float32 maximum comes within 1e-5 of the
    largest are then measured again in float64, so the figure is the exact one."""
    if mp is not None:  # a 12-byte element per vertex: one gather of whole vertices
        y = np.take(np.ascontiguousarray(y).view(np.dtype((np.void, 12))), mp, axis=1)
        y = y.view(np.float32).reshape(x.shape)
    per_frame = np.empty(x.shape[0], np.float32)  # (F,) largest squared distance
    d = np.empty((8,) + x.shape[1:], np.float32)  # 8 frames at a time: stays in cache
    s = np.empty(d.shape[:2], np.float32)
    for f0 in range(0, x.shape[0], 8):
        n = min(8, x.shape[0] - f0)
        dd, ss = d[:n], s[:n]
        np.subtract(x[f0:f0 + n], y[f0:f0 + n], out=dd)
        np.multiply(dd, dd, out=dd)
        np.add(dd[..., 0], dd[..., 1], out=ss)
        np.add(ss, dd[..., 2], out=ss)
        per_frame[f0:f0 + n] = ss.max(1)
    top = float(per_frame.max())
    if not np.isfinite(top):
        return float("inf") if not np.isnan(top) else float("nan")
    again = np.flatnonzero(per_frame >= top * (1 - 1e-5))
    e = np.subtract(x[again], y[again], dtype=np.float64)
    return float(np.sqrt(np.einsum("fvc,fvc->fv", e, e).max()))


def _vertex_maps(source: Model, out: Model, remap: dict) -> list:
    """Per drawn primitive: None (same vertices), or (V,) the output vertex of each
    source vertex."""
    maps = []
    for inst_s, inst_o in zip(source.instances(), out.instances()):
        for p, (ps, po) in enumerate(zip(source.meshes[inst_s.mesh].primitives,
                                         out.meshes[inst_o.mesh].primitives)):
            r = remap.get((inst_s.mesh, p))
            if r is None:
                if ps.vertex_count != po.vertex_count:
                    raise AnimbakeError("compressed output: a primitive's vertices changed")
                maps.append(None)
            else:
                maps.append(np.asarray(r, np.int64))  # source vertex k -> output r[k]
    return maps


def write_meshopt(model: Model, output: str, clips: dict, inputs, tolerance: float,
                  renormalize_weights: bool, quantized: dict) -> tuple[WriteReport, float]:
    """Write ``output`` compressed at the coarsest precision of :data:`LADDER`
    whose decoded error is within ``tolerance``; returns the write report and
    that measured error (of the finest rung when none is within it)."""
    live = [c.index for c in model.clips if not c.broken]
    rungs = LADDER if tolerance > 0 else LADDER[-1:]
    memo: dict = {}  # what the rungs share (same triangles, same streams): encoded once
    for k, (rb, fb, pb, tb, wb, nb) in enumerate(rungs):
        opts = MeshoptOptions(rotation_bits=rb, float_bits=fb, position_bits=pb,
                              texcoord_bits=tb, weight_bits=wb, normal_bits=nb, memo=memo)
        rep = write_model(model, output, clips, inputs, renormalize_weights=renormalize_weights,
                          quantized=quantized, compress=opts)
        out = load(output)
        alive = [c.index for c in out.clips if not c.broken]
        last = k == len(rungs) - 1
        limit = float("inf") if last else tolerance * defaults.COMPRESS_TOLERANCE_SLACK
        err = decoded_error(model, out, live, alive, rep.vertex_remap, stop_above=limit) \
            if len(alive) == len(live) else 0.0
        if err <= tolerance * defaults.COMPRESS_TOLERANCE_SLACK or last:
            return rep, err
    raise AssertionError("unreachable")
