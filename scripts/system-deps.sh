#!/bin/sh
# Install the system libraries headless OpenGL needs (Mesa EGL + llvmpipe),
# when they are missing and we may install them. Never fails the build by
# itself: the GL tests then say clearly what is missing.
# The compiled skinning kernel (animbake/skin/_lbs.c) needs a C compiler at
# install time; install gcc where it is missing and we may.
if ! command -v cc >/dev/null 2>&1 && ! command -v gcc >/dev/null 2>&1; then
  if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; then
    echo "installing a C compiler (gcc) for the skinning kernel"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq gcc libc6-dev \
      >/dev/null || echo "warning: could not install gcc; pip install will fail to build _lbs"
  else
    echo "warning: no C compiler; install gcc (the skinning kernel is built at install)"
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
