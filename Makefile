# animbake: `make demo` (set up + run on a sample), `make test`, `make bench`, `make wheel`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUTDIR ?= out
# where `make wheel` leaves the sdist, the repaired wheel and the test log (outside the tree)
WHEEL_OUT ?= $(or $(TMPDIR),/tmp)/animbake-dist

.PHONY: setup system-deps validator three-peer reduce-peers f3d-peer demo test bench clean device-prep sanitize wheel

setup: $(STAMP) validator

# npm_ci(FOLDER, PACKAGE, WHAT IS SKIPPED): install tools/FOLDER from its pinned
# package-lock.json with `npm ci` unless node_modules/PACKAGE is there already;
# without Node.js (or when the install fails) say what is skipped instead.
define npm_ci
	@if command -v npm >/dev/null 2>&1; then \
	  [ -d tools/$(1)/node_modules/$(2) ] || \
	  npm ci --prefix tools/$(1) --no-audit --no-fund --silent || \
	  echo "warning: could not install $(2); $(3)"; \
	else echo "note: Node.js not found; $(3)"; fi
endef

# The Khronos glTF-Validator (npm, pinned in tools/validator/package-lock.json),
# installed when Node.js is present; the test that uses it says so when it is not.
validator:
	$(call npm_ci,validator,gltf-validator,the glTF-Validator test will be skipped)

# three.js and @needle-tools/three-animation-pointer (npm, pinned in
# tools/three-peer/package-lock.json): the vertex-cache benchmark's peer and the
# KHR_animation_pointer test's second evaluator;
# skipped with a note when Node.js is absent.
three-peer:
	$(call npm_ci,three-peer,@needle-tools/three-animation-pointer,the benchmark skips the three.js peer and the pointer test its three.js evaluator)

# Mesa's EGL + llvmpipe give headless OpenGL on machines without a GPU.
system-deps:
	@sh scripts/system-deps.sh

$(STAMP): pyproject.toml setup.py $(wildcard animbake/*/*.c)
	@$(MAKE) --no-print-directory system-deps
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,tools]'
	@touch $(STAMP)

demo: setup
	$(VENV)/bin/animbake info samples/Fox.glb
	$(VENV)/bin/animbake render samples/Fox.glb --animation Run --fps 24 --grid -o $(OUTDIR)/fox_run.gif --contact-sheet $(OUTDIR)/fox_run_sheet.png
	$(VENV)/bin/animbake bake samples/CesiumMan.glb --animation all --fps 30 --vertices $(OUTDIR)/CesiumMan_vertices.npz

# the peers some tests compare with (three.js and its pointer plugin; gltf-transform and
# gltfpack make the compressed inputs the decoders are tested on)
test: setup three-peer reduce-peers
	$(PY) -m pytest -q

# The sdist and the Linux wheel, built out of tree and repaired to a manylinux
# tag (auditwheel), installed into a fresh venv and tested there, from a copy
# of tests/ and samples/ (scripts/wheel.sh; WHEEL_TESTS picks a subset).
wheel: setup three-peer reduce-peers
	sh scripts/wheel.sh $(PY) $(WHEEL_OUT)

bench: setup three-peer reduce-peers f3d-peer
	$(PY) benchmarks/run.py

# f3d 4.0 (PyPI, pinned in tools/f3d-peer/requirements.txt), the render benchmark's peer, in
# its own venv since it bundles its own VTK; the benchmark says so when it is missing.
F3D_VENV := tools/f3d-peer/.venv
f3d-peer:
	@[ -x $(F3D_VENV)/bin/python ] && $(F3D_VENV)/bin/python -c "import f3d" 2>/dev/null || \
	  { $(PYTHON) -m venv $(F3D_VENV) && \
	    $(F3D_VENV)/bin/pip install -q -r tools/f3d-peer/requirements.txt; } || \
	  echo "warning: could not install f3d; the render benchmark runs animbake only"

# Peer key reducers for the reduction benchmark (gltf-transform, gltfpack), pinned
# in tools/reduce-peers/package-lock.json; the benchmark says so when they are missing.
reduce-peers:
	$(call npm_ci,reduce-peers,gltfpack,the reduction benchmark runs animbake only)

# The C kernels under AddressSanitizer and UndefinedBehaviorSanitizer (scripts/sanitize.sh).
sanitize: setup
	sh scripts/sanitize.sh

# What scripts/device-check.sh needs on a GPU machine that cannot fetch anything
# (see that script): wheels for its Python 3.12 and the GL loader packages.
device-prep: setup
	$(PY) -m pip download -q moderngl==5.13.0 glcontext==3.1.0 pygltflib==1.16.5 \
	    --python-version 3.12 --only-binary=:all: --platform manylinux2014_x86_64 \
	    --platform manylinux_2_17_x86_64 --platform manylinux_2_28_x86_64 -d .device/wheels
	mkdir -p .device/gl /tmp/amd64/partial
	cd .device/gl && apt-get -oAPT::Architecture=amd64 -oAPT::Architectures=amd64 \
	    -oDir::State::Lists=/tmp/amd64 update -qq && \
	    apt-get -oAPT::Architecture=amd64 -oAPT::Architectures=amd64 \
	    -oDir::State::Lists=/tmp/amd64 download libegl1 libglvnd0 libopengl0 libgl1 libglx0 libgles2

clean:
	rm -rf $(VENV) $(OUTDIR) build *.egg-info .pytest_cache
