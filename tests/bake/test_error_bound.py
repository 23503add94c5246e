"""The fast final check: per-joint error bounds (skin/error_bound.py) let the
error kernel skip vertices that cannot reach a threshold. Compared with the
exhaustive measurement: the bound holds on every vertex, the bounded max is
exact wherever it reaches the threshold, and the search's check that stops
early never accepts an attempt the exhaustive check rejects (nor the reverse)."""

import numpy as np
import pytest

from animbake.baking.candidates import candidates
from animbake.baking.measure import Measure
from animbake.baking.reduce_options import ReduceOptions
from animbake.baking.search import KeySearch
from animbake.evaluate import frame_times
from animbake.io import load
from animbake.oracles.lbs import _blend_apply
from animbake.skin import compiled
from animbake.skin.error_bound import joint_bounds, joint_spheres
from animbake.skin.weights import primitive_weights
from gltfbuild import synthetic_rig
from helpers import SAMPLE_FILES, SAMPLES
from test_measure import _shifted, clip_and_shifted

# every test on the compiled kernels and on their numpy oracles (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernels")

IDS = lambda p: p.split("samples/")[-1]  # noqa: E731


def _rigs(tmp_path):
    return [synthetic_rig(str(tmp_path / "a.glb"), vertices=3000, joints=24, keys=31,
                          duration=2.0, seed=4),
            synthetic_rig(str(tmp_path / "b.glb"), vertices=2000, joints=16, influences=6,
                          keys=25, duration=1.5, seed=9, branching=1)]


def _static_prims(meas):
    return [p for p in meas.prims if p.deltas is None]


@pytest.mark.parametrize("path", SAMPLE_FILES + ["rig0", "rig1"], ids=IDS)
def test_bound_holds_and_bounded_max_is_exact(path, tmp_path):
    if path.startswith("rig"):
        path = _rigs(tmp_path)[int(path[-1])]
    m, clip, other, times = clip_and_shifted(path, 0.03)
    meas = Measure(m, "vertices", subset=False)
    fa, fb = meas.frames(clip, times), meas.frames(other, times)
    prims = _static_prims(meas)
    if not prims:
        pytest.skip("no static-position primitive")
    for p in prims:
        sph = joint_spheres(p.positions, p.joints, p.weights, p.nodes.size)
        bound = joint_bounds(fa.world, fb.world, p.nodes, p.inverse_bind, sph)
        # every vertex's error (float64 skinning of both sides) is within its bound
        ia = (fa.world[:, p.nodes] @ p.inverse_bind)[:, :, :3]
        ib = (fb.world[:, p.nodes] @ p.inverse_bind)[:, :, :3]
        w = p.weights.astype(np.float64)
        e = np.linalg.norm(_blend_apply(ia, p.joints, w, p.positions)
                           - _blend_apply(ib, p.joints, w, p.positions), axis=2)
        beta = np.einsum("vk,fvk->fv", np.abs(w), bound[:, p.joints])
        assert (e <= beta).all(), f"bound under the error by {(e - beta).max():.3g}"
        full = compiled.vertex_error(p.positions, None, p.joints, p.weights, fa.world,
                                     fb.world, p.nodes, p.inverse_bind)
        if not full.max():
            continue
        for q in (0.0, 0.5, 0.9, 0.99, 1.0):
            floor = float(np.quantile(full, q))
            got = compiled.vertex_error(p.positions, None, p.joints, p.weights, fa.world,
                                        fb.world, p.nodes, p.inverse_bind, bound=bound,
                                        floor=floor)
            assert (got <= full).all(), f"floor {floor:.3g}: bounded max over the full one"
            hit = full >= floor
            np.testing.assert_array_equal(got[hit], full[hit], err_msg=f"floor {floor:.3g}: "
                                          "the bounded max must be exact where it reaches floor")


def test_bound_refuses_a_histogram():
    a = np.zeros((2, 1, 4, 4)) + np.eye(4)
    with pytest.raises(ValueError, match="bound"):
        compiled.vertex_error(np.zeros((3, 3)), None, np.zeros((3, 1)), np.ones((3, 1)), a, a,
                              np.zeros(1), np.eye(4)[None], np.zeros(8, np.int64), 1.0,
                              bound=np.zeros((2, 1)), floor=1.0)


