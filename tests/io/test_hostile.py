"""Hostile files: every class the fuzz runs found, as a
small file built here, through the commands that read it.

Each must end in success or in one clean ``error:`` line (exit 1); whatever
``bake -o`` writes must load again.
"""

import json
import os
import struct
import subprocess
import sys
import signal
import time
import tracemalloc

import numpy as np
import pytest

from animbake import defaults
from animbake.description import describe
from animbake.io import load
from gltfbuild import Builder, triangle_mesh
from helpers import assert_clean_error

TRI = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]


def base() -> Builder:
    #   0 root (translation animated, LINEAR) -> 1 mesh node (triangle)
    b = Builder()
    mesh = triangle_mesh(b, TRI)
    b.doc["nodes"] = [{"children": [1], "name": "root"}, {"mesh": mesh, "name": "tri"}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [1, 0, 0]], "LINEAR")])
    return b


def with_image(b: Builder) -> Builder:
    # a 1x1 PNG in a bufferView, used by material 0 of the triangle
    import io
    from PIL import Image
    f = io.BytesIO()
    Image.new("RGBA", (2, 2), (200, 100, 50, 255)).save(f, "PNG")
    png = f.getvalue()
    b.doc["images"] = [{"bufferView": b.view(png), "mimeType": "image/png"}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["samplers"] = [{"magFilter": 9729}]
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    uv = b.accessor(np.zeros((3, 2), np.float32))
    b.doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = uv
    return b


def commands(path, tmp_path):
    """The four commands a hostile file must fail cleanly in, each with its output."""
    return {
        "info": ["info", path],
        "bake -o": ["bake", path, "-o", tmp_path / "out.glb"],
        "render": ["render", path, "--time", "0.5", "--size", "16x16", "--samples", "0",
                   "-o", tmp_path / "r.png"],
        "vertices": ["bake", path, "--vertices", tmp_path / "v.npz", "--device", "cpu"],
    }


def run_all(run_cli, path, tmp_path, contains=None, ok=()):
    """Run every command; those in ``ok`` must succeed, the rest fail cleanly
    with ``contains`` in the error (when given). bake -o output must reload."""
    results = {}
    for name, args in commands(path, tmp_path).items():
        code, out, err = run_cli(*args)
        assert "internal error" not in err and "Traceback" not in err, f"{name}: {err}"
        if name in ok:
            assert code == 0, f"{name}: exit {code}: {err}"
        else:
            assert_clean_error(code, out, err, contains)
        if name == "bake -o" and code == 0:
            load(str(tmp_path / "out.glb"))  # anything written reads back
        results[name] = (code, out, err)
    return results


ALL = ("info", "bake -o", "render", "vertices")


# -- type confusion in what only the writer and the renderer read -------------

def _img(fn):
    def make(b):
        with_image(b)
        fn(b.doc)
    return make


TYPE_CASES = {
    "images[0] is a list": (_img(lambda d: d.update(images=[[1, 2]])), "images[0]"),
    "image bufferView out of range": (_img(lambda d: d["images"][0].update(bufferView=99)),
                                      "out of range"),
    "image bufferView a string": (_img(lambda d: d["images"][0].update(bufferView="0")),
                                  "integer"),
    "image bufferView a float": (_img(lambda d: d["images"][0].update(bufferView=0.5)),
                                 "integer"),
    "image bufferView an object": (_img(lambda d: d["images"][0].update(bufferView={})),
                                   "integer"),
    "texture source out of range": (_img(lambda d: d["textures"][0].update(source=5)),
                                    "textures[0].source"),
    "sampler filter unknown": (_img(lambda d: d["samplers"][0].update(magFilter=1)),
                               "magFilter"),
    "material texture index a list": (_img(lambda d: d["materials"][0][
        "pbrMetallicRoughness"]["baseColorTexture"].update(index=[0])), "index"),
    "draco bufferView out of range": (lambda b: b.doc["meshes"][0]["primitives"][0].update(
        extensions={"KHR_draco_mesh_compression": {"bufferView": 40, "attributes": {}}}),
        "KHR_draco_mesh_compression.bufferView"),
    "_CUSTOM attribute past the accessors": (lambda b: b.doc["meshes"][0]["primitives"][0][
        "attributes"].update(_CUSTOM=77), "_CUSTOM"),
    "primitive.extensions a list": (lambda b: b.doc["meshes"][0]["primitives"][0].update(
        extensions=[1]), "extensions must be an object"),
    "node.extensions a string": (lambda b: b.doc["nodes"][1].update(extensions="x"),
                                 "extensions must be an object"),
    "targets [null]": (lambda b: b.doc["meshes"][0]["primitives"][0].update(targets=[None]),
                       "targets[0] must be an object"),
    "camera with a list for perspective": (lambda b: b.doc.update(
        cameras=[{"type": "perspective", "perspective": [1]}]), "cameras[0].perspective"),
    "scene name a list": (lambda b: b.doc["scenes"][0].update(name=[1]), "scenes[0].name"),
    "sparse without indices": (lambda b: b.doc["accessors"][0].update(
        sparse={"count": 1, "values": {"bufferView": 0}}), "indices"),
}


@pytest.mark.parametrize("name", sorted(TYPE_CASES))
def test_type_confusion_is_a_clean_error_everywhere(name, tmp_path, run_cli):
    make, contains = TYPE_CASES[name]
    b = base()
    make(b)
    path = b.save(tmp_path / "bad.gltf")
    run_all(run_cli, path, tmp_path, contains)
    assert not (tmp_path / "out.glb").exists() and not (tmp_path / "r.png").exists()


def test_a_sound_image_file_works_everywhere_and_round_trips(tmp_path, run_cli):
    path = with_image(base()).save(tmp_path / "ok.gltf")
    run_all(run_cli, path, tmp_path, ok=ALL)
    m = load(str(tmp_path / "out.glb"))
    assert m.gltf["images"][0]["mimeType"] == "image/png"


def test_a_file_without_nodes_reads_and_bakes(tmp_path, run_cli):
    b = Builder()
    triangle_mesh(b, TRI)
    path = b.save(tmp_path / "nonodes.gltf")
    code, out, err = run_cli("info", "--json", path)
    assert code == 0, err
    assert json.loads(out)["nodes"] == []
    code, out, err = run_cli("bake", path, "-o", tmp_path / "out.glb")
    assert code == 0, err
    assert load(str(tmp_path / "out.glb")).rig.count == 0


# -- deep JSON ----------------------------------------------------------------

@pytest.mark.parametrize("where", ["extras", "animation"])
@pytest.mark.parametrize("depth", [600, 900, 100_000])
def test_deep_json_is_refused_at_read(where, depth, tmp_path, run_cli):
    doc = base()._finish()
    doc["buffers"][0]["uri"] = "data:application/octet-stream;base64,"  # replaced below
    b = base()
    b.save(tmp_path / "ok.gltf")
    doc = json.loads((tmp_path / "ok.gltf").read_text())
    marker = "__DEEP__"
    if where == "extras":
        doc["extras"] = marker
    else:
        doc["animations"][0]["extras"] = {"x": marker}
    text = json.dumps(doc).replace(json.dumps(marker), "[" * depth + "]" * depth)
    path = tmp_path / "deep.gltf"
    path.write_text(text)
    for args in (["info", path], ["bake", path, "-o", tmp_path / "out.glb"]):
        code, out, err = run_cli(*args)
        assert_clean_error(code, out, err, "nested")
    assert str(defaults.MAX_JSON_DEPTH) in err


def test_json_at_the_depth_limit_round_trips(tmp_path, run_cli):
    b = base()
    nested = []
    for _ in range(defaults.MAX_JSON_DEPTH - 3):  # doc > extras > lists: at the limit
        nested = [nested]
    b.doc["extras"] = nested
    path = b.save(tmp_path / "d.gltf")
    code, out, err = run_cli("bake", path, "-o", tmp_path / "out.gltf")
    assert code == 0, err
    assert load(str(tmp_path / "out.gltf")).gltf["extras"] == nested


# -- names and numbers --------------------------------------------------------

def _raw(tmp_path, b: Builder, replace: dict) -> str:
    """Save ``b`` and replace JSON-encoded markers by raw JSON text."""
    p = b.save(tmp_path / "raw.gltf")
    text = open(p).read()
    for k, v in replace.items():
        assert json.dumps(k) in text
        text = text.replace(json.dumps(k), v)
    open(p, "w").write(text)
    return p


def test_lone_surrogate_names_are_shown_escaped_and_written_back(tmp_path, run_cli):
    b = base()
    b.doc["nodes"][0]["name"] = "__N__"
    b.doc["animations"][0]["name"] = "__A__"
    path = _raw(tmp_path, b, {"__N__": '"bone\\ud800x"', "__A__": '"walk\\udfff"'})
    res = run_all(run_cli, path, tmp_path, ok=ALL)
    out = res["info"][1]
    assert "bone\\ud800x" in out, out
    code, js, err = run_cli("info", "--json", path)
    assert code == 0 and json.loads(js)["nodes"][0]["name"] == "bone\ud800x"
    m = load(str(tmp_path / "out.glb"))
    assert m.rig.names[0] == "bone\ud800x" and m.clips[0].name == "walk\udfff"


def test_numbers_outside_the_double_range_are_refused(tmp_path, run_cli):
    b = base()
    b.doc["extras"] = {"big": "__X__"}
    path = _raw(tmp_path, b, {"__X__": "1e400"})
    for args in (["info", path], ["bake", path, "-o", tmp_path / "out.glb"]):
        code, out, err = run_cli(*args)
        assert_clean_error(code, out, err, "1e400")


def test_huge_integers_become_floats_and_round_trip(tmp_path, run_cli):
    b = base()
    b.doc["extras"] = {"big": "__X__"}
    path = _raw(tmp_path, b, {"__X__": "1" + "0" * 30})
    code, out, err = run_cli("bake", path, "-o", tmp_path / "out.glb")
    assert code == 0, err
    assert load(str(tmp_path / "out.glb")).gltf["extras"]["big"] == 1e30


FORGED = ["Hips\x1b[31mRED\x1b[0m", "nul\x00byte", "x\r\nerror: forged line", "bell\x07",
          "rtl\u202eevil", "line\u2028sep"]


def test_info_never_prints_raw_control_characters(tmp_path, run_cli):
    b = base()
    b.doc["nodes"][0]["name"] = FORGED[0]
    b.doc["nodes"][1]["name"] = FORGED[1]
    b.doc["animations"][0]["name"] = FORGED[2]
    b.doc["meshes"][0]["name"] = FORGED[3]
    b.doc["scenes"][0]["name"] = FORGED[4]
    b.doc["asset"]["generator"] = FORGED[5]
    b.doc["skins"] = [{"joints": [0], "name": FORGED[2]}]
    b.doc["extensionsUsed"] = ["EXT_\x1b[2Jclear"]
    path = b.save(tmp_path / "names.gltf")
    code, out, err = run_cli("info", path)
    assert code == 0, err
    for ch in "\x1b\x00\r\x07\u202e\u2028":
        assert ch not in out and ch not in err, f"raw {ch!r} printed"
    assert not any(ln.startswith("error:") for ln in out.splitlines())
    assert "Hips\\x1b[31mRED" in out and "nul\\x00byte" in out and "x\\r\\nerror: forged" in out
    # --json keeps the names exactly (JSON escapes them)
    code, js, err = run_cli("info", "--json", path)
    assert json.loads(js)["nodes"][0]["name"] == FORGED[0]


# -- files that are not regular files; long URIs --------------------------------

@pytest.mark.parametrize("kind", ["buffer", "image"])
def test_fifo_uris_are_refused_without_blocking(kind, tmp_path, run_cli):
    os.mkfifo(tmp_path / "pipe.bin")
    b = with_image(base())
    path = b.save(tmp_path / "f.gltf")
    doc = json.loads(open(path).read())
    if kind == "buffer":
        doc["buffers"][0]["uri"] = "pipe.bin"
    else:
        doc["images"][0] = {"uri": "pipe.bin", "mimeType": "image/png"}
    open(path, "w").write(json.dumps(doc))
    # a writer that never comes: a blocking open would wait forever; the alarm
    # interrupts it (in the main thread, where the GL context lives)
    def hang(*_):
        raise TimeoutError("a command blocked on a FIFO")

    old = signal.signal(signal.SIGALRM, hang)
    signal.alarm(60)
    try:
        run_all(run_cli, path, tmp_path, "regular file",
                ok=() if kind == "buffer" else ("info", "vertices"))
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def test_long_uris_give_a_shortened_error_line(tmp_path, run_cli):
    b = base()
    path = b.save(tmp_path / "l.gltf")
    doc = json.loads(open(path).read())
    doc["buffers"][0]["uri"] = "a" * 5000 + ".bin"
    open(path, "w").write(json.dumps(doc))
    for args in commands(path, tmp_path).values():
        code, out, err = run_cli(*args)
        assert_clean_error(code, out, err, "…")
        assert len(err) < 400, err
        assert str(defaults.MAX_URI_CHARS) in err


def test_image_uri_missing_is_a_short_error(tmp_path, run_cli):
    b = with_image(base())
    path = b.save(tmp_path / "i.gltf")
    doc = json.loads(open(path).read())
    doc["images"][0] = {"uri": "b" * 3000 + ".png"}
    open(path, "w").write(json.dumps(doc))
    for args in (["bake", path, "-o", tmp_path / "out.glb"],
                 ["render", path, "--time", "0", "--size", "16x16", "-o", tmp_path / "r.png"]):
        code, out, err = run_cli(*args)
        assert_clean_error(code, out, err, "…")
        assert len(err) < 400, err


# -- allocation before validation -----------------------------------------------

def test_buffer_reads_only_byte_length_bytes(tmp_path, run_cli):
    b = base()
    path = b.save(tmp_path / "m.gltf", external=True)
    real = (tmp_path / "m.bin").read_bytes()
    with open(tmp_path / "m.bin", "ab") as f:
        f.truncate(len(real) + (1 << 30))  # a sparse 1 GiB file beside a small buffer
    tracemalloc.start()
    m = load(path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert len(m.buffers[0]) == len(real)
    assert peak < 20 << 20, f"peak {peak} bytes: the whole file was read"


@pytest.mark.parametrize("count", [1_000_000, 89_000_000])
def test_zero_filled_accessors_stop_at_the_limit(count, tmp_path, run_cli):
    # POSITION without a bufferView: zeros, free in the file, `count` vertices
    b = base()
    b.doc["accessors"][0] = {"componentType": 5126, "count": count, "type": "VEC3"}
    for k in range(1, 30):  # many of them: their sum is bounded too
        b.doc["meshes"][0]["primitives"].append(
            {"attributes": {"POSITION": len(b.doc["accessors"])}})
        b.doc["accessors"].append({"componentType": 5126, "count": count, "type": "VEC3"})
    path = b.save(tmp_path / "z.gltf")
    t0 = time.perf_counter()
    code, out, err = run_cli("info", path)
    assert time.perf_counter() - t0 < 10
    assert_clean_error(code, out, err, "MAX_ZERO")


@pytest.mark.parametrize("what", ["POSITION", "indices"])
@pytest.mark.parametrize("count,ok", [(defaults.MAX_ZERO_POSITION_VERTICES, True),
                                      (defaults.MAX_ZERO_POSITION_VERTICES + 1, False)])
def test_zero_filled_positions_are_bounded(what, count, ok, tmp_path, run_cli):
    b = base()
    if what == "POSITION":
        b.doc["accessors"][0] = {"componentType": 5126, "count": count, "type": "VEC3"}
    else:  # zero-filled u8 indices: 4x their stored size once decoded
        b.doc["meshes"][0]["primitives"][0]["indices"] = len(b.doc["accessors"])
        b.doc["accessors"].append({"componentType": 5121, "count": count, "type": "SCALAR"})
    path = b.save(tmp_path / "z.gltf")
    for args in (["info", path], ["bake", path, "--fps", "2", "--vertices", tmp_path / "v.npz"]):
        code, out, err = run_cli(*args)
        if ok:
            assert code == 0, err
        else:
            assert_clean_error(code, out, err, "MAX_ZERO_POSITION_VERTICES")


@pytest.mark.parametrize("n", [defaults.MAX_MORPH_TARGETS + 1, 200_000])
def test_many_morph_targets_stop_at_the_documented_limit(n, tmp_path, run_cli):
    # info shows them (nothing decoded); a command that deforms stops at the limit
    b = base()
    d = b.accessor(np.zeros((3, 3), np.float32))
    b.doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": d}] * n
    b.doc["meshes"][0]["weights"] = [0.0] * n
    path = b.save(tmp_path / "t.glb")
    code, out, err = run_cli("info", "--json", path)
    assert code == 0, err
    assert json.loads(out)["meshes"][0]["morph_targets"] == n
    for args in (["bake", path, "--vertices", tmp_path / "v.npz", "--device", "cpu"],
                 ["render", path, "--time", "0", "--size", "16x16", "-o", tmp_path / "r.png"],
                 ["bake", path, "-o", tmp_path / "o.glb"]):
        code, out, err = run_cli(*args)
        assert_clean_error(code, out, err, "MAX_MORPH_TARGETS")


def test_info_does_not_decode_morph_targets(tmp_path, run_cli):
    # 2000 targets x 100k vertices of sparse zeros: 2.4 GB if decoded
    v, t = 100_000, 2000
    b = Builder()
    pos = b.accessor(np.zeros((v, 3), np.float32), minmax=True)
    b.doc["accessors"] += [{"componentType": 5126, "count": v, "type": "VEC3"}]
    zero = len(b.doc["accessors"]) - 1
    b.doc["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos},
                                        "targets": [{"POSITION": zero}] * t}],
                        "weights": [0.0] * t}]
    b.doc["nodes"] = [{"mesh": 0}]
    path = b.save(tmp_path / "m.glb")
    tracemalloc.start()
    code, out, err = run_cli("info", "--json", path)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert code == 0, err
    assert json.loads(out)["meshes"][0]["morph_targets"] == t
    assert peak < 200 << 20, f"info allocated {peak} bytes"
    code, out, err = run_cli("bake", path, "--vertices", tmp_path / "v.npz", "--device", "cpu")
    assert_clean_error(code, out, err, "MAX_MORPH_BYTES")


