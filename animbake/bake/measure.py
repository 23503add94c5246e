"""Where the reduction error is measured: points whose world-space distance
between the source and the reduced animation is the error.

Input -> output example::

    CesiumMan, metric "vertices": 3273 skinned vertices
    -> a measuring subset of 131 vertices (per joint: the vertex it weighs
       most and the farthest vertex it moves; the bounding-box extremes; per
       morph target its largest delta; 64 spread ones), used while keys are
       chosen; the final check uses every vertex

Metrics:

* ``vertices`` (default): the skinned and morphed vertices of every drawn
  primitive, plus origin-and-offset probes of the nodes that move no vertex
  (cameras, empties, attachment points);
* ``joints``: every node's origin and three points offset from it along its
  local axes by its *extent* (the farthest child, the farthest vertex the
  node moves as a joint, the half-size of a mesh it carries), so a joint that
  moves far-away vertices is measured as far away as they are; plus the
  morph displacement of morphed vertices.

Everything here walks the hierarchy once (linear in the node count).
"""

from __future__ import annotations

import dataclasses
import weakref

import numpy as np

from .. import defaults
from ..evaluate import Evaluation
from ..model import Clip, Model, MorphTargets


def node_extent(model: Model) -> np.ndarray:
    """(N,) float64 length of each node's offset probes (model units, local).

    The largest of: the farthest child offset, the farthest vertex the node
    moves as a skin joint (bind pose), half the diagonal of a rigid mesh it
    carries. Leaves without any inherit their parent's; 1 where nothing gives one.
    """
    rig = model.rig
    n = rig.count
    length = np.zeros(n)
    if n == 0:
        return length
    par = np.asarray(rig.parents)
    has_p = par >= 0
    off = np.linalg.norm(rig.matrix[:, :3, 3], axis=1)
    np.maximum.at(length, par[has_p], off[has_p])
    for inst in model.instances():
        for prim in model.meshes[inst.mesh].primitives:
            if not prim.vertex_count:
                continue
            pos = prim.positions.astype(np.float64)
            if inst.skin is not None and prim.joints is not None:
                skin = model.skins[inst.skin]
                with np.errstate(all="ignore"):
                    bind = np.linalg.inv(skin.inverse_bind)[:, :3, 3]  # (J, 3) joint at bind
                for k in range(prim.joints.shape[1]):
                    j = prim.joints[:, k].astype(np.int64)
                    ok = (prim.weights[:, k] > 0) & (j < len(skin.joints))
                    if not ok.any():
                        continue
                    d = np.linalg.norm(pos[ok] - bind[j[ok]], axis=1)
                    np.maximum.at(length, skin.joints[j[ok]], np.nan_to_num(d))
            else:
                ext = pos.max(0) - pos.min(0)
                length[inst.node] = max(length[inst.node], float(np.linalg.norm(ext)) / 2)
    for i in rig.order:  # parents before children: leaves inherit their parent's length
        if length[i] == 0 and par[i] >= 0:
            length[i] = length[par[i]]
    length[~np.isfinite(length) | (length == 0)] = 1.0
    return length


def moves_vertices(model: Model) -> np.ndarray:
    """(N,) bool: nodes whose motion moves a drawn vertex (joints, mesh nodes, ancestors)."""
    n = model.rig.count
    mark = np.zeros(n, bool)
    for inst in model.instances():
        if inst.skin is not None:
            mark[model.skins[inst.skin].joints] = True
        else:
            mark[inst.node] = True
    par = model.rig.parents
    for i in reversed(model.rig.order):  # children before parents
        if mark[i] and par[i] >= 0:
            mark[par[i]] = True
    return mark


def _subset_indices(model: Model, inst, prim) -> np.ndarray:
    v = prim.vertex_count
    pos = prim.positions
    idx = [pos.argmin(0), pos.argmax(0)]
    if inst.skin is not None and prim.joints is not None:
        skin = model.skins[inst.skin]
        with np.errstate(all="ignore"):
            bind = np.linalg.inv(skin.inverse_bind)[:, :3, 3]
        k = prim.joints.shape[1]
        vert = np.repeat(np.arange(v), k)
        j = prim.joints.reshape(-1).astype(np.int64)
        w = prim.weights.reshape(-1).astype(np.float64)
        ok = (w > 0) & (j < len(skin.joints))
        vert, j, w = vert[ok], j[ok], w[ok]
        if vert.size:
            d = np.nan_to_num(np.linalg.norm(pos[vert] - bind[j], axis=1))
            for key in (w, d):  # per joint: the heaviest and the farthest vertex
                o = np.lexsort((key, j))
                last = np.concatenate([j[o][1:] != j[o][:-1], [True]])
                idx.append(vert[o][last])
    if prim.targets.positions is not None and prim.targets.positions.size:
        idx.append(np.linalg.norm(prim.targets.positions, axis=2).argmax(1))
    idx.append(np.linspace(0, v - 1, min(v, defaults.REDUCE_SPREAD_VERTICES)).astype(np.int64))
    return np.unique(np.concatenate([np.asarray(i, np.int64).reshape(-1) for i in idx]))


