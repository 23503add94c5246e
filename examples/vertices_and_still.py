"""Load a model, evaluate its vertices at a few times, and render a still.

    python examples/vertices_and_still.py samples/Fox.glb out/
"""

import sys
from pathlib import Path

import numpy as np

import animbake

model_path, out = sys.argv[1], Path(sys.argv[2])
out.mkdir(parents=True, exist_ok=True)
model = animbake.load(model_path)
clip = model.clips[-1]                                  # Fox: "Run"
times = np.linspace(clip.start, clip.end, 5)
verts = animbake.vertices(model, times, animation=clip.name, device="cpu")
for name, pos in verts.items():
    if name != "times":                                 # (frames, vertices, 3) float32
        lo, hi = pos.min(axis=(0, 1)), pos.max(axis=(0, 1))
        print(f"{name}: {pos.shape[1]} vertices, x {lo[0]:.2f}..{hi[0]:.2f}")
still = animbake.render(model, out / "still.png", animation=clip.name,
                        time=float(times[2]), size=(256, 256))
print("wrote", ", ".join(still.files))
