"""Candidate keys of a reduction: per channel, the keys the reduction may keep.

Input -> output example::

    Fox "Walk": 24 channels, LINEAR, 36 keys each        (fps None: "source")
    -> 24 candidates, each the channel's own 36 key times and values
       (rotations on one hemisphere)
    CubicSpline rotation, keys at 0, 0.8, 2.0 s          (fps None)
    -> the keys and a defaults.REDUCE_SAMPLE_FPS grid between them, LINEAR
    any channel                                          (fps 30)
    -> the clip's 30 fps grid (STEP channels keep their keys unless
       step_as_linear)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .. import defaults
from ..anim.compiled import sample_channels
from ..anim.interp import evaluate
from ..model import Channel, Clip, Rig
from ..quaternion import hemisphere_continuous, rotation_angle
from .resample import clip_grid


def f32(a) -> np.ndarray:
    """``a`` rounded to float32 (what the file holds), as float64."""
    return np.asarray(a, np.float64).astype(np.float32).astype(np.float64)


def distance(path: str, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(K,) float64 distance of each row of ``x`` (K, C) from ``y`` (C,) or (K, C):
    the rotation angle for quaternions, else the Euclidean distance."""
    if path == "rotation":
        return rotation_angle(x, np.broadcast_to(y, x.shape))
    return np.linalg.norm(x - y, axis=1)


@dataclass(eq=False)
class Candidate:
    """The candidate keys of one channel.

    Attributes
    ----------
    src : the source Channel
    interpolation : "LINEAR" or "STEP"
    times : (K,) float64
    values : (K, C) float64
    rest : (C,) float64 the node's rest value of the path (None for weights)

    The deviations every attempt asks of the values are computed once, on
    first use (:attr:`vmax`, :attr:`dev_first`, :attr:`dev_rest`, :attr:`first_rest`).
    """

    src: Channel
    interpolation: str
    times: np.ndarray
    values: np.ndarray
    rest: np.ndarray | None = None

    @cached_property
    def vmax(self) -> float:
        """The largest |value|."""
        return float(np.abs(self.values).max())

    @cached_property
    def dev_first(self) -> float:
        """The largest deviation from the first key."""
        v = self.values
        return float(distance(self.src.path, v, v[0]).max())

    @cached_property
    def dev_rest(self) -> float:
        """The largest deviation from the rest value (T, R and S only)."""
        return float(distance(self.src.path, self.values, self.rest).max())

    @cached_property
    def first_rest(self) -> float:
        """The first key's deviation from the rest value (T, R and S only)."""
        return float(distance(self.src.path, self.values[:1], self.rest).max())


def candidates(clip: Clip, rig: Rig, fps: float | None,
               step_as_linear: bool = False) -> tuple[list[Candidate], np.ndarray]:
    """Candidate keys of every channel of ``clip`` and the union of their times (T,) float64.

    ``fps`` None keeps each channel's own key times (a CUBICSPLINE source is
    sampled at its keys and at ``defaults.REDUCE_SAMPLE_FPS``); a number
    resamples every channel onto the clip's grid of that rate (STEP channels
    keep their keys unless ``step_as_linear``).
    """
    grid = clip_grid(clip, fps) if fps else None
    out = []

    def stays_step(ch):
        return ch.interpolation == "STEP" and not (step_as_linear and grid is not None)

    def rest(ch):
        return None if ch.path == "weights" else getattr(rig, ch.path)[ch.node]

    on_grid = {}
    if grid is not None:  # every resampled channel at once (compiled, anim/compiled.py)
        chans = [ch for ch in clip.channels if not stays_step(ch)]
        on_grid = {id(ch): v for ch, v in zip(chans, sample_channels(chans, grid))}
    for ch in clip.channels:
        if stays_step(ch):
            out.append(Candidate(ch, "STEP", ch.times.copy(), np.array(ch.values, np.float64),
                                 rest(ch)))
            continue
        if grid is not None:
            t = grid
        elif ch.interpolation == "CUBICSPLINE":
            dense = np.arange(ch.times[0], ch.times[-1], 1.0 / defaults.REDUCE_SAMPLE_FPS)
            t = np.unique(f32(np.concatenate([ch.times, dense])))
        else:
            t = ch.times
        if grid is not None:
            v = on_grid[id(ch)]
        elif ch.interpolation != "LINEAR":
            v = evaluate(ch.interpolation, ch.path, ch.times, ch.values, t)
        else:
            v = np.array(ch.values, float)
        if ch.path == "rotation" and grid is None:
            v = hemisphere_continuous(v / np.linalg.norm(v, axis=1, keepdims=True))
        out.append(Candidate(ch, "LINEAR", np.asarray(t, np.float64).copy(), v, rest(ch)))
    rot = [c for c in out if c.src.path == "rotation" and c.interpolation == "LINEAR"]
    if grid is not None and rot:  # every grid rotation track at once: (R, F, 4)
        # unit quaternions already: the sampler normalises (glTF Appendix C)
        q = np.stack([c.values for c in rot])
        d = np.einsum("rfi,rfi->rf", q[:, 1:], q[:, :-1])
        sign = np.cumprod(np.where(d < 0, -1.0, 1.0), axis=1)
        q[:, 1:] *= sign[..., None]  # each on the previous one's hemisphere
        for c, v in zip(rot, q):
            c.values = v
    if not out:
        return out, np.zeros(1)
    if grid is not None:  # the grid, and the times of STEP channels kept as they are
        return out, np.unique(np.concatenate([grid] + [c.times for c in out
                                                       if c.interpolation == "STEP"]))
    times = np.unique(np.concatenate([c.times for c in out]))
    return out, times
