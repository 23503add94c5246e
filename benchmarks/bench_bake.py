"""bake -o: time per sample, and a synthetic 200-joint clip of 10 000 frames;
with --tolerance: keys removed, error reached, time taken."""

from __future__ import annotations

from common import SAMPLES, header, rig, timed_bake


def run(label, path, fps, tolerance, metric="vertices"):
    r, dt = timed_bake(path, fps=fps, tolerance=tolerance, error_metric=metric)
    kb, ka = sum(r.keys_before.values()), sum(r.keys_after.values())
    print(f"{label:<30} tol {tolerance:>6} {metric:<8} | {kb:>8} -> {ka:>8} keys "
          f"({100 * (1 - ka / max(kb, 1)):5.1f}% removed) | max err {r.max_error:9.3g} "
          f"(T {r.tolerance:8.3g}) | {dt:7.2f} s")


def main():
    header("bake -o (resample + reduce + write)")
    samples = [("CesiumMan.glb", 30), ("Fox.glb", 30), ("MorphStressTest.gltf", 30),
               ("blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf", 30),
               ("blender-io/01_cs_rotate/01_cs_rotate.gltf", 30)]
    for name, fps in samples:
        for tol in ("0", "0.5%"):
            run(name.split("/")[-1], str(SAMPLES / name), fps, tol)
    big = rig("synthetic_200j_10k", vertices=2000, joints=200, keys=400, duration=10000 / 30)
    run("synthetic 200 j, 10 000 fr", big, 30, "0")
    run("synthetic 200 j, 10 000 fr", big, 30, "0.5%")


if __name__ == "__main__":
    main()
