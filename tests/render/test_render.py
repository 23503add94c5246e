"""Rendering: reference images, motion, framing, synthetic rigs, cameras."""

import math

import numpy as np
import pytest
from PIL import Image

from animbake.evaluate import Evaluation, clip_range, frame_times
from animbake.io import load
from animbake.rendering.renderer import Renderer, RenderOptions
from helpers import SAMPLE_FILES
from gltfbuild import Builder, synthetic_rig
from refcases import CASES, REF, render_case
from animbake.skin.deformer import deform

#: reference tolerance, in 8-bit levels: mean over all pixels, and max after
#: a 4x4 box filter (single edge pixels may move between Mesa versions)
MEAN_TOL, MAX_TOL = 1.5, 48


@pytest.mark.parametrize("name", sorted(CASES))
def test_matches_reference(name, gl):
    got = render_case(name).astype(np.float32)
    ref = np.asarray(Image.open(REF / f"{name}.png"), np.float32)
    assert got.shape == ref.shape
    diff = np.abs(got - ref)
    mean = float(diff.mean())
    h, w = diff.shape[:2]
    boxed = diff[:h // 4 * 4, :w // 4 * 4].reshape(h // 4, 4, w // 4, 4, 4).mean((1, 3))
    assert mean <= MEAN_TOL and boxed.max() <= MAX_TOL, \
        f"{name}: mean error {mean:.2f}, max (4x4) {boxed.max():.1f}; " \
        "if intended, run tests/render/make_references.py"


def _render_all(m, anim, times, **kw):
    ev = Evaluation.create(m, anim, times)
    r = Renderer(m, ev, RenderOptions(width=96, height=96, background=(0, 0, 0, 0), samples=0,
                                      **kw))
    try:
        return [r.render(k) for k in range(times.size)]
    finally:
        r.release()


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: p.split("samples/")[-1])
def test_frames_differ_and_silhouette_stays_inside(path, gl):
    m = load(path)
    for clip in m.clips if len(m.clips) <= 3 else [None]:
        anim = "all" if clip is None else str(clip.index)
        s, e = clip_range(m, anim)
        times = frame_times(s, e, 8)
        imgs = _render_all(m, anim, times)
        for k, im in enumerate(imgs):
            a = im[..., 3]
            assert a.any(), f"{anim} frame {k}: nothing drawn"
            border = np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])
            assert not border.any(), f"{anim} frame {k} (t={times[k]:.3f}): touches the edge"
        diffs = [np.abs(imgs[k].astype(int) - imgs[0]).mean() for k in range(1, len(imgs))]
        assert max(diffs) > 0.2, f"{anim}: frames do not change"


def _baked_twin(model, ev, frame, path):
    """A static model whose mesh holds the CPU-skinned positions of one frame."""
    b = Builder()
    inst = ev.instances[0]
    d = deform(ev, inst)[0]
    prim = model.meshes[inst.mesh].primitives[0]
    b.doc["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": b.accessor(d.positions[frame], minmax=True),
        "NORMAL": b.accessor(d.normals[frame])}, "indices": b.accessor(prim.indices)}]}]
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    return load(b.save(path))


@pytest.mark.parametrize("joints,influences", [(300, 4), (48, 8)])
def test_synthetic_rig_renders_like_its_cpu_skinned_twin(joints, influences, tmp_path, gl):
    m = load(synthetic_rig(tmp_path / "rig.glb", vertices=4000, joints=joints,
                           influences=influences, keys=6, duration=1.0))
    t = np.array([0.55])
    ev = Evaluation.create(m, "0", t)
    twin = _baked_twin(m, ev, 0, tmp_path / "twin.gltf")
    ev2 = Evaluation.create(twin, "0", t)
    opts = RenderOptions(width=128, height=128, samples=0)
    bounds = (np.array([-1.0, -1.0, -1.0]), np.array([1.0, 2.0, 1.0]))
    r1 = Renderer(m, ev, opts, bounds=bounds)
    r2 = Renderer(twin, ev2, opts, bounds=bounds)
    a, b = r1.render(0).astype(int), r2.render(0).astype(int)
    r1.release()
    r2.release()
    assert (np.abs(a - b) > 8).any(axis=2).mean() < 0.005, \
        "GPU-skinned image differs from its CPU twin"
    rest = Renderer(m, Evaluation.create(m, "0", np.array([0.0])), opts, bounds=bounds)
    c = rest.render(0).astype(int)
    rest.release()
    assert (a != c).any(axis=2).mean() > 0.01, "the pose must actually change the image"


