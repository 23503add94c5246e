"""The decoded-error check of ``bake -o --compress meshopt``: its fast
distance gives the float64 figure exactly."""

import numpy as np

from animbake.baking.compress import _max_distance


def _float64_max(x, y, mp):
    if mp is not None:
        y = y[:, mp]
    d = x.astype(np.float64) - y
    return float(np.sqrt((d * d).sum(-1).max()))


def test_max_distance_is_the_float64_figure():
    rng = np.random.default_rng(3)
    for trial in range(20):
        f, v = int(rng.integers(1, 40)), int(rng.integers(1, 500))
        scale = 10.0 ** rng.integers(-2, 4)
        x = (rng.standard_normal((f, v, 3)) * scale).astype(np.float32)
        y = (x + rng.standard_normal((f, v, 3)) * scale * 1e-4).astype(np.float32)
        mp = None
        if trial % 2:  # the output merged and reordered vertices: y holds fewer
            keep = rng.permutation(v)[:max(1, v // 2)]
            mp = keep[rng.integers(0, keep.size, v)]
            mp[keep] = keep
            y = y[:, np.sort(np.unique(mp))]
            mp = np.searchsorted(np.sort(np.unique(mp)), mp)
        want = _float64_max(x, y, mp)
        got = _max_distance(x, y, mp)
        assert got == want, f"trial {trial}: {got!r} != float64 {want!r}"


def test_max_distance_of_equal_positions_is_zero_and_inf_stays_inf():
    x = np.ones((3, 4, 3), np.float32)
    assert _max_distance(x, x.copy(), None) == 0.0
    y = x.copy()
    y[1, 2, 0] = np.inf
    assert _max_distance(x, y, np.array([3, 2, 1, 0])) == float("inf")
