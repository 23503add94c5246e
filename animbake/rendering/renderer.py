"""Draw an evaluated model into images.

Static vertex buffers are uploaded once per model (:class:`GpuPrimitive`);
per frame only the joint textures and morph weights change, and each
primitive is one draw call. Skinning runs in the vertex shader.

Example
-------
>>> ev = Evaluation.create(model, "0", times)
>>> r = Renderer(model, ev, RenderOptions(width=256, height=256))
>>> img = r.render(0)            # (256, 256, 4) uint8 RGBA, row 0 at the top
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

import moderngl

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation
from ..io import lights as L
from ..io import materials as M
from ..model import Model, MorphTargets
from . import antialias as AA
from . import camera as C
from .animated import FrameValues
from ..gl.context import check_error, get_context
from ..gl.gpu_mesh import GpuPrimitive, JointTexture, set_uniform
from ..gl.deformer import program_cache
from ..gl.mipmaps import build_mipmaps
from ..skin.deformer import deform
from .options import RenderOptions, add_clip_points, fit_accumulator, fit_camera  # noqa: F401

GL_MODES = {0: moderngl.POINTS, 1: moderngl.LINES, 2: moderngl.LINE_LOOP,
            3: moderngl.LINE_STRIP, 4: moderngl.TRIANGLES, 5: moderngl.TRIANGLE_STRIP,
            6: moderngl.TRIANGLE_FAN}
ALPHA_MODES = {"OPAQUE": 0, "MASK": 1, "BLEND": 2}
GL_FRAMEBUFFER_SRGB = AA.GL_FRAMEBUFFER_SRGB


class Renderer:
    """Renders the frames of one :class:`Evaluation`."""

    def __init__(self, model: Model, ev: Evaluation, opts: RenderOptions,
                 bounds: tuple[np.ndarray, np.ndarray] | None = None,
                 shot: C.ShotCamera | None = None, warn=None):
        """
        Parameters
        ----------
        bounds : ((3,), (3,)) float world box to frame, or None
        shot : the camera of the shot (see :func:`animbake.rendering.job.shot_camera`);
            None: fitted to ``bounds``' corners, or else to this evaluation's
            own frames (which then depends on the frames asked for)
        warn : ``warn(message, kind=None)`` callable, or None
        """
        if opts.skinning not in ("lbs", "dqs"):
            raise UsageError(f"--skinning {opts.skinning}: choose lbs or dqs")
        self.model, self.ev, self.opts = model, ev, opts
        self.ctx = ctx = get_context()
        self.samples = check_limits(ctx, opts, warn)
        self.cache = program_cache()
        self.mats = M.materials(model)
        # KHR_animation_pointer: materials, cameras and lights per frame
        self.frame_values = FrameValues(ev)
        self.lights, self.light_nodes = file_lights(model, opts.lights, warn)
        self._textures: dict[tuple, moderngl.Texture] = {}
        self._warned_aspect = False
        self._warn = warn
        self._cam_node = self._find_camera(opts.camera) if opts.camera is not None else None
        if shot is None and self._cam_node is None:
            acc = fit_accumulator(opts)
            if bounds is not None:
                acc.add(C.box_corners(*bounds))
            else:
                add_clip_points(acc, ev)
            t = ev.times
            period = (t[-1] - t[0]) * t.size / (t.size - 1) if t.size > 1 and t[-1] > t[0] \
                else 1.0
            shot = fit_camera(acc, opts, float(t[0]) if t.size else 0.0, period)
            if bounds is None:
                bounds = acc.bounds()
        if bounds is None:  # a glTF camera or a given shot: the grid still needs bounds
            acc = fit_accumulator(opts)
            if opts.grid:
                add_clip_points(acc, ev)
            bounds = acc.bounds()
        self.shot, self.bounds = shot, bounds
        self._setup_framebuffers()
        self._setup_draws()
        self._grid = self._make_grid() if opts.grid else None

    # -- set-up -----------------------------------------------------------

    def _setup_framebuffers(self):
        # sRGB colour buffers: shaders write linear light, blending, the
        # anti-aliasing filter and the final encoding happen in the right space.
        self.target = AA.make_target(self.ctx, self.opts, self.samples)
        self.fbo = self.target.fbo

    def _texture(self, image: int, sampler: M.Sampler) -> moderngl.Texture:
        key = (image, sampler.min_filter, sampler.mag_filter, sampler.wrap_s, sampler.wrap_t)
        if key in self._textures:
            return self._textures[key]
        px = M.decode_image(self.model, image)
        limit = int(self.ctx.info["GL_MAX_TEXTURE_SIZE"])
        if max(px.shape[:2]) > limit:
            from PIL import Image
            s = limit / max(px.shape[:2])
            px = np.asarray(Image.fromarray(px).resize(
                (max(1, int(px.shape[1] * s)), max(1, int(px.shape[0] * s)))))
        # glTF UV (0, 0) is the image's top-left texel = the first row uploaded
        tex = self.ctx.texture((px.shape[1], px.shape[0]), 4, np.ascontiguousarray(px).tobytes())
        # 3.8.3: unknown filter values fall back to LINEAR
        mipmap = sampler.min_filter in M.MIPMAP_FILTERS
        if mipmap:
            build_mipmaps(self.ctx, tex, px)
        plain = (M.NEAREST, M.LINEAR)
        minf = sampler.min_filter if mipmap or sampler.min_filter in plain else M.LINEAR
        magf = sampler.mag_filter if sampler.mag_filter in plain else M.LINEAR
        tex.filter = (minf, magf)
        tex.repeat_x = sampler.wrap_s != M.CLAMP_TO_EDGE
        tex.repeat_y = sampler.wrap_t != M.CLAMP_TO_EDGE
        self._textures[key] = tex
        return tex

    def _setup_draws(self):
        self.draws = []
        self.joint_tex: dict[int, JointTexture] = {}
        self.skin_mats: dict[int, np.ndarray] = {}
        for inst in self.ev.instances:
            if inst.skin is not None and inst.skin not in self.joint_tex:
                self.joint_tex[inst.skin] = JointTexture(
                    self.ctx, len(self.model.skins[inst.skin].joints))
                self.skin_mats[inst.skin] = self.ev.skin_matrices(inst.skin)
            for prim in self.model.meshes[inst.mesh].primitives:
                if prim.vertex_count == 0:
                    continue
                skinned = inst.skin is not None and prim.joints is not None
                mat = self.mats[prim.material] if prim.material is not None else \
                    M.DEFAULT_MATERIAL
                # TANGENT only feeds a normal texture's frame (3.9.3)
                tangents = mat.normal_texture is not None
                if self.opts.cpu_skinning:
                    # world-space vertices arrive every frame: a plain rigid draw
                    # (the CPU deformer gives no tangents: the fragment shader
                    # derives the frame of a normal texture)
                    prim = dataclasses.replace(prim, joints=None, weights=None,
                                               targets=MorphTargets(0))
                    skinned = tangents = False
                gp = GpuPrimitive(self.ctx, prim, skinned=skinned, for_render=True,
                                  tangents=tangents)
                # --skinning dqs: the SKINNING_DQS switch of skinning.glsl
                defs = dict(gp.defines, SKINNING_DQS=1) if (
                    skinned and self.opts.skinning == "dqs") else gp.defines
                texs = {slot: self._texture(ref.image, ref.sampler)
                        for slot in M.TEXTURE_SLOTS.values()
                        if (ref := getattr(mat, slot)) is not None}
                defs = dict(defs, **texture_defines(mat, texs, gp.texcoords),
                            **self._state_defines(gp, mat))
                prog = self.cache.get("mesh.vert", "mesh.frag", defs)
                vao = gp.vertex_array(prog, indexed=gp.index_buffer is not None)
                self.draws.append((inst, prim, gp, prog, vao, mat, texs))

    def _state_defines(self, gp: GpuPrimitive, mat: M.Material) -> dict[str, int]:
        """mesh.frag's switches for the draw's fixed state (a software rasteriser
        runs both sides of a branch): POSITIONAL_LIGHTS (a point or spot light of
        the file is drawn; a light's type is not animatable), HAS_NORMALS, UNLIT,
        ALPHA_MASK."""
        positional = any(self.lights[li].type != "directional" for _, li in self.light_nodes)
        return {"POSITIONAL_LIGHTS": int(positional), "HAS_NORMALS": int(gp.has_normals),
                "UNLIT": int(mat.unlit), "ALPHA_MASK": int(mat.alpha_mode == "MASK")}

    def _make_grid(self):
        lo, hi = self.bounds
        size = float(max(hi[0] - lo[0], hi[2] - lo[2], (hi[1] - lo[1]) * 0.5, 1e-6))
        raw = size / 8
        e = 10 ** math.floor(math.log10(raw))
        step = min((s * e for s in (1, 2, 5, 10)), key=lambda s: abs(s - raw))
        half = math.ceil(size * 1.2 / step) * step
        cx = round(((lo[0] + hi[0]) / 2) / step) * step
        cz = round(((lo[2] + hi[2]) / 2) / step) * step
        y = lo[1]
        verts = []
        n = int(round(half / step))
        for i in range(-n, n + 1):
            s = 1.0 if i % 5 == 0 else 0.45
            a = cx + i * step
            b = cz + i * step
            verts += [(a, y, cz - half, s), (a, y, cz + half, s),
                      (cx - half, y, b, s), (cx + half, y, b, s)]
        data = np.asarray(verts, np.float32)
        prog = self.cache.get("grid.vert", "grid.frag", {})
        buf = self.ctx.buffer(data.tobytes())
        vao = self.ctx.vertex_array(prog, [(buf, "3f 1f", "in_position", "in_strength")])
        return prog, vao, buf

    def _find_camera(self, spec: str) -> int:
        nodes = [i for i in range(self.model.rig.count) if self.model.node_camera[i] >= 0]
        if not nodes:
            raise AnimbakeError(f"--camera {spec}: the file has no camera on any node")
        cams = self.model.cameras
        if spec.isdigit():
            ci = int(spec)
            if ci >= len(cams):
                raise AnimbakeError(f"--camera {spec}: the file has {len(cams)} camera(s)")
        else:
            named = [i for i, c in enumerate(cams) if c.get("name") == spec]
            if not named:
                raise AnimbakeError(f"--camera {spec!r}: no camera has that name")
            ci = named[0]
        users = [n for n in nodes if self.model.node_camera[n] == ci]
        if not users:
            raise AnimbakeError(f"--camera {spec}: camera {ci} is not placed on any node")
        return users[0]

    # -- per frame --------------------------------------------------------
    def camera(self, k: int) -> C.Camera:
        """The camera of frame ``k``: a glTF camera's node, or the shot's at its time."""
        o = self.opts
        aspect = o.width / o.height
        if self._cam_node is not None:
            ci = int(self.model.node_camera[self._cam_node])
            cam = self.frame_values.camera(ci, self.model.cameras[ci], k)
            own = C.camera_aspect(cam)
            if own is not None and not self._warned_aspect and self._warn is not None and \
                    abs(own / aspect - 1.0) > defaults.RENDER_CAMERA_ASPECT_TOLERANCE:
                self._warned_aspect = True
                self._warn(f"--camera {o.camera}: cameras[{ci}] has the aspect ratio {own:.4g} "
                           f"and --size {o.width}x{o.height} {aspect:.4g}: the image is "
                           "stretched, as the camera's projection matrix says (glTF 3.10.3)",
                           kind="camera-aspect")
            return C.gltf_camera(cam, self.ev.world[k, self._cam_node], aspect, f"cameras[{ci}]")
        return self.shot.at(float(self.ev.times[k]), aspect)

    def render(self, k: int) -> np.ndarray:
        """Frame ``k`` of the evaluation as (H, W, 4) uint8 RGBA, top row first."""
        ctx, o = self.ctx, self.opts
        cam = self.camera(k)
        vp = cam.view_proj.T.astype(np.float32).tobytes()
        self.fbo.use()
        ctx.viewport = self.target.viewport
        transparent = o.background[3] < 1.0
        # with GL_FRAMEBUFFER_SRGB on, the clear colour is linear and gets encoded
        bg = (0.0, 0.0, 0.0, 0.0) if transparent else \
            tuple(float(x) for x in srgb_to_linear(np.asarray(o.background[:3]))) + (1.0,)
        ctx.enable_direct(GL_FRAMEBUFFER_SRGB)
        self.fbo.clear(*bg, depth=1.0)
        # lines and points keep their width in image pixels on a supersampled target
        ctx.line_width = ctx.point_size = float(self.target.factor)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.blend_func = (moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA,
                          moderngl.ONE, moderngl.ONE_MINUS_SRC_ALPHA)
        for skin, jt in self.joint_tex.items():
            jt.update(self.skin_mats[skin][k], o.skinning)  # dqs: its own texels
        if o.cpu_skinning:
            self._upload_cpu_frame(k)
        self._frame_lights = light_uniforms(self, k) if self.light_nodes else \
            review_lights(cam)
        opaque = [d for d in self.draws if d[5].alpha_mode != "BLEND"]
        blend = [d for d in self.draws if d[5].alpha_mode == "BLEND"]
        if blend:  # back to front by distance of the primitive's frame centre
            def dist(d):
                inst = d[0]
                return -float(np.linalg.norm(self.ev.world[k, inst.node, :3, 3] - cam.position))
            blend.sort(key=dist)
        for group, is_blend in ((opaque, False), (blend, True)):
            if is_blend:
                ctx.enable(moderngl.BLEND)
                ctx.depth_mask = False
            else:
                ctx.disable(moderngl.BLEND)
                ctx.depth_mask = True
            for inst, prim, gp, prog, vao, mat, texs in group:
                mat = self.frame_values.material(prim.material, mat, k)
                self._draw(k, inst, prim, gp, prog, vao, mat, texs, vp, cam)
        ctx.depth_mask = True
        if self._grid is not None:
            prog, vao, _ = self._grid
            prog["u_view_proj"].write(vp)
            lum = sum(o.background[:3]) / 3
            prog["u_color"].value = (1.0, 1.0, 1.0, 0.12) if lum < 0.5 or transparent else \
                (0.0, 0.0, 0.0, 0.25)
            ctx.enable(moderngl.BLEND)
            ctx.depth_mask = False
            vao.render(moderngl.LINES)
            ctx.depth_mask = True
            ctx.disable(moderngl.BLEND)
        img = self.target.finish()  # filtered to the image size, top row first
        check_error(ctx, "render")
        if transparent:
            img = _unpremultiply(img, o.background)
        return img

    def _upload_cpu_frame(self, k: int) -> None:
        """CPU-skinning mode: deform frame k on the CPU, upload positions and normals."""
        ev = self.ev.frame(k)
        done: dict[int, list] = {}
        for inst, prim, gp, *_ in self.draws:
            key = id(inst)
            if key not in done:
                done[key] = [d for d in deform(ev, inst, skinning=self.opts.skinning)
                             if d.positions.shape[1]]
            d = done[key].pop(0)
            gp.buffers[0][0].write(np.ascontiguousarray(d.positions[0], np.float32).tobytes())
            if gp.has_normals and d.normals is not None:
                gp.buffers[1][0].write(np.ascontiguousarray(d.normals[0], np.float32).tobytes())

    def _draw(self, k, inst, prim, gp, prog, vao, mat, texs, vp, cam):
        ctx = self.ctx
        prog["u_view_proj"].write(vp)
        node_world = np.eye(4) if self.opts.cpu_skinning else self.ev.world[k, inst.node]
        jt = self.joint_tex.get(inst.skin) if gp.influence_sets else None
        wts = self.ev.morph_weights(inst)
        gp.bind_frame(prog, jt, None if wts is None else wts[k], node_world)
        set_uniform(prog, "u_camera_pos", tuple(float(x) for x in cam.position))
        set_uniform(prog, "u_orthographic", bool(cam.orthographic))
        set_uniform(prog, "u_view_dir", tuple(float(x) for x in cam.view[2, :3]))
        # a supersampled target picks the mip level of the final image's pixels
        set_uniform(prog, "u_lod_bias", math.log2(self.target.factor))
        set_material(prog, mat, texs, gp.texcoords)
        set_lights(prog, self._frame_lights)
        if mat.double_sided:
            ctx.disable(moderngl.CULL_FACE)
        else:
            ctx.enable(moderngl.CULL_FACE)
            # 3.7.2.1: a negative determinant of the node's transform flips the winding
            flip = not gp.influence_sets and np.linalg.det(node_world[:3, :3]) < 0
            ctx.front_face = "cw" if flip else "ccw"
        vao.render(GL_MODES[prim.mode])

    def release(self):
        for _, _, gp, _, vao, _, _ in self.draws:
            vao.release()
            gp.release()
        for jt in self.joint_tex.values():
            jt.release()
        for t in self._textures.values():
            t.release()
        if self._grid is not None:
            self._grid[1].release()
            self._grid[2].release()
        self.target.release()
        self.ctx.line_width = self.ctx.point_size = 1.0
        self.ctx.extra["fbo"].use()


def file_lights(model: Model, mode: str | None, warn=None) -> tuple[list, list]:
    """(lights, [(node, light)]) the render uses: the file's with ``--lights file``
    (the default when the scene places lights), none with ``--lights default``."""
    if mode not in (None, "file", "default"):
        raise UsageError(f"--lights {mode}: choose file or default")
    lights = L.lights(model)
    nodes = L.light_nodes(model, len(lights))
    if mode == "default" or (mode is None and not nodes):
        return lights, []
    if not nodes:
        raise AnimbakeError("--lights file: the scene places no KHR_lights_punctual light")
    if len(nodes) > defaults.RENDER_MAX_LIGHTS:
        if warn is not None:
            warn(f"the scene places {len(nodes)} lights; the first "
                 f"{defaults.RENDER_MAX_LIGHTS} are used", kind="lights-clamped")
        nodes = nodes[:defaults.RENDER_MAX_LIGHTS]
    return lights, nodes


def _light_arrays(count: int, ambient: float, rim: float) -> dict:
    """Zeroed light uniforms for ``count`` lights (arrays of RENDER_MAX_LIGHTS):
    type (n,) int32; color, pos, dir (n, 3) float32; range (n,) and cone (n, 2)
    float32; with the ambient radiance and the rim strength."""
    n = defaults.RENDER_MAX_LIGHTS
    return {"type": np.zeros(n, np.int32), "color": np.zeros((n, 3), np.float32),
            "pos": np.zeros((n, 3), np.float32), "dir": np.zeros((n, 3), np.float32),
            "range": np.zeros(n, np.float32), "cone": np.zeros((n, 2), np.float32),
            "count": count, "ambient": ambient, "rim": rim}


def light_uniforms(r: "Renderer", k: int) -> dict:
    """The KHR_lights_punctual uniforms of frame ``k`` (``--lights file``)."""
    out = _light_arrays(len(r.light_nodes), defaults.RENDER_FILE_LIGHTS_AMBIENT, 0.0)
    for j, (node, li) in enumerate(r.light_nodes):
        light = r.frame_values.light(li, r.lights[li], k)
        world = r.ev.world[k, node]
        out["type"][j] = L.TYPES.index(light.type)
        out["color"][j] = light.color * light.intensity
        out["pos"][j] = world[:3, 3]
        d = world[:3, :3] @ np.array([0.0, 0.0, -1.0])  # lights shine along local -Z
        out["dir"][j] = d / max(np.linalg.norm(d), 1e-30)
        out["range"][j] = light.range or 0.0
        # "Spot": smooth falloff between the cone angles
        cos_o, cos_i = math.cos(light.outer_cone), math.cos(light.inner_cone)
        scale = 1.0 / max(1e-3, cos_i - cos_o)
        out["cone"][j] = (scale, -cos_o * scale)
    return out


#: Material texture field -> (uniform prefix, texture unit); units 0 and 1
#: are the joint and morph textures.
TEXTURE_UNIFORMS = {"base_texture": ("u_base", 2), "metallic_roughness_texture": ("u_mr", 3),
                    "normal_texture": ("u_normal", 4), "occlusion_texture": ("u_occlusion", 5),
                    "emissive_texture": ("u_emissive", 6)}


def _drawn(ref: M.TextureRef | None, tex, texcoords: int) -> bool:
    """A material texture is drawn when it has an image and the primitive has its
    TEXCOORD_n."""
    return ref is not None and tex is not None and ref.texcoord < texcoords


def texture_defines(mat: M.Material, texs: dict, texcoords: int) -> dict[str, int]:
    """mesh.frag's ``HAS_*_TEXTURE`` switches for ``mat`` on a primitive with
    ``texcoords`` TEXCOORD_n sets: 1 for each texture drawn, else 0 (compiled out)."""
    return {f"HAS_{prefix[2:].upper()}_TEXTURE": int(_drawn(getattr(mat, slot),
                                                            texs.get(slot), texcoords))
            for slot, (prefix, _) in TEXTURE_UNIFORMS.items()}


def set_texture(prog, prefix: str, unit: int, ref: M.TextureRef | None, tex,
                texcoords: int) -> None:
    """One material texture's uniforms (``{prefix}_info``, ``{prefix}_texture``):
    drawn when it has an image and the primitive has its TEXCOORD_n."""
    use = _drawn(ref, tex, texcoords)
    set_uniform(prog, f"{prefix}_info.present", bool(use))
    if not use:
        return
    tex.use(unit)
    set_uniform(prog, f"{prefix}_texture", unit)
    set_uniform(prog, f"{prefix}_info.texcoord", int(ref.texcoord))
    if f"{prefix}_info.transform" in prog:
        prog[f"{prefix}_info.transform"].write(ref.uv_transform.T.astype(np.float32).tobytes())
    set_uniform(prog, f"{prefix}_info.mirror", (ref.sampler.wrap_s == M.MIRRORED_REPEAT,
                                                ref.sampler.wrap_t == M.MIRRORED_REPEAT))


def set_material(prog, mat: M.Material, texs: dict, texcoords: int) -> None:
    """A material's factors and textures (``texs``: Material texture field ->
    moderngl texture) as the uniforms of shaders/mesh.frag."""
    set_uniform(prog, "u_base_color", tuple(float(x) for x in mat.base_color))
    set_uniform(prog, "u_metallic", float(mat.metallic))
    set_uniform(prog, "u_roughness", float(mat.roughness))
    set_uniform(prog, "u_normal_scale", float(mat.normal_scale))
    set_uniform(prog, "u_occlusion_strength", float(mat.occlusion_strength))
    set_uniform(prog, "u_emissive", tuple(float(x) * float(mat.emissive_strength)
                                          for x in mat.emissive))
    set_uniform(prog, "u_alpha_mode", ALPHA_MODES[mat.alpha_mode])
    set_uniform(prog, "u_alpha_cutoff", float(mat.alpha_cutoff))
    for slot, (prefix, unit) in TEXTURE_UNIFORMS.items():
        set_texture(prog, prefix, unit, getattr(mat, slot), texs.get(slot), texcoords)


#: Directions the review key and fill lights travel, in eye space (x right,
#: y up, the view along -z): the key from the upper left, the fill from the right.
REVIEW_KEY_DIR = (0.45, -0.6, -0.65)
REVIEW_FILL_DIR = (-0.7, -0.1, -0.7)


def review_lights(cam: C.Camera) -> dict:
    """The review rig (``--lights default``) as light uniforms: a key and a fill
    directional light fixed to the camera, the ambient and the rim.

    Each light's illuminance is ``pi x`` its ``defaults.RENDER_REVIEW_*``
    fraction, so a white Lambert surface facing it reflects that fraction.
    """
    out = _light_arrays(2, defaults.RENDER_REVIEW_AMBIENT, defaults.RENDER_REVIEW_RIM)
    to_world = np.linalg.inv(cam.view)[:3, :3]
    for j, (eye_dir, frac) in enumerate(((REVIEW_KEY_DIR, defaults.RENDER_REVIEW_KEY),
                                         (REVIEW_FILL_DIR, defaults.RENDER_REVIEW_FILL))):
        d = to_world @ np.asarray(eye_dir)
        out["dir"][j] = d / np.linalg.norm(d)
        out["color"][j] = math.pi * frac
    return out


def set_lights(prog, lights: dict) -> None:
    """The frame's lights (:func:`light_uniforms` or :func:`review_lights`)."""
    set_uniform(prog, "u_light_count", int(lights["count"]))
    set_uniform(prog, "u_ambient", float(lights["ambient"]))
    set_uniform(prog, "u_rim", float(lights["rim"]))
    for name in ("type", "color", "pos", "dir", "range", "cone"):
        u = f"u_light_{name}"
        if u in prog:
            prog[u].write(np.ascontiguousarray(lights[name]).tobytes())


