"""Every output kind is written and read back; frame lists; render errors."""

import json

import numpy as np
import pytest
from PIL import Image

from animbake.rendering.frames import frame_name
from helpers import SAMPLES, assert_clean_error, run_with_tty_stderr

FOX = SAMPLES / "Fox.glb"
SMALL = ["--size", "64x48", "--samples", "0"]


def test_frame_name_patterns():
    assert frame_name("walk_####.png", 7) == "walk_0007.png"
    assert frame_name("walk_%04d.png", 12) == "walk_0012.png"
    assert frame_name("f%d.png", 3) == "f3.png"
    assert frame_name("a/#.png", 123) == "a/123.png"


def test_png_sequence(run_cli, tmp_path):
    code, _, err = run_cli("render", FOX, "-a", "Walk", "--fps", "10", "--frames", "1-9x4",
                           "-o", tmp_path / "frames" / "walk_####.png", *SMALL)
    assert code == 0, err
    files = sorted(p.name for p in (tmp_path / "frames").iterdir())
    assert files == ["walk_0001.png", "walk_0005.png", "walk_0009.png"]
    im = Image.open(tmp_path / "frames" / "walk_0005.png")
    assert im.size == (64, 48) and im.mode == "RGBA"


def test_single_still_with_time(run_cli, tmp_path):
    code, _, err = run_cli("render", FOX, "--time", "0.5", "-o", tmp_path / "still.png", *SMALL)
    assert code == 0, err
    assert Image.open(tmp_path / "still.png").size == (64, 48)


@pytest.mark.parametrize("ext", ["gif", "webp", "apng"])
def test_animated_images(ext, run_cli, tmp_path):
    out = tmp_path / f"walk.{ext}"
    code, _, err = run_cli("render", FOX, "-a", "Walk", "--fps", "12", "-o", out, *SMALL)
    assert code == 0, err
    im = Image.open(out)
    frames = 9  # ceil(0.70833 * 12) + 1 on the grid; Walk loops: the last (= first) dropped
    assert im.n_frames == frames and im.size == (64, 48)
    total = 0
    for k in range(im.n_frames):
        im.seek(k)
        im.load()  # WebP sets per-frame info on load
        total += im.info["duration"]
    assert total == pytest.approx(frames * 1000 / 12, abs=12), f"{ext}: {total} ms"


def test_mp4(run_cli, tmp_path):
    import imageio_ffmpeg
    out = tmp_path / "walk.mp4"
    code, _, err = run_cli("render", FOX, "-a", "Walk", "--fps", "24", "-o", out,
                           "--size", "64x48", "--samples", "0")
    assert code == 0, err
    reader = imageio_ffmpeg.read_frames(str(out))
    meta = next(reader)
    n = sum(1 for _ in reader)
    assert meta["size"] == (64, 48) and meta["fps"] == pytest.approx(24)
    assert n == 18  # ceil(0.70833 * 24) + 1
    assert meta["duration"] == pytest.approx(18 / 24, abs=0.05)


def test_contact_sheet(run_cli, tmp_path):
    out = tmp_path / "sheet.png"
    code, _, err = run_cli("render", FOX, "-a", "Run", "--contact-sheet", out, *SMALL)
    assert code == 0, err
    im = Image.open(out)
    # 12 frames -> 4 columns x 3 rows of 64x(48 + label)
    assert im.size[0] == 4 * 64 and im.size[1] % 3 == 0 and im.size[1] > 3 * 48


def test_transparent_background(run_cli, tmp_path):
    out = tmp_path / "t.png"
    code, _, err = run_cli("render", FOX, "--time", "0", "--background", "transparent",
                           "-o", out, *SMALL)
    assert code == 0, err
    a = np.asarray(Image.open(out))[..., 3]
    assert a[0, 0] == 0 and a.max() == 255


def test_outputs_are_readable_by_others(run_cli, tmp_path):
    import os
    import stat
    out = tmp_path / "p.png"
    run_cli("render", FOX, "--time", "0", "-o", out, *SMALL)
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~mask


@pytest.mark.parametrize("args,contains,exit_code", [
    (["-o", "x.png"], "pattern", 2),
    (["-o", "x.bmp"], "unknown output", 2),
    (["--frames", "1-999", "-o", "f_####.png"], "outside", 2),
    (["--size", "10"], "WIDTHxHEIGHT", 2),
    (["--size", "0x10", "-o", "a.gif"], "1..16384", 2),
    (["--size", "63x48", "-o", "a.mp4"], "even", 2),
    (["--background", "chartreuse-ish", "-o", "a.gif"], "--background", 2),
    (["--zoom", "-1", "-o", "a.gif"], "--zoom", 2),
    (["--fps", "0", "-o", "a.gif"], "--fps", 2),
    (["--time", "1", "--frames", "1", "-o", "a.png"], "cannot be combined", 2),
    (["--contact-sheet", "s.jpg"], ".png", 2),
    (["-a", "Dance", "-o", "a.gif"], "no animation", 1),
])
def test_render_errors_write_nothing(args, contains, exit_code, run_cli, tmp_path, monkeypatch):
    """Usage errors exit 2, data errors 1; neither writes anything."""
    monkeypatch.chdir(tmp_path)
    code, out, err = run_cli("render", FOX, *args)
    assert_clean_error(code, out, err, contains, exit_code)
    assert list(tmp_path.iterdir()) == [], "nothing written on error"