_SUBSETS: dict = {}  # id(model) -> subset model, dropped when the model is collected


def vertex_subset(model: Model) -> Model:
    """``model`` with every drawn primitive cut to its measuring subset of vertices
    (computed once per model)."""
    key = id(model)
    hit = _SUBSETS.get(key)
    if hit is not None and hit[0]() is model:
        return hit[1]
    sub = _vertex_subset(model)
    _SUBSETS[key] = (weakref.ref(model), sub)
    weakref.finalize(model, _SUBSETS.pop, key, None)
    return sub


def _vertex_subset(model: Model) -> Model:
    meshes = list(model.meshes)
    done = set()
    for inst in model.instances():
        if inst.mesh in done:
            continue
        done.add(inst.mesh)
        mesh = model.meshes[inst.mesh]
        prims = []
        for prim in mesh.primitives:
            if not prim.vertex_count:
                prims.append(prim)
                continue
            ix = _subset_indices(model, inst, prim)
            t = prim.targets
            prims.append(dataclasses.replace(
                prim, positions=prim.positions[ix], normals=None, tangents=None, texcoords=[],
                colors=None, indices=None,
                joints=None if prim.joints is None else prim.joints[ix],
                weights=None if prim.weights is None else prim.weights[ix],
                targets=MorphTargets(t.count, None if t.positions is None
                                     else t.positions[:, ix])))
        meshes[inst.mesh] = dataclasses.replace(mesh, primitives=prims)
    return dataclasses.replace(model, meshes=meshes)


class Measure:
    """The points of one metric, evaluated for a clip at a set of times.

    ``subset=True`` measures on the vertex subset (used while choosing keys),
    ``False`` on every vertex (the final check and the report).
    """

    def __init__(self, model: Model, metric: str, subset: bool = True):
        self.model = vertex_subset(model) if subset else model
        self.metric = metric
        self.extent = node_extent(model)
        n = model.rig.count
        if metric == "vertices":
            self.probe_nodes = np.flatnonzero(~moves_vertices(model))
        else:
            self.probe_nodes = np.arange(n)
        self.chunk_size = self.chunk()

    def points(self, clip: Clip | None, times: np.ndarray) -> np.ndarray:
        """(F, P, 3) float32 world positions of the measured points."""
        ev = Evaluation.from_clip(self.model, clip, times)
        parts = []
        nodes = self.probe_nodes
        if nodes.size:
            w = ev.world[:, nodes, :3, :]  # (F, n, 3, 4)
            o = w[..., 3]
            parts.append(o)
            for a in range(3):
                parts.append(o + w[..., a] * self.extent[nodes][:, None])
        for inst in ev.instances:
            if self.metric == "vertices":
                for d in ev.deform_cpu(inst, normals=False):
                    parts.append(d.positions)
            else:
                parts.extend(_morph_points(ev, inst))
        if not parts:
            return np.zeros((times.size, 0, 3), np.float32)
        if len(parts) == 1:
            return parts[0].astype(np.float32, copy=False)
        # astype copies by default: the float32 vertex arrays need no copy before the
        # one that concatenate makes
        return np.concatenate([p.astype(np.float32, copy=False) for p in parts], 1)

    def chunk(self) -> int:
        """Times per evaluation so one chunk stays within defaults.REDUCE_CHUNK_POINTS."""
        p = max(1, self.points(None, np.zeros(1)).shape[1] + 4 * self.model.rig.count)
        return max(16, defaults.REDUCE_CHUNK_POINTS // p)


def _morph_points(ev: Evaluation, inst) -> list:
    w = ev.pose.weights.get(inst.node)
    if w is None:
        return []
    scale = np.linalg.norm(ev.world[:, inst.node, :3, :3], axis=1).max(1)  # (F,)
    out = []
    for prim in ev.model.meshes[inst.mesh].primitives:
        d = prim.targets.positions
        if d is None:
            continue
        disp = np.einsum("ft,tvc->fvc", w, d.astype(np.float64))
        out.append(disp * scale[:, None, None])
    return out
