"""Primitives on the GPU: static buffers uploaded once, bone data per frame.

Per model each primitive's vertex data (positions, normals, joints,
renormalised weights, texcoords, colours, indices) and its morph deltas (a
texture) go to the GPU once. Per frame only the joint texture (6 texels per
joint) and the morph weights (uniforms) change.
"""

from __future__ import annotations

import numpy as np

import moderngl

from ..model import Primitive
from ..skeleton.transforms import normal_matrices
from ..skin.dqs import joint_parts
from ..skin.weights import primitive_weights
from . import shaders

#: Influence sets (of 4) that fit in vertex attributes next to position,
#: normal, tangent, two texcoords and a colour (14 of GL 3.3's 16 slots).
MAX_INFLUENCE_SETS = 4
MORPH_TEX_WIDTH = 4096  # must match shaders/skinning.glsl


def limit_influences(joints: np.ndarray, weights: np.ndarray, sets: int = MAX_INFLUENCE_SETS
                     ) -> tuple[np.ndarray, np.ndarray, bool]:
    """Keep the ``4 * sets`` largest influences per vertex, renormalised.

    Returns
    -------
    joints : (V, <=4*sets) uint32; weights : (V, <=4*sets) float32; changed : bool
    """
    k = 4 * sets
    if joints.shape[1] <= k:
        return joints, weights, False
    order = np.argsort(-weights, axis=1, kind="stable")[:, :k]
    j = np.take_along_axis(joints, order, 1)
    w = np.take_along_axis(weights, order, 1)
    s = w.sum(1, keepdims=True)
    w = np.where(s > 0, w / np.where(s > 0, s, 1), w).astype(np.float32)
    return j, w, True


def joint_texture_data(skin_mats: np.ndarray) -> np.ndarray:
    """Texels of the joint texture for one frame.

    Parameters
    ----------
    skin_mats : (..., J, 4, 4) float64, jointWorld * inverseBind (a leading
        frame axis packs several frames at once)

    Returns
    -------
    (..., J, 6, 4) float32: rows 0-2 of the matrix, then the rows of the
    inverse-transpose of its 3x3 (w = 0).
    """
    out = np.zeros(skin_mats.shape[:-2] + (6, 4), np.float32)
    out[..., :3, :] = skin_mats[..., :3, :]
    out[..., 3:, :3] = normal_matrices(skin_mats[..., :3, :3])
    return out


def dqs_joint_texture_data(skin_mats: np.ndarray) -> np.ndarray:
    """Texels of the joint texture under ``--skinning dqs`` (shaders/dqs.glsl).

    Same 6 texels per joint, packed in 2-D by :func:`pack_joint_texels` like
    the LBS texture, but holding the parts :func:`animbake.skin.dqs.joint_parts`
    splits each matrix into: texel 0 the real quaternion (x, y, z, w), 1 the
    dual quaternion, 2-4 the six entries of the symmetric scale/shear S then
    of its symmetric S^-T (N): (S00 S01 S02 S11) (S12 S22 N00 N01)
    (N02 N11 N12 N22); texel 5 is unused (zero).

    Parameters
    ----------
    skin_mats : (..., J, 4, 4) float64, jointWorld * inverseBind

    Returns
    -------
    (..., J, 6, 4) float32
    """
    real, dual, s, n = joint_parts(skin_mats)
    out = np.zeros(real.shape[:-1] + (6, 4), np.float32)
    out[..., 0, :] = real
    out[..., 1, :] = dual
    out[..., 2, :] = np.stack([s[..., 0, 0], s[..., 0, 1], s[..., 0, 2], s[..., 1, 1]], -1)
    out[..., 3, :] = np.stack([s[..., 1, 2], s[..., 2, 2], n[..., 0, 0], n[..., 0, 1]], -1)
    out[..., 4, :] = np.stack([n[..., 0, 2], n[..., 1, 1], n[..., 1, 2], n[..., 2, 2]], -1)
    return out


def joint_texels(skin_mats: np.ndarray, skinning: str = "lbs") -> np.ndarray:
    """(..., J, 6, 4) float32 joint texels of a skinning method (``lbs`` or ``dqs``)."""
    return dqs_joint_texture_data(skin_mats) if skinning == "dqs" else \
        joint_texture_data(skin_mats)


