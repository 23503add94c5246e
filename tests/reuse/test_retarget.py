"""retarget: identity, rest-pose correction, root scaling, foot lock, validator, bad input."""

import json
import os
import subprocess

import numpy as np
import pytest

from animbake.baking.vertex_cache import VertexCacheOptions, bake_vertex_cache
from animbake.evaluate import Evaluation
from animbake.io import load
from animbake.retargeting.match import normalize_name
from helpers import ROOT, SAMPLES, assert_clean_error
from rigs import FOX, fox_copy, fox_walking_forward

ARMS = {"b_RightUpperArm_06": ([0, 0, 1], 40.0), "b_LeftUpperArm_09": ([0, 0, 1], -40.0)}


def _retarget(run_cli, src, dst, out, *args):
    code, o, err = run_cli("retarget", src, dst, "-o", out, "--json", *args)
    assert code == 0, err
    return json.loads(o)


def _bones(model):
    """(joint, child) pairs of skin joints."""
    joints = {int(j) for s in model.skins for j in s.joints}
    return [(int(p), c) for c, p in enumerate(model.rig.parents) if c in joints and p in joints]


@pytest.mark.parametrize("ext", [".glb", ".gltf"])
def test_names_ignore_prefixes_separators_and_case(ext):
    assert normalize_name("mixamorig:LeftUpLeg") == normalize_name("Armature|left_up.leg")
    assert normalize_name("mixamorig1:Hips") == "hips"
    assert normalize_name("Left Foot") == "leftfoot"


def test_identity_reproduces_the_vertex_cache(run_cli, tmp_path):
    out = tmp_path / "self.glb"
    rep = _retarget(run_cli, FOX, FOX, out, "--replace")
    assert rep["unmatched_source"] == [] and rep["unmatched_target"] == []
    assert rep["root_scale"] == pytest.approx(1.0, abs=1e-12)
    a, b = load(FOX), load(str(out))
    assert [c.name for c in b.clips] == [c.name for c in a.clips]
    for clip in a.clips:
        opts = VertexCacheOptions(fps=24, animation=clip.name)
        va, vb = bake_vertex_cache(a, opts), bake_vertex_cache(b, opts)
        for k in va:
            if k == "times":
                continue
            p = va[k].reshape(-1, 3)
            diag = np.linalg.norm(p.max(0) - p.min(0))
            err = np.abs(va[k] - vb[k]).max() / diag
            assert err <= 1e-6, f"{clip.name} {k}: vertex error {err:.3g} of the diagonal"


def test_target_animations_kept_unless_replace(run_cli, tmp_path):
    out = tmp_path / "o.glb"
    rep = _retarget(run_cli, FOX, FOX, out, "-a", "Walk")
    assert [c.name for c in load(str(out)).clips] == ["Survey", "Walk", "Run", "Walk"]
    assert any("already has an animation" in w["message"] for w in rep["warnings"])
    _retarget(run_cli, FOX, FOX, out, "-a", "Walk", "--replace")
    assert [c.name for c in load(str(out)).clips] == ["Walk"]


