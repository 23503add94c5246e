"""The metallic-roughness shading in render, static and animated through
KHR_animation_pointer: metallic, roughness, occlusion strength and normal scale
change the pixels as glTF 2.0 3.9 and its Appendix B say, and every texture
reads its own texCoord and KHR_texture_transform. Expected values come from the
formulas (tests/brdf.py), on the real EGL context."""

import math

import numpy as np
import pytest
from brdf import shade, srgb8, unit
from gltfbuild import Builder, quad_mesh
from test_pointer_render import add_pointer, render

from animbake import defaults

AMB = defaults.RENDER_FILE_LIGHTS_AMBIENT
SIZE = 64
YFOV = math.radians(35)
DIST = 3.0


def lit_quad(material: dict, light_dir=(0, 0, 1), intensity=2.0, uv1=None) -> Builder:
    """A 2x2 quad (NORMAL +Z, TEXCOORD_0 with v down the image) with ``material``,
    a directional light shining towards -``light_dir`` and a perspective camera
    (yfov 35 degrees, aspect 1) at (0, 0, 3) looking at it."""
    b = Builder()
    quad_mesh(b)
    prim = b.doc["meshes"][0]["primitives"][0]
    prim["material"] = 0
    prim["attributes"]["NORMAL"] = b.accessor(np.tile([0, 0, 1], (4, 1)).astype(np.float32))
    prim["attributes"]["TEXCOORD_0"] = b.accessor(
        np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32))
    if uv1 is not None:
        prim["attributes"]["TEXCOORD_1"] = b.accessor(np.asarray(uv1, np.float32))
    b.doc["materials"] = [material]
    b.doc["extensions"] = {"KHR_lights_punctual": {"lights": [
        {"type": "directional", "intensity": intensity}]}}
    b.doc["extensionsUsed"] = ["KHR_lights_punctual", "KHR_texture_transform"]
    b.doc["cameras"] = [{"type": "perspective", "perspective": {
        "yfov": YFOV, "aspectRatio": 1.0, "znear": 0.1, "zfar": 100}}]
    b.doc["nodes"] = [{"mesh": 0}, {"rotation": _rotation_to(light_dir),
                                    "extensions": {"KHR_lights_punctual": {"light": 0}}},
                      {"camera": 0, "translation": [0, 0, DIST]}]
    b.doc["scenes"] = [{"nodes": [0, 1, 2]}]
    return b


def _rotation_to(d) -> list:
    """The quaternion turning the light's -Z onto -d (so it shines from d)."""
    d = unit(d)
    a = np.array([0.0, 0.0, 1.0])
    axis = np.cross(a, d)
    s = np.linalg.norm(axis)
    if s < 1e-12:
        return [0, 0, 0, 1]
    ang = math.atan2(s, float(a @ d))
    return [*(axis / s * math.sin(ang / 2)), math.cos(ang / 2)]


def add_texture(b: Builder, tmp_path, name: str, px) -> int:
    """A NEAREST texture of the (H, W, 3 or 4) uint8 pixels ``px``; returns its index."""
    from PIL import Image as PImage
    px = np.asarray(px, np.uint8)
    PImage.fromarray(px).save(tmp_path / f"{name}.png")
    if not b.doc.get("samplers"):
        b.doc["samplers"] = [{"magFilter": 9728, "minFilter": 9728}]
    b.doc.setdefault("images", []).append({"uri": f"{name}.png"})
    b.doc.setdefault("textures", []).append({"source": len(b.doc["images"]) - 1,
                                             "sampler": 0})
    return len(b.doc["textures"]) - 1


def frames(b, tmp_path, times, name="m.gltf"):
    return render(b.save(tmp_path / name), times, camera="0", yaw=None, pitch=None,
                  distance=None, width=SIZE, height=SIZE)


