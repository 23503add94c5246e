"""Shared test helpers (importable from any test module)."""

from pathlib import Path

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
SAMPLES = ROOT / "samples"

#: every sample model bundled in samples/ (tests use these, never ../shared)
SAMPLE_FILES = sorted(
    [str(p) for p in SAMPLES.glob("*.gl*")] + [str(p) for p in SAMPLES.glob("blender-io/*/*.gltf")]
)


def assert_clean_error(code, out, err, contains=None, exit_code=1):
    """Exit 1 (bad input; 2 for usage errors), exactly one 'error: ...' line on stderr, no traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == exit_code, f"exit {code}, stderr: {err!r}"
    assert "Traceback" not in err and "Traceback" not in out
    assert lines and lines[-1].startswith("error: "), f"stderr: {err!r}"
    assert sum(ln.startswith("error:") for ln in lines) == 1, f"stderr: {err!r}"
    assert "internal error" not in err, err
    if contains:
        assert contains in lines[-1], f"{contains!r} not in {lines[-1]!r}"


def run_with_tty_stderr(argv, **kw):
    """Run ``argv`` with stderr on a pseudo-terminal (as a user's shell would);
    returns (exit code, everything written to stderr as text). Extra keyword
    arguments go to :func:`subprocess.run` (cwd, timeout)."""
    import os
    import pty
    import subprocess

    master, slave = pty.openpty()
    p = subprocess.run([str(a) for a in argv], stderr=slave, stdout=subprocess.DEVNULL, **kw)
    os.close(slave)
    out = b""
    while True:
        try:
            chunk = os.read(master, 65536)
        except OSError:  # EIO: the terminal's other side is closed
            break
        if not chunk:
            break
        out += chunk
    os.close(master)
    return p.returncode, out.decode(errors="replace")


def cli_env(**extra):
    """The environment for ``python -m animbake`` in a subprocess: this
    process's, with ``PYTHONPATH`` leading to the animbake the tests import
    (a source tree, or the installed package), and ``extra`` variables."""
    import os

    import animbake
    env = dict(os.environ)
    pkg_parent = str(Path(animbake.__file__).resolve().parent.parent)
    env["PYTHONPATH"] = os.pathsep.join([pkg_parent] + [p for p in [env.get("PYTHONPATH")] if p])
    env.update({k: str(v) for k, v in extra.items()})
    return env
