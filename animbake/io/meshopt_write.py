"""Write a document's buffer as ``EXT_meshopt_compression`` bufferViews.

Input -> output example::

    a baked Fox: 71 accessors in one 146 KB buffer
    -> buffer 0: the compressed streams (and any image, uncompressed);
       buffer 1: {"byteLength": N, "extensions": {"EXT_meshopt_compression":
       {"fallback": true}}}, no uri (the spec's "Fallback buffers": it holds
       no bytes, so the extension is required);
       one compressed bufferView per geometry accessor (ATTRIBUTES, or INDICES
       for indices), and one per kind of animation data: key times
       (ATTRIBUTES, no filter: exact), rotations (QUATERNION filter, int16
       normalised), translations and scales (EXPONENTIAL filter), morph
       weights (EXPONENTIAL or the stored normalised integers).

The filters are the ones gltfpack uses for animation data. What a decoder
reads back is what :func:`compress` returns (the quaternion and exponential
filters round): the caller measures its error on that.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np

from ..errors import AnimbakeError
from . import meshopt as M
from . import pointer
from .accessors import AccessorReader, element_layout

ARRAY_BUFFER = 34962
ELEMENT_ARRAY_BUFFER = 34963


@dataclass
class MeshoptOptions:
    """Precision of the lossy filters (the rest is exact)."""

    #: QUATERNION filter bits of LINEAR/STEP rotations (4..16); None keeps
    #: them as they are (float rotations then use the exponential filter, exact)
    rotation_bits: int | None = 16
    #: EXPONENTIAL filter mantissa bits of translations, scales and float
    #: morph weights (1..23; 23 keeps every float32 within half an ulp)
    float_bits: int = 23
    #: fixed-point bits of float vertex positions and morph position deltas
    #: (one exponent per component over the accessor); None: exact
    position_bits: int | None = None
    #: ... of float texture coordinates; None: exact
    texcoord_bits: int | None = None
    #: ... of float skin weights (rounded so each vertex still sums to 1); None: exact
    weight_bits: int | None = None
    #: ... of float normals and tangents; None: exact
    normal_bits: int | None = None
    #: merge a triangle primitive's identical vertices (every attribute and
    #: morph target equal) and index them, as gltfpack does; the triangles
    #: and their order stay as they are
    weld: bool = True
    #: results kept between writes of one model at several precisions (vertex-cache
    #: orders and encoded streams, keyed by their exact input bytes), or None
    memo: dict | None = field(default=None, compare=False, repr=False)


def _usage(doc: dict) -> dict[int, tuple]:
    """accessor -> (kind, interpolation): 'input', 'translation', ..., 'indices',
    and for vertex data 'POSITION', 'TEXCOORD', 'WEIGHTS' (None for the rest)."""
    use: dict[int, tuple] = {}
    for m in doc.get("meshes", []):
        for p in m.get("primitives", []):
            for name, a in p.get("attributes", {}).items():
                base = name.split("_")[0] if name[:1] != "_" else name
                use.setdefault(a, (base, None))
            for t in p.get("targets", []):
                for name, a in t.items():
                    use.setdefault(a, ("target_" + name, None))
    for an in doc.get("animations", []):
        paths: dict[int, str] = {}
        for ch in an.get("channels", []):
            # a node pointer (KHR_animation_pointer) is filtered as its node path
            paths.setdefault(ch["sampler"], pointer.plain_path(ch.get("target", {})))
        for si, s in enumerate(an.get("samplers", [])):
            use.setdefault(s["input"], ("input", None))
            use.setdefault(s["output"], (paths.get(si, "other"),
                                         s.get("interpolation", "LINEAR")))
    for m in doc.get("meshes", []):
        for p in m.get("primitives", []):
            if "indices" in p:
                use[p["indices"]] = ("indices", None)
    return use


class _Streams:
    """Accessor data gathered into streams, one compressed bufferView each."""

    def __init__(self):
        self.streams: dict[tuple, dict] = {}

    def add(self, key: tuple, raw: np.ndarray, accessors: list[tuple[int, int]],
            template: dict | None = None) -> None:
        """Append elements ``raw`` (n, stride) uint8 to stream ``key``;
        ``accessors`` are (accessor, byte offset within raw)."""
        s = self.streams.setdefault(key, {"parts": [], "size": 0, "accessors": [],
                                          "template": template or {}})
        for a, off in accessors:
            s["accessors"].append((a, s["size"] + off))
        s["parts"].append(raw)
        s["size"] += raw.size


def compress(doc: dict, data: bytes, opts: MeshoptOptions) -> tuple[dict, bytes]:
    """Rewrite ``doc`` (one buffer, ``data``) with every bufferView that only
    accessors read compressed (images and sparse parts stay as they are).

    Returns the new document, the new buffer 0, and per welded primitive
    (mesh, primitive) the new index of each of its old vertices.
    """
    doc = copy.deepcopy(doc)
    for an in doc.get("animations", []):  # LINEAR is the default (3.11): fewer JSON bytes
        for smp in an.get("samplers", []):
            if smp.get("interpolation") == "LINEAR":
                smp.pop("interpolation")
    buffers = [bytes(data)]
    reader = AccessorReader(doc, buffers)
    views = doc.get("bufferViews", [])
    accessors = doc.get("accessors", [])
    keep_plain = set()
    for a in accessors:
        sp = a.get("sparse")
        if sp:
            keep_plain.add(sp["indices"]["bufferView"])
            keep_plain.add(sp["values"]["bufferView"])
    for im in doc.get("images", []):
        if "bufferView" in im:
            keep_plain.add(im["bufferView"])
    by_view: dict[int, list[int]] = {}
    for i, a in enumerate(accessors):
        if "bufferView" in a:
            by_view.setdefault(a["bufferView"], []).append(i)
    interleaved = {v for v, accs in by_view.items() if views[v].get("byteStride") and not all(
        element_layout(reader.info(i, "")["componentType"], reader.info(i, "")["type"])[0]
        == views[v]["byteStride"] for i in accs)}
    remaps: dict[tuple[int, int], np.ndarray] = {}
    over: dict[int, np.ndarray] = _weld(doc, reader, interleaved, opts, remaps) \
        if opts.weld else {}
    use = _usage(doc)
    st = _Streams()
    for i in sorted(over):  # new index accessors (no bufferView yet)
        if "bufferView" not in doc["accessors"][i]:
            _add_accessor(st, reader, doc, i, use.get(i, ("indices", None)), {}, opts, over)
    for v, accs in sorted(by_view.items()):
        if v in keep_plain:
            continue
        view = views[v]
        stride = view.get("byteStride")
        if stride and all(element_layout(reader.info(i, "")["componentType"],
                                         reader.info(i, "")["type"])[0] == stride
                          for i in accs):
            stride = None  # each accessor tightly packed (one after another)
        if stride:  # interleaved: the whole view, as one stream with its stride
            raw, _ = reader.view(v, f"bufferViews[{v}]")
            raw = np.frombuffer(bytes(raw), np.uint8)
            if stride % 4 or stride > 256:
                keep_plain.add(v)
                continue
            rows = -(-raw.size // stride)
            full = np.zeros(rows * stride, np.uint8)
            full[:raw.size] = raw
            st.add(("view", v), full.reshape(rows, stride),
                   [(i, accessors[i].get("byteOffset", 0)) for i in accs],
                   {"byteStride": stride, **({"target": view["target"]}
                                              if "target" in view else {})})
            continue
        for i in accs:
            _add_accessor(st, reader, doc, i, use.get(i, ("vertex", None)), view, opts, over)
    doc, data = _assemble(doc, buffers[0], st, keep_plain, opts.memo)
    return doc, data, remaps


def _add_accessor(st: _Streams, reader: AccessorReader, doc: dict, i: int, use: tuple,
                  view: dict, opts: MeshoptOptions, over: dict) -> None:
    a = doc["accessors"][i]
    kind, interp = use
    if i in over:  # welded: new data, new count
        arr = over[i]
        h = {"componentType": a["componentType"], "type": a["type"], "count": a["count"],
             "normalized": a.get("normalized", False)}
    else:
        h = reader.info(i, f"accessors[{i}]")
        arr = reader.raw(i, f"accessors[{i}]")  # (count, comps), component dtype
    ctype = h["componentType"]
    if kind == "indices":
        if ctype == 5121:  # a 1-byte stride cannot be compressed: widen to uint16
            arr = arr.astype("<u2")
            a["componentType"] = 5123
        stride = arr.dtype.itemsize
        mode = "triangles" if i in _triangle_indices(doc) and h["count"] % 3 == 0 else "indices"
        st.add((mode, i), np.ascontiguousarray(arr).view(np.uint8).reshape(-1, stride),
               [(i, 0)], {"target": ELEMENT_ARRAY_BUFFER})
        a.pop("byteOffset", None)
        return
    if kind == "rotation" and interp != "CUBICSPLINE" and opts.rotation_bits and \
            h["type"] == "VEC4":
        q = reader.floats(i, f"accessors[{i}]").astype(np.float64)
        raw = M.encode_filter_quaternion(q, opts.rotation_bits)
        a["componentType"] = 5122
        a["normalized"] = True
        a.pop("min", None)
        a.pop("max", None)
        st.add(("quat", opts.rotation_bits), raw, [(i, 0)])
        return
    if ctype == 5126 and kind in ("translation", "scale", "rotation", "weights"):
        f = arr.astype(np.float32)
        raw = M.encode_filter_exponential(f, opts.float_bits)
        st.add(("exp", raw.shape[1], opts.float_bits), raw, [(i, 0)])
        return
    bits = _fixed_bits(kind, opts)
    if ctype == 5126 and bits and h["type"] in ("VEC2", "VEC3", "VEC4"):
        f, e = _fixed(arr, kind, bits)
        raw = M.encode_filter_exponential(f, bits, e)
        dec = M.filter_exponential(raw).view("<f4").reshape(f.shape)
        if "min" in a or kind == "POSITION":  # bounds of what a decoder reads
            a["min"] = [float(x) for x in dec.min(0)]
            a["max"] = [float(x) for x in dec.max(0)]
        st.add(("exp-acc", i), raw, [(i, 0)], {"target": ARRAY_BUFFER})
        a.pop("byteOffset", None)
        return
    if kind == "JOINTS" and ctype == 5123 and (not arr.size or int(arr.max()) < 256):
        arr = arr.astype(np.uint8)  # the same joints in one byte each (3.7.3.3 allows it)
        ctype = a["componentType"] = 5121
        h = dict(h, componentType=5121)
    size = element_layout(ctype, h["type"])[0]
    raw = np.ascontiguousarray(_stored(arr, h)).reshape(-1)
    if kind in ("input", "translation", "scale", "rotation", "weights", "pointer", "other"):
        # animation data without a filter: packed into one stream per element size
        pad = -raw.size % 4
        raw = np.concatenate([raw, np.zeros(pad, np.uint8)]) if pad else raw
        st.add(("anim", 4), raw.reshape(-1, 4), [(i, 0)])
        return
    if size % 4:  # a vertex attribute element padded to 4 bytes (3.6.2.4)
        k = -(-size // 4) * 4
        el = raw.reshape(h["count"], size)
        raw = np.concatenate([el, np.zeros((h["count"], k - size), np.uint8)], 1)
        st.add(("acc", i), raw, [(i, 0)], {"byteStride": k, "target": ARRAY_BUFFER})
    else:
        tmpl = {"target": view["target"]} if "target" in view else {}
        st.add(("acc", i), raw.reshape(h["count"], size), [(i, 0)], tmpl)
    a.pop("byteOffset", None)


def _weld(doc: dict, reader: AccessorReader, interleaved: set, opts: MeshoptOptions,
          remaps: dict) -> dict[int, np.ndarray]:
    """Merge identical vertices of triangle primitives; returns accessor ->
    new data, and updates the accessors' counts and the primitives' indices.

    Only primitives whose attribute, target and index accessors nothing else
    reads, stored plainly (no sparse, no interleaving), are welded. Vertices
    keep the order of their first appearance; every triangle keeps its
    corners, in order.
    """
    accessors = doc.get("accessors", [])
    kinds = {a: k for a, (k, _) in _usage(doc).items()}
    refs = _reader_counts(doc)
    over: dict[int, np.ndarray] = {}
    for mi, m in enumerate(doc.get("meshes", [])):
        for pi, p in enumerate(m.get("primitives", [])):
            if p.get("mode", 4) != 4 or "extensions" in p:
                continue
            accs = _prim_accessors(p)
            if any(refs.get(a, 0) != 1 or "sparse" in accessors[a] or "bufferView" not in
                   accessors[a] or accessors[a]["bufferView"] in interleaved for a in accs):
                continue
            attrs = [a for a in accs if a != p.get("indices")]
            welded = _weld_primitive(p, attrs, reader, accessors, kinds, opts)
            if welded is None:
                continue
            remaps[(mi, pi)], keep, idx, data = welded
            _store_welded(p, attrs, data, keep, idx, accessors, over)
    return over


def _reader_counts(doc: dict) -> dict[int, int]:
    """How many readers each accessor has: 1 per primitive that names it, 2 (not
    weldable) for skins' inverse binds and animation samplers."""
    refs: dict[int, int] = {}
    for m in doc.get("meshes", []):
        for p in m.get("primitives", []):
            for a in _prim_accessors(p):
                refs[a] = refs.get(a, 0) + 1
    for sk in doc.get("skins", []):
        if "inverseBindMatrices" in sk:
            refs[sk["inverseBindMatrices"]] = 2
    for an in doc.get("animations", []):
        for smp in an.get("samplers", []):
            refs[smp["input"]] = refs[smp["output"]] = 2
    return refs


