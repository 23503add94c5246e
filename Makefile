# animbake: `make demo` (set up + run on a sample), `make test`, `make bench`.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
OUTDIR ?= out

.PHONY: setup system-deps demo test bench clean

setup: $(STAMP)

# Mesa's EGL + llvmpipe give headless OpenGL on machines without a GPU.
system-deps:
	@sh scripts/system-deps.sh

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	@touch $(STAMP)

demo: setup
	$(VENV)/bin/animbake info samples/Fox.glb
	$(VENV)/bin/animbake render samples/Fox.glb --animation Run --fps 24 --grid -o $(OUTDIR)/fox_run.gif --contact-sheet $(OUTDIR)/fox_run_sheet.png
	$(VENV)/bin/animbake bake samples/CesiumMan.glb --animation all --fps 30 --vertices $(OUTDIR)/CesiumMan_vertices.npz

test: setup
	$(PY) -m pytest -q

bench: setup
	$(PY) benchmarks/run.py

clean:
	rm -rf $(VENV) $(OUTDIR) build *.egg-info .pytest_cache