def eye_dir(x: int, y: int) -> np.ndarray:
    """Direction to the camera from where pixel (x, y)'s centre meets the quad."""
    half = DIST * math.tan(YFOV / 2)
    p = np.array([((x + 0.5) / SIZE * 2 - 1) * half, (1 - (y + 0.5) / SIZE * 2) * half, 0])
    return unit(np.array([0, 0, DIST]) - p)


def assert_pixel(img, x, y, linear, what, tol=1):
    got = img[y, x, :3].astype(int)
    want = srgb8(linear)
    assert np.abs(got - want).max() <= tol, f"{what}: pixel ({x}, {y}) {got.tolist()} != " \
                                            f"{want.tolist()} (linear {np.round(linear, 4)})"


BASE = (0.8, 0.4, 0.2)


def test_metallic_ramp_and_the_metallic_roughness_texture(tmp_path, gl):
    """metallicFactor 0 -> 1 (LINEAR) under a head-on light: c_diff = base (1 - m) and
    f0 = lerp(0.04, base, m) (Appendix B.3.5); the metallicRoughnessTexture's B
    and G multiply the factors (3.9.2), as linear values."""
    mat = {"pbrMetallicRoughness": {"baseColorFactor": [*BASE, 1], "metallicFactor": 0.0,
                                    "roughnessFactor": 0.5}}
    b = lit_quad(mat)
    add_pointer(b, "/materials/0/pbrMetallicRoughness/metallicFactor", [0, 1], [[0.0], [1.0]])
    times = [0.0, 0.25, 0.5, 1.0]
    imgs = frames(b, tmp_path, times)
    for t, img in zip(times, imgs):
        lin = shade(BASE, t, 0.5, (0, 0, 1), eye_dir(32, 32), [(2.0, (0, 0, 1))], AMB)
        assert_pixel(img, 32, 32, lin, f"metallic {t}")
    assert not np.array_equal(imgs[0], imgs[-1])
    # B = 128 halves the metalness, G = 204 makes the roughness 0.5 x 0.8
    tex = add_texture(b, tmp_path, "mr", [[[0, 204, 128]]])
    b.doc["materials"][0]["pbrMetallicRoughness"]["metallicRoughnessTexture"] = {"index": tex}
    for t, img in zip(times, frames(b, tmp_path, times, "t.gltf")):
        lin = shade(BASE, t * 128 / 255, 0.5 * 204 / 255, (0, 0, 1), eye_dir(32, 32),
                    [(2.0, (0, 0, 1))], AMB)
        assert_pixel(img, 32, 32, lin, f"metallic {t} x B 128/255")


def _half_width(row: np.ndarray) -> int:
    """Pixels of a row of values above half way from its minimum to its maximum."""
    return int((row > (row.min() + row.max()) / 2).sum())


def test_roughness_track_widens_the_highlight_as_ggx_says(tmp_path, gl):
    """A light from (0.4, 0, 2): the mirror highlight of the camera sits at x = 0.6 on
    the quad. roughnessFactor 0.3 -> 0.6: every pixel of the middle row follows
    the BRDF (GGX D, Smith V, Schlick F), and the highlight widens and dims."""
    dark = (0.1, 0.1, 0.1)
    light = unit((0.4, 0, 2))
    b = lit_quad({"pbrMetallicRoughness": {"baseColorFactor": [*dark, 1], "metallicFactor": 0,
                                           "roughnessFactor": 0.3}},
                 light_dir=light, intensity=1.5)
    add_pointer(b, "/materials/0/pbrMetallicRoughness/roughnessFactor", [0, 1], [[0.3], [0.6]])
    imgs = frames(b, tmp_path, [0.0, 1.0])
    y = 32
    rows = []
    for img, rough in zip(imgs, (0.3, 0.6)):
        want = np.array([srgb8(shade(dark, 0.0, rough, (0, 0, 1), eye_dir(x, y),
                                     [(1.5, light)], AMB))[0] for x in range(SIZE)])
        got = img[y, :, 0].astype(int)
        assert np.abs(got - want).max() <= 1, \
            f"roughness {rough}: worst pixel {np.abs(got - want).argmax()}: " \
            f"{got.tolist()} != {want.tolist()}"
        assert abs(int(got.argmax()) - int(want.argmax())) <= 1
        rows.append(got)
    # the highlight's place: where the mirror direction meets the eye, x = 0.6
    peak = (0.6 / (DIST * math.tan(YFOV / 2)) + 1) / 2 * SIZE
    assert abs(rows[0].argmax() - peak) <= 2, (rows[0].argmax(), peak)
    assert _half_width(rows[1]) > _half_width(rows[0]) + 5, \
        (_half_width(rows[0]), _half_width(rows[1]))
    assert rows[1].max() < rows[0].max() - 20, "a rougher surface spreads the same light"


