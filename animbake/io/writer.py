"""Write a model back to glTF with some animations replaced.

Everything that is not a replaced animation stays as it was: meshes,
materials, textures, images, cameras, skins, nodes (and their order),
scenes, names, extras and extensions. Accessors and bufferViews that only
the replaced animations used are dropped, the rest renumbered, and all
binary data packed into one buffer (the GLB BIN chunk, or ``<stem>.bin``
beside a ``.gltf``). External images are embedded in a GLB, and in a
``.gltf`` written to another folder (which could not reach back out of its
own folder); a ``.gltf`` beside its source keeps the URIs as they were.
"""

from __future__ import annotations

import copy
import json
import mimetypes
import os
import struct
import urllib.parse
from dataclasses import dataclass, field

import numpy as np

from ..errors import AnimbakeError, UsageError
from ..fsutil import atomic_path, check_output_path
from ..model import Clip, Model
from ..skin.weights import normalize_weights
from ..text import shorten
from . import container, draco, meshopt, meshopt_write, pointer
from . import schema as S
from .container import source_files  # noqa: F401  (the writer's inputs; batch plans them)
from .accessors import COMPONENT_DTYPE, NORMALIZE_DIVISOR, AccessorReader, element_layout
from .meshopt_write import MeshoptOptions

CTYPE = {np.dtype("<i1"): 5120, np.dtype("<u1"): 5121, np.dtype("<i2"): 5122,
         np.dtype("<u2"): 5123, np.dtype("<u4"): 5125, np.dtype("<f4"): 5126}
ARRAY_BUFFER = 34962  # bufferView.target of vertex attributes (3.6.1)
ELEMENT_ARRAY_BUFFER = 34963  # ... and of indices
TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


@dataclass
class WriteReport:
    bytes_before: int = 0
    bytes_after: int = 0
    weights_renormalized: int = 0
    files: list = field(default_factory=list)
    #: (mesh, primitive) -> (V,) new index of each vertex, where the output
    #: merged or reordered a primitive's vertices (--compress)
    vertex_remap: dict = field(default_factory=dict)


class _Packer:
    """Collects bufferViews into one new buffer."""

    def __init__(self):
        self.data = bytearray()
        self.views: list[dict] = []

    def add(self, raw: bytes, template: dict | None = None) -> int:
        while len(self.data) % 4:
            self.data.append(0)
        v = {k: val for k, val in (template or {}).items() if k not in ("buffer", "byteOffset",
                                                                         "byteLength")}
        v = {"buffer": 0, "byteOffset": len(self.data), "byteLength": len(raw), **v}
        self.data += raw
        self.views.append(v)
        return len(self.views) - 1


def _accessor_refs(doc: dict):
    """Yield (container, key) for every accessor reference the writer knows."""
    for m in doc.get("meshes", []):
        for p in m.get("primitives", []):
            attrs = p.get("attributes", {})
            for k in list(attrs):
                yield attrs, k
            if "indices" in p:
                yield p, "indices"
            for t in p.get("targets", []):
                for k in list(t):
                    yield t, k
    for s in doc.get("skins", []):
        if "inverseBindMatrices" in s:
            yield s, "inverseBindMatrices"
    for a in doc.get("animations", []):
        for s in a.get("samplers", []):
            yield s, "input"
            yield s, "output"
    for n in doc.get("nodes", []):
        inst = n.get("extensions", {}).get("EXT_mesh_gpu_instancing")
        if isinstance(inst, dict):
            attrs = inst.get("attributes", {})
            for k in list(attrs):
                yield attrs, k


def _view_refs(doc: dict):
    for a in doc.get("accessors", []):
        if "bufferView" in a:
            yield a, "bufferView"
        sp = a.get("sparse")
        if sp:
            yield sp["indices"], "bufferView"
            yield sp["values"], "bufferView"
    for im in doc.get("images", []):
        if "bufferView" in im:
            yield im, "bufferView"
    yield from _draco_view_refs(doc)


def _draco_view_refs(doc: dict):
    """bufferView references of KHR_draco_mesh_compression primitives."""
    for m in doc.get("meshes", []):
        for p in m.get("primitives", []):
            d = p.get("extensions", {}).get("KHR_draco_mesh_compression")
            if isinstance(d, dict) and "bufferView" in d:
                yield d, "bufferView"


