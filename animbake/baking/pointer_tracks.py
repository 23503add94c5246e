"""``bake -o``: key reduction of KHR_animation_pointer property tracks.

Node and weight pointers are plain channels (reduced with them, under the
world-space bound). Material, camera and light tracks have no world-space
error: each is reduced under its property's own tolerance
(``defaults.POINTER_TOL_*``, docs/animation-pointer.md), and only when the
bake has a tolerance above 0. LINEAR tracks keep the fewest source keys
(greedily, from the first) whose linear interpolation is within the
tolerance of every dropped key; STEP and CUBICSPLINE tracks are kept exact.
Between two source keys both the source and the reduced track are linear, so
the error at the source keys is the error everywhere.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .. import defaults
from ..model import PropertyTrack

_ANGLES = ("rotation", "yfov", "innerConeAngle", "outerConeAngle")
_COLOURS = ("baseColorFactor", "emissiveFactor", "color")
_FACTORS = ("metallicFactor", "roughnessFactor", "alphaCutoff", "strength")
_UV = ("offset", "scale")


def tolerance(track: PropertyTrack) -> tuple[float, str]:
    """(absolute tolerance, class name) of a track's property."""
    leaf = track.prop.rsplit("/", 1)[-1]
    if leaf in _COLOURS:
        return defaults.POINTER_TOL_COLOR, "colour"
    if leaf in _ANGLES:
        return defaults.POINTER_TOL_ANGLE, "angle"
    if leaf in _FACTORS or track.prop == "normalTexture/scale":
        return defaults.POINTER_TOL_FACTOR, "factor"
    if leaf in _UV and "KHR_texture_transform" in track.prop:
        return defaults.POINTER_TOL_UV, "uv"
    big = float(np.abs(track.values).max(initial=0.0))
    return defaults.POINTER_TOL_RELATIVE * big, "relative"


def keep_linear(times: np.ndarray, values: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the keys a LINEAR track keeps.

    Parameters
    ----------
    times : (K,) float64, strictly increasing
    values : (K, C) float64
    tol : float, the largest error allowed on any component at any key

    Returns
    -------
    (M,) int64, increasing, first and last key always kept.
    """
    k = times.size
    if k <= 2:
        return np.arange(k)
    keep = [0]
    i = 0
    while i < k - 1:
        j = i + 1
        # extend the segment from key i while every key inside it is within tol
        while j + 1 < k:
            inner = slice(i + 1, j + 1)
            u = (times[inner] - times[i]) / (times[j + 1] - times[i])
            line = values[i] * (1.0 - u)[:, None] + values[j + 1] * u[:, None]
            if np.abs(line - values[inner]).max() > tol:
                break
            j += 1
        keep.append(j)
        i = j
    return np.asarray(keep, np.int64)


def reduce_tracks(tracks: list[PropertyTrack], enabled: bool) -> tuple[list, dict]:
    """Reduce each track under its tolerance (``enabled``: the bake's tolerance is > 0).

    Returns
    -------
    (tracks, report) : the tracks (new objects where keys were dropped) and
    ``{pointer: {"keys_before", "keys_after", "tolerance", "class"}}``.
    """
    out, rep = [], {}
    for tr in tracks:
        tol, cls = tolerance(tr)
        new = tr
        if enabled and tr.interpolation == "LINEAR" and tol > 0:
            idx = keep_linear(tr.times, tr.values, tol)
            if idx.size < tr.times.size:
                new = dataclasses.replace(tr, times=tr.times[idx].copy(),
                                          values=tr.values[idx].copy())
        out.append(new)
        rep[tr.pointer] = {"keys_before": int(tr.times.size), "keys_after": int(new.times.size),
                           "tolerance": tol if enabled else 0.0, "class": cls,
                           "interpolation": tr.interpolation}
    return out, rep
