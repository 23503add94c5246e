"""The glTF 2.0 checks the reader makes, apart from the model it builds.

:mod:`animbake.io.reader` builds the :class:`~animbake.model.Model`; every rule
a document must keep is here, one function per rule or per kind of object,
each raising :class:`~animbake.errors.AnimbakeError` with the one line
``<what, where>`` the command line prints after ``error: <file>:`` (the
reader adds the file name and drops a leading ``gltf: ``). Two kinds:

* **document checks**, made before anything is decoded: the asset and its
  version (:func:`check_asset`), the required extensions
  (:func:`check_extensions`), every bufferView and accessor, used or not
  (:func:`check_accessors`), and every reference only the writer and the
  renderer follow (:func:`check_passthrough`);
* **element checks**, called by the reader as it decodes each part: accessor
  types, component types and counts of attributes (:func:`attribute`),
  indices (:func:`index_accessor`, :func:`index_range`), zero-filled
  accessors (:func:`zeros_limit`), finite values (:func:`finite`), meshes
  (:func:`mode`, :func:`morph_count`, :func:`mesh_weights`,
  :func:`morph_limits`), skins (:func:`skin_joints`, :func:`inverse_binds`),
  animation sampler outputs (:func:`sampler_output`, :func:`sampler_values`,
  :func:`rotation_keys`),
  node transforms and the node tree (:func:`node_rotations`,
  :func:`node_matrices`, :func:`node_tree`), and the cross references of
  nodes and scenes (:func:`node_refs`, :func:`scene_roots`).

Structural checks of single JSON values (an object where an object belongs,
an index in range) are :mod:`animbake.io.schema`; container and buffer checks
are :mod:`animbake.io.container`; accessor bounds are
:class:`animbake.io.accessors.AccessorReader`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from ..model import Mesh, Rig, Skin
from ..text import printable, shorten
from . import draco, meshopt
from . import schema as S
from .accessors import AccessorReader, referenced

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

#: Sampler enums (3.8.3 "Samplers").
MAG_FILTERS = (9728, 9729)
MIN_FILTERS = (9728, 9729, 9984, 9985, 9986, 9987)
WRAPS = (33071, 33648, 10497)

#: glTF primitive modes (3.7.2.1).
MODES = {0: "POINTS", 1: "LINES", 2: "LINE_LOOP", 3: "LINE_STRIP",
         4: "TRIANGLES", 5: "TRIANGLE_STRIP", 6: "TRIANGLE_FAN"}

#: Output accessor type of each animated path (3.11 "Animations").
OUTPUT_TYPES = {"translation": "VEC3", "scale": "VEC3", "rotation": "VEC4",
                "weights": "SCALAR"}

Warn = Callable[[str], None]


# ----------------------------------------------------------------------
# document checks

def check_asset(doc: dict) -> None:
    """``asset``: a glTF 2.x version, and a ``minVersion`` animbake reads (3.2)."""
    asset = S.obj(doc, "asset", "gltf", required=True)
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


def check_extensions(doc: dict) -> tuple[list[str], list[str]]:
    """``(extensionsUsed, extensionsRequired)``, each a list of strings; a required
    extension outside :data:`SUPPORTED_REQUIRED` is refused (3.12)."""
    used = S.strings(doc, "extensionsUsed", "gltf")
    required = S.strings(doc, "extensionsRequired", "gltf")
    missing = [e for e in required if e not in SUPPORTED_REQUIRED]
    if missing:
        raise AnimbakeError(
            f"gltf: required extension {', '.join(missing)} is not supported by animbake")
    return used, required


def check_accessors(doc: dict, acc: AccessorReader, warn: Warn) -> None:
    """Every bufferView's bounds and every accessor, without decoding.

    Unused ones too: a broken file should not pass just because nothing
    reads the broken part, and the writer carries unused and unknown
    accessors (custom attributes) through, so they must be sound. An unused
    accessor of an unknown type is only warned about (the validator's
    VALUE_NOT_IN_LIST is a warning), and left out by ``bake -o``.
    """
    for v in range(len(acc.views)):
        acc.view(v, f"bufferViews[{v}]")
    read = referenced(doc)
    for a in range(len(acc.accessors)):
        if a not in read and acc.unknown_type(a):
            warn(f"accessors[{a}].type is not a glTF accessor type; nothing uses "
                 "the accessor, so it is ignored (bake -o leaves it out)")
            continue
        acc.check(a, f"accessors[{a}]")


def check_passthrough(doc: dict, n_views: int, n_acc: int) -> None:
    """Types and ranges of what only the writer and the renderer read.

    ``bake -o`` copies images, textures, samplers, cameras, extensions
    and extras through, and ``render`` reads materials and images: each
    reference is checked here, so neither meets a list where an object
    belongs or an index past its array. In the order of the document's
    arrays, so that of two faults the same one is always reported.
    """
    images = _images(doc, n_views)
    samplers = _samplers(doc)
    textures = _textures(doc, len(images), len(samplers))
    _materials(doc, len(textures))
    _cameras(doc)
    _primitive_refs(doc, n_views, n_acc)
    _instancing(doc, n_acc)
    for i, sc in enumerate(S.objects(doc, "scenes", "gltf")):
        S.string(sc, "name", f"scenes[{i}]")
    for key in ("meshes", "skins", "animations", "materials", "cameras"):  # nodes: the reader
        for i, item in enumerate(S.objects(doc, key, "gltf")):
            S.string(item, "name", f"{key}[{i}]")


def _images(doc: dict, n_views: int) -> list[dict]:
    """``images``: a uri or a bufferView, not both (3.8.4)."""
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
    return images


def _samplers(doc: dict) -> list[dict]:
    """``samplers``: filters and wraps among the enums of 3.8.3."""
    samplers = S.objects(doc, "samplers", "gltf")
    for i, sm in enumerate(samplers):
        w = f"samplers[{i}]"
        for key, allowed in (("magFilter", MAG_FILTERS), ("minFilter", MIN_FILTERS),
                             ("wrapS", WRAPS), ("wrapT", WRAPS)):
            v = S.integer(sm, key, w)
            if v is not None and v not in allowed:  # 3.8.3 "Samplers"
                raise AnimbakeError(f"{w}.{key} = {v} is not one of "
                                    f"{', '.join(map(str, allowed))}")
    return samplers


def _textures(doc: dict, n_images: int, n_samplers: int) -> list[dict]:
    """``textures``: source and sampler in range (3.8.2)."""
    textures = S.objects(doc, "textures", "gltf")
    for i, t in enumerate(textures):
        w = f"textures[{i}]"
        S.index(t, "source", n_images, w, "images")
        S.index(t, "sampler", n_samplers, w, "samplers")
    return textures


def _materials(doc: dict, n_textures: int) -> None:
    """Every texture reference of every material: index in range, texCoord >= 0 (3.9)."""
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
                S.index(ti, "index", n_textures, f"{wp}.{key}", "textures",
                        required=True)
                S.integer(ti, "texCoord", f"{wp}.{key}", minimum=0)


def _cameras(doc: dict) -> None:
    """``cameras``: a known type and its required numbers (3.10)."""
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


def _primitive_refs(doc: dict, n_views: int, n_acc: int) -> None:
    """Every accessor a primitive names (attributes, morph targets) and its
    Draco extension's bufferView and attribute ids, decoded or not."""
    for mi, m in enumerate(S.objects(doc, "meshes", "gltf")):
        for pi, p in enumerate(S.objects(m, "primitives", f"meshes[{mi}]")):
            w = f"meshes[{mi}].primitives[{pi}]"
            dr = S.obj(S.obj(p, "extensions", w), "KHR_draco_mesh_compression",
                       f"{w}.extensions")
            if dr:
                wd = f"{w}.extensions.KHR_draco_mesh_compression"
                S.index(dr, "bufferView", n_views, wd, "bufferViews", required=True)
                for k, v in S.obj(dr, "attributes", wd).items():
                    if not (isinstance(v, int) and not isinstance(v, bool)):
                        raise AnimbakeError(f"{wd}.attributes.{printable(shorten(k, 40))}"
                                            " must be an integer")
            for k, v in S.obj(p, "attributes", w, required=True).items():
                if not (type(v) is int and 0 <= v < n_acc):
                    check_ref(v, n_acc, f"{w}.attributes.{printable(shorten(k, 40))}")
            for ti, tgt in enumerate(S.array(p, "targets", w)):
                if not isinstance(tgt, dict):
                    raise AnimbakeError(f"{w}.targets[{ti}] must be an object")
                for k, v in tgt.items():
                    if not (type(v) is int and 0 <= v < n_acc):
                        check_ref(v, n_acc, f"{w}.targets[{ti}].{printable(shorten(k, 40))}")


