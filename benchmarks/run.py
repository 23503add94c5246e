"""``make bench``: prints figures, asserts nothing.

By default numpy's BLAS is limited to one thread, so CPU figures are per
core; ``--threads N`` lifts that.
"""

from __future__ import annotations

import argparse
import os
import sys

#: suite name -> module (benchmarks/<module>.py with a main()), in run order
SUITES = {
    "cpu": "bench_cpu",
    "gpu": "bench_gpu",
    "bake": "bench_bake",
    "vertex-cache": "bench_vertex_cache",
    "render": "bench_render",
    "nodes": "bench_nodes",
    "batch": "bench_batch",
    "reduce": "bench_reduce",
    "reuse": "bench_reuse",
    "world": "bench_world",
    "interp": "bench_interp",
    "compress": "bench_compress",
}

ap = argparse.ArgumentParser()
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--only", choices=list(SUITES), action="append")
args = ap.parse_args()
for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = str(args.threads)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import importlib  # noqa: E402
import platform  # noqa: E402

import numpy as np  # noqa: E402

print(f"animbake benchmarks: python {platform.python_version()}, numpy {np.__version__}, "
      f"{os.cpu_count()} cpus, BLAS threads {args.threads}")
for name in args.only or list(SUITES):
    importlib.import_module(SUITES[name]).main()
