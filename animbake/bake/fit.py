"""Key selection for many tracks at once: LINEAR (Ramer-Douglas-Peucker) and
CUBICSPLINE (Hermite, least-squares tangents, knot insertion).

Input -> output example::

    200 rotation tracks of 433 samples each, tolerance 1e-3 rad per track
    -> the sample indices each track keeps, every sample within its
       track's tolerance of the interpolated keys

All tracks of a group are concatenated into one array and refined level by
level: every round adds, in every segment whose worst sample is over its
track's tolerance, that worst sample as a key. One round is a few numpy
calls over all samples of all tracks, so the cost does not depend on the
number of tracks or segments (the old per-segment loop made 40k small
numpy calls on a dance clip).

Errors per sample: the distance between the values (translation, scale,
morph weights: Euclidean norm of the vector) or the rotation angle between
the quaternions (radians).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..anim.interp import slerp_pairs
from ..skin.compiled import threads
from . import _refine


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


def rotation_angle(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """(S,) angle in radians of the rotation between unit quaternions q and r (S, 4).

    4 asin(|q - r| / 2) with r on q's hemisphere: exact for small angles,
    where 2 acos(|q . r|) loses half the digits.
    """
    s = np.where(np.einsum("ij,ij->i", q, r) < 0, -1.0, 1.0)
    d = np.linalg.norm(q - s[:, None] * r, axis=1)
    return 4.0 * np.arcsin(np.minimum(d * 0.5, 1.0))


def _errors(tr: Tracks, approx: np.ndarray) -> np.ndarray:
    if tr.rotation:
        n = np.linalg.norm(approx, axis=1, keepdims=True)
        return rotation_angle(approx / np.where(n > 0, n, 1.0), tr.values)
    return np.linalg.norm(approx - tr.values, axis=1)


def _neighbours(keep: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(S,) index of the kept sample at or before / at or after each sample."""
    idx = np.arange(keep.size)
    prev = np.maximum.accumulate(np.where(keep, idx, -1))
    nxt = np.minimum.accumulate(np.where(keep, idx, keep.size)[::-1])[::-1]
    return prev, nxt


def _linear(tr: Tracks, prev, nxt) -> np.ndarray:
    t = tr.times
    span = t[nxt] - t[prev]
    u = np.where(span > 0, (t - t[prev]) / np.where(span > 0, span, 1.0), 0.0)
    if tr.rotation:
        return slerp_pairs(tr.values[prev], tr.values[nxt], u)
    return tr.values[prev] * (1 - u)[:, None] + tr.values[nxt] * u[:, None]


#: Weight of the chord slope in the tangent least squares (keeps segments with
#: fewer than two inner samples well posed; negligible where they have more).
_RIDGE = 1e-3


def _cubic(tr: Tracks, prev, nxt):
    """Hermite fit of every segment: (approx (S, C), out tangent of each
    segment start (S, C), in tangent of each segment end (S, C)) indexed by
    the segment's first key.

    glTF 2.0 Appendix C, cubic spline: with td = t_{k+1} - t_k and s in [0, 1],
    p(s) = h00 v_k + td h10 b_k + h01 v_{k+1} + td h11 a_{k+1}. The in and out
    tangents of a key are independent, so each segment's two tangents are
    solved on their own, by least squares over the samples inside it.
    """
    t, v = tr.times, tr.values
    n = t.size
    td = t[nxt] - t[prev]
    inner = nxt > prev
    s = np.where(inner, (t - t[prev]) / np.where(inner, td, 1.0), 0.0)
    s2, s3 = s * s, s * s * s
    h00, h10 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s
    h01, h11 = -2 * s3 + 3 * s2, s3 - s2
    a1, a2 = td * h10, td * h11  # design matrix columns (per sample)
    r = v - h00[:, None] * v[prev] - h01[:, None] * v[nxt]
    w = inner.astype(np.float64)
    seg = prev  # samples of a segment share its first key's index
    m11 = np.bincount(seg, w * a1 * a1, n)
    m12 = np.bincount(seg, w * a1 * a2, n)
    m22 = np.bincount(seg, w * a2 * a2, n)
    # segment length (for the ridge and the chord slope), at the segment's first key
    seg_td = np.zeros(n)
    seg_td[prev[inner]] = td[inner]
    nx = np.zeros(n, np.int64)
    nx[prev[inner]] = nxt[inner]
    has = seg_td > 0
    lam = _RIDGE * np.where(has, seg_td, 1.0) ** 2
    chord = np.where(has[:, None], (v[nx] - v) / np.where(has, seg_td, 1.0)[:, None], 0.0)
    m11, m22 = m11 + lam, m22 + lam
    det = m11 * m22 - m12 * m12
    det = np.where(det > 0, det, 1.0)
    out_t = np.zeros_like(v)
    in_t = np.zeros_like(v)
    for c in range(v.shape[1]):
        b1 = np.bincount(seg, w * a1 * r[:, c], n) + lam * chord[:, c]
        b2 = np.bincount(seg, w * a2 * r[:, c], n) + lam * chord[:, c]
        out_t[:, c] = (m22 * b1 - m12 * b2) / det
        in_t[:, c] = (m11 * b2 - m12 * b1) / det
    approx = (h00[:, None] * v[prev] + (td * h10)[:, None] * out_t[prev]
              + h01[:, None] * v[nxt] + (td * h11)[:, None] * in_t[prev])
    approx = np.where(inner[:, None], approx, v)
    return approx, out_t, in_t


