"""The one contract every skinning function keeps (compiled linear blend
skinning, :func:`animbake.skin.compiled.skin`; dual quaternions,
:func:`animbake.skin.dqs.skin`), so the deformer (:mod:`animbake.skin.deformer`)
takes any of them by name; and the option rules of the vertex error, which the
compiled kernel's wrapper and its numpy oracle share (:func:`error_options`).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class SkinFunction(Protocol):
    """``skin(positions, normals, joints, weights, skin_mats, out_positions=None,
    out_normals=None) -> (positions, normals, bad)``.

    Parameters
    ----------
    positions : (F, V, 3) or (V, 3) float32
        Bind-pose positions, possibly morphed (per frame when 3-D).
    normals : (F, V, 3) or (V, 3) float32, or None
    joints : (V, K) unsigned int
        Indices into the skin's joints.
    weights : (V, K) float32
        Already normalised to sum to 1 (:mod:`animbake.skin.weights`, the one
        weight rule).
    skin_mats : (F, J, 4, 4) float64
        ``jointWorld * inverseBind`` per frame and joint (glTF 2.0 3.7.3).
    out_positions, out_normals : (F, V, 3) float32 C-contiguous, optional
        Caller-owned buffers, every element written.

    Returns
    -------
    positions : (F, V, 3) float32
    normals : (F, V, 3) float32 unit vectors, or None
    bad : (frame, vertex) of the first position that is not a finite float32
        (lowest frame first), or None
    """

    def __call__(self, positions: np.ndarray, normals: np.ndarray | None,
                 joints: np.ndarray, weights: np.ndarray, skin_mats: np.ndarray,
                 out_positions: np.ndarray | None = None,
                 out_normals: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray | None, tuple[int, int] | None]:
        ...


def error_options(f: int, j: int, pos_a, pos_b, hist, bound, counts):
    """``vertex_error``'s (:func:`animbake.skin.compiled.vertex_error` and its oracle)
    ``bound`` (F, J) float64 and ``counts`` (V,) int64, checked against the other
    inputs and made contiguous (each None when not given): both take static shared
    positions (``pos_b`` None, ``pos_a`` 2-D), and a bound no histogram."""
    if bound is not None and (hist is not None or pos_b is not None or np.ndim(pos_a) != 2):
        raise ValueError("vertex_error: a bound takes static shared positions and no histogram")
    if counts is not None and (pos_b is not None or np.ndim(pos_a) != 2):
        raise ValueError("vertex_error: counts take static shared positions")
    ct = None if counts is None else np.ascontiguousarray(counts, np.int64)
    bd = None if bound is None else np.ascontiguousarray(bound, np.float64)
    if bd is not None and bd.shape != (f, j):
        raise ValueError(f"vertex_error: bound has shape {bd.shape}, needs ({f}, {j})")
    return bd, ct