def _search(path, tol_pct=0.2):
    m = load(path)
    clip = m.clips[0]
    lo = np.min([p.positions.min(0) for me in m.meshes for p in me.primitives], 0)
    hi = np.max([p.positions.max(0) for me in m.meshes for p in me.primitives], 0)
    opts = ReduceOptions(tolerance=tol_pct / 100 * float(np.linalg.norm(hi - lo)))
    cands, ctimes = candidates(clip, m.rig, None)
    ks = KeySearch(m, clip, cands, ctimes, opts)
    ks.measure_floor()
    return ks


@pytest.mark.parametrize("which", ["rig0", "rig1", "CesiumMan.glb", "Fox.glb"])
def test_early_check_agrees_with_the_exhaustive_check(which, tmp_path):
    path = _rigs(tmp_path)[int(which[-1])] if which.startswith("rig") else str(SAMPLES / which)
    ks = _search(path)
    T = ks.target
    rng = np.random.default_rng(1)
    n = len(ks.cands)
    scales = [0.01, 0.1, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0] + [np.exp(rng.normal(0.5, 1.0, n))
                                                 for _ in range(3)]
    seen = set()
    for s in scales:
        a, _, frames = ks.attempt(s, False)
        full = ks.check(a, frames)
        fast = ks.check(a, frames, stop_above=T)
        seen.add(full.max_error <= T)
        assert (fast.max_error <= T) == (full.max_error <= T), \
            f"scale {np.mean(s):.3g}: early check {fast.max_error:.6g}, exhaustive " \
            f"{full.max_error:.6g}, T {T:.6g}"
        np.testing.assert_array_equal(fast.times, full.times)
        if full.max_error <= T:  # accepted: the very same measurement
            np.testing.assert_array_equal(fast.per_t, full.per_t)
            np.testing.assert_array_equal(fast.hist, full.hist)
        else:  # rejected: exact wherever over T (what the retry shrinks by)
            assert fast.max_error == full.max_error, (fast.max_error, full.max_error)
            over = full.per_t > T
            np.testing.assert_array_equal(fast.per_t[over], full.per_t[over])
            assert (fast.per_t <= full.per_t).all()
    assert seen == {True, False}, f"the scales must give both outcomes: {seen}"


@pytest.mark.parametrize("name", ["Fox.glb", "CesiumMan.glb"])
def test_duplicate_vertices_are_measured_once_and_counted_in_full(name):
    """Vertices of equal position, joints and weights (UV seams) are measured once,
    and counted as many times as they occur: the same per-time max and histogram
    as every vertex of the primitive through the kernel."""
    m = load(str(SAMPLES / name))
    clip = m.clips[0]
    times = frame_times(clip.start, clip.end, 15)
    other = _shifted(clip, 0.03 * max(clip.end - clip.start, 1.0))
    meas = Measure(m, "vertices", subset=False)
    fa, fb = meas.frames(clip, times), meas.frames(other, times)
    inst = next(i for i in m.instances() if i.skin is not None)
    prim = m.meshes[inst.mesh].primitives[0]
    p = next(q for q in meas.prims if q.node == inst.node)
    assert p.counts is not None and p.positions.shape[0] < prim.vertex_count, \
        "the sample has repeated vertices"
    assert int(p.counts.sum()) == prim.vertex_count
    skin = m.skins[inst.skin]
    scale = 512 / 0.05
    want_h, got_h = np.zeros(512, np.int64), np.zeros(512, np.int64)
    want = compiled.vertex_error(prim.positions.astype(np.float64), None, prim.joints,
                                 primitive_weights(prim), fa.world, fb.world,
                                 np.asarray(skin.joints), skin.inverse_bind, want_h, scale)
    got = compiled.vertex_error(p.positions, None, p.joints, p.weights, fa.world, fb.world,
                                p.nodes, p.inverse_bind, got_h, scale, counts=p.counts)
    np.testing.assert_array_equal(got, want, err_msg="per-time max")
    np.testing.assert_array_equal(got_h, want_h, err_msg="histogram")
