"""The public API (animbake/__init__.py): the same results as the command
line, errors in the caller's terms, warnings through :mod:`warnings`, and the
example scripts."""

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
from PIL import Image

import animbake
from animbake.api.common import in_python_terms
from gltfbuild import Builder, triangle_mesh
from helpers import ROOT, SAMPLES

FOX = str(SAMPLES / "Fox.glb")
MAN = str(SAMPLES / "CesiumMan.glb")
TRI = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]


def _matrix_node_model(tmp_path):
    """A triangle under an animated node that also has a matrix: the reader
    decomposes it and warns (one warning, a known message)."""
    b = Builder()
    mesh = triangle_mesh(b, TRI)
    b.doc["nodes"] = [{"children": [1], "matrix": [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0,
                                                   0, 0, 0, 1]}, {"mesh": mesh}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [0, 0, 3]], "LINEAR")])
    return b.save(tmp_path / "m.gltf")


def test_every_public_name_exists_and_is_documented():
    for name in animbake.__all__:
        obj = getattr(animbake, name)
        if callable(obj) and name != "__version__":
            assert obj.__doc__ and len(obj.__doc__) > 40, f"{name} has no docstring"
    assert set(animbake.__all__) >= {"load", "vertices", "render", "bake", "bake_vertices",
                                     "retarget", "attach", "AnimbakeError",
                                     "AnimbakeWarning"}
    assert issubclass(animbake.AnimbakeWarning, Warning)


def test_import_is_light():
    """`import animbake` (and the version) loads none of numpy, the reader or GL."""
    code = ("import sys, animbake; animbake.__version__; "
            "print(sorted(m for m in ('numpy', 'moderngl', 'animbake.io', 'click') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]", out


def test_load_path_bytes_and_model_agree():
    a = animbake.load(FOX)
    b = animbake.load(open(FOX, "rb").read())
    assert animbake.load(a) is a
    assert [c.name for c in a.clips] == [c.name for c in b.clips] == ["Survey", "Walk", "Run"]
    assert np.array_equal(a.meshes[0].primitives[0].positions,
                          b.meshes[0].primitives[0].positions)


def test_bytes_with_an_external_buffer_is_a_clean_error(tmp_path):
    b = Builder()
    triangle_mesh(b, TRI)
    b.doc["nodes"] = [{"mesh": 0}]
    path = b.save(tmp_path / "ext.gltf", external=True)
    with pytest.raises(animbake.AnimbakeError, match="read from bytes with no folder"):
        animbake.load(open(path, "rb").read())
    with pytest.raises(TypeError, match="expected a path, bytes"):
        animbake.load(3.5)


def test_vertices_equal_the_cli_vertex_cache(tmp_path, run_cli):
    out = tmp_path / "v.npz"
    code, _, err = run_cli("bake", FOX, "--vertices", out, "-a", "Walk", "--fps", "12",
                           "--device", "cpu")
    assert code == 0, err
    cache = np.load(out)
    api = animbake.vertices(FOX, cache["times"], animation="Walk", device="cpu")
    assert sorted(api) == sorted(cache.files)
    for k in cache.files:
        assert api[k].dtype == cache[k].dtype and np.array_equal(api[k], cache[k]), k


def test_bake_report_equals_the_cli_json(tmp_path, run_cli):
    code, out, err = run_cli("bake", MAN, "-o", tmp_path / "cli.glb", "--tolerance", "0.1%",
                             "--json")
    assert code == 0, err
    cli = json.loads(out)["gltf"]
    rep = animbake.bake(MAN, tmp_path / "api.glb", tolerance="0.1%").as_dict()
    for d in (cli, rep):
        d.pop("seconds")
        d.pop("output")
        for a in d["animations"]:
            a.pop("check_seconds")
    assert rep == cli
    assert (tmp_path / "cli.glb").read_bytes() == (tmp_path / "api.glb").read_bytes()


def test_bake_vertices_poses_vat_equal_the_cli(tmp_path, run_cli):
    code, out, err = run_cli("bake", FOX, "--vertices", tmp_path / "c.npz", "--poses",
                             tmp_path / "cp.npz", "--vat", tmp_path / "cv.png", "-a", "Run",
                             "--device", "cpu", "--json")
    assert code == 0, err
    cli = json.loads(out)
    r = animbake.bake_vertices(FOX, tmp_path / "a.npz", animation="Run", device="cpu")
    assert (r.frames, r.vertices) == (cli["vertices"]["frames"], cli["vertices"]["vertices"])
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "c.npz").read_bytes()
    p = animbake.bake_poses(FOX, tmp_path / "ap.npz", animation="Run")
    assert p.as_dict() == dict(cli["poses"], file=str(tmp_path / "ap.npz"))
    assert (tmp_path / "ap.npz").read_bytes() == (tmp_path / "cp.npz").read_bytes()
    v = animbake.bake_vat(FOX, tmp_path / "av.png", animation="Run")
    assert v.frames == cli["vat"]["frames"] and len(v.files) == 2
    assert (tmp_path / "av.png").read_bytes() == (tmp_path / "cv.png").read_bytes()


