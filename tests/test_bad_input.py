"""Every class of broken input ends in exit 1 and one 'error:' line."""

import json
import os
import struct
import tracemalloc

import numpy as np
import pytest

from helpers import SAMPLES, assert_clean_error
from gltfbuild import Builder, triangle_mesh


def base():
    #   0 root (animated translation) -> 1 mesh node
    b = Builder()
    mesh = triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b.doc["nodes"] = [{"children": [1]}, {"mesh": mesh}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [1, 0, 0]], "LINEAR")])
    return b


def mutate_doc(fn):
    def make(tmp_path):
        b = base()
        fn(b.doc, b)
        return b.save(tmp_path / "bad.gltf")
    return make


def _glb_bytes(tmp_path):
    return open(base().save(tmp_path / "ok.glb"), "rb").read()


def _write(tmp_path, name, data):
    p = tmp_path / name
    p.write_bytes(data)
    return str(p)


CASES = {
    "missing file": (lambda tp: str(tp / "nope.glb"), "no such file"),
    "directory": (lambda tp: str(tp), "directory"),
    "truncated glb": (lambda tp: _write(tp, "t.glb", _glb_bytes(tp)[:50]), "GLB"),
    "truncated glb header": (lambda tp: _write(tp, "t.glb", _glb_bytes(tp)[:7]), "header"),
    "mis-sized glb": (lambda tp: _write(tp, "t.glb", _glb_bytes(tp)[:8] + struct.pack(
        "<I", len(_glb_bytes(tp)) + 4) + _glb_bytes(tp)[12:]), "header says"),
    "glb version 1": (lambda tp: _write(tp, "t.glb", _glb_bytes(tp)[:4] + struct.pack("<I", 1)
                                        + _glb_bytes(tp)[8:]), "version"),
    "glb chunk too long": (lambda tp: _write(
        tp, "t.glb", _glb_bytes(tp)[:12] + struct.pack("<I", 10**6) + _glb_bytes(tp)[16:]),
        "claims"),
    "invalid json": (lambda tp: _write(tp, "j.gltf", b'{"asset": {"version": "2.0"'), "invalid JSON"),
    "json not an object": (lambda tp: _write(tp, "j.gltf", b"[1, 2]"), "not an object"),
    "json NaN literal": (lambda tp: _write(tp, "j.gltf",
                                           b'{"asset":{"version":"2.0"},"nodes":[{"translation":[NaN,0,0]}]}'),
                         "invalid JSON"),
    "not utf-8": (lambda tp: _write(tp, "j.gltf", b'{"asset": "\xff\xfe"}'), "UTF-8"),
    "no asset": (mutate_doc(lambda d, b: d.pop("asset")), "asset"),
    "glTF 1.0": (mutate_doc(lambda d, b: d["asset"].update(version="1.0")), "2.x"),
    "node mesh out of range": (mutate_doc(lambda d, b: d["nodes"][1].update(mesh=7)), "mesh"),
    "child out of range": (mutate_doc(lambda d, b: d["nodes"][0].update(children=[9])), "children"),
    "scene node out of range": (mutate_doc(lambda d, b: d["scenes"][0].update(nodes=[5])), "scenes"),
    "accessor index out of range": (mutate_doc(
        lambda d, b: d["meshes"][0]["primitives"][0]["attributes"].update(POSITION=99)), "accessor 99"),
    "accessor past its view": (mutate_doc(lambda d, b: d["accessors"][0].update(count=50)), "need"),
    "view past its buffer": (mutate_doc(lambda d, b: d["bufferViews"][0].update(byteLength=10**6)),
                             "reach past"),
    "buffer shorter than byteLength": (mutate_doc(
        lambda d, b: d.setdefault("_fix", 1) and None), None),  # replaced below
    "sampler count mismatch": (mutate_doc(
        lambda d, b: d["accessors"][d["animations"][0]["samplers"][0]["output"]].update(count=1)),
        "output accessor"),
    "non-increasing times": (None, "strictly increasing"),
    "node cycle": (mutate_doc(lambda d, b: d["nodes"][1].update(children=[0])), "cycle"),
    "self child": (mutate_doc(lambda d, b: d["nodes"][1].update(children=[1])), "itself"),
    "two parents": (mutate_doc(lambda d, b: (d["nodes"].append({"children": [1]}),)), "two parents"),
    "NaN keyframe": (None, "NaN"),
    "Inf keyframe": (None, "infinite"),
    "unknown interpolation": (mutate_doc(
        lambda d, b: d["animations"][0]["samplers"][0].update(interpolation="BEZIER")), "BEZIER"),
    "unknown path type": (mutate_doc(lambda d, b: d["nodes"][0].update(translation="x")),
                          "translation"),
    "required basisu": (mutate_doc(lambda d, b: d.update(
        extensionsUsed=["KHR_texture_basisu"],
        extensionsRequired=["KHR_texture_basisu"])), "KHR_texture_basisu"),
    "uri escapes folder": (mutate_doc(lambda d, b: None), "outside"),
    "absolute uri": (None, "absolute"),
    "http uri": (None, "scheme"),
    "missing buffer file": (None, "not found"),
    "bad base64": (None, "base64"),
    "billion-vertex accessor": (mutate_doc(
        lambda d, b: d["accessors"][0].update(count=1_000_000_000)), "need"),
    "joint index out of range": (None, "joint index"),
    "index out of range": (None, "index"),
    "skin without mesh": (mutate_doc(lambda d, b: (d["nodes"][0].update(skin=0),
                                                   d.update(skins=[{"joints": [1]}]))), "skin"),
    "zero quaternion": (mutate_doc(lambda d, b: d["nodes"][0].update(rotation=[0, 0, 0, 0])),
                        "zero quaternion"),
    "wrong accessor type for rotation": (mutate_doc(lambda d, b: d["animations"][0]["channels"][0][
        "target"].update(path="rotation")), "VEC4"),
}


