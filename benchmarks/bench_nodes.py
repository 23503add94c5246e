"""Cost per node: whole ``animbake`` processes on hierarchies of
1k to 100k nodes, wide (a random tree) and deep (one chain), timed as a user
sees them. Linear growth means the time per node stays flat.

``python benchmarks/bench_nodes.py [--max N]`` runs it alone.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

from common import CACHE, header

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests"))
from gltfbuild import Builder, triangle_mesh  # noqa: E402

SIZES = (1_000, 10_000, 100_000)


def hierarchy(n: int, shape: str) -> str:
    """A file of n nodes (+ a mesh node), one animated leaf; cached."""
    CACHE.mkdir(exist_ok=True)
    p = CACHE / f"nodes_{shape}_{n}.glb"
    if p.exists():
        return str(p)
    rng = np.random.default_rng(n)
    parent = np.arange(-1, n - 1) if shape == "chain" else \
        np.concatenate([[-1], (rng.random(n - 1) * np.arange(1, n)).astype(int)])
    kids = [[] for _ in range(n)]
    for i in range(1, n):
        kids[parent[i]].append(i)
    b = Builder()
    mesh = triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b.doc["nodes"] = [dict({"translation": [0.0, 0.01, 0.0], "name": f"n{i}"},
                           **({"children": kids[i]} if kids[i] else {})) for i in range(n)]
    b.doc["nodes"][n - 1]["children"] = [n]
    b.doc["nodes"].append({"mesh": mesh})
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(n - 1, "rotation", [0, 1], [[0, 0, 0, 1], [0, 0.7071, 0, 0.7071]],
                  "LINEAR")])
    b.save(p)
    return str(p)


def timed(args) -> tuple[float, float]:
    """(wall, CPU) seconds of one whole ``animbake`` process. CPU time (user +
    system of the child) is the figure to compare on a shared machine."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "animbake", *map(str, args)],
                       capture_output=True, text=True)
    dt = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode:
        raise SystemExit(f"{' '.join(map(str, args))}: {r.stderr.strip()}")
    return dt, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main(max_nodes: int = SIZES[-1]):
    header("cost per node: whole processes (info --json, bake --poses at 10 fps)")
    _, base = timed(["--version"])
    print(f"  (python + import: {base:.2f} s CPU, subtracted in the per-node columns)")
    print(f"  {'shape':<6} {'nodes':>8} | {'info wall':>9} {'CPU':>6} {'µs/node':>8} | "
          f"{'poses wall':>10} {'CPU':>6} {'µs/node':>8}")
    with tempfile.TemporaryDirectory() as d:
        for shape in ("tree", "chain"):
            for n in SIZES:
                if n > max_nodes:
                    continue
                p = hierarchy(n, shape)
                wi, ci = timed(["info", "--json", p])
                wp, cp = timed(["bake", p, "--fps", "10", "--poses", os.path.join(d, "p.npz")])
                print(f"  {shape:<6} {n:>8} | {wi:8.2f}s {ci:5.2f}s {(ci - base) / n * 1e6:8.1f} | "
                      f"{wp:9.2f}s {cp:5.2f}s {(cp - base) / n * 1e6:8.1f}")


if __name__ == "__main__":
    import argparse
    ap = argparse.ArgumentParser()
    ap.add_argument("--max", type=int, default=SIZES[-1])
    main(ap.parse_args().max)
