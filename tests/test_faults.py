"""Faults and neighbours: every output refuses the files a command reads, temporary
files are ours and only ours are removed, side files cannot hang or crash a
command, and odd paths, limits and environments end in one clean error line.

Each test makes the condition for real (files, links, FIFOs, a deleted
folder, resource limits, a silent TCP server) and checks the outcome: the
exit code, one ``error:`` line, and nothing touched.
"""

from __future__ import annotations

import json
import os
import resource
import shlex
import signal
import socket
import stat
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from gltfbuild import Builder, quad_mesh
from helpers import ROOT, SAMPLES, assert_clean_error

FOX = str(SAMPLES / "Fox.glb")
SKIN = str(SAMPLES / "SimpleSkin.gltf")
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def cli(*args, cwd=None, timeout=120, preexec=None, env=None):
    """Run ``animbake ARGS`` as a user would (a process); returns (code, out, err)."""
    p = subprocess.run([sys.executable, "-m", "animbake", *map(str, args)], cwd=cwd,
                       capture_output=True, text=True, timeout=timeout, env=env or ENV,
                       preexec_fn=preexec)
    return p.returncode, p.stdout, p.stderr


def _png(path, w=4, h=4):
    from PIL import Image
    Image.fromarray(np.full((h, w, 4), 200, np.uint8)).save(path)


def textured_quad(d, buffer_name="quad.bin", image="tex.png"):
    """quad.gltf with an external buffer and image, moving along x for 1 s."""
    b = Builder()
    m = quad_mesh(b)
    uv = b.accessor(np.array([[0, 0], [1, 0], [1, 1], [0, 1]], np.float32))
    b.doc["meshes"][m]["primitives"][0]["attributes"]["TEXCOORD_0"] = uv
    b.doc["meshes"][m]["primitives"][0]["material"] = 0
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    b.doc["textures"] = [{"source": 0}]
    b.doc["images"] = [{"uri": image}]
    b.doc["nodes"] = [{"mesh": m, "name": "quad"}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["scene"] = 0
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [1, 0, 0]], "LINEAR")], name="move")
    path = b.save(os.path.join(d, "quad.gltf"), external=True)
    if buffer_name != "quad.bin":
        os.rename(os.path.join(d, "quad.bin"), os.path.join(d, buffer_name))
        doc = json.loads(open(path).read())
        doc["buffers"][0]["uri"] = buffer_name
        open(path, "w").write(json.dumps(doc))
    _png(os.path.join(d, image))
    return path


def _stamp(*paths):
    return {p: (os.stat(p).st_size, os.stat(p).st_mtime_ns, open(p, "rb").read())
            for p in paths}


# -- data loss: a model's own files are never an output --------------------------------

@pytest.mark.parametrize("argv", [
    ["render", "{m}", "--time", "0", "--size", "8x8", "-o", "tex.png"],
    ["render", "{m}", "--size", "8x8", "--fps", "4", "--contact-sheet", "tex.png"],
    ["render", "{m}", "--time", "0", "--size", "8x8", "-o", "hard.png"],
    ["render", "{m}", "--time", "0", "--size", "8x8", "-o", "sym.png"],
    ["render", "{m}", "--time", "0", "--size", "8x8", "-o", "linkdir/tex.png"],
    ["bake", "{m}", "--fps", "4", "--vat", "tex.png"],
    ["curves", "{m}", "-o", "tex.png"],
    ["bake", "{m}", "--fps", "4", "--vertices", "buf.npz"],
    ["bake", "{m}", "--fps", "4", "--poses", "buf.npz"],
    ["bake", "{m}", "-o", "quad.gltf"],
    ["bake", "{m}", "-o", "hardmodel.gltf"],
])
def test_no_output_replaces_a_file_of_the_model(tmp_path, argv):
    d = str(tmp_path)
    m = textured_quad(d, buffer_name="buf.npz")
    os.link(os.path.join(d, "tex.png"), os.path.join(d, "hard.png"))
    os.symlink("tex.png", os.path.join(d, "sym.png"))
    os.symlink(d, os.path.join(d, "linkdir"))
    os.link(m, os.path.join(d, "hardmodel.gltf"))
    before = _stamp(*(os.path.join(d, f) for f in ("quad.gltf", "buf.npz", "tex.png")))
    listing = sorted(os.listdir(d))
    code, out, err = cli(*[a.replace("{m}", m) for a in argv], cwd=d)
    assert_clean_error(code, out, err, contains="output would overwrite an input file")
    assert _stamp(*before) == before, "the model's files are untouched"
    assert sorted(os.listdir(d)) == listing, "nothing was added or removed"