def test_rest_pose_correction_bone_directions(run_cli, tmp_path):
    """Renamed joints, front legs rotated 40 deg at bind, bones 1.3x longer:
    every mapped bone points where the original's does, on every frame."""
    dst = fox_copy(tmp_path / "copy.glb", prefix="mixamorig:", rotate=ARMS, scale=1.3)
    out = tmp_path / "o.glb"
    rep = _retarget(run_cli, FOX, dst, out)
    assert len(rep["mapping"]) == 24 and not rep["unmatched_target"]
    assert rep["root_scale"] == pytest.approx(1.3, rel=1e-5)
    src, res = load(FOX), load(str(out))
    tgt_by_name = {n: i for i, n in enumerate(res.rig.names)}
    rest = Evaluation.from_clip(res, None, np.zeros(1)).world[0]
    worst = 0.0
    roots = {r.split(":")[-1] for a in rep["animations"] for r in a["root_joints"]}
    assert roots == {"b_Hip_01"}
    for clip in src.clips:
        rc = [c for c in res.clips if c.name == clip.name][0]
        t = rc.channels[0].times
        ws = Evaluation.from_clip(src, clip, t).world
        wt = Evaluation.from_clip(res, rc, t).world
        for j, c in _bones(src):
            tj = tgt_by_name["mixamorig:" + src.rig.names[j]]
            tc = tgt_by_name["mixamorig:" + src.rig.names[c]]
            a = ws[:, c, :3, 3] - ws[:, j, :3, 3]
            b = wt[:, tc, :3, 3] - wt[:, tj, :3, 3]
            if np.linalg.norm(a[0]) < 1e-9:
                continue
            cos = np.einsum("ij,ij->i", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
            ang = np.degrees(np.arccos(np.clip(cos, -1, 1))).max()
            worst = max(worst, ang)
            assert ang < 0.5, f"{clip.name}: bone {src.rig.names[j]}->{src.rig.names[c]} off " \
                              f"by {ang:.3f} deg"
            # twist: the target turns from frame to frame exactly as the source does
            rs = ws[:, j, :3, :3] / np.linalg.norm(ws[:, j, :3, :3], axis=1)[:, None]
            rt = wt[:, tj, :3, :3] / np.linalg.norm(wt[:, tj, :3, :3], axis=1)[:, None]
            ds = rs @ np.swapaxes(rs[:1], 1, 2)
            dt = rt @ np.swapaxes(rt[:1], 1, 2)
            assert np.abs(ds - dt).max() < 1e-5, f"{src.rig.names[j]}: rotation (twist) " \
                                                 "from frame 0 differs from the source's"
            if src.rig.names[c] in roots:
                continue  # root motion moves the hips: not a bone of fixed length
            # bone lengths are the target's own
            lt = np.linalg.norm(rest[tc, :3, 3] - rest[tj, :3, 3])
            assert np.allclose(np.linalg.norm(b, axis=1), lt, rtol=1e-6), "bone length changed"
    assert worst < 0.5


def test_without_correction_the_arm_would_be_off(tmp_path):
    """The 40 deg bind rotation really changes the rest: a pure delta transfer
    (no correction) leaves the front leg about 40 deg off."""
    dst = load(fox_copy(tmp_path / "copy.glb", prefix="", rotate=ARMS, scale=1.3))
    src = load(FOX)
    ws = Evaluation.from_clip(src, None, np.zeros(1)).world[0]
    wt = Evaluation.from_clip(dst, None, np.zeros(1)).world[0]
    j, c = src.rig.names.index("b_RightUpperArm_06"), src.rig.names.index("b_RightForeArm_07")
    a, b = ws[c, :3, 3] - ws[j, :3, 3], wt[c, :3, 3] - wt[j, :3, 3]
    ang = np.degrees(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b)))
    assert ang > 20, f"the copy's front leg is only {ang:.1f} deg from the original's"


def test_scale_root_options(run_cli, tmp_path):
    dst = fox_copy(tmp_path / "copy.glb", prefix="", scale=1.3)
    src = load(FOX)
    hip = src.rig.names.index("b_Hip_01")
    for spec, k in (("none", 1.0), ("2", 2.0), ("auto", 1.3)):
        out = tmp_path / f"o_{spec}.glb"
        rep = _retarget(run_cli, FOX, dst, out, "-a", "Walk", "--scale-root", spec)
        assert rep["root_scale"] == pytest.approx(k, rel=1e-5)
        res = load(str(out))
        rc = res.clips[-1]
        t = rc.channels[0].times
        ps = Evaluation.from_clip(src, src.clips[1], t).world[:, hip, :3, 3]
        pt = Evaluation.from_clip(res, rc, t).world[:, hip, :3, 3]
        assert np.allclose(pt - pt[0], k * (ps - ps[0]), atol=1e-3), spec


