"""What a new user meets first: bare ``animbake``, ``-V``/``--version``,
environment variables, ``info -`` and the kernels named in ``info --json``."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import click
import pytest

from animbake import backend, environment, parallel
from animbake.errors import UsageError
from helpers import SAMPLES, assert_clean_error, cli_env

FOX = SAMPLES / "Fox.glb"
ANIMBAKE = [sys.executable, "-m", "animbake"]


def _run(args, env=None, **kw):
    r = subprocess.run(ANIMBAKE + [str(a) for a in args], capture_output=True,
                       env=cli_env(**(env or {})), timeout=120, **kw)
    return r.returncode, r.stdout, r.stderr.decode()


def test_bare_animbake_prints_the_help_and_exits_0():
    code, out, err = _run([])
    out = out.decode()
    assert code == 0, f"exit {code} with click {click.__version__}: {err}"
    assert err == "", f"nothing on stderr: {err!r}"
    assert out.startswith("Usage: animbake"), out[:200]
    for cmd in ("info", "bake", "render", "curves", "batch", "retarget", "attach"):
        assert f"\n  {cmd} " in out, f"{cmd} missing from the help"
    assert "\n  -V, --version" in out


def test_bare_animbake_in_process_too(run_cli):
    code, out, err = run_cli()
    assert code == 0 and out.startswith("Usage: ") and "Commands:" in out and err == "", \
        (code, out[:100], err)


@pytest.mark.parametrize("flag", ["-V", "--version"])
def test_version_names_the_kernels(flag):
    code, out, err = _run([flag])
    import animbake
    assert code == 0 and err == "", err
    py = ".".join(map(str, sys.version_info[:3]))
    assert out.decode() == f"animbake {animbake.__version__} (kernels: compiled; Python {py})\n"
    code, out, err = _run([flag], {"ANIMBAKE_BACKEND": "numpy"})
    assert code == 0 and "(kernels: numpy;" in out.decode(), (out, err)


BAD = [
    ("ANIMBAKE_THREADS", "abc", "must be a whole number of threads from 1 to 1024"),
    ("ANIMBAKE_THREADS", "0", "must be a whole number of threads from 1 to 1024"),
    ("ANIMBAKE_THREADS", "-3", "must be a whole number of threads from 1 to 1024"),
    ("ANIMBAKE_THREADS", "4.5", "must be a whole number of threads from 1 to 1024"),
    ("ANIMBAKE_THREADS", "99999", "must be a whole number of threads from 1 to 1024"),
    ("ANIMBAKE_BACKEND", "fast", "must be one of auto, compiled, numpy"),
    ("ANIMBAKE_BACKEND", "NUMPY", "must be one of auto, compiled, numpy"),
    ("ANIMBAKE_GL_BACKEND", "wgl", "must be auto or egl or x11 on Linux"),
    ("ANIMBAKE_GL_BACKEND", "vulkan", "must be auto or egl or x11 on Linux"),
    ("ANIMBAKE_DEBUG", "yes", "must be 0 or 1"),
]


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the GL values are Linux's")
@pytest.mark.parametrize("var,value,accepts", BAD, ids=[f"{v}={x}" for v, x, _ in BAD])
def test_a_bad_environment_value_is_a_usage_error(var, value, accepts, tmp_path):
    out = tmp_path / "v.npz"
    code, o, err = _run(["bake", FOX, "-a", "Walk", "--fps", "5", "--vertices", out,
                         "--device", "cpu"], {var: value})
    assert_clean_error(code, o.decode(), err, contains=f"{var}={value!r}: {accepts}",
                       exit_code=2)
    assert not out.exists(), "nothing written before the check"


def test_good_environment_values_pass():
    environment.check({"ANIMBAKE_THREADS": "3", "ANIMBAKE_BACKEND": "numpy",
                       "ANIMBAKE_GL_BACKEND": "auto", "ANIMBAKE_DEBUG": "0"}, "linux")
    environment.check({"ANIMBAKE_GL_BACKEND": "cgl"}, "darwin")
    environment.check({"ANIMBAKE_GL_BACKEND": "wgl"}, "win32")
    environment.check({}, "linux")
    assert parallel.parse_threads(" 7 ") == 7 and parallel.parse_threads("") is None
    assert backend.parse(None) == "auto" and backend.parse("compiled") == "compiled"
    assert environment.parse_debug("1") and not environment.parse_debug("0")
    with pytest.raises(UsageError, match="ANIMBAKE_GL_BACKEND='egl': must be auto or cgl on macOS"):
        environment.check({"ANIMBAKE_GL_BACKEND": "egl"}, "darwin")


def test_threads_variable_sets_the_pool(monkeypatch):
    monkeypatch.setenv("ANIMBAKE_THREADS", "3")
    assert parallel.threads() == 3
    monkeypatch.setenv("ANIMBAKE_THREADS", "x")
    with pytest.raises(UsageError, match="ANIMBAKE_THREADS='x'"):
        parallel.threads()


@pytest.mark.parametrize("name", ["Fox.glb", "MorphStressTest.gltf", "SimpleSkin.gltf"])
def test_info_reads_standard_input(name):
    path = SAMPLES / name
    code, want, err = _run(["info", "--json", path])
    assert code == 0, err
    code, got, err = _run(["info", "--json", "-"], stdin=open(path, "rb"))
    assert code == 0, err
    a, b = json.loads(want), json.loads(got)
    for d in (a, b):
        d.pop("file", None), d.pop("path", None), d.pop("size", None)
    assert {k: v for k, v in a.items() if k not in ("file", "gl", "device")} == \
        {k: v for k, v in b.items() if k not in ("file", "gl", "device")}
    code, text, err = _run(["info", "-"], stdin=open(path, "rb"))
    assert code == 0 and text.decode().startswith("<stdin>"), (text[:80], err)


def test_info_stdin_resolves_relative_buffers_against_the_current_folder():
    folder = SAMPLES / "blender-io" / "01_cs_morph"
    with open(folder / "01_cs_morph.gltf", "rb") as f:
        code, out, err = _run(["info", "-"], stdin=f, cwd=folder)
    assert code == 0, err
    with open(folder / "01_cs_morph.gltf", "rb") as f:
        code, out, err = _run(["info", "-"], stdin=f, cwd=SAMPLES)
    assert_clean_error(code, out.decode(), err, contains="<stdin>: buffers[0]")


def test_info_stdin_empty_and_broken():
    code, out, err = _run(["info", "-"], stdin=subprocess.DEVNULL)
    assert_clean_error(code, out.decode(), err, contains="<stdin>: empty")
    r = subprocess.run(ANIMBAKE + ["info", "-"], input=b"glTF\x02\x00\x00\x00garbage",
                       capture_output=True, env=cli_env(), timeout=60)
    assert_clean_error(r.returncode, r.stdout.decode(), r.stderr.decode(), contains="<stdin>")


@pytest.mark.skipif(sys.platform == "win32", reason="no pseudo-terminals on Windows")
def test_info_stdin_from_a_terminal_is_a_usage_error():
    import pty
    master, slave = pty.openpty()
    try:
        r = subprocess.run(ANIMBAKE + ["info", "-"], stdin=slave, capture_output=True,
                           env=cli_env(), timeout=60)
    finally:
        os.close(slave)
        os.close(master)
    assert_clean_error(r.returncode, r.stdout.decode(), r.stderr.decode(),
                       contains="standard input is a terminal", exit_code=2)


def test_info_json_names_the_backend():
    for be in ("compiled", "numpy"):
        code, out, err = _run(["info", "--json", FOX], {"ANIMBAKE_BACKEND": be})
        assert code == 0, err
        d = json.loads(out)["backend"]
        assert d["kernels"] == be and d["each"] == {k: be for k in backend.KERNELS}, d