def test_no_output_replaces_a_camera_or_map_file(tmp_path):
    d = str(tmp_path)
    cam = os.path.join(d, "cam.json")
    code, _, err = cli("render", FOX, "-a", "Survey", "--save-camera", cam, "--camera-only")
    assert code == 0, err
    before = _stamp(cam)
    code, out, err = cli("render", FOX, "-a", "Survey", "--fps", "2", "--size", "16x16",
                         "--load-camera", cam, "--save-camera", cam, "-o",
                         os.path.join(d, "f_####.png"))
    assert_clean_error(code, out, err, contains="output would overwrite an input file")
    assert _stamp(cam) == before
    # --map: a map file given as the retarget output
    mp = os.path.join(d, "map.glb")
    open(mp, "w").write("{}")
    before = _stamp(mp)
    code, out, err = cli("retarget", FOX, FOX, "--map", mp, "-o", mp)
    assert_clean_error(code, out, err, contains="output would overwrite an input file")
    assert _stamp(mp) == before


def test_protected_files_within_one_process(tmp_path):
    """The library rule itself: realpath, symlink and hard link, and forgetting."""
    from animbake import fsutil
    from animbake.errors import AnimbakeError
    a = tmp_path / "a.png"
    a.write_bytes(b"x")
    os.link(a, tmp_path / "h.png")
    os.symlink(a, tmp_path / "s.png")
    fsutil.clear_protected()
    try:
        fsutil.protect([str(a)], "m.gltf")
        for name in ("a.png", "h.png", "s.png"):
            with pytest.raises(AnimbakeError, match="output would overwrite an input file"):
                fsutil.check_output_path(str(tmp_path / name))
        assert fsutil.check_output_path(str(tmp_path / "other.png"))
    finally:
        fsutil.clear_protected()
    assert fsutil.check_output_path(str(tmp_path / "h.png")), "forgotten after clear"


# -- temporary files: ours by name, removed by exact name --------------------------------

def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _temp_for(final: str, pid: int, host: str | None = None) -> str:
    from animbake import fsutil
    d, base = os.path.split(final)
    stem, ext = os.path.splitext(base)
    return os.path.join(d, f".{stem}.animbake-{host or fsutil._HOST}-{pid}-0123abcd.part{ext}")


def test_temp_names_are_ours_and_fit(tmp_path):
    from animbake import fsutil
    final = str(tmp_path / ("n" * 251 + ".npz"))  # 255 bytes: the longest name
    t = fsutil.temp_name(final)
    base = os.path.basename(t)
    assert len(base.encode()) <= 255 and base.endswith(".part.npz"), base
    m = fsutil._TEMP.match(base)
    assert m and int(m["pid"]) == os.getpid() and m["host"] == fsutil._HOST, base
    assert fsutil.temp_name(final) != t, "a random part: two temp names differ"


@pytest.mark.parametrize("argv,name", [
    (["bake", FOX, "--fps", "2", "--vertices", "{o}"], "v.npz"),
    (["bake", FOX, "--fps", "2", "--poses", "{o}"], "p.npz"),
    (["bake", SKIN, "-o", "{o}"], "b.glb"),
    (["render", FOX, "--time", "0", "--size", "8x8", "-o", "{o}"], "r.png"),
    (["bake", FOX, "--fps", "2", "--vertices", "{o}"], "u.usdc"),
])
def test_long_output_names_fit(tmp_path, argv, name):
    stem, ext = os.path.splitext(name)
    long = stem * (255 - len(ext)) + ext  # 255 bytes: what the file system allows
    assert len(long.encode()) == 255
    out = str(tmp_path / long)
    code, _, err = cli(*[a.replace("{o}", out) for a in argv], cwd=str(tmp_path))
    assert code == 0, err
    assert os.listdir(tmp_path) == [long], os.listdir(tmp_path)


def test_next_run_removes_only_stale_temps_of_dead_processes(tmp_path):
    """A killed writer's temp (dead pid, our pattern) goes; everything else stays."""
    from animbake import fsutil
    out = str(tmp_path / "v.npz")
    dead = _dead_pid()
    stale = _temp_for(out, dead)
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        alive = _temp_for(out, sleeper.pid)
        other_host = _temp_for(out, dead, host="ffff" if fsutil._HOST != "ffff" else "eeee")
        notes = str(tmp_path / ".v.notes.part.npz")
        other_out = _temp_for(str(tmp_path / "w.npz"), dead)
        for p in (stale, alive, other_host, notes, other_out):
            open(p, "w").write("x")
        code, _, err = cli("bake", FOX, "--fps", "2", "--vertices", out)
        assert code == 0, err
        assert not os.path.exists(stale), "the dead process's temp of this output is removed"
        for p in (alive, other_host, notes, other_out):
            assert os.path.exists(p), f"{p} is not ours to remove"
    finally:
        sleeper.kill()
        sleeper.wait()


