"""The overflow check the compiled kernels make in their own pass."""

from __future__ import annotations

import numpy as np


def first_not_finite(a: np.ndarray) -> tuple[int, int] | None:
    """(frame, item) of the first item of ``a`` with a value that is not a
    finite float32 (lowest frame, then lowest item), or None.

    Parameters
    ----------
    a : (F, X, ...) float array: frames first, then items (nodes, joints, vertices)
    """
    if a.size == 0:
        return None
    flat = a.reshape(a.shape[0], a.shape[1], -1)
    # NaN fails the comparison: one test covers NaN, inf and float32 overflow
    ok = (np.abs(flat) <= np.finfo(np.float32).max).all(axis=2)
    if ok.all():
        return None
    f, x = (int(v) for v in np.argwhere(~ok)[0])
    return f, x
