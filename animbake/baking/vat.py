"""Vertex animation textures (VAT) for crowds and other GPU playback.

Layout (``OUT.png`` + ``OUT.json``, and ``OUT_normals.png`` when normals exist)::

    vertices ............... every primitive drawn by the default scene,
                             concatenated in the order listed in the JSON
                             ("primitives": name, first, count); V in all
    width W ................ at most ``defaults.VAT_MAX_WIDTH`` (8192) texels,
                             or ``--vat-width``; R = ceil(V / W) rows per frame
    texel of vertex v,       x = v % W, y = f * R + v // W (top row = y 0):
    frame f                  a frame's vertices fill R rows left to right,
                             then the next frame's start (Houdini's and
                             OpenVAT's wrapped layout); the last row's
                             unused texels are 0
    positions .............. 16-bit RGB PNG; channel c of a texel holds
                             (p_c - bounds_min_c) / (bounds_max_c - bounds_min_c) * 65535
    normals ................ 16-bit RGB PNG, same layout; n_c * 0.5 + 0.5, scaled by 65535

Decode a position as ``bounds_min + texel / 65535 * (bounds_max - bounds_min)``,
sampling with point filtering at texel centres: ``u = (v % W + 0.5) / W``,
``v_tex = (f * R + v // W + 0.5) / H`` with H = F * R (flip for a bottom-left
origin). The JSON gives W (``width``), R (``rows_per_frame``) and H (``height``).
Positions are world space. By default (W = ceil(V / ceil(V / 8192))) a mesh of
up to 8192 vertices is one row per frame, as before wrapping existed.
"""

from __future__ import annotations

import json
import math
import os
import struct
import zlib
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation
from ..skin.deformer import make_deformer
from ..deformed import primitive_name
from ..fsutil import atomic_paths

#: Widest texture the common engines accept.
MAX_WIDTH = defaults.VAT_TEXTURE_LIMIT


@dataclass(frozen=True)
class VatLayout:
    """Where each vertex of each frame sits in the texture (module doc).

    Attributes
    ----------
    vertices, frames : int, V and F
    width : int, W texels
    rows_per_frame : int, R = ceil(V / W)
    """

    vertices: int
    frames: int
    width: int
    rows_per_frame: int

    @property
    def height(self) -> int:
        return self.frames * self.rows_per_frame

    def pack(self, a: np.ndarray) -> np.ndarray:
        """(F, V, C) -> (H, W, C) texels of the same dtype, unused texels 0."""
        f, v, c = a.shape
        pad = self.rows_per_frame * self.width - v
        if pad:
            a = np.concatenate([a, np.zeros((f, pad, c), a.dtype)], 1)
        return a.reshape(self.height, self.width, c)


@dataclass
class VatResult:
    """What :func:`write_vat` wrote: ``files`` (paths) and the ``layout``."""

    files: list
    layout: VatLayout

    def as_dict(self) -> dict:
        lay = self.layout
        return {"files": list(self.files), "frames": lay.frames, "vertices": lay.vertices,
                "width": lay.width, "height": lay.height,
                "rows_per_frame": lay.rows_per_frame}


def vat_layout(vertices: int, frames: int, width: int | None = None) -> VatLayout:
    """The layout for V vertices over F frames: ``width`` texels wide when given
    (1 .. ``defaults.VAT_TEXTURE_LIMIT``), else as few rows per frame as fit
    ``defaults.VAT_MAX_WIDTH``, each as full as can be (the least padding)."""
    if width is None:
        rows = max(1, math.ceil(vertices / defaults.VAT_MAX_WIDTH))
        width = max(1, math.ceil(vertices / rows))
    elif not 1 <= width <= defaults.VAT_TEXTURE_LIMIT:
        raise UsageError(f"--vat-width {width}: must be in 1..{defaults.VAT_TEXTURE_LIMIT}")
    rows = max(1, math.ceil(vertices / width))
    return VatLayout(int(vertices), int(frames), int(width), int(rows))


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
              device: str = "cpu", skinning: str = "lbs",
              width: int | None = None) -> VatResult:
    """Write the VAT files of every primitive the evaluation draws; returns their
    paths and the layout.

    The frames come from the deformer interface (``device`` ``cpu`` or ``gpu``;
    ``skinning`` ``lbs`` or ``dqs``). ``width``: texels per row (``--vat-width``;
    default :func:`vat_layout`'s).
    The texture is encoded whole, so the evaluation should fit in memory (a
    VAT is at most 16384 texels on a side anyway).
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
    lay = vat_layout(v, f, width)
    if lay.height > MAX_WIDTH and warn:
        warn(f"--vat: {f} frames x {lay.rows_per_frame} row(s) make a texture {lay.height} "
             f"texels high; many engines stop at {MAX_WIDTH} (lower --fps, or select a "
             "shorter range with --start/--end)", "vat-height")
    lo, hi = p.reshape(-1, 3).min(0), p.reshape(-1, 3).max(0)
    span = np.where(hi > lo, hi - lo, 1.0)
    q = lay.pack(np.round((p - lo) / span * 65535).clip(0, 65535).astype(np.uint16))
    stem = os.path.splitext(path)[0]
    files = [path, stem + ".json"]
    have_normals = all(n is not None for n in normals)
    meta = {
        "format": "animbake-vat-2", "frames": int(f), "vertices": int(v), "fps": fps,
        "width": lay.width, "height": lay.height, "rows_per_frame": lay.rows_per_frame,
        "times": [float(t) for t in ev.times],
        "bounds_min": [float(x) for x in lo], "bounds_max": [float(x) for x in hi],
        "positions": os.path.basename(path),
        "normals": os.path.basename(stem + "_normals.png") if have_normals else None,
        "layout": "vertex v of frame f is texel x = v % width, y = f * rows_per_frame + "
                  "v // width (y 0 = top row); value = bounds_min + texel/65535 * "
                  "(bounds_max - bounds_min); unused texels 0",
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
            nq = lay.pack(np.round((n * 0.5 + 0.5) * 65535).clip(0, 65535).astype(np.uint16))
            png16(tmps[2], nq)
    return VatResult(files, lay)
