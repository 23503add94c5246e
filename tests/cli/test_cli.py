"""The CLI through click's CliRunner: exit codes, JSON keys, the vertex cache layout."""

import json
import math

import numpy as np
import pytest

from animbake.io import load
from helpers import SAMPLES
from animbake.skin.deformer import deform

JSON_KEYS = {"file", "asset", "extensions", "scene", "scenes", "nodes", "meshes", "skins",
             "animations", "overrides", "warnings"}


def test_info_json_keys(run_cli):
    code, out, err = run_cli("info", "--json", SAMPLES / "Fox.glb")
    assert code == 0, err
    d = json.loads(out)
    assert set(d) >= JSON_KEYS
    assert [a["name"] for a in d["animations"]] == ["Survey", "Walk", "Run"]
    a = d["animations"][1]
    assert set(a) >= {"index", "name", "duration", "channels", "interpolations", "paths",
                      "skipped"}
    assert a["interpolations"] == ["LINEAR"] and a["duration"] == pytest.approx(0.70833, 1e-4)
    s = d["skins"][0]
    assert s["joints"] == 24 and s["max_influences"] <= 4
    p = d["meshes"][0]["primitives"][0]
    assert p["vertices"] == 1728 and "JOINTS_0" in p["attributes"]


def test_info_table_and_overrides(run_cli):
    code, out, err = run_cli("info", SAMPLES / "MorphStressTest.gltf")
    assert code == 0
    assert "morph targets 8" in out
    assert "Individuals" in out and "later animations win" in out


def test_info_json_stable(run_cli):
    a = run_cli("info", "--json", SAMPLES / "CesiumMan.glb")[1]
    b = run_cli("info", "--json", SAMPLES / "CesiumMan.glb")[1]
    assert a == b


def test_help_and_version(run_cli):
    assert run_cli("--help")[0] == 0
    code, out, _ = run_cli("--version")
    assert code == 0 and "animbake" in out


def test_vertex_cache_layout(run_cli, tmp_path):
    out = tmp_path / "v.npz"
    code, _, err = run_cli("bake", SAMPLES / "CesiumMan.glb", "--fps", "30", "-a", "all",
                           "--vertices", out)
    assert code == 0, err
    z = np.load(out)
    assert sorted(z.files) == ["node1_prim0", "times"]
    t = z["times"]
    assert t.dtype == np.float64 and t.size == 61  # 0 .. 2 s at 30 fps
    np.testing.assert_allclose(t, np.arange(61) / 30, rtol=0, atol=1e-12)
    v = z["node1_prim0"]
    assert v.dtype == np.float32 and v.shape == (61, 3273, 3)


def test_vertex_cache_grid_clamps_last_frame(run_cli, tmp_path):
    """Fox 'Walk' lasts 0.70833 s: at 10 fps frames are 0, .1, ..., .7, then 0.70833."""
    out = tmp_path / "v.npz"
    code, _, err = run_cli("bake", SAMPLES / "Fox.glb", "--fps", "10", "-a", "Walk",
                           "--vertices", out)
    assert code == 0, err
    t = np.load(out)["times"]
    end = load(str(SAMPLES / "Fox.glb")).clips[1].end
    assert t.size == math.ceil(end * 10) + 1 == 9
    assert t[-1] == end and t[-2] == pytest.approx(0.7)


def test_vertex_cache_start_end(run_cli, tmp_path):
    out = tmp_path / "v.npz"
    code, _, err = run_cli("bake", SAMPLES / "Fox.glb", "--fps", "4", "-a", "0", "--start",
                           "1", "--end", "2", "--vertices", out)
    assert code == 0, err
    np.testing.assert_allclose(np.load(out)["times"], [1, 1.25, 1.5, 1.75, 2])


def test_vertex_cache_matches_library(run_cli, tmp_path):
    from animbake.evaluate import Evaluation
    out = tmp_path / "v.npz"
    run_cli("bake", SAMPLES / "SimpleSkin.gltf", "--fps", "2", "--device", "cpu", "--vertices", out)
    z = np.load(out)
    m = load(str(SAMPLES / "SimpleSkin.gltf"))
    ev = Evaluation.create(m, "0", z["times"])
    np.testing.assert_array_equal(z["node0_prim0"], deform(ev, ev.instances[0])[0].positions)


def test_static_model_bakes_one_frame(run_cli, tmp_path):
    from gltfbuild import Builder, triangle_mesh
    b = Builder()
    triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b.doc["nodes"] = [{"mesh": 0}]
    p = b.save(tmp_path / "static.gltf")
    out = tmp_path / "v.npz"
    code, _, err = run_cli("bake", p, "--vertices", out)
    assert code == 0, err
    assert np.load(out)["node0_prim0"].shape == (1, 3, 3)
