"""The shot's camera, framing, default outputs, option
checks, GIF delays, flat memory, writer threads, failures that leave nothing."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from animbake.io import load
from animbake.rendering.job import RenderJob, plan_times, run, shot_camera
from animbake.rendering.renderer import Renderer, RenderOptions
from animbake.evaluate import Evaluation
from helpers import SAMPLE_FILES, SAMPLES, assert_clean_error

FOX = SAMPLES / "Fox.glb"
CESIUM = SAMPLES / "CesiumMan.glb"
SMALL = ["--size", "64x48"]


def _bytes(folder):
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


# -- the camera is a property of the shot ------------------------------------------

@pytest.mark.parametrize("extra", [[], ["--turntable"]], ids=["orbit", "turntable"])
def test_chunks_give_byte_identical_frames(extra, run_cli, tmp_path, gl):
    """Frame N is the same PNG in the full range, in any chunk, and alone."""
    args = ["render", FOX, "-a", "Survey", "--fps", "6", *SMALL, *extra]
    code, _, err = run_cli(*args, "-o", tmp_path / "full" / "f_####.png")
    assert code == 0, err
    full = _bytes(tmp_path / "full")
    assert len(full) == 22  # ceil(3.4167 * 6) + 1
    for chunk in ("1-7", "8-15", "16-22"):
        code, _, err = run_cli(*args, "--frames", chunk, "-o", tmp_path / "chunks" / "f_####.png")
        assert code == 0, err
    assert _bytes(tmp_path / "chunks") == full, "chunked frames differ from the full render"
    code, _, err = run_cli(*args, "--frames", "13", "-o", tmp_path / "alone" / "f_####.png")
    assert code == 0, err
    assert _bytes(tmp_path / "alone") == {"f_0013.png": full["f_0013.png"]}
    if not extra:  # a --time still at frame 13's time is frame 13, whatever its --fps
        code, _, err = run_cli(*args, "--time", repr(12 / 6), "--fps", "24",
                               "-o", tmp_path / "still.png")
        assert code == 0, err
        assert (tmp_path / "still.png").read_bytes() == full["f_0013.png"]
    # --start/--end select frames, never the framing: frame at t = 1.0 s is frame 7
    code, _, err = run_cli(*args, "--start", "1", "--end", "2",
                           "-o", tmp_path / "range" / "f_####.png")
    assert code == 0, err
    assert (tmp_path / "range" / "f_0001.png").read_bytes() == full["f_0007.png"]


def test_library_chunks_reuse_one_context(tmp_path, gl):
    """The batch worker's use: one process, one GL context, one shot, many chunks."""
    from animbake.gl.context import get_context
    m = load(str(FOX))
    job = RenderJob(output=str(tmp_path / "a" / "f_####.png"), animation="Walk", fps=8,
                    options=RenderOptions(width=48, height=48))
    shot = shot_camera(m, job)
    run(m, job, shot=shot)
    ctx = get_context()
    for chunk in ("1-2", "3-7"):
        job.output, job.frames = str(tmp_path / "b" / "f_####.png"), chunk
        run(m, job, shot=shot)
        assert get_context() is ctx
    assert _bytes(tmp_path / "b") == _bytes(tmp_path / "a")


def _silhouettes(path, anim, turntable=False, size=(96, 72)):
    m = load(path)
    job = RenderJob(output="x_####.png", animation=anim, fps=8,
                    options=RenderOptions(width=size[0], height=size[1], samples=0,
                                          background=(0, 0, 0, 0), turntable=turntable))
    times, _ = plan_times(m, job)
    cam, bounds = shot_camera(m, job)
    r = Renderer(m, Evaluation.create(m, anim, times), job.options, bounds=bounds, shot=cam)
    try:
        return [r.render(k)[..., 3] > 0 for k in range(times.size)]
    finally:
        r.release()


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: p.split("samples/")[-1])
def test_framing_fills_the_frame_and_cuts_nothing(path, gl):
    """The union of the silhouettes reaches the 5% margin on the limiting side; no frame
    touches the border."""
    for anim in ("0", "all"):
        masks = _silhouettes(path, anim)
        for k, a in enumerate(masks):
            border = np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])
            assert a.any() and not border.any(), f"-a {anim} frame {k + 1}: cut at the border"
        u = np.logical_or.reduce(masks)
        rows, cols = np.flatnonzero(u.any(1)), np.flatnonzero(u.any(0))
        fill = max((rows[-1] - rows[0] + 1) / u.shape[0], (cols[-1] - cols[0] + 1) / u.shape[1])
        assert 0.85 <= fill <= 0.92, f"-a {anim}: the clip fills {fill:.0%} of the frame"