def test_turntable_orbits(gl):
    m = load([p for p in SAMPLE_FILES if p.endswith("Fox.glb")][0])
    s, e = clip_range(m, "0")
    imgs = _render_all(m, "0", np.linspace(s, e, 4), turntable=True)
    still = _render_all(m, "0", np.linspace(s, e, 4))
    # the orbit turns the view: frame 2 differs from the still camera's frame 2 far more
    # than the animation alone changes the still camera's frames
    assert np.abs(imgs[1].astype(int) - still[1]).mean() > 0.5
    for k, im in enumerate(imgs):
        a = im[..., 3]
        border = np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])
        assert a.any() and not border.any(), f"turntable frame {k} is cut"


def _camera_model(tmp_path, animated):
    #   0 camera node at (0, 0, 5) looking down -Z (its default), translation animated in x
    #   1 cube mesh at the origin
    from gltfbuild import quad_mesh
    b = Builder()
    quad_mesh(b)
    b.doc["cameras"] = [{"name": "cam", "type": "perspective",
                         "perspective": {"yfov": math.radians(60), "znear": 0.1}}]
    b.doc["nodes"] = [{"camera": 0, "translation": [0, 0, 5]}, {"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0, 1]}]
    if animated:
        b.animation([(0, "translation", [0, 1], [[0, 0, 5], [3, 0, 5]], "LINEAR")])
    return load(b.save(tmp_path / "cam.gltf"))


def test_gltf_camera_is_used_and_followed(tmp_path, gl):
    m = _camera_model(tmp_path, animated=True)
    imgs = _render_all(m, "0", np.array([0.0, 1.0]), camera="cam")
    a0, a1 = imgs[0][..., 3] > 0, imgs[1][..., 3] > 0
    cols0 = np.flatnonzero(a0.any(0))
    cols1 = np.flatnonzero(a1.any(0))
    # the quad is centred when the camera is at x=0 ...
    assert abs((cols0[0] + cols0[-1]) / 2 - 47.5) < 2
    # ... and slides left in the image when the camera moves right
    assert (cols1[0] + cols1[-1]) / 2 < 47.5 - 10
    # yfov 60 deg at distance 5: the 2-unit quad spans 2 / (2 * 5 tan 30) of the height
    rows0 = np.flatnonzero(a0.any(1))
    frac = (rows0[-1] - rows0[0] + 1) / 96
    assert frac == pytest.approx(2 / (2 * 5 * math.tan(math.radians(30))), abs=0.03)


def test_camera_errors(tmp_path, gl, run_cli):
    from helpers import assert_clean_error
    m = _camera_model(tmp_path, animated=False)
    code, out, err = run_cli("render", m.path, "--camera", "nope", "-o", tmp_path / "x.png")
    assert_clean_error(code, out, err, "no camera")
    code, out, err = run_cli("render", m.path, "--camera", "3", "-o", tmp_path / "x.png")
    assert_clean_error(code, out, err, "camera")
    assert not (tmp_path / "x.png").exists()


def test_alpha_modes_and_double_sided(tmp_path, gl):
    """MASK discards below the cutoff, BLEND mixes, single-sided back faces are culled."""
    from gltfbuild import quad_mesh
    b = Builder()
    quad_mesh(b)
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]

    def draw(material, yaw=0.0):
        b.doc["materials"] = [material]
        m = load(b.save(tmp_path / "q.gltf"))
        ev = Evaluation.create(m, "0", np.array([0.0]))
        r = Renderer(m, ev, RenderOptions(width=32, height=32, samples=0, yaw=yaw, pitch=0,
                                          background=(0, 0, 0, 1)))
        img = r.render(0)
        r.release()
        return img[16, 16]

    red = {"pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 0.4]}}
    assert draw({**red, "extensions": {"KHR_materials_unlit": {}}})[0] == 255  # OPAQUE ignores alpha
    assert tuple(draw({**red, "alphaMode": "MASK", "alphaCutoff": 0.5})[:3]) == (0, 0, 0)
    assert draw({**red, "alphaMode": "MASK", "alphaCutoff": 0.3})[0] > 100
    blended = draw({**red, "alphaMode": "BLEND", "extensions": {"KHR_materials_unlit": {}}})
    assert 120 < blended[0] < 200, blended  # 0.4 red over black, sRGB-encoded
    assert tuple(draw(red, yaw=180)[:3]) == (0, 0, 0), "back face culled"
    assert draw({**red, "doubleSided": True}, yaw=180)[0] > 50, "double-sided back face drawn"


def test_cpu_skinning_mode_renders_the_same(gl):
    """The comparison mode (CPU deform + upload per frame) draws the same image."""
    m = load([p for p in SAMPLE_FILES if p.endswith("CesiumMan.glb")][0])
    ev = Evaluation.create(m, "all", np.array([0.3, 0.9]))
    imgs = []
    for cpu_mode in (False, True):
        r = Renderer(m, ev, RenderOptions(width=96, height=96, samples=0, cpu_skinning=cpu_mode))
        imgs.append([r.render(k).astype(int) for k in range(2)])
        r.release()
    for k in range(2):
        assert (np.abs(imgs[0][k] - imgs[1][k]) > 8).any(axis=2).mean() < 0.005


def test_odd_root_transform_comes_out_upright_and_whole(tmp_path, gl):
    """A Z-up export: root rotated -90 deg about X, scaled 100, moved far away.

        0 root (rotation -90 deg about x, scale 100, translation (5000, -300, 20))
        └── 1 tall box mesh, 1 wide and 3 high along local +Z (= world +Y)
    """
    from gltfbuild import triangle_mesh
    b = Builder()
    box = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (0, 3)],
                   np.float32)
    tris = np.array([0, 1, 3, 0, 3, 2, 4, 6, 7, 4, 7, 5, 0, 4, 5, 0, 5, 1,
                     2, 3, 7, 2, 7, 6, 0, 2, 6, 0, 6, 4, 1, 5, 7, 1, 7, 3], np.uint16)
    triangle_mesh(b, box)
    b.doc["meshes"][0]["primitives"][0]["indices"] = b.accessor(tris)
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    b.doc["materials"] = [{"doubleSided": True}]
    s = math.sin(-math.pi / 4)
    b.doc["nodes"] = [{"children": [1], "rotation": [s, 0, 0, math.cos(-math.pi / 4)],
                       "scale": [100, 100, 100], "translation": [5000, -300, 20]},
                      {"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    m = load(b.save(tmp_path / "zup.gltf"))
    img = _render_all(m, "0", np.array([0.0]), pitch=0.0)[0]
    a = img[..., 3] > 0
    assert a.any() and not np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]]).any(), "whole"
    rows, cols = np.flatnonzero(a.any(1)), np.flatnonzero(a.any(0))
    height, width = rows[-1] - rows[0], cols[-1] - cols[0]
    assert height > 2 * width, f"upright: {height} px tall, {width} px wide"