def check_model_path(path: str) -> None:
    """Refuse a model output that is not .glb or .gltf."""
    if os.path.splitext(path)[1].lower() not in (".glb", ".gltf"):
        raise UsageError(f"-o {path}: the output must be .glb or .gltf")


def write_model(model: Model, path: str, clips: dict[int, Clip], inputs=(),
                renormalize_weights: bool = True, quantized: dict | None = None,
                compress: MeshoptOptions | None = None) -> WriteReport:
    """Write ``model`` to ``path`` (.glb or .gltf) with animations replaced.

    Parameters
    ----------
    clips : dict animation index -> Clip
        The new content of those animations; their names, extras and
        extensions are kept, and channels the reader skipped (e.g.
        KHR_animation_pointer) are carried over untouched.
    renormalize_weights : bool
        Rewrite WEIGHTS_n so every vertex's weights sum to 1 (glTF 3.7.3.3).
    quantized : dict animation index -> list (one per channel of ``clips``) of
        None or "int16"/"uint16"/"uint8"/"int8": store that channel's outputs as normalised
        integers (3.11 allows them for rotation and weights outputs). Values
        are rounded to the nearest step.
    compress : MeshoptOptions, optional
        Write every bufferView but images as EXT_meshopt_compression
        (:mod:`animbake.io.meshopt_write`), with a fallback buffer that
        holds no bytes.
    """
    w = _Writer(model, path, inputs)
    if renormalize_weights:
        w.renormalize()                  # 1. skin weights
    w.animations(clips, quantized)       # 2. replaced animations
    w.compact()                          # 3. accessors and bufferViews still read
    w.images()                           # 4. images
    w.buffer()                           # 5. one buffer
    w.encode(compress)                   # 6. meshopt, when asked
    return w.save()                      # 7. the files, complete before renamed


