"""Skeleton evaluation: pose -> world matrices -> skinning matrices,
numpy oracle vs the compiled kernel (skeleton/_world.c), on 1 and 2 threads.

The pose is sampled once, outside the timings: this times what
``Evaluation.from_clip`` does after sampling (local TRS -> world + the
float32 check) and ``Evaluation.skin_matrices`` (world x inverse bind + the
check), each allocating its output as they do. Best of a few runs.

``python benchmarks/bench_world.py [--frames F]`` runs it alone.
"""

from __future__ import annotations

import os
import sys

import numpy as np

from common import best_of, header, rig

from animbake.anim.sample import pose_clip  # noqa: E402
from animbake.deformed import check_finite  # noqa: E402
from animbake.io import load  # noqa: E402
from animbake.skeleton import compiled  # noqa: E402
from animbake.oracles.world import joint_matrices, local_matrices, world_from_local  # noqa: E402


def _numpy(m, pose, s):
    with np.errstate(all="ignore"):
        world = world_from_local(m.rig, local_matrices(m.rig, pose))
    check_finite(world, pose.times, "world matrix of node")
    with np.errstate(all="ignore"):
        mats = joint_matrices(world, s.joints, s.inverse_bind)[0]
    check_finite(mats, pose.times, "skins[0] matrix of joint")
    return world, mats


def main(frames: int = 10_000):
    header(f"skeleton evaluation: {frames} frames, pose -> world -> skinning matrices")
    m = load(rig("world_200j", vertices=500, joints=200, keys=60, duration=10.0))
    s = m.skins[0]
    pose = pose_clip(m, m.clips[0], np.linspace(0, 10, frames))
    print(f"  {m.rig.count} nodes, {len(s.joints)} joints; world {frames * m.rig.count * 128 / 2**20:.0f}"
          f" MiB, skinning matrices {frames * len(s.joints) * 128 / 2**20:.0f} MiB")
    with np.errstate(all="ignore"):
        local = local_matrices(m.rig, pose)
        world = world_from_local(m.rig, local)
    t_local = best_of(lambda: local_matrices(m.rig, pose), 1)
    t_world = best_of(lambda: world_from_local(m.rig, local), 1)
    t_check = best_of(lambda: check_finite(world, pose.times, "w"), 1)
    t_skin = best_of(lambda: joint_matrices(world, s.joints, s.inverse_bind)[0], 1)
    np_world = t_local + t_world + t_check
    np_skin = t_skin + t_check * len(s.joints) / m.rig.count
    print(f"  {'':<22} {'world':>8} {'skin mats':>10} {'both':>8}")
    print(f"  {'numpy (oracle)':<22} {np_world:7.3f}s {np_skin:9.3f}s {np_world + np_skin:7.3f}s"
          f"   (local {t_local:.3f}, world {t_world:.3f}, check {t_check:.3f})")
    env = os.environ.get("ANIMBAKE_THREADS")
    try:
        for n in (1, 2):
            os.environ["ANIMBAKE_THREADS"] = str(n)
            w = compiled.world_matrices(m.rig, pose)[0]
            tw = best_of(lambda: compiled.world_matrices(m.rig, pose), 5)
            ts = best_of(lambda: compiled.joint_matrices(w, s.joints, s.inverse_bind), 5)
            tb = best_of(lambda: compiled.joint_matrices(
                compiled.world_matrices(m.rig, pose)[0], s.joints, s.inverse_bind), 5)
            tr = best_of(lambda: compiled.joint_matrices(w, s.joints, s.inverse_bind, True), 5)
            print(f"  {f'compiled, {n} thread' + ('s' if n > 1 else ''):<22} {tw:7.3f}s {ts:9.3f}s "
                  f"{tb:7.3f}s   ({(np_world + np_skin) / tb:.0f}x; skin mats + float32 rows "
                  f"{tr:.3f}s)")
    finally:
        if env is None:
            os.environ.pop("ANIMBAKE_THREADS", None)
        else:
            os.environ["ANIMBAKE_THREADS"] = env


if __name__ == "__main__":
    main(int(sys.argv[sys.argv.index("--frames") + 1]) if "--frames" in sys.argv else 10_000)
