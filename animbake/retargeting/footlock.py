"""``retarget --foot-lock``: feet that stay planted through their contacts.

Rule (the README documents it):

* a source foot is in contact on frame f when its world speed (central
  difference) is below ``contact_speed`` hip heights per second and its
  height is within ``contact_height`` hip heights of its lowest over the clip;
  runs shorter than ``defaults.FOOT_MIN_FRAMES`` are dropped;
* through each contact the retargeted foot is held at one world position
  (the mean of its unlocked positions over the contact), solved with
  analytic two-bone IK on the leg (foot's parent = knee, its parent = hip);
  the knee's pole is the pre-IK knee pushed away from the hip-ankle line,
  so the knee never flips; the foot keeps its pre-IK world orientation;
* around each contact the correction (the lock position minus the unlocked
  foot at the contact's first or last frame) fades in and out over
  ``blend_frames`` frames (smoothstep), added to the unlocked foot, so the
  foot keeps its own speed while the correction fades; overlapping fades
  share the pull.
"""

from __future__ import annotations

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from ..evaluate import Evaluation
from ..ik.two_bone import apply_two_bone, two_bone_ik
from ..skeleton.transforms import decompose
from .match import find_nodes, normalize_name


def find_feet(rigs, given=None) -> list[tuple[str, int, int]]:
    """[(side, source foot node, target foot node)] for the left and right feet.

    ``given`` (``--feet L,R``) names target or source joints; otherwise the
    topmost mapped joints whose names hold left/right and foot/ankle.
    """
    pairs = rigs.jmap.pairs
    inv = {t: s for s, t in pairs.items()}
    src, dst = rigs.src, rigs.dst
    out = []
    if given is not None:
        for side, name in zip(("left", "right"), given):
            # names as joints match: exact, else without prefixes, separators, case
            t = next(iter(find_nodes(dst.rig.names, name, "--feet", list(inv))), None)
            s = inv.get(t) if t is not None else next(
                iter(find_nodes(src.rig.names, name, "--feet", list(pairs))), None)
            if s is None:
                raise AnimbakeError(f"--feet: {name!r} is no mapped joint of the source or "
                                    "the target")
            out.append((side, s, pairs[s]))
    else:
        for side in ("left", "right"):
            cand = []
            for s in pairs:
                k = normalize_name(src.rig.names[s])
                if side in k and ("foot" in k or "ankle" in k):
                    depth = 0
                    p = int(src.rig.parents[s])
                    while p >= 0:
                        depth, p = depth + 1, int(src.rig.parents[p])
                    cand.append((depth, s))
            if not cand:
                raise AnimbakeError(f"--foot-lock: no mapped {side} foot or ankle joint found "
                                    "by name; give --feet LEFT,RIGHT")
            s = min(cand)[1]
            out.append((side, s, pairs[s]))
    for side, s, t in out:
        knee = int(dst.rig.parents[t])
        if knee < 0 or int(dst.rig.parents[knee]) < 0:
            raise AnimbakeError(f"--foot-lock: {side} foot {dst.rig.names[t]!r} needs a knee "
                                "and a hip above it for two-bone IK")
    return out


def contacts(pos: np.ndarray, fps: float, hip: float, speed: float, height: float
             ) -> np.ndarray:
    """(F,) bool contact frames of one foot from its (F, 3) world positions."""
    f = len(pos)
    if f < 2:
        return np.zeros(f, bool)
    v = np.gradient(pos, axis=0) * fps
    sp = np.linalg.norm(v, axis=1)
    y = pos[:, 1]
    c = (sp < speed * hip) & (y <= y.min() + height * hip)
    # drop short runs
    out = c.copy()
    for a, b in runs(c):
        if b - a < defaults.FOOT_MIN_FRAMES:
            out[a:b] = False
    return out


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[(start, end)) of the True runs of a (F,) bool array."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def _smooth(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def horizontal_slide(pos: np.ndarray, mask: np.ndarray) -> float:
    """Sum of horizontal (x, z) foot movement between consecutive contact frames."""
    both = mask[1:] & mask[:-1]
    d = np.diff(pos[:, [0, 2]], axis=0)
    return float(np.linalg.norm(d, axis=1)[both].sum())


class FootLock:
    def __init__(self, rigs, feet, speed, height, blend, hip_height):
        self.rigs, self.feet = rigs, feet
        self.speed, self.height, self.blend = float(speed), float(height), int(blend)
        self.hip = float(hip_height)

    def apply(self, clip, grid, pose, world):
        """Plant the feet; returns (pose, world, report)."""

        rigs = self.rigs
        dst = rigs.dst
        f = grid.size
        fps = 1.0 / float(np.median(np.diff(grid))) if f > 1 else 1.0
        ws = Evaluation.from_clip(rigs.src, clip, grid).world
        info = []
        for side, s, t in self.feet:
            mask = contacts(ws[:, s, :3, 3], fps, self.hip, self.speed, self.height)
            knee = int(dst.rig.parents[t])
            hipj = int(dst.rig.parents[knee])
            pfoot = world[:, t, :3, 3].copy()
            slide_before = horizontal_slide(pfoot, mask)
            rr = runs(mask)
            # each contact pulls the foot toward its lock position with a weight
            # that is 1 through the contact and fades over blend_frames around
            # it; overlapping fades share the pull (continuous, nothing pops)
            idx = np.arange(f)
            pull = np.zeros((f, 3))
            weight = np.zeros(f)
            for a, b in rr:
                lock = pfoot[a:b].mean(0)
                dist = np.where(idx < a, a - idx, np.where(idx >= b, idx - (b - 1), 0))
                w = np.where(dist == 0, 1.0, _smooth(1.0 - dist / (self.blend + 1)))
                # before and after a contact the offset is the one at its edge, so
                # the foot keeps its own speed while the correction fades
                off = np.where((idx < a)[:, None], lock - pfoot[a],
                               np.where((idx >= b)[:, None], lock - pfoot[b - 1], lock - pfoot))
                pull += w[:, None] * off
                weight += w
            norm = np.maximum(weight, 1.0)
            target = pfoot + pull / norm[:, None]
            weight = np.minimum(weight, 1.0)
            act = weight > 0
            if act.any():
                root, mid, end = (world[act, j, :3, 3] for j in (hipj, knee, t))
                pole = mid + (mid - 0.5 * (root + end))
                mid_new, end_new = two_bone_ik(root, mid, end, target[act], pole)
                pw = world[act, int(dst.rig.parents[hipj])] if dst.rig.parents[hipj] >= 0 \
                    else np.broadcast_to(np.eye(4), (int(act.sum()), 4, 4))
                new_local = apply_two_bone(world[act], pw, (hipj, knee, t), mid_new, end_new)
                for node, loc in new_local.items():
                    _, r, _ = decompose(loc)
                    if not pose.animated[node]:
                        pose.animated[node] = True
                    pose.rotation[act, node] = r
                world = Evaluation.from_pose(dst, pose).world
            pafter = world[:, t, :3, 3]
            reach = np.linalg.norm(pafter[act] - target[act], axis=1)
            info.append({"foot": dst.rig.names[t], "side": side,
                         "contact_frames": int(mask.sum()), "contacts": len(rr),
                         "slide_before": slide_before,
                         "slide_after": horizontal_slide(pafter, mask),
                         "max_ik_miss": float(reach.max()) if reach.size else 0.0})
        return pose, world, info
