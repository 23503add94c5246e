"""Numpy oracles of the compiled key selection (``animbake/baking/_refine.c``,
wrapped by :mod:`animbake.baking.keys`): the same names and signatures as the
wrappers, the same keys (the tests compare them).

LINEAR (:func:`refine_linear`): Ramer-Douglas-Peucker level by level: between
every two kept samples the worst inner sample becomes a key while it is over
its track's tolerance (every round a few numpy calls over all samples of all
tracks). It also takes tolerances that vary along a track, which the
compiled kernel does not.

CUBICSPLINE (:func:`refine_cubic`): one track and segment at a time, each
segment as long as its least-squares Hermite curve stays within the
tolerance at the samples and between them.
"""

from __future__ import annotations

import numpy as np

from .. import defaults
from ..baking.tracks import CUBIC_POINTS, MINIMAX_REACH, MINIMAX_ROUNDS, RIDGE, Tracks
from ..quaternion import rotation_angle, slerp_pairs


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


def refine_linear(tr: Tracks, keep: np.ndarray | None = None) -> np.ndarray:
    """LINEAR keys of every track so that each sample is within its track's
    tolerance (numpy, level by level: the oracle of
    :func:`animbake.baking.keys.refine_linear`).

    Parameters
    ----------
    tr : Tracks (its tolerance may vary along a track)
    keep : (S,) bool, samples that must stay keys (default: each track's ends)

    Returns
    -------
    (S,) bool, the kept samples (always each track's first and last)
    """
    n = tr.times.size
    if keep is None:
        keep = np.zeros(n, bool)
    keep = keep.copy()
    keep[tr.starts] = True
    keep[tr.ends] = True
    while True:
        prev, nxt = _neighbours(keep)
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
    return keep


def _dense(t: np.ndarray, v: np.ndarray, rotation: bool,
           k: int = None) -> tuple[np.ndarray, np.ndarray]:
    """The samples and ``k - 1`` points evenly between every two of them (the
    source's own LINEAR interpolation there): (k (n - 1) + 1,) times and
    (k (n - 1) + 1, C) values; sample i is point k i. A cubic segment can
    bulge between the samples, so it is fitted to and checked on all of them."""
    k = CUBIC_POINTS if k is None else k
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
    ridge towards the chord slope (``RIDGE``); with ``tol``, a fit over it
    by less than ``MINIMAX_REACH`` times is reweighted towards the minimax
    fit (at most ``MINIMAX_ROUNDS`` rounds), and the best round is kept.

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
    lam = RIDGE * td * td
    chord = (vb - va) / td
    w = np.ones(s.size)
    best = None
    for it in range(MINIMAX_ROUNDS + 1):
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
        if tol is None or best[0] <= tol or best[0] > MINIMAX_REACH * tol or emax == 0:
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
    K = CUBIC_POINTS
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


def refine_cubic(tr: Tracks, keep: np.ndarray | None = None):
    """CUBICSPLINE keys of every track (numpy, one track and segment at a
    time: the oracle of :func:`animbake.baking.keys.refine_cubic`): each segment as
    long as it can be while its least-squares Hermite curve stays within the
    track's tolerance at every sample and at ``CUBIC_POINTS - 1`` points between every two.

    Parameters and returns as the compiled :func:`animbake.baking.keys.refine_cubic`:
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

