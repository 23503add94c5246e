"""Accessor decoding (glTF 2.0 3.6 "Binary Data Storage").

Handles every componentType and type, byteStride, matrix column padding,
normalized integers, sparse substitution and accessors without a bufferView.
Every declared size is checked against the real buffer before any array is
made, so a hostile file cannot make animbake allocate what is not there.
"""

from __future__ import annotations

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from ..model import INTERPOLATIONS
from . import draco, meshopt
from . import schema as S

#: componentType -> little-endian numpy dtype (3.6.2.2 "Accessor Data Types").
COMPONENT_DTYPE = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}

#: accessor type -> (columns, rows); vectors and scalars have one column.
TYPE_SHAPE = {
    "SCALAR": (1, 1),
    "VEC2": (1, 2),
    "VEC3": (1, 3),
    "VEC4": (1, 4),
    "MAT2": (2, 2),
    "MAT3": (3, 3),
    "MAT4": (4, 4),
}

#: Divisors for normalized integers (3.11 "Animations", 3.7.2.1 table):
#: signed values map as max(c / d, -1), unsigned as c / d.
NORMALIZE_DIVISOR = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}

SPARSE_INDEX_TYPES = (5121, 5123, 5125)


def _decoded(ctype: int) -> int:
    """Bytes per component once decoded (float32 or uint32; never less than 4)."""
    return max(4, COMPONENT_DTYPE[ctype].itemsize)


