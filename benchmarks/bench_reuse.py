"""Retarget (with and without --foot-lock) and DQS against LBS (CPU and GPU).

Whole processes are timed as a user runs them (``animbake ...`` in a
subprocess, best of 3), next to the in-process skinning throughput.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

from common import best_of, header, rig

from animbake.evaluate import Evaluation, frame_times
from animbake.io import load
from animbake.skin.deformer import deform

EXE = os.path.join(os.path.dirname(sys.executable), "animbake")


def _proc(args) -> float:
    def run():
        subprocess.run([EXE, *args], check=True, capture_output=True)
    return best_of(run)


def retarget():
    header("retarget: 50 joints, 3000 frames (100 s at 30 fps), whole process")
    src = rig("retarget_src_50j_3000f", vertices=2000, joints=50, keys=3001, duration=100.0)
    dst = rig("retarget_dst_50j", vertices=2000, joints=50, keys=10, duration=100.0, seed=1)
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "o.glb")
        base = ["retarget", src, dst, "-o", out, "--fps", "30", "-q"]
        t_plain = _proc(base)
        # joints 40 and 41 are leaves with a parent and grandparent: the "feet";
        # thresholds so loose that every frame is a contact: IK on every frame
        t_lock = _proc(base + ["--foot-lock", "--feet", "joint40,joint41",
                               "--contact-speed", "1e9", "--contact-height", "1e9"])
        t_red = _proc(base + ["--tolerance", "0.1%"])
        t_load = _proc(["info", src])
    print(f"{'plain':<24} {t_plain:7.2f} s  ({3001 / t_plain:8.0f} frames/s)")
    print(f"{'--foot-lock (IK/frame)':<24} {t_lock:7.2f} s  ({3001 / t_lock:8.0f} frames/s)")
    print(f"{'--tolerance 0.1%':<24} {t_red:7.2f} s")
    print(f"{'(animbake info, startup)':<24} {t_load:7.2f} s")


def skinning():
    header("DQS against LBS: 50k vertices, 60 joints, 4 influences, 100 frames")
    path = rig("synthetic_50k", vertices=50_000, joints=60)
    m = load(path)
    times = frame_times(0, 10, 10)[:100]
    ev = Evaluation.create(m, "0", times)
    inst = m.instances()[0]
    v = m.meshes[inst.mesh].primitives[0].vertex_count
    f = times.size
    rows = []
    for mode in ("lbs", "dqs"):
        t = best_of(lambda: deform(ev, inst, normals=False, skinning=mode))
        tn = best_of(lambda: deform(ev, inst, normals=True, skinning=mode))
        rows.append((f"CPU {mode}", v * f / t / 1e6, v * f / tn / 1e6))
    try:
        from animbake.skin.deformer import deform_gpu
        from animbake.gl.context import get_context
        ctx = get_context()
        gpu = f"{ctx.info.get('GL_RENDERER', '?')}"
        for mode in ("lbs", "dqs"):
            deform_gpu(ev, inst, skinning=mode)  # compile once
            t = best_of(lambda: deform_gpu(ev, inst, normals=False, skinning=mode))
            tn = best_of(lambda: deform_gpu(ev, inst, normals=True, skinning=mode))
            rows.append((f"GPU {mode} ({gpu[:28]})", v * f / t / 1e6, v * f / tn / 1e6))
    except Exception as e:  # no GL: say so, never fail the benchmark run
        print(f"GPU: not measured ({type(e).__name__}: {e})")
    for label, a, b in rows:
        print(f"{label:<44} {a:7.1f} Mv/s  (+normals {b:6.1f} Mv/s)")
    with tempfile.TemporaryDirectory() as d:
        for dev in ("cpu", "gpu"):
            for mode in ("lbs", "dqs"):
                t = _proc(["bake", path, "--vertices", os.path.join(d, "v.npz"), "--end", "9.9",
                           "--fps", "10", "--device", dev, "--skinning", mode, "-q"])
                print(f"whole process: bake --vertices --device {dev} --skinning {mode}: "
                      f"{t:6.2f} s")


def main():
    retarget()
    skinning()


if __name__ == "__main__":
    main()
