"""``animbake retarget``: one rig's animations on another rig of the same structure.

Input -> output example::

    Fox.glb (Walk) -> FoxLongLegs.glb (joints renamed "rig:b_Hip_01", ...,
    front legs rotated 40 deg at bind, legs 1.3x longer)
    -> a clip "Walk" on the target: one LINEAR rotation track per mapped
       joint, one translation track on the hips scaled by the hip-height
       ratio; every mapped bone points where the source bone points

Method (the README's "Retarget, attach, IK, DQS" section):

1. Rest poses are the bind poses (inverse of the inverse bind matrices),
   else the nodes' TRS (:func:`.rest.bind_world`).
2. For each mapped pair (s, t) a constant correction ``C`` takes the target
   bone's rest direction onto the source bone's (the smallest rotation for
   one child; the best-fitting rotation, Kabsch, for several children).
3. On every frame the target joint's world rotation is
   ``Rs(f) * Rs0^T * C * Rt0``: the source's rotation away from its rest,
   applied to the corrected target rest. So the bone points where the source
   bone points and twists as the source twists from its rest.
4. Local rotations follow from the parents' world rotations, top down;
   translations stay the target's own (bone lengths never change), except
   the root-motion joints (the topmost mapped joints with a translation
   track), whose world position is ``pt0 + k * (ps(f) - ps0)``, k the ratio
   of the rigs' hip heights (``--scale-root auto``), 1 (``none``) or F.
5. With ``auto`` the hips then move vertically so that the lowest foot keeps
   its ground contact: it is as far above its bind height as the source's
   lowest foot is above its own, times k (:class:`Ground`); rigs whose legs
   have other proportions bend them to other heights. Hips without root
   motion get a translation track only when that offset is not zero.
6. The new animations are appended after the target's own (``--replace``
   drops those; the default when the target has none that plays anything);
   the report gives each one's index and the ``-a`` value that plays it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..anim.pose import Pose
from ..anim.select import select_clips
from ..baking.gltf_bake import parse_tolerance
from ..baking.reduce import ReduceOptions, reduce_clip
from ..baking.resample import clip_grid
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation
from ..ik.geometry import kabsch, orthonormalize, rotation_between, unit
from ..model import Channel, Clip, Model
from ..quaternion import hemisphere_continuous, matrix_to_quat
from ..skeleton.transforms import compose_trs
from ..values import keyword_or_positive
from ..io.merge import animation_names, with_new_animations
from .footlock import FootLock, find_feet
from .match import JointMap, match_joints
from .rest import ancestors, bind_world, descendants, offset_to, rest_world


@dataclass
class RetargetOptions:
    """Options of :func:`retarget` (the CLI reuses these defaults)."""

    #: Source animations: INDEX, NAME or all.
    animation: str = "all"
    #: source joint name -> target joint name, overriding the name match.
    joint_map: dict = field(default_factory=dict)
    #: Drop the target's own animations; None: only when the target has no playable
    #: animation of its own (then the new clips are animation 0 on, what render and
    #: bake play by default).
    replace: bool | None = None
    #: "auto" (hip-height ratio), "none" (1) or a factor.
    scale_root: str = "auto"
    #: Plant the feet through the source's contacts (two-bone IK).
    foot_lock: bool = False
    #: (left, right) foot joint names, or None to find them by name.
    feet: tuple | None = None
    #: Contact thresholds: hip heights per second, and fraction of the hip height.
    contact_speed: float = defaults.FOOT_SPEED
    contact_height: float = defaults.FOOT_HEIGHT
    blend_frames: int = defaults.FOOT_BLEND_FRAMES
    #: Output key rate; None: the source clip's own key rate (else 30).
    fps: float | None = None
    #: Key reduction bound ("0" keeps every frame), as ``bake -o --tolerance``.
    tolerance: str = "0"
    warn: object = None


@dataclass
class RetargetResult:
    #: animation index in the output -> Clip (target node indices)
    clips: dict
    #: the target model whose document holds the output's animation list
    model: Model
    report: dict


def key_rate(clip: Clip) -> float:
    """The clip's own key rate (frames per second), or ``defaults.RETARGET_FPS``."""
    best = max(clip.channels, key=lambda c: c.times.size, default=None)
    if best is None or best.times.size < 2:
        return defaults.RETARGET_FPS
    dt = float(np.median(np.diff(best.times)))
    if not (dt > 0 and math.isfinite(dt)):
        return defaults.RETARGET_FPS
    return round(1.0 / dt, 3)


