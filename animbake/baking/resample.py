"""Resample animation channels onto a fixed frame grid.

Input -> output example::

    rotation, CUBICSPLINE, keys at 0, 0.8, 2.0 s      (fps 30)
    -> rotation, LINEAR, 61 keys at 0, 1/30, ..., 2.0 s, consecutive
       quaternions on the same hemisphere

* translation, scale, weights: LINEAR keys at every grid time;
* rotation: LINEAR, each quaternion flipped into the hemisphere of the one
  before it, so engines that lerp component-wise never take the long way;
* CUBICSPLINE: converted by sampling;
* STEP: keeps its keys at their original times (a grid would move the
  steps), unless ``step_as_linear``.

The grid is the clip's own: first key at the clip start, last key exactly at
its end (:func:`animbake.evaluate.frame_times`), so clip durations are not
cut to whole frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..anim.compiled import sample_channels
from ..evaluate import frame_times
from ..model import Channel, Clip


@dataclass
class ResampleOptions:
    """Options of :func:`resample_clip` (the CLI reuses these defaults)."""

    #: Frames per second of the grid.
    fps: float = defaults.FPS
    #: Resample STEP channels onto the grid too (as LINEAR keys).
    step_as_linear: bool = False


def hemisphere_continuous(q: np.ndarray) -> np.ndarray:
    """Flip quaternions so each has a non-negative dot with the previous one.

    q : (K, 4) float -> (K, 4) float64
    """
    q = np.array(q, np.float64)
    if len(q) < 2:
        return q
    d = np.einsum("ij,ij->i", q[1:], q[:-1])
    sign = np.concatenate([[1.0], np.cumprod(np.where(d < 0, -1.0, 1.0))])
    return q * sign[:, None]


def clip_grid(clip: Clip, fps: float) -> np.ndarray:
    """(F,) float64 grid from the clip's start to its end.

    The times are rounded to float32 first: glTF stores key times as 32-bit
    floats, and values are sampled at exactly the times the file will hold.
    """
    g = frame_times(clip.start, clip.end, fps).astype(np.float32).astype(np.float64)
    keep = np.concatenate([np.diff(g) > 0, [True]])  # frames that collapsed in float32
    return g[keep]


def resample_clip(clip: Clip, opts: ResampleOptions) -> tuple[Clip, np.ndarray]:
    """Resample every channel of ``clip``.

    Returns
    -------
    (clip, grid) : the resampled clip (same name and index) and the grid
    times (F,) float64.
    """
    grid = clip_grid(clip, opts.fps)
    out = []
    moving = [ch for ch in clip.channels
              if not (ch.interpolation == "STEP" and not opts.step_as_linear)]
    # every resampled channel in one compiled call (anim/compiled.py)
    sampled = {id(ch): v for ch, v in zip(moving, sample_channels(moving, grid))}
    for ch in clip.channels:
        if id(ch) not in sampled:
            out.append(Channel(ch.node, ch.path, "STEP", ch.times.copy(), ch.values.copy(),
                               ch.sampler))
            continue
        v = sampled[id(ch)]
        if ch.path == "rotation":
            v = hemisphere_continuous(v)
        out.append(Channel(ch.node, ch.path, "LINEAR", grid.copy(), v, ch.sampler))
    return Clip(clip.name, clip.index, out, list(clip.skipped)), grid
