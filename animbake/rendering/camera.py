"""Cameras: auto-framed orbit, turntable, and glTF cameras (3.10 "Cameras").

The automatic camera is a :class:`ShotCamera`: fitted once to the projected
vertices of the whole selected clip (:class:`FitAccumulator`), so it never
depends on which frames are rendered, and saved/loaded as JSON
(``--save-camera``/``--load-camera``).

All matrices are (4, 4) float64 acting on column vectors; the view looks
down -Z (OpenGL and glTF convention) and Y is up.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import AnimbakeError

#: Vertical field of view of the orbit camera (degrees).
ORBIT_FOV = 35.0
#: Default orbit angles (degrees): a three-quarter view from slightly above.
YAW, PITCH = 30.0, 15.0


@dataclass
class Camera:
    view: np.ndarray      # (4, 4) world -> eye
    proj: np.ndarray      # (4, 4) eye -> clip
    position: np.ndarray  # (3,) world-space eye position

    @property
    def view_proj(self) -> np.ndarray:
        return self.proj @ self.view

    @property
    def orthographic(self) -> bool:
        """True for an orthographic projection (its last row is 0 0 0 1)."""
        return bool(self.proj[3, 3] == 1.0 and self.proj[3, 2] == 0.0)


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


def camera_aspect(cam: dict) -> float | None:
    """The aspect ratio (width / height) a glTF camera defines: perspective
    ``aspectRatio`` (None when absent: the viewport's), orthographic
    ``xmag / ymag``; None when the values are unusable (:func:`gltf_camera` says why)."""
    kind = cam.get("type")
    sub = cam.get(kind) if kind in ("perspective", "orthographic") else None
    if not isinstance(sub, dict):
        return None
    try:
        if kind == "perspective":
            a = sub.get("aspectRatio")
            return float(a) if a is not None and float(a) > 0 else None
        x, y = float(sub["xmag"]), float(sub["ymag"])
        return abs(x / y) if y != 0 and math.isfinite(x / y) and x != 0 else None
    except (KeyError, TypeError, ValueError):
        return None


def gltf_camera(cam: dict, node_world: np.ndarray, aspect: float, where: str) -> Camera:
    """A camera from the glTF ``cameras`` array, placed by its node's world matrix.

    The projection is glTF 3.10.3's: perspective with the camera's
    ``aspectRatio``, or ``aspect`` (the viewport's, width / height) when it
    has none; orthographic with ``1 / xmag`` and ``1 / ymag``. A camera whose
    aspect differs from the viewport's stretches the image, as that matrix does.
    """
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
        own = p.get("aspectRatio")
        if own is not None:
            own = float(own)
            if not (own > 0 and math.isfinite(own)):  # 3.10.3: exclusive minimum 0
                raise AnimbakeError(f"{where}.perspective.aspectRatio = {own:g} must be > 0")
        proj = perspective(yfov, own if own is not None else aspect, znear,
                           float(zfar) if zfar else None)
    elif kind == "orthographic":
        o = cam.get("orthographic") or {}
        try:
            xmag, ymag = float(o["xmag"]), float(o["ymag"])
            znear, zfar = float(o["znear"]), float(o["zfar"])
        except (KeyError, TypeError, ValueError):
            raise AnimbakeError(f"{where}: orthographic camera needs xmag, ymag, znear, zfar") \
                from None
        for name, x in (("xmag", xmag), ("ymag", ymag)):
            if x == 0 or not math.isfinite(x):  # 3.10.3: MUST NOT be zero
                raise AnimbakeError(f"{where}.orthographic.{name} = {x:g} must not be zero")
        proj = orthographic(xmag, ymag, znear, zfar)
    else:
        raise AnimbakeError(f"{where}: camera type '{kind}' is not perspective or orthographic")
    return Camera(view, proj, node_world[:3, 3].copy())


# -- the camera of a shot -----------------------------------------------------

#: Version of the ``--save-camera`` JSON format.
CAMERA_FILE_VERSION = 1


@dataclass
class ShotCamera:
    """The camera of a whole shot: what ``--save-camera`` writes.

    Computed once from the model and the whole selected clip, never from the
    frames asked for, so frame N is framed the same in any chunk.

    Attributes
    ----------
    position, target, up : (3,) float64, world space (for a turntable: at
        the orbit's start)
    projection : "perspective" or "orthographic"
    yfov : vertical field of view in degrees (perspective)
    ymag : half the view height in world units (orthographic)
    near, far : clip distances (> 0, far > near)
    size : (width, height) in pixels the camera was made for
    orbit : None, or {"start": s, "period": p, "axis": (3,)}: a turntable
        turns the eye once about ``axis`` (world up) through ``target`` every
        ``p`` seconds, starting from ``position`` at time ``s``
    """

    position: np.ndarray
    target: np.ndarray
    up: np.ndarray
    projection: str = "perspective"
    yfov: float | None = ORBIT_FOV
    ymag: float | None = None
    near: float = 0.1
    far: float = 100.0
    size: tuple = (512, 512)
    orbit: dict | None = None

    def at(self, t: float, aspect: float) -> Camera:
        """The camera at time ``t`` (seconds) for an image of ``aspect`` = w / h."""
        eye = np.asarray(self.position, np.float64)
        tgt = np.asarray(self.target, np.float64)
        up = np.asarray(self.up, np.float64)
        if self.orbit is not None:
            turns = (t - self.orbit["start"]) / self.orbit["period"]
            a = 2 * math.pi * (turns - math.floor(turns))
            axis = np.asarray(self.orbit.get("axis", (0.0, 1.0, 0.0)), np.float64)
            axis = axis / np.linalg.norm(axis)
            eye = tgt + _rotate(eye - tgt, axis, a)
            up = _rotate(up, axis, a)
        if self.projection == "orthographic":
            proj = orthographic(self.ymag * aspect, self.ymag, self.near, self.far)
        else:
            proj = perspective(math.radians(self.yfov), aspect, self.near, self.far)
        return Camera(look_at(eye, tgt, up), proj, eye)

    def to_json(self) -> dict:
        d = {"version": CAMERA_FILE_VERSION, "generator": "animbake",
             "position": [float(x) for x in self.position],
             "target": [float(x) for x in self.target],
             "up": [float(x) for x in self.up],
             "projection": self.projection,
             "near": float(self.near), "far": float(self.far),
             "size": [int(self.size[0]), int(self.size[1])],
             "aspect": float(self.size[0]) / float(self.size[1])}
        if self.projection == "orthographic":
            d["ymag"] = float(self.ymag)
        else:
            d["yfov"] = float(self.yfov)
        if self.orbit is not None:
            d["orbit"] = {"start": float(self.orbit["start"]),
                          "period": float(self.orbit["period"]),
                          "axis": [float(x) for x in self.orbit.get("axis", (0, 1, 0))]}
        return d

    @classmethod
    def from_json(cls, doc, where: str) -> "ShotCamera":
        """Validate a ``--save-camera`` document; bad files are :class:`AnimbakeError`."""
        def bad(msg):
            return AnimbakeError(f"{where}: {msg}")

        if not isinstance(doc, dict):
            raise bad("not a camera file (a JSON object with 'version' is expected)")
        if doc.get("version") != CAMERA_FILE_VERSION:
            raise bad(f"version {doc.get('version')!r} is not supported "
                      f"(this animbake reads version {CAMERA_FILE_VERSION})")

        def vec(key):
            v = doc.get(key)
            if not (isinstance(v, list) and len(v) == 3 and all(_is_num(x) for x in v)):
                raise bad(f"'{key}' must be a list of 3 finite numbers")
            if any(abs(x) > CAMERA_MAX_VALUE for x in v):
                raise bad(f"'{key}' must be within +-{CAMERA_MAX_VALUE:g}")
            return np.array(v, np.float64)

        def num(key, lo=None, d=doc):
            v = d.get(key)
            if not _is_num(v) or (lo is not None and not v > lo):
                more = f" > {lo:g}" if lo is not None else ""
                raise bad(f"'{key}' must be a finite number{more}")
            if abs(v) > CAMERA_MAX_VALUE:
                raise bad(f"'{key}' must be within +-{CAMERA_MAX_VALUE:g}")
            return float(v)

        pos, tgt, up = vec("position"), vec("target"), vec("up")
        view = tgt - pos
        if np.linalg.norm(view) < 1e-12:
            raise bad("'position' and 'target' are the same point")
        if np.linalg.norm(up) < 1e-12 or \
                np.linalg.norm(np.cross(view / np.linalg.norm(view),
                                        up / np.linalg.norm(up))) < 1e-9:
            raise bad("'up' is zero or parallel to the view direction")
        proj = doc.get("projection", "perspective")
        if proj not in ("perspective", "orthographic"):
            raise bad(f"'projection' {proj!r} is not perspective or orthographic")
        yfov = ymag = None
        if proj == "perspective":
            yfov = num("yfov", 0.0)
            if not yfov < 180:
                raise bad("'yfov' must be in (0, 180) degrees")
        else:
            ymag = num("ymag", 0.0)
        near, far = num("near", 0.0), num("far", 0.0)
        if not far > near:
            raise bad(f"'far' ({far:g}) must be greater than 'near' ({near:g})")
        size = doc.get("size", [512, 512])
        if not (isinstance(size, list) and len(size) == 2 and
                all(isinstance(x, int) and not isinstance(x, bool) and x > 0 for x in size)):
            raise bad("'size' must be [width, height], positive integers")
        orbit = doc.get("orbit")
        if orbit is not None:
            if not isinstance(orbit, dict):
                raise bad("'orbit' must be an object {start, period}")
            o = orbit
            orbit = {"start": num("start", None, o), "period": num("period", 0.0, o)}
            # the turn count (t - start) / period must stay a finite, exact-enough number
            if orbit["period"] < ORBIT_MIN_PERIOD:
                raise bad(f"'orbit.period' must be at least {ORBIT_MIN_PERIOD:g} s")
            if abs(orbit["start"]) > ORBIT_MAX_START:
                raise bad(f"'orbit.start' must be within +-{ORBIT_MAX_START:g} s")
            ax = o.get("axis", [0.0, 1.0, 0.0])
            if not (isinstance(ax, list) and len(ax) == 3 and all(_is_num(x) for x in ax)
                    and np.linalg.norm(ax) > 1e-12):
                raise bad("'orbit.axis' must be a non-zero list of 3 finite numbers")
            orbit["axis"] = [float(x) for x in ax]
        return cls(pos, tgt, up, proj, yfov, ymag, near, far, tuple(size), orbit)


#: Bounds of a loaded camera's orbit (seconds), so that the turn count is finite.
ORBIT_MIN_PERIOD = 1e-6
ORBIT_MAX_START = 1e12
#: Largest coordinate or distance of a loaded camera: the view and projection
#: matrices must stay finite (squares of it must not overflow).
CAMERA_MAX_VALUE = 1e15


def _is_num(x) -> bool:
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an int beyond the double range
        return False


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of ``v`` (3,) about the unit ``axis`` by ``angle`` radians."""
    c, s = math.cos(angle), math.sin(angle)
    return v * c + np.cross(axis, v) * s + axis * float(axis @ v) * (1 - c)


def orbit_basis(yaw: float, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """(3,) direction from the target to the eye, and the (3, 3) camera basis rows.

    Rows: right ``s``, up ``u``, back ``d`` (the camera looks down -d), so a
    point ``p`` has camera coordinates ``basis @ p``.
    """
    y, p = math.radians(yaw), math.radians(pitch)
    d = np.array([math.sin(y) * math.cos(p), math.sin(p), math.cos(y) * math.cos(p)])
    f = -d
    s = np.cross(f, [0.0, 1.0, 0.0])
    if np.linalg.norm(s) < 1e-9:  # straight down or up: keep yaw's heading
        s = np.array([math.cos(y), 0.0, -math.sin(y)])
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    return d, np.stack([s, u, d])


class FitAccumulator:
    """Fit an orbit camera to points streamed in blocks (the clip's vertices).

    The projected points, not a bounding sphere, are fitted: the eye is
    placed so that every point lies inside the frustum shrunk by ``margin``
    (a fraction of the frame on each side) and the limiting side touches it.
    For a turntable, the distance is the largest needed over ``TURNTABLE_YAWS``
    orbit angles about a fixed target.
    """

    def __init__(self, aspect: float, yaw: float, pitch: float, margin: float,
                 fov: float = ORBIT_FOV, turntable: bool = False):
        self.aspect, self.yaw, self.pitch, self.fov = aspect, yaw, pitch, fov
        self.margin = margin
        self.turntable = turntable
        self.ty = (1 - 2 * margin) * math.tan(math.radians(fov) / 2)
        self.tx = self.ty * aspect
        yaws = [yaw + 360.0 * k / TURNTABLE_YAWS for k in range(TURNTABLE_YAWS)] \
            if turntable else [yaw]
        self.bases = np.stack([orbit_basis(a, pitch)[1] for a in yaws])  # (K, 3, 3)
        # (3, 6K) linear functionals whose maxima limit a turntable's fit
        sx, uy, dz = self.bases[:, 0], self.bases[:, 1], self.bases[:, 2]
        self._keys = np.concatenate([sx + self.tx * dz, -sx + self.tx * dz, uy + self.ty * dz,
                                     -uy + self.ty * dz, dz, -dz]).T
        self._keys32 = self._keys.astype(np.float32)
        if not turntable:
            self._k12 = np.ascontiguousarray(self.support_keys().T, np.float32)  # (12, 3)
            self._fit_l1 = float(np.abs(self.support_keys()[:, :6]).sum(axis=0).max())
        self.lo = np.full(3, np.inf)
        self.hi = np.full(3, -np.inf)
        self._blocks: list[np.ndarray] = []  # turntable: kept per block reductions
        self._abcd = np.full(4, -np.inf)
        self._zr = np.array([np.inf, -np.inf])

    def add(self, pts: np.ndarray) -> None:
        """Add (N, 3) world-space points (any float dtype).

        float32 points are screened in float32 (one (N, 3) x (3, 6) product):
        only those within the product's rounding bound of a maximum are
        taken to float64, where the fit's maxima are computed exactly as
        over every point.
        """
        if pts.size == 0:
            return
        pts = pts.reshape(-1, 3)
        screen = pts.dtype == np.float32 and pts.shape[0] > 64 and not self.turntable
        if screen:
            # one (12, 3) x (3, N) float32 product: the 6 fit directions and the 6
            # axis directions (exact: a dot with a unit axis does not round)
            s = self._k12 @ pts.T
            mx = s.max(axis=1)
            lo, hi = -mx[9:12].astype(np.float64), mx[6:9].astype(np.float64)
        else:
            pts = np.asarray(pts, np.float64)
            lo, hi = pts.min(0), pts.max(0)
        self.lo = np.minimum(self.lo, lo)
        self.hi = np.maximum(self.hi, hi)
        if self.turntable:
            # Only the points extreme in x' +- tx z' or y' +- ty z' at some
            # angle can limit the fit (the target only shifts them all): keep
            # those, in sub-blocks, so memory stays bounded.
            # (float32 only picks the candidates; the fit uses them in float64)
            p32 = pts.astype(np.float32)
            for i in range(0, pts.shape[0], 16384):
                best = (p32[i:i + 16384] @ self._keys32).argmax(axis=0)
                self._blocks.append(pts[i + np.unique(best)])
            if len(self._blocks) > 8:  # the extremes of the extremes: at most 6K points
                kept = np.concatenate(self._blocks)
                self._blocks = [kept[np.unique((kept @ self._keys).argmax(axis=0))]]
            return
        if screen:
            # only points within the float32 rounding bound (3 eps |k|_1 max|p|,
            # widened) of a fit maximum go on, in float64
            tol = 1e-6 * self._fit_l1 * float(max(np.abs(lo).max(), np.abs(hi).max()))
            pts = pts[(s[:6] >= (mx[:6] - tol)[:, None]).any(axis=0)].astype(np.float64)
        q = pts @ self.bases[0].T
        x, y, z = q[:, 0], q[:, 1], q[:, 2]
        abcd = np.array([(x + self.tx * z).max(), (-x + self.tx * z).max(),
                         (y + self.ty * z).max(), (-y + self.ty * z).max()])
        self._abcd = np.maximum(self._abcd, abcd)
        self._zr = np.array([min(self._zr[0], z.min()), max(self._zr[1], z.max())])

    def support_keys(self) -> np.ndarray:
        """(3, K) float64 directions whose maxima over the points decide the fit.

        Points that are highest along none of these change neither the
        camera nor :meth:`bounds` (``animbake.rendering.fit`` keeps only the
        highest few along each).
        """
        axes = np.concatenate([np.eye(3), -np.eye(3)], axis=1)
        if self.turntable:
            return np.concatenate([self._keys, axes], axis=1)
        s, u, d = self.bases[0]
        fit = np.stack([s + self.tx * d, -s + self.tx * d, u + self.ty * d, -u + self.ty * d,
                        d, -d], axis=1)
        return np.concatenate([fit, axes], axis=1)

    @property
    def empty(self) -> bool:
        return not np.isfinite(self.lo).all()

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(3,), (3,) world box of every point added (a unit box when none)."""
        if self.empty:
            return -np.ones(3), np.ones(3)
        return self.lo.copy(), self.hi.copy()

    def camera(self, size: tuple[int, int], zoom: float = 1.0, distance: float | None = None,
               start: float = 0.0, period: float = 1.0) -> ShotCamera:
        """The fitted camera; ``zoom`` > 1 moves closer, ``distance`` overrides the fit."""
        lo, hi = self.bounds()
        extent = max(float(np.max(hi - lo)), 1e-6)
        if self.empty or float(np.max(hi - lo)) < 1e-9:  # nothing, or one point
            acc = FitAccumulator(self.aspect, self.yaw, self.pitch, self.margin, self.fov,
                                 self.turntable)
            acc.add(box_corners((lo + hi) / 2 - 1.0, (lo + hi) / 2 + 1.0))
            return acc.camera(size, zoom, distance, start, period)
        basis = self.bases[0]
        d = basis[2]
        if self.turntable:
            pts = np.concatenate(self._blocks)
            target = (lo + hi) / 2
            q = np.einsum("kij,nj->kni", self.bases, pts - target)
            need = np.maximum(q[..., 2] + np.abs(q[..., 0]) / self.tx,
                              q[..., 2] + np.abs(q[..., 1]) / self.ty)
            fit = float(need.max())
            zs = q[..., 2]
            zmin, zmax = float(zs.min()), float(zs.max())
            tz = 0.0
        else:
            a, b, c, dd = self._abcd
            cz = max((a + b) / (2 * self.tx), (c + dd) / (2 * self.ty))
            cx, cy = (a - b) / 2, (c - dd) / 2
            zmin, zmax = float(self._zr[0]), float(self._zr[1])
            tz = (zmin + zmax) / 2
            target = basis.T @ np.array([cx, cy, tz])
            fit = cz - tz
            zmin, zmax = zmin - tz, zmax - tz
        fit = max(fit, zmax + 1e-3 * extent)
        if distance is None:
            dist = fit / zoom
        else:
            dist = float(distance)
        eye = target + dist * d
        nearest, farthest = dist - zmax, dist - zmin
        near = max(nearest * 0.5, dist * 1e-3, extent * 1e-5) if nearest > 0 else \
            max(dist * 1e-3, extent * 1e-5)
        far = max(farthest * 1.5, near * 2) + extent * 0.1
        orbit = {"start": float(start), "period": float(period), "axis": [0.0, 1.0, 0.0]} \
            if self.turntable else None
        return ShotCamera(eye, target, basis[1].copy(), "perspective", self.fov, None,
                          float(near), float(far), (int(size[0]), int(size[1])), orbit)


def box_corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(8, 3) float64 corners of the box ``lo``..``hi``."""
    return np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])
                     for c in (lo[2], hi[2])], np.float64)


#: Orbit angles a turntable's distance is fitted over (every 10 degrees; the
#: margin absorbs what lies between them).
TURNTABLE_YAWS = 36
