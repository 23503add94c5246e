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


def pointerized_copy(src, dst_dir, mesh_weights: bool = False, named: bool = False) -> str:
    """:func:`edited_copy` with every channel rewritten as a pointer (and, with
    ``named``, every node named)."""
    def edit(doc):
        if named:
            name_nodes(doc)
        assert pointerize(doc, mesh_weights) > 0, f"{src} has no channel to rewrite"
    return edited_copy(src, dst_dir, edit)