def _instancing(doc: dict, n_acc: int) -> None:
    """``EXT_mesh_gpu_instancing`` attribute accessors of every node."""
    for ni, nd in enumerate(S.objects(doc, "nodes", "gltf")):
        inst = S.obj(S.obj(nd, "extensions", f"nodes[{ni}]"), "EXT_mesh_gpu_instancing",
                     f"nodes[{ni}].extensions")
        wi = f"nodes[{ni}].extensions.EXT_mesh_gpu_instancing"
        for k, v in S.obj(inst, "attributes", wi).items():
            check_ref(v, n_acc, f"{wi}.attributes.{printable(shorten(k, 40))}")


def check_ref(v, n: int, where: str) -> None:
    """``v`` is an accessor index in ``[0, n)``."""
    if not (isinstance(v, int) and not isinstance(v, bool)):
        raise AnimbakeError(f"{where} must be an accessor index")
    if not 0 <= v < n:
        raise AnimbakeError(f"{where}: accessor {v} is out of range ({n} accessors)")


# ----------------------------------------------------------------------
# element checks: accessors

def finite(a: np.ndarray, where: str) -> None:
    """A float array holds no NaN or infinity; the message names the first
    bad element (its index along axis 0)."""
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        bad = int(np.argwhere(~np.isfinite(a))[0][0])
        raise AnimbakeError(f"{where}: element {bad} is NaN or infinite")