def test_turntable_framing_cuts_nothing(gl):
    for k, a in enumerate(_silhouettes(str(FOX), "Walk", turntable=True)):
        border = np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])
        assert a.any() and not border.any(), f"turntable frame {k + 1} is cut"


def test_margin_option(run_cli, tmp_path, gl):
    def fill(margin):
        out = tmp_path / f"m{margin}" / "f_####.png"
        code, _, err = run_cli("render", FOX, "-a", "Walk", "--fps", "6", "--size", "96x96",
                               "--samples", "0", "--background", "transparent",
                               "--margin", margin, "-o", out)
        assert code == 0, err
        a = np.logical_or.reduce([np.asarray(Image.open(p))[..., 3] > 0
                                  for p in out.parent.iterdir()])
        cols, rows = np.flatnonzero(a.any(0)), np.flatnonzero(a.any(1))
        return max(cols[-1] - cols[0] + 1, rows[-1] - rows[0] + 1) / 96
    assert fill("0.25") == pytest.approx(0.5, abs=0.03)
    assert fill("5%") == pytest.approx(0.9, abs=0.03)


def test_save_and_load_camera(run_cli, tmp_path, gl):
    cam = tmp_path / "cam.json"
    code, _, err = run_cli("render", FOX, "-a", "Walk", "--fps", "6", "--turntable", *SMALL,
                           "-o", tmp_path / "a" / "f_####.png", "--save-camera", cam)
    assert code == 0, err
    doc = json.loads(cam.read_text())
    assert doc["version"] == 1 and doc["projection"] == "perspective"
    assert doc["size"] == [64, 48] and doc["near"] > 0 and doc["far"] > doc["near"]
    assert len(doc["position"]) == 3 and len(doc["target"]) == 3 and len(doc["up"]) == 3
    assert doc["yfov"] == 35.0 and doc["orbit"]["period"] == pytest.approx(6 / 6)
    # the same camera loaded gives the same frames, also for another clip of the model
    code, _, err = run_cli("render", FOX, "-a", "Walk", "--fps", "6", *SMALL,
                           "-o", tmp_path / "b" / "f_####.png", "--load-camera", cam)
    assert code == 0, err
    assert _bytes(tmp_path / "b") == _bytes(tmp_path / "a")
    code, _, err = run_cli("render", FOX, "-a", "Run", "--fps", "6", *SMALL,
                           "-o", tmp_path / "c.gif", "--load-camera", cam)
    assert code == 0, err


@pytest.mark.parametrize("doc,contains", [
    ("not json", "not JSON"),
    ('{"version": 2}', "version 2"),
    ('{"version": 1, "position": [0, 0], "target": [0, 0, 0], "up": [0, 1, 0]}', "'position'"),
    ('{"version": 1, "position": [0, 0, 5], "target": [0, 0, 5], "up": [0, 1, 0], '
     '"yfov": 35, "near": 0.1, "far": 10}', "same point"),
    ('{"version": 1, "position": [0, 0, 5], "target": [0, 0, 0], "up": [0, 0, 1], '
     '"yfov": 35, "near": 0.1, "far": 10}', "parallel"),
    ('{"version": 1, "position": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], '
     '"yfov": 200, "near": 0.1, "far": 10}', "'yfov'"),
    ('{"version": 1, "position": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], '
     '"yfov": 35, "near": 1, "far": 0.5}', "'far'"),
    ('{"version": 1, "position": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], '
     '"yfov": 35, "near": 0.1, "far": 10, "orbit": {"start": 0, "period": 0}}', "'period'"),
])
def test_load_camera_errors(doc, contains, run_cli, tmp_path):
    cam = tmp_path / "cam.json"
    cam.write_text(doc)
    code, out, err = run_cli("render", FOX, "--load-camera", cam, "-o", tmp_path / "x.gif",
                             *SMALL)
    assert_clean_error(code, out, err, contains, 1)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cam.json"]


# -- the usage lines work as typed ----------------------------------------------------

