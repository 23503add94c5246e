"""Planning a render (frames, outputs, colours, the shot camera, batch chunks) needs no
OpenGL: it runs in a process where importing moderngl fails."""

import json
import subprocess
import sys
from pathlib import Path

from helpers import SAMPLES

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = r"""
import json, sys
sys.modules["moderngl"] = None          # any "import moderngl" now raises ImportError
sys.path.insert(0, sys.argv[3])
from animbake import modelcache as cache
from animbake.batch.jobs import Job
from animbake.batch.plan import plan
from animbake.cli.batch import parse_job
from animbake.io import load
from animbake.rendering.job import (RenderJob, default_output, parse_color, plan_times,
                                 shot_camera)
from animbake.rendering.options import RenderOptions
from animbake.rendering.output import output_kind

fox, out = sys.argv[1], sys.argv[2]
m = load(fox)
job = RenderJob(output=out + "/w_####.png", animation="Walk", fps=12, frames="2-9x2",
                options=RenderOptions(width=64, height=48))
times, nums = plan_times(m, job)
cam, bounds = shot_camera(m, job)
jobs = [Job("render", (fox, "-a", "Walk", "--fps", "12", "-o", out + "/w.gif"), "j:1")]
tasks = plan(jobs, parse_job, cache.load, workers=2, chunk=4)
print(json.dumps({
    "nums": nums, "times": [round(float(t), 6) for t in times],
    "kind": output_kind(job.output, len(nums)), "default": default_output(fox),
    "color": parse_color("#ff8000"), "camera": cam.to_json()["size"],
    "bounds_ok": bool((bounds[1] > bounds[0]).all()),
    "tasks": [t.argv[-1] for t in tasks if "--frames" in t.argv],
    "gl_loaded": [k for k in sys.modules if k.startswith((
        "glcontext", "animbake.gl.context", "animbake.gl.deformer", "animbake.gl.gpu_mesh",
        "animbake.rendering.renderer", "animbake.rendering.antialias"))],
}))
"""


def test_render_and_batch_planning_import_no_moderngl(tmp_path):
    r = subprocess.run([sys.executable, "-c", SCRIPT, str(SAMPLES / "Fox.glb"), str(tmp_path),
                        str(ROOT)], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, f"planning needed OpenGL:\n{r.stderr}"
    got = json.loads(r.stdout)
    assert got["nums"] == [2, 4, 6, 8], got
    assert got["times"] == [round(n / 12, 6) for n in (1, 3, 5, 7)], got
    assert got["kind"] == "sequence" and got["default"] == "Fox_frames/Fox_####.png", got
    assert got["color"] == [1.0, 128 / 255, 0.0, 1.0], got
    assert got["camera"] == [64, 48] and got["bounds_ok"], got
    # Walk at 12 fps is 10 frames, and loops: the GIF takes 9 (the 10th is the 1st), chunks of 4
    assert got["tasks"] == ["1-4", "5-8", "9"], got
    assert got["gl_loaded"] == [], f"GL modules imported while planning: {got['gl_loaded']}"
    assert not list(tmp_path.iterdir()), "planning wrote files"
