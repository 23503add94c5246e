"""mesh.frag's HAS_*_TEXTURE switches: a texture a material lacks is compiled out,
with the same pixels as the shader that checks ``present`` at run time; and the
switches of the draw's fixed state (lights, normals, unlit, alpha mask)."""

from types import SimpleNamespace

import numpy as np
import pytest

from animbake.evaluate import Evaluation
from animbake.io import lights as L
from animbake.io import load
from animbake.io import materials as M
from animbake.rendering import renderer as R
from animbake.rendering.renderer import Renderer, RenderOptions
from helpers import SAMPLES


def _frames(path):
    m = load(str(SAMPLES / path))
    ev = Evaluation.create(m, 0, np.array([0.0, 0.4]))
    r = Renderer(m, ev, RenderOptions(width=96, height=96))
    try:
        return [r.render(k) for k in range(2)], [d[3] for d in r.draws]
    finally:
        r.release()


def test_defines_follow_the_drawn_textures():
    ref = M.TextureRef(image=0)
    mat = M.Material(base_texture=ref, occlusion_texture=M.TextureRef(image=0, texcoord=1))
    texs = {"base_texture": object(), "occlusion_texture": object()}
    # the occlusion texture reads TEXCOORD_1: drawn only where the primitive has it
    assert R.texture_defines(mat, texs, 1) == {
        "HAS_BASE_TEXTURE": 1, "HAS_MR_TEXTURE": 0, "HAS_NORMAL_TEXTURE": 0,
        "HAS_OCCLUSION_TEXTURE": 0, "HAS_EMISSIVE_TEXTURE": 0}
    assert R.texture_defines(mat, texs, 2)["HAS_OCCLUSION_TEXTURE"] == 1
    assert R.texture_defines(mat, {}, 2)["HAS_BASE_TEXTURE"] == 0, "no image: not drawn"


@pytest.mark.parametrize("path", ["CesiumMan.glb", "Fox.glb", "MorphStressTest.gltf"])
def test_compiled_out_textures_draw_the_same_pixels(path, gl, monkeypatch):
    switched, progs = _frames(path)
    monkeypatch.setattr(R, "texture_defines", lambda *a: {})  # every texture path compiled in
    everything, progs_all = _frames(path)
    assert all(a is not b for a, b in zip(progs, progs_all)), "the variants must differ"
    for k, (a, b) in enumerate(zip(switched, everything)):
        assert np.array_equal(a, b), \
            f"{path} frame {k}: {int((a != b).any(-1).sum())} pixels differ"


def _state(lights, nodes, normals=True, **mat):
    r = SimpleNamespace(lights=lights, light_nodes=nodes)
    return R.Renderer._state_defines(r, SimpleNamespace(has_normals=normals), M.Material(**mat))


def test_state_defines_follow_the_lights_normals_and_material():
    sun = L.Light("sun", "directional", np.ones(3))
    lamp = L.Light("lamp", "point", np.ones(3))
    assert _state([], []) == {"POSITIONAL_LIGHTS": 0, "HAS_NORMALS": 1, "UNLIT": 0,
                              "ALPHA_MASK": 0}, "the review rig: directional lights only"
    assert _state([sun, lamp], [(3, 0)])["POSITIONAL_LIGHTS"] == 0, "only the sun is placed"
    assert _state([sun, lamp], [(3, 0), (4, 1)])["POSITIONAL_LIGHTS"] == 1
    # --lights default draws the review rig even where the file has a point light
    assert _state([lamp], [])["POSITIONAL_LIGHTS"] == 0
    assert _state([], [], normals=False)["HAS_NORMALS"] == 0
    assert _state([], [], unlit=True)["UNLIT"] == 1
    assert _state([], [], alpha_mode="MASK")["ALPHA_MASK"] == 1
    assert _state([], [], alpha_mode="BLEND")["ALPHA_MASK"] == 0
