"""Dual-quaternion skinning (Kavan, Collins, Zara, O'Sullivan 2007), numpy.

Same inputs and outputs as the linear-blend oracle :func:`animbake.skin.cpu.skin`.
Each skinning matrix ``M = jointWorld * inverseBind`` (glTF 2.0 3.7.3) is
split into a rigid part and a scale/shear part that is applied first:

    M = [R | t] * [S | 0],  A = R S  (polar decomposition, S symmetric)

* the rigid parts are blended as unit dual quaternions: every influence's
  quaternion is flipped into the hemisphere of the most-weighted influence
  (ties: the first listed), the weighted sum is divided by the length of its
  real part (Kavan et al. 2007, section 4);
* the scale/shear parts are blended linearly, ``S_v = sum_i w_i S_i``, and
  applied to the vertex before the blended rigid transform;
* normals: ``N_v = sum_i w_i S_i^-T`` (as LBS blends inverse-transposes),
  then the blended rotation, then renormalised.

A vertex with one influence, or whose influences share one matrix, gets
exactly ``M p`` (LBS) up to rounding.

Input -> output example::

    a two-joint cylinder, joint 1 twisted 180 deg about the cylinder's axis,
    middle vertices weighted 0.5/0.5
    -> LBS: the middle ring collapses to the axis (radius ~0);
       DQS: the middle ring keeps its radius, rotated 90 deg
"""

from __future__ import annotations

import numpy as np

from .. import defaults
from ..skeleton.transforms import matrix_to_quat, normal_matrices
from .cpu import dense_weights


def polar(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``A = R S``: rotation R (det +1) and symmetric S of (..., 3, 3) matrices.

    A mirroring A keeps det(R) = +1 and puts the reflection into S.
    """
    u, s, vt = np.linalg.svd(np.asarray(a, np.float64))
    d = np.where(np.linalg.det(u @ vt) < 0, -1.0, 1.0)
    u = u.copy()
    u[..., :, 2] *= d[..., None]
    s = s.copy()
    s[..., 2] *= d
    r = u @ vt
    sym = np.swapaxes(vt, -1, -2) @ (s[..., :, None] * vt)
    return r, sym


def qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (..., 4) quaternions ``(x, y, z, w)``."""
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv),
                           aw * bw - np.sum(av * bv, -1, keepdims=True)], -1)


def joint_parts(skin_mats: np.ndarray):
    """Split skinning matrices for DQS.

    Parameters
    ----------
    skin_mats : (..., 4, 4) float64

    Returns
    -------
    real, dual : (..., 4) float64 unit dual quaternion of the rigid part
    scale : (..., 3, 3) float64 symmetric scale/shear S (applied first)
    normal : (..., 3, 3) float64 S^-T (cofactor form, safe for singular S)
    """
    m = np.asarray(skin_mats, np.float64)
    r, s = polar(m[..., :3, :3])
    real = matrix_to_quat(r)
    t = np.concatenate([m[..., :3, 3], np.zeros(m.shape[:-2] + (1,))], -1)
    dual = 0.5 * qmul(t, real)
    return real, dual, s, normal_matrices(s)