def test_render_equals_the_cli(tmp_path, run_cli):
    code, out, err = run_cli("render", FOX, "-o", tmp_path / "c.png", "--time", "0.5",
                             "--size", "96x64", "-a", "Walk", "--json")
    assert code == 0, err
    r = animbake.render(FOX, tmp_path / "a.png", time=0.5, size=(96, 64), animation="Walk")
    assert r.files == [str(tmp_path / "a.png")] and r.frames == 1
    assert r.camera.to_json() == json.loads(out)["camera"]
    a = np.asarray(Image.open(tmp_path / "a.png"))
    c = np.asarray(Image.open(tmp_path / "c.png"))
    assert a.shape == (64, 96, 4) and np.array_equal(a, c)


def test_errors_speak_of_keywords_in_python_and_options_on_the_cli(tmp_path, run_cli):
    code, _, err = run_cli("render", FOX, "-o", tmp_path / "x.png", "--time", "99")
    assert code == 2
    line = err.strip().splitlines()[-1]
    assert line.startswith("error: --time 99: outside the clip"), line
    with pytest.raises(animbake.UsageError) as e:
        animbake.render(FOX, tmp_path / "x.png", time=99)
    assert str(e.value) == line[len("error: "):].replace("--time 99", "time=99")
    assert not (tmp_path / "x.png").exists()
    with pytest.raises(animbake.UsageError, match=r"^fps=0: must be a positive number"):
        animbake.bake_vertices(FOX, tmp_path / "v.npz", fps=0)
    with pytest.raises(animbake.AnimbakeError, match=r"nope\.glb: no such file$"):
        animbake.load(str(tmp_path / "nope.glb"))


def test_in_python_terms():
    assert in_python_terms("--fps 1e308: must be a number") == "fps=1e308: must be a number"
    assert in_python_terms("--start/--end apply to --vertices/--poses/--vat; -o bakes "
                           "whole clips") == ("start/end apply to vertices/poses/vat; output "
                                              "bakes whole clips")
    assert in_python_terms("--load-camera cam.json: not JSON") == \
        "load_camera=cam.json: not JSON"
    assert in_python_terms("nodes[3]: 'a--b' is fine") == "nodes[3]: 'a--b' is fine"


def test_warnings_go_through_the_warnings_module(tmp_path, run_cli):
    path = _matrix_node_model(tmp_path)
    with pytest.warns(animbake.AnimbakeWarning, match="matrix") as said:
        m = animbake.load(path)
    assert len([w for w in said if issubclass(w.category, animbake.AnimbakeWarning)]) == 1
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a Model passed in is not warned about again
        animbake.vertices(m, [0.0, 0.5], device="cpu")
    r = animbake.render(m, tmp_path / "s.png", time=0.5, size=(32, 32))
    assert r.warnings == [], r.warnings  # the reader's warning came with load
    with pytest.warns(animbake.AnimbakeWarning, match="matrix"):
        r = animbake.render(path, tmp_path / "s.png", time=0.5, size=(32, 32))
    assert len(r.warnings) == 1 and "matrix" in r.warnings[0], r.warnings
    code, _, err = run_cli("bake", path, "--vertices", tmp_path / "v.npz", "--device", "cpu")
    assert code == 0
    said = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert len(said) == 1 and "matrix" in said[0], err


def test_render_result_carries_its_warnings(tmp_path):
    b = Builder()  # a scene with no mesh: the render warns that the images are empty
    b.doc["nodes"] = [{}]
    b.doc["scenes"] = [{"nodes": [0]}]
    path = b.save(tmp_path / "empty.gltf")
    with pytest.warns(animbake.AnimbakeWarning, match="draws no mesh"):
        r = animbake.render(path, tmp_path / "e.png", size=(16, 16))
    assert r.files == [str(tmp_path / "e.png")]


@pytest.mark.parametrize("script,args,expect", [
    ("vertices_and_still.py", [FOX], ["node", "vertices", "wrote"]),
    ("bake_for_engine.py", [MAN], ["baked.glb:", "vertices.npz:", "refused: time=1e+09"]),
])
def test_example_scripts_run(tmp_path, script, args, expect):
    p = subprocess.run([sys.executable, str(ROOT / "examples" / script), *args,
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    for word in expect:
        assert word in p.stdout, f"{word!r} not in {p.stdout!r}"
    assert "Traceback" not in p.stderr
    written = sorted(f.name for f in (tmp_path / "out").iterdir())
    assert written, "the example wrote nothing"
    if script == "vertices_and_still.py":
        img = Image.open(tmp_path / "out" / "still.png")
        assert img.size == (256, 256)
        assert np.asarray(img)[..., 3].max() == 255  # the fox is drawn


def test_no_module_shadows_a_public_function():
    """A subpackage named like a public function would replace it on import
    (``import animbake.rendering.x`` sets ``animbake.rendering``): none may exist, and
    importing every subpackage first leaves the functions in place."""
    pkg = ROOT / "animbake"
    names = {p.stem for p in pkg.glob("*.py")} | {p.name for p in pkg.iterdir() if p.is_dir()}
    functions = [n for n in animbake.__all__ if n[0].islower() and not n.startswith("__")]
    assert not names & set(functions), names & set(functions)
    mods = sorted(f"animbake.{n}" for n in names if not n.startswith(("_", ".")) and
                  n not in ("shaders", "cli", "__pycache__"))
    code = (f"import {', '.join(mods)}; import animbake; "
            f"print([n for n in {functions!r} if not callable(getattr(animbake, n))])")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=ROOT, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "[]", p.stdout + p.stderr
