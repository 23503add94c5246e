"""Key reduction under an error bound measured against the source.

Input -> output example::

    Fox "Walk", 378 LINEAR source keys, --tolerance 0.1% (of the diagonal)
    -> 122 keys (LINEAR); max vertex error against the source 0.0998 % of
       the diagonal, measured at every source key time, every output key
       time, the midpoints between output keys, on every vertex

Method:

1. Candidates. ``fps=None`` ("source", the default): each channel keeps the
   source's own key times (a CUBICSPLINE source is sampled at its keys and
   at ``defaults.REDUCE_SAMPLE_FPS``); ``fps=N``: the clip's N fps grid. The
   error of the candidates alone (the grid's floor) is measured; when it
   exceeds T a warning gives it.
2. Per-track tolerances. A track's tolerance is T divided by how far its
   error travels: a translation by the parent's world scale, a rotation or
   scale by the *reach* of the node (its farthest descendant point), morph
   weights by the largest displacement a unit of weight makes. The tracks
   are refined all at once (:mod:`animbake.baking.fit`), LINEAR and, with
   ``interpolation="cubic"``, CUBICSPLINE; each channel keeps the smaller in
   bytes (a CUBICSPLINE source also competes as it is).
3. Measurement. The whole clip is evaluated against the source on a
   measuring subset of vertices (:mod:`animbake.baking.measure`) at the
   candidates' times, the source keys, and the midpoints; the per-track
   tolerances are scaled (halved while over T, doubled while within,
   then bisected) to the loosest that holds.
4. Final check on every vertex at every source key time, every candidate
   time, every output key time and the midpoints between consecutive output
   keys (and, with CUBICSPLINE outputs, a 60 fps grid); its max and 99th
   percentile are what the report says. If it is over T, the tolerances shrink and 3-4 rerun.

Values are rounded to what the file will hold (float32, or the int16/uint16
of ``quantize``) before they are measured.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .. import defaults
from ..anim.compiled import sample_channels
from ..anim.interp import evaluate
from ..errors import AnimbakeError
from ..evaluate import Evaluation
from ..model import Channel, Clip, Model
from ..resources import available_memory
from .fit import Tracks, refine, rotation_angle
from .measure import Measure
from .resample import clip_grid, hemisphere_continuous

#: Halvings of the track tolerances tried before keeping every candidate key.
MAX_ROUNDS = 12
#: Doublings tried after a first round that is already within the bound.
MAX_LOOSEN = 4
#: Bisection steps between the loosest passing and tightest failing scale.
BISECT = 2
#: Reruns after a final check (every vertex) over the bound.
FINAL_RETRIES = 4

PATHS = ("translation", "rotation", "scale", "weights")
INTERPOLATIONS = ("auto", "linear", "cubic")


@dataclass
class ReduceOptions:
    """Options of :func:`reduce_clip`."""

    #: World-space error bound in model units (0 = keep every candidate key).
    tolerance: float = 0.0
    #: "vertices" (skinned and morphed vertices) or "joints" (joints and points offset from them).
    metric: str = defaults.REDUCE_METRIC
    #: Candidate keys: None keeps the source's key times, a number resamples at that rate.
    fps: float | None = None
    #: "auto" (LINEAR, a CUBICSPLINE source kept as is when smaller), "linear"
    #: (LINEAR only) or "cubic" (also fit CUBICSPLINE; each channel keeps the smaller).
    interpolation: str = "auto"
    #: Store rotations as normalised int16 and weights as normalised uint16/int16
    #: where the error budget allows (glTF 2.0 3.11, animation sampler outputs).
    quantize: bool = False
    #: Drop non-root translation tracks that stay within the tolerance of the rest offset.
    rotation_only: bool = False
    #: Resample STEP channels as LINEAR (grid mode) instead of keeping their keys.
    step_as_linear: bool = False
    #: warn(message, kind) for warnings (the grid's floor).
    warn: Callable | None = None


@dataclass
class ReduceResult:
    clip: Clip
    #: max and 99th percentile of the final check's errors (model units).
    max_error: float = 0.0
    p99_error: float = 0.0
    #: error of the candidate keys before any removal (the grid's floor), on the subset.
    floor: float = 0.0
    keys_before: dict = field(default_factory=dict)
    keys_candidate: dict = field(default_factory=dict)
    keys_after: dict = field(default_factory=dict)
    #: interpolation of each output channel: {"node N path": "LINEAR" ...}
    interpolation: dict = field(default_factory=dict)
    #: animation data bytes (key times + values), source and output.
    bytes_before: int = 0
    bytes_after: int = 0
    #: bytes of the translation tracks --rotation-only dropped (at their reduced size).
    rotation_only_bytes_saved: int = 0
    rotation_only_tracks: int = 0
    #: per output channel: None (float32) or the numpy dtype name of its normalised outputs.
    quantized: list = field(default_factory=list)
    rounds: int = 0
    check_times: int = 0
    #: seconds spent on the final all-vertex check (the rest is the key search)
    check_seconds: float = 0.0


# -- byte sizes --------------------------------------------------------------

def _out_bytes(path: str, interpolation: str, k: int, c: int, dtype: str | None) -> int:
    comp = 4 if dtype is None else QUANT_BYTES[dtype]
    per = c * comp * (3 if interpolation == "CUBICSPLINE" else 1)
    pad = (-per * k) % 4  # bufferViews start on 4-byte boundaries
    return per * k + pad


def clip_bytes(clip: Clip, quantized: list | None = None) -> int:
    """Animation data bytes of ``clip`` as the writer stores it (times shared when equal)."""
    seen = set()
    total = 0
    for i, ch in enumerate(clip.channels):
        key = np.asarray(ch.times, np.float32).tobytes()
        if key not in seen:
            seen.add(key)
            total += len(key)
        c = ch.values.shape[-1]
        total += _out_bytes(ch.path, ch.interpolation, ch.times.size, c,
                            quantized[i] if quantized else None)
    return total


_CSIZE = {5120: 1, 5121: 1, 5122: 2, 5123: 2, 5125: 4, 5126: 4}
_NCOMP = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def source_bytes(model: Model, clip: Clip) -> int:
    """Animation data bytes of the source's evaluable channels (shared accessors once)."""
    doc = model.gltf
    if clip.index < 0:  # clips merged by --animation all: no one animation holds them
        return clip_bytes(clip)
    try:
        samplers = doc["animations"][clip.index].get("samplers", [])
        accs = doc.get("accessors", [])
        used = set()
        for ch in clip.channels:
            s = samplers[ch.sampler]
            used.update((s["input"], s["output"]))
        return int(sum(accs[a]["count"] * _CSIZE.get(accs[a]["componentType"], 4)
                       * _NCOMP.get(accs[a]["type"], 1) for a in used))
    except (KeyError, IndexError, TypeError):
        return clip_bytes(clip)


