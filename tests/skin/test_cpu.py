"""CPU skinning oracle vs hand values and an independent per-vertex loop."""

import math

import numpy as np
import pytest

from animbake.evaluate import Evaluation
from animbake.io import load
from animbake.oracles import lbs as cpu
from helpers import SAMPLES
from gltfbuild import Builder
from animbake.skin.deformer import deform


def independent_skin(model, ev, inst, frame):
    """A deliberately naive re-implementation: spec formulas, one vertex at a time.

    world = sum_i w_i * jointWorld_i * inverseBind_i * (p + sum_t wt_t dp_t)
    """
    skin = model.skins[inst.skin]
    out = []
    for prim in model.meshes[inst.mesh].primitives:
        pts = prim.positions.astype(np.float64).copy()
        wts = ev.pose.weights.get(inst.node)
        if wts is not None and prim.targets.positions is not None:
            for t in range(prim.targets.count):
                pts += wts[frame, t] * prim.targets.positions[t]
        res = np.zeros_like(pts)
        for v in range(len(pts)):
            w = prim.weights[v].astype(np.float64)
            s = w.sum()
            w = w / s if s > 0 else np.eye(len(w))[0]
            acc = np.zeros((4, 4))
            for k in range(len(w)):
                j = prim.joints[v, k]
                acc += w[k] * ev.world[frame, skin.joints[j]] @ skin.inverse_bind[j]
            res[v] = (acc @ np.append(pts[v], 1.0))[:3]
        out.append(res)
    return out


@pytest.mark.parametrize("sample,anim", [("CesiumMan.glb", "all"), ("Fox.glb", "Run"),
                                         ("blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf",
                                          "0")])
def test_oracle_matches_independent_loop(sample, anim):
    m = load(str(SAMPLES / sample))
    times = np.array([0.0, 0.37, 0.8])
    ev = Evaluation.create(m, anim, times)
    for inst in ev.instances:
        got = deform(ev, inst)
        for f in range(len(times)):
            ref = independent_skin(m, ev, inst, f)
            for p, r in enumerate(ref):
                diag = np.linalg.norm(r.max(0) - r.min(0))
                err = np.abs(got[p].positions[f] - r).max()
                assert err < 1e-5 * diag, f"{sample} frame {f} prim {p}: max error {err}"


def test_simple_skin_by_hand():
    """SimpleSkin (the glTF tutorial's rig)::

        0 mesh node (skin 0)
        └── 1 joint0  translation (0, 1, 0)
            └── 2 joint1  rotation animated about z

    Both inverse bind matrices are T(-0.5, -1, 0), so a vertex p with full
    weight on joint0 lands at p + (-0.5, 0, 0), and one with full weight on
    joint1 at (0, 1, 0) + R (p - (0.5, 1, 0)).
    """
    m = load(str(SAMPLES / "SimpleSkin.gltf"))
    ch = m.clips[0].channels[0]
    assert ch.node == 2 and ch.path == "rotation"
    np.testing.assert_allclose(m.skins[0].inverse_bind[:, :3, 3], [[-0.5, -1, 0]] * 2)
    k = 3
    ev = Evaluation.create(m, "0", np.array([0.0, ch.times[k]]))
    pos = deform(ev, ev.instances[0])[0].positions
    prim = m.meshes[0].primitives[0]
    q = ch.values[k] / np.linalg.norm(ch.values[k])
    ang = 2 * math.atan2(q[2], q[3])
    assert abs(ang) > 0.1, "pick a key with a real rotation"
    c, s_ = math.cos(ang), math.sin(ang)
    checked = 0
    for v in range(prim.vertex_count):
        p = prim.positions[v].astype(float)
        jv, wv = prim.joints[v], prim.weights[v].astype(float)
        w0, w1 = wv[jv == 0].sum(), wv[jv == 1].sum()
        a = p + [-0.5, 0, 0]
        d = p - [0.5, 1, 0]
        b_ = np.array([c * d[0] - s_ * d[1], 1 + s_ * d[0] + c * d[1], d[2]])
        want = (w0 * a + w1 * b_) / (w0 + w1)
        np.testing.assert_allclose(pos[1, v], want, atol=1e-6, err_msg=f"vertex {v}")
        np.testing.assert_allclose(pos[0, v], a, atol=1e-6, err_msg=f"rest, vertex {v}")
        checked += w1 == 1.0
    assert checked >= 2, "some vertices follow joint1 alone"


