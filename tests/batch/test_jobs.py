"""Jobs files, templates, frame lists and the plan of a batch (no workers)."""

import json
import os

import pytest

from animbake import modelcache as cache
from animbake.batch.jobs import Job, anim_label, expand_template, read_jobs
from animbake.batch.plan import default_chunk, plan, replace_option, up_to_date
from animbake.rendering.frames import frame_ranges as frame_spec
from animbake.errors import AnimbakeError, UsageError
from helpers import SAMPLES

FOX = str(SAMPLES / "Fox.glb")


def test_text_jobs_file(tmp_path):
    p = tmp_path / "jobs.txt"
    p.write_text("# a comment\n\nrender 'my model.glb' -o 'out/a b_####.png' --fps 24\n"
                 "  animbake bake m.glb --vertices v.npz\n")
    jobs = read_jobs(str(p))
    assert jobs == [Job("render", ("my model.glb", "-o", "out/a b_####.png", "--fps", "24"),
                        "jobs.txt:3"),
                    Job("bake", ("m.glb", "--vertices", "v.npz"), "jobs.txt:4")]


def test_json_and_yaml_jobs(tmp_path):
    items = [{"command": "render", "args": ["m.glb", "-o", "x_####.png"]},
             {"command": "bake", "args": "m.glb --vertices 'v 1.npz'"}]
    (tmp_path / "j.json").write_text(json.dumps(items))
    (tmp_path / "j.yaml").write_text(
        "- command: render\n  args: [m.glb, -o, x_####.png]\n"
        "- command: bake\n  args: m.glb --vertices 'v 1.npz'\n")
    for name in ("j.json", "j.yaml"):
        jobs = read_jobs(str(tmp_path / name))
        assert [j.argv() for j in jobs] == [["render", "m.glb", "-o", "x_####.png"],
                                            ["bake", "m.glb", "--vertices", "v 1.npz"]], name
        assert jobs[1].where == f"{name}: job 2"


@pytest.mark.parametrize("name,text,msg", [
    ("j.json", "[{\"command\": 3}]", "j.json: job 1: expected {command"),
    ("j.json", "{\"command\": \"x\"}", "expected a non-empty list"),
    ("j.json", "[{\"command\": \"render\", \"argz\": []}]", "unknown key(s) argz"),
    ("j.json", "[1,", "j.json:1: not JSON"),
    ("j.yaml", "- command: render\n  args: [a, {b: 1}]\n", "args must be a list of strings"),
    ("j.yaml", "- [\n", "not valid YAML"),
    ("j.txt", "render 'unclosed\n", "j.txt:1: cannot split the line"),
    ("j.txt", "render m.glb -o \"x\\\n", "j.txt:1: cannot split the line"),
    ("j.txt", "# only comments\n", "no jobs in the file"),
    ("j.txt", "batch other.txt\n", "a batch cannot run another batch"),
])
def test_bad_jobs_files(tmp_path, name, text, msg):
    p = tmp_path / name
    p.write_text(text)
    with pytest.raises(AnimbakeError) as e:
        read_jobs(str(p))
    assert msg in str(e.value), str(e.value)


def test_each_template(tmp_path):
    (tmp_path / "models" / "sub").mkdir(parents=True)
    for n in ("models/a.glb", "models/sub/b.glb", "models/c.txt"):
        (tmp_path / n).write_bytes(b"x")
    pat = str(tmp_path / "models" / "**" / "*.glb")
    jobs = expand_template(pat, ("render", "{model}", "-o", "out/{stem}/{stem}_####.png",
                                 "--note={dir}"), False, None)
    a, b = str(tmp_path / "models" / "a.glb"), str(tmp_path / "models" / "sub" / "b.glb")
    assert [j.argv() for j in jobs] == [
        ["render", a, "-o", "out/a/a_####.png", f"--note={os.path.dirname(a)}"],
        ["render", b, "-o", "out/b/b_####.png", f"--note={os.path.dirname(b)}"]]
    with pytest.raises(UsageError, match="no file matches"):
        expand_template(str(tmp_path / "*.fbx"), ("render", "{model}"), False, None)
    with pytest.raises(UsageError, match=r"unknown placeholder \{name\}"):
        expand_template(pat, ("render", "{name}"), False, None)
    with pytest.raises(UsageError, match="needs --each-animation"):
        expand_template(pat, ("render", "{model}", "-o", "{anim}.gif"), False, None)
    with pytest.raises(UsageError, match="every animation writes the same files"):
        expand_template(pat, ("render", "{model}", "-o", "x.gif"), True, lambda p: ["a"])


