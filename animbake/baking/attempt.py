"""One reduction attempt: every track refined at its tolerance times a scale.

Input -> output example::

    Fox "Walk" candidates (24 tracks, 36 keys each), scale 1, T = 0.1% diag
    -> an Attempt: the reduced Clip (constant tracks one key, rest-pose
       tracks dropped, the others refined LINEAR or CUBICSPLINE), its
       quantisation per channel and its bytes as the writer stores them

The search (:mod:`animbake.baking.search`) measures attempts and picks the scale.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..anim.interp import evaluate
from ..model import Channel, Clip, Model
from .candidates import distance, f32
from .keys import refine
from .quantize import QUANT_MAX, byte_weights, clip_bytes, out_bytes, quant_dtype, quantize_values
from .reduce_options import ReduceOptions
from .tolerances import TrackUnits
from .tracks import Tracks


@dataclass
class Attempt:
    """A reduced clip and what the writer needs to store it.

    Attributes
    ----------
    clip : the reduced Clip
    quantized : per output channel, None (float32) or its normalised dtype name
    interp : {"node N path": interpolation} of each output channel
    ro_bytes, ro_tracks : bytes and tracks --rotation-only dropped
    bytes : animation data bytes as written
    subset_errors : (F,) float64 its errors at the search's base times on the
        measuring subset, once measured (the final check measures the worst first)
    """

    clip: Clip
    quantized: list
    interp: dict
    ro_bytes: int
    ro_tracks: int
    bytes: int
    subset_errors: np.ndarray | None = None


@dataclass
class _Pass:
    """What one attempt decides per candidate before writing.

    results[i]: "drop", or (interpolation, (K,) times, values) of candidate i;
    groups: rotation? -> [(candidate index, tolerance)] of the tracks to refine;
    qpref: candidate index -> the 8-bit dtype chosen with its keys.
    """

    results: list
    groups: dict
    qpref: dict
    #: (R,) float64 each candidate's tolerance (track units, before the float32 floor)
    tols: np.ndarray
    ro_bytes: int = 0
    ro_tracks: int = 0


def reduce_tracks(model: Model, clip: Clip, cands: list, tol: float, units: TrackUnits,
                  opts: ReduceOptions, quantize: bool, cache: dict | None = None,
                  cubic: bool | None = None, scales: np.ndarray | None = None,
                  keep_span: bool = True) -> Attempt:
    """Every candidate track of ``clip`` within ``tol * units.of(track)`` (times
    ``scales[i]``, (R,) float64 per candidate, where given).

    At ``tol`` 0 the exactly redundant keys are dropped (:func:`exact_keys`).

    ``keep_span`` False leaves the clip's start and end to the caller (clips
    reduced together keep each its own span, :func:`keep_span`).

    ``cache`` keeps the concatenated samples of each group of tracks from one
    attempt to the next; ``cubic`` (default: ``opts.interpolation == "cubic"``)
    also fits CUBICSPLINE keys, each channel keeping the smaller.
    """
    if cubic is None:
        cubic = opts.interpolation == "cubic"
    ps = _classify(model, cands, tol, units, opts, scales)
    for rot, members in ps.groups.items():
        if members:
            _refine_group(ps, rot, members, cands, units, quantize, cache, cubic)
    _share_source_times(cands, ps.results, quantize, ps.qpref)
    return _assemble(clip, cands, ps, units, opts, quantize, keep_span)


def exact_keys(v: np.ndarray) -> np.ndarray:
    """(K,) int64 the keys of a LINEAR track with values ``v`` (N, C) float64 that
    are not exactly redundant.

    An inner key equal (every component) to both its neighbours lies in a run
    of one value ``a``; where every component of ``a`` is 0 or a power of two,
    the run's first and last keys interpolate to ``a`` bit for bit at every
    time (``a (1 - u) + a u``: both products exact, ``(1 - u) + u == 1`` in
    IEEE double rounding; a unit quaternion of such components has norm 1
    exactly), so dropping the inner keys changes nothing that is evaluated.
    Any other value can round a last bit differently, so its keys stay.
    """
    n = len(v)
    if n < 3:
        return np.arange(n)
    m, _ = np.frexp(v)
    exact = ((v == 0) | (np.abs(m) == 0.5)).all(1)  # 0 or +-2^k: products are exact
    same = (v[1:] == v[:-1]).all(1)  # key k equals key k + 1
    inner = np.concatenate([[False], same[:-1] & same[1:] & exact[1:-1], [False]])
    return np.flatnonzero(~inner)


def _classify(model: Model, cands: list, tol: float, units: TrackUnits,
              opts: ReduceOptions, scales: np.ndarray | None) -> _Pass:
    """STEP tracks reduced here; constant, rest-pose and --rotation-only tracks
    settled; the rest grouped (rotations apart) for refinement. At ``tol`` 0 a
    LINEAR track keeps every key but the exactly redundant ones (:func:`exact_keys`)."""
    rig = model.rig
    ps = _Pass([None] * len(cands), {True: [], False: []}, {}, np.zeros(len(cands)))
    for i, c in enumerate(cands):
        ch, v = c.src, c.values
        t = tol * units.of(ch) * (1.0 if scales is None else float(scales[i]))
        ps.tols[i] = t
        # float32 round-off is no change: it does not survive writing
        t = max(t, defaults.BAKE_EQUAL_EPS * max(1.0, c.vmax))
        if c.interpolation == "STEP":
            keep = [0]
            for k in range(1, len(v)):
                if distance(ch.path, v[k:k + 1], v[keep[-1]])[0] > t:
                    keep.append(k)
            ps.results[i] = ("STEP", c.times[keep], v[keep])
            continue
        if opts.keep_grid and opts.fps:  # every grid key, as the engine asked
            ps.results[i] = ("LINEAR", c.times, v)
            continue
        at_rest = c.rest is not None and not rig.has_matrix[ch.node]
        if opts.rotation_only and ch.path == "translation" and rig.parents[ch.node] >= 0 \
                and at_rest and c.dev_rest <= t:
            # a revolute joint: its translation stays at the rest offset
            kk, _, _ = refine(Tracks.build([c.times], [v], [t], False))
            ps.ro_bytes += int(kk.sum()) * 16
            ps.ro_tracks += 1
            ps.results[i] = "drop"
            continue
        if c.dev_first <= t:  # constant: one key; equal to the rest pose: dropped
            if at_rest and c.first_rest <= t:
                ps.results[i] = "drop"
            else:
                ps.results[i] = ("LINEAR", c.times[:1], v[:1])
            continue
        if tol == 0.0:
            k = exact_keys(v)
            ps.results[i] = ("LINEAR", c.times[k], v[k])
            continue
        ps.groups[ch.path == "rotation"].append((i, t))
    return ps


def _refine_group(ps: _Pass, rot: bool, members: list, cands: list, units: TrackUnits,
                  quantize: bool, cache: dict | None, cubic: bool) -> None:
    """Refine one group's tracks at once (LINEAR; with ``cubic`` also
    CUBICSPLINE, kept where smaller; 8-bit weights where smaller) into ``ps.results``."""
    key = (rot, tuple(i for i, _ in members))
    tr = None if cache is None else cache.get(key)
    if tr is None:  # the concatenated samples: the same from one attempt to the next
        tr = Tracks.build([cands[i].times for i, _ in members],
                          [cands[i].values for i, _ in members], [0.0] * len(members), rot)
        if cache is not None:
            cache[key] = tr
    tr = dataclasses.replace(tr, tol=np.repeat(np.array([t for _, t in members]),
                                               tr.ends - tr.starts + 1))
    lk, _, _ = refine(tr)
    if cubic:
        ck, out_t, in_t = refine(tr, cubic=True)
    bytes8 = {}  # member -> (8-bit dtype, keys kept) where 8-bit weights are smaller
    if quantize and not rot:
        # the rounding of 8-bit weights, in each track's own units
        steps = {i: units.spread(cands[i].src.node) * units.of(cands[i].src)
                 for i, _ in members}
        bytes8 = byte_weights(tr, members, cands, lk, steps)
    for m, (i, t) in enumerate(members):
        a, b = tr.starts[m], tr.ends[m] + 1
        c = cands[i]
        cdim = c.values.shape[1]
        lin = ("LINEAR", c.times[lk[a:b]], c.values[lk[a:b]])
        if m in bytes8:
            q8, k8 = bytes8[m]
            lin = ("LINEAR", c.times[k8], c.values[k8])
            ps.qpref[i] = q8
        ps.results[i] = lin
        if not cubic:
            continue
        idx = np.flatnonzero(ck[a:b]) + a
        nk, nl = idx.size, lin[1].size
        if out_bytes(c.src.path, "CUBICSPLINE", nk, cdim, None) + 4 * nk < \
                out_bytes(c.src.path, "LINEAR", nl, cdim, ps.qpref.get(i)) + 4 * nl:
            ps.qpref.pop(i, None)
            vals = np.zeros((nk, 3, cdim))
            vals[:, 1] = tr.values[idx, :cdim]
            vals[:-1, 2] = out_t[idx[:-1], :cdim]
            vals[1:, 0] = in_t[idx[:-1], :cdim]
            ps.results[i] = ("CUBICSPLINE", tr.times[idx], vals)


def _assemble(clip: Clip, cands: list, ps: _Pass, units: TrackUnits,
              opts: ReduceOptions, quantize: bool, span: bool = True) -> Attempt:
    """The output channels: the source kept where it is smaller (or has fewer
    keys), values rounded to float32 and quantised, the clip's span kept."""
    chans, quant, interp = [], [], {}
    for i_c, (c, r) in enumerate(zip(cands, ps.results)):
        ch = c.src
        if r == "drop":
            continue
        kind, t, v = r
        src_k = ch.times.size
        keep_src = False
        # a LINEAR source never gains keys; a CUBICSPLINE source stays as it is when smaller
        if ch.interpolation == "LINEAR" and t.size > src_k and not opts.keep_grid:
            keep_src = True
        if ch.interpolation == "CUBICSPLINE" and opts.fps is None and \
                opts.interpolation != "linear":
            cd = ch.values.shape[-1]
            if out_bytes(ch.path, "CUBICSPLINE", src_k, cd, None) + 4 * src_k <= \
                    out_bytes(ch.path, kind, t.size, cd, None) + 4 * t.size:
                keep_src = True
        if keep_src:
            kind, t, v = ch.interpolation, ch.times, np.array(ch.values, np.float64)
        v = f32(v)
        q = None
        if quantize:
            q = _channel_dtype(ch, v, kind, keep_src, ps.qpref.get(i_c), ps.tols[i_c], units)
            if q is not None:
                v = quantize_values(v, q)
        chans.append(Channel(ch.node, ch.path, kind, f32(t), v, ch.sampler))
        quant.append(q)
        interp[f"node {ch.node} {ch.path}"] = kind
    out = Clip(clip.name, clip.index, chans, list(clip.skipped))
    if span:
        out = keep_span(out, clip, quant)
    return Attempt(out, quant, interp, ps.ro_bytes, ps.ro_tracks, clip_bytes(out, quant))