def _special(name, tmp_path):
    b = base()
    d = b.doc
    samp = d["animations"][0]["samplers"][0]
    if name == "non-increasing times":
        v = b.view(np.array([0, 0], np.float32).tobytes())
        d["accessors"][samp["input"]]["bufferView"] = v
    elif name in ("NaN keyframe", "Inf keyframe"):
        bad = np.nan if name.startswith("NaN") else np.inf
        v = b.view(np.array([[0, 0, 0], [bad, 0, 0]], np.float32).tobytes())
        d["accessors"][samp["output"]]["bufferView"] = v
    elif name == "buffer shorter than byteLength":
        p = b.save(tmp_path / "bad.gltf", external=True)
        with open(tmp_path / "bad.bin", "r+b") as f:
            f.truncate(8)
        return p, "byteLength"
    elif name in ("uri escapes folder", "absolute uri", "http uri", "missing buffer file"):
        sub = tmp_path / "model"
        sub.mkdir()
        p = b.save(sub / "bad.gltf", external=True)
        j = json.loads(open(p).read())
        (tmp_path / "secret.bin").write_bytes(open(sub / "bad.bin", "rb").read())
        j["buffers"][0]["uri"] = {"uri escapes folder": "../secret.bin",
                                  "absolute uri": str(tmp_path / "secret.bin"),
                                  "http uri": "http://example.com/x.bin",
                                  "missing buffer file": "gone.bin"}[name]
        open(p, "w").write(json.dumps(j))
        return p, None
    elif name == "bad base64":
        p = b.save(tmp_path / "bad.gltf")
        j = json.loads(open(p).read())
        j["buffers"][0]["uri"] = "data:application/octet-stream;base64,@@@@"
        open(p, "w").write(json.dumps(j))
        return p, None
    elif name == "joint index out of range":
        prim = d["meshes"][0]["primitives"][0]
        prim["attributes"]["JOINTS_0"] = b.accessor(np.full((3, 4), 5, np.uint8))
        prim["attributes"]["WEIGHTS_0"] = b.accessor(np.tile(np.float32([1, 0, 0, 0]), (3, 1)))
        d["nodes"][1]["skin"] = 0
        d["skins"] = [{"joints": [0]}]
    elif name == "index out of range":
        d["meshes"][0]["primitives"][0]["indices"] = b.accessor(np.array([0, 1, 7], np.uint16))
    return b.save(tmp_path / "bad.gltf"), None


#: Cases that break only the animation: ``info`` lists it as broken with the
#: reason, a command that selects it fails.
ANIMATION_CASES = {"sampler count mismatch", "non-increasing times", "NaN keyframe",
                   "Inf keyframe", "unknown interpolation", "wrong accessor type for rotation"}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("command", ["info", "bake"])
def test_bad_input_is_one_clean_error(name, command, tmp_path, run_cli):
    make, contains = CASES[name]
    special = make is None or name in ("buffer shorter than byteLength", "uri escapes folder")
    if special:
        path, c2 = _special(name, tmp_path)
        contains = c2 or contains
    else:
        path = make(tmp_path)
    out_path = tmp_path / "out" / "v.npz"
    args = ["info", path] if command == "info" else ["bake", path, "--vertices", out_path]
    before = set(os.listdir(tmp_path))
    code, out, err = run_cli(*args)
    if command == "info" and name in ANIMATION_CASES:
        assert code == 0, err
        line = [ln for ln in out.splitlines() if "BROKEN" in ln]
        assert len(line) == 1 and contains in line[0], out
        return
    assert_clean_error(code, out, err, contains)
    assert not out_path.exists(), "no output on failure"
    assert set(os.listdir(tmp_path)) - before <= {"out"}, "nothing else written"