# -- candidates ----------------------------------------------------------------

@dataclass
class _Cand:
    src: Channel
    interpolation: str  # LINEAR or STEP
    times: np.ndarray
    values: np.ndarray  # (K, C) float64
    #: what the attempts ask of the values, computed once each (see _Cand.stat)
    _stats: dict = field(default_factory=dict)

    def stat(self, name: str, rig) -> float:
        """``vmax`` (largest |value|), ``dev_first`` (largest deviation from the
        first key), ``dev_rest`` (from the rest value) or ``first_rest`` (of the
        first key from the rest value); the last two only for T, R and S."""
        if name not in self._stats:
            v, path = self.values, self.src.path
            if name == "vmax":
                x = float(np.abs(v).max())
            elif name == "dev_first":
                x = float(_distance(path, v, v[0]).max())
            else:
                rest = getattr(rig, path)[self.src.node]
                x = float(_distance(path, v if name == "dev_rest" else v[:1], rest).max())
            self._stats[name] = x
        return self._stats[name]


def _f32(a):
    return np.asarray(a, np.float64).astype(np.float32).astype(np.float64)


def _candidates(clip: Clip, opts: ReduceOptions) -> tuple[list, np.ndarray]:
    """Candidate keys of every channel and the union of their times."""
    grid = clip_grid(clip, opts.fps) if opts.fps else None
    out = []

    def stays_step(ch):
        return ch.interpolation == "STEP" and not (opts.step_as_linear and grid is not None)
    on_grid = {}
    if grid is not None:  # every resampled channel at once (compiled, anim/compiled.py)
        chans = [ch for ch in clip.channels if not stays_step(ch)]
        on_grid = {id(ch): v for ch, v in zip(chans, sample_channels(chans, grid))}
    for ch in clip.channels:
        if stays_step(ch):
            out.append(_Cand(ch, "STEP", ch.times.copy(), np.array(ch.values, np.float64)))
            continue
        if grid is not None:
            t = grid
        elif ch.interpolation == "CUBICSPLINE":
            dense = np.arange(ch.times[0], ch.times[-1], 1.0 / defaults.REDUCE_SAMPLE_FPS)
            t = np.unique(_f32(np.concatenate([ch.times, dense])))
        else:
            t = ch.times
        if grid is not None:
            v = on_grid[id(ch)]
        elif ch.interpolation != "LINEAR":
            v = evaluate(ch.interpolation, ch.path, ch.times, ch.values, t)
        else:
            v = np.array(ch.values, float)
        if ch.path == "rotation" and grid is None:
            v = hemisphere_continuous(v / np.linalg.norm(v, axis=1, keepdims=True))
        out.append(_Cand(ch, "LINEAR", np.asarray(t, np.float64).copy(), v))
    rot = [c for c in out if c.src.path == "rotation" and c.interpolation == "LINEAR"]
    if grid is not None and rot:  # every grid rotation track at once: (R, F, 4)
        # unit quaternions already: the sampler normalises (glTF Appendix C)
        q = np.stack([c.values for c in rot])
        d = np.einsum("rfi,rfi->rf", q[:, 1:], q[:, :-1])
        sign = np.cumprod(np.where(d < 0, -1.0, 1.0), axis=1)
        q[:, 1:] *= sign[..., None]  # each on the previous one's hemisphere
        for c, v in zip(rot, q):
            c.values = v
    if not out:
        return out, np.zeros(1)
    if grid is not None:  # the grid, and the times of STEP channels kept as they are
        return out, np.unique(np.concatenate([grid] + [c.times for c in out
                                                       if c.interpolation == "STEP"]))
    times = np.unique(np.concatenate([c.times for c in out]))
    return out, times


