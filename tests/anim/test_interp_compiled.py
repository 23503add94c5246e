"""The compiled clip sampler (anim/_interp.c) against the numpy oracle.

STEP, LINEAR lerp and CUBICSPLINE samples must be bit-equal to
``interp.evaluate`` (the C code follows numpy's operation order); slerp
samples within 1e-12 (bit-equal wherever numpy's sin is the C library's).
"""

import gc

import numpy as np
import pytest

from animbake import defaults, parallel
from animbake.anim import _interp, compiled
from animbake.anim.interp import evaluate
from animbake.anim.sample import pose_clip, sample_clip
from animbake.io import load
from animbake.model import Channel, Clip
from animbake.oracles import interp as oracle
from helpers import SAMPLE_FILES

# every test on the compiled kernels and on their numpy oracles (tests/conftest.py)
pytestmark = pytest.mark.usefixtures("kernels")

SLERP_TOL = 1e-12


def _exact(ch: Channel) -> bool:
    return not (ch.path == "rotation" and ch.interpolation == "LINEAR")


def _compare(clip: Clip, t: np.ndarray, what: str) -> None:
    got = sample_clip(clip, t)
    want = oracle.sample_clip(clip, t)
    assert list(got) == list(want), f"{what}: same targets in the same order"
    last = {(c.node, c.path): c for c in clip.channels}
    for key, w in want.items():
        g = got[key]
        assert g.shape == w.shape and g.dtype == np.float64, (what, key, g.shape, w.shape)
        if _exact(last[key]):
            np.testing.assert_array_equal(g, w, err_msg=f"{what} {key}: bit-equal to numpy")
        else:
            assert np.array_equal(np.isnan(g), np.isnan(w)), (what, key)
            ok = ~np.isnan(w)
            err = float(np.max(np.abs(g[ok] - w[ok]), initial=0.0))
            assert err <= SLERP_TOL, f"{what} {key}: slerp differs by {err}"


def _times(clip: Clip, rng) -> dict[str, np.ndarray]:
    a, b = clip.start, clip.end
    span = max(b - a, 1e-3)
    inside = np.linspace(a, b, 257)
    keys = np.unique(np.concatenate([c.times for c in clip.channels]))
    return {
        "sorted": np.linspace(a - 0.3 * span, b + 0.3 * span, 401),
        "at keys": keys,
        "unsorted": rng.permutation(np.concatenate([inside, [a - 1, b + 1, a, b]])),
        "repeated": np.repeat(rng.uniform(a - 0.1, b + 0.1, 40), 3),
        "before and after only": np.array([a - 10.0, a - 1e-9, b + 1e-9, b + 10.0]),
        "one time": np.array([0.5 * (a + b)]),
        "empty": np.zeros(0),
    }


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=lambda p: p.split("samples/")[-1])
def test_every_sample_clip_matches_numpy(path):
    m = load(path)
    rng = np.random.default_rng(7)
    n = 0
    for clip in m.clips:
        if clip.broken or not clip.channels:
            continue
        for name, t in _times(clip, rng).items():
            _compare(clip, t, f"{path} clip {clip.name!r} {name}")
            pa, pb = pose_clip(m, clip, t), oracle.pose_clip(m, clip, t)
            for f in ("translation", "rotation", "scale", "animated"):
                np.testing.assert_allclose(getattr(pa, f), getattr(pb, f), rtol=0,
                                           atol=SLERP_TOL, err_msg=f"{path} pose {f} {name}")
            assert pa.weights.keys() == pb.weights.keys()
            for k in pa.weights:
                np.testing.assert_array_equal(pa.weights[k], pb.weights[k])
        n += 1
    assert n, "every sample has an evaluable clip"


