#!/bin/sh
# make wheel: build the sdist and the Linux wheel out of tree, repair the wheel
# to a manylinux tag (auditwheel), install it into a fresh venv outside the
# checkout and run the test suite against the installed package.
#
#   sh scripts/wheel.sh PYTHON [OUTDIR]     (the Makefile passes .venv/bin/python)
#
# Nothing is written into the checkout: the tree (tracked and untracked files
# git does not ignore) is copied to a temporary folder and built there, with
# the build tools of PYTHON's environment (no download: --no-isolation). The
# sdist, the repaired wheel and the test log go to OUTDIR (default:
# $TMPDIR/animbake-dist). The tests run from a copy of tests/, samples/,
# examples/ and the Khronos validator, in a folder with no animbake/ source, and
# the run checks that `import animbake` comes from the venv.
#   WHEEL_TESTS   the test paths to run (default: tests, the whole suite)
#   WHEEL_PYTEST  extra pytest arguments (e.g. -x)
set -eu
PY=${1:?usage: wheel.sh PYTHON [OUTDIR]}
ROOT=$(cd "$(dirname "$0")/.." && pwd)
OUT=${2:-${TMPDIR:-/tmp}/animbake-dist}
WORK=$(mktemp -d "${TMPDIR:-/tmp}/animbake-wheel.XXXXXX")
trap 'rm -rf "$WORK"' EXIT INT TERM
PY=$(cd "$(dirname "$PY")" && pwd)/$(basename "$PY")
PATH="$(dirname "$PY"):$PATH"  # patchelf, for auditwheel
export PATH
before=$(cd "$ROOT" && git status --porcelain --ignored=matching | sort)
[ -n "$before" ] || before=""

echo "== copying the tree to $WORK/src"
mkdir -p "$WORK/src" "$OUT"
(cd "$ROOT" && git ls-files -co --exclude-standard -z | tar -cf - --null -T -) | tar -xf - -C "$WORK/src"

echo "== sdist, then the wheel from the sdist"
rm -f "$OUT"/animbake-*.tar.gz "$OUT"/animbake-*.whl
(cd "$WORK/src" && ANIMBAKE_REQUIRE_KERNELS=1 "$PY" -m build --no-isolation --outdir "$WORK/dist" .) > "$WORK/build.log" 2>&1 \
  || { tail -40 "$WORK/build.log"; exit 1; }
SDIST=$(ls "$WORK"/dist/animbake-*.tar.gz)
WHEEL=$(ls "$WORK"/dist/animbake-*.whl)
cp "$SDIST" "$OUT/"

echo "== auditwheel: $(basename "$WHEEL")"
"$PY" -m auditwheel show "$WHEEL" | tr '\n' ' ' | sed 's/  */ /g'; echo
"$PY" -m auditwheel repair -w "$OUT" "$WHEEL" > "$WORK/repair.log" 2>&1 \
  || { cat "$WORK/repair.log"; exit 1; }
REPAIRED=$(ls "$OUT"/animbake-*manylinux*.whl)
echo "   -> $(basename "$REPAIRED")"

echo "== fresh venv $WORK/venv, installing the repaired wheel with its test extra"
"$PY" -m venv "$WORK/venv"
"$WORK/venv/bin/python" -m pip install -q --upgrade pip > /dev/null 2>&1 || true
if ! "$WORK/venv/bin/python" -m pip install -q "$REPAIRED[test]" > "$WORK/pip.log" 2>&1; then
  grep -v "^WARNING: Location" "$WORK/pip.log" | tail -30; exit 1
fi

echo "== the suite against the installed package"
# from the same snapshot the wheel was built from; the README and docs are read
# by the tests of their usage lines; the validator's npm install is the checkout's
T="$WORK/tests"
mkdir -p "$T/tools"
for d in tests samples examples docs README.md; do
  [ -e "$WORK/src/$d" ] && cp -a "$WORK/src/$d" "$T/"
done
# the pinned npm tools the tests use (the validator, the three.js and reduction peers): the
# checkout's installs, linked
for tool in validator three-peer reduce-peers; do
  [ -d "$WORK/src/tools/$tool" ] || continue
  cp -a "$WORK/src/tools/$tool" "$T/tools/"
  if [ -d "$ROOT/tools/$tool/node_modules" ] && [ ! -e "$T/tools/$tool/node_modules" ]; then
    ln -s "$(cd "$ROOT/tools/$tool/node_modules" && pwd -P)" "$T/tools/$tool/node_modules"
  fi
done
# the pytest settings only: no [project] table, so nothing here looks like the source
"$PY" - "$WORK/src/pyproject.toml" "$T/pyproject.toml" <<'EOF'
import sys
text = open(sys.argv[1]).read()
start = text.index("[tool.pytest.ini_options]")
end = text.find("\n[", start + 1)
open(sys.argv[2], "w").write(text[start:] if end < 0 else text[start:end + 1])
EOF
cd "$T"
"$WORK/venv/bin/python" -c "
import sys, animbake, animbake.backend as b
assert animbake.__file__.startswith(sys.prefix), animbake.__file__
assert b.in_use() == 'compiled', b.kernels()
print('   animbake', animbake.__version__, 'from', animbake.__file__, '(kernels:', b.in_use() + ')')"
# the portable-C and sdist-install tests build from the C sources, which a wheel does not carry
set +e
"$WORK/venv/bin/python" -m pytest -q -p no:cacheprovider \
  --ignore=tests/test_portable.py --ignore=tests/install/test_packaging.py \
  ${WHEEL_PYTEST:-} ${WHEEL_TESTS:-tests} > "$OUT/wheel-tests.log" 2>&1
rc=$?
set -e
tail -25 "$OUT/wheel-tests.log"
(cd "$ROOT" && git status --porcelain --ignored=matching | sort) > "$WORK/after"
echo "$before" > "$WORK/before"
if ! cmp -s "$WORK/before" "$WORK/after"; then
  echo "error: the build changed the checkout:"; diff "$WORK/before" "$WORK/after" || true
  exit 1
fi
echo "== checkout untouched; $OUT: $(cd "$OUT" && ls | tr '\n' ' ')"
exit "$rc"