def parse_scale_root(spec) -> float | None:
    """None for auto, else the factor (``none``: 1)."""
    return keyword_or_positive(spec, "--scale-root", {"auto": None, "none": 1.0})


class Rigs:
    """Everything constant about a source -> target pair (computed once)."""

    def __init__(self, src: Model, dst: Model, jmap: JointMap):
        self.src, self.dst, self.jmap = src, dst, jmap
        self.bs, self.bt = bind_world(src), bind_world(dst)
        self.rs_rest, self.rt_rest = rest_world(src), rest_world(dst)
        self.rs0 = orthonormalize(self.bs[:, :3, :3])
        self.rt0 = orthonormalize(self.bt[:, :3, :3])
        pairs = jmap.pairs
        inv = {t: s for s, t in pairs.items()}
        # nearest mapped ancestor in each rig
        def mapped_parent(parents, node, mapped):
            for a in ancestors(parents, node):
                if a in mapped:
                    return a
            return None
        s_par = {s: mapped_parent(src.rig.parents, s, pairs) for s in pairs}
        t_par = {t: mapped_parent(dst.rig.parents, t, inv) for t in inv}
        self.s_parent = s_par
        self.correction = {}
        self.bones = []  # (source joint, source child, target joint, target child)
        for s, t in pairs.items():
            kids = [c for c, p in s_par.items() if p == s and t_par.get(pairs[c]) == t]
            ds, dt = [], []
            for c in kids:
                a = self.bs[s, :3, :3] @ offset_to(self.rs_rest, s, c)
                b = self.bt[t, :3, :3] @ offset_to(self.rt_rest, t, pairs[c])
                if np.linalg.norm(a) > 0 and np.linalg.norm(b) > 0:
                    ds.append(unit(a))
                    dt.append(unit(b))
                    self.bones.append((s, c, t, pairs[c]))
            c_rot = np.eye(3)
            if len(ds) == 1:
                c_rot = rotation_between(dt[0], ds[0])
            elif len(ds) > 1:
                k = kabsch(np.array(dt), np.array(ds))
                c_rot = k if k is not None else rotation_between(
                    np.mean(dt, 0), np.mean(ds, 0))
            # constant part of Rt(f) = Rs(f) Rs0^T C Rt0
            self.correction[s] = self.rs0[s].T @ c_rot @ self.rt0[t]
        self.depth = {s: len(ancestors(src.rig.parents, s)) for s in pairs}
        self.hips = None

    def find_hips(self, clips) -> int:
        """The source hips: the topmost root-motion joint of the clips, else the
        topmost mapped joint with two or more mapped children (the pelvis)."""
        pairs = self.jmap.pairs
        roots = {s for c in clips for s in _root_motion_joints(self, c)}
        if not roots:
            kids: dict = {}
            for c, p in self.s_parent.items():
                if p is not None:
                    kids[p] = kids.get(p, 0) + 1
            roots = {s for s in pairs if kids.get(s, 0) >= 2} or set(pairs)
        self.hips = min(roots, key=lambda s: (self.depth[s], s))
        return self.hips

    def hip_height(self, model: Model, bind: np.ndarray, node: int) -> float:
        below = [d for d in descendants(model.rig.parents, node)]
        ys = bind[below, 1, 3] if below else bind[:, 1, 3]
        return float(bind[node, 1, 3] - ys.min())


def _root_motion_joints(rigs: Rigs, clip: Clip) -> list[int]:
    """Topmost mapped source joints with a translation track."""
    tr = {ch.node for ch in clip.channels if ch.path == "translation"}
    out = []
    for s in rigs.jmap.pairs:
        if s in tr and not any(a in tr and a in rigs.jmap.pairs
                               for a in ancestors(rigs.src.rig.parents, s)):
            out.append(s)
    return out