def _random_channel(rng, node, path, interp, k, c=None):
    c = c or {"translation": 3, "scale": 3, "rotation": 4, "weights": int(rng.integers(1, 6))}[path]
    times = np.cumsum(rng.uniform(0.01, 1.0, k)) - rng.uniform(0, 2)
    shape = (k, 3, c) if interp == "CUBICSPLINE" else (k, c)
    values = rng.normal(size=shape)
    if path == "rotation" and interp != "CUBICSPLINE":
        values *= rng.uniform(0.2, 5.0, (k, 1))  # non-unit keys: normalised first
    return Channel(node, path, interp, times, values)


@pytest.mark.parametrize("interp", ["STEP", "LINEAR", "CUBICSPLINE"])
@pytest.mark.parametrize("path", ["translation", "rotation", "scale", "weights"])
def test_random_channels_match_numpy(interp, path):
    rng = np.random.default_rng(hash((interp, path)) % 2**32)
    chans = [_random_channel(rng, i, path, interp, k)
             for i, k in enumerate([1, 2, 3, 5, 17, 200])]
    clip = Clip("r", 0, chans)
    for name, t in _times(clip, rng).items():
        _compare(clip, t, f"{interp} {path} {name}")


def test_special_quaternions():
    q = np.array([0.1, -0.7, 0.3, 0.6])
    qn = q / np.linalg.norm(q)
    axis = np.array([0.0, 0.0, np.sin(0.01), np.cos(0.01)])
    chans = [
        # equal neighbours and a 0.02 rad step: nlerp branch (dot > SLERP_LINEAR_DOT)
        Channel(0, "rotation", "LINEAR", np.array([0.0, 1.0, 2.0]),
                np.array([q, 3 * q, axis])),
        # antipodal neighbours (the shorter arc is no rotation at all), and
        # nearly antipodal ones (flip, then slerp)
        Channel(1, "rotation", "LINEAR", np.array([0.0, 1.0, 2.0, 3.0]),
                np.array([qn, -qn, -qn + [0.3, 0, 0, 0], qn])),
        # 90 and 180 degrees apart
        Channel(2, "rotation", "LINEAR", np.array([0.0, 1.0, 2.0]),
                np.array([[0, 0, 0, 1.0], [0, 0, np.sqrt(0.5), np.sqrt(0.5)], [0, 0, 1.0, 0]])),
        # CUBICSPLINE passing through zero length: left as is (zero), not NaN
        Channel(3, "rotation", "CUBICSPLINE", np.array([0.0, 1.0, 2.0]),
                np.array([[[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]],
                          [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]],
                          [[1, 0, 0, 0], [0, 0, 0, 2.0], [0, 1, 0, 0]]], float)),
        # CUBICSPLINE rotation, one key with a non-unit value
        Channel(4, "rotation", "CUBICSPLINE", np.array([0.3]),
                np.array([[[9, 9, 9, 9], [0, 0, 0, 3.0], [9, 9, 9, 9]]], float)),
        Channel(5, "rotation", "STEP", np.array([0.0, 1.0]), np.array([q, 2 * axis])),
        Channel(6, "rotation", "LINEAR", np.array([0.5]), np.array([2 * q])),
    ]
    clip = Clip("q", 0, chans)
    t = np.concatenate([np.linspace(-1, 4, 501), [0.0, 1.0, 2.0, 3.0, 0.5]])
    _compare(clip, t, "special quaternions")
    got = sample_clip(clip, t)
    assert np.all(got[(3, "rotation")][t <= 1.0] == 0.0), "zero-length stays zero"
    n = np.linalg.norm(got[(2, "rotation")], axis=1)
    np.testing.assert_allclose(n, 1.0, rtol=0, atol=1e-15)
    seg = got[(1, "rotation")][(t >= 0) & (t <= 1)]
    np.testing.assert_allclose(np.abs(seg @ qn), 1.0, rtol=0, atol=1e-15,
                               err_msg="antipodal keys: no rotation")