def zeros_limit(acc: AccessorReader, index: int, h: dict, where: str, what: str) -> None:
    """Refuse an accessor with no bufferView (glTF 2.0 3.6.2: all zeros) whose count is
    over defaults.MAX_ZERO_POSITION_VERTICES: it costs memory, not file bytes."""
    if "bufferView" not in acc.accessors[index] and \
            not acc.compressed(index) and \
            h["count"] > defaults.MAX_ZERO_POSITION_VERTICES:
        raise AnimbakeError(
            f"{where}: accessor {index} declares {h['count']} {what} with no bufferView "
            f"(zeros); over the limit of {defaults.MAX_ZERO_POSITION_VERTICES} "
            "(MAX_ZERO_POSITION_VERTICES)")


def attribute(acc: AccessorReader, attrs: dict, name: str, where: str, count=None,
              types=None, comps=None) -> int | None:
    """The accessor index of attribute ``name`` (None when absent), checked
    against the accessor types ``comps``, component types ``types`` and element
    ``count`` (POSITION's) allowed for it (3.7.2.1)."""
    i = attrs.get(name)
    if i is None:
        return None
    h = acc.info(i, f"{where}.{name}")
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


def attribute_indices(attrs: dict, where: str) -> None:
    """Every attribute value is an integer (not a bool)."""
    for k, v in attrs.items():
        if not (isinstance(v, int) and not isinstance(v, bool)):
            raise AnimbakeError(f"{where}.attributes.{k} must be an accessor index")


def mode(p: dict, where: str) -> int:
    """The primitive's ``mode`` (default TRIANGLES), one of :data:`MODES`."""
    m = S.integer(p, "mode", where, default=4)
    if m not in MODES:
        raise AnimbakeError(f"{where}.mode {m} is not a glTF primitive mode")
    return m


