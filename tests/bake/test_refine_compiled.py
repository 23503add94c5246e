"""The compiled LINEAR key selection (bake/_refine.c, keys.refine_linear) against
its numpy oracle (oracles.refine.refine_linear): identical keep masks on random tracks."""

import numpy as np
import pytest

from animbake import defaults
from animbake.baking import _refine, keys
from animbake.baking.keys import Tracks, refine, refine_linear
from animbake.oracles import refine as oracle

# every test on the compiled kernels and on their numpy oracles (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernels")


def _quat_walk(rng, n, step):
    """(n, 4) unit quaternions of a random walk of the rotation vector, ``step`` rad a sample."""
    ang = np.cumsum(rng.normal(0, step, (n, 3)), 0)
    th = np.linalg.norm(ang, axis=1, keepdims=True)
    ax = ang / np.maximum(th, 1e-300)
    return np.concatenate([ax * np.sin(th / 2), np.cos(th / 2)], 1)


def _times(rng, n, repeats=False):
    t = np.cumsum(rng.uniform(0.01, 0.1, n))
    if repeats and n > 2:
        dup = rng.random(n) < 0.2
        dup[0] = False
        for i in np.flatnonzero(dup):
            t[i] = t[i - 1]  # equal times: zero-length spans
    return t


def _tracks(rng, lens, rotation, tols, repeats=False, flips=False, step=0.05, c=3):
    times, values = [], []
    for n in lens:
        times.append(_times(rng, n, repeats))
        if rotation:
            q = _quat_walk(rng, n, step)
            if flips:  # antipodal samples: the same rotation on the other hemisphere
                q[rng.random(n) < 0.3] *= -1
            values.append(q)
        else:
            values.append(np.cumsum(rng.normal(0, step, (n, c)), 0))
    return Tracks.build(times, values, tols, rotation)


def _same(tr, keep=None):
    ref = oracle.refine_linear(tr, keep=keep)
    got = refine_linear(tr, keep)
    diff = np.flatnonzero(ref != got)
    assert diff.size == 0, f"masks differ at samples {diff[:10]} ({ref.sum()} vs {got.sum()} keys)"
    ends = np.unique(np.concatenate([tr.starts, tr.ends]))
    assert ref[ends].all(), "a track end is not a key"
    return ref


TOLS = [1e-9, 1e-4, 3e-3, 0.05, 0.5, 100.0]
LENS = [1, 2, 3, 10000, 57, 400, 5]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("tol", TOLS)
def test_rotation_tracks_match_oracle(seed, tol):
    rng = np.random.default_rng(seed)
    tr = _tracks(rng, LENS, True, [tol * (1 + 0.5 * k) for k in range(len(LENS))])
    keep = _same(tr)
    if tol >= 100.0:  # a tolerance over any angle: only the ends stay
        assert keep.sum() == len(LENS) * 2 - 1, keep.sum()  # the 1-sample track has one key


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("tol", TOLS)
@pytest.mark.parametrize("c", [1, 3, 4])
def test_vector_tracks_match_oracle(seed, tol, c):
    rng = np.random.default_rng(100 + seed)
    tr = _tracks(rng, LENS, False, [tol] * len(LENS), c=c)
    _same(tr)


@pytest.mark.parametrize("rotation", [True, False])
def test_given_keep_mask(rotation):
    rng = np.random.default_rng(7)
    tr = _tracks(rng, [300, 1, 2000, 40], rotation, [0.01, 0.01, 0.02, 0.005])
    keep = rng.random(tr.times.size) < 0.02
    got = _same(tr, keep)
    assert got[keep].all(), "a given key was dropped"


@pytest.mark.parametrize("rotation", [True, False])
@pytest.mark.parametrize("tol", [1e-4, 0.01, 0.2])
def test_repeated_times(rotation, tol):
    rng = np.random.default_rng(11)
    tr = _tracks(rng, [500, 3, 2000], rotation, [tol] * 3, repeats=True)
    assert (np.diff(tr.times) == 0).sum() > 100
    _same(tr)


@pytest.mark.parametrize("rotation", [True, False])
def test_ties_take_the_first_sample(rotation):
    """Duplicated samples (same time, same value) have equal errors: the first becomes the key."""
    rng = np.random.default_rng(13)
    tr = _tracks(rng, [400, 50], rotation, [0.01, 0.01])
    idx = np.sort(np.concatenate([np.arange(tr.times.size),
                                  rng.choice(np.arange(1, 399), 150, replace=False)]))
    idx = idx[idx < 400]
    dup = Tracks.build([tr.times[idx], tr.times[400:]], [tr.values[idx], tr.values[400:]],
                       [0.01, 0.01], rotation)
    keep = _same(dup)
    twins = np.flatnonzero(np.diff(dup.times) == 0)
    assert keep[twins].any(), "no tie was decided"
    assert keep.sum() > 20, keep.sum()


