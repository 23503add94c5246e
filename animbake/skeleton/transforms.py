"""Affine transform helpers, batched over any leading axes.

Quaternions are ``(x, y, z, w)`` as in glTF; matrices act on column vectors
(``p' = M @ p``), as in glTF 3.5.2 "Transformations".
"""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternions.

    Parameters
    ----------
    q : (..., 4) float
        Quaternions ``(x, y, z, w)``; normalised here, so any non-zero
        length works.

    Returns
    -------
    (..., 3, 3) float64
    """
    q = np.asarray(q, np.float64)
    n2 = np.einsum("...i,...i->...", q, q)
    s = 2.0 / np.where(n2 > 0, n2, 1.0)  # normalising folded into the factor 2
    x, y, z, w = (q[..., i] for i in range(4))
    xs, ys, zs = x * s, y * s, z * s
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - (y * ys + z * zs)
    m[..., 0, 1] = x * ys - w * zs
    m[..., 0, 2] = x * zs + w * ys
    m[..., 1, 0] = x * ys + w * zs
    m[..., 1, 1] = 1 - (x * xs + z * zs)
    m[..., 1, 2] = y * zs - w * xs
    m[..., 2, 0] = x * zs - w * ys
    m[..., 2, 1] = y * zs + w * xs
    m[..., 2, 2] = 1 - (x * xs + y * ys)
    return m


def compose_trs(t: np.ndarray, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Local matrices ``T * R * S`` (glTF 3.5.2).

    Parameters
    ----------
    t : (..., 3) float
    r : (..., 4) float, quaternion (x, y, z, w)
    s : (..., 3) float

    Returns
    -------
    (..., 4, 4) float64
    """
    rot = quat_to_matrix(r)
    m = np.zeros(rot.shape[:-2] + (4, 4))
    np.multiply(rot, np.asarray(s, np.float64)[..., None, :], out=m[..., :3, :3])
    m[..., :3, 3] = t
    m[..., 3, 3] = 1.0
    return m


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation matrix.

    Parameters
    ----------
    m : (..., 3, 3) float, orthonormal with determinant +1

    Returns
    -------
    (..., 4) float64, unit quaternion with w >= 0
    """
    m = np.asarray(m, np.float64)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    q = np.empty(m.shape[:-2] + (4,))
    # Choose the largest of w, x, y, z to divide by, for stability.
    cand = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    k = np.argmax(cand, -1)
    w = np.sqrt(np.maximum(1 + tr, 0)) / 2
    x = np.sqrt(np.maximum(1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2], 0)) / 2
    y = np.sqrt(np.maximum(1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], 0)) / 2
    z = np.sqrt(np.maximum(1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2], 0)) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        qw = np.stack([w, (m[..., 2, 1] - m[..., 1, 2]) / (4 * w),
                       (m[..., 0, 2] - m[..., 2, 0]) / (4 * w),
                       (m[..., 1, 0] - m[..., 0, 1]) / (4 * w)], -1)
        qx = np.stack([x, (m[..., 1, 0] + m[..., 0, 1]) / (4 * x),
                       (m[..., 0, 2] + m[..., 2, 0]) / (4 * x),
                       (m[..., 2, 1] - m[..., 1, 2]) / (4 * x)], -1)
        qy = np.stack([y, (m[..., 2, 1] + m[..., 1, 2]) / (4 * y),
                       (m[..., 1, 0] + m[..., 0, 1]) / (4 * y),
                       (m[..., 0, 2] - m[..., 2, 0]) / (4 * y)], -1)
        qz = np.stack([z, (m[..., 0, 2] + m[..., 2, 0]) / (4 * z),
                       (m[..., 2, 1] + m[..., 1, 2]) / (4 * z),
                       (m[..., 1, 0] - m[..., 0, 1]) / (4 * z)], -1)
    # the stacks above are (w, x, y, z) ordered per candidate; reorder to xyzw
    by = {0: qw[..., [1, 2, 3, 0]], 1: qx[..., [0, 1, 2, 3]],
          2: qy[..., [2, 0, 1, 3]], 3: qz[..., [1, 2, 0, 3]]}
    for c, v in by.items():
        sel = k == c
        q[sel] = v[sel]
    q *= np.where(q[..., 3:4] < 0, -1.0, 1.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def decompose(m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split affine matrices into translation, rotation and scale.

    Parameters
    ----------
    m : (..., 4, 4) float

    Returns
    -------
    t : (..., 3) float64
    r : (..., 4) float64 unit quaternion
    s : (..., 3) float64; a mirroring matrix gets a negative x scale.
        Shear cannot be represented and is lost.
    """
    m = np.asarray(m, np.float64)
    t = m[..., :3, 3].copy()
    basis = m[..., :3, :3]
    s = np.linalg.norm(basis, axis=-2)
    det = np.linalg.det(basis)
    s[..., 0] *= np.where(det < 0, -1.0, 1.0)
    safe = np.where(np.abs(s) > 1e-300, s, 1.0)
    rot = basis / safe[..., None, :]
    r = matrix_to_quat(rot)
    return t, r, s


def normal_matrices(m: np.ndarray) -> np.ndarray:
    """Normal matrices ``inverse(M)^T`` of 3x3 blocks, safe for singular ones.

    Parameters
    ----------
    m : (..., 3, 3) float

    Returns
    -------
    (..., 3, 3) float64. Computed as cofactor(M) / det(M), so a singular
    matrix (a joint scaled to 0, which glTF allows to hide parts) gives its
    cofactor matrix instead of failing; normals are renormalised later.
    """
    m = np.asarray(m, np.float64)
    c0, c1, c2 = m[..., :, 0], m[..., :, 1], m[..., :, 2]
    cof = np.stack([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)], -1)
    det = np.einsum("...i,...i->...", c0, cof[..., :, 0])
    small = np.abs(det) < 1e-30
    with np.errstate(all="ignore"):
        out = cof / np.where(small, 1.0, det)[..., None, None]
    # nearly singular: the direction is all a normal needs; keep it in float32 range
    big = np.max(np.abs(out), axis=(-1, -2), keepdims=True)
    return np.where(big > 1e30, out * (1e30 / np.where(big > 1e30, big, 1.0)), out)
