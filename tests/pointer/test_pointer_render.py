"""KHR_animation_pointer in render: material, texture transform, light and camera
tracks change the pixels as the specs say, on the real EGL context."""

import math

import numpy as np
import pytest
from brdf import shade
from gltfbuild import Builder, quad_mesh

from animbake.evaluate import Evaluation
from animbake.io import load
from animbake.rendering.renderer import Renderer, RenderOptions, linear_to_srgb

PTR = "KHR_animation_pointer"


def add_pointer(b: Builder, pointer: str, times, values, interp="LINEAR"):
    """A pointer channel in animation 0 (made when missing)."""
    if not b.doc.get("animations"):
        b.doc["animations"] = [{"name": "ptr", "samplers": [], "channels": []}]
    an = b.doc["animations"][0]
    an["samplers"].append({"input": b.times(times), "interpolation": interp,
                           "output": b.accessor(np.asarray(values, np.float32))})
    an["channels"].append({"sampler": len(an["samplers"]) - 1, "target": {
        "path": "pointer", "extensions": {PTR: {"pointer": pointer}}}})
    used = b.doc.setdefault("extensionsUsed", [])
    if PTR not in used:
        used.append(PTR)


def quad(material: dict) -> Builder:
    """A 2x2 quad at the origin facing +Z with ``material``."""
    b = Builder()
    quad_mesh(b)
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    b.doc["materials"] = [material]
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    return b


def render(path, times, **kw):
    """Frames at ``times`` (orbit camera facing the quad, no MSAA) as (H, W, 4) uint8."""
    m = load(path)
    assert not m.warnings, m.warnings
    ev = Evaluation.create(m, "0", np.asarray(times, np.float64))
    opts = dict(width=64, height=64, samples=0, yaw=0, pitch=0, distance=3.0,
                background=(0, 0, 0, 1))
    opts.update(kw)
    r = Renderer(m, ev, RenderOptions(**opts))
    try:
        return [r.render(k) for k in range(len(times))]
    finally:
        r.release()


def srgb8(linear):
    return np.round(linear_to_srgb(np.asarray(linear, np.float64)) * 255).astype(int)


def test_base_color_ramp_gives_the_expected_pixels(tmp_path, gl):
    """baseColorFactor red -> blue over 1 s (LINEAR), unlit: the pixel is the sRGB
    encoding of the lerped linear colour, within 1 of 255."""
    b = quad({"pbrMetallicRoughness": {"baseColorFactor": [1, 0, 0, 1]},
              "extensions": {"KHR_materials_unlit": {}}})
    b.doc["extensionsUsed"] = ["KHR_materials_unlit"]
    add_pointer(b, "/materials/0/pbrMetallicRoughness/baseColorFactor", [0, 1],
                [[1, 0, 0, 1], [0, 0, 1, 1]])
    times = [0.0, 0.25, 0.5, 0.75, 1.0, 2.0]
    for t, img in zip(times, render(b.save(tmp_path / "q.gltf"), times)):
        u = min(t, 1.0)  # 3.11: clamped after the last key
        want = srgb8([1 - u, 0, u])
        got = img[32, 32, :3].astype(int)
        assert np.abs(got - want).max() <= 1, f"t={t}: {got.tolist()} != {want.tolist()}"


