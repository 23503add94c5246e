"""``make bench``: prints figures, asserts nothing.

By default numpy's BLAS is limited to one thread, so CPU figures are per
core; ``--threads N`` lifts that.
"""

from __future__ import annotations

import argparse
import os
import sys

ap = argparse.ArgumentParser()
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--only", choices=["cpu", "gpu", "bake", "reduce"], action="append")
args = ap.parse_args()
for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[var] = str(args.threads)
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import platform  # noqa: E402

import numpy as np  # noqa: E402

print(f"animbake benchmarks: python {platform.python_version()}, numpy {np.__version__}, "
      f"{os.cpu_count()} cpus, BLAS threads {args.threads}")
only = args.only or ["cpu", "gpu", "bake", "reduce"]
if "cpu" in only:
    import bench_cpu
    bench_cpu.main()
if "gpu" in only:
    try:
        import bench_gpu
    except ImportError:
        bench_gpu = None
    if bench_gpu:
        bench_gpu.main()
if "bake" in only:
    try:
        import bench_bake
    except ImportError:
        bench_bake = None
    if bench_bake:
        bench_bake.main()
if "reduce" in only:
    import bench_reduce
    bench_reduce.main()
