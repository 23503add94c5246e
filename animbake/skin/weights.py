"""Skin weights: the one normalisation rule every path uses.

glTF 2.0 3.7.3.3 "Skinned Mesh Attributes": the
weights of a vertex must sum to 1; for float weights the sum may differ from
1 by at most ``2e-7`` per non-zero weight (``defaults.SPEC_WEIGHT_EPS``).
The CPU deformer, the GPU deformer, the baked-glTF writer and ``info`` all
call :func:`normalize_weights`, so a vertex is renormalised (and counted)
exactly when the validator would flag it, and every evaluator sees the same
weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import defaults


@dataclass
class WeightReport:
    """What :func:`normalize_weights` changed.

    Attributes
    ----------
    renormalized : int
        Vertices whose weights' sum was outside the spec's bound and were
        rescaled.
    zero : int
        Vertices whose weights were all zero; they follow their first
        listed joint with full weight.
    """

    renormalized: int = 0
    zero: int = 0

    @property
    def changed(self) -> int:
        return self.renormalized + self.zero


def off_sum(weights: np.ndarray) -> np.ndarray:
    """Vertices whose weights break the spec's sum rule (3.7.3.3).

    Parameters
    ----------
    weights : (V, K) float32

    Returns
    -------
    (V,) bool: ``|sum - 1| > SPEC_WEIGHT_EPS * max(1, non-zero count)``, the
    sum taken exactly (float64) over the float32 values, as the Khronos
    validator does.
    """
    w = np.asarray(weights, np.float32)
    s = w.sum(axis=1, dtype=np.float64)
    nz = np.maximum(1, np.count_nonzero(w, axis=1))
    return np.abs(s - 1.0) > defaults.SPEC_WEIGHT_EPS * nz


def normalize_weights(joints: np.ndarray, weights: np.ndarray
                      ) -> tuple[np.ndarray, WeightReport]:
    """Renormalise skin weights per vertex (the one rule, see module doc).

    Parameters
    ----------
    joints : (V, K) unsigned int (unused by the rule; kept for callers that
        pass a primitive's pair)
    weights : (V, K) float32

    Returns
    -------
    (V, K) float32 weights, each row within the spec's bound of 1, and a
    :class:`WeightReport`. Rows off by more than the bound are divided by
    their sum (as three.js and Blender do); the float32 rounding left over
    goes to the row's largest weight. All-zero rows get weight 1 on
    influence 0 (as three.js does). Rows within the bound are returned
    bit-for-bit unchanged.
    """
    w = np.asarray(weights, np.float32)
    if w.shape[0] == 0:
        return w, WeightReport()
    s = w.sum(axis=1, dtype=np.float64)
    zero = s <= 0
    off = off_sum(w) & ~zero
    rep = WeightReport(int(off.sum()), int(zero.sum()))
    if not (off.any() or zero.any()):
        return w, rep
    w = w.copy()
    if off.any():
        rows = np.flatnonzero(off)
        r = (w[rows].astype(np.float64) / s[rows, None]).astype(np.float32)
        # the float32 rounding of the quotients may itself break the bound:
        # give the remainder to the largest weight (it moves least, relatively)
        big = np.argmax(r, axis=1)
        rest = 1.0 - r.sum(axis=1, dtype=np.float64)
        r[np.arange(rows.size), big] = (r[np.arange(rows.size), big].astype(np.float64)
                                        + rest).astype(np.float32)
        w[rows] = r
    if zero.any():
        w[zero] = 0.0
        w[zero, 0] = 1.0
    return w, rep


def primitive_weights(prim) -> np.ndarray:
    """(V, K) float32: a primitive's weights under the rule, computed once.

    A model is read-only after loading, so the result is kept on the
    primitive; every deformer (compiled, DQS, GPU upload) asks here instead of
    renormalising per evaluation chunk.
    """
    w = prim.__dict__.get("_normalized_weights")
    if w is None:
        w = normalize_weights(prim.joints, prim.weights)[0]
        prim.__dict__["_normalized_weights"] = w
    return w