def check_limits(ctx, opts: RenderOptions, warn=None) -> int:
    """Check ``--size``/``--samples`` against the context's limits; returns the samples used.

    Raises :class:`UsageError` naming the option and its allowed range
    before any GL object is made (a framebuffer the driver cannot complete
    is otherwise a GL error).
    """
    w, h, s = opts.width, opts.height, int(opts.samples)
    info = ctx.info
    side = min(int(info["GL_MAX_TEXTURE_SIZE"]),
               int(info.get("GL_MAX_RENDERBUFFER_SIZE", info["GL_MAX_TEXTURE_SIZE"])),
               *(int(v) for v in info.get("GL_MAX_VIEWPORT_DIMS", (16384, 16384))))
    if not (1 <= w <= side and 1 <= h <= side):
        raise UsageError(f"--size {w}x{h}: each side must be 1..{side} on this OpenGL")
    most = min(int(ctx.info.get("GL_MAX_SAMPLES", 1)),
               int(ctx.info.get("GL_MAX_COLOR_TEXTURE_SAMPLES", 1)),
               int(ctx.info.get("GL_MAX_DEPTH_TEXTURE_SAMPLES", 1)))
    allowed = [0] + [2 ** i for i in range(1, 7) if 2 ** i <= max(most, 1)]
    if s < 0 or (s > 1 and s & (s - 1)):
        raise UsageError(f"--samples {s}: use 0 (off) or a power of two "
                         f"({', '.join(map(str, allowed[1:])) or 'none here'})")
    used = s if s <= 1 else min(s, most)
    if s > 1 and used < s and warn is not None:
        warn(f"--samples {s}: this OpenGL supports at most {most}; using {used}",
             kind="samples-clamped")
    used = 0 if used <= 1 else used
    budget = defaults.RENDER_MAX_PIXEL_SAMPLES
    if w * h * max(used, 1) > budget:
        raise UsageError(f"--size {w}x{h} with --samples {used}: at most {budget} pixel "
                         f"samples (width x height x samples) fit; use a smaller --size "
                         "or --samples")
    return used


def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] to linear light (IEC 61966-2-1)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    c = np.clip(np.asarray(c, np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * c ** (1 / 2.4) - 0.055)


def _unpremultiply(img: np.ndarray, background) -> np.ndarray:
    """Undo the premultiplication (over black, in linear light) of a transparent render.

    ``img`` is (H, W, 4) uint8. Only the partly covered pixels (0 < alpha < 255,
    the silhouette's edges) change colour; opaque pixels keep theirs (dividing
    by an alpha of 1 is the identity) and empty ones become black, so only the
    former go through the float64 sRGB round trip.
    """
    alpha = img[..., 3]
    res = img * (alpha != 0)[..., None].astype(np.uint8)  # empty pixels: black
    res[..., 3] = alpha
    flat, idx = res.reshape(-1, 4), np.flatnonzero((alpha.ravel() - 1) < 254)  # 1..254
    if idx.size:
        px = flat[idx]
        a = px[:, 3:4].astype(np.float64) / 255.0
        lin = srgb_to_linear(px[:, :3] / 255.0) / a
        flat[idx, :3] = np.round(linear_to_srgb(lin) * 255.0).astype(np.uint8)
    return res