def test_infinite_and_nan_times():
    rng = np.random.default_rng(3)
    chans = [_random_channel(rng, i, p, s, 6)
             for i, (p, s) in enumerate([(p, s) for p in ("translation", "rotation")
                                         for s in ("STEP", "LINEAR", "CUBICSPLINE")])]
    clip = Clip("x", 0, chans)
    _compare(clip, np.array([-np.inf, 0.0, np.inf]), "infinite times")
    _compare(clip, np.array([0.0, np.nan, 1.0, -0.0]), "a NaN time")


def test_duplicate_channels_later_wins_first_position():
    rng = np.random.default_rng(5)
    a = _random_channel(rng, 0, "translation", "LINEAR", 4)
    b = _random_channel(rng, 1, "rotation", "LINEAR", 4)
    c = _random_channel(rng, 0, "translation", "CUBICSPLINE", 5)
    d = _random_channel(rng, 2, "weights", "STEP", 3, c=2)
    e = _random_channel(rng, 2, "weights", "LINEAR", 3, c=3)
    clip = Clip("dup", 0, [a, b, c, d, e])
    t = np.linspace(-2, 5, 50)
    got = sample_clip(clip, t)
    assert list(got) == [(0, "translation"), (1, "rotation"), (2, "weights")]
    np.testing.assert_array_equal(got[(0, "translation")],
                                  evaluate("CUBICSPLINE", "translation", c.times, c.values, t),
                                  err_msg="the later channel wins")
    assert got[(2, "weights")].shape == (50, 3)
    _compare(clip, t, "duplicates")


def test_sample_channels_keeps_every_channel_in_order():
    rng = np.random.default_rng(6)
    chans = [_random_channel(rng, n, p, s, k) for n, p, s, k in
             [(0, "rotation", "LINEAR", 9), (0, "rotation", "STEP", 4),
              (1, "weights", "CUBICSPLINE", 3), (0, "rotation", "CUBICSPLINE", 1),
              (2, "scale", "LINEAR", 2)]]
    t = rng.uniform(-3, 6, 77)
    got = compiled.sample_channels(chans, t)
    assert len(got) == len(chans)
    for ch, g in zip(chans, got):
        w = evaluate(ch.interpolation, ch.path, ch.times, ch.values, t)
        if _exact(ch):
            np.testing.assert_array_equal(g, w, err_msg=f"{ch.interpolation} {ch.path}")
        else:
            np.testing.assert_allclose(g, w, rtol=0, atol=SLERP_TOL)
    assert compiled.sample_channels([], t) == []


def _model():
    return load([p for p in SAMPLE_FILES if p.endswith("Fox.glb")][0])