def refine_reference(tr: Tracks, cubic: bool = False, keep: np.ndarray | None = None):
    """Keys of every track so that each sample is within its track's tolerance
    (numpy, level by level: the oracle of the compiled LINEAR kernel).

    Parameters
    ----------
    tr : Tracks
    cubic : fit CUBICSPLINE segments instead of LINEAR ones
    keep : (S,) bool, samples that must stay keys (default: each track's ends)

    Returns
    -------
    keep : (S,) bool, the kept samples (always each track's first and last)
    out_t, in_t : (S, C) float64 (cubic only, else None): at each kept key,
        the out tangent of the segment it starts and the in tangent of the
        key that ends it (``in_t[k]`` belongs to the next kept key).
    """
    n = tr.times.size
    if keep is None:
        keep = np.zeros(n, bool)
    keep = keep.copy()
    keep[tr.starts] = True
    keep[tr.ends] = True
    while True:
        prev, nxt = _neighbours(keep)
        if cubic:
            approx, out_t, in_t = _cubic(tr, prev, nxt)
        else:
            approx = _linear(tr, prev, nxt)
        e = np.where(keep, 0.0, _errors(tr, approx))
        over = e > tr.tol
        if not over.any():
            break
        # the worst sample of each segment with a sample over the tolerance
        kidx = np.flatnonzero(keep)
        segmax = np.maximum.reduceat(np.where(over, e, -1.0), kidx)
        run = np.searchsorted(kidx, np.arange(n), side="right") - 1
        cand = over & (e == segmax[run])
        ci = np.flatnonzero(cand)
        first = np.concatenate([[True], run[ci][1:] != run[ci][:-1]])
        keep[ci[first]] = True
    if cubic:
        return keep, out_t, in_t
    return keep, None, None


#: Below this many samples the compiled refinement runs on one thread.
_THREAD_MIN_SAMPLES = 20000
_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    if _POOL is None:
        _POOL = ThreadPoolExecutor(threads(), thread_name_prefix="animbake-refine")
    return _POOL


def _track_ranges(tr: Tracks, n: int) -> list:
    """[(r0, r1)] cutting the tracks into n contiguous ranges of about equal samples."""
    lens = np.maximum(tr.ends - tr.starts + 1, 0)
    cum = np.cumsum(lens)
    cuts = np.searchsorted(cum, np.linspace(0, cum[-1], n + 1)[1:-1], side="left") + 1
    cuts = np.unique(np.concatenate([[0], np.minimum(cuts, lens.size), [lens.size]]))
    return list(zip(cuts[:-1].tolist(), cuts[1:].tolist()))


def refine_linear_compiled(tr: Tracks, keep: np.ndarray | None = None) -> np.ndarray:
    """The LINEAR keys of :func:`refine_reference`, by the C kernel ``_refine.c``.

    Parameters
    ----------
    tr : Tracks; its tolerance must be constant within each track
    keep : (S,) bool, samples that must stay keys (default: each track's ends)

    Returns
    -------
    (S,) bool, the kept samples
    """
    n = tr.times.size
    keep = np.zeros(n, bool) if keep is None else np.array(keep, bool, copy=True)
    if keep.shape != (n,):
        raise ValueError(f"keep has shape {keep.shape}, needs ({n},)")
    r = tr.starts.size
    if n == 0 or r == 0:
        return keep
    starts = np.ascontiguousarray(tr.starts, np.int64)
    ends = np.ascontiguousarray(tr.ends, np.int64)
    times = np.ascontiguousarray(tr.times, np.float64)
    values = np.ascontiguousarray(tr.values, np.float64)
    if values.ndim != 2 or values.shape[0] != n:
        raise ValueError(f"values have shape {values.shape}, needs ({n}, C)")
    tol = np.ascontiguousarray(tr.tol[np.clip(starts, 0, n - 1)], np.float64)
    args = (keep, times, values, tol, starts, ends, values.shape[1], int(tr.rotation),
            float(defaults.SLERP_LINEAR_DOT), n, r)
    k = min(threads(), r) if n >= _THREAD_MIN_SAMPLES else 1
    if k == 1:
        _refine.refine(*args, 0, r)
    else:
        list(_pool().map(lambda ab: _refine.refine(*args, ab[0], ab[1]), _track_ranges(tr, k)))
    return keep


def refine(tr: Tracks, cubic: bool = False, keep: np.ndarray | None = None,
           compiled: bool = True):
    """Keys of every track so that each sample is within its track's tolerance.

    LINEAR runs the C kernel (:func:`refine_linear_compiled`) unless
    ``compiled=False`` or a track's tolerance varies along it; CUBICSPLINE
    and those cases run :func:`refine_reference`. Parameters and returns as
    :func:`refine_reference`.
    """
    if cubic or not compiled or tr.times.size == 0 or \
            not np.array_equal(tr.tol, np.repeat(tr.tol[tr.starts], tr.ends - tr.starts + 1)):
        return refine_reference(tr, cubic, keep)
    return refine_linear_compiled(tr, keep), None, None