def _weld_primitive(p: dict, attrs: list[int], reader: AccessorReader, accessors: list,
                    kinds: dict, opts: MeshoptOptions):
    """The weld of one triangle primitive, or None when it has fewer than 3
    vertices, attributes of different counts, or no whole triangles.

    Returns
    -------
    remap : (V,) int64, old vertex -> new vertex
    keep : (V',) int64, new vertex -> the old vertex it keeps
    idx : (3T,) int64 new indices, triangles in vertex-cache order (:func:`tipsify`)
    data : list of (V, C) arrays, each attribute's elements (quantised floats
        as the output will store them, so vertices equal once quantised merge)
    """
    data = []
    for a in attrs:  # vertices equal once quantised are merged too
        d = np.ascontiguousarray(reader.raw(a, ""))
        bits = _fixed_bits(kinds.get(a, ""), opts)
        if bits and accessors[a]["componentType"] == 5126 and d.ndim == 2 \
                and 2 <= d.shape[1] <= 4:
            d = _fixed(d, kinds[a], bits)[0].astype(np.float32)
        data.append(d)
    n = len(data[0])
    if any(len(d) != n for d in data) or n < 3:
        return None
    rows = np.concatenate([d.view(np.uint8).reshape(n, -1) for d in data], 1)
    rows = np.ascontiguousarray(rows).view(np.dtype((np.void, rows.shape[1]))).ravel()
    _, first, inv = np.unique(rows, return_index=True, return_inverse=True)
    weld = inv.reshape(-1)                        # old vertex -> its class
    if "indices" in p:
        old = reader.raw(p["indices"], "").reshape(-1).astype(np.int64)
    else:
        old = np.arange(n)
    if old.size % 3 or not old.size:
        return None
    # vertices in the order the triangles first use them (then the
    # unused ones): most new vertices are the codec's "next" index
    cls = _memo(opts.memo, ("tipsify", len(first)), weld[old],
                lambda t: tipsify(t, len(first)))  # triangles in vertex-cache order
    seen = np.full(len(first), -1, np.int64)
    _, pos = np.unique(cls, return_index=True)
    seen[cls[np.sort(pos)]] = np.arange(pos.size)
    unused = np.flatnonzero(seen < 0)
    seen[unused] = np.arange(pos.size, pos.size + unused.size)
    keep = np.empty(len(first), np.int64)
    keep[seen] = first                            # new vertex -> an old one
    return seen[weld], keep, seen[cls], data


