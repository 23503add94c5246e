"""The oracle of ``skeleton/_world.c``: world and skinning matrices.

A node's world (absolute) matrix is its parent's world matrix times its own
local matrix (glTF 2.0 3.5.3 "Transformations": the global transform of a
node is the product of the local transforms on the path from the root); a
joint's skinning matrix is ``jointWorld * inverseBind`` (3.7.3).
:func:`world_matrices` and :func:`joint_matrices` have the names and
signatures of :mod:`animbake.skeleton.compiled`'s, and run in their place on
the numpy backend (:mod:`animbake.backend`).
"""

from __future__ import annotations

import numpy as np

from ..anim.pose import Pose
from ..model import Rig
from ..skeleton.transforms import compose_trs
from ._finite import first_not_finite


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


def depth_levels(parents: np.ndarray) -> list[np.ndarray]:
    """Node indices grouped by depth in the hierarchy (roots first).

    Parameters
    ----------
    parents : (N,) int
        Parent of each node, -1 for roots; must form a forest (the reader
        refuses cycles).

    Returns
    -------
    list of (n_d,) int64, one array per depth d = 0, 1, ...; within a level,
    nodes are in index order. Computed by pointer doubling: O(N log depth)
    in numpy, no per-node Python loop.
    """
    parents = np.asarray(parents, np.int64)
    n = parents.size
    if n == 0:
        return []
    # jump[i]: an ancestor of i (or -1 past the root); depth[i]: edges from i to it
    jump = parents.copy()
    depth = (parents >= 0).astype(np.int64)
    live = jump >= 0
    while live.any():
        j = jump[live]
        depth[live] += depth[j]
        jump[live] = jump[j]
        live = jump >= 0
    order = np.argsort(depth, kind="stable")
    bounds = np.searchsorted(depth[order], np.arange(int(depth.max()) + 2))
    return [order[bounds[d]:bounds[d + 1]] for d in range(len(bounds) - 1)]


@np.errstate(all="ignore")  # overflow is reported in ``bad``, as the kernel does
def world_matrices(rig: Rig, pose: Pose) -> tuple[np.ndarray, tuple[int, int] | None]:
    """World matrices of every node at every frame of ``pose`` (the oracle of
    :func:`animbake.skeleton.compiled.world_matrices`).

    Returns
    -------
    world : (F, N, 4, 4) float64
    bad : (frame, node) of the first world matrix with a value that is not a
        finite float32 (lowest frame, then lowest node), or None
    """
    world = world_from_local(rig, local_matrices(rig, pose))
    return world, first_not_finite(world)


@np.errstate(all="ignore")
def joint_matrices(world: np.ndarray, joints: np.ndarray, inverse_bind: np.ndarray,
                   rows: bool = False
                   ) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int] | None]:
    """Skinning matrices ``world[:, joints] @ inverse_bind`` (glTF 2.0 3.7.3;
    the oracle of :func:`animbake.skeleton.compiled.joint_matrices`).

    Parameters
    ----------
    world : (F, N, 4, 4) float64
    joints : (J,) int node indices
    inverse_bind : (J, 4, 4) float64
    rows : also return the float32 rows 0-2 of each matrix

    Returns
    -------
    mats : (F, J, 4, 4) float64
    rows : (F, J, 12) float32, or None
    bad : (frame, joint) of the first matrix with a value that is not a finite
        float32 (lowest frame, then lowest joint), or None
    """
    joints = np.asarray(joints, np.int64)
    n = world.shape[1]
    if joints.size and not (0 <= joints.min() and joints.max() < n):
        j = int(np.flatnonzero((joints < 0) | (joints >= n))[0])
        raise ValueError(f"joint_matrices: joints[{j}] = {joints[j]} is not a node index")
    mats = world[:, joints] @ np.asarray(inverse_bind, np.float64)
    f, j = mats.shape[:2]
    out_rows = (np.ascontiguousarray(mats[:, :, :3, :], np.float32).reshape(f, j, 12)
                if rows else None)
    return mats, out_rows, first_not_finite(mats)


def world_from_local(rig: Rig, local: np.ndarray) -> np.ndarray:
    """World matrices, computed from the roots down, one depth level at a time.

    glTF 2.0 3.5.3: a node's world matrix is its parent's world matrix times
    its own local matrix. Every node of one level is multiplied in one numpy
    call, so a wide hierarchy costs a few calls; a chain costs one call per
    node, still linear.

    Parameters
    ----------
    rig : Rig
    local : (F, N, 4, 4) float64

    Returns
    -------
    (F, N, 4, 4) float64
    """
    world = np.empty_like(local)
    parents = np.asarray(rig.parents)
    for d, nodes in enumerate(_levels(rig)):
        if d == 0:
            world[:, nodes] = local[:, nodes]
        elif nodes.size == 1:
            k = int(nodes[0])
            np.matmul(world[:, parents[k]], local[:, k], out=world[:, k])
        else:
            world[:, nodes] = np.matmul(world[:, parents[nodes]], local[:, nodes])
    return world


def _levels(rig: Rig) -> list[np.ndarray]:
    """depth_levels of the rig, computed once per Rig object."""
    cached = getattr(rig, "_depth_levels", None)
    if cached is None or cached[0] is not rig.parents:
        cached = (rig.parents, depth_levels(rig.parents))
        try:
            object.__setattr__(rig, "_depth_levels", cached)
        except AttributeError:
            pass
    return cached[1]
