import os
import sys
from pathlib import Path

import pytest

TESTS = Path(__file__).resolve().parent
ROOT = TESTS.parent
SAMPLES = ROOT / "samples"
sys.path.insert(0, str(TESTS))

#: every sample model bundled in samples/ (tests use these, never ../shared)
SAMPLE_FILES = sorted(
    [str(p) for p in SAMPLES.glob("*.gl*")] + [str(p) for p in SAMPLES.glob("blender-io/*/*.gltf")]
)


@pytest.fixture
def run_cli():
    """Run the animbake CLI in-process; returns (exit_code, stdout, stderr)."""
    from click.testing import CliRunner

    from animbake.cli import cli

    def run(*args):
        r = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
        return r.exit_code, r.stdout, r.stderr

    return run


def assert_clean_error(code, out, err, contains=None):
    """Exit 1, exactly one 'error: ...' line on stderr, no traceback."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 1, f"exit {code}, stderr: {err!r}"
    assert "Traceback" not in err and "Traceback" not in out
    assert lines and lines[-1].startswith("error: "), f"stderr: {err!r}"
    assert sum(ln.startswith("error:") for ln in lines) == 1, f"stderr: {err!r}"
    assert "internal error" not in err, err
    if contains:
        assert contains in lines[-1], f"{contains!r} not in {lines[-1]!r}"
