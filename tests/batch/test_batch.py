"""animbake batch on real worker processes: the same bytes alone, on 1 and 2 local
workers and on a Dask LocalCluster; a killed worker; failures; resume."""

import hashlib
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from helpers import ROOT, SAMPLES, run_with_tty_stderr


@pytest.fixture(autouse=True, scope="module")
def _this_tree():
    """animbake processes (and their workers) run this checkout's code, whatever
    the current folder and whichever animbake the environment has installed
    (module scope: set before the module's shared batch runs)."""
    old = os.environ.get("PYTHONPATH")
    os.environ["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([old] if old else []))
    yield
    if old is None:
        os.environ.pop("PYTHONPATH", None)
    else:
        os.environ["PYTHONPATH"] = old

ANIMBAKE = [sys.executable, "-m", "animbake"]
R = "--size 64x64 --samples 0"

#: the batch of the hash comparison: renders that are split into chunks (a PNG
#: sequence, a GIF with a contact sheet), glTF bakes (.glb, .gltf + .bin),
#: vertex caches and poses (.npz) and a VAT
JOBS = f"""
render {SAMPLES}/Fox.glb -a Walk --fps 24 -o out/walk/walk_####.png {R}
render {SAMPLES}/CesiumMan.glb --fps 12 -o out/man.gif --contact-sheet out/man_sheet.png {R}
bake {SAMPLES}/CesiumMan.glb --fps 15 --vertices out/man.npz -o out/man.glb
bake {SAMPLES}/Fox.glb -a Run --vertices out/fox_run.npz --poses out/fox_poses.npz --device cpu
bake {SAMPLES}/SimpleSkin.gltf -o out/simple/simple.gltf
bake {SAMPLES}/Fox.glb -a Walk --fps 10 --vat out/fox_vat.png
"""
RENDERED = ("walk/", "man.gif", "man_sheet.png")


def _frames(animation: str, fps: float, output: str = "x.gif") -> int:
    """Frames a whole render of Fox's ``animation`` at ``fps`` to ``output``'s kind
    draws (the render's own plan)."""
    from animbake.io import load
    from animbake.rendering.job import RenderJob, plan_times
    return len(plan_times(load(str(SAMPLES / "Fox.glb")),
                          RenderJob(output=output, fps=fps, animation=animation))[1])


def hashes(root: Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def batch(cwd, *args, timeout=240):
    r = subprocess.run(ANIMBAKE + ["batch", *map(str, args)], cwd=cwd, capture_output=True,
                       text=True, timeout=timeout)
    return r.returncode, r.stdout, r.stderr


@pytest.fixture(scope="module")
def three_ways(tmp_path_factory):
    """Outputs of the JOBS batch: each job alone, --workers 1, --workers 2, Dask."""
    root = tmp_path_factory.mktemp("ways")
    (root / "jobs.txt").write_text(JOBS)
    alone = root / "alone"
    alone.mkdir()
    for line in JOBS.strip().splitlines():
        r = subprocess.run(ANIMBAKE + shlex.split(line) + ["-q"], cwd=alone, capture_output=True,
                           text=True, timeout=240)
        assert r.returncode == 0, f"{line}: {r.stderr}"
    runs = {"alone": (hashes(alone / "out"), None)}
    for name, args in (("workers1", ["--workers", "1", "--chunk", "5"]),
                       ("workers2", ["--workers", "2", "--chunk", "5"]),
                       ("dask", ["--scheduler", "local", "--workers", "2", "--chunk", "5"]),
                       ("default", ["--workers", "2"])):
        d = root / name
        d.mkdir()
        code, out, err = batch(d, "../jobs.txt", "--json", *args)
        assert code == 0, f"{name}: {err}"
        rep = json.loads(out)
        runs[name] = (hashes(d / "out"), rep)
    return runs


def test_batch_splits_renders_and_reports(three_ways):
    for name in ("workers1", "workers2", "dask", "default"):
        rep = three_ways[name][1]
        assert rep["failed"] == 0 and rep["skipped"] == 0 and rep["jobs"] == 6, name
        chunks = [t for t in rep["tasks"] if " chunk " in t["where"]]
        assemble = [t for t in rep["tasks"] if t["kind"] == "assemble"]
        # walk: 18 frames at 24 fps; man: 24 frames at 12 fps (a looping clip's last
        # frame, equal to its first, is not drawn twice)
        expect = 4 + 5 if name != "default" else 3 + 3  # --chunk 5; default 8 frames
        assert len(chunks) == expect, (name, [t["where"] for t in chunks])
        assert [t["outputs"] for t in assemble] == [["out/man.gif"]], name
        sheet = [t for t in rep["tasks"] if t["where"].endswith("contact sheet")]
        assert [t["outputs"] for t in sheet] == [["out/man_sheet.png"]], name
        assert "-o" not in sheet[0]["argv"], sheet  # the sheet renders only its frames
        for t in rep["tasks"]:
            assert t["status"] == "ok" and t["worker"] and t["seconds"] > 0, t
            assert t["outputs"], t
        # the one warning a clean batch has: bake -o --fps 15 at tolerance 0 says what
        # the 15 fps grid itself loses against CesiumMan's keys
        warned = [w for w in rep["warnings"] if w["level"] == "warning"]
        assert all("grid alone misses the source" in w["message"] for w in warned), warned
        workers = {t["worker"] for t in rep["tasks"]}
        assert len(workers) == (1 if name == "workers1" else 2), (name, workers)
    assert three_ways["dask"][1]["executor"] == "dask"
    # one worker, 15 tasks over 3 model files: each file read once, then served from memory
    assert max(t["models_read"] for t in three_ways["workers1"][1]["tasks"]) == 3


def test_same_bytes_bakes_and_caches(three_ways):
    ref = {k: v for k, v in three_ways["alone"][0].items() if not k.startswith(RENDERED)}
    assert set(ref) == {"man.npz", "man.glb", "fox_run.npz", "fox_poses.npz", "simple/simple.gltf",
                        "simple/simple.bin", "fox_vat.png", "fox_vat.json"}
    for name in ("workers1", "workers2", "dask", "default"):
        got = {k: v for k, v in three_ways[name][0].items() if not k.startswith(RENDERED)}
        assert got == ref, f"{name} differs from each job run alone"


def test_same_bytes_same_chunks_everywhere(three_ways):
    """The same chunks give the same bytes on 1 and 2 local workers and on Dask."""
    ref = {k: v for k, v in three_ways["workers1"][0].items() if k.startswith(RENDERED)}
    assert len(ref) == 18 + 2
    for name in ("workers2", "dask"):
        got = {k: v for k, v in three_ways[name][0].items() if k.startswith(RENDERED)}
        assert got == ref, f"{name}: renders differ from --workers 1"


def test_same_bytes_chunked_renders(three_ways):
    """Chunks join seamlessly: chunked renders equal whole renders (the automatic
    camera never depends on the chunk)."""
    ref = {k: v for k, v in three_ways["alone"][0].items() if k.startswith(RENDERED)}
    assert len(ref) == 18 + 2
    for name in ("workers1", "default"):  # chunks of 5 and of 8 frames
        got = {k: v for k, v in three_ways[name][0].items() if k.startswith(RENDERED)}
        assert got == ref, f"{name}: chunked renders differ from whole renders"


def test_no_scratch_left(three_ways):
    for name in ("workers1", "workers2", "dask", "default"):
        names = three_ways[name][0]
        assert not [k for k in names if ".frames/" in k or ".part" in k], names


def _valid(p: Path) -> None:
    if p.suffix == ".png":
        with Image.open(p) as im:
            im.load()
            assert im.size == (64, 64), p
    elif p.suffix == ".npz":
        with np.load(p) as z:
            assert z["times"].size > 1


def test_worker_killed_mid_batch(tmp_path):
    from distributed import Client, LocalCluster

    jobs = tmp_path / "jobs.txt"
    # chunks of 10 frames at 128x128: each task runs long enough to be caught running
    jobs.write_text(f"render {SAMPLES}/Fox.glb -a Survey --fps 24 -o out/s/s_####.png "
                    f"--size 128x128 --samples 0\n"
                    f"bake {SAMPLES}/CesiumMan.glb --vertices out/man.npz\n"
                    f"render {SAMPLES}/Fox.glb -a Run --fps 24 -o out/r.gif {R}\n")
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        proc = subprocess.Popen(ANIMBAKE + ["batch", "jobs.txt", "--scheduler",
                                            cluster.scheduler_address, "--chunk", "10",
                                            "--json"],
                                cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)
        killed = None
        deadline = time.time() + 120
        while killed is None and time.time() < deadline and proc.poll() is None:
            done = list((tmp_path / "out").rglob("*.png")) if (tmp_path / "out").exists() else []
            if len(done) >= 10:
                busy = {w: [str(k) for k in keys if str(k).startswith("animbake-")]
                        for w, keys in client.processing().items()}
                for w, keys in busy.items():
                    if keys:
                        pid = client.run(os.getpid, workers=[w])[w]
                        os.kill(pid, signal.SIGKILL)
                        killed = (pid, [k.split("-")[1] for k in keys])
                        break
            time.sleep(0.02)
        assert killed is not None, "the batch ended before a worker could be killed"
        out, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    rep = json.loads(out)
    assert rep["failed"] == 0 and rep["ok"] == len(rep["tasks"]), err
    pid, victims = killed
    runs = {t["id"]: t for t in rep["tasks"]}
    assert all(runs[v]["status"] == "ok" for v in victims)
    # the task the killed worker was running finished elsewhere (unless it ended in the
    # few milliseconds between looking and killing: then its result came back first)
    again = [v for v in victims if not runs[v]["worker"].endswith(f":{pid}")]
    print("killed", pid, "running", victims, "run again", again)
    assert again or all(runs[v]["worker"].endswith(f":{pid}") for v in victims)
    files = sorted(p for p in (tmp_path / "out").rglob("*") if p.is_file())
    assert len(files) == 83 + 1 + 1, [p.name for p in files][:5]
    for p in files:
        if p.parent.name == "s":
            with Image.open(p) as im:
                im.load()
                assert im.size == (128, 128), p
        else:
            _valid(p)
    with Image.open(tmp_path / "out" / "r.gif") as im:
        assert im.n_frames == _frames("Run", 24)
    assert not [p for p in (tmp_path / "out").rglob(".*")], "no temporary file left"


def test_failing_task_others_finish(tmp_path):
    (tmp_path / "bad.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage")
    (tmp_path / "jobs.txt").write_text(
        f"bake {SAMPLES}/SimpleSkin.gltf --vertices out/a.npz\n"
        f"bake bad.glb --vertices out/bad.npz\n"
        f"render missing.glb -o out/m.png {R}\n"
        f"render {SAMPLES}/Fox.glb -a Walk --fps 12 -o out/w_####.png {R}\n")
    code, out, err = batch(tmp_path, "jobs.txt", "--workers", "2")
    assert code == 1, err
    lines = [ln for ln in err.splitlines() if ln.startswith("error: ")]
    assert len(lines) == 3, err
    assert lines[0].startswith("error: jobs.txt:2: bad.glb"), lines
    assert lines[1].startswith("error: jobs.txt:3: ") and "missing.glb" in lines[1], lines
    assert lines[2] == "error: 2 of 6 task(s) failed", lines  # the render: camera + 2 chunks
    assert "Traceback" not in err
    assert (tmp_path / "out" / "a.npz").exists()
    assert sorted(p.name for p in (tmp_path / "out").glob("w_*.png")) == [
        f"w_{n:04d}.png" for n in range(1, 11)]
    assert not (tmp_path / "out" / "bad.npz").exists()


def test_resume_skips_finished_tasks(tmp_path):
    import shutil
    shutil.copy(SAMPLES / "Fox.glb", tmp_path / "fox.glb")
    (tmp_path / "jobs.txt").write_text(
        f"render fox.glb -a Walk --fps 12 -o out/w_####.png {R}\n"
        f"render fox.glb -a Walk --fps 12 -o out/w.gif {R}\n"
        f"bake fox.glb -a Walk --fps 12 --vertices out/w.npz\n")

    def run(*extra):
        code, out, err = batch(tmp_path, "jobs.txt", "--workers", "2", "--chunk", "4", "--json",
                               *extra)
        assert code == 0, err
        return {t["where"]: t["status"] for t in json.loads(out)["tasks"]}

    first = run()
    # two renders: a camera task and 3 chunks each (and an assembly); the bake
    assert set(first.values()) == {"ok"} and len(first) == (1 + 3) + (1 + 3 + 1) + 1, first
    stamps = {p: p.stat().st_mtime_ns for p in (tmp_path / "out").iterdir()}
    assert set(run().values()) == {"skipped"}
    assert {p: p.stat().st_mtime_ns for p in (tmp_path / "out").iterdir()} == stamps
    (tmp_path / "out" / "w_0006.png").unlink()
    again = run()
    # the missing frame's chunk runs again, with the camera task it loads
    assert [k for k, v in again.items() if v == "ok"] == ["jobs.txt:1 camera",
                                                          "jobs.txt:1 chunk 2/3"], again
    os.utime(tmp_path / "fox.glb")  # the input changed: everything is stale
    assert set(run().values()) == {"ok"}
    assert set(run("--force").values()) == {"ok"}


@pytest.mark.parametrize("args,msg", [
    (["--workers", "0", "jobs.txt"], "--workers 0: must be >= 1"),
    (["--chunk", "0", "jobs.txt"], "--chunk 0: must be >= 1"),
    (["--scheduler", "tcp://x:1", "--workers", "2", "jobs.txt"], "--workers applies to"),
    (["--scheduler", "nowhere", "jobs.txt"], "--scheduler nowhere: use tcp://HOST:PORT"),
    (["--each-animation", "jobs.txt"], "--each-animation needs --each"),
    (["a.txt", "b.txt"], "give one JOBS file"),
    (["bad_line.txt"], "bad_line.txt:2: No such option '--nope'"),
    (["unknown.txt"], "unknown.txt:1: unknown command 'rendr'"),
])
def test_usage_errors(run_cli, tmp_path, monkeypatch, args, msg):
    from helpers import assert_clean_error
    monkeypatch.chdir(tmp_path)
    (tmp_path / "jobs.txt").write_text("info x.glb\n")
    (tmp_path / "bad_line.txt").write_text("info x.glb\nrender x.glb --nope\n")
    (tmp_path / "unknown.txt").write_text("rendr x.glb\n")
    code, out, err = run_cli("batch", *args)
    assert_clean_error(code, out, err, contains=msg, exit_code=2)
    assert not (tmp_path / "out").exists()


def test_each_template_runs(tmp_path):
    code, out, err = batch(tmp_path, "--each", f"{SAMPLES}/*.glb", "--each-animation", "--json",
                           "--workers", "2", "--", "bake", "{model}", "--fps", "5",
                           "--vertices", "out/{stem}/{anim}.npz")
    assert code == 0, err
    rep = json.loads(out)
    names = sorted(str(p.relative_to(tmp_path / "out")) for p in (tmp_path / "out").rglob("*.npz"))
    # CesiumMan's 19 unnamed animations are numbered; Fox's are named
    assert names == sorted([f"CesiumMan/{i}.npz" for i in range(19)]
                           + ["Fox/Run.npz", "Fox/Survey.npz", "Fox/Walk.npz"]), names
    assert rep["jobs"] == 22 and rep["ok"] == 22


def _children(pid: int) -> list[int]:
    """Worker processes of a local batch (spawned multiprocessing children)."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text()
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().replace(b"\0", b" ")
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])
        if ppid == pid and b"spawn_main" in cmd and b"resource_tracker" not in cmd:
            out.append(int(d))
    return out


def test_local_worker_killed_mid_batch(tmp_path):
    (tmp_path / "jobs.txt").write_text(
        f"render {SAMPLES}/Fox.glb -a Survey --fps 24 -o out/s/s_####.png {R}\n"
        f"render {SAMPLES}/Fox.glb -a Run --fps 24 -o out/r.gif {R}\n")
    proc = subprocess.Popen(ANIMBAKE + ["batch", "jobs.txt", "--workers", "2", "--chunk", "3",
                                        "--json"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    killed = None
    deadline = time.time() + 120
    while killed is None and time.time() < deadline and proc.poll() is None:
        done = list((tmp_path / "out").rglob("*.png")) if (tmp_path / "out").exists() else []
        kids = _children(proc.pid)
        if len(done) >= 6 and len(kids) == 2:
            os.kill(kids[0], signal.SIGKILL)
            killed = kids[0]
        time.sleep(0.02)
    assert killed is not None, "the batch ended before a worker could be killed"
    out, err = proc.communicate(timeout=240)
    assert proc.returncode == 0, err
    rep = json.loads(out)
    assert rep["failed"] == 0 and rep["ok"] == len(rep["tasks"]), err
    workers = {t["worker"] for t in rep["tasks"]}
    assert len(workers) >= 3, f"a new pool replaced the broken one: {workers}"
    files = sorted(p for p in (tmp_path / "out").rglob("*") if p.is_file())
    assert [p.name for p in files if p.suffix == ".gif"] == ["r.gif"]
    assert len(files) == 83 + 1
    for p in files:
        _valid(p)
    with Image.open(tmp_path / "out" / "r.gif") as im:
        assert im.n_frames == _frames("Run", 24)
    assert not [p for p in (tmp_path / "out").rglob(".*")], "no temporary file or folder left"


def test_progress_bar_on_a_terminal(tmp_path):
    (tmp_path / "jobs.txt").write_text(
        f"render {SAMPLES}/Fox.glb -a Walk --fps 12 -o out/w_####.png {R}\n")

    def run(*extra):
        return run_with_tty_stderr(ANIMBAKE + ["batch", "jobs.txt", "--workers", "1", "--chunk",
                                               "4", *extra], cwd=tmp_path, timeout=120)

    code, err = run()
    assert code == 0 and "batch" in err and "100%" in err, err
    assert "4/4 tasks, 10/10 frames" in err, err  # the shot's camera and 3 chunks
    assert "batch: 1 job(s), 4 task(s): 4 done, 0 skipped, 0 failed" in err, err
    code, err = run("--quiet", "--force")
    assert code == 0 and err == "", err


def test_task_warnings_are_collected(tmp_path):
    import importlib
    _many_skipped = importlib.import_module("test_diagnostics")._many_skipped
    path = _many_skipped(tmp_path)
    (tmp_path / "jobs.txt").write_text(f"bake {path} --vertices out/a.npz\n"
                                       f"bake {path} --poses out/b.npz\n")
    code, out, err = batch(tmp_path, "jobs.txt", "--workers", "1", "--json")
    assert code == 0, err
    w = json.loads(out)["warnings"]
    assert len(w) == 1 and w[0]["count"] == 2 and w[0]["level"] == "warning", w
    assert w[0]["message"].startswith("jobs.txt:1: animations[0].channels[0]: "), w
    assert "(30 times)" in w[0]["message"]
    code, out, err = batch(tmp_path, "jobs.txt", "--workers", "1", "--force")
    lines = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert len(lines) == 1 and "(2 times)" in lines[0], err


def test_chunked_video_and_apng_are_assembled(tmp_path):
    import imageio_ffmpeg
    (tmp_path / "jobs.txt").write_text(
        f"render {SAMPLES}/Fox.glb -a Run --fps 24 -o out/r.mp4 {R}\n"
        f"render {SAMPLES}/Fox.glb -a Run --fps 24 -o out/r.apng {R} --png-compression 1\n")
    code, out, err = batch(tmp_path, "jobs.txt", "--workers", "2", "--chunk", "10", "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert [t["where"] for t in rep["tasks"]] == [
        f"jobs.txt:{j} {p}" for j in (1, 2)
        for p in ("camera", "chunk 1/3", "chunk 2/3", "chunk 3/3", "assemble")]
    nframes, _ = imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "out" / "r.mp4"))
    assert nframes == _frames("Run", 24, "x.mp4")
    with Image.open(tmp_path / "out" / "r.apng") as im:
        assert im.n_frames == _frames("Run", 24, "x.apng") and im.size == (64, 64)
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["r.apng", "r.mp4"], \
        "the chunk folders are gone"
    # the same bytes as one whole render of each line (this machine's x264 for the MP4)
    for line in (tmp_path / "jobs.txt").read_text().splitlines():
        argv = shlex.split(line.replace("out/", "whole/"))
        subprocess.run(ANIMBAKE + argv + ["-q"], cwd=tmp_path, check=True, timeout=120)
    for name in ("r.mp4", "r.apng"):
        assert (tmp_path / "out" / name).read_bytes() == (tmp_path / "whole" / name).read_bytes(), \
            name


def test_stdout_of_tasks_in_job_order(tmp_path):
    (tmp_path / "jobs.txt").write_text(f"info {SAMPLES}/SimpleSkin.gltf --json\n"
                                       f"info {SAMPLES}/Fox.glb --json\n")
    code, out, err = batch(tmp_path, "jobs.txt", "--workers", "2")
    assert code == 0, err
    dec, docs, i = json.JSONDecoder(), [], 0
    while i < len(out):
        d, i = dec.raw_decode(out, i)
        docs.append(d)
        while i < len(out) and out[i].isspace():
            i += 1
    alone = [json.loads(subprocess.run(ANIMBAKE + ["info", str(SAMPLES / n), "--json"],
                                       capture_output=True, text=True, check=True).stdout)
             for n in ("SimpleSkin.gltf", "Fox.glb")]
    assert docs == alone


def test_unreachable_scheduler(run_cli, tmp_path, monkeypatch):
    from animbake import defaults
    from helpers import assert_clean_error
    monkeypatch.setattr(defaults, "BATCH_CONNECT_TIMEOUT", 1)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "jobs.txt").write_text(f"info {SAMPLES}/Fox.glb\n")
    code, out, err = run_cli("batch", "jobs.txt", "--scheduler", "tcp://127.0.0.1:1")
    assert_clean_error(code, out, err, contains="--scheduler tcp://127.0.0.1:1: cannot connect")


def test_render_default_output_is_chunked_and_resumed(tmp_path):
    (tmp_path / "jobs.txt").write_text(f"render {SAMPLES}/Fox.glb -a Walk --fps 24 {R}\n")
    code, out, err = batch(tmp_path, "jobs.txt", "--workers", "2", "--chunk", "6", "--json")
    assert code == 0, err
    rep = json.loads(out)
    assert [t["where"] for t in rep["tasks"]] == ["jobs.txt:1 camera"] + [
        f"jobs.txt:1 chunk {c}/3" for c in (1, 2, 3)]
    # the command's default: <stem>_frames/<stem>_####.png in the current folder
    assert sorted(p.name for p in (tmp_path / "Fox_frames").iterdir()) == [
        f"Fox_{n:04d}.png" for n in range(1, 19)]
    code, out, err = batch(tmp_path, "jobs.txt", "--workers", "2", "--chunk", "6", "--json")
    assert code == 0 and {t["status"] for t in json.loads(out)["tasks"]} == {"skipped"}, err
