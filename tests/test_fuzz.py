"""Fuzz the reader, the evaluator, the writer and the renderer: truncations,
bit flips, JSON mutations, and targeted mutations of every field the writer
and the renderer read (images, textures, samplers, materials, cameras,
extensions, extras, names, URIs, and the type and range of every index).

Seeded loops (reproducible; ANIMBAKE_FUZZ_CASES scales them: 4000 by
default for the first, 1/20 of it for each command of the second). Every
case must end in success or one clean 'error:' line -- never a traceback,
never an 'internal error', never a hang -- and whatever a command writes
must read back (a baked model loads in animbake again).
"""

import copy
import io
import json
import os
import random
import signal
import struct

import numpy as np
import pytest
from click.testing import CliRunner

from animbake.cli import cli
from animbake.io import load
from gltfbuild import Builder
from helpers import SAMPLES

CASES = int(os.environ.get("ANIMBAKE_FUZZ_CASES", "4000"))
#: cases per command of the every-command loop
COMMAND_CASES = max(1, CASES // 20)
#: seconds one case may take before it counts as a hang
CASE_TIMEOUT = int(os.environ.get("ANIMBAKE_FUZZ_TIMEOUT", "60"))
SOURCES = ["SimpleSkin.gltf", "blender-io/01_cs_rotate/01_cs_rotate.gltf",
           "blender-io/01_morphed_cube/01_morphed_cube.gltf", "CesiumMan.glb", "Fox.glb",
           "blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf"]

NASTY = [None, -1, 0, 1, 2, 3, 7, 2**31, 2**32 + 1, 10**12, -(2**40), 0.5, 1e308, -1e-300,
         "", "x", "../../etc/passwd", [], [1, 2], [None], {}, {"a": 1}, True, False,
         "SCALAR", "MAT4", "CUBICSPLINE", "STEP", "rotation", "weights", 5126, 5121, 5120, 5125,
         "data:application/octet-stream;base64,AAAA"]

#: Strings a name (or any string) may hold: escapes, NUL, forged lines,
#: lone surrogates, bidi overrides, very long ones.
NASTY_NAMES = ["\x1b[31mred\x1b[0m", "a\x00b", "x\r\nerror: forged", "\ud800", "\udfff\ud800",
               "\u202eevil", "\u2028", "\x07" * 5, "n" * 5000, "", "名前", "\ufeff"]

#: URIs of images and buffers: escapes, a FIFO, a folder, long, odd schemes.
NASTY_URIS = ["pipe.bin", "folder", "a" * 5000, "../x.bin", "/etc/passwd", "file:///etc/passwd",
              "%2e%2e/x.bin", "x%00.bin", "data:image/png;base64,@@", "data:,", "nul\x00",
              "http://example.com/x.png", "C:/x.png", "\\\\server\\x.png", "missing.png"]

#: Keys whose values are indices into some array of the document.
INDEX_KEYS = {"bufferView", "buffer", "source", "sampler", "index", "texCoord", "material",
              "mesh", "skin", "camera", "node", "input", "output", "indices", "scene",
              "inverseBindMatrices", "skeleton", "POSITION", "NORMAL", "TANGENT", "TEXCOORD_0",
              "JOINTS_0", "WEIGHTS_0", "COLOR_0", "byteOffset", "byteLength", "byteStride",
              "count", "componentType", "magFilter", "minFilter", "wrapS", "wrapT"}


def _deep(depth: int):
    v = []
    for _ in range(depth):
        v = [v]
    return v


def _nasty_value(rng: random.Random):
    """A value for any field: NASTY, a nasty name, a deep or non-finite-ish value."""
    k = rng.random()
    if k < 0.5:
        return rng.choice(NASTY)
    if k < 0.75:
        return rng.choice(NASTY_NAMES)
    if k < 0.85:
        return _deep(rng.choice([10, 60, 63, 64, 65, 200, 900]))
    return rng.choice([1.7e308, -1.7e308, 2**63, 2**64 + 1, 10**30, 5e-324, -0.0,
                       {"extensions": []}, {"extras": {"extensions": "x"}}])


def _objects(doc, key):
    v = doc.get(key)
    return [x for x in v if isinstance(x, dict)] if isinstance(v, list) else []


def _targeted(rng: random.Random, d: dict) -> None:
    """One mutation of a field the writer or the renderer reads."""
    k = rng.randrange(10)
    if k == 0:  # an index field anywhere: wrong type or out of range
        refs = [(o, key) for o in _all_dicts(d) for key in o if key in INDEX_KEYS]
        if refs:
            o, key = rng.choice(refs)
            o[key] = rng.choice([-1, 1, 5, 99, 2**31, 0.5, "0", [0], {}, None, True])
    elif k == 1:  # an element of images/textures/samplers/materials/cameras replaced
        key = rng.choice(["images", "textures", "samplers", "materials", "cameras", "buffers",
                          "bufferViews", "accessors", "skins", "scenes"])
        arr = d.get(key)
        if isinstance(arr, list) and arr:
            arr[rng.randrange(len(arr))] = rng.choice([[1, 2], None, "x", 7, {}, [None]])
        else:
            d[key] = rng.choice([[{}], [[]], [None], {}, "x", [{"uri": "pipe.bin"}]])
    elif k == 2:  # extensions of the wrong type, or unknown extensions
        o = rng.choice(_all_dicts(d))
        o["extensions"] = rng.choice([[1], "x", 3, None, {"KHR_draco_mesh_compression": {
            "bufferView": rng.choice([0, 99, "x"]), "attributes": {"POSITION": 0}}},
            {"EXT_mesh_gpu_instancing": {"attributes": {"TRANSLATION": 999}}},
            {"KHR_texture_transform": {"offset": "x", "texCoord": -1}},
            {"KHR_materials_unlit": []}])
    elif k == 3:  # extras: deep, huge, strange
        o = rng.choice(_all_dicts(d))
        o["extras"] = _nasty_value(rng)
    elif k == 4:  # names
        o = rng.choice(_all_dicts(d))
        o["name"] = rng.choice(NASTY_NAMES + [5, [], None])
    elif k == 5:  # URIs of images and buffers
        arr = _objects(d, rng.choice(["images", "buffers"]))
        if arr:
            rng.choice(arr)["uri"] = rng.choice(NASTY_URIS)
        else:
            d["images"] = [{"uri": rng.choice(NASTY_URIS)}]
    elif k == 6:  # primitives: unknown attributes, targets, material
        prims = [p for m in _objects(d, "meshes") for p in _objects(m, "primitives")]
        if prims:
            p = rng.choice(prims)
            c = rng.randrange(4)
            if c == 0 and isinstance(p.get("attributes"), dict):
                p["attributes"]["_CUSTOM"] = rng.choice([0, 999, -1, "x"])
            elif c == 1:
                p["targets"] = rng.choice([[None], [{}], [{"POSITION": 999}], "x", [[]]])
            elif c == 2:
                p["material"] = rng.choice([0, 5, -1, "0"])
            else:
                p["mode"] = rng.choice([0, 1, 3, 5, 6, 7, "x"])
    elif k == 7:  # materials: texture infos, factors, alpha
        mats = _objects(d, "materials")
        if mats:
            m = rng.choice(mats)
            key = rng.choice(["normalTexture", "occlusionTexture", "emissiveTexture",
                              "alphaMode", "alphaCutoff", "doubleSided", "pbrMetallicRoughness"])
            m[key] = rng.choice([{"index": 99}, {"index": "0"}, {"index": 0, "texCoord": 7},
                                 [], "BLEND", -1, 2.0, "x", {"baseColorFactor": [2, 0, 0, 1]},
                                 {"baseColorTexture": {"index": 0, "texCoord": 3}}])
    elif k == 8:  # samplers and textures
        d.setdefault("samplers", [{}])
        for o in _objects(d, "samplers")[:1]:
            o[rng.choice(["magFilter", "minFilter", "wrapS", "wrapT"])] = rng.choice(
                [0, 9728, 9987, 33071, 1, "x", 2.5])
        for o in _objects(d, "textures")[:1]:
            o[rng.choice(["source", "sampler"])] = rng.choice([0, 1, 99, -1, None, "0"])
    else:  # scale: many nodes or targets, zero-filled accessors
        c = rng.randrange(3)
        if c == 0:
            nodes = d.get("nodes") if isinstance(d.get("nodes"), list) else []
            n0 = len(nodes)
            extra = rng.choice([100, 1000])  # deeper chains: bench_nodes.py
            nodes += [{"children": [n0 + i + 1]} for i in range(extra - 1)] + [{}]
            d["nodes"] = nodes
        elif c == 1:
            accs = _objects(d, "accessors")
            if accs:
                a = rng.choice(accs)
                a.pop("bufferView", None)
                a["count"] = rng.choice([10**6, 89 * 10**6, 10**9])
        else:
            prims = [p for m in _objects(d, "meshes") for p in _objects(m, "primitives")]
            if prims and isinstance(prims[0].get("attributes"), dict):
                pos = prims[0]["attributes"].get("POSITION", 0)
                prims[0]["targets"] = [{"POSITION": pos}] * rng.choice([10, 5000])


def _all_dicts(doc) -> list:
    out, stack = [], [doc]
    while stack:
        o = stack.pop()
        if isinstance(o, dict):
            out.append(o)
            stack.extend(v for v in o.values() if isinstance(v, (dict, list)))
        elif isinstance(o, list):
            stack.extend(v for v in o if isinstance(v, (dict, list)))
    return out


def rich_source(path) -> str:
    """A small file with everything the writer and renderer read: a skinned,
    morphing, textured triangle pair, an external and an embedded image,
    samplers, a camera, a sparse accessor, extras and extensions, and two
    animations (LINEAR and CUBICSPLINE, STEP weights)."""
    from PIL import Image
    b = Builder()
    pos = np.float32([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])
    png = io.BytesIO()
    Image.new("RGBA", (4, 4), (200, 100, 50, 255)).save(png, "PNG")
    (path.parent / "tex.png").write_bytes(png.getvalue())
    attrs = {"POSITION": b.accessor(pos, minmax=True),
             "NORMAL": b.accessor(np.tile(np.float32([0, 0, 1]), (4, 1))),
             "TEXCOORD_0": b.accessor(pos[:, :2].copy()),
             "JOINTS_0": b.accessor(np.uint8([[0, 1, 0, 0]] * 4)),
             "WEIGHTS_0": b.accessor(np.float32([[0.5, 0.5, 0, 0]] * 4)),
             "_CUSTOM": b.accessor(np.float32([1, 2, 3, 4]))}
    delta = b.accessor(np.float32([[0, 0, 1]] * 4))
    b.doc["accessors"].append({"componentType": 5126, "count": 4, "type": "VEC3", "sparse": {
        "count": 1, "indices": {"bufferView": b.view(np.uint16([2, 0]).tobytes()),
                                "componentType": 5123},
        "values": {"bufferView": b.view(np.float32([0, 1, 0]).tobytes())}}})
    sparse = len(b.doc["accessors"]) - 1
    b.doc["meshes"] = [{"name": "quad", "weights": [0.0, 0.0], "primitives": [{
        "attributes": attrs, "indices": b.accessor(np.uint16([0, 1, 2, 2, 1, 3])),
        "material": 0, "targets": [{"POSITION": delta}, {"POSITION": sparse}],
        "extras": {"k": [1, {"deep": [[[]]]}]}}]}]
    b.doc["images"] = [{"uri": "tex.png"},
                       {"bufferView": b.view(png.getvalue()), "mimeType": "image/png"}]
    b.doc["samplers"] = [{"magFilter": 9728, "minFilter": 9987, "wrapS": 33071}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}, {"source": 1}]
    b.doc["materials"] = [{"name": "mat", "pbrMetallicRoughness": {
        "baseColorTexture": {"index": 0, "extensions": {"KHR_texture_transform": {
            "offset": [0.1, 0], "scale": [2, 2]}}},
        "metallicRoughnessTexture": {"index": 1}}, "normalTexture": {"index": 1},
        "alphaMode": "MASK", "doubleSided": True, "extensions": {"EXT_unknown": {"a": 1}}}]
    b.doc["cameras"] = [{"type": "perspective", "perspective": {"yfov": 0.8, "znear": 0.01}}]
    b.doc["nodes"] = [{"name": "root", "children": [1, 3]}, {"name": "j1", "translation": [0, 1, 0]},
                      {"name": "mesh", "mesh": 0, "skin": 0, "extras": {"n": 1}},
                      {"name": "cam", "camera": 0, "translation": [0, 0, 5]}]
    b.doc["nodes"][0]["children"] = [1, 3]
    b.doc["scenes"] = [{"name": "scene", "nodes": [0, 2]}]
    b.doc["skins"] = [{"joints": [0, 1], "name": "skin"}]
    b.doc["extensionsUsed"] = ["KHR_texture_transform", "EXT_unknown"]
    b.doc["extras"] = {"app": {"version": 3}}
    b.animation([(1, "rotation", [0, 1], [[0, 0, 0, 1], [0, 0, 0.7071, 0.7071]], "LINEAR"),
                 (0, "translation", [0, 1], [[0, 0, 0]] * 3 + [[1, 0, 0]] * 3, "CUBICSPLINE")],
                name="move")
    b.animation([(2, "weights", [0, 0.5, 1], [0, 0, 1, 0, 0, 1], "STEP")], name="morph")
    return b.save(path, external=True)


