"""Vertex cache, whole processes as a user runs them: animbake (cpu and gpu),
the three.js peer (tools/three-peer), MB/s per format, peak RSS, the kernel's
rate, start-up. Prints figures side by side; asserts nothing.

Peak RSS is the child's own (os.wait4). Cases that would not fit the disk,
or GPU runs on a software renderer that would take many minutes, are skipped
and say so.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from common import ROOT, SAMPLES, header, rig

ANIMBAKE = [sys.executable, "-m", "animbake"]
PEER = ROOT / "tools" / "three-peer" / "peer.mjs"
#: GPU runs on a software renderer above this many vertex-frames are skipped.
SOFT_GPU_LIMIT = 60e6


#: A small launcher that spawns the command and reports its wall time and
#: peak RSS. (A child forked straight from this benchmark would inherit the
#: benchmark's own high-water mark in ru_maxrss; the launcher is ~10 MB.)
LAUNCH = """
import os, sys, time
t = time.perf_counter()
pid = os.posix_spawnp(sys.argv[1], sys.argv[1:], os.environ)
_, status, ru = os.wait4(pid, 0)
print(f"@@ {time.perf_counter() - t} {ru.ru_maxrss} {os.waitstatus_to_exitcode(status)} "
      f"{ru.ru_utime + ru.ru_stime}", file=sys.stderr)