def test_killed_writer_leaves_a_temp_the_next_run_removes(tmp_path):
    """kill -9 in the middle of a write (the process dies holding its temp file)."""
    out = tmp_path / "v.npz"
    code = ("import os, sys\n"
            "from animbake.fsutil import PendingFiles\n"
            "p = PendingFiles([sys.argv[1]])\n"
            "open(p.tmps[0], 'wb').write(b'half')\n"
            "os.kill(os.getpid(), 9)\n")
    r = subprocess.run([sys.executable, "-c", code, str(out)], env=ENV)
    assert r.returncode == -signal.SIGKILL
    left = [f for f in os.listdir(tmp_path) if f != "v.npz"]
    assert len(left) == 1 and ".animbake-" in left[0], left
    code, _, err = cli("bake", FOX, "--fps", "2", "--vertices", out)
    assert code == 0, err
    assert os.listdir(tmp_path) == ["v.npz"]


def test_batch_deletes_no_file_it_did_not_make(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    notes = out / ".fox.notes.part.glb"
    notes.write_text("x")
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(120)"])
    try:
        beside = _temp_for(str(out / "s.usdc"), sleeper.pid)  # a live writer's temp
        open(beside, "w").write("x")
        (tmp_path / "jobs.txt").write_text(f"bake {SKIN} -o out/fox.glb\n")
        for _ in range(2):  # the second run skips every task
            code, _, err = cli("batch", "jobs.txt", "--workers", "1", cwd=str(tmp_path))
            assert code == 0, err
        assert notes.read_text() == "x" and os.path.exists(beside)
    finally:
        sleeper.kill()
        sleeper.wait()


# -- all files of one output, or none -------------------------------------------------------

def test_folder_cache_appears_whole_or_not_at_all(tmp_path):
    vd = tmp_path / "vd2"
    (vd / "node1_prim0.npy").mkdir(parents=True)  # a folder in the way of one file
    code, out, err = cli("bake", FOX, "--fps", "2", "--vertices", str(vd) + "/")
    assert_clean_error(code, out, err, contains="node1_prim0.npy")
    assert os.listdir(vd) == ["node1_prim0.npy"], os.listdir(vd)


def test_publish_failure_leaves_none_of_the_files(tmp_path):
    from animbake.errors import AnimbakeError
    from animbake.fsutil import PendingFiles
    a, b = tmp_path / "a.npy", tmp_path / "b.npy"
    p = PendingFiles([str(a), str(b)])
    for t in p.tmps:
        open(t, "w").write("x")
    (tmp_path / "b.npy").mkdir()  # appears after the checks: the second rename fails
    with pytest.raises(AnimbakeError, match="b.npy: cannot write"):
        p.publish()
    assert sorted(os.listdir(tmp_path)) == ["b.npy"], os.listdir(tmp_path)


# -- outputs that are not files -----------------------------------------------------------------

def test_refuses_folders_fifos_devices_and_dev(tmp_path):
    d = str(tmp_path)
    os.mkdir(os.path.join(d, "x.npz"))
    os.mkdir(os.path.join(d, "x.usdc"))
    os.mkfifo(os.path.join(d, "out.png"))
    os.symlink("/dev/null", os.path.join(d, "dev.npz"))  # a device node at the output path
    for argv, msg in [
        (["bake", FOX, "--vertices", "x.npz"], "is an existing folder"),
        (["bake", FOX, "--vertices", "x.usdc"], "is an existing folder"),
        (["render", FOX, "--time", "0", "--size", "8x8", "-o", "out.png"], "is a FIFO"),
        (["bake", FOX, "--fps", "2", "--poses", "dev.npz"], "is a device"),
        (["bake", FOX, "--fps", "2", "--vertices", "/dev/"], "a system folder"),
    ]:
        code, out, err = cli(*argv, cwd=d, timeout=60)
        assert_clean_error(code, out, err, contains=msg)
    assert sorted(os.listdir(d)) == ["dev.npz", "out.png", "x.npz", "x.usdc"]
    assert os.path.islink(os.path.join(d, "dev.npz"))
    assert os.listdir(os.path.join(d, "x.npz")) == [] and stat.S_ISFIFO(
        os.stat(os.path.join(d, "out.png")).st_mode)
    assert not os.path.exists("/dev/times.npy")


# -- side files: regular files only, capped, parsed safely ------------------------------------

@pytest.fixture
def fifo(tmp_path):
    p = tmp_path / "pipe.json"
    os.mkfifo(p)
    return str(p)


def test_fifos_and_devices_as_side_files(tmp_path, fifo):
    d = str(tmp_path)
    cases = [
        (["batch", fifo], "is a FIFO"),
        (["batch", "/dev/zero"], "is a device"),
        (["render", FOX, "--time", "0", "-o", "r.png", "--load-camera", fifo], "is a FIFO"),
        (["render", FOX, "--time", "0", "-o", "r.png", "--load-camera", "/dev/zero"],
         "is a device"),
        (["retarget", FOX, FOX, "-o", "r.glb", "--map", fifo], "is a FIFO"),
        (["retarget", FOX, FOX, "-o", "r.glb", "--map", "/dev/zero"], "is a device"),
    ]
    for argv, msg in cases:
        code, out, err = cli(*argv, cwd=d, timeout=60)
        assert_clean_error(code, out, err, contains=msg)
    assert sorted(os.listdir(d)) == ["pipe.json"]


def test_oversized_camera_file_is_refused_not_cut(tmp_path):
    from animbake import defaults
    p = tmp_path / "big.json"
    with open(p, "wb") as f:
        f.truncate(defaults.MAX_SIDE_FILE_BYTES + 1)
    code, out, err = cli("render", FOX, "--time", "0", "-o", tmp_path / "r.png",
                         "--load-camera", p)
    assert_clean_error(code, out, err, contains="over the")


def _camera_doc():
    from animbake.rendering.camera import ShotCamera
    return ShotCamera(np.array([0.0, 1, 5]), np.zeros(3), np.array([0.0, 1, 0])).to_json()


@pytest.mark.parametrize("what,mutate,msg", [
    ("deep", lambda d: json.dumps(d).replace('"position": [', '"position": ' + "[" * 3000 +
                                             "]" * 3000 + ', "p2": [', 1), "nested"),
    ("deep64", lambda d: json.dumps(d).replace('"position": [', '"position": ' + "[" * 70 +
                                               "]" * 70 + ', "p2": [', 1), "nested more than 64"),
    ("bigint", lambda d: json.dumps(d).replace('"near": 0.1', '"near": ' + "9" * 5000), "digits"),
    ("400 digits", lambda d: json.dumps(d).replace('"near": 0.1', '"near": ' + "9" * 400),
     "digits"),
    ("tiny period", lambda d: d.update(orbit={"start": 0, "period": 5e-324}), "orbit.period"),
    ("huge start", lambda d: d.update(orbit={"start": 1e308, "period": 1e-308}),
     "'start' must be within"),
    ("nul", lambda d: d.update(projection="a\x00b"), "projection"),
])
def test_camera_file_faults(tmp_path, what, mutate, msg):
    doc = _camera_doc()
    text = mutate(doc)  # a text, or None: the document was changed in place
    p = tmp_path / "cam.json"
    p.write_text(text if isinstance(text, str) else json.dumps(doc))
    code, out, err = cli("render", FOX, "--time", "0", "--size", "8x8", "-o",
                         tmp_path / "r.png", "--load-camera", p)
    assert_clean_error(code, out, err, contains=msg)
    assert not (tmp_path / "r.png").exists()


def test_camera_file_lone_surrogate_and_bad_utf8(tmp_path):
    p = tmp_path / "cam.json"
    doc = json.dumps(_camera_doc())
    p.write_text(doc.replace('"perspective"', '"\\ud800"'))
    code, out, err = cli("render", FOX, "--time", "0", "-o", tmp_path / "r.png",
                         "--load-camera", p)
    assert_clean_error(code, out, err, contains="projection")
    p.write_bytes(b"\xff" + doc.encode())
    code, out, err = cli("render", FOX, "--time", "0", "-o", tmp_path / "r.png",
                         "--load-camera", p)
    assert_clean_error(code, out, err, contains="not UTF-8")


@pytest.mark.parametrize("text,msg", [
    ("[" * 3000 + "]" * 3000, "nested"),
    ('{"a": ' * 70 + '"b"' + "}" * 70, "nested more than 64"),
    ('{"x": ' + "9" * 5000 + "}", "digits"),
    ('{"Hips": "\\ud800"}', "lone surrogate"),
    ('{"Hips\\u0000": "b"}', "NUL"),
])
def test_map_file_faults(tmp_path, text, msg):
    p = tmp_path / "map.json"
    p.write_text(text)
    code, out, err = cli("retarget", FOX, FOX, "-o", tmp_path / "r.glb", "--map", p)
    assert_clean_error(code, out, err, contains=msg)
    assert not (tmp_path / "r.glb").exists()


def test_error_lines_are_short(tmp_path):
    """A 5 MB joint name in --map: the error line stays near 500 characters."""
    p = tmp_path / "map.json"
    p.write_text(json.dumps({"J" * 5_000_000: "Hips"}))
    code, out, err = cli("retarget", FOX, FOX, "-o", tmp_path / "r.glb", "--map", p)
    assert_clean_error(code, out, err, contains="no source joint named")
    line = err.strip().splitlines()[-1]
    assert len(line) <= 520 and "…" in line and "(50000" in line and "characters)" in line, \
        line[:600]


# -- batch jobs files ------------------------------------------------------------------------------

@pytest.mark.parametrize("name,text,msg,exit_code", [
    ("j.json", "[" * 3000 + "]" * 3000, "nested", 1),
    ("j.json", '[{"command": "info", "args": [' + "[" * 70 + "]" * 70 + "]}]", "nested", 1),
    ("j.yaml", "- " * 3000 + "x\n", "nested", 1),
    ("j.yaml", "- command: info\n  args: [" + "9" * 5000 + "]\n", "digits", 1),
    ("j.json", '[{"command": "info", "args": [' + "9" * 5000 + "]}]", "digits", 1),
    ("j.json", '[{"command": "info", "args": ["a\\u0000b"]}]', "NUL", 2),
    ("j.json", '[{"command": "info", "args": ["\\ud800"]}]', "lone surrogate", 2),
    ("j.txt", "info a\x00b.glb\n", "NUL", 2),
    ("j.txt", "info 'unclosed\n", "cannot split the line", 2),
    ("j.txt", "batch other.txt\n", "a batch cannot run another batch", 2),
    ("j.txt", "info " + "x" * 1_000_000 + "\n", "characters long", 2),
])
def test_jobs_file_faults(tmp_path, name, text, msg, exit_code):
    p = tmp_path / name
    p.write_bytes(text.encode("utf-8", "surrogatepass"))
    code, out, err = cli("batch", p, "--workers", "1", cwd=str(tmp_path), timeout=60)
    assert_clean_error(code, out, err, contains=msg, exit_code=exit_code)
    assert sorted(os.listdir(tmp_path)) == [name]


def test_job_lines_split_only_on_newline_and_in_linear_time(tmp_path):
    from animbake.batch.jobs import read_jobs, split_line
    p = tmp_path / "j.txt"
    p.write_text("info a\rb.glb\ninfo c\u2028d.glb x\u0085y\n", newline="")
    jobs = read_jobs(str(p))
    assert [j.argv() for j in jobs] == [["info", "a", "b.glb"],
                                        ["info", "c\u2028d.glb", "x\u0085y"]], jobs
    line = " ".join(f"'a {i}' b\\ {i} \"c\\\"{i}\"" for i in range(2400))  # 62k characters
    assert split_line(line, "j:1") == shlex.split(line)


def test_job_checks_use_the_commands_own_rules(tmp_path):
    """A job is refused before anything runs exactly as it is when run alone."""
    for job, msg in [
        (f"render {FOX} -o x.mp4 --background transparent", "H.264 .mp4 has no alpha"),
        (f"render {FOX} -a Survey -o d.gif --fps 200", "GIF"),
        (f"render {FOX} -o d_####.png --fps inf", "--fps inf"),
        (f"bake {FOX} --vertices v.npz --fps inf", "--fps inf"),
        (f"bake {FOX} --vertices v.npz --tolerance 1", "--tolerance applies to -o"),
    ]:
        alone = cli(*shlex.split(job), cwd=str(tmp_path))
        (tmp_path / "j.txt").write_text(f"bake {SKIN} --fps 2 --vertices ok.npz\n{job}\n")
        t0 = time.perf_counter()
        code, out, err = cli("batch", "j.txt", "--workers", "1", cwd=str(tmp_path))
        assert alone[0] == 2 and code == 2, (job, alone, err)
        assert_clean_error(code, out, err, contains=msg, exit_code=2)
        assert "j.txt:2" in err, err
        assert sorted(os.listdir(tmp_path)) == ["j.txt"], "nothing ran"
        assert time.perf_counter() - t0 < 60


def test_one_jobs_output_is_another_jobs_input(tmp_path):
    (tmp_path / "a").mkdir()
    import shutil
    shutil.copy(FOX, tmp_path / "a" / "Fox.glb")
    (tmp_path / "j.txt").write_text(f"bake {SAMPLES / 'CesiumMan.glb'} -o a/Fox.glb\n"
                                    "render a/Fox.glb -o out/r.gif --size 16x16 --fps 4\n")
    code, out, err = cli("batch", "j.txt", cwd=str(tmp_path))
    assert_clean_error(code, out, err, contains="j.txt:2 reads a/Fox.glb, which j.txt:1 "
                                                "writes", exit_code=2)
    # declared in JSON with after: the render waits for the bake
    from animbake import modelcache
    from animbake.batch.jobs import read_jobs
    from animbake.batch.plan import plan
    from animbake.cli.batch import parse_job
    (tmp_path / "j.json").write_text(json.dumps([
        {"command": "bake", "args": [str(SAMPLES / "CesiumMan.glb"), "-o", "a/Fox.glb"]},
        {"command": "render", "args": "a/Fox.glb -o out/r.gif --size 16x16 --fps 4",
         "after": 1}]))
    tasks = plan(read_jobs(str(tmp_path / "j.json")), parse_job, modelcache.load, 1, None,
                 cwd=str(tmp_path))
    bake = [t.id for t in tasks if t.job == 0]
    assert bake and all(set(bake) <= set(t.deps) for t in tasks if t.job == 1)


def test_two_jobs_one_file_through_links_and_defaults(tmp_path):
    from animbake import modelcache
    from animbake.batch.jobs import Job
    from animbake.batch.plan import plan
    from animbake.cli.batch import parse_job
    from animbake.errors import UsageError
    (tmp_path / "a").mkdir()
    os.symlink(tmp_path / "a", tmp_path / "link")
    for jobs, msg in [
        ([Job("bake", (FOX, "--vertices", "a/v.npz"), "j:1"),
          Job("bake", (FOX, "--poses", "link/v.npz"), "j:2")], "j:1 and j:2 both write"),
        ([Job("bake", ("x/Fox.glb",), "j:1"), Job("bake", ("y/Fox.glb",), "j:2")],
         "both write Fox_baked.glb"),
    ]:
        with pytest.raises(UsageError, match=msg):
            plan(jobs, parse_job, modelcache.load, 1, None, cwd=str(tmp_path))


# -- --scheduler and --workers ------------------------------------------------------------------------

@pytest.mark.parametrize("address", ["http://h:1", "https://h:1", "file:///x", "unix:///s",
                                     "tcp://", "://", "tcp://h:abc", "inproc://x", "tls://h:1",
                                     "ucx://h:1", "tcp://h:0", "tcp://h:99999", "nowhere"])
def test_scheduler_address_forms(run_cli, tmp_path, monkeypatch, address):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "j.txt").write_text("info x.glb\n")
    code, out, err = run_cli("batch", "j.txt", "--scheduler", address)
    assert_clean_error(code, out, err, contains="use tcp://HOST:PORT", exit_code=2)