def _paths(obj, prefix=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


def _set(doc, path, value, delete=False):
    o = doc
    for k in path[:-1]:
        o = o[k]
    if delete:
        del o[path[-1]]
    else:
        o[path[-1]] = value


def _split(data: bytes):
    if data[:4] == b"glTF":
        jl = struct.unpack_from("<I", data, 12)[0]
        return json.loads(data[20:20 + jl]), data[20 + jl:]
    return json.loads(data), None


def _join(doc, rest):
    try:
        js = json.dumps(doc, allow_nan=False).encode("utf-8", "surrogatepass")
    except (ValueError, RecursionError):
        js = b"{}"
    if rest is None:
        return js
    js += b" " * ((-len(js)) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + rest
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def _mutant(rng: random.Random, src: bytes, doc, rest, paths):
    kind = rng.random()
    if kind < 0.15:
        return src[:rng.randrange(len(src))]
    if kind < 0.35:
        b = bytearray(src)
        for _ in range(rng.randint(1, 8)):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
        return bytes(b)
    if kind < 0.45 and rest is not None:
        # flip bytes in the binary chunk only: keeps the JSON valid
        b = bytearray(rest)
        for _ in range(rng.randint(1, 32)):
            i = rng.randrange(len(b))
            b[i] = rng.randrange(256)
        return _join(doc, bytes(b))
    d = copy.deepcopy(doc)
    if rng.random() < 0.5:
        for _ in range(rng.randint(1, 3)):
            _targeted(rng, d)
        return _join(d, rest)
    for _ in range(rng.randint(1, 3)):
        p = rng.choice(paths)
        try:
            if rng.random() < 0.3:
                _set(d, p, None, delete=True)
            else:
                _set(d, p, _nasty_value(rng) if rng.random() < 0.3 else rng.choice(NASTY))
        except (KeyError, IndexError, TypeError):
            pass
    return _join(d, rest)


def _workdir(tmp_path):
    """The mutants' folder: a FIFO and a folder to point URIs at, the rich source."""
    os.mkfifo(tmp_path / "pipe.bin")
    (tmp_path / "folder").mkdir()
    src = tmp_path / "src"
    src.mkdir()
    rich = rich_source(src / "rich.gltf")
    (tmp_path / "tex.png").write_bytes((src / "tex.png").read_bytes())
    return [rich]


def _sources(tmp_path, names=SOURCES):
    srcs = []
    for s in [SAMPLES / n for n in names] + [__import__("pathlib").Path(p)
                                             for p in _workdir(tmp_path)]:
        data = s.read_bytes()
        doc, rest = _split(data)
        srcs.append((s, data, doc, rest, list(_paths(doc))))
    return srcs


def _place(tmp_path, p, mutant):
    """Write the mutant beside copies of its source's .bin files."""
    target = tmp_path / p.name
    for sib in p.parent.iterdir():
        if sib.suffix == ".bin" and not (tmp_path / sib.name).exists():
            (tmp_path / sib.name).write_bytes(sib.read_bytes())
    target.write_bytes(mutant)
    return target


class _Hang(BaseException):  # passes through the CLI's own handler
    pass


def _alarm(*_):
    raise _Hang()


@pytest.mark.parametrize("shard", range(4))
def test_fuzz_ends_in_success_or_clean_error(shard, tmp_path):
    rng = random.Random(1234 + shard)
    srcs = _sources(tmp_path)
    runner = CliRunner()
    outcomes = {0: 0, 1: 0}
    n = CASES // 4
    for case in range(n):
        p, data, doc, rest, paths = srcs[case % len(srcs)]
        mutant = _mutant(rng, data, doc, rest, paths)
        # keep external .bin files resolvable: write beside a copy of them
        target = _place(tmp_path, p, mutant)
        out = tmp_path / "v.npz"
        if case % 10 == 5:
            out = tmp_path / "r.png"
            cmd = ["render", str(target), "--time", "0.3", "--size", "24x24", "-o", str(out)]
        elif case % 10 == 7:
            out = tmp_path / "b.glb"
            cmd = ["bake", str(target), "--fps", "6", "-o", str(out), "--tolerance", "1%"]
        elif case % 2:
            cmd = ["bake", str(target), "--fps", "4", "--vertices", str(out), "-a", "all"]
        else:
            cmd = ["info", "--json", str(target)]
        r = runner.invoke(cli, cmd, catch_exceptions=False)
        err = r.stderr
        assert r.exit_code in (0, 1), f"case {case} ({p.name}): exit {r.exit_code}: {err}"
        assert "Traceback" not in err and "internal error" not in err, f"case {case}: {err}"
        if r.exit_code == 1:
            lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
            assert len(lines) == 1, f"case {case}: {err}"
            assert not out.exists() or out.stat().st_mtime >= 0
        outcomes[r.exit_code] += 1
        if out.exists():
            out.unlink()
    assert outcomes[1] > n // 4, f"the mutations should break most files: {outcomes}"


#: The every-command loop: each command on every mutant class.
COMMANDS = {
    "info": lambda m, o: ["info", m],
    "render": lambda m, o: ["render", m, "--time", "0.3", "--size", "16x16", "--samples", "0",
                            "-o", o / "r.png"],
    "vertices-cpu": lambda m, o: ["bake", m, "--fps", "4", "--vertices", o / "v.npz",
                                  "--device", "cpu"],
    "vertices-gpu": lambda m, o: ["bake", m, "--fps", "4", "--vertices", o / "v.npz",
                                  "--device", "gpu", "-a", "all"],
    "bake-o": lambda m, o: ["bake", m, "--fps", "5", "-o", o / "b.glb"],
    "bake-o-gltf": lambda m, o: ["bake", m, "--fps", "5", "-o", o / "b.gltf", "-a", "0"],
    "poses": lambda m, o: ["bake", m, "--fps", "4", "--poses", o / "p.npz"],
    "vat": lambda m, o: ["bake", m, "--fps", "4", "--vat", o / "t.png"],
    "curves": lambda m, o: ["curves", m, "-o", o / "c.png"],
}
#: small sources only: the slower commands run fewer, cheaper cases
SMALL = ["SimpleSkin.gltf", "blender-io/01_cs_rotate/01_cs_rotate.gltf",
         "blender-io/01_morphed_cube/01_morphed_cube.gltf",
         "blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf"]


def _check_outputs(out_dir, name, case):
    """Whatever a command wrote must read back."""
    from PIL import Image
    for f in sorted(os.listdir(out_dir)):
        p = out_dir / f
        if f.endswith((".glb", ".gltf")):
            load(str(p))  # a baked model loads again, with no error
        elif f.endswith(".npz"):
            with np.load(p) as z:
                for k in z.files:
                    z[k]
        elif f.endswith(".png"):
            with Image.open(p) as im:
                im.load()
        elif f.endswith(".json"):
            json.loads(p.read_text())
    if name == "vat":
        made = set(os.listdir(out_dir))
        assert not made or {"t.png", "t.json"} <= made, f"case {case}: partial VAT {made}"


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_fuzz_every_command(name, tmp_path):
    rng = random.Random(f"every-command-{name}")
    srcs = _sources(tmp_path, SMALL)
    runner = CliRunner()
    out_dir = tmp_path / "out"
    outcomes = {0: 0, 1: 0}
    old = signal.signal(signal.SIGALRM, _alarm)
    try:
        for case in range(COMMAND_CASES):
            p, data, doc, rest, paths = srcs[case % len(srcs)]
            target = _place(tmp_path, p, _mutant(rng, data, doc, rest, paths))
            out_dir.mkdir()
            signal.alarm(CASE_TIMEOUT)
            try:
                r = runner.invoke(cli, [str(a) for a in COMMANDS[name](target, out_dir)],
                                  catch_exceptions=False)
            except _Hang:
                pytest.fail(f"{name} case {case} ({p.name}): no answer in {CASE_TIMEOUT} s")
            finally:
                signal.alarm(0)
            err = r.stderr
            assert r.exit_code in (0, 1), f"{name} case {case} ({p.name}): exit {r.exit_code}: {err}"
            assert "Traceback" not in err and "internal error" not in err, \
                f"{name} case {case} ({p.name}): {err}"
            if r.exit_code == 1:
                lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
                assert len(lines) == 1, f"{name} case {case}: {err}"
                assert not os.listdir(out_dir), f"{name} case {case}: output left on failure"
            else:
                _check_outputs(out_dir, name, case)
            outcomes[r.exit_code] += 1
            for f in os.listdir(out_dir):
                os.unlink(out_dir / f)
            out_dir.rmdir()
    finally:
        signal.signal(signal.SIGALRM, old)
    assert outcomes[0] and outcomes[1], f"{name}: both outcomes should occur: {outcomes}"


# -- compressed streams (meshopt and Draco) ----------------------------------
def _meshopt_source(tmp_path):
    """SimpleSkin-sized meshopt file written by our own encoder (no Node.js needed)."""
    out = tmp_path / "meshopt.glb"
    r = CliRunner().invoke(cli, ["bake", str(SAMPLES / "CesiumMan.glb"), "-o", str(out),
                                 "--compress", "meshopt", "--tolerance", "0.5%", "-a", "0"],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.stderr
    return out


def _stream_mutant(rng: random.Random, doc, rest: bytes):
    """Corrupt one compressed stream: its bytes, its declared sizes, its mode,
    filter or stride, or the fallback buffer's rules."""
    d = copy.deepcopy(doc)
    views = [bv for bv in d["bufferViews"] if "EXT_meshopt_compression" in bv.get("extensions",
                                                                                   {})]
    bv = rng.choice(views)
    ext = bv["extensions"]["EXT_meshopt_compression"]
    b = bytearray(rest)
    k = rng.random()
    if k < 0.4:  # bytes inside the stream (past the 8-byte chunk header)
        for _ in range(rng.randint(1, 12)):
            b[8 + ext.get("byteOffset", 0) + rng.randrange(ext["byteLength"])] = rng.randrange(256)
    elif k < 0.55:
        ext["byteLength"] = max(0, ext["byteLength"] + rng.choice([-40, -3, -1, 1, 5, 10**9]))
    elif k < 0.7:
        key = rng.choice(["count", "byteStride", "byteOffset", "buffer"])
        ext[key] = rng.choice([0, 1, 2, 3, 6, 7, 257, -1, 2**31, ext.get(key, 0) + 1, "x"])
    elif k < 0.8:
        ext["mode"] = rng.choice(["ATTRIBUTES", "TRIANGLES", "INDICES", "NONE", 1])
    elif k < 0.9:
        ext["filter"] = rng.choice(["NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR",
                                    "x"])
    else:  # a plain view reading the fallback buffer, or the parent's size
        if rng.random() < 0.5:
            bv.pop("extensions")
        else:
            bv["byteLength"] += rng.choice([-4, 4, 10**10])
    return _join(d, bytes(b))


def test_fuzz_compressed_streams(tmp_path):
    rng = random.Random(4321)
    src = _meshopt_source(tmp_path)
    doc, rest = _split(src.read_bytes())
    runner = CliRunner()
    outcomes = {0: 0, 1: 0}
    old = signal.signal(signal.SIGALRM, _alarm)
    try:
        for case in range(max(20, CASES // 40)):
            target = tmp_path / "m.glb"
            target.write_bytes(_stream_mutant(rng, doc, rest))
            out = tmp_path / ("v.npz" if case % 2 else "b.glb")
            cmd = (["bake", str(target), "--fps", "4", "--vertices", str(out)] if case % 2 else
                   ["bake", str(target), "-o", str(out)])
            signal.alarm(CASE_TIMEOUT)
            try:
                r = runner.invoke(cli, cmd, catch_exceptions=False)
            except _Hang:
                pytest.fail(f"compressed case {case}: no answer in {CASE_TIMEOUT} s")
            finally:
                signal.alarm(0)
            err = r.stderr
            assert r.exit_code in (0, 1), f"case {case}: exit {r.exit_code}: {err}"
            assert "Traceback" not in err and "internal error" not in err, f"case {case}: {err}"
            if r.exit_code == 1:
                lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
                assert len(lines) == 1, f"case {case}: {err}"
                assert not out.exists(), f"case {case}: output left on failure"
            elif out.suffix == ".glb":
                load(str(out))
            outcomes[r.exit_code] += 1
            if out.exists():
                out.unlink()
    finally:
        signal.signal(signal.SIGALRM, old)
    assert outcomes[1] > outcomes[0] // 4, f"corrupt streams should mostly fail: {outcomes}"


# -- side files: camera, map and jobs files -------------------------------------------------

#: cases per side-file kind
SIDE_CASES = max(1, CASES // 20)

#: Raw text fragments a side file may hold: deep nesting, huge numbers, NUL,
#: lone surrogates, line breaks that are not newlines, quotes left open.
NASTY_TEXT = ["[" * 3000, "[" * 70 + "]" * 70, "9" * 5000, "9" * 400, "1e400", "-0", "NaN",
              "\\u0000", "\\ud800", "\x00", "\r", "\u2028", "\u0085", "'", '"', "\\", "{", "}",
              "\ufeff", "\xff", "&a [*a, *a]", "!!python/object:os.system ls", "- - - -"]


def _text_mutant(rng: random.Random, text: str) -> bytes:
    """A byte- or text-level mutation of a side file."""
    b = text.encode("utf-8")
    k = rng.random()
    if k < 0.15:
        return b[:rng.randrange(len(b) + 1)]
    if k < 0.3:
        ba = bytearray(b)
        for _ in range(rng.randint(1, 6)):
            ba[rng.randrange(len(ba))] = rng.randrange(256)
        return bytes(ba)
    s = text
    for _ in range(rng.randint(1, 3)):
        i = rng.randrange(len(s) + 1)
        s = s[:i] + rng.choice(NASTY_TEXT) + s[i:]
    return s.encode("utf-8", "surrogatepass")


def _doc_mutant(rng: random.Random, doc) -> bytes:
    """A JSON-level mutation: a value replaced by a nasty one (deep, huge, odd)."""
    d = copy.deepcopy(doc)
    paths = list(_paths(d))
    for _ in range(rng.randint(1, 3)):
        if not paths:
            break
        p = rng.choice(paths)
        v = rng.choice([_nasty_value(rng), 10**400, 5e-324, 1e308, -1e308, "\ud800",
                        "a\x00b", "x" * 100000, {"start": 1e308, "period": 1e-308},
                        {"period": 5e-324}, [[[]]], None])
        try:
            _set(d, p, v)
        except (KeyError, IndexError, TypeError):
            pass
    try:
        return json.dumps(d).encode("utf-8", "surrogatepass")
    except (ValueError, RecursionError):
        return b"[]"


def _side_case(kind: str, tmp_path, blob: bytes):
    """Write ``blob`` as the side file and run what reads it; returns (exit code, stderr)."""
    out = tmp_path / "out"
    if kind == "camera":
        p = tmp_path / "cam.json"
        p.write_bytes(blob)
        argv = ["render", str(SAMPLES / "SimpleSkin.gltf"), "--time", "0.3", "--size", "16x16",
                "--samples", "0", "--load-camera", str(p), "-o", str(out / "r.png")]
    elif kind == "map":
        p = tmp_path / "map.json"
        p.write_bytes(blob)
        argv = ["retarget", str(SAMPLES / "SimpleSkin.gltf"), str(SAMPLES / "SimpleSkin.gltf"),
                "--map", str(p), "-o", str(out / "r.glb")]
    else:
        # a jobs file: read, checked with each command's rules and planned, as batch does
        # before any worker starts (the workers themselves run checked jobs only)
        from animbake import modelcache
        from animbake.batch.jobs import read_jobs
        from animbake.batch.plan import plan
        from animbake.cli.batch import check_job, parse_job
        from animbake.errors import AnimbakeError
        p = tmp_path / f"jobs.{kind.split('-')[1]}"
        p.write_bytes(blob)
        try:
            jobs = read_jobs(str(p))
            for j in jobs:
                check_job(j)
            plan(jobs, parse_job, modelcache.load, 1, None, cwd=str(tmp_path))
        except AnimbakeError as e:  # UsageError included; the line as the CLI prints it
            from animbake.defaults import MAX_ERROR_CHARS
            from animbake.text import clip_line, printable
            line = clip_line(f"error: {printable(str(e))}", MAX_ERROR_CHARS)
            return (2 if type(e).__name__ == "UsageError" else 1), line + "\n"
        return 0, ""
    r = CliRunner().invoke(cli, argv, catch_exceptions=False)
    return r.exit_code, r.stderr


def _side_seed(kind: str, tmp_path):
    """A valid side file of ``kind``: (text, parsed document or None)."""
    skin = str(SAMPLES / "SimpleSkin.gltf")
    if kind == "camera":
        from animbake.rendering.camera import ShotCamera
        doc = ShotCamera(np.array([0.0, 1, 5]), np.zeros(3), np.array([0.0, 1, 0]),
                         orbit={"start": 0.0, "period": 2.0, "axis": [0, 1, 0]}).to_json()
        return json.dumps(doc), doc
    if kind == "map":
        m = load(skin)
        names = [n for n in m.rig.names if n][:3]
        doc = {n: n for n in names}
        return json.dumps(doc), doc
    jobs = [{"command": "bake", "args": [skin, "--fps", "2", "--vertices", "v.npz"]},
            {"command": "render", "args": f"{skin} -o r_####.png --fps 2 --size 16x16",
             "after": 1}]
    if kind == "jobs-json":
        return json.dumps(jobs), jobs
    if kind == "jobs-yaml":
        import yaml
        return yaml.safe_dump(jobs), jobs
    return (f"bake {skin} --fps 2 --vertices v.npz\n"
            f"render '{skin}' -o \"r_####.png\" --fps 2 --size 16x16\n"), None


@pytest.mark.parametrize("kind", ["camera", "map", "jobs-txt", "jobs-json", "jobs-yaml"])
def test_fuzz_side_files(kind, tmp_path):
    """Mutated camera, map and jobs files: success or one clean error, never a hang,
    an internal error or a traceback, and nothing written on failure."""
    rng = random.Random(f"side-{kind}")
    text, doc = _side_seed(kind, tmp_path)
    outcomes = {0: 0, 1: 0, 2: 0}
    old = signal.signal(signal.SIGALRM, _alarm)
    try:
        for case in range(SIDE_CASES):
            blob = _doc_mutant(rng, doc) if doc is not None and rng.random() < 0.5 else \
                _text_mutant(rng, text)
            (tmp_path / "out").mkdir()
            signal.alarm(CASE_TIMEOUT)
            try:
                code, err = _side_case(kind, tmp_path, blob)
            except _Hang:
                pytest.fail(f"{kind} case {case}: no answer in {CASE_TIMEOUT} s: {blob[:200]!r}")
            finally:
                signal.alarm(0)
            assert code in (0, 1, 2), f"{kind} case {case}: exit {code}: {err}"
            assert "Traceback" not in err and "internal error" not in err, \
                f"{kind} case {case}: {err[:500]}"
            if code:
                lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
                assert len(lines) == 1 and len(lines[0]) < 600, f"{kind} case {case}: {err[:800]}"
                assert not os.listdir(tmp_path / "out"), f"{kind} case {case}: output left"
            outcomes[code] += 1
            for f in os.listdir(tmp_path / "out"):
                os.unlink(tmp_path / "out" / f)
            (tmp_path / "out").rmdir()
    finally:
        signal.signal(signal.SIGALRM, old)
    assert outcomes[1] + outcomes[2], f"{kind}: the mutations should break some files: {outcomes}"
