"""Materials and base-colour textures (glTF 2.0 3.9 "Materials", 3.8 "Textures").

Only what a motion-review renderer needs: base colour factor and texture
(with its sampler), emissive factor and texture (with
KHR_materials_emissive_strength), alpha mode and cutoff, double-sidedness,
KHR_materials_unlit and KHR_texture_transform. The other factors that
KHR_animation_pointer can animate (metallic, roughness, occlusion strength,
normal scale) are read too, so an animated value always has its rest value.
Images are decoded lazily, on first use.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import AnimbakeError
from ..text import shorten
from ..model import Model
from . import container
from . import schema as S

#: Largest decoded image, in pixels (a hostile PNG can claim gigapixels).
MAX_IMAGE_PIXELS = 64 * 1024 * 1024

# 3.8.3 "Samplers": GL enums
NEAREST, LINEAR = 9728, 9729
NEAREST_MIPMAP_NEAREST, LINEAR_MIPMAP_NEAREST = 9984, 9985
NEAREST_MIPMAP_LINEAR, LINEAR_MIPMAP_LINEAR = 9986, 9987
CLAMP_TO_EDGE, MIRRORED_REPEAT, REPEAT = 33071, 33648, 10497
MIPMAP_FILTERS = (NEAREST_MIPMAP_NEAREST, LINEAR_MIPMAP_NEAREST, NEAREST_MIPMAP_LINEAR,
                  LINEAR_MIPMAP_LINEAR)


@dataclass
class Sampler:
    mag_filter: int = LINEAR
    min_filter: int = LINEAR_MIPMAP_LINEAR
    wrap_s: int = REPEAT
    wrap_t: int = REPEAT


@dataclass
class Material:
    """What the renderer needs of a glTF material.

    Attributes
    ----------
    base_color : (4,) float32 linear RGBA factor
    image : int or None, index into the document's images
    texcoord : int, TEXCOORD_n of the base colour texture
    alpha_mode : "OPAQUE", "MASK" or "BLEND"
    """

    name: str = ""
    base_color: np.ndarray = field(default_factory=lambda: np.ones(4, np.float32))
    image: int | None = None
    sampler: Sampler = field(default_factory=Sampler)
    texcoord: int = 0
    #: (3, 3) float32 UV transform (KHR_texture_transform), identity without it
    uv_transform: np.ndarray = field(default_factory=lambda: np.eye(3, dtype=np.float32))
    alpha_mode: str = "OPAQUE"
    alpha_cutoff: float = 0.5
    double_sided: bool = False
    unlit: bool = False
    #: KHR_texture_transform of the base colour texture as offset (2,),
    #: rotation (radians), scale (2,): ``uv_transform`` is built from them
    uv_offset: tuple = (0.0, 0.0)
    uv_rotation: float = 0.0
    uv_scale: tuple = (1.0, 1.0)
    #: (3,) float32 linear emissive factor (3.9.3) and its
    #: KHR_materials_emissive_strength multiplier
    emissive: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    emissive_strength: float = 1.0
    emissive_image: int | None = None
    emissive_sampler: Sampler = field(default_factory=Sampler)
    emissive_texcoord: int = 0
    emissive_uv_offset: tuple = (0.0, 0.0)
    emissive_uv_rotation: float = 0.0
    emissive_uv_scale: tuple = (1.0, 1.0)
    #: factors the review shading does not use (kept for animation pointers)
    metallic: float = 1.0
    roughness: float = 1.0
    occlusion_strength: float = 1.0
    normal_scale: float = 1.0

    @property
    def emissive_uv_transform(self) -> np.ndarray:
        """(3, 3) float32 KHR_texture_transform of the emissive texture."""
        return uv_matrix(self.emissive_uv_offset, self.emissive_uv_rotation,
                         self.emissive_uv_scale)


DEFAULT_MATERIAL = Material(name="default")


def materials(model: Model) -> list[Material]:
    """Every material of the model, validated."""
    doc = model.gltf
    textures = S.objects(doc, "textures", "gltf")
    samplers = S.objects(doc, "samplers", "gltf")
    images = S.objects(doc, "images", "gltf")
    out = []
    for i, m in enumerate(S.objects(doc, "materials", "gltf")):
        w = f"materials[{i}]"
        mat = Material(name=S.string(m, "name", w, default=""))
        pbr = S.obj(m, "pbrMetallicRoughness", w)
        bc = S.numbers(pbr, "baseColorFactor", f"{w}.pbrMetallicRoughness", 4, [1, 1, 1, 1])
        if not all(0.0 <= x <= 1.0 for x in bc):  # 3.9.2: each component in [0, 1]
            raise AnimbakeError(f"{w}.pbrMetallicRoughness.baseColorFactor must be in [0, 1]")
        mat.base_color = np.asarray(bc, np.float32)
        wp = f"{w}.pbrMetallicRoughness"
        mat.metallic = S.number(pbr, "metallicFactor", wp, default=1.0)
        mat.roughness = S.number(pbr, "roughnessFactor", wp, default=1.0)
        ti = S.obj(pbr, "baseColorTexture", wp)
        if ti:
            (mat.image, mat.sampler, mat.texcoord, (mat.uv_offset, mat.uv_rotation, mat.uv_scale)
             ) = _texture_info(ti, f"{wp}.baseColorTexture", textures, images, samplers)
            mat.uv_transform = uv_matrix(mat.uv_offset, mat.uv_rotation, mat.uv_scale)
        em = S.numbers(m, "emissiveFactor", w, 3, [0, 0, 0])
        if not all(0.0 <= x <= 1.0 for x in em):  # 3.9.3: each component in [0, 1]
            raise AnimbakeError(f"{w}.emissiveFactor must be in [0, 1]")
        mat.emissive = np.asarray(em, np.float32)
        es = S.obj(S.obj(m, "extensions", w), "KHR_materials_emissive_strength",
                   f"{w}.extensions")
        mat.emissive_strength = S.number(es, "emissiveStrength", f"{w}.extensions."
                                         "KHR_materials_emissive_strength", default=1.0)
        if mat.emissive_strength < 0:
            raise AnimbakeError(f"{w}: emissiveStrength must be >= 0")
        ti = S.obj(m, "emissiveTexture", w)
        if ti:
            (mat.emissive_image, mat.emissive_sampler, mat.emissive_texcoord,
             (mat.emissive_uv_offset, mat.emissive_uv_rotation, mat.emissive_uv_scale)
             ) = _texture_info(ti, f"{w}.emissiveTexture", textures, images, samplers)
        mat.occlusion_strength = S.number(S.obj(m, "occlusionTexture", w), "strength",
                                          f"{w}.occlusionTexture", default=1.0)
        mat.normal_scale = S.number(S.obj(m, "normalTexture", w), "scale",
                                    f"{w}.normalTexture", default=1.0)
        mat.alpha_mode = S.string(m, "alphaMode", w, default="OPAQUE")
        if mat.alpha_mode not in ("OPAQUE", "MASK", "BLEND"):
            raise AnimbakeError(f"{w}.alphaMode '{mat.alpha_mode}' is not OPAQUE, MASK or BLEND")
        mat.alpha_cutoff = S.number(m, "alphaCutoff", w, default=0.5)
        if mat.alpha_cutoff < 0:  # 3.9.4
            raise AnimbakeError(f"{w}.alphaCutoff must be >= 0")
        ds = m.get("doubleSided", False)
        if not isinstance(ds, bool):
            raise AnimbakeError(f"{w}.doubleSided must be true or false")
        mat.double_sided = ds
        mat.unlit = "KHR_materials_unlit" in S.obj(m, "extensions", w)
        out.append(mat)
    return out


def _texture_info(ti: dict, wt: str, textures: list, images: list, samplers: list):
    """(image, Sampler, texcoord, (offset, rotation, scale)) of a textureInfo (3.9.1)."""
    t = S.index(ti, "index", len(textures), wt, "textures", required=True)
    texcoord = S.integer(ti, "texCoord", wt, default=0, minimum=0)
    trs = ((0.0, 0.0), 0.0, (1.0, 1.0))
    tt = S.obj(S.obj(ti, "extensions", wt), "KHR_texture_transform", f"{wt}.extensions")
    if tt:
        *trs, tc = uv_trs(tt, f"{wt}.extensions.KHR_texture_transform")
        if tc is not None:
            texcoord = tc
    tex = textures[t]
    image = S.index(tex, "source", len(images), f"textures[{t}]", "images")
    si = S.index(tex, "sampler", len(samplers), f"textures[{t}]", "samplers")
    sampler = Sampler()
    if si is not None:
        sm = samplers[si]
        ws = f"samplers[{si}]"
        sampler = Sampler(
            S.integer(sm, "magFilter", ws, default=LINEAR),
            S.integer(sm, "minFilter", ws, default=LINEAR_MIPMAP_LINEAR),
            S.integer(sm, "wrapS", ws, default=REPEAT),
            S.integer(sm, "wrapT", ws, default=REPEAT))
    return image, sampler, texcoord, tuple(trs)


def uv_trs(tt: dict, where: str) -> tuple[tuple, float, tuple, int | None]:
    """(offset, rotation, scale, texCoord) of a KHR_texture_transform object."""
    off = S.numbers(tt, "offset", where, 2, [0.0, 0.0])
    rot = S.number(tt, "rotation", where, default=0.0)
    sc = S.numbers(tt, "scale", where, 2, [1.0, 1.0])
    tc = S.integer(tt, "texCoord", where, minimum=0)
    return (float(off[0]), float(off[1])), float(rot), (float(sc[0]), float(sc[1])), tc


def uv_matrix(offset, rotation: float, scale) -> np.ndarray:
    """KHR_texture_transform as a (3, 3) float32 matrix acting on (u, v, 1).

    ``uv' = T(offset) * R(rotation) * S(scale) * uv`` with the rotation
    turning UVs counter-clockwise: u' = cos r u + sin r v, v' = -sin r u + cos r v
    (the convention the extension's example -- offset [0, 1], rotation pi/2,
    scale 0.5 selects the lower-left quadrant -- requires).
    """
    c, s = np.cos(rotation), np.sin(rotation)
    t = np.array([[1, 0, offset[0]], [0, 1, offset[1]], [0, 0, 1]])
    r = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])
    k = np.diag([scale[0], scale[1], 1.0])
    return (t @ r @ k).astype(np.float32)


def uv_transform(tt: dict, where: str) -> tuple[np.ndarray, int | None]:
    """KHR_texture_transform as a 3x3 matrix acting on (u, v, 1), and its texCoord.

    ``uv' = T(offset) * R(rotation) * S(scale) * uv`` with the rotation
    turning UVs counter-clockwise: u' = cos r u + sin r v, v' = -sin r u + cos r v
    (the convention the extension's example -- offset [0, 1], rotation pi/2,
    scale 0.5 selects the lower-left quadrant -- requires).
    """
    off, rot, sc, tc = uv_trs(tt, where)
    return uv_matrix(off, rot, sc), tc


def decode_image(model: Model, index: int) -> np.ndarray:
    """Decode image ``index`` to (H, W, 4) uint8 RGBA (sRGB-encoded, as stored)."""
    doc = model.gltf
    images = S.objects(doc, "images", "gltf")
    w = f"images[{index}]"
    img = images[index]
    uri = S.string(img, "uri", w)
    if uri is not None:
        if uri.startswith("data:"):
            data = container.decode_data_uri(uri, w)
        else:
            path = container.resolve_uri(uri, model.base_dir, w)
            # a regular file only (never blocks on a FIFO), its size checked first
            data = container.read_file(path, what=f"{w}: '{shorten(uri)}'")
    else:
        from .accessors import AccessorReader
        v = S.index(img, "bufferView", len(S.array(doc, "bufferViews", "gltf")), w,
                    "bufferViews", required=True)
        data, _ = AccessorReader(doc, model.buffers).view(v, f"{w}.bufferView")
        data = bytes(data)
    from PIL import Image  # only when an image is decoded: `info` never needs Pillow

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", Image.DecompressionBombWarning)
            im = Image.open(io.BytesIO(data))
            if im.width * im.height > MAX_IMAGE_PIXELS:
                raise AnimbakeError(f"{w}: {im.width}x{im.height} is over the "
                                    f"{MAX_IMAGE_PIXELS}-pixel limit")
            im = im.convert("RGBA")
    except AnimbakeError:
        raise
    except (OSError, ValueError, SyntaxError, Image.DecompressionBombWarning,
            Image.DecompressionBombError) as e:
        raise AnimbakeError(f"{w}: cannot decode the image ({e})") from None
    return np.asarray(im, np.uint8)
