"""Reading glTF: containers, scenes, skins, morph targets, extensions."""

import math

import numpy as np
import pytest

from animbake.description import describe
from animbake.errors import AnimbakeError
from animbake.evaluate import Evaluation
from animbake.io import load
from gltfbuild import Builder, triangle_mesh
from animbake.skin.deformer import deform

TRI = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]


def _animated_triangle():
    #   0 root (translation animated, LINEAR, keys t=0, 1)
    #   └── 1 mesh node
    b = Builder()
    mesh = triangle_mesh(b, TRI)
    b.doc["nodes"] = [{"children": [1]}, {"mesh": mesh}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [0, 0, 3]], "LINEAR")])
    return b


@pytest.mark.parametrize("name,external", [("m.gltf", False), ("m.gltf", True), ("m.glb", False)])
def test_containers_read_the_same(tmp_path, name, external):
    path = _animated_triangle().save(tmp_path / name, external=external)
    m = load(path)
    ev = Evaluation.create(m, "0", np.array([0.5]))
    np.testing.assert_allclose(deform(ev, ev.instances[0])[0].positions[0],
                               np.array(TRI) + [0, 0, 1.5], atol=1e-6)


def test_default_scene_and_several_scenes(tmp_path):
    b = Builder()
    mesh = triangle_mesh(b, TRI)
    b.doc["nodes"] = [{"mesh": mesh}, {"mesh": mesh, "translation": [5, 0, 0]}]
    b.doc["scenes"] = [{"nodes": [0]}, {"nodes": [1]}]
    assert [i.node for i in load(b.save(tmp_path / "a.gltf")).instances()] == [0]
    b.doc["scene"] = 1
    assert [i.node for i in load(b.save(tmp_path / "b.gltf")).instances()] == [1]


def test_several_primitives_and_shared_skin(tmp_path):
    # 0 joint (rotation animated 0 -> 90 deg about y)
    # 1 mesh node A (skin 0, mesh 0 with two primitives)
    # 2 mesh node B (skin 0, same mesh): a skin shared between meshes
    b = Builder()
    pos = np.array(TRI, np.float32)
    j = b.accessor(np.zeros((3, 4), np.uint8))
    w = b.accessor(np.tile(np.float32([1, 0, 0, 0]), (3, 1)))
    prim = lambda p: {"attributes": {"POSITION": b.accessor(p, minmax=True), "JOINTS_0": j,
                                     "WEIGHTS_0": w}}
    b.doc["meshes"] = [{"primitives": [prim(pos), prim(pos * 2)]}]
    b.doc["nodes"] = [{}, {"mesh": 0, "skin": 0}, {"mesh": 0, "skin": 0}]
    b.doc["scenes"] = [{"nodes": [0, 1, 2]}]
    b.doc["skins"] = [{"joints": [0]}]
    s = math.sin(math.pi / 4)
    b.animation([(0, "rotation", [0, 1], [[0, 0, 0, 1], [0, s, 0, s]], "LINEAR")])
    m = load(b.save(tmp_path / "m.gltf"))
    ev = Evaluation.create(m, "0", np.array([1.0]))
    insts = ev.instances
    assert [i.node for i in insts] == [1, 2]
    a, b2 = deform(ev, insts[0]), deform(ev, insts[1])
    assert len(a) == 2
    np.testing.assert_allclose(a[0].positions[0, 1], [0, 0, -1], atol=1e-6)  # x -> -z
    np.testing.assert_allclose(a[1].positions[0, 1], [0, 0, -2], atol=1e-6)
    np.testing.assert_allclose(a[0].positions, b2[0].positions)
    d = describe(m)
    assert d["skins"][0]["used_by_nodes"] == [1, 2]


def test_morph_targets_sparse_node_weights_and_animation(tmp_path):
    b = Builder()
    pos = np.array(TRI, np.float32)
    # target 0: sparse POSITION delta on vertex 2 only; target 1: dense +x on all
    sp_idx = b.view(np.array([2], np.uint32).tobytes())
    sp_val = b.view(np.array([[0, 0, 1]], np.float32).tobytes())
    b.doc.setdefault("accessors", []).append(
        {"componentType": 5126, "count": 3, "type": "VEC3",
         "sparse": {"count": 1, "indices": {"bufferView": sp_idx, "componentType": 5125},
                    "values": {"bufferView": sp_val}}})
    t0 = len(b.doc["accessors"]) - 1
    t1 = b.accessor(np.tile(np.float32([1, 0, 0]), (3, 1)))
    b.doc["meshes"] = [{"weights": [0.5, 0.0], "primitives": [{
        "attributes": {"POSITION": b.accessor(pos, minmax=True)},
        "targets": [{"POSITION": t0}, {"POSITION": t1}]}]}]
    b.doc["nodes"] = [{"mesh": 0, "weights": [1.0, 0.0]}, {"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0, 1]}]
    m = load(b.save(tmp_path / "m.gltf"))
    ev = Evaluation.create(m, "0", np.array([0.0]))
    n0, n1 = (deform(ev, i)[0].positions[0] for i in ev.instances)
    np.testing.assert_allclose(n0[2], [0, 1, 1], err_msg="node weights override mesh weights")
    np.testing.assert_allclose(n1[2], [0, 1, 0.5], err_msg="mesh default weights")
    # animate node 0's weights: STEP [0,0] then [0,2]
    b.animation([(0, "weights", [0, 1], [0, 0, 0, 2], "STEP")])
    m = load(b.save(tmp_path / "m2.gltf"))
    ev = Evaluation.create(m, "0", np.array([0.0, 0.99, 1.0]))
    p = deform(ev, ev.instances[0])[0].positions
    np.testing.assert_allclose(p[:, 0, 0], [0, 0, 2])


def test_khr_mesh_quantization(tmp_path):
    b = Builder()
    q = np.array([[0, 0, 0], [32767, 0, 0], [0, 32767, 0]], np.int16)
    b.doc["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": b.accessor(q, normalized=True, min=[0, 0, 0], max=[1, 1, 0]),
        "NORMAL": b.accessor(np.array([[0, 0, 127]] * 3, np.int8), normalized=True),
        "TEXCOORD_0": b.accessor(np.array([[0, 0], [1, 0], [0, 1]], np.uint8))}}]}]
    b.doc["nodes"] = [{"mesh": 0, "scale": [2, 2, 2]}]
    b.doc["extensionsUsed"] = b.doc["extensionsRequired"] = ["KHR_mesh_quantization"]
    m = load(b.save(tmp_path / "q.glb"))
    ev = Evaluation.create(m, "0", np.array([0.0]))
    d = deform(ev, ev.instances[0])[0]
    np.testing.assert_allclose(d.positions[0], [[0, 0, 0], [2, 0, 0], [0, 2, 0]], atol=1e-6)
    np.testing.assert_allclose(d.normals[0], [[0, 0, 1]] * 3, atol=1e-6)


