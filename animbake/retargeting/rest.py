"""Rest (bind) poses of a rig and the bone vectors they define."""

from __future__ import annotations

import numpy as np

from ..evaluate import Evaluation
from ..model import Model


def rest_world(model: Model) -> np.ndarray:
    """(N, 4, 4) float64 world matrices of the nodes' own TRS (no animation)."""
    return Evaluation.from_clip(model, None, np.zeros(1)).world[0]


def bind_world(model: Model) -> np.ndarray:
    """(N, 4, 4) float64 bind pose: ``inverse(inverseBindMatrix)`` for skin joints
    (the first skin that lists the joint), the rest pose for every other node.

    glTF 2.0 3.7.3.1: the inverse bind matrix brings mesh coordinates into the
    joint's space at bind time, so its inverse is the joint's world matrix then.
    """
    w = rest_world(model).copy()
    done = set()
    for s in model.skins:
        for j, ibm in zip(s.joints, s.inverse_bind):
            j = int(j)
            if j in done:
                continue
            done.add(j)
            if abs(np.linalg.det(ibm[:3, :3])) > 1e-300:
                w[j] = np.linalg.inv(ibm)
    return w


def descendants(parents: np.ndarray, node: int) -> list[int]:
    """Every node below ``node`` (not itself)."""
    children: dict[int, list[int]] = {}
    for i, p in enumerate(parents):
        children.setdefault(int(p), []).append(i)
    out, stack = [], list(children.get(node, []))
    while stack:
        n = stack.pop()
        out.append(n)
        stack.extend(children.get(n, []))
    return out


def ancestors(parents: np.ndarray, node: int) -> list[int]:
    """Parent, grandparent, ... of ``node``."""
    out = []
    p = int(parents[node])
    while p >= 0 and len(out) <= len(parents):
        out.append(p)
        p = int(parents[p])
    return out


def offset_to(rest: np.ndarray, joint: int, child: int) -> np.ndarray:
    """(3,) position of ``child`` in ``joint``'s frame in the rest pose."""
    return (np.linalg.inv(rest[joint]) @ rest[child])[:3, 3]
