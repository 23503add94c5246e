"""The compiled CPU deformer: linear blend skinning in C (``_lbs.c``),
parallel over frame ranges on all cores.

Same maths as the numpy oracle :func:`animbake.oracles.lbs.skin` (glTF 2.0
3.7.3), but each vertex gathers only the influences it has (O(influences)
per vertex), in float32 like the GPU, and the float32 output is checked for
overflow inside the same pass. Where the extension is not built, or
``ANIMBAKE_BACKEND=numpy`` (:mod:`animbake.backend`), :func:`skin` and
:func:`vertex_error` run their oracles (:mod:`animbake.oracles.lbs`, same
names and signatures) instead.
"""

from __future__ import annotations

import numpy as np

from .. import backend, parallel
from ..oracles import lbs as oracle
from ..skeleton.transforms import normal_matrices
from .contract import error_options


def matrix_rows(skin_mats: np.ndarray, normals: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """Kernel inputs from ``jointWorld * inverseBind``.

    Parameters
    ----------
    skin_mats : (F, J, 4, 4) float64

    Returns
    -------
    rows : (F, J, 12) float32, rows 0-2 of each matrix
    nrows : (F, J, 12) float32 rows of the inverse-transpose 3x3 (padded with
        a zero column), or None
    """
    f, j = skin_mats.shape[:2]
    rows = np.ascontiguousarray(skin_mats[:, :, :3, :], np.float32).reshape(f, j, 12)
    nrows = None
    if normals:
        nrows = np.zeros((f, j, 3, 4), np.float32)
        nrows[..., :3] = normal_matrices(skin_mats[:, :, :3, :3])
        nrows = nrows.reshape(f, j, 12)
    return rows, nrows


def skin(positions: np.ndarray, normals: np.ndarray | None, joints: np.ndarray,
         weights: np.ndarray, skin_mats: np.ndarray, out_positions: np.ndarray | None = None,
         out_normals: np.ndarray | None = None
         ) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int] | None]:
    """Linear blend skinning of every vertex at every frame (compiled), as
    :class:`~animbake.skin.contract.SkinFunction` says.
    """
    _lbs = backend.kernel("lbs")
    if _lbs is None:
        return oracle.skin(positions, normals, joints, weights, skin_mats, out_positions,
                           out_normals)
    f, nj = skin_mats.shape[:2]
    v, k = joints.shape
    rows, nrows = matrix_rows(skin_mats, normals is not None)
    pos = np.ascontiguousarray(positions, np.float32)
    nrm = None if normals is None else np.ascontiguousarray(normals, np.float32)
    jt = np.ascontiguousarray(joints, np.int32)
    wt = np.ascontiguousarray(weights, np.float32)
    po = np.empty((f, v, 3), np.float32) if out_positions is None else out_positions
    no = None
    if normals is not None:
        no = np.empty((f, v, 3), np.float32) if out_normals is None else out_normals
    for a in (po, no):
        if a is not None and not (a.flags.c_contiguous and a.dtype == np.float32
                                  and a.shape == (f, v, 3)):
            raise ValueError("output buffers must be C-contiguous (F, V, 3) float32")
    if f == 0 or v == 0:
        return po, no, None
    args = (po, no, pos, int(pos.ndim == 3), nrm, int(nrm is not None and nrm.ndim == 3),
            jt, wt, k, rows, nrows, v, nj, f)
    n = min(parallel.threads(), f)
    if n == 1:
        bad = [_lbs.skin(*args, 0, f)]
    else:
        cuts = np.linspace(0, f, n + 1).astype(int)
        bad = list(parallel.pool().map(lambda ab: _lbs.skin(*args, int(ab[0]), int(ab[1])),
                               zip(cuts[:-1], cuts[1:])))
    bad = [b for b in bad if b >= 0]
    first = None
    if bad:
        b = min(bad)
        first = (b // v, b % v)
    return po, no, first


def vertex_error(pos_a: np.ndarray, pos_b: np.ndarray | None, joints: np.ndarray,
                 weights: np.ndarray, world_a: np.ndarray, world_b: np.ndarray,
                 nodes: np.ndarray, inverse_bind: np.ndarray,
                 hist: np.ndarray | None = None, hist_scale: float = 0.0,
                 bound: np.ndarray | None = None, floor: float = 0.0,
                 counts: np.ndarray | None = None) -> np.ndarray:
    """Per-frame max distance between two deformations of one primitive (compiled).

    The distance of every vertex between ``sum_k w_k A[j_k] pa`` and
    ``sum_k w_k B[j_k] pb``, with the skinning matrices ``A[j] =
    world_a[nodes[j]] * inverse_bind[j]`` (glTF 2.0 3.7.3) formed in the
    kernel, in float64, without writing either deformation: what key
    reduction measures (baking/measure.py).

    Parameters
    ----------
    pos_a : (V, 3) or (F, V, 3) float64, positions (morphed) of side A
    pos_b : same for side B, or None when it is ``pos_a`` (no morph targets:
        the blend of A - B is applied once)
    joints : (V, K) int, weights : (V, K) float32 normalised
        (a rigid mesh: K = 1, joints 0, weights 1, nodes [its node], identity)
    world_a, world_b : (F, N, 4, 4) float64 world matrices of every node
        (C-contiguous arrays are read in place)
    nodes : (J,) int, the node of each joint; inverse_bind : (J, 4, 4) float64
    hist : (B,) int64, optional; every error is counted into bin
        ``min(B - 1, floor(e * hist_scale))`` (NaN and inf into the last)
    bound : (F, J) float64, optional (:func:`animbake.skin.error_bound.joint_bounds`;
        with ``pos_b`` None and static ``pos_a``, no ``hist``): a vertex whose
        ``sum_k w_k bound[f, j_k]`` is under ``floor`` is not measured
    floor : float, with ``bound``
    counts : (V,) int64, optional (with ``pos_b`` None and static ``pos_a``): how
        many vertices each vertex stands for (duplicates measured once); its
        error counts that many times into ``hist``

    Returns
    -------
    (F,) float64 max error per frame (inf where an error is NaN); with
    ``bound``, at most that and equal to it wherever it is at least ``floor``
    """
    _lbs = backend.kernel("lbs")
    if _lbs is None:
        return oracle.vertex_error(pos_a, pos_b, joints, weights, world_a, world_b, nodes,
                                   inverse_bind, hist, hist_scale, bound, floor, counts)
    f, n = world_a.shape[:2]
    v, k = joints.shape
    bd, ct = error_options(f, np.size(nodes), pos_a, pos_b, hist, bound, counts)
    out = np.zeros(f)
    if f == 0 or v == 0:
        return out
    pa = np.ascontiguousarray(pos_a, np.float64)
    pb = None if pos_b is None else np.ascontiguousarray(pos_b, np.float64)
    jt = np.ascontiguousarray(joints, np.int32)
    wt = np.ascontiguousarray(weights, np.float32)
    wa = np.ascontiguousarray(world_a, np.float64)
    wb = np.ascontiguousarray(world_b, np.float64)
    nd = np.ascontiguousarray(nodes, np.int32)
    ib = np.ascontiguousarray(inverse_bind, np.float64)
    if wb.shape != wa.shape or wa.shape[2:] != (4, 4) or ib.shape != (nd.size, 4, 4):
        raise ValueError("world_a and world_b must both be (F, N, 4, 4), inverse_bind (J, 4, 4)")
    nt = min(parallel.threads(), f, max(1, (f * v) // 20000))

    def run(ab, h):
        _lbs.error(out, h, float(hist_scale), pa, int(pa.ndim == 3), pb,
                   int(pb is not None and pb.ndim == 3), jt, wt, k, wa, wb, nd, ib, v,
                   nd.size, n, f, int(ab[0]), int(ab[1]), bd, float(floor), ct)

    if nt == 1:
        run((0, f), hist)
        return out
    cuts = np.linspace(0, f, nt + 1).astype(int)
    hists = [None if hist is None else np.zeros_like(hist) for _ in range(nt)]
    list(parallel.pool().map(lambda a: run(*a), zip(zip(cuts[:-1], cuts[1:]), hists)))
    if hist is not None:
        for h in hists:
            hist += h
    return out
