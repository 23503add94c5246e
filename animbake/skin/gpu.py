"""GPU deformation of one evaluation, through the deformer interface.

Same maths as :mod:`animbake.skin.cpu` (morph, then linear blend skinning
with the one weight rule), run by shaders/skinning.glsl; the OpenGL work is
done by :mod:`animbake.gl.deformer` (owned by :class:`GpuDeformer`).
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from ..evaluate import Evaluation
from ..deformed import Deformed
from ..model import Instance
from .deformer import GpuDeformer


def deform_gpu(ev: Evaluation, inst: Instance, normals: bool = True,
               warn=None, skinning: str = "lbs") -> list[Deformed]:
    """GPU deformation of every primitive of one instance at every frame
    (``skinning``: ``lbs`` or ``dqs``, see :mod:`animbake.skin.deformer`)."""
    d = GpuDeformer(ev.model, skinning, warn=warn)
    try:
        return d.deform(ev, normals, instances=[inst])[0][1]
    finally:
        d.close()


def deform_gpu_all(ev: Evaluation, warn=None, skinning: str = "lbs"
                   ) -> Iterator[tuple[Instance, int, np.ndarray]]:
    """(instance, primitive index, positions (F, V, 3) float32) for every drawn primitive."""
    d = GpuDeformer(ev.model, skinning, warn=warn)
    try:
        for inst, prims in d.deform(ev, normals=False):
            for p, x in enumerate(prims):
                yield inst, p, x.positions
    finally:
        d.close()
