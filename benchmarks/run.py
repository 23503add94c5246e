"""``make bench``: prints figures, asserts nothing.

By default numpy's BLAS is limited to one thread, so CPU figures are per
core; ``--threads N`` lifts that. What each suite prints also goes into
benchmarks/RESULTS.md (``--results FILE``), rewritten from this run only:
the machine, the date, the peers' pinned versions, one section per suite.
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
    "fallback": "bench_fallback",
}

ap = argparse.ArgumentParser()
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--only", choices=list(SUITES), action="append")
ap.add_argument("--results", default=os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                                  "RESULTS.md"))
args = ap.parse_args()
for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = str(args.threads)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import importlib  # noqa: E402
import platform  # noqa: E402
import traceback  # noqa: E402

import numpy as np  # noqa: E402

from common import byte_compiled  # noqa: E402
from results import Tee, write_results  # noqa: E402

byte_compiled()

print(f"animbake benchmarks: python {platform.python_version()}, numpy {np.__version__}, "
      f"{os.cpu_count()} cpus, BLAS threads {args.threads}, animbake byte-compiled as "
      "pip installs it")
sections, failed = {}, []
for name in args.only or list(SUITES):
    with Tee() as out:
        try:
            importlib.import_module(SUITES[name]).main()
        except Exception:  # noqa: BLE001 - the other suites still run; the failure is recorded
            traceback.print_exc(file=sys.stdout)
            failed.append(name)
    sections[name] = out.text()
write_results(args.results, sections, blas_threads=args.threads, failed=failed)
sys.exit(1 if failed else 0)
