"""Rewrite a glTF file's animation channels as KHR_animation_pointer channels (tests)."""

from __future__ import annotations

import json
import shutil
import struct
from pathlib import Path

GLB_MAGIC, CHUNK_JSON = 0x46546C67, 0x4E4F534A


def read_doc(path) -> tuple[dict, bytes | None]:
    """(JSON document, BIN chunk or None) of a .gltf or .glb."""
    data = Path(path).read_bytes()
    if data[:4] == b"glTF":
        n = struct.unpack_from("<I", data, 12)[0]
        doc = json.loads(data[20:20 + n])
        rest = data[20 + n:]
        return doc, (rest[8:8 + struct.unpack_from("<I", rest, 0)[0]] if rest else None)
    return json.loads(data), None


def write_doc(path, doc: dict, binchunk: bytes | None) -> str:
    path = Path(path)
    if path.suffix == ".glb":
        js = json.dumps(doc).encode()
        js += b" " * ((-len(js)) % 4)
        out = bytearray(struct.pack("<III", GLB_MAGIC, 2, 0))
        out += struct.pack("<II", len(js), CHUNK_JSON) + js
        if binchunk:
            b = bytes(binchunk) + b"\0" * ((-len(binchunk)) % 4)
            out += struct.pack("<II", len(b), 0x004E4942) + b
        struct.pack_into("<I", out, 8, len(out))
        path.write_bytes(bytes(out))
    else:
        path.write_text(json.dumps(doc))
    return str(path)


def pointerize(doc: dict, mesh_weights: bool = False) -> int:
    """Rewrite every node channel of ``doc`` in place as a pointer; returns how many.

    With ``mesh_weights``, a weights channel of a node whose mesh only it uses
    (and that has no ``weights`` of its own) becomes ``/meshes/M/weights``.
    """
    nodes = doc.get("nodes", [])
    users: dict[int, list[int]] = {}
    for i, n in enumerate(nodes):
        if "mesh" in n:
            users.setdefault(n["mesh"], []).append(i)
    k = 0
    for an in doc.get("animations", []):
        for ch in an.get("channels", []):
            t = ch["target"]
            if t.get("path") == "pointer" or "node" not in t:
                continue
            node, path = t.pop("node"), t["path"]
            ptr = f"/nodes/{node}/{path}"
            if mesh_weights and path == "weights":
                m = nodes[node].get("mesh")
                if users.get(m) == [node] and "weights" not in nodes[node]:
                    ptr = f"/meshes/{m}/weights"
            t["path"] = "pointer"
            t["extensions"] = {"KHR_animation_pointer": {"pointer": ptr}}
            k += 1
    used = doc.setdefault("extensionsUsed", [])
    if "KHR_animation_pointer" not in used:
        used.append("KHR_animation_pointer")
    return k


def edited_copy(src, dst_dir, edit) -> str:
    """Copy ``src`` (and, for a .gltf, every file beside it) into ``dst_dir`` with
    ``edit(doc)`` applied to its JSON; returns the new file's path."""
    src, dst_dir = Path(src), Path(dst_dir)
    dst_dir.mkdir(parents=True, exist_ok=True)
    if src.suffix == ".gltf":
        for f in src.parent.iterdir():
            if f.is_file() and f != src:
                shutil.copy(f, dst_dir / f.name)
    doc, binchunk = read_doc(src)
    edit(doc)
    return write_doc(dst_dir / src.name, doc, binchunk)


def name_nodes(doc: dict) -> None:
    """Give every node a unique name (three.js binds tracks by node name)."""
    for i, n in enumerate(doc.get("nodes", [])):
        n["name"] = f"n{i}"


def split_weights(doc: dict, model) -> int:
    """Rewrite every ``/nodes/N/weights`` pointer channel of ``doc`` (read as
    ``model``) as one ``/nodes/N/weights/K`` channel per morph target, each with
    its own output accessor and the same input; returns how many. The new
    accessors' data goes into a new buffer (a data URI)."""
    import base64

    import numpy as np

    from animbake.io.accessors import AccessorReader
    reader = AccessorReader(model.gltf, model.buffers)
    blob = bytearray()
    made = 0
    for an in doc.get("animations", []):
        chans = []
        for ch in an["channels"]:
            p = ch["target"].get("extensions", {}).get("KHR_animation_pointer", {}).get(
                "pointer", "")
            if not (p.startswith("/nodes/") and p.endswith("/weights")):
                chans.append(ch)
                continue
            smp = an["samplers"][ch["sampler"]]
            node = int(p.split("/")[2])
            n = len(model.meshes[model.node_mesh[node]].weights)
            vals = reader.floats(smp["output"], "output").reshape(-1, n)
            for k in range(n):
                col = np.ascontiguousarray(vals[:, k], np.float32)
                doc["bufferViews"].append({"buffer": len(doc["buffers"]),
                                           "byteOffset": len(blob), "byteLength": col.nbytes})
                blob += col.tobytes()
                doc["accessors"].append({"bufferView": len(doc["bufferViews"]) - 1,
                                         "componentType": 5126, "count": int(col.size),
                                         "type": "SCALAR"})
                an["samplers"].append({**smp, "output": len(doc["accessors"]) - 1})
                chans.append({"sampler": len(an["samplers"]) - 1, "target": {
                    "path": "pointer", "extensions": {"KHR_animation_pointer": {
                        "pointer": f"{p}/{k}"}}}})
                made += 1
        an["channels"] = chans
    if blob:
        doc["buffers"].append({"byteLength": len(blob), "uri": "data:application/"
                               "octet-stream;base64," + base64.b64encode(bytes(blob)).decode()})
    return made


def pointerized_copy(src, dst_dir, mesh_weights: bool = False, named: bool = False,
                     elements: bool = False) -> str:
    """:func:`edited_copy` with every channel rewritten as a pointer (with
    ``named``, every node named; with ``elements``, node weights as one pointer
    per morph weight)."""
    def edit(doc):
        if named:
            name_nodes(doc)
        assert pointerize(doc, mesh_weights) > 0, f"{src} has no channel to rewrite"
    if not elements:
        return edited_copy(src, dst_dir, edit)
    from animbake.io import load
    path = edited_copy(src, dst_dir, edit)
    doc, binchunk = read_doc(path)
    assert split_weights(doc, load(path)) > 0, f"{src} animates no node weights"
    return write_doc(path, doc, binchunk)
