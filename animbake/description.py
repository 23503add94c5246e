"""``animbake info``: a stable description of a model, as plain data.

The JSON document (``describe(model)``) has these top-level keys, always
present: ``file``, ``asset``, ``extensions``, ``scene``, ``scenes``,
``nodes``, ``meshes``, ``skins``, ``animations``, ``overrides``,
``warnings``. New keys may be added; existing ones keep their meaning.
"""

from __future__ import annotations

import numpy as np

from .diagnostics import Diagnostics
from .anim.select import merge_clips
from .model import Model
from .skin.weights import normalize_weights
from .text import printable

INTERP_ORDER = ("STEP", "LINEAR", "CUBICSPLINE")
PATH_ORDER = ("translation", "rotation", "scale", "weights")


def describe(model: Model) -> dict:
    """Describe ``model``; every value is JSON-serialisable."""
    doc = model.gltf
    asset = doc.get("asset", {})
    nodes, meshes, skins = _nodes(model), _meshes(model), _skins(model)
    anims = [_animation(doc, c) for c in model.clips]
    playable = [c for c in model.clips if not c.broken]
    overrides = merge_clips(playable)[1] if len(playable) > 1 else []
    return {
        "file": model.path,
        "asset": {k: asset.get(k) for k in ("version", "generator", "copyright")
                  if k in asset},
        "extensions": {"used": list(model.extensions_used),
                       "required": list(model.extensions_required)},
        "scene": model.scene,
        "scenes": [{"index": i, "name": s.get("name", ""), "nodes": list(s.get("nodes", []))}
                   for i, s in enumerate(model.scenes)],
        "nodes": nodes, "meshes": meshes, "skins": skins, "animations": anims,
        "overrides": overrides,
        # once per kind, with a count (the same list every --json output carries)
        "warnings": _grouped(model.warnings),
    }


def _nodes(model: Model) -> list[dict]:
    """The ``nodes`` rows: parent, children, mesh, skin, camera, matrix."""
    rig = model.rig
    children: dict[int, list[int]] = {i: [] for i in range(rig.count)}
    for i, p in enumerate(rig.parents):
        if p >= 0:
            children[int(p)].append(i)
    nodes = []
    for i in range(rig.count):
        nodes.append({
            "index": i, "name": rig.names[i],
            "parent": int(rig.parents[i]) if rig.parents[i] >= 0 else None,
            "children": children[i],
            "mesh": _opt(model.node_mesh[i]), "skin": _opt(model.node_skin[i]),
            "camera": _opt(model.node_camera[i]),
            "matrix": bool(rig.has_matrix[i]),
        })
    return nodes


