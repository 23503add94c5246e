"""The oracle of ``anim/_interp.c``: keyframe sampling, one channel at a time.

:func:`sample_clip`, :func:`sample_channels` and :func:`pose_clip` have the
names and signatures of the compiled wrappers (:mod:`animbake.anim.compiled`,
:func:`animbake.anim.sample.pose_clip`) and run in their place on the numpy
backend (:mod:`animbake.backend`). Each channel is one
:func:`animbake.anim.interp.evaluate` (glTF 2.0 Appendix C; 3.11 clamping
outside the key range).
"""

from __future__ import annotations

import numpy as np

from ..anim.interp import evaluate
from ..anim.pose import TRS, Pose, base_pose
from ..model import Channel, Clip, Model


def sample_clip(clip: Clip, times: np.ndarray) -> dict[tuple[int, str], np.ndarray]:
    """Every channel of ``clip`` at ``times`` (F,): ``(node, path)`` -> (F, C)
    float64; when two channels drive one property the later one wins."""
    t = np.asarray(times, np.float64).reshape(-1)
    out: dict[tuple[int, str], np.ndarray] = {}
    for ch in clip.channels:
        out[(ch.node, ch.path)] = evaluate(ch.interpolation, ch.path, ch.times, ch.values, t)
    return out


def sample_channels(channels: list[Channel], times: np.ndarray) -> list[np.ndarray]:
    """Every channel, in order, duplicates included: a list of (F, C) float64."""
    t = np.asarray(times, np.float64).reshape(-1)
    return [evaluate(ch.interpolation, ch.path, ch.times, ch.values, t) for ch in channels]


def pose_clip(model: Model, clip: Clip | None, times: np.ndarray) -> Pose:
    """Local TRS of every node of ``model`` at ``times`` under ``clip`` (None:
    the rest pose), through :func:`sample_clip`.

    Raises
    ------
    ValueError
        For a channel on a node the model lacks, a TRS channel with the wrong
        number of components, or an unknown path (as the compiled path does).
    """
    t = np.asarray(times, np.float64).reshape(-1)
    n = model.rig.count
    tr, rot, sc, weights = base_pose(model, t)
    animated = np.zeros(n, bool)
    samples = sample_clip(clip, t) if clip is not None else {}
    arrays = (tr, rot, sc)
    for (node, path), v in samples.items():
        if not 0 <= node < n:
            raise ValueError(f"{path} channel targets node {node}; the model has {n} nodes")
        if path in TRS:
            k, want = TRS[path]
            if v.shape[-1] != want:
                raise ValueError(f"{path} channel of node {node} has {v.shape[-1]} components")
            arrays[k][:, node] = v
            animated[node] = True
        elif path == "weights":
            weights[node] = v
        else:
            raise ValueError(f"unknown animation path {path!r}")
    return Pose(t, tr, rot, sc, animated, weights)
