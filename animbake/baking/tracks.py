"""Tracks concatenated for a vectorised key selection, and what the compiled
kernel (``_refine.c``) and its numpy oracle (:mod:`animbake.oracles.refine`)
share: the rotation error and the CUBICSPLINE fit's constants.

Errors per sample: the distance between the values (translation, scale,
morph weights: Euclidean norm of the vector) or the rotation angle between
the quaternions (radians).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Tracks:
    """Tracks concatenated for a vectorised refinement.

    Attributes
    ----------
    times : (S,) float64 sample times, increasing within each track
    values : (S, C) float64 samples (rotation: unit quaternions, consecutive
        ones on the same hemisphere; other paths zero-padded to C)
    tol : (S,) float64 tolerance of each sample's track
    starts : (R,) int64 index of each track's first sample; ends : (R,) last
    rotation : bool, quaternion tracks (angle errors, slerp)
    """

    times: np.ndarray
    values: np.ndarray
    tol: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    rotation: bool

    @classmethod
    def build(cls, times: list, values: list, tols: list, rotation: bool) -> "Tracks":
        c = max(v.shape[1] for v in values)
        lens = np.array([len(t) for t in times], np.int64)
        starts = np.concatenate([[0], np.cumsum(lens)[:-1]]).astype(np.int64)
        vals = np.zeros((int(lens.sum()), c))
        for s, v in zip(starts, values):
            vals[s:s + len(v), :v.shape[1]] = v
        return cls(np.concatenate(times).astype(np.float64), vals,
                   np.repeat(np.asarray(tols, np.float64), lens), starts,
                   starts + lens - 1, rotation)


#: Weight of the chord slope in the tangent least squares (keeps segments with
#: fewer than two inner samples well posed; negligible where they have more).
RIDGE = 1e-3
#: Reweighting rounds towards the minimax tangents, and how far over the
#: tolerance a least-squares fit may be for them to be tried.
MINIMAX_ROUNDS = 4
MINIMAX_REACH = 1.5
#: Points per sample interval the cubic fit is fitted to and checked on (the
#: sample and 7 between it and the next: a segment bulges between samples).
CUBIC_POINTS = 8
