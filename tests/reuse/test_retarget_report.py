"""retarget: what the report says (new animation's index, foot-lock figures), the
--replace default, and the ground contact of rigs with other leg proportions."""

import copy
import dataclasses
import json
import re

import numpy as np
import pytest

from animbake.evaluate import Evaluation
from animbake.io import load
from animbake.io.writer import write_model
from animbake.retargeting.rest import bind_world
from rigs import FOX, fox_copy, fox_walking_forward


def _json(run_cli, *args):
    code, o, err = run_cli("retarget", *args, "--json")
    assert code == 0, err
    return json.loads(o)


def test_report_says_where_the_new_animation_is_and_how_to_play_it(run_cli, tmp_path):
    out = tmp_path / "o.glb"
    rep = _json(run_cli, FOX, FOX, "-o", out, "-a", "Run")
    assert rep["replaced"] is False
    a = rep["animations"][0]
    assert (a["index"], a["name"]) == (3, "Run"), a
    # 'Run' is also the target's own animation 2: only the index selects the new one
    pb = rep["playback"]
    assert pb["default_is_new"] is False and pb["select"] == ["3"], pb
    assert "3 ('Run')" in pb["note"] and "-a 3" in pb["note"] and "--replace" in pb["note"]
    m = load(str(out))
    assert [c.name for c in m.clips] == ["Survey", "Walk", "Run", "Run"]
    assert m.clips[3].channels, "animation 3 is the retargeted one"
    # the text report says it too
    code, o, err = run_cli("retarget", FOX, FOX, "-o", out, "-a", "Run")
    assert code == 0, err
    assert "animation 3 Run:" in err, err
    note = [ln for ln in err.splitlines() if ln.strip().startswith("note:")]
    assert len(note) == 1 and "-a 3" in note[0], err


def test_unique_name_is_the_selector(run_cli, tmp_path):
    """A target with other animation names: -a NAME plays the new clip."""
    src = tmp_path / "src.glb"
    m = load(FOX)
    doc = copy.deepcopy(m.gltf)
    doc["animations"][1]["name"] = "Stroll"
    write_model(dataclasses.replace(m, gltf=doc), str(src), {})
    rep = _json(run_cli, src, FOX, "-o", tmp_path / "o.glb", "-a", "Stroll")
    assert rep["animations"][0]["index"] == 3
    assert rep["playback"]["select"] == ["Stroll"]
    assert "-a Stroll" in rep["playback"]["note"]


def test_replace_is_the_default_for_a_target_without_animations(run_cli, tmp_path):
    dst = fox_copy(tmp_path / "bare.glb", prefix="rig:")  # no animations of its own
    assert load(dst).clips == []
    out = tmp_path / "o.glb"
    rep = _json(run_cli, FOX, dst, "-o", out)
    assert rep["replaced"] is True
    assert "no animation of its own" in rep["replaced_why"]
    assert [a["index"] for a in rep["animations"]] == [0, 1, 2]
    assert rep["playback"]["default_is_new"] is True and rep["playback"]["note"] is None
    assert [c.name for c in load(str(out)).clips] == ["Survey", "Walk", "Run"]
    # a target with animations keeps them by default, and --no-replace says so explicitly
    rep = _json(run_cli, FOX, FOX, "-o", out, "-a", "Walk", "--no-replace")
    assert rep["replaced"] is False
    assert [c.name for c in load(str(out)).clips] == ["Survey", "Walk", "Run", "Walk"]


def test_foot_lock_figures_in_the_text_report(run_cli, tmp_path):
    src, _ = fox_walking_forward(tmp_path / "walk.glb")
    dst = fox_copy(tmp_path / "legs.glb", prefix="", scale=1.3,
                   scale_if=lambda n: "Leg" in n or "Foot" in n)
    args = [src, dst, "-o", tmp_path / "o.glb", "-a", "Walk", "--contact-speed", "1.5",
            "--contact-height", "0.15", "--foot-lock"]
    rep = _json(run_cli, *args)
    fl = rep["animations"][0]["foot_lock"]
    code, o, err = run_cli("retarget", *args)
    assert code == 0, err
    for f in fl:
        line = [ln for ln in err.splitlines() if f"foot lock {f['foot']}:" in ln]
        assert len(line) == 1, err
        assert f"{f['contacts']} contact(s) over {f['contact_frames']} frames" in line[0]
        got = re.search(r"slide (\S+) -> (\S+),", line[0])
        assert got, line[0]
        assert float(got.group(1)) == pytest.approx(f["slide_before"], rel=1e-3)
        assert float(got.group(2)) == pytest.approx(f["slide_after"], rel=1e-3, abs=1e-12)
    before = sum(f["slide_before"] for f in fl)
    after = sum(f["slide_after"] for f in fl)
    total = [ln for ln in err.splitlines() if "foot lock total:" in ln]
    assert len(total) == 1 and f"({100 * (1 - after / before):.1f}% less)" in total[0], err


def _lowest(world, nodes, bind):
    """(F,) height of the lowest of ``nodes`` above the lowest of them at bind."""
    return world[:, nodes, 1, 3].min(1) - bind[nodes, 1, 3].min()


