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
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..evaluate import Evaluation
from ..model import Clip, Model, MorphTargets
from ..skin.compiled import vertex_error
from ..skin.error_bound import joint_bounds, joint_spheres
from ..skin.weights import primitive_weights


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


@dataclass
class Frames:
    """What the error needs of one evaluation over F times (the vertices
    themselves stay in :class:`Measure`): independent of the vertex subset,
    so the source's frames serve both the key search and the final check.

    Attributes
    ----------
    times : (F,) float64
    world : (F, N, 4, 4) float64 world matrices of every node (the error
        kernel forms the skinning matrices from them)
    weights : dict node -> (F, T) float64 morph weights
    probes : (F, P, 3) float64 probe points of the nodes that move no vertex
        (metric "vertices") or of every node (metric "joints")
    """

    times: np.ndarray
    world: np.ndarray
    weights: dict
    probes: np.ndarray

    @property
    def nbytes(self) -> int:
        return int(self.world.nbytes + sum(a.nbytes for a in self.weights.values())
                   + self.probes.nbytes)

    def slice(self, a: int, b: int) -> "Frames":
        """Times ``a`` to ``b`` (views, no copy)."""
        return Frames(self.times[a:b], self.world[a:b],
                      {k: w[a:b] for k, w in self.weights.items()}, self.probes[a:b])


@dataclass
class _Prim:
    """One drawn primitive as the error kernel takes it."""

    node: int
    positions: np.ndarray  # (V, 3) float64
    deltas: np.ndarray | None  # (T, V, 3) float64 morph target position deltas
    joints: np.ndarray  # (V, K) int32 into ``nodes`` (rigid: zeros, K = 1)
    weights: np.ndarray  # (V, K) float32 normalised (rigid: ones)
    nodes: np.ndarray  # (J,) int32 the node of each joint (rigid: the mesh's node)
    inverse_bind: np.ndarray  # (J, 4, 4) float64 (rigid: identity)
    #: (J, 4) float64 per joint a bind sphere of its vertices (error_bound.joint_spheres),
    #: made on first use
    spheres: np.ndarray | None = None
    #: (V,) int64 how many of the primitive's vertices each one stands for (no morph
    #: targets: vertices with equal position, joints and weights, such as the copies
    #: at a UV seam, deform alike and are measured once); None: one each
    counts: np.ndarray | None = None


def _distinct(p: _Prim) -> _Prim:
    """``p`` with each set of vertices of equal position, joints and weights kept once
    (:attr:`_Prim.counts` says how many it stands for); as it is when none repeat."""
    key = np.ascontiguousarray(np.concatenate([p.positions, p.joints.astype(np.float64),
                                               p.weights.astype(np.float64)], 1))
    # equal rows hash alike: all hashes distinct means no row repeats (the usual case, cheap)
    h = np.zeros(key.shape[0], np.uint64)
    for col in key.view(np.uint64).T:
        h = (h ^ col) * np.uint64(0x9E3779B97F4A7C15)
        h ^= h >> np.uint64(29)
    if np.unique(h).size == h.size:
        return p
    rows = key.view(np.dtype((np.void, key.shape[1] * 8))).ravel()
    _, first, counts = np.unique(rows, return_index=True, return_counts=True)
    if first.size == key.shape[0]:
        return p
    keep = np.sort(first)  # in the primitive's own order
    counts = counts[np.argsort(first)]
    return dataclasses.replace(p, positions=p.positions[keep], joints=p.joints[keep],
                               weights=p.weights[keep], counts=counts.astype(np.int64))


