"""KHR_animation_pointer node and weight channels: evaluated exactly as plain channels."""

import numpy as np
import pytest
from helpers import SAMPLES
from pointerize import pointerized_copy

from animbake.io import load

# Fox (skinned, three clips), CesiumMan (skinned), MorphStressTest (morph weights),
# a Blender export with morph weights, one with a skin
REWRITE = [SAMPLES / "Fox.glb", SAMPLES / "CesiumMan.glb", SAMPLES / "MorphStressTest.gltf",
           SAMPLES / "blender-io/01_morphed_cube/01_morphed_cube.gltf",
           SAMPLES / "blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf"]


def _arrays(npz) -> dict:
    with np.load(npz) as z:
        return {k: z[k] for k in z.files}


#: (sample, how weights are rewritten: /nodes/N/weights, /meshes/M/weights or one
#: /nodes/N/weights/K pointer per morph weight): the morph samples all three ways
CASES = [(p, "nodes") for p in REWRITE] + [(p, how) for p in REWRITE
                                           if "morph" in p.name.lower()
                                           for how in ("meshes", "elements")]


@pytest.mark.parametrize("src,how", CASES, ids=[f"{p.stem}-{how}" for p, how in CASES])
def test_pointer_rewrite_gives_the_same_vertex_cache_to_the_last_bit(src, how,
                                                                    tmp_path, run_cli):
    ptr = pointerized_copy(src, tmp_path / "ptr", mesh_weights=how == "meshes",
                           elements=how == "elements")
    m = load(ptr)
    assert all(ch.pointer for c in m.clips for ch in c.channels), "every channel is a pointer"
    assert not any(c.skipped for c in m.clips), [c.skipped for c in m.clips]
    assert not m.warnings, m.warnings
    if how == "meshes":
        assert any((ch.pointer or "").startswith("/meshes/") for c in m.clips
                   for ch in c.channels), "the rewrite used /meshes/M/weights"
    if how == "elements":
        assert all(c.consumed for c in m.clips if any(ch.path == "weights"
                                                      for ch in c.channels))
    outs = {}
    for name, path in (("plain", src), ("pointer", ptr)):
        out = tmp_path / f"{name}.npz"
        poses = tmp_path / f"{name}_poses.npz"
        code, _, err = run_cli("bake", path, "--animation", "all", "--fps", "30",
                               "--vertices", out, "--poses", poses)
        assert code == 0, err
        outs[name] = (_arrays(out), _arrays(poses))
    for a, b, what in ((outs["plain"][0], outs["pointer"][0], "vertex cache"),
                       (outs["plain"][1], outs["pointer"][1], "poses")):
        assert a.keys() == b.keys(), what
        for k in a:
            assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, (what, k)
            assert a[k].tobytes() == b[k].tobytes(), f"{what} {k}: not bit-equal"


def test_mesh_weights_pointer_animates_every_user_without_its_own_weights(tmp_path):
    from gltfbuild import Builder, triangle_mesh
    b = Builder()
    pos = b.accessor(np.eye(3, dtype=np.float32), minmax=True)
    d = b.accessor(np.ones((3, 3), np.float32))
    b.doc["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos},
                                        "targets": [{"POSITION": d}]}], "weights": [0.0]}]
    # node 0 and 1 use the mesh; node 2 overrides the mesh weights with its own
    b.doc["nodes"] = [{"mesh": 0}, {"mesh": 0}, {"mesh": 0, "weights": [0.25]}]
    b.doc["scenes"] = [{"nodes": [0, 1, 2]}]
    b.doc["scene"] = 0
    b.animation([(0, "weights", [0, 1], [0.0, 1.0], "LINEAR")])
    an = b.doc["animations"][0]
    an["channels"][0]["target"] = {"path": "pointer", "extensions": {
        "KHR_animation_pointer": {"pointer": "/meshes/0/weights"}}}
    b.doc["extensionsUsed"] = ["KHR_animation_pointer"]
    m = load(b.save(tmp_path / "m.gltf"))
    chans = m.clips[0].channels
    assert sorted(c.node for c in chans) == [0, 1], "node 2 has its own weights (3.7.2.2)"
    assert chans[0].values is chans[1].values, "one sampler, shared arrays"
    from animbake.anim.sample import pose_clip
    p = pose_clip(m, m.clips[0], np.array([0.5]))
    assert p.weights[0][0, 0] == 0.5 and p.weights[1][0, 0] == 0.5
    assert p.weights[2][0, 0] == 0.25, "the node's own weights stay"
    del triangle_mesh


