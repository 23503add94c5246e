"""Anti-aliased render targets: what the scene is drawn into, and how a frame comes back.

Each target gives a framebuffer to draw the scene into (:attr:`fbo`, at
:attr:`viewport`) and :meth:`finish`, which filters it to the image size
and returns it as (H, W, 4) uint8 RGBA, top row first. Colours are linear
light in sRGB-encoded buffers, so every filter averages linear light, as an
MSAA resolve of an sRGB buffer does.

- :class:`MsaaTarget`: a multisampled buffer resolved by the driver's blit
  (``glBlitFramebuffer``): the path for a GPU.
- :class:`SupersampleTarget`: a single-sampled buffer ``factor`` times the
  image size on each side, read back whole and box-filtered on the CPU by
  the compiled kernel ``_resolve.c`` (:func:`animbake.oracles.resolve.box_srgb`
  is its numpy oracle): the path for a software rasteriser. On llvmpipe any
  full-screen pass -- the driver's MSAA resolve, a shader resolve, a
  box-filter shader -- costs ~9 ms of CPU per 512x512 frame; reading the 2x2
  supersampled buffer back and filtering it costs ~2 ms (docs/render.md).
- :class:`PlainTarget`: no anti-aliasing (``--samples 0``).
"""

from __future__ import annotations

import numpy as np

import moderngl

from .. import backend
from ..errors import AnimbakeError
from ..gl.context import is_software
from ..oracles import resolve as oracle

GL_SRGB8_ALPHA8 = 0x8C43
GL_FRAMEBUFFER_SRGB = 0x8DB9

#: ``RenderOptions.antialias`` choices; ``auto`` picks by the GL renderer:
#: ``supersample`` on a software rasteriser (llvmpipe, softpipe, swrast), else ``msaa``.
METHODS = ("auto", "msaa", "supersample")


def _framebuffer_error(ctx, size, what, e):
    ctx.error  # clear the flag
    return AnimbakeError(f"--size {size[0]}x{size[1]} {what}: the OpenGL driver cannot make "
                         f"this framebuffer ({e}); use a smaller --size or --samples")


class _Target:
    """A colour texture + depth renderbuffer of ``size`` at ``samples``, drawn into."""

    #: samples per pixel (what the report calls the MSAA samples)
    samples = 0
    #: scale of the drawing buffer over the image, per side
    factor = 1
    method = "none"

    def __init__(self, ctx: moderngl.Context, size: tuple[int, int], samples: int = 0,
                 what: str = "--samples 0"):
        self.ctx, self.size = ctx, size
        self._own: list = []
        try:
            # (moderngl ignores internal_format for renderbuffers: use textures)
            self.color = ctx.texture(size, 4, samples=samples, internal_format=GL_SRGB8_ALPHA8)
            self._own.append(self.color)
            self.depth = ctx.depth_renderbuffer(size, samples=samples)
            self._own.append(self.depth)
            self.fbo = ctx.framebuffer(color_attachments=[self.color],
                                       depth_attachment=self.depth)
            self._own.append(self.fbo)
        except moderngl.Error as e:  # limits were checked: the driver ran out of memory
            self.release()
            raise _framebuffer_error(ctx, size, what, e) from None
        self.viewport = (0, 0, *size)

    def finish(self) -> np.ndarray:
        """The frame as (H, W, 4) uint8 RGBA, top row first (a new array)."""
        self.ctx.disable_direct(GL_FRAMEBUFFER_SRGB)
        data = self.fbo.read(components=4, alignment=1)
        h, w = self.size[1], self.size[0]
        return np.frombuffer(data, np.uint8).reshape(h, w, 4)[::-1].copy()

    def release(self) -> None:
        for x in reversed(self._own):
            x.release()
        self._own = []


class PlainTarget(_Target):
    """No anti-aliasing: the scene is drawn straight into the image."""


class MsaaTarget(_Target):
    """A ``samples``-times multisampled buffer, resolved by the driver's blit."""

    method = "msaa"

    def __init__(self, ctx, size, samples: int):
        super().__init__(ctx, size, samples, f"--samples {samples}")
        self.samples = samples
        try:
            self.image = ctx.texture(size, 4, internal_format=GL_SRGB8_ALPHA8)
            self._own.append(self.image)
            self.image_fbo = ctx.framebuffer(color_attachments=[self.image])
            self._own.append(self.image_fbo)
        except moderngl.Error as e:
            self.release()
            raise _framebuffer_error(ctx, size, f"--samples {samples}", e) from None

    def finish(self) -> np.ndarray:
        # the resolve averages linear light (GL_FRAMEBUFFER_SRGB is still on)
        self.ctx.copy_framebuffer(self.image_fbo, self.fbo)
        self.ctx.disable_direct(GL_FRAMEBUFFER_SRGB)
        data = self.image_fbo.read(components=4, alignment=1)
        h, w = self.size[1], self.size[0]
        return np.frombuffer(data, np.uint8).reshape(h, w, 4)[::-1].copy()


class SupersampleTarget(_Target):
    """A ``factor`` x ``factor`` larger single-sampled buffer, box-filtered on the CPU."""

    method = "supersample"

    def __init__(self, ctx, size, factor: int):
        big = (size[0] * factor, size[1] * factor)
        super().__init__(ctx, big, 0, f"--samples {factor * factor} (drawn at "
                                      f"{big[0]}x{big[1]})")
        self.image_size, self.factor, self.samples = size, factor, factor * factor
        self._big = np.empty((big[1], big[0], 4), np.uint8)

    def finish(self) -> np.ndarray:
        self.ctx.disable_direct(GL_FRAMEBUFFER_SRGB)
        self.fbo.read_into(self._big, components=4, alignment=1)
        w, h = self.image_size
        out = np.empty((h, w, 4), np.uint8)
        box_srgb(self._big, out, h, w, self.factor)
        return out


def make_target(ctx: moderngl.Context, opts, samples: int) -> _Target:
    """The render target for ``opts`` (width, height, antialias) at ``samples`` per pixel.

    ``supersample`` draws at ``round(sqrt(samples))`` times the size per side
    (4 samples: 2 x 2); ``auto`` takes MSAA where that larger buffer would not
    fit the GL's limits.
    """
    size = (opts.width, opts.height)
    if samples <= 1:
        return PlainTarget(ctx, size)
    method = opts.antialias
    factor = max(2, round(samples ** 0.5))
    if method == "auto":
        side = min(int(ctx.info["GL_MAX_TEXTURE_SIZE"]),
                   *(int(v) for v in ctx.info.get("GL_MAX_VIEWPORT_DIMS", (16384, 16384))))
        fits = max(size) * factor <= side
        method = "supersample" if fits and is_software(str(ctx.info["GL_RENDERER"])) else "msaa"
    if method == "msaa":
        return MsaaTarget(ctx, size, samples)
    return SupersampleTarget(ctx, size, factor)


def box_srgb(src: np.ndarray, dst: np.ndarray, h: int, w: int, factor: int) -> None:
    """Box-filter ``src`` (H*f, W*f, 4) uint8, bottom row first, into ``dst`` (H, W, 4)
    uint8, top row first, in linear light: ``_resolve.c``, or its numpy oracle."""
    k = backend.kernel("resolve")
    (oracle.box_srgb if k is None else k.box_srgb)(src, dst, int(h), int(w), int(factor))
