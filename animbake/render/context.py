"""The one OpenGL context factory.

moderngl's standalone context on the EGL backend: Mesa's llvmpipe where
there is no GPU, the vendor's driver where there is one -- the same code.
"""

from __future__ import annotations

import os

import moderngl

from ..errors import GLUnavailableError

#: Minimum OpenGL version (3.3 core: integer attributes, texelFetch, transform feedback).
REQUIRE = 330

_CTX: moderngl.Context | None = None
_ERR: str | None = None

HOW_TO_GET_GL = (
    "install Mesa's EGL and DRI drivers (Debian/Ubuntu: apt-get install libegl1 "
    "libegl-mesa0 libgl1-mesa-dri libgbm1) or a GPU driver with EGL")


def get_context() -> moderngl.Context:
    """The process-wide headless context (created on first use).

    Raises
    ------
    GLUnavailableError
        When no OpenGL 3.3+ context can be made; the message says what is
        missing and how to get it.
    """
    global _CTX, _ERR
    if _CTX is not None:
        return _CTX
    if _ERR is not None:
        raise GLUnavailableError(_ERR)
    backend = os.environ.get("ANIMBAKE_GL_BACKEND", "egl")
    try:
        _CTX = moderngl.create_standalone_context(backend=backend, require=REQUIRE)
    except Exception as e:  # moderngl/glcontext raise several types; all mean "no GL"
        _ERR = (f"no OpenGL {REQUIRE // 100}.{REQUIRE % 100 // 10}+ context via {backend} "
                f"({str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__}); "
                f"{HOW_TO_GET_GL}")
        raise GLUnavailableError(_ERR) from None
    # Mesa reports GL_INVALID_FRAMEBUFFER_OPERATION for draws (transform
    # feedback included) with no framebuffer bound; keep a 1x1 one bound.
    _CTX.extra = {"fbo": _CTX.simple_framebuffer((1, 1))}
    _CTX.extra["fbo"].use()
    return _CTX


def gl_available() -> bool:
    try:
        get_context()
        return True
    except GLUnavailableError:
        return False


def resolve_device(choice: str) -> str:
    """``auto`` -> ``gpu`` when an OpenGL context can be made, else ``cpu``.

    ``gpu`` raises :class:`GLUnavailableError` now, before any work, when
    there is no context.
    """
    if choice == "auto":
        return "gpu" if gl_available() else "cpu"
    if choice == "gpu":
        get_context()
    return choice


def gl_info() -> dict:
    """Renderer and version of the context in use, or the reason there is none."""
    try:
        ctx = get_context()
    except GLUnavailableError as e:
        return {"available": False, "error": str(e)}
    return {"available": True, "renderer": ctx.info["GL_RENDERER"],
            "version": ctx.info["GL_VERSION"], "vendor": ctx.info["GL_VENDOR"],
            "max_texture_size": int(ctx.info["GL_MAX_TEXTURE_SIZE"]),
            "max_samples": int(ctx.info.get("GL_MAX_SAMPLES", 1))}


def check_error(ctx: moderngl.Context, where: str) -> None:
    """Raise if the GL error flag is set (a bug in animbake, not bad input)."""
    err = ctx.error
    if err != "GL_NO_ERROR":
        raise RuntimeError(f"OpenGL error {err} after {where}")
