"""The compiled skeleton evaluation (skeleton/_world.c) against the numpy oracle.

The oracle is ``oracles.world.world_matrices`` (local, then world matrices,
and the finiteness check) and ``oracles.world.joint_matrices``. Matrix products may sum in another order than
numpy's BLAS, so results are compared within 1e-12 of the largest value of
the frame; the local matrices (roots) and rest matrices are compared exactly.
"""

from __future__ import annotations

import numpy as np
import pytest

from animbake import defaults
from animbake.anim.sample import Pose, pose_clip
from animbake.errors import AnimbakeError
from animbake.evaluate import Evaluation
from animbake.deformed import check_finite
from animbake.io import load
from animbake.model import Rig
from animbake.skeleton import _world
from animbake.skeleton import compiled
from animbake.skeleton.transforms import compose_trs
from animbake.oracles.world import joint_matrices, local_matrices, world_from_local
from animbake.skin.compiled import matrix_rows
from gltfbuild import Builder, synthetic_rig, triangle_mesh
from helpers import SAMPLE_FILES

# every test on the compiled kernels and on their numpy oracles (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernels")

REL = 1e-12


def _einsum_pairs() -> bool:
    """Whether numpy's einsum sums |q|^2 as (x² + z²) + (y² + w²), the order _world.c
    uses (numpy's 2-wide SIMD lanes); then local matrices match bit for bit."""
    q = np.random.default_rng(0).normal(size=(10000, 4))
    x, y, z, w = q.T
    return bool(np.array_equal(np.einsum("...i,...i->...", q, q),
                               (x * x + z * z) + (y * y + w * w)))


EXACT_LOCAL = _einsum_pairs()


def oracle(rig: Rig, pose: Pose) -> np.ndarray:
    with np.errstate(all="ignore"):
        return world_from_local(rig, local_matrices(rig, pose))


def assert_matches(got: np.ndarray, want: np.ndarray, what: str) -> None:
    """Equal within REL of the largest magnitude of each frame (NaN where NaN)."""
    assert got.shape == want.shape, what
    if want.size == 0:
        return
    f = want.shape[0]
    w = want.reshape(f, -1)
    g = got.reshape(f, -1)
    np.testing.assert_array_equal(np.isnan(g), np.isnan(w), err_msg=f"{what}: NaN pattern")
    fin = np.isfinite(w)
    scale = np.where(fin, np.abs(w), 0).max(1, keepdims=True)
    err = np.where(fin, np.abs(g - w), 0)
    bad = err > REL * np.maximum(scale, np.finfo(np.float64).tiny)
    assert not bad.any(), (f"{what}: frame {np.argwhere(bad)[0][0]} differs by "
                           f"{err[bad].max():.3g} (scale {scale.max():.3g})")
    np.testing.assert_array_equal(g[~fin], w[~fin], err_msg=f"{what}: infinities")


def check_model(m, times: np.ndarray, what: str) -> int:
    """Compare world and skinning matrices for every clip of ``m``; returns frames checked."""
    frames = 0
    for clip in (m.clips or [None]):
        pose = pose_clip(m, clip, times if clip is None else
                         np.linspace(-0.1, clip.end + 0.1, times.size))
        want = oracle(m.rig, pose)
        got, bad = compiled.world_matrices(m.rig, pose)
        assert bad is None, f"{what}: unexpected overflow at {bad}"
        name = f"{what} clip {None if clip is None else clip.index}"
        assert_matches(got, want, f"{name} world")
        roots = np.flatnonzero(np.asarray(m.rig.parents) < 0)
        still = np.flatnonzero(~pose.animated)
        if EXACT_LOCAL:  # a root's world is its local matrix: T * R * S, numpy's operations
            np.testing.assert_array_equal(got[:, roots], want[:, roots], err_msg=f"{name} roots")
        for k in still[np.asarray(m.rig.parents)[still] < 0]:
            np.testing.assert_array_equal(got[:, k], np.broadcast_to(m.rig.matrix[k], got[:, k].shape),
                                          err_msg=f"{name}: rest matrix of node {k} not kept")
        for si, s in enumerate(m.skins):
            ref = joint_matrices(want, s.joints, s.inverse_bind)[0]
            mats, rows, bad = compiled.joint_matrices(got, s.joints, s.inverse_bind, rows=True)
            assert bad is None
            assert_matches(mats, ref, f"{name} skins[{si}]")
            np.testing.assert_array_equal(rows, matrix_rows(mats, False)[0],
                                          err_msg=f"{name} skins[{si}] float32 rows")
        frames += pose.times.size
    return frames


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: p.split("samples/")[-1])
def test_samples_match_numpy(path):
    m = load(path)
    n = check_model(m, np.linspace(0, 1, 300), path)
    assert n >= 300 * max(1, len(m.clips))


