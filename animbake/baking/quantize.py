"""What the file will hold: normalised integer outputs and byte sizes.

Input -> output example::

    weights track in [0, 1], 120 keys of 4 values, quantize
    -> "uint16" (glTF 2.0 3.11: normalised integer sampler outputs), 960 bytes
       of values; "uint8" where rounding 8 bits moves no vertex by more than
       half the track's tolerance, and the keys chosen again for the rest

Values are rounded to these types before they are measured, so the error
reported is the error of the file.
"""

from __future__ import annotations

import numpy as np

from ..io.animation_bytes import sampler_bytes
from ..model import Clip, Model
from .keys import refine
from .tracks import Tracks

#: normalised integer types: their largest value (glTF 3.11 decoding divisor) and size
QUANT_MAX = {"int16": 32767.0, "uint16": 65535.0, "uint8": 255.0, "int8": 127.0}
QUANT_BYTES = {"int16": 2, "uint16": 2, "uint8": 1, "int8": 1}


def quant_dtype(path: str, values: np.ndarray, bits: int = 16) -> str | None:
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


def quantize_values(values: np.ndarray, dtype: str) -> np.ndarray:
    """Values rounded to normalised ``dtype`` and decoded back (what a reader sees)."""
    d = QUANT_MAX[dtype]
    return np.maximum(np.round(values * d), -d) / d


def out_bytes(path: str, interpolation: str, k: int, c: int, dtype: str | None) -> int:
    """Bytes of a sampler output of ``k`` keys of ``c`` components (``dtype`` None: float32)."""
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
        total += out_bytes(ch.path, ch.interpolation, ch.times.size, c,
                           quantized[i] if quantized else None)
    return total


def source_bytes(model: Model, clip: Clip) -> int:
    """Animation data bytes of the source's evaluable channels (shared accessors once)."""
    if clip.index < 0:  # clips merged by --animation all: no one animation holds them
        return clip_bytes(clip)
    b = sampler_bytes(model.gltf, clip.index, [ch.sampler for ch in clip.channels])
    return clip_bytes(clip) if b is None else b


def byte_weights(tr: Tracks, members: list, cands: list, keep16: np.ndarray,
                 spread: dict) -> dict:
    """Weights tracks that are smaller stored as 8-bit normalised integers.

    Rounding every weight to 8 bits (d = 255 or 127) moves a vertex by up to
    ``spread * 0.5 / d`` (``spread[i]``: the farthest a vertex moves when all
    weights change by 1, in the track's units). Where that is under half of
    the track's tolerance, its keys are chosen again for the tolerance left,
    and the 8-bit track is kept when it takes fewer bytes than the 16-bit one.

    ``members``: [(candidate index, tolerance)] of the tracks of ``tr``;
    ``keep16`` (S,) bool their keys at the full tolerance.
    Returns {member index: (dtype, (K,) int64 indices of the kept samples)}.
    """
    picks = {}
    sel, tols, dts = [], [], {}
    for m, (i, t) in enumerate(members):
        c = cands[i]
        q8 = quant_dtype(c.src.path, c.values, 8)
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
        if out_bytes("weights", "LINEAR", idx.size, cdim, dts[m]) + 4 * idx.size < \
                out_bytes("weights", "LINEAR", n16, cdim, "uint16") + 4 * n16:
            picks[m] = (dts[m], idx)
    return picks