def _channel_dtype(ch: Channel, v: np.ndarray, kind: str, keep_src: bool, q8: str | None,
                   t: float, units: TrackUnits) -> str | None:
    """The normalised dtype a quantised output channel is stored in (None: float32);
    ``t``: the track's tolerance."""
    q = quant_dtype(ch.path, v)
    if q is not None and not keep_src and kind == "LINEAR" and q8 is not None:
        return q8  # 8-bit weights, keys chosen for the budget left after rounding
    if q is not None and keep_src and ch.path == "weights":
        # the source's own keys add no error: the whole budget is the rounding's
        b8 = quant_dtype(ch.path, v, 8)
        step = units.spread(ch.node) * units.of(ch)
        if b8 is not None and step * 0.5 / QUANT_MAX[b8] < 0.5 * t:
            return b8
    return q


def _share_source_times(cands: list, results: list, quantize: bool,
                        qpref: dict | None = None) -> None:
    """Keep a LINEAR channel's every source key where that is smaller in bytes.

    Channels that keep all their keys share one key-time accessor (the writer
    stores equal time arrays once), so a channel that drops only a few keys
    can cost more than one that keeps them all: its times are its own.
    Such channels get their source keys back (exact, so no error is added).
    """
    groups: dict = {}
    for i, (c, r) in enumerate(zip(cands, results)):
        if not isinstance(r, tuple) or r[0] != "LINEAR" or c.src.interpolation != "LINEAR" \
                or c.times.shape != c.src.times.shape or r[1].size == c.times.size:
            continue
        comp = 2 if quantize and c.src.path in ("rotation", "weights") else 4
        if qpref and i in qpref:
            comp = 1
        cdim = c.values.shape[1]
        k_s, k_r = c.times.size, r[1].size
        groups.setdefault(np.asarray(c.times, np.float32).tobytes(), []).append(
            (i, k_s * cdim * comp, k_r * (4 + cdim * comp), 4 * k_s))
    for members in groups.values():
        # the channels that gain by sharing, if together they gain more than the times cost
        gain = [(i, reduced - full) for i, full, reduced, _ in members if full < reduced]
        if gain and sum(g for _, g in gain) > members[0][3]:
            for i, _ in gain:
                results[i] = ("LINEAR", cands[i].times, cands[i].values)