class Ground:
    """The joints that touch the ground, for ``--scale-root auto``'s ground contact.

    The ground joints are the mapped target joints below the target hips within
    ``defaults.GROUND_JOINT_HEIGHT`` hip heights of the lowest of them at bind
    (feet and toes), with their source joints. On every frame the hips move
    vertically so that the lowest ground joint of the target is as far above its
    bind height as the source's lowest is above its own, times the root scale:
    ``lowT(f) - lowT0 = k * (lowS(f) - lowS0)``. Rigs of different leg
    proportions bend their legs to different heights; without this the feet sink
    into the ground or float.

    Attributes
    ----------
    source, target : (G,) int64 node indices (pairs)
    low_source, low_target : float, bind heights of the lowest ground joint
    """

    def __init__(self, rigs: "Rigs", hips: int, hip_height: float):
        t_hips = rigs.jmap.pairs[hips]
        inv = {t: s for s, t in rigs.jmap.pairs.items()}
        below = [t for t in descendants(rigs.dst.rig.parents, t_hips) if t in inv]
        self.target = np.zeros(0, np.int64)
        self.source = np.zeros(0, np.int64)
        self.low_source = self.low_target = 0.0
        #: hip offsets up to this (a millionth of the hip height) need no track
        self.tolerance = 1e-6 * max(hip_height, 0.0)
        if not below or not hip_height > 0:
            return
        y = rigs.bt[below, 1, 3]
        keep = y <= y.min() + defaults.GROUND_JOINT_HEIGHT * hip_height
        self.target = np.array([t for t, k in zip(below, keep) if k], np.int64)
        self.source = np.array([inv[int(t)] for t in self.target], np.int64)
        self.low_target = float(rigs.bt[self.target, 1, 3].min())
        self.low_source = float(rigs.bs[self.source, 1, 3].min())

    def correction(self, ws: np.ndarray, wt: np.ndarray, scale: float) -> np.ndarray:
        """(F,) float64 vertical hip offset that keeps the ground contact, from the
        source's (F, Ns, 4, 4) and the uncorrected target's (F, Nt, 4, 4) world matrices."""
        low_s = ws[:, self.source, 1, 3].min(1)
        low_t = wt[:, self.target, 1, 3].min(1)
        return self.low_target + scale * (low_s - self.low_source) - low_t


def retarget_clip(rigs: Rigs, clip: Clip, grid: np.ndarray, scale: float,
                  ground: Ground | None = None) -> tuple[Pose, np.ndarray, list[int], dict]:
    """Retarget one source clip onto the target rig at ``grid`` times.

    ``ground``: keep the ground contact (:class:`Ground`) by moving the hips, when
    they carry root motion.

    Returns
    -------
    pose : Pose of the target (F frames; ``animated`` marks the driven nodes)
    world : (F, N, 4, 4) float64 target world matrices
    roots : target nodes that carry root motion
    ground : dict, the report of the ground correction ({} when none was made)
    """
    src, dst = rigs.src, rigs.dst
    ws = Evaluation.from_clip(src, clip, grid).world
    f = grid.size
    pairs = rigs.jmap.pairs
    inv = {t: s for s, t in pairs.items()}
    roots_s = _root_motion_joints(rigs, clip)
    roots_t = {pairs[s]: s for s in roots_s}
    rig = dst.rig
    n = rig.count
    tr = np.broadcast_to(rig.translation, (f, n, 3)).copy()
    rot = np.broadcast_to(rig.rotation, (f, n, 4)).copy()
    sc = np.broadcast_to(rig.scale, (f, n, 3)).copy()
    animated = np.zeros(n, bool)
    world = np.empty((f, n, 4, 4))
    wrot = np.empty((f, n, 3, 3))  # world rotations (scale removed)
    rest_rot = orthonormalize(rig.matrix[:, :3, :3])
    for node in rig.order:
        p = int(rig.parents[node])
        pw = world[:, p] if p >= 0 else np.broadcast_to(np.eye(4), (f, 4, 4))
        pr = wrot[:, p] if p >= 0 else np.broadcast_to(np.eye(3), (f, 3, 3))
        s = inv.get(node)
        if s is None:
            world[:, node] = pw @ rig.matrix[node]
            wrot[:, node] = pr @ rest_rot[node]
            continue
        animated[node] = True
        rs = orthonormalize(ws[:, s, :3, :3])
        want = rs @ rigs.correction[s]                       # (F, 3, 3) world rotation
        local_r = np.swapaxes(pr, 1, 2) @ want
        rot[:, node] = matrix_to_quat(local_r)
        if node in roots_t:
            ps0 = rigs.bs[s, :3, 3]
            pt0 = rigs.bt[node, :3, 3]
            pos = pt0 + scale * (ws[:, s, :3, 3] - ps0)       # (F, 3) world position
            ip = np.linalg.inv(pw)
            tr[:, node] = np.einsum("fij,fj->fi", ip[:, :3, :3], pos) + ip[:, :3, 3]
        world[:, node] = pw @ compose_trs(tr[:, node], rot[:, node], sc[:, node])
        wrot[:, node] = want
    pose = Pose(grid, tr, rot, sc, animated, {})
    g_rep: dict = {}
    hips_t = rigs.jmap.pairs.get(rigs.hips) if rigs.hips is not None else None
    if ground is not None and ground.target.size and hips_t is not None:
        dy = ground.correction(ws, world, scale)                  # (F,) world y
        # hips without root motion (an in-place clip) get a translation track only
        # when the legs' proportions need one
        if hips_t in roots_t or np.abs(dy).max() > ground.tolerance:
            p = int(rig.parents[hips_t])
            ip = np.linalg.inv(world[:, p]) if p >= 0 else \
                np.broadcast_to(np.eye(4), (f, 4, 4))
            tr[:, hips_t] += ip[:, :3, 1] * dy[:, None]           # world +y in the parent
            animated[hips_t] = True
            roots_t.setdefault(hips_t, rigs.hips)
            world = Evaluation.from_pose(dst, pose).world
            g_rep = {"joints": [dst.rig.names[t] for t in ground.target],
                     "hip_offset_median": float(np.median(dy)),
                     "hip_offset_max": float(np.abs(dy).max())}
    return pose, world, sorted(roots_t), g_rep