def _store_welded(p: dict, attrs: list[int], data: list, keep: np.ndarray, idx: np.ndarray,
                  accessors: list, over: dict) -> None:
    """Record a welded primitive: its attributes' kept elements and its new
    indices (an index accessor added when it had none; uint16 when the
    vertices allow) in ``over``, the counts and component types in ``accessors``."""
    for a, d in zip(attrs, data):
        over[a] = d[keep]
        accessors[a]["count"] = int(len(keep))
    if "indices" in p:
        ia = p["indices"]
    else:
        ia = len(accessors)
        accessors.append({"componentType": 5125, "count": int(len(idx)),
                          "type": "SCALAR"})
        p["indices"] = ia
    ct = 5123 if len(keep) <= 65535 else 5125
    accessors[ia]["componentType"] = ct
    accessors[ia].pop("min", None)
    accessors[ia].pop("max", None)
    over[ia] = idx.astype("<u2" if ct == 5123 else "<u4").reshape(-1, 1)


def tipsify(idx: np.ndarray, nverts: int, cache: int = 16) -> np.ndarray:
    """Triangle order for a vertex cache of ``cache`` entries (Sander, Nehab and
    Barczak, "Fast triangle reordering for vertex locality", 2007): fans
    around the vertex whose neighbours are freshest. Every triangle keeps its
    corners in order. idx (3T,) -> (3T,) int64."""
    tri = np.asarray(idx, np.int64).reshape(-1, 3)
    nt = len(tri)
    if nt == 0:
        return tri.reshape(-1)
    flat = tri.reshape(-1)
    order = np.argsort(flat, kind="stable")
    starts = np.searchsorted(flat[order], np.arange(nverts + 1))
    adj = (order // 3).tolist()
    starts = starts.tolist()
    live = np.bincount(flat, minlength=nverts).tolist()
    stamp = [0] * nverts
    emitted = [False] * nt
    tl = tri.tolist()
    out = []
    dead: list = []
    s, cursor, f = cache + 1, 0, int(flat[0])
    while f >= 0:
        cand = []
        for t in adj[starts[f]:starts[f + 1]]:
            if emitted[t]:
                continue
            emitted[t] = True
            out.append(t)
            for v in tl[t]:
                dead.append(v)
                cand.append(v)
                live[v] -= 1
                if s - stamp[v] > cache:
                    stamp[v] = s
                    s += 1
        best, bp = -1, -1
        for v in cand:
            if live[v] > 0:
                p = s - stamp[v] if s - stamp[v] + 2 * live[v] <= cache else 0
                if p > bp:
                    bp, best = p, v
        if best < 0:
            while dead and best < 0:
                d = dead.pop()
                if live[d] > 0:
                    best = d
            while best < 0 and cursor < nverts:
                if live[cursor] > 0:
                    best = cursor
                cursor += 1
        f = best
    return tri[np.array(out, np.int64)].reshape(-1)


def _memo(memo: dict | None, kind: tuple, arr: np.ndarray, fn):
    """``fn(arr)``, kept in ``memo`` under ``kind`` and the exact bytes, shape and
    dtype of ``arr`` (a write at another precision often has the same
    triangles or the same stream); computed each time without a memo."""
    if memo is None:
        return fn(arr)
    arr = np.ascontiguousarray(arr)
    key = (kind, arr.dtype.str, arr.shape, arr.tobytes())
    if key not in memo:
        memo[key] = fn(arr)
    return memo[key]


def _triangle_indices(doc: dict) -> set[int]:
    """Index accessors only triangle-list primitives read (mode 1 can hold them)."""
    tri, other = set(), set()
    for m in doc.get("meshes", []):
        for p in m.get("primitives", []):
            if "indices" in p:
                (tri if p.get("mode", 4) == 4 else other).add(p["indices"])
    return tri - other


def _prim_accessors(p: dict) -> list[int]:
    out = list(p.get("attributes", {}).values())
    for t in p.get("targets", []):
        out += list(t.values())
    if "indices" in p:
        out.append(p["indices"])
    return out


def _fixed_bits(kind: str, opts: MeshoptOptions):
    """Fixed-point bits of a kind of vertex data (None: stored exactly)."""
    return {"POSITION": opts.position_bits, "target_POSITION": opts.position_bits,
            "TEXCOORD": opts.texcoord_bits, "WEIGHTS": opts.weight_bits,
            "NORMAL": opts.normal_bits, "target_NORMAL": opts.normal_bits,
            "TANGENT": opts.normal_bits, "target_TANGENT": opts.normal_bits}.get(kind)


def _fixed(arr: np.ndarray, kind: str, bits: int) -> tuple[np.ndarray, np.ndarray]:
    """(values on the fixed-point grid, float64; the column exponents).

    Rounding values already on the grid leaves them as they are, so data
    welded after quantising encodes to the same grid."""
    f = np.asarray(arr, np.float64)
    if kind == "WEIGHTS":
        f = _weights_fixed(f, bits)
    e = M.shared_exponents(f, bits)
    q = M.filter_exponential(M.encode_filter_exponential(f, bits, e))
    return q.view("<f4").reshape(f.shape).astype(np.float64), e


def _weights_fixed(w: np.ndarray, bits: int) -> np.ndarray:
    """Skin weights (V, 4) rounded to multiples of 2^-(bits-1) that still sum
    to 1 exactly (largest remainder): a fixed-point grid the exponential
    filter stores without further rounding."""
    total = 1 << (bits - 1)
    x = np.clip(w, 0, None) * total
    fl = np.floor(x).astype(np.int64)
    sums = w.sum(1)
    ok = np.abs(sums - 1.0) < 1e-3  # rows that sum to 1 (the writer renormalised them)
    short = total - fl.sum(1)
    order = np.argsort(-(x - fl), axis=1, kind="stable")
    ranks = np.argsort(order, axis=1)
    fixed = fl + (ranks < short[:, None])
    out = np.where(ok[:, None], fixed, np.round(x)).astype(np.float64) / total
    return out


def _stored(arr: np.ndarray, h: dict) -> np.ndarray:
    """An accessor's elements as stored bytes (matrix columns padded as 3.6.2.4 says)."""
    size, cols, rows, col_stride = element_layout(h["componentType"], h["type"])
    if cols == 1:
        return np.ascontiguousarray(arr).view(np.uint8).reshape(h["count"], size)
    out = np.zeros((h["count"], cols, col_stride), np.uint8)
    b = np.ascontiguousarray(arr).view(np.uint8).reshape(h["count"], cols, -1)
    out[:, :, :b.shape[2]] = b
    return out.reshape(h["count"], size)


def _assemble(doc: dict, data: bytes, st: _Streams, keep_plain: set,
              memo: dict | None = None) -> tuple[dict, bytes]:
    """The new buffers and bufferViews: compressed streams in buffer 0, their
    uncompressed layout in fallback buffer 1 (no uri, no bytes).
    """
    out = bytearray()
    views: list[dict] = []
    remap = _copy_plain_views(doc.get("bufferViews", []), keep_plain, data, out, views)
    fallback_size, new_index = _encode_streams(st, out, views, memo)
    _renumber_views(doc, new_index, remap)
    while len(out) % 4:
        out.append(0)
    doc["bufferViews"] = views
    buf0 = dict(doc["buffers"][0]) if doc.get("buffers") else {}
    buf0["byteLength"] = len(out)
    bufs = [buf0]
    if fallback_size:
        bufs.append({"byteLength": max(4, -(-fallback_size // 4) * 4),
                     "extensions": {M.EXT: {"fallback": True}}})
        for key in ("extensionsUsed", "extensionsRequired"):
            lst = doc.setdefault(key, [])
            if M.EXT not in lst:
                lst.append(M.EXT)
    doc["buffers"] = bufs
    if not out:
        raise AnimbakeError("meshopt: nothing to write")
    return doc, bytes(out)


def _copy_plain_views(old_views: list, keep_plain: set, data: bytes, out: bytearray,
                      views: list) -> dict[int, int]:
    """Copy the bufferViews kept uncompressed (images, sparse data, ...) to
    ``out``, 4-byte aligned, appending them to ``views``; returns old -> new index."""
    remap: dict[int, int] = {}
    for v in sorted(keep_plain):
        if v >= len(old_views):
            continue
        src = old_views[v]
        off = src.get("byteOffset", 0)
        while len(out) % 4:
            out.append(0)
        nv = {k: x for k, x in src.items() if k != "byteOffset"}
        nv["byteOffset"] = len(out)
        out += data[off:off + src["byteLength"]]
        remap[v] = len(views)
        views.append(nv)
    return remap


def _encode_streams(st: _Streams, out: bytearray, views: list, memo: dict | None):
    """Encode every stream into ``out`` and append its view (fallback buffer 1,
    with the ``EXT_meshopt_compression`` extension pointing into buffer 0).

    Returns
    -------
    fallback_size : int, bytes of the fallback buffer's layout
    new_index : dict accessor -> (view, byte offset in it)
    """
    fallback_size = 0
    new_index: dict[int, tuple[int, int]] = {}
    for key, s in st.streams.items():
        raw = np.concatenate(s["parts"], 0)
        stride = raw.shape[1]
        count = raw.shape[0]
        mode, filt = "ATTRIBUTES", "NONE"
        if key[0] in ("indices", "triangles"):
            mode = key[0].upper()
            idx = raw.reshape(-1).view("<u2" if stride == 2 else "<u4")
            enc = _memo(memo, (mode, stride), idx, M.encode_triangles
                        if mode == "TRIANGLES" else M.encode_indices)
        else:
            if key[0] == "quat":
                filt = "QUATERNION"
            elif key[0] in ("exp", "exp-acc"):
                filt = "EXPONENTIAL"
            enc = _memo(memo, ("ATTRIBUTES", stride), raw, M.encode_attributes)
        while len(out) % 4:
            out.append(0)
        ext = {"buffer": 0, "byteOffset": len(out), "byteLength": len(enc),
               "byteStride": stride, "count": count, "mode": mode}
        if filt != "NONE":
            ext["filter"] = filt
        out += enc
        fallback_size = -(-fallback_size // 4) * 4
        view = {"buffer": 1, "byteOffset": fallback_size, "byteLength": count * stride,
                **s["template"], "extensions": {M.EXT: ext}}
        if mode != "ATTRIBUTES":
            view.pop("byteStride", None)
        fallback_size += count * stride
        vi = len(views)
        views.append(view)
        for a, off in s["accessors"]:
            new_index[a] = (vi, off)
    return fallback_size, new_index


def _renumber_views(doc: dict, new_index: dict, remap: dict) -> None:
    """Point accessors (and their sparse parts) and images at the new views:
    a stream's view and offset (``new_index``), else the copied plain view."""
    for i, a in enumerate(doc.get("accessors", [])):
        if i in new_index:
            a["bufferView"], off = new_index[i]
            if off:
                a["byteOffset"] = off
            else:
                a.pop("byteOffset", None)
        elif "bufferView" in a:
            a["bufferView"] = remap[a["bufferView"]]
        sp = a.get("sparse")
        if sp:
            for part in ("indices", "values"):
                sp[part]["bufferView"] = remap[sp[part]["bufferView"]]
    for im in doc.get("images", []):
        if "bufferView" in im:
            im["bufferView"] = remap[im["bufferView"]]
