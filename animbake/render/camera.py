"""Cameras: auto-framed orbit, turntable, and glTF cameras (3.10 "Cameras").

All matrices are (4, 4) float64 acting on column vectors; the view looks
down -Z (OpenGL and glTF convention) and Y is up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import AnimbakeError, UsageError

#: Vertical field of view of the orbit camera (degrees).
ORBIT_FOV = 35.0
#: Default orbit angles (degrees): a three-quarter view from slightly above.
YAW, PITCH = 30.0, 15.0
#: Fraction of the image the framed bounding sphere may fill.
FRAME_MARGIN = 0.92


@dataclass
class Camera:
    view: np.ndarray      # (4, 4) world -> eye
    proj: np.ndarray      # (4, 4) eye -> clip
    position: np.ndarray  # (3,) world-space eye position

    @property
    def view_proj(self) -> np.ndarray:
        return self.proj @ self.view


def perspective(yfov: float, aspect: float, znear: float, zfar: float | None) -> np.ndarray:
    """glTF 3.10.3 perspective projection; ``zfar`` None is the infinite form."""
    f = 1.0 / math.tan(yfov / 2)
    m = np.zeros((4, 4))
    m[0, 0] = f / aspect
    m[1, 1] = f
    m[3, 2] = -1.0
    if zfar is None:
        m[2, 2] = -1.0
        m[2, 3] = -2.0 * znear
    else:
        m[2, 2] = (zfar + znear) / (znear - zfar)
        m[2, 3] = 2.0 * zfar * znear / (znear - zfar)
    return m


def orthographic(xmag: float, ymag: float, znear: float, zfar: float) -> np.ndarray:
    """glTF 3.10.3 orthographic projection."""
    m = np.eye(4)
    m[0, 0] = 1.0 / xmag
    m[1, 1] = 1.0 / ymag
    m[2, 2] = 2.0 / (znear - zfar)
    m[2, 3] = (zfar + znear) / (znear - zfar)
    return m


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    eye, target, up = (np.asarray(x, np.float64) for x in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    if np.linalg.norm(s) < 1e-9:  # looking straight up or down
        s = np.cross(f, [0.0, 0.0, -1.0])
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def orbit(bounds_min: np.ndarray, bounds_max: np.ndarray, aspect: float, yaw: float = YAW,
          pitch: float = PITCH, distance: float | None = None, zoom: float = 1.0,
          fov: float = ORBIT_FOV) -> Camera:
    """An orbit camera framing a bounding box.

    The box's bounding sphere fits inside both the vertical and horizontal
    field of view, so nothing inside the box can leave the image.

    Parameters
    ----------
    bounds_min, bounds_max : (3,) float, world-space box (of the whole clip)
    yaw, pitch : degrees; yaw 0 looks at the model's front (+Z side)
    distance : eye distance from the box centre; default: fitted
    zoom : > 1 moves closer, < 1 further (ignored with ``distance``)
    """
    lo, hi = np.asarray(bounds_min, np.float64), np.asarray(bounds_max, np.float64)
    center = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-6)
    vfov = math.radians(fov)
    hfov = 2 * math.atan(math.tan(vfov / 2) * aspect)
    if distance is None:
        if not (zoom > 0 and math.isfinite(zoom)):
            raise UsageError(f"--zoom {zoom:g}: must be a positive number")
        half = min(vfov, hfov) / 2 * FRAME_MARGIN
        distance = radius / math.sin(half) / zoom
    elif not (distance > 0 and math.isfinite(distance)):
        raise UsageError(f"--distance {distance:g}: must be a positive number")
    y, p = math.radians(yaw), math.radians(pitch)
    d = np.array([math.sin(y) * math.cos(p), math.sin(p), math.cos(y) * math.cos(p)])
    eye = center + distance * d
    near = max(distance - radius * 1.5, distance * 1e-3, 1e-4)
    far = distance + radius * 3
    return Camera(look_at(eye, center), perspective(vfov, aspect, near, far), eye)


def gltf_camera(cam: dict, node_world: np.ndarray, aspect: float, where: str) -> Camera:
    """A camera from the glTF ``cameras`` array, placed by its node's world matrix."""
    kind = cam.get("type")
    norms = np.linalg.norm(node_world[:3, :3], axis=0)
    if not (np.isfinite(node_world).all() and (norms > 1e-12).all()):
        raise AnimbakeError(f"{where}: the camera node's matrix is degenerate (zero scale)")
    # remove scale from the view (3.10.1: camera transforms ignore scale)
    basis = node_world[:3, :3] / norms
    rigid = np.eye(4)
    rigid[:3, :3] = basis
    rigid[:3, 3] = node_world[:3, 3]
    view = np.linalg.inv(rigid)
    if kind == "perspective":
        p = cam.get("perspective") or {}
        try:
            yfov, znear = float(p["yfov"]), float(p["znear"])
        except (KeyError, TypeError, ValueError):
            raise AnimbakeError(f"{where}: perspective camera needs yfov and znear") from None
        zfar = p.get("zfar")
        if not (yfov > 0 and znear > 0):
            raise AnimbakeError(f"{where}: yfov and znear must be positive")
        proj = perspective(yfov, aspect, znear, float(zfar) if zfar else None)
    elif kind == "orthographic":
        o = cam.get("orthographic") or {}
        try:
            xmag, ymag = float(o["xmag"]), float(o["ymag"])
            znear, zfar = float(o["znear"]), float(o["zfar"])
        except (KeyError, TypeError, ValueError):
            raise AnimbakeError(f"{where}: orthographic camera needs xmag, ymag, znear, zfar") \
                from None
        # keep the image's aspect: fit the camera's ymag
        proj = orthographic(ymag * aspect, ymag, znear, zfar)
        del xmag
    else:
        raise AnimbakeError(f"{where}: camera type '{kind}' is not perspective or orthographic")
    return Camera(view, proj, node_world[:3, 3].copy())
