"""The OpenGL backend choice per platform (animbake/platforms.py), a pure function of
``sys.platform`` and the environment: EGL on Linux, CGL on macOS, WGL on
Windows, ANIMBAKE_GL_BACKEND to override; and the error that names what to
install when no context can be made."""

import subprocess
import sys

import pytest

from animbake.errors import UsageError
from animbake.platforms import ENV, choose_backend, family, how_to_get_gl
from helpers import SAMPLES, assert_clean_error, cli_env

CASES = [
    # platform, ANIMBAKE_GL_BACKEND, backend, create_standalone_context kwargs
    ("linux", None, "egl", {"backend": "egl"}),
    ("linux", "", "egl", {"backend": "egl"}),
    ("linux", "auto", "egl", {"backend": "egl"}),
    ("linux", "egl", "egl", {"backend": "egl"}),
    ("linux", "x11", "x11", {}),
    ("freebsd14", None, "egl", {"backend": "egl"}),
    ("darwin", None, "cgl", {}),
    ("darwin", "auto", "cgl", {}),
    ("darwin", "cgl", "cgl", {}),
    ("win32", None, "wgl", {}),
    ("win32", "wgl", "wgl", {}),
    ("cygwin", None, "wgl", {}),
]


@pytest.mark.parametrize("platform,value,name,kwargs", CASES)
def test_choice_per_platform(platform, value, name, kwargs):
    env = {} if value is None else {ENV: value}
    assert choose_backend(platform, env) == (name, kwargs), (platform, value)


@pytest.mark.parametrize("platform,value,says", [
    ("linux", "cgl", "must be auto or egl or x11 on Linux"),
    ("linux", "EGL", "must be auto or egl or x11 on Linux"),
    ("darwin", "egl", "must be auto or cgl on macOS"),
    ("darwin", "wgl", "must be auto or cgl on macOS"),
    ("win32", "egl", "must be auto or wgl on Windows"),
    ("win32", "opengl", "must be auto or wgl on Windows"),
])
def test_a_backend_the_platform_lacks_is_a_usage_error(platform, value, says):
    with pytest.raises(UsageError) as e:
        choose_backend(platform, {ENV: value})
    assert str(e.value) == f"{ENV}={value!r}: {says}"


def test_what_to_install_names_the_platform():
    assert family("linux") == "linux" and family("darwin") == "darwin" and family("win32") == "win32"
    assert "apt-get install libegl1" in how_to_get_gl("linux", "egl")
    assert "CGL" in how_to_get_gl("darwin", "cgl")
    assert "GPU vendor's driver" in how_to_get_gl("win32", "wgl")
    assert "DISPLAY" in how_to_get_gl("linux", "x11")


def test_no_context_error_names_what_to_install(tmp_path):
    """x11 without a display fails here (no DISPLAY): one clean error line that
    names the backend and what to do, and render exits 1."""
    env = cli_env(ANIMBAKE_GL_BACKEND="x11")
    env.pop("DISPLAY", None)
    r = subprocess.run([sys.executable, "-m", "animbake", "render", str(SAMPLES / "Fox.glb"),
                        "--time", "0.5", "-o", str(tmp_path / "f.png")],
                       capture_output=True, text=True, env=env, timeout=120)
    assert_clean_error(r.returncode, r.stdout, r.stderr, contains="context via x11")
    assert "DISPLAY" in r.stderr and not (tmp_path / "f.png").exists()


def test_the_default_on_this_machine_is_a_real_context(gl):
    """The context the tests use came from the choice above (EGL on Linux)."""
    name, _ = choose_backend(sys.platform, {})
    assert name == {"linux": "egl", "darwin": "cgl", "win32": "wgl"}[family(sys.platform)]
    assert gl.version_code >= 330
