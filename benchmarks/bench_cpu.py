"""CPU path: sampling + world matrices + skinning (the compiled deformer,
animbake.skin.deformer.deform; the numpy oracle is animbake.oracles.lbs.deform)."""

from __future__ import annotations

import numpy as np

from common import SAMPLES, best_of, header, rig

from animbake.evaluate import Evaluation, clip_range, frame_times
from animbake.io import load
from animbake.skin.deformer import deform


def run_model(label: str, path: str, animation: str, frames: int | None = None, fps=30.0):
    m = load(path)
    s, e = clip_range(m, animation)
    if frames is not None:
        times = np.linspace(s, e, frames)
    else:
        times = frame_times(s, e, fps)
    f = times.size
    holder = {}

    def sample_pose():
        holder["ev"] = Evaluation.create(m, animation, times)

    t_pose = best_of(sample_pose)
    ev = holder["ev"]
    nverts = sum(m.meshes[i.mesh].primitives[p].vertex_count
                 for i in ev.instances for p in range(len(m.meshes[i.mesh].primitives)))

    def deform_all(normals):
        for inst in ev.instances:
            deform(ev, inst, normals=normals)

    t_pos = best_of(lambda: deform_all(False))
    t_nrm = best_of(lambda: deform_all(True))
    total = t_pose + t_pos
    print(f"{label:<28} {f:>5} fr {nverts:>7} v | pose {t_pose * 1e3:7.1f} ms | "
          f"skin {nverts * f / t_pos / 1e6:6.1f} Mv/s (+normals {nverts * f / t_nrm / 1e6:5.1f})"
          f" | end-to-end {f / total:8.1f} fr/s, {nverts * f / total / 1e6:6.1f} Mv/s")


def main():
    header("CPU: sample + world matrices + linear blend skinning (compiled kernel)")
    run_model("synthetic 50k v/60 j/4 inf", rig("synthetic_50k", vertices=50_000, joints=60),
              "0", frames=300)
    for name, anim in [("CesiumMan.glb", "all"), ("Fox.glb", "Survey"), ("SimpleSkin.gltf", "0"),
                       ("MorphStressTest.gltf", "0"),
                       ("blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf", "0")]:
        run_model(name.split("/")[-1], str(SAMPLES / name), anim, frames=300)


if __name__ == "__main__":
    main()