def test_default_output_is_a_png_sequence_in_the_current_folder(run_cli, tmp_path,
                                                                 monkeypatch, gl):
    import shutil
    shutil.copy(FOX, tmp_path / "Fox.glb")
    monkeypatch.chdir(tmp_path)
    code, _, err = run_cli("render", "Fox.glb", "-a", "Walk", "--fps", "4", *SMALL)
    assert code == 0, err
    names = sorted(p.name for p in (tmp_path / "Fox_frames").iterdir())
    assert names == [f"Fox_{n:04d}.png" for n in range(1, 5)]
    assert "Fox_frames/Fox_####.png" in err and "wrote" in err
    assert (tmp_path / "Fox.glb").read_bytes() == FOX.read_bytes(), "the input is untouched"
    # an existing output is replaced (atomically: no temporary file left)
    (tmp_path / "Fox_frames" / "Fox_0001.png").write_bytes(b"old")
    code, _, err = run_cli("render", "Fox.glb", "-a", "Walk", "--fps", "4", *SMALL)
    assert code == 0, err
    assert (tmp_path / "Fox_frames" / "Fox_0001.png").read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in (tmp_path / "Fox_frames").iterdir()) == names
    assert sorted(p.name for p in tmp_path.iterdir()) == ["Fox.glb", "Fox_frames"]


def test_note_suggests_animation_all(run_cli, tmp_path, gl):
    code, _, err = run_cli("render", CESIUM, "--time", "0", "-o", tmp_path / "a.png", *SMALL)
    assert code == 0, err
    notes = [ln for ln in err.splitlines() if ln.startswith("note:")]
    assert len(notes) == 1 and "moves 1 of the 19 nodes" in notes[0] \
        and "--animation all" in notes[0], err
    for args in (["-a", "0"], ["-a", "all"]):  # chosen explicitly: no note
        code, _, err = run_cli("render", CESIUM, *args, "--time", "0", "-o",
                               tmp_path / "b.png", *SMALL)
        assert code == 0 and "note:" not in err, err
    code, _, err = run_cli("render", FOX, "--time", "0", "-o", tmp_path / "c.png", *SMALL)
    assert code == 0 and "note:" not in err, err


def test_contact_sheet_with_output_tiles_12_frames(run_cli, tmp_path, gl):
    sheet = tmp_path / "sheet.png"
    code, _, err = run_cli("render", FOX, "-a", "Survey", "--fps", "10", "--size", "32x32",
                           "--samples", "0", "-o", tmp_path / "s.gif", "--contact-sheet", sheet)
    assert code == 0, err
    # 36 frames on the grid; Survey ends in its first pose: the looping GIF drops the 36th
    assert Image.open(tmp_path / "s.gif").n_frames == 35
    label = 14
    assert Image.open(sheet).size == (4 * 32, 3 * (32 + label)), "12 tiles, 4 x 3"
    code, _, err = run_cli("render", FOX, "-a", "Survey", "--fps", "10", "--size", "32x32",
                           "--samples", "0", "--frames", "1-5", "-o", tmp_path / "f_####.png",
                           "--contact-sheet", sheet)
    assert code == 0, err
    assert Image.open(sheet).size == (3 * 32, 2 * (32 + label)), "the 5 --frames, 3 x 2"


# -- options a script can trust ---------------------------------------------------------

