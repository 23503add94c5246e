"""Compiled skeleton evaluation (``_world.c``), parallel over frame ranges.

Same maths as the numpy oracle (:func:`animbake.oracles.world.world_matrices`,
:func:`animbake.oracles.world.joint_matrices`, same names and signatures,
which run instead where the extension is not built or
``ANIMBAKE_BACKEND=numpy``: :mod:`animbake.backend`): local ``T * R * S`` (glTF 2.0
3.5.2), world = parent world x local (3.5.3), skinning matrices
``jointWorld * inverseBind`` (3.7.3), in one pass per frame range that also
checks every value is a finite float32. Each frame is computed on its own,
the same whatever range or thread it falls in, so evaluations stay
chunk-invariant.
"""

from __future__ import annotations

import numpy as np

from .. import backend, defaults, parallel
from ..anim.pose import Pose
from ..model import Rig
from ..oracles import world as oracle


def _run(kernel, args: tuple, frames: int, per_frame: int) -> int:
    """Run ``kernel(*args, f0, f1)`` over [0, frames) split into ranges, one per
    thread when there is enough work (defaults.WORLD_THREAD_MATRICES matrices
    each); the first bad index over all ranges, or -1."""
    n = min(parallel.threads(), frames, max(1, frames * per_frame // defaults.WORLD_THREAD_MATRICES))
    if n <= 1:
        return kernel(*args, 0, frames)
    cuts = np.linspace(0, frames, n + 1).astype(int)
    bad = [b for b in parallel.pool().map(lambda ab: kernel(*args, int(ab[0]), int(ab[1])),
                                  zip(cuts[:-1], cuts[1:])) if b >= 0]
    return min(bad) if bad else -1


def _f64(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, np.float64)


def world_matrices(rig: Rig, pose: Pose) -> tuple[np.ndarray, tuple[int, int] | None]:
    """World matrices of every node at every frame of ``pose`` (compiled).

    Parameters
    ----------
    rig : Rig (``matrix``, ``parents``, ``order`` are read)
    pose : Pose with (F, N, 3|4|3) float64 translation, rotation, scale and
        (N,) bool ``animated``; nodes not animated keep their rest matrix exactly.

    Returns
    -------
    world : (F, N, 4, 4) float64
    bad : (frame, node) of the first world matrix with a value that is not a
        finite float32 (lowest frame, then lowest node: what
        :func:`animbake.evaluate.check_finite` reports), or None. When bad is
        not None, frames after it may be left uncomputed.
    """
    _world = backend.kernel("world")
    if _world is None:
        return oracle.world_matrices(rig, pose)
    f, n = pose.translation.shape[:2]
    world = np.empty((f, n, 4, 4), np.float64)
    if f == 0 or n == 0:
        return world, None
    args = (world, _f64(pose.translation), _f64(pose.rotation), _f64(pose.scale),
            np.ascontiguousarray(pose.animated, np.bool_), _f64(rig.matrix),
            np.ascontiguousarray(rig.parents, np.int32),
            np.ascontiguousarray(rig.order, np.int32), f, n)
    b = _run(_world.world, args, f, n)
    return world, (None if b < 0 else (b // n, b % n))


def joint_matrices(world: np.ndarray, joints: np.ndarray, inverse_bind: np.ndarray,
                   rows: bool = False
                   ) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int] | None]:
    """Skinning matrices ``world[:, joints] @ inverse_bind`` (compiled).

    Parameters
    ----------
    world : (F, N, 4, 4) float64
    joints : (J,) int node indices
    inverse_bind : (J, 4, 4) float64
    rows : also return the float32 rows 0-2 (what
        :func:`animbake.skin.compiled.matrix_rows` builds)

    Returns
    -------
    mats : (F, J, 4, 4) float64
    rows : (F, J, 12) float32, or None
    bad : (frame, joint) of the first matrix with a value that is not a finite
        float32 (lowest frame, then lowest joint), or None.
    """
    _world = backend.kernel("world")
    if _world is None:
        return oracle.joint_matrices(world, joints, inverse_bind, rows)
    f, n = world.shape[:2]
    j = len(joints)
    mats = np.empty((f, j, 4, 4), np.float64)
    out_rows = np.empty((f, j, 12), np.float32) if rows else None
    if f == 0 or j == 0:
        return mats, out_rows, None
    args = (mats, out_rows, _f64(world), np.ascontiguousarray(joints, np.int32),
            _f64(inverse_bind), f, n, j)
    b = _run(_world.skin, args, f, j)
    return mats, out_rows, (None if b < 0 else (b // j, b % j))