@pytest.mark.parametrize("tol", [1e-7, 1e-5, 1e-3])
def test_near_identical_quaternions_nlerp_branch(tol):
    rng = np.random.default_rng(5)
    # steps of ~1e-4 rad: whole segments have |dot| > SLERP_LINEAR_DOT (normalised lerp)
    tr = _tracks(rng, [3000, 200], True, [tol, tol], step=1e-4)
    q = tr.values
    d = np.abs(np.einsum("ij,ij->i", q[tr.starts], q[tr.ends]))
    assert (d > defaults.SLERP_LINEAR_DOT).any(), d
    _same(tr)


@pytest.mark.parametrize("tol", [1e-3, 0.05])
def test_antipodal_flips(tol):
    rng = np.random.default_rng(9)
    tr = _tracks(rng, [2000, 3, 300], True, [tol] * 3, flips=True)
    _same(tr)


@pytest.mark.compiled_only
def test_threads_split_tracks(monkeypatch):
    """Several track ranges on the thread pool give the one-thread result."""
    rng = np.random.default_rng(3)
    lens = list(rng.integers(1, 800, 40))
    tr = _tracks(rng, lens, True, [0.01] * len(lens))
    one = refine_linear(tr)
    monkeypatch.setattr(keys, "_THREAD_MIN_SAMPLES", 0)
    monkeypatch.setenv("ANIMBAKE_THREADS", "3")
    ranges = keys._track_ranges(tr, 3)
    assert len(ranges) == 3 and ranges[0][0] == 0 and ranges[-1][1] == len(lens), ranges
    assert all(a < b for a, b in ranges) and all(r[1] == s[0] for r, s in zip(ranges, ranges[1:]))
    np.testing.assert_array_equal(refine_linear(tr), one)
    np.testing.assert_array_equal(oracle.refine_linear(tr), one)


def test_refine_dispatch():
    rng = np.random.default_rng(4)
    tr = _tracks(rng, [100, 200], False, [0.05, 0.1])
    k, a, b = refine(tr)
    assert a is None and b is None
    np.testing.assert_array_equal(k, oracle.refine_linear(tr))
    np.testing.assert_array_equal(refine(tr, compiled=False)[0], k)
    # a tolerance that varies along a track: the oracle's per-sample rule
    tr.tol = np.linspace(0.01, 0.2, tr.times.size)
    np.testing.assert_array_equal(refine(tr)[0], oracle.refine_linear(tr))


def _args(n=10, c=4, rotation=1):
    keep = np.zeros(n, bool)
    return [keep, np.arange(n, dtype=np.float64), np.zeros((n, c)), np.full(1, 0.1),
            np.array([0], np.int64), np.array([n - 1], np.int64), c, rotation,
            defaults.SLERP_LINEAR_DOT, defaults.REFINE_TIE_REL, defaults.REFINE_TIE_TOL, n, 1, 0, 1]


@pytest.mark.parametrize("k, bad, msg", [
    (1, np.arange(5, dtype=np.float64), "times"),
    (2, np.zeros((10, 3)), "values"),
    (0, np.zeros(4, bool), "keep"),
    (3, np.zeros(0), "tol"),
    (4, np.zeros(0, np.int64), "starts"),
    (5, np.array([10], np.int64), "outside"),
    (4, np.array([-1], np.int64), "outside"),
    (6, 3, "columns"),
    (14, 2, "track range"),
    (13, -1, "track range"),
])
@pytest.mark.compiled_only
def test_bad_buffers_raise_value_error(k, bad, msg):
    args = _args()
    args[k] = bad
    with pytest.raises(ValueError, match=msg):
        _refine.refine(*args)


@pytest.mark.compiled_only
def test_good_call_and_readonly_keep():
    args = _args()
    args[2][:, 3] = 1.0
    assert _refine.refine(*args) is None
    assert args[0][0] and args[0][-1] and not args[0][1:-1].any()
    ro = np.zeros(10, bool)
    ro.flags.writeable = False
    args[0] = ro
    with pytest.raises((ValueError, TypeError)):
        _refine.refine(*args)


def test_last_bit_ties_of_symmetric_motion(tmp_path):
    """A sine swing has samples whose errors agree to the last bits (the dance
    stand-in's joint 1: samples 561 and 777 at 0.736564290110871 rad); numpy
    and C round them differently, so exact ties alone picked different keys (454
    samples of these tracks, measured); defaults.REFINE_TIE_REL makes them ties."""
    from gltfbuild import synthetic_rig

    from animbake.io import load
    m = load(synthetic_rig(str(tmp_path / "r.glb"), vertices=256, joints=65, keys=433,
                           duration=18.0))
    from animbake.baking.candidates import candidates
    cands = [c for c in candidates(m.clips[0], m.rig, None)[0] if c.src.path == "rotation"]
    tr = Tracks.build([c.times for c in cands], [c.values for c in cands],
                      [5.7e-4] * len(cands), True)
    _same(tr)