def test_morph_targets_decode_on_first_use(tmp_path):
    b = base()
    d = b.accessor(np.float32([[0, 0, 1], [0, 0, 2], [0, 0, 3]]))
    b.doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": d}]
    b.doc["meshes"][0]["weights"] = [0.5]
    m = load(b.save(tmp_path / "t.gltf"))
    tg = m.meshes[0].primitives[0].targets
    assert tg.has("positions") and not tg.has("normals")
    assert tg._data["positions"] is None, "decoded at load"
    np.testing.assert_array_equal(tg.positions[0, :, 2], [1, 2, 3])
    assert tg.normals is None


# -- scale: many nodes, deep chains ---------------------------------------------

@pytest.mark.parametrize("shape", ["flat", "chain"])
def test_many_nodes_load_and_pose_in_linear_time(shape, tmp_path, run_cli):
    n = 20_000
    b = base()
    nodes = [{"translation": [0, 0.001, 0]} for _ in range(n)]
    if shape == "chain":
        for i in range(n - 1):
            nodes[i]["children"] = [i + 1]
    b.doc["nodes"][1]["children"] = [2] if shape == "chain" else list(range(2, n + 2))
    for nd in nodes:
        if "children" in nd:
            nd["children"] = [c + 2 for c in nd["children"]]
    b.doc["nodes"] += nodes
    b.animation([(n + 1, "translation", [0, 1], [[0, 0.001, 0], [1, 0.001, 0]], "LINEAR")])
    path = b.save(tmp_path / "n.glb")
    t0 = time.perf_counter()
    m = load(path)
    assert time.perf_counter() - t0 < 10
    assert m.rig.count == n + 2
    from animbake.evaluate import Evaluation
    ev = Evaluation.create(m, "1", np.array([0.0, 1.0]))
    expect = n * 0.001 if shape == "chain" else 0.001
    np.testing.assert_allclose(ev.world[1, n + 1, :3, 3], [1, expect, 0], atol=1e-6,
                               err_msg="world translation of the last node")


