"""The one contract every skinning function keeps (compiled linear blend
skinning, :func:`animbake.skin.compiled.skin`; dual quaternions,
:func:`animbake.skin.dqs.skin`), so the deformer (:mod:`animbake.skin.deformer`)
takes any of them by name.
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
