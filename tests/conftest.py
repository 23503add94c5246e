import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent / "render"))


@pytest.fixture
def run_cli():
    """Run the animbake CLI in-process; returns (exit_code, stdout, stderr)."""
    from click.testing import CliRunner

    from animbake.cli import cli

    def run(*args):
        r = CliRunner().invoke(cli, [str(a) for a in args], catch_exceptions=False)
        return r.exit_code, r.stdout, r.stderr

    return run


@pytest.fixture
def gl():
    """The real headless EGL context; fails the test if a GL error is left set."""
    from animbake.gl.context import get_context
    ctx = get_context()  # no skip: CI installs Mesa's EGL, a missing GL is a failure
    assert ctx.error == "GL_NO_ERROR"
    yield ctx
    assert ctx.error == "GL_NO_ERROR", f"GL error left by the test: {ctx.error}"


@pytest.fixture
def kernels(request):
    """The kernel backend a test runs on (animbake.backend): modules that use
    it (``pytestmark = pytest.mark.usefixtures("kernels")``) run every test on
    the compiled kernels and again on their numpy oracles, the fallback of an
    install without a C compiler; ``@pytest.mark.compiled_only`` keeps a test
    that calls a C extension directly to the compiled run."""
    from animbake import backend
    with backend.use(request.param):
        yield request.param


def pytest_generate_tests(metafunc):
    if "kernels" in metafunc.fixturenames:
        only = metafunc.definition.get_closest_marker("compiled_only") is not None
        metafunc.parametrize("kernels", ["compiled"] if only else ["compiled", "numpy"],
                             indirect=True)
