"""Read a glTF 2.0 file (.gltf or .glb) into a :class:`~animbake.model.Model`.

This module builds the model; the rules the document must keep, and their
``error:`` lines, are :mod:`animbake.io.validate`, called here step by step:
the whole document first (asset, required extensions, every bufferView and
accessor, the references only the writer and renderer follow), then each
part as it is decoded (nodes, meshes, skins, animations), then the cross
references between them.

Example
-------
>>> from animbake.io import load
>>> model = load("samples/SimpleSkin.gltf")
>>> model.rig.count, len(model.clips), model.clips[0].end
(3, 1, 5.5)
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from ..model import (PATHS, Channel, Clip, Mesh, Model,
                     MorphTargets, Primitive, Rig, Skin)
from ..skeleton.transforms import compose_trs, decompose
from ..text import printable, shorten
from . import container
from . import schema as S
from . import pointer
from . import validate as V
from .accessors import AccessorReader, sampler_input
from .materials import materials

#: Python types of JSON numbers (bool is not one: ``type(True) is bool``).
_NUMBER_TYPES = (int, float)

#: Node TRS properties and their component counts (3.5.2).
_TRS = {"translation": 3, "rotation": 4, "scale": 3}


def load(path: str) -> Model:
    """Read and validate a glTF file.

    Parameters
    ----------
    path : str
        A ``.gltf`` (external buffers or data URIs) or ``.glb`` file.

    Returns
    -------
    Model

    Raises
    ------
    AnimbakeError
        For any file that is not valid glTF 2.0 or that uses a required
        extension animbake does not support; the message names the place.
    """
    return load_bytes(container.read_file(path), path)


def load_stream(stream, name: str = "<stdin>") -> Model:
    """:func:`load_bytes` of a binary stream read to its end (standard input:
    ``animbake info -``); relative URIs resolve against the current folder.
    A stream over :data:`animbake.defaults.MAX_FILE_BYTES` is refused without
    reading the rest."""
    chunks, size = [], 0
    try:
        while True:  # in pieces: read(limit) would allocate the whole limit at once
            chunk = stream.read(1 << 20)
            if not chunk:
                break
            size += len(chunk)
            if size > defaults.MAX_FILE_BYTES:
                raise AnimbakeError(f"{name}: over the {defaults.MAX_FILE_BYTES}-byte file "
                                    "limit")
            chunks.append(chunk)
    except OSError as e:
        raise AnimbakeError(f"{name}: cannot read ({e.strerror or e})") from None
    if not chunks:
        raise AnimbakeError(f"{name}: empty (no glTF or GLB data)")
    return load_bytes(b"".join(chunks), name, os.getcwd())


def load_bytes(data: bytes, path: str = "", base_dir: str | None = None) -> Model:
    """:func:`load` of a file's bytes, already read (standard input, a network
    stream). ``path`` names it in messages (and a ``.glb`` name must hold a
    GLB); relative buffer and image URIs resolve against ``base_dir``
    (default: ``path``'s folder; with neither, only data URIs and the GLB's
    own buffer can be read).
    """
    where = printable(shorten(os.path.basename(path) or path or "<bytes>"))
    early: list[str] = []
    if container.is_glb(data):
        doc, binchunk = container.split_glb(data, where, early.append)
    else:
        if path.lower().endswith(".glb"):
            raise AnimbakeError(f"{where}: not a GLB file (bad magic)")
        doc, binchunk = container.parse_json(data, where), None
    if base_dir is None:
        base_dir = os.path.dirname(os.path.abspath(path)) if path else ""
    try:
        # Numeric edge cases (huge values, signalling NaNs) are checked
        # explicitly below; numpy's warnings about them are not the report.
        with np.errstate(all="ignore"):
            builder = _Builder(doc, binchunk, base_dir, path)
            builder.warnings.extend(early)
            return builder.build()
    except AnimbakeError as e:
        msg = str(e)
        if msg.startswith("gltf: "):
            msg = msg[len("gltf: "):]
        raise AnimbakeError(f"{where}: {msg}") from None


@dataclass
class _NodeJson:
    """What the one Python pass over ``nodes`` reads, in node order.

    Attributes
    ----------
    names : list of str
    parents : list of int, -1 for roots
    children : list of lists of int
    refs : dict "mesh" | "skin" | "camera" -> (node rows, indices), two lists of int
    weights : dict node -> list of float, the nodes' own morph weights
    given : list of int, nodes with TRS from the file (not only defaults)
    mat_rows, mat_vals : nodes with a ``matrix``, and its 16 numbers (column-major)
    trs : dict "translation" | "rotation" | "scale" -> (node rows, values)
    """

    names: list = field(default_factory=list)
    parents: list = field(default_factory=list)
    children: list = field(default_factory=list)
    refs: dict = field(default_factory=lambda: {k: ([], []) for k in ("mesh", "skin",
                                                                      "camera")})
    weights: dict = field(default_factory=dict)
    given: list = field(default_factory=list)
    mat_rows: list = field(default_factory=list)
    mat_vals: list = field(default_factory=list)
    trs: dict = field(default_factory=lambda: {k: ([], []) for k in _TRS})


class _Builder:
    """One document's model, built part by part; each part's rules are checked
    (:mod:`animbake.io.validate`) as it is read, and ``warnings`` collects the
    problems worked around."""

    def __init__(self, doc: dict, binchunk, base_dir: str, path: str):
        self.doc = doc
        self.binchunk = binchunk
        self.base_dir = base_dir
        self.path = path
        self.where = printable(shorten(os.path.basename(path) or path))
        self.warnings: list[str] = []

    # ------------------------------------------------------------------
    def build(self) -> Model:
        """The whole model: the document checked, its parts built, their cross
        references checked, then materials as the renderer reads them."""
        doc = self.doc
        used, required, buffers = self._check_document()
        rig, node_mesh, node_skin, node_camera, node_weights_raw = self._nodes()
        self.rig = rig
        meshes = self._meshes()
        skins = self._skins(rig.count)
        scenes = S.objects(doc, "scenes", "gltf")
        V.scene_roots(scenes, rig)
        scene = S.index(doc, "scene", len(scenes), "gltf", "scenes")
        if scene is None:
            scene = 0 if scenes else None
        cameras = S.objects(doc, "cameras", "gltf")
        V.node_refs(rig.count, node_mesh, node_skin, node_camera, node_weights_raw,
                    meshes, skins, len(cameras))
        node_weights = self._node_weights(node_weights_raw, node_mesh, meshes)
        self.node_weights, self.meshes, self.node_mesh = node_weights, meshes, node_mesh
        clips = self._animations(rig, meshes, node_mesh)
        model = Model(
            path=self.path, rig=rig, meshes=meshes, skins=skins, clips=clips,
            scenes=scenes, scene=scene, node_mesh=node_mesh, node_skin=node_skin,
            node_weights=node_weights, cameras=cameras, node_camera=node_camera,
            extensions_used=used, extensions_required=required,
            warnings=self.warnings, gltf=doc, buffers=buffers, base_dir=self.base_dir)
        # materials, textures and samplers as the renderer reads them (3.8, 3.9)
        materials(model)
        return model

    def warn(self, msg: str) -> None:
        self.warnings.append(msg)

    def _check_document(self) -> tuple[list[str], list[str], list]:
        """The checks made before anything is decoded; sets ``self.acc``.

        Returns
        -------
        (extensionsUsed, extensionsRequired, buffers: list of bytes-like)
        """
        V.check_asset(self.doc)
        used, required = V.check_extensions(self.doc)
        buffers = container.load_buffers(self.doc, self.binchunk, self.base_dir, "gltf")
        self.acc = AccessorReader(self.doc, buffers)
        V.check_accessors(self.doc, self.acc, self.warn)
        V.check_passthrough(self.doc, len(self.acc.views), len(self.acc.accessors))
        return used, required, buffers

    def _node_weights(self, raw: dict, node_mesh: np.ndarray,
                      meshes: list[Mesh]) -> dict[int, np.ndarray]:
        """The nodes' own morph weights (checked by :func:`validate.node_refs`) as
        (T,) float64 arrays; those on a node without a mesh are warned about and
        dropped."""
        out: dict[int, np.ndarray] = {}
        for n in range(len(node_mesh)):
            if n in raw:
                if node_mesh[n] < 0:
                    self.warn(f"nodes[{n}].weights ignored: the node has no mesh")
                else:
                    out[n] = np.asarray(raw[n], np.float64)
        return out

    # ------------------------------------------------------------------
    def _nodes(self):
        """Nodes as arrays. One Python pass reads the JSON
        (:meth:`_read_nodes`); every transform is then computed vectorised
        over all nodes.

        Returns
        -------
        rig : Rig
        node_mesh, node_skin, node_camera : (N,) int32, -1 for none
        node_weights : dict node -> list of float (checked against the mesh later)
        """
        nodes = S.objects(self.doc, "nodes", "gltf")
        n = len(nodes)
        V.node_limit(n)
        js = self._read_nodes(nodes)
        parents = np.asarray(js.parents, np.int32).reshape(n)
        node_mesh, node_skin, node_camera = (np.full(n, -1, np.int32) for _ in range(3))
        for arr, key in ((node_mesh, "mesh"), (node_skin, "skin"), (node_camera, "camera")):
            if js.refs[key][0]:
                arr[js.refs[key][0]] = js.refs[key][1]
        t, r, s = self._node_trs(js, n)
        mats = compose_trs(t, r, s)
        has_matrix = np.zeros(n, bool)
        if js.mat_rows:
            rows = np.asarray(js.mat_rows)
            mm = np.asarray(js.mat_vals, np.float64).reshape(-1, 4, 4).transpose(0, 2, 1)
            V.node_matrices(mm, rows)
            mats[rows] = mm  # column-major in the file
            has_matrix[rows] = True
            t[rows], r[rows], s[rows] = decompose(mm)
        order = _depth_first(parents, js.children)
        V.node_tree(order, n)
        rig = Rig(names=js.names, parents=parents, order=np.asarray(order, np.int32),
                  translation=t, rotation=r, scale=s, matrix=mats, has_matrix=has_matrix)
        return rig, node_mesh, node_skin, node_camera, js.weights

    def _read_nodes(self, nodes: list[dict]) -> _NodeJson:
        """The one pass over the nodes' JSON: names, the tree, references,
        transforms and weights, each checked as it is read."""
        n = len(nodes)
        js = _NodeJson(parents=[-1] * n)
        counts = {"mesh": len(S.array(self.doc, "meshes", "gltf")),
                  "skin": len(S.array(self.doc, "skins", "gltf")),
                  "camera": len(S.array(self.doc, "cameras", "gltf"))}
        plural = {"mesh": "meshes", "skin": "skins", "camera": "cameras"}
        for i, nd in enumerate(nodes):
            w = f"nodes[{i}]"
            name = nd.get("name", "")
            js.names.append(name if type(name) is str else S.string(nd, "name", w, default=""))
            kids = V.node_children(nd, i, n, js.parents)
            js.children.append(() if kids is None else kids)
            for key in js.refs:
                if key in nd:
                    v = S.index(nd, key, counts[key], w, plural[key])
                    if v is not None:
                        js.refs[key][0].append(i)
                        js.refs[key][1].append(v)
            if "matrix" in nd:
                js.mat_rows.append(i)
                js.mat_vals.append(V.node_matrix(nd, w))
            elif "translation" in nd or "rotation" in nd or "scale" in nd:
                js.given.append(i)
                _read_trs(nd, i, js.trs)
            if "weights" in nd:
                js.weights[i] = S.numbers(nd, "weights", w)
        return js

    def _node_trs(self, js: _NodeJson, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(N, 3) translations, (N, 4) unit rotations and (N, 3) scales, float64:
        the file's values over the defaults, checked, rotations normalised."""
        t, r, s = np.zeros((n, 3)), np.zeros((n, 4)), np.ones((n, 3))
        r[:, 3] = 1.0
        given = np.zeros(n, bool)
        given[js.given] = True
        for key, arr in (("translation", t), ("rotation", r), ("scale", s)):
            rows, vals = js.trs[key]
            if rows:
                arr[rows] = np.asarray(vals, np.float64)
        # rotations: non-zero, normalisable, unit (within a tolerance)
        ln = V.node_rotations(t, r, s, given, self.warn)
        r[given] /= ln[given, None]
        return t, r, s

    # ------------------------------------------------------------------
    def _meshes(self) -> list[Mesh]:
        out = []
        for mi, m in enumerate(S.objects(self.doc, "meshes", "gltf")):
            w = f"meshes[{mi}]"
            prims = S.objects(m, "primitives", w)
            if not prims:
                raise AnimbakeError(f"{w}.primitives must not be empty")
            parsed, ntargets = [], None
            for pi, p in enumerate(prims):
                prim = self._primitive(p, f"{w}.primitives[{pi}]")
                V.morph_count(ntargets, prim.targets.count, w)
                ntargets = prim.targets.count
                parsed.append(prim)
            weights = S.numbers(m, "weights", w)
            V.mesh_weights(weights, ntargets, w)
            if weights is None:
                weights = [0.0] * ntargets
            out.append(Mesh(S.string(m, "name", w, default=""), parsed,
                            np.asarray(weights, np.float64)))
        return out

    def _primitive(self, p: dict, w: str) -> Primitive:
        """One primitive (3.7.2.1): positions, then the other vertex attributes
        (:meth:`_vertex_attributes`), skin weights (:meth:`_skin_attributes`),
        indices and morph targets, each accessor checked as it is decoded."""
        attrs = S.obj(p, "attributes", w, required=True)
        V.attribute_indices(attrs, w)
        mode = V.mode(p, w)
        material = S.index(p, "material", len(S.array(self.doc, "materials", "gltf")), w,
                           "materials")
        if "POSITION" not in attrs:
            # 3.7.2.1: without positions a primitive is not rendered
            self.warn(f"{w} has no POSITION; it is skipped")
            return Primitive(positions=np.zeros((0, 3), np.float32), mode=mode,
                             material=material)
        pi = V.attribute(self.acc, attrs, "POSITION", w, comps=("VEC3",))
        h = self.acc.info(pi, f"{w}.POSITION")
        V.zeros_limit(self.acc, pi, h, f"{w}.attributes.POSITION", "vertices")
        pos = self.acc.floats(pi, f"{w}.POSITION")
        v = pos.shape[0]
        V.finite(pos, f"{w}.attributes.POSITION")
        prim = Primitive(positions=pos, mode=mode, material=material)
        self._vertex_attributes(prim, attrs, w, v)
        self._skin_attributes(prim, attrs, w, v)
        ii = S.integer(p, "indices", w)
        if ii is not None:
            V.index_accessor(self.acc, ii, w)
            idx = self.acc.raw(ii, f"{w}.indices").reshape(-1).astype(np.uint32)
            V.index_range(idx, v, w)
            prim.indices = idx
        targets = S.array(p, "targets", w)
        if targets:
            prim.targets = self._targets(targets, v, w)
        return prim

    def _vertex_attributes(self, prim: Primitive, attrs: dict, w: str, v: int) -> None:
        """NORMAL, TANGENT, TEXCOORD_n and COLOR_0 (made RGBA) of ``v`` vertices."""
        acc = self.acc
        i = V.attribute(acc, attrs, "NORMAL", w, v, comps=("VEC3",))
        if i is not None:
            prim.normals = acc.floats(i, f"{w}.NORMAL")
        i = V.attribute(acc, attrs, "TANGENT", w, v, comps=("VEC4",))
        if i is not None:
            prim.tangents = acc.floats(i, f"{w}.TANGENT")
        k = 0
        while f"TEXCOORD_{k}" in attrs:
            i = V.attribute(acc, attrs, f"TEXCOORD_{k}", w, v, comps=("VEC2",))
            prim.texcoords.append(acc.floats(i, f"{w}.TEXCOORD_{k}"))
            k += 1
        i = V.attribute(acc, attrs, "COLOR_0", w, v, comps=("VEC3", "VEC4"),
                        types=(5121, 5123, 5126))
        if i is not None:
            c = acc.floats(i, f"{w}.COLOR_0")
            if c.shape[1] == 3:
                c = np.concatenate([c, np.ones((v, 1), np.float32)], 1)
            prim.colors = c

    def _skin_attributes(self, prim: Primitive, attrs: dict, w: str, v: int) -> None:
        """JOINTS_n / WEIGHTS_n pairs of ``v`` vertices, concatenated: joints
        (V, 4n) uint32, weights (V, 4n) float32 (3.7.3.1)."""
        joints, weights = [], []
        k = 0
        while f"JOINTS_{k}" in attrs or f"WEIGHTS_{k}" in attrs:
            ji = V.attribute(self.acc, attrs, f"JOINTS_{k}", w, v, comps=("VEC4",),
                             types=(5121, 5123))
            wi = V.attribute(self.acc, attrs, f"WEIGHTS_{k}", w, v, comps=("VEC4",),
                             types=(5121, 5123, 5126))
            if ji is None or wi is None:
                raise AnimbakeError(f"{w}: JOINTS_{k} and WEIGHTS_{k} must come as a pair")
            joints.append(self.acc.raw(ji, f"{w}.JOINTS_{k}").astype(np.uint32))
            wt = self.acc.floats(wi, f"{w}.WEIGHTS_{k}")
            V.finite(wt, f"{w}.attributes.WEIGHTS_{k}")
            weights.append(wt)
            k += 1
        if joints:
            prim.joints = np.concatenate(joints, 1)
            prim.weights = np.concatenate(weights, 1)

    def _targets(self, targets: list, v: int, w: str) -> MorphTargets:
        """Morph targets checked now, decoded on first use (3.7.2.2)."""
        t = len(targets)
        fields = {"POSITION": "positions", "NORMAL": "normals", "TANGENT": "tangents"}
        present = []
        for name, field_ in fields.items():
            has = False
            for ti, tgt in enumerate(targets):
                if not isinstance(tgt, dict):
                    raise AnimbakeError(f"{w}.targets[{ti}] must be an object")
                if V.attribute(self.acc, tgt, name, f"{w}.targets[{ti}]", v,
                               comps=("VEC3",)) is not None:
                    has = True
            if has:
                present.append(field_)
        acc, where = self.acc, self.where

        def load(field_: str) -> np.ndarray:
            name = {f: n for n, f in fields.items()}[field_]
            # limits apply to decoding: info shows any number of targets
            V.morph_limits(t, v, name, f"{where}: {w}")
            stack = np.zeros((t, v, 3), np.float32)
            for ti, tgt in enumerate(targets):
                i = tgt.get(name)
                if i is None:
                    continue
                wt = f"{w}.targets[{ti}].{name}"
                try:
                    with np.errstate(all="ignore"):
                        d = acc.floats(i, wt)
                        V.finite(d, wt)
                except AnimbakeError as e:
                    raise AnimbakeError(f"{where}: {e}") from None
                stack[ti] = d
            return stack

        return MorphTargets(t, loader=load, present=present)

    # ------------------------------------------------------------------
    def _skins(self, nnodes: int) -> list[Skin]:
        out = []
        for si, sk in enumerate(S.objects(self.doc, "skins", "gltf")):
            w = f"skins[{si}]"
            joints = S.indices(sk, "joints", nnodes, w, "nodes")
            V.skin_joints(joints, w)
            nj = len(joints)
            ibm_i = S.integer(sk, "inverseBindMatrices", w)
            if ibm_i is None:
                ibm = np.tile(np.eye(4), (nj, 1, 1))  # 3.7.3.1: identity when absent
            else:
                V.inverse_binds(self.acc, ibm_i, nj, w)
                a = self.acc.raw(ibm_i, f"{w}.inverseBindMatrices")[:nj]
                V.finite(a, f"{w}.inverseBindMatrices")
                ibm = a.astype(np.float64).reshape(nj, 4, 4).transpose(0, 2, 1)
            skel = S.index(sk, "skeleton", nnodes, w, "nodes")
            out.append(Skin(S.string(sk, "name", w, default=""),
                            np.asarray(joints, np.int32), ibm, skel))
        return out

    # ------------------------------------------------------------------
    def _animations(self, rig: Rig, meshes: list[Mesh], node_mesh) -> list[Clip]:
        clips = []
        for ai, an in enumerate(S.objects(self.doc, "animations", "gltf")):
            w = f"animations[{ai}]"
            name = S.string(an, "name", w, default="")
            before = len(self.warnings)
            try:
                clips.append(self._animation(an, ai, name, rig, meshes, node_mesh))
            except AnimbakeError as e:
                # one broken animation does not break the file: it is
                # listed with its reason, and only selecting it fails
                reason = str(e)
                if reason.startswith("gltf: "):
                    reason = reason[len("gltf: "):]
                del self.warnings[before:]
                n_acc = len(self.acc.accessors)
                kept = ("bake -o keeps it as it is" if S.animation_refs_sound(an, n_acc)
                        else "bake -o leaves it out (its references are broken)")
                self.warn(f"{w} ('{name}') is broken and cannot be played: {reason}; {kept}")
                clips.append(Clip(name=name, index=ai, channels=[], broken=reason))
        self.warnings.extend(pointer.unsupported_warnings(pointer.unsupported_counts(clips)))
        return clips

    def _animation(self, an: dict, ai: int, name: str, rig: Rig, meshes: list[Mesh],
                   node_mesh) -> Clip:
        w = f"animations[{ai}]"
        samplers = S.objects(an, "samplers", w)
        chans = S.objects(an, "channels", w)
        clip = Clip(name=name, index=ai, channels=[])
        decoded: dict[tuple, tuple] = {}
        seen: dict[tuple, int] = {}
        elements: dict[tuple, list] = {}  # single morph weight pointers, merged below
        for ci, ch in enumerate(chans):
            wc = f"{w}.channels[{ci}]"
            si = S.index(ch, "sampler", len(samplers), wc, "samplers", required=True)
            target = S.obj(ch, "target", wc, required=True)
            path = S.string(target, "path", f"{wc}.target", required=True)
            node = S.index(target, "node", rig.count, f"{wc}.target", "nodes")
            ptr = None
            if path == "pointer":  # KHR_animation_pointer: io/pointer.py
                got = self._pointer(clip, target, w, ci, samplers, si, node_mesh, elements)
                if got is None:
                    continue
                ptr, users = got
                node, path = users[0]
            if path not in PATHS:
                msg = f"{wc}: target path '{path}' is not supported; channel skipped"
                clip.skipped.append(msg)
                self.warn(msg)
                continue
            if node is None:
                msg = f"{wc}: no target node; channel skipped"
                clip.skipped.append(msg)
                self.warn(msg)
                continue
            ntargets = None
            if path == "weights":
                mi = node_mesh[node]
                ntargets = len(meshes[mi].weights) if 0 <= mi < len(meshes) else 0
                if ntargets == 0:
                    msg = (f"{wc}: animates weights of node {node}, which has no morph "
                           "targets; channel skipped")
                    clip.skipped.append(msg)
                    self.warn(msg)
                    continue
            # one sampler may serve several channels: decoded once per path it
            # serves, since each path checks its own output type (3.11)
            dk = (si, path, ntargets)
            if dk not in decoded:
                decoded[dk] = self._sampler(samplers[si], f"{w}.samplers[{si}]", path,
                                            ntargets)
            interp, times, values = decoded[dk]
            if rig.has_matrix[node] and path != "weights":
                self.warn(f"{wc}: animates node {node}, which has a 'matrix' (not "
                          "allowed by 3.5.2); its matrix is decomposed into TRS")
            key = (node, path)
            if ptr is not None and ptr.startswith("/meshes/"):
                # mesh weights: every user of the mesh, sharing the arrays; a
                # node-level weights channel of this clip wins over them
                clip.channels.extend(Channel(node=n, path=path, interpolation=interp,
                                             times=times, values=values, sampler=si,
                                             pointer=ptr) for n, _ in users)
                continue
            if key in seen:
                self.warn(f"{wc}: node {node} {path} is already animated by channel "
                          f"{seen[key]} of the same animation; the later one wins")
            seen[key] = ci
            clip.channels.append(Channel(node=node, path=path, interpolation=interp,
                                         times=times, values=values, sampler=si,
                                         pointer=ptr))
        if elements:
            pointer.merge_elements(clip, elements, self._default_weights,
                                   lambda msg, pat: self._skip_element(clip, w, msg, pat))
        pointer.settle_mesh_weights(clip)
        # samplers no channel uses (or only skipped ones) are still written back
        for si, smp in enumerate(samplers):
            for key in ("input", "output"):
                V.check_ref(smp.get(key), len(self.acc.accessors),
                                f"{w}.samplers[{si}].{key}")
        return clip

    def _default_weights(self, array_pointer: str, node: int) -> np.ndarray:
        """(T,) float64 rest weights of ``node`` under a weights array pointer: a
        ``/meshes/`` pointer's mesh weights, else the node's own, else its mesh's."""
        mesh = self.meshes[self.node_mesh[node]]
        if array_pointer.startswith("/meshes/"):
            return mesh.weights
        return self.node_weights.get(node, mesh.weights)

    def _skip_element(self, clip: Clip, w: str, msg: str, pat: str | None) -> None:
        clip.skipped.append(f"{w}: {msg}")
        if pat is None:
            self.warn(f"{w}: {msg}")
        else:
            clip.unsupported[pat] = clip.unsupported.get(pat, 0) + 1

    def _pointer(self, clip: Clip, target: dict, w: str, ci: int, samplers: list, si: int,
                 node_mesh, elements: dict):
        """A KHR_animation_pointer channel (io/pointer.py): (pointer, [(node, path)])
        for a node or mesh-weights pointer (every node a mesh pointer animates),
        else None (a property track added to the clip, or skipped)."""
        wc = f"{w}.channels[{ci}]"
        ptr, why = pointer.pointer_of(target, f"{wc}.target")
        if ptr is None:
            msg = f"{wc}: {why}; channel skipped"
            clip.skipped.append(msg)
            self.warn(msg)
            return None
        res = pointer.resolve(self.doc, ptr, node_mesh, self.node_weights)
        shown = printable(shorten(ptr))  # a pointer is text from the file
        if res.unsupported is not None:
            clip.skipped.append(f"{wc}: pointer {shown} is not supported; channel skipped")
            clip.unsupported[res.unsupported] = clip.unsupported.get(res.unsupported, 0) + 1
            return None
        if res.invalid is not None:
            msg = f"{wc}: pointer {shown} does not resolve ({printable(shorten(res.invalid))}); " \
                  "channel skipped"
            clip.skipped.append(msg)
            self.warn(msg)
            return None
        if res.element is not None:
            whole, users, k = res.element
            dec = pointer.decode_track(self.acc, samplers[si], f"{w}.samplers[{si}]", 1)
            elements.setdefault((whole, tuple(users)), []).append((k, ptr, dec, si))
            return None
        if res.track is not None:
            dec = pointer.decode_track(self.acc, samplers[si], f"{w}.samplers[{si}]",
                                       res.track[3])
            clip.properties.append(pointer.property_track(ptr, res.track, dec, si, ci))
            return None
        if not res.nodes:
            msg = f"{wc}: pointer {shown}: no node without its own weights uses the mesh; " \
                  "channel skipped"
            clip.skipped.append(msg)
            self.warn(msg)
            return None
        return ptr, res.nodes

    def _sampler(self, smp: dict, w: str, path: str, ntargets):
        """An animation sampler decoded for ``path``: (interpolation, times (K,)
        float64, values (K, C) or CUBICSPLINE (K, 3, C) float64), its input and
        output checked (3.11)."""
        interp, oi, times = sampler_input(self.acc, smp, w)
        k = times.size
        V.sampler_output(self.acc, oi, w, path, interp, k, ntargets)
        per = 3 if interp == "CUBICSPLINE" else 1
        comps = ntargets if path == "weights" else (4 if path == "rotation" else 3)
        vals = self.acc.floats(oi, f"{w}.output").astype(np.float64)
        V.sampler_values(vals, oi, w)
        vals = vals.reshape(k, per, comps) if per == 3 else vals.reshape(k, comps)
        if path == "rotation" and interp != "CUBICSPLINE":
            V.rotation_keys(vals, oi, w)
        return interp, times, vals


def _read_trs(nd: dict, i: int, trs: dict) -> None:
    """Append node ``i``'s translation, rotation and scale, those it has, to
    ``trs`` (key -> (rows, values)); each must be a list of 3, 4, 3 numbers."""
    for key, n_ in _TRS.items():
        v = nd.get(key)
        if v is None:
            continue
        if not (type(v) is list and len(v) == n_
                and all(type(x) in _NUMBER_TYPES for x in v)):
            S.numbers(nd, key, f"nodes[{i}]", n_)  # raises, naming the problem
        rows, vals = trs[key]
        rows.append(i)
        vals.append(v)


def _depth_first(parents: np.ndarray, children: list) -> list[int]:
    """Node indices parents first: depth first from each root in index order,
    children in the order listed. Nodes in a cycle are missing (see
    :func:`validate.node_tree`)."""
    order = []
    for root in np.flatnonzero(parents < 0).tolist():
        stack = [root]
        while stack:
            x = stack.pop()
            order.append(x)
            stack.extend(reversed(children[x]))
    return order
