"""The portable C path of every kernel against the numpy oracles, and bit for
bit against the vector path the wheel normally carries.

``-DANIMBAKE_PORTABLE`` builds the plain C99 code that compilers without the
GCC/Clang vector extensions and builtins (MSVC) get automatically; here gcc
builds it (through setuptools, as setup.py does) and tcc builds the very
same sources without any define: tcc has no GCC extensions, so this is the
check that nothing GCC-only is left outside the guards. Each build goes
into a temporary folder and is imported from there, in place of the
installed kernel (``animbake.backend.replace``).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import shutil
import subprocess
import sysconfig
from pathlib import Path

import numpy as np
import pytest

from animbake import backend
from animbake.anim import compiled as interp_compiled
from animbake.baking.keys import Tracks, refine_cubic, refine_linear
from animbake.evaluate import Evaluation, active_clip, frame_times
from animbake.io import load
from animbake.oracles import interp as interp_oracle
from animbake.oracles import lbs as lbs_oracle
from animbake.oracles import world as world_oracle
from animbake.skeleton import compiled as world_compiled
from animbake.skin import compiled as lbs_compiled
from animbake.skin.weights import normalize_weights
from gltfbuild import synthetic_rig
from helpers import ROOT, SAMPLE_FILES

#: kernel -> its C source in the source tree
SOURCES = {"lbs": "animbake/skin/_lbs.c", "world": "animbake/skeleton/_world.c",
           "interp": "animbake/anim/_interp.c", "refine": "animbake/baking/_refine.c",
           "resolve": "animbake/rendering/_resolve.c"}
LIMITED = ("Py_LIMITED_API", "0x030B0000")


def _load(name: str, path: Path):
    loader = importlib.machinery.ExtensionFileLoader(name, str(path))
    spec = importlib.util.spec_from_file_location(name, str(path), loader=loader)
    mod = importlib.util.module_from_spec(spec)
    loader.exec_module(mod)
    return mod


def _build_gcc(out: Path) -> dict:
    """Every kernel with -DANIMBAKE_PORTABLE, by setuptools' compiler (gcc here)."""
    from setuptools import Distribution, Extension
    from setuptools.command.build_ext import build_ext
    exts = [Extension(Path(src).stem, [str(ROOT / src)], py_limited_api=True,
                      define_macros=[("ANIMBAKE_PORTABLE", "1"), LIMITED],
                      extra_compile_args=["-O3", "-fno-math-errno"])
            for src in SOURCES.values()]
    cmd = build_ext(Distribution({"ext_modules": exts}))
    cmd.build_lib, cmd.build_temp = str(out), str(out / "tmp")
    cmd.ensure_finalized()
    cmd.run()
    return {k: _load(Path(src).stem, out / cmd.get_ext_filename(Path(src).stem))
            for k, src in SOURCES.items()}


def _build_tcc(out: Path) -> dict:
    """Every kernel by tcc, no define: it has no GCC extensions, so the sources
    must take the portable path by themselves."""
    inc = sysconfig.get_paths()["include"]
    mods = {}
    out.mkdir(parents=True, exist_ok=True)
    for k, src in SOURCES.items():
        so = out / f"{Path(src).stem}.abi3.so"
        r = subprocess.run(["tcc", "-shared", "-fPIC", "-o", str(so), f"-I{inc}",
                            f"-D{LIMITED[0]}={LIMITED[1]}", str(ROOT / src), "-lm"],
                           capture_output=True, text=True)
        assert r.returncode == 0, f"tcc cannot build {src}:\n{r.stderr}"
        mods[k] = _load(Path(src).stem, so)
    return mods


@pytest.fixture(scope="module", params=["gcc-portable", "tcc"])
def build(request, tmp_path_factory):
    """(name, {kernel: module}) of one portable build."""
    if request.param == "tcc":
        # scripts/system-deps.sh installs tcc; a machine without it fails here, loudly
        assert shutil.which("tcc"), "tcc not found: run scripts/system-deps.sh (apt-get install tcc)"
        return request.param, _build_tcc(tmp_path_factory.mktemp("tcc"))
    return request.param, _build_gcc(tmp_path_factory.mktemp("gcc"))


def _both(build, kernel, fn):
    """fn() on the installed (vector) build and on the portable one."""
    name, mods = build
    with backend.use("compiled"):
        a = fn()
        with backend.replace(kernel, mods[kernel]):
            b = fn()
    return a, b


def _equal(a, b, what):
    if isinstance(a, dict):
        assert list(a) == list(b), what
        for k in a:
            _equal(a[k], b[k], f"{what} {k}")
    elif isinstance(a, (tuple, list)):
        assert len(a) == len(b), what
        for i, (x, y) in enumerate(zip(a, b)):
            _equal(x, y, f"{what}[{i}]")
    elif isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, err_msg=what)  # NaN == NaN, bit for bit otherwise
    else:
        assert a == b, f"{what}: {a!r} != {b!r}"


IDS = lambda p: p.split("samples/")[-1]  # noqa: E731


