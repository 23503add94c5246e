"""The options and the result of a key reduction (:func:`animbake.baking.reduce.reduce_clip`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

from .. import defaults
from ..model import PATHS, Clip  # noqa: F401  (PATHS: the one list, re-exported)
INTERPOLATIONS = ("auto", "linear", "cubic")


@dataclass
class ReduceOptions:
    """Options of :func:`~animbake.baking.reduce.reduce_clip`."""

    #: World-space error bound in model units (0 = keep every candidate key).
    tolerance: float = 0.0
    #: "vertices" (skinned and morphed vertices) or "joints" (joints and points offset from them).
    metric: str = defaults.REDUCE_METRIC
    #: Candidate keys: None keeps the source's key times, a number resamples at that rate.
    fps: float | None = None
    #: "auto" (LINEAR, a CUBICSPLINE source kept as is when smaller), "linear"
    #: (LINEAR only) or "cubic" (also fit CUBICSPLINE; each channel keeps the smaller).
    interpolation: str = "auto"
    #: Store rotations as normalised int16 and weights as normalised uint16/int16
    #: where the error budget allows (glTF 2.0 3.11, animation sampler outputs).
    quantize: bool = False
    #: Drop non-root translation tracks that stay within the tolerance of the rest offset.
    rotation_only: bool = False
    #: Resample STEP channels as LINEAR (grid mode) instead of keeping their keys.
    step_as_linear: bool = False
    #: With ``fps``: every channel keeps every grid key (nothing reduced).
    keep_grid: bool = False
    #: warn(message, kind) for warnings (the grid's floor).
    warn: Callable | None = None


@dataclass
class ReduceResult:
    clip: Clip
    #: max and 99th percentile of the final check's errors (model units).
    max_error: float = 0.0
    p99_error: float = 0.0
    #: error of the candidate keys before any removal (the grid's floor), on the subset.
    floor: float = 0.0
    keys_before: dict = field(default_factory=dict)
    keys_candidate: dict = field(default_factory=dict)
    keys_after: dict = field(default_factory=dict)
    #: interpolation of each output channel: {"node N path": "LINEAR" ...}
    interpolation: dict = field(default_factory=dict)
    #: animation data bytes (key times + values), source and output.
    bytes_before: int = 0
    bytes_after: int = 0
    #: bytes of the translation tracks --rotation-only dropped (at their reduced size).
    rotation_only_bytes_saved: int = 0
    rotation_only_tracks: int = 0
    #: per output channel: None (float32) or the numpy dtype name of its normalised outputs.
    quantized: list = field(default_factory=list)
    rounds: int = 0
    check_times: int = 0
    #: seconds spent on the final all-vertex check (the rest is the key search)
    check_seconds: float = 0.0
