"""The decoded-error check of ``bake -o --compress meshopt``: its fast
distance gives the float64 figure exactly."""

import numpy as np
import pytest


from animbake.baking.compress import _max_distance
from helpers import SAMPLES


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


def _reference_error(source, out, remap, clips=None):
    """Every vertex of every drawn primitive, at the check's times, the output's
    deformed positions gathered through the remap (the straightforward way)."""
    from animbake.baking.compress import CHECK_FPS
    from animbake.evaluate import Evaluation, frame_times
    from animbake.skin.deformer import deform
    worst = 0.0
    for src, dec in zip(source.clips, out.clips):
        if clips is not None and src.index not in clips:
            continue
        parts = [frame_times(src.start, src.end, CHECK_FPS)]
        parts += [c.times for c in src.channels] + [c.times for c in dec.channels]
        t = np.unique(np.concatenate(parts))
        t = t[(t >= src.start) & (t <= src.end)]
        es, eo = Evaluation.from_clip(source, src, t), Evaluation.from_clip(out, dec, t)
        for a, b in zip(source.instances(), out.instances()):
            for p, (x, y) in enumerate(zip(deform(es, a, False), deform(eo, b, False))):
                mp = remap.get((a.mesh, p))
                yy = y.positions if mp is None else y.positions[:, np.asarray(mp)]
                worst = max(worst, _float64_max(x.positions, yy, None))
    return worst


@pytest.mark.parametrize("sample", ["Fox.glb", "CesiumMan.glb"])
def test_decoded_error_is_the_straightforward_figure(sample, tmp_path):
    from animbake.baking.compress import LADDER, decoded_error
    from animbake.io import load
    from animbake.io.meshopt_write import MeshoptOptions
    from animbake.io.writer import write_model
    source = load(str(SAMPLES / sample))
    opts = MeshoptOptions(*LADDER[0])
    out_path = str(tmp_path / "o.glb")
    rep = write_model(source, out_path, {}, [], renormalize_weights=False, quantized={},
                      compress=opts)
    assert rep.vertex_remap, f"{sample}: the writer welded or reordered nothing"
    out = load(out_path)
    idx = [c.index for c in source.clips]
    got = decoded_error(source, out, idx, idx, rep.vertex_remap)
    want = _reference_error(source, out, rep.vertex_remap)
    assert want > 0, f"{sample}: the quantised output has no error at all"
    assert got == want, f"{sample}: {got!r} != straightforward {want!r}"
    # clip by clip: CesiumMan's animations each move one joint, so most
    # vertices hold still in each (measured at the first time only)
    for i in idx:
        one = _reference_error(source, out, rep.vertex_remap, [i])
        got = decoded_error(source, out, [i], [i], rep.vertex_remap)
        assert got == one, f"{sample} animation {i}: {got!r} != straightforward {one!r}"


def test_rungs_sharing_a_memo_write_the_same_bytes(tmp_path):
    """The encodings kept between rungs change nothing in any file written."""
    from animbake.baking.compress import LADDER
    from animbake.io import load
    from animbake.io.meshopt_write import MeshoptOptions
    from animbake.io.writer import write_model
    source = load(str(SAMPLES / "CesiumMan.glb"))
    memo: dict = {}
    for k, rung in enumerate(LADDER):
        files = []
        for m in (memo, None):
            path = tmp_path / f"{k}-{m is None}.glb"
            write_model(source, str(path), {}, [], renormalize_weights=False, quantized={},
                        compress=MeshoptOptions(*rung, memo=m))
            files.append(path.read_bytes())
        assert files[0] == files[1], f"rung {k}: the memo changed the file"
    assert len(memo) > 5, "nothing was kept between rungs"


def test_a_vertex_that_holds_still_is_still_measured(tmp_path):
    """CesiumMan's animations each move one joint: in most, a given vertex
    holds still, and the check measures it at the first time only. Move one
    decoded vertex away; every animation must see it."""
    import dataclasses

    from animbake.baking.compress import LADDER, decoded_error
    from animbake.io import load
    from animbake.io.meshopt_write import MeshoptOptions
    from animbake.io.writer import write_model
    source = load(str(SAMPLES / "CesiumMan.glb"))
    out_path = str(tmp_path / "o.glb")
    rep = write_model(source, out_path, {}, [], renormalize_weights=False, quantized={},
                      compress=MeshoptOptions(*LADDER[0]))
    out = load(out_path)
    mesh, prim = out.meshes[0], out.meshes[0].primitives[0]
    pos = prim.positions.copy()
    pos[np.asarray(rep.vertex_remap[(0, 0)])[0], 0] += 0.5
    mesh.primitives[0] = dataclasses.replace(prim, positions=pos)
    for c in source.clips:
        got = decoded_error(source, out, [c.index], [c.index], rep.vertex_remap)
        want = _reference_error(source, out, rep.vertex_remap, [c.index])
        assert want > 0.1, f"animation {c.index}: the moved vertex is not seen ({want!r})"
        assert got == want, f"animation {c.index}: {got!r} != straightforward {want!r}"