def test_node_weights_channel_wins_over_mesh_weights_pointer(tmp_path):
    from gltfbuild import Builder
    b = Builder()
    pos = b.accessor(np.eye(3, dtype=np.float32), minmax=True)
    d = b.accessor(np.ones((3, 3), np.float32))
    b.doc["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos},
                                        "targets": [{"POSITION": d}]}]}]
    b.doc["nodes"] = [{"mesh": 0}]
    # the node channel first, then the mesh pointer: the node's weights still win
    b.animation([(0, "weights", [0, 1], [0.0, 1.0], "LINEAR"),
                 (0, "weights", [0, 1], [0.5, 0.5], "LINEAR")])
    an = b.doc["animations"][0]
    an["channels"][1]["target"] = {"path": "pointer", "extensions": {
        "KHR_animation_pointer": {"pointer": "/meshes/0/weights"}}}
    m = load(b.save(tmp_path / "m.gltf"))
    assert [c.pointer for c in m.clips[0].channels] == [None]
    assert not m.warnings, m.warnings


def test_pointer_sampler_with_wrong_output_type_breaks_only_its_animation(tmp_path):
    from gltfbuild import Builder
    b = Builder()
    b.doc["nodes"] = [{}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0, 0], [1, 1, 1, 1]], "LINEAR")])
    an = b.doc["animations"][0]
    an["channels"][0]["target"] = {"path": "pointer", "extensions": {
        "KHR_animation_pointer": {"pointer": "/nodes/0/translation"}}}
    m = load(b.save(tmp_path / "m.gltf"))
    assert m.clips[0].broken and "VEC4" in m.clips[0].broken and "VEC3" in m.clips[0].broken


def test_unresolvable_pointers_are_skipped_with_the_reason(tmp_path):
    from gltfbuild import Builder
    b = Builder()
    b.doc["nodes"] = [{}]
    b.doc["materials"] = [{}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [1, 1, 1]], "LINEAR")] * 3)
    chans = b.doc["animations"][0]["channels"]
    for ch, p in zip(chans, ["/nodes/7/translation", "/materials/0/normalTexture/scale",
                             "/nodes/0/weights"]):
        ch["target"] = {"path": "pointer", "extensions": {"KHR_animation_pointer": {"pointer": p}}}
    m = load(b.save(tmp_path / "m.gltf"))
    sk = m.clips[0].skipped
    assert len(sk) == 3 and not m.clips[0].channels
    assert "nodes[7] does not exist" in sk[0]
    assert "does not define normalTexture/scale" in sk[1], sk[1]
    assert "no mesh" in sk[2]


def test_pointer_rewrite_gives_the_same_vat_curves_and_retarget(tmp_path, run_cli):
    """Fox rewritten as pointers: the same VAT texels, the same curve plot pixels and
    the same retargeted keys (onto the plain Fox) as the original, to the bit."""
    from PIL import Image as PImage
    src = SAMPLES / "Fox.glb"
    ptr = pointerized_copy(src, tmp_path / "ptr")
    got = {}
    for name, path in (("plain", src), ("pointer", ptr)):
        d = tmp_path / name
        d.mkdir()
        code, _, err = run_cli("bake", path, "--animation", "Walk", "--fps", "30",
                               "--vat", d / "v.png")
        assert code == 0, err
        code, _, err = run_cli("curves", path, "--animation", "Walk", "-o", d / "c.png")
        assert code == 0, err
        code, _, err = run_cli("retarget", path, SAMPLES / "Fox.glb", "--animation", "Run",
                               "--replace", "-o", d / "r.glb")
        assert code == 0, err
        r = load(str(d / "r.glb"))
        got[name] = (np.asarray(PImage.open(d / "v.png")), np.asarray(PImage.open(d / "c.png")),
                     [(c.node, c.path, c.interpolation, c.times.tobytes(), c.values.tobytes())
                      for clip in r.clips for c in clip.channels])
    (va, ca, ra), (vb, cb, rb) = got["plain"], got["pointer"]
    assert va.dtype == vb.dtype and va.tobytes() == vb.tobytes(), "VAT texels"
    assert ca.shape == cb.shape and np.array_equal(ca, cb), "curve plot pixels"
    assert ra and ra == rb, "retargeted keys"