def _textured_quad(tmp_path, tex_ext=None, wrap=None):
    """A quad filling the view, UV (0,0) at the top-left, with a 2x2 texture:
    red (top-left), green (top-right), blue (bottom-left), white (bottom-right)."""
    from PIL import Image as PImage
    from gltfbuild import quad_mesh
    b = Builder()
    quad_mesh(b)
    p = b.doc["meshes"][0]["primitives"][0]
    p["attributes"]["TEXCOORD_0"] = b.accessor(np.array([[0, 1], [1, 1], [1, 0], [0, 0]],
                                                        np.float32))
    p["material"] = 0
    info = {"index": 0}
    if tex_ext:
        info["extensions"] = {"KHR_texture_transform": tex_ext}
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": info},
                           "extensions": {"KHR_materials_unlit": {}}}]
    b.doc["samplers"] = [{"magFilter": 9728, "minFilter": 9728, **(wrap or {})}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["images"] = [{"uri": "t.png"}]
    b.doc["nodes"] = [{"mesh": 0}]
    px = np.array([[[255, 0, 0, 255], [0, 255, 0, 255]], [[0, 0, 255, 255], [255] * 4]],
                  np.uint8)
    PImage.fromarray(px).save(tmp_path / "t.png")
    m = load(b.save(tmp_path / "q.gltf"))
    ev = Evaluation.create(m, "0", np.array([0.0]))
    # distance 3 with the 35 deg orbit fov: the quad just fills the view
    r = Renderer(m, ev, RenderOptions(width=64, height=64, samples=0, yaw=0, pitch=0,
                                      distance=3.0))
    img = r.render(0)
    r.release()
    return lambda y, x: tuple(int(c) for c in img[int(y * 63), int(x * 63), :3])


def test_texture_orientation_and_nearest_filter(tmp_path, gl):
    at = _textured_quad(tmp_path)
    assert at(0.25, 0.25) == (255, 0, 0), "UV (0,0) is the image's top-left texel"
    assert at(0.25, 0.75) == (0, 255, 0)
    assert at(0.75, 0.25) == (0, 0, 255)
    assert at(0.75, 0.75) == (255, 255, 255)


def test_khr_texture_transform_example(tmp_path, gl):
    """The extension's example: offset [0, 1], rotation pi/2, scale 0.5 shows only
    the lower-left quadrant (blue here) of the image."""
    at = _textured_quad(tmp_path, {"offset": [0, 1], "rotation": math.pi / 2,
                                   "scale": [0.5, 0.5]})
    for y, x in ((0.3, 0.3), (0.3, 0.7), (0.7, 0.3), (0.7, 0.7)):
        assert at(y, x) == (0, 0, 255), (y, x, at(y, x))


def test_mirrored_repeat(tmp_path, gl):
    """scale 2 with MIRRORED_REPEAT: the right half mirrors the left half."""
    at = _textured_quad(tmp_path, {"scale": [2, 1]}, {"wrapS": 33648})
    assert at(0.25, 0.1) == (255, 0, 0) and at(0.25, 0.4) == (0, 255, 0)
    assert at(0.25, 0.6) == (0, 255, 0) and at(0.25, 0.9) == (255, 0, 0)


@pytest.mark.parametrize("colors", [np.tile(np.float32([1, 0.5, 0]), (4, 1)),
                                    np.tile(np.uint8([255, 128, 0, 255]), (4, 1))])
def test_vertex_colors(colors, tmp_path, gl):
    """COLOR_0 (float VEC3, or normalised ubyte VEC4) multiplies the base colour."""
    from gltfbuild import quad_mesh
    b = Builder()
    quad_mesh(b)
    p = b.doc["meshes"][0]["primitives"][0]
    p["attributes"]["COLOR_0"] = b.accessor(colors, normalized=colors.dtype == np.uint8)
    p["material"] = 0
    b.doc["materials"] = [{"extensions": {"KHR_materials_unlit": {}}}]
    b.doc["nodes"] = [{"mesh": 0}]
    m = load(b.save(tmp_path / "c.gltf"))
    r = Renderer(m, Evaluation.create(m, "0", np.array([0.0])),
                 RenderOptions(width=16, height=16, samples=0, yaw=0, pitch=0))
    px = r.render(0)[8, 8]
    r.release()
    # linear 0.5 (or 128/255) green, sRGB-encoded on output: 188
    assert px[0] == 255 and abs(int(px[1]) - 188) <= 1 and px[2] == 0, px


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: p.split("samples/")[-1])
def test_silhouette_inside_on_every_clip(path, gl):
    """Every clip on its own, also the 19 single-node clips of CesiumMan."""
    m = load(path)
    for clip in m.clips:
        s, e = clip_range(m, str(clip.index))
        times = frame_times(s, e, 6)
        for k, im in enumerate(_render_all(m, str(clip.index), times)):
            a = im[..., 3]
            border = np.concatenate([a[0], a[-1], a[:, 0], a[:, -1]])
            assert a.any() and not border.any(), f"clip {clip.index} frame {k}"


