"""The reduction's error measurement (bake/measure.py, the _lbs.error kernel)
against distances of the numpy oracle's deformed vertices."""

import numpy as np
import pytest

from animbake.baking.measure import Measure
from animbake.baking.search import percentile99
from animbake.evaluate import Evaluation, active_clip, frame_times
from animbake.io import load
from animbake.model import Clip
from animbake.skin import compiled
from gltfbuild import synthetic_rig
from helpers import SAMPLE_FILES
from animbake.oracles.lbs import deform as deform_oracle

# every test on the compiled kernels and on their numpy oracles (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernels")

IDS = lambda p: p.split("samples/")[-1]  # noqa: E731


def _shifted(clip: Clip, dt: float) -> Clip:
    """The same clip with every key moved dt later (a different motion to compare)."""
    from dataclasses import replace
    return replace(clip, channels=[replace(c, times=c.times + dt) for c in clip.channels])


def clip_and_shifted(path, frac: float):
    """(model, every animation played together, the same shifted by ``frac`` of
    its length, 15 fps times over it); skips a file without animation."""
    m = load(path)
    clip, _ = active_clip(m, "all")
    if clip is None:
        pytest.skip("no animation")
    return (m, clip, _shifted(clip, frac * max(clip.end - clip.start, 1.0)),
            frame_times(clip.start, clip.end, 15))


def _oracle(model, a, b, times):
    """(F, P) distances of every drawn vertex between clips a and b (numpy oracle)."""
    ea, eb = Evaluation.from_clip(model, a, times), Evaluation.from_clip(model, b, times)
    cols = []
    for inst in ea.instances:
        for pa, pb in zip(deform_oracle(ea, inst, False), deform_oracle(eb, inst, False)):
            if pa.positions.shape[1]:
                cols.append(np.linalg.norm(pa.positions.astype(np.float64)
                                           - pb.positions.astype(np.float64), axis=2))
    return np.concatenate(cols, 1) if cols else np.zeros((times.size, 0))


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_vertex_errors_equal_the_oracle_on_every_sample(path):
    m, clip, other, times = clip_and_shifted(path, 0.05)
    want = _oracle(m, clip, other, times)
    meas = Measure(m, "vertices", subset=False)
    hist = np.zeros(256, np.int64)
    got = meas.errors(meas.frames(clip, times), meas.frames(other, times), hist, 1.0)
    scale = float(np.abs(want).max()) or 1.0
    # the oracle's float32 vertices round at 1e-7 of the coordinates
    coord = max(1.0, float(np.abs(m.rig.matrix[:, :3, 3]).max()))
    off = np.abs(got - want.max(1))
    assert off.max() <= 1e-5 * max(scale, coord), \
        f"per-time max error off the oracle by {off.max():.3g} (errors up to {scale:.3g})"
    probes = meas.probe_nodes.size * 4
    assert hist.sum() == times.size * (want.shape[1] + probes), "every point counted once"


def test_kernel_histogram_and_threads(tmp_path):
    """The kernel on a synthetic rig: per-frame max and histogram equal numpy's,
    for one thread and for frame ranges on the pool."""
    rng = np.random.default_rng(3)
    f, v, j, k = 37, 500, 9, 3
    pa = rng.normal(size=(v, 3))
    joints = rng.integers(0, j, (v, k)).astype(np.int32)
    w = rng.random((v, k)).astype(np.float32)
    w /= w.sum(1, keepdims=True)
    a = rng.normal(size=(f, j, 4, 4))
    b = a + 1e-2 * rng.normal(size=(f, j, 4, 4))
    pb = pa + 1e-3 * rng.normal(size=(f, v, 3))  # per-frame positions (morphed) on side b

    def blend(rows, pos):
        m = np.einsum("vk,fvkij->fvij", w.astype(np.float64), rows[:, joints])[:, :, :3]
        p = np.broadcast_to(pos, (f, v, 3))
        return np.einsum("fvij,fvj->fvi", m[..., :3], p) + m[..., 3]

    for side_b, tol in ((None, 1e-6), (pb, 1e-12)):
        want = np.linalg.norm(blend(a, pa) - blend(b, pa if side_b is None else side_b), axis=2)
        scale = 64 / want.max()
        want_hist = np.bincount(np.minimum(want * scale, 63).astype(int).ravel(), minlength=64)
        hist = np.zeros(64, np.int64)
        eye = np.broadcast_to(np.eye(4), (j, 4, 4))
        got = compiled.vertex_error(pa, side_b, joints, w, a, b, np.arange(j), eye, hist, scale)
        rel = np.abs(got - want.max(1)).max() / want.max()
        assert rel <= tol, f"per-frame max off by {rel:.2e} of the largest error (pb={side_b is not None})"
        # bins can differ only for errors within rounding of a bin edge
        assert hist.sum() == f * v and np.abs(hist - want_hist).sum() <= 4, \
            f"histogram differs: {np.abs(hist - want_hist).sum()} counts"


