"""Compressed input: Draco and meshopt files from the pinned peers read as
their sources do, within the quantisation the encoder applied; the codec's
own round trips are exact; corrupt streams end in one clean error."""

import numpy as np
import pytest

from animbake.baking.vertex_cache import VertexCacheOptions, bake_vertex_cache
from animbake.errors import AnimbakeError
from animbake.io import load
from animbake.io import meshopt as M
from compressed import (ENCODERS, compress, join_glb, point_set_distance, split_glb)
from helpers import SAMPLES, assert_clean_error

#: per encoder, the coarsest quantisation it applies by default, as a fraction
#: of the bounding-box diagonal: gltf-transform draco 14-bit positions and
#: 12-bit generic attributes (skin weights); gltf-transform meshopt 8-bit
#: weights; gltfpack 14-bit positions, 12-bit rotations, 8-bit weights (-cc
#: also quantises the index and vertex order it writes more coarsely)
BOUND = {"gltf-transform-draco": 2.0 ** -13, "gltf-transform-meshopt": 2.0 ** -11,
         "gltfpack-c": 2.0 ** -12, "gltfpack-cc": 2.0 ** -11, "gltfpack-cc-khr": 2.0 ** -11}


def _cache(path, fps=5):
    m = load(str(path))
    c = bake_vertex_cache(m, VertexCacheOptions(fps=fps, animation="0", device="cpu"))
    pts = np.concatenate([v for k, v in sorted(c.items()) if k != "times"], 1)
    return c["times"], pts, m


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    d = tmp_path_factory.mktemp("compressed")
    cache = {}

    def get(encoder, sample):
        key = (encoder, sample)
        if key not in cache:
            cache[key] = compress(encoder, sample, d / f"{encoder}-{sample}")
        return cache[key]
    return get


@pytest.mark.parametrize("encoder", sorted(ENCODERS))
@pytest.mark.parametrize("sample", ["Fox.glb", "CesiumMan.glb"])
def test_decoded_vertex_cache_matches_the_source(encoder, sample, made):
    path = made(encoder, sample)
    ts, ps, _ = _cache(SAMPLES / sample)
    tc, pc, m = _cache(path)
    # gltfpack resamples at 30 fps, which can move the clip's end: common frames only
    n = min(len(ts), len(tc)) - 1
    assert np.allclose(ts[:n], tc[:n]), f"{encoder}: frame times differ"
    ps, pc = ps[:n], pc[:n]
    used = set(m.extensions_required) & {"KHR_draco_mesh_compression",
                                         "EXT_meshopt_compression", "KHR_meshopt_compression"}
    assert used, f"{encoder} wrote no compression extension: {m.extensions_required}"
    diag = float(np.linalg.norm(ps.reshape(-1, 3).max(0) - ps.reshape(-1, 3).min(0)))
    # gltfpack merges and reorders vertices: compare point sets per frame
    d = point_set_distance(ps, pc)
    bound = BOUND[encoder] * diag
    assert d.max() <= bound, (f"{encoder} {sample}: point sets {d.max():.3g} apart "
                              f"(frame {int(d.argmax())}), over {bound:.3g}")


def test_gltf_transform_meshopt_keeps_vertex_order(made):
    """gltf-transform keeps the vertices in order: compare them one by one."""
    _, ps, _ = _cache(SAMPLES / "Fox.glb")
    _, pc, _ = _cache(made("gltf-transform-meshopt", "Fox.glb"))
    assert pc.shape == ps.shape
    diag = float(np.linalg.norm(ps.reshape(-1, 3).max(0) - ps.reshape(-1, 3).min(0)))
    err = np.linalg.norm(pc - ps, axis=-1).max()
    assert err <= diag * 2.0 ** -11, f"vertex error {err:.3g}"


@pytest.mark.parametrize("encoder", ["gltfpack-cc-khr", "gltf-transform-draco"])
def test_every_command_reads_compressed_files(encoder, made, run_cli, tmp_path):
    path = made(encoder, "Fox.glb")
    for args in (["info", path], ["bake", path, "--fps", "4", "--vertices", tmp_path / "v.npz"],
                 ["bake", path, "-o", tmp_path / "b.glb", "--tolerance", "0.1%"],
                 ["bake", path, "--fps", "4", "--poses", tmp_path / "p.npz"],
                 ["render", path, "--time", "0.5", "--size", "32x32", "-o", tmp_path / "r.png"]):
        code, out, err = run_cli(*args)
        assert code == 0, f"{args[0]}: {err}"
    # the baked copy holds the decoded data and needs no decoder
    m = load(str(tmp_path / "b.glb"))
    assert not set(m.extensions_required) & {"KHR_draco_mesh_compression",
                                             "EXT_meshopt_compression",
                                             "KHR_meshopt_compression"}, m.extensions_required