def pose_to_clip(pose: Pose, name: str, index: int, roots: list[int],
                 extra_nodes=()) -> Clip:
    """LINEAR channels: rotation of every driven node, translation of the roots."""
    chans = []
    t = pose.times
    for node in np.flatnonzero(pose.animated):
        node = int(node)
        q = hemisphere_continuous(pose.rotation[:, node])
        chans.append(Channel(node, "rotation", "LINEAR", t.copy(), q))
    for node in roots:
        chans.append(Channel(int(node), "translation", "LINEAR", t.copy(),
                             pose.translation[:, node].copy()))
    return Clip(name, index, chans)


def replace_target_animations(dst: Model, replace: bool | None) -> tuple[bool, str]:
    """Whether the output drops the target's own animations, and why (one phrase).

    ``replace`` None (the default) replaces only when the target has no playable
    animation of its own: its animations (if any) have no channel or are broken.
    """
    if replace is not None:
        return bool(replace), "dropped (--replace)" if replace else "kept (--no-replace)"
    doc_anims = len(animation_names(dst))
    playable = [c for c in dst.clips if c.channels and not c.broken]
    if playable:
        return False, f"kept ({len(playable)}; --replace drops them)"
    if doc_anims:
        return True, (f"dropped: its {doc_anims} animation(s) play nothing (no channel, or "
                      "broken)")
    return True, "none: the target has no animation of its own"


def playback_note(out: Model, entries: list[dict]) -> dict:
    """Where the new animations sit in the output and how to play them.

    ``render`` and ``bake --vertices`` play animation 0 unless given ``-a``; when
    the target's own animations were kept, animation 0 is the target's, not a new one.

    Returns
    -------
    dict: ``default`` (index played without ``-a``), ``default_is_new`` (bool),
    ``select`` (the ``-a`` value of each new animation: its name when unique in
    the output, else its index) and ``note`` (one line, or None when animation 0
    is new).
    """
    names = animation_names(out)
    new = {e["index"] for e in entries}
    select = []
    for e in entries:
        n = e["name"]
        unique = bool(n) and names.count(n) == 1 and not n.isdigit() and n != "all"
        select.append(n if unique else str(e["index"]))
    note = None
    if entries and 0 not in new:
        own = names[0] or "unnamed"
        listed = ", ".join(f"{e['index']} ({e['name']!r})" if e["name"] else str(e["index"])
                           for e in entries)
        note = (f"the new animation(s) are {listed}; render and bake play animation 0 "
                f"({own!r}, the target's own) unless given -a {select[0]}, or retarget "
                "with --replace to keep only the new ones")
    return {"default": 0, "default_is_new": 0 in new, "select": select, "note": note}


def _size(mats: np.ndarray) -> float:
    """Diagonal of the bounding box of (M, 4, 4) matrices' positions (1 if zero)."""
    p = mats[:, :3, 3]
    d = float(np.linalg.norm(p.max(0) - p.min(0))) if len(p) else 0.0
    return d if d > 0 else 1.0


def _root_scale(rigs: Rigs, fixed: float | None, warn) -> tuple[float, float, float]:
    """(source hip height, target hip height, root scale k): ``fixed`` when given
    (``--scale-root none|F``), else their ratio (1, with a warning, when a hip
    height is not positive)."""
    hs = rigs.hip_height(rigs.src, rigs.bs, rigs.hips)
    ht = rigs.hip_height(rigs.dst, rigs.bt, rigs.jmap.pairs[rigs.hips])
    if fixed is not None:
        return hs, ht, fixed
    if hs > 0 and ht > 0 and math.isfinite(ht / hs):
        return hs, ht, ht / hs
    warn(f"--scale-root auto: a hip height is not positive (source {hs:g}, target {ht:g}); "
         "root motion is not scaled")
    return hs, ht, 1.0


