"""The CUBICSPLINE key selection (keys.refine_cubic, C) against its numpy
oracle (oracles.refine.refine_cubic), and the fitted curves themselves checked
densely against the source's own LINEAR interpolation."""

import numpy as np
import pytest

from animbake.anim.interp import evaluate
from animbake.baking import _refine, tracks
from animbake.baking.keys import Tracks, refine, refine_cubic, rotation_angle
from animbake.oracles import refine as oracle

# every test on the compiled kernels and on their numpy oracles (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernels")


def _smooth_tracks(rng, lens, rotation, tols, c=3, repeats=False):
    """Smooth motion (a few sines) plus a little noise, sampled at uneven times."""
    times, values = [], []
    for n in lens:
        t = np.cumsum(rng.uniform(0.02, 0.05, n))
        if repeats and n > 3:
            dup = np.flatnonzero(rng.random(n) < 0.1)
            dup = dup[dup > 0]
            t[dup] = t[dup - 1]
        ph = rng.uniform(0, 6, 3)
        f = rng.uniform(0.3, 2.0, 3)
        curve = 0.6 * np.sin(f[None] * t[:, None] + ph[None]) + rng.normal(0, 1e-3, (n, 3))
        if rotation:
            th = np.linalg.norm(curve, axis=1, keepdims=True)
            ax = curve / np.maximum(th, 1e-300)
            v = np.concatenate([ax * np.sin(th / 2), np.cos(th / 2)], 1)
            for i in range(1, n):  # one hemisphere, as reduce hands them over
                if v[i] @ v[i - 1] < 0:
                    v[i] = -v[i]
        else:
            v = np.concatenate([curve, curve[:, :1] ** 2], 1)[:, :c]
        times.append(t)
        values.append(v)
    return Tracks.build(times, values, tols, rotation)


def _same(tr, keep=None):
    k0, o0, i0 = oracle.refine_cubic(tr, keep)
    k1, o1, i1 = refine_cubic(tr, keep)
    diff = np.flatnonzero(k0 != k1)
    assert diff.size == 0, f"keys differ at samples {diff[:10]} ({k0.sum()} vs {k1.sum()})"
    np.testing.assert_allclose(o1[k1], o0[k0], rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(i1[k1], i0[k0], rtol=1e-9, atol=1e-9)
    return k1, o1, i1


LENS = [1, 2, 3, 600, 47, 5]


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("tol", [1e-6, 1e-3, 0.02, 0.3, 100.0])
@pytest.mark.parametrize("rotation", [True, False])
def test_compiled_matches_oracle(seed, tol, rotation):
    rng = np.random.default_rng(seed)
    tr = _smooth_tracks(rng, LENS, rotation, [tol * (1 + k) for k in range(len(LENS))])
    _same(tr)


@pytest.mark.parametrize("rotation", [True, False])
def test_given_keep_and_repeated_times(rotation):
    rng = np.random.default_rng(3)
    tr = _smooth_tracks(rng, [400, 3, 900], rotation, [0.01, 0.01, 0.003], repeats=True)
    assert (np.diff(tr.times) == 0).sum() > 50
    keep = rng.random(tr.times.size) < 0.01
    k, _, _ = _same(tr, keep)
    assert k[keep].all(), "a given key was dropped"


def _cubic_channel(tr, keep, out_t, in_t, m, c):
    """(times (K,), glTF CUBICSPLINE values (K, 3, c)) of track m, as reduce stores them."""
    a, b = tr.starts[m], tr.ends[m] + 1
    idx = np.flatnonzero(keep[a:b]) + a
    vals = np.zeros((idx.size, 3, c))
    vals[:, 1] = tr.values[idx, :c]
    vals[:-1, 2] = out_t[idx[:-1], :c]
    vals[1:, 0] = in_t[idx[:-1], :c]
    return tr.times[idx], vals


@pytest.mark.parametrize("rotation", [True, False])
@pytest.mark.parametrize("tol", [1e-4, 2e-3, 0.05])
def test_fit_within_tolerance_densely(rotation, tol):
    """Every track's curve, evaluated as a glTF reader does (rotations
    normalised, glTF 2.0 Appendix C), at 64 points between every two samples,
    is within its track's tolerance of the source's LINEAR interpolation."""
    rng = np.random.default_rng(21)
    lens = [300, 2, 3, 1000]
    tols = [tol, tol, tol, 2 * tol]
    tr = _smooth_tracks(rng, lens, rotation, tols, c=3)
    keep, out_t, in_t = refine(tr, cubic=True)
    path = "rotation" if rotation else "translation"
    c = tr.values.shape[1]
    for m in range(len(lens)):
        a, b = tr.starts[m], tr.ends[m] + 1
        ts, vs = tr.times[a:b], tr.values[a:b]
        if ts.size < 2:
            continue
        u = np.linspace(0, 1, 65)[:-1]
        dense = np.append((ts[:-1, None] + np.diff(ts)[:, None] * u[None]).reshape(-1), ts[-1])
        src = evaluate("LINEAR", path, ts, vs, dense)
        kt, kv = _cubic_channel(tr, keep, out_t, in_t, m, c)
        got = evaluate("CUBICSPLINE", path, kt, kv, dense)
        if rotation:
            np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-12)
            e = rotation_angle(got, src)
        else:
            e = np.linalg.norm(got - src, axis=1)
        # the fit holds T at the samples and midpoints; in between it may bulge by a hair
        assert e.max() <= tols[m] * 1.02, f"track {m}: dense error {e.max():.4g} > T {tols[m]}"
        assert e[::64].max() <= tols[m], f"track {m}: sample error {e[::64].max():.4g}"


@pytest.mark.parametrize("rotation", [True, False])
def test_smaller_than_linear_on_smooth_motion(rotation):
    rng = np.random.default_rng(8)
    tr = _smooth_tracks(rng, [900, 900], rotation, [2e-3, 2e-3])
    lin = refine(tr)[0].sum()
    cub = refine(tr, cubic=True)[0].sum()
    c = tr.values.shape[1]
    lin_bytes, cub_bytes = lin * (4 + 4 * c), cub * (4 + 12 * c)
    assert cub_bytes < 0.6 * lin_bytes, f"cubic {cub} keys {cub_bytes} B vs linear {lin} keys " \
                                         f"{lin_bytes} B"


@pytest.mark.compiled_only
def test_bad_buffers_raise_value_error():
    n, c = 10, 4
    keep = np.zeros(n, bool)
    o, i = np.zeros((n, c)), np.zeros((n, c))
    K = tracks.CUBIC_POINTS
    tt, vv = np.arange(K * (n - 1) + 1, dtype=float), np.zeros((K * (n - 1) + 1, c))
    base = [keep, o, i, tt, vv, np.full(1, 0.1), np.array([0], np.int64),
            np.array([n - 1], np.int64), c, 1, K, 4, tracks.RIDGE, 1.5, n, 1, 0, 1]
    assert _refine.cubic(*base) is None and keep[0] and keep[-1]
    for k, bad, msg in [(3, np.zeros(5), "dense times"), (4, np.zeros((5, c)), "dense values"),
                        (1, np.zeros((2, c)), "out_t"), (8, 3, "columns"),
                        (7, np.array([n], np.int64), "outside"), (17, 2, "track range"),
                        (10, 0, "points per interval")]:
        args = list(base)
        args[0] = np.zeros(n, bool)
        args[k] = bad
        with pytest.raises(ValueError, match=msg):
            _refine.cubic(*args)