def test_each_animation():
    jobs = expand_template(FOX, ("render", "{model}", "-o", "{stem}_{anim}.gif"), True,
                           lambda p: [c.name for c in cache.load(p).clips])
    assert [j.argv()[3:] for j in jobs] == [
        ["Fox_Survey.gif", "--animation", "0"], ["Fox_Walk.gif", "--animation", "1"],
        ["Fox_Run.gif", "--animation", "2"]]
    # the template's own --animation is kept (and {anim_index} fills it)
    jobs = expand_template(FOX, ("bake", "{model}", "-a", "{anim_index}", "--vertices",
                                 "{anim}.npz"), True, lambda p: ["", "a/b", "ok"])
    assert [j.argv()[2:] for j in jobs] == [["-a", "0", "--vertices", "0.npz"],
                                            ["-a", "1", "--vertices", "a_b.npz"],
                                            ["-a", "2", "--vertices", "ok.npz"]]
    assert anim_label("../x y", 4) == "x_y" and anim_label("..", 7) == "7"


def test_frame_spec_and_options():
    assert frame_spec([1, 2, 3, 5, 7, 8]) == "1-3,5,7-8"
    assert frame_spec([4]) == "4"
    argv = ["render", "m.glb", "-oX.png", "--frames", "1-9", "--output=y.png", "-a", "1",
            "--frames=3", "--contact-sheet", "s.png"]
    assert replace_option(argv, ("-o", "--output"), "z_####.png") == [
        "render", "m.glb", "--frames", "1-9", "-a", "1", "--frames=3", "--contact-sheet",
        "s.png", "-o", "z_####.png"]
    assert replace_option(argv, ("--frames",), None) == [
        "render", "m.glb", "-oX.png", "--output=y.png", "-a", "1", "--contact-sheet", "s.png"]
    assert default_chunk(30, 2) == 8, "at least BATCH_MIN_CHUNK frames"
    assert default_chunk(600, 2) == 100, "3 tasks per worker"


def _parse(job):
    from animbake.cli.batch import parse_job
    return parse_job(job)


def test_plan_chunks_and_assembly(tmp_path):
    jobs = [Job("render", (FOX, "-a", "Walk", "--fps", "12", "-o", str(tmp_path / "w.gif"),
                           "--contact-sheet", str(tmp_path / "s.png"), "--size", "64x64"), "j:1"),
            Job("render", (FOX, "-a", "Walk", "--fps", "12", "--frames", "2-9x2",
                           "-o", str(tmp_path / "f_##.png")), "j:2"),
            Job("bake", (FOX, "--vat", str(tmp_path / "v.png")), "j:3")]
    tasks = plan(jobs, _parse, cache.load, workers=2, chunk=4)
    # Walk at 12 fps to a looping GIF: 9 frames (the clip's last frame equals its first)
    # -> chunks 1-4, 5-8, 9 into a private folder, then assembly
    gif = [t for t in tasks if t.job == 0]
    # one camera task fits the shot's camera; every chunk and the sheet load its file
    cam, gif = gif[0], gif[1:]
    camfile = cam.spec["camera"]
    assert cam.argv == ["render", FOX, "-a", "Walk", "--fps", "12", "--size", "64x64",
                        "--save-camera", camfile, "--camera-only"], cam.argv
    assert cam.outputs == [camfile] and cam.scratch == camfile
    assert os.path.basename(camfile).startswith(".w.gif.") and camfile.endswith(".camera.json")
    assert [t.argv[-1] for t in gif[:3]] == ["1-4", "5-8", "9"]
    assert all(t.deps == [cam.id] and t.argv[t.argv.index("--load-camera") + 1] == camfile
               for t in gif[:3]), "the chunks wait for and load the one camera"
    sheet, asm = gif[3], gif[4]
    scratch = asm.scratch
    assert os.path.dirname(scratch) == str(tmp_path) and os.path.basename(scratch).startswith(
        ".w.gif.")
    assert all("--contact-sheet" not in t.argv and t.argv[t.argv.index("-o") + 1].startswith(
        scratch) for t in gif[:3])
    # the sheet renders its own frames: the job's command line without -o
    assert sheet.argv == ["render", FOX, "-a", "Walk", "--fps", "12", "--contact-sheet",
                          str(tmp_path / "s.png"), "--size", "64x64", "--frames", "1-9"]
    assert sheet.outputs == [str(tmp_path / "s.png")] and sheet.frames == 9
    assert asm.kind == "assemble" and asm.deps == [t.id for t in gif[:3]]
    assert asm.outputs == [str(tmp_path / "w.gif")]
    assert [n for n, _, _ in asm.spec["frames"]] == list(range(1, 10))
    # a sequence's chunks write the final names: frames 2,4,6,8 in one chunk of 4
    seq = [t for t in tasks if t.job == 1]
    assert len(seq) == 1 and seq[0].outputs == [str(tmp_path / f"f_0{n}.png") for n in (2, 4, 6, 8)]
    vat = [t for t in tasks if t.job == 2][0]
    assert vat.outputs == [str(tmp_path / "v.png"), str(tmp_path / "v.json")]
    assert vat.optional == [str(tmp_path / "v_normals.png")]
    assert vat.inputs == [FOX]


def test_plan_refuses_two_jobs_writing_one_file(tmp_path):
    jobs = [Job("bake", (FOX, "--vertices", "a.npz"), "j:1"),
            Job("bake", (FOX, "--poses", "./a.npz"), "j:2")]
    with pytest.raises(UsageError, match="j:1 and j:2 both write ./a.npz"):
        plan(jobs, _parse, cache.load, workers=1, chunk=None, cwd=str(tmp_path))