# -- the codec itself --------------------------------------------------------
@pytest.mark.parametrize("stride", [4, 8, 12, 16, 20, 64, 256])
def test_attribute_round_trip_is_exact(stride):
    rng = np.random.default_rng(stride)
    for count in (1, 15, 16, 17, 300, 1000):
        smooth = np.cumsum(rng.integers(-1, 2, (count, stride)), 0).astype(np.uint8)
        noisy = rng.integers(0, 256, (count, stride), dtype=np.uint8)
        for raw in (smooth, noisy, np.zeros((count, stride), np.uint8)):
            enc = M.encode_attributes(raw)
            dec = M.decode_attributes(enc, count, stride, "t")
            assert np.array_equal(dec, raw), f"stride {stride} count {count}"
    assert len(M.encode_attributes(smooth)) < smooth.size // 2, "smooth data should compress"


def test_index_round_trip_is_exact():
    rng = np.random.default_rng(1)
    idx = rng.integers(0, 70000, 999)
    for stride in (4,):
        dec = M.decode_indices(M.encode_indices(idx), len(idx), stride, "t")
        assert np.array_equal(dec.view("<u4").reshape(-1), idx)


def test_quaternion_filter_within_its_step():
    rng = np.random.default_rng(2)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    for bits in (8, 12, 16):
        raw = M.encode_filter_quaternion(q, bits)
        out = M.filter_quaternion(M.decode_attributes(M.encode_attributes(raw), 500, 8, "t"))
        d = out.view("<i2").reshape(-1, 4) / 32767.0
        # q and -q are the same rotation
        err = np.minimum(np.abs(d - q).max(1), np.abs(d + q).max(1)).max()
        assert err <= 1.5 / (1 << (bits - 1)) + 1 / 32767, f"{bits} bits: {err}"


def test_exponential_filter_is_exact_at_23_bits_and_bounded_below():
    rng = np.random.default_rng(3)
    v = (rng.normal(size=(200, 3)) * 10.0 ** rng.integers(-6, 6, (200, 1))).astype(np.float32)
    for bits in (23, 16, 10):
        raw = M.encode_filter_exponential(v, bits)
        out = M.filter_exponential(raw).view("<f4").reshape(v.shape)
        rel = np.abs(out - v) / np.abs(v)
        assert rel.max() <= 2.0 ** -bits, f"{bits} bits: relative error {rel.max():.3g}"
    # 2^e * m is exact: a value representable in 23 bits comes back bit for bit
    w = np.array([[1.5, -0.25, 1024.0]], np.float32)
    out = M.filter_exponential(M.encode_filter_exponential(w, 23)).view("<f4")
    assert np.array_equal(out.reshape(w.shape), w)


# -- corrupt streams ---------------------------------------------------------
def _compressed_view(doc):
    for v, bv in enumerate(doc["bufferViews"]):
        ext = bv.get("extensions", {})
        for name in ("EXT_meshopt_compression", "KHR_meshopt_compression"):
            if name in ext:
                return v, name, ext[name]
    raise AssertionError("no compressed bufferView")


@pytest.mark.parametrize("how", ["truncate", "lengthen", "count", "mode", "filter", "flip",
                                 "stride", "past-buffer"])
def test_corrupt_meshopt_stream_is_a_clean_error(how, made, run_cli, tmp_path):
    doc, binchunk = split_glb(open(made("gltfpack-c", "Fox.glb"), "rb").read())
    v, name, ext = _compressed_view(doc)
    data = bytearray(binchunk)
    if how == "truncate":
        ext["byteLength"] -= 5
    elif how == "lengthen":
        ext["byteLength"] += 4
    elif how == "count":
        ext["count"] += 16
    elif how == "mode":
        ext["mode"] = "TRIANGLES"
    elif how == "filter":
        ext["filter"] = "COLOR"  # a KHR_meshopt_compression filter only
    elif how == "flip":
        off = ext.get("byteOffset", 0)
        data[off] ^= 0x40  # the header byte
    elif how == "stride":
        ext["byteStride"] = 6
    elif how == "past-buffer":
        ext["byteOffset"] = len(binchunk) - 2
    p = tmp_path / "bad.glb"
    p.write_bytes(join_glb(doc, bytes(data)))
    code, out, err = run_cli("bake", p, "--fps", "4", "--vertices", tmp_path / "v.npz")
    assert_clean_error(code, out, err, contains=f"bufferViews[{v}]")
    assert not (tmp_path / "v.npz").exists()


