"""Sample whole clips at arrays of times, and build poses from them.

:func:`sample_clip` and :func:`pose_clip` sample every channel of a clip in
one compiled call (:mod:`animbake.anim.compiled`); ``*_reference`` are the
numpy oracles (one :func:`~animbake.anim.interp.evaluate` per channel) that
the tests compare them with.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import Clip, Model, Rig
from . import compiled
from .interp import evaluate


def sample_clip(clip: Clip, times: np.ndarray) -> dict[tuple[int, str], np.ndarray]:
    """Sample every channel of ``clip`` at every time in one call.

    Parameters
    ----------
    clip : Clip
    times : (F,) float64
        Seconds; any order, any range (values clamp outside the keys).

    Returns
    -------
    dict mapping ``(node, path)`` to (F, C) float64: C = 3 for translation
    and scale, 4 for rotation (unit quaternions), T for weights. When one
    clip has two channels on the same property the later one wins.

    Example
    -------
    A translation channel with keys t=[0, 1], values [[0,0,0], [2,0,0]]
    sampled at [-1, 0.25, 5] gives [[0,0,0], [0.5,0,0], [2,0,0]].
    """
    return compiled.sample_clip(clip, times)


def sample_clip_reference(clip: Clip, times: np.ndarray) -> dict[tuple[int, str], np.ndarray]:
    """numpy oracle of :func:`sample_clip`: one ``evaluate`` per channel."""
    t = np.asarray(times, np.float64).reshape(-1)
    out: dict[tuple[int, str], np.ndarray] = {}
    for ch in clip.channels:
        out[(ch.node, ch.path)] = evaluate(ch.interpolation, ch.path, ch.times, ch.values, t)
    return out


@dataclass
class Pose:
    """Local transforms of every node at F times.

    Attributes
    ----------
    times : (F,) float64
    translation : (F, N, 3) float64
    rotation : (F, N, 4) float64 unit quaternions (x, y, z, w)
    scale : (F, N, 3) float64
    animated : (N,) bool
        Nodes whose TRS is driven by the clip; the others keep their rest
        matrix (exactly, also when it came from a ``matrix``).
    weights : dict node -> (F, T) float64
        Morph weights of every node with a mesh that has morph targets:
        animated, else the node's ``weights``, else the mesh's.
    """

    times: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray
    animated: np.ndarray
    weights: dict


def _base_pose(model: Model, t: np.ndarray):
    rig: Rig = model.rig
    f, n = t.size, rig.count
    tr = np.broadcast_to(rig.translation, (f, n, 3)).copy()
    rot = np.broadcast_to(rig.rotation, (f, n, 4)).copy()
    sc = np.broadcast_to(rig.scale, (f, n, 3)).copy()
    weights: dict[int, np.ndarray] = {}
    for node in range(n):
        mi = int(model.node_mesh[node])
        if mi >= 0 and len(model.meshes[mi].weights):
            # 3.7.2.2: node weights override mesh weights
            base = model.node_weights.get(node, model.meshes[mi].weights)
            weights[node] = np.broadcast_to(base, (f, len(base))).copy()
    return tr, rot, sc, weights


_TRS = {"translation": (0, 3), "rotation": (1, 4), "scale": (2, 3)}


def pose_clip(model: Model, clip: Clip | None, times: np.ndarray) -> Pose:
    """Local TRS of every node of ``model`` at ``times`` under ``clip``.

    ``clip`` None gives the rest pose at every time. The clip's samples are
    written straight into the pose's arrays, in one compiled call.
    """
    t = np.ascontiguousarray(np.asarray(times, np.float64).reshape(-1))
    f, n = t.size, model.rig.count
    tr, rot, sc, weights = _base_pose(model, t)
    animated = np.zeros(n, bool)
    if clip is None or not clip.channels:
        return Pose(t, tr, rot, sc, animated, weights)
    p = compiled.packed(clip)
    outs = [tr, rot, sc]
    outmeta = np.zeros((len(p.targets), 3), np.int64)
    for j, ((node, path), c) in enumerate(zip(p.targets, p.comps.tolist())):
        if not 0 <= node < n:
            raise ValueError(f"{path} channel targets node {node}; the model has {n} nodes")
        if path in _TRS:
            k, want = _TRS[path]
            if c != want:
                raise ValueError(f"{path} channel of node {node} has {c} components")
            outmeta[j] = (k, node * want, n * want)
            animated[node] = True
        elif path == "weights":
            # the animated weights replace the node's (F, T) array
            weights[node] = np.empty((f, c))
            outmeta[j] = (len(outs), 0, c)
            outs.append(weights[node])
        else:
            raise ValueError(f"unknown animation path {path!r}")
    compiled.sample_into(p, t, tuple(outs), outmeta)
    return Pose(t, tr, rot, sc, animated, weights)


def pose_clip_reference(model: Model, clip: Clip | None, times: np.ndarray) -> Pose:
    """numpy oracle of :func:`pose_clip` (via :func:`sample_clip_reference`)."""
    t = np.asarray(times, np.float64).reshape(-1)
    tr, rot, sc, weights = _base_pose(model, t)
    animated = np.zeros(model.rig.count, bool)
    samples = sample_clip_reference(clip, t) if clip is not None else {}
    for (node, path), v in samples.items():
        if path == "translation":
            tr[:, node] = v
        elif path == "rotation":
            rot[:, node] = v
        elif path == "scale":
            sc[:, node] = v
        elif path == "weights":
            weights[node] = v
            continue
        animated[node] = True
    return Pose(t, tr, rot, sc, animated, weights)
