"""KHR_lights_punctual: the file's own lights (glTF 2.0 extension KHR_lights_punctual).

Lights are defined in ``extensions.KHR_lights_punctual.lights`` and placed
by nodes (``node.extensions.KHR_lights_punctual.light``); a light shines
along its node's local -Z ("Defining Lights"). Units: point and spot
intensity in candela (lm/sr), directional in lux (lm/m2); colour is linear
RGB.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import AnimbakeError
from ..model import Model
from . import schema as S

EXTENSION = "KHR_lights_punctual"
TYPES = ("directional", "point", "spot")


@dataclass
class Light:
    """One light of the file.

    Attributes
    ----------
    type : "directional", "point" or "spot"
    color : (3,) float64 linear RGB
    intensity : float, cd (point, spot) or lx (directional)
    range : float or None (None: infinite, inverse-square falloff only)
    inner_cone, outer_cone : float radians (spot)
    """

    name: str
    type: str
    color: np.ndarray
    intensity: float = 1.0
    range: float | None = None
    inner_cone: float = 0.0
    outer_cone: float = math.pi / 4


def lights(model: Model) -> list[Light]:
    """Every light of the file, validated (``[]`` without the extension)."""
    ext = S.obj(S.obj(model.gltf, "extensions", "gltf"), EXTENSION, "extensions")
    out = []
    for i, li in enumerate(S.objects(ext, "lights", f"extensions.{EXTENSION}")):
        w = f"extensions.{EXTENSION}.lights[{i}]"
        kind = S.string(li, "type", w, required=True)
        if kind not in TYPES:
            raise AnimbakeError(f"{w}.type '{kind}' is not directional, point or spot")
        color = S.numbers(li, "color", w, 3, [1.0, 1.0, 1.0])
        if not all(0.0 <= c <= 1.0 for c in color):
            raise AnimbakeError(f"{w}.color must be in [0, 1]")
        inten = S.number(li, "intensity", w, default=1.0)
        rng = S.number(li, "range", w)
        if inten < 0 or (rng is not None and rng <= 0):
            raise AnimbakeError(f"{w}: intensity must be >= 0 and range > 0")
        light = Light(S.string(li, "name", w, default=""), kind, np.asarray(color, np.float64),
                      float(inten), None if rng is None else float(rng))
        if kind == "spot":
            spot = S.obj(li, "spot", w, required=True)
            light.inner_cone = S.number(spot, "innerConeAngle", f"{w}.spot", default=0.0)
            light.outer_cone = S.number(spot, "outerConeAngle", f"{w}.spot",
                                        default=math.pi / 4)
            if not 0 <= light.inner_cone < light.outer_cone <= math.pi / 2:
                raise AnimbakeError(f"{w}.spot: needs 0 <= innerConeAngle < outerConeAngle "
                                    "<= pi/2")
        out.append(light)
    return out


def light_nodes(model: Model, count: int) -> list[tuple[int, int]]:
    """(node, light) of every node of the default scene that places a light."""
    out = []
    for n in model.scene_nodes():
        node = model.gltf["nodes"][n]
        ext = S.obj(S.obj(node, "extensions", f"nodes[{n}]"), EXTENSION,
                    f"nodes[{n}].extensions")
        if ext:
            li = S.index(ext, "light", count, f"nodes[{n}].extensions.{EXTENSION}", "lights",
                         required=True)
            out.append((n, li))
    return out
