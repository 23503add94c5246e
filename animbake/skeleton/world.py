"""World matrices from local transforms: the skeleton calculation.

A node's world (absolute) matrix is its parent's world matrix times its own
local matrix (glTF 2.0 3.5.3 "Transformations": the global transform of a
node is the product of the local transforms on the path from the root).
"""

from __future__ import annotations

import numpy as np

from ..anim.sample import Pose
from ..model import Rig
from .transforms import compose_trs


def local_matrices(rig: Rig, pose: Pose) -> np.ndarray:
    """Local matrices of every node at every frame.

    Returns
    -------
    (F, N, 4, 4) float64. Animated nodes get ``T * R * S`` of the pose;
    others keep their rest matrix exactly.
    """
    f = pose.times.size
    out = np.broadcast_to(rig.matrix, (f,) + rig.matrix.shape).copy()
    a = np.flatnonzero(pose.animated)
    if a.size:
        out[:, a] = compose_trs(pose.translation[:, a], pose.rotation[:, a],
                                pose.scale[:, a])
    return out


def world_matrices(rig: Rig, local: np.ndarray) -> np.ndarray:
    """World matrices, computed from the roots down.

    Parameters
    ----------
    rig : Rig
        ``rig.order`` is parents-first, so each parent is finished before
        its children read it.
    local : (F, N, 4, 4) float64

    Returns
    -------
    (F, N, 4, 4) float64
    """
    world = np.empty_like(local)
    parents = rig.parents
    for node in rig.order:
        p = parents[node]
        if p < 0:
            world[:, node] = local[:, node]
        else:
            np.matmul(world[:, p], local[:, node], out=world[:, node])
    return world
