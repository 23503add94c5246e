"""Per-frame material, camera and light values (KHR_animation_pointer).

The clip's property tracks are sampled once at the evaluation's times
(:mod:`animbake.anim.properties`); :class:`FrameValues` hands the renderer
each frame's material, camera or light with the animated values in place of
the file's. Without tracks it returns the file's objects unchanged.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from ..anim.properties import sample_clip_properties
from ..evaluate import Evaluation
from ..io import materials as M
from ..io.lights import Light

_TT = "/extensions/KHR_texture_transform/"

#: material factor (pointer below /materials/{}/) -> Material field
MATERIAL_FIELDS = {
    "pbrMetallicRoughness/baseColorFactor": "base_color",
    "pbrMetallicRoughness/metallicFactor": "metallic",
    "pbrMetallicRoughness/roughnessFactor": "roughness",
    "emissiveFactor": "emissive",
    "alphaCutoff": "alpha_cutoff",
    "normalTexture/scale": "normal_scale",
    "occlusionTexture/strength": "occlusion_strength",
    "extensions/KHR_materials_emissive_strength/emissiveStrength": "emissive_strength",
}

#: KHR_texture_transform pointer of any texture -> (Material field, TextureRef field)
TEXTURE_FIELDS = {f"{path}{_TT}{p}": (slot, f"uv_{p}")
                  for path, slot in M.TEXTURE_SLOTS.items()
                  for p in ("offset", "rotation", "scale")}

#: light property -> Light field
LIGHT_FIELDS = {"color": "color", "intensity": "intensity", "range": "range",
                "spot/innerConeAngle": "inner_cone", "spot/outerConeAngle": "outer_cone"}


class FrameValues:
    """The animated properties of one evaluation, frame by frame.

    Parameters
    ----------
    ev : Evaluation
        Its clip's ``properties`` are sampled at ``ev.times``.
    """

    def __init__(self, ev: Evaluation):
        self.values = sample_clip_properties(ev.clip, ev.times)  # pointer -> (F, C)
        self._by: dict[tuple[str, int], list[tuple[str, np.ndarray]]] = {}
        for tr in (ev.clip.properties if ev.clip is not None else []):
            self._by.setdefault((tr.kind, tr.index), []).append(
                (tr.prop, self.values[tr.pointer]))

    def animates(self, kind: str, index: int) -> bool:
        return (kind, index) in self._by

    def material(self, index: int | None, mat: M.Material, k: int) -> M.Material:
        """Material ``index`` at frame ``k`` (``mat``, the file's, when not animated)."""
        tracks = self._by.get(("material", index)) if index is not None else None
        if not tracks:
            return mat
        change: dict = {}
        uv: dict[str, dict] = {}
        for prop, v in tracks:
            x = v[k]
            if prop in TEXTURE_FIELDS:
                slot, name = TEXTURE_FIELDS[prop]
                uv.setdefault(slot, {})[name] = (float(x[0]) if name == "uv_rotation" else
                                                 (float(x[0]), float(x[1])))
                continue
            name = MATERIAL_FIELDS.get(prop)
            if name is None:
                continue  # a property the review shading does not use
            change[name] = x.astype(np.float32) if name in ("base_color", "emissive") \
                else float(x[0])
        for slot, fields in uv.items():
            tex = getattr(mat, slot)
            if tex is not None:  # None: a texture without an image (not drawn)
                change[slot] = dataclasses.replace(tex, **fields)
        return dataclasses.replace(mat, **change)

    def camera(self, index: int, cam: dict, k: int) -> dict:
        """glTF camera ``index`` (its JSON object) with frame ``k``'s values."""
        tracks = self._by.get(("camera", index))
        if not tracks:
            return cam
        out = copy.deepcopy(cam)
        for prop, v in tracks:
            kind, name = prop.split("/")
            out.setdefault(kind, {})[name] = float(v[k, 0])
        return out

    def light(self, index: int, light: Light, k: int) -> Light:
        """Light ``index`` with frame ``k``'s values."""
        tracks = self._by.get(("light", index))
        if not tracks:
            return light
        change = {}
        for prop, v in tracks:
            name = LIGHT_FIELDS[prop]
            change[name] = v[k].astype(np.float64) if name == "color" else float(v[k, 0])
        return dataclasses.replace(light, **change)
