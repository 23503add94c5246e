"""Render throughput as a user sees it (issue 9): whole ``animbake render``
processes writing a PNG sequence at 512x512 (4x MSAA), PNG encoding in the
render loop (before) and on writer threads (after), zlib level 6 (the
default) and 1; plus the per-frame encode time and file size of each level."""

from __future__ import annotations

import io
import os
import shutil
import subprocess
import sys
import tempfile
import time

from common import SAMPLES, header

CASES = [("CesiumMan.glb", "all"), ("Fox.glb", "Run")]
CONFIGS = [("before: encode in loop, level 6", 0, 6),
           ("after: 2 writer threads, level 6", 2, 6),
           ("after: 2 writer threads, level 1", 2, 1)]


def _run(args) -> float:
    t = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "animbake", "render", *args, "-q"],
                       capture_output=True, text=True)
    if r.returncode:
        raise RuntimeError(r.stderr.strip())
    return time.perf_counter() - t


def _encode_figures(model: str, anim: str) -> str:
    from PIL import Image

    from animbake.evaluate import Evaluation
    from animbake.io import load
    from animbake.rendering.job import RenderJob, plan_times, shot_camera
    from animbake.rendering.renderer import Renderer, RenderOptions
    m = load(model)
    job = RenderJob(animation=anim, output="x_####.png", options=RenderOptions())
    times, _ = plan_times(m, job)
    times = times[:8]
    cam, bounds = shot_camera(m, job)
    r = Renderer(m, Evaluation.create(m, anim, times), job.options, bounds=bounds, shot=cam)
    frames = [r.render(k) for k in range(times.size)]
    t = time.perf_counter()
    for k in range(times.size):
        r.render(k)
    draw = (time.perf_counter() - t) / times.size
    r.release()
    out = []
    for level in (6, 1):
        t = time.perf_counter()
        size = 0
        for px in frames:
            b = io.BytesIO()
            Image.fromarray(px, "RGBA").save(b, format="PNG", compress_level=level)
            size += b.tell()
        out.append(((time.perf_counter() - t) / len(frames), size / len(frames)))
    (e6, s6), (e1, s1) = out
    return (f"draw+resolve+readback {draw * 1e3:.1f} ms, encode level 6 {e6 * 1e3:.1f} ms "
            f"({s6 / 1024:.0f} KiB), level 1 {e1 * 1e3:.1f} ms ({s1 / 1024:.0f} KiB): "
            f"level 1 {e6 / e1:.2f}x faster, files {s1 / s6 - 1:+.0%}")


def main():
    header("render: whole processes, PNG sequence at 512x512, 4x MSAA (frames/s)")
    tmp = tempfile.mkdtemp(prefix="animbake-bench-")
    try:
        for name, anim in CASES:
            model = str(SAMPLES / name)
            start = _run([model, "-a", anim, "--frames", "1", "-o", os.path.join(tmp, "s.png")])
            print(f"{name} -a {anim}: start-up + 1 frame {start:.2f} s; "
                  f"{_encode_figures(model, anim)}")
            base = None
            for label, threads, level in CONFIGS:
                out = os.path.join(tmp, f"{name}_{threads}_{level}", "f_####.png")
                wall = min(_run([model, "-a", anim, "--encode-threads", str(threads),
                                 "--png-compression", str(level), "-o", out]) for _ in range(2))
                n = len(os.listdir(os.path.dirname(out)))
                fps = n / wall
                base = base or fps
                print(f"  {label:<36} {n:>4} frames {wall:6.2f} s {fps:7.1f} fr/s "
                      f"({fps / base:.2f}x)")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
