"""Which OpenGL context backend to ask for, per platform (no moderngl here:
the command line validates ``ANIMBAKE_GL_BACKEND`` before any work, cheaply).

* Linux (and other Unix): EGL, headless (Mesa's llvmpipe without a GPU, the
  vendor's driver with one); ``x11`` (GLX on a display) on request.
* macOS: CGL, the system's standalone context (OpenGL 4.1 core).
* Windows: WGL, the system's standalone context (the GPU vendor's driver).

glcontext (moderngl's loader) names EGL by name and takes its platform's
default standalone context (GLX, CGL, WGL) when no backend is given.
"""

from __future__ import annotations

from typing import Mapping

from .errors import UsageError

#: the environment variable that overrides the choice
ENV = "ANIMBAKE_GL_BACKEND"

#: platform family -> the backends it has, the default first
BACKENDS = {"linux": ("egl", "x11"), "darwin": ("cgl",), "win32": ("wgl",)}

#: platform family -> what to install when no context can be made
HOW_TO_GET_GL = {
    "linux": ("install Mesa's EGL and DRI drivers (Debian/Ubuntu: apt-get install libegl1 "
              "libegl-mesa0 libgl1-mesa-dri libgbm1; Fedora: dnf install mesa-libEGL "
              "mesa-dri-drivers) or a GPU driver with EGL"),
    "darwin": ("macOS provides OpenGL 4.1 through CGL on every Mac with a graphics device; "
               "a virtual machine or runner without one has no OpenGL: run on a Mac with "
               "graphics (the CPU deformer, --device cpu, needs none)"),
    "win32": ("install the GPU vendor's driver (Windows' own Basic Display Adapter offers "
              "OpenGL 1.1 only), or Mesa's software OpenGL (opengl32.dll of the "
              "mesa-dist-win builds, placed next to python.exe)"),
}

_NAMES = {"linux": "Linux", "darwin": "macOS", "win32": "Windows"}


def family(platform: str) -> str:
    """``linux``, ``darwin`` or ``win32`` for a ``sys.platform`` value (other
    Unix systems count as ``linux``: EGL or GLX, as glcontext does)."""
    if platform == "darwin":
        return "darwin"
    if platform in ("win32", "cygwin", "msys"):
        return "win32"
    return "linux"


def choose_backend(platform: str, env: Mapping[str, str]) -> tuple[str, dict]:
    """The context backend for ``platform`` (``sys.platform``) and ``env``
    (``os.environ``): its name and the keyword arguments of
    ``moderngl.create_standalone_context``.

    ``ANIMBAKE_GL_BACKEND`` unset, empty or ``auto``: the platform's default
    (``egl`` on Linux, ``cgl`` on macOS, ``wgl`` on Windows).

    Raises
    ------
    UsageError
        When ``ANIMBAKE_GL_BACKEND`` names a backend the platform lacks.
    """
    fam = family(platform)
    have = BACKENDS[fam]
    value = env.get(ENV, "")
    if value in ("", "auto"):
        name = have[0]
    elif value in have:
        name = value
    else:
        raise UsageError(f"{ENV}={value!r}: must be auto or {' or '.join(have)} on "
                         f"{_NAMES[fam]}")
    # glcontext knows EGL by name; GLX, CGL and WGL are its platform default
    return name, ({"backend": "egl"} if name == "egl" else {})


def how_to_get_gl(platform: str, backend: str) -> str:
    """What to install (or do) when no context can be made with ``backend``."""
    if backend == "x11":
        return ("x11 needs a display (DISPLAY) and libGL; unset " + ENV +
                " for headless EGL")
    return HOW_TO_GET_GL[family(platform)]