def index_accessor(acc: AccessorReader, ii: int, where: str) -> None:
    """``indices``: SCALAR unsigned bytes, shorts or ints (3.7.2.1), within the
    zero-fill limit."""
    h = acc.info(ii, f"{where}.indices")
    if h["type"] != "SCALAR" or h["componentType"] not in (5121, 5123, 5125):
        raise AnimbakeError(f"{where}.indices: accessor {ii} must be SCALAR unsigned ints")
    zeros_limit(acc, ii, h, f"{where}.indices", "indices")


def index_range(idx: np.ndarray, v: int, where: str) -> None:
    """Decoded ``(N,) uint32`` indices all below the vertex count ``v``."""
    if idx.size and int(idx.max()) >= v:
        raise AnimbakeError(f"{where}.indices: index {int(idx.max())} is out of range "
                            f"({v} vertices)")


def morph_count(ntargets: int | None, count: int, where: str) -> None:
    """A mesh's next primitive has as many morph targets (``count``) as the ones
    before it (``ntargets``, None for the first) (3.7.2.2)."""
    if ntargets is not None and count != ntargets:
        raise AnimbakeError(f"{where}: primitives have different morph target "
                            "counts (3.7.2.2)")


def mesh_weights(weights: list | None, ntargets: int, where: str) -> None:
    """A mesh's default ``weights``, when given, hold one value per morph target."""
    if weights is not None and len(weights) != ntargets:
        raise AnimbakeError(f"{where}.weights has {len(weights)} values for "
                            f"{ntargets} morph targets")


def morph_limits(t: int, v: int, name: str, where: str) -> None:
    """Decoding ``t`` morph targets of ``v`` vertices stays under the limits
    (:data:`~animbake.defaults.MAX_MORPH_TARGETS`, ``MAX_MORPH_BYTES``); ``where``
    includes the file name (decoding happens after the load)."""
    if t > defaults.MAX_MORPH_TARGETS:
        raise AnimbakeError(f"{where}.targets: {t} morph targets, over the "
                            f"limit of {defaults.MAX_MORPH_TARGETS} (MAX_MORPH_TARGETS)")
    need = t * v * 3 * 4
    if need > defaults.MAX_MORPH_BYTES:
        raise AnimbakeError(
            f"{where}.targets: {t} {name} morph targets x {v} vertices need "
            f"{need} bytes, over the {defaults.MAX_MORPH_BYTES}-byte limit "
            "(MAX_MORPH_BYTES)")


# ----------------------------------------------------------------------
# element checks: skins

def skin_joints(joints: list[int], where: str) -> None:
    """A skin lists at least one joint, none twice (3.7.3)."""
    if not joints:
        raise AnimbakeError(f"{where}.joints must not be empty")
    if len(set(joints)) != len(joints):
        raise AnimbakeError(f"{where}.joints lists a node twice")


def inverse_binds(acc: AccessorReader, i: int, nj: int, where: str) -> None:
    """``inverseBindMatrices``: a float MAT4 accessor with a matrix per joint (3.7.3.1)."""
    h = acc.info(i, f"{where}.inverseBindMatrices")
    if h["type"] != "MAT4" or h["componentType"] != 5126:
        raise AnimbakeError(f"{where}.inverseBindMatrices: accessor {i} must be "
                            "float MAT4")
    if h["count"] < nj:
        raise AnimbakeError(f"{where}.inverseBindMatrices has {h['count']} matrices "
                            f"for {nj} joints")


# ----------------------------------------------------------------------
# element checks: animations

def sampler_output(acc: AccessorReader, oi: int, where: str, path: str, interp: str,
                   k: int, ntargets) -> None:
    """An animation sampler's output accessor fits its path and its ``k`` keys:
    type, component type (3.11 "Animations": float, or normalized integers for
    rotation and weights) and element count (x 3 for CUBICSPLINE, x the morph
    target count for weights)."""
    ho = acc.info(oi, f"{where}.output")
    want = OUTPUT_TYPES[path]
    if ho["type"] != want:
        raise AnimbakeError(f"{where}.output: accessor {oi} is {ho['type']}, {path} "
                            f"needs {want}")
    if path in ("translation", "scale") and ho["componentType"] != 5126:
        raise AnimbakeError(f"{where}.output: {path} keys must be float (3.11)")
    if path in ("rotation", "weights") and ho["componentType"] != 5126 and not ho["normalized"]:
        raise AnimbakeError(f"{where}.output: integer {path} keys must be normalized (3.11)")
    per = 3 if interp == "CUBICSPLINE" else 1
    expected = k * per * (ntargets if path == "weights" else 1)
    if ho["count"] != expected:
        what = f"{k} keys" + (" x 3 (CUBICSPLINE)" if per == 3 else "")
        what += f" x {ntargets} morph targets" if path == "weights" else ""
        raise AnimbakeError(f"{where}: output accessor {oi} has {ho['count']} elements, "
                            f"input has {what} = {expected}")


