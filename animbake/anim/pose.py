"""The pose: local transforms of every node at F times, and the rest pose it
starts from (shared by the compiled sampler and its numpy oracle)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model import Model, Rig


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


def base_pose(model: Model, t: np.ndarray):
    """The rest pose at every time of ``t`` (F,): translation (F, N, 3),
    rotation (F, N, 4), scale (F, N, 3) float64 copies, and the morph
    weights dict of :class:`Pose`."""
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


#: path -> (index of its array in the pose's (translation, rotation, scale), components)
TRS = {"translation": (0, 3), "rotation": (1, 4), "scale": (2, 3)}
