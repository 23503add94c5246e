"""GPU deformation read back through transform feedback.

The vertex shader that draws (mesh.vert) and the one captured here
(deform.vert) include the same skinning code (skinning.glsl).
"""

from __future__ import annotations

import numpy as np

import moderngl

from .context import check_error, get_context
from ..skin.dqs import texture_data as dqs_texture_data
from .gpu_mesh import GpuPrimitive, JointTexture, ProgramCache

#: Bytes of transform feedback output gathered before one read-back.
READBACK_BYTES = 64 << 20

_CACHE: dict = {}


def program_cache() -> ProgramCache:
    ctx = get_context()
    if id(ctx) not in _CACHE:
        _CACHE[id(ctx)] = ProgramCache(ctx)
    return _CACHE[id(ctx)]


def transform_feedback(prim, skin_mats: np.ndarray | None, node_world: np.ndarray | None,
                       morph_weights: np.ndarray | None, normals: bool = True,
                       skinning: str = "lbs") -> tuple[np.ndarray, np.ndarray | None, bool]:
    """Deform one primitive at F frames on the GPU.

    Parameters
    ----------
    prim : animbake.model.Primitive
    skin_mats : (F, J, 4, 4) float64 or None (rigid)
    node_world : (F, 4, 4) float64, used when ``skin_mats`` is None
    morph_weights : (F, T) float64 or None
    skinning : "lbs" or "dqs" (shaders/dqs.glsl, joint texture from animbake.skin.dqs)

    Returns
    -------
    positions : (F, V, 3) float32
    normals : (F, V, 3) float32 or None
    limited : bool, True when influences beyond 16 per vertex were dropped
    """
    ctx = get_context()
    skinned = skin_mats is not None and prim.joints is not None
    gp = GpuPrimitive(ctx, prim, skinned=skinned)
    f = (skin_mats if skinned else node_world).shape[0]
    v = prim.vertex_count
    dqs = skinning == "dqs" and skinned  # --skinning dqs (issue 10)
    defines = dict(gp.defines, SKINNING_DQS=1) if dqs else gp.defines
    prog = program_cache().get("deform.vert", None, defines, ("v_position", "v_normal"))
    vao = gp.vertex_array(prog, indexed=False)
    jt = JointTexture(ctx, skin_mats.shape[1]) if skinned else None
    stride = 24  # vec3 position + vec3 normal, interleaved
    frames_per_read = max(1, min(f, READBACK_BYTES // max(1, v * stride)))
    out = ctx.buffer(reserve=max(4, frames_per_read * v * stride))
    pos = np.empty((f, v, 3), np.float32)
    nrm = np.empty((f, v, 3), np.float32) if normals and prim.normals is not None else None
    try:
        for a in range(0, f, frames_per_read):
            b = min(f, a + frames_per_read)
            for k in range(a, b):
                if jt is not None and dqs:
                    jt.tex.write(dqs_texture_data(skin_mats[k]).tobytes())
                elif jt is not None:
                    jt.update(skin_mats[k])
                gp.bind_frame(prog, jt, None if morph_weights is None else morph_weights[k],
                              None if skinned else node_world[k])
                vao.transform(out, mode=moderngl.POINTS, vertices=v,
                              buffer_offset=(k - a) * v * stride)
            data = np.frombuffer(out.read(size=(b - a) * v * stride), np.float32)
            data = data.reshape(b - a, v, 6)
            pos[a:b] = data[..., :3]
            if nrm is not None:
                nrm[a:b] = data[..., 3:]
        check_error(ctx, "transform feedback")
    finally:
        vao.release()
        out.release()
        gp.release()
        if jt is not None:
            jt.release()
    return pos, nrm, gp.limited