def test_occlusion_strength_ramp_scales_only_the_ambient(tmp_path, gl):
    """occlusionTexture R = 64 with strength 0 -> 1: the ambient (indirect) term is
    scaled by 1 + strength (ao - 1) (3.9.3), the light's direct term is not.
    The texture reads TEXCOORD_1 (constant, texel 0) through its own transform."""
    white = (1.0, 1.0, 1.0)
    # texel 0 (left) R = 64, texel 1 (right) R = 255; TEXCOORD_1 = (0.25, 0.5) everywhere
    uv1 = np.tile([0.25, 0.5], (4, 1))
    for intensity in (0.0, 1.0):
        b = lit_quad({"pbrMetallicRoughness": {"metallicFactor": 0},
                      "occlusionTexture": {"index": 0, "texCoord": 1, "strength": 0.0}},
                     intensity=intensity, uv1=uv1)
        add_texture(b, tmp_path, "ao", [[[64, 0, 0], [255, 0, 0]]])
        add_pointer(b, "/materials/0/occlusionTexture/strength", [0, 1], [[0.0], [1.0]])
        times = [0.0, 0.25, 0.5, 0.75, 1.0]
        imgs = frames(b, tmp_path, times)
        ao = 64 / 255
        for t, img in zip(times, imgs):
            direct = shade(white, 0.0, 1.0, (0, 0, 1), eye_dir(40, 20), [(intensity, (0, 0, 1))])
            ambient = shade(white, 0.0, 1.0, (0, 0, 1), eye_dir(40, 20), [], AMB,
                            occlusion=1 + t * (ao - 1))
            assert_pixel(img, 40, 20, direct + ambient, f"light {intensity}, strength {t}")
        # the ambient alone: 63 -> 29 in sRGB; with the light on top the step is smaller
        assert int(imgs[0][20, 40, 0]) - imgs[-1][20, 40, 0] >= (30 if intensity == 0 else 5)
    # its KHR_texture_transform, animated: offset u + 0.5 reads texel 1 (no occlusion)
    tt = "/materials/0/occlusionTexture/extensions/KHR_texture_transform/offset"
    b = lit_quad({"pbrMetallicRoughness": {"metallicFactor": 0},
                  "occlusionTexture": {"index": 0, "texCoord": 1, "extensions": {
                      "KHR_texture_transform": {"offset": [0, 0]}}}}, intensity=0.0, uv1=uv1)
    add_texture(b, tmp_path, "ao", [[[64, 0, 0], [255, 0, 0]]])
    add_pointer(b, tt, [0, 1], [[0, 0], [0.5, 0]])
    occluded, open_ = frames(b, tmp_path, [0.0, 1.0], "tt.gltf")
    v = eye_dir(40, 20)
    assert_pixel(occluded, 40, 20, shade(white, 0, 1, (0, 0, 1), v, [], AMB, occlusion=ao),
                 "offset 0: texel 0")
    assert_pixel(open_, 40, 20, shade(white, 0, 1, (0, 0, 1), v, [], AMB), "offset 0.5: texel 1")


#: A tilted tangent-space normal (sampled (200, 128, 220) -> x 0.569, z 0.725)
NORMAL_TEXEL = (200, 128, 220)


