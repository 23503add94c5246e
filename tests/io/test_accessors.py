"""Accessor decoding: component types, normalisation, byteStride, matrix
padding, sparse, no bufferView (glTF 2.0 3.6)."""

import struct

import numpy as np
import pytest

from animbake.errors import AnimbakeError
from animbake.io.accessors import AccessorReader, element_layout


def reader(accessors, views, data: bytes):
    doc = {"accessors": accessors, "bufferViews": views}
    return AccessorReader(doc, [data])


@pytest.mark.parametrize("ctype,dt", [(5120, "<i1"), (5121, "<u1"), (5122, "<i2"),
                                      (5123, "<u2"), (5125, "<u4"), (5126, "<f4")])
@pytest.mark.parametrize("atype,n", [("SCALAR", 1), ("VEC2", 2), ("VEC3", 3), ("VEC4", 4)])
def test_every_component_and_vector_type(ctype, dt, atype, n):
    vals = (np.arange(5 * n) % 100).astype(dt).reshape(5, n)
    data = vals.tobytes() + bytes((-vals.nbytes) % 4)
    r = reader([{"bufferView": 0, "componentType": ctype, "count": 5, "type": atype}],
               [{"buffer": 0, "byteLength": len(data)}], data)
    got = r.raw(0, "t")
    assert got.dtype == np.dtype(dt) and got.shape == (5, n)
    np.testing.assert_array_equal(got, vals)


@pytest.mark.parametrize("ctype,raw,want", [
    (5120, [-128, -127, 0, 127], [-1.0, -1.0, 0.0, 1.0]),
    (5121, [0, 51, 255, 128], [0.0, 0.2, 1.0, 128 / 255]),
    (5122, [-32768, -32767, 0, 32767], [-1.0, -1.0, 0.0, 1.0]),
    (5123, [0, 65535, 13107, 1], [0.0, 1.0, 0.2, 1 / 65535]),
])
def test_normalized_integers(ctype, raw, want):
    dt = {5120: "<i1", 5121: "<u1", 5122: "<i2", 5123: "<u2"}[ctype]
    data = np.array(raw, dt).tobytes()
    data += bytes((-len(data)) % 4)
    r = reader([{"bufferView": 0, "componentType": ctype, "count": 1, "type": "VEC4",
                 "normalized": True}], [{"buffer": 0, "byteLength": len(data)}], data)
    np.testing.assert_allclose(r.floats(0, "t")[0], want, rtol=1e-6)