def test_too_many_nodes_is_a_clean_error(tmp_path, run_cli, monkeypatch):
    monkeypatch.setattr(defaults, "MAX_NODES", 10)
    b = base()
    b.doc["nodes"] += [{} for _ in range(20)]
    code, out, err = run_cli("info", b.save(tmp_path / "n.gltf"))
    assert_clean_error(code, out, err, "MAX_NODES")


# -- GLB with trailing bytes ----------------------------------------------------

def test_glb_with_bytes_after_its_length_loads_with_a_warning(tmp_path, run_cli):
    path = base().save(tmp_path / "m.glb")
    with open(path, "ab") as f:
        f.write(b"\0junk\0\0\0")
    code, out, err = run_cli("info", path)
    assert code == 0, err
    assert "8 bytes after the GLB's declared length" in out
    code, out, err = run_cli("bake", path, "-o", tmp_path / "o.glb")
    assert code == 0, err


def test_glb_shorter_than_its_length_is_an_error(tmp_path, run_cli):
    data = bytearray(open(base().save(tmp_path / "m.glb"), "rb").read())
    struct.pack_into("<I", data, 8, len(data) + 4)
    (tmp_path / "s.glb").write_bytes(bytes(data))
    code, out, err = run_cli("info", tmp_path / "s.glb")
    assert_clean_error(code, out, err, "header says")