def test_foot_lock_plants_the_feet(run_cli, tmp_path):
    """Fox walking forward onto a copy with 1.3x legs: slide over contacts drops
    by at least 90%, and no foot jumps more between frames than in the source."""
    src_path, _ = fox_walking_forward(tmp_path / "walk.glb")
    dst = fox_copy(tmp_path / "legs.glb", prefix="", scale=1.3,
                   scale_if=lambda n: "Leg" in n or "Foot" in n)
    args = ["-a", "Walk", "--contact-speed", "1.5", "--contact-height", "0.15"]
    plain = _retarget(run_cli, src_path, dst, tmp_path / "plain.glb", *args)
    locked = _retarget(run_cli, src_path, dst, tmp_path / "lock.glb", *args, "--foot-lock")
    fl = locked["animations"][0]["foot_lock"]
    assert {f["foot"] for f in fl} == {"b_LeftFoot01_017", "b_RightFoot01_021"}
    src, a, b = load(src_path), load(str(tmp_path / "plain.glb")), load(str(tmp_path / "lock.glb"))
    from animbake.retargeting.footlock import contacts, horizontal_slide
    ca, cb = a.clips[-1], b.clips[-1]
    t = ca.channels[0].times
    fps = 1 / np.median(np.diff(t))
    ws = Evaluation.from_clip(src, src.clips[1], t).world
    wa = Evaluation.from_clip(a, ca, t).world
    wb = Evaluation.from_clip(b, cb, t).world
    hip = locked["hip_height"]["source"]
    k = locked["root_scale"]
    total_a = total_b = 0.0
    for f in fl:
        n = src.rig.names.index(f["foot"])
        mask = contacts(ws[:, n, :3, 3], fps, hip, 1.5, 0.15)
        assert mask.sum() >= 4, f"{f['foot']}: only {mask.sum()} contact frames found"
        sa = horizontal_slide(wa[:, n, :3, 3], mask)
        sb = horizontal_slide(wb[:, n, :3, 3], mask)
        total_a += sa
        total_b += sb
        jump_src = np.linalg.norm(np.diff(ws[:, n, :3, 3], axis=0), axis=1).max() * k
        jump_b = np.linalg.norm(np.diff(wb[:, n, :3, 3], axis=0), axis=1).max()
        assert jump_b <= jump_src * (1 + 1e-4), f"{f['foot']}: jumps {jump_b:.3g} per frame, source " \
                                   f"(scaled by {k:.3g}) {jump_src:.3g}"
    assert total_a > 1.0, f"the unlocked retarget barely slides ({total_a:.3g}): no test"
    assert total_b <= 0.1 * total_a, f"slide {total_a:.4g} -> {total_b:.4g}: less than 90% less"
    # the knees still bend the same way (no flip): knee stays on the same side
    for f in fl:
        n = src.rig.names.index(f["foot"])
        knee, hipj = int(b.rig.parents[n]), int(b.rig.parents[b.rig.parents[n]])
        def side(w):
            return np.cross(w[:, knee, :3, 3] - w[:, hipj, :3, 3],
                            w[:, n, :3, 3] - w[:, hipj, :3, 3])[:, 0]
        assert np.all(np.sign(side(wa)) == np.sign(side(wb))), "a knee flipped"


def _validator():
    script = ROOT / "tools" / "validator" / "validate.mjs"
    if not (ROOT / "tools" / "validator" / "node_modules" / "gltf-validator").exists():
        pytest.skip("glTF-Validator not installed (needs Node.js; make test installs it)")
    return script


