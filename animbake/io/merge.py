"""Merge meshes (with their materials, textures, images, samplers and data)
of other glTF documents into a model, for ``animbake attach``.

Input -> output example::

    body Fox.glb + part Helmet.glb (mesh 0 skinned to its joint "b_Head_05")
    -> a Model whose document is Fox's plus: Helmet's buffers (appended as
       extra buffers), bufferViews, accessors, images (external files
       embedded), samplers, textures, materials, the mesh, a new skin on
       Fox's nodes and a node that draws it; every index remapped.

The result is written by :func:`animbake.io.writer.write_model`, which
drops what nothing references and packs all data into one buffer.
"""

from __future__ import annotations

import copy
import dataclasses
import mimetypes
from dataclasses import dataclass

import numpy as np

from ..errors import AnimbakeError
from ..model import Model
from . import container
from .accessors import AccessorReader


@dataclass
class PartMesh:
    """One mesh of a part to add to the body.

    Attributes
    ----------
    mesh : int
        Mesh index in the part's document.
    name : str
        Name of the new node that draws it.
    skin_joints : list of int or None
        Body node of each joint of the new skin (None: an unskinned mesh).
    inverse_bind : (S, 4, 4) float64 or None
        Inverse bind matrices of the new skin.
    joint_remap : (J,) int64 or None
        New skin slot of each index the part's JOINTS_n hold.
    parent : int or None
        Body node the new node is a child of (None: a scene root).
    matrix : (4, 4) float64 or None
        Local matrix of the new node (None: identity).
    """

    mesh: int
    name: str
    skin_joints: list | None = None
    inverse_bind: np.ndarray | None = None
    joint_remap: np.ndarray | None = None
    parent: int | None = None
    matrix: np.ndarray | None = None


def _remap_texture_infos(obj, nt: int):
    """Add ``nt`` to every textureInfo index (keys ending in 'Texture') in a material."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if isinstance(v, dict) and k.endswith("Texture") and isinstance(v.get("index"), int):
                v["index"] += nt
            _remap_texture_infos(v, nt)
    elif isinstance(obj, list):
        for v in obj:
            _remap_texture_infos(v, nt)


class _Doc:
    def __init__(self, body: Model):
        self.doc = copy.deepcopy(body.gltf)
        self.buffers = list(body.buffers)
        if not self.doc.get("buffers"):
            self.doc["buffers"] = []
            self.buffers = []

    def add_buffer(self, raw: bytes) -> int:
        self.buffers.append(bytes(raw))
        self.doc.setdefault("buffers", []).append({"byteLength": len(raw)})
        return len(self.buffers) - 1

    def add_view(self, raw: bytes) -> int:
        b = self.add_buffer(raw)
        self.doc.setdefault("bufferViews", []).append(
            {"buffer": b, "byteOffset": 0, "byteLength": len(raw)})
        return len(self.doc["bufferViews"]) - 1

    def add_accessor(self, arr: np.ndarray, ctype: int, atype: str) -> int:
        a = np.ascontiguousarray(arr)
        v = self.add_view(a.tobytes())
        self.doc.setdefault("accessors", []).append(
            {"bufferView": v, "componentType": ctype, "count": int(len(a)), "type": atype})
        return len(self.doc["accessors"]) - 1


def merge_parts(body: Model, parts: list[tuple[Model, list[PartMesh]]]) -> Model:
    """The body with the parts' meshes added (see module doc); the body's own
    content is untouched and keeps its indices."""
    d = _Doc(body)
    doc = d.doc
    scene = body.scene if body.scene is not None else 0
    if not doc.get("scenes"):
        doc["scenes"] = [{"nodes": [i for i in range(len(doc.get("nodes", [])))
                                    if body.rig.parents[i] < 0]}]
        doc["scene"] = 0
    for part, meshes in parts:
        src = part.gltf
        reader = AccessorReader(src, part.buffers)
        nv, na = _copy_data(d, part)
        ni = _copy_images(d, part, nv)
        nm = _copy_materials(d, src, ni)
        for pm in meshes:
            _add_mesh(d, part, reader, pm, na, nm, scene)
        for key in ("extensionsUsed", "extensionsRequired"):
            extra = [e for e in src.get(key, []) if e not in doc.get(key, [])]
            if extra:
                doc.setdefault(key, []).extend(extra)
    return dataclasses.replace(body, gltf=doc, buffers=d.buffers)


def _copy_data(d: _Doc, part: Model) -> tuple[int, int]:
    """Append the part's buffers, bufferViews and accessors (renumbered);
    returns the bufferView and accessor offsets ``(nv, na)`` of the part's."""
    doc, src = d.doc, part.gltf
    nb = len(d.buffers)
    for raw in part.buffers:
        d.add_buffer(raw)
    nv = len(doc.get("bufferViews", []))
    for v in src.get("bufferViews", []):
        v = copy.deepcopy(v)
        v["buffer"] = v.get("buffer", 0) + nb
        doc.setdefault("bufferViews", []).append(v)
    na = len(doc.get("accessors", []))
    for a in src.get("accessors", []):
        a = copy.deepcopy(a)
        if "bufferView" in a:
            a["bufferView"] += nv
        sp = a.get("sparse")
        if sp:
            sp["indices"]["bufferView"] += nv
            sp["values"]["bufferView"] += nv
        doc.setdefault("accessors", []).append(a)
    return nv, na


