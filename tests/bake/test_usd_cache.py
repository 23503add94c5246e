"""USD point caches, read back with pxr and compared to the npz."""

import numpy as np
import pytest

from animbake.baking.vertex_cache import VertexCacheOptions, write_vertex_cache
from animbake.evaluate import Evaluation, selection_times
from animbake.io import load
from helpers import ROOT, SAMPLE_FILES

pxr = pytest.importorskip("pxr", reason="usd-core is installed by make setup (test extra)")
from pxr import Usd, UsdGeom  # noqa: E402
from animbake.skin.deformer import deform

IDS = lambda p: p.split("samples/")[-1]  # noqa: E731


@pytest.mark.parametrize("ext", [".usdc", ".usda"])
@pytest.mark.parametrize("path", [p for p in SAMPLE_FILES if "blender-io" not in p] +
                         [p for p in SAMPLE_FILES if "blender-io" in p][:2], ids=IDS)
def test_usd_reads_back_equal_to_the_npz(path, ext, tmp_path):
    m = load(path)
    anim = "all" if m.clips else "0"
    opts = VertexCacheOptions(fps=12, animation=anim, device="cpu", chunk_bytes=1 << 15)
    write_vertex_cache(m, opts, str(tmp_path / "v.npz"))
    r = write_vertex_cache(m, opts, str(tmp_path / f"v{ext}"))
    z = np.load(tmp_path / "v.npz")
    st = Usd.Stage.Open(str(tmp_path / f"v{ext}"))
    assert st.GetTimeCodesPerSecond() == 12 and st.GetFramesPerSecond() == 12
    tc = z["times"] * 12
    assert st.GetStartTimeCode() == pytest.approx(tc[0])
    assert st.GetEndTimeCode() == pytest.approx(tc[-1])
    assert UsdGeom.GetStageUpAxis(st) == "Y"
    meshes = [p for p in st.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == r.primitives == len(z.files) - 1
    ev = Evaluation.create(m, anim, selection_times(m, anim, 12))
    normals = {}
    for inst in ev.instances:
        for p, d in enumerate(deform(ev, inst)):
            normals[f"node{inst.node}_prim{p}"] = d.normals
    for prim in meshes:
        key = prim.GetCustomDataByKey("animbake:name")
        node = prim.GetCustomDataByKey("animbake:node")
        name = m.rig.names[node]
        if name:
            assert prim.GetParent().GetName().startswith(pxr.Tf.MakeValidIdentifier(name))
        mesh = UsdGeom.Mesh(prim)
        want = z[key]
        pts = mesh.GetPointsAttr()
        assert len(pts.GetTimeSamples()) == want.shape[0], key
        for k in range(0, want.shape[0], max(1, want.shape[0] // 7)):
            got = np.asarray(pts.Get(float(tc[k])), np.float32)
            assert np.array_equal(got, want[k]), f"{key} frame {k}: points differ"
            if normals[key] is not None:
                n = np.asarray(mesh.GetNormalsAttr().Get(float(tc[k])), np.float32)
                assert np.array_equal(n, normals[key][k]), f"{key} frame {k}: normals differ"
        counts = np.asarray(mesh.GetFaceVertexCountsAttr().Get())
        assert (counts == 3).all()
        idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get())
        assert idx.size == 3 * counts.size and (idx < want.shape[1]).all()


def test_usd_topology_and_st_of_cesiumman(tmp_path):
    m = load(str(ROOT / "samples" / "CesiumMan.glb"))
    write_vertex_cache(m, VertexCacheOptions(fps=5), str(tmp_path / "c.usd"))
    st = Usd.Stage.Open(str(tmp_path / "c.usd"))
    prim = m.meshes[0].primitives[0]
    mesh = next(UsdGeom.Mesh(p) for p in st.Traverse() if p.IsA(UsdGeom.Mesh))
    idx = np.asarray(mesh.GetFaceVertexIndicesAttr().Get())
    assert np.array_equal(idx, prim.indices.astype(np.int64)), "faces in glTF order"
    st_ = UsdGeom.PrimvarsAPI(mesh).GetPrimvar("st")
    uv = np.asarray(st_.Get(), np.float32)
    np.testing.assert_array_equal(uv[:, 0], prim.texcoords[0][:, 0])
    np.testing.assert_allclose(uv[:, 1], 1 - prim.texcoords[0][:, 1], atol=1e-7)
    assert st_.GetInterpolation() == "vertex"
    with open(tmp_path / "c.usd", "rb") as f:
        assert f.read(8) == b"PXR-USDC", ".usd is written as crate"


def test_missing_usd_core_is_a_clear_error(tmp_path, run_cli, monkeypatch):
    import builtins
    real = builtins.__import__

    def no_pxr(name, *a, **k):
        if name == "pxr" or name.startswith("pxr."):
            raise ImportError("no pxr")
        return real(name, *a, **k)
    monkeypatch.setattr(builtins, "__import__", no_pxr)
    from helpers import assert_clean_error
    code, out, err = run_cli("bake", str(ROOT / "samples" / "CesiumMan.glb"), "--vertices",
                             tmp_path / "v.usdc")
    assert_clean_error(code, out, err, "pip install 'animbake[usd]'")
    assert not list(tmp_path.iterdir())