def _errors(script, path):
    r = subprocess.run(["node", str(script), str(path)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    return [m for m in rep["issues"]["messages"] if m["severity"] == 0]


@pytest.mark.parametrize("ext,as_matrix", [(".glb", False), (".gltf", False), (".glb", True)])
def test_output_passes_the_khronos_validator(ext, as_matrix, run_cli, tmp_path):
    script = _validator()
    dst = fox_copy(tmp_path / "copy.glb", prefix="rig:", rotate=ARMS, scale=1.3,
                   as_matrix=as_matrix)
    out = tmp_path / f"o{ext}"
    _retarget(run_cli, FOX, dst, out, "--tolerance", "0.1%", "--foot-lock")
    errs = _errors(script, out)
    assert not errs, f"validator errors: {errs[:5]}"


def test_matrix_nodes_are_animated_as_trs(run_cli, tmp_path):
    """Target joints given by a matrix: the output stores them as TRS (glTF 3.5.2),
    and the result is the same as for the TRS copy."""
    a = fox_copy(tmp_path / "trs.glb", prefix="", rotate=ARMS, scale=1.3)
    b = fox_copy(tmp_path / "mat.glb", prefix="", rotate=ARMS, scale=1.3, as_matrix=True)
    assert any("matrix" in n for n in load(b).gltf["nodes"])
    _retarget(run_cli, FOX, a, tmp_path / "oa.glb", "-a", "Walk")
    _retarget(run_cli, FOX, b, tmp_path / "ob.glb", "-a", "Walk")
    ma, mb = load(str(tmp_path / "oa.glb")), load(str(tmp_path / "ob.glb"))
    animated = {ch.node for ch in mb.clips[-1].channels}
    assert not any("matrix" in mb.gltf["nodes"][n] for n in animated)
    t = ma.clips[-1].channels[0].times
    wa = Evaluation.from_clip(ma, ma.clips[-1], t).world
    wb = Evaluation.from_clip(mb, mb.clips[-1], t).world
    assert np.abs(wa - wb).max() < 1e-3


def test_tolerance_reduces_keys_within_the_bound(run_cli, tmp_path):
    rep = _retarget(run_cli, FOX, FOX, tmp_path / "o.glb", "--tolerance", "0.5")
    for a in rep["animations"]:
        assert a["keys"] < a["keys_before_reduction"]
        assert a["max_error"] <= 0.5


def test_map_overrides_names(run_cli, tmp_path):
    dst = fox_copy(tmp_path / "copy.glb", prefix="", scale=1.0)
    m = tmp_path / "map.json"
    m.write_text(json.dumps({"b_Tail01_012": "b_Tail02_013"}))
    rep = _retarget(run_cli, FOX, dst, tmp_path / "o.glb", "--map", m, "-a", "Walk")
    by = {x["source"]: x for x in rep["mapping"]}
    assert by["b_Tail01_012"]["target"] == "b_Tail02_013" and by["b_Tail01_012"]["how"] == "map"
    assert "b_Tail02_013" not in {x["target"] for x in rep["mapping"]
                                  if x["source"] != "b_Tail01_012"}


def test_bad_input(run_cli, tmp_path):
    out = tmp_path / "o.glb"
    # no joint in common
    other = fox_copy(tmp_path / "other.glb", prefix="zz:x")
    code, o, err = run_cli("retarget", FOX, other, "-o", out)
    assert_clean_error(code, o, err, "no joint in common")
    m = tmp_path / "map.json"
    m.write_text(json.dumps({"b_Hip_01": "NoSuchJoint"}))
    code, o, err = run_cli("retarget", FOX, FOX, "-o", out, "--map", m)
    assert_clean_error(code, o, err, "'NoSuchJoint'")
    m.write_text(json.dumps({"Nope": "b_Hip_01"}))
    code, o, err = run_cli("retarget", FOX, FOX, "-o", out, "--map", m)
    assert_clean_error(code, o, err, "'Nope'")
    m.write_text("[1, 2]")
    code, o, err = run_cli("retarget", FOX, FOX, "-o", out, "--map", m)
    assert_clean_error(code, o, err, "--map")
    code, o, err = run_cli("retarget", FOX, FOX, "-o", out, "--scale-root", "-1")
    assert_clean_error(code, o, err, "--scale-root", 2)
    code, o, err = run_cli("retarget", FOX, FOX, "-o", out, "--feet", "a")
    assert_clean_error(code, o, err, "--feet", 2)
    code, o, err = run_cli("retarget", FOX, FOX, "-o", out, "--feet", "x,y")
    assert_clean_error(code, o, err, "'x'")
    # a rig without feet: --foot-lock says so and how to name them
    from test_dqs import _cylinder_gltf
    cyl = _cylinder_gltf(tmp_path / "cyl.glb")
    code, o, err = run_cli("retarget", cyl, cyl, "-o", out, "--foot-lock")
    assert_clean_error(code, o, err, "--feet")
    code, o, err = run_cli("retarget", FOX, FOX, "-o", tmp_path / "o.txt")
    assert_clean_error(code, o, err, "-o", 2)
    assert not out.exists(), "nothing written on error"
