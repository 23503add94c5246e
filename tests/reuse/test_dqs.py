"""Dual-quaternion skinning: twist, bend volume, LBS equality where it must hold,
GPU = CPU through the real EGL context, and the --skinning option."""

import json

import numpy as np
import pytest

from animbake.oracles import lbs as cpu
from animbake.skin import dqs
from animbake.skin.deformer import deform
from animbake.skeleton.transforms import compose_trs
from gltfbuild import Builder

RINGS, SEG, RADIUS, LENGTH = 41, 48, 0.5, 2.0


def cylinder():
    """A closed cylinder along +y (0..2), radius 0.5: positions (V, 3), triangles (T, 3),
    two joints (0 at y=0, 1 at y=1) blended linearly over y in [0.5, 1.5]."""
    k = np.arange(RINGS * SEG)
    th = 2 * np.pi * (k % SEG) / SEG
    y = LENGTH * (k // SEG) / (RINGS - 1)
    pos = np.stack([RADIUS * np.cos(th), y, RADIUS * np.sin(th)], 1)
    pos = np.concatenate([pos, [[0, 0, 0], [0, LENGTH, 0]]])
    nrm = np.stack([np.cos(th), 0 * th, np.sin(th)], 1)
    nrm = np.concatenate([nrm, [[0, -1, 0], [0, 1, 0]]])
    r, c = np.meshgrid(np.arange(RINGS - 1), np.arange(SEG), indexing="ij")
    a, b = r * SEG + c, r * SEG + (c + 1) % SEG
    tris = np.stack([a, b, a + SEG, b, b + SEG, a + SEG], -1).reshape(-1, 3)
    bot, top = RINGS * SEG, RINGS * SEG + 1
    cb = np.stack([np.full(SEG, bot), (np.arange(SEG) + 1) % SEG, np.arange(SEG)], 1)
    last = (RINGS - 1) * SEG
    ct = np.stack([np.full(SEG, top), last + np.arange(SEG), last + (np.arange(SEG) + 1) % SEG], 1)
    tris = np.concatenate([tris, cb, ct])
    w1 = np.clip(pos[:, 1] - 0.5, 0, 1)
    joints = np.tile(np.array([[0, 1, 0, 0]], np.uint32), (len(pos), 1))
    weights = np.zeros((len(pos), 4), np.float32)
    weights[:, 0], weights[:, 1] = 1 - w1, w1
    return pos.astype(np.float32), nrm.astype(np.float32), tris, joints, weights


def volume(p, tris):
    a, b, c = p[tris[:, 0]], p[tris[:, 1]], p[tris[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def about(point, rot_q):
    """Skinning matrix: rotate about ``point`` (world = bind frame here)."""
    t = np.eye(4)
    t[:3, 3] = point
    ti = np.eye(4)
    ti[:3, 3] = -np.asarray(point)
    return t @ compose_trs(np.zeros(3), rot_q, np.ones(3)) @ ti


def quat(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    h = np.radians(deg) / 2
    return np.array([*(a * np.sin(h)), np.cos(h)])


def mats(m1):
    return np.stack([np.eye(4), m1])[None]  # (1, 2, 4, 4)


def test_twist_180_keeps_the_radius_under_dqs_and_collapses_under_lbs():
    pos, nrm, tris, j, w = cylinder()
    sm = mats(about([0, 1, 0], quat([0, 1, 0], 180)))
    pd, _, _ = dqs.skin(pos, nrm, j, w, sm)
    pl, _, _ = cpu.skin(pos, nrm, j, w, sm)
    mid = np.abs(pos[:, 1] - 1.0) < 1e-6
    assert mid.sum() == SEG
    rd = np.linalg.norm(pd[0, mid][:, [0, 2]], axis=1).mean()
    rl = np.linalg.norm(pl[0, mid][:, [0, 2]], axis=1).mean()
    print(f"middle ring radius after a 180 deg twist: DQS {rd / RADIUS:.4f}, "
          f"LBS {rl / RADIUS:.4f} of rest")
    assert rd >= 0.95 * RADIUS, f"DQS keeps only {rd / RADIUS:.3f} of the radius"
    assert rl <= 0.05 * RADIUS, f"LBS should collapse (kept {rl / RADIUS:.3f})"


def test_bend_90_keeps_the_volume_within_5_percent():
    pos, nrm, tris, j, w = cylinder()
    v0 = volume(pos.astype(np.float64), tris)
    sm = mats(about([0, 1, 0], quat([0, 0, 1], 90)))
    pd, _, _ = dqs.skin(pos, nrm, j, w, sm)
    pl, _, _ = cpu.skin(pos, nrm, j, w, sm)
    vd, vl = volume(pd[0].astype(np.float64), tris), volume(pl[0].astype(np.float64), tris)
    print(f"volume after a 90 deg bend: DQS {vd / v0:.4f}, LBS {vl / v0:.4f} of rest")
    assert abs(vd / v0 - 1) <= 0.05, f"DQS volume {vd / v0:.4f} of rest"
    assert abs(vl / v0 - 1) > abs(vd / v0 - 1), "DQS should keep the volume better than LBS"


def _random_mats(rng, f, nj, scale=True):
    q = rng.normal(size=(f, nj, 4))
    t = rng.normal(size=(f, nj, 3))
    s = rng.uniform(0.5, 2.0, size=(f, nj, 3)) if scale else np.ones((f, nj, 3))
    m = compose_trs(t, q, s)
    if scale:
        # add shear: a parent's non-uniform scale seen through a rotated child
        m = m @ compose_trs(np.zeros((f, nj, 3)), rng.normal(size=(f, nj, 4)),
                            rng.uniform(0.7, 1.3, size=(f, nj, 3)))
    return m


@pytest.mark.parametrize("scale", [False, True])
def test_single_influence_and_rigid_vertices_equal_lbs(scale):
    rng = np.random.default_rng(3)
    f, nj, v = 7, 5, 300
    sm = _random_mats(rng, f, nj, scale)
    pos = rng.normal(size=(v, 3)).astype(np.float32)
    nrm = rng.normal(size=(v, 3)).astype(np.float32)
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    j = rng.integers(0, nj, size=(v, 4)).astype(np.uint32)
    w = np.zeros((v, 4), np.float32)
    w[:, 0] = 1.0                                  # single influence
    pd, nd, _ = dqs.skin(pos, nrm, j, w, sm)
    pl, nl, _ = cpu.skin(pos, nrm, j, w, sm)
    ext = np.abs(pl).max()
    assert np.abs(pd - pl).max() <= 1e-6 * max(ext, 1), "single influence differs from LBS"
    assert np.abs(nd - nl).max() <= 1e-5, "single-influence normals differ from LBS"
    # rigid: every influence on the same matrix
    same = np.broadcast_to(sm[:, :1], sm.shape).copy()
    w2 = rng.random((v, 4)).astype(np.float32)
    w2 /= w2.sum(1, keepdims=True)
    pd, _, _ = dqs.skin(pos, None, j, w2, same)
    pl, _, _ = cpu.skin(pos, None, j, w2, same)
    assert np.abs(pd - pl).max() <= 1e-6 * max(np.abs(pl).max(), 1), "rigid differs from LBS"


def test_scale_is_applied_before_the_rigid_part():
    """A joint scaled 2x along its own x and turned 90 deg about z: the vertex
    (1, 0, 0) goes to (0, 2, 0) (scale first), not (0, 1, 0) * 2 along another axis."""
    m = compose_trs(np.zeros(3), quat([0, 0, 1], 90), np.array([2.0, 1, 1]))
    sm = np.stack([m, m])[None]
    p, _, _ = dqs.skin(np.array([[1, 0, 0], [0, 1, 0]], np.float32), None,
                    np.array([[0, 1, 0, 0]] * 2, np.uint32),
                    np.array([[0.5, 0.5, 0, 0]] * 2, np.float32), sm)
    assert np.allclose(p[0], [[0, 2, 0], [-1, 0, 0]], atol=1e-6)


def _cylinder_gltf(path, frames=9, joint1_scale=(1, 1, 1)):
    pos, nrm, tris, j, w = cylinder()
    b = Builder()
    b.doc["nodes"] = [{"name": "j0", "children": [1]}, {"name": "j1", "translation": [0, 1, 0]},
                      {"name": "mesh", "mesh": 0, "skin": 0}]
    b.doc["scenes"] = [{"nodes": [0, 2]}]
    b.doc["scene"] = 0
    attrs = {"POSITION": b.accessor(pos, minmax=True), "NORMAL": b.accessor(nrm),
             "JOINTS_0": b.accessor(j.astype(np.uint16)), "WEIGHTS_0": b.accessor(w)}
    b.doc["meshes"] = [{"primitives": [{"attributes": attrs,
                                        "indices": b.accessor(tris.reshape(-1).astype(np.uint32))}]}]
    ibm = np.tile(np.eye(4, dtype=np.float32), (2, 1, 1))
    ibm[1, 1, 3] = -1
    b.doc["skins"] = [{"joints": [0, 1], "inverseBindMatrices": b.accessor(
        ibm.transpose(0, 2, 1).reshape(2, 16), atype="MAT4")}]
    t = np.linspace(0, 1, frames)
    q = np.stack([quat([0.3, 1, 0.2], 200 * x) for x in t])
    s = np.array([np.ones(3) + (np.asarray(joint1_scale) - 1) * x for x in t])
    b.animation([(1, "rotation", t, q, "LINEAR"), (1, "scale", t, s, "LINEAR")], name="twist")
    return b.save(path)


@pytest.mark.parametrize("scale", [(1, 1, 1), (1.5, 0.7, 1.2)])
def test_gpu_equals_cpu(gl, tmp_path, scale):
    from animbake.evaluate import Evaluation, frame_times
    from animbake.io import load
    from animbake.skin.deformer import deform_gpu
    m = load(_cylinder_gltf(tmp_path / "c.glb", joint1_scale=scale))
    ev = Evaluation.create(m, "0", frame_times(0, 1, 24))
    inst = m.instances()[0]
    c = deform(ev, inst, skinning="dqs")[0]
    g = deform_gpu(ev, inst, skinning="dqs")[0]
    p = c.positions.reshape(-1, 3)
    diag = float(np.linalg.norm(p.max(0) - p.min(0)))
    err = np.abs(c.positions - g.positions).max() / diag
    assert err <= 1e-5, f"GPU DQS differs from CPU by {err:.3g} of the diagonal"
    assert np.abs(c.normals - g.normals).max() <= 1e-4, "normals differ"
    # and it really is DQS, not LBS
    lb = deform(ev, inst)[0].positions
    assert np.abs(lb - c.positions).max() / diag > 1e-2


def test_skinning_option_on_vertices_and_vat(run_cli, tmp_path):
    src = _cylinder_gltf(tmp_path / "c.glb")
    out = {}
    for mode in ("lbs", "dqs"):
        for dev in ("cpu", "gpu"):
            path = tmp_path / f"{mode}_{dev}.npz"
            code, o, err = run_cli("bake", src, "--vertices", path, "--skinning", mode,
                                   "--device", dev, "--json")
            assert code == 0, err
            assert json.loads(o)["vertices"]["skinning"] == mode
            out[mode, dev] = np.load(path)["node2_prim0"]
    diag = np.linalg.norm(np.ptp(out["lbs", "cpu"].reshape(-1, 3), 0))
    assert np.abs(out["dqs", "cpu"] - out["dqs", "gpu"]).max() / diag <= 1e-5
    assert np.abs(out["lbs", "cpu"] - out["dqs", "cpu"]).max() / diag > 1e-2
    # the middle ring keeps its radius under DQS at the 200 deg twist's last frame
    bounds = {}
    for mode in ("lbs", "dqs"):
        code, o, err = run_cli("bake", src, "--vat", tmp_path / f"v_{mode}.png", "--skinning",
                               mode)
        assert code == 0, err
        meta = json.loads((tmp_path / f"v_{mode}.json").read_text())
        bounds[mode] = np.array(meta["bounds_max"]) - np.array(meta["bounds_min"])
    # the VAT holds the DQS vertices: its extent is the DQS vertex cache's
    d = out["dqs", "cpu"].reshape(-1, 3)
    assert np.allclose(bounds["dqs"], np.ptp(d, 0), atol=1e-5)
    assert not np.allclose(bounds["lbs"], bounds["dqs"], atol=1e-3)
    code, o, err = run_cli("bake", src, "--vertices", tmp_path / "x.npz", "--skinning", "nope")
    assert code == 2


def test_render_skinning_dqs_gpu_matches_cpu_and_differs_from_lbs(gl, tmp_path):
    from animbake.evaluate import Evaluation
    from animbake.io import load
    from animbake.rendering.renderer import Renderer, RenderOptions
    m = load(_cylinder_gltf(tmp_path / "c.glb"))
    ev = Evaluation.create(m, "0", np.array([0.5, 0.9]))
    imgs = {}
    for mode in ("lbs", "dqs"):
        for cpu_mode in (False, True):
            r = Renderer(m, ev, RenderOptions(width=96, height=96, samples=0, yaw=30,
                                              cpu_skinning=cpu_mode, skinning=mode))
            imgs[mode, cpu_mode] = [r.render(k).astype(int) for k in range(2)]
            r.release()
    for k in range(2):
        same = (np.abs(imgs["dqs", False][k] - imgs["dqs", True][k]) > 8).any(axis=2).mean()
        diff = (np.abs(imgs["dqs", False][k] - imgs["lbs", False][k]) > 8).any(axis=2).mean()
        assert same < 0.005, f"frame {k}: GPU DQS render differs from CPU DQS ({same:.3%})"
        assert diff > 0.01, f"frame {k}: DQS render looks like LBS ({diff:.3%})"


def test_render_cli_accepts_skinning(run_cli, tmp_path):
    src = _cylinder_gltf(tmp_path / "c.glb")
    code, o, err = run_cli("render", src, "-o", tmp_path / "f.png", "--time", "0.9",
                           "--size", "64x64", "--skinning", "dqs", "-q")
    assert code == 0, err
    assert (tmp_path / "f.png").exists()


@pytest.mark.parametrize("joints,influences", [(65, 4), (300, 12)])
def test_deformer_interface_dqs_gpu_equals_cpu_on_a_2d_joint_texture(tmp_path, gl, joints,
                                                                     influences):
    """``make_deformer(..., skinning="dqs")`` on both devices: a skin of more than
    JOINTS_PER_ROW joints spans several rows of the 2-D joint texture, and
    several influence sets are blended."""
    from animbake import defaults
    from animbake.evaluate import Evaluation, frame_times
    from animbake.gl.gpu_mesh import JOINTS_PER_ROW
    from animbake.io import load
    from animbake.skin.deformer import make_deformer
    from gltfbuild import synthetic_rig
    assert joints > JOINTS_PER_ROW
    m = load(synthetic_rig(str(tmp_path / "r.glb"), vertices=2000, joints=joints,
                           influences=influences, keys=8, duration=2.0, seed=joints))
    ev = Evaluation.create(m, "0", frame_times(0, 2.0, 12))
    got = {}
    for dev in ("cpu", "gpu"):
        with make_deformer(dev, m, skinning="dqs") as d:
            got[dev] = [p for _, prims in d.deform(ev, normals=True) for p in prims]
    lbs = [p for inst in ev.instances for p in deform(ev, inst)]
    c, g = got["cpu"][0], got["gpu"][0]
    diag = float(np.linalg.norm(np.ptp(c.positions.reshape(-1, 3), 0)))
    err = float(np.abs(c.positions - g.positions).max()) / diag
    assert err <= defaults.GPU_CPU_REL_TOL, f"GPU DQS off CPU DQS by {err:.2e} of the diagonal"
    assert float(np.abs(c.normals - g.normals).max()) <= 2e-3, "normals differ"
    assert float(np.abs(c.positions - lbs[0].positions).max()) / diag > 1e-4, \
        "the dqs deformers gave the LBS result"


def test_dqs_reports_the_first_non_finite_vertex_like_the_kernel():
    pos = np.ones((4, 3), np.float32)
    j = np.zeros((4, 4), np.uint32)
    w = np.zeros((4, 4), np.float32)
    w[:, 0] = 1
    m = np.tile(np.eye(4), (3, 1, 1, 1))
    m[2, 0, 0, 3] = 1e39     # frame 2: a translation beyond float32
    with np.errstate(all="ignore"):
        _, _, bad = dqs.skin(pos, None, j, w, m)
    assert bad == (2, 0), f"first non-finite position at frame 2, vertex 0; got {bad}"
    m[2, 0, 0, 3] = 0
    out = np.empty((3, 4, 3), np.float32)
    p, _, bad = dqs.skin(pos, None, j, w, m, out_positions=out)
    assert bad is None and p is out and np.allclose(out, 1)