def test_unsupported_required_extension_is_named(tmp_path):
    b = _animated_triangle()
    # (Draco and meshopt are read: tests/io/test_compression.py)
    b.doc["extensionsUsed"] = b.doc["extensionsRequired"] = ["KHR_texture_basisu"]
    with pytest.raises(AnimbakeError, match="KHR_texture_basisu"):
        load(b.save(tmp_path / "m.gltf"))
    b.doc["extensionsRequired"] = ["VENDOR_needed"]
    with pytest.raises(AnimbakeError, match="VENDOR_needed"):
        load(b.save(tmp_path / "m.gltf"))


def test_optional_unknown_extension_is_ignored(tmp_path):
    b = _animated_triangle()
    b.doc["extensionsUsed"] = ["VENDOR_whatever"]
    b.doc["nodes"][0]["extensions"] = {"VENDOR_whatever": {"x": 1}}
    load(b.save(tmp_path / "m.gltf"))


def test_pointer_and_missing_node_channels_are_skipped_and_reported(tmp_path, run_cli):
    b = _animated_triangle()
    an = b.doc["animations"][0]
    an["channels"].append({"sampler": 0, "target": {"path": "pointer", "extensions": {
        "KHR_animation_pointer": {"pointer": "/materials/0/pbrMetallicRoughness/baseColorFactor"}}}})
    an["channels"].append({"sampler": 0, "target": {"path": "translation"}})
    b.doc["extensionsUsed"] = ["KHR_animation_pointer"]
    path = b.save(tmp_path / "m.gltf")
    m = load(path)
    assert len(m.clips[0].channels) == 1 and len(m.clips[0].skipped) == 2
    assert any("pointer" in w for w in m.warnings)
    code, out, err = run_cli("info", "--json", path)
    import json
    d = json.loads(out)
    assert code == 0 and len(d["animations"][0]["skipped"]) == 2
    code, out, err = run_cli("bake", path, "--vertices", tmp_path / "v.npz")
    assert code == 0 and "warning:" in err and "pointer" in err


def test_animated_matrix_node_is_decomposed_with_warning(tmp_path):
    b = _animated_triangle()
    b.doc["nodes"][0]["matrix"] = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    m = load(b.save(tmp_path / "m.gltf"))
    assert any("matrix" in w for w in m.warnings)


def test_several_skins_and_tangent_morph_deltas(tmp_path):
    """Two different skins in one file, and TANGENT morph deltas read with the others.

        0 joint A (translation animated +x)     2 mesh node (skin 0: joint A)
        1 joint B (rest)                        3 mesh node (skin 1: joint B)
    """
    b = Builder()
    pos = np.array(TRI, np.float32)
    tan = np.tile(np.float32([1, 0, 0, 1]), (3, 1))
    dt = np.tile(np.float32([0, 1, 0]), (3, 1))
    b.doc["meshes"] = [{"weights": [1.0], "primitives": [{"attributes": {
        "POSITION": b.accessor(pos, minmax=True), "TANGENT": b.accessor(tan),
        "JOINTS_0": b.accessor(np.zeros((3, 4), np.uint8)),
        "WEIGHTS_0": b.accessor(np.tile(np.float32([1, 0, 0, 0]), (3, 1)))},
        "targets": [{"POSITION": b.accessor(np.zeros((3, 3), np.float32)),
                     "TANGENT": b.accessor(dt)}]}]}]
    b.doc["nodes"] = [{}, {}, {"mesh": 0, "skin": 0}, {"mesh": 0, "skin": 1}]
    b.doc["scenes"] = [{"nodes": [0, 1, 2, 3]}]
    b.doc["skins"] = [{"joints": [0]}, {"joints": [1]}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [4, 0, 0]], "LINEAR")])
    m = load(b.save(tmp_path / "two.gltf"))
    assert [list(s.joints) for s in m.skins] == [[0], [1]]
    np.testing.assert_array_equal(m.meshes[0].primitives[0].targets.tangents[0], dt)
    ev = Evaluation.create(m, "0", np.array([1.0]))
    a, c = (deform(ev, i)[0].positions[0] for i in ev.instances)
    np.testing.assert_allclose(a, pos + [4, 0, 0], atol=1e-6, err_msg="skin 0 follows joint A")
    np.testing.assert_allclose(c, pos, atol=1e-6, err_msg="skin 1 stays with joint B")
