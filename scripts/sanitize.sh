#!/bin/sh
# The compiled kernels (setup.py's KERNELS) built with AddressSanitizer and
# UndefinedBehaviorSanitizer in a scratch copy of this checkout, and the tests
# that drive them run against that build: `make sanitize`. Any out-of-bounds
# access, use after free or undefined operation stops the run with a report.
# The peak-memory tests are left out: the sanitizers' shadow memory is not ours.
set -eu
here=$(cd "$(dirname "$0")/.." && pwd)
py="$here/.venv/bin/python"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
git -C "$here" archive HEAD | tar -x -C "$tmp"
cd "$tmp"
# the kernels must build (the build is optional otherwise) and the tests must
# run on them, not on the numpy fallback
ANIMBAKE_REQUIRE_KERNELS=1 CFLAGS="-fsanitize=address,undefined -fno-omit-frame-pointer -O1" \
LDFLAGS="-fsanitize=address,undefined" "$py" setup.py build_ext --inplace -q
[ -d "$here/tools/validator/node_modules" ] && ln -s "$here/tools/validator/node_modules" tools/validator/
libs="$(gcc -print-file-name=libasan.so) $(gcc -print-file-name=libubsan.so)"
ANIMBAKE_BACKEND=compiled ASAN_OPTIONS=detect_leaks=0:halt_on_error=1 UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
LD_PRELOAD="$libs" PYTHONPATH="$tmp" "$py" -m pytest -q -p no:cacheprovider -x \
    -k "not memory and not rss" \
    tests/anim tests/skeleton tests/skin tests/bake tests/test_samples.py tests/test_fuzz.py