def test_normalize_weights_counts_and_fixes():
    j = np.array([[3, 1, 0, 0], [0, 0, 0, 0], [2, 1, 0, 0]], np.uint32)
    w = np.array([[0.5, 0.25, 0, 0], [0, 0, 0, 0], [0.5, 0.5, 0, 0]], np.float32)
    out, rep = cpu.normalize_weights(j, w)
    assert (rep.renormalized, rep.zero) == (1, 1)
    np.testing.assert_allclose(out, [[2 / 3, 1 / 3, 0, 0], [1, 0, 0, 0], [0.5, 0.5, 0, 0]],
                               rtol=1e-6)


def test_cesiumman_weights_report():
    from animbake.description import describe
    d = describe(load(str(SAMPLES / "CesiumMan.glb")))
    assert d["skins"][0]["weights_renormalized"] == 210
    assert d["skins"][0]["weights_all_zero"] == 0


def _eight_influence_model(tmp_path, n_joints=10):
    """root -> joint0..joint{n-1} (siblings under root); a strip of 4 vertices,
    each with 8 influences in JOINTS_0/JOINTS_1, one joint listed twice."""
    b = Builder()
    nodes = [{"children": list(range(1, n_joints + 1))}]
    for k in range(n_joints):
        nodes.append({"translation": [k * 0.1, 0, 0]})
    nodes.append({"mesh": 0, "skin": 0})
    b.doc["nodes"] = nodes
    b.doc["scenes"] = [{"nodes": [0, n_joints + 1]}]
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
    rng = np.random.default_rng(3)
    joints = rng.integers(0, n_joints, size=(4, 8)).astype(np.uint16)
    joints[0, 5] = joints[0, 2]  # repeated joint index: weights add up
    w = rng.random((4, 8)).astype(np.float32)
    w /= w.sum(1, keepdims=True)
    ibm = np.stack([np.linalg.inv(np.array([[1, 0, 0, k * 0.1], [0, 1, 0, 0], [0, 0, 1, 0],
                                            [0, 0, 0, 1]], np.float32)) for k in range(n_joints)])
    b.doc["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": b.accessor(pos, minmax=True),
        "JOINTS_0": b.accessor(joints[:, :4]), "JOINTS_1": b.accessor(joints[:, 4:]),
        "WEIGHTS_0": b.accessor(w[:, :4]), "WEIGHTS_1": b.accessor(w[:, 4:])}}]}]
    b.doc["skins"] = [{"joints": list(range(1, n_joints + 1)),
                       "inverseBindMatrices": b.accessor(
                           ibm.transpose(0, 2, 1).reshape(n_joints, 16), atype="MAT4")}]
    rot = [(k + 1, "rotation", [0, 1], [[0, 0, 0, 1], [0, 0, math.sin(0.1 * k), math.cos(0.1 * k)]],
            "LINEAR") for k in range(n_joints)]
    b.animation(rot)
    return b.save(tmp_path / "eight.gltf")


def test_eight_influences(tmp_path):
    m = load(_eight_influence_model(tmp_path))
    prim = m.meshes[0].primitives[0]
    assert prim.joints.shape == (4, 8)
    ev = Evaluation.create(m, "0", np.array([0.0, 0.5, 1.0]))
    got = deform(ev, ev.instances[0])[0].positions
    for f in range(3):
        ref = independent_skin(m, ev, ev.instances[0], f)[0]
        np.testing.assert_allclose(got[f], ref, atol=1e-5)
    np.testing.assert_allclose(got[0], prim.positions, atol=1e-5, err_msg="bind pose at rest")


def test_skinned_mesh_node_transform_is_ignored(tmp_path):
    """3.7.3.1: the skinned mesh node's own transform has no effect."""
    b = Builder()
    b.doc["nodes"] = [{"translation": [0, 0, 0]},
                      {"mesh": 0, "skin": 0, "translation": [100, 100, 100], "scale": [9, 9, 9]}]
    b.doc["scenes"] = [{"nodes": [0, 1]}]
    pos = np.array([[1, 2, 3], [4, 5, 6], [7, 8, 9]], np.float32)
    b.doc["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": b.accessor(pos, minmax=True),
        "JOINTS_0": b.accessor(np.zeros((3, 4), np.uint8)),
        "WEIGHTS_0": b.accessor(np.tile(np.float32([1, 0, 0, 0]), (3, 1)))}}]}]
    b.doc["skins"] = [{"joints": [0]}]  # no inverseBindMatrices: identity
    m = load(b.save(tmp_path / "m.gltf"))
    ev = Evaluation.create(m, "0", np.array([0.0]))
    np.testing.assert_allclose(deform(ev, ev.instances[0])[0].positions[0], pos)


