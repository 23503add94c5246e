"""Read a glTF 2.0 file (.gltf or .glb) into a :class:`~animbake.model.Model`.

Example
-------
>>> from animbake.io import load
>>> model = load("samples/SimpleSkin.gltf")
>>> model.rig.count, len(model.clips), model.clips[0].end
(3, 1, 5.5)
"""

from __future__ import annotations

import os

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from ..model import (PATHS, Channel, Clip, Mesh, Model,
                     MorphTargets, Primitive, Rig, Skin)
from ..skeleton.transforms import compose_trs, decompose
from ..text import printable, shorten
from . import container, draco, meshopt
from . import schema as S
from . import pointer
from .accessors import AccessorReader, referenced, sampler_input

#: Extensions animbake implements. A file that *requires* any other fails
#: with an error naming it (glTF 2.0 3.12 "Extensions"); optional unknown
#: extensions are ignored.
SUPPORTED_REQUIRED = {
    "KHR_mesh_quantization",  # any attribute component type: our decoder is generic
    "KHR_materials_unlit",    # rendered without lighting
    "KHR_texture_transform",  # base-colour UV transform in the renderer
    "KHR_animation_pointer",  # io/pointer.py; unsupported pointers are skipped with a warning
}
#: compressed geometry and animation data, decoded on read (draco.py, meshopt.py)
SUPPORTED_REQUIRED |= {draco.EXT, *meshopt.EXTENSIONS}

#: Python types of JSON numbers (bool is not one: ``type(True) is bool``).
_NUMBER_TYPES = (int, float)

#: Sampler enums (3.8.3 "Samplers").
MAG_FILTERS = (9728, 9729)
MIN_FILTERS = (9728, 9729, 9984, 9985, 9986, 9987)
WRAPS = (33071, 33648, 10497)

#: glTF primitive modes (3.7.2.1).
MODES = {0: "POINTS", 1: "LINES", 2: "LINE_LOOP", 3: "LINE_STRIP",
         4: "TRIANGLES", 5: "TRIANGLE_STRIP", 6: "TRIANGLE_FAN"}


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


