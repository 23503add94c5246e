"""Warnings once per kind with a count; JSON carries them; exit codes."""

import json

import numpy as np

from animbake.diagnostics import Diagnostics, kind_of
from gltfbuild import Builder, triangle_mesh


def test_kind_blanks_indices_and_numbers():
    a = kind_of("animations[0].channels[12]: node 3 path 'pointer' is not supported")
    b = kind_of("animations[2].channels[4]: node 17 path 'pointer' is not supported")
    assert a == b, (a, b)
    assert kind_of("path 'pointer'") != kind_of("path 'other'")


def test_once_per_kind_with_count():
    lines = []
    d = Diagnostics(sink=lines.append)
    for c in range(70):
        d.warn(f"animations[0].channels[{c}]: target path 'pointer' is not supported")
    d.warn("something else")
    d.flush()
    assert lines == ["warning: animations[0].channels[0]: target path 'pointer' is not "
                     "supported (70 times)", "warning: something else"], lines
    d.warn("animations[1].channels[3]: target path 'pointer' is not supported")
    d.flush()
    assert lines[-1].startswith("warning: 1 more like: "), lines[-1]
    assert [e["count"] for e in d.as_list()] == [71, 1]


def test_quiet_collects_without_printing():
    lines = []
    d = Diagnostics(sink=lines.append, quiet=True)
    d.warn("x")
    d.note("y")
    d.flush()
    assert lines == [] and [e["level"] for e in d.as_list()] == ["warning", "note"]


def _many_skipped(tmp_path, n=30):
    b = Builder()
    triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    t = b.times([0.0, 1.0])
    v = b.accessor(np.array([[0, 0, 0], [1, 0, 0]], np.float32))
    b.doc["animations"] = [{"samplers": [{"input": t, "output": v}],
                            "channels": [{"sampler": 0, "target": {"node": 0, "path": "pointer"}}
                                         for _ in range(n)]}]
    return b.save(tmp_path / "skipped.gltf")


def test_cli_says_each_kind_once_and_json_lists_it(tmp_path, run_cli):
    path = _many_skipped(tmp_path)
    code, out, err = run_cli("bake", path, "--vertices", tmp_path / "v.npz")
    assert code == 0, err
    warn_lines = [ln for ln in err.splitlines() if ln.startswith("warning:")]
    assert len(warn_lines) == 1 and "(30 times)" in warn_lines[0], err
    code, out, err = run_cli("bake", path, "--vertices", tmp_path / "v2.npz", "--json")
    assert code == 0 and "warning:" not in err, err
    w = json.loads(out)["warnings"]
    assert len(w) == 1 and w[0]["count"] == 30 and w[0]["level"] == "warning", w
    code, out, err = run_cli("info", path, "--json")
    assert code == 0
    w = json.loads(out)["warnings"]
    assert len(w) == 1 and w[0]["count"] == 30, w


def test_exit_codes(tmp_path, run_cli):
    code, _, err = run_cli("info", "--bogus")
    assert code == 2 and err.startswith("error: "), (code, err)
    code, _, err = run_cli("info", tmp_path / "missing.glb")
    assert code == 1 and err.startswith("error: "), (code, err)


def test_error_and_warning_lines_escape_control_characters(tmp_path, run_cli):
    """A file cannot forge output lines: names are printed escaped."""
    from animbake.text import printable
    assert printable("a\x1b[31m\r\nerror: x\x00") == "a\\x1b[31m\\r\\nerror: x\\x00"
    assert printable("\ud800") == "\\ud800"
    code, _, err = run_cli("info", tmp_path / "x\x1b[2J\r\nerror: forged.glb")
    assert code == 1 and err.count("\n") == 1 and "\x1b" not in err, repr(err)


def test_a_command_imports_only_its_own_module():
    """Start-up: `animbake info` does not import the bake, render or GL code."""
    import subprocess
    import sys

    from helpers import SAMPLES
    code = ("import sys\nfrom animbake.cli import main\n"
            "try:\n    main(['info', sys.argv[1]])\nexcept SystemExit:\n    pass\n"
            "bad = sorted(m for m in sys.modules if m.startswith(('animbake.baking', "
            "'animbake.rendering', 'animbake.gl', 'moderngl', 'PIL')))\n"
            "print('LOADED', bad, file=sys.stderr)\n")
    r = subprocess.run([sys.executable, "-c", code, str(SAMPLES / "Fox.glb")],
                       capture_output=True, text=True, timeout=60)
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("LOADED")][0]
    assert line == "LOADED []", line
