"""Build the compiled CPU kernels (one C file per package that has one);
everything else about the package is in pyproject.toml.

Each kernel has a numpy oracle in ``animbake/oracles/`` that the tests
compare it with, and that runs in its place when it is not built:

* ``animbake/skin/_lbs.c``: linear blend skinning, and the vertex error
  between two skinnings (key reduction);
* ``animbake/baking/_refine.c``: key selection, LINEAR and the CUBICSPLINE fit
  (bake/keys.py);
* ``animbake/skeleton/_world.c``: local TRS -> world and skinning matrices;
* ``animbake/anim/_interp.c``: keyframe sampling of many channels at once;
* ``animbake/rendering/_resolve.c``: the box filter of a supersampled render.

The extensions are optional: where no C compiler works (``CC=/nonexistent/cc``,
a machine without one), the build says so and installs the pure-Python
package, which uses the numpy oracles (animbake/backend.py). They use only
the limited API of Python 3.11 (``Py_LIMITED_API``), so one ``cp311-abi3``
wheel serves every Python from 3.11 on. ``CFLAGS=-DANIMBAKE_PORTABLE``
builds the plain C99 path that compilers without GCC/Clang vector
extensions (MSVC) get anyway; its results are bit-equal.
``ANIMBAKE_REQUIRE_KERNELS=1`` makes a kernel that fails to build an error
instead (wheel builds: a wheel must not ship without its kernels).
"""

import os

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

KERNELS = ["animbake/skin/_lbs.c", "animbake/baking/_refine.c",
           "animbake/skeleton/_world.c", "animbake/anim/_interp.c",
           "animbake/rendering/_resolve.c"]

#: the limited API version the C uses (3.11: Py_buffer and the buffer protocol)
LIMITED_API = "0x030B0000"

_REQUIRE = os.environ.get("ANIMBAKE_REQUIRE_KERNELS", "")
if _REQUIRE not in ("", "0", "1"):
    raise SystemExit(f"error: ANIMBAKE_REQUIRE_KERNELS={_REQUIRE!r}: must be 0 or 1")


class OptionalBuildExt(build_ext):
    """Build each kernel if a compiler works; otherwise warn and go on (the
    numpy oracles run instead). Compiler flags per compiler family."""

    def build_extensions(self):
        msvc = self.compiler.compiler_type == "msvc"
        for ext in self.extensions:
            # -O3 lets gcc unroll the small fixed-size loops; no -march, so the
            # wheel runs anywhere. MSVC: /O2, and /fp:precise (its default) keeps
            # every + and * separate, as numpy evaluates them.
            ext.extra_compile_args = ["/O2", "/fp:precise"] if msvc else \
                ["-O3", "-fno-math-errno"]
        super().build_extensions()

    def run(self):
        try:
            super().run()
        except Exception as e:  # no compiler at all: setuptools fails before any extension
            self._skip(f"{type(e).__name__}: {e}")

    def build_extension(self, ext):
        try:
            super().build_extension(ext)
        except Exception as e:  # a compiler that is missing or fails: the oracle runs
            self._skip(f"{ext.name}: {type(e).__name__}: {e}")

    def _skip(self, why: str) -> None:
        if _REQUIRE == "1":
            raise SystemExit(f"error: ANIMBAKE_REQUIRE_KERNELS=1 and the compiled kernels did "
                             f"not build ({why})")
        self.warn(f"could not build the compiled kernels ({why}); animbake installs without "
                  "them and uses its numpy fallback (same results, slower)")


setup(
    ext_modules=[Extension(
        src[:-2].replace("/", "."), [src], optional=True, py_limited_api=True,
        define_macros=[("Py_LIMITED_API", LIMITED_API)])
        for src in KERNELS],
    cmdclass={"build_ext": OptionalBuildExt},
    # one wheel for CPython 3.11 and later: animbake-VERSION-cp311-abi3-PLATFORM.whl
    options={"bdist_wheel": {"py_limited_api": "cp311"}},
)
