"""Anti-aliasing paths: the supersampled path on software GL against the MSAA path, on
real EGL renders, within the difference docs/render.md states; the compiled box filter
against its numpy oracle."""

import dataclasses

import numpy as np
import pytest

from animbake.evaluate import Evaluation
from animbake.gl.context import is_software
from animbake.io import load
from animbake.oracles import resolve as oracle
from animbake.rendering import _resolve
from animbake.rendering.antialias import (MsaaTarget, PlainTarget, SupersampleTarget,
                                          make_target)
from animbake.rendering.job import RenderJob, plan_times, shot_camera
from animbake.rendering.renderer import Renderer, RenderOptions
from helpers import SAMPLES


def _psnr(a, b):
    mse = float(((a.astype(np.float64) - b.astype(np.float64)) ** 2).mean())
    return 10 * np.log10(255.0 ** 2 / mse) if mse else float("inf")


@pytest.mark.parametrize("factor,h,w", [(2, 7, 5), (3, 4, 6), (1, 3, 3), (4, 2, 9)])
def test_box_filter_kernel_equals_its_oracle(factor, h, w):
    rng = np.random.default_rng(factor)
    src = rng.integers(0, 256, (h * factor, w * factor, 4), dtype=np.uint8)
    src[0, :factor] = 255  # a saturated block and a black one
    src[-factor:, -factor:] = 0
    out = np.empty((h, w, 4), np.uint8)
    _resolve.box_srgb(src, out, h, w, factor)
    ref = np.empty_like(out)
    oracle.box_srgb(src, ref, h, w, factor)
    assert np.array_equal(out, ref), f"factor {factor}: {np.argwhere(out != ref)[:5]}"
    # flat blocks come back unchanged (the tables round-trip every sRGB byte), top row first
    flat = np.repeat(np.repeat(np.arange(h * w * 4, dtype=np.uint8).reshape(h, w, 4), factor,
                               0), factor, 1)
    for fn in (_resolve.box_srgb, oracle.box_srgb):
        fn(flat, out, h, w, factor)
        assert np.array_equal(out, flat[::factor, ::factor][::-1]), f"{fn}: sRGB round trip"


def test_box_filter_averages_linear_light():
    # black and white halves: the mean is linear 0.5, sRGB byte 188 (not 128)
    src = np.zeros((2, 2, 4), np.uint8)
    src[:, 1] = 255
    out = np.empty((1, 1, 4), np.uint8)
    for fn in (_resolve.box_srgb, oracle.box_srgb):
        fn(src, out, 1, 1, 2)
        assert out[0, 0].tolist() == [188, 188, 188, 128], (fn, out)


@pytest.mark.parametrize("fn", [_resolve.box_srgb, oracle.box_srgb], ids=["c", "numpy"])
def test_box_filter_refuses_wrong_shapes(fn):
    with pytest.raises(ValueError):
        fn(np.zeros((4, 4, 4), np.uint8), np.zeros((1, 1, 4), np.uint8), 1, 1, 2)
    with pytest.raises(TypeError):
        fn(np.zeros((2, 2, 4), np.float32), np.zeros((1, 1, 4), np.uint8), 1, 1, 2)


def test_auto_picks_by_the_renderer_string(gl):
    soft = is_software(str(gl.info["GL_RENDERER"]))
    o = RenderOptions(width=32, height=24)
    for method, samples, cls in (("auto", 4, SupersampleTarget if soft else MsaaTarget),
                                 ("msaa", 4, MsaaTarget), ("supersample", 4, SupersampleTarget),
                                 ("auto", 0, PlainTarget)):
        t = make_target(gl, dataclasses.replace(o, antialias=method), samples)
        try:
            assert type(t) is cls, f"{method} {samples}: {type(t).__name__}"
            if cls is SupersampleTarget:
                assert t.factor == 2 and t.viewport == (0, 0, 64, 48) and t.samples == 4
        finally:
            t.release()


#: the stated difference of the supersampled path from 4x MSAA, per opaque frame
#: (docs/render.md "Anti-aliasing"): PSNR at least this, no channel further than MAX
CASES = [("CesiumMan.glb", "all", "1-30x3", 38.0, 150),
         ("Fox.glb", "Run", "1-20x2", 45.0, 140)]


@pytest.mark.parametrize("name,anim,frames,min_psnr,max_diff", CASES)
def test_supersample_matches_msaa_within_the_stated_difference(name, anim, frames, min_psnr,
                                                               max_diff, gl):
    m = load(str(SAMPLES / name))
    job = RenderJob(animation=anim, output="f_####.png", frames=frames,
                    options=RenderOptions(width=512, height=512))
    times, nums = plan_times(m, job)
    cam, bounds = shot_camera(m, job)
    ev = Evaluation.create(m, anim, times)
    imgs = {}
    for method, samples in (("msaa", 4), ("supersample", 4), ("msaa", 0)):
        r = Renderer(m, ev, dataclasses.replace(job.options, antialias=method, samples=samples),
                     bounds=bounds, shot=cam)
        try:
            assert r.target.method == (method if samples else "none")
            imgs[method, samples] = [r.render(k) for k in range(times.size)]
        finally:
            r.release()
    for k, n in enumerate(nums):
        ref, ss, plain = imgs["msaa", 4][k], imgs["supersample", 4][k], imgs["msaa", 0][k]
        p, d = _psnr(ss, ref), int(np.abs(ss.astype(int) - ref).max())
        assert p >= min_psnr and d <= max_diff, \
            f"{name} frame {n}: PSNR {p:.1f} dB (>= {min_psnr}), max diff {d} (<= {max_diff})"
        # and it anti-aliases: far nearer MSAA than no anti-aliasing is
        assert p >= _psnr(plain, ref) + 1.0, f"{name} frame {n}: no nearer MSAA than no AA"