def test_pose_duplicates_and_weights_written_in_place():
    m = _model()
    rng = np.random.default_rng(11)
    n = m.rig.count
    chans = [_random_channel(rng, 3, "translation", "LINEAR", 5),
             _random_channel(rng, 3, "rotation", "CUBICSPLINE", 4),
             _random_channel(rng, 3, "translation", "STEP", 2),
             _random_channel(rng, n - 1, "scale", "LINEAR", 1),
             _random_channel(rng, 0, "weights", "LINEAR", 3, c=2)]
    clip = Clip("p", 0, chans)
    t = np.linspace(-1, 3, 33)
    a, b = pose_clip(m, clip, t), oracle.pose_clip(m, clip, t)
    for f in ("translation", "rotation", "scale", "animated"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert a.animated.sum() == 2 and a.animated[3] and a.animated[n - 1]
    assert a.weights.keys() == b.weights.keys() and a.weights[0].shape == (33, 2)
    np.testing.assert_array_equal(a.weights[0], b.weights[0])
    np.testing.assert_array_equal(a.translation[:, 3],
                                  evaluate("STEP", "translation", chans[2].times,
                                           chans[2].values, t))
    rest = np.ones(n, bool)
    rest[[3, n - 1]] = False
    np.testing.assert_array_equal(a.translation[:, rest],
                                  np.broadcast_to(m.rig.translation[rest], (33, rest.sum(), 3)))
    bad = Clip("b", 0, [_random_channel(rng, n, "translation", "LINEAR", 2)])
    with pytest.raises(ValueError, match="targets node"):
        pose_clip(m, bad, t)


@pytest.mark.compiled_only
def test_threaded_ranges_equal_single_call(monkeypatch):
    rng = np.random.default_rng(2)
    chans = [_random_channel(rng, i, p, s, int(rng.integers(1, 40)))
             for i in range(12) for p, s in [("translation", "LINEAR"), ("rotation", "LINEAR"),
                                             ("scale", "CUBICSPLINE"), ("weights", "STEP")]]
    clip = Clip("t", 0, chans)
    single = {}
    for name, t in _times(clip, rng).items():
        single[name] = (t, sample_clip(clip, t))
    monkeypatch.setattr(defaults, "INTERP_THREAD_SAMPLES", 1)
    monkeypatch.setattr(parallel, "threads", lambda: 3)
    monkeypatch.setattr(parallel, "_POOL", None)
    calls = []
    real = _interp.sample
    monkeypatch.setattr(_interp, "sample", lambda *a: calls.append(a[-4:]) or real(*a))
    for name, (t, want) in single.items():
        calls.clear()
        got = sample_clip(clip, t)
        for k in want:
            np.testing.assert_array_equal(got[k], want[k], err_msg=f"threaded {name} {k}")
        if t.size >= 48 and np.all(np.diff(t) >= 0):
            assert len(calls) == 3 and calls[0][2:] == (0, calls[0][3]), (name, calls)
            assert [c[:2] for c in calls] == [(0, len(clip.channels))] * 3, (name, calls)
        elif t.size:
            assert len(calls) == 3 and all(c[2:] == (0, t.size) for c in calls), (name, calls)


@pytest.mark.compiled_only
def test_packing_cached_per_clip_and_checked():
    rng = np.random.default_rng(4)
    chans = [_random_channel(rng, i, "translation", "LINEAR", 4) for i in range(3)]
    clip = Clip("c", 0, list(chans))
    p = compiled.packed(clip)
    assert compiled.packed(clip) is p, "repeated sampling reuses the packing"
    twin = Clip("c", 0, list(chans))
    assert compiled.packed(twin) is not p, "another Clip object has its own packing"
    t = np.linspace(-1, 3, 9)
    clip.channels[1] = _random_channel(rng, 1, "translation", "CUBICSPLINE", 3)
    assert compiled.packed(clip) is not p, "a replaced channel repacks"
    _compare(clip, t, "after replacing a channel")
    clip.channels[0].values = clip.channels[0].values * 2
    _compare(clip, t, "after replacing a channel's values")
    clip.channels.append(_random_channel(rng, 7, "rotation", "LINEAR", 3))
    _compare(clip, t, "after appending a channel")
    clip.channels.clear()
    assert sample_clip(clip, t) == {}
    key = id(twin)
    assert key in compiled._CACHE
    del twin
    gc.collect()
    assert key not in compiled._CACHE, "a dead clip's packing is dropped"


def _args(nc=1, f=4):
    """Valid arguments of _interp.sample: one LINEAR translation channel."""
    keys = np.array([0.0, 1.0])
    values = np.array([0.0, 0, 0, 1, 2, 3])
    meta = np.array([[0, 2, 0, 0, _interp.KIND_LERP, 3]] * nc, np.int64)
    outmeta = np.array([[0, 0, 3]] * nc, np.int64)
    out = np.zeros((f, 3))
    return dict(times=np.linspace(0, 1, f), order=None, F=f, keys=keys, values=values,
                aux=np.zeros(4), meta=meta, NC=nc, outmeta=outmeta, outs=(out,), c0=0, c1=nc,
                f0=0, f1=f)


def _call(**kw):
    a = _args()
    a.update(kw)
    _interp.sample(*a.values())
    return a["outs"][0]


@pytest.mark.compiled_only
def test_kernel_call_is_valid():
    want = [[0, 0, 0], [1 / 3, 2 / 3, 1], [2 / 3, 4 / 3, 2], [1, 2, 3]]
    np.testing.assert_array_equal(_call(), want)
    np.testing.assert_array_equal(_call(order=np.array([3, 1, 0, 2], np.int64)), want,
                                  err_msg="any permutation: each time at its own frame")
    t = np.array([1.0, 0.0, 2 / 3, 1 / 3])
    np.testing.assert_array_equal(_call(times=t, order=np.array([1, 3, 2, 0], np.int64)),
                                  [want[3], want[0], want[2], want[1]])


@pytest.mark.parametrize("bad, match", [
    (dict(times=np.zeros(3)), "shorter"),
    (dict(NC=2), "shorter"),
    (dict(f1=5), "range"),
    (dict(c0=1, c1=0), "range"),
    (dict(meta=np.array([[1, 2, 0, 0, 1, 3]], np.int64)), "keys out of range"),
    (dict(meta=np.array([[0, 0, 0, 0, 1, 3]], np.int64)), "key or component count"),
    (dict(meta=np.array([[0, 2, 1, 0, 1, 3]], np.int64)), "values out of range"),
    (dict(meta=np.array([[0, 2, 0, 0, 3, 3]], np.int64)), "values out of range"),
    (dict(meta=np.array([[0, 2, 0, 0, 2, 3]], np.int64)), "key or component count"),
    (dict(meta=np.array([[0, 2, 0, 1, 2, 4]], np.int64), values=np.zeros(8)), "aux"),
    (dict(meta=np.array([[0, 2, 0, 0, 9, 3]], np.int64)), "unknown kind"),
    (dict(outmeta=np.array([[1, 0, 3]], np.int64)), "output index"),
    (dict(outmeta=np.array([[0, 1, 3]], np.int64)), "output out of range"),
    (dict(outmeta=np.array([[0, 0, 2]], np.int64)), "stride"),
    (dict(outmeta=np.array([[0, -1, 3]], np.int64)), "offset"),
    (dict(outs=(np.zeros((3, 3)),)), "output out of range"),
    (dict(outs=(np.zeros((4, 6))[:, ::2],)), "writable contiguous"),
    (dict(outs=(b"\0" * 96,)), "writable contiguous"),
    (dict(outs=(np.frombuffer(bytearray(97), np.float64, 12, 1),)), "writable|aligned"),
    (dict(times=np.frombuffer(bytearray(33), np.float64, 4, 1)), "aligned"),
    (dict(keys=[0.0, 1.0]), "contiguous buffer"),
    (dict(order=np.array([0, 1, 2], np.int64)), "order shorter"),
    (dict(order=np.array([0, 1, 4, 2], np.int64)), "order.2. out of range"),
    (dict(order=np.array([0, 1, -1, 2], np.int64)), "order.2. out of range"),
])
@pytest.mark.compiled_only
def test_kernel_rejects_bad_buffers(bad, match):
    with pytest.raises(ValueError, match=match):
        _call(**bad)


@pytest.mark.compiled_only
def test_wrapper_rejects_bad_outputs():
    clip = Clip("w", 0, [Channel(0, "translation", "LINEAR", np.array([0.0, 1.0]),
                                 np.zeros((2, 3)))])
    p = compiled.packed(clip)
    t = np.zeros(2)
    om = np.array([[0, 0, 3]], np.int64)
    for out in (np.zeros((2, 3), np.float32), np.zeros((3, 2)).T):
        with pytest.raises(ValueError, match="C-contiguous float64"):
            compiled.sample_into(p, t, (out,), om)
    with pytest.raises(ValueError, match="outmeta"):
        compiled.sample_into(p, t, (np.zeros((2, 3)),), om.astype(np.int32))
    with pytest.raises(ValueError, match="times"):
        compiled.sample_into(p, np.zeros(4)[::2], (np.zeros((2, 3)),), om)
    with pytest.raises(ValueError, match="key times and values"):
        compiled.pack([Channel(0, "translation", "LINEAR", np.array([0.0, 1.0]),
                               np.zeros((3, 3)))])


@pytest.mark.compiled_only
@pytest.mark.skipif(not hasattr(__import__("os"), "fork"), reason="needs fork")
def test_threads_work_in_a_forked_child(monkeypatch):
    import os
    rng = np.random.default_rng(8)
    clip = Clip("f", 0, [_random_channel(rng, i, "translation", "LINEAR", 5) for i in range(4)])
    t = np.linspace(-1, 4, 200)
    monkeypatch.setattr(defaults, "INTERP_THREAD_SAMPLES", 1)
    monkeypatch.setattr(parallel, "threads", lambda: 2)
    monkeypatch.setattr(parallel, "_POOL", None)
    want = sample_clip(clip, t)
    # the parent's pool with both its threads started and idle: a child that
    # reused it would queue its work for threads it does not have
    import threading
    both = threading.Barrier(2)
    list(parallel.pool().map(lambda _: both.wait(10), range(2)))
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child: must not wait on the parent's (absent) threads
        ok = all(np.array_equal(sample_clip(clip, t)[k], want[k]) for k in want)
        os.write(w, b"1" if ok else b"0")
        os._exit(0)
    os.close(w)
    import select
    ready, _, _ = select.select([r], [], [], 10)
    got = os.read(r, 1) if ready else b""
    os.waitpid(pid, 0) if ready else os.kill(pid, 9)
    assert got == b"1", "sampling in a forked child finishes with the right result"


def test_pose_over_many_frame_tiles():
    # more frames than one tile of the kernel (512), sorted and not
    m = _model()
    rng = np.random.default_rng(12)
    n = m.rig.count
    chans = [_random_channel(rng, node, p, s, int(rng.integers(1, 60)))
             for node in range(n) for p, s in [("translation", "LINEAR"), ("rotation", "LINEAR"),
                                               ("scale", "CUBICSPLINE")]]
    clip = Clip("tiles", 0, chans)
    t = np.linspace(-3, 30, 1700)
    for name, tt in (("sorted", t), ("unsorted", rng.permutation(t))):
        a, b = pose_clip(m, clip, tt), oracle.pose_clip(m, clip, tt)
        np.testing.assert_array_equal(a.translation, b.translation, err_msg=name)
        np.testing.assert_array_equal(a.scale, b.scale, err_msg=name)
        np.testing.assert_allclose(a.rotation, b.rotation, rtol=0, atol=SLERP_TOL, err_msg=name)


@pytest.mark.compiled_only
def test_normalise_matches_numpy_and_checks_buffers():
    rng = np.random.default_rng(13)
    qs = [rng.normal(size=(k, 4)) * rng.uniform(0.1, 10, (k, 1)) for k in (1, 3, 40)]
    out, d = np.empty((44, 4)), np.empty(43)
    _interp.normalise(tuple(qs), out, d)
    q = np.concatenate(qs)
    qn = q / np.linalg.norm(q, axis=-1, keepdims=True)
    np.testing.assert_array_equal(out, qn, err_msg="bit-equal to np.linalg.norm")
    np.testing.assert_array_equal(d, np.sum(qn[:-1] * qn[1:], axis=-1))
    with pytest.raises(ValueError, match="too short"):
        _interp.normalise(tuple(qs), np.empty((43, 4)), d)
    with pytest.raises(ValueError, match="too short"):
        _interp.normalise(tuple(qs), out, np.empty(42))
    with pytest.raises(ValueError, match="not .K, 4. float64"):
        _interp.normalise((np.zeros(6),), out, d)
    with pytest.raises(ValueError, match="writable"):
        _interp.normalise(tuple(qs), b"\0" * 44 * 32, d)