def test_the_portable_build_is_really_another_module(build):
    name, mods = build
    for k, mod in mods.items():
        assert mod.__file__ != backend.kernel(k).__file__, f"{name} {k}: the installed module"


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_samples_portable_equals_vector_and_oracle(build, path):
    m = load(path)
    clip, _ = active_clip(m, "all")
    t = frame_times(clip.start, clip.end, 24) if clip is not None else np.zeros(1)
    rng = np.random.default_rng(5)
    tt = np.concatenate([t, rng.uniform(-1, (clip.end if clip else 0) + 1, 17)])
    if clip is not None:
        a, b = _both(build, "interp", lambda: interp_compiled.sample_clip(clip, tt))
        _equal(a, b, f"{build[0]} sample_clip {path}")
        want = interp_oracle.sample_clip(clip, tt)
        for k in want:
            np.testing.assert_allclose(b[k], want[k], rtol=0, atol=1e-12,
                                       err_msg=f"{build[0]} {path} {k} vs the oracle")
    ev = Evaluation.create(m, "all", t)
    a, b = _both(build, "world", lambda: world_compiled.world_matrices(m.rig, ev.pose))
    _equal(a, b, f"{build[0]} world_matrices {path}")
    want, wbad = world_oracle.world_matrices(m.rig, ev.pose)
    scale = np.abs(want).max(initial=1.0)
    assert np.abs(b[0] - want).max(initial=0) <= 1e-12 * scale and b[1] == wbad, path
    for si, s in enumerate(m.skins):
        a, b = _both(build, "world", lambda: world_compiled.joint_matrices(
            ev.world, s.joints, s.inverse_bind, True))
        _equal(a, b, f"{build[0]} joint_matrices {path} skin {si}")
    for inst in ev.instances:
        if inst.skin is None:
            continue
        smats = ev.skin_matrices(inst.skin)
        for p, prim in enumerate(m.meshes[inst.mesh].primitives):
            if prim.joints is None:
                continue
            w, _ = normalize_weights(prim.joints, prim.weights)
            nrm = prim.normals
            a, b = _both(build, "lbs", lambda: lbs_compiled.skin(prim.positions, nrm,
                                                                 prim.joints, w, smats))
            _equal(a, b, f"{build[0]} skin {path} node {inst.node} prim {p}")
            want = lbs_oracle.skin(prim.positions, nrm, prim.joints, w, smats)
            diag = float(np.ptp(want[0].reshape(-1, 3), axis=0).max()) or 1.0
            assert np.abs(b[0] - want[0]).max(initial=0) <= 1e-5 * diag, path
            other = np.ascontiguousarray(ev.world[::-1])
            nodes = np.asarray(m.skins[inst.skin].joints)
            ib = m.skins[inst.skin].inverse_bind
            pa = prim.positions.astype(np.float64)
            hist_a, hist_b = np.zeros(64, np.int64), np.zeros(64, np.int64)
            with backend.use("compiled"):
                a = lbs_compiled.vertex_error(pa, None, prim.joints, w, ev.world, other,
                                              nodes, ib, hist_a, 10.0)
                with backend.replace("lbs", build[1]["lbs"]):
                    b = lbs_compiled.vertex_error(pa, None, prim.joints, w, ev.world, other,
                                                  nodes, ib, hist_b, 10.0)
            _equal((a, hist_a), (b, hist_b), f"{build[0]} vertex_error {path}")


def test_synthetic_rig_portable_equals_vector(build, tmp_path):
    m = load(synthetic_rig(tmp_path / "rig.glb", vertices=3000, joints=40, influences=6))
    ev = Evaluation.create(m, "all", frame_times(0, 10, 12))
    s = m.skins[0]
    a, b = _both(build, "world", lambda: world_compiled.world_matrices(m.rig, ev.pose))
    _equal(a, b, "world")
    prim = m.meshes[0].primitives[0]
    w, _ = normalize_weights(prim.joints, prim.weights)
    smats = ev.skin_matrices(0)
    a, b = _both(build, "lbs", lambda: lbs_compiled.skin(prim.positions, prim.normals,
                                                         prim.joints, w, smats))
    _equal(a, b, "skin")
    a, b = _both(build, "world", lambda: world_compiled.joint_matrices(
        ev.world, s.joints, s.inverse_bind, True))
    _equal(a, b, "joint_matrices")


@pytest.mark.parametrize("rotation", [False, True])
def test_refine_portable_equals_vector(build, rotation):
    rng = np.random.default_rng(11)
    times, values = [], []
    for n in (2, 7, 300, 1000):
        times.append(np.cumsum(rng.uniform(0.01, 0.1, n)))
        if rotation:
            v = rng.normal(size=(n, 4)).cumsum(0) * 0.05 + [0, 0, 0, 1]
            values.append(v / np.linalg.norm(v, axis=1, keepdims=True))
        else:
            values.append(np.cumsum(rng.normal(0, 0.05, (n, 3)), 0))
    tr = Tracks.build(times, values, [1e-3, 1e-2, 1e-4, 3e-3], rotation)
    a, b = _both(build, "refine", lambda: refine_linear(tr))
    _equal(a, b, "LINEAR keys")
    a, b = _both(build, "refine", lambda: refine_cubic(tr))
    _equal(a, b, "CUBICSPLINE keys and tangents")
