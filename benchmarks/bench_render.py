"""Render as a user sees it: whole ``animbake render`` processes against f3d 4.0, the
per-frame split of the two anti-aliasing paths, their image difference, and a still's
time with and without a saved camera.

1. 30 CesiumMan frames at 512x512 as a PNG sequence: animbake (auto: the supersampled
   path on a software GL, MSAA on a GPU) beside f3d 4.0 (its own venv, ``make f3d-peer``;
   FXAA, its cheapest anti-aliasing, and none), whole processes, best of two, side by side.
2. In-process per-frame split of each path (draw, resolve/filter, readback), CPU time.
3. Image difference of the supersampled path from 4x MSAA over the same frames.
4. ``render --time`` stills with and without ``--load-camera`` (CesiumMan, Fox and a
   60,000-vertex synthetic character on a 10 s clip): the shot camera's fit's cost.
5. PNG encoding on writer threads and zlib levels (the earlier figures).
"""

from __future__ import annotations

import dataclasses
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

from common import ROOT, SAMPLES, header, rig

sys.path.insert(0, str(ROOT))  # the in-process parts import this tree's animbake

F3D_PY = ROOT / "tools" / "f3d-peer" / ".venv" / "bin" / "python"
FRAMES, SIZE = 30, 512


def _timed(cmd) -> tuple[float, float]:
    """(wall, CPU) seconds of one whole process (CPU: user + system, all its threads)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if r.returncode:
        raise RuntimeError(r.stderr.strip()[-400:])
    return wall, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _animbake(args) -> float:
    return _animbake_cpu(args)[0]


def _animbake_cpu(args) -> tuple[float, float]:
    return _timed([sys.executable, "-m", "animbake", "render", *args, "-q"])


def _f3d(model, out, aa) -> tuple[float, float]:
    return _timed([F3D_PY, ROOT / "benchmarks" / "f3d_render.py", model, out, FRAMES, 30, SIZE,
                   aa])


def versus_f3d(tmp: str) -> None:
    header(f"render: {FRAMES} CesiumMan frames at {SIZE}x{SIZE}, whole processes, best of 2")
    model = SAMPLES / "CesiumMan.glb"
    runs: dict = {}
    for rep in range(2):  # interleaved, so load on the machine hits both alike
        for name, fn in (
                ("animbake (auto)", lambda: _animbake_cpu(
                    [model, "--frames", f"1-{FRAMES}", "-o", os.path.join(tmp, "a", "f_####.png")])),
                ("animbake --antialias msaa", lambda: _animbake_cpu(
                    [model, "--frames", f"1-{FRAMES}", "--antialias", "msaa", "-o",
                     os.path.join(tmp, "m", "f_####.png")])),
                ("f3d 4.0 fxaa", lambda: _f3d(model, os.path.join(tmp, "f3d_fxaa"), "fxaa")),
                ("f3d 4.0 no AA", lambda: _f3d(model, os.path.join(tmp, "f3d_none"), "none"))):
            if name.startswith("f3d") and not F3D_PY.exists():
                continue
            wall, cpu = fn()
            old = runs.get(name, (float("inf"), float("inf")))
            runs[name] = (min(old[0], wall), min(old[1], cpu))
    if not F3D_PY.exists():
        print("  note: f3d is not installed (make f3d-peer); animbake only")
    print(f"  (load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs; CPU = user + "
          "system seconds of the process)")
    for name, (wall, cpu) in runs.items():
        vs = ""
        if "f3d 4.0 fxaa" in runs and name.startswith("animbake"):
            fw, fc = runs["f3d 4.0 fxaa"]
            vs = f"   f3d (fxaa) / this: wall {fw / wall:.2f}x, CPU {fc / cpu:.2f}x"
        print(f"  {name:<28} wall {wall:6.2f} s, CPU {cpu:6.2f} s, {FRAMES / wall:5.1f} fr/s{vs}")


def _split(m, ev, opts, shot, bounds):
    """Per-frame CPU ms: draw (until the GL is done), resolve/filter, readback."""
    from animbake.rendering.renderer import Renderer
    r = Renderer(m, ev, opts, bounds=bounds, shot=shot)
    ctx, tgt = r.ctx, r.target
    tot = {"draw": 0.0, "resolve": 0.0, "read": 0.0}
    clock = time.process_time
    orig = tgt.finish
    mark = {}

    def timed_finish():
        ctx.finish()
        t0 = clock()
        tot["draw"] += t0 - mark["start"]
        if tgt.method == "msaa":
            ctx.copy_framebuffer(tgt.image_fbo, tgt.fbo)
            ctx.finish()
            t1 = clock()
            tot["resolve"] += t1 - t0
            from animbake.rendering.antialias import GL_FRAMEBUFFER_SRGB
            ctx.disable_direct(GL_FRAMEBUFFER_SRGB)
            data = tgt.image_fbo.read(components=4, alignment=1)
            out = np.frombuffer(data, np.uint8).reshape(opts.height, opts.width, 4)[::-1].copy()
            tot["read"] += clock() - t1
            return out
        if tgt.method == "supersample":
            from animbake.rendering.antialias import GL_FRAMEBUFFER_SRGB, box_srgb
            ctx.disable_direct(GL_FRAMEBUFFER_SRGB)
            tgt.fbo.read_into(tgt._big, components=4, alignment=1)
            t1 = clock()
            tot["read"] += t1 - t0
            out = np.empty((opts.height, opts.width, 4), np.uint8)
            box_srgb(tgt._big, out, opts.height, opts.width, tgt.factor)
            tot["resolve"] += clock() - t1
            return out
        out = orig()
        tot["read"] += clock() - t0
        return out

    tgt.finish = timed_finish
    mark["start"] = clock()
    r.render(0)  # warm: shaders, textures
    best = None
    for _ in range(2):
        for key in tot:
            tot[key] = 0.0
        imgs = []
        for k in range(ev.times.size):
            mark["start"] = clock()
            imgs.append(r.render(k))
        n = ev.times.size
        now = {key: v / n * 1e3 for key, v in tot.items()}
        if best is None or sum(now.values()) < sum(best.values()):
            best = now
    r.release()
    return best, imgs


def _psnr(a, b):
    mse = float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean())
    return 10 * np.log10(255.0 ** 2 / mse) if mse else float("inf")


def aa_paths() -> None:
    from animbake.evaluate import Evaluation
    from animbake.io import load
    from animbake.rendering.job import RenderJob, plan_times, shot_camera
    from animbake.rendering.options import RenderOptions
    from animbake.gl.context import get_context
    header(f"render: per-frame CPU ms of each anti-aliasing path ({FRAMES} CesiumMan frames "
           f"at {SIZE}x{SIZE}, {get_context().info['GL_RENDERER']}), best of 2")
    m = load(str(SAMPLES / "CesiumMan.glb"))
    job = RenderJob(output="f_####.png", frames=f"1-{FRAMES}",
                    options=RenderOptions(width=SIZE, height=SIZE))
    times, _ = plan_times(m, job)
    shot, bounds = shot_camera(m, job)
    ev = Evaluation.create(m, job.animation, times)
    res = {}
    for label, method, samples in (("4x MSAA (blit resolve)", "msaa", 4),
                                   ("2x2 supersampled + CPU box filter", "supersample", 4),
                                   ("no anti-aliasing", "msaa", 0)):
        opts = dataclasses.replace(job.options, antialias=method, samples=samples)
        split, imgs = _split(m, ev, opts, shot, bounds)
        res[label] = imgs
        print(f"  {label:<36} {sum(split.values()):6.1f} ms: draw {split['draw']:5.1f}, "
              f"resolve {split['resolve']:5.1f}, readback {split['read']:5.1f}")
    ref = res["4x MSAA (blit resolve)"]
    for label in ("2x2 supersampled + CPU box filter", "no anti-aliasing"):
        ps = [_psnr(a, b) for a, b in zip(res[label], ref)]
        mx = max(int(np.abs(a.astype(int) - b).max()) for a, b in zip(res[label], ref))
        print(f"  {label} vs 4x MSAA: PSNR min {min(ps):.1f} dB, mean {np.mean(ps):.1f} dB, "
              f"max difference {mx} levels")


def stills(tmp: str) -> None:
    header("render: one still (--time), whole processes, best of 2: the shot camera's fit")
    big = rig("still_60k", vertices=60_000, joints=80, keys=60, duration=10.0)
    for label, model, anim, t in (("CesiumMan", SAMPLES / "CesiumMan.glb", "0", "1"),
                                  ("Fox -a Survey", SAMPLES / "Fox.glb", "Survey", "1"),
                                  ("synthetic 60k verts, 10 s", big, "0", "5")):
        cam = os.path.join(tmp, f"{label[:3]}.json")
        base = [model, "-a", anim, "--time", t]
        _animbake([*base, "-o", os.path.join(tmp, "s.png"), "--save-camera", cam])
        fitted = loaded = (float("inf"), float("inf"))
        for _ in range(2):
            f = _animbake_cpu([*base, "-o", os.path.join(tmp, "s.png")])
            ld = _animbake_cpu([*base, "-o", os.path.join(tmp, "s.png"), "--load-camera", cam])
            fitted = (min(fitted[0], f[0]), min(fitted[1], f[1]))
            loaded = (min(loaded[0], ld[0]), min(loaded[1], ld[1]))
        fit = max(fitted[1] - loaded[1], 0.0)
        print(f"  {label:<28} fitted: wall {fitted[0]:5.2f} s, CPU {fitted[1]:5.2f} s; "
              f"--load-camera: wall {loaded[0]:5.2f} s, CPU {loaded[1]:5.2f} s; the fit "
              f"{fit:.2f} s CPU ({fit / fitted[1]:.0%} of the still)")


CONFIGS = [("encode in loop, level 6", 0, 6), ("2 writer threads, level 6", 2, 6),
           ("2 writer threads, level 1", 2, 1)]


def encoding(tmp: str) -> None:
    header("render: PNG encoding, whole processes, Fox -a Run at 512x512 (frames/s)")
    model = SAMPLES / "Fox.glb"
    base = None
    for label, threads, level in CONFIGS:
        out = os.path.join(tmp, f"enc_{threads}_{level}", "f_####.png")
        wall = min(_animbake([model, "-a", "Run", "--encode-threads", threads,
                              "--png-compression", level, "-o", out]) for _ in range(2))
        n = len(os.listdir(os.path.dirname(out)))
        fps = n / wall
        base = base or fps
        print(f"  {label:<30} {n:>4} frames {wall:6.2f} s {fps:7.1f} fr/s ({fps / base:.2f}x)")


def main():
    tmp = tempfile.mkdtemp(prefix="animbake-bench-")
    try:
        versus_f3d(tmp)
        aa_paths()
        stills(tmp)
        encoding(tmp)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
