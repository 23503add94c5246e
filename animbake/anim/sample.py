"""Sample whole clips at arrays of times, and build poses from them."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import Clip, Model, Rig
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


def pose_clip(model: Model, clip: Clip | None, times: np.ndarray) -> Pose:
    """Local TRS of every node of ``model`` at ``times`` under ``clip``.

    ``clip`` None gives the rest pose at every time.
    """
    rig: Rig = model.rig
    t = np.asarray(times, np.float64).reshape(-1)
    f, n = t.size, rig.count
    tr = np.broadcast_to(rig.translation, (f, n, 3)).copy()
    rot = np.broadcast_to(rig.rotation, (f, n, 4)).copy()
    sc = np.broadcast_to(rig.scale, (f, n, 3)).copy()
    animated = np.zeros(n, bool)
    samples = sample_clip(clip, t) if clip is not None else {}
    weights: dict[int, np.ndarray] = {}
    for node in range(n):
        mi = int(model.node_mesh[node])
        if mi >= 0 and len(model.meshes[mi].weights):
            # 3.7.2.2: node weights override mesh weights
            base = model.node_weights.get(node, model.meshes[mi].weights)
            weights[node] = np.broadcast_to(base, (f, len(base))).copy()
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
