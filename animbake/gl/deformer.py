"""GPU deformation read back through transform feedback.

The vertex shader that draws (mesh.vert) and the one captured here
(deform.vert) include the same skinning code (skinning.glsl).
:class:`TransformFeedback` owns every GPU resource of one model's
deformation: primitives uploaded once, one joint texture per skin packed
once per frame (shared by all primitives of that skin), one capture buffer.
"""

from __future__ import annotations

import numpy as np

import moderngl

from ..evaluate import Evaluation
from ..deformed import Deformed, check_finite
from .context import check_error, get_context
from .gpu_mesh import GpuPrimitive, JointTexture, ProgramCache, joint_texels, \
    pack_joint_texels

#: Bytes of transform feedback output gathered before one read-back (the
#: one-shot :func:`transform_feedback`; chunked callers choose their own).
READBACK_BYTES = 64 << 20

_CACHE: dict = {}


def program_cache() -> ProgramCache:
    ctx = get_context()
    if id(ctx) not in _CACHE:
        _CACHE[id(ctx)] = ProgramCache(ctx)
    return _CACHE[id(ctx)]


class TransformFeedback:
    """Deform every drawn primitive of a model on the GPU, chunk by chunk.

    Parameters
    ----------
    model : animbake.model.Model
    skinning : ``lbs``, or ``dqs``: the shader's SKINNING_DQS switch
        (shaders/dqs.glsl) and the dual-quaternion joint texels
        (:func:`~animbake.gl.gpu_mesh.dqs_joint_texture_data`)
    """

    def __init__(self, model, skinning: str = "lbs"):
        self.ctx = get_context()
        self.model = model
        self.skinning = skinning
        self._gp: dict = {}      # (mesh, prim, skinned) -> GpuPrimitive
        self._vao: dict = {}     # (mesh, prim, skinned, normals) -> (prog, vao)
        self._jt: dict = {}      # skin -> JointTexture
        self._buf = None
        #: (node, primitive) pairs whose influences beyond 16 were dropped
        self.limited: set = set()

    def _primitive(self, inst, p: int, prim, capture_normals: bool):
        skinned = inst.skin is not None and prim.joints is not None
        key = (inst.mesh, p, skinned)
        gp = self._gp.get(key)
        if gp is None:
            gp = self._gp[key] = GpuPrimitive(self.ctx, prim, skinned=skinned)
        vkey = key + (capture_normals,)
        if vkey not in self._vao:
            defines = dict(gp.defines, CAPTURE_NORMALS=int(capture_normals),
                           SKINNING_DQS=int(self.skinning == "dqs"))
            varyings = ("v_position", "v_normal") if capture_normals else ("v_position",)
            prog = program_cache().get("deform.vert", None, defines, varyings)
            self._vao[vkey] = (prog, gp.vertex_array(prog, indexed=False))
        prog, vao = self._vao[vkey]
        return gp, prog, vao, skinned

    def _joint_texture(self, skin: int) -> JointTexture:
        if skin not in self._jt:
            self._jt[skin] = JointTexture(self.ctx, len(self.model.skins[skin].joints))
        return self._jt[skin]

    def deform(self, ev: Evaluation, normals: bool = True, instances: list | None = None
               ) -> list:
        """Deformed vertices of every drawn primitive at the chunk's frames.

        Returns
        -------
        list of (Instance, list of :class:`Deformed`), in ``ev.instances``
        order; positions (F, V, 3) float32; normals (F, V, 3) float32 unit
        vectors when ``normals`` and the primitive has NORMAL, else None.
        """
        f = ev.times.size
        items, out = [], []
        offset = 0
        skins = {}
        for inst in (ev.instances if instances is None else instances):
            mesh = self.model.meshes[inst.mesh]
            res = []
            for p, prim in enumerate(mesh.primitives):
                v = prim.vertex_count
                if v == 0:
                    res.append(Deformed(np.zeros((f, 0, 3), np.float32), None))
                    continue
                cap = normals and prim.normals is not None
                gp, prog, vao, skinned = self._primitive(inst, p, prim, cap)
                if gp.limited:
                    self.limited.add((inst.node, p))
                if skinned and inst.skin not in skins:
                    skins[inst.skin] = pack_joint_texels(
                        joint_texels(ev.skin_matrices(inst.skin), self.skinning))
                stride = 24 if cap else 12
                items.append((inst, p, gp, prog, vao, skinned, v, stride, offset))
                offset += f * v * stride
                res.append(None)
            out.append((inst, res))
        if not items:
            return out
        if self._buf is None or self._buf.size < offset:
            if self._buf is not None:
                self._buf.release()
            self._buf = self.ctx.buffer(reserve=offset)
        jts = {s: self._joint_texture(s) for s in skins}
        for k in range(f):
            for s, jt in jts.items():
                jt.write_packed(skins[s][k])  # once per frame, for every primitive of the skin
            for inst, p, gp, prog, vao, skinned, v, stride, off in items:
                w = ev.morph_weights(inst)
                gp.bind_frame(prog, jts.get(inst.skin) if skinned else None,
                              None if w is None else w[k],
                              None if skinned else ev.world[k, inst.node])
                vao.transform(self._buf, mode=moderngl.POINTS, vertices=v,
                              buffer_offset=off + k * v * stride)
        check_error(self.ctx, "transform feedback")
        by_key = {(id(inst), p): it for it in items for inst, p in [it[:2]]}
        for inst, res in out:
            for p in range(len(res)):
                if res[p] is not None:
                    continue
                _, _, _, _, _, _, v, stride, off = by_key[(id(inst), p)]
                data = np.frombuffer(self._buf.read(size=f * v * stride, offset=off),
                                     np.float32).reshape(f, v, stride // 4)
                pos = data[..., :3] if stride == 24 else data
                check_finite(pos, ev.times,
                             f"positions of node {inst.node} primitive {p}, vertex")
                res[p] = Deformed(np.ascontiguousarray(pos) if stride == 24 else pos,
                                  np.ascontiguousarray(data[..., 3:]) if stride == 24 else None)
        return out

    def release(self) -> None:
        for _, vao in self._vao.values():
            vao.release()
        for gp in self._gp.values():
            gp.release()
        for jt in self._jt.values():
            jt.release()
        if self._buf is not None:
            self._buf.release()
        self._vao, self._gp, self._jt, self._buf = {}, {}, {}, None