@pytest.mark.parametrize("joints,branching", [(60, 3), (200, 2), (31, 1)])
def test_synthetic_rigs_match_numpy(tmp_path, joints, branching):
    m = load(synthetic_rig(tmp_path / "rig.glb", vertices=200, joints=joints,
                           branching=branching, seed=joints))
    check_model(m, np.linspace(0, 1, 300), f"synthetic {joints}/{branching}")


def _rig(parents, matrix=None, order=None, has_matrix=None) -> Rig:
    parents = np.asarray(parents, np.int32)
    n = parents.size
    if order is None:  # parents first, by depth
        from animbake.oracles.world import depth_levels
        order = np.concatenate(depth_levels(parents)) if n else np.zeros(0, np.int64)
    mat = np.tile(np.eye(4), (n, 1, 1)) if matrix is None else np.asarray(matrix, np.float64)
    return Rig(names=[""] * n, parents=parents, order=np.asarray(order, np.int32),
               translation=mat[:, :3, 3].copy(), rotation=np.tile([0.0, 0, 0, 1], (n, 1)),
               scale=np.ones((n, 3)), matrix=mat,
               has_matrix=np.zeros(n, bool) if has_matrix is None else has_matrix)


def _pose(t, r, s, animated) -> Pose:
    f = t.shape[0]
    return Pose(np.arange(f, dtype=np.float64), t, r, s, np.asarray(animated, bool), {})


def _random_pose(rng, f, n, scale=(0.5, 2.0)):
    t = rng.normal(size=(f, n, 3))
    r = rng.normal(size=(f, n, 4))  # not unit: both paths normalise
    s = rng.uniform(*scale, size=(f, n, 3))
    return t, r, s


def test_deep_chain_1000_nodes():
    n, f = 1000, 40
    rng = np.random.default_rng(5)
    rig = _rig(np.arange(-1, n - 1))
    t, r, s = _random_pose(rng, f, n, (0.995, 1.005))
    t *= 0.01
    pose = _pose(t, r, s, np.ones(n, bool))
    got, bad = compiled.world_matrices(rig, pose)
    assert bad is None
    assert_matches(got, oracle(rig, pose), "1000-node chain")


def test_chain_listed_children_first():
    # node k's parent is k + 1: the order is the reverse of the indices
    n, f = 50, 30
    rng = np.random.default_rng(6)
    parents = np.append(np.arange(1, n), -1)
    rig = _rig(parents, order=np.arange(n)[::-1])
    pose = _pose(*_random_pose(rng, f, n), np.ones(n, bool))
    got, _ = compiled.world_matrices(rig, pose)
    assert_matches(got, oracle(rig, pose), "reversed chain")


