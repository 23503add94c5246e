"""Attach parts (skinned meshes made for a skeleton) to a body.

Input -> output example::

    Fox.glb + Helmet.glb (a box skinned to its own copy of "b_Head_05")
    -> Fox.glb plus the helmet mesh, its material and textures, and a skin on
       Fox's own b_Head_05 node: it plays every Fox animation

* joints are matched by name as ``retarget`` matches them (prefixes,
  separators and case ignored; ``--map`` overrides);
* each joint's inverse bind matrix is kept when the part's bind pose of that
  joint equals the body's within ``defaults.BIND_MATCH_REL_TOL`` of the body's
  size, and recomputed from the body's bind pose (``inverse(bodyBind)``)
  otherwise, so the part sits at the body's bind pose as it was modelled;
* a weighted part joint the body lacks is an error, unless ``drop_unmapped``
  moves its weights to the nearest mapped ancestor;
* ``to=JOINT``: the part's unskinned meshes become children of that body
  joint, placed where they were modelled relative to its bind pose;
* a part whose skeleton is more than ``defaults.ATTACH_SCALE_WARN`` times
  larger or smaller than the body's at bind (:func:`bind_scale_ratio`) is
  warned about: it was modelled in other units;
* the report lists each part joint once, with the meshes that use it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from ..io.merge import PartMesh, merge_parts
from ..model import Model
from ..retargeting.match import find_nodes, joint_nodes, match_joints
from ..retargeting.rest import ancestors, bind_world, rest_world


@dataclass
class AttachOptions:
    #: part joint name -> body joint name, overriding the name match.
    joint_map: dict = field(default_factory=dict)
    #: Move weights of joints the body lacks to the nearest mapped ancestor.
    drop_unmapped: bool = False
    #: Body joint that unskinned parts are parented to.
    to: str | None = None
    #: Bind poses equal within this fraction of the body's size keep their matrices.
    bind_tolerance: float = defaults.BIND_MATCH_REL_TOL
    warn: object = None


def _body_size(body: Model, bind: np.ndarray) -> float:
    pts = bind[joint_nodes(body), :3, 3]
    d = float(np.linalg.norm(pts.max(0) - pts.min(0))) if len(pts) else 0.0
    return d if d > 0 else 1.0


def _find_joint(body: Model, name: str) -> int:
    found = find_nodes(body.rig.names, name, "--to")
    if not found:
        raise AnimbakeError(f"--to {name!r}: the body has no node of that name")
    return found[0]


def _weighted_joints(part: Model, mesh: int) -> set:
    used = set()
    for p in part.meshes[mesh].primitives:
        if p.joints is not None and p.weights is not None:
            used |= set(np.unique(p.joints[p.weights > 0]).tolist())
    return used


def _add_joint(joints: list[dict], entry: dict, mesh: str) -> None:
    """Add a joint's line to a part's report once: a joint several meshes of the part
    share (with the same outcome) is listed once, with every mesh that uses it."""
    for j in joints:
        if all(j[k] == entry[k] for k in entry):
            if mesh not in j["meshes"]:
                j["meshes"].append(mesh)
            return
    joints.append(dict(entry, meshes=[mesh]))


def bind_scale_ratio(part: Model, bind_p: np.ndarray, body: Model, bind_b: np.ndarray,
                     pairs: dict) -> float | None:
    """How many times the body's size the part's skeleton is at bind, or None.

    The median ratio of bone lengths (a matched node to its nearest matched
    ancestor, the same pair in both rigs) at bind; without such a bone (a part
    whose only match is one joint), the median ratio of the matched joints'
    distances from the origin (both rigs stand on it as exported). World
    positions carry every node's scale (an armature scaled 0.01 included).

    Parameters
    ----------
    bind_p, bind_b : (N, 4, 4) float64 bind poses of part and body
    pairs : dict part node -> body node
    """
    ratios = []
    for j, b in pairs.items():
        a = next((x for x in ancestors(part.rig.parents, j) if x in pairs), None)
        if a is None:
            continue
        lp = float(np.linalg.norm(bind_p[j, :3, 3] - bind_p[a, :3, 3]))
        lb = float(np.linalg.norm(bind_b[b, :3, 3] - bind_b[pairs[a], :3, 3]))
        if lp > 0 and lb > 0:
            ratios.append(lp / lb)
    if not ratios:
        for j, b in pairs.items():
            dp = float(np.linalg.norm(bind_p[j, :3, 3]))
            db = float(np.linalg.norm(bind_b[b, :3, 3]))
            if dp > 0 and db > 0:
                ratios.append(dp / db)
    return float(np.median(ratios)) if ratios else None


def _check_scale(part: Model, body: Model, bind_p: np.ndarray, bind_b: np.ndarray,
                 opts: AttachOptions, body_joints: list[int], warn) -> float | None:
    """:func:`bind_scale_ratio` of a part, warned about beyond
    ``defaults.ATTACH_SCALE_WARN`` either way. Every node of the part that names a
    body joint (its copy of the skeleton above its skin joints too) measures it."""
    whole = match_joints(part, body, opts.joint_map, src_nodes=list(range(part.rig.count)),
                         dst_nodes=body_joints, where=f"--map ({part.path})")
    ratio = bind_scale_ratio(part, bind_p, body, bind_b, whole.pairs)
    lim = defaults.ATTACH_SCALE_WARN
    if ratio is not None and not (1 / lim <= ratio <= lim):
        warn(f"{part.path}: its skeleton is {ratio:.3g}x the body's at bind (bone "
             f"lengths of the matched joints); the part will look {ratio:.3g}x too "
             f"{'large' if ratio > 1 else 'small'} where its bind differs (scale the "
             "part to the body's units first)", "attach-scale")
    return ratio


def _targets(part: Model, body: Model, pj: list[int], used: set, jmap, body_joints,
             opts: AttachOptions, dropped: list) -> list[tuple[int, int, int]]:
    """(skin slot i, part joint j, body joint b) of every joint of a part's skin.

    A joint without a match that no vertex follows binds where its nearest
    mapped ancestor is; a weighted one is an error unless ``drop_unmapped``
    (then its weights move to that ancestor, listed in ``dropped``).
    """
    target = []
    for i, j in enumerate(pj):
        b = jmap.pairs.get(j)
        if b is None:
            anc = next((a for a in ancestors(part.rig.parents, j) if a in jmap.pairs), None)
            if i not in used:
                # no vertex follows it: bind it where its ancestor is
                b = jmap.pairs.get(anc, body_joints[0]) if anc is not None else body_joints[0]
            elif not opts.drop_unmapped:
                raise AnimbakeError(
                    f"{part.path}: joint {part.rig.names[j]!r} has no match in the "
                    f"body (give --map, or --drop-unmapped to move its weights to "
                    "the nearest mapped ancestor)")
            elif anc is None:
                raise AnimbakeError(
                    f"{part.path}: joint {part.rig.names[j]!r} has no match in the "
                    "body and no mapped ancestor to take its weights")
            else:
                b = jmap.pairs[anc]
                d = {"joint": part.rig.names[j], "moved_to": body.rig.names[b]}
                if d not in dropped:  # once per part, however many meshes use it
                    dropped.append(d)
        target.append((i, j, b))
    return target


def _rebind(part: Model, body: Model, inst, jmap, bind_p: np.ndarray, bind_b: np.ndarray,
            size: float, tol: float, body_joints, opts: AttachOptions, prep: dict) -> PartMesh:
    """One skinned mesh of a part rebound to the body's joints (module doc)."""
    skin = part.skins[inst.skin]
    name = part.meshes[inst.mesh].name or part.rig.names[inst.node] or "part"
    target = _targets(part, body, [int(j) for j in skin.joints],
                      _weighted_joints(part, inst.mesh), jmap, body_joints, opts,
                      prep["dropped"])
    slots: list[int] = []
    for _, _, b in target:
        if b not in slots:
            slots.append(b)
    remap = np.array([slots.index(b) for _, _, b in target], np.int64)
    ibm = np.empty((len(slots), 4, 4))
    for si, b in enumerate(slots):
        direct = [(i, j) for i, j, bb in target if bb == b and jmap.pairs.get(j) == b]
        how, diff = "recomputed", None
        ibm[si] = np.linalg.inv(bind_b[b])
        if direct:
            i, j = direct[0]
            bp = np.linalg.inv(skin.inverse_bind[i]) if abs(
                np.linalg.det(skin.inverse_bind[i][:3, :3])) > 1e-300 else bind_p[j]
            d = bp - bind_b[b]
            diff = float(max(np.abs(d[:3, 3]).max(), np.abs(d[:3, :3]).max() * size))
            if diff <= tol:
                how = "kept"
                ibm[si] = skin.inverse_bind[i]
        _add_joint(prep["joints"], {
            "part_joint": part.rig.names[direct[0][1]] if direct else None,
            "body_joint": body.rig.names[b], "inverse_bind": how,
            "bind_difference": diff}, name)
    prep["meshes"].append({"mesh": name, "skinned": True, "joints": len(slots)})
    return PartMesh(inst.mesh, name, skin_joints=slots, inverse_bind=ibm, joint_remap=remap)