"""


#: CPU seconds (user + system) of the last :func:`run`: on a shared machine the
#: wall time depends on the load, the CPU time much less.
LAST_CPU = [0.0]


def run(cmd) -> tuple[float, int, int]:
    """(wall seconds, peak RSS bytes, exit status) of one child process."""
    p = subprocess.run([sys.executable, "-c", LAUNCH, *[str(c) for c in cmd]],
                       stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    lines = p.stderr.strip().splitlines()
    dt, rss, code, cpu = lines[-1].split()[1:]
    LAST_CPU[0] = float(cpu)
    if int(code):
        print(f"    failed ({code}): {lines[-2:-1]}")
    return float(dt), int(rss) * 1024, int(code)


def best(cmd, repeat=2):
    """Best wall time of ``repeat`` runs (and its CPU time in LAST_CPU)."""
    res = []
    for _ in range(repeat):
        r = run(cmd)
        res.append(r + (LAST_CPU[0],))
    ok = [r for r in res if r[2] == 0]
    b = min(ok) if ok else res[0]
    LAST_CPU[0] = b[3]
    return b[:3]


def cache_shape(path) -> tuple[int, int]:
    from animbake.io import load
    from animbake.baking.vertex_cache import drawn_primitives
    m = load(str(path))
    return 0, sum(v for *_, v in drawn_primitives(m))


def software_gl() -> bool:
    from animbake.gl.context import gl_info
    g = gl_info()
    return not g.get("available") or g.get("software", False)


def animbake_case(label, path, fps, d, devices=("cpu", "gpu"), repeat=2, three=False,
                  end=None):
    from animbake.io import load
    from animbake.evaluate import selection_times
    from animbake.baking.vertex_cache import drawn_primitives
    m = load(str(path))
    times = selection_times(m, "0", fps)
    f = times.size
    v = sum(n for *_, n in drawn_primitives(m))
    out = os.path.join(d, "v.npz")
    need = f * v * 12
    free = shutil.disk_usage(d).free
    row = f"{label:<34} {f:>5} fr x {v:>8} v"
    if need > free * 0.8:
        print(f"{row} | skipped: needs {need / 1e9:.1f} GB, {free / 1e9:.1f} GB free")
        return None
    figures = {}
    for dev in devices:
        if dev == "gpu" and software_gl() and f * v > SOFT_GPU_LIMIT:
            print(f"{row} | gpu skipped on a software renderer ({f * v / 1e6:.0f} M vertex-"
                  "frames; see the README's device choice)")
            continue
        reps = repeat if f * v < 5e8 else 1
        dt, rss, code = best(ANIMBAKE + ["bake", path, "--vertices", out, "--fps", fps,
                                         "--device", dev, "-q"], reps)
        if code == 0:
            figures[dev] = dt
            print(f"{row} | animbake {dev}: {dt:6.2f} s (cpu {LAST_CPU[0]:6.2f} s) "
                  f"{f * v / dt / 1e6:7.1f} M vert/s, peak RSS {rss / 2 ** 20:6.0f} MiB, "
                  f"{need / dt / 1e6:6.0f} MB/s out")
        if os.path.exists(out) and dev != devices[-1]:
            os.unlink(out)
    if three and PEER.exists() and (ROOT / "tools/three-peer/node_modules/three").exists():
        tb = os.path.join(d, "three.bin")
        dt, rss, code = best(["node", PEER, path, "--fps", fps, "--frames", f, "--end",
                              float(times[-1]), "--out", tb], 1 if f * v > 5e7 else repeat)
        if code == 0:
            cmp = compare_three(out, tb) if os.path.exists(out) else "no npz to compare"
            cpu = figures.get("cpu")
            ratio = f", animbake cpu {dt / cpu:4.1f}x faster" if cpu else ""
            print(f"{row} | three.js    {dt:6.2f} s (cpu {LAST_CPU[0]:6.2f} s) "
                  f"{f * v / dt / 1e6:7.1f} M vert/s, peak RSS {rss / 2 ** 20:6.0f} MiB{ratio}; "
                  f"arrays: {cmp}")
        for p in (tb, tb + ".json"):
            if os.path.exists(p):
                os.unlink(p)
    if os.path.exists(out):
        os.unlink(out)
    return figures


def compare_three(npz, tb) -> str:
    z = np.load(npz)
    idx = json.load(open(tb + ".json"))
    raw = np.memmap(tb, np.float32, mode="r")
    worst = 0.0
    for e in idx:
        if e["name"] not in z.files:
            return f"{e['name']} missing from the npz"
        a = z[e["name"]]
        t = np.asarray(raw[e["offset"]:e["offset"] + a.size]).reshape(a.shape)
        pts = a.reshape(-1, 3)
        diag = float(np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0
        worst = max(worst, float(np.abs(t - a).max(initial=0)) / diag)
    return f"max |animbake - three| = {worst:.1e} of the bbox diagonal"


def formats(path, fps, d):
    header("vertex cache: MB/s written per format (whole process, cpu)")
    from animbake.io import load
    from animbake.evaluate import selection_times
    from animbake.baking.vertex_cache import drawn_primitives
    m = load(str(path))
    f = selection_times(m, "0", fps).size
    v = sum(n for *_, n in drawn_primitives(m))
    for name in ("v.npz", "vdir/", "v.usdc"):
        out = os.path.join(d, name)
        dt, rss, code = best(ANIMBAKE + ["bake", path, "--vertices", out, "--fps", fps,
                                         "--device", "cpu", "-q"])
        if code:
            continue
        size = (sum(os.path.getsize(os.path.join(out, x)) for x in os.listdir(out))
                if name.endswith("/") else os.path.getsize(out))
        print(f"{name:<8} {f} fr x {v} v: {size / 1e6:8.1f} MB in {dt:5.2f} s (cpu "
              f"{LAST_CPU[0]:5.2f} s) = {size / dt / 1e6:6.0f} MB/s, peak RSS "
              f"{rss / 2 ** 20:5.0f} MiB")
        shutil.rmtree(out) if name.endswith("/") else os.unlink(out)


def kernel_rate(path, fps):
    header("compiled skinning kernel alone (in process, outputs preallocated)")
    from animbake.evaluate import Evaluation, selection_times
    from animbake.io import load
    from animbake import parallel
    from animbake.oracles import lbs as cpu
    from animbake.skin import compiled
    m = load(str(path))
    ev = Evaluation.create(m, "0", selection_times(m, "0", fps))
    inst = ev.instances[0]
    prim = m.meshes[inst.mesh].primitives[0]
    sm = ev.skin_matrices(inst.skin)
    w, _ = cpu.normalize_weights(prim.joints, prim.weights)
    out = np.empty((ev.times.size, prim.vertex_count, 3), np.float32)
    nvf = ev.times.size * prim.vertex_count
    for label, nrm in (("positions", None), ("positions + normals", prim.normals)):
        no = None if nrm is None else np.empty_like(out)
        compiled.skin(prim.positions, nrm, prim.joints, w, sm, out, no)
        t = min(_timed(lambda: compiled.skin(prim.positions, nrm, prim.joints, w, sm, out, no))
                for _ in range(3))
        print(f"{label:<20} {nvf / t / 1e6:7.1f} M vertices/s on {parallel.threads()} threads "
              f"({ev.times.size} fr x {prim.vertex_count} v)")
    t = _timed(lambda: cpu.skin(prim.positions, None, prim.joints, w, sm))
    print(f"{'numpy oracle':<20} {nvf / t / 1e6:7.1f} M vertices/s (dense weight product)")


def _timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def startup():
    header("start-up (whole process, best of 5)")
    for args in (["--version"], ["info", SAMPLES / "Fox.glb"],
                 ["bake", SAMPLES / "SimpleSkin.gltf", "--vertices",
                  os.path.join(tempfile.gettempdir(), "animbake-startup.npz")]):
        t, cpu = min((run(ANIMBAKE + args)[0], LAST_CPU[0]) for _ in range(5))
        print(f"animbake {' '.join(str(a).replace(str(ROOT) + '/', '') for a in args):<60} "
              f"{t * 1000:6.0f} ms (cpu {cpu * 1000:4.0f} ms)")
    tmp = os.path.join(tempfile.gettempdir(), "animbake-startup.npz")
    if os.path.exists(tmp):
        os.unlink(tmp)


def main():
    header("vertex cache: whole processes (animbake cpu / gpu, three.js peer)")
    from animbake.gl.context import choose_device
    print("device auto ->", choose_device("auto"))
    dance = rig("dance_standin", vertices=35_440, joints=65, influences=4, keys=120,
                duration=18.2)
    with tempfile.TemporaryDirectory(dir=os.environ.get("ANIMBAKE_BENCH_TMP")) as d:
        print(f"(scratch {d}: {shutil.disk_usage(d).free / 1e9:.0f} GB free)")
        animbake_case("Mixamo-size stand-in (546 fr @30)", dance, 30, d, three=True)
        for s in sorted(SAMPLES.glob("*.gl*")):
            animbake_case(s.name, str(s), 30, d, three=True)
        # ANIMBAKE_BENCH_QUICK=1 (scripts/device-check.sh): the 50k rig only
        sizes = (50_000,) if os.environ.get("ANIMBAKE_BENCH_QUICK") else \
            (50_000, 200_000, 1_000_000)
        for v in sizes:
            r = rig(f"vc_{v}", vertices=v, joints=65, influences=4, keys=30, duration=10.0)
            for fps in (30, 300):   # 301 and 3001 frames
                animbake_case(f"synthetic {v // 1000}k v, 65 joints", r, fps, d,
                              repeat=1 if v >= 200_000 else 2)
        formats(dance, 30, d)
    kernel_rate(dance, 30)
    startup()


if __name__ == "__main__":
    main()