def test_morph_then_skin_and_normals(tmp_path):
    """Morph deltas apply in bind space before skinning; normals follow the skin."""
    b = Builder()
    b.doc["nodes"] = [{"rotation": [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)]},
                      {"mesh": 0, "skin": 0}]
    b.doc["scenes"] = [{"nodes": [0, 1]}]
    pos = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float32)
    nrm = np.array([[1, 0, 0], [1, 0, 0], [0, 0, 1]], np.float32)
    d = np.array([[1, 0, 0], [0, 0, 0], [0, 0, 0]], np.float32)
    b.doc["meshes"] = [{"weights": [0.5], "primitives": [{
        "attributes": {"POSITION": b.accessor(pos, minmax=True), "NORMAL": b.accessor(nrm),
                       "JOINTS_0": b.accessor(np.zeros((3, 4), np.uint8)),
                       "WEIGHTS_0": b.accessor(np.tile(np.float32([1, 0, 0, 0]), (3, 1)))},
        "targets": [{"POSITION": b.accessor(d)}]}]}]
    b.doc["skins"] = [{"joints": [0]}]
    m = load(b.save(tmp_path / "m.gltf"))
    ev = Evaluation.create(m, "0", np.array([0.0]))
    out = deform(ev, ev.instances[0])[0]
    # vertex 0: (1,0,0) + 0.5*(1,0,0) = (1.5,0,0), then 90 deg about z -> (0,1.5,0)
    np.testing.assert_allclose(out.positions[0, 0], [0, 1.5, 0], atol=1e-6)
    np.testing.assert_allclose(out.normals[0, 0], [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(out.normals[0, 2], [0, 0, 1], atol=1e-6)


def test_dense_weights_sums_repeated_joints():
    j = np.array([[1, 1, 0, 2]], np.uint32)
    w = np.array([[0.25, 0.25, 0.5, 0.0]], np.float32)
    np.testing.assert_allclose(cpu.dense_weights(j, w, 3)[:, 0], [0.5, 0.5, 0.0])


def test_every_output_slot_is_written_across_blocks(monkeypatch):
    """ozz-style: pre-fill the outputs with a sentinel; tiny vertex blocks and frame
    batches must still write every slot, and agree with one big block."""
    from animbake import defaults
    rng = np.random.default_rng(7)
    f, v, j = 7, 101, 9
    pos = rng.normal(size=(v, 3)).astype(np.float32)
    nrm = rng.normal(size=(v, 3)).astype(np.float32)
    jt = rng.integers(0, j, size=(v, 8)).astype(np.uint32)
    w = rng.random((v, 8)).astype(np.float32)
    w /= w.sum(1, keepdims=True)
    m = np.tile(np.eye(4), (f, j, 1, 1))
    m[:, :, :3, :] += rng.normal(size=(f, j, 3, 4)) * 0.2
    ref_p, ref_n, _ = cpu.skin(pos, nrm, jt, w, m)
    monkeypatch.setattr(defaults, "SKIN_DENSE_ELEMENTS", j * 10)   # blocks of 10 vertices
    monkeypatch.setattr(defaults, "SKIN_BLOCK_BYTES", 48 * 10 * 2)  # batches of 2 frames
    op = np.full((f, v, 3), np.nan, np.float32)
    on = np.full((f, v, 3), np.nan, np.float32)
    p, n, _ = cpu.skin(pos, nrm, jt, w, m, out_positions=op, out_normals=on)
    assert p is op and n is on
    assert np.isfinite(op).all() and np.isfinite(on).all(), "a slot was not written"
    np.testing.assert_allclose(op, ref_p, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(on, ref_n, rtol=1e-5, atol=1e-5)
    # per-frame morphed positions take the same path
    morphed = np.repeat(pos[None], f, 0) + rng.normal(size=(f, v, 3)).astype(np.float32) * 0.01
    op[:] = np.nan
    cpu.skin(morphed, None, jt, w, m, out_positions=op)
    assert np.isfinite(op).all()
