"""Build the compiled CPU kernels (one C file per package that has one);
everything else about the package is in pyproject.toml.

Each kernel has a numpy oracle that the tests compare it with:

* ``animbake/skin/_lbs.c``: linear blend skinning, and the vertex error
  between two skinnings (key reduction);
* ``animbake/baking/_refine.c``: key selection, LINEAR and the CUBICSPLINE fit
  (bake/keys.py);
* ``animbake/skeleton/_world.c``: local TRS -> world and skinning matrices;
* ``animbake/anim/_interp.c``: keyframe sampling of many channels at once.
"""

from setuptools import Extension, setup

KERNELS = ["animbake/skin/_lbs.c", "animbake/baking/_refine.c",
           "animbake/skeleton/_world.c", "animbake/anim/_interp.c"]

setup(ext_modules=[Extension(
    src[:-2].replace("/", "."), [src],
    # -O3 lets gcc unroll the small fixed-size loops; no -march, so the wheel runs anywhere
    extra_compile_args=["-O3", "-fno-math-errno"], optional=False)
    for src in KERNELS])
