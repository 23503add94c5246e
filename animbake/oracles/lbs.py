"""The oracle of ``skin/_lbs.c``: morph targets, then linear blend skinning.

This numpy code is the oracle every other path (the compiled kernel of
:mod:`animbake.skin.compiled`, the GPU vertex shader, the baked file) is
checked against; :func:`skin` and :func:`vertex_error` have the names and
signatures of the compiled wrappers, and run in their place on the numpy
backend (:mod:`animbake.backend`); :func:`deform` is the oracle of
:func:`animbake.skin.deformer.deform`, the whole deformation of an instance. It follows glTF 2.0 3.7.2.2 "Morph
Targets" and 3.7.3 "Skins" literally:

* morph:  ``p = p0 + sum_t w_t * dp_t`` (likewise normals);
* skin:   ``p' = sum_i w_i * (jointWorld_i * inverseBind_i) * p``; the skinned
  mesh node's own transform is ignored (3.7.3.1);
* rigid:  ``p' = nodeWorld * p``.

Normals use each joint's inverse-transpose, blended by the same weights, then
renormalised (the Khronos sample viewer does the same).
"""

from __future__ import annotations

import numpy as np

from .. import defaults
from ..deformed import Deformed, check_finite
from ..skeleton.transforms import normal_matrices
from ..skin.contract import error_options
from ..skin.weights import WeightReport, normalize_weights  # noqa: F401  (the one rule)
from ._finite import first_not_finite


def morph(base: np.ndarray, deltas: np.ndarray | None, weights: np.ndarray | None,
          frames: int) -> np.ndarray:
    """Apply morph targets.

    Parameters
    ----------
    base : (V, 3) float32
    deltas : (T, V, 3) float32 or None
    weights : (F, T) float64 or None
    frames : int, F

    Returns
    -------
    (F, V, 3) float32 (a broadcast view of ``base`` when nothing morphs).
    """
    v = base.shape[0]
    if deltas is None or weights is None or deltas.shape[0] == 0:
        return np.broadcast_to(base, (frames, v, 3))
    d = deltas.reshape(deltas.shape[0], v * 3)
    out = (np.asarray(weights, np.float32) @ d).reshape(frames, v, 3)
    out += base
    return out


def dense_weights(joints: np.ndarray, weights: np.ndarray, n_joints: int,
                  lo: int = 0, hi: int | None = None) -> np.ndarray:
    """Dense transposed weight matrix of vertices ``lo:hi``.

    Parameters
    ----------
    joints : (V, K) uint32
    weights : (V, K) float32
    n_joints : int, J

    Returns
    -------
    (J, hi - lo) float32; entry [j, v] is the total weight of joint j on
    vertex v (repeated joint indices add up, as the sum in 3.7.3 does).
    """
    hi = joints.shape[0] if hi is None else hi
    vb = hi - lo
    j = joints[lo:hi].astype(np.int64)
    v = np.arange(vb, dtype=np.int64)[:, None]
    flat = (j * vb + v).reshape(-1)
    w = np.bincount(flat, weights[lo:hi].reshape(-1).astype(np.float64),
                    minlength=n_joints * vb)
    return w.astype(np.float32).reshape(n_joints, vb)


def _apply(y: np.ndarray, p: np.ndarray, affine: bool) -> np.ndarray:
    """(fc, 3, C, Vb) blended rows times (fc|1, 3, Vb) points -> (fc, 3, Vb)."""
    o = y[:, :, 0] * p[:, None, 0]
    o += y[:, :, 1] * p[:, None, 1]
    o += y[:, :, 2] * p[:, None, 2]
    if affine:
        o += y[:, :, 3]
    return o


