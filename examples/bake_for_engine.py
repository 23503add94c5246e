"""Bake every clip of a model for a game engine: keys reduced under 0.1% of the
model's size, and a vertex cache of one clip; warnings are collected, not printed.

    python examples/bake_for_engine.py samples/CesiumMan.glb out/
"""

import sys
import warnings
from pathlib import Path

import animbake

model_path, out = sys.argv[1], Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
with warnings.catch_warnings(record=True) as said:
    warnings.simplefilter("always", animbake.AnimbakeWarning)
    report = animbake.bake(model_path, out / "baked.glb", tolerance="0.1%")
    cache = animbake.bake_vertices(model_path, out / "vertices.npz", animation="all", fps=30)
keys_before = sum(report.keys_before.values())
keys_after = sum(report.keys_after.values())
print(f"baked.glb: {keys_before} -> {keys_after} keys, max error {report.max_error:.4g} "
      f"(bound {report.tolerance:.4g})")
print(f"vertices.npz: {cache.frames} frames x {cache.vertices} vertices")
for w in said:
    print(f"{type(w.message).__name__}: {w.message}")
try:
    animbake.render(model_path, out / "x.png", time=1e9)
except animbake.AnimbakeError as e:
    print("refused:", e)