def attach(body: Model, parts: list[Model], opts: AttachOptions) -> tuple[Model, dict]:
    """The body with the parts' meshes added, and a report of what was done."""
    warn = opts.warn or (lambda m, k=None: None)
    bind_b = bind_world(body)
    size = _body_size(body, bind_b)
    tol = opts.bind_tolerance * size
    body_joints = joint_nodes(body)
    to_node = _find_joint(body, opts.to) if opts.to is not None else None
    merged = []
    report = {"body": body.path, "parts": []}
    for part in parts:
        prep = {"file": part.path, "meshes": [], "joints": [], "dropped": []}
        pms = []
        skinned = [i for i in part.instances() if i.skin is not None]
        rigid = [i for i in part.instances() if i.skin is None]
        if not skinned and not rigid:
            raise AnimbakeError(f"{part.path}: the default scene draws no mesh")
        if rigid and to_node is None:
            if not skinned:
                raise AnimbakeError(f"{part.path}: has no skinned mesh; give --to JOINT to "
                                    "parent it to a joint")
            warn(f"{part.path}: {len(rigid)} unskinned mesh(es) left out (give --to JOINT "
                 "to attach them)")
            rigid = []
        bind_p = bind_world(part)
        if skinned:
            jmap = match_joints(part, body, opts.joint_map, dst_nodes=body_joints,
                                where=f"--map ({part.path})")
            prep["bind_scale_ratio"] = _check_scale(part, body, bind_p, bind_b, opts,
                                                    body_joints, warn)
            for inst in skinned:
                pms.append(_rebind(part, body, inst, jmap, bind_p, bind_b, size, tol,
                                   body_joints, opts, prep))
        if rigid:
            rw = rest_world(part)
            for inst in rigid:
                local = np.linalg.inv(bind_b[to_node]) @ rw[inst.node]
                name = part.meshes[inst.mesh].name or part.rig.names[inst.node] or "part"
                pms.append(PartMesh(inst.mesh, name, parent=to_node, matrix=local))
                prep["meshes"].append({"mesh": name, "skinned": False,
                                       "parent": body.rig.names[to_node]})
        merged.append((part, pms))
        report["parts"].append(prep)
    return merge_parts(body, merged), report