@np.errstate(all="ignore")  # overflow is reported in ``bad``, as the kernel does
def skin(positions: np.ndarray, normals: np.ndarray | None, joints: np.ndarray,
         weights: np.ndarray, skin_mats: np.ndarray, out_positions: np.ndarray | None = None,
         out_normals: np.ndarray | None = None
         ) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int] | None]:
    """Linear blend skinning of every vertex at every frame (the oracle of
    :func:`animbake.skin.compiled.skin`).

    The blend ``sum_i w_i M_i`` is one matrix product per batch of frames:
    dense weights (J, V) times the joints' matrix rows, which BLAS runs at
    full speed; the product is then applied to the points.

    Parameters
    ----------
    positions : (F, V, 3) or (V, 3) float32
        Bind-pose (possibly morphed) positions.
    normals : (F, V, 3) or (V, 3) float32, or None
    joints : (V, K) uint32, indices into the skin's joints
    weights : (V, K) float32, already normalised
    skin_mats : (F, J, 4, 4) float64, from :func:`animbake.oracles.world.joint_matrices`
    out_positions, out_normals : (F, V, 3) float32, optional
        Caller-owned buffers to write into (every element is written).

    Returns
    -------
    positions : (F, V, 3) float32
    normals : (F, V, 3) float32 unit vectors, or None
    bad : (frame, vertex) of the first position that is not a finite float32
        (lowest frame first), or None
    """
    f, nj = skin_mats.shape[:2]
    v = joints.shape[0]
    rows = skin_mats[:, :, :3, :].astype(np.float32)          # (F, J, 3, 4)
    if normals is not None:
        nrows = normal_matrices(skin_mats[:, :, :3, :3]).astype(np.float32)  # (F, J, 3, 3)
    pos_out = np.empty((f, v, 3), np.float32) if out_positions is None else out_positions
    nrm_out = None
    if normals is not None:
        nrm_out = np.empty((f, v, 3), np.float32) if out_normals is None else out_normals
    vblock = max(1, min(v, defaults.SKIN_DENSE_ELEMENTS // max(nj, 1)))
    for lo in range(0, v, vblock):
        hi = min(v, lo + vblock)
        vb = hi - lo
        wt = dense_weights(joints, weights, nj, lo, hi)         # (J, Vb)
        fc = max(1, min(f, defaults.SKIN_BLOCK_BYTES // (48 * vb)))
        pstat = positions.ndim == 2
        if pstat:
            pt = np.ascontiguousarray(positions[lo:hi].T)[None]  # (1, 3, Vb)
        if normals is not None and normals.ndim == 2:
            nt = np.ascontiguousarray(normals[lo:hi].T)[None]
        for a in range(0, f, fc):
            b = min(f, a + fc)
            r = rows[a:b].transpose(0, 2, 3, 1).reshape(-1, nj)   # (fc*12, J)
            y = (r @ wt).reshape(b - a, 3, 4, vb)
            p = pt if pstat else positions[a:b, lo:hi].transpose(0, 2, 1)
            pos_out[a:b, lo:hi] = _apply(y, p, True).transpose(0, 2, 1)
            if normals is not None:
                r = nrows[a:b].transpose(0, 2, 3, 1).reshape(-1, nj)
                y = (r @ wt).reshape(b - a, 3, 3, vb)
                n = nt if normals.ndim == 2 else normals[a:b, lo:hi].transpose(0, 2, 1)
                o = _apply(y, n, False)
                ln = np.sqrt(o[:, 0] ** 2 + o[:, 1] ** 2 + o[:, 2] ** 2)[:, None]
                np.divide(o, ln, out=o, where=ln > 0)
                nrm_out[a:b, lo:hi] = o.transpose(0, 2, 1)
    return pos_out, nrm_out, first_not_finite(pos_out)


def rigid(positions: np.ndarray, normals: np.ndarray | None, node_world: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray | None]:
    """Transform vertices by their node's world matrix (unskinned meshes).

    Parameters
    ----------
    positions : (F, V, 3) or (V, 3) float32
    normals : (F, V, 3) or (V, 3) float32, or None
    node_world : (F, 4, 4) float64

    Returns
    -------
    positions : (F, V, 3) float32; normals : (F, V, 3) float32 or None
    """
    m = node_world.astype(np.float32)
    p = positions if positions.ndim == 3 else positions[None]
    pos = (p @ np.swapaxes(m[:, :3, :3], 1, 2) + m[:, None, :3, 3]).astype(np.float32)
    nrm = None
    if normals is not None:
        # row-vector form of N n with N = (M^-1)^T  is  n @ N^T
        nmat = np.swapaxes(normal_matrices(node_world[:, :3, :3]), 1, 2).astype(np.float32)
        n = normals if normals.ndim == 3 else normals[None]
        nrm = np.array(n @ nmat, np.float32)
        _normalize(nrm)
    return pos, nrm


def _normalize(v: np.ndarray) -> None:
    n = np.sqrt(np.einsum("...i,...i->...", v, v))[..., None]
    np.divide(v, n, out=v, where=n > 0)


#: bytes of blended matrices :func:`vertex_error` holds at once
_ERROR_BLOCK_BYTES = 64 << 20


def _blend_apply(mats: np.ndarray, joints: np.ndarray, w: np.ndarray, pos: np.ndarray
                 ) -> np.ndarray:
    """``sum_k w_k M[j_k] p`` of every vertex: mats (f, J, 3, 4), joints and w
    (V, K), pos (V, 3) or (f, V, 3) float64 -> (f, V, 3) float64."""
    m = np.einsum("vk,fvkij->fvij", w, mats[:, joints])
    sub = "vj" if pos.ndim == 2 else "fvj"
    return np.einsum(f"fvij,{sub}->fvi", m[..., :3], pos) + m[..., 3]


def vertex_error(pos_a: np.ndarray, pos_b: np.ndarray | None, joints: np.ndarray,
                 weights: np.ndarray, world_a: np.ndarray, world_b: np.ndarray,
                 nodes: np.ndarray, inverse_bind: np.ndarray,
                 hist: np.ndarray | None = None, hist_scale: float = 0.0,
                 bound: np.ndarray | None = None, floor: float = 0.0,
                 counts: np.ndarray | None = None) -> np.ndarray:
    """Per-frame max distance between two deformations of one primitive (the
    oracle of :func:`animbake.skin.compiled.vertex_error`, same parameters).

    Both sides are skinned in float64 (glTF 2.0 3.7.3: ``A[j] =
    world_a[nodes[j]] * inverse_bind[j]``, blended by the weights), a few
    frames at a time, and the distance of every vertex is taken. A NaN
    distance counts as +inf (it is the max and goes to the last bin). With
    ``bound`` ((F, J) float64), the vertices whose ``sum_k w_k bound[f, j_k]``
    is under ``floor`` are left out of the max. ``counts`` ((V,) int): each
    vertex's error counts that many times into ``hist``.

    Returns
    -------
    (F,) float64 max error per frame; ``hist`` (B,) int64, when given, has
    every error counted into bin ``min(B - 1, floor(e * hist_scale))``.
    """
    f, n = world_a.shape[:2]
    v, k = joints.shape
    bound, counts = error_options(f, np.size(nodes), pos_a, pos_b, hist, bound, counts)
    out = np.zeros(f)
    if f == 0 or v == 0:
        return out
    jt = np.asarray(joints, np.int64)
    nd = np.asarray(nodes, np.int64).reshape(-1)
    ib = np.asarray(inverse_bind, np.float64)
    wa, wb = np.asarray(world_a, np.float64), np.asarray(world_b, np.float64)
    if wb.shape != wa.shape or wa.shape[2:] != (4, 4) or ib.shape != (nd.size, 4, 4):
        raise ValueError("world_a and world_b must both be (F, N, 4, 4), inverse_bind (J, 4, 4)")
    if jt.size and not (0 <= jt.min() and jt.max() < nd.size):
        bad = jt[(jt < 0) | (jt >= nd.size)][0]
        raise ValueError(f"vertex_error: joint index {bad} out of range")
    if nd.size and not (0 <= nd.min() and nd.max() < n):
        bad = nd[(nd < 0) | (nd >= n)][0]
        raise ValueError(f"vertex_error: node index {bad} out of range")
    if hist is not None and hist.size == 0:
        raise ValueError("vertex_error: empty histogram")
    w = np.asarray(weights, np.float32).astype(np.float64)
    pa = np.asarray(pos_a, np.float64)
    pb = pa if pos_b is None else np.asarray(pos_b, np.float64)
    step = max(1, _ERROR_BLOCK_BYTES // (v * max(k, 1) * 96))
    with np.errstate(all="ignore"):  # a non-finite error is the answer, not a failure
        for a in range(0, f, step):
            b = min(f, a + step)
            ma = (wa[a:b, nd] @ ib)[:, :, :3, :]
            mb = (wb[a:b, nd] @ ib)[:, :, :3, :]
            ea = _blend_apply(ma, jt, w, pa if pa.ndim == 2 else pa[a:b])
            eb = _blend_apply(mb, jt, w, pb if pb.ndim == 2 else pb[a:b])
            e = np.sqrt(((ea - eb) ** 2).sum(axis=2))
            e[np.isnan(e)] = np.inf
            if bound is not None:  # (f, V): the vertices that cannot reach floor
                bd = bound[a:b]
                beta = np.einsum("vk,fvk->fv", np.abs(w), bd[:, jt])
                e[beta < floor] = 0.0
            out[a:b] = e.max(axis=1)
            if hist is not None:
                nb = hist.size
                s = e * float(hist_scale)
                idx = np.where(s < nb - 1, s, nb - 1).astype(np.int64)
                cw = None if counts is None else \
                    np.broadcast_to(np.asarray(counts, np.float64), idx.shape).reshape(-1)
                hist += np.rint(np.bincount(idx.reshape(-1), cw, minlength=nb)).astype(hist.dtype)
    return out


def deform(ev, inst, normals: bool = True, skinning: str = "lbs") -> list[Deformed]:
    """The numpy oracle of :func:`animbake.skin.deformer.deform` (same name and
    signature): every primitive of an instance of the evaluation ``ev``,
    morphed then skinned (or moved rigidly), in float64 then float32. Linear
    blend skinning only: ``skinning`` must be ``"lbs"`` (dual quaternions are
    numpy already, :mod:`animbake.skin.dqs`).

    Returns
    -------
    list of Deformed
        Per primitive: positions (F, V, 3), normals (F, V, 3) or None.
    """
    if skinning != "lbs":
        raise ValueError(f"the oracle deforms by linear blend skinning only, not {skinning!r}")
    mesh = ev.model.meshes[inst.mesh]
    f = ev.times.size
    wts = ev.morph_weights(inst)
    smats = ev.skin_matrices(inst.skin) if inst.skin is not None else None
    out = []
    for pi, prim in enumerate(mesh.primitives):
        with np.errstate(all="ignore"):  # overflow is checked just below
            pos = morph(prim.positions, prim.targets.positions, wts, f)
            nrm = None
            if normals and prim.normals is not None:
                nrm = morph(prim.normals, prim.targets.normals, wts, f)
            if smats is not None and prim.joints is not None:
                w, _ = normalize_weights(prim.joints, prim.weights)
                p, n, _ = skin(pos, nrm, prim.joints, w, smats)
            else:
                p, n = rigid(pos, nrm, ev.world[:, inst.node])
        check_finite(p, ev.times, f"positions of node {inst.node} primitive {pi}, vertex")
        out.append(Deformed(p, n))
    return out