def retarget(src: Model, dst: Model, opts: RetargetOptions) -> RetargetResult:
    """Retarget the selected animations of ``src`` onto ``dst`` (see module doc)."""
    t0 = time.perf_counter()
    warn = opts.warn or (lambda m, k=None: None)
    if opts.fps is not None and not (math.isfinite(opts.fps) and opts.fps > 0):
        raise UsageError(f"--fps {opts.fps:g}: must be a positive number")
    fixed_scale = parse_scale_root(opts.scale_root)
    clips = select_clips(src, opts.animation)
    if not clips:
        raise AnimbakeError(f"{src.path}: has no animation to retarget")
    jmap = match_joints(src, dst, opts.joint_map)
    if not jmap.pairs:
        raise AnimbakeError(
            f"{src.path} and {dst.path} have no joint in common (names compared without "
            "prefixes, separators and case; give --map SOURCE_TO_TARGET.json)")
    rigs = Rigs(src, dst, jmap)
    rigs.find_hips(clips)
    hs, ht, scale = _root_scale(rigs, fixed_scale, warn)
    feet = find_feet(rigs, opts.feet) if opts.foot_lock else None
    # the hip-height ratio speaks for the rigs' proportions: then the feet keep their
    # ground contact too; a factor the user gave is applied as given
    ground = Ground(rigs, rigs.hips, ht) if fixed_scale is None else None
    # the output document: the target's, with the new animations appended
    # (io/ writes them; animated matrix nodes become TRS there)
    replace, why = replace_target_animations(dst, opts.replace)
    out_model, slots = with_new_animations(dst, [c.name for c in clips], replace,
                                           sorted(jmap.pairs.values()))
    names = set() if replace else set(animation_names(dst))
    tol, _ = parse_tolerance(str(opts.tolerance), dst)
    report = {"source": src.path, "target": dst.path, **jmap.report(src, dst),
              "root_scale": scale, "hip_height": {"source": hs, "target": ht},
              "animations": [], "replaced": replace, "replaced_why": why}
    out_clips = {}
    for clip, idx in zip(clips, slots):
        fps = opts.fps or key_rate(clip)
        span = Clip(clip.name, clip.index, list(clip.channels), span=(clip.start, clip.end))
        grid = clip_grid(span, fps)
        pose, world, roots, g_rep = retarget_clip(rigs, clip, grid, scale, ground)
        left = [ch for ch in clip.channels if ch.node not in jmap.pairs]
        if left:
            warn(f"animation {clip.name!r}: {len(left)} channel(s) on nodes that are no mapped "
                 "joint (morph weights, unmatched joints) are not retargeted")
        entry = {"name": clip.name, "index": idx, "source_index": clip.index, "fps": fps,
                 "frames": int(grid.size), "root_joints": [dst.rig.names[r] for r in roots]}
        if g_rep:
            entry["ground"] = g_rep
        if feet is not None:
            # thresholds are in hip heights; a rig without one uses its size
            unit_len = hs if hs > 0 else _size(rigs.bs[list(jmap.pairs)])
            fl = FootLock(rigs, feet, opts.contact_speed, opts.contact_height,
                          opts.blend_frames, unit_len)
            pose, world, info = fl.apply(clip, grid, pose, world)
            entry["foot_lock"] = info
        if clip.name in names:
            warn(f"animation {clip.name!r}: the target already has an animation of that name; "
                 "both are kept (use --replace to drop the target's own)")
        names.add(clip.name)
        new = pose_to_clip(pose, clip.name, idx, roots)
        keys_before = int(sum(c.times.size for c in new.channels))
        if tol > 0:
            # the retargeted keys are the source of this reduction: its own key times,
            # error measured on the skinned vertices like every bake -o reduction
            red = reduce_clip(out_model, new, ReduceOptions(tolerance=tol, warn=warn))
            new = red.clip
            entry["max_error"] = red.max_error
            entry["p99_error"] = red.p99_error
        entry["keys_before_reduction"] = keys_before
        entry["keys"] = int(sum(c.times.size for c in new.channels))
        entry["tracks"] = len(new.channels)
        out_clips[idx] = new
        report["animations"].append(entry)
    report["tolerance"] = tol
    report["playback"] = playback_note(out_model, report["animations"])
    report["seconds_compute"] = time.perf_counter() - t0
    return RetargetResult(out_clips, out_model, report)
