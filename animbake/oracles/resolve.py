"""The oracle of ``rendering/_resolve.c``: the box filter of a supersampled render.

Each output pixel is the mean of the f x f pixels under it, taken in linear
light (IEC 61966-2-1 sRGB transfer curves), as an MSAA resolve of an sRGB
framebuffer averages (OpenGL 4.6 core 18.3.1 "Blitting Pixel Rectangles",
sRGB conversion). Integers throughout, so the compiled kernel equals it:

* ``DEC[c]``: 16-bit linear light of sRGB byte ``c``, round(65535 * linear(c / 255));
* ``m = (sum + f*f // 2) // (f*f)`` over the f x f block;
* ``ENC[m]``: round(255 * srgb(m / 65535)); alpha (linear) is averaged the same way.

:func:`box_srgb` has the name and signature of ``_resolve.box_srgb`` and runs
in its place on the numpy backend (:mod:`animbake.backend`).
"""

from __future__ import annotations

import numpy as np


def _srgb_to_linear(c):
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _linear_to_srgb(c):
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


#: (256,) uint32: the 16-bit linear light of each sRGB byte
DEC = np.round(65535.0 * _srgb_to_linear(np.arange(256) / 255.0)).astype(np.uint32)
#: (65536,) uint8: the sRGB byte of each 16-bit linear value
ENC = np.round(255.0 * _linear_to_srgb(np.arange(65536) / 65535.0)).astype(np.uint8)


def box_srgb(src: np.ndarray, dst: np.ndarray, h: int, w: int, f: int) -> None:
    """Write the box filter of ``src`` into ``dst``.

    Parameters
    ----------
    src : (h*f, w*f, 4) uint8, bottom row first (as OpenGL reads back); RGB
        sRGB-encoded, alpha linear
    dst : (h, w, 4) uint8, written top row first
    h, w, f : the output size and the factor per side (1..16)
    """
    if not (1 <= f <= 16 and h >= 1 and w >= 1):
        raise ValueError("box_srgb: factor 1..16, positive size")
    if src.dtype != np.uint8 or dst.dtype != np.uint8:
        raise TypeError("box_srgb: src and dst must be uint8")
    if src.size != h * f * w * f * 4 or dst.size != h * w * 4:
        raise ValueError("box_srgb: src must be (H*f, W*f, 4), dst (H, W, 4)")
    n = f * f
    src = src.reshape(h, f, w, f, 4)
    lin = DEC[src[..., :3]].sum(axis=(1, 3))
    out = np.empty((h, w, 4), np.uint8)
    out[..., :3] = ENC[(lin + n // 2) // n]
    out[..., 3] = (src[..., 3].astype(np.uint32).sum(axis=(1, 3)) + n // 2) // n
    dst.reshape(h, w, 4)[...] = out[::-1]