# -- per-track tolerances ------------------------------------------------------

def _units(model: Model, clip: Clip, times: np.ndarray, meas: Measure) -> dict:
    """Per node: the tolerance of each path per unit of T (linear in the node count)."""
    rig = model.rig
    n = rig.count
    # a bounded number of frames: (F, N, 4, 4) world matrices must fit in memory
    cap = max(8, min(defaults.REDUCE_HEURISTIC_FRAMES,
                     16 * defaults.REDUCE_CHUNK_BYTES // max(1, 128 * n)))
    if times.size > cap:
        times = times[np.linspace(0, times.size - 1, cap).astype(np.int64)]
    ev = Evaluation.from_clip(model, clip, times)
    world = ev.world
    origin = world[:, :, :3, 3]
    scale = np.linalg.norm(world[:, :, :3, :3], axis=2).max(axis=(0, 2)) if n else np.zeros(0)
    par = np.asarray(rig.parents)
    parent_scale = np.ones(n)
    has_p = par >= 0
    parent_scale[has_p] = scale[par[has_p]]
    # reach: farthest descendant probe from the node's origin, bounded through
    # the children by the triangle inequality: r_p >= max_f |o_c - o_p| + r_c
    reach = meas.extent * np.maximum(scale, 1e-12)
    dist = np.zeros(n)
    if n:
        dist[has_p] = np.linalg.norm(origin[:, has_p] - origin[:, par[has_p]], axis=2).max(0)
    reach = reach.tolist()
    for i in reversed(rig.order.tolist()):
        p = par[i]
        if p >= 0:
            r = dist[i] + reach[i]
            if r > reach[p]:
                reach[p] = r
    reach = np.maximum(np.asarray(reach), 1e-9)
    gain, spread = {}, {}
    for inst in model.instances():
        g = l1 = 0.0
        for prim in model.meshes[inst.mesh].primitives:
            d = prim.targets.positions
            if d is not None and d.size:
                n = np.linalg.norm(d, axis=2)  # (T, V)
                g = max(g, float(np.sqrt((n.max(1) ** 2).sum())))
                l1 = max(l1, float(n.sum(0).max()))
        gain[inst.node] = max(gain.get(inst.node, 0.0), g * float(scale[inst.node]))
        spread[inst.node] = max(spread.get(inst.node, 0.0), l1 * float(scale[inst.node]))
    return {"translation": 1.0 / np.maximum(parent_scale, 1e-12), "rotation": 1.0 / reach,
            "scale": 1.0 / reach,
            "weights": {k: 1.0 / max(v, 1e-9) for k, v in gain.items()},
            # the farthest a vertex moves when every weight changes by 1 (model units):
            # what rounding all weights by a half step moves it at most
            "weights_spread": spread}


def _unit(units, ch: Channel) -> float:
    if ch.path == "weights":
        return units["weights"].get(ch.node, 1.0)
    return float(units[ch.path][ch.node])


# -- quantisation (glTF 2.0 3.11: normalised integer sampler outputs) ---------

def _quant_dtype(path: str, values: np.ndarray, bits: int = 16) -> str | None:
    """The normalised integer type of ``bits`` (16 or 8) that holds a track's
    outputs (glTF 2.0 3.11), or None: rotations 16-bit signed; weights
    unsigned in [0, 1], signed in [-1, 1]."""
    if not values.size:
        return None
    if path == "rotation":
        return "int16" if bits == 16 and np.abs(values).max() <= 1.0 else None
    if path == "weights":
        lo, hi = float(values.min()), float(values.max())
        if lo >= 0 and hi <= 1:
            return f"uint{bits}"
        if lo >= -1 and hi <= 1:
            return f"int{bits}"
    return None


#: normalised integer types: their largest value (glTF 3.11 decoding divisor) and size
QUANT_MAX = {"int16": 32767.0, "uint16": 65535.0, "uint8": 255.0, "int8": 127.0}
QUANT_BYTES = {"int16": 2, "uint16": 2, "uint8": 1, "int8": 1}


def quantize_values(values: np.ndarray, dtype: str) -> np.ndarray:
    """Values rounded to normalised ``dtype`` and decoded back (what a reader sees)."""
    d = QUANT_MAX[dtype]
    return np.maximum(np.round(values * d), -d) / d


# -- one reduction at a given tolerance scale ----------------------------------

@dataclass
class _Attempt:
    clip: Clip
    quantized: list
    interp: dict
    ro_bytes: int
    ro_tracks: int
    bytes: int


def _distance(path, x, y):
    if path == "rotation":
        return rotation_angle(x, np.broadcast_to(y, x.shape))
    return np.linalg.norm(x - y, axis=1)


def _reduce_tracks(model, clip: Clip, cands: list, tol: float, units, opts: ReduceOptions,
                   quantize: bool, cache: dict | None = None, cubic: bool | None = None
                   ) -> _Attempt:
    rig = model.rig
    if cubic is None:
        cubic = opts.interpolation == "cubic"
    results: list = [None] * len(cands)
    qpref: dict = {}  # cand index -> 8-bit dtype chosen with its keys
    groups = {True: [], False: []}  # rotation? -> [(cand index, local tol)]
    ro_bytes = ro_tracks = 0
    for i, c in enumerate(cands):
        ch = c.src
        v = c.values
        t = tol * _unit(units, ch)
        # float32 round-off is no change: it does not survive writing
        t = max(t, defaults.BAKE_EQUAL_EPS * max(1.0, c.stat("vmax", rig)))
        rest = None
        if ch.path != "weights":
            rest = getattr(rig, ch.path)[ch.node]
        if c.interpolation == "STEP":
            keep = [0]
            for k in range(1, len(v)):
                if _distance(ch.path, v[k:k + 1], v[keep[-1]])[0] > t:
                    keep.append(k)
            results[i] = ("STEP", c.times[keep], v[keep])
            continue
        at_rest = rest is not None and not rig.has_matrix[ch.node]
        if opts.rotation_only and ch.path == "translation" and rig.parents[ch.node] >= 0 \
                and at_rest and c.stat("dev_rest", rig) <= t:
            # a revolute joint: its translation stays at the rest offset
            kk, _, _ = refine(Tracks.build([c.times], [v], [t], False))
            ro_bytes += int(kk.sum()) * 16
            ro_tracks += 1
            results[i] = "drop"
            continue
        if c.stat("dev_first", rig) <= t:  # constant: one key; equal to the rest pose: dropped
            if at_rest and c.stat("first_rest", rig) <= t:
                results[i] = "drop"
            else:
                results[i] = ("LINEAR", c.times[:1], v[:1])
            continue
        if tol == 0.0:
            results[i] = ("LINEAR", c.times, v)
            continue
        groups[ch.path == "rotation"].append((i, t))
    for rot, members in groups.items():
        if not members:
            continue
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
            steps = {i: units["weights_spread"].get(cands[i].src.node, np.inf)
                     * _unit(units, cands[i].src) for i, _ in members}
            bytes8 = _byte_weights(tr, members, cands, lk, steps)
        for m, (i, t) in enumerate(members):
            a, b = tr.starts[m], tr.ends[m] + 1
            c = cands[i]
            cdim = c.values.shape[1]
            lin = ("LINEAR", c.times[lk[a:b]], c.values[lk[a:b]])
            if m in bytes8:
                q8, k8 = bytes8[m]
                lin = ("LINEAR", c.times[k8], c.values[k8])
                qpref[i] = q8
            results[i] = lin
            if cubic:
                idx = np.flatnonzero(ck[a:b]) + a
                nk = idx.size
                nl = lin[1].size
                if _out_bytes(c.src.path, "CUBICSPLINE", nk, cdim, None) + 4 * nk < \
                        _out_bytes(c.src.path, "LINEAR", nl, cdim, qpref.get(i)) + 4 * nl:
                    qpref.pop(i, None)
                    vals = np.zeros((nk, 3, cdim))
                    vals[:, 1] = tr.values[idx, :cdim]
                    vals[:-1, 2] = out_t[idx[:-1], :cdim]
                    vals[1:, 0] = in_t[idx[:-1], :cdim]
                    results[i] = ("CUBICSPLINE", tr.times[idx], vals)
    _share_source_times(cands, results, quantize, qpref)
    chans, quant, interp = [], [], {}
    for i_c, (c, r) in enumerate(zip(cands, results)):
        ch = c.src
        if r == "drop":
            continue
        kind, t, v = r
        src_k = ch.times.size
        keep_src = False
        # a LINEAR source never gains keys; a CUBICSPLINE source stays as it is when smaller
        if ch.interpolation == "LINEAR" and t.size > src_k:
            keep_src = True
        if ch.interpolation == "CUBICSPLINE" and opts.fps is None and \
                opts.interpolation != "linear":
            cd = ch.values.shape[-1]
            if _out_bytes(ch.path, "CUBICSPLINE", src_k, cd, None) + 4 * src_k <= \
                    _out_bytes(ch.path, kind, t.size, cd, None) + 4 * t.size:
                keep_src = True
        if keep_src:
            kind, t, v = ch.interpolation, ch.times, np.array(ch.values, np.float64)
        v = _f32(v)
        q = None
        if quantize:
            q = _quant_dtype(ch.path, v)
            if q is not None and not keep_src and kind == "LINEAR" and i_c in qpref:
                q = qpref[i_c]  # 8-bit weights, keys chosen for the budget left after rounding
            elif q is not None and keep_src and ch.path == "weights":
                # the source's own keys add no error: the whole budget is the rounding's
                q8 = _quant_dtype(ch.path, v, 8)
                step = units["weights_spread"].get(ch.node, np.inf) * _unit(units, ch)
                if q8 is not None and step * 0.5 / QUANT_MAX[q8] < 0.5 * tol * _unit(units, ch):
                    q = q8
            if q is not None:
                v = quantize_values(v, q)
        chans.append(Channel(ch.node, ch.path, kind, _f32(t), v, ch.sampler))
        quant.append(q)
        interp[f"node {ch.node} {ch.path}"] = kind
    out = _keep_span(Clip(clip.name, clip.index, chans, list(clip.skipped)), clip, quant)
    return _Attempt(out, quant, interp, ro_bytes, ro_tracks, clip_bytes(out, quant))


def _byte_weights(tr: Tracks, members: list, cands: list, keep16: np.ndarray,
                  spread: dict) -> dict:
    """Weights tracks that are smaller stored as 8-bit normalised integers.

    Rounding every weight to 8 bits (d = 255 or 127) moves a vertex by up to
    ``spread * 0.5 / d`` (``spread[i]``: the farthest a vertex moves when all
    weights change by 1, in the track's units). Where that is under half of
    the track's tolerance, its keys are chosen again for the tolerance left,
    and the 8-bit track is kept when it takes fewer bytes than the 16-bit one.

    Returns {member index: (dtype, (K,) int64 indices of the kept samples)}.
    """
    picks = {}
    sel, tols, dts = [], [], {}
    for m, (i, t) in enumerate(members):
        c = cands[i]
        q8 = _quant_dtype(c.src.path, c.values, 8)
        if q8 is None:
            continue
        step = spread[i] * 0.5 / QUANT_MAX[q8]
        if step < 0.5 * t:
            sel.append(m)
            tols.append(t - step)
            dts[m] = q8
    if not sel:
        return picks
    sub = Tracks.build([tr.times[tr.starts[m]:tr.ends[m] + 1] for m in sel],
                       [cands[members[m][0]].values for m in sel], tols, False)
    k8, _, _ = refine(sub)
    for n, m in enumerate(sel):
        a, b = sub.starts[n], sub.ends[n] + 1
        idx = np.flatnonzero(k8[a:b])
        c = cands[members[m][0]]
        cdim = c.values.shape[1]
        n16 = int(keep16[tr.starts[m]:tr.ends[m] + 1].sum())
        if _out_bytes("weights", "LINEAR", idx.size, cdim, dts[m]) + 4 * idx.size < \
                _out_bytes("weights", "LINEAR", n16, cdim, "uint16") + 4 * n16:
            picks[m] = (dts[m], idx)
    return picks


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


def _keep_span(clip: Clip, full: Clip, quant: list) -> Clip:
    """Keep the clip's start and end times: a reduced clip must not get shorter."""
    if not full.channels:
        return clip
    start, end = full.start, full.end
    if clip.channels and clip.start <= start and clip.end >= end:
        return clip
    if not clip.channels:
        # every track was the rest pose: keep the first one as a constant with
        # keys at start and end, so the animation and its duration survive
        ch = full.channels[0]
        v = _f32(evaluate(ch.interpolation, ch.path, ch.times, ch.values,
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


# -- measurement ---------------------------------------------------------------

def _errors(meas: Measure, source, clip: Clip, times: np.ndarray, step: int,
            hist: np.ndarray | None = None, scale: float = 0.0, cache: dict | None = None,
            stop_above: float | None = None, order=None) -> np.ndarray:
    """Per-time max error (F,) float64 between ``source`` and ``clip`` at ``times``.

    ``source``: the source Clip, or a list of its :class:`Frames` per chunk of
    ``step`` times (evaluated once); ``cache``: a dict that receives (or, where
    already filled, gives) the clip's own Frames per chunk index. With
    ``stop_above``, chunks are measured in ``order`` (chunk indices) and the
    rest skipped (left 0) once one exceeds it: the attempt has failed.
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
        out[s:s + step] = meas.errors(fa, fb, hist, scale)
        if stop_above is not None and out[s:s + step].max() > stop_above:
            break
    return out


def _new_times(t: np.ndarray, base: np.ndarray) -> np.ndarray:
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


def _midpoints(clip: Clip) -> np.ndarray:
    mids = [0.5 * (c.times[1:] + c.times[:-1]) for c in clip.channels if c.times.size > 1]
    return np.unique(np.concatenate(mids)) if mids else np.zeros(0)


def check_times(source: Clip, clip: Clip, candidates: np.ndarray | None = None) -> np.ndarray:
    """Times of the final check: every source key, every candidate time (the
    grid, or a CUBICSPLINE source's samples), every output key and the
    midpoints between consecutive output keys; with a CUBICSPLINE output
    also a ``defaults.REDUCE_CUBIC_CHECK_FPS`` grid."""
    parts = [c.times for c in source.channels] + [c.times for c in clip.channels]
    parts.append(_midpoints(clip))
    if candidates is not None:
        parts.append(candidates)
    start, end = source.start, source.end
    if any(c.interpolation == "CUBICSPLINE" for c in clip.channels):
        # a cubic segment can bulge anywhere between its keys, not only mid-way
        parts.append(np.arange(start, end, 1.0 / defaults.REDUCE_CUBIC_CHECK_FPS))
    parts.append(np.array([start, end]))
    t = np.unique(np.concatenate(parts))
    return t[(t >= start) & (t <= end)]


def _same(source: Clip, clip: Clip) -> bool:
    """The output holds exactly the source's channels (so its error is 0 everywhere)."""
    if len(source.channels) != len(clip.channels):
        return False
    for a, b in zip(source.channels, clip.channels):
        if (a.node, a.path, a.interpolation) != (b.node, b.path, b.interpolation) or \
                a.times.shape != b.times.shape or a.values.shape != b.values.shape or \
                not (np.array_equal(a.times, b.times) and np.array_equal(a.values, b.values)):
            return False
    return True


# -- the reduction -------------------------------------------------------------

def reduce_clip(model: Model, source: Clip, opts: ReduceOptions) -> ReduceResult:
    """Reduce the keys of ``source`` under ``opts.tolerance`` (model units).

    Raises
    ------
    AnimbakeError
        When the model's values are so large that the error cannot be
        measured in floating point.
    """
    with np.errstate(all="ignore"):  # extreme values are caught by the check below
        res = _reduce_clip(model, source, opts)
    if not (np.isfinite(res.max_error) and np.isfinite(res.p99_error)):
        raise AnimbakeError(f"animation {source.index}: values too large to measure the "
                            "reduction error in floating point")
    return res


def _percentile99(hist: np.ndarray, scale: float, mx: float) -> float:
    """The 99th percentile (nearest rank above) of the errors counted in ``hist``,
    as the upper edge of its bin (at most ``mx``; bins are 2 T / B wide)."""
    n = int(hist.sum())
    if n == 0 or scale <= 0:
        return mx if n else 0.0
    k = min(n - 1, int(np.ceil(0.99 * (n - 1))))
    i = int(np.searchsorted(np.cumsum(hist), k, side="right"))
    return min(mx, (i + 1) / scale)


def _magnitude(model: Model) -> float:
    """The largest rest-pose coordinate of the nodes and vertices (what float
    round-off of the measured points is relative to)."""
    m = float(np.abs(model.rig.matrix[:, :3, 3]).max()) if model.rig.count else 0.0
    for mesh in model.meshes:
        for p in mesh.primitives:
            if p.vertex_count:
                m = max(m, float(np.abs(p.positions).max()))
    return m


def _count(clip: Clip) -> dict:
    out = dict.fromkeys(PATHS, 0)
    for ch in clip.channels:
        out[ch.path] += int(ch.times.size)
    return out


def _reduce_clip(model: Model, source: Clip, opts: ReduceOptions) -> ReduceResult:
    tol = float(opts.tolerance)
    cands, ctimes = _candidates(source, opts)
    meas = Measure(model, opts.metric, subset=True)
    full = Measure(model, opts.metric, subset=False)
    step = min(meas.chunk_size, full.chunk_size)  # one chunking: Frames serve both
    src_t = [c.times for c in source.channels]
    base = np.unique(np.concatenate(src_t + [ctimes])) if src_t else ctimes
    if any(c.src.interpolation == "CUBICSPLINE" for c in cands):
        # a cubic source bulges between the samples; a LINEAR one is seen at its keys
        base = np.unique(np.concatenate([base, 0.5 * (base[1:] + base[:-1])]))
    # the source's Frames at the base times, evaluated once (within a memory budget;
    # else evaluated again each time); they hold no vertex, so the subset and
    # the final all-vertex check share them
    avail = available_memory()
    budget = defaults.REDUCE_CACHE_BYTES if avail is None else \
        min(defaults.REDUCE_CACHE_BYTES, avail // 4)
    src_frames: list | Clip = source
    size = meas.frames(source, base[:1]).nbytes * base.size
    if size <= budget:
        src_frames = [meas.frames(source, base[s:s + step]) for s in range(0, base.size, step)]
    # the attempts' own frames too (the current and the best one), for the final check
    keep_frames = 3 * size <= budget
    units = _units(model, source, ctimes, meas)
    quantize = opts.quantize
    rounds = 0
    track_cache: dict = {}
    # also fit CUBICSPLINE keys (the search is run again LINEAR-only, and the
    # smaller result kept: a cubic fit must never cost bytes)
    fit_cubic = opts.interpolation == "cubic"

    nchunks = -(-base.size // step)
    # per base chunk, the largest error of the last attempt: the next attempt
    # measures the worst chunks first and stops at the first over the target
    chunk_err = np.zeros(nchunks)

    def attempt(scale, quant, mids=True, stop_above=None):
        """(attempt, its max error on the subset (with ``stop_above``: a value over
        it where it fails), its Frames at the base times or None)."""
        nonlocal rounds
        rounds += 1
        a = _reduce_tracks(model, source, cands, scale * tol, units, opts, quant, track_cache,
                           fit_cubic)
        if _same(source, a.clip):  # every channel is the source's own: no error anywhere
            return a, 0.0, None
        frames = {} if keep_frames else None
        order = np.argsort(-chunk_err, kind="stable")
        e = _errors(meas, src_frames, a.clip, base, step, cache=frames, stop_above=stop_above,
                    order=order)
        err = float(e.max()) if e.size else 0.0
        if stop_above is not None and err > stop_above:
            return a, err, None
        chunk_err[:] = np.maximum.reduceat(e, np.arange(0, base.size, step)) if e.size else 0
        mids = _new_times(_midpoints(a.clip), base) if mids else np.zeros(0)
        m = _errors(meas, source, a.clip, mids, step, stop_above=stop_above) \
            if mids.size else np.zeros(0)
        err = max(err, float(m.max()) if m.size else 0.0)
        return a, err, frames

    # the grid's floor: the candidates before any key is removed, at the base times
    # (every source key and candidate; with a CUBICSPLINE source also their
    # midpoints): between two candidates a LINEAR source and its linear
    # resampling part most at the source's own keys. The final check measures
    # the midpoints too.
    cand0, floor, cand0_frames = attempt(0.0, False, mids=False)
    target = tol
    if floor > tol and floor > 1e-6 * max(_magnitude(model), 1.0):
        where = f"the {opts.fps:g} fps grid" if opts.fps else "sampling the CUBICSPLINE source"
        if opts.warn:
            opts.warn(f"animation {source.index} ({source.name or '-'}): {where} alone misses "
                      f"the source by {floor:.4g} (> tolerance {tol:.4g}); the result is held "
                      "to that floor instead. Use --fps source or a higher --fps",
                      kind="grid-floor")
        target = floor

    def search(quant):
        """Loosest scale whose measured (subset) error holds the target."""
        if target == 0.0:
            return None
        best = None  # (attempt, scale, frames)
        a, e, fr = attempt(1.0, quant, stop_above=target)
        lo, hi = (1.0, None) if e <= target else (None, 1.0)
        if lo is not None:
            best = (a, 1.0, fr)
            s = 1.0
            for _ in range(MAX_LOOSEN):
                s *= 2.0
                a2, e2, fr = attempt(s, quant, stop_above=target)
                if e2 > target:
                    hi = s
                    break
                lo = s
                if a2.bytes <= best[0].bytes:
                    best = (a2, s, fr)
        else:
            s = 1.0
            for _ in range(MAX_ROUNDS):
                s *= 0.5
                a2, e2, fr = attempt(s, quant, stop_above=target)
                if e2 <= target:
                    lo, best = s, (a2, s, fr)
                    break
                hi = s
        if best is None:
            return None
        for _ in range(BISECT if hi is not None else 0):
            mid = (lo * hi) ** 0.5
            a2, e2, fr = attempt(mid, quant, stop_above=target)
            if e2 <= target:
                lo = mid
                if a2.bytes <= best[0].bytes:
                    best = (a2, mid, fr)
            else:
                hi = mid
        return best

    nbins = defaults.REDUCE_HIST_BINS
    # the histogram of every error, for the 99th percentile: 0 to 2x the target
    hscale = nbins / (2.0 * target) if target > 0 else 0.0

    check_seconds = [0.0]

    def check(a, frames):
        """Every vertex at every check time (and the base times): (times, per-time
        max, histogram of every error)."""
        t0 = time.perf_counter()
        try:
            return _check(a, frames)
        finally:
            check_seconds[0] += time.perf_counter() - t0

    def _check(a, frames):
        extra = _new_times(check_times(source, a.clip, ctimes), base)
        times = np.concatenate([base, extra])
        hist = np.zeros(nbins, np.int64)
        if _same(source, a.clip):
            return times, np.zeros(times.size), hist
        per_t = np.concatenate([
            _errors(full, src_frames, a.clip, base, step, hist, hscale, cache=frames),
            _errors(full, source, a.clip, extra, step, hist, hscale)])
        return times, per_t, hist

    def finish(quant):
        """Search, then the final all-vertex check (tolerances shrunk while it is
        over the target): (attempt, check times, per-time max, histogram, max)."""
        best = search(quant)
        if best is None and quant:  # the int16/uint16 steps alone exceed the budget
            quant = False
            best = search(False)
        chosen, scale, frames = (best if best is not None else (None, 0.0, None))
        for _ in range(FINAL_RETRIES + 1):
            if chosen is None:
                if quant:
                    chosen, _, frames = attempt(0.0, quant)
                else:
                    chosen, frames = cand0, cand0_frames
                scale = 0.0
            times, per_t, hist = check(chosen, frames)
            mx = float(per_t.max()) if per_t.size else 0.0
            if mx <= target or scale == 0.0:
                return chosen, times, per_t, hist, mx
            # the subset missed a vertex: shrink to where the full error would fit
            scale *= 0.5 * min(1.0, target / mx)
            chosen, _, frames = attempt(scale, quant)
        times, per_t, hist = check(cand0, cand0_frames)
        return cand0, times, per_t, hist, float(per_t.max()) if per_t.size else 0.0

    result = finish(quantize)
    if fit_cubic:
        # the same search LINEAR-only: the cubic fit is kept only where it is smaller
        fit_cubic = False
        lin = finish(quantize)
        if lin[4] <= max(target, result[4]) and (lin[0].bytes < result[0].bytes
                                                 or result[4] > target):
            result = lin
    chosen, times, per_t, hist, mx = result
    t_check = check_seconds[0]
    p99 = _percentile99(hist, hscale, mx)
    return ReduceResult(
        clip=chosen.clip, max_error=mx, p99_error=min(p99, mx), floor=floor,
        keys_before=_count(source), keys_candidate=_count(Clip(
            source.name, source.index, [Channel(c.src.node, c.src.path, c.interpolation,
                                                c.times, c.values) for c in cands])),
        keys_after=_count(chosen.clip), interpolation=chosen.interp,
        bytes_before=source_bytes(model, source), bytes_after=chosen.bytes,
        rotation_only_bytes_saved=chosen.ro_bytes, rotation_only_tracks=chosen.ro_tracks,
        quantized=chosen.quantized, rounds=rounds, check_times=int(times.size),
        check_seconds=t_check)
