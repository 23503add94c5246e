"""Affine transform helpers, batched over any leading axes.

Quaternions are ``(x, y, z, w)`` as in glTF; matrices act on column vectors
(``p' = M @ p``), as in glTF 3.5.2 "Transformations". The quaternion maths
itself is :mod:`animbake.quaternion`.
"""

from __future__ import annotations

import numpy as np

from ..quaternion import matrix_to_quat, quat_to_matrix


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
