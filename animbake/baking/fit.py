"""Key selection for many tracks at once: LINEAR (Ramer-Douglas-Peucker) and
CUBICSPLINE (Hermite, least-squares tangents, longest segments).

Input -> output example::

    200 rotation tracks of 433 samples each, tolerance 1e-3 rad per track
    -> the sample indices each track keeps, every sample within its
       track's tolerance of the interpolated keys

All tracks of a group are concatenated into one array (:class:`Tracks`).
LINEAR: between every two kept samples, the worst inner sample becomes a key
while it is over its track's tolerance, and both halves are examined again.
The C kernel ``_refine.c`` does this per track on all cores
(:func:`refine_linear_compiled`); :func:`refine_reference` does it level by
level in numpy (every round a few numpy calls over all samples of all
tracks) and is the oracle: same keys, tested.

CUBICSPLINE (:func:`refine_cubic`, C; :func:`refine_cubic_reference`, numpy):
from each key the segment is made as long as its least-squares Hermite
curve stays within the tolerance at the samples and between them.

Errors per sample: the distance between the values (translation, scale,
morph weights: Euclidean norm of the vector) or the rotation angle between
the quaternions (radians).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import backend, defaults, parallel
from ..anim.interp import slerp_pairs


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
        # ties: within the last bits of the worst error (see defaults.REFINE_TIE_REL)
        worst = segmax[run]
        cand = over & (e >= worst - (defaults.REFINE_TIE_REL * worst
                                     + defaults.REFINE_TIE_TOL * tr.tol))
        ci = np.flatnonzero(cand)
        first = np.concatenate([[True], run[ci][1:] != run[ci][:-1]])
        keep[ci[first]] = True
    if cubic:
        return keep, out_t, in_t
    return keep, None, None


#: Below this many samples the compiled refinement runs on one thread.
_THREAD_MIN_SAMPLES = 20000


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
    _refine = backend.kernel("refine")
    if _refine is None:  # not built, or ANIMBAKE_BACKEND=numpy: the oracle
        return refine_reference(tr, False, keep)[0]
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
            float(defaults.SLERP_LINEAR_DOT), float(defaults.REFINE_TIE_REL),
            float(defaults.REFINE_TIE_TOL), n, r)
    k = min(parallel.threads(), r) if n >= _THREAD_MIN_SAMPLES else 1
    if k == 1:
        _refine.refine(*args, 0, r)
    else:
        list(parallel.pool().map(lambda ab: _refine.refine(*args, ab[0], ab[1]), _track_ranges(tr, k)))
    return keep


def _constant_tol(tr: Tracks) -> bool:
    lens = tr.ends - tr.starts + 1
    return bool((lens >= 0).all()) and np.array_equal(tr.tol, np.repeat(tr.tol[tr.starts], lens))


def refine(tr: Tracks, cubic: bool = False, keep: np.ndarray | None = None,
           compiled: bool = True):
    """Keys of every track so that each sample is within its track's tolerance.

    LINEAR runs the C kernel (:func:`refine_linear_compiled`) unless
    ``compiled=False`` or a track's tolerance varies along it (then
    :func:`refine_reference`); CUBICSPLINE runs :func:`refine_cubic`.
    Parameters and returns as :func:`refine_reference`.
    """
    if cubic:
        return refine_cubic(tr, keep) if compiled else refine_cubic_reference(tr, keep)
    if not compiled or tr.times.size == 0 or not _constant_tol(tr):
        return refine_reference(tr, cubic, keep)
    return refine_linear_compiled(tr, keep), None, None


# -- CUBICSPLINE: longest segments ---------------------------------------------

#: Reweighting rounds towards the minimax tangents, and how far over the
#: tolerance a least-squares fit may be for them to be tried.
_MINIMAX_ROUNDS = 4
_MINIMAX_REACH = 1.5
#: Points per sample interval the cubic fit is fitted to and checked on (the
#: sample and 7 between it and the next: a segment bulges between samples).
_CUBIC_POINTS = 8

def _dense(t: np.ndarray, v: np.ndarray, rotation: bool,
           k: int = None) -> tuple[np.ndarray, np.ndarray]:
    """The samples and ``k - 1`` points evenly between every two of them (the
    source's own LINEAR interpolation there): (k (n - 1) + 1,) times and
    (k (n - 1) + 1, C) values; sample i is point k i. A cubic segment can
    bulge between the samples, so it is fitted to and checked on all of them."""
    k = _CUBIC_POINTS if k is None else k
    n = t.size
    m = k * (n - 1) + 1
    tt = np.empty(m)
    vv = np.empty((m, v.shape[1]))
    tt[0::k], vv[0::k] = t, v
    for j in range(1, k if n > 1 else 1):
        u = j / k
        tt[j::k] = t[:-1] + u * (t[1:] - t[:-1])
        vv[j::k] = slerp_pairs(v[:-1], v[1:], np.full(n - 1, u)) if rotation \
            else v[:-1] * (1 - u) + v[1:] * u
    return tt, vv


def _hermite_segment(tt: np.ndarray, vv: np.ndarray, a: int, b: int, rotation: bool,
                     tol: float | None = None):
    """Least-squares Hermite segment between dense points a and b (both keys).

    glTF 2.0 Appendix C, cubic spline: with td = t_b - t_a and s in [0, 1],
    p(s) = h00 v_a + td h10 out + h01 v_b + td h11 in; the segment's out and
    in tangents are its own (glTF keeps a key's in and out tangents apart),
    solved by least squares over the dense points inside it, with a small
    ridge towards the chord slope (``_RIDGE``); with ``tol``, a fit over it
    by less than ``_MINIMAX_REACH`` times is reweighted towards the minimax
    fit (at most ``_MINIMAX_ROUNDS`` rounds), and the best round is kept.

    Returns (max error over the inner points, out tangent (C,), in tangent (C,)).
    """
    va, vb = vv[a], vv[b]
    td = tt[b] - tt[a]
    if b - a < 2 or td <= 0:
        z = np.zeros_like(va)
        if b - a < 2:
            return 0.0, (vb - va) / td if td > 0 else z, (vb - va) / td if td > 0 else z
        # equal times: the segment jumps; its inner points are the first key's value
        p = vv[a + 1:b]
        e = _errors1(np.broadcast_to(va, p.shape), p, rotation)
        return float(e.max()), z, z
    s = (tt[a + 1:b] - tt[a]) / td
    s2 = s * s
    s3 = s2 * s
    h00, h10 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s
    h01, h11 = -2 * s3 + 3 * s2, s3 - s2
    a1, a2 = td * h10, td * h11
    p = vv[a + 1:b]
    r = p - h00[:, None] * va - h01[:, None] * vb
    lam = _RIDGE * td * td
    chord = (vb - va) / td
    w = np.ones(s.size)
    best = None
    for it in range(_MINIMAX_ROUNDS + 1):
        wa1, wa2 = w * a1, w * a2
        m11, m12, m22 = wa1 @ a1 + lam, wa1 @ a2, wa2 @ a2 + lam
        b1, b2 = wa1 @ r + lam * chord, wa2 @ r + lam * chord
        det = m11 * m22 - m12 * m12
        out_t = (m22 * b1 - m12 * b2) / det
        in_t = (m11 * b2 - m12 * b1) / det
        approx = h00[:, None] * va + a1[:, None] * out_t + h01[:, None] * vb + a2[:, None] * in_t
        e = _errors1(approx, p, rotation)
        emax = float(e.max())
        if best is None or emax < best[0]:
            best = (emax, out_t, in_t)
        # least squares first; where it misses the tolerance but not by far, Lawson's
        # reweighting (w <- w e) moves it towards the minimax (L-infinity) tangents
        if tol is None or best[0] <= tol or best[0] > _MINIMAX_REACH * tol or emax == 0:
            break
        w = w * e
        w = w / w.sum() * s.size
    return best


def _errors1(approx: np.ndarray, ref: np.ndarray, rotation: bool) -> np.ndarray:
    """(P,) error of each approximated point; rotations are normalised first
    (glTF 2.0 Appendix C: a cubic-spline rotation is normalised after interpolation)."""
    if rotation:
        n = np.linalg.norm(approx, axis=1, keepdims=True)
        return rotation_angle(approx / np.where(n > 0, n, 1.0), ref)
    return np.linalg.norm(approx - ref, axis=1)


def _cubic_track(t, v, tol, rotation, forced):
    """Keys of one track: from each key, the farthest next sample whose
    segment fits within ``tol`` (doubling, then bisecting on the end); the
    samples in ``forced`` stay keys. Returns (keys (K,) int64, out (K-1, C), in (K-1, C))."""
    tt, vv = _dense(t, v, rotation)
    K = _CUBIC_POINTS
    keys, outs, ins = [0], [], []
    bounds = np.flatnonzero(forced)
    for p, q in zip(bounds[:-1].tolist(), bounds[1:].tolist()):
        a = p
        while a < q:
            # doubling from 2 samples, the whole span [a, q] last: the work per
            # segment is linear in its length (trying [a, q] first made it
            # quadratic in the track's length on long clips)
            good, fit, bad = a + 1, None, None
            step = 2
            while a + step < q:
                e2, o2, i2 = _hermite_segment(tt, vv, K * a, K * (a + step), rotation, tol)
                if e2 > tol:
                    bad = a + step
                    break
                good, fit = a + step, (o2, i2)
                step *= 2
            if bad is None:
                e, o, i = _hermite_segment(tt, vv, K * a, K * q, rotation, tol)
                bad = None if e <= tol else q
            if bad is None:
                b, fit = q, (o, i)
            else:
                while bad - good > 1:
                    mid = (good + bad) // 2
                    e2, o2, i2 = _hermite_segment(tt, vv, K * a, K * mid, rotation, tol)
                    if e2 <= tol:
                        good, fit = mid, (o2, i2)
                    else:
                        bad = mid
                b = good
                if fit is None:  # one sample step: the chord (nothing inside to fit)
                    _, o2, i2 = _hermite_segment(tt, vv, K * a, K * b, rotation)
                    fit = (o2, i2)
            keys.append(b)
            outs.append(fit[0])
            ins.append(fit[1])
            a = b
    c = v.shape[1]
    return (np.asarray(keys, np.int64), np.asarray(outs, np.float64).reshape(-1, c),
            np.asarray(ins, np.float64).reshape(-1, c))


def refine_cubic_reference(tr: Tracks, keep: np.ndarray | None = None):
    """CUBICSPLINE keys of every track (numpy, one track and segment at a
    time: the oracle of the compiled :func:`refine_cubic`): each segment as
    long as it can be while its least-squares Hermite curve stays within the
    track's tolerance at every sample and at ``_CUBIC_POINTS - 1`` points between every two.

    Parameters and returns as :func:`refine_reference` with ``cubic=True``:
    keep (S,) bool; out_t, in_t (S, C) float64, at each kept key the out
    tangent of the segment it starts and the in tangent of the key ending it.
    """
    n = tr.times.size
    keep = np.zeros(n, bool) if keep is None else keep.copy()
    keep[tr.starts] = True
    keep[tr.ends] = True
    out_t = np.zeros_like(tr.values)
    in_t = np.zeros_like(tr.values)
    for a, b in zip(tr.starts.tolist(), tr.ends.tolist()):
        if b <= a:
            continue
        # (the tightest tolerance along the track, where it varies)
        k, o, i = _cubic_track(tr.times[a:b + 1], tr.values[a:b + 1], float(tr.tol[a:b + 1].min()),
                               tr.rotation, keep[a:b + 1])
        keep[a + k] = True
        out_t[a + k[:-1]] = o
        in_t[a + k[:-1]] = i
    return keep, out_t, in_t


def _contiguous(tr: Tracks) -> bool:
    """Tracks back to back, each with a sample, covering every sample."""
    n = tr.times.size
    return (tr.starts.size > 0 and tr.starts[0] == 0 and tr.ends[-1] == n - 1
            and bool((tr.ends >= tr.starts).all())
            and bool((tr.starts[1:] == tr.ends[:-1] + 1).all()))


def refine_cubic(tr: Tracks, keep: np.ndarray | None = None):
    """:func:`refine_cubic_reference` by the C kernel ``_refine.c`` (threads over
    track ranges); tracks that are not back to back go to the reference.

    Returns keep (S,) bool and out_t, in_t (S, C) float64 as
    :func:`refine_reference` with ``cubic=True``.
    """
    _refine = backend.kernel("refine")
    n = tr.times.size
    c = tr.values.shape[1] if tr.values.ndim == 2 else 0
    if _refine is None or n == 0 or not _contiguous(tr) or not (1 <= c <= 64) or (tr.rotation and c != 4):
        return refine_cubic_reference(tr, keep)
    keep = np.zeros(n, bool) if keep is None else np.array(keep, bool, copy=True)
    r = tr.starts.size
    lens = tr.ends - tr.starts + 1
    rid = np.repeat(np.arange(r), lens)
    t = np.ascontiguousarray(tr.times, np.float64)
    v = np.ascontiguousarray(tr.values, np.float64)
    # dense points of track r: sample i at K i - (K - 1) r, then K - 1 between it and the next
    K = _CUBIC_POINTS
    tt = np.empty(K * n - (K - 1) * r)
    vv = np.empty((tt.size, c))
    di = K * np.arange(n) - (K - 1) * rid
    tt[di], vv[di] = t, v
    inner = np.ones(n, bool)
    inner[tr.ends] = False
    i = np.flatnonzero(inner)
    for j in range(1, K):
        u = j / K
        tt[di[i] + j] = t[i] + u * (t[i + 1] - t[i])
        vv[di[i] + j] = slerp_pairs(v[i], v[i + 1], np.full(i.size, u)) if tr.rotation \
            else v[i] * (1 - u) + v[i + 1] * u
    # (the tightest tolerance along a track, where it varies)
    tol = np.minimum.reduceat(np.asarray(tr.tol, np.float64), tr.starts)
    out_t = np.zeros((n, c))
    in_t = np.zeros((n, c))
    args = (keep, out_t, in_t, tt, vv, np.ascontiguousarray(tol),
            np.ascontiguousarray(tr.starts, np.int64), np.ascontiguousarray(tr.ends, np.int64),
            c, int(tr.rotation), K, _MINIMAX_ROUNDS, _RIDGE, _MINIMAX_REACH, n, r)
    k = min(parallel.threads(), r) if n >= _THREAD_MIN_SAMPLES // 10 else 1
    if k == 1:
        _refine.cubic(*args, 0, r)
    else:
        list(parallel.pool().map(lambda ab: _refine.cubic(*args, ab[0], ab[1]), _track_ranges(tr, k)))
    return keep, out_t, in_t
