"""Quaternion maths, in one place: numpy over any leading axes.

The convention is glTF's: a rotation is a unit quaternion stored ``(x, y, z,
w)``, the vector part first and the scalar last (glTF 2.0 3.5.2
"Transformations": node ``rotation``; 3.7.2.1 and 3.11: rotation keys and
``TANGENT.w`` follow the same order), and it acts on column vectors
(``p' = R p``). Functions return float64 unless a docstring says otherwise.

A leaf: it imports numpy and :mod:`animbake.defaults` (itself a leaf, where
the slerp threshold is defined once) only, so the reader, the sampler, the
skeleton, the skinning, the key reduction, retargeting and the numpy oracles
all build on it without a circle. The compiled kernels (``_interp.c``,
``_refine.c``, ``_world.c``) keep their own C code; their oracles call these
functions, and the tests compare the two bit for bit.

=========================  =====================================================
:func:`quat_to_matrix`     (..., 4) quaternions -> (..., 3, 3) rotation matrices
:func:`matrix_to_quat`     (..., 3, 3) rotation matrices -> (..., 4) unit, w >= 0
:func:`qmul`               Hamilton product of (..., 4) quaternions
:func:`slerp_pairs`        slerp on the shorter arc (glTF 2.0 Appendix C)
:func:`rotation_angle`     (S,) angle between two (S, 4) unit quaternion tracks
:func:`hemisphere_continuous`  each key flipped onto the previous key's hemisphere
=========================  =====================================================
"""

from __future__ import annotations

import numpy as np

from . import defaults

__all__ = ["hemisphere_continuous", "matrix_to_quat", "qmul", "quat_to_matrix",
           "rotation_angle", "slerp_pairs"]


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices of quaternions (glTF 3.5.2).

    Parameters
    ----------
    q : (..., 4) float
        Quaternions ``(x, y, z, w)``; normalised here, so any non-zero
        length works (a zero quaternion gives the identity; the reader
        refuses zero quaternions first).

    Returns
    -------
    (..., 3, 3) float64
        ``R`` with ``p' = R @ p`` for column vectors.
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


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Quaternion of a rotation matrix.

    Parameters
    ----------
    m : (..., 3, 3) float
        Orthonormal with determinant +1, acting on column vectors.

    Returns
    -------
    (..., 4) float64
        Unit quaternion ``(x, y, z, w)`` with ``w >= 0`` (of the two
        quaternions of a rotation, the one with a non-negative scalar).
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


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a b`` (apply ``b``, then ``a``).

    Parameters
    ----------
    a, b : (..., 4) float
        Quaternions ``(x, y, z, w)``, broadcast against each other.

    Returns
    -------
    (..., 4) float, the dtype numpy's promotion of ``a`` and ``b`` gives
        ``(aw bv + bw av + av x bv, aw bw - av . bv)``; not renormalised.
    """
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv),
                           aw * bw - np.sum(av * bv, -1, keepdims=True)], -1)


def slerp_pairs(q0: np.ndarray, q1: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation along the shorter arc (glTF 2.0 Appendix C).

    Parameters
    ----------
    q0, q1 : (F, 4) float64
        Unit quaternions ``(x, y, z, w)``, the interval's two ends.
    u : (F,) float64 in [0, 1]
        0 gives ``q0``, 1 gives ``q1`` (or ``-q1``, on ``q0``'s hemisphere).

    Returns
    -------
    (F, 4) float64 unit quaternions. Where q0 and q1 are almost equal
    (dot > ``defaults.SLERP_LINEAR_DOT``) normalised lerp is used. The
    compiled sampler (``_interp.c``) and key selection (``_refine.c``) follow
    the same steps in the same order, bit-equal.
    """
    d = np.sum(q0 * q1, axis=-1)
    # Appendix C: "slerp along the shortest path" -- flip q1 into q0's hemisphere
    q1 = np.where(d[:, None] < 0, -q1, q1)
    d = np.abs(d)
    near = d > defaults.SLERP_LINEAR_DOT
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    sin_t = np.sin(theta)
    safe = np.where(near, 1.0, sin_t)
    a = np.where(near, 1.0 - u, np.sin((1.0 - u) * theta) / safe)
    b = np.where(near, u, np.sin(u * theta) / safe)
    q = a[:, None] * q0 + b[:, None] * q1
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def rotation_angle(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Angle of the rotation between two tracks of unit quaternions.

    Parameters
    ----------
    q, r : (S, 4) float64
        Unit quaternions ``(x, y, z, w)``; ``r`` may lie on either hemisphere.

    Returns
    -------
    (S,) float64 radians in [0, pi]: ``4 asin(|q - r| / 2)`` with ``r`` on
    ``q``'s hemisphere, exact for small angles, where ``2 acos(|q . r|)``
    loses half the digits.
    """
    s = np.where(np.einsum("ij,ij->i", q, r) < 0, -1.0, 1.0)
    d = np.linalg.norm(q - s[:, None] * r, axis=1)
    return 4.0 * np.arcsin(np.minimum(d * 0.5, 1.0))


def hemisphere_continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternions so each has a non-negative dot with the previous one.

    ``q`` and ``-q`` are the same rotation; engines that interpolate
    component-wise (nlerp without the shorter-arc test) take the long way
    between keys on opposite hemispheres, so written keys follow this rule.

    Parameters
    ----------
    q : (K, 4) float
        Quaternions ``(x, y, z, w)``, in key order.

    Returns
    -------
    (K, 4) float64, a new array; the first key is kept as it is.
    """
    q = np.array(q, np.float64)
    if len(q) < 2:
        return q
    d = np.einsum("ij,ij->i", q[1:], q[:-1])
    sign = np.concatenate([[1.0], np.cumprod(np.where(d < 0, -1.0, 1.0))])
    return q * sign[:, None]