def test_up_to_date(tmp_path):
    src, out = tmp_path / "m.glb", tmp_path / "o.npz"
    src.write_bytes(b"x")
    jobs = [Job("bake", (str(src), "--vertices", str(out)), "j:1")]
    t = plan(jobs, _parse, cache.load, workers=1, chunk=None)[0]
    assert not up_to_date(t), "no output yet"
    out.write_bytes(b"y")
    os.utime(src, ns=(10**18, 10**18))
    os.utime(out, ns=(2 * 10**18, 2 * 10**18))
    assert up_to_date(t)
    os.utime(src, ns=(3 * 10**18, 3 * 10**18))
    assert not up_to_date(t), "input newer than the output"


def test_model_cache(tmp_path):
    import shutil
    p = tmp_path / "a.gltf"
    shutil.copy(SAMPLES / "SimpleSkin.gltf", p)
    cache.enable(2)
    try:
        cache.clear()
        before = dict(cache.stats)
        m1 = cache.load(str(p))
        assert cache.load(str(p)) is m1, "second load served from the cache"
        assert cache.stats["hits"] == before["hits"] + 1
        st = os.stat(p)
        os.utime(p, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))
        assert cache.load(str(p)) is not m1, "a rewritten file is read again"
        cache.enable(0)
        assert cache.load(str(p)) is not cache.load(str(p)), "off: every load reads"
    finally:
        cache.enable(0)
        cache.clear()


def test_assembly_of_missing_frames_fails_cleanly(tmp_path):
    from animbake.batch.plan import Task
    from animbake.batch.worker import execute
    scratch = tmp_path / ".a.gif.x.frames"
    scratch.mkdir()
    t = Task(id="t0001", job=0, where="j:1 assemble", kind="assemble", cwd=str(tmp_path),
             outputs=["a.gif"], scratch=str(scratch),
             spec={"kind": "animated", "output": "a.gif", "fps": 10, "size": (8, 8),
                   "level": None, "frames": [(1, 0.0, str(scratch / "f_1.png"))]})
    r = execute(t, runner=None)
    assert r["status"] == "failed" and r["exit_code"] == 1, r
    assert r["error"].startswith(f"{scratch / 'f_1.png'}: cannot read a chunk's frame"), r
    assert not (tmp_path / "a.gif").exists() and scratch.is_dir(), "kept for a resume"
    assert [p.name for p in tmp_path.iterdir()] == [scratch.name], "no temporary file left"


class _SyncExecutor:
    """Runs each task at submit time with a given outcome (for the driver's logic)."""

    workers = 1

    def __init__(self, outcome):
        self.outcome, self.ran = outcome, []

    def submit(self, task):
        from concurrent.futures import Future
        f = Future()
        self.ran.append(task.id)
        f.set_result({"id": task.id, "status": self.outcome(task), "exit_code": 0,
                      "error": "boom", "warnings": [], "stdout": "", "seconds": 0.1,
                      "worker": "w", "outputs": []})
        return f

    def wait(self, futures):
        return set(futures)

    def result(self, f):
        return f.result()


def test_driver_runs_dependents_after_their_chunks_and_not_after_a_failure():
    from animbake.batch.plan import Task
    from animbake.batch.run import run_tasks
    mk = lambda i, **kw: Task(id=i, job=0, where=f"j:1 {i}", kind="command", **kw)  # noqa: E731
    tasks = [mk("c1"), mk("c2"), mk("a", deps=["c1", "c2"]), mk("d1"), mk("b", deps=["d1"]),
             mk("s", skipped=True), mk("e", deps=["s"])]
    ex = _SyncExecutor(lambda t: "failed" if t.id == "d1" else "ok")
    res = run_tasks(tasks, ex)
    assert ex.ran.index("a") > max(ex.ran.index("c1"), ex.ran.index("c2"))
    assert "b" not in ex.ran and res["b"]["status"] == "failed"
    assert res["b"]["error"] == "not run: j:1 d1 failed", "a command task waiting on a failure"
    assert res["s"]["status"] == "skipped" and res["e"]["status"] == "ok"


def test_npz_outputs_carry_a_fixed_zip_timestamp(run_cli, tmp_path):
    """The same arrays give the same bytes whenever they are written (vertex cache, poses)."""
    import zipfile

    from animbake.fsutil import NPZ_DATE_TIME
    code, _, err = run_cli("bake", str(SAMPLES / "SimpleSkin.gltf"), "--fps", "5",
                           "--vertices", tmp_path / "v.npz", "--poses", tmp_path / "p.npz")
    assert code == 0, err
    for name in ("v.npz", "p.npz"):
        with zipfile.ZipFile(tmp_path / name) as z:
            stamps = {i.filename: i.date_time for i in z.infolist()}
        assert stamps and set(stamps.values()) == {NPZ_DATE_TIME}, (name, stamps)