class Measure:
    """The points of one metric: :meth:`frames` evaluates a clip at a set of
    times, :meth:`errors` gives the per-time max distance between two of them.

    ``subset=True`` measures on the vertex subset (used while choosing keys),
    ``False`` on every vertex (the final check and the report).
    """

    def __init__(self, model: Model, metric: str, subset: bool = True):
        self.full = model
        self.model = vertex_subset(model) if subset else model
        self.metric = metric
        self.extent = node_extent(model)
        n = model.rig.count
        if metric == "vertices":
            self.probe_nodes = np.flatnonzero(~moves_vertices(model))
        else:
            self.probe_nodes = np.arange(n)
        self.prims = self._prims()
        self.chunk_size = self.chunk()

    def _prims(self) -> list[_Prim]:
        out = []
        eye = np.eye(4)[None]
        for inst in self.model.instances():
            for prim in self.model.meshes[inst.mesh].primitives:
                v = prim.vertex_count
                if not v:
                    continue
                t = prim.targets.positions
                deltas = None if t is None or not t.size else t.astype(np.float64)
                node = np.array([inst.node], np.int32)
                if self.metric != "vertices":
                    if deltas is not None:
                        out.append(_Prim(inst.node, np.zeros((0, 3)), deltas,
                                         np.zeros((0, 1), np.int32),
                                         np.zeros((0, 1), np.float32), node, eye))
                    continue
                pos = prim.positions.astype(np.float64)
                if inst.skin is not None and prim.joints is not None:
                    s = self.model.skins[inst.skin]
                    out.append(_Prim(inst.node, pos, deltas, prim.joints.astype(np.int32),
                                     primitive_weights(prim), np.asarray(s.joints, np.int32),
                                     np.asarray(s.inverse_bind, np.float64)))
                else:
                    out.append(_Prim(inst.node, pos, deltas, np.zeros((v, 1), np.int32),
                                     np.ones((v, 1), np.float32), node, eye))
                if deltas is None:
                    out[-1] = _distinct(out[-1])
        return out

    def frames(self, clip: Clip | None, times: np.ndarray) -> Frames:
        """Evaluate ``clip`` (None: the rest pose) at ``times`` (F,) float64."""
        ev = Evaluation.from_clip(self.model, clip, times)
        weights = {}
        for p in self.prims:
            if p.deltas is not None and p.node not in weights:
                w = ev.pose.weights.get(p.node)
                if w is not None:
                    weights[p.node] = np.asarray(w, np.float64)
        nodes_ = self.probe_nodes
        if nodes_.size:
            w = ev.world[:, nodes_, :3, :]  # (F, n, 3, 4)
            o = w[..., 3]
            probes = np.concatenate([o] + [o + w[..., a] * self.extent[nodes_][:, None]
                                           for a in range(3)], 1)
        else:
            probes = np.zeros((times.size, 0, 3))
        return Frames(np.asarray(times, np.float64), ev.world, weights, probes)

    def errors(self, a: Frames, b: Frames, hist: np.ndarray | None = None,
               hist_scale: float = 0.0, floor: float | None = None) -> np.ndarray:
        """(F,) float64 max distance between the points of ``a`` and ``b``.

        ``hist`` (B,) int64: every point's distance is also counted into bin
        ``min(B - 1, floor(d * hist_scale))``. ``floor`` (no ``hist``): the
        skinned vertices that a per-joint bound shows cannot reach it are not
        measured (:mod:`animbake.skin.error_bound`), so the result is at most
        the full one and equal to it wherever that is at least ``floor``.
        """
        f = a.times.size
        out = np.zeros(f)
        if a.probes.shape[1]:
            _count(np.linalg.norm(a.probes - b.probes, axis=2), out, hist, hist_scale)
        for p in self.prims:
            wa, wb = a.weights.get(p.node), b.weights.get(p.node)
            if self.metric != "vertices":
                if wa is None and wb is None:
                    continue
                da = _disp(p.deltas, wa, f) * _axis_scale(a.world, p.node)[:, None, None]
                db = _disp(p.deltas, wb, f) * _axis_scale(b.world, p.node)[:, None, None]
                _count(np.linalg.norm(da - db, axis=2), out, hist, hist_scale)
                continue
            bound = None
            if p.deltas is None or (wa is None and wb is None):
                pa, pb = p.positions, None
                if floor is not None and hist is None:
                    if p.spheres is None:
                        p.spheres = joint_spheres(p.positions, p.joints, p.weights,
                                                  p.nodes.size)
                    bound = joint_bounds(a.world, b.world, p.nodes, p.inverse_bind, p.spheres)
            else:
                pa = p.positions + _disp(p.deltas, wa, f)
                pb = p.positions + _disp(p.deltas, wb, f)
            np.maximum(out, vertex_error(pa, pb, p.joints, p.weights, a.world, b.world,
                                         p.nodes, p.inverse_bind, hist, hist_scale, bound,
                                         0.0 if floor is None else floor,
                                         p.counts if pb is None and pa.ndim == 2 else None),
                       out=out)
        return out

    def chunk(self) -> int:
        """Times per evaluation so that its largest array (the world matrices, or
        a morphed primitive's positions) stays within defaults.REDUCE_CHUNK_BYTES."""
        per = max([self.model.rig.count * 128, self.probe_nodes.size * 96]
                  + [p.deltas.shape[1] * 24 for p in self.prims if p.deltas is not None])
        return max(16, defaults.REDUCE_CHUNK_BYTES // max(1, per))


def _axis_scale(world: np.ndarray, node: int) -> np.ndarray:
    """(F,) float64 largest axis length of a node's world matrix."""
    return np.linalg.norm(world[:, node, :3, :3], axis=1).max(1)


def _disp(deltas: np.ndarray, w: np.ndarray | None, f: int) -> np.ndarray:
    """(F, V, 3) float64 morph displacement ``sum_t w_t * delta_t`` (zeros without weights)."""
    if w is None:
        return np.zeros((f,) + deltas.shape[1:])
    return np.einsum("ft,tvc->fvc", w, deltas)


def _count(e: np.ndarray, out: np.ndarray, hist, scale: float) -> None:
    """Fold (F, P) distances into the per-time max ``out`` and the histogram."""
    if not e.size:
        return
    e = np.where(np.isnan(e), np.inf, e)
    np.maximum(out, e.max(1), out=out)
    if hist is not None:
        b = np.minimum(e.reshape(-1) * scale, hist.size - 1)
        hist += np.bincount(b.astype(np.int64), minlength=hist.size)