def test_zoom_and_distance(gl):
    m = load([p for p in SAMPLE_FILES if p.endswith("Fox.glb")][0])
    t = np.array([0.0])

    def area(**kw):
        return int((_render_all(m, "0", t, **kw)[0][..., 3] > 0).sum())

    base = area()
    assert area(zoom=1.5) > 1.8 * base, "zoom 1.5 makes the model ~2.25x larger in area"
    assert area(distance=2000.0) < base, "a far camera makes it smaller"


def test_one_draw_call_per_primitive_per_frame(gl, monkeypatch):
    import moderngl
    m = load([p for p in SAMPLE_FILES if p.endswith("MorphStressTest.gltf")][0])
    ev = Evaluation.create(m, "0", np.array([0.0, 0.5, 1.0]))
    r = Renderer(m, ev, RenderOptions(width=32, height=32, samples=0))
    calls = []
    real = moderngl.VertexArray.render
    monkeypatch.setattr(moderngl.VertexArray, "render",
                        lambda self, *a, **k: (calls.append(self), real(self, *a, **k))[1])
    for k in range(3):
        r.render(k)
    r.release()
    nprims = sum(len(m.meshes[i.mesh].primitives) for i in ev.instances)
    assert nprims == 2 and len(calls) == 3 * nprims
