"""KHR_animation_pointer: resolve a channel's JSON pointer to what it animates.

The extension (glTF 2.0 extension KHR_animation_pointer, "Extension Usage")
targets a channel at ``target.extensions.KHR_animation_pointer.pointer``
with ``target.path`` = ``"pointer"`` and no ``target.node``. The pointer is
an RFC 6901 JSON pointer to a mutable property of the glTF 2.0 Asset Object
Model ("Core Pointers", "Extension Pointers"):

* ``/nodes/{}/translation|rotation|scale|weights`` are node channels, read
  into :class:`~animbake.model.Channel` exactly as plain channels are;
* ``/meshes/{}/weights`` animates the mesh's default weights, so every node
  that instantiates the mesh *without* its own
  ``weights`` (glTF 2.0 3.7.2.2: node weights override mesh weights) gets
  one channel, all sharing the sampler's arrays;
* material factors, ``KHR_texture_transform`` on the material's textures,
  camera projections and ``KHR_lights_punctual`` lights become
  :class:`~animbake.model.PropertyTrack` objects of the clip;
* single morph weights (``/nodes/{}/weights/{}``, ``/meshes/{}/weights/{}``) of
  one array are merged into one weights channel (:func:`merge_elements`);
* every other valid pointer (``KHR_materials_ior``, ``extras``, ...) is
  *unsupported*: skipped, and
  counted per pointer pattern (indices replaced by ``{}``).

A pointer that does not resolve to a property of the asset (an index out of
range, an object the file does not define) is skipped with a warning: the
extension ("Operation") requires pointers to defined properties.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from ..model import PATHS, Channel, PropertyTrack
from ..text import printable, shorten
from .accessors import sampler_input

EXTENSION = "KHR_animation_pointer"

#: Node paths the pointer can name, as plain channel paths (Object Model "Core Pointers").
NODE_PATHS = PATHS

#: Texture infos of a material that ``KHR_texture_transform`` can animate
#: (Object Model "KHR_texture_transform").
TEXTURES = ("pbrMetallicRoughness/baseColorTexture",
            "pbrMetallicRoughness/metallicRoughnessTexture",
            "normalTexture", "occlusionTexture", "emissiveTexture")

#: Material properties animbake evaluates -> component count (Object Model
#: "Core Pointers", "KHR_materials_emissive_strength", "KHR_texture_transform").
MATERIAL_PROPS = {
    "pbrMetallicRoughness/baseColorFactor": 4,
    "pbrMetallicRoughness/metallicFactor": 1,
    "pbrMetallicRoughness/roughnessFactor": 1,
    "emissiveFactor": 3,
    "alphaCutoff": 1,
    "normalTexture/scale": 1,
    "occlusionTexture/strength": 1,
    "extensions/KHR_materials_emissive_strength/emissiveStrength": 1,
    **{f"{t}/extensions/KHR_texture_transform/{p}": c
       for t in TEXTURES for p, c in (("offset", 2), ("rotation", 1), ("scale", 2))},
}

#: Camera properties -> component count (Object Model "Core Pointers").
CAMERA_PROPS = {f"{kind}/{p}": 1 for kind, props in (
    ("perspective", ("yfov", "znear", "zfar", "aspectRatio")),
    ("orthographic", ("xmag", "ymag", "znear", "zfar"))) for p in props}

#: KHR_lights_punctual properties -> component count (Object Model "KHR_lights_punctual").
LIGHT_PROPS = {"color": 3, "intensity": 1, "range": 1,
               "spot/innerConeAngle": 1, "spot/outerConeAngle": 1}

#: Schema defaults of the properties above, for pointers to a property the
#: file leaves out (the extension, "Operation": defined when its enclosing
#: object is present and it has a default). None: no default (must be present).
DEFAULTS = {
    "pbrMetallicRoughness/baseColorFactor": (1.0, 1.0, 1.0, 1.0),
    "pbrMetallicRoughness/metallicFactor": (1.0,),
    "pbrMetallicRoughness/roughnessFactor": (1.0,),
    "emissiveFactor": (0.0, 0.0, 0.0),
    "alphaCutoff": (0.5,),
    "normalTexture/scale": (1.0,),
    "occlusionTexture/strength": (1.0,),
    "extensions/KHR_materials_emissive_strength/emissiveStrength": (1.0,),
    "offset": (0.0, 0.0), "rotation": (0.0,), "scale": (1.0, 1.0),
    "color": (1.0, 1.0, 1.0), "intensity": (1.0,), "range": None,
    "spot/innerConeAngle": (0.0,), "spot/outerConeAngle": (np.pi / 4,),
    "perspective/yfov": None, "perspective/znear": None, "perspective/zfar": None,
    "perspective/aspectRatio": None, "orthographic/xmag": None, "orthographic/ymag": None,
    "orthographic/znear": None, "orthographic/zfar": None,
}

_INDEX = re.compile(r"/\d+(?=/|$)")
_OUTPUT_TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}


def pattern(pointer: str) -> str:
    """The pointer with its array indices as ``{}`` (the Object Model's templates).

    >>> pattern("/materials/3/pbrMetallicRoughness/baseColorFactor")
    '/materials/{}/pbrMetallicRoughness/baseColorFactor'
    """
    return _INDEX.sub("/{}", pointer)


def unescape(token: str) -> str:
    """One RFC 6901 reference token: ``~1`` is ``/``, ``~0`` is ``~`` (RFC 6901 section 4)."""
    return token.replace("~1", "/").replace("~0", "~")


def pointer_of(target: dict, where: str) -> tuple[str | None, str | None]:
    """(pointer, None) of a channel target whose path is ``"pointer"``, or
    (None, why) when it has none: such a channel is skipped, as the base
    specification skips channels without a node (3.11)."""
    ext = (target.get("extensions") or {}).get(EXTENSION) \
        if isinstance(target.get("extensions"), dict) else None
    if not isinstance(ext, dict):
        return None, f"path 'pointer' without the {EXTENSION} extension object"
    p = ext.get("pointer")
    if not isinstance(p, str) or not p.startswith("/"):
        return None, (f"extensions.{EXTENSION}.pointer {p!r} is not a JSON pointer "
                      "(RFC 6901: a string that starts with '/')")
    return p, None


@dataclass
class Resolved:
    """What one pointer animates.

    Exactly one of ``nodes``, ``element``, ``track`` (kind, index, prop,
    comps), ``unsupported`` or ``invalid`` is set.
    """

    nodes: list | None = None        # [(node, path)], weights: node list of the mesh
    element: tuple | None = None     # (array pointer, nodes, k): one morph weight
    track: tuple | None = None       # (kind, index, prop, comps)
    unsupported: str | None = None   # pattern
    invalid: str | None = None       # why it does not resolve


def _get(obj, tokens: list[str]):
    """Follow ``tokens`` through JSON objects; None where a key is missing."""
    for t in tokens:
        if not isinstance(obj, dict) or t not in obj:
            return None
        obj = obj[t]
    return obj


def resolve(doc: dict, pointer: str, node_mesh: np.ndarray, node_weights: dict) -> Resolved:
    """Resolve ``pointer`` against the document.

    Parameters
    ----------
    node_mesh : (N,) int32, -1 where the node has no mesh
    node_weights : dict node -> node ``weights`` (nodes that override their mesh's)
    """
    tokens = [unescape(t) for t in pointer[1:].split("/")]
    head = tokens[0]
    if head in ("nodes", "meshes", "materials", "cameras") and len(tokens) >= 2:
        arr = doc.get(head) if isinstance(doc.get(head), list) else []
        if not (tokens[1].isascii() and tokens[1].isdigit()):
            return Resolved(invalid=f"'{tokens[1]}' is not an index of {head}")
        i = int(tokens[1])
        if i >= len(arr) or not isinstance(arr[i], dict):
            return Resolved(invalid=f"{head}[{i}] does not exist ({len(arr)} {head})")
        rest = tokens[2:]
        prop = "/".join(rest)
        obj = arr[i]
        if head == "nodes" and len(rest) == 1 and rest[0] in NODE_PATHS:
            if rest[0] == "weights" and node_mesh[i] < 0:
                return Resolved(invalid=f"node {i} has no mesh, so no morph weights")
            return Resolved(nodes=[(i, rest[0])])
        if head == "meshes" and rest[:1] == ["weights"]:
            users = [int(n) for n in np.flatnonzero(np.asarray(node_mesh) == i)
                     if int(n) not in node_weights]
            if rest == ["weights"]:
                return Resolved(nodes=[(n, "weights") for n in users])
        if head in ("nodes", "meshes") and len(rest) == 2 and rest[0] == "weights" \
                and rest[1].isascii() and rest[1].isdigit():
            # Object Model: /nodes/{}/weights/{} and /meshes/{}/weights/{} are floats
            if head == "nodes" and node_mesh[i] < 0:
                return Resolved(invalid=f"node {i} has no mesh, so no morph weights")
            return Resolved(element=(f"/{head}/{i}/weights", [i] if head == "nodes" else users,
                                     int(rest[1])))
        if head == "materials" and prop in MATERIAL_PROPS:
            return _defined(obj, rest, prop, "material", i, MATERIAL_PROPS[prop])
        if head == "cameras" and prop in CAMERA_PROPS:
            if obj.get("type") != rest[0]:
                return Resolved(invalid=f"cameras[{i}] is not {rest[0]}")
            return _defined(obj, rest, prop, "camera", i, 1)
        return Resolved(unsupported=pattern(pointer))
    if tokens[:3] == ["extensions", "KHR_lights_punctual", "lights"] and len(tokens) >= 5:
        lights = _get(doc, ["extensions", "KHR_lights_punctual", "lights"])
        lights = lights if isinstance(lights, list) else []
        if not (tokens[3].isascii() and tokens[3].isdigit()):
            return Resolved(invalid=f"'{tokens[3]}' is not an index of the lights")
        i = int(tokens[3])
        prop = "/".join(tokens[4:])
        if prop not in LIGHT_PROPS:
            return Resolved(unsupported=pattern(pointer))
        if i >= len(lights) or not isinstance(lights[i], dict):
            return Resolved(invalid=f"KHR_lights_punctual light {i} does not exist "
                                    f"({len(lights)} lights)")
        if prop.startswith("spot/") and lights[i].get("type") != "spot":
            return Resolved(invalid=f"KHR_lights_punctual light {i} is not a spot light")
        return _defined(lights[i], tokens[4:], prop, "light", i, LIGHT_PROPS[prop])
    return Resolved(unsupported=pattern(pointer))


def _defined(obj: dict, rest: list[str], prop: str, kind: str, index: int,
             comps: int) -> Resolved:
    """The track when the property is defined: present, or defaulted inside a present object."""
    if _get(obj, rest) is not None:
        return Resolved(track=(kind, index, prop, comps))
    leaf = rest[-1] if "KHR_texture_transform" in rest else prop
    # 3.9.2: an undefined pbrMetallicRoughness has all its defaults
    enclosing = {} if kind == "material" and rest[:-1] == ["pbrMetallicRoughness"] \
        else _get(obj, rest[:-1])
    if DEFAULTS.get(leaf) is not None and isinstance(enclosing, dict):
        return Resolved(track=(kind, index, prop, comps))
    return Resolved(invalid=f"the file does not define {'/'.join(rest)} "
                            f"of {kind} {index} (and it has no default there)")


def decode_track(acc, smp: dict, where: str, comps: int) -> tuple[str, np.ndarray, np.ndarray]:
    """Decode a sampler for a ``float``/``floatN`` property (extension, "Output Accessor
    Component Types"): float as is, normalized integers by the 3.11 equations, other
    integers as equal floats.

    Returns
    -------
    (interpolation, times (K,) float64, values (K, C) or (K, 3, C) float64)
    """
    interp, oi, times = sampler_input(acc, smp, where)
    ho = acc.info(oi, f"{where}.output")
    want = _OUTPUT_TYPES[comps]
    if ho["type"] != want:
        raise AnimbakeError(f"{where}.output: accessor {oi} is {ho['type']}, the pointed "
                            f"property needs {want} ({EXTENSION})")
    per = 3 if interp == "CUBICSPLINE" else 1
    k = times.size
    if ho["count"] != k * per:
        raise AnimbakeError(f"{where}: output accessor {oi} has {ho['count']} elements, "
                            f"input has {k} keys" + (" x 3 (CUBICSPLINE)" if per == 3 else ""))
    vals = acc.floats(oi, f"{where}.output").astype(np.float64)
    if not np.isfinite(vals).all():
        raise AnimbakeError(f"{where}.output: accessor {oi} has NaN or infinite values")
    vals = vals.reshape(k, per, comps) if per == 3 else vals.reshape(k, comps)
    return interp, times, vals


def property_track(pointer: str, track: tuple, decoded: tuple, sampler: int,
                   channel: int) -> PropertyTrack:
    kind, index, prop, _ = track
    interp, times, values = decoded
    return PropertyTrack(pointer=pointer, kind=kind, index=index, prop=prop,
                         interpolation=interp, times=times, values=values,
                         sampler=sampler, channel=channel)


def merge_elements(clip, elements: dict, base, skip) -> None:
    """Single morph weight pointers (``/nodes/{}/weights/{}``, ``/meshes/{}/weights/{}``)
    of one animation, as one weights channel per node.

    The weights an animation does not point at keep their default (the node's
    ``weights``, else the mesh's: ``base(array_pointer, node)``), so when every
    element pointer of one array shares its key times and interpolation the
    whole-array channel is exact: the same values at every time, to the bit.
    Element pointers of one array with different keys are skipped
    (``skip(message)``) and counted as unsupported.

    Parameters
    ----------
    elements : dict (array pointer, nodes tuple) -> list of
        (k, pointer, (interpolation, times, values (K, 1) or (K, 3, 1)), sampler)
    """
    for (whole, users), items in elements.items():
        interps = {it[2][0] for it in items}
        times = {it[2][1].tobytes() for it in items}
        defaults0 = base(whole, users[0]) if users else np.zeros(0)
        bad = [k for k, *_ in items if k >= len(defaults0)]
        if not users or bad or len(interps) > 1 or len(times) > 1:
            why = ("no node without its own weights uses the mesh" if not users else
                   f"weight {bad[0]} is past the {len(defaults0)} morph targets" if bad else
                   "its element pointers have different key times or interpolations")
            for _, ptr, _, _ in items:
                skip(f"pointer {printable(shorten(ptr))}: {why}; channel skipped",
                     pattern(whole) + "/{}" if users and not bad else None)
            continue
        interp, t, _ = items[0][2]
        for n in users:
            b = base(whole, n)
            if interp == "CUBICSPLINE":
                vals = np.zeros((t.size, 3, len(b)))
                vals[:, 1] = b
            else:
                vals = np.tile(b, (t.size, 1))
            for k, _, dec, _ in items:  # a later pointer to the same weight wins
                vals[..., k] = dec[2][..., 0]
            clip.channels.append(Channel(node=n, path="weights", interpolation=interp, times=t,
                                         values=vals, sampler=items[0][3], pointer=whole))
        clip.consumed.extend(ptr for _, ptr, _, _ in items)


def settle_mesh_weights(clip) -> None:
    """Drop the ``/meshes/{}/weights`` channels of nodes whose own weights the clip
    animates (a node's weights override its mesh's, glTF 2.0 3.7.2.2)."""
    own = {ch.node for ch in clip.channels
           if ch.path == "weights" and not (ch.pointer or "").startswith("/meshes/")}
    if own:
        clip.channels = [ch for ch in clip.channels if ch.node not in own or ch.path != "weights"
                         or not (ch.pointer or "").startswith("/meshes/")]


def unsupported_counts(clips) -> dict:
    """pattern -> (channels, animation indices) over ``clips``, in first-seen order."""
    out: dict[str, tuple[int, list]] = {}
    for c in clips:
        for pat, n in c.unsupported.items():
            k, anims = out.get(pat, (0, []))
            out[pat] = (k + n, anims + [c.index])
    return out


def unsupported_warnings(counts: dict) -> list[str]:
    """One warning per unsupported pointer pattern, with its channel count.

    ``counts`` maps pattern -> (channels, sorted animation indices).
    """
    out = []
    items = list(counts.items())
    most = defaults.POINTER_WARN_PATTERNS
    if len(items) > most:  # a file cannot flood the terminal with distinct patterns
        rest = items[most - 1:]
        out.append(f"{EXTENSION}: {sum(n for _, (n, _) in rest)} more channel(s) animate "
                   f"{len(rest)} other pointer patterns animbake does not evaluate; skipped "
                   "(animbake info lists them)")
        items = items[:most - 1]
    for pat, (n, anims) in items:
        which = ", ".join(str(a) for a in sorted(set(anims)))
        pat = printable(shorten(pat))  # text from the file
        out.append(f"{EXTENSION}: {n} channel(s) animate {pat}, which animbake does not "
                   f"evaluate; skipped (animation(s) {which}; bake -o keeps them as they are)")
    return out


# -- writing (bake -o): pointer channels stay pointers -------------------------

def source_pointers(clip) -> tuple[dict, set]:
    """What ``clip`` read from pointers.

    Returns
    -------
    (by_target, evaluated) : ``(node, path) -> pointer`` of its node and weight
    channels, and every pointer string it evaluates (channels and property
    tracks); ``bake -o`` rewrites those and carries every other channel as is.
    """
    by_target = {(int(ch.node), ch.path): ch.pointer for ch in clip.channels if ch.pointer}
    evaluated = set(by_target.values()) | {t.pointer for t in clip.properties} | \
        set(clip.consumed)
    return by_target, evaluated


def target(pointer: str) -> dict:
    """A channel ``target`` object for ``pointer`` (the extension, "Extension Usage")."""
    return {"path": "pointer", "extensions": {EXTENSION: {"pointer": pointer}}}


def channel_targets(channels, by_target: dict, quantized) -> list[dict | None]:
    """The glTF ``target`` of each output channel; None where nothing is written.

    A channel read from a pointer is written as that pointer. The channels a
    ``/meshes/{}/weights`` pointer was expanded to are written as the one mesh
    pointer when they are still equal (same interpolation, key times, values
    and quantisation), else each as ``/nodes/{}/weights`` (the same animation:
    the node's weights override the mesh's).
    """
    groups: dict[str, list[int]] = {}
    for i, ch in enumerate(channels):
        p = by_target.get((int(ch.node), ch.path))
        if p is not None and p.startswith("/meshes/") and ch.path == "weights":
            groups.setdefault(p, []).append(i)

    def sig(i):
        ch = channels[i]
        return (ch.interpolation, np.asarray(ch.times).tobytes(),
                np.asarray(ch.values).tobytes(), quantized[i])

    out: list[dict | None] = []
    for i, ch in enumerate(channels):
        p = by_target.get((int(ch.node), ch.path))
        if p is None:
            out.append({"node": int(ch.node), "path": ch.path})
        elif p in groups and len({sig(j) for j in groups[p]}) > 1:
            out.append(target(f"/nodes/{int(ch.node)}/weights"))
        elif p in groups and groups[p][0] != i:
            out.append(None)
        else:
            out.append(target(p))
    return out


def carried(channel: dict, evaluated: set) -> bool:
    """Whether ``bake -o`` copies a source channel as it is (not evaluated by animbake)."""
    tgt = channel.get("target", {}) if isinstance(channel, dict) else {}
    if tgt.get("path") in NODE_PATHS and "node" in tgt:
        return False
    if tgt.get("path") == "pointer":
        p = ((tgt.get("extensions") or {}).get(EXTENSION) or {}).get("pointer")
        return p not in evaluated
    return True


def track_arrays(track: PropertyTrack) -> tuple[np.ndarray, np.ndarray, str]:
    """(key times (K,) float32, output (K or 3K, C) float32, accessor type) of a track."""
    v = np.asarray(track.values, np.float32)
    c = track.comps
    return (np.asarray(track.times, np.float32), v.reshape(-1, c), _OUTPUT_TYPES[c])


def plain_path(target: dict) -> str:
    """The channel path a target animates: its ``path``, or for a node or mesh
    weights pointer the node path it names (``/nodes/3/rotation`` -> "rotation",
    ``/meshes/0/weights`` -> "weights"), so that encoders treat both alike."""
    path = target.get("path", "") if isinstance(target, dict) else ""
    if path != "pointer":
        return path
    ext = (target.get("extensions") or {}).get(EXTENSION) \
        if isinstance(target.get("extensions"), dict) else None
    p = ext.get("pointer") if isinstance(ext, dict) else None
    if not isinstance(p, str):
        return path
    t = p.split("/")
    if len(t) == 4 and t[1] == "nodes" and t[3] in NODE_PATHS:
        return t[3]
    if len(t) == 4 and t[1] == "meshes" and t[3] == "weights":
        return "weights"
    return path