class _Writer:
    """The steps of :func:`write_model`, each a method, over one shared state:
    the source document ``src``, the output document ``doc``, the new
    accessors, the packer of the one output buffer and the report."""

    def __init__(self, model: Model, path: str, inputs):
        check_model_path(path)
        self.model = model
        self.path = path
        self.ext = os.path.splitext(path)[1].lower()
        # never write over anything the source reads (its .bin, its images)
        self.inputs = tuple(inputs) + source_files(model)
        check_output_path(path, self.inputs)
        self.src = src = model.gltf
        self.doc = doc = copy.deepcopy(src)
        # broken animations are carried through as they are when their
        # references are sound, else left out (the reader's warning says which)
        n_acc = len(src.get("accessors", []))
        broken = {c.index for c in model.clips if c.broken}
        self.dropped = sorted(i for i in broken
                              if not S.animation_refs_sound(doc["animations"][i], n_acc))
        for i in self.dropped:
            doc["animations"][i] = {"samplers": [], "channels": []}  # removed below
        self.reader = AccessorReader(src, model.buffers)
        self.rep = WriteReport(bytes_before=_input_size(model))
        self.new_accessors: list[tuple[dict, bytes, int | None]] = []  # after the kept ones
        self.packer = _Packer()
        self.view_map: dict[int, int] = {}
        self.out_dir = os.path.dirname(os.path.abspath(path))

    def add_accessor(self, arr: np.ndarray, atype: str | None = None, minmax: bool = False,
                     normalized: bool = False, target: int | None = None) -> int:
        a = np.ascontiguousarray(arr)
        a2 = a.reshape(len(a), -1)
        acc = {"componentType": CTYPE[a2.dtype.newbyteorder("<")], "count": int(len(a2)),
               "type": atype or TYPES[a2.shape[1]]}
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"] = [float(x) for x in a2.min(0)]
            acc["max"] = [float(x) for x in a2.max(0)]
        self.new_accessors.append((acc, a2.astype(a2.dtype.newbyteorder("<")).tobytes(),
                                   target))
        return len(self.src.get("accessors", [])) + len(self.new_accessors) - 1

    def renormalize(self) -> None:
        """Skin weights renormalised on write (3.7.3.3)."""
        done: dict[tuple, list[int]] = {}
        for m in self.doc.get("meshes", []):
            for p in m.get("primitives", []):
                attrs = p.get("attributes", {})
                sets = []
                k = 0
                while f"WEIGHTS_{k}" in attrs and f"JOINTS_{k}" in attrs:
                    sets.append(k)
                    k += 1
                if not sets:
                    continue
                key = tuple(attrs[f"WEIGHTS_{s}"] for s in sets) + \
                    tuple(attrs[f"JOINTS_{s}"] for s in sets)
                if key not in done:
                    done[key] = _renormalized(self.reader, attrs, sets, self.add_accessor,
                                              self.rep)
                for s, acc in zip(sets, done[key]):
                    if acc is not None:
                        attrs[f"WEIGHTS_{s}"] = acc

    def animations(self, clips: dict[int, Clip], quantized: dict | None) -> None:
        """Replaced animations get new samplers; skipped channels are carried over."""
        doc, add_accessor = self.doc, self.add_accessor
        for ai, clip in clips.items():
            an = doc["animations"][ai]
            old_samplers = an.get("samplers", [])
            samplers, channels = [], []
            qs = (quantized or {}).get(ai) or [None] * len(clip.channels)
            inputs_seen: dict[bytes, int] = {}  # channels with equal key times share an input
            # KHR_animation_pointer channels are written back as pointers (io/pointer.py)
            source = _source_clip(self.model, ai)
            by_target, evaluated = pointer.source_pointers(source)
            targets = pointer.channel_targets(clip.channels, by_target, qs)
            for ch, q, tgt in zip(clip.channels, qs, targets):
                if tgt is None:
                    continue
                t = ch.times.astype(np.float32)
                if t.tobytes() not in inputs_seen:
                    inputs_seen[t.tobytes()] = add_accessor(t, "SCALAR", minmax=True)
                inp = inputs_seen[t.tobytes()]
                if q is None:
                    v = ch.values.astype(np.float32)
                else:
                    d = {"int16": 32767.0, "uint16": 65535.0, "uint8": 255.0, "int8": 127.0}[q]
                    v = np.clip(np.round(ch.values * d), -d if q[0] == "i" else 0, d).astype(q)
                # CUBICSPLINE (K, 3, C): in-tangent, value, out-tangent per key (Appendix C)
                out = add_accessor(v.reshape(-1) if ch.path == "weights" else
                                   v.reshape(-1, v.shape[-1]),
                                   "SCALAR" if ch.path == "weights" else None,
                                   normalized=q is not None)
                samplers.append(_sampler(inp, out, ch.interpolation))
                channels.append({"sampler": len(samplers) - 1, "target": tgt})
            # a clip without tracks of its own (retarget) keeps the source's, exact
            _write_property_tracks(clip.properties or source.properties, add_accessor,
                                   inputs_seen, samplers, channels)
            for oc in an.get("channels", []):
                if not pointer.carried(oc, evaluated):
                    continue  # evaluated by animbake: replaced above
                samplers.append(copy.deepcopy(old_samplers[oc["sampler"]]))
                c = copy.deepcopy(oc)
                c["sampler"] = len(samplers) - 1
                channels.append(c)
            an["samplers"], an["channels"] = samplers, channels
        if self.dropped:
            doc["animations"] = [a for i, a in enumerate(doc["animations"])
                                 if i not in self.dropped]
            if not doc["animations"]:
                doc.pop("animations")

    def keep_view(self, v: int) -> int:
        """Source bufferView ``v`` copied whole (decoded, if it was compressed)."""
        if v not in self.view_map:
            data, _ = self.reader.view(v, f"bufferViews[{v}]")
            self.view_map[v] = self.packer.add(bytes(data),
                                               decoded_view(self.src["bufferViews"][v]))
        return self.view_map[v]

    def compact(self) -> None:
        """Keep the accessors still referenced, renumbered; their data packed.

        Compressed data is written decoded (draco.py, meshopt.py decode it)."""
        src, doc, reader, packer = self.src, self.doc, self.reader, self.packer
        new_accessors = self.new_accessors
        draco_targets = _strip_draco(doc)
        n_old = len(src.get("accessors", []))
        all_acc = [copy.deepcopy(a) for a in src.get("accessors", [])] + \
            [a for a, _, _ in new_accessors]
        used = sorted({c[k] for c, k in _accessor_refs(doc)})
        remap = {old: new for new, old in enumerate(used)}
        for c, k in _accessor_refs(doc):
            c[k] = remap[c[k]]
        # bufferViews some dropped accessor shared: only the bytes still read are kept
        partial = _partial_views(src, used, reader)
        compacted: dict[int, dict[int, tuple[int, int]]] = {}
        # new animation data shares one bufferView (a view per accessor costs JSON)
        shared: dict[int, int] = {}
        blob = bytearray()
        for old in used:
            if old >= n_old and not new_accessors[old - n_old][2]:
                blob += b"\0" * (-len(blob) % 4)
                shared[old] = len(blob)
                blob += new_accessors[old - n_old][1]
        shared_view = packer.add(bytes(blob)) if shared else None
        accessors = []
        for old in used:
            a = all_acc[old]
            if old in shared:
                a = dict(a)
                a["bufferView"] = shared_view
                if shared[old]:
                    a["byteOffset"] = shared[old]
            elif old >= n_old:  # new data
                a = dict(a)
                _, raw, target = new_accessors[old - n_old]
                a["bufferView"] = packer.add(raw, {"target": target} if target else None)
            elif reader.compressed(old):  # Draco: written as the plain data it decodes to
                a.pop("byteOffset", None)
                a["bufferView"] = _add_elements(packer, reader, old, draco_targets.get(old))
            elif a.get("bufferView") in partial:
                v = a["bufferView"]
                if v not in compacted:
                    compacted[v] = _compact_view(packer, reader, src, v, partial[v])
                a["bufferView"], a["byteOffset"] = compacted[v][old]
                if not a["byteOffset"]:
                    a.pop("byteOffset")
            else:
                if "bufferView" in a:
                    a["bufferView"] = self.keep_view(a["bufferView"])
                sp = a.get("sparse")
                if sp:
                    sp["indices"]["bufferView"] = self.keep_view(sp["indices"]["bufferView"])
                    sp["values"]["bufferView"] = self.keep_view(sp["values"]["bufferView"])
            accessors.append(a)
        doc["accessors"] = accessors
        if not accessors:
            doc.pop("accessors", None)

    def images(self) -> None:
        """bufferView images kept; external files embedded (GLB) or re-pointed."""
        doc, packer, model = self.doc, self.packer, self.model
        for ii, im in enumerate(doc.get("images", [])):
            if "bufferView" in im:
                im["bufferView"] = self.keep_view(im["bufferView"])
            elif isinstance(im.get("uri"), str) and not im["uri"].startswith("data:"):
                where = f"images[{ii}]"
                target = container.resolve_uri(im["uri"], model.base_dir, where)
                if self.ext == ".glb" or os.path.abspath(model.base_dir) != self.out_dir:
                    # GLB, or a .gltf in another folder (which may not reach back
                    # out of its own folder): embed the image in the buffer
                    data = container.read_file(target, what=f"{where}: '{shorten(im['uri'])}'")
                    im.pop("uri")
                    im["bufferView"] = packer.add(data)
                    im.setdefault("mimeType", mimetypes.guess_type(target)[0] or "image/png")
        doc["bufferViews"] = packer.views
        if not packer.views:
            doc.pop("bufferViews", None)

    def buffer(self) -> None:
        """One buffer: the GLB BIN chunk, or ``<stem>.bin`` beside a ``.gltf``."""
        doc, packer = self.doc, self.packer
        while len(packer.data) % 4:
            packer.data.append(0)
        if packer.data:
            buf = {"byteLength": len(packer.data)}
            old_buf = (self.src.get("buffers") or [{}])[0]
            for k in ("name", "extras", "extensions"):
                if k in old_buf:
                    buf[k] = copy.deepcopy(old_buf[k])
            for name in meshopt.EXTENSIONS:  # the one buffer is nobody's fallback
                buf.get("extensions", {}).pop(name, None)
            if buf.get("extensions") == {}:
                buf.pop("extensions")
            if self.ext == ".gltf":
                stem = os.path.splitext(os.path.basename(self.path))[0]
                buf["uri"] = urllib.parse.quote(stem + ".bin")
            doc["buffers"] = [buf]
        else:
            doc.pop("buffers", None)
        _drop_codec_extensions(doc)

    def encode(self, compress: MeshoptOptions | None) -> None:
        """EXT_meshopt_compression on every bufferView but images (meshopt_write.py)."""
        if compress is not None and self.packer.data:
            self.doc, data, self.rep.vertex_remap = meshopt_write.compress(
                self.doc, bytes(self.packer.data), compress)
            self.packer.data = bytearray(data)

    def save(self) -> WriteReport:
        """Write the file(s), each complete under a temporary name before it is renamed."""
        doc, packer, path, rep = self.doc, self.packer, self.path, self.rep
        # the JSON is made first: a value it cannot hold fails before any file is written
        js = _json_bytes(doc, separators=(",", ":"))
        if self.ext == ".glb":
            js += b" " * ((-len(js)) % 4)
            body = struct.pack("<II", len(js), container.CHUNK_JSON) + js
            if packer.data:
                body += struct.pack("<II", len(packer.data), container.CHUNK_BIN) + \
                    bytes(packer.data)
            blob = struct.pack("<III", container.GLB_MAGIC, 2, 12 + len(body)) + body
            with atomic_path(path, self.inputs) as tmp:
                with open(tmp, "wb") as f:
                    f.write(blob)
            rep.files = [path]
            rep.bytes_after = len(blob)
        else:
            binpath = os.path.join(self.out_dir,
                                   os.path.splitext(os.path.basename(path))[0] + ".bin")
            # both files complete under temporary names before either is renamed
            with atomic_path(binpath, self.inputs) as tb, atomic_path(path, self.inputs) as tg:
                with open(tb, "wb") as f:
                    f.write(bytes(packer.data))
                with open(tg, "wb") as f:
                    f.write(_json_bytes(doc, indent=1))
            rep.files = [path, binpath] if packer.data else [path]
            rep.bytes_after = os.path.getsize(path) + (os.path.getsize(binpath)
                                                       if packer.data else 0)
        return rep


