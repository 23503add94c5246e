"""--vat wraps vertices over rows (at most 8192 wide by default, --vat-width W):
positions reconstructed from the PNG and the JSON alone equal the vertex cache."""

import json
import zlib

import numpy as np
import pytest

from animbake.baking.vat import vat_layout
from gltfbuild import synthetic_rig
from helpers import SAMPLES, assert_clean_error

FOX = SAMPLES / "Fox.glb"


def read_png16(path):
    """(H, W, 3) uint16 texels of a 16-bit RGB PNG, decoded from its chunks here
    (filter type 0 on every row, as a VAT writer must for exact values)."""
    raw = open(path, "rb").read()
    assert raw[:8] == b"\x89PNG\r\n\x1a\n"
    i, ihdr, idat = 8, None, b""
    while i < len(raw):
        n = int.from_bytes(raw[i:i + 4], "big")
        tag, data = raw[i + 4:i + 8], raw[i + 8:i + 8 + n]
        assert zlib.crc32(tag + data) & 0xFFFFFFFF == int.from_bytes(raw[i + 8 + n:i + 12 + n],
                                                                     "big"), tag
        if tag == b"IHDR":
            ihdr = data
        elif tag == b"IDAT":
            idat += data
        i += 12 + n
    w, h = int.from_bytes(ihdr[:4], "big"), int.from_bytes(ihdr[4:8], "big")
    assert ihdr[8] == 16 and ihdr[9] == 2, "16-bit RGB"
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(h, 1 + w * 6)
    assert (rows[:, 0] == 0).all()
    return rows[:, 1:].copy().view(">u2").reshape(h, w, 3)


def decode(png, meta):
    """(F, V, 3) float64 positions from the texture and the JSON layout alone."""
    tex = read_png16(png).astype(np.float64)
    w, r, f, v = meta["width"], meta["rows_per_frame"], meta["frames"], meta["vertices"]
    assert tex.shape == (meta["height"], w, 3) and meta["height"] == f * r
    idx = np.arange(v)
    x = idx % w
    y = np.arange(f)[:, None] * r + idx[None] // w                      # (F, V)
    lo, hi = np.array(meta["bounds_min"]), np.array(meta["bounds_max"])
    out = lo + tex[y, x[None]] / 65535 * (hi - lo)
    unused = tex.reshape(f, r * w, 3)[:, v:]
    assert (unused == 0).all(), "unused texels are 0"
    return out


def _bake(run_cli, model, tmp_path, *args):
    vat, cache = tmp_path / "v.png", tmp_path / "v.npz"
    code, o, err = run_cli("bake", model, "--vat", vat, "--vertices", cache, "--device", "cpu",
                           "--json", *args)
    assert code == 0, err
    meta = json.loads((tmp_path / "v.json").read_text())
    z = np.load(cache)
    ref = np.concatenate([z[p["name"]] for p in meta["primitives"]], 1).astype(np.float64)
    return json.loads(o), meta, ref, vat


def test_layout_rule():
    assert vat_layout(1728, 15) == vat_layout(1728, 15, 1728)          # one row: as before
    lay = vat_layout(35440, 546)
    assert (lay.width, lay.rows_per_frame, lay.height) == (7088, 5, 2730)
    assert vat_layout(8192, 1).rows_per_frame == 1 and vat_layout(8193, 1).width == 4097
    assert vat_layout(1728, 15, 500).rows_per_frame == 4


@pytest.mark.parametrize("width,rows", [(None, 1), ("500", 4), ("1727", 2), ("4096", 1)])
def test_fox_reads_back_for_any_width(width, rows, run_cli, tmp_path):
    args = ["-a", "Run", "--fps", "12"] + (["--vat-width", width] if width else [])
    rep, meta, ref, vat = _bake(run_cli, FOX, tmp_path, *args)
    assert meta["format"] == "animbake-vat-2"
    assert meta["width"] == (int(width) if width else 1728) and meta["rows_per_frame"] == rows
    assert rep["vat"]["width"] == meta["width"] and rep["vat"]["height"] == meta["height"]
    got = decode(vat, meta)
    span = np.array(meta["bounds_max"]) - np.array(meta["bounds_min"])
    assert np.abs(got - ref).max() <= span.max() / 65535, "within one 16-bit step"


def test_normals_share_the_layout(run_cli, tmp_path):
    """CesiumMan (3273 vertices, with normals) at 1000 wide: 4 rows per frame; the
    decoded normals are unit vectors where vertices are, 0 texels elsewhere."""
    rep, meta, ref, vat = _bake(run_cli, SAMPLES / "CesiumMan.glb", tmp_path, "--fps", "5",
                                "--vat-width", "1000")
    assert (meta["width"], meta["rows_per_frame"]) == (1000, 4)
    tex = read_png16(tmp_path / meta["normals"]).astype(np.float64)
    assert tex.shape == (meta["height"], 1000, 3)
    per = tex.reshape(meta["frames"], 4000, 3)
    n = per[:, :meta["vertices"]] / 65535 * 2 - 1
    assert np.abs(np.linalg.norm(n, axis=2) - 1).max() < 1e-3
    assert (per[:, meta["vertices"]:] == 0).all()


def test_35k_vertices_wrap_within_8192(run_cli, tmp_path):
    """The character the first-hour user baked: 35,440 vertices. Default: 7088 x 5
    rows per frame (no 35,440-wide texture), read back exactly."""
    rig = synthetic_rig(tmp_path / "big.glb", vertices=35440, joints=20, keys=4, duration=1.0)
    rep, meta, ref, vat = _bake(run_cli, rig, tmp_path, "--fps", "3")
    assert (meta["width"], meta["rows_per_frame"]) == (7088, 5)
    assert meta["height"] == 5 * meta["frames"] and meta["width"] <= 8192
    assert not [w for w in rep["warnings"] if "vat" in w["message"].lower()], rep["warnings"]
    got = decode(vat, meta)
    span = np.array(meta["bounds_max"]) - np.array(meta["bounds_min"])
    assert np.abs(got - ref).max() <= span.max() / 65535


@pytest.mark.parametrize("args,says,code", [
    (["--vat-width", "0"], "--vat-width 0", 2),
    (["--vat-width", "16385"], "--vat-width 16385", 2),
])
def test_bad_width(args, says, code, run_cli, tmp_path):
    c, o, err = run_cli("bake", FOX, "--vat", tmp_path / "v.png", *args)
    assert_clean_error(c, o, err, says, code)
    assert not list(tmp_path.iterdir())


def test_width_without_vat_is_a_usage_error(run_cli, tmp_path):
    c, o, err = run_cli("bake", FOX, "--vertices", tmp_path / "v.npz", "--vat-width", "64")
    assert_clean_error(c, o, err, "--vat-width applies to --vat", 2)
