"""Every environment variable animbake reads, validated in one place.

The command line checks them all before a command runs (:func:`check`), so
a bad value is a usage error (exit 2) that names the variable and what it
accepts, before any work; each is parsed where it is used by the same
function.

=====================  ===========================================================
``ANIMBAKE_THREADS``   worker threads of the kernels, 1 to 1024 (default: all cores)
``ANIMBAKE_BACKEND``   ``auto`` (default), ``compiled`` or ``numpy`` kernels
``ANIMBAKE_GL_BACKEND`` ``auto`` (default) or the platform's OpenGL backend:
                       ``egl``/``x11`` (Linux), ``cgl`` (macOS), ``wgl`` (Windows)
``ANIMBAKE_DEBUG``     ``1``: a traceback with an internal error; ``0`` or unset: none
=====================  ===========================================================
"""

from __future__ import annotations

import os
import sys

from . import backend, parallel
from .errors import UsageError
from .platforms import choose_backend

#: the debug switch
DEBUG = "ANIMBAKE_DEBUG"

#: every variable read, with what it accepts (docs/install.md lists them too)
VARIABLES = {
    parallel.ENV: "a whole number of threads from 1 to 1024",
    backend.ENV: "auto, compiled or numpy",
    "ANIMBAKE_GL_BACKEND": "auto, or egl or x11 (Linux), cgl (macOS), wgl (Windows)",
    DEBUG: "0 or 1",
}


def parse_debug(value: str | None) -> bool:
    """Whether ``ANIMBAKE_DEBUG=value`` asks for tracebacks.

    Raises
    ------
    UsageError
        Unless the value is ``0``, ``1`` or empty.
    """
    if value is None or value == "" or value == "0":
        return False
    if value == "1":
        return True
    raise UsageError(f"{DEBUG}={value!r}: must be 0 or 1")


def debug() -> bool:
    """``ANIMBAKE_DEBUG=1``; never raises (it is read while reporting a bug)."""
    return os.environ.get(DEBUG) == "1"


def check(env=None, platform: str | None = None) -> None:
    """Validate every variable of :data:`VARIABLES` in ``env`` (default:
    ``os.environ``) for ``platform`` (default: ``sys.platform``).

    Raises
    ------
    UsageError
        For the first bad value, naming the variable and what it accepts.
    """
    env = os.environ if env is None else env
    parallel.parse_threads(env.get(parallel.ENV))
    backend.parse(env.get(backend.ENV))
    choose_backend(sys.platform if platform is None else platform, env)
    parse_debug(env.get(DEBUG))
