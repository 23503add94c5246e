"""The compiled CPU deformer and the GPU deformer against the numpy oracle."""

import numpy as np
import pytest

from animbake import defaults
from animbake.evaluate import Evaluation, frame_times, selection_times
from animbake.io import load
from animbake.skin import compiled
from animbake.skin.deformer import CpuDeformer, GpuDeformer, make_deformer
from gltfbuild import synthetic_rig
from helpers import SAMPLE_FILES
from animbake.oracles.lbs import deform as deform_oracle
from animbake.skin.deformer import deform

# every test on the compiled kernels and on their numpy oracles (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernels")

IDS = lambda p: p.split("samples/")[-1]  # noqa: E731


def _diag(arrays):
    pts = np.concatenate([a.reshape(-1, 3) for a in arrays if a.size])
    return float(np.linalg.norm(pts.max(0) - pts.min(0))) or 1.0


def _compare(ev, tol_rel, devices=("cpu",), normals=True):
    want = {}
    for inst in ev.instances:
        for p, d in enumerate(deform_oracle(ev, inst, normals)):
            want[(inst.node, p)] = d
    diag = _diag([d.positions for d in want.values()])
    checked = 0
    for dev in devices:
        with make_deformer(dev, ev.model) as d:
            for inst, prims in d.deform(ev, normals=normals):
                for p, got in enumerate(prims):
                    w = want[(inst.node, p)]
                    assert got.positions.shape == w.positions.shape
                    err = float(np.abs(got.positions - w.positions).max(initial=0)) / diag
                    assert err <= tol_rel, (f"{dev} node {inst.node} prim {p}: positions off by "
                                            f"{err:.2e} of the bbox diagonal (allowed {tol_rel})")
                    if normals and w.normals is not None:
                        assert got.normals is not None, f"{dev}: normals missing"
                        nerr = float(np.abs(got.normals - w.normals).max(initial=0))
                        assert nerr <= 1e-4 if dev == "cpu" else nerr <= 2e-3, \
                            f"{dev} node {inst.node} prim {p}: normals off by {nerr:.2e}"
                    checked += got.positions.size
    return checked


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_compiled_equals_oracle_on_every_sample(path):
    m = load(path)
    ev = Evaluation.create(m, "all" if m.clips else None, selection_times(m, "all", 30))
    assert _compare(ev, 1e-6) > 0


@pytest.mark.compiled_only
@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_gpu_equals_oracle_on_every_sample(path, gl):
    m = load(path)
    ev = Evaluation.create(m, "all" if m.clips else None, selection_times(m, "all", 10))
    assert _compare(ev, defaults.GPU_CPU_REL_TOL, devices=("gpu",)) > 0


@pytest.mark.parametrize("joints,influences", [(600, 12), (65, 4), (600, 16)])
def test_compiled_and_gpu_equal_oracle_on_synthetic_rigs(tmp_path, joints, influences, gl):
    path = synthetic_rig(str(tmp_path / "r.glb"), vertices=3000, joints=joints,
                         influences=influences, keys=12, duration=2.0, seed=joints + influences)
    m = load(path)
    ev = Evaluation.create(m, "0", frame_times(0, 2.0, 12))
    assert _compare(ev, 1e-6) == ev.times.size * 3000 * 3
    assert _compare(ev, defaults.GPU_CPU_REL_TOL, devices=("gpu",)) > 0


@pytest.mark.compiled_only
def test_twenty_thousand_joints_gpu_equals_cpu(tmp_path, gl):
    """The joint texture is 2-D, so 20,000 joints fit the GL's height limit."""
    path = synthetic_rig(str(tmp_path / "big.glb"), vertices=4000, joints=20000, influences=4,
                         keys=3, duration=1.0, seed=5, branching=50)
    m = load(path)
    assert 20000 > int(gl.info["GL_MAX_TEXTURE_SIZE"]), "the old 6 x J layout would not fit"
    ev = Evaluation.create(m, "0", frame_times(0, 1.0, 3))
    assert _compare(ev, defaults.GPU_CPU_REL_TOL, devices=("gpu", "cpu"), normals=False) > 0


def test_kernel_reports_first_overflowing_vertex():
    pos = np.ones((4, 3), np.float32)
    j = np.zeros((4, 4), np.uint32)
    w = np.zeros((4, 4), np.float32)
    w[:, 0] = 1
    m = np.tile(np.eye(4), (3, 1, 1, 1))
    m[2, 0, 0, 0] = 3e38     # frame 2: x = 3e38 * 1 + ... fits; scale pushes it over:
    m[2, 0, 0, 1] = 3e38     # 6e38 > float32 max
    _, _, bad = compiled.skin(pos, None, j, w, m)
    assert bad == (2, 0), f"first overflow at frame 2, vertex 0; got {bad}"
    m[2, 0, 0, 1] = 0
    assert compiled.skin(pos, None, j, w, m)[2] is None


@pytest.mark.compiled_only
def test_kernel_splits_frames_over_threads_identically(monkeypatch, tmp_path):
    path = synthetic_rig(str(tmp_path / "r.glb"), vertices=2000, joints=30, keys=10)
    m = load(path)
    ev = Evaluation.create(m, "0", frame_times(0, 10, 3))
    inst = ev.instances[0]
    monkeypatch.setenv("ANIMBAKE_THREADS", "1")
    one = deform(ev, inst)[0]
    monkeypatch.setenv("ANIMBAKE_THREADS", "3")
    three = deform(ev, inst)[0]
    assert np.array_equal(one.positions, three.positions)
    assert np.array_equal(one.normals, three.normals)


def test_deformers_share_the_interface_and_skinning_switch():
    m = load(SAMPLE_FILES[0])
    assert CpuDeformer(m).device == "cpu" and issubclass(GpuDeformer, CpuDeformer.__mro__[1])
    from animbake.errors import UsageError
    with pytest.raises(UsageError, match="--skinning"):
        make_deformer("cpu", m, skinning="nope")


@pytest.mark.compiled_only
def test_render_with_twenty_thousand_joints(tmp_path, gl):
    """`render` used to fail with GL_INVALID_VALUE at 20,000 joints; shader
    skinning now draws the same image as CPU skinning + upload."""
    from animbake.rendering.renderer import RenderOptions, Renderer
    path = synthetic_rig(str(tmp_path / "big.glb"), vertices=4000, joints=20000, influences=4,
                         keys=3, duration=1.0, seed=5, branching=50)
    m = load(path)
    ev = Evaluation.create(m, "0", frame_times(0.5, 0.5, 1))
    imgs = []
    for cpu_skin in (False, True):
        r = Renderer(m, ev, RenderOptions(width=64, height=64, samples=0, cpu_skinning=cpu_skin))
        imgs.append(r.render(0).astype(int))
    assert gl.error == "GL_NO_ERROR"
    assert (imgs[0][..., 0] > 100).sum() > 200, "the (light grey) mesh is drawn"
    diff = np.abs(imgs[0] - imgs[1])
    assert (diff > 8).mean() < 0.01, f"{(diff > 8).mean():.3%} of pixels differ"


@pytest.mark.compiled_only
def test_nothing_in_skin_imports_render_or_moderngl():
    import ast
    from pathlib import Path
    import animbake.skin
    for f in Path(animbake.skin.__file__).parent.glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                names = [node.module or ""]
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for n in names:
                assert "render" not in n.split(".") and n != "moderngl", f"{f.name} imports {n}"
