"""Vertex animation textures (VAT) for crowds and other GPU playback.

Layout (``OUT.png`` + ``OUT.json``, and ``OUT_normals.png`` when normals exist)::

    row f (top = frame 0) ... one row per frame
    column v ............... one texel per vertex: every primitive drawn by the
                             default scene, concatenated in the order listed in
                             the JSON ("primitives": name, first, count)
    positions .............. 16-bit RGB PNG; channel c of texel (v, f) holds
                             (p_c - bounds_min_c) / (bounds_max_c - bounds_min_c) * 65535
    normals ................ 16-bit RGB PNG; n_c * 0.5 + 0.5, scaled by 65535

Decode a position as ``bounds_min + texel / 65535 * (bounds_max - bounds_min)``
(sample with point filtering, texel centres). Positions are world space.
"""

from __future__ import annotations

import json
import os
import struct
import zlib

import numpy as np

from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation
from ..skin.deformer import make_deformer
from ..deformed import primitive_name
from ..fsutil import atomic_paths

#: Widest texture the common engines accept.
MAX_WIDTH = 16384


def png16(path_tmp: str, rgb: np.ndarray) -> None:
    """Write (H, W, 3) uint16 as a 16-bit RGB PNG (Pillow cannot write 48-bit PNG)."""
    h, w, _ = rgb.shape
    raw = rgb.astype(">u2").reshape(h, w * 3)
    rows = np.concatenate([np.zeros((h, 1), np.uint8), raw.view(np.uint8).reshape(h, -1)], 1)

    def chunk(tag: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + tag + data + struct.pack(
            ">I", zlib.crc32(tag + data) & 0xFFFFFFFF)

    with open(path_tmp, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n")
        f.write(chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0)))
        f.write(chunk(b"IDAT", zlib.compress(rows.tobytes(), 6)))
        f.write(chunk(b"IEND", b""))


def check_vat_path(path: str) -> None:
    """Refuse a VAT path that is not a .png."""
    if not path.lower().endswith(".png"):
        raise UsageError(f"--vat {path}: write a 16-bit .png (EXR is not supported)")


def write_vat(path: str, ev: Evaluation, fps: float, inputs=(), warn=None,
              device: str = "cpu", skinning: str = "lbs") -> list[str]:
    """Write the VAT files of every primitive the evaluation draws; returns their paths.

    The frames come from the deformer interface (``device`` ``cpu`` or ``gpu``;
    ``skinning`` ``lbs`` or ``dqs``).
    The texture is encoded whole, so the evaluation should fit in memory (a
    VAT is at most 16384 texels wide and a few thousand frames high anyway).
    """
    check_vat_path(path)
    positions, normals, names = [], [], []
    with make_deformer(device, ev.model, skinning, warn=warn) as dfm:
        for inst, prims in dfm.deform(ev, normals=True):
            for p, d in enumerate(prims):
                if d.positions.shape[1]:
                    positions.append(d.positions)
                    normals.append(d.normals)
                    names.append(primitive_name(inst, p))
    if not positions:
        raise AnimbakeError(f"--vat {path}: the default scene draws no mesh")
    p = np.concatenate(positions, 1).astype(np.float64)
    f, v = p.shape[:2]
    if v > MAX_WIDTH and warn:
        warn(f"--vat: {v} vertices make a texture {v} texels wide; many engines stop at "
             f"{MAX_WIDTH}")
    lo, hi = p.reshape(-1, 3).min(0), p.reshape(-1, 3).max(0)
    span = np.where(hi > lo, hi - lo, 1.0)
    q = np.round((p - lo) / span * 65535).clip(0, 65535).astype(np.uint16)
    stem = os.path.splitext(path)[0]
    files = [path, stem + ".json"]
    have_normals = all(n is not None for n in normals)
    meta = {
        "format": "animbake-vat-1", "frames": int(f), "vertices": int(v), "fps": fps,
        "times": [float(t) for t in ev.times],
        "bounds_min": [float(x) for x in lo], "bounds_max": [float(x) for x in hi],
        "positions": os.path.basename(path),
        "normals": os.path.basename(stem + "_normals.png") if have_normals else None,
        "layout": "row = frame (top row = frame 0), column = vertex; "
                  "value = bounds_min + texel/65535 * (bounds_max - bounds_min)",
        "primitives": [], "space": "world",
    }
    first = 0
    for name, arr in zip(names, positions):
        meta["primitives"].append({"name": name, "first": first, "count": int(arr.shape[1])})
        first += int(arr.shape[1])
    if have_normals:
        files.append(stem + "_normals.png")
    # the texture(s) and the JSON layout are one output: all appear, or none
    with atomic_paths(files, inputs) as tmps:
        png16(tmps[0], q)
        with open(tmps[1], "w") as fh:
            json.dump(meta, fh, indent=1)
        if have_normals:
            n = np.concatenate(normals, 1).astype(np.float64)
            nq = np.round((n * 0.5 + 0.5) * 65535).clip(0, 65535).astype(np.uint16)
            png16(tmps[2], nq)
    return files