def test_kernel_refuses_bad_buffers():
    a = np.zeros((2, 3, 4, 4))
    eye = np.broadcast_to(np.eye(4), (3, 4, 4))
    with pytest.raises(ValueError, match="joint index"):
        compiled.vertex_error(np.zeros((4, 3)), None, np.full((4, 1), 3), np.ones((4, 1)), a, a,
                              np.arange(3), eye)
    with pytest.raises(ValueError, match="node index"):
        compiled.vertex_error(np.zeros((4, 3)), None, np.zeros((4, 1)), np.ones((4, 1)), a, a,
                              np.array([0, 1, 3]), eye)
    from animbake.skin import _lbs
    with pytest.raises(ValueError, match="pa has"):
        _lbs.error(np.zeros(2), None, 0.0, np.zeros(3), 0, None, 0, np.zeros(4, np.int32),
                   np.ones(4, np.float32), 1, a, a, np.arange(3, dtype=np.int32),
                   np.ascontiguousarray(eye), 4, 3, 3, 2, 0, 2)


def test_nan_error_is_the_max():
    a = np.zeros((1, 1, 4, 4))
    b = np.full((1, 1, 4, 4), np.nan)
    hist = np.zeros(8, np.int64)
    got = compiled.vertex_error(np.zeros((2, 3)), None, np.zeros((2, 1)), np.ones((2, 1)), a, b,
                                np.zeros(1), np.eye(4)[None], hist, 1.0)
    assert got[0] == np.inf and hist[-1] == 2, (got, hist)


@pytest.mark.compiled_only
def test_percentile_from_histogram_is_the_rank_rounded_up():
    rng = np.random.default_rng(1)
    e = rng.random(100001) * 0.9
    nbins, scale = 4096, 4096 / 2.0
    hist = np.bincount(np.minimum(e * scale, nbins - 1).astype(int), minlength=nbins)
    k = int(np.ceil(0.99 * (e.size - 1)))
    exact = float(np.partition(e, k)[k])
    got = percentile99(hist, scale, float(e.max()))
    assert exact <= got <= exact + 1 / scale, (exact, got)
    assert percentile99(np.zeros(8, np.int64), 1.0, 0.0) == 0.0


def test_subset_and_full_share_frames(tmp_path):
    """The source's Frames (no vertices in them) serve the subset and the final check."""
    m = load(synthetic_rig(str(tmp_path / "r.glb"), vertices=800, joints=12, keys=9,
                           duration=1.0, seed=2))
    clip = m.clips[0]
    t = frame_times(0, 1, 20)
    sub, full = Measure(m, "vertices"), Measure(m, "vertices", subset=False)
    fa, fb = sub.frames(clip, t), full.frames(clip, t)
    assert np.array_equal(fa.world, fb.world) and fa.weights.keys() == fb.weights.keys()
    other = _shifted(clip, 0.1)
    e_sub = sub.errors(fa, sub.frames(other, t))
    e_full = full.errors(fa, full.frames(other, t))
    assert (e_sub <= e_full + 1e-12).all(), "the subset's vertices are among all vertices"
