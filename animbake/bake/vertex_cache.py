"""Vertex cache: world-space positions of every drawn primitive per frame.

Input -> output example::

    CesiumMan.glb --fps 30 --animation all
    -> times         (61,)          float64   0, 1/30, ..., 2.0
       node1_prim0   (61, 3273, 3)  float32   world-space positions

Layout (other tools compare against it; keep it exactly):

* ``times``: float64 seconds, frame k at ``start + k / fps`` for
  k = 0 .. ceil((end - start) * fps), the last clamped to ``end``.
* ``node{N}_prim{P}``: one array per primitive of every mesh drawn by the
  default scene (N = glTF node index holding the mesh, P = primitive
  index), float32, shape (frames, V, 3), V = that primitive's POSITION
  count in the original vertex order; positions after morphs and skinning.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation, primitive_name, selection_times
from ..fsutil import atomic_path
from ..model import Model


@dataclass
class VertexCacheOptions:
    """Options of :func:`bake_vertex_cache`."""

    #: Frames per second of the grid.
    fps: float = defaults.FPS
    #: ``INDEX``, ``NAME`` or ``all``.
    animation: str = defaults.ANIMATION
    #: First frame time in seconds (default 0).
    start: float | None = None
    #: Last frame time in seconds (default: the selection's largest key time).
    end: float | None = None
    #: ``cpu`` (the numpy oracle) or ``gpu`` (vertex shader + transform feedback).
    device: str = "cpu"
    #: Callback for warnings (e.g. influences the GPU path had to drop).
    warn: object = None
    #: "lbs" or "dqs" (dual-quaternion skinning, issue 10).
    skinning: str = "lbs"


def bake_vertex_cache(model: Model, opts: VertexCacheOptions) -> dict[str, np.ndarray]:
    """Evaluate the vertex cache; returns the arrays to store (see module doc)."""
    times = selection_times(model, opts.animation, opts.fps, opts.start, opts.end)
    ev = Evaluation.create(model, opts.animation, times)
    ev.skinning = opts.skinning
    out: dict[str, np.ndarray] = {"times": times}
    if opts.device == "gpu":
        from ..skin.gpu import deform_gpu_all
        for inst, p, pos in deform_gpu_all(ev, warn=opts.warn):
            out[primitive_name(inst, p)] = pos
        return out
    for inst in ev.instances:
        for p, d in enumerate(ev.deform_cpu(inst, normals=False)):
            out[primitive_name(inst, p)] = np.ascontiguousarray(d.positions, np.float32)
    return out


def check_npz_path(option: str, path: str) -> None:
    """Refuse an .npz output (``--vertices``, ``--poses``) with another extension."""
    if not path.lower().endswith(".npz"):
        raise UsageError(f"{option} {path}: write an .npz file")


def write_npz(path: str, arrays: dict[str, np.ndarray], inputs: tuple[str, ...] = ()) -> None:
    """Write arrays to ``path`` (.npz, uncompressed) atomically."""
    with atomic_path(path, inputs) as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, **arrays)