def decoded_view(view: dict) -> dict:
    """A bufferView's JSON once its data is written decoded: no meshopt extension."""
    ext = view.get("extensions")
    if not isinstance(ext, dict) or not any(k in ext for k in meshopt.EXTENSIONS):
        return view
    v = dict(view)
    v["extensions"] = {k: x for k, x in ext.items() if k not in meshopt.EXTENSIONS}
    if not v["extensions"]:
        v.pop("extensions")
    return v


def _strip_draco(doc: dict) -> dict[int, int]:
    """Remove KHR_draco_mesh_compression from every primitive (its accessors are
    written decoded); returns accessor -> bufferView target for them."""
    targets: dict[int, int] = {}
    for m in doc.get("meshes", []):
        for p in m.get("primitives", []):
            ext = p.get("extensions", {})
            if draco.EXT not in ext:
                continue
            ext.pop(draco.EXT)
            if not ext:
                p.pop("extensions")
            for a in p.get("attributes", {}).values():
                targets[a] = ARRAY_BUFFER
            if "indices" in p:
                targets[p["indices"]] = ELEMENT_ARRAY_BUFFER
    return targets


def _drop_codec_extensions(doc: dict) -> None:
    """Decoded output needs no decoder: drop the codec names nothing uses any more."""
    still = set()
    for bv in doc.get("bufferViews", []):
        still |= set(bv.get("extensions", {})) & set(meshopt.EXTENSIONS)
    for m in doc.get("meshes", []):
        for p in m.get("primitives", []):
            if draco.EXT in p.get("extensions", {}):
                still.add(draco.EXT)
    gone = {draco.EXT, *meshopt.EXTENSIONS} - still
    for key in ("extensionsUsed", "extensionsRequired"):
        if key in doc:
            doc[key] = [e for e in doc[key] if e not in gone]
            if not doc[key]:
                doc.pop(key)


