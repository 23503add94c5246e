"""bake -o --compress meshopt against gltfpack -c: bytes, measured error, time.

Per model (Fox, CesiumMan, and the synthetic stand-in for a Mixamo-sized
dance: 35k vertices, 65 joints, 18 s at 24 fps):

1. ``gltfpack -c`` (pinned, tools/reduce-peers) with its defaults;
2. its error against the source, measured by our own evaluator: every
   vertex, every clip, at 60 fps. gltfpack merges and reorders vertices, so
   each source vertex is matched once to the output vertex nearest to it in
   the rest pose (a point-set correspondence), then followed through every
   frame; the same matching is applied to our output, so both are measured
   alike;
3. ``animbake bake -o --compress meshopt --tolerance E`` with E = gltfpack's
   measured error (model units): our output must be within it, and should be
   smaller.

Times are whole processes, as a user runs them (the load included).
Figures are printed, nothing is asserted.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np
from common import ROOT, SAMPLES, header, rig
from compressed import nearest_index  # tests/compressed.py: the accuracy tests' rule

from animbake.evaluate import Evaluation, frame_times
from animbake.io import load
from animbake.skin.deformer import deform

PEERS = ROOT / "tools" / "reduce-peers" / "node_modules" / ".bin"
ANIMBAKE = [sys.executable, "-m", "animbake"]
FPS = 60.0


def _run(cmd) -> float:
    t = time.perf_counter()
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=1800)
    dt = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(map(str, cmd))}: {r.stderr.strip()[-300:]}")
    return dt


def _points(model, clip, t):
    """(F, P, 3) world positions of every drawn vertex (all primitives together)."""
    ev = Evaluation.from_clip(model, clip, t)
    parts = [d.positions for inst in ev.instances for d in deform(ev, inst, False)]
    return np.concatenate(parts, 1) if parts else np.zeros((t.size, 0, 3), np.float32)


def measured_error(src_path, out_path) -> float:
    """Max distance over every vertex, clip and 60 fps frame (module doc, step 2)."""
    src, dst = load(str(src_path)), load(str(out_path))
    match = nearest_index(_points(src, None, np.zeros(1))[0], _points(dst, None, np.zeros(1))[0])
    worst = 0.0
    for k, cs in enumerate(src.clips):
        cd = dst.clips[k] if k < len(dst.clips) else None
        if cd is None:
            return float("nan")
        end = min(cs.end, cd.end)  # gltfpack's resampling may move a clip's end
        t = frame_times(cs.start, end, FPS)
        for s in range(0, t.size, 64):
            a = _points(src, cs, t[s:s + 64])
            b = _points(dst, cd, t[s:s + 64])[:, match]
            worst = max(worst, float(np.linalg.norm(a.astype(np.float64) - b, axis=-1).max()))
    return worst


def compare(label: str, src: str, d: str) -> None:
    size = os.path.getsize(src)
    gp = os.path.join(d, "gp.glb")
    t_gp = _run([PEERS / "gltfpack", "-c", "-i", src, "-o", gp])
    e_gp = measured_error(src, gp)
    ours = os.path.join(d, "ours.glb")
    t_ours = _run(ANIMBAKE + ["bake", src, "-o", ours, "--compress", "meshopt",
                              "--tolerance", repr(e_gp), "-q"])
    e_ours = measured_error(src, ours)
    b_gp, b_ours = os.path.getsize(gp), os.path.getsize(ours)
    print(f"  {label:<34} {size:>10} | {b_gp:>10} {e_gp:>10.4g} {t_gp:>7.2f}s | "
          f"{b_ours:>10} {e_ours:>10.4g} {t_ours:>7.2f}s  ({100 * b_ours / b_gp:.0f}% of "
          "gltfpack's bytes)")


def main():
    header("bake -o --compress meshopt vs gltfpack -c (bytes, max vertex error at 60 fps "
           "against the source, whole-process time)")
    if shutil.which("node") is None or not (PEERS / "gltfpack").exists():
        print("note: gltfpack not installed (needs npm: `make reduce-peers`); skipped")
        return
    print(f"  {'model':<34} {'source B':>10} | {'gltfpack B':>10} {'error':>10} {'time':>8} | "
          f"{'animbake B':>10} {'error':>10} {'time':>8}")
    models = [("Fox", str(SAMPLES / "Fox.glb")), ("CesiumMan", str(SAMPLES / "CesiumMan.glb")),
              ("dance 35k v, 65 j, 18 s @ 24 fps",
               rig("dance_35k_65j_18s", vertices=35000, joints=65, keys=433, duration=18.0))]
    only = os.environ.get("ANIMBAKE_BENCH_COMPRESS")  # e.g. "Fox" for a quick run
    for label, path in models:
        if only and only not in label:
            continue
        with tempfile.TemporaryDirectory() as d:
            compare(label, path, d)


if __name__ == "__main__":
    main()