def test_ground_contact_kept_for_other_leg_proportions(run_cli, tmp_path):
    """A target whose shins and forearms are 1.6x longer (its hip height only
    1.21x): the lowest paw is as high above its bind height as the source's,
    times the root scale, on every frame of every clip. A fixed --scale-root of
    the same factor (the hips moved by the ratio alone) leaves the paws sunk."""
    dst = fox_copy(tmp_path / "shins.glb", prefix="mixamorig:", scale=1.6,
                   scale_if=lambda n: "Foot01" in n or "ForeArm" in n)
    src = load(FOX)
    paws = [i for i, n in enumerate(src.rig.names) if "Foot02" in n or "Hand" in n]
    bs = bind_world(src)
    out = tmp_path / "o.glb"
    rep = _json(run_cli, FOX, dst, "-o", out)
    k = rep["root_scale"]
    assert 1.15 < k < 1.3, k
    res = load(str(out))
    tp = [res.rig.names.index("mixamorig:" + src.rig.names[i]) for i in paws]
    bt = bind_world(res)
    for a in rep["animations"]:
        assert set(a["ground"]["joints"]) == {"mixamorig:" + src.rig.names[i] for i in paws}
        clip = res.clips[a["index"]]
        t = clip.channels[0].times
        ws = Evaluation.from_clip(src, src.clips[a["source_index"]], t).world
        wt = Evaluation.from_clip(res, clip, t).world
        err = np.abs(_lowest(wt, tp, bt) - k * _lowest(ws, paws, bs))
        assert err.max() < 1e-4, f"{a['name']}: lowest paw off the scaled source by " \
                                 f"{err.max():.3g} (hip height {rep['hip_height']['target']:.3g})"
    code, o, err = run_cli("retarget", FOX, dst, "-o", out, "-a", "Run")
    g = rep["animations"][2]["ground"]
    line = [ln for ln in err.splitlines() if "ground contact: hips moved" in ln]
    assert len(line) == 1 and f"{g['hip_offset_median']:+.4g} vertically" in line[0], err
    # the same factor given by hand moves the hips by the ratio only: the paws sink
    rep = _json(run_cli, FOX, dst, "-o", out, "-a", "Run", "--scale-root", repr(k))
    assert "ground" not in rep["animations"][0]
    res = load(str(out))
    clip = res.clips[-1]
    t = clip.channels[0].times
    ws = Evaluation.from_clip(src, src.clips[2], t).world
    wt = Evaluation.from_clip(res, clip, t).world
    sunk = np.median(_lowest(wt, tp, bt) - k * _lowest(ws, paws, bs))
    assert sunk < -0.05 * rep["hip_height"]["target"], f"no test: paws only {sunk:.3g} off"


def test_feet_found_by_name_without_prefix(run_cli, tmp_path):
    """--feet takes names as the joint match reads them: the target's
    mixamorig:b_LeftFoot01_017 from b_LeftFoot01_017."""
    src, _ = fox_walking_forward(tmp_path / "walk.glb")
    dst = fox_copy(tmp_path / "mx.glb", prefix="mixamorig:")
    rep = _json(run_cli, src, dst, "-o", tmp_path / "o.glb", "-a", "Walk",
                "--feet", "b_LeftFoot01_017,b_RightFoot01_021")
    feet = [f["foot"] for f in rep["animations"][0]["foot_lock"]]
    assert feet == ["mixamorig:b_LeftFoot01_017", "mixamorig:b_RightFoot01_021"]


def test_ground_contact_of_an_in_place_clip(run_cli, tmp_path):
    """A clip without root motion (the hips' translation track removed): the
    target's hips get a translation track that keeps the paws on the ground;
    onto a copy of the same proportions no track is added."""
    m = load(FOX)
    walk = m.clips[1]
    chans = [c for c in walk.channels if c.path != "translation"]
    assert len(chans) < len(walk.channels)
    from animbake.model import Clip
    src_path = tmp_path / "inplace.glb"
    write_model(m, str(src_path), {1: Clip(walk.name, 1, chans)})
    src = load(str(src_path))
    dst = fox_copy(tmp_path / "shins.glb", prefix="", scale=1.6,
                   scale_if=lambda n: "Foot01" in n or "ForeArm" in n)
    rep = _json(run_cli, src_path, dst, "-o", tmp_path / "o.glb", "-a", "Walk")
    a = rep["animations"][0]
    assert a["root_joints"] == ["b_Hip_01"] and a["ground"]["hip_offset_max"] > 0.5, a
    res = load(str(tmp_path / "o.glb"))
    clip = res.clips[a["index"]]
    assert any(c.path == "translation" and res.rig.names[c.node] == "b_Hip_01"
               for c in clip.channels)
    paws = [i for i, n in enumerate(src.rig.names) if "Foot02" in n or "Hand" in n]
    t = clip.channels[0].times
    ws = Evaluation.from_clip(src, src.clips[1], t).world
    wt = Evaluation.from_clip(res, clip, t).world
    k = rep["root_scale"]
    err = np.abs(_lowest(wt, paws, bind_world(res)) - k * _lowest(ws, paws, bind_world(src)))
    assert err.max() < 1e-4, f"lowest paw off the scaled source by {err.max():.3g}"
    same = fox_copy(tmp_path / "same.glb", prefix="", scale=1.3)
    rep = _json(run_cli, src_path, same, "-o", tmp_path / "p.glb", "-a", "Walk")
    assert rep["animations"][0]["root_joints"] == [] and "ground" not in rep["animations"][0]