def keep_span(clip: Clip, full: Clip, quant: list) -> Clip:
    """Keep the clip's start and end times: a reduced clip must not get shorter
    (``quant`` gains the None of a channel added)."""
    if not full.channels:
        return clip
    start, end = full.start, full.end
    if clip.channels and clip.start <= start and clip.end >= end:
        return clip
    if not clip.channels:
        # every track was the rest pose: keep the first one as a constant with
        # keys at start and end, so the animation and its duration survive
        ch = full.channels[0]
        v = f32(evaluate(ch.interpolation, ch.path, ch.times, ch.values,
                          np.array([start, end])))
        quant.append(None)
        return Clip(clip.name, clip.index,
                    [Channel(ch.node, ch.path, "LINEAR" if ch.interpolation != "STEP" else "STEP",
                             np.array([start, end]), v, ch.sampler)], list(clip.skipped))
    chans = list(clip.channels)
    # extend the longest channel with its own (clamped) values at start/end
    i = max(range(len(chans)), key=lambda k: chans[k].times[-1] - chans[k].times[0])
    ch = chans[i]
    t, v = ch.times, ch.values
    if ch.interpolation == "CUBICSPLINE":
        lo, hi = v[:1].copy(), v[-1:].copy()
        lo[:, 0] = lo[:, 2] = 0
        hi[:, 0] = hi[:, 2] = 0
    else:
        lo, hi = v[:1], v[-1:]
    if t[0] > start:
        t, v = np.concatenate([[start], t]), np.concatenate([lo, v])
        if ch.interpolation == "CUBICSPLINE":
            v[1, 0] = 0  # the old first key's in-tangent now shapes a flat segment
    if t[-1] < end:
        t, v = np.concatenate([t, [end]]), np.concatenate([v, hi])
        if ch.interpolation == "CUBICSPLINE":
            v[-2, 2] = 0
    chans[i] = Channel(ch.node, ch.path, ch.interpolation, t, v, ch.sampler)
    return Clip(clip.name, clip.index, chans, list(clip.skipped))
