"""The sdist and the wheel as a user gets them: built from a copy of the tree
(nothing written into the checkout), carrying the licences, one cp311-abi3
wheel, and an sdist that installs and runs without a C compiler
(``CC=/nonexistent/cc``) on the numpy fallback.

Builds use this environment's setuptools (``--no-isolation``, no download);
the no-compiler venv sees this environment's packages through a ``.pth``
path line (so its dependencies come without a download) but has its own
site-packages, where animbake is installed from the sdist.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

from animbake import backend
from helpers import ROOT, SAMPLES

FOX = str(SAMPLES / "Fox.glb")


def _git_files() -> list[str]:
    r = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=ROOT,
                       capture_output=True, check=True)
    return [f for f in r.stdout.decode().split("\0") if f and (ROOT / f).is_file()]


def _status() -> str:
    return subprocess.run(["git", "status", "--porcelain", "--ignored=matching"], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout


@pytest.fixture(scope="module")
def dist(tmp_path_factory):
    """(sdist, wheel) built from a copy of the tree."""
    before = _status()
    work = tmp_path_factory.mktemp("dist")
    src = work / "src"
    for f in _git_files():
        (src / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / f, src / f)
    r = subprocess.run([sys.executable, "-m", "build", "--no-isolation", "--outdir",
                        str(work / "out"), str(src)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert _status() == before, "the build wrote into the checkout"
    (sdist,) = (work / "out").glob("*.tar.gz")
    (wheel,) = (work / "out").glob("*.whl")
    return sdist, wheel, src


def test_the_wheel_is_one_abi3_wheel_for_every_python_from_311(dist):
    _, wheel, _ = dist
    tag = wheel.name.split("-", 2)[2]
    assert tag.startswith("cp311-abi3-"), wheel.name
    names = zipfile.ZipFile(wheel).namelist()
    sos = sorted(n for n in names if n.endswith(".so"))
    want = sorted(m.replace(".", "/") + ".abi3.so" for m in backend.KERNELS.values())
    assert sos == want, f"the wheel's kernels {sos}, not {want}"
    for f in ("skinning.glsl", "dqs.glsl", "deform.vert", "mesh.vert", "mesh.frag", "grid.vert",
              "grid.frag"):
        assert f"animbake/shaders/{f}" in names, f"the wheel lacks the shader {f}"
    assert "animbake/oracles/lbs.py" in names


def test_the_licences_travel_in_the_sdist_and_the_wheel(dist):
    sdist, wheel, _ = dist
    names = zipfile.ZipFile(wheel).namelist()
    info = next(n.split("/")[0] for n in names if n.endswith(".dist-info/METADATA"))
    for f in ("LICENSE", "samples/LICENSES.md"):
        assert f"{info}/licenses/{f}" in names, f"{f} not in the wheel: {names[-12:]}"
    meta = zipfile.ZipFile(wheel).read(f"{info}/METADATA").decode()
    assert "License-Expression: MIT" in meta.splitlines(), meta[:600]
    assert zipfile.ZipFile(wheel).read(f"{info}/licenses/LICENSE").startswith(b"MIT License")
    with tarfile.open(sdist) as t:
        members = {m.name.split("/", 1)[1] for m in t.getmembers() if "/" in m.name}
    for f in ("LICENSE", "samples/LICENSES.md", "samples/Fox.glb", "tests/conftest.py",
              "animbake/skin/_lbs.c", "animbake/anim/_interp.c", "shaders/skinning.glsl",
              "MANIFEST.in", "setup.py"):
        assert f in members, f"{f} not in the sdist"
    assert not any(m.endswith(".so") or "node_modules" in m for m in members)


def _venv_without_compiler(tmp_path: Path) -> Path:
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    site = Path(subprocess.run([str(venv / "bin" / "python"), "-c",
                                "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                               capture_output=True, text=True, check=True).stdout.strip())
    # a path line: this environment's packages (pip, setuptools, numpy, ...) after
    # the venv's own; its .pth files (an editable animbake) are not run
    (site / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return venv


def test_the_sdist_installs_and_runs_without_a_compiler(dist, tmp_path):
    sdist, _, _ = dist
    venv = _venv_without_compiler(tmp_path)
    py = venv / "bin" / "python"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "ANIMBAKE_BACKEND")}
    env["CC"] = "/nonexistent/cc"
    r = subprocess.run([str(py), "-m", "pip", "install", "--no-build-isolation", "--no-deps",
                        "-v", str(sdist)], capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "could not build the compiled kernels" in r.stdout + r.stderr, "the build says why"
    run = tmp_path / "run"  # a folder with no animbake/ in it
    run.mkdir()
    where = subprocess.run([str(py), "-c", "import animbake, sys; print(animbake.__file__); "
                            "print(sys.prefix)"], capture_output=True, text=True, cwd=run,
                           env=env, check=True).stdout.split()
    assert where[0].startswith(where[1]) and "site-packages" in where[0], where
    pkg = Path(where[0]).parent
    assert not list(pkg.rglob("*.so")), "no compiled kernel was built"

    animbake = str(venv / "bin" / "animbake")
    v = subprocess.run([animbake, "--version"], capture_output=True, text=True, cwd=run, env=env)
    assert v.returncode == 0 and "(kernels: numpy;" in v.stdout, (v.stdout, v.stderr)
    out = run / "v.npz"
    b = subprocess.run([animbake, "bake", FOX, "-a", "Walk", "--fps", "8", "--vertices",
                        str(out), "--device", "cpu"], capture_output=True, text=True, cwd=run,
                       env=env, timeout=300)
    assert b.returncode == 0, b.stderr
    notes = [ln for ln in b.stderr.splitlines() if "compiled kernels are not installed" in ln]
    assert len(notes) == 1 and notes[0].startswith("note: "), b.stderr
    assert out.stat().st_size > 0
    c = subprocess.run([animbake, "info", FOX], capture_output=True, text=True, cwd=run,
                       env={**env, "ANIMBAKE_BACKEND": "compiled"}, timeout=120)
    assert c.returncode == 1 and c.stderr.startswith("error: ANIMBAKE_BACKEND=compiled"), c.stderr


def test_a_wheel_build_can_require_the_kernels(dist, tmp_path):
    """ANIMBAKE_REQUIRE_KERNELS=1 (the wheel builds): no compiler is an error,
    not a wheel without kernels."""
    _, _, src = dist
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "-b", str(tmp_path / "b"),
                        "-t", str(tmp_path / "t")], cwd=src, capture_output=True, text=True,
                       env={**env, "CC": "/nonexistent/cc", "ANIMBAKE_REQUIRE_KERNELS": "1"},
                       timeout=300)
    assert r.returncode != 0, r.stdout + r.stderr
    assert "ANIMBAKE_REQUIRE_KERNELS=1 and the compiled kernels did not build" in r.stderr
    assert not list((tmp_path / "b").rglob("*.so")) if (tmp_path / "b").exists() else True
    r = subprocess.run([sys.executable, "setup.py", "-q", "build_ext", "-b", str(tmp_path / "c")],
                       cwd=src, capture_output=True, text=True,
                       env={**env, "ANIMBAKE_REQUIRE_KERNELS": "yes"}, timeout=300)
    assert r.returncode != 0 and "ANIMBAKE_REQUIRE_KERNELS='yes': must be 0 or 1" in r.stderr
