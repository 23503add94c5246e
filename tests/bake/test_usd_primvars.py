"""USD point caches: exact frame time codes, and COLOR_0 / every TEXCOORD_n as
primvars, read back with pxr."""

import numpy as np
import pytest

from animbake.baking.usd_cache import time_codes
from animbake.baking.vertex_cache import VertexCacheOptions, write_vertex_cache
from animbake.io import load
from gltfbuild import Builder

pxr = pytest.importorskip("pxr", reason="usd-core is installed by make setup (test extra)")
from pxr import Usd, UsdGeom  # noqa: E402

FPS = 24
FRAMES = 545


def _quad(path, colors=True, alpha=True, end=FRAMES / FPS):
    """A quad moved by a translation track ending at ``end`` s (stored as float32),
    with COLOR_0 (RGBA unsigned bytes, normalised) and two UV sets."""
    b = Builder()
    pos = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], np.float32)
    attrs = {"POSITION": b.accessor(pos, minmax=True),
             "TEXCOORD_0": b.accessor(np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32)),
             "TEXCOORD_1": b.accessor(np.array([[.1, .2], [.3, .4], [.5, .6], [.7, .8]],
                                               np.float32))}
    rgba = np.array([[255, 0, 0, 255], [0, 255, 0, 128], [0, 0, 255, 0], [51, 102, 153, 255]],
                    np.uint8)
    if not alpha:
        rgba[:, 3] = 255
    if colors:
        attrs["COLOR_0"] = b.accessor(rgba, normalized=True)
    b.doc["meshes"] = [{"primitives": [{"attributes": attrs, "indices": b.accessor(
        np.array([0, 1, 2, 0, 2, 3], np.uint16))}]}]
    b.doc["nodes"] = [{"name": "quad", "mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.doc["scene"] = 0
    b.animation([(0, "translation", [0.0, end], [[0, 0, 0], [0, 2, 0]], "LINEAR")])
    return b.save(path), rgba.astype(np.float64) / 255


def test_time_codes_are_whole_frames():
    t = np.minimum(np.arange(FRAMES + 1) / FPS, np.float32(FRAMES / FPS))
    assert float(np.float32(FRAMES / FPS)) * FPS != FRAMES, "no test: the end is exact"
    tc = time_codes(t, FPS)
    assert tc.tolist() == [float(k) for k in range(FRAMES + 1)]
    # from a start of 1.5 s: 36, 37, ...; a clip end between frames keeps its own time
    t = np.minimum(1.5 + np.arange(4) / FPS, 1.5 + 2.5 / FPS)
    assert time_codes(t, FPS).tolist() == [36.0, 37.0, 38.0, pytest.approx(38.5)]


@pytest.mark.parametrize("ext", [".usdc", ".usda"])
def test_last_time_code_and_primvars(ext, tmp_path):
    src, rgba = _quad(tmp_path / "q.glb")
    m = load(src)
    assert float(m.clips[0].end) * FPS != FRAMES
    out = tmp_path / f"q{ext}"
    write_vertex_cache(m, VertexCacheOptions(fps=FPS, animation="0", device="cpu"), str(out))
    st = Usd.Stage.Open(str(out))
    assert (st.GetStartTimeCode(), st.GetEndTimeCode()) == (0.0, float(FRAMES))
    mesh = next(UsdGeom.Mesh(p) for p in st.Traverse() if p.IsA(UsdGeom.Mesh))
    samples = mesh.GetPointsAttr().GetTimeSamples()
    assert samples == [float(k) for k in range(FRAMES + 1)], samples[-3:]
    top = np.asarray(mesh.GetPointsAttr().Get(float(FRAMES)))
    assert np.allclose(top[:, 1], [1, 1, 3, 3], atol=1e-5), "the last frame is the clip's end"
    api = UsdGeom.PrimvarsAPI(mesh)
    col = api.GetPrimvar("displayColor")
    assert col and col.GetInterpolation() == "vertex"
    np.testing.assert_allclose(np.asarray(col.Get()), rgba[:, :3], atol=1e-6)
    op = api.GetPrimvar("displayOpacity")
    assert op and op.GetInterpolation() == "vertex"
    np.testing.assert_allclose(np.asarray(op.Get()), rgba[:, 3], atol=1e-6)
    st0, st1 = api.GetPrimvar("st"), api.GetPrimvar("st1")
    assert st0.GetInterpolation() == st1.GetInterpolation() == "vertex"
    assert str(st0.GetTypeName()) == str(st1.GetTypeName()) == "texCoord2f[]"
    np.testing.assert_allclose(np.asarray(st0.Get()), [[0, 0], [1, 0], [1, 1], [0, 1]])
    np.testing.assert_allclose(np.asarray(st1.Get()),
                               [[.1, .8], [.3, .6], [.5, .4], [.7, .2]], atol=1e-6)


def _mesh(path):
    st = Usd.Stage.Open(str(path))
    return st, next(UsdGeom.Mesh(p) for p in st.Traverse() if p.IsA(UsdGeom.Mesh))


def test_opaque_colours_write_no_opacity_and_no_colour_none(tmp_path):
    src, _ = _quad(tmp_path / "q.glb", alpha=False)
    write_vertex_cache(load(src), VertexCacheOptions(fps=4), str(tmp_path / "a.usda"))
    st, mesh = _mesh(tmp_path / "a.usda")
    api = UsdGeom.PrimvarsAPI(mesh)
    assert api.GetPrimvar("displayColor").HasValue()
    assert not api.GetPrimvar("displayOpacity").HasValue()
    src, _ = _quad(tmp_path / "n.glb", colors=False)
    write_vertex_cache(load(src), VertexCacheOptions(fps=4), str(tmp_path / "b.usda"))
    st, mesh = _mesh(tmp_path / "b.usda")
    assert not UsdGeom.PrimvarsAPI(mesh).GetPrimvar("displayColor").HasValue()
