"""Upper bounds of the vertex error per joint, so that the error kernel
(:func:`animbake.skin.compiled.vertex_error` with ``bound``) measures only
the vertices that can reach a threshold.

Input -> output example::

    35 000 vertices on 65 joints, two deformations over 1 100 frames
    -> per joint a bind-pose sphere of the vertices it weighs (65 x 4),
       then per frame and joint an upper bound of ``|(A - B)[j] p|`` over
       that sphere (1 100 x 65); a vertex's error is at most
       ``sum_k w_k bound[j_k]``

Why it holds: for p in the sphere (centre c, radius r) and the 3x4 row
block D = (A - B)[j], ``|D (p, 1)| <= |D (c, 1)| + ||D[:, :3]||_F r``
(triangle inequality; the Frobenius norm bounds the spectral one). The
kernel computes in float32 (differences rounded to float32, blended over
K influences, applied), whose rounding is below ``K + 5`` float32 units of
``||D||_F |(p, 1)|``; the bound adds :data:`ROUNDING` of that, so a vertex
the bound skips cannot reach the threshold as the kernel computes it either.
"""

from __future__ import annotations

import numpy as np

#: Relative allowance for the kernel's float32 rounding (about 15x its worst case at K = 8).
ROUNDING = 1e-5


def joint_spheres(positions: np.ndarray, joints: np.ndarray, weights: np.ndarray,
                  count: int) -> np.ndarray:
    """(J, 4) float64 per joint the centre (x, y, z) and radius of a sphere holding
    every vertex it weighs (weight > 0), bind pose; joints that weigh none: zeros.

    positions : (V, 3) float; joints : (V, K) int < ``count``; weights : (V, K) float.
    """
    out = np.zeros((count, 4))
    pos = np.asarray(positions, np.float64)
    v, k = joints.shape
    vert = np.repeat(np.arange(v), k)
    j = np.asarray(joints, np.int64).reshape(-1)
    ok = np.asarray(weights).reshape(-1) > 0
    vert, j = vert[ok], j[ok]
    if not j.size:
        return out
    lo = np.full((count, 3), np.inf)
    hi = np.full((count, 3), -np.inf)
    np.minimum.at(lo, j, pos[vert])
    np.maximum.at(hi, j, pos[vert])
    used = np.isfinite(lo).all(1)
    out[used, :3] = 0.5 * (lo[used] + hi[used])
    r = np.zeros(count)
    np.maximum.at(r, j, np.linalg.norm(pos[vert] - out[j, :3], axis=1))
    out[:, 3] = r
    return out


def joint_bounds(world_a: np.ndarray, world_b: np.ndarray, nodes: np.ndarray,
                 inverse_bind: np.ndarray, spheres: np.ndarray) -> np.ndarray:
    """(F, J) float64 per frame and joint an upper bound of ``|(A - B)[j] (p, 1)|``
    over the joint's sphere (:func:`joint_spheres`), the kernel's rounding included.

    world_a, world_b : (F, N, 4, 4) float64; nodes : (J,) int; inverse_bind :
    (J, 4, 4) float64. NaN where a difference is not finite (the kernel then measures).
    """
    d = (world_a[:, nodes] - world_b[:, nodes])[:, :, :3, :] @ inverse_bind  # (F, J, 3, 4)
    c = spheres[:, :3]
    r = spheres[:, 3]
    centre = np.linalg.norm(np.einsum("fjab,jb->fja", d[..., :3], c) + d[..., 3], axis=2)
    fro = np.sqrt(np.einsum("fjab,fjab->fj", d, d))
    lin = np.sqrt(np.einsum("fjab,fjab->fj", d[..., :3], d[..., :3]))
    reach = np.linalg.norm(c, axis=1) + r + 1.0
    return centre + lin * r + ROUNDING * fro * reach
