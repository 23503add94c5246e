"""Unsupported pointers: one warning per pointer pattern with the count; ``info`` lists them."""

import json

import numpy as np
from gltfbuild import Builder, triangle_mesh
from test_pointer_render import add_pointer

from animbake.io import load


def _file(tmp_path):
    b = Builder()
    triangle_mesh(b, np.eye(3))
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    b.doc["materials"] = [{"extensions": {"KHR_materials_ior": {"ior": 1.5}}},
                          {"extensions": {"KHR_materials_ior": {"ior": 1.4}}}]
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    for m in (0, 1, 0):  # two materials, one twice: 3 channels, one pattern
        add_pointer(b, f"/materials/{m}/extensions/KHR_materials_ior/ior", [0, 1],
                    [[1.5], [1.0]])
    add_pointer(b, "/materials/1/extras/glow", [0, 1], [[0.0], [1.0]])
    add_pointer(b, "/nodes/0/translation", [0, 2], [[0, 0, 0], [1, 0, 0]])
    add_pointer(b, "/materials/0/pbrMetallicRoughness/baseColorFactor", [0, 1],
                [[1, 0, 0, 1], [0, 0, 1, 1]])
    # a second animation with one more of the first pattern
    an = b.doc["animations"]
    an.append({"name": "second", "samplers": [dict(an[0]["samplers"][0])],
               "channels": [{"sampler": 0, "target": {"path": "pointer", "extensions": {
                   "KHR_animation_pointer": {"pointer": "/materials/1/extensions/"
                                             "KHR_materials_ior/ior"}}}}]})
    return b.save(tmp_path / "u.gltf")


def test_unsupported_pointers_warned_once_per_pattern_with_the_count(tmp_path, run_cli):
    path = _file(tmp_path)
    m = load(path)
    ior = [w for w in m.warnings if "KHR_materials_ior" in w]
    extras = [w for w in m.warnings if "extras" in w]
    assert len(ior) == 1 and len(extras) == 1, m.warnings
    assert ior[0].startswith("KHR_animation_pointer: 4 channel(s) animate "
                             "/materials/{}/extensions/KHR_materials_ior/ior"), ior[0]
    assert "animation(s) 0, 1" in ior[0]
    assert "1 channel(s) animate /materials/{}/extras/glow" in extras[0]
    assert m.clips[0].unsupported == {"/materials/{}/extensions/KHR_materials_ior/ior": 3,
                                      "/materials/{}/extras/glow": 1}
    # the supported ones are evaluated: the node pointer and the base colour track
    assert [c.pointer for c in m.clips[0].channels] == ["/nodes/0/translation"]
    assert [t.pointer for t in m.clips[0].properties] == [
        "/materials/0/pbrMetallicRoughness/baseColorFactor"]
    code, _, err = run_cli("bake", path, "--vertices", tmp_path / "v.npz")
    assert code == 0, err
    lines = [ln for ln in err.splitlines() if "KHR_materials_ior" in ln]
    assert len(lines) == 1 and "4 channel(s)" in lines[0], err


def test_info_lists_pointer_tracks_and_unsupported_pointers(tmp_path, run_cli):
    path = _file(tmp_path)
    code, out, err = run_cli("info", path, "--json")
    assert code == 0, err
    a = json.loads(out)["animations"][0]
    assert a["pointers"] == {
        "node_channels": ["/nodes/0/translation"],
        "property_tracks": [{"pointer": "/materials/0/pbrMetallicRoughness/baseColorFactor",
                             "interpolation": "LINEAR", "keys": 2}],
        "unsupported": [{"pattern": "/materials/{}/extensions/KHR_materials_ior/ior",
                         "channels": 3}, {"pattern": "/materials/{}/extras/glow", "channels": 1}]}
    assert a["channels"] == 6 and a["duration"] == 2.0
    code, out, err = run_cli("info", path)
    assert code == 0, err
    assert "unsupported pointer: /materials/{}/extensions/KHR_materials_ior/ior (3 channel(s)" \
        in out, out
    assert "pointer track: /materials/0/pbrMetallicRoughness/baseColorFactor (LINEAR, 2 keys)" \
        in out, out


def test_bake_o_keeps_unsupported_pointers_as_they_are(tmp_path, run_cli):
    path = _file(tmp_path)
    out = tmp_path / "o.gltf"
    code, _, err = run_cli("bake", path, "-o", out, "--tolerance", "1%")
    assert code == 0, err
    src = json.loads(open(path).read())
    doc = json.loads(out.read_text())

    def ptrs(d, i):
        return sorted(c["target"]["extensions"]["KHR_animation_pointer"]["pointer"]
                      for c in d["animations"][i]["channels"])
    assert ptrs(doc, 0) == ptrs(src, 0) and ptrs(doc, 1) == ptrs(src, 1)
    m = load(str(out))
    assert m.clips[0].unsupported == load(path).clips[0].unsupported


def test_many_unsupported_patterns_do_not_flood_the_warnings(tmp_path):
    b = Builder()
    b.doc["nodes"] = [{}]
    b.doc["materials"] = [{}]
    for k in range(50):
        add_pointer(b, f"/materials/0/extras/p{k}", [0, 1], [[0.0], [1.0]])
    m = load(b.save(tmp_path / "f.gltf"))
    from animbake import defaults
    w = [x for x in m.warnings if "KHR_animation_pointer" in x]
    assert len(w) == defaults.POINTER_WARN_PATTERNS, w
    assert w[0].startswith("KHR_animation_pointer: 31 more channel(s) animate 31 other"), w[0]
    assert len(m.clips[0].unsupported) == 50, "info still lists every pattern"
