"""Small vector and rotation helpers, batched over leading axes (float64)."""

from __future__ import annotations

import numpy as np


def norm(v: np.ndarray) -> np.ndarray:
    """(..., 3) -> (...,) Euclidean lengths."""
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def unit(v: np.ndarray, fallback: np.ndarray | None = None) -> np.ndarray:
    """(..., 3) unit vectors; zero vectors become ``fallback`` (default +x)."""
    v = np.asarray(v, np.float64)
    n = norm(v)[..., None]
    fb = np.array([1.0, 0.0, 0.0]) if fallback is None else fallback
    with np.errstate(invalid="ignore", divide="ignore"):
        out = v / np.where(n > 0, n, 1.0)
    return np.where(n > 1e-300, out, np.broadcast_to(fb, v.shape))


def any_perpendicular(u: np.ndarray) -> np.ndarray:
    """(..., 3) unit vectors perpendicular to unit ``u``."""
    a = np.where(np.abs(u[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    return unit(np.cross(u, a))


def rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``u`` to direction ``v``.

    Parameters
    ----------
    u, v : (..., 3) float, any non-zero length

    Returns
    -------
    (..., 3, 3) float64 rotation matrices R with R @ unit(u) = unit(v).
    Opposite directions give a half turn about an axis perpendicular to u.
    """
    u = unit(u)
    v = unit(v)
    c = np.einsum("...i,...i->...", u, v)
    k = np.cross(u, v)
    opposite = c < -1.0 + 1e-12
    k = np.where(opposite[..., None], any_perpendicular(u), k)
    kx = skew(k)
    # Rodrigues with |k| = sin: R = I + K + K^2 / (1 + c)
    denom = np.where(opposite, 1.0, 1.0 + c)
    r = np.eye(3) + kx + (kx @ kx) / denom[..., None, None]
    # half turn: R = 2 a a^T - I about unit axis a
    a = k
    half = 2.0 * a[..., :, None] * a[..., None, :] - np.eye(3)
    return np.where(opposite[..., None, None], half, r)


def skew(k: np.ndarray) -> np.ndarray:
    """(..., 3) -> (..., 3, 3) cross-product matrices [k]x."""
    z = np.zeros(k.shape[:-1])
    x, y, w = k[..., 0], k[..., 1], k[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1),
                     np.stack([-y, x, z], -1)], -2)


def orthonormalize(m: np.ndarray) -> np.ndarray:
    """Nearest rotation of (..., 3, 3) matrices (polar decomposition).

    Scale and shear are removed; a mirroring matrix gives the rotation of its
    mirrored form (det +1 always). Rotation times a per-axis scale (the usual
    case) is handled by normalising the columns; only the rest (shear,
    mirroring) goes through an SVD.
    """
    m = np.asarray(m, np.float64)
    n = np.sqrt(np.einsum("...ij,...ij->...j", m, m))
    r = m / np.where(n > 1e-300, n, 1.0)[..., None, :]
    rtr = np.swapaxes(r, -1, -2) @ r
    bad = (np.abs(rtr - np.eye(3)).max(axis=(-1, -2)) > 1e-10) | (np.linalg.det(r) <= 0)
    if bad.any():
        u, _, vt = np.linalg.svd(m[bad])
        d = np.where(np.linalg.det(u @ vt) < 0, -1.0, 1.0)
        u = u.copy()
        u[..., :, 2] *= d[..., None]
        r = r.copy()
        r[bad] = u @ vt
    return r


def kabsch(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Rotation R minimising sum |R a_i - b_i|^2 over unit rows a, b (M, 3).

    Returns None when the rows do not span a plane (the twist is undefined).
    """
    h = a.T @ b
    u, s, vt = np.linalg.svd(h)
    if s.size < 2 or s[1] < 1e-6 * max(s[0], 1e-300):
        return None
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    return vt.T @ np.diag([1.0, 1.0, d]) @ u.T