@pytest.mark.parametrize("args,contains", [
    (["--camera", "0", "--yaw", "10"], "--yaw"),
    (["--camera", "0", "--turntable"], "--turntable"),
    (["--turntable", "--time", "0.5", "-o", "a.png"], "--turntable"),
    (["--background", "transparent", "-o", "a.mp4"], "no alpha"),
    (["-o", "a_####.gif"], "pattern"),
    (["-o", "a_%04d.mp4"], "pattern"),
    (["--contact-sheet", "s_####.png", "-o", "a.gif"], "pattern"),
    (["-a", "Walk", "--time", "5", "-o", "a.png"], "outside the clip"),
    (["-a", "Walk", "--end", "5", "-o", "a.gif"], "past the clip's end"),
    (["-a", "Walk", "--start", "-1", "-o", "a.gif"], "outside the clip"),
    (["--samples", "3", "-o", "a.gif"], "power of two"),
    (["--samples", "-1", "-o", "a.gif"], "--samples"),
    (["--yaw", "inf", "-o", "a.gif"], "--yaw"),
    (["--yaw", "nan", "-o", "a.gif"], "--yaw"),
    (["--pitch", "91", "-o", "a.gif"], "--pitch"),
    (["--distance", "0", "-o", "a.gif"], "--distance"),
    (["--distance", "inf", "-o", "a.gif"], "--distance"),
    (["--zoom", "nan", "-o", "a.gif"], "--zoom"),
    (["--zoom", "2", "--distance", "5", "-o", "a.gif"], "--zoom"),
    (["--margin", "0.6", "-o", "a.gif"], "--margin"),
    (["--margin", "abc", "-o", "a.gif"], "--margin"),
    (["--fps", "inf", "-o", "a.gif"], "--fps"),
    (["--fps", "120", "-o", "a.gif"], "100 fps"),
    (["--time", "nan", "-o", "a.png"], "--time"),
    (["--png-compression", "10", "-o", "a.gif"], "--png-compression"),
    (["--size", "16384x16384", "-o", "a.gif"], "pixel samples"),
    (["--size", "20000x20", "-o", "a.gif"], "--size"),
    (["--load-camera", "c.json", "--zoom", "2", "-o", "a.gif"], "--load-camera"),
    (["--save-camera", "c.txt", "-o", "a.gif"], ".json"),
])
def test_meaningless_or_out_of_range_options_exit_2(args, contains, run_cli, tmp_path,
                                                    monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli("render", FOX, *SMALL, *args)
    assert_clean_error(code, out, err, contains, 2)
    assert list(tmp_path.iterdir()) == [], "nothing written on error"


def test_samples_above_the_context_limit_warns_with_the_count_used(run_cli, tmp_path, gl):
    most = int(gl.info["GL_MAX_SAMPLES"])
    code, _, err = run_cli("render", FOX, "--time", "0", "--samples", str(most * 4),
                           "-o", tmp_path / "a.png", *SMALL)
    assert code == 0, err
    assert f"warning: --samples {most * 4}: this OpenGL supports at most {most}; using " \
        f"{most}" in err
    assert f"{most}x MSAA" in err or f"{most}x supersampled" in err, err


def test_json_report_carries_the_warnings(run_cli, tmp_path, gl):
    """A script reading JSON cannot see stderr: warnings and notes are in the JSON, once
    per kind with a count."""
    code, out, err = run_cli("render", CESIUM, "--fps", "4", "--samples", "64", "--json",
                             "-o", tmp_path / "a.gif", *SMALL)
    assert code == 0 and err == "", err
    doc = json.loads(out)
    # 9 frames on the grid, the last left out: the clip loops (a looping GIF)
    assert doc["files"] == [str(tmp_path / "a.gif")] and doc["frames"] == 8
    assert doc["camera"]["version"] == 1 and doc["size"] == [64, 48]
    levels = [(w["level"], w["kind"], w["count"]) for w in doc["warnings"]]
    assert ("warning", "samples-clamped", 1) in levels
    assert ("note", "animation-all", 1) in levels
    assert ("note", "gif-delays", 1) not in levels  # 4 fps = 250 ms: whole 10 ms units
    assert ("note", "loop-frame", 1) in levels


# -- GIF delays ---------------------------------------------------------------------------

@pytest.mark.parametrize("fps,expect", [(30, [30, 40, 30, 30, 40]), (60, [20, 10, 20, 20, 10]), (50, [20, 20])])
def test_gif_delays_keep_the_total_time(fps, expect, run_cli, tmp_path, gl):
    out = tmp_path / "a.gif"
    code, _, err = run_cli("render", FOX, "-a", "Run", "--fps", fps, "--size", "32x32",
                           "--samples", "0", "-o", out)
    assert code == 0, err
    im = Image.open(out)
    delays = []
    for k in range(im.n_frames):
        im.seek(k)
        delays.append(im.info["duration"])
    n = len(delays)
    assert delays[:len(expect)] == expect, delays[:6]
    assert abs(sum(delays) - n * 1000 / fps) <= 5, f"total {sum(delays)} ms for {n} frames"
    if fps == 50:
        assert "note: GIF stores delays" not in err
    else:
        assert f"note: GIF stores delays in 10 ms units: {fps} fps" in err, err


# -- memory and writer threads --------------------------------------------------------------

def _peak_rss_mb(args):
    p = subprocess.Popen([sys.executable, "-m", "animbake", "render", *map(str, args)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(p.pid, 0)
    err = p.stderr.read().decode()
    p.stderr.close()
    assert os.waitstatus_to_exitcode(status) == 0, err
    return usage.ru_maxrss / 1024


@pytest.mark.parametrize("out", ["a.gif", "a.webp", "a.apng", "a.mp4", "f/a_####.png"])
def test_peak_memory_does_not_grow_with_the_frame_count(out, tmp_path, gl):
    """5x the frames (of 400 KB each) must not cost 5x the memory: under 15 MB more."""
    base = [FOX, "-a", "Run", "--size", "320x320", "--samples", "0", "-q", "-o", tmp_path / out]
    few = _peak_rss_mb(base + ["--fps", "20"])    # 25 frames
    many = _peak_rss_mb(base + ["--fps", "100"])  # 117 frames (92 more: 37 MB if kept)
    assert many - few < 15, f"{out}: {few:.0f} MB for 25 frames, {many:.0f} MB for 117"


def test_writer_threads_and_compression_keep_bytes_deterministic(tmp_path, gl):
    m = load(str(FOX))
    outs = {}
    for threads, level in ((0, 6), (2, 6), (4, 6), (2, 1)):
        folder = tmp_path / f"t{threads}_l{level}"
        job = RenderJob(output=str(folder / "f_####.png"), animation="Walk", fps=12,
                        threads=threads, png_compression=level,
                        options=RenderOptions(width=64, height=64))
        run(m, job)
        outs[threads, level] = _bytes(folder)
    assert outs[0, 6] == outs[2, 6] == outs[4, 6], "bytes depend on thread timing"
    fast = outs[2, 1]
    assert fast.keys() == outs[0, 6].keys()
    for name, data in fast.items():
        assert data != outs[0, 6][name]
        assert np.array_equal(np.asarray(Image.open(folder / name)),
                              np.asarray(Image.open(tmp_path / "t0_l6" / name)))
        assert b"tIME" not in data, "no timestamps in PNGs"


# -- failures that used to leave broken output --------------------------------------------

def _fake_ffmpeg(tmp_path, body):
    exe = tmp_path / "fake-ffmpeg"
    exe.write_text("#!/bin/sh\n" + body)
    exe.chmod(0o755)
    return str(exe)


@pytest.mark.parametrize("body,contains", [
    # the reported case: ffmpeg exits 0 but the file has no moov box (truncated)
    ('for a; do out="$a"; done; cat > /dev/null; printf "\\0\\0\\0\\020ftypisom\\0\\0\\0\\0"'
     ' > "$out"; exit 0\n', "no 'moov' box"),
    ('cat > /dev/null; echo "No space left on device" >&2; exit 1\n', "exit status 1"),
    ('echo "Error writing trailer: No space left on device" >&2; exit 1\n', "encoder"),
])
def test_mp4_encoder_failure_leaves_nothing(body, contains, run_cli, tmp_path, monkeypatch):
    import imageio_ffmpeg
    monkeypatch.setattr(imageio_ffmpeg, "get_ffmpeg_exe", lambda: _fake_ffmpeg(tmp_path, body))
    out = tmp_path / "o" / "a.mp4"
    code, o, err = run_cli("render", FOX, "-a", "Walk", *SMALL, "-o", out)
    assert_clean_error(code, o, err, contains, 1)
    assert "wrote" not in err and list((tmp_path / "o").iterdir()) == []


@pytest.fixture
def tiny_disk(tmp_path):
    """A 64 KB tmpfs (needs root and mount permission; skipped, saying so, otherwise)."""
    d = tmp_path / "disk"
    d.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(d)],
                       capture_output=True, text=True)
    if r.returncode:
        pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip()}); the injected "
                    "failure tests cover the same paths")
    yield d
    subprocess.run(["umount", str(d)], check=True)