def sampler_values(vals: np.ndarray, oi: int, where: str) -> None:
    """Decoded output values (float64, any shape) are all finite."""
    if not np.isfinite(vals).all():
        raise AnimbakeError(f"{where}.output: accessor {oi} has NaN or infinite values")


def rotation_keys(vals: np.ndarray, oi: int, where: str) -> None:
    """``(K, 4)`` float64 rotation keys (not CUBICSPLINE) hold no zero quaternion."""
    n = np.linalg.norm(vals, axis=-1)
    if np.any(n == 0):
        raise AnimbakeError(f"{where}.output: accessor {oi} has a zero quaternion")


# ----------------------------------------------------------------------
# element checks: nodes and scenes

def node_limit(n: int) -> None:
    """At most :data:`~animbake.defaults.MAX_NODES` nodes."""
    if n > defaults.MAX_NODES:
        raise AnimbakeError(f"gltf: {n} nodes, over the limit of {defaults.MAX_NODES} "
                            "(MAX_NODES)")


def node_children(nd: dict, i: int, n: int, parents: list[int]) -> list[int] | None:
    """Node ``i``'s ``children``, checked (indices in range, not itself, no node
    with two parents: 3.5.1 strict trees), and recorded in ``parents`` (the
    parent of each child, -1 before)."""
    kids = nd.get("children")
    if kids is None:
        return None
    w = f"nodes[{i}]"
    if not (type(kids) is list and all(type(c) is int and 0 <= c < n for c in kids)):
        S.indices(nd, "children", n, w, "nodes")  # raises, naming the problem
    for c in kids:
        if c == i:
            raise AnimbakeError(f"{w} lists itself as a child (node cycle)")
        if parents[c] >= 0:
            raise AnimbakeError(
                f"node {c} has two parents (nodes {parents[c]} and {i}); "
                "glTF nodes form strict trees (3.5.1)")
        parents[c] = i
    return kids


def node_matrix(nd: dict, w: str) -> list[float]:
    """A node's ``matrix``: 16 numbers, and no TRS beside it (3.5.2)."""
    m = S.numbers(nd, "matrix", w, length=16)
    if any(k in nd for k in ("translation", "rotation", "scale")):
        raise AnimbakeError(f"{w} has both 'matrix' and TRS properties (3.5.2)")
    return m


def node_rotations(t: np.ndarray, r: np.ndarray, s: np.ndarray, given: np.ndarray,
                   warn: Warn) -> np.ndarray:
    """Node TRS are finite, and the rotations given in the file non-zero and
    normalisable; a rotation off unit length by over 1e-3 is warned about.

    Parameters
    ----------
    t, s : (N, 3) float64; r : (N, 4) float64 quaternions (x, y, z, w)
    given : (N,) bool, nodes whose TRS come from the file

    Returns
    -------
    (N,) float64 length of each rotation (the reader divides by it)
    """
    if not (np.isfinite(t).all() and np.isfinite(r).all() and np.isfinite(s).all()):
        raise AnimbakeError("a node's translation, rotation or scale is not finite")
    ln = np.sqrt(np.einsum("ij,ij->i", r, r))
    bad = np.flatnonzero(given & (ln == 0))
    if bad.size:
        raise AnimbakeError(f"nodes[{bad[0]}].rotation is a zero quaternion")
    bad = np.flatnonzero(given & ~np.isfinite(ln))
    if bad.size:
        raise AnimbakeError(f"nodes[{bad[0]}].rotation is too large to normalise")
    for i in np.flatnonzero(given & (np.abs(ln - 1) > 1e-3)):
        warn(f"nodes[{i}].rotation is not unit length ({ln[i]:.4g}); normalised")
    return ln