def morph_texture_data(prim: Primitive, with_normals: bool, with_tangents: bool = False
                       ) -> tuple[np.ndarray, int]:
    """Morph deltas laid out for the morph texture; returns (texels (H, W, 4), attrs).

    Per target and vertex ``attrs`` texels: the position delta, then the
    normal's (``with_normals``), then the tangent's xyz (``with_tangents``),
    zero where the target leaves that attribute out (shaders/skinning.glsl).
    """
    t, v = prim.targets.count, prim.vertex_count
    parts = [prim.targets.positions]
    if with_normals:
        parts.append(prim.targets.normals)
    if with_tangents:
        parts.append(prim.targets.tangents)
    attrs = len(parts)
    flat = np.zeros((t, v, attrs, 4), np.float32)
    for a, deltas in enumerate(parts):
        if deltas is not None:
            flat[:, :, a, :3] = deltas
    flat = flat.reshape(-1, 4)
    h = -(-flat.shape[0] // MORPH_TEX_WIDTH)
    tex = np.zeros((h * MORPH_TEX_WIDTH, 4), np.float32)
    tex[:flat.shape[0]] = flat
    return tex.reshape(h, MORPH_TEX_WIDTH, 4), attrs


def set_uniform(prog: moderngl.Program, name: str, value) -> None:
    """Set a uniform if the linker kept it (unused uniforms are optimised away)."""
    if name in prog:
        prog[name].value = value


class ProgramCache:
    """Compiled programs keyed by shader files and defines."""

    def __init__(self, ctx: moderngl.Context):
        self.ctx = ctx
        self._progs: dict = {}

    def get(self, vertex: str, fragment: str | None, defines: dict, varyings=()):
        key = (vertex, fragment, tuple(sorted(defines.items())), tuple(varyings))
        if key not in self._progs:
            self._progs[key] = shaders.program(self.ctx, vertex, fragment, defines, varyings)
        return self._progs[key]


class GpuPrimitive:
    """One primitive's static GPU data.

    Parameters
    ----------
    skinned : bool
        Use JOINTS/WEIGHTS (the node has a skin and the primitive has them).
    for_render : bool
        Also upload texcoords, colours and indices.
    tangents : bool
        Also upload TANGENT (and its morph deltas) when the primitive has it
        and normals (3.7.2.1: without normals the tangents are ignored): what
        a normal texture needs.
    """

    def __init__(self, ctx: moderngl.Context, prim: Primitive, skinned: bool,
                 for_render: bool = False, tangents: bool = False):
        self.ctx = ctx
        self.prim = prim
        self.vertex_count = prim.vertex_count
        self.limited = False
        self.buffers: list[tuple] = []
        pos = np.ascontiguousarray(prim.positions, np.float32)
        self.buffers.append((ctx.buffer(pos.tobytes()), "3f", "in_position"))
        self.has_normals = prim.normals is not None
        if self.has_normals:
            self.buffers.append((ctx.buffer(np.ascontiguousarray(prim.normals, np.float32)
                                            .tobytes()), "3f", "in_normal"))
        self.has_tangents = tangents and self.has_normals and prim.tangents is not None
        if self.has_tangents:
            self.buffers.append((ctx.buffer(np.ascontiguousarray(prim.tangents, np.float32)
                                            .tobytes()), "4f", "in_tangent"))
        sets = 0
        if skinned and prim.joints is not None:
            w = primitive_weights(prim)
            j, w, self.limited = limit_influences(prim.joints, w)
            sets = j.shape[1] // 4
            for s in range(sets):
                js = np.ascontiguousarray(j[:, 4 * s:4 * s + 4], np.uint32)
                ws = np.ascontiguousarray(w[:, 4 * s:4 * s + 4], np.float32)
                self.buffers.append((ctx.buffer(js.tobytes()), "4u", f"in_joints{s}"))
                self.buffers.append((ctx.buffer(ws.tobytes()), "4f", f"in_weights{s}"))
        self.influence_sets = sets
        self.morph_targets = prim.targets.count
        self.morph_tex = None
        morph_normals = self.has_normals and prim.targets.normals is not None
        morph_tangents = self.has_tangents and prim.targets.tangents is not None
        if self.morph_targets:
            data, _ = morph_texture_data(prim, morph_normals, morph_tangents)
            self.morph_tex = ctx.texture((MORPH_TEX_WIDTH, data.shape[0]), 4, data.tobytes(),
                                         dtype="f4")
            self.morph_tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        self.index_buffer = None
        self.texcoords = 0
        self.has_colors = False
        if for_render:
            for k, uv in enumerate(prim.texcoords[:2]):
                self.buffers.append((ctx.buffer(np.ascontiguousarray(uv, np.float32).tobytes()),
                                     "2f", f"in_texcoord{k}"))
            self.texcoords = min(2, len(prim.texcoords))
            if prim.colors is not None:
                self.buffers.append((ctx.buffer(np.ascontiguousarray(prim.colors, np.float32)
                                                .tobytes()), "4f", "in_color"))
                self.has_colors = True
            if prim.indices is not None:
                self.index_buffer = ctx.buffer(np.ascontiguousarray(prim.indices, np.uint32)
                                               .tobytes())
        self.defines = {"INFLUENCE_SETS": sets, "MORPH_TARGETS": self.morph_targets,
                        "MORPH_NORMALS": int(morph_normals),
                        "HAS_NORMALS": int(self.has_normals)}
        if for_render:
            self.defines.update(TEXCOORDS=self.texcoords, HAS_COLORS=int(self.has_colors),
                                HAS_TANGENTS=int(self.has_tangents),
                                MORPH_TANGENTS=int(morph_tangents))

    def vertex_array(self, prog: moderngl.Program, indexed: bool):
        content = [(b, fmt, name) for b, fmt, name in self.buffers if name in prog]
        return self.ctx.vertex_array(prog, content,
                                     index_buffer=self.index_buffer if indexed else None,
                                     index_element_size=4)

    def bind_frame(self, prog: moderngl.Program, joint_tex, morph_weights: np.ndarray | None,
                   node_world: np.ndarray | None):
        """Set the per-frame data: joint texture (unit 0), morph weights, node matrix."""
        if self.influence_sets:
            joint_tex.use(0)
            set_uniform(prog, "u_joints", 0)
        elif node_world is not None:
            m = np.asarray(node_world, np.float64)
            nm = normal_matrices(m[:3, :3])
            prog["u_node_world"].write(m.T.astype(np.float32).tobytes())
            if "u_node_normal" in prog:
                prog["u_node_normal"].write(nm.T.astype(np.float32).tobytes())
        if self.morph_targets:
            self.morph_tex.use(1)
            set_uniform(prog, "u_morph", 1)
            set_uniform(prog, "u_vertex_count", self.vertex_count)
            w = np.zeros(self.morph_targets, np.float32)
            if morph_weights is not None:
                w[:] = morph_weights
            if "u_morph_weights" in prog:
                prog["u_morph_weights"].write(w.tobytes())

    def release(self):
        for b, _, _ in self.buffers:
            b.release()
        if self.index_buffer is not None:
            self.index_buffer.release()
        if self.morph_tex is not None:
            self.morph_tex.release()


#: Joints per row of the 2-D joint texture (6 texels each); must match
#: shaders/skinning.glsl. 64 x 6 = 384 texels wide, so the height limit of
#: the GL (16384 on common drivers) allows over a million joints.
JOINTS_PER_ROW = 64


def joint_texture_size(joints: int) -> tuple[int, int]:
    """(width, height) in texels of the joint texture of ``joints`` joints."""
    joints = max(1, joints)
    return 6 * min(joints, JOINTS_PER_ROW), -(-joints // JOINTS_PER_ROW)


def pack_joint_texels(texels: np.ndarray) -> np.ndarray:
    """Lay out (..., J, 6, 4) texels as the 2-D joint texture (..., H, W, 4) float32."""
    j = texels.shape[-3]
    w, h = joint_texture_size(j)
    lead = texels.shape[:-3]
    if h * JOINTS_PER_ROW != j and h > 1:
        pad = np.zeros(lead + (h * JOINTS_PER_ROW - j, 6, 4), np.float32)
        texels = np.concatenate([texels, pad], axis=-3)
    return np.ascontiguousarray(texels, np.float32).reshape(lead + (h, w, 4))


class JointTexture:
    """The per-frame joint data of one skin: an RGBA32F texture laid out in 2-D
    (see shaders/skinning.glsl), so skins of tens of thousands of joints fit."""

    def __init__(self, ctx: moderngl.Context, joints: int):
        w, h = joint_texture_size(joints)
        limit = int(ctx.info["GL_MAX_TEXTURE_SIZE"])
        if h > limit:
            from ..errors import AnimbakeError
            raise AnimbakeError(
                f"a skin of {joints} joints needs a joint texture {h} texels high; this "
                f"OpenGL allows {limit} ({limit * JOINTS_PER_ROW} joints): use --device cpu")
        self.joints = joints
        self.tex = ctx.texture((w, h), 4, dtype="f4")
        self.tex.filter = (moderngl.NEAREST, moderngl.NEAREST)

    def update(self, skin_mats: np.ndarray, skinning: str = "lbs") -> None:
        """skin_mats : (J, 4, 4) float64 for one frame; ``skinning`` ``lbs`` or
        ``dqs`` (:func:`joint_texels`)."""
        self.tex.write(pack_joint_texels(joint_texels(skin_mats, skinning)).tobytes())

    def write_packed(self, packed: np.ndarray) -> None:
        """packed : (H, W, 4) float32, one frame of :func:`pack_joint_texels`."""
        self.tex.write(np.ascontiguousarray(packed).data)

    def use(self, unit: int) -> None:
        self.tex.use(unit)

    def release(self):
        self.tex.release()