@pytest.mark.parametrize("out", ["a.mp4", "a.gif", "a.webp", "a.apng"])
def test_single_file_output_on_a_full_disk(out, tiny_disk, gl):
    r = subprocess.run([sys.executable, "-m", "animbake", "render", str(FOX), "-a", "Survey",
                        "--size", "320x240", "--fps", "30", "-o", str(tiny_disk / out)],
                       capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    assert r.stderr.count("error:") == 1 and "wrote" not in r.stderr, r.stderr
    assert "nothing was written" in r.stderr
    assert os.listdir(tiny_disk) == [], "no file, no temporary file"


def test_png_sequence_on_a_full_disk_says_which_frames_were_written(tiny_disk, gl):
    r = subprocess.run([sys.executable, "-m", "animbake", "render", str(FOX), "-a", "Survey",
                        "--size", "200x200", "--fps", "10", "-o", str(tiny_disk / "f_####.png")],
                       capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    line = r.stderr.strip().splitlines()[-1]
    on_disk = sorted(int(n[2:6]) for n in os.listdir(tiny_disk))
    assert on_disk and on_disk == list(range(1, len(on_disk) + 1)), on_disk
    assert f"frames 1-{on_disk[-1]} ({len(on_disk)} of 36) were written" in line, line
    assert "No space left" in line


def test_png_sequence_failing_mid_way_names_the_frames_written(run_cli, tmp_path, monkeypatch,
                                                               gl):
    import errno

    from animbake.fsutil import atomic_path
    from animbake.rendering import output
    real = output.write_bytes

    def failing(path, data, inputs=()):
        if path.endswith("0019.png"):  # the disk fills up while frame 19 is written
            with atomic_path(path, inputs):
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(path, data, inputs)
    monkeypatch.setattr(output, "write_bytes", failing)
    code, o, err = run_cli("render", FOX, "-a", "Survey", "--fps", "8.5", *SMALL,
                           "-o", tmp_path / "f_####.png")
    assert_clean_error(code, o, err, "frames 1-18 (18 of 31) were written", 1)
    assert len(list(tmp_path.iterdir())) == 18


@pytest.mark.parametrize("ext", ["gif", "webp", "apng"])
def test_streamed_animations_keep_transparency_and_read_back(ext, run_cli, tmp_path, gl):
    out = tmp_path / f"t.{ext}"
    code, _, err = run_cli("render", FOX, "-a", "Walk", "--fps", "6", *SMALL,
                           "--background", "transparent", "-o", out)
    assert code == 0, err
    im = Image.open(out)
    assert im.n_frames == 5 and im.size == (64, 48)  # 6 on the grid, the loop's last dropped
    for k in range(im.n_frames):
        im.seek(k)
        a = np.asarray(im.convert("RGBA"))[..., 3]
        assert a[0, 0] == 0 and 0.05 < (a > 0).mean() < 0.6, f"{ext} frame {k}"
    if ext != "webp":  # an independent decoder (ffmpeg has no animated-WebP demuxer)
        import imageio_ffmpeg
        n, _ = imageio_ffmpeg.count_frames_and_secs(str(out))
        assert n == 5, f"ffmpeg decodes {n} frames of {out.name}"


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: p.split("samples/")[-1])
def test_every_sample_renders_each_frame_alone_as_in_the_full_range(path, gl):
    """Skins, morphs, rigid motion: a frame's pixels never depend on its neighbours."""
    m = load(path)
    job = RenderJob(output="x_####.png", animation="all", fps=5,
                    options=RenderOptions(width=40, height=32))
    times, _ = plan_times(m, job)
    cam, bounds = shot_camera(m, job)
    r = Renderer(m, Evaluation.create(m, "all", times), job.options, bounds=bounds, shot=cam)
    full = [r.render(k) for k in range(times.size)]
    r.release()
    for k in sorted({0, times.size // 2, times.size - 1}):
        one = Renderer(m, Evaluation.create(m, "all", times[k:k + 1]), job.options,
                       bounds=bounds, shot=cam)
        px = one.render(0)
        one.release()
        assert np.array_equal(px, full[k]), f"frame {k + 1} alone differs"


@pytest.mark.parametrize("turntable", [False, True])
@pytest.mark.parametrize("aspect", [1.0, 16 / 9, 0.5])
def test_fit_puts_the_limiting_points_on_the_margin(turntable, aspect):
    """Analytic check of the fit: every point inside |NDC| <= 1 - 2 * margin, touching it."""
    from animbake.rendering.camera import FitAccumulator
    rng = np.random.default_rng(7)
    pts = rng.normal(size=(20000, 3)) * [0.3, 1.7, 0.6] + [5, -2, 1]
    acc = FitAccumulator(aspect, 30.0, 15.0, 0.05, turntable=turntable)
    for block in np.array_split(pts, 7):
        acc.add(block)
    shot = acc.camera((int(100 * aspect), 100), start=0.0, period=2.0)
    worst = 0.0
    for t in np.linspace(0, 2, 37 if turntable else 1):
        h = np.c_[pts, np.ones(len(pts))] @ shot.at(float(t), aspect).view_proj.T
        assert (h[:, 3] > 0).all(), "a point behind the eye"
        ndc = h[:, :3] / h[:, 3:4]
        assert np.abs(ndc[:, :2]).max() <= 0.9 + 1e-9, f"t={t}: a point outside the margin"
        assert (np.abs(ndc[:, 2]) < 1).all(), "a point outside near/far"
        worst = max(worst, float(np.abs(ndc[:, :2]).max()))
    assert worst == pytest.approx(0.9, abs=1e-9 if not turntable else 0.01)
