"""animbake batch: 20 renders x 30 frames of the samples, as whole processes.

Wall time of the 20 renders one ``animbake render`` process after another
(today's way), then ``animbake batch`` with 1 and 2 local workers and on a
Dask LocalCluster of 2 workers; the overhead per task is the batch's wall
time minus the seconds its tasks report, over the number of tasks (process
start, planning, dispatch, result collection).
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import tempfile
import time

from common import SAMPLES, header

ANIMBAKE = [sys.executable, "-m", "animbake"]
MODELS = [("Fox.glb", "Survey"), ("CesiumMan.glb", "0"), ("MorphStressTest.gltf", "0"),
          ("SimpleSkin.gltf", "0"), ("blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf", "0")]
YAWS = (0, 90, 180, 270)
SIZE = "256x256"


def jobs() -> list[str]:
    out = []
    for name, anim in MODELS:
        stem = os.path.splitext(os.path.basename(name))[0]
        for yaw in YAWS:
            out.append(f"render {shlex.quote(str(SAMPLES / name))} -a {anim} --fps 24 "
                       f"--frames 1-30 --yaw {yaw} --size {SIZE} "
                       f"-o out/{stem}_{yaw}/f_####.png")
    return out


def _batch(cwd, *args):
    t = time.perf_counter()
    r = subprocess.run(ANIMBAKE + ["batch", "jobs.txt", "--json", *args], cwd=cwd,
                       capture_output=True, text=True)
    wall = time.perf_counter() - t
    if r.returncode:
        raise SystemExit(f"batch {' '.join(args)} failed: {r.stderr.strip()}")
    rep = json.loads(r.stdout)
    busy = sum(t["seconds"] for t in rep["tasks"])
    return wall, busy, len(rep["tasks"])


def main():
    header(f"batch: {len(MODELS) * len(YAWS)} renders x 30 frames at {SIZE} "
           f"({os.cpu_count()} cpus; whole processes, wall time)")
    lines = jobs()
    with tempfile.TemporaryDirectory() as d:
        with open(os.path.join(d, "jobs.txt"), "w") as f:
            f.write("\n".join(lines) + "\n")
        t = time.perf_counter()
        for ln in lines:
            subprocess.run(ANIMBAKE + shlex.split(ln) + ["-q"], cwd=d, check=True)
        seq = time.perf_counter() - t
        n = len(lines)
        print(f"{'20 x animbake render, one after another':<44} {seq:7.2f} s  "
              f"({seq / n:5.2f} s per render)")
        for label, args in (("batch --workers 1", ["--workers", "1"]),
                            ("batch --workers 2", ["--workers", "2"]),
                            ("batch --scheduler local --workers 2",
                             ["--scheduler", "local", "--workers", "2"])):
            wall, busy, tasks = _batch(d, "--force", *args)
            workers = 1 if args[1] == "1" else 2
            over = (wall - busy / workers) / tasks
            print(f"{label:<44} {wall:7.2f} s  ({seq / wall:4.2f}x; {tasks} tasks, "
                  f"{busy:6.2f} s in tasks, overhead {over * 1000:6.0f} ms per task)")


if __name__ == "__main__":
    main()
