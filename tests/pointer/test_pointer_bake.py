"""``bake -o`` of KHR_animation_pointer files: pointers stay pointers, reduced under the bound."""

import json
import subprocess

import numpy as np
import pytest
from helpers import ROOT, SAMPLES
from pointerize import pointerized_copy, read_doc, write_doc

from animbake.io import load

PTR = "KHR_animation_pointer"


def _pointers(doc: dict) -> list[str]:
    return [c["target"]["extensions"][PTR]["pointer"] for a in doc.get("animations", [])
            for c in a["channels"] if c["target"].get("path") == "pointer"]


def _with_property_tracks(src, dst):
    """MorphStressTest as mesh-weight pointers plus a base colour ramp, an emissive
    step and a texture-transform-free roughness ramp of 101 collinear keys."""
    path = pointerized_copy(src, dst, mesh_weights=True)
    doc, binchunk = read_doc(path)
    bin_path = None
    # append the new key data as a second buffer in a data URI
    import base64
    t = np.linspace(0.0, 1.0, 101, dtype=np.float32)
    ramp = np.stack([1 - t, 0 * t, t, 1 + 0 * t], 1).astype(np.float32)
    rough = (0.2 + 0.6 * t).astype(np.float32)
    step_t = np.array([0.0, 0.5], np.float32)
    emis = np.array([[0, 0, 0], [1, 0.5, 0]], np.float32)
    blob = b"".join(a.tobytes() for a in (t, ramp, rough, step_t, emis))
    doc["buffers"].append({"byteLength": len(blob), "uri": "data:application/octet-stream;"
                           "base64," + base64.b64encode(blob).decode()})
    bi = len(doc["buffers"]) - 1
    off = 0
    accs = []
    for a, typ in ((t, "SCALAR"), (ramp, "VEC4"), (rough, "SCALAR"), (step_t, "SCALAR"),
                   (emis, "VEC3")):
        doc["bufferViews"].append({"buffer": bi, "byteOffset": off, "byteLength": a.nbytes})
        acc = {"bufferView": len(doc["bufferViews"]) - 1, "componentType": 5126,
               "count": len(a), "type": typ}
        if typ == "SCALAR" and a is not rough:
            acc["min"], acc["max"] = [float(a.min())], [float(a.max())]
        doc["accessors"].append(acc)
        accs.append(len(doc["accessors"]) - 1)
        off += a.nbytes
    mat = doc.setdefault("materials", [{}])
    mat[0].setdefault("pbrMetallicRoughness", {})
    an = doc["animations"][0]
    for inp, out, interp, ptr in ((accs[0], accs[1], "LINEAR",
                                   "/materials/0/pbrMetallicRoughness/baseColorFactor"),
                                  (accs[0], accs[2], "LINEAR",
                                   "/materials/0/pbrMetallicRoughness/roughnessFactor"),
                                  (accs[3], accs[4], "STEP", "/materials/0/emissiveFactor")):
        an["samplers"].append({"input": inp, "output": out, "interpolation": interp})
        an["channels"].append({"sampler": len(an["samplers"]) - 1, "target": {
            "path": "pointer", "extensions": {PTR: {"pointer": ptr}}}})
    del bin_path
    return write_doc(path, doc, binchunk)


def _plain_targets(doc):
    """Every channel target as (node, path), pointers turned back into plain targets."""
    out = []
    for a in doc.get("animations", []):
        for c in a["channels"]:
            t = c["target"]
            if t.get("path") == "pointer":
                out.append(t["extensions"][PTR]["pointer"])
            else:
                out.append(f"/nodes/{t['node']}/{t['path']}")
    return out


@pytest.mark.parametrize("src", [SAMPLES / "Fox.glb", SAMPLES / "CesiumMan.glb"],
                         ids=lambda p: p.stem)
