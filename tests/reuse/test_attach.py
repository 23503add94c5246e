"""attach: a part bound to a copy of Fox's skeleton follows Fox's joints exactly."""

import io
import json
import subprocess

import numpy as np
import pytest
from PIL import Image

from animbake.baking.vertex_cache import VertexCacheOptions, bake_vertex_cache
from animbake.evaluate import Evaluation
from animbake.io import load
from gltfbuild import Builder
from helpers import ROOT, assert_clean_error
from rigs import FOX

HEAD = "b_Head_05"


def _box(center, half):
    c = np.array(center)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    pos = (c + half * corners).astype(np.float32)
    tris = np.array([0, 1, 3, 0, 3, 2, 4, 6, 7, 4, 7, 5, 0, 4, 5, 0, 5, 1,
                     2, 3, 7, 2, 7, 6, 0, 2, 6, 0, 6, 4, 1, 5, 7, 1, 7, 3], np.uint16)
    return pos, tris


def part_file(path, offset=(0, 0, 0), extra_joint=False, skinned=True, prefix="mixamorig:",
              scale=1.0):
    """A box skinned to its own copy of Fox's joints (renamed with a prefix), with
    a textured material. ``offset`` moves the part's skeleton (a different bind);
    ``extra_joint`` adds a joint under the head that Fox lacks, carrying weight;
    ``scale`` builds it in other units (every length times ``scale``)."""
    fox = load(FOX)
    b = Builder()
    joints = sorted({int(j) for s in fox.skins for j in s.joints})
    new = {n: i for i, n in enumerate(joints)}
    nodes = []
    for n in joints:
        nd = {"name": prefix + fox.rig.names[n],
              "translation": [float(x) * scale for x in fox.rig.translation[n]],
              "rotation": [float(x) for x in fox.rig.rotation[n]]}
        kids = [new[c] for c, p in enumerate(fox.rig.parents) if p == n and c in new]
        if kids:
            nd["children"] = kids
        nodes.append(nd)
    nodes[0]["translation"] = [float(a + o) for a, o in zip(nodes[0]["translation"], offset)]
    head = new[fox.rig.names.index(HEAD)]
    bind = Evaluation.from_clip(fox, None, np.zeros(1)).world[0]
    hb = bind[fox.rig.names.index(HEAD)].copy()
    hb[:3, 3] = hb[:3, 3] * scale + offset
    skin_joints = [head]
    ibms = [np.linalg.inv(hb)]
    if extra_joint:
        nodes.append({"name": prefix + "b_Hat_99", "translation": [0, 5 * scale, 0]})
        nodes[head].setdefault("children", []).append(len(nodes) - 1)
        hat = hb @ np.array([[1, 0, 0, 0], [0, 1, 0, 5 * scale], [0, 0, 1, 0], [0, 0, 0, 1.0]])
        skin_joints.append(len(nodes) - 1)
        ibms.append(np.linalg.inv(hat))
    center = hb[:3, 3] + [0, 6 * scale, 0]
    pos, tris = _box(center, 3.0 * scale)
    uv = np.tile(np.array([[0, 0], [1, 0], [0, 1], [1, 1]], np.float32), (2, 1))
    png = io.BytesIO()
    Image.new("RGBA", (4, 4), (200, 30, 30, 255)).save(png, "PNG")
    b.doc["images"] = [{"bufferView": b.view(png.getvalue()), "mimeType": "image/png"}]
    b.doc["samplers"] = [{"magFilter": 9728}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["materials"] = [{"name": "helmet",
                           "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    attrs = {"POSITION": b.accessor(pos, minmax=True), "TEXCOORD_0": b.accessor(uv)}
    if skinned:
        j = np.zeros((8, 4), np.uint16)
        w = np.zeros((8, 4), np.float32)
        w[:, 0] = 1
        if extra_joint:
            j[4:, 0] = 1  # the top four corners follow the hat joint
        attrs["JOINTS_0"] = b.accessor(j)
        attrs["WEIGHTS_0"] = b.accessor(w)
    b.doc["meshes"] = [{"name": "helmet", "primitives": [
        {"attributes": attrs, "indices": b.accessor(tris), "material": 0}]}]
    mesh_node = {"name": "helmet", "mesh": 0}
    if skinned:
        mesh_node["skin"] = 0
        b.doc["skins"] = [{"joints": skin_joints, "inverseBindMatrices": b.accessor(
            np.array(ibms, np.float32).transpose(0, 2, 1).reshape(-1, 16), atype="MAT4")}]
        nodes.append(mesh_node)
        b.doc["scenes"] = [{"nodes": [0, len(nodes) - 1]}]
    else:
        nodes = [mesh_node]
        b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["nodes"] = nodes
    b.doc["scene"] = 0
    return b.save(path)


def _attach(run_cli, *args):
    code, o, err = run_cli("attach", *args, "--json")
    assert code == 0, err
    return json.loads(o)


def _follows(out, node_name_joint=HEAD):
    """Max over animations of how far the part's vertices move in the joint's frame,
    as a fraction of the model's diagonal."""
    m = load(str(out))
    part_node = len(m.rig.names) - 1
    key = f"node{part_node}_prim0"
    hj = m.rig.names.index(node_name_joint)
    worst = 0.0
    for clip in m.clips:
        vc = bake_vertex_cache(m, VertexCacheOptions(fps=24, animation=clip.name))
        ev = Evaluation.create(m, clip.name, vc["times"])
        p = vc[key].astype(np.float64)
        inv = np.linalg.inv(ev.world[:, hj])
        local = np.einsum("fij,fvj->fvi", inv[:, :3, :3], p) + inv[:, None, :3, 3]
        allp = np.concatenate([v.reshape(-1, 3) for k, v in vc.items() if k != "times"])
        diag = np.linalg.norm(allp.max(0) - allp.min(0))
        worst = max(worst, float(np.abs(local - local[:1]).max() / diag))
    return worst, m


def test_part_follows_the_joint_through_every_animation(run_cli, tmp_path):
    part = part_file(tmp_path / "helmet.glb")
    out = tmp_path / "o.glb"
    rep = _attach(run_cli, FOX, part, "-o", out)
    pr = rep["parts"][0]
    assert pr["joints"][0]["body_joint"] == HEAD and pr["joints"][0]["inverse_bind"] == "kept"
    worst, m = _follows(out)
    assert worst <= 1e-6, f"the part moves {worst:.3g} of the diagonal in the head's frame"
    assert [c.name for c in m.clips] == ["Survey", "Walk", "Run"]
    # material and texture came along
    assert any(mt.get("name") == "helmet" for mt in m.gltf["materials"])
    assert len(m.gltf["images"]) == len(load(FOX).gltf.get("images", [])) + 1


def test_different_bind_recomputes_the_inverse_bind(run_cli, tmp_path):
    part = part_file(tmp_path / "helmet.glb", offset=(10, 0, 0))
    rep = _attach(run_cli, FOX, part, "-o", tmp_path / "o.glb")
    j = rep["parts"][0]["joints"][0]
    assert j["inverse_bind"] == "recomputed" and j["bind_difference"] == pytest.approx(10, 1e-4)
    worst, _ = _follows(tmp_path / "o.glb")
    assert worst <= 1e-6


def test_unknown_joint_is_an_error_unless_dropped(run_cli, tmp_path):
    part = part_file(tmp_path / "hat.glb", extra_joint=True)
    out = tmp_path / "o.glb"
    code, o, err = run_cli("attach", FOX, part, "-o", out)
    assert_clean_error(code, o, err, "'mixamorig:b_Hat_99'")
    assert not out.exists()
    rep = _attach(run_cli, FOX, part, "-o", out, "--drop-unmapped")
    assert rep["parts"][0]["dropped"] == [{"joint": "mixamorig:b_Hat_99", "moved_to": HEAD}]
    worst, _ = _follows(out)
    assert worst <= 1e-6, "weights moved to the head follow the head"


def test_unskinned_part_to_joint(run_cli, tmp_path):
    part = part_file(tmp_path / "rigid.glb", skinned=False)
    code, o, err = run_cli("attach", FOX, part, "-o", tmp_path / "x.glb")
    assert_clean_error(code, o, err, "--to")
    rep = _attach(run_cli, FOX, part, "-o", tmp_path / "o.glb", "--to", HEAD)
    assert rep["parts"][0]["meshes"][0]["parent"] == HEAD
    worst, m = _follows(tmp_path / "o.glb")
    assert worst <= 1e-6
    code, o, err = run_cli("attach", FOX, part, "-o", tmp_path / "y.glb", "--to", "Nope")
    assert_clean_error(code, o, err, "'Nope'")


def test_attach_output_passes_the_khronos_validator(run_cli, tmp_path):
    script = ROOT / "tools" / "validator" / "validate.mjs"
    if not (ROOT / "tools" / "validator" / "node_modules" / "gltf-validator").exists():
        pytest.skip("glTF-Validator not installed")
    parts = [part_file(tmp_path / "a.glb"), part_file(tmp_path / "b.glb", offset=(3, 0, 0))]
    for ext in (".glb", ".gltf"):
        out = tmp_path / f"o{ext}"
        _attach(run_cli, FOX, *parts, "-o", out)
        r = subprocess.run(["node", str(script), str(out)], capture_output=True, text=True,
                           timeout=120)
        rep = json.loads(r.stdout)
        errs = [x for x in rep["issues"]["messages"] if x["severity"] == 0]
        assert not errs, f"{ext}: {errs[:5]}"
