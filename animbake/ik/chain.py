"""FABRIK chain IK (Aristidou & Lasenby 2011), vectorised over frames.

Input -> output example::

    points (F, 4, 3) of a 3-bone arm, target (F, 3), iterations 20, tol 1e-6
    -> points (F, 4, 3): the root unmoved, bone lengths unchanged, the end
       within tol of the target where it is reachable; frames where the
       target is out of reach get the chain straight toward it
"""

from __future__ import annotations

import numpy as np

from .. import defaults
from .geometry import norm, rotation_between, unit


def fabrik(points: np.ndarray, target: np.ndarray, iterations: int = defaults.IK_ITERATIONS,
           tolerance: float = defaults.IK_TOLERANCE) -> tuple[np.ndarray, int]:
    """Solve a chain of joints toward ``target`` on every frame.

    Parameters
    ----------
    points : (F, n, 3) float, n >= 2 joint positions, root first
    target : (F, 3) float
    iterations : int, at most this many forward-backward passes
    tolerance : float, stop when every frame's end is within this distance

    Returns
    -------
    (points (F, n, 3) float64, iterations used)
    """
    p = np.array(points, np.float64)
    t = np.asarray(target, np.float64)
    lengths = norm(np.diff(p, axis=1))                       # (F, n-1)
    total = lengths.sum(1)
    root = p[:, 0].copy()
    far = norm(t - root) >= total
    used = 0
    if far.any():
        # unreachable: straight toward the target
        u = unit(t[far] - root[far])
        cum = np.concatenate([np.zeros((far.sum(), 1)), np.cumsum(lengths[far], 1)], 1)
        p[far] = root[far, None] + cum[..., None] * u[:, None]
    act = ~far
    n = p.shape[1]
    for it in range(iterations):
        err = norm(p[:, -1] - t)
        act &= err > tolerance
        if not act.any():
            break
        used = it + 1
        q = p[act]
        tt = t[act]
        ln = lengths[act]
        # backward: end to target, each joint toward its child's new place
        q[:, -1] = tt
        for i in range(n - 2, -1, -1):
            q[:, i] = q[:, i + 1] + ln[:, i, None] * unit(q[:, i] - q[:, i + 1])
        # forward: root back in place
        q[:, 0] = root[act]
        for i in range(1, n):
            q[:, i] = q[:, i - 1] + ln[:, i - 1, None] * unit(q[:, i] - q[:, i - 1])
        p[act] = q
    return p, used


def chain_rotations(old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """World-space rotation of each bone taking the old chain to the new one.

    Parameters
    ----------
    old, new : (F, n, 3) float joint positions

    Returns
    -------
    (F, n - 1, 3, 3) float64: the smallest rotation taking bone i's old
    direction to its new one. Apply it to joint i's world orientation.
    """
    return rotation_between(np.diff(old, axis=1), np.diff(new, axis=1))