def test_pointer_file_bakes_to_the_same_keys_as_the_plain_file_with_pointers_kept(
        src, tmp_path, run_cli):
    ptr = pointerized_copy(src, tmp_path / "p")
    outs = {}
    for name, path in (("plain", src), ("pointer", ptr)):
        out = tmp_path / f"{name}.glb"
        code, _, err = run_cli("bake", path, "-o", out, "--tolerance", "0.2%")
        assert code == 0, err
        outs[name] = load(str(out))
    plain, pointer = outs["plain"], outs["pointer"]
    assert all(ch.pointer is None for c in plain.clips for ch in c.channels)
    assert all(ch.pointer == f"/nodes/{ch.node}/{ch.path}"
               for c in pointer.clips for ch in c.channels), "pointers stay pointers"
    for a, b in zip(plain.clips, pointer.clips):
        assert len(a.channels) == len(b.channels)
        for x, y in zip(a.channels, b.channels):
            # reduced under the same bound: the same keys to the bit
            assert (x.node, x.path, x.interpolation) == (y.node, y.path, y.interpolation)
            assert x.times.tobytes() == y.times.tobytes() and \
                x.values.tobytes() == y.values.tobytes(), (x.node, x.path)
    doc = pointer.gltf
    assert all(c["target"]["path"] == "pointer" and "node" not in c["target"]
               for a in doc["animations"] for c in a["channels"])
    assert PTR in doc["extensionsUsed"]


def test_property_tracks_round_trip_reduced_within_their_tolerance(tmp_path, run_cli):
    from animbake import defaults
    from animbake.anim.properties import sample_tracks
    src = _with_property_tracks(SAMPLES / "MorphStressTest.gltf", tmp_path / "p")
    m0 = load(src)
    assert len(m0.clips[0].properties) == 3 and not m0.warnings, m0.warnings
    for tol, exact in (("0", True), ("0.5%", False)):
        out = tmp_path / f"o{tol}.gltf"
        code, stdout, err = run_cli("bake", src, "-o", out, "--tolerance", tol)
        assert code == 0, err
        m1 = load(str(out))
        doc = json.loads(out.read_text())
        assert sorted(_pointers(doc)) == sorted(_pointers(read_doc(src)[0])), \
            "every pointer written back, once (the mesh pointer too)"
        ptr0 = {t.pointer: t for t in m0.clips[0].properties}
        ptr1 = {t.pointer: t for t in m1.clips[0].properties}
        assert ptr0.keys() == ptr1.keys()
        t = np.linspace(-0.1, 1.1, 997)
        for p in ptr0:
            a, b = ptr0[p], ptr1[p]
            assert a.interpolation == b.interpolation
            va = sample_tracks([a], t)[p]
            vb = sample_tracks([b], t)[p]
            if exact or a.interpolation != "LINEAR":
                assert a.times.tobytes() == b.times.tobytes() and \
                    a.values.tobytes() == b.values.tobytes(), p
            else:
                lim = defaults.POINTER_TOL_COLOR if "Color" in p else defaults.POINTER_TOL_FACTOR
                assert np.abs(va - vb).max() <= lim * (1 + 1e-6), p
                assert b.times.size == 2, f"{p}: a straight ramp needs 2 keys, has {b.times.size}"
        if not exact:
            assert "pointer tracks (materials, cameras, lights): 3, keys 204 -> 6" in err, \
                err
        # the mesh-weights pointer: written once, still a /meshes/ pointer
        assert any(p.startswith("/meshes/") for p in _pointers(doc))