class _Builder:
    def __init__(self, doc: dict, binchunk, base_dir: str, path: str):
        self.doc = doc
        self.binchunk = binchunk
        self.base_dir = base_dir
        self.path = path
        self.where = printable(shorten(os.path.basename(path) or path))
        self.warnings: list[str] = []

    # ------------------------------------------------------------------
    def build(self) -> Model:
        doc = self.doc
        self._check_asset()
        used = S.strings(doc, "extensionsUsed", "gltf")
        required = S.strings(doc, "extensionsRequired", "gltf")
        missing = [e for e in required if e not in SUPPORTED_REQUIRED]
        if missing:
            raise AnimbakeError(
                f"gltf: required extension {', '.join(missing)} is not supported by animbake")
        buffers = container.load_buffers(doc, self.binchunk, self.base_dir, "gltf")
        self.acc = AccessorReader(doc, buffers)
        # Validate bufferView bounds up front, even unused ones (a broken file
        # should not pass just because nothing reads the broken part).
        for v in range(len(self.acc.views)):
            self.acc.view(v, f"bufferViews[{v}]")
        # Every accessor too, without decoding: the writer carries unused and
        # unknown ones (custom attributes) through, so they must be sound.
        read = referenced(self.doc)
        for a in range(len(self.acc.accessors)):
            if a not in read and self.acc.unknown_type(a):
                # the validator only warns (VALUE_NOT_IN_LIST): refused only when used
                self.warn(f"accessors[{a}].type is not a glTF accessor type; nothing uses "
                          "the accessor, so it is ignored (bake -o leaves it out)")
                continue
            self.acc.check(a, f"accessors[{a}]")
        self._check_passthrough()

        rig, node_mesh, node_skin, node_camera, node_weights_raw = self._nodes()
        self.rig = rig
        meshes = self._meshes()
        skins = self._skins(rig.count)
        scenes = S.objects(doc, "scenes", "gltf")
        for si, sc in enumerate(scenes):
            for k, n in enumerate(S.indices(sc, "nodes", rig.count, f"scenes[{si}]", "nodes")):
                if rig.parents[n] >= 0:
                    raise AnimbakeError(f"scenes[{si}].nodes[{k}]: node {n} is not a root "
                                        f"(its parent is node {rig.parents[n]})")
        scene = S.index(doc, "scene", len(scenes), "gltf", "scenes")
        if scene is None:
            scene = 0 if scenes else None
        cameras = S.objects(doc, "cameras", "gltf")

        # cross references: meshes, skins, cameras on nodes
        node_weights: dict[int, np.ndarray] = {}
        for n in range(rig.count):
            w = f"nodes[{n}]"
            if node_mesh[n] >= len(meshes):
                raise AnimbakeError(f"{w}.mesh = {node_mesh[n]} is out of range "
                                    f"({len(meshes)} meshes)")
            if node_skin[n] >= len(skins):
                raise AnimbakeError(f"{w}.skin = {node_skin[n]} is out of range "
                                    f"({len(skins)} skins)")
            if node_camera[n] >= len(cameras):
                raise AnimbakeError(f"{w}.camera = {node_camera[n]} is out of range "
                                    f"({len(cameras)} cameras)")
            if node_skin[n] >= 0 and node_mesh[n] < 0:
                raise AnimbakeError(f"{w} has a skin but no mesh (3.7.3.1)")
            if node_mesh[n] >= 0:
                mesh = meshes[node_mesh[n]]
                if node_skin[n] >= 0:
                    nj = len(skins[node_skin[n]].joints)
                    for pi, prim in enumerate(mesh.primitives):
                        if prim.joints is not None and prim.joints.size and prim.joints.max() >= nj:
                            raise AnimbakeError(
                                f"meshes[{node_mesh[n]}].primitives[{pi}]: joint index "
                                f"{int(prim.joints.max())} is out of range for "
                                f"skins[{node_skin[n]}] ({nj} joints), used by {w}")
            if n in node_weights_raw:
                nw = node_weights_raw[n]
                nt = len(meshes[node_mesh[n]].weights) if node_mesh[n] >= 0 else 0
                if node_mesh[n] < 0:
                    self.warn(f"{w}.weights ignored: the node has no mesh")
                elif len(nw) != nt:
                    raise AnimbakeError(f"{w}.weights has {len(nw)} values, its mesh has "
                                        f"{nt} morph targets")
                else:
                    node_weights[n] = np.asarray(nw, np.float64)

        self.node_weights, self.meshes, self.node_mesh = node_weights, meshes, node_mesh
        clips = self._animations(rig, meshes, node_mesh)
        model = Model(
            path=self.path, rig=rig, meshes=meshes, skins=skins, clips=clips,
            scenes=scenes, scene=scene, node_mesh=node_mesh, node_skin=node_skin,
            node_weights=node_weights, cameras=cameras, node_camera=node_camera,
            extensions_used=used, extensions_required=required,
            warnings=self.warnings, gltf=doc, buffers=buffers, base_dir=self.base_dir)
        # materials, textures and samplers as the renderer reads them (3.8, 3.9)
        from .materials import materials
        materials(model)
        return model

    def warn(self, msg: str) -> None:
        self.warnings.append(msg)

    # ------------------------------------------------------------------
    def _check_asset(self):
        asset = S.obj(self.doc, "asset", "gltf", required=True)
        version = S.string(asset, "version", "asset", required=True)
        for key in ("generator", "copyright"):
            S.string(asset, key, "asset")
        minv = S.string(asset, "minVersion", "asset")
        major = version.split(".")[0]
        if major != "2":
            raise AnimbakeError(f"asset.version '{version}': only glTF 2.x is supported")
        if minv is not None:
            try:
                mj, mn = (int(x) for x in minv.split(".")[:2])
            except ValueError:
                raise AnimbakeError(f"asset.minVersion '{minv}' is not MAJOR.MINOR") from None
            if (mj, mn) > (2, 0):
                raise AnimbakeError(f"asset.minVersion {minv}: animbake reads glTF 2.0")

    # ------------------------------------------------------------------
    def _check_passthrough(self):
        """Types and ranges of what only the writer and the renderer read.

        ``bake -o`` copies images, textures, samplers, cameras, extensions
        and extras through, and ``render`` reads materials and images: each
        reference is checked here, so neither meets a list where an object
        belongs or an index past its array.
        """
        doc = self.doc
        n_views = len(self.acc.views)
        n_acc = len(self.acc.accessors)
        images = S.objects(doc, "images", "gltf")
        for i, im in enumerate(images):
            w = f"images[{i}]"
            uri = S.string(im, "uri", w)
            S.index(im, "bufferView", n_views, w, "bufferViews")
            S.string(im, "mimeType", w)
            if uri is None and "bufferView" not in im:
                raise AnimbakeError(f"{w} has neither a uri nor a bufferView (3.8.4)")
            if uri is not None and "bufferView" in im:
                raise AnimbakeError(f"{w} has both a uri and a bufferView (3.8.4)")
        samplers = S.objects(doc, "samplers", "gltf")
        for i, sm in enumerate(samplers):
            w = f"samplers[{i}]"
            for key, allowed in (("magFilter", MAG_FILTERS), ("minFilter", MIN_FILTERS),
                                 ("wrapS", WRAPS), ("wrapT", WRAPS)):
                v = S.integer(sm, key, w)
                if v is not None and v not in allowed:  # 3.8.3 "Samplers"
                    raise AnimbakeError(f"{w}.{key} = {v} is not one of "
                                        f"{', '.join(map(str, allowed))}")
        textures = S.objects(doc, "textures", "gltf")
        for i, t in enumerate(textures):
            w = f"textures[{i}]"
            S.index(t, "source", len(images), w, "images")
            S.index(t, "sampler", len(samplers), w, "samplers")
        for i, m in enumerate(S.objects(doc, "materials", "gltf")):
            w = f"materials[{i}]"
            pbr = S.obj(m, "pbrMetallicRoughness", w)
            infos = [(pbr, k, f"{w}.pbrMetallicRoughness")
                     for k in ("baseColorTexture", "metallicRoughnessTexture")]
            infos += [(m, k, w) for k in ("normalTexture", "occlusionTexture",
                                           "emissiveTexture")]
            for parent, key, wp in infos:
                ti = S.obj(parent, key, wp)
                if ti:
                    S.index(ti, "index", len(textures), f"{wp}.{key}", "textures",
                            required=True)
                    S.integer(ti, "texCoord", f"{wp}.{key}", minimum=0)
        for i, c in enumerate(S.objects(doc, "cameras", "gltf")):
            w = f"cameras[{i}]"
            kind = S.string(c, "type", w, required=True)
            if kind not in ("perspective", "orthographic"):  # 3.10
                raise AnimbakeError(f"{w}.type '{printable(shorten(kind, 40))}' is not "
                                    "perspective or orthographic")
            sub = S.obj(c, kind, w, required=True)
            keys = (("yfov", "znear"), ("aspectRatio", "zfar")) if kind == "perspective" \
                else (("xmag", "ymag", "znear", "zfar"), ())
            for key in keys[0]:
                if S.number(sub, key, f"{w}.{kind}") is None:
                    raise AnimbakeError(f"{w}.{kind}: missing required '{key}'")
            for key in keys[1]:
                S.number(sub, key, f"{w}.{kind}")
        for mi, m in enumerate(S.objects(doc, "meshes", "gltf")):
            for pi, p in enumerate(S.objects(m, "primitives", f"meshes[{mi}]")):
                w = f"meshes[{mi}].primitives[{pi}]"
                draco = S.obj(S.obj(p, "extensions", w), "KHR_draco_mesh_compression",
                              f"{w}.extensions")
                if draco:
                    wd = f"{w}.extensions.KHR_draco_mesh_compression"
                    S.index(draco, "bufferView", n_views, wd, "bufferViews", required=True)
                    for k, v in S.obj(draco, "attributes", wd).items():
                        if not (isinstance(v, int) and not isinstance(v, bool)):
                            raise AnimbakeError(f"{wd}.attributes.{printable(shorten(k, 40))}"
                                                " must be an integer")
                for k, v in S.obj(p, "attributes", w, required=True).items():
                    if not (type(v) is int and 0 <= v < n_acc):
                        self._check_ref(v, n_acc, f"{w}.attributes.{printable(shorten(k, 40))}")
                for ti, tgt in enumerate(S.array(p, "targets", w)):
                    if not isinstance(tgt, dict):
                        raise AnimbakeError(f"{w}.targets[{ti}] must be an object")
                    for k, v in tgt.items():
                        if not (type(v) is int and 0 <= v < n_acc):
                            self._check_ref(v, n_acc,
                                            f"{w}.targets[{ti}].{printable(shorten(k, 40))}")
        for ni, nd in enumerate(S.objects(doc, "nodes", "gltf")):
            inst = S.obj(S.obj(nd, "extensions", f"nodes[{ni}]"), "EXT_mesh_gpu_instancing",
                         f"nodes[{ni}].extensions")
            wi = f"nodes[{ni}].extensions.EXT_mesh_gpu_instancing"
            for k, v in S.obj(inst, "attributes", wi).items():
                self._check_ref(v, n_acc, f"{wi}.attributes.{printable(shorten(k, 40))}")
        for i, sc in enumerate(S.objects(doc, "scenes", "gltf")):
            S.string(sc, "name", f"scenes[{i}]")
        for key in ("meshes", "skins", "animations", "materials", "cameras"):  # nodes: _nodes
            for i, item in enumerate(S.objects(doc, key, "gltf")):
                S.string(item, "name", f"{key}[{i}]")

    @staticmethod
    def _check_ref(v, n: int, where: str):
        if not (isinstance(v, int) and not isinstance(v, bool)):
            raise AnimbakeError(f"{where} must be an accessor index")
        if not 0 <= v < n:
            raise AnimbakeError(f"{where}: accessor {v} is out of range ({n} accessors)")

    # ------------------------------------------------------------------
    def _nodes(self):
        """Nodes as arrays. One Python pass reads the JSON; every transform
        is then computed vectorised over all nodes."""
        nodes = S.objects(self.doc, "nodes", "gltf")
        n = len(nodes)
        if n > defaults.MAX_NODES:
            raise AnimbakeError(f"gltf: {n} nodes, over the limit of {defaults.MAX_NODES} "
                                "(MAX_NODES)")
        names = []
        plist = [-1] * n
        refs = {"mesh": ([], []), "skin": ([], []), "camera": ([], [])}
        node_weights: dict[int, list[float]] = {}
        children: list[list[int]] = []
        counts = {"mesh": len(S.array(self.doc, "meshes", "gltf")),
                  "skin": len(S.array(self.doc, "skins", "gltf")),
                  "camera": len(S.array(self.doc, "cameras", "gltf"))}
        plural = {"mesh": "meshes", "skin": "skins", "camera": "cameras"}
        t, r, s = np.zeros((n, 3)), np.zeros((n, 4)), np.ones((n, 3))
        r[:, 3] = 1.0
        has_matrix = np.zeros(n, bool)
        given_rows: list[int] = []  # nodes with TRS from the file (not defaults)
        mat_rows: list[int] = []
        mat_vals: list[list[float]] = []
        trs = {"translation": (3, [], []), "rotation": (4, [], []), "scale": (3, [], [])}
        for i, nd in enumerate(nodes):
            w = f"nodes[{i}]"
            name = nd.get("name", "")
            names.append(name if type(name) is str else S.string(nd, "name", w, default=""))
            kids = nd.get("children")
            if kids is not None:
                if not (type(kids) is list and all(type(c) is int and 0 <= c < n
                                                   for c in kids)):
                    S.indices(nd, "children", n, w, "nodes")  # raises, naming the problem
                for c in kids:
                    if c == i:
                        raise AnimbakeError(f"{w} lists itself as a child (node cycle)")
                    if plist[c] >= 0:
                        raise AnimbakeError(
                            f"node {c} has two parents (nodes {plist[c]} and {i}); "
                            "glTF nodes form strict trees (3.5.1)")
                    plist[c] = i
                children.append(kids)
            else:
                children.append(())
            for key in refs:
                if key in nd:
                    v = S.index(nd, key, counts[key], w, plural[key])
                    if v is not None:
                        refs[key][0].append(i)
                        refs[key][1].append(v)
            if "matrix" in nd:
                m = S.numbers(nd, "matrix", w, length=16)
                if any(k in nd for k in ("translation", "rotation", "scale")):
                    raise AnimbakeError(f"{w} has both 'matrix' and TRS properties (3.5.2)")
                mat_rows.append(i)
                mat_vals.append(m)
            elif "translation" in nd or "rotation" in nd or "scale" in nd:
                given_rows.append(i)
                for key, (n_, rows, vals) in trs.items():
                    v = nd.get(key)
                    if v is None:
                        continue
                    if not (type(v) is list and len(v) == n_
                            and all(type(x) in _NUMBER_TYPES for x in v)):
                        S.numbers(nd, key, w, n_)  # raises, naming the problem
                    rows.append(i)
                    vals.append(v)
            if "weights" in nd:
                node_weights[i] = S.numbers(nd, "weights", w)
        parents = np.asarray(plist, np.int32).reshape(n)
        node_mesh, node_skin, node_camera = (np.full(n, -1, np.int32) for _ in range(3))
        for arr, key in ((node_mesh, "mesh"), (node_skin, "skin"), (node_camera, "camera")):
            if refs[key][0]:
                arr[refs[key][0]] = refs[key][1]
        given = np.zeros(n, bool)
        given[given_rows] = True
        t_rows, t_vals = trs["translation"][1:]
        r_rows, r_vals = trs["rotation"][1:]
        s_rows, s_vals = trs["scale"][1:]
        for rows, vals, arr in ((t_rows, t_vals, t), (r_rows, r_vals, r), (s_rows, s_vals, s)):
            if rows:
                arr[rows] = np.asarray(vals, np.float64)
        if not (np.isfinite(t).all() and np.isfinite(r).all() and np.isfinite(s).all()):
            raise AnimbakeError("a node's translation, rotation or scale is not finite")
        # rotations: non-zero, normalisable, unit (within a tolerance)
        ln = np.sqrt(np.einsum("ij,ij->i", r, r))
        bad = np.flatnonzero(given & (ln == 0))
        if bad.size:
            raise AnimbakeError(f"nodes[{bad[0]}].rotation is a zero quaternion")
        bad = np.flatnonzero(given & ~np.isfinite(ln))
        if bad.size:
            raise AnimbakeError(f"nodes[{bad[0]}].rotation is too large to normalise")
        for i in np.flatnonzero(given & (np.abs(ln - 1) > 1e-3)):
            self.warn(f"nodes[{i}].rotation is not unit length ({ln[i]:.4g}); normalised")
        r[given] /= ln[given, None]
        mats = compose_trs(t, r, s)
        if mat_rows:
            rows = np.asarray(mat_rows)
            mm = np.asarray(mat_vals, np.float64).reshape(-1, 4, 4).transpose(0, 2, 1)
            affine = np.all(np.isclose(mm[:, 3], [0, 0, 0, 1]), axis=1)
            if not affine.all():
                raise AnimbakeError(f"nodes[{rows[np.argmin(affine)]}].matrix is not affine "
                                    "(last row must be 0 0 0 1)")
            mats[rows] = mm  # column-major in the file
            has_matrix[rows] = True
            t[rows], r[rows], s[rows] = decompose(mm)
        order = []
        for root in np.flatnonzero(parents < 0).tolist():
            stack = [root]
            while stack:
                x = stack.pop()
                order.append(x)
                stack.extend(reversed(children[x]))
        if len(order) != n:
            stuck = sorted(set(range(n)) - set(order))
            raise AnimbakeError(f"nodes {stuck[:5]} form a cycle (no root above them)")
        rig = Rig(names=names, parents=parents, order=np.asarray(order, np.int32),
                  translation=t, rotation=r, scale=s, matrix=mats, has_matrix=has_matrix)
        return rig, node_mesh, node_skin, node_camera, node_weights

    # ------------------------------------------------------------------
    def _zeros_limit(self, index: int, h: dict, where: str, what: str) -> None:
        """Refuse an accessor with no bufferView (glTF 2.0 3.6.2: all zeros) whose count is
        over defaults.MAX_ZERO_POSITION_VERTICES: it costs memory, not file bytes."""
        if "bufferView" not in self.acc.accessors[index] and \
                not self.acc.compressed(index) and \
                h["count"] > defaults.MAX_ZERO_POSITION_VERTICES:
            raise AnimbakeError(
                f"{where}: accessor {index} declares {h['count']} {what} with no bufferView "
                f"(zeros); over the limit of {defaults.MAX_ZERO_POSITION_VERTICES} "
                "(MAX_ZERO_POSITION_VERTICES)")

    def _attr(self, attrs: dict, name: str, where: str, count=None, types=None, comps=None):
        i = attrs.get(name)
        if i is None:
            return None
        h = self.acc.info(i, f"{where}.{name}")
        if comps is not None and h["type"] not in comps:
            raise AnimbakeError(f"{where}.{name}: accessor {i} is {h['type']}, "
                                f"expected {' or '.join(comps)}")
        if types is not None and h["componentType"] not in types:
            raise AnimbakeError(f"{where}.{name}: accessor {i} has componentType "
                                f"{h['componentType']}, not allowed here")
        if count is not None and h["count"] != count:
            raise AnimbakeError(f"{where}.{name}: accessor {i} has {h['count']} elements, "
                                f"POSITION has {count}")
        return i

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
                if ntargets is not None and prim.targets.count != ntargets:
                    raise AnimbakeError(f"{w}: primitives have different morph target "
                                        "counts (3.7.2.2)")
                ntargets = prim.targets.count
                parsed.append(prim)
            weights = S.numbers(m, "weights", w)
            if weights is None:
                weights = [0.0] * ntargets
            elif len(weights) != ntargets:
                raise AnimbakeError(f"{w}.weights has {len(weights)} values for "
                                    f"{ntargets} morph targets")
            out.append(Mesh(S.string(m, "name", w, default=""), parsed,
                            np.asarray(weights, np.float64)))
        return out

    def _primitive(self, p: dict, w: str) -> Primitive:
        attrs = S.obj(p, "attributes", w, required=True)
        for k, v in attrs.items():
            if not (isinstance(v, int) and not isinstance(v, bool)):
                raise AnimbakeError(f"{w}.attributes.{k} must be an accessor index")
        mode = S.integer(p, "mode", w, default=4)
        if mode not in MODES:
            raise AnimbakeError(f"{w}.mode {mode} is not a glTF primitive mode")
        material = S.index(p, "material", len(S.array(self.doc, "materials", "gltf")), w,
                           "materials")
        if "POSITION" not in attrs:
            # 3.7.2.1: without positions a primitive is not rendered
            self.warn(f"{w} has no POSITION; it is skipped")
            return Primitive(positions=np.zeros((0, 3), np.float32), mode=mode,
                             material=material)
        pi = self._attr(attrs, "POSITION", w, comps=("VEC3",))
        h = self.acc.info(pi, f"{w}.POSITION")
        self._zeros_limit(pi, h, f"{w}.attributes.POSITION", "vertices")
        pos = self.acc.floats(pi, f"{w}.POSITION")
        v = pos.shape[0]
        self._finite(pos, f"{w}.attributes.POSITION")
        prim = Primitive(positions=pos, mode=mode, material=material)
        i = self._attr(attrs, "NORMAL", w, v, comps=("VEC3",))
        if i is not None:
            prim.normals = self.acc.floats(i, f"{w}.NORMAL")
        i = self._attr(attrs, "TANGENT", w, v, comps=("VEC4",))
        if i is not None:
            prim.tangents = self.acc.floats(i, f"{w}.TANGENT")
        k = 0
        while f"TEXCOORD_{k}" in attrs:
            i = self._attr(attrs, f"TEXCOORD_{k}", w, v, comps=("VEC2",))
            prim.texcoords.append(self.acc.floats(i, f"{w}.TEXCOORD_{k}"))
            k += 1
        i = self._attr(attrs, "COLOR_0", w, v, comps=("VEC3", "VEC4"),
                       types=(5121, 5123, 5126))
        if i is not None:
            c = self.acc.floats(i, f"{w}.COLOR_0")
            if c.shape[1] == 3:
                c = np.concatenate([c, np.ones((v, 1), np.float32)], 1)
            prim.colors = c
        joints, weights = [], []
        k = 0
        while f"JOINTS_{k}" in attrs or f"WEIGHTS_{k}" in attrs:
            ji = self._attr(attrs, f"JOINTS_{k}", w, v, comps=("VEC4",), types=(5121, 5123))
            wi = self._attr(attrs, f"WEIGHTS_{k}", w, v, comps=("VEC4",),
                            types=(5121, 5123, 5126))
            if ji is None or wi is None:
                raise AnimbakeError(f"{w}: JOINTS_{k} and WEIGHTS_{k} must come as a pair")
            joints.append(self.acc.raw(ji, f"{w}.JOINTS_{k}").astype(np.uint32))
            wt = self.acc.floats(wi, f"{w}.WEIGHTS_{k}")
            self._finite(wt, f"{w}.attributes.WEIGHTS_{k}")
            weights.append(wt)
            k += 1
        if joints:
            prim.joints = np.concatenate(joints, 1)
            prim.weights = np.concatenate(weights, 1)
        ii = S.integer(p, "indices", w)
        if ii is not None:
            h = self.acc.info(ii, f"{w}.indices")
            if h["type"] != "SCALAR" or h["componentType"] not in (5121, 5123, 5125):
                raise AnimbakeError(f"{w}.indices: accessor {ii} must be SCALAR unsigned ints")
            self._zeros_limit(ii, h, f"{w}.indices", "indices")
            idx = self.acc.raw(ii, f"{w}.indices").reshape(-1).astype(np.uint32)
            if idx.size and int(idx.max()) >= v:
                raise AnimbakeError(f"{w}.indices: index {int(idx.max())} is out of range "
                                    f"({v} vertices)")
            prim.indices = idx
        targets = S.array(p, "targets", w)
        if targets:
            prim.targets = self._targets(targets, v, w)
        return prim

    def _targets(self, targets: list, v: int, w: str) -> MorphTargets:
        """Morph targets checked now, decoded on first use (3.7.2.2)."""
        t = len(targets)
        fields = {"POSITION": "positions", "NORMAL": "normals", "TANGENT": "tangents"}
        present = []
        for name, field in fields.items():
            has = False
            for ti, tgt in enumerate(targets):
                if not isinstance(tgt, dict):
                    raise AnimbakeError(f"{w}.targets[{ti}] must be an object")
                if self._attr(tgt, name, f"{w}.targets[{ti}]", v, comps=("VEC3",)) is not None:
                    has = True
            if has:
                present.append(field)
        acc, where = self.acc, self.where

        def load(field: str) -> np.ndarray:
            name = {f: n for n, f in fields.items()}[field]
            # limits apply to decoding: info shows any number of targets
            if t > defaults.MAX_MORPH_TARGETS:
                raise AnimbakeError(f"{where}: {w}.targets: {t} morph targets, over the "
                                    f"limit of {defaults.MAX_MORPH_TARGETS} (MAX_MORPH_TARGETS)")
            need = t * v * 3 * 4
            if need > defaults.MAX_MORPH_BYTES:
                raise AnimbakeError(
                    f"{where}: {w}.targets: {t} {name} morph targets x {v} vertices need "
                    f"{need} bytes, over the {defaults.MAX_MORPH_BYTES}-byte limit "
                    "(MAX_MORPH_BYTES)")
            stack = np.zeros((t, v, 3), np.float32)
            for ti, tgt in enumerate(targets):
                i = tgt.get(name)
                if i is None:
                    continue
                wt = f"{w}.targets[{ti}].{name}"
                try:
                    with np.errstate(all="ignore"):
                        d = acc.floats(i, wt)
                        self._finite(d, wt)
                except AnimbakeError as e:
                    raise AnimbakeError(f"{where}: {e}") from None
                stack[ti] = d
            return stack

        return MorphTargets(t, loader=load, present=present)

    @staticmethod
    def _finite(a: np.ndarray, where: str):
        if a.dtype.kind == "f" and not np.isfinite(a).all():
            bad = int(np.argwhere(~np.isfinite(a))[0][0])
            raise AnimbakeError(f"{where}: element {bad} is NaN or infinite")

    # ------------------------------------------------------------------
    def _skins(self, nnodes: int) -> list[Skin]:
        out = []
        for si, sk in enumerate(S.objects(self.doc, "skins", "gltf")):
            w = f"skins[{si}]"
            joints = S.indices(sk, "joints", nnodes, w, "nodes")
            if not joints:
                raise AnimbakeError(f"{w}.joints must not be empty")
            if len(set(joints)) != len(joints):
                raise AnimbakeError(f"{w}.joints lists a node twice")
            nj = len(joints)
            ibm_i = S.integer(sk, "inverseBindMatrices", w)
            if ibm_i is None:
                ibm = np.tile(np.eye(4), (nj, 1, 1))  # 3.7.3.1: identity when absent
            else:
                h = self.acc.info(ibm_i, f"{w}.inverseBindMatrices")
                if h["type"] != "MAT4" or h["componentType"] != 5126:
                    raise AnimbakeError(f"{w}.inverseBindMatrices: accessor {ibm_i} must be "
                                        "float MAT4")
                if h["count"] < nj:
                    raise AnimbakeError(f"{w}.inverseBindMatrices has {h['count']} matrices "
                                        f"for {nj} joints")
                a = self.acc.raw(ibm_i, f"{w}.inverseBindMatrices")[:nj]
                self._finite(a, f"{w}.inverseBindMatrices")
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
                self._check_ref(smp.get(key), len(self.acc.accessors),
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
        interp, oi, times = sampler_input(self.acc, smp, w)
        ho = self.acc.info(oi, f"{w}.output")
        want = {"translation": "VEC3", "scale": "VEC3", "rotation": "VEC4",
                "weights": "SCALAR"}[path]
        if ho["type"] != want:
            raise AnimbakeError(f"{w}.output: accessor {oi} is {ho['type']}, {path} "
                                f"needs {want}")
        if path in ("translation", "scale") and ho["componentType"] != 5126:
            raise AnimbakeError(f"{w}.output: {path} keys must be float (3.11)")
        if path in ("rotation", "weights") and ho["componentType"] != 5126 and not ho["normalized"]:
            raise AnimbakeError(f"{w}.output: integer {path} keys must be normalized (3.11)")
        k = times.size
        per = 3 if interp == "CUBICSPLINE" else 1
        comps = ntargets if path == "weights" else (4 if path == "rotation" else 3)
        expected = k * per * (ntargets if path == "weights" else 1)
        if ho["count"] != expected:
            what = f"{k} keys" + (" x 3 (CUBICSPLINE)" if per == 3 else "")
            what += f" x {ntargets} morph targets" if path == "weights" else ""
            raise AnimbakeError(f"{w}: output accessor {oi} has {ho['count']} elements, "
                                f"input has {what} = {expected}")
        vals = self.acc.floats(oi, f"{w}.output").astype(np.float64)
        if not np.isfinite(vals).all():
            raise AnimbakeError(f"{w}.output: accessor {oi} has NaN or infinite values")
        vals = vals.reshape(k, per, comps) if per == 3 else vals.reshape(k, comps)
        if path == "rotation" and interp != "CUBICSPLINE":
            n = np.linalg.norm(vals, axis=-1)
            if np.any(n == 0):
                raise AnimbakeError(f"{w}.output: accessor {oi} has a zero quaternion")
        return interp, times, vals