def texture_data(skin_mats: np.ndarray) -> np.ndarray:
    """Joint-texture texels for shaders/dqs.glsl, one frame.

    skin_mats : (J, 4, 4) float64 -> (J, 6, 4) float32: texel 0 the real
    quaternion, 1 the dual, 2-4 the six entries of S then of S^-T (both
    symmetric): (S00 S01 S02 S11) (S12 S22 N00 N01) (N02 N11 N12 N22); 5 unused.
    """
    real, dual, s, n = joint_parts(skin_mats)
    j = real.shape[0]
    out = np.zeros((j, 6, 4), np.float32)
    out[:, 0] = real
    out[:, 1] = dual
    out[:, 2] = np.stack([s[:, 0, 0], s[:, 0, 1], s[:, 0, 2], s[:, 1, 1]], -1)
    out[:, 3] = np.stack([s[:, 1, 2], s[:, 2, 2], n[:, 0, 0], n[:, 0, 1]], -1)
    out[:, 4] = np.stack([n[:, 0, 2], n[:, 1, 1], n[:, 1, 2], n[:, 2, 2]], -1)
    return out


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate (..., 3) by unit (..., 4) quaternions."""
    qv, qw = q[..., :3], q[..., 3:]
    return v + 2.0 * np.cross(qv, np.cross(qv, v) + qw * v)


def skin(positions: np.ndarray, normals: np.ndarray | None, joints: np.ndarray,
         weights: np.ndarray, skin_mats: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """Dual-quaternion skinning of every vertex at every frame.

    Parameters
    ----------
    positions : (F, V, 3) or (V, 3) float32
    normals : (F, V, 3) or (V, 3) float32, or None
    joints : (V, K) uint32, indices into the skin's joints
    weights : (V, K) float32, already normalised
    skin_mats : (F, J, 4, 4) float64

    Returns
    -------
    positions : (F, V, 3) float32; normals : (F, V, 3) float32 unit vectors or None
    """
    f, nj = skin_mats.shape[:2]
    v, k = joints.shape
    real, dual, s, n = joint_parts(skin_mats)                 # (F, J, ...)
    eye = np.eye(3)
    # pure rotations and translations (the common case) skip the S blend
    has_scale = bool(np.abs(s - eye).max() > 1e-9) if s.size else False
    w = np.asarray(weights, np.float64)
    jj = np.asarray(joints, np.int64)
    pivot = jj[np.arange(v), np.argmax(w, axis=1)] if k else np.zeros(v, np.int64)
    pos_out = np.empty((f, v, 3), np.float32)
    nrm_out = np.empty((f, v, 3), np.float32) if normals is not None else None
    if v == 0:
        return pos_out, nrm_out
    # frames per block: about 16 float64 per (frame, vertex, influence)
    fc = max(1, min(f, defaults.SKIN_BLOCK_BYTES // (8 * 16 * v * max(k, 1))))
    wt = dense_weights(joints, weights, nj).astype(np.float64) if has_scale else None
    for a in range(0, f, fc):
        b = min(f, a + fc)
        qr, qd = real[a:b], dual[a:b]                         # (fc, J, 4)
        qp = qr[:, pivot]                                     # (fc, V, 4)
        br = np.zeros((b - a, v, 4))
        bd = np.zeros((b - a, v, 4))
        for i in range(k):
            q = qr[:, jj[:, i]]
            sgn = np.where(np.einsum("fvi,fvi->fv", q, qp) < 0, -1.0, 1.0) * w[None, :, i]
            br += sgn[..., None] * q
            bd += sgn[..., None] * qd[:, jj[:, i]]
        ln = np.sqrt(np.einsum("fvi,fvi->fv", br, br))[..., None]
        ln = np.where(ln > 0, ln, 1.0)
        br /= ln
        bd /= ln
        p = np.asarray(positions[a:b] if positions.ndim == 3 else positions[None], np.float64)
        if has_scale:
            sb = (s[a:b].reshape(b - a, nj, 9).transpose(0, 2, 1) @ wt)   # (fc, 9, V)
            sb = sb.transpose(0, 2, 1).reshape(b - a, v, 3, 3)
            p = np.einsum("fvij,fvj->fvi", sb, np.broadcast_to(p, (b - a, v, 3)))
        rv, rw, dv, dw = br[..., :3], br[..., 3:], bd[..., :3], bd[..., 3:]
        trans = 2.0 * (rw * dv - dw * rv + np.cross(rv, dv))
        pos_out[a:b] = _rotate(br, np.broadcast_to(p, (b - a, v, 3))) + trans
        if normals is not None:
            nn = np.asarray(normals[a:b] if normals.ndim == 3 else normals[None], np.float64)
            nn = np.broadcast_to(nn, (b - a, v, 3))
            if has_scale:
                nb = (n[a:b].reshape(b - a, nj, 9).transpose(0, 2, 1) @ wt)
                nb = nb.transpose(0, 2, 1).reshape(b - a, v, 3, 3)
                nn = np.einsum("fvij,fvj->fvi", nb, nn)
            o = _rotate(br, nn)
            l2 = np.sqrt(np.einsum("fvi,fvi->fv", o, o))[..., None]
            nrm_out[a:b] = np.where(l2 > 0, o / np.where(l2 > 0, l2, 1.0), o)
    return pos_out, nrm_out