def _server(answer: bytes | None):
    """A TCP server on 127.0.0.1 that accepts and sends ``answer`` (None: nothing)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    conns = []

    def serve():
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            conns.append(c)
            if answer is not None:
                c.sendall(answer)

    threading.Thread(target=serve, daemon=True).start()
    return srv, conns


@pytest.mark.parametrize("answer,msg", [
    (None, "sent nothing in 1 s"),
    (b"HTTP/1.1 200 OK\r\nContent-Length: 2\r\n\r\nhi", "an HTTP server answered"),
    (b"\xff" * 64, "not a Dask message"),
])
def test_scheduler_that_never_answers_times_out(run_cli, tmp_path, monkeypatch, answer, msg):
    from animbake import defaults
    monkeypatch.setattr(defaults, "BATCH_HANDSHAKE_TIMEOUT", 1)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "j.txt").write_text(f"info {SKIN}\n")
    srv, conns = _server(answer)
    try:
        t0 = time.perf_counter()
        code, out, err = run_cli("batch", "j.txt", "--scheduler",
                                 f"tcp://127.0.0.1:{srv.getsockname()[1]}")
        assert time.perf_counter() - t0 < 30, "the whole handshake is timed out"
        assert_clean_error(code, out, err, contains=msg)
    finally:
        srv.close()
        for c in conns:
            c.close()


@pytest.mark.parametrize("n", ["100000", "99999999999999999999"])
def test_workers_capped_by_the_machine(run_cli, tmp_path, monkeypatch, n):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "j.txt").write_text(f"info {SKIN}\n")
    for extra in ([], ["--scheduler", "local"]):
        code, out, err = run_cli("batch", "j.txt", "--workers", n, *extra)
        assert_clean_error(code, out, err, contains="this machine can run at most",
                           exit_code=2)


def test_open_files_limit(tmp_path):
    (tmp_path / "j.txt").write_text(f"info {SKIN}\n")

    def limit():
        resource.setrlimit(resource.RLIMIT_NOFILE, (16, 16))
    code, out, err = cli("batch", "j.txt", "--workers", "2", cwd=str(tmp_path), preexec=limit)
    assert_clean_error(code, out, err, contains="ulimit -n")


# -- orphans: workers die with the batch's main process ----------------------------------------

def _children(pid: int) -> set[int]:
    """Every descendant process of ``pid`` (from /proc)."""
    kids: dict[int, list[int]] = {}
    for e in os.listdir("/proc"):
        if not e.isdigit():
            continue
        try:
            with open(f"/proc/{e}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        kids.setdefault(ppid, []).append(int(e))
    out, stack = set(), [pid]
    while stack:
        for c in kids.get(stack.pop(), []):
            if c not in out:
                out.add(c)
                stack.append(c)
    return out


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("extra", [[], ["--scheduler", "local"]], ids=["local", "dask"])
def test_kill_9_of_batch_leaves_no_workers(tmp_path, extra):
    (tmp_path / "j.txt").write_text(
        f"render {FOX} -a Survey --fps 60 --size 96x96 -o out/a.gif\n"
        f"render {FOX} -a Run --fps 60 --size 96x96 -o out/b.gif\n")
    p = subprocess.Popen([sys.executable, "-m", "animbake", "batch", "j.txt", "--workers", "2",
                          *extra], cwd=tmp_path, env=ENV, stdout=subprocess.DEVNULL,
                         stderr=subprocess.DEVNULL)
    kids: set[int] = set()
    try:
        deadline = time.time() + 90
        while time.time() < deadline:  # until both workers run
            kids = _children(p.pid)
            if len(kids) >= 2 and list((tmp_path / "out").glob(".*.frames")):
                break
            time.sleep(0.2)
        assert len(kids) >= 2, f"workers did not start: {kids}"
        p.kill()
        p.wait()
        deadline = time.time() + 10
        while time.time() < deadline and any(_alive(k) for k in kids):
            time.sleep(0.2)
        left = [k for k in kids if _alive(k)]
        assert not left, f"workers still alive 10 s after kill -9 of the batch: {left}"
    finally:  # the processes this test started, by their ids
        for k in kids | _children(p.pid):
            try:
                os.kill(k, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if p.poll() is None:
            p.kill()


# -- paths and folders ------------------------------------------------------------------------------

def test_deleted_current_folder(tmp_path):
    g = tmp_path / "g"
    g.mkdir()
    (tmp_path / "j.txt").write_text(f"bake {SKIN} --vertices {tmp_path / 'v.npz'}\n")
    for argv in (["bake", FOX, "-o", "rel.glb"], ["bake", FOX],
                 ["bake", FOX, "-o", str(tmp_path / "abs.glb")],
                 ["batch", str(tmp_path / "j.txt")]):
        script = ("import os, subprocess, sys\n"
                  f"os.chdir({str(g)!r}); os.rmdir({str(g)!r})\n"
                  "p = subprocess.run([sys.executable, '-m', 'animbake', *sys.argv[1:]],"
                  " capture_output=True, text=True)\n"
                  "sys.stderr.write(p.stderr); sys.exit(p.returncode)\n")
        r = subprocess.run([sys.executable, "-c", script, *argv], capture_output=True,
                           text=True, env=ENV, cwd=str(tmp_path))
        if "-o" in argv and os.path.isabs(argv[-1]):  # only absolute paths: it works
            assert r.returncode == 0, r.stderr
        else:
            assert_clean_error(r.returncode, r.stdout, r.stderr,
                               contains="the current folder no longer exists")
        g.mkdir()
    assert sorted(os.listdir(tmp_path)) == ["abs.glb", "g", "j.txt"]


@pytest.mark.parametrize("argv", [
    ["render", FOX, "--time", "0", "--size", "8x8", "-o", "{d}/r.png"],
    ["render", FOX, "--fps", "1", "--size", "8x8", "-o", "{d}/r_####.png"],
    ["bake", SKIN, "-o", "{d}/b.glb"],
    ["bake", FOX, "--fps", "2", "--vertices", "{d}/v.npz"],
    ["bake", FOX, "--fps", "2", "--vertices", "{d}/"],
    ["bake", FOX, "--fps", "2", "--vertices", "{d}/v.usdc"],
    ["bake", FOX, "--fps", "2", "--poses", "{d}/p.npz"],
    ["bake", FOX, "--fps", "2", "--vat", "{d}/t.png"],
    ["curves", FOX, "-o", "{d}/c.png"],
])
def test_output_path_2100_folders_deep(tmp_path, argv):
    deep = "/".join(["d"] * 2100)
    code, out, err = cli(*[a.replace("{d}", deep) for a in argv], cwd=str(tmp_path))
    assert_clean_error(code, out, err, contains="PATH_MAX")
    assert os.listdir(tmp_path) == []


# -- full disks and resource limits -----------------------------------------------------------------

def _fsize(n):
    def f():
        resource.setrlimit(resource.RLIMIT_FSIZE, (n, n))
    return f


@pytest.mark.parametrize("ext", [".usda", ".usdc"])
def test_usd_on_a_full_disk(tmp_path, ext):
    """A file-size limit (as a full disk): one short error line, no file, no temp."""
    out = tmp_path / f"s{ext}"
    code, _, err = cli("bake", FOX, "--fps", "30", "--vertices", out, cwd=str(tmp_path),
                       preexec=_fsize(512 << 10))
    assert_clean_error(code, "", err, contains="cannot write the USD layer (Error occurred "
                                               "writing file: File too large)")
    assert len(err.strip().splitlines()[-1]) < 300, err[:400]
    assert os.listdir(tmp_path) == []


def test_usd_size_estimate_is_honest(tmp_path):
    from animbake.baking.usd_cache import estimate_bytes
    from animbake.baking.vertex_cache import drawn_primitives
    from animbake.io import load
    m = load(FOX)
    for ext in (".usda", ".usdc"):
        out = tmp_path / f"s{ext}"
        code, _, err = cli("bake", FOX, "--fps", "30", "--vertices", out)
        assert code == 0, err
        from pxr import Usd
        frames = int(Usd.Stage.Open(str(out)).GetEndTimeCode()) + 1
        est = estimate_bytes(m, drawn_primitives(m), frames, ext)
        size = out.stat().st_size
        assert size <= est <= 4 * size, f"{ext}: estimate {est} for {size} bytes"


def test_ulimit_v(tmp_path):
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (300_000 << 10, 300_000 << 10))
    for argv in (["bake", FOX, "--fps", "4", "--vertices", "s.usdc"],
                 ["render", FOX, "--time", "0", "--size", "16x16", "-o", "r.png"]):
        code, out, err = cli(*argv, cwd=str(tmp_path), preexec=limit)
        assert_clean_error(code, out, err)
        assert "OpenBLAS error" not in err, err
    assert os.listdir(tmp_path) == []


# -- batch usage: both forms of --each, the summary ----------------------------------------------

def test_batch_options_after_the_command(tmp_path):
    (tmp_path / "m").mkdir()
    import shutil
    shutil.copy(SKIN, tmp_path / "m" / "a.gltf")
    code, out, err = cli("batch", "--each", "m/*.gltf", "--", "bake", "{model}", "--fps", "2",
                         "--vertices", "out/{stem}.npz", "--workers", "1", "--chunk", "4",
                         cwd=str(tmp_path))
    assert code == 0, err
    assert "on 1 local worker(s)" in err, err
    assert "--each m/a.gltf: wrote out/a.npz" in err, "the summary lists the files written"
    assert (tmp_path / "out" / "a.npz").exists()
    code, out, err = cli("batch", "--workers", "1", "--each", "m/*.gltf", "--", "bake",
                         "{model}", "--vertices", "out/{stem}.npz", "--workers", "2",
                         cwd=str(tmp_path))
    assert_clean_error(code, out, err, contains="--workers: given twice", exit_code=2)


def test_a_crash_under_ulimit_v_is_one_error_line(tmp_path):
    """Under ``ulimit -v`` a native library may crash instead of raising (Mesa's
    shader compiler did, at some limits): the command runs in a child process
    and a child killed by a signal still ends with one ``error:`` line, exit 1.
    The crash is made certain here by sending the child SIGSEGV mid-render."""
    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (4 << 30, 4 << 30))
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    p = subprocess.Popen([sys.executable, "-m", "animbake", "render", FOX, "-a", "Run",
                          "--fps", "60", "--size", "256x256", "-o", str(tmp_path / "r.gif")],
                         cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, preexec_fn=limit, env=env)
    child = None
    deadline = time.monotonic() + 60
    while child is None and time.monotonic() < deadline:
        try:
            kids = open(f"/proc/{p.pid}/task/{p.pid}/children").read().split()
        except OSError:
            kids = []
        if kids:
            child = int(kids[0])
        time.sleep(0.05)
    assert child is not None, "no supervised child under ulimit -v"
    time.sleep(1.0)  # inside the render by now
    os.kill(child, signal.SIGSEGV)
    out, err = p.communicate(timeout=120)
    assert_clean_error(p.returncode, out, err, "crashed (SIGSEGV) under the address-space limit")
    assert not (tmp_path / "r.gif").exists()