def test_billion_vertex_accessor_fails_fast_without_allocating(tmp_path, run_cli):
    b = base()
    b.doc["accessors"][0]["count"] = 1_000_000_000
    path = b.save(tmp_path / "big.glb")
    tracemalloc.start()
    code, out, err = run_cli("info", path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert_clean_error(code, out, err, "need")
    assert peak < 50 << 20, f"peak {peak} bytes allocated for a hostile file"


@pytest.mark.parametrize("args,contains,exit_code", [
    (["--fps", "0"], "--fps", 2),
    (["--fps", "-3"], "--fps", 2),
    (["--fps", "nan"], "--fps", 2),
    (["--animation", "nope"], "no animation", 1),
    (["--animation", "40"], "animation", 1),
    (["--start", "2", "--end", "1"], "before", 2),
    (["--fps", "1e9", "--end", "100"], "--fps", 2),
    # no output option: writes ./<stem>_baked.glb
    (["--vertices", "x.txt"], ".npz", 2),
    (["--bogus"], "bogus", 2),
])
def test_bad_options(args, contains, exit_code, tmp_path, run_cli):
    """Data errors exit 1, usage errors (bad or contradicting options) exit 2."""
    if args and args[0] != "--vertices" and "nothing" not in contains:
        args = args + ["--vertices", str(tmp_path / "v.npz")]
    code, out, err = run_cli("bake", SAMPLES / "Fox.glb", *args)
    assert_clean_error(code, out, err, contains, exit_code)
    assert not (tmp_path / "v.npz").exists()


def test_output_never_overwrites_input(tmp_path, run_cli):
    p = tmp_path / "m.npz"
    p.write_bytes(b"x")
    code, out, err = run_cli("bake", p, "--vertices", p)
    assert code == 1 and p.read_bytes() == b"x"


def test_console_script_no_traceback(tmp_path):
    import subprocess
    import sys
    (tmp_path / "x.gltf").write_text("{not json")
    r = subprocess.run([sys.executable, "-m", "animbake", "info", str(tmp_path / "x.gltf")],
                       capture_output=True, text=True)
    assert r.returncode == 1 and r.stderr.startswith("error: ") and "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1


@pytest.mark.parametrize("args,contains", [
    (["--fps", "1e308"], "--fps 1e+308: must be a number in (0, 10000]"),
    (["--start", "-1e308", "--end", "1e308"], "--start -1e+308: must be a number of seconds"),
    (["--end", "inf"], "--end inf"),
    (["--fps", "1000", "--end", "2000"], "limit is 1000000"),
])
def test_option_ranges_are_usage_errors(args, contains, tmp_path, run_cli):
    """Options that got past validation are refused, naming the range (exit 2)."""
    code, out, err = run_cli("bake", SAMPLES / "Fox.glb", "--vertices", tmp_path / "v.npz", *args)
    assert_clean_error(code, out, err, contains, exit_code=2)
    assert list(tmp_path.iterdir()) == []


def test_evaluation_too_large_for_memory_is_refused_before_allocating(tmp_path, run_cli,
                                                                       monkeypatch):
    """A small file asking for a huge evaluation fails at once with the size needed."""
    import time

    import animbake.capacity as R
    b = base()
    path = b.save(tmp_path / "m.glb")
    monkeypatch.setattr(R, "available_memory", lambda: 64 << 20)  # a 64 MiB machine
    t0 = time.perf_counter()
    code, out, err = run_cli("bake", path, "--fps", "10000", "--end", "99",
                             "--vertices", tmp_path / "v.npz")
    assert time.perf_counter() - t0 < 5
    assert_clean_error(code, out, err, "needs")
    assert "GiB" in err or "MiB" in err, err
    assert not (tmp_path / "v.npz").exists()


def test_bake_o_grid_too_large_for_memory_is_refused_at_once(tmp_path, run_cli, monkeypatch):
    """A tiny 40-node clip at --fps 1000 is refused before resampling, with the size."""
    import time

    import animbake.capacity as R
    b = Builder()
    mesh = triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b.doc["nodes"] = [{"mesh": mesh, "children": list(range(1, 40))}] + [{}] * 39
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(i, "translation", [0, 999], [[0, 0, 0], [1, 0, 0]], "LINEAR")
                 for i in range(40)])
    path = b.save(tmp_path / "m.gltf")
    monkeypatch.setattr(R, "available_memory", lambda: 2 << 30)  # a 2 GiB machine
    t0 = time.perf_counter()
    code, out, err = run_cli("bake", path, "--fps", "1000", "-o", tmp_path / "o.glb")
    assert time.perf_counter() - t0 < 5, "refused before any resampling"
    assert_clean_error(code, out, err, "onto 999001 frames (120 values per frame) needs")
    assert not (tmp_path / "o.glb").exists()
