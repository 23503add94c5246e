"""GPU path: render frames/s at 512x512 and transform-feedback skinning
throughput, side by side with the CPU path, on the same rigs."""

from __future__ import annotations

import time

import numpy as np

from common import SAMPLES, best_of, header, rig

from animbake.errors import GLUnavailableError
from animbake.evaluate import Evaluation, clip_range
from animbake.io import load
from animbake.skin.deformer import deform
from animbake.gl.context import gl_info
from animbake.rendering.renderer import Renderer, RenderOptions
from animbake.skin.deformer import deform_gpu

FRAMES = 60


def models():
    return [("CesiumMan.glb", str(SAMPLES / "CesiumMan.glb"), "all"),
            ("Fox.glb", str(SAMPLES / "Fox.glb"), "Run"),
            ("synthetic 100k v/60 j",
             rig("synthetic_100k", vertices=100_000, joints=60), "0")]


def render_fps(m, ev, cpu_skinning: bool) -> float:
    r = Renderer(m, ev, RenderOptions(width=512, height=512, cpu_skinning=cpu_skinning))
    try:
        r.render(0)  # warm-up: shader compile, first upload
        t = time.perf_counter()
        for k in range(ev.times.size):
            r.render(k)
        return ev.times.size / (time.perf_counter() - t)
    finally:
        r.release()


def main():
    header("GPU: render at 512x512 (4x MSAA) and transform-feedback skinning")
    gi = gl_info()
    if not gi["available"]:
        print(f"skipped: {gi['error']}")
        return
    print(f"OpenGL: {gi['renderer']} / {gi['version']}")
    print(f"{'model':<24} {'verts':>7} | {'render fr/s':>11} {'(CPU skin)':>10} {'speed-up':>8} | "
          f"{'TF Mv/s':>8} {'CPU Mv/s':>8}")
    for label, path, anim in models():
        m = load(path)
        s, e = clip_range(m, anim)
        ev = Evaluation.create(m, anim, np.linspace(s, e, FRAMES))
        nverts = sum(p.vertex_count for i in ev.instances for p in m.meshes[i.mesh].primitives)
        gpu_fps = render_fps(m, ev, False)
        cpu_fps = render_fps(m, ev, True)
        deform_gpu(ev, ev.instances[0])  # warm-up
        t_gpu = best_of(lambda: [deform_gpu(ev, i) for i in ev.instances], 2)
        t_cpu = best_of(lambda: [deform(ev, i) for i in ev.instances], 2)
        print(f"{label:<24} {nverts:>7} | {gpu_fps:>11.1f} {cpu_fps:>10.1f} "
              f"{gpu_fps / cpu_fps:>7.2f}x | {nverts * FRAMES / t_gpu / 1e6:>8.1f} "
              f"{nverts * FRAMES / t_cpu / 1e6:>8.1f}")


if __name__ == "__main__":
    try:
        main()
    except GLUnavailableError as e:
        print(f"skipped: {e}")