def _add_elements(packer: "_Packer", reader: AccessorReader, i: int, target) -> int:
    """A new bufferView holding accessor ``i`` as decoded, each element padded
    to 4 bytes where it is a vertex attribute (3.6.2.4 "Data Alignment")."""
    arr = reader.raw(i, f"accessors[{i}]")
    raw = np.ascontiguousarray(arr).view(np.uint8).reshape(len(arr), -1)
    tmpl = {"target": target} if target else {}
    if target == ARRAY_BUFFER and raw.shape[1] % 4:
        pad = np.zeros((len(raw), -raw.shape[1] % 4), np.uint8)
        raw = np.concatenate([raw, pad], 1)
        tmpl["byteStride"] = raw.shape[1]
    return packer.add(raw.tobytes(), tmpl or None)


def _partial_views(src: dict, used: list[int], reader: AccessorReader) -> dict[int, list[int]]:
    """bufferView -> kept accessors, for views that dropped accessors also read
    and that nothing but plain accessors reads (images and sparse parts keep
    the whole view): their unread bytes are left out of the output."""
    n_old = len(src.get("accessors", []))
    keep = set(u for u in used if u < n_old)
    readers: dict[int, list[int]] = {}
    whole = set()
    for i, a in enumerate(src.get("accessors", [])):
        if i not in keep:
            continue  # an unused accessor may be unsound (an unknown type is not checked)
        if "bufferView" in a:
            readers.setdefault(a["bufferView"], []).append(i)
        sp = a.get("sparse")
        if sp:
            whole.add(sp["indices"]["bufferView"])
            whole.add(sp["values"]["bufferView"])
    for i, a in enumerate(src.get("accessors", [])):  # dropped readers of kept views
        v = a.get("bufferView") if isinstance(a, dict) else None
        if i not in keep and type(v) is int and v in readers:
            readers[v].append(i)
    for im in src.get("images", []):
        if "bufferView" in im:
            whole.add(im["bufferView"])
    for c, k in _draco_view_refs(src):
        whole.add(c[k])
    out = {}
    for v, accs in readers.items():
        kept = [i for i in accs if i in keep and not reader.compressed(i)]
        if kept and len(kept) < len(accs) and v not in whole:
            out[v] = kept
    return out


