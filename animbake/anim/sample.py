"""Sample whole clips at arrays of times, and build poses from them.

:func:`sample_clip` and :func:`pose_clip` sample every channel of a clip in
one compiled call (:mod:`animbake.anim.compiled`); their numpy oracles (one
:func:`~animbake.anim.interp.evaluate` per channel) are
:mod:`animbake.oracles.interp`, with the same names, which run instead on the
numpy backend (:mod:`animbake.backend`).
"""

from __future__ import annotations

import numpy as np

from .. import backend
from ..model import Clip, Model
from ..oracles import interp as oracle
from . import compiled
from .pose import TRS, Pose, base_pose

__all__ = ["Pose", "pose_clip", "sample_clip"]


def sample_clip(clip: Clip, times: np.ndarray) -> dict[tuple[int, str], np.ndarray]:
    """Sample every channel of ``clip`` at every time in one call.

    Parameters
    ----------
    clip : Clip
    times : (F,) float64
        Seconds; any order, any range (values clamp outside the keys).

    Returns
    -------
    dict mapping ``(node, path)`` to (F, C) float64: C = 3 for translation
    and scale, 4 for rotation (unit quaternions), T for weights. When one
    clip has two channels on the same property the later one wins.

    Example
    -------
    A translation channel with keys t=[0, 1], values [[0,0,0], [2,0,0]]
    sampled at [-1, 0.25, 5] gives [[0,0,0], [0.5,0,0], [2,0,0]].
    """
    return compiled.sample_clip(clip, times)


def pose_clip(model: Model, clip: Clip | None, times: np.ndarray) -> Pose:
    """Local TRS of every node of ``model`` at ``times`` under ``clip``.

    ``clip`` None gives the rest pose at every time. The clip's samples are
    written straight into the pose's arrays, in one compiled call (on the
    numpy backend: :func:`animbake.oracles.interp.pose_clip`).
    """
    if backend.kernel("interp") is None:
        return oracle.pose_clip(model, clip, times)
    t = np.ascontiguousarray(np.asarray(times, np.float64).reshape(-1))
    f, n = t.size, model.rig.count
    tr, rot, sc, weights = base_pose(model, t)
    animated = np.zeros(n, bool)
    if clip is None or not clip.channels:
        return Pose(t, tr, rot, sc, animated, weights)
    p = compiled.packed(clip)
    outs = [tr, rot, sc]
    outmeta = np.zeros((len(p.targets), 3), np.int64)
    for j, ((node, path), c) in enumerate(zip(p.targets, p.comps.tolist())):
        if not 0 <= node < n:
            raise ValueError(f"{path} channel targets node {node}; the model has {n} nodes")
        if path in TRS:
            k, want = TRS[path]
            if c != want:
                raise ValueError(f"{path} channel of node {node} has {c} components")
            outmeta[j] = (k, node * want, n * want)
            animated[node] = True
        elif path == "weights":
            # the animated weights replace the node's (F, T) array
            weights[node] = np.empty((f, c))
            outmeta[j] = (len(outs), 0, c)
            outs.append(weights[node])
        else:
            raise ValueError(f"unknown animation path {path!r}")
    compiled.sample_into(p, t, tuple(outs), outmeta)
    return Pose(t, tr, rot, sc, animated, weights)
