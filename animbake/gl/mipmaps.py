"""Texture mipmaps, built on the CPU where the GL would build them slowly.

``glGenerateMipmap`` on Mesa's llvmpipe draws each level with a blit shader
that it compiles (LLVM) on first use in every process: ~0.15-0.2 s before
the first frame, whatever the texture's size, while the levels themselves
take ~12 ms for a 1024 x 1024 texture. So on a software rasteriser reached
through EGL, :func:`build_mipmaps` averages the levels here (numpy, ~10 ms
for 1024 x 1024) and uploads them with ``glTexImage2D``; elsewhere, on any
failure, and for textures whose sides are not powers of two, it calls the
driver's ``glGenerateMipmap`` as before.

The levels are what the driver makes of an RGBA8 (not sRGB) texture: each
texel the rounded mean of the 2 x 2 texels above it, in the stored
(sRGB-encoded) values (OpenGL 4.6 section 8.14.4, a box filter).
:func:`box_levels` is that rule, rounded to nearest; llvmpipe's blit rounds
up about 40% of texels by one level (fixed-point bilinear weights), so the
two paths' images differ by at most a level or two where a minified texture
shows (tests/render/test_mipmaps.py reads every level back from both).
"""

from __future__ import annotations

import ctypes
import sys

import numpy as np

import moderngl

from .context import is_software

GL_TEXTURE_2D = 0x0DE1
GL_RGBA8 = 0x8058
GL_RGBA = 0x1908
GL_UNSIGNED_BYTE = 0x1401
GL_UNPACK_ALIGNMENT = 0x0CF5
GL_TEXTURE_BASE_LEVEL = 0x813C
GL_TEXTURE_MAX_LEVEL = 0x813D

_GL: object | None = None  # the loaded entry points, False where they cannot be had


def box_levels(px: np.ndarray) -> list[np.ndarray]:
    """Mip levels 1..n of a power-of-two texture, by the 2 x 2 box filter.

    Parameters
    ----------
    px : (H, W, 4) uint8
        Level 0, H and W powers of two.

    Returns
    -------
    list of (H >> k, W >> k, 4) uint8 (each side at least 1), k = 1 .. log2(max(H, W)),
    each texel ``(a + b + c + d + 2) >> 2`` of its 2 x 2 block (a 1-wide side
    averages 2 texels: ``(a + b + 1) >> 1``).
    """
    out = []
    cur = np.asarray(px, np.uint8)
    while max(cur.shape[:2]) > 1:
        h, w = cur.shape[:2]
        s = cur.astype(np.uint16)
        if h > 1:
            s = s[0::2] + s[1::2]
        if w > 1:
            s = s[:, 0::2] + s[:, 1::2]
        n = (2 if h > 1 else 1) * (2 if w > 1 else 1)
        cur = ((s + n // 2) // n).astype(np.uint8)
        out.append(cur)
    return out


def _entry_points():
    """(glTexImage2D, glTexParameteri, glPixelStorei) of the current EGL context, or None."""
    global _GL
    if _GL is None:
        _GL = False
        try:
            egl = ctypes.CDLL("libEGL.so.1")
            egl.eglGetProcAddress.restype = ctypes.c_void_p
            egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
            fns = []
            for name, args in (
                    (b"glTexImage2D", [ctypes.c_uint, ctypes.c_int, ctypes.c_int, ctypes.c_int,
                                       ctypes.c_int, ctypes.c_int, ctypes.c_uint,
                                       ctypes.c_uint, ctypes.c_void_p]),
                    (b"glTexParameteri", [ctypes.c_uint, ctypes.c_uint, ctypes.c_int]),
                    (b"glPixelStorei", [ctypes.c_uint, ctypes.c_int])):
                addr = egl.eglGetProcAddress(name)
                if not addr:
                    return None
                fns.append(ctypes.CFUNCTYPE(None, *args)(addr))
            _GL = tuple(fns)
        except (OSError, AttributeError):
            return None
    return _GL or None


def _power_of_two(n: int) -> bool:
    return n > 0 and n & (n - 1) == 0


def cpu_path(ctx: moderngl.Context, shape: tuple) -> bool:
    """True when :func:`build_mipmaps` averages a texture of ``shape`` (H, W, 4) on
    the CPU: a software rasteriser through EGL (Linux), both sides powers of two."""
    return (sys.platform.startswith("linux") and is_software(str(ctx.info["GL_RENDERER"]))
            and _power_of_two(shape[0]) and _power_of_two(shape[1])
            and _entry_points() is not None)


def build_mipmaps(ctx: moderngl.Context, tex: moderngl.Texture, px: np.ndarray) -> str:
    """Give ``tex`` (made from ``px``, (H, W, 4) uint8, first row first) its mip levels.

    Returns ``"cpu"`` when the levels were averaged here and uploaded, or
    ``"gl"`` when the driver built them (``glGenerateMipmap``).
    """
    if cpu_path(ctx, px.shape):
        ctx.error  # a clean error flag, so the check below sees only these calls
        tex_image, tex_parameter, pixel_store = _entry_points()
        tex.use(0)  # binds it to GL_TEXTURE_2D on unit 0
        pixel_store(GL_UNPACK_ALIGNMENT, 1)
        levels = box_levels(px)
        for k, lv in enumerate(levels, start=1):
            lv = np.ascontiguousarray(lv)
            tex_image(GL_TEXTURE_2D, k, GL_RGBA8, lv.shape[1], lv.shape[0], 0, GL_RGBA,
                      GL_UNSIGNED_BYTE, lv.ctypes.data)
        tex_parameter(GL_TEXTURE_2D, GL_TEXTURE_BASE_LEVEL, 0)
        tex_parameter(GL_TEXTURE_2D, GL_TEXTURE_MAX_LEVEL, len(levels))
        if ctx.error == "GL_NO_ERROR":
            return "cpu"
    tex.build_mipmaps()
    return "gl"
