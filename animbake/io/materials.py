"""Materials and their textures (glTF 2.0 3.9 "Materials", 3.8 "Textures").

What the review renderer shades: the metallic-roughness model (3.9.2: base
colour, metallic and roughness factors and textures), the normal (3.9.3,
with its scale), occlusion (3.9.3, with its strength) and emissive textures
(with KHR_materials_emissive_strength), alpha mode and cutoff,
double-sidedness, KHR_materials_unlit, and KHR_texture_transform on every
texture. Images are decoded lazily, on first use.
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
class TextureRef:
    """One textureInfo of a material (3.9.1 "Texture info"), as sampled.

    Attributes
    ----------
    image : int, index into the document's images
    sampler : the texture's sampler (3.8.3), defaults without one
    texcoord : int, the TEXCOORD_n it reads (KHR_texture_transform's texCoord
        overrides the textureInfo's)
    uv_offset, uv_rotation, uv_scale : KHR_texture_transform, (2,) tuple,
        radians, (2,) tuple; identity without the extension
    """

    image: int
    sampler: Sampler = field(default_factory=Sampler)
    texcoord: int = 0
    uv_offset: tuple = (0.0, 0.0)
    uv_rotation: float = 0.0
    uv_scale: tuple = (1.0, 1.0)

    @property
    def uv_transform(self) -> np.ndarray:
        """(3, 3) float32 KHR_texture_transform acting on (u, v, 1)."""
        return uv_matrix(self.uv_offset, self.uv_rotation, self.uv_scale)


#: The textureInfo of a material (its JSON path below the material) -> the
#: :class:`Material` field holding it. Base colour and emissive are
#: sRGB-encoded; the others hold linear data (3.9.2, 3.9.3).
TEXTURE_SLOTS = {
    "pbrMetallicRoughness/baseColorTexture": "base_texture",
    "pbrMetallicRoughness/metallicRoughnessTexture": "metallic_roughness_texture",
    "normalTexture": "normal_texture",
    "occlusionTexture": "occlusion_texture",
    "emissiveTexture": "emissive_texture",
}


@dataclass
class Material:
    """What the renderer needs of a glTF material (defaults: 3.9's).

    Attributes
    ----------
    base_color : (4,) float32 linear RGBA factor
    metallic, roughness : float factors (3.9.2), multiplied by the
        metallicRoughnessTexture's B and G channels
    emissive : (3,) float32 linear emissive factor (3.9.3), times
        ``emissive_strength`` (KHR_materials_emissive_strength)
    normal_scale : float, scales the normal texture's X and Y (3.9.3)
    occlusion_strength : float, ``1 + strength * (occlusion - 1)`` (3.9.3)
    alpha_mode : "OPAQUE", "MASK" or "BLEND"
    *_texture : :class:`TextureRef` or None (one per :data:`TEXTURE_SLOTS`)
    """

    name: str = ""
    base_color: np.ndarray = field(default_factory=lambda: np.ones(4, np.float32))
    metallic: float = 1.0
    roughness: float = 1.0
    emissive: np.ndarray = field(default_factory=lambda: np.zeros(3, np.float32))
    emissive_strength: float = 1.0
    normal_scale: float = 1.0
    occlusion_strength: float = 1.0
    alpha_mode: str = "OPAQUE"
    alpha_cutoff: float = 0.5
    double_sided: bool = False
    unlit: bool = False
    base_texture: TextureRef | None = None
    metallic_roughness_texture: TextureRef | None = None
    normal_texture: TextureRef | None = None
    occlusion_texture: TextureRef | None = None
    emissive_texture: TextureRef | None = None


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
        mat.metallic = _unit(pbr, "metallicFactor", wp)
        mat.roughness = _unit(pbr, "roughnessFactor", wp)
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
        for path, slot in TEXTURE_SLOTS.items():
            *parent, key = path.split("/")
            holder, wh = (pbr, wp) if parent else (m, w)
            ti = S.obj(holder, key, wh)
            if ti:
                setattr(mat, slot, _texture_ref(ti, f"{wh}.{key}", textures, images, samplers))
        mat.normal_scale = S.number(S.obj(m, "normalTexture", w), "scale",
                                    f"{w}.normalTexture", default=1.0)
        mat.occlusion_strength = _unit(S.obj(m, "occlusionTexture", w), "strength",
                                       f"{w}.occlusionTexture")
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


def _unit(d: dict, key: str, where: str) -> float:
    """A factor in [0, 1], default 1 (metallic, roughness 3.9.2; occlusion strength 3.9.3)."""
    x = S.number(d, key, where, default=1.0)
    if not 0.0 <= x <= 1.0:
        raise AnimbakeError(f"{where}.{key} = {x:g} must be in [0, 1]")
    return float(x)


def _texture_ref(ti: dict, wt: str, textures: list, images: list, samplers: list
                 ) -> TextureRef | None:
    """The :class:`TextureRef` of a textureInfo (3.9.1); None when its texture
    has no ``source`` (an image only an extension provides)."""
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
    if image is None:
        return None
    offset, rotation, scale = trs
    return TextureRef(image, sampler, texcoord, offset, rotation, scale)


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
