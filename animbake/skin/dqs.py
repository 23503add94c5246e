"""Dual-quaternion skinning (Kavan, Collins, Zara, O'Sullivan 2007), numpy.

Same inputs and outputs as the compiled linear-blend kernel
:func:`animbake.skin.compiled.skin`, so it plugs into the deformer interface
(:mod:`animbake.skin.deformer`, ``skinning="dqs"``); the GPU path is
shaders/dqs.glsl, fed by :func:`animbake.gl.gpu_mesh.dqs_joint_texture_data`.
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
from ..quaternion import matrix_to_quat, qmul
from ..skeleton.transforms import normal_matrices
from ..oracles.lbs import dense_weights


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


def _cross(a, b):
    """Cross product of (F, 3, V) arrays (components along axis 1)."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], 1)


def _rotate(qv: np.ndarray, qw: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors by unit quaternions, components along axis 1:
    qv (F, 3, V), qw (F, 1, V), v (F, 3, V)."""
    return v + 2.0 * _cross(qv, _cross(qv, v) + qw * v)


def skin(positions: np.ndarray, normals: np.ndarray | None, joints: np.ndarray,
         weights: np.ndarray, skin_mats: np.ndarray, out_positions: np.ndarray | None = None,
         out_normals: np.ndarray | None = None
         ) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int] | None]:
    """Dual-quaternion skinning of every vertex at every frame.

    Vertices are grouped by their most-weighted joint (the pivot): within a
    group every joint's hemisphere flip is the same, so the blend of the
    sign-aligned dual quaternions (and of S, S^-T) is one matrix product
    per batch of frames, dense weights (J, Vg) times the joints' rows, as
    for LBS.

    Inputs and outputs as :class:`~animbake.skin.contract.SkinFunction` says.

    Long on purpose: one vectorised pass per pivot group, the real and dual parts
    and S, S^-T blended together; split, each part would need the group's arrays.
    """
    f, nj = skin_mats.shape[:2]
    v, k = joints.shape
    pos_out = np.empty((f, v, 3), np.float32) if out_positions is None else out_positions
    nrm_out = None
    if normals is not None:
        nrm_out = np.empty((f, v, 3), np.float32) if out_normals is None else out_normals
    if v == 0 or f == 0:
        return pos_out, nrm_out, None
    real, dual, s, n = joint_parts(skin_mats)                 # (F, J, ...)
    # pure rotations and translations (the common case) skip the S blend
    has_scale = bool(np.abs(s - np.eye(3)).max() > 1e-9)
    # rows blended per joint: real (4), dual (4), then S (9) and S^-T (9)
    rows = np.concatenate([real, dual] + ([s.reshape(f, nj, 9), n.reshape(f, nj, 9)]
                                          if has_scale else []), -1)   # (F, J, R)
    nr = rows.shape[-1]
    w = np.asarray(weights, np.float32)
    jj = np.asarray(joints, np.int64)
    pivot = jj[np.arange(v), np.argmax(w, axis=1)] if k else np.zeros(v, np.int64)
    # vertices sorted by pivot: each group is a contiguous slice of the output
    perm = np.argsort(pivot, kind="stable")
    bounds = np.flatnonzero(np.diff(np.concatenate([[-1], pivot[perm], [nj + 1]])))
    pos_s = np.empty((f, v, 3), np.float32)
    nrm_s = np.empty((f, v, 3), np.float32) if normals is not None else None
    rows32 = rows.astype(np.float32)
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        idx = perm[lo:hi]
        p = int(pivot[idx[0]])
        vg = hi - lo
        wg = dense_weights(joints[idx], w[idx], nj)                      # (J, Vg) float32
        fc = max(1, min(f, defaults.SKIN_BLOCK_BYTES // (4 * (nr + 16) * vg)))
        pstat = None if positions.ndim == 3 else \
            np.ascontiguousarray(positions[idx].T, np.float32)[None]
        nstat = None if normals is None or normals.ndim == 3 else \
            np.ascontiguousarray(normals[idx].T, np.float32)[None]
        for a in range(0, f, fc):
            b = min(f, a + fc)
            # each joint's quaternion into the hemisphere of the pivot's (Kavan 2007)
            sgn = np.where(np.einsum("fji,fi->fj", real[a:b], real[a:b, p]) < 0, -1.0, 1.0)
            r = rows32[a:b].copy()
            r[..., :8] *= sgn[..., None].astype(np.float32)
            y = (r.transpose(0, 2, 1).reshape(-1, nj) @ wg).reshape(b - a, nr, vg)
            br, bd = y[:, 0:4], y[:, 4:8]                     # (fc, 4, Vg)
            ln = np.sqrt(br[:, 0] ** 2 + br[:, 1] ** 2 + br[:, 2] ** 2 + br[:, 3] ** 2)[:, None]
            ln = np.where(ln > 0, ln, 1.0).astype(np.float32)
            br = br / ln
            bd = bd / ln
            pt = pstat if pstat is not None else positions[a:b, idx].transpose(0, 2, 1)
            if has_scale:
                sb = y[:, 8:17].reshape(b - a, 3, 3, vg)
                pt = np.einsum("fijv,fjv->fiv", sb, np.broadcast_to(pt, (b - a, 3, vg)))
            rv, rw, dv, dw = br[:, :3], br[:, 3:4], bd[:, :3], bd[:, 3:4]
            trans = 2.0 * (rw * dv - dw * rv + _cross(rv, dv))
            pos_s[a:b, lo:hi] = (_rotate(rv, rw, np.broadcast_to(pt, (b - a, 3, vg)))
                                 + trans).transpose(0, 2, 1)
            if normals is not None:
                nt = nstat if nstat is not None else normals[a:b, idx].transpose(0, 2, 1)
                if has_scale:
                    nb = y[:, 17:26].reshape(b - a, 3, 3, vg)
                    nt = np.einsum("fijv,fjv->fiv", nb, np.broadcast_to(nt, (b - a, 3, vg)))
                o = _rotate(rv, rw, np.broadcast_to(nt, (b - a, 3, vg)))
                l2 = np.sqrt(o[:, 0] ** 2 + o[:, 1] ** 2 + o[:, 2] ** 2)[:, None]
                o = np.divide(o, l2, out=o.copy(), where=l2 > 0)
                nrm_s[a:b, lo:hi] = o.transpose(0, 2, 1)
    inv = np.empty_like(perm)
    inv[perm] = np.arange(v)
    np.take(pos_s, inv, axis=1, out=pos_out)
    if normals is not None:
        np.take(nrm_s, inv, axis=1, out=nrm_out)
    return pos_out, nrm_out, first_not_finite(pos_out)


def first_not_finite(positions: np.ndarray) -> tuple[int, int] | None:
    """(frame, vertex) of the first non-finite position of (F, V, 3), lowest frame
    first, or None (as the compiled kernel reports overflow)."""
    ok = np.isfinite(positions).all(axis=2)
    if ok.all():
        return None
    f, v = np.unravel_index(int(np.argmin(ok.reshape(-1))), ok.shape)
    return int(f), int(v)
