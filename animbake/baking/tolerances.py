"""Per-track tolerances: how far a unit of each track's error moves a point.

Input -> output example::

    CesiumMan, T = 0.1% of the diagonal (model units)
    -> per node: translation T / parent world scale; rotation and scale
       T / reach (the farthest descendant point from the node's origin, in
       radians per model unit); morph weights T / the largest displacement
       a unit of weight makes

A track refined within ``T * unit`` moves no point by more than about T;
the search (:mod:`animbake.baking.search`) then scales all of them together.
Linear in the node count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..evaluate import Evaluation
from ..model import Channel, Clip, Model
from .measure import Measure


@dataclass
class TrackUnits:
    """The tolerance of each track per unit of T.

    Attributes
    ----------
    translation : (N,) float64 per node, 1 / its parent's world scale
    rotation, scale : (N,) float64 per node, 1 / its reach
    weights : dict node -> float, 1 / the largest displacement a unit of weight makes
    weights_spread : dict node -> float, the farthest a vertex moves when every
        weight changes by 1 (model units): what rounding all weights by a half
        step moves it at most
    """

    translation: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray
    weights: dict
    weights_spread: dict

    def of(self, ch: Channel) -> float:
        """The tolerance of channel ``ch`` per unit of T."""
        if ch.path == "weights":
            return self.weights.get(ch.node, 1.0)
        return float(getattr(self, ch.path)[ch.node])

    def spread(self, node: int) -> float:
        """:attr:`weights_spread` of ``node`` (inf where it has no morph targets)."""
        return self.weights_spread.get(node, np.inf)


def track_units(model: Model, clip: Clip, times: np.ndarray, meas: Measure) -> TrackUnits:
    """Per node: the tolerance of each path per unit of T (linear in the node count),
    from the world matrices at up to ``defaults.REDUCE_HEURISTIC_FRAMES`` of ``times`` (F,)."""
    rig = model.rig
    n = rig.count
    # a bounded number of frames: (F, N, 4, 4) world matrices must fit in memory
    cap = max(8, min(defaults.REDUCE_HEURISTIC_FRAMES,
                     16 * defaults.REDUCE_CHUNK_BYTES // max(1, 128 * n)))
    if times.size > cap:
        times = times[np.linspace(0, times.size - 1, cap).astype(np.int64)]
    world = Evaluation.from_clip(model, clip, times).world
    scale = np.linalg.norm(world[:, :, :3, :3], axis=2).max(axis=(0, 2)) if n else np.zeros(0)
    par = np.asarray(rig.parents)
    parent_scale = np.ones(n)
    has_p = par >= 0
    parent_scale[has_p] = scale[par[has_p]]
    reach = _reach(rig, world[:, :, :3, 3], scale, meas.extent)
    gain, spread = _morph_gain(model, scale)
    return TrackUnits(translation=1.0 / np.maximum(parent_scale, 1e-12), rotation=1.0 / reach,
                      scale=1.0 / reach,
                      weights={k: 1.0 / max(v, 1e-9) for k, v in gain.items()},
                      weights_spread=spread)


def _reach(rig, origin: np.ndarray, scale: np.ndarray, extent: np.ndarray) -> np.ndarray:
    """(N,) float64 farthest descendant probe from each node's origin, bounded
    through the children by the triangle inequality: r_p >= max_f |o_c - o_p| + r_c.

    origin : (F, N, 3) world origins; scale : (N,) world scales; extent : (N,) probe lengths.
    """
    n = rig.count
    par = np.asarray(rig.parents)
    has_p = par >= 0
    reach = extent * np.maximum(scale, 1e-12)
    dist = np.zeros(n)
    if n:
        dist[has_p] = np.linalg.norm(origin[:, has_p] - origin[:, par[has_p]], axis=2).max(0)
    reach = reach.tolist()
    for i in reversed(rig.order.tolist()):
        p = par[i]
        if p >= 0:
            r = dist[i] + reach[i]
            if r > reach[p]:
                reach[p] = r
    return np.maximum(np.asarray(reach), 1e-9)


def _morph_gain(model: Model, scale: np.ndarray) -> tuple[dict, dict]:
    """Per morphed node: (the largest displacement a unit weight vector makes,
    the farthest a vertex moves when every weight changes by 1), world units."""
    gain, spread = {}, {}
    for inst in model.instances():
        g = l1 = 0.0
        for prim in model.meshes[inst.mesh].primitives:
            d = prim.targets.positions
            if d is not None and d.size:
                norm = np.linalg.norm(d, axis=2)  # (T, V)
                g = max(g, float(np.sqrt((norm.max(1) ** 2).sum())))
                l1 = max(l1, float(norm.sum(0).max()))
        gain[inst.node] = max(gain.get(inst.node, 0.0), g * float(scale[inst.node]))
        spread[inst.node] = max(spread.get(inst.node, 0.0), l1 * float(scale[inst.node]))
    return gain, spread
