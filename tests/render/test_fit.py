"""The shot camera's fit: --fit clip|frame, the two-pass vertex search and the float32
screen equal fitting every vertex exactly, chunk invariance under --fit clip."""

import json

import numpy as np
import pytest
from PIL import Image

from animbake import defaults
from animbake.io import load
from animbake.rendering.camera import FitAccumulator
from animbake.rendering.job import RenderJob, camera_times, shot_camera
from animbake.rendering.options import RenderOptions
from gltfbuild import Builder, box_mesh, synthetic_rig
from helpers import SAMPLES, assert_clean_error

FOX = SAMPLES / "Fox.glb"


def _travelling_box(path):
    """A unit box that travels 6 m along +x over 2 s (a dance that crosses the stage)."""
    b = Builder()
    box_mesh(b, 0.5, 1.0)
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(0, "translation", [0, 2], [[0, 0, 0], [6, 0, 0]], "LINEAR")], "walk")
    return b.save(path)


def _alpha_box(png):
    a = np.asarray(Image.open(png))[..., 3] > 0
    rows, cols = np.flatnonzero(a.any(1)), np.flatnonzero(a.any(0))
    return a.shape, rows[0], rows[-1], cols[0], cols[-1]


def _still(run_cli, model, out, *extra):
    code, _, err = run_cli("render", model, "--time", "1", "--size", "96x96", "--samples", "0",
                           "--background", "transparent", "--margin", "10%", "-o", out, *extra)
    assert code == 0, err
    return _alpha_box(out)


def test_fit_frame_fills_the_frame_as_the_margin_says(run_cli, tmp_path, gl):
    box = _travelling_box(tmp_path / "box.glb")
    (h, w), r0, r1, c0, c1 = _still(run_cli, box, tmp_path / "f.png", "--fit", "frame")
    lim = max((r1 - r0 + 1) / h, (c1 - c0 + 1) / w)
    assert lim == pytest.approx(0.8, abs=0.03), f"--fit frame fills {lim:.0%}, margin 10%"
    for edge, name in ((r0, "top"), (c0, "left"), (h - 1 - r1, "bottom"), (w - 1 - c1, "right")):
        assert edge >= 0.1 * 96 - 2, f"--fit frame: the {name} edge is inside the margin"
    # the clip fit frames the whole walk: the box at t=1 is smaller and the frame less full
    (_, _), q0, q1, d0, d1 = _still(run_cli, box, tmp_path / "c.png")
    clip = max((q1 - q0 + 1) / h, (d1 - d0 + 1) / w)
    assert clip < 0.6 * lim, f"--fit clip still fills {clip:.0%} (frame: {lim:.0%})"
    # a still of a character: the same fill on the limiting side
    (h, w), r0, r1, c0, c1 = _still(run_cli, FOX, tmp_path / "fox.png", "-a", "Run",
                                    "--fit", "frame")
    assert max((r1 - r0 + 1) / h, (c1 - c0 + 1) / w) == pytest.approx(0.8, abs=0.03)


def test_fit_clip_chunks_share_one_camera(run_cli, tmp_path, gl):
    args = ["render", FOX, "-a", "Survey", "--fps", "6", "--size", "64x48", "--samples", "0"]
    cams = {}
    for frames in ("1-10", "11-20", "1-20"):
        cam = tmp_path / f"{frames}.json"
        code, _, err = run_cli(*args, "--frames", frames, "--save-camera", cam,
                               "-o", tmp_path / frames / "f_####.png")
        assert code == 0, err
        cams[frames] = json.loads(cam.read_text())
    assert cams["1-10"] == cams["11-20"] == cams["1-20"], "chunks refitted the camera"
    for n in (3, 15):
        part = "1-10" if n <= 10 else "11-20"
        assert (tmp_path / part / f"f_{n:04d}.png").read_bytes() == \
            (tmp_path / "1-20" / f"f_{n:04d}.png").read_bytes(), f"frame {n} differs"
    # --fit frame fits each chunk's own frames: the cameras differ
    code, _, err = run_cli(*args, "--frames", "1-10", "--fit", "frame", "--save-camera",
                           tmp_path / "ff.json", "-o", tmp_path / "ff" / "f_####.png")
    assert code == 0, err
    assert json.loads((tmp_path / "ff.json").read_text()) != cams["1-10"]