# -- broken animations ------------------------------------------------

def _broken_second(b: Builder, kind: str):
    """Animation 1 broken by ``kind``; animation 0 stays sound."""
    b.animation([(1, "translation", [0, 1], [[0, 0, 0], [0, 2, 0]], "LINEAR")], name="bad")
    smp = b.doc["animations"][1]["samplers"][0]
    if kind == "non-increasing times":
        b.doc["accessors"][smp["input"]]["bufferView"] = b.view(
            np.float32([1, 1]).tobytes())
    elif kind == "bad accessor":
        smp["output"] = 99
    elif kind == "wrong output type":
        b.doc["animations"][1]["channels"][0]["target"]["path"] = "rotation"


@pytest.mark.parametrize("kind", ["non-increasing times", "bad accessor", "wrong output type"])
def test_one_broken_animation_breaks_only_its_selection(kind, tmp_path, run_cli):
    b = base()
    _broken_second(b, kind)
    path = b.save(tmp_path / "b.gltf")
    code, out, err = run_cli("info", "--json", path)
    assert code == 0, err
    anims = json.loads(out)["animations"]
    assert anims[0]["broken"] is None
    reason = anims[1]["broken"]
    assert reason and {"non-increasing times": "strictly increasing",
                       "bad accessor": "accessor 99",
                       "wrong output type": "VEC4"}[kind] in reason, reason
    code, out, err = run_cli("info", path)
    assert code == 0 and "BROKEN" in out
    # commands that do not select it work ...
    for args in (["bake", path, "--vertices", tmp_path / "v.npz", "-a", "0"],
                 ["render", path, "--time", "0.5", "--size", "16x16", "--samples", "0",
                  "-o", tmp_path / "r.png"],
                 ["bake", path, "--poses", tmp_path / "p.npz"]):
        code, out, err = run_cli(*args)
        assert code == 0, f"{args[0]}: {err}"
    # ... those that select it fail with the reason, 'all' included
    for sel in ("1", "bad", "all"):
        code, out, err = run_cli("bake", path, "--vertices", tmp_path / "w.npz", "-a", sel)
        assert_clean_error(code, out, err, "animation 1 ('bad') is broken")
        assert not (tmp_path / "w.npz").exists()
    # bake -o of the sound one keeps the broken one as it was, or leaves it out
    # (with --tolerance in %, measured over the playable animations only)
    code, out, err = run_cli("bake", path, "-o", tmp_path / "o.glb", "-a", "0",
                             "--tolerance", "1%")
    assert code == 0, err
    m = load(str(tmp_path / "o.glb"))
    if kind == "bad accessor":
        assert len(m.clips) == 1 and "leaves it out" in err
    else:
        assert len(m.clips) == 2 and m.clips[1].broken and "keeps it" in err


