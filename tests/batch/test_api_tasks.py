"""Batch workers run the public API's command objects (not argv through click)
and send back reports as data."""

import json
import pickle
import subprocess
import sys

import numpy as np

import animbake
from animbake import modelcache
from animbake.api.bake import BakeCommand
from animbake.api.render import RenderCommand
from animbake.batch.jobs import Job
from animbake.batch.plan import plan
from animbake.cli.batch import command_for, parse_job, run_command
from helpers import ROOT, SAMPLES

FOX = str(SAMPLES / "Fox.glb")


def test_a_task_is_a_command_object_that_round_trips(tmp_path):
    """argv -> command object -> pickle (as it travels to a worker) -> run: the
    report is data, equal to the API's, and the files are the same bytes."""
    cmd, show = command_for(["bake", FOX, "-o", str(tmp_path / "b.glb"), "--tolerance",
                             "0.5%", "--json"])
    assert isinstance(cmd, BakeCommand) and show == {"as_json": True, "quiet": False}
    assert cmd.tolerance == "0.5%" and cmd.output == str(tmp_path / "b.glb")
    travelled = pickle.loads(pickle.dumps(cmd))
    r = run_command(travelled, show)
    assert r["exit_code"] == 0 and r["error"] is None, r
    api = animbake.bake(FOX, tmp_path / "a.glb", tolerance="0.5%").as_dict()
    got = r["report"]["gltf"]
    for d in (got, api):
        for k in ("seconds", "output"):
            d.pop(k)
        for a in d["animations"]:
            a.pop("check_seconds")
    assert got == api
    assert (tmp_path / "a.glb").read_bytes() == (tmp_path / "b.glb").read_bytes()
    doc = json.loads(r["stdout"])  # --json: the report on stdout, as the command prints it
    assert doc["gltf"]["keys_after"] == api["keys_after"] and "seconds" in doc


def test_a_failing_command_object_reports_its_error_as_data(tmp_path):
    cmd, show = command_for(["render", FOX, "-o", str(tmp_path / "x.png"), "--time", "99"])
    r = run_command(cmd, show)
    assert r["exit_code"] == 2 and r["report"] is None and r["stdout"] == ""
    # the job line's own option names, as the command line says them
    assert r["error"].startswith("--time 99: outside the clip"), r["error"]
    assert not (tmp_path / "x.png").exists()


def test_warnings_come_back_as_lines(tmp_path):
    cmd, show = command_for(["bake", str(SAMPLES / "CesiumMan.glb"), "--vertices",
                             str(tmp_path / "v.npz"), "--fps", "2", "--device", "cpu"])
    r = run_command(cmd, show)
    assert r["exit_code"] == 0, r
    # CesiumMan's animation 0 moves 1 of 19 nodes: the command's note, as a line
    assert any(w.startswith("note: animation 0") for w in r["warnings"]), r["warnings"]
    assert r["report"]["vertices"]["frames"] == 5
    assert np.load(tmp_path / "v.npz")["times"].size == 5


def test_chunks_are_render_command_objects(tmp_path):
    jobs = [Job("render", (FOX, "-a", "Walk", "--fps", "12", "--size", "64x48", "-o",
                           str(tmp_path / "w.gif")), "jobs.txt:1")]
    tasks = plan(jobs, parse_job, modelcache.load, workers=2, chunk=4, cwd=str(tmp_path))
    cmds = [command_for(t.argv)[0] for t in tasks if t.kind == "command"]
    assert all(isinstance(c, RenderCommand) for c in cmds)
    chunks = [c for c in cmds if c.frames]
    assert [c.frames for c in chunks] == ["1-4", "5-8", "9"], [c.frames for c in chunks]
    cams = {c.load_camera for c in chunks}
    assert len(cams) == 1 and None not in cams, "every chunk reads the one camera file"
    assert all(c.size == "64x48" and c.animation == "Walk" for c in chunks)


def test_planning_a_batch_needs_no_gl(tmp_path):
    """Jobs read, checked, planned and bound to command objects in a process where
    importing moderngl fails: the main process of a batch draws nothing."""
    script = (
        "import sys\n"
        "sys.modules['moderngl'] = None\n"
        "from animbake import modelcache\n"
        "from animbake.batch.jobs import Job\n"
        "from animbake.batch.plan import plan\n"
        "from animbake.cli.batch import check_job, command_for, parse_job\n"
        "fox, out = sys.argv[1], sys.argv[2]\n"
        "jobs = [Job('render', (fox, '-a', 'Run', '-o', out + '/r.gif', '--size', '64x64'),"
        " 'j:1'), Job('bake', (fox, '--vertices', out + '/v.npz'), 'j:2')]\n"
        "for j in jobs:\n"
        "    check_job(j)\n"
        "tasks = plan(jobs, parse_job, modelcache.load, 2, 3, cwd=out)\n"
        "print(len(tasks), sorted({type(command_for(t.argv)[0]).__name__ "
        "for t in tasks if t.kind == 'command'}))\n"
        "print('moderngl' in sys.modules and sys.modules['moderngl'] is not None)\n")
    p = subprocess.run([sys.executable, "-c", script, FOX, str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    first, second = p.stdout.strip().splitlines()
    n, kinds = first.split(" ", 1)
    assert int(n) > 3 and kinds == "['BakeCommand', 'RenderCommand']", p.stdout
    assert second == "False", "moderngl was imported"