def _meshes(model: Model) -> list[dict]:
    """The ``meshes`` rows, each with its primitives' attributes and counts."""
    meshes = []
    for mi, m in enumerate(model.meshes):
        prims = []
        for pi, p in enumerate(m.primitives):
            attrs = ["POSITION"] if p.vertex_count else []
            attrs += ["NORMAL"] if p.normals is not None else []
            attrs += ["TANGENT"] if p.tangents is not None else []
            attrs += [f"TEXCOORD_{k}" for k in range(len(p.texcoords))]
            attrs += ["COLOR_0"] if p.colors is not None else []
            if p.joints is not None:
                for k in range(p.joints.shape[1] // 4):
                    attrs += [f"JOINTS_{k}", f"WEIGHTS_{k}"]
            prims.append({
                "index": pi, "mode": p.mode, "vertices": p.vertex_count,
                "indices": int(p.indices.size) if p.indices is not None else None,
                "attributes": attrs, "morph_targets": p.targets.count,
                "material": p.material,
            })
        meshes.append({"index": mi, "name": m.name, "primitives": prims,
                       "morph_targets": len(m.weights),
                       "weights": [float(x) for x in m.weights]})
    return meshes


def _skins(model: Model) -> list[dict]:
    """The ``skins`` rows: users, influence sets and the weight rule's repairs."""
    skins = []
    for si, s in enumerate(model.skins):
        users = [int(n) for n in np.flatnonzero(model.node_skin == si)]
        max_inf, sets, renorm, zero = 0, 0, 0, 0
        for mi in sorted({int(model.node_mesh[n]) for n in users}):
            for p in model.meshes[mi].primitives:
                if p.joints is None:
                    continue
                sets = max(sets, p.joints.shape[1] // 4)
                max_inf = max(max_inf, int((p.weights > 0).sum(1).max(initial=0)))
                _, rep = normalize_weights(p.joints, p.weights)
                renorm += rep.renormalized
                zero += rep.zero
        skins.append({"index": si, "name": s.name, "joints": len(s.joints),
                      "skeleton": s.skeleton, "used_by_nodes": users,
                      "influence_sets": sets, "max_influences": max_inf,
                      "weights_renormalized": renorm, "weights_all_zero": zero})
    return skins


def _animation(doc: dict, c) -> dict:
    """One ``animations`` row of clip ``c``."""
    interps = {ch.interpolation for ch in c.channels}
    paths = {ch.path for ch in c.channels}
    return {
        "index": c.index, "name": c.name,
        "start": c.start, "end": c.end, "duration": c.end - c.start,
        # the file's channels (a mesh-weights pointer is one, however many nodes
        # it animates); evaluated_channels counts node properties
        "channels": _file_channels(doc, c),
        "evaluated_channels": len(c.channels),
        "interpolations": [x for x in INTERP_ORDER if x in interps],
        "paths": [x for x in PATH_ORDER if x in paths],
        "keys": int(sum(ch.times.size for ch in c.channels)),
        "skipped": list(c.skipped),
        # KHR_animation_pointer: what was evaluated, and the unsupported ones
        "pointers": _pointers(c),
        # why the animation cannot be played (None when it can)
        "broken": c.broken,
    }


def _file_channels(doc: dict, c) -> int:
    an = doc.get("animations", [])
    if c.broken or not 0 <= c.index < len(an) or not isinstance(an[c.index], dict):
        return len(c.channels) + len(c.skipped)
    chans = an[c.index].get("channels", [])
    return len(chans) if isinstance(chans, list) else 0


def _pointers(c) -> dict:
    """KHR_animation_pointer channels of a clip: node/weight pointers (evaluated as
    channels), material/camera/light tracks, and unsupported pointer patterns."""
    return {
        "node_channels": sorted({ch.pointer for ch in c.channels if ch.pointer}),
        "property_tracks": [{"pointer": t.pointer, "interpolation": t.interpolation,
                             "keys": int(t.times.size)} for t in c.properties],
        "unsupported": [{"pattern": k, "channels": n} for k, n in c.unsupported.items()],
    }


def _pointer_lines(p: dict) -> list[str]:
    P = printable
    out = []
    if p["node_channels"]:
        out.append(f"       pointers (nodes, weights): {len(p['node_channels'])}")
    for t in p["property_tracks"]:
        out.append(f"       pointer track: {P(t['pointer'])} ({t['interpolation']}, "
                   f"{t['keys']} keys)")
    for u in p["unsupported"]:
        out.append(f"       unsupported pointer: {P(u['pattern'])} ({u['channels']} "
                   "channel(s), skipped)")
    return out


def _grouped(messages) -> list[dict]:
    d = Diagnostics()
    d.extend(messages)
    return d.as_list()


def _opt(v) -> int | None:
    return int(v) if v >= 0 else None


#: columns of a node row besides the name: "  #", "  ", " parent", "  mesh",
#: "  skin", "  " and room for the first children
_NODE_FIXED = 28 + 10
#: the name column is never cut below this width
_MIN_NAME = 24


def _name_width(names, width: int | None, fixed: int) -> int:
    """Width of a table's name column: the longest name (at least 4, for the
    header), within ``width - fixed`` when a terminal width is given."""
    w = max([4] + [len(_name(n)) for n in names])
    if width:
        w = min(w, max(_MIN_NAME, width - fixed))
    return w


def format_text(d: dict, width: int | None = None) -> str:
    """A readable multi-section table of :func:`describe`'s output.

    Name columns are as wide as the longest name; with ``width`` (the
    terminal's columns) a name that would not fit is cut in the middle
    (``mixamorig:L...ndMiddle1``), keeping its end, where rigs tell similar
    joints apart. Without ``width`` (output to a pipe or file) no name is cut.

    Every string that comes from the file (names, generator, extension
    names, messages quoting them) goes through :func:`animbake.text.printable`:
    a name cannot put raw control characters on the terminal or forge a line.
    """
    P = printable
    out = []
    nw = _name_width([n["name"] for n in d["nodes"]], width, _NODE_FIXED)
    sw = _name_width([s["name"] for s in d["scenes"]], width, _NODE_FIXED)
    kw = _name_width([s["name"] for s in d["skins"]], width, _NODE_FIXED + 40)
    aw = _name_width([c["name"] for c in d["animations"]], width, _NODE_FIXED + 10)
    a = d["asset"]
    out.append(f"{P(d['file'])}  (glTF {P(a.get('version', '?'))}"
               + (f", {P(a['generator'])}" if a.get("generator") else "") + ")")
    ext = d["extensions"]
    if ext["used"] or ext["required"]:
        out.append(f"extensions: used {P(', '.join(ext['used'])) or '-'}; "
                   f"required {P(', '.join(ext['required'])) or '-'}")
    out.append("")
    out.append(f"scenes ({len(d['scenes'])}, default {d['scene']})")
    for s in d["scenes"]:
        out.append(f"  {s['index']:>3}  {_name(s['name'], sw):<{sw}} roots {s['nodes']}")
    out.append("")
    out.append(f"nodes ({len(d['nodes'])})")
    out.append(f"  {'#':>3}  {'name':<{nw}} {'parent':>6}  {'mesh':>4}  {'skin':>4}  children")
    for n in d["nodes"]:
        out.append(f"  {n['index']:>3}  {_name(n['name'], nw):<{nw}} {_s(n['parent']):>6}  "
                   f"{_s(n['mesh']):>4}  {_s(n['skin']):>4}  "
                   f"{','.join(map(str, n['children'])) or '-'}")
    out.append("")
    out.append(f"meshes ({len(d['meshes'])})")
    for m in d["meshes"]:
        out.append(f"  {m['index']:>3}  {_name(m['name'])}  morph targets {m['morph_targets']}")
        for p in m["primitives"]:
            out.append(f"       prim {p['index']}: {p['vertices']} vertices, "
                       f"{_s(p['indices'])} indices, mode {p['mode']}, "
                       f"{' '.join(p['attributes'])}")
    out.append("")
    out.append(f"skins ({len(d['skins'])})")
    for s in d["skins"]:
        out.append(f"  {s['index']:>3}  {_name(s['name'], kw):<{kw}} {s['joints']} joints, "
                   f"max {s['max_influences']} influences/vertex "
                   f"({s['influence_sets']} set(s)); weights renormalised "
                   f"{s['weights_renormalized']}, all-zero {s['weights_all_zero']}")
    out.append("")
    out.append(f"animations ({len(d['animations'])})")
    out.append(f"  {'#':>3}  {'name':<{aw}} {'duration':>9}  {'channels':>8}  "
               "interpolation / paths")
    for c in d["animations"]:
        if c.get("broken"):
            out.append(f"  {c['index']:>3}  {_name(c['name'], aw):<{aw}} BROKEN: {P(c['broken'])}")
            continue
        out.append(f"  {c['index']:>3}  {_name(c['name'], aw):<{aw}} {c['duration']:>8.3f}s  "
                   f"{c['channels']:>8}  {','.join(c['interpolations']) or '-'} / "
                   f"{','.join(c['paths']) or '-'}")
        out.extend(_pointer_lines(c["pointers"]))
        for s in c["skipped"]:
            out.append(f"       skipped: {P(s)}")
    if d["overrides"]:
        out.append("")
        out.append("with --animation all, later animations win:")
        for o in d["overrides"][:20]:
            out.append(f"  {P(o)}")
        if len(d["overrides"]) > 20:
            out.append(f"  ... {len(d['overrides']) - 20} more")
    if d["warnings"]:
        out.append("")
        out.append("warnings:")
        out.extend(f"  {P(w['message'])}" + (f" ({w['count']} times)" if w["count"] > 1 else "")
                   for w in d["warnings"])
    return "\n".join(out)


def _name(name, width: int | None = None) -> str:
    """A name from the file, escaped for the terminal, '-' when empty; longer than
    ``width``: cut in the middle (its start and its end kept, ``...`` between)."""
    if not name:
        return "-"
    text = printable(name)
    if width and len(text) > width:
        keep = max(width - 3, 2)
        head = keep // 3
        return text[:head] + "..." + text[len(text) - (keep - head):]
    return text


def _s(v) -> str:
    return "-" if v is None else str(v)
