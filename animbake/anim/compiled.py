"""Compiled sampling of whole clips: every channel in one C call (``_interp.c``).

Same maths as the numpy oracle :mod:`animbake.oracles.interp` (one
:func:`animbake.anim.interp.evaluate` per channel; glTF
2.0 Appendix C; 3.11 clamping outside the key range), in float64, following
its operation order: STEP, LINEAR (lerp) and CUBICSPLINE samples are
bit-equal to it. Slerp samples are bit-equal wherever numpy's ``sin`` is the
C library's (it is on x86-64 with numpy 2.4; the tests allow 1e-12): the
per-interval constants that need ``arccos`` (numpy's may differ from the C
library's by an ulp) are computed here with numpy, once per clip.

A clip is packed once (keys, values and per-channel metadata concatenated);
the packing is cached per Clip object, checked against the clip's channels
(list, Channel objects and their arrays, by identity) on every use, so
repeated sampling of one clip costs the C call only. Channel arrays are
treated as immutable once sampled: replace a channel (or its arrays) rather
than writing into them.

Where the extension is not built, or ``ANIMBAKE_BACKEND=numpy``
(:mod:`animbake.backend`), :func:`sample_clip` and :func:`sample_channels`
run their oracles instead; :func:`pack` and :func:`sample_into` are the
compiled path itself.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from .. import backend, defaults, parallel
from ..model import Channel, Clip
from ..oracles import interp as oracle

#: channel kinds of ``_interp.sample`` (the KIND_* constants of ``_interp.c``)
KIND_STEP, KIND_LERP, KIND_SLERP, KIND_CUBIC, KIND_CUBIC_ROT = range(5)

# id(clip) -> (weakref to the clip, channel signature, Packed)
_CACHE: dict[int, tuple] = {}


@dataclass
class Packed:
    """The channels of one clip, packed for ``_interp.sample``.

    Only the last channel on each ``(node, path)`` is kept (the later one
    wins), at the position of the first: the order of :func:`sample_clip`'s
    dict is the order of first appearance.

    Attributes
    ----------
    targets : list of (node, path), one per packed channel
    comps : (NC,) int64, components C of each channel
    columns : (NC,) int64, cumulative C before each channel
    keys : (NK,) float64, key times concatenated
    values : (NV,) float64, values concatenated (see ``_interp.c``)
    aux : (NA,) float64, slerp constants per key interval
    meta : (NC, 6) int64, key_off, key_cnt, val_off, aux_off, kind, C
    """

    targets: list
    comps: np.ndarray
    columns: np.ndarray
    keys: np.ndarray
    values: np.ndarray
    aux: np.ndarray
    meta: np.ndarray


def _kind(ch: Channel) -> int:
    rot = ch.path == "rotation"
    if ch.interpolation == "STEP":
        return KIND_STEP
    if ch.interpolation == "LINEAR":
        return KIND_SLERP if rot else KIND_LERP
    if ch.interpolation == "CUBICSPLINE":
        return KIND_CUBIC_ROT if rot else KIND_CUBIC
    raise ValueError(f"unknown interpolation {ch.interpolation!r}")


def pack(channels: list[Channel], dedupe: bool = True) -> Packed:
    """Pack ``channels``: with ``dedupe`` the later of two on one target
    wins (at the first one's position), else every channel is kept."""
    _interp = _kernel()
    if dedupe:
        last: dict[tuple[int, str], Channel] = {}
        for ch in channels:
            last[(int(ch.node), ch.path)] = ch
        chans = list(last.values())
    else:
        chans = list(channels)
    nc = len(chans)
    # rotation keys of STEP and LINEAR channels go first, normalised once
    # (the oracle normalises them before interpolating)
    quats, other, times = [], [], []
    rows = flat = koff = 0
    meta, in_quats = [], []
    for ch in chans:
        kind = _kind(ch)
        t = np.asarray(ch.times, np.float64)
        v = np.asarray(ch.values, np.float64)
        k = t.shape[0] if t.ndim == 1 else -1
        cubic = kind >= KIND_CUBIC
        if not (k >= 1 and v.ndim == 2 + cubic and v.shape[0] == k
                and (not cubic or v.shape[1] == 3) and v.shape[-1] >= 1):
            raise ValueError(f"channel {ch.path} of node {ch.node}: {k} key times and "
                             f"values of shape {v.shape} ({ch.interpolation})")
        c = v.shape[-1]
        if ch.path == "rotation" and c != 4:
            raise ValueError(f"rotation channel of node {ch.node} has {c} components")
        times.append(t)
        quat = ch.path == "rotation" and not cubic
        in_quats.append(quat)
        if quat:
            meta.append((koff, k, rows * 4, rows * 4, kind, c))
            quats.append(v)
            rows += k
        else:
            meta.append((koff, k, flat, 0, kind, c))
            other.append(v.reshape(-1))
            flat += v.size
        koff += k
    meta = np.array(meta, np.int64).reshape(nc, 6)
    meta[~np.array(in_quats, bool), 2] += rows * 4
    keys = np.concatenate(times) if times else np.zeros(0)
    values = np.empty(rows * 4 + flat)
    if other:
        np.concatenate(other, out=values[rows * 4:])
    aux = np.zeros(max(rows, 1) * 4)
    if quats:
        # the oracle normalises the keys first (q / np.linalg.norm(q), the
        # squares summed left to right: done in C, bit-equal), then slerp_pairs
        # takes the dot of the interval's keys
        d = np.empty(max(rows - 1, 0))
        _interp.normalise(tuple(np.ascontiguousarray(q) for q in quats),
                          values[:rows * 4], d)
        if rows > 1:
            # slerp_pairs' per-interval constants for keys [r, r + 1]:
            # Appendix C shorter arc; arccos and sin are numpy's own
            sign = np.where(d < 0, -1.0, 1.0)
            d = np.abs(d)
            near = d > defaults.SLERP_LINEAR_DOT
            theta = np.arccos(np.clip(d, -1.0, 1.0))
            safe = np.where(near, 1.0, np.sin(theta))
            a = aux.reshape(-1, 4)
            a[:-1, 0], a[:-1, 1], a[:-1, 2], a[:-1, 3] = theta, safe, sign, near
    comps = np.ascontiguousarray(meta[:, 5])
    columns = np.zeros(nc, np.int64)
    np.cumsum(comps[:-1], out=columns[1:])
    return Packed([(int(ch.node), ch.path) for ch in chans], comps, columns,
                  np.ascontiguousarray(keys), values, aux, meta)


def _kernel():
    """The ``_interp`` extension; the compiled path's own functions need it."""
    mod = backend.kernel("interp")
    if mod is None:
        raise RuntimeError("the compiled sampler is not in use (animbake.backend); "
                           "call sample_clip or sample_channels")
    return mod


def _signature(clip: Clip) -> list:
    return [(ch, ch.times, ch.values, ch.node, ch.path, ch.interpolation)
            for ch in clip.channels]


def _same(sig: list, clip: Clip) -> bool:
    chans = clip.channels
    if len(sig) != len(chans):
        return False
    for (c, t, v, n, p, i), ch in zip(sig, chans):
        if not (c is ch and t is ch.times and v is ch.values and n == ch.node
                and p == ch.path and i == ch.interpolation):
            return False
    return True


def _forget(key: int, ref: weakref.ref) -> None:
    hit = _CACHE.get(key)
    if hit is not None and hit[0] is ref:
        del _CACHE[key]


def packed(clip: Clip) -> Packed:
    """The packing of ``clip``, from the cache while its channels are the same."""
    key = id(clip)
    hit = _CACHE.get(key)
    if hit is not None and hit[0]() is clip and _same(hit[1], clip):
        return hit[2]
    p = pack(clip.channels)
    ref = weakref.ref(clip, lambda r, k=key: _forget(k, r))
    _CACHE[key] = (ref, _signature(clip), p)
    return p


def sample_into(p: Packed, times: np.ndarray, outs: tuple, outmeta: np.ndarray) -> None:
    """Sample every packed channel at ``times`` into caller-owned buffers.

    Parameters
    ----------
    p : Packed
    times : (F,) float64 C-contiguous, any order
    outs : tuple of C-contiguous float64 arrays, written
    outmeta : (NC, 3) int64 C-contiguous
        Per channel: index into ``outs``, offset and frame stride in
        elements; sample f, component c goes to
        ``outs[index].flat[offset + f * stride + c]``.

    Threads (GIL released) over frame ranges, or over channels when there are
    few frames or the times are unsorted (the scattered writes of two threads
    would share cache lines), once F x NC reaches
    ``defaults.INTERP_THREAD_SAMPLES``.
    """
    f, nc = times.shape[0], p.meta.shape[0]
    for a in outs:
        if not (isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous
                and a.flags.writeable):
            raise ValueError("outputs must be writable C-contiguous float64 arrays")
    if not (times.dtype == np.float64 and times.ndim == 1 and times.flags.c_contiguous):
        raise ValueError("times must be a C-contiguous (F,) float64 array")
    if not (outmeta.dtype == np.int64 and outmeta.shape == (nc, 3)
            and outmeta.flags.c_contiguous):
        raise ValueError(f"outmeta must be a C-contiguous ({nc}, 3) int64 array")
    order = None
    if f > 1 and np.any(times[1:] < times[:-1]):
        # unsorted: sample in sorted order (a merge walk, not a binary search
        # per time and channel), each sample written at its own frame
        order = np.argsort(times, kind="stable")
    _interp = _kernel()
    args = (times, order, f, p.keys, p.values, p.aux, p.meta, nc, outmeta, tuple(outs))
    n = min(parallel.threads(), max(1, (f * nc) // defaults.INTERP_THREAD_SAMPLES))
    if n <= 1 or f == 0 or nc == 0:
        _interp.sample(*args, 0, nc, 0, f)
        return
    if f >= 16 * n and order is None:
        cuts = np.linspace(0, f, n + 1).astype(int)
        list(parallel.pool().map(lambda ab: _interp.sample(*args, 0, nc, int(ab[0]), int(ab[1])),
                         zip(cuts[:-1], cuts[1:])))
    else:
        n = min(n, nc)
        cuts = np.linspace(0, nc, n + 1).astype(int)
        list(parallel.pool().map(lambda ab: _interp.sample(*args, int(ab[0]), int(ab[1]), 0, f),
                         zip(cuts[:-1], cuts[1:])))


def sample_clip(clip: Clip, times: np.ndarray) -> dict[tuple[int, str], np.ndarray]:
    """Compiled :func:`animbake.anim.sample.sample_clip` (same result).

    Each (F, C) float64 array is a C-contiguous view into one buffer.
    """
    if backend.kernel("interp") is None:
        return oracle.sample_clip(clip, times)
    p = packed(clip)
    return dict(zip(p.targets, _sample_blocks(p, times)))


def sample_channels(channels: list[Channel], times: np.ndarray) -> list[np.ndarray]:
    """Compiled ``[evaluate(ch...) for ch in channels]``: every channel, in
    order, duplicates included (not cached: for one-off lists of channels).

    Returns a list of (F, C) float64 arrays, C-contiguous views into one
    buffer.
    """
    if backend.kernel("interp") is None:
        return oracle.sample_channels(channels, times)
    return _sample_blocks(pack(channels, dedupe=False), times)


def _sample_blocks(p: "Packed", times: np.ndarray) -> list[np.ndarray]:
    """Every packed channel at ``times``: (F, C) float64 C-contiguous views into
    one buffer, one block of F x C per channel."""
    t = np.ascontiguousarray(np.asarray(times, np.float64).reshape(-1))
    f, nc = t.size, len(p.targets)
    buf = np.empty(f * int(p.comps.sum()))
    outmeta = np.zeros((nc, 3), np.int64)
    outmeta[:, 1] = p.columns * f
    outmeta[:, 2] = p.comps
    sample_into(p, t, (buf,), outmeta)
    return [buf[c0:c0 + f * c].reshape(f, c)
            for c0, c in zip((p.columns * f).tolist(), p.comps.tolist())]