@pytest.mark.parametrize("turntable", [False, True])
def test_two_pass_fit_equals_fitting_every_vertex(turntable, tmp_path, monkeypatch):
    m = load(synthetic_rig(tmp_path / "rig.glb", vertices=20_000, joints=40, keys=30,
                           duration=6.0))
    job = RenderJob(output="x.png", time=1.0,
                    options=RenderOptions(width=64, height=48, turntable=turntable))
    assert camera_times(m, job).size * 20_000 > defaults.CAMERA_COARSE_POINTS, \
        "the rig must take the two passes"
    cam, bounds = shot_camera(m, job)
    monkeypatch.setattr(defaults, "CAMERA_COARSE_POINTS", 10 ** 12)  # every vertex, every time
    full, full_bounds = shot_camera(m, job)
    assert cam.to_json() == full.to_json(), "the candidates missed a limiting vertex"
    assert np.array_equal(bounds[0], full_bounds[0]) and np.array_equal(bounds[1], full_bounds[1])


@pytest.mark.parametrize("aspect", [1.0, 16 / 9])
def test_float32_screen_equals_the_float64_fit(aspect):
    rng = np.random.default_rng(3)
    pts = (rng.normal(size=(50_000, 3)) * [0.3, 1.7, 0.6] + [5, -2, 1]).astype(np.float32)
    pts[::7] = pts[1]  # ties: many copies of one point
    a32, a64 = (FitAccumulator(aspect, 30.0, 15.0, 0.05) for _ in range(2))
    for block in np.array_split(pts, 5):
        a32.add(block)
        a64.add(block.astype(np.float64))
    size = (int(64 * aspect), 64)
    assert a32.camera(size).to_json() == a64.camera(size).to_json()
    assert all(np.array_equal(x, y) for x, y in zip(a32.bounds(), a64.bounds()))


@pytest.mark.parametrize("extra", [["--load-camera", "cam.json"], ["--camera", "0"]])
def test_fit_frame_with_a_given_camera_is_a_usage_error(extra, run_cli, tmp_path):
    code, out, err = run_cli("render", FOX, "--time", "0", "--fit", "frame",
                             "-o", tmp_path / "a.png", *extra)
    assert_clean_error(code, out, err, "--fit frame", 2)
    assert list(tmp_path.iterdir()) == []


def test_batch_fit_frame_fits_once_and_chunks_load_it(tmp_path):
    """A chunked --fit frame render: the camera task fits the frames asked for (it keeps
    --frames and --fit); every chunk loads its file without --fit (the camera is given)."""
    from animbake import modelcache as cache
    from animbake.batch.jobs import Job
    from animbake.batch.plan import plan
    from animbake.cli.batch import parse_job
    job = Job("render", (str(FOX), "-a", "Walk", "--fps", "12", "--frames", "2-9", "--fit",
                         "frame", "-o", str(tmp_path / "w.gif"), "--size", "64x64"), "j:1")
    tasks = plan([job], parse_job, cache.load, workers=2, chunk=4)
    cam, chunks = tasks[0], [t for t in tasks[1:] if t.kind == "command"]
    assert "--camera-only" in cam.argv and cam.argv[cam.argv.index("--frames") + 1] == "2-9" \
        and cam.argv[cam.argv.index("--fit") + 1] == "frame", cam.argv
    assert chunks and all("--fit" not in t.argv and "--load-camera" in t.argv for t in chunks), \
        [t.argv for t in chunks]
