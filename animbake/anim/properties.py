"""Sample KHR_animation_pointer property tracks (materials, cameras, lights).

The same interpolation as channels (glTF 2.0 Appendix C: STEP, LINEAR lerp,
CUBICSPLINE Hermite; 3.11 clamping outside the keys), on float vectors; the
extension ("Output Accessor Component Types") interpolates after converting
the outputs to floats, which the reader did.
"""

from __future__ import annotations

import numpy as np

from ..model import Clip, PropertyTrack
from .interp import evaluate


def sample_tracks(tracks: list[PropertyTrack], times: np.ndarray) -> dict[str, np.ndarray]:
    """Every track at every time.

    Parameters
    ----------
    tracks : list of PropertyTrack
    times : (F,) float64 seconds, any order

    Returns
    -------
    dict pointer -> (F, C) float64. Of two tracks on one pointer the later wins.
    """
    t = np.asarray(times, np.float64).reshape(-1)
    # "pointer": not "rotation", so LINEAR is a component-wise lerp
    return {tr.pointer: evaluate(tr.interpolation, "pointer", tr.times, tr.values, t)
            for tr in tracks}


def sample_clip_properties(clip: Clip | None, times: np.ndarray) -> dict[str, np.ndarray]:
    """:func:`sample_tracks` of a clip's property tracks (``{}`` for None)."""
    if clip is None:
        return {}
    return sample_tracks(clip.properties, times)
