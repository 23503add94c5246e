"""GPU (vertex shader + transform feedback) == CPU oracle within 1e-5 of the
bounding-box diagonal, on every sample and on synthetic rigs."""

import numpy as np
import pytest

from animbake import defaults
from animbake.evaluate import Evaluation, clip_range, frame_times
from animbake.io import load
from animbake.gl.gpu_mesh import joint_texture_data, limit_influences
from animbake.skin.deformer import deform
from animbake.skin.deformer import deform_gpu
from helpers import SAMPLE_FILES
from gltfbuild import synthetic_rig


def _compare(model, anim, times):
    ev = Evaluation.create(model, anim, times)
    for inst in ev.instances:
        cpu = deform(ev, inst)
        gpu = deform_gpu(ev, inst)
        for p, (c, g) in enumerate(zip(cpu, gpu)):
            if c.positions.shape[1] == 0:
                continue
            pts = c.positions.reshape(-1, 3)
            diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
            err = float(np.abs(c.positions - g.positions).max())
            assert err <= defaults.GPU_CPU_REL_TOL * diag, \
                f"node {inst.node} prim {p}: GPU-CPU {err:.3g} > 1e-5 x diag {diag:.3g}"
            if c.normals is not None:
                assert g.normals is not None
                nerr = float(np.abs(c.normals - g.normals).max())
                assert nerr < 1e-4, f"normals differ by {nerr}"


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: p.split("samples/")[-1])
def test_gpu_matches_cpu_on_samples(path, gl):
    m = load(path)
    s, e = clip_range(m, "all")
    _compare(m, "all", frame_times(s, e, 12))


@pytest.mark.parametrize("joints,influences", [(300, 4), (40, 8), (64, 12), (600, 8)])
def test_gpu_matches_cpu_on_synthetic_rigs(joints, influences, tmp_path, gl):
    path = synthetic_rig(tmp_path / "rig.glb", vertices=3000, joints=joints,
                         influences=influences, keys=8, duration=2.0, seed=joints)
    m = load(path)
    assert len(m.skins[0].joints) == joints
    assert m.meshes[0].primitives[0].joints.shape[1] == 4 * -(-influences // 4)
    _compare(m, "0", np.linspace(0, 2, 9))


def test_more_than_16_influences_keep_the_largest():
    j = np.arange(20, dtype=np.uint32)[None].repeat(2, 0)
    w = np.linspace(1, 20, 20, dtype=np.float32)[None].repeat(2, 0)
    w /= w.sum(1, keepdims=True)
    jj, ww, changed = limit_influences(j, w)
    assert changed and jj.shape == (2, 16)
    assert set(jj[0].tolist()) == set(range(4, 20))
    np.testing.assert_allclose(ww.sum(1), 1.0, rtol=1e-6)


def test_joint_texture_layout():
    m = np.tile(np.eye(4), (2, 1, 1))
    m[1, :3, :3] = np.diag([2.0, 4.0, 8.0])
    m[1, :3, 3] = [5, 6, 7]
    t = joint_texture_data(m)
    assert t.shape == (2, 6, 4)
    np.testing.assert_array_equal(t[1, 0], [2, 0, 0, 5])
    np.testing.assert_array_equal(t[1, 2], [0, 0, 8, 7])
    np.testing.assert_allclose(t[1, 3:, :3], np.diag([0.5, 0.25, 0.125]))


def test_bake_vertices_device_gpu_equals_cpu(run_cli, tmp_path, gl):
    from helpers import SAMPLES
    a, b = tmp_path / "gpu.npz", tmp_path / "cpu.npz"
    assert run_cli("bake", SAMPLES / "Fox.glb", "-a", "Walk", "--device", "gpu",
                   "--vertices", a)[0] == 0
    assert run_cli("bake", SAMPLES / "Fox.glb", "-a", "Walk", "--device", "cpu",
                   "--vertices", b)[0] == 0
    za, zb = np.load(a), np.load(b)
    assert za.files == zb.files
    np.testing.assert_array_equal(za["times"], zb["times"])
    v = zb["node1_prim0"]
    diag = np.linalg.norm(v.reshape(-1, 3).max(0) - v.reshape(-1, 3).min(0))
    assert np.abs(za["node1_prim0"] - v).max() <= 1e-5 * diag


def test_joint_scaled_to_zero(tmp_path, gl):
    """Scale 0 is valid glTF (it hides parts); normals must not blow up.

        0 joint (scale animated 1 -> 0)
        1 mesh node (skin 0; every vertex on joint 0)
    """
    from gltfbuild import Builder
    b = Builder()
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    b.doc["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": b.accessor(pos, minmax=True),
        "NORMAL": b.accessor(np.tile(np.float32([0, 0, 1]), (3, 1))),
        "JOINTS_0": b.accessor(np.zeros((3, 4), np.uint8)),
        "WEIGHTS_0": b.accessor(np.tile(np.float32([1, 0, 0, 0]), (3, 1)))}}]}]
    b.doc["nodes"] = [{}, {"mesh": 0, "skin": 0}]
    b.doc["scenes"] = [{"nodes": [0, 1]}]
    b.doc["skins"] = [{"joints": [0]}]
    b.animation([(0, "scale", [0, 1], [[1, 1, 1], [0, 0, 0]], "LINEAR")])
    m = load(b.save(tmp_path / "z.gltf"))
    _compare(m, "0", np.array([0.0, 0.5, 1.0]))
    ev = Evaluation.create(m, "0", np.array([1.0]))
    d = deform(ev, ev.instances[0])[0]
    np.testing.assert_array_equal(d.positions[0], 0.0)
    assert np.isfinite(d.normals).all()
