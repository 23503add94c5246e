#!/bin/sh
# Install the system libraries headless OpenGL needs (Mesa EGL + llvmpipe),
# when they are missing and we may install them. Never fails the build by
# itself: the GL tests then say clearly what is missing.
# The compiled kernels (animbake/*/_*.c) are built at install time when a C
# compiler works (without one animbake runs its numpy fallback); install gcc
# where it is missing and we may.
if ! command -v cc >/dev/null 2>&1 && ! command -v gcc >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "installing a C compiler (gcc) for the compiled kernels"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc libc6-dev \
      >/dev/null || echo "warning: could not install gcc; animbake will use its numpy fallback"
  else
    echo "warning: no C compiler; install gcc (else animbake uses its slower numpy fallback)"
  fi
fi
# The tests' checks of portability: tcc (a C compiler without GCC extensions
# builds the kernels' portable path) and glslangValidator (the shaders stay
# within OpenGL 4.1 core, what macOS offers).
if ! command -v tcc >/dev/null 2>&1 || ! command -v glslangValidator >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "installing tcc and glslang-tools for the portability tests"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq tcc glslang-tools \
      >/dev/null || echo "warning: could not install tcc glslang-tools; their tests will fail"
  else
    echo "warning: tcc or glslangValidator missing; install tcc glslang-tools (Debian names)"
  fi
fi
if ldconfig -p 2>/dev/null | grep -q 'libEGL_mesa.so' && \
   ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1; then
  exit 0
fi
PKGS="libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libgl1"
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
  echo "installing Mesa EGL/llvmpipe: $PKGS"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $PKGS >/dev/null \
    || echo "warning: could not install $PKGS; GL tests will fail with a clear error"
else
  echo "warning: Mesa EGL not found; install: $PKGS (Debian/Ubuntu names)"
fi