def _scaled(scale: float, texel=NORMAL_TEXEL) -> np.ndarray:
    s = np.array(texel) / 255 * 2 - 1
    return unit(s * [scale, scale, 1])   # 3.9.3 scaledNormal


def _normal_quad(tmp_path, scale=1.0, tangent=None, texture=True, texel=NORMAL_TEXEL,
                 light=(1, 0, 1)) -> Builder:
    light = unit(light)
    mat = {"pbrMetallicRoughness": {"metallicFactor": 0, "roughnessFactor": 0.7}}
    if texture:
        mat["normalTexture"] = {"index": 0, "scale": scale}
    b = lit_quad(mat, light_dir=light, intensity=2.0)
    if texture:
        add_texture(b, tmp_path, "n", [[texel]])
    if tangent is not None:
        b.doc["meshes"][0]["primitives"][0]["attributes"]["TANGENT"] = b.accessor(
            np.tile(tangent, (4, 1)).astype(np.float32))
    return b


@pytest.mark.parametrize("tangent", [None, (1, 0, 0, 1)], ids=["derived", "TANGENT"])
def test_normal_scale_track(tangent, tmp_path, gl):
    """normalTexture.scale 0 -> 1: scale 0 renders exactly as no normal texture;
    0.5 and 1 tilt the normal by normalize((s * 2 - 1) * (scale, scale, 1)) in
    the tangent frame (3.9.3): TANGENT, or the frame derived from the UVs (the
    same here: u along +x, v down the image)."""
    light = unit((1, 0, 1))
    plain = frames(_normal_quad(tmp_path, texture=False, tangent=tangent), tmp_path, [0.0],
                   "plain.gltf")[0]
    b = _normal_quad(tmp_path, 0.0, tangent)
    add_pointer(b, "/materials/0/normalTexture/scale", [0, 1], [[0.0], [1.0]])
    zero, half, one = frames(b, tmp_path, [0.0, 0.5, 1.0])
    assert np.array_equal(zero, plain), "scale 0 is the geometric normal"
    assert not np.array_equal(one, plain)
    for img, scale in ((plain, 0.0), (half, 0.5), (one, 1.0)):
        for x, y in ((32, 32), (12, 50), (50, 12)):
            lin = shade((1, 1, 1), 0.0, 0.7, _scaled(scale), eye_dir(x, y), [(2.0, light)], AMB)
            assert_pixel(img, x, y, lin, f"scale {scale}")


def test_tangent_attribute_sets_the_frame(tmp_path, gl):
    """TANGENT (0, 1, 0, 1): the texture's +X now runs along world +Y and its +Y
    along cross(N, T) = -X (3.7.2.1), so the same texel tilts the normal towards +Y."""
    light = unit((1, 0, 1))
    img = frames(_normal_quad(tmp_path, 1.0, (0, 1, 0, 1)), tmp_path, [0.0])[0]
    s = _scaled(1.0)
    n = unit(s[0] * np.array([0, 1, 0]) + s[1] * np.array([-1, 0, 0]) + s[2] * np.array([0, 0, 1]))
    for x, y in ((32, 32), (12, 50)):
        assert_pixel(img, x, y, shade((1, 1, 1), 0, 0.7, n, eye_dir(x, y), [(2.0, light)], AMB),
                     "TANGENT along +Y")
    derived = frames(_normal_quad(tmp_path, 1.0), tmp_path, [0.0], "d.gltf")[0]
    assert np.abs(img[32, 32, :3].astype(int) - derived[32, 32, :3]).max() > 20


