"""Files the Khronos validator accepts are read: an unused accessor of an
unknown type is only warned about; matrix accessors of 1- and 2-byte
components need no padding after their last column (3.6.2.4)."""

import numpy as np
import pytest

from animbake.errors import AnimbakeError
from animbake.io import load
from animbake.io.accessors import AccessorReader, last_element_size
from gltfbuild import Builder, triangle_mesh


def _mesh(b):
    triangle_mesh(b, np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32))
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]


def test_unused_accessor_of_unknown_type_is_a_warning(tmp_path, run_cli):
    b = Builder()
    _mesh(b)
    extra = b.accessor(np.zeros((2, 3), np.float32))
    b.doc["accessors"][extra]["type"] = "NotaVEC3"
    p = b.save(tmp_path / "m.gltf")
    m = load(p)
    assert any("NotaVEC3" not in w and f"accessors[{extra}].type" in w for w in m.warnings), \
        m.warnings
    code, out, err = run_cli("bake", p, "-o", tmp_path / "o.glb")
    assert code == 0, err
    assert len(load(str(tmp_path / "o.glb")).gltf["accessors"]) == extra, \
        "bake -o leaves the unusable accessor out"


def test_used_accessor_of_unknown_type_is_refused(tmp_path):
    b = Builder()
    _mesh(b)
    pos = b.doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
    b.doc["accessors"][pos]["type"] = "NotaVEC3"
    with pytest.raises(AnimbakeError, match=r"accessors\[\d+\]\.type 'NotaVEC3'"):
        load(b.save(tmp_path / "m.gltf"))


# MAT2 BYTE: columns of 2 bytes padded to 4: 8 + (4 + 2); MAT3 BYTE: 12 + (4 + 4 + 3);
# MAT3 SHORT: columns of 6 bytes padded to 8: 24 + (8 + 8 + 6)
@pytest.mark.parametrize("atype,ctype,need", [("MAT2", 5120, 14), ("MAT2", 5121, 14),
                                              ("MAT3", 5120, 23), ("MAT3", 5122, 46)])
def test_matrix_last_column_is_not_padded(atype, ctype, need):
    """Two elements: the first padded (columns on 4-byte boundaries), the
    second's last column ends where its data ends."""
    from animbake.io.accessors import element_layout
    size = element_layout(ctype, atype)[0]
    last = last_element_size(ctype, atype)
    assert size + last == need, (atype, ctype, size, last)
    dt = {5120: np.int8, 5121: np.uint8, 5122: np.int16}[ctype]
    cols, rows = {"MAT2": (2, 2), "MAT3": (3, 3)}[atype]
    csize = np.dtype(dt).itemsize
    col_stride = -(-(rows * csize) // 4) * 4
    vals = np.arange(2 * cols * rows).reshape(2, cols, rows).astype(dt)
    data = bytearray(need)
    for e in range(2):
        for c in range(cols):
            at = e * size + c * col_stride
            data[at:at + rows * csize] = vals[e, c].tobytes()
    doc = {"accessors": [{"bufferView": 0, "componentType": ctype, "type": atype, "count": 2}],
           "bufferViews": [{"buffer": 0, "byteLength": need}], "buffers": [{"byteLength": need}]}
    r = AccessorReader(doc, [bytes(data)])
    r.check(0, "t")
    got = r.raw(0, "t")
    assert np.array_equal(got, vals.reshape(2, -1)), got
    # one byte less is refused
    doc["bufferViews"][0]["byteLength"] = need - 1
    doc["buffers"][0]["byteLength"] = need - 1
    with pytest.raises(AnimbakeError, match="need"):
        AccessorReader(doc, [bytes(data[:-1])]).check(0, "t")


def test_mat2_byte_file_of_14_bytes_loads(tmp_path):
    """The validator's own case: two MAT2 BYTE elements in a 14-byte view."""
    b = Builder()
    _mesh(b)
    v = b.view(bytes(range(14)))
    b.doc.setdefault("accessors", []).append(
        {"bufferView": v, "componentType": 5120, "type": "MAT2", "count": 2})
    m = load(b.save(tmp_path / "m.glb"))
    assert len(m.gltf["accessors"]) == 2