def test_matrix_nodes_not_animated_keep_matrix_exactly():
    rng = np.random.default_rng(7)
    n, f = 6, 25
    mats = compose_trs(rng.normal(size=(n, 3)), rng.normal(size=(n, 4)),
                       rng.uniform(0.5, 2, size=(n, 3)))
    mats[0, 0, 1] += 0.5  # shear: no TRS gives this matrix
    mats[2, 3, :] = [1e-9, 0, 0, 1]  # near-affine, as the reader accepts (isclose)
    rig = _rig([-1, 0, -1, 2, 3, 0], matrix=mats, has_matrix=np.ones(n, bool))
    animated = np.array([False, True, False, True, False, False])
    pose = _pose(*_random_pose(rng, f, n), animated)
    got, bad = compiled.world_matrices(rig, pose)
    assert bad is None
    want = oracle(rig, pose)
    assert_matches(got, want, "matrix nodes")
    for k in (0, 2):
        np.testing.assert_array_equal(got[:, k], np.broadcast_to(mats[k], (f, 4, 4)),
                                      err_msg=f"root {k} must keep its matrix exactly")


def test_zero_quaternion_and_odd_scales():
    rng = np.random.default_rng(8)
    n, f = 7, 20
    rig = _rig([-1, 0, 1, 2, 0, 4, -1])
    t, r, s = _random_pose(rng, f, n)
    r[:, 1] = 0.0  # |q| = 0: identity rotation in both
    r[3, 2] = [1e-200, 0, 0, 0]  # |q|^2 underflows to 0
    r[4, 3] = [0, 0, 0, -3.0]  # non-unit, negative w
    s[:, 2] = [-1.0, 2.0, 0.5]  # mirroring
    s[:, 4] = [3.0, -0.25, 1e-6]
    s[5, 5] = 0.0  # a joint scaled to nothing
    pose = _pose(t, r, s, np.ones(n, bool))
    got, bad = compiled.world_matrices(rig, pose)
    assert bad is None
    want = oracle(rig, pose)
    assert_matches(got, want, "zero quaternions / negative scale")
    if EXACT_LOCAL:
        np.testing.assert_array_equal(got[:, 6], compose_trs(t[:, 6], r[:, 6], s[:, 6]))
    # zero quaternion: the local rotation block is diag(scale)
    loc = np.linalg.solve(got[:, 0], got[:, 1])
    np.testing.assert_allclose(loc[:, :3, :3], np.stack([np.diag(v) for v in s[:, 1]]),
                               atol=1e-12)


def test_nan_propagates_like_numpy():
    rng = np.random.default_rng(9)
    rig = _rig([-1, 0, 1])
    t, r, s = _random_pose(rng, 4, 3)
    r[2, 1, 0] = np.nan
    pose = _pose(t, r, s, np.ones(3, bool))
    got, bad = compiled.world_matrices(rig, pose)
    assert bad == (2, 1)
    want = oracle(rig, pose)
    assert_matches(got[:3], want[:3], "NaN rotation")


@pytest.mark.compiled_only
def test_chunks_and_threads_give_identical_frames(tmp_path, monkeypatch):
    m = load(synthetic_rig(tmp_path / "rig.glb", vertices=200, joints=40, seed=3))
    times = np.linspace(0, 10, 301)
    whole = Evaluation.from_clip(m, m.clips[0], times)
    mats = whole.skin_matrices(0)
    monkeypatch.setattr(defaults, "WORLD_THREAD_MATRICES", 1)  # split even small work
    monkeypatch.setenv("ANIMBAKE_THREADS", "3")
    split = Evaluation.from_clip(m, m.clips[0], times)
    np.testing.assert_array_equal(split.world, whole.world, err_msg="threads changed a frame")
    np.testing.assert_array_equal(split.skin_matrices(0), mats)
    for a, b in ((0, 7), (7, 100), (100, 301), (150, 151)):
        part = Evaluation.from_clip(m, m.clips[0], times[a:b])
        np.testing.assert_array_equal(part.world, whole.world[a:b],
                                      err_msg=f"frames {a}:{b} differ when evaluated alone")
        np.testing.assert_array_equal(part.skin_matrices(0), mats[a:b])