def test_unlit_ignores_every_shading_texture(tmp_path, gl):
    """KHR_materials_unlit: metallic, roughness, normal and occlusion change nothing."""
    mat = {"pbrMetallicRoughness": {"baseColorFactor": [*BASE, 1], "metallicFactor": 1},
           "normalTexture": {"index": 0}, "occlusionTexture": {"index": 0},
           "extensions": {"KHR_materials_unlit": {}}}
    b = lit_quad(mat)
    b.doc["extensionsUsed"].append("KHR_materials_unlit")
    add_texture(b, tmp_path, "n", [[NORMAL_TEXEL]])
    add_pointer(b, "/materials/0/pbrMetallicRoughness/metallicFactor", [0, 1], [[0.0], [1.0]])
    a, c = frames(b, tmp_path, [0.0, 1.0])
    assert np.array_equal(a, c)
    assert_pixel(a, 32, 32, np.array(BASE), "unlit: the base colour")


def test_default_material_is_a_visible_metal_under_the_review_lights(tmp_path, gl):
    """glTF's defaults (metallic 1, roughness 1) make a rough white metal. Under the
    review rig (the key and fill as directional lights of pi x their fractions
    fixed to the camera, the ambient, the rim) it shades as the formulas say, and
    the ambient's specular term f0 A + B keeps it visible."""
    from animbake.rendering.renderer import REVIEW_FILL_DIR, REVIEW_KEY_DIR
    from test_pointer_render import orbit_view
    b = Builder()
    quad_mesh(b)
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    img = render(b.save(tmp_path / "d.gltf"), [0.0], lights="default")[0]
    # yaw 0, pitch 0: the eye's axes are the world's
    lights = [(math.pi * defaults.RENDER_REVIEW_KEY, -unit(REVIEW_KEY_DIR)),
              (math.pi * defaults.RENDER_REVIEW_FILL, -unit(REVIEW_FILL_DIR))]
    for x, y in ((32, 32), (10, 10), (50, 40)):
        lin = shade((1, 1, 1), 1.0, 1.0, (0, 0, 1), unit(orbit_view(x, y)), lights,
                    defaults.RENDER_REVIEW_AMBIENT, rim=defaults.RENDER_REVIEW_RIM)
        assert_pixel(img, x, y, lin, "white metal, review lights")
    assert 80 < img[32, 32, 0] < 250, img[32, 32]


def test_camera_xmag_ramp_sets_the_width(tmp_path, gl):
    """Orthographic xmag 2 -> 4 with ymag 2 (glTF 3.10.3: x_ndc = x / xmag): the 2-unit
    quad spans 2 / (2 xmag) of the image width, its height staying 2 / (2 ymag)."""
    from test_pointer_render import _camera_quad, _height
    b = _camera_quad(tmp_path, "orthographic")
    add_pointer(b, "/cameras/0/orthographic/xmag", [0, 1], [[2.0], [4.0]])
    warnings = []
    from animbake.evaluate import Evaluation
    from animbake.io import load
    from animbake.rendering.renderer import Renderer, RenderOptions
    m = load(b.save(tmp_path / "x.gltf"))
    times = [0.0, 0.5, 1.0]
    r = Renderer(m, Evaluation.create(m, "0", np.array(times)),
                 RenderOptions(width=96, height=96, samples=0, camera="0",
                               background=(0, 0, 0, 1)),
                 warn=lambda msg, kind=None: warnings.append((kind, msg)))
    try:
        imgs = [r.render(k) for k in range(3)]
    finally:
        r.release()
    for img, xmag in zip(imgs, (2.0, 3.0, 4.0)):
        cols = np.flatnonzero((img[..., 0] > 128).any(0))
        width = (cols[-1] - cols[0] + 1) / img.shape[1]
        assert width == pytest.approx(2 / (2 * xmag), abs=0.015), (xmag, width)
        assert _height(img) == pytest.approx(0.5, abs=0.015), xmag
    assert [k for k, _ in warnings] == ["camera-aspect"], warnings   # once, not per frame