def test_single_weight_pointers_read_as_one_weights_channel(tmp_path, run_cli):
    """/nodes/N/weights/K pointers: merged into one weights channel per node, the
    weights no pointer names at their defaults; bake -o writes /nodes/N/weights."""
    from pointerize import read_doc
    src = SAMPLES / "MorphStressTest.gltf"
    ptr = pointerized_copy(src, tmp_path / "p", elements=True)
    doc, _ = read_doc(ptr)
    ptrs = [c["target"]["extensions"]["KHR_animation_pointer"]["pointer"]
            for c in doc["animations"][0]["channels"]]
    assert len(ptrs) == 8 and all(p.startswith("/nodes/0/weights/") for p in ptrs), ptrs
    m = load(ptr)
    assert [(c.node, c.path, c.pointer) for c in m.clips[0].channels] == \
        [(0, "weights", "/nodes/0/weights")]
    plain = load(str(src)).clips[0].channels[0]
    got = m.clips[0].channels[0]
    assert got.values.tobytes() == plain.values.tobytes() and \
        got.times.tobytes() == plain.times.tobytes()
    out = tmp_path / "o.gltf"
    code, _, err = run_cli("bake", ptr, "-o", out)
    assert code == 0, err
    import json
    back = json.loads(out.read_text())
    written = [c["target"]["extensions"]["KHR_animation_pointer"]["pointer"]
               for a in back["animations"] for c in a["channels"]]
    assert written.count("/nodes/0/weights") == 3 and not any(
        p.startswith("/nodes/0/weights/") for p in written), written


def test_single_weight_pointers_with_different_keys_are_unsupported(tmp_path):
    from gltfbuild import Builder
    from test_pointer_render import add_pointer
    b = Builder()
    pos = b.accessor(np.eye(3, dtype=np.float32), minmax=True)
    d = b.accessor(np.ones((3, 3), np.float32))
    b.doc["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos},
                                        "targets": [{"POSITION": d}, {"POSITION": d}]}],
                        "weights": [0.25, 0.5]}]
    b.doc["nodes"] = [{"mesh": 0}, {"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0, 1]}]
    # node 0: weight 1 only, the other at the mesh default 0.25
    add_pointer(b, "/nodes/0/weights/1", [0, 1], [[0.0], [1.0]])
    # node 1: two weights with different key times, and one past the targets
    add_pointer(b, "/nodes/1/weights/0", [0, 1], [[0.0], [1.0]])
    add_pointer(b, "/nodes/1/weights/1", [0, 2], [[0.0], [1.0]])
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [1, 0, 0]], "LINEAR")], name="b")
    add_pointer(b, "/meshes/0/weights/5", [0, 1], [[0.0], [1.0]])
    m = load(b.save(tmp_path / "e.gltf"))
    ch = m.clips[0].channels
    assert [(c.node, c.pointer) for c in ch] == [(0, "/nodes/0/weights")]
    assert ch[0].values.tolist() == [[0.25, 0.0], [0.25, 1.0]]
    assert m.clips[0].unsupported == {"/nodes/{}/weights/{}": 2}
    assert any("2 channel(s) animate /nodes/{}/weights/{}" in w for w in m.warnings), m.warnings
    assert any("weight 5 is past the 2 morph targets" in w for w in m.warnings), m.warnings