def node_matrices(mm: np.ndarray, rows: np.ndarray) -> None:
    """``(M, 4, 4)`` float64 node matrices (of nodes ``rows``) are affine: last row
    0 0 0 1."""
    affine = np.all(np.isclose(mm[:, 3], [0, 0, 0, 1]), axis=1)
    if not affine.all():
        raise AnimbakeError(f"nodes[{rows[np.argmin(affine)]}].matrix is not affine "
                            "(last row must be 0 0 0 1)")


def node_tree(order: list[int], n: int) -> None:
    """The depth-first order from the roots reached every one of the ``n`` nodes
    (else some form a cycle with no root above them)."""
    if len(order) != n:
        stuck = sorted(set(range(n)) - set(order))
        raise AnimbakeError(f"nodes {stuck[:5]} form a cycle (no root above them)")


def scene_roots(scenes: list[dict], rig: Rig) -> None:
    """Every scene lists nodes in range, and roots only (3.5)."""
    for si, sc in enumerate(scenes):
        for k, n in enumerate(S.indices(sc, "nodes", rig.count, f"scenes[{si}]", "nodes")):
            if rig.parents[n] >= 0:
                raise AnimbakeError(f"scenes[{si}].nodes[{k}]: node {n} is not a root "
                                    f"(its parent is node {rig.parents[n]})")


def node_refs(count: int, node_mesh: np.ndarray, node_skin: np.ndarray,
              node_camera: np.ndarray, node_weights: dict, meshes: list[Mesh],
              skins: list[Skin], n_cameras: int) -> None:
    """The cross references of every node, in node order: mesh, skin and camera
    in range; a skin only with a mesh (3.7.3.1); every joint index of its
    mesh's primitives within the skin; its ``weights`` one per morph target.

    Parameters
    ----------
    node_mesh, node_skin, node_camera : (N,) int32, -1 for none
    node_weights : dict node -> list of float, the nodes' own ``weights``
    """
    for n in range(count):
        w = f"nodes[{n}]"
        if node_mesh[n] >= len(meshes):
            raise AnimbakeError(f"{w}.mesh = {node_mesh[n]} is out of range "
                                f"({len(meshes)} meshes)")
        if node_skin[n] >= len(skins):
            raise AnimbakeError(f"{w}.skin = {node_skin[n]} is out of range "
                                f"({len(skins)} skins)")
        if node_camera[n] >= n_cameras:
            raise AnimbakeError(f"{w}.camera = {node_camera[n]} is out of range "
                                f"({n_cameras} cameras)")
        if node_skin[n] >= 0 and node_mesh[n] < 0:
            raise AnimbakeError(f"{w} has a skin but no mesh (3.7.3.1)")
        if node_mesh[n] >= 0 and node_skin[n] >= 0:
            _joint_range(meshes[node_mesh[n]], int(node_mesh[n]), skins, int(node_skin[n]), w)
        if n in node_weights and node_mesh[n] >= 0:
            nw, nt = node_weights[n], len(meshes[node_mesh[n]].weights)
            if len(nw) != nt:
                raise AnimbakeError(f"{w}.weights has {len(nw)} values, its mesh has "
                                    f"{nt} morph targets")


def _joint_range(mesh: Mesh, mi: int, skins: list[Skin], si: int, w: str) -> None:
    """Every JOINTS_n index of the mesh's primitives names a joint of skin ``si``."""
    nj = len(skins[si].joints)
    for pi, prim in enumerate(mesh.primitives):
        if prim.joints is not None and prim.joints.size and prim.joints.max() >= nj:
            raise AnimbakeError(
                f"meshes[{mi}].primitives[{pi}]: joint index "
                f"{int(prim.joints.max())} is out of range for "
                f"skins[{si}] ({nj} joints), used by {w}")
