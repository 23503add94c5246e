"""bake -o spends its error budget and holds it: the per-track search never
exceeds T (measured densely on the written file), tracks with slack take more
than one common scale allows, and clips played together (--animation all) hold
the bound on their merged timeline."""

import json

import numpy as np
import pytest

from animbake.anim.select import merge_clips
from animbake.baking import search
from animbake.evaluate import Evaluation
from animbake.io import load
from animbake.skin.deformer import deform
from gltfbuild import synthetic_rig
from helpers import SAMPLES
from test_reduce import _bake, dense_vertex_error


def _split_rig(path, joints=12, vertices=600, keys=49, seed=0):
    """A skinned chain (CesiumMan-like) whose every joint has its own one-node
    animation: the synthetic rig's one animation split into ``joints`` animations."""
    synthetic_rig(str(path), vertices=vertices, joints=joints, keys=keys, duration=2.0,
                  seed=seed, branching=1)
    doc = json.loads(path.read_text())
    anim = doc["animations"][0]
    doc["animations"] = [
        {"name": f"joint{k}", "samplers": [anim["samplers"][ch["sampler"]]],
         "channels": [{"sampler": 0, "target": ch["target"]}]}
        for k, ch in enumerate(anim["channels"])]
    path.write_text(json.dumps(doc))
    return str(path)


def merged_dense_error(src_path, out_path) -> float:
    """Max distance of every vertex between source and output with every
    animation playing together (merged timeline), at every source key, every
    output key, the output-key midpoints and a 60 fps grid."""
    src, dst = load(str(src_path)), load(str(out_path))
    cs, cd = merge_clips(src.clips)[0], merge_clips(dst.clips)[0]
    parts = [c.times for c in cs.channels] + [c.times for c in cd.channels]
    parts += [0.5 * (c.times[1:] + c.times[:-1]) for c in cd.channels]
    parts += [np.arange(cs.start, cs.end, 1 / 60), np.array([cs.start, cs.end])]
    t = np.unique(np.concatenate(parts))
    t = t[(t >= cs.start) & (t <= cs.end)]
    a, b = Evaluation.from_clip(src, cs, t), Evaluation.from_clip(dst, cd, t)
    e = 0.0
    for ia, ib in zip(a.instances, b.instances):
        for da, db in zip(deform(a, ia, normals=False), deform(b, ib, normals=False)):
            if da.positions.size:
                e = max(e, float(np.linalg.norm(
                    da.positions.astype(np.float64) - db.positions, axis=-1).max()))
    return e


@pytest.mark.parametrize("seed", [0, 5])
def test_clips_played_together_hold_the_bound(seed, run_cli, tmp_path):
    src = _split_rig(tmp_path / "split.gltf", seed=seed)
    out = tmp_path / "all.glb"
    code, o, err = run_cli("bake", src, "-o", out, "--animation", "all", "--tolerance", "0.5%",
                           "--json")
    assert code == 0, err
    rep = json.loads(o)["gltf"]
    T = rep["tolerance"]
    assert rep["bound"] == "together", rep["bound"]
    assert len(rep["animations"]) == 12 and len(load(str(out)).clips) == 12
    d = merged_dense_error(src, out)
    assert rep["max_error"] <= T * (1 + 1e-6), f"report {rep['max_error']} > T {T}"
    assert d <= T * 1.001, f"merged timeline: dense error {d} > T {T}"
    # the report's error is the merged timeline's (within 1%)
    assert abs(rep["max_error"] - d) <= 0.01 * max(d, rep["max_error"]) + 1e-9, \
        f"report {rep['max_error']} vs dense {d}"
    # each clip keeps its own span and channel
    for cs, cd in zip(load(src).clips, load(str(out)).clips):
        assert (cs.start, cs.end) == pytest.approx((cd.start, cd.end), abs=1e-6), cs.name
        assert [(c.node, c.path) for c in cd.channels] == [(c.node, c.path) for c in cs.channels]


def test_without_all_the_report_says_the_bound_is_per_animation(run_cli, tmp_path):
    src = _split_rig(tmp_path / "split.gltf", seed=5)
    out = tmp_path / "each.glb"
    code, o, err = run_cli("bake", src, "-o", out, "--tolerance", "0.5%")
    assert code == 0, err
    assert "per animation: each measured alone; --animation all bounds them played together" \
        in err, err
    rep = _bake(run_cli, src, out, "--tolerance", "0.5%")["gltf"]
    assert rep["bound"] == "per animation", rep["bound"]
    # each animation alone is within T (what the bound promises here)
    for a, d in zip(rep["animations"], dense_vertex_error(src, out)):
        assert d <= rep["tolerance"] * 1.001, f"{a['name']}: dense error {d}"


def test_all_with_overriding_clips_is_bounded_per_animation(run_cli, tmp_path):
    """Fox's clips drive the same joints: played together the later ones override,
    so each is held alone, and the report says why."""
    code, o, err = run_cli("bake", SAMPLES / "Fox.glb", "-o", tmp_path / "f.glb", "--animation",
                           "all", "--tolerance", "0.5%")
    assert code == 0, err
    assert "note: the animations drive the same node properties" in err, err


RIGS = [("chain", dict(vertices=500, joints=10, keys=61, duration=3.0, seed=1, branching=1)),
        ("tree", dict(vertices=800, joints=24, keys=97, duration=4.0, seed=2, branching=3)),
        ("bush", dict(vertices=400, joints=16, keys=41, duration=2.0, seed=3, branching=2))]


@pytest.mark.parametrize("tol", ["0.05%", "0.3%", "2%"])
@pytest.mark.parametrize("name,kw", RIGS, ids=[r[0] for r in RIGS])
def test_budget_search_never_exceeds_T(name, kw, tol, run_cli, tmp_path):
    src = synthetic_rig(str(tmp_path / f"{name}.glb"), **kw)
    out = tmp_path / "o.glb"
    rep = _bake(run_cli, src, out, "--tolerance", tol)["gltf"]
    T = rep["tolerance"]
    assert rep["max_error"] <= T * (1 + 1e-6), f"{name} {tol}: report {rep['max_error']} > {T}"
    (d,) = dense_vertex_error(src, out)
    assert d <= T * 1.001, f"{name} {tol}: dense error {d} > T {T}"


@pytest.mark.parametrize("path", [SAMPLES / "Fox.glb", SAMPLES / "CesiumMan.glb"],
                         ids=["Fox", "CesiumMan"])
def test_tracks_with_slack_take_more(path, run_cli, tmp_path, monkeypatch):
    """The per-track search keeps fewer keys than the common scale alone, within T."""
    rep = _bake(run_cli, path, tmp_path / "slack.glb", "--tolerance", "0.1%")["gltf"]
    with_slack = sum(rep["keys_after"].values())
    # the same search with the per-track rounds off, in this process
    from animbake.baking.gltf_bake import BakeOptions, bake_gltf
    monkeypatch.setattr(search, "SLACK_ROUNDS", 0)
    common = bake_gltf(load(str(path)), BakeOptions(tolerance="0.1%"), str(tmp_path / "c.glb"))
    assert with_slack < sum(common.keys_after.values()), \
        f"{with_slack} keys with the per-track search, {sum(common.keys_after.values())} without"
    for a, d in zip(rep["animations"], dense_vertex_error(path, tmp_path / "slack.glb")):
        assert d <= rep["tolerance"] * 1.001, f"{a['name']}: dense error {d}"
