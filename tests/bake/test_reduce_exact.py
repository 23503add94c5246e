"""bake -o --tolerance 0 drops the exactly redundant keys (the inner keys of a
run of one value that interpolates bit for bit: 0 or powers of two, as the
0/1 runs gltf-transform resample drops) and nothing else: the written file
evaluates bit for bit as the source, densely, on every vertex."""

import numpy as np

from animbake.baking.attempt import exact_keys
from animbake.evaluate import Evaluation
from animbake.io import load
from animbake.skin.deformer import deform
from gltfbuild import Builder, triangle_mesh
from test_reduce import _bake

#: weights of two morph targets at 15 keys: a run of zeros (keys 0-3), a ramp,
#: a run of (0.5, 1) (keys 6-9), a run of 0.3 (keys 10-12: it may round a last
#: bit differently between other keys, so it stays), ones at the end
WEIGHTS = np.array([[0, 0], [0, 0], [0, 0], [0, 0], [0.25, 0.5], [0.6, 0.125],
                    [0.5, 1], [0.5, 1], [0.5, 1], [0.5, 1], [0.3, 0.3], [0.3, 0.3],
                    [0.3, 0.3], [1, 1], [1, 1]])
#: keys 1, 2 (zeros) and 7, 8 ((0.5, 1)) are exactly redundant
WEIGHT_KEYS = [0, 3, 4, 5, 6, 9, 10, 11, 12, 13, 14]


def _morph_rig(path):
    """A morphed triangle (two targets) on a node that also rotates: its
    rotation holds the identity for keys 1-4 (redundant: 2, 3), then 0.7 rad
    for keys 5-8 (kept); its weights are :data:`WEIGHTS`; the key times are uneven."""
    b = Builder()
    tri = [[0, 0, 0], [1, 0, 0], [0, 1, 0]]
    m = triangle_mesh(b, tri)
    b.doc["meshes"][m]["primitives"][0]["targets"] = [
        {"POSITION": b.accessor(np.array([[0.5, 0, 0], [0, 0.25, 0], [0, 0, 1]], np.float32),
                                minmax=True)},
        {"POSITION": b.accessor(np.array([[0, 0, 0.75], [0.5, 0.5, 0], [-1, 0, 0]], np.float32),
                                minmax=True)}]
    b.doc["meshes"][m]["weights"] = [0.0, 0.0]
    b.doc["nodes"] = [{"mesh": m}]
    b.doc["scenes"] = [{"nodes": [0]}]
    t = np.cumsum([0, 0.1, 0.05, 0.2, 0.1, 0.3, 0.1, 0.15, 0.1, 0.05, 0.2, 0.1, 0.3, 0.05,
                   0.1])
    a = np.array([0.2, 0, 0, 0, 0, 0.7, 0.7, 0.7, 0.7, 1.1])
    q = np.stack([np.sin(a / 2), 0 * a, 0 * a, np.cos(a / 2)], 1)
    b.animation([(0, "weights", t, WEIGHTS.reshape(-1), "LINEAR"),
                 (0, "rotation", t[:10], q, "LINEAR")])
    return b.save(path)


def _vertices(model, times):
    ev = Evaluation.from_clip(model, model.clips[0], times)
    return np.concatenate([d.positions for inst in ev.instances
                           for d in deform(ev, inst, False)], 1)


def test_exact_keys_are_the_run_ends():
    v = np.asarray(WEIGHTS, np.float32).astype(np.float64)
    assert exact_keys(v).tolist() == WEIGHT_KEYS
    # a straight ramp is not a run: every key stays (dropping it is not exact in floats)
    ramp = np.linspace(0, 1, 7)[:, None]
    assert exact_keys(ramp).tolist() == list(range(7))
    # one component differing breaks the run
    v2 = v.copy()
    v2[7, 1] = 0.75
    assert exact_keys(v2).tolist() == [0, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]
    assert exact_keys(v[:2]).tolist() == [0, 1]


def test_tolerance_zero_drops_redundant_keys_bit_exactly(run_cli, tmp_path):
    src = _morph_rig(tmp_path / "morph.gltf")
    out = tmp_path / "o.glb"
    rep = _bake(run_cli, src, out, "--tolerance", "0")["gltf"]
    assert rep["max_error"] == 0.0, rep["max_error"]
    s, d = load(src), load(str(out))
    got = {c.path: c for c in d.clips[0].channels}
    ws = s.clips[0].channels[0]
    np.testing.assert_array_equal(got["weights"].times, ws.times[WEIGHT_KEYS],
                                  err_msg="weights: the run ends are kept, the inner keys go")
    rs = s.clips[0].channels[1]
    np.testing.assert_array_equal(got["rotation"].times, rs.times[[0, 1, 4, 5, 6, 7, 8, 9]],
                                  err_msg="rotation: keys 2 and 3 inside the identity run go")
    assert (d.clips[0].start, d.clips[0].end) == (s.clips[0].start, s.clips[0].end)
    # densely, on every vertex: bit for bit the source's positions
    t = np.unique(np.concatenate([ws.times, np.linspace(s.clips[0].start, s.clips[0].end, 997)]))
    a, b = _vertices(s, t), _vertices(d, t)
    np.testing.assert_array_equal(a, b, err_msg="the output must evaluate as the source")
