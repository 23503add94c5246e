"""Node names from rigs: `info` sizes its columns to them; `curves --node` finds a
node by name as `retarget` matches joints, and lists the candidates of an ambiguous one."""

import copy
import dataclasses
import sys
from pathlib import Path

from PIL import Image

from animbake.description import describe, format_text
from animbake.io import load
from animbake.io.writer import write_model
from helpers import SAMPLES, assert_clean_error

sys.path.insert(0, str(Path(__file__).resolve().parent / "reuse"))
from rigs import fox_copy  # noqa: E402

FINGERS = [f"mixamorig:LeftHandMiddle{k}" for k in range(1, 5)]


def _renamed(path, names: dict):
    """Fox with nodes renamed (index -> name), animations kept."""
    m = load(str(SAMPLES / "Fox.glb"))
    doc = copy.deepcopy(m.gltf)
    for i, n in names.items():
        doc["nodes"][i]["name"] = n
    write_model(dataclasses.replace(m, gltf=doc), str(path), {})
    return str(path)


def _node_rows(text):
    lines = text.splitlines()
    i = next(k for k, ln in enumerate(lines) if ln.startswith("nodes ("))
    return lines[i + 1], lines[i + 2:i + 2 + 26]


def test_info_columns_fit_the_names(run_cli, tmp_path, monkeypatch):
    long = "mixamorig:" + "VeryLong" * 6 + "Tail"
    path = _renamed(tmp_path / "n.glb", {9: FINGERS[0], 10: FINGERS[1], 11: FINGERS[2],
                                         12: FINGERS[3], 13: long})
    monkeypatch.delenv("COLUMNS", raising=False)
    code, out, err = run_cli("info", path)   # stdout is no terminal: nothing is cut
    assert code == 0, err
    header, rows = _node_rows(out)
    for k, name in enumerate(FINGERS + [long]):
        assert f"  {9 + k:>3}  {name} " in rows[9 + k], rows[9 + k]
    # the parent column starts at the same place on every row, after the longest name
    col = header.index("parent") + len("parent")
    assert all(r[col - 1] != " " for r in rows), rows
    assert header.index("parent") == 2 + 3 + 2 + len(long) + 1
    # within a terminal of 80 columns: the long name is cut in the middle, keeping its
    # end; the fingers (25 characters) are whole and all different
    text = format_text(describe(load(path)), width=80)
    header, rows = _node_rows(text)
    assert max(len(r) for r in rows) <= 80 + 10, "rows fit the terminal (children aside)"
    shown = [r[7:7 + 42].rstrip() for r in rows[9:14]]
    assert shown[:4] == FINGERS, shown
    assert shown[4].startswith("mixamorig:") and shown[4].endswith("Tail") and "..." in shown[4]
    assert len(shown[4]) == 80 - 38
    # COLUMNS is the terminal width when set
    monkeypatch.setenv("COLUMNS", "70")
    code, out, err = run_cli("info", path)
    header, rows = _node_rows(out)
    assert header.index("parent") == 7 + (70 - 38) + 1


def test_curves_node_matches_like_retarget(run_cli, tmp_path):
    rig = fox_copy(tmp_path / "mixamo.glb", prefix="mixamorig:", keep_animations=True)
    out = tmp_path / "c.png"
    code, _, err = run_cli("curves", rig, "-a", "Walk", "--node", "b_Hip_01", "-o", out)
    assert code == 0, err
    assert "2 channel(s)" in err, err          # the hips' translation and rotation
    assert Image.open(out).size == (560, 2 * 170)
    # the full name, and another spelling of the same joint
    for n in ("mixamorig:b_Hip_01", "B-HIP-01"):
        code, _, err = run_cli("curves", rig, "-a", "Walk", "--node", n, "-o", out)
        assert code == 0 and "2 channel(s)" in err, (n, err)


def test_curves_ambiguous_name_lists_the_candidates(run_cli, tmp_path):
    path = _renamed(tmp_path / "two.glb", {4: "rig:b_Hip_01", 0: "Armature|b_hip_01"})
    out = tmp_path / "c.png"
    code, o, err = run_cli("curves", path, "-a", "Walk", "--node", "b_Hip_01", "-o", out)
    assert_clean_error(code, o, err, "2 nodes match ('Armature|b_hip_01', 'rig:b_Hip_01')")
    assert not out.exists()
    code, _, err = run_cli("curves", path, "-a", "Walk", "--node", "rig:b_Hip_01", "-o", out)
    assert code == 0, err
    code, o, err = run_cli("curves", path, "-a", "Walk", "--node", "Hip", "-o", out)
    assert_clean_error(code, o, err, "no node has that name or index")


def test_attach_to_uses_the_same_matching(run_cli, tmp_path):
    """attach --to finds mixamorig:b_Head_05 from b_Head_05, and names both
    candidates of an ambiguous name."""
    from test_attach import part_file
    body = fox_copy(tmp_path / "body.glb", prefix="mixamorig:", keep_animations=True)
    part = part_file(tmp_path / "rigid.glb", skinned=False)
    code, o, err = run_cli("attach", body, part, "-o", tmp_path / "o.glb", "--to",
                           "b_Head_05")
    assert code == 0, err
    two = _renamed(tmp_path / "two.glb", {8: "a:b_Head_05", 7: "b:b_Head_05"})
    code, o, err = run_cli("attach", two, part, "-o", tmp_path / "p.glb", "--to", "b_head_05")
    assert_clean_error(code, o, err, "2 nodes match")