def element_layout(ctype: int, atype: str) -> tuple[int, int, int, int]:
    """Byte layout of one element.

    Returns
    -------
    (size, columns, rows, column_stride)
        ``size`` is the packed element size in bytes including the column
        padding of 3.6.2.4 "Data Alignment": each matrix column starts on a
        4-byte boundary (this only matters for MAT2 of 1-byte and MAT3 of
        1- and 2-byte components).
    """
    csize = COMPONENT_DTYPE[ctype].itemsize
    cols, rows = TYPE_SHAPE[atype]
    if cols == 1:
        return rows * csize, 1, rows, rows * csize
    col_stride = -(-(rows * csize) // 4) * 4
    return cols * col_stride, cols, rows, col_stride


def last_element_size(ctype: int, atype: str) -> int:
    """Bytes the last element needs: a matrix's last column is not padded
    (3.6.2.4 "Data Alignment" pads columns so that the *next* one starts on a
    4-byte boundary; two MAT2 BYTE elements take 4 + 2 + 2... = 14 bytes)."""
    size, cols, rows, col_stride = element_layout(ctype, atype)
    if cols == 1:
        return size
    return (cols - 1) * col_stride + rows * COMPONENT_DTYPE[ctype].itemsize


def referenced(doc: dict) -> set[int]:
    """Every accessor index something in the document reads (meshes, skins,
    animations, instancing), well-formed or not."""
    out: set = set()

    def add(v):
        if type(v) is int:
            out.add(v)

    def items(d):
        return d.values() if isinstance(d, dict) else ()

    def lst(d, key):
        v = d.get(key) if isinstance(d, dict) else None
        return v if isinstance(v, list) else []

    for m in lst(doc, "meshes"):
        for p in lst(m, "primitives"):
            if not isinstance(p, dict):
                continue
            for v in items(p.get("attributes")):
                add(v)
            add(p.get("indices"))
            for t in lst(p, "targets"):
                for v in items(t):
                    add(v)
    for sk in lst(doc, "skins"):
        if isinstance(sk, dict):
            add(sk.get("inverseBindMatrices"))
    for an in lst(doc, "animations"):
        for smp in lst(an, "samplers"):
            if isinstance(smp, dict):
                add(smp.get("input"))
                add(smp.get("output"))
    for nd in lst(doc, "nodes"):
        ext = nd.get("extensions") if isinstance(nd, dict) else None
        inst = ext.get("EXT_mesh_gpu_instancing") if isinstance(ext, dict) else None
        if isinstance(inst, dict):
            for v in items(inst.get("attributes")):
                add(v)
    return out


class AccessorReader:
    """Decodes accessors of one document, with a cache.

    Parameters
    ----------
    doc : dict
        The glTF JSON.
    buffers : list of bytes
        Buffer contents, each already checked to hold ``byteLength`` bytes.
    """

    def __init__(self, doc: dict, buffers: list[bytes]):
        self.doc = doc
        self.buffers = buffers
        self.accessors = S.objects(doc, "accessors", "gltf")
        self.views = S.objects(doc, "bufferViews", "gltf")
        self._cache: dict[int, tuple[np.ndarray, dict]] = {}
        #: bytes decoded so far from accessors without a bufferView
        self.zero_fill_bytes = 0
        self._headers: dict[int, dict] = {}
        #: buffers only compressed bufferViews reference (meshopt "Fallback
        #: buffers"): never read, their bytes may be absent
        self.fallbacks = meshopt.fallback_buffers(doc)
        #: accessors whose data a Draco stream holds -> (mesh, primitive)
        self.draco = draco.accessor_map(doc)
        self._draco_done: dict[tuple[int, int], dict[int, np.ndarray]] = {}
        self._views_decoded: dict[int, np.ndarray] = {}
        #: bytes decoded so far from compressed data (MAX_DECODED_BYTES)
        self.decoded_bytes = 0
        self.component_dtype = COMPONENT_DTYPE
        meshopt.check_fallbacks(doc, self.fallbacks)

    # -- public -----------------------------------------------------------
    def info(self, i: int, where: str) -> dict:
        """Validated header of accessor ``i``: componentType, type, count, normalized."""
        h = self._headers.get(i) if type(i) is int else None
        if h is not None:
            return h
        if not (isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(self.accessors)):
            raise AnimbakeError(f"{where}: accessor {i} is out of range "
                                f"({len(self.accessors)} accessors)")
        a = self.accessors[i]
        w = f"accessors[{i}]"
        ctype = S.integer(a, "componentType", w, required=True)
        if ctype not in COMPONENT_DTYPE:
            raise AnimbakeError(f"{w}.componentType {ctype} is not a glTF component type")
        atype = S.string(a, "type", w, required=True)
        if atype not in TYPE_SHAPE:
            raise AnimbakeError(f"{w}.type '{atype}' is not a glTF accessor type")
        count = S.integer(a, "count", w, required=True, minimum=1)
        normalized = a.get("normalized", False)
        if not isinstance(normalized, bool):
            raise AnimbakeError(f"{w}.normalized must be true or false")
        if normalized and ctype not in NORMALIZE_DIVISOR:
            raise AnimbakeError(f"{w}: normalized is only allowed for 8- and 16-bit integers")
        h = {"componentType": ctype, "type": atype, "count": count, "normalized": normalized}
        self._headers[i] = h
        return h

    def check(self, i: int, where: str) -> None:
        """Validate accessor ``i`` (header, bufferView range, byte bounds,
        sparse structure) without decoding it."""
        h = self.info(i, where)
        a = self.accessors[i]
        w = f"accessors[{i}]"
        size, cols, rows, _ = element_layout(h["componentType"], h["type"])
        last = last_element_size(h["componentType"], h["type"])
        count = h["count"]
        view_index = S.index(a, "bufferView", len(self.views), w, "bufferViews")
        offset = S.integer(a, "byteOffset", w, default=0, minimum=0)
        if i in self.draco:
            pass  # its data is in a Draco stream: checked when decoded
        elif view_index is None:
            if offset:
                raise AnimbakeError(f"{w}: byteOffset without a bufferView")
            self._zero_size(count, cols * rows * _decoded(h["componentType"]), w, account=False)
        else:
            self._elements(view_index, offset, count, size, w, last)
        sparse = a.get("sparse")
        if sparse is not None:
            ws = f"{w}.sparse"
            if not isinstance(sparse, dict):
                raise AnimbakeError(f"{ws} must be an object")
            n = S.integer(sparse, "count", ws, required=True, minimum=1, maximum=count)
            for part, isize in (("indices", None), ("values", size)):
                tail = last - size if part == "values" else 0
                wp = f"{ws}.{part}"
                o = S.obj(sparse, part, ws, required=True)
                v = S.index(o, "bufferView", len(self.views), wp, "bufferViews", required=True)
                off = S.integer(o, "byteOffset", wp, default=0, minimum=0)
                if isize is None:
                    ct = S.integer(o, "componentType", wp, required=True)
                    if ct not in SPARSE_INDEX_TYPES:
                        raise AnimbakeError(f"{wp}.componentType must be 5121, 5123 or 5125")
                    isize = COMPONENT_DTYPE[ct].itemsize
                data, _ = self.view(v, f"{wp}.bufferView")
                if off + n * isize + tail > len(data):
                    raise AnimbakeError(f"{wp}: {n} {part} reach past bufferViews[{v}]")

    def _zero_size(self, count: int, elem: int, w: str, account: bool = True) -> None:
        """Refuse an accessor without a bufferView that would decode past the limits.

        ``elem`` is the decoded size of one element: components of fewer than
        4 bytes count as 4, since they are used as float32 or uint32."""
        nbytes = count * elem
        if nbytes > defaults.MAX_ZERO_ACCESSOR_BYTES:
            raise AnimbakeError(
                f"{w}: declares {count} elements ({nbytes} bytes) with no bufferView; "
                f"over the {defaults.MAX_ZERO_ACCESSOR_BYTES}-byte limit "
                "(MAX_ZERO_ACCESSOR_BYTES)")
        total = self.zero_fill_bytes + nbytes
        if total > defaults.MAX_ZERO_FILL_BYTES:
            raise AnimbakeError(
                f"{w}: accessors without a bufferView would decode to {total} bytes in all, "
                f"over the {defaults.MAX_ZERO_FILL_BYTES}-byte limit (MAX_ZERO_FILL_BYTES)")
        if account:
            self.zero_fill_bytes = total

    def _elements(self, view_index: int, offset: int, count: int, size: int, w: str,
                  last: int | None = None):
        """(bufferView bytes, stride) once ``count`` elements of ``size`` bytes at
        ``offset`` are known to fit in the view (3.6.2.4 byteStride, 3.6.2.5
        bounds); ``last`` is the last element's size (a matrix's last column
        unpadded), ``size`` by default."""
        data, view_stride = self.view(view_index, f"{w}.bufferView")
        stride = view_stride or size
        if stride < size:
            raise AnimbakeError(
                f"{w}: bufferViews[{view_index}].byteStride {stride} is smaller than "
                f"the element size {size}")
        need = offset + stride * (count - 1) + (size if last is None else last)
        if need > len(data):
            raise AnimbakeError(
                f"{w}: {count} elements at offset {offset} with stride {stride} need "
                f"{need} bytes; bufferViews[{view_index}] has {len(data)}")
        return data, stride

    def raw(self, i: int, where: str) -> np.ndarray:
        """Accessor ``i`` as stored: shape (count, components), component dtype.

        Matrices come out flattened column-major, (count, 4|9|16).
        """
        if i in self._cache:
            return self._cache[i][0]
        h = self.info(i, where)
        a = self.accessors[i]
        w = f"accessors[{i}]"
        ctype, atype, count = h["componentType"], h["type"], h["count"]
        size, cols, rows, col_stride = element_layout(ctype, atype)
        dtype = COMPONENT_DTYPE[ctype]
        ncomp = cols * rows
        view_index = S.index(a, "bufferView", len(self.views), w, "bufferViews")
        offset = S.integer(a, "byteOffset", w, default=0, minimum=0)
        if i in self.draco:
            out = self._draco_accessor(i).copy()
        elif view_index is None:
            if offset:
                raise AnimbakeError(f"{w}: byteOffset without a bufferView")
            self._zero_size(count, ncomp * _decoded(ctype), w)
            out = np.zeros((count, ncomp), dtype)  # 3.6.2.3: no bufferView = zeros
        else:
            data, stride = self._elements(view_index, offset, count, size, w,
                                          last_element_size(ctype, atype))
            if cols == 1:
                arr = np.ndarray((count, rows), dtype, buffer=data, offset=offset,
                                 strides=(stride, dtype.itemsize))
            else:
                arr = np.ndarray((count, cols, rows), dtype, buffer=data, offset=offset,
                                 strides=(stride, col_stride, dtype.itemsize))
            out = np.ascontiguousarray(arr).reshape(count, ncomp).copy()
        sparse = a.get("sparse")
        if sparse is not None:
            out = out.copy() if not out.flags.writeable else out
            self._apply_sparse(out, sparse, count, ncomp, ctype, atype, w)
        self._cache[i] = (out, h)
        return out

    def floats(self, i: int, where: str) -> np.ndarray:
        """Accessor ``i`` as float: normalized integers mapped to [0, 1] or
        [-1, 1], other integers cast. Shape (count, components), float32
        (float64 for float data is never needed: glTF floats are 32-bit).
        """
        arr = self.raw(i, where)
        h = self.info(i, where)
        if h["componentType"] == 5126:
            return arr
        if h["normalized"]:
            d = NORMALIZE_DIVISOR[h["componentType"]]
            f = arr.astype(np.float32) / np.float32(d)
            if h["componentType"] in (5120, 5122):
                np.maximum(f, -1.0, out=f)
            return f
        return arr.astype(np.float32)

    def unknown_type(self, i: int) -> bool:
        """Whether accessor ``i``'s ``type`` is a string outside the glTF list."""
        t = self.accessors[i].get("type")
        return isinstance(t, str) and t not in TYPE_SHAPE

    def compressed(self, i: int) -> bool:
        """Whether accessor ``i`` is decoded from a Draco stream (it has no
        bufferView, yet its data is in the file)."""
        return i in self.draco

    def spend_decoded(self, nbytes: int, where: str) -> None:
        """Count ``nbytes`` of decoded data against MAX_DECODED_BYTES, before decoding."""
        total = self.decoded_bytes + nbytes
        if total > defaults.MAX_DECODED_BYTES:
            raise AnimbakeError(f"{where}: compressed data would decode to {total} bytes, "
                                f"over the {defaults.MAX_DECODED_BYTES}-byte limit "
                                "(MAX_DECODED_BYTES)")
        self.decoded_bytes = total

    def _draco_accessor(self, i: int) -> np.ndarray:
        key = self.draco[i]
        if key not in self._draco_done:
            self._draco_done[key] = draco.decode_primitive(self.doc, self, *key)
        got = self._draco_done[key]
        if i not in got:  # mapped through another primitive that shares the accessor
            raise AnimbakeError(f"accessors[{i}]: its Draco primitive does not decode it")
        return got[i]

    # -- internals --------------------------------------------------------
    def view(self, v: int, where: str) -> tuple[memoryview, int | None]:
        bv = self.views[v]
        w = f"bufferViews[{v}]"
        b = S.index(bv, "buffer", len(self.buffers), w, "buffers", required=True)
        off = S.integer(bv, "byteOffset", w, default=0, minimum=0)
        length = S.integer(bv, "byteLength", w, required=True, minimum=1)
        stride = S.integer(bv, "byteStride", w, minimum=1)
        compressed = meshopt.view_extension(bv, w)
        # a fallback buffer's bytes are not loaded: its byteLength bounds the views
        size = S.integer(self.doc["buffers"][b], "byteLength", f"buffers[{b}]") \
            if b in self.fallbacks else len(self.buffers[b])
        if off + length > size:
            raise AnimbakeError(
                f"{w}: bytes {off}..{off + length} reach past buffers[{b}] "
                f"({size} bytes)")
        if compressed is not None:
            if v not in self._views_decoded:
                raw = meshopt.decode_view(self.doc, self.buffers, v, self.decoded_bytes)
                self.decoded_bytes += raw.size
                self._views_decoded[v] = raw
            return memoryview(self._views_decoded[v]), stride
        if b in self.fallbacks:
            raise AnimbakeError(f"{w}: reads buffers[{b}], a meshopt fallback buffer, "
                                "without a compressed stream")
        return memoryview(self.buffers[b])[off:off + length], stride

    def _apply_sparse(self, out, sparse, count, ncomp, ctype, atype, w):
        """3.6.2.3 "Sparse Accessors": substitute values at given indices."""
        ws = f"{w}.sparse"
        if not isinstance(sparse, dict):
            raise AnimbakeError(f"{ws} must be an object")
        n = S.integer(sparse, "count", ws, required=True, minimum=1, maximum=count)
        ind = S.obj(sparse, "indices", ws, required=True)
        val = S.obj(sparse, "values", ws, required=True)
        wi, wv = f"{ws}.indices", f"{ws}.values"
        ictype = S.integer(ind, "componentType", wi, required=True)
        if ictype not in SPARSE_INDEX_TYPES:
            raise AnimbakeError(f"{wi}.componentType must be 5121, 5123 or 5125")
        idtype = COMPONENT_DTYPE[ictype]
        vdtype = COMPONENT_DTYPE[ctype]
        size, cols, rows, col_stride = element_layout(ctype, atype)
        iv = S.index(ind, "bufferView", len(self.views), wi, "bufferViews", required=True)
        vv = S.index(val, "bufferView", len(self.views), wv, "bufferViews", required=True)
        ioff = S.integer(ind, "byteOffset", wi, default=0, minimum=0)
        voff = S.integer(val, "byteOffset", wv, default=0, minimum=0)
        idata, _ = self.view(iv, f"{wi}.bufferView")
        vdata, _ = self.view(vv, f"{wv}.bufferView")
        if ioff + n * idtype.itemsize > len(idata):
            raise AnimbakeError(f"{wi}: {n} indices reach past bufferViews[{iv}]")
        if voff + (n - 1) * size + last_element_size(ctype, atype) > len(vdata):
            raise AnimbakeError(f"{wv}: {n} values reach past bufferViews[{vv}]")
        idx = np.frombuffer(idata, idtype, n, ioff).astype(np.int64)
        if n > 1 and np.any(np.diff(idx) <= 0):
            raise AnimbakeError(f"{wi}: sparse indices must be strictly increasing")
        if idx.size and (idx[0] < 0 or idx[-1] >= count):
            raise AnimbakeError(f"{wi}: sparse index {int(idx.max())} >= count {count}")
        if cols == 1:
            vals = np.frombuffer(vdata, vdtype, n * ncomp, voff).reshape(n, ncomp)
        else:
            vals = np.ascontiguousarray(np.ndarray(
                (n, cols, rows), vdtype, buffer=vdata, offset=voff,
                strides=(size, col_stride, vdtype.itemsize))).reshape(n, ncomp)
        out[idx] = vals


def sampler_input(acc, smp: dict, where: str) -> tuple[str, int, np.ndarray]:
    """The interpolation, output accessor index and key times of an animation
    sampler, checked as glTF 2.0 3.11 says: float SCALAR input, finite times,
    strictly increasing. ``acc`` is the document's accessor reader.

    Returns
    -------
    (interpolation, output accessor index, times (K,) float64)
    """
    interp = S.string(smp, "interpolation", where, default="LINEAR")
    if interp not in INTERPOLATIONS:
        raise AnimbakeError(f"{where}.interpolation '{interp}' is not STEP, LINEAR or "
                            "CUBICSPLINE")
    ii = S.integer(smp, "input", where, required=True)
    oi = S.integer(smp, "output", where, required=True)
    hi = acc.info(ii, f"{where}.input")
    if hi["type"] != "SCALAR" or hi["componentType"] != 5126:
        raise AnimbakeError(f"{where}.input: accessor {ii} must be float SCALAR (3.11)")
    times = acc.raw(ii, f"{where}.input").reshape(-1).astype(np.float64)
    if not np.isfinite(times).all():
        raise AnimbakeError(f"{where}.input: accessor {ii} has NaN or infinite key times")
    if times.size > 1 and np.any(np.diff(times) <= 0):
        k = int(np.argmax(np.diff(times) <= 0))
        raise AnimbakeError(f"{where}.input: key times must be strictly increasing "
                            f"(key {k + 1}: {times[k + 1]:g} after {times[k]:g})")
    return interp, oi, times
