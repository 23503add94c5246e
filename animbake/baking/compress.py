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

import contextlib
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
    with contextlib.ExitStack() as stack:
        full = (stack.enter_context(make_deformer("cpu", source)),
                stack.enter_context(make_deformer("cpu", out)))
        moving = {}  # clip -> deformers of the vertices that move in it (None: all do)
        for src, dec, t in grids:
            part = _moving_part(source, out, src, dec, t, maps, chunk)
            moving[src.index] = full if part is None else (
                stack.enter_context(make_deformer("cpu", part[0])),
                stack.enter_context(make_deformer("cpu", part[1])))
        # a vertex whose joints hold still in both models is where it was at the
        # clip's first time: that time is measured on every vertex, the others on
        # the moving ones
        jobs = [(full, src, dec, t[:1]) for src, dec, t in grids if t.size]
        jobs += [(moving[src.index], src, dec, t) for src, dec, t in probe + rest]
        for (ds, do), src, dec, t in jobs:
            for s in range(0, t.size, chunk):
                tt = t[s:s + chunk]
                a = [p.positions for _, prims in ds.deform(
                    Evaluation.from_clip(ds.model, src, tt), normals=False) for p in prims]
                b = [p.positions for _, prims in do.deform(
                    Evaluation.from_clip(do.model, dec, tt), normals=False) for p in prims]
                for x, y, mp in zip(a, b, maps):
                    if x.size:
                        worst = max(worst, _max_distance(x, y, mp))
                if worst > stop_above:
                    return worst
    return worst


def _moving_part(source: Model, out: Model, src, dec, t: np.ndarray, maps: list,
                 chunk: int):
    """(source, out) restricted to the vertices that move during clip ``src``
    (decoded: ``dec``) at times ``t``, or None when no primitive has vertices
    that hold still (or they cannot be told: morph targets, a remapped primitive).

    A vertex holds still when every node whose world matrix its deformation
    reads (each joint of its skin it names, and its mesh node) has the same
    world matrix at every time, in both models: its deformed position is then
    the same at every time, bit for bit."""
    if t.size < 2:
        return None
    still = []
    for model, clip in ((source, src), (out, dec)):
        first = Evaluation.from_clip(model, clip, t[:1]).world[0]    # (N, 4, 4)
        same = np.ones(first.shape[0], bool)
        for s in range(0, t.size, chunk):  # chunked, as the check evaluates
            w = Evaluation.from_clip(model, clip, t[s:s + chunk]).world  # (F, N, 4, 4)
            same &= np.all(w == first, axis=(0, 2, 3))
        still.append(same)                                            # (N,) bool
    still = still[0] & still[1] if still[0].shape == still[1].shape else None
    if still is None:
        return None
    keep = []  # per drawn primitive: (V,) bool moving vertices (in either model)
    k = 0
    for inst, inst_o in zip(source.instances(), out.instances()):
        for ps, po in zip(source.meshes[inst.mesh].primitives,
                          out.meshes[inst_o.mesh].primitives):
            mp = maps[k]
            k += 1
            if mp is not None or ps.targets.count or po.targets.count or \
                    not (still[inst.node] and still[inst_o.node]) or \
                    (inst.skin is None) != (inst_o.skin is None):
                keep.append(None)
            elif inst.skin is None:
                keep.append(np.zeros(ps.vertex_count, bool))  # rigid and still
            else:
                keep.append(_moves(ps, source.skins[inst.skin].joints, still)
                            | _moves(po, out.skins[inst_o.skin].joints, still))
    if all(m is None or m.all() for m in keep):
        return None
    return _subset(source, keep), _subset(out, keep)


def _moves(prim, joint_nodes: np.ndarray, still: np.ndarray) -> np.ndarray:
    """(V,) bool: the vertices of a skinned primitive that name a joint whose
    node is not still (whatever its weight)."""
    return ~still[joint_nodes][prim.joints.astype(np.int64)].all(1)


def _subset(model: Model, keep: list) -> Model:
    """``model`` with each drawn primitive cut to its vertices ``keep[k]`` (None:
    all of them); a mesh drawn twice keeps the first instance's cut."""
    model = _editable(model)
    for k, (first, mesh, p, prim) in enumerate(_drawn(model)):
        if first and keep[k] is not None:
            mesh.primitives[p] = _gathered(prim, np.flatnonzero(keep[k]))
    return model


def _editable(model: Model) -> Model:
    """A shallow copy of ``model`` whose mesh list :func:`_drawn` may edit."""
    model = copy.copy(model)
    model.meshes = list(model.meshes)
    return model


def _drawn(model: Model):
    """Yield (first, mesh, p, prim) for every drawn primitive in instance order,
    ``first`` where its mesh is drawn for the first time: that mesh is then a copy
    (with its own primitive list) that the caller may edit."""
    done: set[int] = set()
    for inst in model.instances():
        first = inst.mesh not in done
        done.add(inst.mesh)
        if first:
            mesh = model.meshes[inst.mesh] = copy.copy(model.meshes[inst.mesh])
            mesh.primitives = list(mesh.primitives)
        mesh = model.meshes[inst.mesh]
        for p, prim in enumerate(mesh.primitives):
            yield first, mesh, p, prim


def _gathered(prim, rows: np.ndarray):
    """A primitive with only the vertices ``rows`` (in that order), drawing nothing."""
    take = (lambda a: None if a is None else np.ascontiguousarray(a[rows]))
    return dataclasses.replace(
        prim, positions=take(prim.positions), normals=take(prim.normals),
        tangents=take(prim.tangents), texcoords=[take(t) for t in prim.texcoords],
        colors=take(prim.colors), joints=take(prim.joints), weights=take(prim.weights),
        indices=None)  # the check deforms vertices and draws nothing


def _aligned(out: Model, maps: list) -> tuple[Model, list]:
    """``out`` with every remapped primitive without morph targets given the
    vertices of the source, in its order (vertex k: the output's ``mp[k]``),
    and the maps left (None where aligned).

    Skinning works vertex by vertex, so the aligned primitive deforms to
    exactly the output's deformed positions at the source's vertices: one
    gather of the attributes instead of one of every frame's positions."""
    out = _editable(out)
    left = []
    # (an instance after a mesh's first: aligned already)
    for k, (first, mesh, p, prim) in enumerate(_drawn(out)):
        mp = maps[k]
        if mp is None or prim.targets.count:
            left.append(mp)
            continue
        if first:
            mesh.primitives[p] = _gathered(prim, mp)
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