def _copy_images(d: _Doc, part: Model, nv: int) -> int:
    """Append the part's images, a file next to the part embedded (the part's
    folder is not the output's); returns the part's image offset."""
    doc = d.doc
    ni = len(doc.get("images", []))
    for k, im in enumerate(part.gltf.get("images", [])):
        im = copy.deepcopy(im)
        if "bufferView" in im:
            im["bufferView"] += nv
        elif isinstance(im.get("uri"), str) and not im["uri"].startswith("data:"):
            # the part's folder is not the output's: embed the file
            path = container.resolve_uri(im["uri"], part.base_dir, f"{part.path} images[{k}]")
            data = container.read_file(path)
            im.pop("uri")
            im["bufferView"] = d.add_view(data)
            im.setdefault("mimeType", mimetypes.guess_type(path)[0] or "image/png")
        doc.setdefault("images", []).append(im)
    return ni


def _copy_materials(d: _Doc, src: dict, ni: int) -> int:
    """Append the part's samplers, textures and materials (renumbered, image
    offset ``ni``); returns the part's material offset."""
    doc = d.doc
    ns = len(doc.get("samplers", []))
    doc.setdefault("samplers", []).extend(copy.deepcopy(src.get("samplers", [])))
    nt = len(doc.get("textures", []))
    for t in src.get("textures", []):
        t = copy.deepcopy(t)
        if "source" in t:
            t["source"] += ni
        if "sampler" in t:
            t["sampler"] += ns
        for e in t.get("extensions", {}).values():
            if isinstance(e, dict) and isinstance(e.get("source"), int):
                e["source"] += ni
        doc.setdefault("textures", []).append(t)
    nm = len(doc.get("materials", []))
    for m in src.get("materials", []):
        m = copy.deepcopy(m)
        _remap_texture_infos(m, nt)
        doc.setdefault("materials", []).append(m)
    return nm


def _add_mesh(d: _Doc, part: Model, reader: AccessorReader, pm: PartMesh, na: int, nm: int,
              scene: int) -> None:
    """Append one part mesh (accessor offset ``na``, material offset ``nm``), its
    skin and the node that carries it, under its parent or in ``scene``."""
    doc, src = d.doc, part.gltf
    mesh = copy.deepcopy(src["meshes"][pm.mesh])
    for pi, p in enumerate(mesh.get("primitives", [])):
        _remap_primitive(d, part, reader, pm, pi, p, na, nm)
    doc.setdefault("meshes", []).append(mesh)
    node = {"name": pm.name, "mesh": len(doc["meshes"]) - 1}
    if pm.skin_joints is not None:
        ibm = np.asarray(pm.inverse_bind, np.float64)
        acc = d.add_accessor(ibm.transpose(0, 2, 1).reshape(-1, 16).astype("<f4"),
                             5126, "MAT4")
        doc.setdefault("skins", []).append(
            {"name": pm.name, "joints": [int(j) for j in pm.skin_joints],
             "inverseBindMatrices": acc})
        node["skin"] = len(doc["skins"]) - 1
    if pm.matrix is not None and not np.allclose(pm.matrix, np.eye(4), atol=0):
        node["matrix"] = [float(x) for x in np.asarray(pm.matrix).T.reshape(-1)]
    doc.setdefault("nodes", []).append(node)
    idx = len(doc["nodes"]) - 1
    if pm.parent is None:
        doc["scenes"][scene].setdefault("nodes", []).append(idx)
    else:
        doc["nodes"][pm.parent].setdefault("children", []).append(idx)