def test_skin_rows_cached_and_equal_to_matrix_rows(tmp_path):
    m = load(synthetic_rig(tmp_path / "rig.glb", vertices=200, joints=20, seed=4))
    ev = Evaluation.from_clip(m, m.clips[0], np.linspace(0, 10, 50))
    rows = ev.skin_rows(0)
    assert rows.dtype == np.float32 and rows.shape == (50, 20, 12)
    np.testing.assert_array_equal(rows, matrix_rows(ev.skin_matrices(0), False)[0])
    assert ev.skin_rows(0) is rows


# -- the finiteness check: same error, same frame and node, as the numpy path ------------

def _overflow_model(tmp_path):
    """Nodes 0 and 3 have translation 1e20. 1 (root, parent of 3) has x scale 1e20 on
    [1, 2): 3's world overflows float32 (1e40) there. 2 (root, parent of 0) has x scale
    1e20 from t = 2: 0 overflows from then on (node 0 is visited after node 2)."""
    b = Builder()
    mesh = triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b.doc["nodes"] = [{"translation": [1e20, 0, 0], "mesh": mesh},
                      {"children": [3]}, {"children": [0]}, {"translation": [1e20, 0, 0]}]
    b.doc["scenes"] = [{"nodes": [1, 2]}]
    b.animation([(2, "scale", [0, 1, 2, 3], [[1, 1, 1], [1, 1, 1], [1e20, 1, 1],
                                             [1e20, 1, 1]], "STEP"),
                 (1, "scale", [0, 1, 2], [[1, 1, 1], [1e20, 1, 1], [1, 1, 1]], "STEP")])
    return load(b.save(tmp_path / "overflow.gltf"))


def _numpy_error(m, times) -> str:
    pose = pose_clip(m, m.clips[0], times)
    with pytest.raises(AnimbakeError) as e:
        check_finite(oracle(m.rig, pose), pose.times, "world matrix of node")
    return str(e.value)


@pytest.mark.parametrize("start,expected", [
    (0.0, "world matrix of node 3 is not finite at t=1s"),
    (1.5, "world matrix of node 3 is not finite at t=1.5s"),  # STEP holds 1e20 until t = 2
    (2.0, "world matrix of node 0 is not finite at t=2s")])
def test_overflow_reports_what_numpy_reports(tmp_path, start, expected):
    m = _overflow_model(tmp_path)
    times = np.arange(start, 3.01, 0.5)
    want = _numpy_error(m, times)
    with pytest.raises(AnimbakeError) as e:
        Evaluation.from_clip(m, m.clips[0], times)
    assert str(e.value) == want
    assert str(e.value).startswith(expected), str(e.value)
    assert str(e.value).endswith("(values in the file overflow 32-bit floats)")


def test_overflow_lowest_node_when_visited_late():
    # order visits 5, 4, ..., 0 (each a child of the next): every node overflows at frame 2
    n = 6
    rig = _rig(np.append(np.arange(1, n), -1), order=np.arange(n)[::-1])
    t = np.zeros((4, n, 3))
    t[2, 5] = [1e39, 0, 0]
    pose = _pose(t, np.tile([0.0, 0, 0, 1], (4, n, 1)), np.ones((4, n, 3)), np.ones(n, bool))
    _, bad = compiled.world_matrices(rig, pose)
    assert bad == (2, 0)
    ok = np.abs(oracle(rig, pose)).reshape(4, n, -1).max(2) <= np.finfo(np.float32).max
    assert tuple(np.argwhere(~ok)[0]) == bad


def test_skin_overflow_reports_what_numpy_reports(tmp_path):
    m = load(synthetic_rig(tmp_path / "rig.glb", vertices=100, joints=10, seed=2))
    ev = Evaluation.from_clip(m, m.clips[0], np.linspace(0, 10, 40))
    s = m.skins[0]
    ib = s.inverse_bind.copy()
    ib[7, 0, 3] = 1e39  # float32 overflow in joint 7, at every frame
    ib[3, 1, 1] = 1e300 * 1e300  # inf in joint 3
    s.inverse_bind = ib  # Skin is a plain dataclass; this model is the test's own
    with pytest.raises(AnimbakeError) as want:
        with np.errstate(all="ignore"):
            check_finite(joint_matrices(ev.world, s.joints, ib)[0], ev.times,
                         "skins[0] matrix of joint")
    with pytest.raises(AnimbakeError) as got:
        ev.skin_matrices(0)
    assert str(got.value) == str(want.value)
    assert "skins[0] matrix of joint 3 is not finite at t=0s" in str(got.value)


