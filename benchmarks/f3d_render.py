"""The render benchmark's peer: f3d 4.0 (its own venv: ``make f3d-peer``) writing the
frames ``animbake render MODEL --frames 1-N -o DIR/f_####.png`` writes.

Run by benchmarks/bench_render.py with the f3d venv's Python, timed as a whole process::

    python f3d_render.py MODEL OUTDIR FRAMES FPS SIZE AA     (AA: none, fxaa, ssaa)

Frame n is the animation at time (n - 1) / FPS from its start, as in animbake.
"""

import os
import sys

import f3d


def main():
    model, out, frames, fps, size, aa = sys.argv[1:7]
    frames, fps, size = int(frames), float(fps), int(size)
    f3d.Log.set_verbose_level(f3d.Log.VerboseLevel.QUIET)
    eng = f3d.Engine.create_egl()
    eng.options["render.effect.antialiasing.mode"] = aa
    eng.window.size = (size, size)
    eng.scene.add(model)
    anim = eng.scene.animation
    t0 = anim.get_time_range()[0]
    os.makedirs(out, exist_ok=True)
    for n in range(1, frames + 1):
        anim.load_time(t0 + (n - 1) / fps)
        eng.window.render_to_image().save(os.path.join(out, f"f_{n:04d}.png"))


if __name__ == "__main__":
    main()
