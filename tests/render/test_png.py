"""The PNG encoder (rendering/muxers.encode_png), read back by Pillow and by hand."""

import io
import struct
import zlib

import numpy as np
import pytest
from PIL import Image

from animbake.rendering.muxers import encode_png


def _chunks(data):
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, out = 8, []
    while pos < len(data):
        n = struct.unpack(">I", data[pos:pos + 4])[0]
        tag, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + n]
        crc = struct.unpack(">I", data[pos + 8 + n:pos + 12 + n])[0]
        assert crc == zlib.crc32(tag + body), f"{tag}: bad CRC"
        out.append((tag, body))
        pos += 12 + n
    return out


@pytest.mark.parametrize("shape", [(1, 1, 4), (3, 5, 4), (64, 48, 4), (7, 1, 4)])
@pytest.mark.parametrize("level", [0, 1, 6, 9])
def test_pillow_reads_back_every_pixel(shape, level):
    px = np.random.default_rng(shape[0] * 10 + level).integers(0, 256, shape, dtype=np.uint8)
    back = Image.open(io.BytesIO(encode_png(px, level)))
    assert back.mode == "RGBA" and back.size == (shape[1], shape[0]), (back.mode, back.size)
    assert np.array_equal(np.asarray(back), px), f"{shape} at level {level}"


def test_layout_and_up_filter_by_hand():
    px = np.arange(2 * 3 * 4, dtype=np.uint8).reshape(2, 3, 4) * 11
    chunks = _chunks(encode_png(px))
    assert [t for t, _ in chunks] == [b"IHDR", b"IDAT", b"IEND"], "no ancillary chunks"
    assert struct.unpack(">IIBBBBB", chunks[0][1]) == (3, 2, 8, 6, 0, 0, 0)
    raw = np.frombuffer(zlib.decompress(chunks[1][1]), np.uint8).reshape(2, 13)
    assert raw[:, 0].tolist() == [2, 2], "every row filtered Up (type 2)"
    assert np.array_equal(raw[0, 1:], px[0].ravel()), "the first row is its own difference"
    want = (px[1].ravel().astype(int) - px[0].ravel().astype(int)) % 256
    assert np.array_equal(raw[1, 1:], want), "row 1 is its difference from row 0, modulo 256"


def test_same_frame_same_bytes_and_level_matters():
    px = np.zeros((64, 64, 4), np.uint8)
    px[16:48, 16:48] = (200, 90, 40, 255)
    assert encode_png(px, 6) == encode_png(px.copy(), 6)
    assert len(encode_png(px, 0)) > len(encode_png(px, 9)), "level 0 stores, 9 compresses"


def test_level_1_is_deflated_run_length():
    """Level 1 (the default) deflates with zlib's Z_RLE strategy; other levels with
    zlib's default strategy."""
    px = np.zeros((64, 64, 4), np.uint8)
    px[..., 3] = 255
    px[10:50, 20:40] = (30, 140, 220, 255)
    for level, strategy in ((1, zlib.Z_RLE), (6, zlib.Z_DEFAULT_STRATEGY)):
        idat = _chunks(encode_png(px, level))[1][1]
        co = zlib.compressobj(level, zlib.DEFLATED, 15, 8, strategy)
        raw = zlib.decompress(idat)
        assert idat == co.compress(raw) + co.flush(), f"level {level}: strategy {strategy}"
