"""The one OpenGL context factory.

The platform's standalone context (:mod:`animbake.platforms`): EGL on
Linux, headless (Mesa's llvmpipe where there is no GPU, the vendor's driver
where there is one -- the same code); CGL on macOS; WGL on Windows.
``ANIMBAKE_GL_BACKEND`` overrides the choice (validated there).
"""

from __future__ import annotations

import os
import sys

import moderngl

from ..errors import GLUnavailableError
from ..platforms import choose_backend, how_to_get_gl

#: Minimum OpenGL version (3.3 core: integer attributes, texelFetch, transform feedback).
REQUIRE = 330

_CTX: moderngl.Context | None = None
_ERR: str | None = None


def get_context() -> moderngl.Context:
    """The process-wide headless context (created on first use).

    Raises
    ------
    GLUnavailableError
        When no OpenGL 3.3+ context can be made; the message says what is
        missing and how to get it on this platform.
    UsageError
        When ``ANIMBAKE_GL_BACKEND`` is not a backend of this platform.
    """
    global _CTX, _ERR
    if _CTX is not None:
        return _CTX
    if _ERR is not None:
        raise GLUnavailableError(_ERR)
    name, kwargs = choose_backend(sys.platform, os.environ)
    try:
        _CTX = moderngl.create_standalone_context(require=REQUIRE, **kwargs)
    except Exception as e:  # moderngl/glcontext raise several types; all mean "no GL"
        _ERR = (f"no OpenGL {REQUIRE // 100}.{REQUIRE % 100 // 10}+ context via {name} "
                f"({str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__}); "
                f"{how_to_get_gl(sys.platform, name)}")
        raise GLUnavailableError(_ERR) from None
    # Mesa reports GL_INVALID_FRAMEBUFFER_OPERATION for draws (transform
    # feedback included) with no framebuffer bound; keep a 1x1 one bound.
    _CTX.extra = {"fbo": _CTX.simple_framebuffer((1, 1))}
    _CTX.extra["fbo"].use()
    return _CTX


#: GL_RENDERER substrings of software rasterisers (Mesa llvmpipe, softpipe,
#: swrast; Microsoft's WARP-based GDI). On these the GPU vertex-cache path is
#: slower than the compiled CPU deformer (README, "Devices").
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer", "gdi generic")


def is_software(renderer: str) -> bool:
    """True when ``GL_RENDERER`` names a software rasteriser."""
    r = renderer.lower()
    return any(s in r for s in SOFTWARE_RENDERERS)


def gpu_device_nodes() -> list[str] | None:
    """GPU device nodes of this machine (Linux: /dev/dri/renderD*, /dev/nvidia*,
    WSL's /dev/dxg); None where that cannot be told (other systems)."""
    import glob
    import sys
    if not sys.platform.startswith("linux"):
        return None
    return sorted(glob.glob("/dev/dri/renderD*") + glob.glob("/dev/nvidia[0-9]*") +
                  glob.glob("/dev/dxg"))


def choose_device(choice: str, probe: bool = False) -> tuple[str, str]:
    """The deformation device for ``--device`` and why.

    ``auto``: ``gpu`` on a hardware OpenGL renderer, ``cpu`` on a software
    one (llvmpipe, softpipe, swrast) or when no context can be made. On
    Linux with no GPU device node at all the answer is ``cpu`` without
    creating a context (that costs ~0.3 s and 65 MB with llvmpipe), unless
    ``probe``. ``gpu`` raises :class:`GLUnavailableError` now, before any
    work, when there is no context. Returns (device, reason).
    """
    if choice == "cpu":
        return "cpu", "--device cpu"
    if choice == "gpu":
        ctx = get_context()
        return "gpu", f"--device gpu ({ctx.info['GL_RENDERER']})"
    if choice != "auto":
        from ..errors import UsageError
        raise UsageError(f"--device {choice}: choose auto, gpu or cpu")
    if not probe and _CTX is None and gpu_device_nodes() == []:
        return "cpu", ("auto: no GPU device (/dev/dri/renderD*, /dev/nvidia*), so OpenGL "
                       "would be a software renderer; the compiled CPU deformer is faster")
    try:
        ctx = get_context()
    except GLUnavailableError:
        return "cpu", "auto: no OpenGL context"
    r = str(ctx.info["GL_RENDERER"])
    if is_software(r):
        return "cpu", f"auto: {r} is a software renderer, the compiled CPU deformer is faster"
    return "gpu", f"auto: hardware renderer {r}"


def gl_info() -> dict:
    """Renderer and version of the context in use, or the reason there is none."""
    try:
        ctx = get_context()
    except GLUnavailableError as e:
        return {"available": False, "error": str(e)}
    return {"available": True, "renderer": ctx.info["GL_RENDERER"],
            "version": ctx.info["GL_VERSION"], "vendor": ctx.info["GL_VENDOR"],
            "max_texture_size": int(ctx.info["GL_MAX_TEXTURE_SIZE"]),
            "max_samples": int(ctx.info.get("GL_MAX_SAMPLES", 1)),
            "software": is_software(str(ctx.info["GL_RENDERER"]))}


def check_error(ctx: moderngl.Context, where: str) -> None:
    """Raise if the GL error flag is set: :class:`MemoryError` for
    GL_OUT_OF_MEMORY (the driver could not allocate: the command line says
    "out of memory", naming ``ulimit -v`` when it is set), else a bug in
    animbake, not bad input."""
    err = ctx.error
    if err == "GL_OUT_OF_MEMORY":
        raise MemoryError(f"OpenGL: GL_OUT_OF_MEMORY after {where}")
    if err != "GL_NO_ERROR":
        raise RuntimeError(f"OpenGL error {err} after {where}")
