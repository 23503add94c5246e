"""The search for the loosest per-track tolerances whose measured error holds T.

Input -> output example::

    Fox "Walk" candidates, T = 0.1% of the diagonal
    -> attempts at scales 1, 2, 4, ... of the per-track tolerances, each
       measured against the source on the measuring subset of vertices;
       the loosest that holds T, then the final check on every vertex

:class:`KeySearch` holds what every attempt shares (the source's frames at
the base times, the per-track units, the measures) and runs the attempts,
the search over the scale, and the final all-vertex check.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..anim.compiled import sample_channels
from ..model import Clip, Model
from ..capacity import available_memory
from .attempt import Attempt, reduce_tracks
from .candidates import Candidate, distance
from .measure import Measure
from .reduce_options import ReduceOptions
from .tolerances import track_units

#: Halvings of the track tolerances tried before keeping every candidate key.
MAX_ROUNDS = 12
#: Doublings tried after a first round that is already within the bound.
MAX_LOOSEN = 4
#: Bisection steps between the loosest passing and tightest failing scale.
BISECT = 2
#: Reruns after a final check (every vertex) over the bound.
FINAL_RETRIES = 4
#: Rounds of loosening the tracks with slack after the common scale is found.
SLACK_ROUNDS = 16
#: Growth of a track's tolerance per slack round; a track blamed for an error
#: over the target grows by the square root of its last factor next time,
#: and stops growing below SLACK_MIN_GROWTH.
SLACK_GROWTH = 2.0
#: attempts cost about (base times x tracks): above this much work per attempt the
#: slack rounds are cut in proportion (never under SLACK_MIN_ROUNDS), so a long
#: clip pays for its per-track search about what a short one does. Deterministic:
#: the same file gives the same keys on every machine.
SLACK_WORK = 60_000
SLACK_MIN_ROUNDS = 2
SLACK_MIN_GROWTH = 1.05
#: A track is blamed at a time over the target when its own bound there is at
#: least this fraction of the largest track's bound.
SLACK_BLAME = 0.5
#: The worst times over the target that the blame looks at.
SLACK_TIMES = 64
#: Times per block of a final check that may stop early: the blocks are measured
#: worst first (by the attempt's subset errors), and the check stops at the first
#: block over the target.
CHECK_BLOCK = 16


def chunked_errors(meas: Measure, source, clip: Clip, times: np.ndarray, step: int,
            hist: np.ndarray | None = None, scale: float = 0.0, cache: dict | None = None,
            stop_above: float | None = None, order=None,
            priority: np.ndarray | None = None, floor: float | None = None) -> np.ndarray:
    """Per-time max error (F,) float64 between ``source`` and ``clip`` at ``times``.

    ``source``: the source Clip, or a list of its :class:`Frames` per chunk of
    ``step`` times (evaluated once); ``cache``: a dict that receives (or, where
    already filled, gives) the clip's own Frames per chunk index. With
    ``stop_above``, chunks are measured in ``order`` (chunk indices) and the
    rest skipped (left 0) once one exceeds it: the attempt has failed. With
    ``priority`` ((F,) float64, also with ``stop_above``), each chunk is measured
    in blocks of :data:`CHECK_BLOCK` times, the highest priority first, and the
    measuring stops at the first block over ``stop_above``. ``floor`` (no
    ``hist``): see :meth:`Measure.errors` (exact wherever at least ``floor``).
    """
    out = np.zeros(times.size)
    starts = list(range(0, times.size, step))
    for k in (order if order is not None else range(len(starts))):
        s = starts[k]
        t = times[s:s + step]
        fa = source[k] if isinstance(source, list) else meas.frames(source, t)
        if cache is not None and k in cache:
            fb = cache[k]
        else:
            fb = meas.frames(clip, t)
            if cache is not None:
                cache[k] = fb
        if priority is None or stop_above is None:
            out[s:s + step] = meas.errors(fa, fb, hist, scale, floor)
        else:
            blocks = np.arange(0, t.size, CHECK_BLOCK)
            worst = np.maximum.reduceat(priority[s:s + t.size], blocks)
            for b in blocks[np.argsort(-worst, kind="stable")]:
                e = meas.errors(fa.slice(b, b + CHECK_BLOCK), fb.slice(b, b + CHECK_BLOCK),
                                hist, scale)
                out[s + b:s + b + e.size] = e
                if e.max() > stop_above:
                    return out
        if stop_above is not None and out[s:s + step].max() > stop_above:
            break
    return out


def new_times(t: np.ndarray, base: np.ndarray) -> np.ndarray:
    """The times of sorted ``t`` that are not in sorted ``base``, where "in" means
    within float32 resolution: key times are float32 in the file, so a midpoint
    that a float32 time cannot tell from a base time is that time (a 30 fps
    grid's float32 frames make half their midpoints such near-copies)."""
    if not t.size or not base.size:
        return t
    i = np.clip(np.searchsorted(base, t), 1, base.size - 1)
    near = np.minimum(np.abs(t - base[i - 1]), np.abs(t - base[i]))
    if base.size == 1:
        near = np.abs(t - base[0])
    return t[near > np.spacing(np.abs(t).astype(np.float32)).astype(np.float64)]


def midpoints(clip: Clip) -> np.ndarray:
    mids = [0.5 * (c.times[1:] + c.times[:-1]) for c in clip.channels if c.times.size > 1]
    return np.unique(np.concatenate(mids)) if mids else np.zeros(0)


def check_times(source: Clip, clip: Clip, candidates: np.ndarray | None = None) -> np.ndarray:
    """Times of the final check: every source key, every candidate time (the
    grid, or a CUBICSPLINE source's samples), every output key and the
    midpoints between consecutive output keys; with a CUBICSPLINE output
    also a ``defaults.REDUCE_CUBIC_CHECK_FPS`` grid."""
    parts = [c.times for c in source.channels] + [c.times for c in clip.channels]
    parts.append(midpoints(clip))
    if candidates is not None:
        parts.append(candidates)
    start, end = source.start, source.end
    if any(c.interpolation == "CUBICSPLINE" for c in clip.channels):
        # a cubic segment can bulge anywhere between its keys, not only mid-way
        parts.append(np.arange(start, end, 1.0 / defaults.REDUCE_CUBIC_CHECK_FPS))
    parts.append(np.array([start, end]))
    t = np.unique(np.concatenate(parts))
    return t[(t >= start) & (t <= end)]


def same_channels(source: Clip, clip: Clip) -> bool:
    """The output holds exactly the source's channels (so its error is 0 everywhere)."""
    if len(source.channels) != len(clip.channels):
        return False
    for a, b in zip(source.channels, clip.channels):
        if (a.node, a.path, a.interpolation) != (b.node, b.path, b.interpolation) or \
                a.times.shape != b.times.shape or a.values.shape != b.values.shape or \
                not (np.array_equal(a.times, b.times) and np.array_equal(a.values, b.values)):
            return False
    return True

def percentile99(hist: np.ndarray, scale: float, mx: float) -> float:
    """The 99th percentile (nearest rank above) of the errors counted in ``hist``,
    as the upper edge of its bin (at most ``mx``; bins are 2 T / B wide)."""
    n = int(hist.sum())
    if n == 0 or scale <= 0:
        return mx if n else 0.0
    k = min(n - 1, int(np.ceil(0.99 * (n - 1))))
    i = int(np.searchsorted(np.cumsum(hist), k, side="right"))
    return min(mx, (i + 1) / scale)


def magnitude(model: Model) -> float:
    """The largest rest-pose coordinate of the nodes and vertices (what float
    round-off of the measured points is relative to)."""
    m = float(np.abs(model.rig.matrix[:, :3, 3]).max()) if model.rig.count else 0.0
    for mesh in model.meshes:
        for p in mesh.primitives:
            if p.vertex_count:
                m = max(m, float(np.abs(p.positions).max()))
    return m


def _worst_over(times: np.ndarray, e: np.ndarray, above: float) -> np.ndarray:
    """The (up to SLACK_TIMES) times whose error ``e`` is worst over ``above``."""
    i = np.flatnonzero(e > above)
    if i.size > SLACK_TIMES:
        i = i[np.argsort(-e[i], kind="stable")[:SLACK_TIMES]]
    return times[np.sort(i)]


@dataclass
class Checked:
    """An attempt after the final all-vertex check.

    times : (F,) float64 the check's times; per_t : (F,) float64 the max error
    at each; hist : (B,) int64 every error's bin; max_error : float.
    """

    attempt: Attempt
    times: np.ndarray
    per_t: np.ndarray
    hist: np.ndarray
    max_error: float


class KeySearch:
    """The loosest scale of the per-track tolerances whose error holds the target.

    Built once per clip: the candidates, the base times (every source key and
    candidate time; with a CUBICSPLINE source also their midpoints), the
    source's frames there (within a memory budget), the per-track units.
    """

    def __init__(self, model: Model, source: Clip, cands: list[Candidate],
                 ctimes: np.ndarray, opts: ReduceOptions, keep_span: bool = True):
        self.model, self.source, self.cands, self.ctimes, self.opts = \
            model, source, cands, ctimes, opts
        self.keep_span = keep_span
        self.tol = float(opts.tolerance)
        self.meas = Measure(model, opts.metric, subset=True)
        self.full = Measure(model, opts.metric, subset=False)
        self.step = min(self.meas.chunk_size, self.full.chunk_size)  # one chunking for both
        src_t = [c.times for c in source.channels]
        base = np.unique(np.concatenate(src_t + [ctimes])) if src_t else ctimes
        if any(c.src.interpolation == "CUBICSPLINE" for c in cands):
            # a cubic source bulges between the samples; a LINEAR one is seen at its keys
            base = np.unique(np.concatenate([base, 0.5 * (base[1:] + base[:-1])]))
        self.base = base
        self._source_frames()
        self.units = track_units(model, source, ctimes, self.meas)
        self.rounds = 0
        self.check_seconds = 0.0
        self.track_cache: dict = {}
        # also fit CUBICSPLINE keys (the search is run again LINEAR-only, and the
        # smaller result kept: a cubic fit must never cost bytes)
        self.fit_cubic = opts.interpolation == "cubic"
        # per base chunk, the largest error of the last attempt: the next attempt
        # measures the worst chunks first and stops at the first over the target
        self.chunk_err = np.zeros(-(-base.size // self.step))
        self.target = self.tol
        self.floor = 0.0
        self.over = np.zeros(0)

    def _source_frames(self) -> None:
        """The source's Frames at the base times, evaluated once (within a memory
        budget; else evaluated again each time); they hold no vertex, so the
        subset and the final all-vertex check share them."""
        avail = available_memory()
        budget = defaults.REDUCE_CACHE_BYTES if avail is None else \
            min(defaults.REDUCE_CACHE_BYTES, avail // 4)
        base, step = self.base, self.step
        self.src_frames: list | Clip = self.source
        size = self.meas.frames(self.source, base[:1]).nbytes * base.size
        if size <= budget:
            self.src_frames = [self.meas.frames(self.source, base[s:s + step])
                               for s in range(0, base.size, step)]
        # the attempts' own frames too (the current and the best one), for the final check
        self.keep_frames = 3 * size <= budget

    def attempt(self, scale, quant: bool, mids: bool = True,
                stop_above: float | None = None) -> tuple[Attempt, float, dict | None]:
        """(attempt, its max error on the subset (with ``stop_above``: a value over
        it where it fails), its Frames at the base times or None).

        ``scale``: of every track's tolerance, one float or (R,) float64 per
        candidate. A failed attempt leaves its worst times over ``stop_above``
        in :attr:`over` ((K,) float64).
        """
        self.rounds += 1
        if np.ndim(scale):
            a = reduce_tracks(self.model, self.source, self.cands,
                              self.tol if np.any(scale) else 0.0, self.units, self.opts, quant,
                              self.track_cache, self.fit_cubic, scales=scale,
                              keep_span=self.keep_span)
        else:
            a = reduce_tracks(self.model, self.source, self.cands, scale * self.tol,
                              self.units, self.opts, quant, self.track_cache, self.fit_cubic,
                              keep_span=self.keep_span)
        if same_channels(self.source, a.clip):  # the source's own channels: no error anywhere
            return a, 0.0, None
        frames = {} if self.keep_frames else None
        base, step = self.base, self.step
        order = np.argsort(-self.chunk_err, kind="stable")
        e = chunked_errors(self.meas, self.src_frames, a.clip, base, step, cache=frames,
                           stop_above=stop_above, order=order)
        err = float(e.max()) if e.size else 0.0
        if stop_above is not None and err > stop_above:
            self.over = _worst_over(base, e, stop_above)
            return a, err, None
        self.chunk_err[:] = np.maximum.reduceat(e, np.arange(0, base.size, step)) \
            if e.size else 0
        a.subset_errors = e
        mt = new_times(midpoints(a.clip), base) if mids else np.zeros(0)
        m = chunked_errors(self.meas, self.source, a.clip, mt, step, stop_above=stop_above) \
            if mt.size else np.zeros(0)
        err = max(err, float(m.max()) if m.size else 0.0)
        if stop_above is not None and err > stop_above:
            self.over = _worst_over(mt, m, stop_above)
        return a, err, frames

    def measure_floor(self) -> None:
        """The grid's floor: the candidates before any key is removed, at the
        base times (between two candidates a LINEAR source and its linear
        resampling part most at the source's own keys; the final check
        measures the midpoints too). Over T, it becomes the target (warned)."""
        self.cand0, self.floor, self.cand0_frames = self.attempt(0.0, False, mids=False)
        tol, opts, source = self.tol, self.opts, self.source
        if self.floor > tol and self.floor > 1e-6 * max(magnitude(self.model), 1.0):
            where = f"the {opts.fps:g} fps grid" if opts.fps else \
                "sampling the CUBICSPLINE source"
            if opts.warn:
                opts.warn(f"animation {source.index} ({source.name or '-'}): {where} alone "
                          f"misses the source by {self.floor:.4g} (> tolerance {tol:.4g}); "
                          "the result is held to that floor instead. Use --fps source or a "
                          "higher --fps", kind="grid-floor")
            self.target = self.floor
        nbins = defaults.REDUCE_HIST_BINS
        # the histogram of every error, for the 99th percentile: 0 to 2x the target
        self.hscale = nbins / (2.0 * self.target) if self.target > 0 else 0.0

    def search(self, quant: bool):
        """(attempt, scale, frames) of the loosest scale whose measured (subset)
        error holds the target, or None."""
        target = self.target
        if target == 0.0:
            return None
        a, e, fr = self.attempt(1.0, quant, stop_above=target)
        if e <= target:
            best, lo, hi = (a, 1.0, fr), 1.0, None
            s = 1.0
            for _ in range(MAX_LOOSEN):
                s *= 2.0
                a2, e2, fr = self.attempt(s, quant, stop_above=target)
                if e2 > target:
                    hi = s
                    break
                lo = s
                if a2.bytes <= best[0].bytes:
                    best = (a2, s, fr)
        else:
            best, lo, hi = None, None, 1.0
            s = 1.0
            for _ in range(MAX_ROUNDS):
                s *= 0.5
                a2, e2, fr = self.attempt(s, quant, stop_above=target)
                if e2 <= target:
                    lo, best = s, (a2, s, fr)
                    break
                hi = s
            if best is None:
                return None
        for _ in range(BISECT if hi is not None else 0):
            mid = (lo * hi) ** 0.5
            a2, e2, fr = self.attempt(mid, quant, stop_above=target)
            if e2 <= target:
                lo = mid
                if a2.bytes <= best[0].bytes:
                    best = (a2, mid, fr)
            else:
                hi = mid
        return self.spend_slack(best, quant)

    def spend_slack(self, best, quant: bool):
        """Loosen the tracks that the error does not come from, from the common
        scale of ``best`` ((attempt, scale, frames)): every round grows each
        track's scale; where the attempt goes over the target, the tracks whose
        own deviation from the source explains the worst times (:meth:`blame`)
        grow less the next time. Returns the smallest (attempt, scales, frames)
        that holds the target."""
        a0, s0, fr0 = best
        n = len(self.cands)
        if not n or s0 <= 0:
            return best
        scales = np.full(n, float(s0))
        rounds = self.slack_rounds()
        # from twice the common scale, the blamed tracks tightened until it holds
        trial = scales * SLACK_GROWTH
        for _ in range(max(1, rounds // 2)):
            a, e, fr = self.attempt(trial, quant, stop_above=self.target)
            if e <= self.target:
                if a.bytes <= best[0].bytes:
                    best, scales = (a, trial, fr), trial
                break
            blamed = self.blame(a, trial)
            if not blamed.any():
                break
            trial = np.where(blamed, trial * 0.5, trial)
        growth = np.full(n, SLACK_GROWTH)
        for _ in range(rounds):
            grow = growth >= SLACK_MIN_GROWTH
            if not grow.any():
                break
            trial = np.where(grow, scales * growth, scales)
            a, e, fr = self.attempt(trial, quant, stop_above=self.target)
            if e <= self.target:
                scales = trial
                if a.bytes <= best[0].bytes:
                    best = (a, scales, fr)
                continue
            blamed = self.blame(a, trial) & grow
            if not blamed.any():
                blamed = grow
            growth[blamed] = np.sqrt(growth[blamed])
        return best

    def slack_rounds(self) -> int:
        """How many rounds :meth:`spend_slack` may take: :data:`SLACK_ROUNDS`,
        cut in proportion above :data:`SLACK_WORK` (base times x tracks)."""
        work = self.base.size * max(1, len(self.cands))
        if work <= SLACK_WORK:
            return SLACK_ROUNDS
        return max(SLACK_MIN_ROUNDS, int(SLACK_ROUNDS * SLACK_WORK / work))

    def blame(self, a: Attempt, scales: np.ndarray) -> np.ndarray:
        """(R,) bool: the tracks whose own bound (their deviation from the source
        in world units: deviation / units.of(track)) at one of the worst times
        over the target (:attr:`over`) is at least ``SLACK_BLAME`` of the largest there."""
        t = self.over
        out = np.zeros(len(self.cands), bool)
        if not t.size:
            return out
        got = {(ch.node, ch.path): ch for ch in a.clip.channels}
        src = sample_channels([c.src for c in self.cands], t)
        red = sample_channels([got[(c.src.node, c.src.path)] for c in self.cands
                               if (c.src.node, c.src.path) in got], t)
        bound = np.zeros((len(self.cands), t.size))
        k = 0
        for i, c in enumerate(self.cands):
            if (c.src.node, c.src.path) in got:
                r = red[k]
                k += 1
            elif c.rest is not None:  # dropped: the node's rest value
                r = np.broadcast_to(c.rest, src[i].shape)
            else:
                continue
            v = src[i]
            if c.src.path == "rotation":
                v = v / np.linalg.norm(v, axis=1, keepdims=True)
                r = r / np.linalg.norm(r, axis=1, keepdims=True)
            bound[i] = distance(c.src.path, r, v) / max(self.units.of(c.src), 1e-300)
        return (bound >= SLACK_BLAME * bound.max(0, keepdims=True)).any(1) & (bound > 0).any(1)

    def check(self, a: Attempt, frames, stop_above: float | None = None) -> Checked:
        """Every vertex at every check time (and the base times).

        With ``stop_above``, the base times are measured in blocks, worst first
        (by the attempt's subset errors), and at the first block over it the
        attempt is rejected: then only the vertices that a per-joint bound
        cannot rule out are measured (:mod:`animbake.skin.error_bound`), so
        ``per_t`` and the max are exact wherever they are over ``stop_above``
        (elsewhere at most the full error) and the histogram is incomplete.
        A check that holds is complete, as without ``stop_above``.
        """
        t0 = time.perf_counter()
        try:
            base, step = self.base, self.step
            extra = new_times(check_times(self.source, a.clip, self.ctimes), base)
            times = np.concatenate([base, extra])
            hist = np.zeros(defaults.REDUCE_HIST_BINS, np.int64)
            if same_channels(self.source, a.clip):
                per_t = np.zeros(times.size)
            else:
                order = None if stop_above is None else np.argsort(-self.chunk_err, kind="stable")
                eb = chunked_errors(self.full, self.src_frames, a.clip, base, step, hist,
                                    self.hscale, cache=frames, stop_above=stop_above,
                                    order=order, priority=a.subset_errors)
                if stop_above is not None and eb.size and eb.max() > stop_above:
                    # rejected: the exact error wherever it is over the target (what the
                    # retry shrinks by), measuring only the vertices that can be
                    eb = chunked_errors(self.full, self.src_frames, a.clip, base, step,
                                        cache=frames, floor=stop_above)
                    ex = chunked_errors(self.full, self.source, a.clip, extra, step,
                                        floor=stop_above)
                else:
                    ex = chunked_errors(self.full, self.source, a.clip, extra, step, hist,
                                        self.hscale)
                per_t = np.concatenate([eb, ex])
            return Checked(a, times, per_t, hist, float(per_t.max()) if per_t.size else 0.0)
        finally:
            self.check_seconds += time.perf_counter() - t0

    def finish(self, quant: bool) -> Checked:
        """Search, then the final all-vertex check (tolerances shrunk while it is
        over the target)."""
        best = self.search(quant)
        if best is None and quant:  # the int16/uint16 steps alone exceed the budget
            quant = False
            best = self.search(False)
        chosen, scale, frames = (best if best is not None else (None, 0.0, None))
        for retry in range(FINAL_RETRIES + 1):
            if chosen is None:
                if quant:
                    chosen, _, frames = self.attempt(0.0, quant)
                else:
                    chosen, frames = self.cand0, self.cand0_frames
                scale = 0.0
            if not np.any(scale):  # kept whatever its error: measured in full
                return self.check(chosen, frames)
            c = self.check(chosen, frames, stop_above=self.target)
            if c.max_error <= self.target:
                return c
            # the subset missed a vertex: shrink to where the full error would fit
            if np.ndim(scale):
                # per-track scales: first the tracks blamed for the times over the
                # target, then every track
                f = 0.95 * min(1.0, self.target / c.max_error)
                blamed = np.ones(len(self.cands), bool)
                if retry == 0:
                    self.over = _worst_over(c.times, c.per_t, self.target)
                    blamed = self.blame(chosen, scale)
                    blamed = blamed if blamed.any() else np.ones_like(blamed)
                scale = np.where(blamed, scale * f, scale)
            else:
                scale = scale * 0.5 * min(1.0, self.target / c.max_error)
            chosen, _, frames = self.attempt(scale, quant)
        return self.check(self.cand0, self.cand0_frames)

    def run(self) -> Checked:
        """The floor, the search and its check; with ``interpolation="cubic"``
        the LINEAR-only search too, the smaller result kept."""
        self.measure_floor()
        result = self.finish(self.opts.quantize)
        if self.fit_cubic:
            # the same search LINEAR-only: the cubic fit is kept only where it is smaller
            self.fit_cubic = False
            lin = self.finish(self.opts.quantize)
            if lin.max_error <= max(self.target, result.max_error) and \
                    (lin.attempt.bytes < result.attempt.bytes or result.max_error > self.target):
                result = lin
        return result
