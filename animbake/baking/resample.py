"""The frame grid that ``bake -o --fps N`` resamples onto, and the rotation
rule resampled quaternions follow.

* :func:`clip_grid`: the clip's own grid, first key at the clip start, last key
  exactly at its end (:func:`animbake.evaluate.frame_times`), times rounded to
  the float32 the file will hold;
* :func:`~animbake.quaternion.hemisphere_continuous`: each quaternion flipped into the hemisphere of
  the one before it, so engines that lerp component-wise never take the long way.

The candidates on that grid are sampled in :mod:`animbake.baking.candidates`.
"""

from __future__ import annotations

import numpy as np

from ..evaluate import frame_times
from ..model import Clip


def clip_grid(clip: Clip, fps: float) -> np.ndarray:
    """(F,) float64 grid from the clip's start to its end.

    The times are rounded to float32 first: glTF stores key times as 32-bit
    floats, and values are sampled at exactly the times the file will hold.
    """
    g = frame_times(clip.start, clip.end, fps).astype(np.float32).astype(np.float64)
    keep = np.concatenate([np.diff(g) > 0, [True]])  # frames that collapsed in float32
    return g[keep]