# -- stdout errors ----------------------------------------------------------------

@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full")
@pytest.mark.parametrize("json_flag", [[], ["--json"]])
def test_info_to_a_full_disk_is_an_error(json_flag, tmp_path):
    path = base().save(tmp_path / "m.gltf")
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "animbake", "info", *json_flag, path],
                           stdout=full, stderr=subprocess.PIPE, text=True, timeout=60)
    assert r.returncode == 1, r.stderr
    assert r.stderr.startswith("error: cannot write to standard output"), r.stderr
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


# -- round trip through the Khronos validator -------------------------------------

def _validator_issues(path):
    from helpers import ROOT
    script = ROOT / "tools" / "validator" / "validate.mjs"
    if not (ROOT / "tools" / "validator" / "node_modules" / "gltf-validator").exists():
        pytest.skip("glTF-Validator not installed (needs Node.js)")
    r = subprocess.run(["node", str(script), str(path)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    errs = {}
    for m in rep.get("issues", {}).get("messages", []):
        if m.get("severity") == 0:
            errs[m["code"]] = errs.get(m["code"], 0) + 1
    return errs


@pytest.mark.parametrize("case", ["surrogate names", "broken animation", "image", "trailing",
                                  "rich"])
def test_bake_output_passes_the_validator_with_no_new_error(case, tmp_path, run_cli):
    b = base()
    if case == "image":
        with_image(b)
    if case == "broken animation":
        _broken_second(b, "non-increasing times")
    src = tmp_path / "src.glb"
    b.save(src)
    if case == "surrogate names":
        b.doc["nodes"][0]["name"] = "__N__"
        src = tmp_path / "src.gltf"
        src = _raw(tmp_path, b, {"__N__": '"a\\ud800"'})
    if case == "trailing":
        with open(src, "ab") as f:
            f.write(b"\0\0\0\0")
    if case == "rich":  # images (file and bufferView), samplers, camera, sparse, extras
        sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        from test_fuzz import rich_source
        (tmp_path / "r").mkdir()
        src = rich_source(tmp_path / "r" / "rich.gltf")
    before = _validator_issues(src)
    for out in (tmp_path / "o.glb", tmp_path / "o.gltf"):
        code, _, err = run_cli("bake", src, "-o", out, "-a", "0")
        assert code == 0, err
        load(str(out))
        after = _validator_issues(out)
        new = {k: v for k, v in after.items() if v > before.get(k, 0)}
        assert not new, f"{case} -> {out.suffix}: new validator errors {new}"


def test_describe_lists_broken_reason_in_json(tmp_path):
    b = base()
    _broken_second(b, "bad accessor")
    d = describe(load(b.save(tmp_path / "b.gltf")))
    assert d["animations"][1]["broken"].startswith("animations[1]")


def test_a_sampler_shared_by_two_paths_is_checked_for_each(tmp_path, run_cli):
    # a rotation sampler (VEC4) also drives a scale channel (needs VEC3)
    b = base()
    b.animation([(1, "rotation", [0, 1], [[0, 0, 0, 1], [0, 0, 1, 0]], "LINEAR")], name="r")
    an = b.doc["animations"][1]
    an["channels"].append({"sampler": 0, "target": {"node": 1, "path": "scale"}})
    path = b.save(tmp_path / "s.gltf")
    code, out, err = run_cli("info", "--json", path)
    assert code == 0, err
    assert "VEC4, scale needs VEC3" in json.loads(out)["animations"][1]["broken"]
    code, out, err = run_cli("render", path, "-a", "1", "--time", "0", "--size", "16x16",
                             "-o", tmp_path / "r.png")
    assert_clean_error(code, out, err, "scale needs VEC3")