def test_emissive_strength_and_factor_ramps(tmp_path, gl):
    """A black lit quad under a file light of intensity 0: the pixel is exactly
    emissiveFactor x emissiveStrength (3.9.3, KHR_materials_emissive_strength)."""
    b = quad({"pbrMetallicRoughness": {"baseColorFactor": [0, 0, 0, 1]},
              "emissiveFactor": [0.5, 0.25, 0.0],
              "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 1.0}}})
    b.doc["extensions"] = {"KHR_lights_punctual": {"lights": [
        {"type": "directional", "intensity": 0.0}]}}
    b.doc["nodes"].append({"extensions": {"KHR_lights_punctual": {"light": 0}}})
    b.doc["scenes"][0]["nodes"].append(1)
    add_pointer(b, "/materials/0/extensions/KHR_materials_emissive_strength/emissiveStrength",
                [0, 1], [[0.0], [2.0]])
    add_pointer(b, "/materials/0/emissiveFactor", [0, 1], [[0.5, 0.25, 0.0], [0.5, 0.25, 0.25]])
    for t, img in zip([0.0, 0.5, 1.0], render(b.save(tmp_path / "e.gltf"), [0.0, 0.5, 1.0])):
        want = srgb8(np.array([0.5, 0.25, 0.25 * t]) * 2.0 * t)
        got = img[32, 32, :3].astype(int)
        assert np.abs(got - want).max() <= 1, f"t={t}: {got.tolist()} != {want.tolist()}"


def test_alpha_cutoff_ramp(tmp_path, gl):
    b = quad({"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 0.4]},
              "alphaMode": "MASK", "alphaCutoff": 0.3,
              "extensions": {"KHR_materials_unlit": {}}})
    add_pointer(b, "/materials/0/alphaCutoff", [0, 1], [[0.3], [0.5]])
    a, mid, c = (img[32, 32, 0] for img in render(b.save(tmp_path / "a.gltf"), [0, 0.45, 1]))
    assert a == 255 and c == 0, "alpha 0.4: kept under cutoff 0.3, discarded under 0.5"
    assert mid == 255, "cutoff 0.39 at t = 0.45: still kept"


def _textured(tmp_path, with_transform: bool) -> Builder:
    """A quad with a 2x2 NEAREST texture: red, green (top row); blue, white."""
    from PIL import Image as PImage
    info = {"index": 0}
    if with_transform:
        info["extensions"] = {"KHR_texture_transform": {"offset": [0, 0]}}
    b = quad({"pbrMetallicRoughness": {"baseColorTexture": info},
              "extensions": {"KHR_materials_unlit": {}}})
    b.doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = b.accessor(
        np.array([[0, 1], [1, 1], [1, 0], [0, 0]], np.float32))
    b.doc["samplers"] = [{"magFilter": 9728, "minFilter": 9728}]
    b.doc["textures"] = [{"source": 0, "sampler": 0}]
    b.doc["images"] = [{"uri": "t.png"}]
    px = np.array([[[255, 0, 0, 255], [0, 255, 0, 255]], [[0, 0, 255, 255], [255] * 4]],
                  np.uint8)
    PImage.fromarray(px).save(tmp_path / "t.png")
    return b


def test_texture_transform_offset_and_rotation_tracks(tmp_path, gl):
    """offset [0, 0] -> [0.5, 0]: the image slides left by half (the top-left quarter
    shows green); rotation animated to pi/2 turns it (KHR_texture_transform)."""
    b = _textured(tmp_path, True)
    tt = "/materials/0/pbrMetallicRoughness/baseColorTexture/extensions/KHR_texture_transform"
    add_pointer(b, f"{tt}/offset", [0, 1], [[0, 0], [0.5, 0]])
    add_pointer(b, f"{tt}/rotation", [0, 1, 2], [[0], [0], [math.pi / 2]])
    # distance 3 with the 35 deg orbit fov: the quad just fills the view
    imgs = render(b.save(tmp_path / "t.gltf"), [0.0, 1.0, 2.0])
    at = [lambda y, x, i=i: tuple(int(c) for c in imgs[i][int(y * 63), int(x * 63), :3])
          for i in range(3)]
    assert at[0](0.25, 0.25) == (255, 0, 0) and at[0](0.25, 0.75) == (0, 255, 0)
    assert at[1](0.25, 0.25) == (0, 255, 0), "offset 0.5: u + 0.5 reads the right texel"
    # t = 2: offset [0.5, 0], rotation pi/2: uv' = (v + 0.5, -u); u = 0.25, v = 0.25
    # -> (0.75, -0.25) -> repeat (0.75, 0.75): white
    assert at[2](0.25, 0.25) == (255, 255, 255), at[2](0.25, 0.25)


def test_texture_transform_static_and_animated_agree(tmp_path, gl):
    """A static KHR_texture_transform and the same value reached by a track render alike."""
    b = _textured(tmp_path, True)
    b.doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"]["extensions"][
        "KHR_texture_transform"] = {"offset": [0.5, 0.5], "scale": [0.5, 0.5]}
    static = render(b.save(tmp_path / "s.gltf"), [0.0])[0]
    b = _textured(tmp_path, True)
    tt = "/materials/0/pbrMetallicRoughness/baseColorTexture/extensions/KHR_texture_transform"
    add_pointer(b, f"{tt}/offset", [0, 1], [[0, 0], [0.5, 0.5]])
    add_pointer(b, f"{tt}/scale", [0, 1], [[1, 1], [0.5, 0.5]])
    animated = render(b.save(tmp_path / "a.gltf"), [1.0])[0]
    assert np.array_equal(static, animated)


def _lit_quad(light: dict, node: dict) -> Builder:
    """A white dielectric quad (metallic 0, roughness 1) lit by ``light`` on ``node``."""
    b = quad({"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0}})
    b.doc["extensions"] = {"KHR_lights_punctual": {"lights": [light]}}
    b.doc["extensionsUsed"] = ["KHR_lights_punctual"]
    b.doc["nodes"].append({**node, "extensions": {"KHR_lights_punctual": {"light": 0}}})
    b.doc["scenes"][0]["nodes"].append(1)
    return b


def _white(lights=(), n=(0, 0, 1), v=(0, 0, 1), emissive=(0, 0, 0)):
    """Linear radiance of _lit_quad's white dielectric under the file's lights."""
    from animbake import defaults
    return shade([1, 1, 1], 0.0, 1.0, n, v, lights, defaults.RENDER_FILE_LIGHTS_AMBIENT,
                 emissive=emissive)


def orbit_view(x: int, y: int, size: int = 64, distance: float = 3.0) -> np.ndarray:
    """Direction to the eye from the z = 0 plane at pixel (x, y) of render()'s
    orbit camera (yaw 0, pitch 0: on +Z looking at the origin, 35 degree fov)."""
    from animbake.rendering.camera import ORBIT_FOV
    half = distance * math.tan(math.radians(ORBIT_FOV) / 2)
    px = ((x + 0.5) / size * 2 - 1) * half
    py = (1 - (y + 0.5) / size * 2) * half
    return np.array([0, 0, distance]) - np.array([px, py, 0])


def test_directional_light_intensity_ramp(tmp_path, gl):
    """A white quad under a directional light along -Z (KHR_lights_punctual: lux),
    seen head-on: n = l = v, so linear = ambient + E ((1 - 0.04) / pi + 0.04 D V)
    (glTF Appendix B, roughness 1: D = 1 / pi, V = 1 / 4)."""
    b = _lit_quad({"type": "directional", "color": [1, 1, 1], "intensity": 0.0}, {})
    add_pointer(b, "/extensions/KHR_lights_punctual/lights/0/intensity", [0, 1], [[0.0], [2.0]])
    times = [0.0, 0.5, 1.0]
    for t, img in zip(times, render(b.save(tmp_path / "l.gltf"), times)):
        lin = _white([(2.0 * t, (0, 0, 1))])
        assert lin[0] == pytest.approx(_white()[0] + 2.0 * t * (0.96 / math.pi
                                                                  + 0.04 / (4 * math.pi)))
        want = srgb8(lin)
        got = img[32, 32, :3].astype(int)
        assert np.abs(got - want).max() <= 1, f"t={t}: {got.tolist()} != {want.tolist()}"


def test_light_color_ramp_and_default_lights_option(tmp_path, gl):
    b = _lit_quad({"type": "directional", "color": [1, 0, 0], "intensity": 3.0}, {})
    add_pointer(b, "/extensions/KHR_lights_punctual/lights/0/color", [0, 1],
                [[1, 0, 0], [0, 1, 0]])
    p = b.save(tmp_path / "c.gltf")
    red, green = (img[32, 32, :3].astype(int) for img in render(p, [0.0, 1.0]))
    assert red[0] > 200 and red[1] < 80 and green[1] > 200 and green[0] < 80, (red, green)
    # --lights default: the review lights, which a light track does not change
    d0, d1 = (img[32, 32, :3] for img in render(p, [0.0, 1.0], lights="default"))
    assert np.array_equal(d0, d1) and d0[0] == d0[1] == d0[2], (d0, d1)


def test_point_light_falloff_and_range(tmp_path, gl):
    """A point light 2 above the quad centre: radiance intensity / d^2 through the
    BRDF; its range track cuts it off with the extension's (1 - (d / range)^4) window."""
    b = _lit_quad({"type": "point", "intensity": 8.0, "range": 100.0},
                  {"translation": [0, 0, 2]})
    add_pointer(b, "/extensions/KHR_lights_punctual/lights/0/range", [0, 1], [[100.0], [2.0]])
    far, cut = (img[32, 32, :3].astype(int) for img in render(b.save(tmp_path / "p.gltf"),
                                                             [0.0, 1.0]))
    window = 1 - (2 / 100) ** 4
    assert np.abs(far - srgb8(_white([(8 / 4 * window, (0, 0, 1))]))).max() <= 1, far
    assert np.abs(cut - srgb8(_white())).max() <= 1, f"range 2 at distance 2: {cut}"


def test_spot_cone_angle_tracks(tmp_path, gl):
    """A spot 2 above the quad: a pixel 19 degrees off its axis is dark with an
    outer cone of 10 degrees and lit once the inner cone reaches 30."""
    b = _lit_quad({"type": "spot", "intensity": 8.0,
                   "spot": {"innerConeAngle": 0.05, "outerConeAngle": math.radians(10)}},
                  {"translation": [0, 0, 2]})
    sp = "/extensions/KHR_lights_punctual/lights/0/spot"
    add_pointer(b, f"{sp}/innerConeAngle", [0, 1], [[0.05], [math.radians(30)]])
    add_pointer(b, f"{sp}/outerConeAngle", [0, 1], [[math.radians(10)], [math.radians(40)]])
    narrow, wide = render(b.save(tmp_path / "s.gltf"), [0.0, 1.0])
    x = int(0.85 * 63)
    # the pixel's view direction (the orbit camera at distance 3): the ambient's
    # specular part depends on n.v
    amb = srgb8(_white(v=orbit_view(x, 32)))
    assert np.abs(narrow[32, x, :3].astype(int) - amb).max() <= 1, narrow[32, x]
    assert narrow[32, 32, 0] > 200, "on the axis the spot is at full strength"
    assert wide[32, x, 0] > amb[0] + 100, wide[32, x]


def _camera_quad(tmp_path, kind="perspective"):
    b = quad({"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]},
              "extensions": {"KHR_materials_unlit": {}}})
    cam = {"perspective": {"yfov": math.radians(60), "znear": 0.1, "zfar": 100}} \
        if kind == "perspective" else {"orthographic": {"xmag": 2, "ymag": 2, "znear": 0.1,
                                                        "zfar": 100}}
    b.doc["cameras"] = [{"type": kind, **cam}]
    b.doc["nodes"].append({"camera": 0, "translation": [0, 0, 5]})
    b.doc["scenes"][0]["nodes"].append(1)
    return b


def _height(img) -> float:
    rows = np.flatnonzero((img[..., 0] > 128).any(1))
    return (rows[-1] - rows[0] + 1) / img.shape[0] if rows.size else 0.0


def test_camera_yfov_ramp(tmp_path, gl):
    """yfov 60 -> 30 degrees: the 2-unit quad at distance 5 spans 2 / (2 * 5 tan(yfov/2))
    of the image height (glTF 3.10.3 perspective projection)."""
    b = _camera_quad(tmp_path)
    add_pointer(b, "/cameras/0/perspective/yfov", [0, 1], [[math.radians(60)],
                                                          [math.radians(30)]])
    imgs = render(b.save(tmp_path / "c.gltf"), [0.0, 1.0], camera="0", yaw=None, pitch=None,
                  distance=None, width=96, height=96)
    for img, fov in zip(imgs, (60, 30)):
        want = 2 / (2 * 5 * math.tan(math.radians(fov) / 2))
        assert _height(img) == pytest.approx(want, abs=0.03), fov


def test_camera_znear_zfar_and_ymag_tracks(tmp_path, gl):
    b = _camera_quad(tmp_path, "orthographic")
    add_pointer(b, "/cameras/0/orthographic/ymag", [0, 1], [[2.0], [4.0]])
    add_pointer(b, "/cameras/0/orthographic/zfar", [0, 1, 2], [[100.0], [100.0], [4.0]])
    imgs = render(b.save(tmp_path / "o.gltf"), [0.0, 1.0, 2.0], camera="0", yaw=None,
                  pitch=None, distance=None, width=96, height=96)
    # ymag is half the view height: the 2-unit quad fills half, then a quarter
    assert _height(imgs[0]) == pytest.approx(0.5, abs=0.03)
    assert _height(imgs[1]) == pytest.approx(0.25, abs=0.03)
    assert _height(imgs[2]) == 0.0, "zfar 4 in front of the quad at distance 5 clips it"


def test_render_cli_lights_option_and_a_material_track_end_to_end(tmp_path, gl, run_cli):
    from helpers import assert_clean_error
    from PIL import Image as PImage
    b = _lit_quad({"type": "directional", "intensity": 0.0}, {})
    b.doc["materials"][0]["emissiveFactor"] = [0, 0, 0]
    add_pointer(b, "/materials/0/emissiveFactor", [0, 1], [[0, 0, 0], [0, 1, 0]])
    p = b.save(tmp_path / "l.gltf")
    common = ("--size", "64x64", "--samples", "0", "--yaw", "0", "--pitch", "0",
              "--distance", "3", "--background", "#000000")
    out = tmp_path / "f.png"
    code, _, err = run_cli("render", p, "--time", "0.5", "-o", out, *common)
    assert code == 0, err
    px = np.asarray(PImage.open(out).convert("RGB"))[32, 32].astype(int)
    want = srgb8(_white(emissive=(0, 0.5, 0)))  # the white base's ambient, plus 0.5 green
    assert np.abs(px - want).max() <= 1, (px, want)
    code, _, err = run_cli("render", p, "--time", "0.5", "--lights", "default", "-o", out,
                           *common)
    assert code == 0, err
    lit = np.asarray(PImage.open(out).convert("RGB"))[32, 32].astype(int)
    assert lit[0] > 150, f"review lights on the white quad (file light: {px[0]}), got {lit}"
    b2 = quad({})
    code, o, err = run_cli("render", b2.save(tmp_path / "n.gltf"), "--lights", "file",
                           "-o", tmp_path / "n.png")
    assert_clean_error(code, o, err, "--lights file")
    assert not (tmp_path / "n.png").exists()
