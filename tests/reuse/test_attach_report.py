"""attach: the report lists a joint once per part; a part in other units is warned about."""

import copy
import dataclasses
import json

import pytest

from animbake.io import load
from animbake.io.writer import write_model
from rigs import FOX
from test_attach import HEAD, part_file


def _attach(run_cli, *args):
    code, o, err = run_cli("attach", *args, "--json")
    assert code == 0, err
    return json.loads(o)


def _two_meshes(path, tmp_path):
    """The helmet part with a second mesh node ("visor") on the same mesh and skin."""
    m = load(part_file(tmp_path / "one.glb"))
    doc = copy.deepcopy(m.gltf)
    doc["meshes"].append(copy.deepcopy(doc["meshes"][0]))
    doc["meshes"][-1]["name"] = "visor"
    doc["nodes"].append({"name": "visor", "mesh": len(doc["meshes"]) - 1, "skin": 0})
    doc["scenes"][0]["nodes"].append(len(doc["nodes"]) - 1)
    write_model(dataclasses.replace(m, gltf=doc), str(path), {})
    return str(path)


def test_joint_listed_once_for_a_part_with_two_meshes(run_cli, tmp_path):
    part = _two_meshes(tmp_path / "two.glb", tmp_path)
    rep = _attach(run_cli, FOX, part, "-o", tmp_path / "o.glb")
    pr = rep["parts"][0]
    assert [m["mesh"] for m in pr["meshes"]] == ["helmet", "visor"]
    assert len(pr["joints"]) == 1, pr["joints"]
    j = pr["joints"][0]
    assert (j["part_joint"], j["body_joint"], j["meshes"]) == \
        ("mixamorig:" + HEAD, HEAD, ["helmet", "visor"])
    code, o, err = run_cli("attach", FOX, part, "-o", tmp_path / "o.glb")
    assert code == 0, err
    assert sum(f"-> {HEAD}" in ln for ln in err.splitlines()) == 1, err


@pytest.mark.parametrize("scale,warns", [(50.0, True), (0.02, True), (1.8, False),
                                         (1.0, False)])
def test_part_in_other_units_is_warned_about(scale, warns, run_cli, tmp_path):
    """A helmet built 50x (or 1/50) the body's size, attached with a map: one
    warning naming the factor; within 2x none. The whole skeleton is renamed, so
    only the map's joint matches: the size comes from its distance to the origin."""
    part = part_file(tmp_path / "big.glb", prefix="fox_", scale=scale)
    mp = tmp_path / "map.json"
    mp.write_text(json.dumps({"fox_" + HEAD: HEAD}))
    rep = _attach(run_cli, FOX, part, "-o", tmp_path / "o.glb", "--map", mp)
    ratio = rep["parts"][0]["bind_scale_ratio"]
    assert ratio == pytest.approx(scale, rel=1e-5)
    msgs = [w["message"] for w in rep["warnings"] if "the body's at bind" in w["message"]]
    assert len(msgs) == (1 if warns else 0), rep["warnings"]
    if warns:
        assert f"{scale:.3g}x" in msgs[0] and ("large" if scale > 1 else "small") in msgs[0]


def test_bone_lengths_measure_the_scale_when_names_match(run_cli, tmp_path):
    """Names match by rule (mixamorig: prefix): the part's copy of the skeleton
    gives bone lengths; an offset part (same size) is not warned about."""
    big = part_file(tmp_path / "big.glb", scale=50.0, offset=(5, 0, 0))
    rep = _attach(run_cli, FOX, big, "-o", tmp_path / "o.glb")
    assert rep["parts"][0]["bind_scale_ratio"] == pytest.approx(50.0, rel=1e-5)
    same = part_file(tmp_path / "same.glb", offset=(10, 0, 0))
    rep = _attach(run_cli, FOX, same, "-o", tmp_path / "o.glb")
    assert rep["parts"][0]["bind_scale_ratio"] == pytest.approx(1.0, rel=1e-5)
    assert not [w for w in rep["warnings"] if "the body's at bind" in w["message"]]