# -- bad buffers ---------------------------------------------------------------------------

def _world_args(f=3, n=4):
    rng = np.random.default_rng(0)
    t, r, s = _random_pose(rng, f, n)
    return [np.empty((f, n, 4, 4)), t, r, s, np.ones(n, bool), np.tile(np.eye(4), (n, 1, 1)),
            np.array([-1, 0, 1, 0], np.int32), np.array([0, 1, 3, 2], np.int32), f, n, 0, f]


@pytest.mark.compiled_only
def test_world_kernel_accepts_good_args():
    a = _world_args()
    assert _world.world(*a) == -1


@pytest.mark.parametrize("i,value,msg", [
    (0, np.empty((3, 4, 4, 4), np.float32), "format"),
    (0, np.empty((3, 4, 4, 3)), "bytes"),
    (0, np.empty((3, 4, 4, 8))[..., ::2], "C-contiguous"),
    (1, np.zeros((3, 4, 4)), "bytes"),
    (2, np.zeros((3, 4, 4), np.int64), "format"),
    (4, np.ones(4, np.int32), "format"),
    (5, np.zeros((4, 4, 4)).transpose(0, 2, 1), "C-contiguous"),
    (6, np.array([-1, 0, 1, 0], np.int64), "format"),
    (6, np.array([-1, 0, 7, 0], np.int32), "parent index out of range"),
    (6, np.array([-1, 0, 2, 0], np.int32), "child before its parent"),
    (7, np.array([0, 1, 3, 3], np.int32), "not a permutation"),
    (7, np.array([0, 2, 1, 3], np.int32), "child before its parent"),
    (7, np.array([0, 1, 3, 9], np.int32), "not a permutation"),
    (10, -1, "frame range"),
    (11, 4, "frame range"),
])
@pytest.mark.compiled_only
def test_world_kernel_refuses_bad_buffers(i, value, msg):
    a = _world_args()
    a[i] = value
    with pytest.raises(ValueError, match=msg):
        _world.world(*a)


@pytest.mark.compiled_only
def test_world_kernel_refuses_read_only_output():
    a = _world_args()
    a[0].setflags(write=False)
    with pytest.raises(ValueError, match="writable"):
        _world.world(*a)


def _skin_args(f=3, n=4, j=2):
    return [np.empty((f, j, 4, 4)), np.empty((f, j, 12), np.float32),
            np.tile(np.eye(4), (f, n, 1, 1)), np.array([3, 1], np.int32),
            np.tile(np.eye(4), (j, 1, 1)), f, n, j, 0, f]


@pytest.mark.parametrize("i,value,msg", [
    (0, np.empty((3, 2, 4, 4), np.float32), "format"),
    (1, np.empty((3, 2, 12)), "format"),
    (1, np.empty((3, 2, 16), np.float32), "bytes"),
    (2, np.tile(np.eye(4), (3, 3, 1, 1)), "bytes"),
    (3, np.array([3, 4], np.int32), "not a node index"),
    (3, np.array([-1, 0], np.int32), "not a node index"),
    (4, np.tile(np.eye(4), (3, 1, 1)), "bytes"),
    (8, -1, "frame range"),
    (9, 4, "frame range"),
])
@pytest.mark.compiled_only
def test_skin_kernel_refuses_bad_buffers(i, value, msg):
    a = _skin_args()
    assert _world.skin(*a) == -1
    a[i] = value
    with pytest.raises(ValueError, match=msg):
        _world.skin(*a)
