"""Key selection for many tracks at once: LINEAR (Ramer-Douglas-Peucker) and
CUBICSPLINE (Hermite, least-squares tangents, longest segments), by the C
kernel ``_refine.c`` on all cores.

Input -> output example::

    200 rotation tracks of 433 samples each, tolerance 1e-3 rad per track
    -> the sample indices each track keeps, every sample within its
       track's tolerance of the interpolated keys

All tracks of a group are concatenated into one array
(:class:`~animbake.baking.tracks.Tracks`). LINEAR (:func:`refine_linear`):
between every two kept samples, the worst inner sample becomes a key while
it is over its track's tolerance, and both halves are examined again.
CUBICSPLINE (:func:`refine_cubic`): from each key the segment is made as
long as its least-squares Hermite curve stays within the tolerance at the
samples and between them. Each has a numpy oracle of the same name and
signature in :mod:`animbake.oracles.refine` (same keys, tested), which also
serves the cases the kernel does not take (a tolerance that varies along a
track, tracks that are not back to back).
"""

from __future__ import annotations

import numpy as np

from .. import backend, defaults, parallel
from ..oracles import refine as oracle
from ..quaternion import rotation_angle, slerp_pairs
from .tracks import CUBIC_POINTS, MINIMAX_REACH, MINIMAX_ROUNDS, RIDGE, Tracks

__all__ = ["Tracks", "refine", "refine_cubic", "refine_linear", "rotation_angle"]

#: Below this many samples the compiled refinement runs on one thread.
_THREAD_MIN_SAMPLES = 20000


def _track_ranges(tr: Tracks, n: int) -> list:
    """[(r0, r1)] cutting the tracks into n contiguous ranges of about equal samples."""
    lens = np.maximum(tr.ends - tr.starts + 1, 0)
    cum = np.cumsum(lens)
    cuts = np.searchsorted(cum, np.linspace(0, cum[-1], n + 1)[1:-1], side="left") + 1
    cuts = np.unique(np.concatenate([[0], np.minimum(cuts, lens.size), [lens.size]]))
    return list(zip(cuts[:-1].tolist(), cuts[1:].tolist()))


def refine_linear(tr: Tracks, keep: np.ndarray | None = None) -> np.ndarray:
    """LINEAR keys of every track, by the C kernel ``_refine.c`` (oracle:
    :func:`animbake.oracles.refine.refine_linear`).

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
        return oracle.refine_linear(tr, keep)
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

    LINEAR runs the C kernel (:func:`refine_linear`) unless
    ``compiled=False`` or a track's tolerance varies along it (then its numpy
    oracle); CUBICSPLINE runs :func:`refine_cubic` (or its oracle).

    Returns
    -------
    keep : (S,) bool, the kept samples (always each track's first and last)
    out_t, in_t : (S, C) float64 (cubic only, else None): at each kept key,
        the out tangent of the segment it starts and the in tangent of the
        key that ends it (``in_t[k]`` belongs to the next kept key).
    """
    if cubic:
        return refine_cubic(tr, keep) if compiled else oracle.refine_cubic(tr, keep)
    if not compiled or tr.times.size == 0 or not _constant_tol(tr):
        return oracle.refine_linear(tr, keep), None, None
    return refine_linear(tr, keep), None, None


# -- CUBICSPLINE: longest segments ---------------------------------------------

def _contiguous(tr: Tracks) -> bool:
    """Tracks back to back, each with a sample, covering every sample."""
    n = tr.times.size
    return (tr.starts.size > 0 and tr.starts[0] == 0 and tr.ends[-1] == n - 1
            and bool((tr.ends >= tr.starts).all())
            and bool((tr.starts[1:] == tr.ends[:-1] + 1).all()))


def refine_cubic(tr: Tracks, keep: np.ndarray | None = None):
    """CUBICSPLINE keys of every track by the C kernel ``_refine.c`` (threads
    over track ranges; oracle: :func:`animbake.oracles.refine.refine_cubic`);
    tracks that are not back to back go to the oracle.

    Returns keep (S,) bool and out_t, in_t (S, C) float64: at each kept key,
    the out tangent of the segment it starts and the in tangent of the key
    ending it.
    """
    _refine = backend.kernel("refine")
    n = tr.times.size
    c = tr.values.shape[1] if tr.values.ndim == 2 else 0
    if _refine is None or n == 0 or not _contiguous(tr) or not (1 <= c <= 64) \
            or (tr.rotation and c != 4):
        return oracle.refine_cubic(tr, keep)
    keep = np.zeros(n, bool) if keep is None else np.array(keep, bool, copy=True)
    r = tr.starts.size
    lens = tr.ends - tr.starts + 1
    rid = np.repeat(np.arange(r), lens)
    t = np.ascontiguousarray(tr.times, np.float64)
    v = np.ascontiguousarray(tr.values, np.float64)
    # dense points of track r: sample i at K i - (K - 1) r, then K - 1 between it and the next
    K = CUBIC_POINTS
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
            c, int(tr.rotation), K, MINIMAX_ROUNDS, RIDGE, MINIMAX_REACH, n, r)
    k = min(parallel.threads(), r) if n >= _THREAD_MIN_SAMPLES // 10 else 1
    if k == 1:
        _refine.cubic(*args, 0, r)
    else:
        list(parallel.pool().map(lambda ab: _refine.cubic(*args, ab[0], ab[1]), _track_ranges(tr, k)))
    return keep, out_t, in_t