def test_pointer_output_read_by_pygltflib_and_validator_clean(tmp_path, run_cli):
    pygltflib = pytest.importorskip("pygltflib")
    src = _with_property_tracks(SAMPLES / "MorphStressTest.gltf", tmp_path / "p")
    script = ROOT / "tools" / "validator" / "validate.mjs"
    if not (ROOT / "tools" / "validator" / "node_modules" / "gltf-validator").exists():
        pytest.skip("glTF-Validator not installed (needs Node.js; `make test` installs it)")
    for ext in (".glb", ".gltf"):
        out = tmp_path / f"o{ext}"
        code, _, err = run_cli("bake", src, "-o", out, "--tolerance", "0.5%")
        assert code == 0, err
        g = pygltflib.GLTF2().load(str(out))
        ptrs = [c.target.extensions[PTR]["pointer"] for a in g.animations for c in a.channels
                if c.target.path == "pointer"]
        assert sorted(ptrs) == sorted(_pointers(read_doc(src)[0]))
        for a in g.animations:
            for c in a.channels:
                s = a.samplers[c.sampler]
                assert g.accessors[s.input].count > 0 and g.accessors[s.output].count > 0
        r = subprocess.run(["node", str(script), str(out)], capture_output=True, text=True,
                           timeout=120)
        assert r.returncode == 0, r.stderr
        rep = json.loads(r.stdout)
        errors = [m for m in rep["issues"]["messages"] if m["severity"] == 0]
        assert not errors, errors


def test_mesh_pointer_written_once_while_equal_else_per_node():
    from animbake.io.pointer import channel_targets
    from animbake.model import Channel
    t = np.array([0.0, 1.0])
    v = np.array([[0.0], [1.0]])
    by = {(1, "weights"): "/meshes/0/weights", (2, "weights"): "/meshes/0/weights",
          (0, "rotation"): "/nodes/0/rotation"}
    same = [Channel(0, "rotation", "LINEAR", t, np.array([[0, 0, 0, 1.0]] * 2)),
            Channel(1, "weights", "LINEAR", t, v), Channel(2, "weights", "LINEAR", t, v),
            Channel(3, "scale", "LINEAR", t, np.ones((2, 3)))]
    got = channel_targets(same, by, [None] * 4)
    ptr = [None if g is None else g.get("extensions", {}).get(PTR, {}).get("pointer")
           for g in got]
    assert ptr == ["/nodes/0/rotation", "/meshes/0/weights", None, None]
    assert got[3] == {"node": 3, "path": "scale"}, "a plain channel stays plain"
    differ = same[:2] + [Channel(2, "weights", "LINEAR", t, v * 0.5)]
    got = channel_targets(differ, by, [None] * 3)
    assert [g["extensions"][PTR]["pointer"] for g in got[1:]] == \
        ["/nodes/1/weights", "/nodes/2/weights"]
    got = channel_targets(same[:3], by, ["int16", None, None])
    assert got[2] is None, "quantisation differs only on another channel"
    got = channel_targets(same[1:3], by, ["uint16", None])
    assert [g["extensions"][PTR]["pointer"] for g in got] == \
        ["/nodes/1/weights", "/nodes/2/weights"], "different quantisation: per node"


def test_meshopt_output_keeps_pointers_and_the_same_keys(tmp_path, run_cli):
    """bake -o --compress meshopt of a pointer file: the pointers stay, and the keys
    read back equal those of the plain file compressed the same way."""
    ptr = pointerized_copy(SAMPLES / "Fox.glb", tmp_path / "p")
    got = {}
    for name, path in (("plain", SAMPLES / "Fox.glb"), ("pointer", ptr)):
        out = tmp_path / f"{name}.glb"
        code, _, err = run_cli("bake", path, "-o", out, "--tolerance", "0.1%",
                               "--compress", "meshopt")
        assert code == 0, err
        got[name] = load(str(out))
    assert "EXT_meshopt_compression" in got["pointer"].extensions_used
    for a, b in zip(got["plain"].clips, got["pointer"].clips):
        assert [ch.pointer for ch in b.channels] == [f"/nodes/{ch.node}/{ch.path}"
                                                     for ch in b.channels]
        assert [(x.node, x.path, x.times.tobytes(), x.values.tobytes()) for x in a.channels] \
            == [(y.node, y.path, y.times.tobytes(), y.values.tobytes()) for y in b.channels]