def test_byte_stride_interleaved():
    # interleaved: position (3 floats) + uv (2 floats) per vertex, stride 20
    rows = [struct.pack("<3f2f", i, i + 0.5, -i, i * 2, i * 3) for i in range(4)]
    data = b"".join(rows)
    r = reader([{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
                {"bufferView": 0, "byteOffset": 12, "componentType": 5126, "count": 4,
                 "type": "VEC2"}],
               [{"buffer": 0, "byteLength": len(data), "byteStride": 20}], data)
    np.testing.assert_array_equal(r.raw(0, "t")[3], [3, 3.5, -3])
    np.testing.assert_array_equal(r.raw(1, "t")[2], [4, 6])


def test_mat3_byte_columns_are_padded():
    # MAT3 of unsigned bytes: each 3-byte column padded to 4 bytes (3.6.2.4)
    assert element_layout(5121, "MAT3") == (12, 3, 3, 4)
    assert element_layout(5122, "MAT3") == (24, 3, 3, 8)
    assert element_layout(5121, "MAT2") == (8, 2, 2, 4)
    assert element_layout(5126, "MAT4") == (64, 4, 4, 16)
    data = bytes([1, 2, 3, 0, 4, 5, 6, 0, 7, 8, 9, 0])
    r = reader([{"bufferView": 0, "componentType": 5121, "count": 1, "type": "MAT3"}],
               [{"buffer": 0, "byteLength": 12}], data)
    np.testing.assert_array_equal(r.raw(0, "t")[0], [1, 2, 3, 4, 5, 6, 7, 8, 9])


def test_no_buffer_view_is_zeros_and_sparse_substitutes():
    idx = np.array([1, 3], "<u2").tobytes()
    vals = np.array([[1, 2, 3], [4, 5, 6]], "<f4").tobytes()
    data = idx + vals
    r = reader([{"componentType": 5126, "count": 5, "type": "VEC3",
                 "sparse": {"count": 2,
                            "indices": {"bufferView": 0, "componentType": 5123},
                            "values": {"bufferView": 1}}}],
               [{"buffer": 0, "byteLength": 4}, {"buffer": 0, "byteOffset": 4,
                                                 "byteLength": 24}], data)
    np.testing.assert_array_equal(r.raw(0, "t"), [[0, 0, 0], [1, 2, 3], [0, 0, 0],
                                                 [4, 5, 6], [0, 0, 0]])


def test_sparse_over_buffer_view():
    base = np.arange(12, dtype="<f4").tobytes()
    idx = np.array([2], "<u1").tobytes() + b"\0\0\0"
    vals = np.array([-1, -1, -1], "<f4").tobytes()
    data = base + idx + vals
    r = reader([{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                 "sparse": {"count": 1, "indices": {"bufferView": 1, "componentType": 5121},
                            "values": {"bufferView": 2}}}],
               [{"buffer": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 1},
                {"buffer": 0, "byteOffset": 52, "byteLength": 12}], data)
    got = r.raw(0, "t")
    np.testing.assert_array_equal(got[2], [-1, -1, -1])
    np.testing.assert_array_equal(got[3], [9, 10, 11])


@pytest.mark.parametrize("acc,views,msg", [
    ({"bufferView": 0, "componentType": 5126, "count": 1_000_000_000, "type": "VEC3"},
     [{"buffer": 0, "byteLength": 12}], "need"),
    ({"bufferView": 0, "byteOffset": 8, "componentType": 5126, "count": 1, "type": "VEC3"},
     [{"buffer": 0, "byteLength": 12}], "need"),
    ({"bufferView": 0, "componentType": 5126, "count": 1, "type": "VEC3"},
     [{"buffer": 0, "byteOffset": 8, "byteLength": 12}], "reach past"),
    ({"bufferView": 0, "componentType": 5126, "count": 2, "type": "VEC3"},
     [{"buffer": 0, "byteLength": 12, "byteStride": 4}], "smaller than the element"),
    ({"componentType": 5126, "count": 2_000_000_000, "type": "MAT4"}, [], "limit"),
    ({"bufferView": 0, "componentType": 1234, "count": 1, "type": "VEC3"},
     [{"buffer": 0, "byteLength": 12}], "componentType"),
    ({"bufferView": 0, "componentType": 5126, "count": 1, "type": "VEC5"},
     [{"buffer": 0, "byteLength": 12}], "type"),
    ({"bufferView": 0, "componentType": 5126, "count": 0, "type": "VEC3"},
     [{"buffer": 0, "byteLength": 12}], "minimum"),
    ({"bufferView": 3, "componentType": 5126, "count": 1, "type": "VEC3"},
     [{"buffer": 0, "byteLength": 12}], "out of range"),
    ({"bufferView": 0, "componentType": 5126, "count": 1, "type": "VEC3", "normalized": True},
     [{"buffer": 0, "byteLength": 12}], "normalized"),
    ({"componentType": 5126, "count": 3, "type": "SCALAR",
      "sparse": {"count": 2, "indices": {"bufferView": 0, "componentType": 5121},
                 "values": {"bufferView": 0}}},
     [{"buffer": 0, "byteLength": 12}], "strictly increasing"),
])
def test_bad_accessors_fail_before_allocating(acc, views, msg):
    data = bytes(12)
    r = reader([acc], views, data)
    with pytest.raises(AnimbakeError, match=msg):
        r.raw(0, "t")
