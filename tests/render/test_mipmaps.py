"""Texture mipmaps averaged on the CPU (animbake.gl.mipmaps) against the driver's."""

import numpy as np
import pytest

from animbake.gl import mipmaps

VERT = """#version 330
out vec2 uv;
void main() {
    vec2 p = vec2(gl_VertexID == 1 ? 3.0 : -1.0, gl_VertexID == 2 ? 3.0 : -1.0);
    uv = p * 0.5 + 0.5;
    gl_Position = vec4(p, 0.0, 1.0);
}
"""
FRAG = """#version 330
uniform sampler2D tex;
uniform float lod;
in vec2 uv;
out vec4 color;
void main() { color = textureLod(tex, uv, lod); }
"""


def test_box_levels_exact():
    px = np.zeros((2, 4, 4), np.uint8)
    px[..., 0] = [[0, 4, 10, 20], [8, 12, 30, 41]]
    px[..., 3] = 255
    levels = mipmaps.box_levels(px)
    assert [lv.shape for lv in levels] == [(1, 2, 4), (1, 1, 4)], [lv.shape for lv in levels]
    # (0 + 4 + 8 + 12 + 2) >> 2 = 6; (10 + 20 + 30 + 41 + 2) >> 2 = 25
    assert levels[0][0, :, 0].tolist() == [6, 25], levels[0][..., 0]
    # a 1-high level averages pairs: (6 + 25 + 1) >> 1 = 16
    assert levels[1][0, 0].tolist() == [16, 0, 0, 255], levels[1]


def test_box_levels_rounds_to_nearest():
    px = np.array([[[1], [1]], [[1], [0]]], np.uint8).repeat(4, axis=2)  # 3/4 -> 1
    assert mipmaps.box_levels(px)[0].ravel().tolist() == [1, 1, 1, 1]
    px = np.array([[[1], [0]], [[0], [0]]], np.uint8).repeat(4, axis=2)  # 1/4 -> 0
    assert mipmaps.box_levels(px)[0].ravel().tolist() == [0, 0, 0, 0]


def _read_level(ctx, tex, k, shape):
    """Level k of tex as (h, w, 4) uint8, drawn texel for texel with textureLod."""
    prog = ctx.program(vertex_shader=VERT, fragment_shader=FRAG)
    vao = ctx.vertex_array(prog, [])
    out = ctx.texture((shape[1], shape[0]), 4)
    fbo = ctx.framebuffer(color_attachments=[out])
    try:
        tex.filter = (ctx.NEAREST_MIPMAP_NEAREST, ctx.NEAREST)
        tex.use(0)
        prog["tex"] = 0
        prog["lod"] = float(k)
        fbo.use()
        ctx.viewport = (0, 0, shape[1], shape[0])
        ctx.disable(ctx.BLEND | ctx.CULL_FACE | ctx.DEPTH_TEST)  # whatever earlier tests left
        vao.render(vertices=3)
        return np.frombuffer(fbo.read(components=4, alignment=1), np.uint8).reshape(
            shape[0], shape[1], 4)
    finally:
        for x in (fbo, out, vao, prog):
            x.release()
        ctx.extra["fbo"].use()


def test_cpu_levels_are_uploaded_and_match_the_driver(gl):
    rng = np.random.default_rng(7)
    px = rng.integers(0, 256, (32, 64, 4), dtype=np.uint8)  # noise: every level differs
    assert mipmaps.cpu_path(gl, px.shape), \
        f"llvmpipe through EGL takes the CPU path ({gl.info['GL_RENDERER']})"
    ours = gl.texture((64, 32), 4, px.tobytes())
    theirs = gl.texture((64, 32), 4, px.tobytes())
    try:
        assert mipmaps.build_mipmaps(gl, ours, px) == "cpu"
        theirs.build_mipmaps()
        expected = mipmaps.box_levels(px)
        assert len(expected) == 6, len(expected)  # 32x16 ... 1x1
        above = px
        for k, lv in enumerate(expected, start=1):
            got = _read_level(gl, ours, k, lv.shape)
            assert np.array_equal(got, lv), f"level {k}: the uploaded texels are not ours"
            # the driver's level k is the box filter of its own level k - 1 to within
            # one level (llvmpipe's fixed-point bilinear blit rounds up ~40% of texels)
            drv = _read_level(gl, theirs, k, lv.shape)
            box = mipmaps.box_levels(above)[0].astype(int)
            worst = int(np.abs(drv.astype(int) - box).max())
            assert worst <= 1, f"level {k}: the driver's box filter differs by {worst} levels"
            above = drv
    finally:
        ours.release()
        theirs.release()


@pytest.mark.parametrize("shape,path", [((48, 64, 4), "gl"), ((3, 3, 4), "gl"),
                                        ((64, 1, 4), "cpu"), ((1, 1, 4), "cpu")])
def test_power_of_two_sides_take_the_cpu_path(gl, shape, path):
    px = np.full(shape, 100, np.uint8)
    assert mipmaps.cpu_path(gl, shape) == (path == "cpu"), shape
    tex = gl.texture((shape[1], shape[0]), 4, px.tobytes())
    try:
        assert mipmaps.build_mipmaps(gl, tex, px) == path, shape
    finally:
        tex.release()