def test_perspective_aspect_ratio_is_the_cameras(tmp_path, gl):
    """aspectRatio 2 on a square image: x_ndc = x / (aspectRatio tan(yfov / 2) z)
    (3.10.3), so the quad is half as wide as high; without it, the viewport's."""
    from test_pointer_render import _camera_quad, _height
    for aspect, ratio in ((2.0, 0.5), (None, 1.0)):
        b = _camera_quad(tmp_path)
        if aspect:
            b.doc["cameras"][0]["perspective"]["aspectRatio"] = aspect
        img = render(b.save(tmp_path / "p.gltf"), [0.0], camera="0", yaw=None, pitch=None,
                     distance=None, width=96, height=96)[0]
        cols = np.flatnonzero((img[..., 0] > 128).any(0))
        width = (cols[-1] - cols[0] + 1) / img.shape[1]
        want_h = 2 / (2 * 5 * math.tan(math.radians(60) / 2))
        assert _height(img) == pytest.approx(want_h, abs=0.015)
        assert width == pytest.approx(want_h * ratio, abs=0.015), (aspect, width)


def _turned_normal_quad(tmp_path, skinned: bool) -> str:
    """_normal_quad with TANGENT (1, 0, 0, 1), turned 90 degrees about Z: by a
    one-joint skin (the joint's rotation keyed) or by its own node's rotation."""
    b = _normal_quad(tmp_path, 1.0, (1, 0, 0, 1))
    q = [0, 0, math.sin(math.pi / 4), math.cos(math.pi / 4)]
    if skinned:
        prim = b.doc["meshes"][0]["primitives"][0]
        prim["attributes"]["JOINTS_0"] = b.accessor(np.zeros((4, 4), np.uint8))
        prim["attributes"]["WEIGHTS_0"] = b.accessor(np.tile([1, 0, 0, 0], (4, 1))
                                                     .astype(np.float32))
        b.doc["nodes"].append({})
        b.doc["scenes"][0]["nodes"].append(3)
        b.doc["skins"] = [{"joints": [3]}]
        b.doc["nodes"][0]["skin"] = 0
        target = 3
    else:
        target = 0
    b.animation([(target, "rotation", [0, 1], [q, q], "LINEAR")])
    return b.save(tmp_path / f"turned_{skinned}.gltf")


@pytest.mark.parametrize("skinning", ["lbs", "dqs"])
def test_skinning_carries_the_tangent_frame(skinning, tmp_path, gl):
    """A skinned quad with TANGENT and a normal texture, turned by its joint, renders
    as its rigid twin turned by its node: the tangent follows the skin like the
    normal (and --cpu-skinning, which derives the frame from the UVs, agrees)."""
    kw = dict(camera="0", yaw=None, pitch=None, distance=None, width=SIZE, height=SIZE)
    rigid = render(_turned_normal_quad(tmp_path, False), [0.5], **kw)[0].astype(int)
    skinned = render(_turned_normal_quad(tmp_path, True), [0.5], skinning=skinning,
                     **kw)[0].astype(int)
    cpu = render(_turned_normal_quad(tmp_path, True), [0.5], skinning=skinning,
                 cpu_skinning=True, **kw)[0].astype(int)
    assert np.abs(skinned - rigid).max() <= 1, np.abs(skinned - rigid).max()
    assert np.abs(cpu - rigid).max() <= 1, np.abs(cpu - rigid).max()
    # the turned frame: the texel's +X tilt now points along world +Y
    s = _scaled(1.0)
    n = unit(s[0] * np.array([0, 1, 0]) + s[1] * np.array([-1, 0, 0]) + s[2] * np.array([0, 0, 1]))
    assert_pixel(skinned.astype(np.uint8), 32, 32,
                 shade((1, 1, 1), 0, 0.7, n, eye_dir(32, 32), [(2.0, unit((1, 0, 1)))], AMB),
                 f"{skinning}: the skinned tangent frame")


