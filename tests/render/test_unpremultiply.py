"""A transparent render's colours: premultiplied over black in linear light, undone."""

import numpy as np

from animbake.rendering.renderer import _unpremultiply, linear_to_srgb, srgb_to_linear


def _every_pixel(img):
    """The rule on every pixel: linear colour / alpha, re-encoded (alpha 0: black)."""
    a = img[..., 3:4].astype(np.float64) / 255.0
    lin = srgb_to_linear(img[..., :3] / 255.0)
    lin = np.where(a > 0, lin / np.maximum(a, 1e-6), 0.0)
    out = img.copy()
    out[..., :3] = np.round(linear_to_srgb(lin) * 255.0).astype(np.uint8)
    return out


def test_only_edges_change_and_all_alphas_agree_with_the_rule():
    rng = np.random.default_rng(3)
    img = rng.integers(0, 256, (64, 256, 4), dtype=np.uint8)
    img[0, :, 3] = np.arange(256)  # every alpha value once
    img[1:20, :, 3] = 255
    img[20:30, :, 3] = 0
    got = _unpremultiply(img, (0, 0, 0, 0))
    assert np.array_equal(got, _every_pixel(img)), "differs from the per-pixel rule"
    assert np.array_equal(got[1:20], img[1:20]), "opaque pixels must keep their colour"
    assert not got[20:30, :, :3].any(), "empty pixels must be black"
    assert np.array_equal(got[..., 3], img[..., 3]), "alpha is unchanged"
    # a half-covered mid-grey edge: 50% alpha over black -> its colour / 0.5 in linear light
    edge = np.array([[[100, 100, 100, 128]]], np.uint8)
    want = round(float(linear_to_srgb(srgb_to_linear(100 / 255) / (128 / 255))) * 255)
    assert _unpremultiply(edge, (0, 0, 0, 0))[0, 0, 0] == want, want
