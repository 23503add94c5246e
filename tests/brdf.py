"""The review shading's formulas in numpy, written from the specs, so pixel tests
compare the renderer (shaders/mesh.frag) with values computed here.

- glTF 2.0 Appendix B.3.5 "Full BRDF": c_diff = lerp(base, 0, metallic),
  f0 = lerp(0.04, base, metallic), alpha = roughness^2,
  F = f0 + (1 - f0)(1 - |V.H|)^5, f = (1 - F) c_diff / pi + F D V with the
  Trowbridge-Reitz/GGX D and the separable Smith joint visibility V (B.3.2);
- the ambient: a uniform environment of radiance ``ambient``, reflected as
  ``ambient x (c_diff + f0 A + B) x occlusion`` with Karis' analytic fit of the
  split-sum (A, B) (docs/render.md "Shading");
- occlusion (3.9.3): ``1 + strength x (ao - 1)``.
"""

from __future__ import annotations

import math

import numpy as np

from animbake.rendering.renderer import linear_to_srgb

#: The GGX alpha the shader uses for roughness 0.
MIN_ALPHA = 1e-3


def unit(v) -> np.ndarray:
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


def ggx_d(nh: float, alpha: float) -> float:
    """Trowbridge-Reitz/GGX distribution (Appendix B.3.2)."""
    a2 = alpha * alpha
    return a2 / (math.pi * (nh * nh * (a2 - 1) + 1) ** 2) if nh > 0 else 0.0


def smith_v(nl: float, nv: float, hl: float, hv: float, alpha: float) -> float:
    """Separable Smith joint masking-shadowing visibility G / (4 |N.L| |N.V|) (B.3.2)."""
    a2 = alpha * alpha
    g = 1.0 if hl > 0 else 0.0
    g *= 1.0 if hv > 0 else 0.0
    return g / ((abs(nl) + math.sqrt(a2 + (1 - a2) * nl * nl))
                * (abs(nv) + math.sqrt(a2 + (1 - a2) * nv * nv)))


def brdf_cos(n, v, l, c_diff, f0, alpha) -> np.ndarray:
    """(3,) BRDF x n.l for one light direction ``l`` (B.3.5)."""
    n, v, l = unit(n), unit(v), unit(l)
    nl = float(n @ l)
    if nl <= 0:
        return np.zeros(3)
    h = unit(l + v)
    nv, nh, hl, hv = float(n @ v), float(n @ h), float(h @ l), float(h @ v)
    f = np.asarray(f0) + (1 - np.asarray(f0)) * (1 - abs(hv)) ** 5
    spec = f * ggx_d(nh, alpha) * smith_v(nl, nv, hl, hv, alpha)
    return ((1 - f) * np.asarray(c_diff) / math.pi + spec) * nl


def environment_brdf(roughness: float, nv: float) -> tuple[float, float]:
    """(A, B): the specular albedo under a uniform environment is f0 A + B
    (Karis, "Physically Based Shading on Mobile", 2014), clamped at 0."""
    c0 = np.array([-1, -0.0275, -0.572, 0.022])
    c1 = np.array([1, 0.0425, 1.04, -0.04])
    r = roughness * c0 + c1
    a004 = min(r[0] * r[0], 2 ** (-9.28 * nv)) * r[0] + r[1]
    a, b = -1.04 * a004 + r[2], 1.04 * a004 + r[3]
    return max(a, 0.0), max(b, 0.0)


def shade(base, metallic: float, roughness: float, n, v, lights=(), ambient: float = 0.0,
          occlusion: float = 1.0, rim: float = 0.0, emissive=(0, 0, 0)) -> np.ndarray:
    """(3,) linear radiance of a lit pixel.

    Parameters
    ----------
    base : (3,) linear base colour
    n, v : (3,) shading normal, direction to the eye
    lights : [(radiance (3,) or float, direction to the light (3,))]
    ambient : radiance of the uniform environment
    occlusion : the occlusion factor 1 + strength (ao - 1)
    rim : the review rim strength
    """
    base = np.asarray(base, np.float64)
    c_diff = base * (1 - metallic)
    f0 = 0.04 * (1 - metallic) + base * metallic
    alpha = max(roughness * roughness, MIN_ALPHA)
    out = np.zeros(3)
    for radiance, l in lights:
        out += np.asarray(radiance, np.float64) * brdf_cos(n, v, l, c_diff, f0, alpha)
    nv = float(unit(n) @ unit(v))
    a, b = environment_brdf(roughness, min(abs(nv), 1.0))
    out += ambient * (c_diff + f0 * a + b) * occlusion
    out += rim * (1 - max(nv, 0.0)) ** 3
    return out + np.asarray(emissive, np.float64)


def srgb8(linear) -> np.ndarray:
    """The 8-bit sRGB encoding of linear values (clamped to [0, 1]), as ints."""
    return np.round(linear_to_srgb(np.asarray(linear, np.float64)) * 255).astype(int)
