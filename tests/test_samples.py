"""Every bundled sample evaluates to finite vertices that move over its clip."""

import numpy as np
import pytest

from animbake.baking.vertex_cache import VertexCacheOptions, bake_vertex_cache
from animbake.io import load
from helpers import SAMPLE_FILES


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: p.split("samples/")[-1])
def test_sample_moves_and_is_finite(path):
    m = load(path)
    assert m.clips, "every sample is animated"
    arrays = bake_vertex_cache(m, VertexCacheOptions(fps=15, animation="all"))
    t = arrays["times"]
    assert t[0] == 0.0 and t[-1] == max(c.end for c in m.clips)
    prims = {k: v for k, v in arrays.items() if k != "times"}
    assert prims
    moved = 0.0
    for k, v in prims.items():
        assert v.dtype == np.float32 and v.shape[0] == t.size and v.shape[2] == 3, k
        assert np.isfinite(v).all(), k
        diag = np.linalg.norm(v.reshape(-1, 3).max(0) - v.reshape(-1, 3).min(0))
        moved = max(moved, float(np.abs(v - v[:1]).max()) / diag)
    assert moved > 1e-3, f"vertices do not move (max relative motion {moved})"


def test_every_fox_clip_moves():
    m = load([p for p in SAMPLE_FILES if p.endswith("Fox.glb")][0])
    for name in ("Survey", "Walk", "Run"):
        a = bake_vertex_cache(m, VertexCacheOptions(fps=10, animation=name))
        v = a["node1_prim0"]
        assert np.abs(v - v[:1]).max() > 1.0, name