def test_missing_texture_fails_cleanly_without_output(run_cli, tmp_path):
    from gltfbuild import Builder, triangle_mesh
    b = Builder()
    triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]],
                  TEXCOORD_0=0)
    b.doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = b.accessor(
        np.zeros((3, 2), np.float32))
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    b.doc["textures"] = [{"source": 0}]
    b.doc["images"] = [{"uri": "missing.png"}]
    b.doc["nodes"] = [{"mesh": 0}]
    p = b.save(tmp_path / "m.gltf")
    code, out, err = run_cli("render", p, "-o", tmp_path / "o.gif", *SMALL)
    assert_clean_error(code, out, err, "images[0]")
    assert not (tmp_path / "o.gif").exists()
    b.doc["images"] = [{"uri": "../../etc/passwd"}]
    p = b.save(tmp_path / "m.gltf")
    code, out, err = run_cli("render", p, "-o", tmp_path / "o.gif", *SMALL)
    assert_clean_error(code, out, err, "outside")


def test_no_gl_is_a_clear_error(tmp_path):
    import os
    import subprocess
    import sys
    # the default EGL path with no loadable libEGL (glcontext's own override)
    env = dict(os.environ, GLCONTEXT_LINUX_LIBEGL="/nonexistent/libEGL.so.1")
    env.pop("ANIMBAKE_GL_BACKEND", None)
    r = subprocess.run([sys.executable, "-m", "animbake", "render", str(FOX), "-o",
                        str(tmp_path / "a.gif")], capture_output=True, text=True, env=env)
    lines = r.stderr.splitlines()
    assert r.returncode == 1 and lines[-1].startswith("error: no OpenGL 3.3+ context"), r.stderr
    assert "libegl" in lines[-1].lower() and sum(ln.startswith("error:") for ln in lines) == 1
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "a.gif").exists()
    r = subprocess.run([sys.executable, "-m", "animbake", "info", "--json", str(FOX)],
                       capture_output=True, text=True, env=env)
    assert r.returncode == 0 and json.loads(r.stdout)["gl"]["available"] is False


def test_info_reports_gl(run_cli, gl):
    code, out, _ = run_cli("info", "--json", FOX)
    g = json.loads(out)["gl"]
    assert g["available"] and g["renderer"] and g["version"]


def test_render_verbose_reports_gl(run_cli, tmp_path, gl):
    code, out, err = run_cli("render", FOX, "--time", "0", "-o", tmp_path / "a.png", "-v", *SMALL)
    assert code == 0 and "OpenGL:" in err


def test_progress_bar_on_a_terminal(tmp_path):
    """stderr a terminal: a progress bar; --quiet: none."""
    import sys

    def run(*extra):
        return run_with_tty_stderr([sys.executable, "-m", "animbake", "render", FOX, "-a", "Walk",
                                    "-o", tmp_path / "a.gif", "--size", "32x32", *extra])

    code, err = run()
    assert code == 0 and "rendering" in err and "100%" in err
    code, err = run("--quiet")
    assert code == 0 and err == ""


@pytest.mark.parametrize("out", ["a.gif", "a.mp4", "a.webp", "a.apng", "f/a_####.png"])
def test_failure_mid_render_leaves_no_output(out, run_cli, tmp_path, monkeypatch):
    from animbake.errors import AnimbakeError
    from animbake.rendering.renderer import Renderer
    real = Renderer.render

    def failing(self, k):
        if k == 3:  # e.g. a frame whose values overflow
            raise AnimbakeError("frame 4: values overflow")
        return real(self, k)
    monkeypatch.setattr(Renderer, "render", failing)
    code, o, err = run_cli("render", FOX, "-a", "Walk", "-o", tmp_path / out, *SMALL[:2])
    assert code == 1 and "error:" in err
    if "#" in out:  # a sequence keeps the frames written, and the error line says which
        assert "frames 1-3 (3 of 23) were written" in err, err
        assert sorted(p.name for p in (tmp_path / "f").iterdir()) == \
            ["a_0001.png", "a_0002.png", "a_0003.png"]
        return
    assert list(tmp_path.iterdir()) == [], "no output and no temporary file left"
