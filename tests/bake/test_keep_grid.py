"""bake -o --fps N: the report says when the grid was reduced, and --keep-grid
keeps every grid key (for engines that want one key per frame)."""

import json

import numpy as np

from animbake.baking.resample import clip_grid
from animbake.io import load
from gltfbuild import synthetic_rig
from helpers import assert_clean_error


def _rig_24fps(tmp_path):
    # 49 keys over 2 s: a 24 fps source
    return synthetic_rig(str(tmp_path / "r24.glb"), vertices=300, joints=6, keys=49,
                         duration=2.0, seed=4)


def test_reduced_grid_is_reported(run_cli, tmp_path):
    src = _rig_24fps(tmp_path)
    out = tmp_path / "o.glb"
    code, o, err = run_cli("bake", src, "-o", out, "--fps", "30")
    assert code == 0, err
    assert "keys: the 30 fps grid reduced to the keys that change the result " \
           "(--keep-grid keeps every grid key)" in err, err
    code, o, err = run_cli("bake", src, "-o", out, "--fps", "30", "--json")
    rep = json.loads(o)["gltf"]
    assert rep["grid"] == "reduced", rep["grid"]
    grid = clip_grid(load(src).clips[0], 30).size
    assert grid == 61
    # tolerance 0 on a LINEAR source: the source's own 49 keys, not the grid's 61
    for ch in load(str(out)).clips[0].channels:
        assert ch.times.size == 49, f"node {ch.node} {ch.path}: {ch.times.size} keys"


def test_keep_grid_keeps_every_grid_key(run_cli, tmp_path):
    src = _rig_24fps(tmp_path)
    out = tmp_path / "g.glb"
    code, o, err = run_cli("bake", src, "-o", out, "--fps", "30", "--keep-grid", "--json")
    assert code == 0, err
    rep = json.loads(o)["gltf"]
    assert rep["grid"] == "kept", rep["grid"]
    m, s = load(str(out)), load(src)
    grid = clip_grid(s.clips[0], 30)
    assert len(m.clips[0].channels) == len(s.clips[0].channels)
    for ch in m.clips[0].channels:
        assert ch.times.size == grid.size, f"node {ch.node} {ch.path}: {ch.times.size} keys"
        np.testing.assert_allclose(ch.times, grid.astype(np.float32), rtol=0, atol=0)
    assert sum(rep["keys_after"].values()) == grid.size * len(s.clips[0].channels)
    code, o, err = run_cli("bake", src, "-o", out, "--fps", "30", "--keep-grid")
    assert "keys: every 30 fps grid key kept (--keep-grid)" in err, err


def test_keep_grid_usage_errors(run_cli, tmp_path):
    src = _rig_24fps(tmp_path)
    for args, msg in ((["-o", tmp_path / "a.glb", "--keep-grid"], "--keep-grid needs --fps N"),
                      (["-o", tmp_path / "a.glb", "--fps", "30", "--keep-grid", "--tolerance",
                        "0.1%"], "it takes no --tolerance"),
                      (["--vertices", tmp_path / "v.npz", "--keep-grid"],
                       "--keep-grid applies to -o")):
        code, o, err = run_cli("bake", src, *args)
        assert_clean_error(code, o, err, msg, exit_code=2)
        assert not (tmp_path / "a.glb").exists()
