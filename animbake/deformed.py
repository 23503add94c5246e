"""Deformed vertices, and the one finiteness rule every evaluation and
deformer applies. A leaf: numpy and the errors only, so :mod:`animbake.evaluate`,
:mod:`animbake.skin` and :mod:`animbake.gl` all build on it without a circle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import AnimbakeError
from .model import Instance


@dataclass
class Deformed:
    """Deformed vertices of one primitive.

    Attributes
    ----------
    positions : (F, V, 3) float32, world space
    normals : (F, V, 3) float32 unit vectors, or None
    """

    positions: np.ndarray
    normals: np.ndarray | None


def check_finite(a: np.ndarray, times: np.ndarray, what: str) -> None:
    """Raise when evaluation overflowed: (F, X, ...) array, first axis = frames."""
    if a.size == 0:
        return
    flat = a.reshape(a.shape[0], a.shape[1], -1)
    # finite, and within float32 range: the GPU and every output are 32-bit
    ok = (np.abs(flat) <= np.finfo(np.float32).max).all(axis=2)
    if not ok.all():
        f, x = (int(v) for v in np.argwhere(~ok)[0])
        raise_not_finite(times, what, f, x)


def raise_not_finite(times: np.ndarray, what: str, frame: int, index: int) -> None:
    """The error :func:`check_finite` raises, for item ``index`` at ``frame``."""
    raise AnimbakeError(f"{what} {index} is not finite at t={times[frame]:g}s "
                        "(values in the file overflow 32-bit floats)")


def primitive_name(inst: Instance, p: int) -> str:
    """The key of primitive ``p`` of an instance in every per-primitive output."""
    return f"node{inst.node}_prim{p}"
