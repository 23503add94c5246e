"""Keyframe interpolators, vectorised over an array of sample times.

glTF 2.0 Appendix C "Interpolation". Every function takes the key times
``keys : (K,) float64`` (strictly increasing) and the sample times
``t : (F,) float64`` and returns one value per sample time. Times before the
first key give the first key's value, times after the last key the last
key's value (3.11: animations clamp outside their key range).
"""

from __future__ import annotations

import numpy as np

from ..quaternion import slerp_pairs


def locate(keys: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Interval index and local parameter of each sample time.

    Parameters
    ----------
    keys : (K,) float64, K >= 2
    t : (F,) float64

    Returns
    -------
    i : (F,) int64, in [0, K - 2]: the interval [keys[i], keys[i+1]]
    u : (F,) float64, in [0, 1]: 0 at keys[i], 1 at keys[i+1]; clamped
        outside the key range.
    """
    i = np.searchsorted(keys, t, side="right") - 1
    np.clip(i, 0, len(keys) - 2, out=i)
    t0, t1 = keys[i], keys[i + 1]
    u = np.clip((t - t0) / (t1 - t0), 0.0, 1.0)
    return i, u


def step(keys: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """STEP: the value of the last key at or before ``t``.

    values : (K, C) float64 -> returns (F, C) float64
    """
    i = np.searchsorted(keys, t, side="right") - 1
    np.clip(i, 0, len(keys) - 1, out=i)
    return values[i]


def lerp(keys: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """LINEAR for translation, scale and weights.

    values : (K, C) float64 -> returns (F, C) float64
    """
    if len(keys) == 1:
        return np.repeat(values[:1], len(t), 0)
    i, u = locate(keys, t)
    u = u[:, None]
    return values[i] * (1.0 - u) + values[i + 1] * u


def slerp(keys: np.ndarray, values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """LINEAR for rotation: slerp on the shorter arc.

    values : (K, 4) float64 quaternions (normalised here) -> (F, 4) float64
    """
    q = values / np.linalg.norm(values, axis=-1, keepdims=True)
    if len(keys) == 1:
        return np.repeat(q[:1], len(t), 0)
    i, u = locate(keys, t)
    return slerp_pairs(q[i], q[i + 1], u)


def hermite(keys: np.ndarray, values: np.ndarray, t: np.ndarray,
            normalize: bool = False) -> np.ndarray:
    """CUBICSPLINE: cubic Hermite spline with tangents scaled by the interval.

    Parameters
    ----------
    values : (K, 3, C) float64
        Per key ``[in_tangent a, value v, out_tangent b]``.
    normalize : bool
        Normalise the result (rotation: Appendix C says the quaternion
        MUST be normalised after interpolation).

    Returns
    -------
    (F, C) float64. With ``td = keys[i+1] - keys[i]`` and s in [0, 1]:
    ``p(s) = (2s^3 - 3s^2 + 1) v_i + td (s^3 - 2s^2 + s) b_i
    + (-2s^3 + 3s^2) v_{i+1} + td (s^3 - s^2) a_{i+1}``.
    """
    if len(keys) == 1:
        out = np.repeat(values[:1, 1], len(t), 0)
    else:
        i, s = locate(keys, t)
        td = (keys[i + 1] - keys[i])[:, None]
        s = s[:, None]
        s2, s3 = s * s, s * s * s
        out = ((2 * s3 - 3 * s2 + 1) * values[i, 1]
               + td * (s3 - 2 * s2 + s) * values[i, 2]
               + (-2 * s3 + 3 * s2) * values[i + 1, 1]
               + td * (s3 - s2) * values[i + 1, 0])
    if normalize:
        n = np.linalg.norm(out, axis=-1, keepdims=True)
        out = out / np.where(n > 0, n, 1.0)
    return out


def evaluate(interpolation: str, path: str, keys: np.ndarray, values: np.ndarray,
             t: np.ndarray) -> np.ndarray:
    """Evaluate one sampler at times ``t``; returns (F, C) float64."""
    t = np.asarray(t, np.float64)
    if interpolation == "STEP":
        v = step(keys, values, t)
        if path == "rotation":
            v = v / np.linalg.norm(v, axis=-1, keepdims=True)
        return v
    if interpolation == "LINEAR":
        return slerp(keys, values, t) if path == "rotation" else lerp(keys, values, t)
    if interpolation == "CUBICSPLINE":
        return hermite(keys, values, t, normalize=(path == "rotation"))
    raise ValueError(f"unknown interpolation {interpolation!r}")