def _compact_view(packer: "_Packer", reader: AccessorReader, src: dict, v: int,
                  kept: list[int]) -> dict[int, tuple[int, int]]:
    """Write the bytes of view ``v`` that accessors ``kept`` read; returns
    accessor -> (new bufferView, new byteOffset).

    An interleaved view (byteStride) keeps the columns read, with a narrower
    stride; a tightly packed one keeps the byte ranges read, each at its old
    offset modulo 4 so every accessor stays aligned (3.6.2.4)."""
    view = decoded_view(src["bufferViews"][v])
    data, stride = reader.view(v, f"bufferViews[{v}]")
    data = np.frombuffer(bytes(data), np.uint8)
    spans = []
    for i in kept:
        h = reader.info(i, f"accessors[{i}]")
        size = element_layout(h["componentType"], h["type"])[0]
        off = src["accessors"][i].get("byteOffset", 0)
        spans.append((i, off, size, h["count"]))
    if stride and all(off + size <= stride for _, off, size, _ in spans):
        cols = sorted({(off, size) for _, off, size, _ in spans})
        # merge overlapping columns
        merged: list[list[int]] = []
        for off, size in cols:
            if merged and off < merged[-1][0] + merged[-1][1]:
                merged[-1][1] = max(merged[-1][1], off + size - merged[-1][0])
            else:
                merged.append([off, size])
        rows = -(-len(data) // stride)
        full = np.zeros(rows * stride, np.uint8)
        full[:len(data)] = data
        full = full.reshape(rows, stride)
        parts, new_off, at = [], {}, 0
        for off, size in merged:
            at = -(-at // 4) * 4  # vertex attribute columns start 4-aligned
            new_off[off] = at
            parts.append((at, full[:, off:off + size]))
            at += size
        new_stride = -(-at // 4) * 4
        out = np.zeros((rows, new_stride), np.uint8)
        for at, col in parts:
            out[:, at:at + col.shape[1]] = col
        tmpl = dict(view, byteStride=new_stride)
        nv = packer.add(out.tobytes(), tmpl)
        res = {}
        for i, off, size, _ in spans:
            base = max(o for o in new_off if o <= off)
            res[i] = (nv, new_off[base] + off - base)
        return res
    # tightly packed (or strided past the stride): the byte ranges read
    ranges = []
    for i, off, size, count in spans:
        step = stride or size
        ranges.append((off, off + step * (count - 1) + size))
    ranges.sort()
    merged = []
    for a, b in ranges:
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    buf = bytearray()
    starts = []
    for a, b in merged:
        while len(buf) % 4 != a % 4:
            buf.append(0)
        starts.append((a, len(buf)))
        buf += data[a:b].tobytes()
    nv = packer.add(bytes(buf), view)
    res = {}
    for i, off, size, count in spans:
        a, na = max(((a, na) for a, na in starts if a <= off))
        res[i] = (nv, na + off - a)
    return res


def _source_clip(model: Model, index: int) -> Clip:
    """The model's clip of animation ``index`` (what the reader made of it)."""
    for c in model.clips:
        if c.index == index:
            return c
    return Clip("", index, [])


def _sampler(inp: int, out: int, interpolation: str) -> dict:
    """An animation sampler's JSON; LINEAR, the default (3.11), is left implicit as
    exporters write it, so an unreduced bake keeps the source's JSON size."""
    smp = {"input": inp, "output": out}
    if interpolation != "LINEAR":
        smp["interpolation"] = interpolation
    return smp


def _write_property_tracks(tracks: list, add_accessor, inputs_seen: dict, samplers: list,
                           channels: list) -> None:
    """KHR_animation_pointer material, camera and light tracks, as pointer channels."""
    for tr in tracks:
        t, v, atype = pointer.track_arrays(tr)
        if t.tobytes() not in inputs_seen:
            inputs_seen[t.tobytes()] = add_accessor(t, "SCALAR", minmax=True)
        samplers.append(_sampler(inputs_seen[t.tobytes()], add_accessor(v, atype),
                                 tr.interpolation))
        channels.append({"sampler": len(samplers) - 1, "target": pointer.target(tr.pointer)})


def _json_bytes(doc: dict, **kw) -> bytes:
    """``doc`` as UTF-8 JSON text that any JSON reader accepts.

    Names are data: a lone surrogate (``"\\ud800"`` in the source) cannot be
    encoded as UTF-8, so such a document is written with ASCII escapes
    instead, which read back to the same string. Non-finite numbers are not
    JSON: the reader refuses them, and one produced here is an error, never
    an ``Infinity`` literal.
    """
    try:
        text = json.dumps(doc, ensure_ascii=False, allow_nan=False, **kw)
    except ValueError as e:
        raise AnimbakeError(f"cannot write the glTF JSON: {e} (a value overflows)") from None
    try:
        return text.encode("utf-8")
    except UnicodeEncodeError:
        return json.dumps(doc, ensure_ascii=True, allow_nan=False, **kw).encode("ascii")


def _renormalized(reader: AccessorReader, attrs: dict, sets: list[int], add_accessor,
                  rep: WriteReport) -> list:
    """New WEIGHTS accessors for a primitive whose weights do not sum to 1 (else Nones)."""
    ids = [attrs[f"WEIGHTS_{s}"] for s in sets]

    def accessors(w: np.ndarray, dtype, normalized: bool = False) -> list[int]:
        return [add_accessor(np.ascontiguousarray(w[:, 4 * i:4 * i + 4], dtype), "VEC4",
                             normalized=normalized, target=ARRAY_BUFFER)
                for i in range(len(sets))]

    floats = np.concatenate([reader.floats(i, "WEIGHTS") for i in ids], 1)
    joints = np.concatenate([reader.raw(attrs[f"JOINTS_{s}"], "JOINTS") for s in sets], 1)
    w, wr = normalize_weights(joints, floats)
    ctypes = {reader.info(i, "WEIGHTS")["componentType"] for i in ids}
    if len(ctypes) == 1 and 5126 not in ctypes:
        # normalised integers: exact sums need integer rounding (largest remainder)
        ct = ctypes.pop()
        d = int(NORMALIZE_DIVISOR[ct])
        raw = np.concatenate([reader.raw(i, "WEIGHTS") for i in ids], 1)
        off = raw.astype(np.int64).sum(1) != d
        if not off.any():
            return [None] * len(sets)
        rep.weights_renormalized += int(off.sum())
        return accessors(_round_to_sum(w.astype(np.float64) * d, d), COMPONENT_DTYPE[ct], True)
    if wr.changed == 0:  # every row within the spec's bound (skin/weights.py)
        return [None] * len(sets)
    rep.weights_renormalized += wr.renormalized + wr.zero
    return accessors(w, np.float32)


def _round_to_sum(x: np.ndarray, total: int) -> np.ndarray:
    """Round rows of non-negative x to integers summing to ``total`` (largest remainder)."""
    fl = np.floor(x).astype(np.int64)
    short = total - fl.sum(1)
    order = np.argsort(-(x - fl), axis=1, kind="stable")
    ranks = np.argsort(order, axis=1)
    fl += (ranks < short[:, None]).astype(np.int64)
    return fl


def _input_size(model: Model) -> int:
    size = os.path.getsize(model.path)
    for b in model.gltf.get("buffers", []):
        uri = b.get("uri")
        if isinstance(uri, str) and not uri.startswith("data:"):
            size += os.path.getsize(container.resolve_uri(uri, model.base_dir, "buffer"))
    return size
