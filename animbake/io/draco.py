"""``KHR_draco_mesh_compression``: Draco-compressed primitives.

A compressed primitive keeps its accessors (type, componentType, count,
min/max) in the JSON, and its data in one Draco stream in a bufferView; the
extension maps each attribute name to a Draco attribute id. The stream is
decoded by `DracoPy <https://pypi.org/project/DracoPy/>`_ on the first read
of any of the primitive's accessors, and every decoded array is checked
against its accessor (count, components, integer range) before use.

Example
-------
>>> from animbake.io import load
>>> m = load("fox_draco.glb")            # doctest: +SKIP
>>> m.meshes[0].primitives[0].positions.shape   # doctest: +SKIP
(1728, 3)
"""

from __future__ import annotations

import numpy as np

from ..errors import AnimbakeError
from . import schema as S

EXT = "KHR_draco_mesh_compression"

#: accessor type -> components
_COMPONENTS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}


def accessor_map(doc: dict) -> dict[int, tuple[int, int]]:
    """accessor index -> (mesh, primitive) for every accessor a Draco stream holds.

    Only well-formed references are mapped; the reader's own checks report
    the rest."""
    out: dict[int, tuple[int, int]] = {}
    meshes = doc.get("meshes")
    if not isinstance(meshes, list):
        return out
    for mi, m in enumerate(meshes):
        prims = m.get("primitives") if isinstance(m, dict) else None
        for pi, p in enumerate(prims if isinstance(prims, list) else []):
            ext = p.get("extensions") if isinstance(p, dict) else None
            d = ext.get(EXT) if isinstance(ext, dict) else None
            if not isinstance(d, dict):
                continue
            attrs = p.get("attributes")
            dattrs = d.get("attributes")
            if isinstance(attrs, dict) and isinstance(dattrs, dict):
                for name in dattrs:
                    a = attrs.get(name) if isinstance(name, str) else None
                    if type(a) is int:
                        out[a] = (mi, pi)
            ind = p.get("indices")
            if type(ind) is int:
                out[ind] = (mi, pi)
    return out


def _draco():
    # lazy: the Draco decoder is a compiled module only files that use it need
    try:
        import DracoPy
    except ImportError:
        raise AnimbakeError(f"{EXT}: decoding needs the DracoPy package "
                            "(pip install DracoPy)") from None
    return DracoPy


def decode_primitive(doc: dict, reader, mi: int, pi: int) -> dict[int, np.ndarray]:
    """Decode one Draco primitive: accessor index -> (count, components) array
    of the accessor's component dtype.

    ``reader`` is the :class:`~animbake.io.accessors.AccessorReader` (for the
    bufferView bytes, the headers and the decoded-bytes budget)."""
    p = doc["meshes"][mi]["primitives"][pi]
    w = f"meshes[{mi}].primitives[{pi}]"
    we = f"{w}: {EXT}"
    wj = f"{w}.extensions.{EXT}"
    d = S.obj(S.obj(p, "extensions", w), EXT, f"{w}.extensions")
    v = S.index(d, "bufferView", len(reader.views), wj, "bufferViews", required=True)
    dattrs = S.obj(d, "attributes", wj, required=True)
    attrs = S.obj(p, "attributes", w, required=True)
    mode = S.integer(p, "mode", w, default=4)
    if mode not in (0, 4, 5):  # the extension: points, triangles, triangle strips
        raise AnimbakeError(f"{we}: mode {mode} cannot be Draco-compressed")
    wanted: list[tuple[int, int, str]] = []  # (accessor, draco id, name)
    need = 0
    for name, uid in dattrs.items():
        if not (type(uid) is int and uid >= 0):
            raise AnimbakeError(f"{wj}.attributes.{name[:40]} must be an integer >= 0")
        if name not in attrs:
            raise AnimbakeError(f"{wj}.attributes.{name[:40]}: the primitive has no such "
                                "attribute")
        a = attrs[name]
        h = reader.info(a, f"{w}.attributes.{name[:40]}")
        need += h["count"] * _COMPONENTS[h["type"]] * 4
        wanted.append((a, uid, name))
    ind = p.get("indices")
    if ind is not None:
        h = reader.info(ind, f"{w}.indices")
        need += h["count"] * 4
    reader.spend_decoded(need, we)
    data, _ = reader.view(v, f"{wj}.bufferView")
    DracoPy = _draco()
    try:
        mesh = DracoPy.decode(bytes(data))
    except Exception as e:  # DracoPy raises its own types, ValueError and RuntimeError
        raise AnimbakeError(f"{we}: the Draco stream in bufferViews[{v}] does not decode "
                            f"({type(e).__name__}: {str(e)[:80] or 'corrupt'})") from None
    out: dict[int, np.ndarray] = {}
    for a, uid, name in wanted:
        att = mesh.get_attribute_by_unique_id(uid)
        if att is None:
            raise AnimbakeError(f"{we}: attribute {name[:40]} names Draco attribute {uid}, "
                                "which the stream does not have")
        h = reader.info(a, name)
        arr = np.asarray(att["data"])
        comps = _COMPONENTS[h["type"]]
        arr = arr.reshape(len(arr), -1) if arr.ndim != 2 else arr
        if arr.shape != (h["count"], comps):
            raise AnimbakeError(f"{we}: attribute {name[:40]} decodes to {arr.shape[0]} x "
                                f"{arr.shape[1]} values; accessors[{a}] declares "
                                f"{h['count']} x {comps}")
        out[a] = _as_component(arr, reader.component_dtype[h["componentType"]], f"{we}: {name[:40]}")
    if ind is not None:
        faces = getattr(mesh, "faces", None)
        faces = np.zeros((0, 3), np.uint32) if faces is None else np.asarray(faces)
        h = reader.info(ind, f"{w}.indices")
        if faces.size != h["count"]:
            raise AnimbakeError(f"{we}: the stream holds {faces.size} indices; "
                                f"accessors[{ind}] declares {h['count']}")
        out[ind] = _as_component(faces.reshape(-1, 1), reader.component_dtype[h["componentType"]],
                                 f"{we}: indices")
    return out


def _as_component(arr: np.ndarray, dtype: np.dtype, where: str) -> np.ndarray:
    """``arr`` as ``dtype``, refusing integers that do not fit it."""
    if dtype.kind == "f":
        return np.ascontiguousarray(arr, dtype)
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
            raise AnimbakeError(f"{where}: decodes to fractional values for an integer "
                                "accessor")
    info = np.iinfo(dtype)
    if arr.size and (arr.min() < info.min or arr.max() > info.max):
        raise AnimbakeError(f"{where}: decoded values {arr.min()}..{arr.max()} do not fit "
                            f"{dtype.name}")
    return np.ascontiguousarray(arr, dtype)
