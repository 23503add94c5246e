"""Build the compiled CPU skinning kernel (animbake/skin/_lbs.c); everything
else about the package is in pyproject.toml."""

from setuptools import Extension, setup

setup(ext_modules=[Extension(
    "animbake.skin._lbs", ["animbake/skin/_lbs.c"],
    # -O3 lets gcc unroll the 12-wide blend; no -march, so the wheel runs anywhere
    extra_compile_args=["-O3", "-fno-math-errno"], optional=False)])