def _remap_primitive(d: _Doc, part: Model, reader: AccessorReader, pm: PartMesh, pi: int,
                     p: dict, na: int, nm: int) -> None:
    """Renumber primitive ``pi`` (a copy, ``p``) of a part mesh in place; with a
    joint remap, its JOINTS_n become new uint16 accessors of the body's joints."""
    src = part.gltf
    attrs = p.get("attributes", {})
    for key in list(attrs):
        attrs[key] += na
    if "indices" in p:
        p["indices"] += na
    for t in p.get("targets", []):
        for key in list(t):
            t[key] += na
    if "material" in p:
        p["material"] += nm
    dr = p.get("extensions", {}).get("KHR_draco_mesh_compression")
    if isinstance(dr, dict) and "bufferView" in dr:
        raise AnimbakeError(f"{part.path} meshes[{pm.mesh}]: Draco-compressed "
                            "parts cannot be rebound (decompress them first)")
    if pm.joint_remap is not None:
        s = 0
        while f"JOINTS_{s}" in attrs:
            old = src["meshes"][pm.mesh]["primitives"][pi]["attributes"][f"JOINTS_{s}"]
            j = reader.raw(old, f"{part.path} meshes[{pm.mesh}] JOINTS_{s}")
            j = j.astype(np.int64)
            if j.size and j.max() >= len(pm.joint_remap):
                raise AnimbakeError(f"{part.path} meshes[{pm.mesh}]: JOINTS_{s} "
                                    "index beyond the skin's joints")
            new = pm.joint_remap[j].astype(np.uint16)
            attrs[f"JOINTS_{s}"] = d.add_accessor(new, 5123, "VEC4")
            s += 1


def with_new_animations(model: Model, names: list[str], replace: bool,
                        animated_nodes) -> tuple[Model, list[int]]:
    """A copy of ``model`` whose document has room for new animations.

    Parameters
    ----------
    names : the new animations' names (``""``: unnamed)
    replace : drop the model's own animations
    animated_nodes : nodes the new animations drive; a node given by a
        ``matrix`` is rewritten as its TRS (glTF 3.5.2: animated nodes must
        not have a matrix)

    Returns
    -------
    (model, indices): the animation index of each new name, to pass with
    its Clip to :func:`animbake.io.writer.write_model`.
    """
    from ..skeleton.transforms import decompose

    doc = copy.deepcopy(model.gltf)
    doc["animations"] = [] if replace else list(doc.get("animations", []))
    for node in animated_nodes:
        nd = doc["nodes"][int(node)]
        if "matrix" in nd:
            t, r, s = decompose(model.rig.matrix[int(node)])
            nd.pop("matrix")
            nd["translation"] = [float(x) for x in t]
            nd["rotation"] = [float(x) for x in r]
            nd["scale"] = [float(x) for x in s]
    idx = []
    for name in names:
        an = {"channels": [], "samplers": []}
        if name:
            an["name"] = name
        doc["animations"].append(an)
        idx.append(len(doc["animations"]) - 1)
    if not doc["animations"]:
        doc.pop("animations")
    return dataclasses.replace(model, gltf=doc), idx


def animation_names(model: Model) -> list[str]:
    """Names of the document's animations, in file order (``""`` when unnamed)."""
    return [a.get("name", "") if isinstance(a, dict) else ""
            for a in model.gltf.get("animations", [])]
