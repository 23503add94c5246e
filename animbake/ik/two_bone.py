"""Analytic two-bone IK (hip -> knee -> ankle) over whole clips.

Input -> output example::

    hip (0, 1, 0), knee (0, 0.5, 0.1), ankle (0, 0, 0), target (0.2, 0.1, 0),
    pole = the pre-IK knee
    -> knee' and ankle' with |knee' - hip| and |ankle' - knee'| unchanged,
       ankle' = target, knee' on the pole's side of the hip-target line

The knee angle follows from the law of cosines; the knee lies in the plane
through hip, target and pole, on the pole's side. A target beyond reach
(or closer than |l1 - l2|) leaves the chain straight toward (or folded at
the nearest reachable distance along the line to) the target.
"""

from __future__ import annotations

import numpy as np

from .geometry import any_perpendicular, norm, rotation_between, unit


def two_bone_ik(root: np.ndarray, mid: np.ndarray, end: np.ndarray, target: np.ndarray,
                pole: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Solve the knee and ankle positions.

    Parameters
    ----------
    root, mid, end : (F, 3) float64
        Joint positions of the chain before IK (hip, knee, ankle).
    target : (F, 3) float64
        Where the end joint should be.
    pole : (F, 3) float64
        A point on the side the knee must bend toward.

    Returns
    -------
    mid_new, end_new : (F, 3) float64. Bone lengths are those of the input
    chain (to float rounding).
    """
    root, mid, end, target, pole = (np.asarray(a, np.float64) for a in
                                    (root, mid, end, target, pole))
    l1 = norm(mid - root)
    l2 = norm(end - mid)
    to = target - root
    d_raw = norm(to)
    u = unit(to, None)
    # zero distance: keep the current direction of the chain
    cur = unit(end - root)
    u = np.where((d_raw > 1e-12)[:, None], u, cur)
    lo = np.abs(l1 - l2)
    d = np.clip(d_raw, lo, l1 + l2)
    p = pole - root
    v = p - np.einsum("ij,ij->i", p, u)[:, None] * u
    vn = norm(v)
    # pole on the line: use the current knee's side, else any perpendicular
    k = mid - root
    vk = k - np.einsum("ij,ij->i", k, u)[:, None] * u
    v = np.where((vn > 1e-9 * np.maximum(l1, 1e-300))[:, None], v,
                 np.where((norm(vk) > 0)[:, None], vk, any_perpendicular(u)))
    v = unit(v)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_a = (l1 * l1 + d * d - l2 * l2) / (2.0 * l1 * d)
    cos_a = np.clip(np.nan_to_num(cos_a, nan=1.0), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a * cos_a)
    mid_new = root + l1[:, None] * (cos_a[:, None] * u + sin_a[:, None] * v)
    # the ankle from the knee along the remaining bone: exact lengths
    end_new = mid_new + l2[:, None] * unit(root + d[:, None] * u - mid_new, u)
    return mid_new, end_new


def apply_two_bone(world: np.ndarray, parent_world: np.ndarray, chain: tuple[int, int, int],
                   mid_new: np.ndarray, end_new: np.ndarray, keep_end_rotation: bool = True
                   ) -> dict[int, np.ndarray]:
    """New local matrices of the chain's joints for a solved two-bone IK.

    Parameters
    ----------
    world : (F, N, 4, 4) float64 world matrices before IK
    parent_world : (F, 4, 4) float64 world matrix of the root joint's parent
    chain : (root, mid, end) node indices; mid is root's child, end mid's child
    mid_new, end_new : (F, 3) float64 from :func:`two_bone_ik`
    keep_end_rotation : bool
        Keep the end joint's world orientation (a planted foot stays flat).

    Returns
    -------
    dict node -> (F, 4, 4) float64 new local matrix (root, mid and, with
    ``keep_end_rotation``, end). Positions are untouched: the root rotates
    by the smallest rotation taking the old knee to the new one, the knee
    by the smallest taking the rotated ankle to the new one.
    """
    a, b, c = chain
    pa, pb, pc = (world[:, j, :3, 3] for j in chain)
    q1 = rotation_between(pb - pa, mid_new - pa)                     # (F, 3, 3)
    pc1 = pa + np.einsum("fij,fj->fi", q1, pc - pa)
    q2 = rotation_between(pc1 - mid_new, end_new - mid_new)

    def rotate_about(m, q, center):
        out = m.copy()
        out[:, :3, :3] = q @ m[:, :3, :3]
        out[:, :3, 3] = center + np.einsum("fij,fj->fi", q, m[:, :3, 3] - center)
        return out

    wa = rotate_about(world[:, a], q1, pa)
    wb = rotate_about(rotate_about(world[:, b], q1, pa), q2, mid_new)
    out = {a: np.linalg.inv(parent_world) @ wa, b: np.linalg.inv(wa) @ wb}
    if keep_end_rotation:
        we = world[:, c].copy()
        we[:, :3, 3] = end_new
        out[c] = np.linalg.inv(wb) @ we
    return out
