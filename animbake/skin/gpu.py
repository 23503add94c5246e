"""GPU deformation: the vertex-shader skinning, read back via transform feedback.

Same maths as :mod:`animbake.skin.cpu` (morph, then linear blend skinning
with renormalised weights), run by shaders/skinning.glsl. All OpenGL work is
done by :mod:`animbake.render.deformer`.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from ..evaluate import Deformed, Evaluation, check_finite
from ..model import Instance


def deform_gpu(ev: Evaluation, inst: Instance, normals: bool = True,
               warn=None) -> list[Deformed]:
    """GPU deformation of every primitive of an instance (see Evaluation.deform_cpu)."""
    from ..render.deformer import transform_feedback

    mesh = ev.model.meshes[inst.mesh]
    smats = ev.skin_matrices(inst.skin) if inst.skin is not None else None
    wts = ev.morph_weights(inst)
    out = []
    for p, prim in enumerate(mesh.primitives):
        if prim.vertex_count == 0:
            out.append(Deformed(np.zeros((ev.times.size, 0, 3), np.float32), None))
            continue
        pos, nrm, limited = transform_feedback(
            prim, smats if prim.joints is not None else None, ev.world[:, inst.node], wts,
            normals, skinning=getattr(ev, "skinning", "lbs"))
        check_finite(pos, ev.times, f"positions of node {inst.node} primitive {p}, vertex")
        if limited and warn:
            warn(f"node {inst.node} primitive {p}: more than 16 influences per vertex; "
                 "the GPU keeps the 16 largest (use --device cpu for all of them)")
        out.append(Deformed(pos, nrm))
    return out


def deform_gpu_all(ev: Evaluation, warn=None) -> Iterator[tuple[Instance, int, np.ndarray]]:
    """(instance, primitive index, positions (F, V, 3) float32) for every drawn primitive."""
    for inst in ev.instances:
        for p, d in enumerate(deform_gpu(ev, inst, normals=False, warn=warn)):
            yield inst, p, d.positions