def test_random_meshopt_corruption_never_crashes(made, run_cli, tmp_path):
    """Random bytes in every compressed stream: success or one clean error."""
    import random
    doc, binchunk = split_glb(open(made("gltfpack-cc", "Fox.glb"), "rb").read())
    rng = random.Random(5)
    views = [bv["extensions"]["EXT_meshopt_compression"] for bv in doc["bufferViews"]
             if "EXT_meshopt_compression" in bv.get("extensions", {})]
    outcomes = {0: 0, 1: 0}
    for case in range(60):
        data = bytearray(binchunk)
        ext = rng.choice(views)
        off = ext.get("byteOffset", 0)
        for _ in range(rng.randint(1, 6)):
            data[off + rng.randrange(ext["byteLength"])] = rng.randrange(256)
        p = tmp_path / "bad.glb"
        p.write_bytes(join_glb(doc, bytes(data)))
        code, out, err = run_cli("bake", p, "--fps", "2", "--vertices", tmp_path / "v.npz")
        assert code in (0, 1), f"case {case}: exit {code}: {err}"
        assert "Traceback" not in err and "internal error" not in err, f"case {case}: {err}"
        if code == 1:
            assert_clean_error(code, out, err)
        outcomes[code] += 1
        (tmp_path / "v.npz").unlink(missing_ok=True)
    assert outcomes[1], f"random bytes in the streams should break some: {outcomes}"


@pytest.mark.parametrize("how", ["flip", "truncate", "attribute-id", "count"])
def test_corrupt_draco_stream_is_a_clean_error(how, made, run_cli, tmp_path):
    doc, binchunk = split_glb(open(made("gltf-transform-draco", "Fox.glb"), "rb").read())
    prim = doc["meshes"][0]["primitives"][0]
    ext = prim["extensions"]["KHR_draco_mesh_compression"]
    bv = doc["bufferViews"][ext["bufferView"]]
    data = bytearray(binchunk)
    if how == "flip":
        off = bv.get("byteOffset", 0)
        for k in range(0, 64, 3):
            data[off + k] ^= 0xFF
    elif how == "truncate":
        bv["byteLength"] = 10
    elif how == "attribute-id":
        ext["attributes"]["POSITION"] = 99
    elif how == "count":
        doc["accessors"][prim["attributes"]["POSITION"]]["count"] += 1
    p = tmp_path / "bad.glb"
    p.write_bytes(join_glb(doc, bytes(data)))
    code, out, err = run_cli("bake", p, "--fps", "4", "--vertices", tmp_path / "v.npz")
    assert_clean_error(code, out, err, contains="KHR_draco_mesh_compression")


def test_decoded_size_is_checked_before_decoding(made, monkeypatch):
    from animbake import defaults
    monkeypatch.setattr(defaults, "MAX_DECODED_BYTES", 1000)
    with pytest.raises(AnimbakeError, match="MAX_DECODED_BYTES"):
        load(made("gltfpack-c", "Fox.glb"))
    with pytest.raises(AnimbakeError, match="MAX_DECODED_BYTES"):
        load(made("gltf-transform-draco", "Fox.glb"))


def _canon(t):
    """Triangles (T, 3) rotated to start at their smallest index (winding kept)."""
    r = np.argmin(t, 1)
    return np.stack([np.roll(x, -k) for x, k in zip(t, r)]) if len(t) else t


def test_triangle_round_trip_keeps_every_triangle_and_winding():
    """Shared edges, recent vertices, far jumps: the codec may rotate a
    triangle's corners (Appendix A, mode 1), never change them."""
    rng = np.random.default_rng(7)
    for trial in range(300):
        t = []
        for _ in range(int(rng.integers(1, 80))):
            c = rng.integers(0, 4)
            if c == 0 or not t:
                t.append(list(rng.choice(int(rng.integers(3, 70000)), 3, replace=False)))
            else:
                a, b, cc = t[int(rng.integers(max(0, len(t) - 20), len(t)))]
                t.append([b, a, int(rng.integers(0, 40))] if c == 1 else
                         [a, cc, int(rng.integers(0, 40))] if c == 2 else [cc, b, a + 1])
        t = np.array([x for x in t if len(set(x)) == 3], np.int64)
        enc = M.encode_triangles(t.reshape(-1))
        dec = M.decode_triangles(enc, t.size, 4, "t").view("<u4").reshape(-1, 3)
        assert np.array_equal(_canon(t), _canon(dec.astype(np.int64))), f"trial {trial}"


def test_tipsify_keeps_the_triangles():
    from animbake.io.meshopt_write import tipsify
    m = load(str(SAMPLES / "CesiumMan.glb"))
    idx = m.meshes[0].primitives[0].indices
    out = tipsify(idx, m.meshes[0].primitives[0].vertex_count)
    a = {tuple(x) for x in _canon(idx.reshape(-1, 3).astype(np.int64))}
    b = {tuple(x) for x in _canon(out.reshape(-1, 3))}
    assert a == b and len(out) == len(idx)
    # and the reordered list compresses better than the original order
    assert len(M.encode_triangles(out)) < len(M.encode_triangles(idx))