def test_morph_target_tangent_deltas(tmp_path, gl):
    """A morph target's TANGENT delta (-1, 1, 0) at weight 1 turns TANGENT (1, 0, 0, 1)
    into (0, 1, 0) (3.7.2.2): the frame of test_tangent_attribute_sets_the_frame."""
    light = unit((1, 0, 1))
    b = _normal_quad(tmp_path, 1.0, (1, 0, 0, 1))
    prim = b.doc["meshes"][0]["primitives"][0]
    prim["targets"] = [{"POSITION": b.accessor(np.zeros((4, 3), np.float32)),
                        "TANGENT": b.accessor(np.tile([-1, 1, 0], (4, 1)).astype(np.float32))}]
    b.doc["meshes"][0]["weights"] = [0.0]
    b.animation([(0, "weights", [0, 1], [[0.0], [1.0]], "LINEAR")])
    rest, turned = frames(b, tmp_path, [0.0, 1.0])
    s = _scaled(1.0)
    for img, t, bt in ((rest, (1, 0, 0), (0, 1, 0)), (turned, (0, 1, 0), (-1, 0, 0))):
        n = unit(s[0] * np.array(t) + s[1] * np.array(bt) + s[2] * np.array([0, 0, 1]))
        assert_pixel(img, 32, 32, shade((1, 1, 1), 0, 0.7, n, eye_dir(32, 32),
                                        [(2.0, light)], AMB), f"tangent {t}")


def test_camera_xmag_animated_to_zero_is_a_clean_error(tmp_path, gl, run_cli):
    """3.10.3: xmag MUST NOT be zero; a track reaching 0 stops the render with the
    camera named (exit 1, no image written)."""
    from helpers import assert_clean_error
    from test_pointer_render import _camera_quad
    b = _camera_quad(tmp_path, "orthographic")
    add_pointer(b, "/cameras/0/orthographic/xmag", [0, 1], [[2.0], [0.0]])
    out = tmp_path / "z.png"
    code, o, err = run_cli("render", b.save(tmp_path / "z.gltf"), "--camera", "0", "--time",
                           "1", "--size", "32x32", "-o", out)
    assert_clean_error(code, o, err, "cameras[0].orthographic.xmag = 0 must not be zero")
    assert not out.exists()


@pytest.mark.parametrize("tangent", [None, (-1, 0, 0, -1)], ids=["derived", "TANGENT"])
def test_mirrored_uvs_keep_the_handedness(tangent, tmp_path, gl):
    """u mirrored (u = 1 - x): the texture's +X runs along world -X while its +Y
    stays up the image (+Y), so the derived frame flips its handedness, as
    TANGENT (-1, 0, 0, -1) says (bitangent = cross(N, T) w = +Y). A texel tilted
    in both X and Y, lit from (1, 1, 1), tells each axis's sign."""
    light = unit((1, 1, 1))
    texel = (90, 200, 210)
    b = _normal_quad(tmp_path, 1.0, tangent, texel=texel, light=light)
    prim = b.doc["meshes"][0]["primitives"][0]
    prim["attributes"]["TEXCOORD_0"] = b.accessor(
        np.array([[1, 1], [0, 1], [0, 0], [1, 0]], np.float32))
    img = frames(b, tmp_path, [0.0])[0]
    s = _scaled(1.0, texel)
    n = unit(s[0] * np.array([-1, 0, 0]) + s[1] * np.array([0, 1, 0]) + s[2] * np.array([0, 0, 1]))
    for x, y in ((32, 32), (12, 50)):
        assert_pixel(img, x, y, shade((1, 1, 1), 0, 0.7, n, eye_dir(x, y), [(2.0, light)], AMB),
                     "mirrored u")
    wrong = unit(s[0] * np.array([-1, 0, 0]) - s[1] * np.array([0, 1, 0]) + s[2] * np.array([0, 0, 1]))
    assert np.abs(srgb8(shade((1, 1, 1), 0, 0.7, wrong, eye_dir(32, 32), [(2.0, light)], AMB))
                  - img[32, 32, :3]).max() > 10, "the bitangent's sign shows in the pixel"
