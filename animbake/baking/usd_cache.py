"""USD point cache: ``bake --vertices OUT.usdc|.usda|.usd``.

Layout of the stage::

    /Root                         Xform, the default prim
      /<NodeName>                 Xform named after the glTF node (made a valid,
                                  unique identifier; unnamed nodes: node<N>)
        /prim<P>                  Mesh: one per drawn primitive
            faceVertexCounts, faceVertexIndices   static topology (triangles)
            points                time-sampled, world space (float3)
            normals               time-sampled, vertex interpolation (when NORMAL)
            primvars:st           static TEXCOORD_0 as (u, 1 - v), vertex interpolation
            primvars:st1, st2 ..  TEXCOORD_1, TEXCOORD_2 .. the same way
            primvars:displayColor     static COLOR_0 (RGB, linear as in glTF), vertex
            primvars:displayOpacity   static COLOR_0 alpha, vertex (when not all 1)
            extent                time-sampled
            customData            animbake:name = node<N>_prim<P> (the .npz key),
                                  animbake:node = N, animbake:primitive = P

Time codes: ``timeCodesPerSecond`` = ``framesPerSecond`` = fps; frame k of
the grid is time code ``start * fps + k`` exactly (:func:`time_codes`), so a
clip of 545 frames ends at 545, not at the float32 key time times fps
(544.99998); a last frame the clip's end clamps off the grid keeps its own
time (``t * fps``). ``startTimeCode``/``endTimeCode`` are the first and last frame. ``upAxis`` Y and ``metersPerUnit`` 1, as in
glTF (3.4). Triangle strips and fans become triangles; points and lines
have points and no faces.

Streaming: a ``.usdc`` (and ``.usd``, which is written as crate) layer is
saved after every chunk; crate saves append, so memory stays bounded. A
``.usda`` layer is text and is held in memory until the end.

Needs the ``usd-core`` package (``pip install 'animbake[usd]'``).
"""

from __future__ import annotations

import os
import re

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from ..fsutil import PendingFiles
from ..capacity import check_library_fits
from ..text import printable, shorten
from .cache_writers import CommitOnExit

#: Bytes pxr adds to a layer's name for its own sibling temporary file when it
#: saves (TfSafeOutputFile), kept free of the temporary name's length.
PXR_TEMP_EXTRA = 32

#: Bytes of samples set between two saves of a crate layer.
SAVE_BYTES = 64 << 20


#: What the address-space probe runs after importing pxr: a stage with a mesh
#: (loads the schema plugins, as :class:`UsdStream` does).
_PXR_EXERCISE = ("from pxr import Usd, UsdGeom, Vt\n"
                 "s = Usd.Stage.CreateInMemory()\n"
                 "m = UsdGeom.Mesh.Define(s, '/m')\n"
                 "m.CreatePointsAttr().Set(Vt.Vec3fArray(8), 0.0)\n"
                 "s.GetRootLayer().ExportToString()")


def _pxr(path: str):
    """The pxr modules, imported in a guarded step: a missing package, or one
    that cannot load (no memory under ``ulimit -v``), is one error line."""
    # pxr crashes (SIGSEGV) when it runs out of address space while loading
    check_library_fits("pxr.Usd", f"--vertices {path}: the USD library", _PXR_EXERCISE)
    try:
        from pxr import Sdf, Tf, Usd, UsdGeom, Vt
    except ImportError as e:
        why = "" if isinstance(e, ModuleNotFoundError) else \
            f"; it is there but cannot be loaded ({shorten(printable(e), 160)})"
        raise AnimbakeError(f"--vertices {path}: USD output needs the usd-core package "
                            f"(pip install 'animbake[usd]'){why}") from None
    except MemoryError:
        raise AnimbakeError(f"--vertices {path}: not enough memory to load the USD "
                            "library") from None
    except Exception as e:  # pxr's own start-up failures (Tf errors, plugin registry)
        raise AnimbakeError(f"--vertices {path}: the USD library cannot be loaded "
                            f"({type(e).__name__}: {shorten(printable(e), 200)})") from None
    return Sdf, Tf, Usd, UsdGeom, Vt


def _usd_error(path: str, e: BaseException) -> AnimbakeError:
    """pxr's write failure (a Tf.ErrorException of many lines) as one short line."""
    text = " ".join(str(e).split())
    # pxr's lines: "Error in 'FUNC' at line N in file F : 'MESSAGE'"; the first one says why
    m = re.search(r"in file \S+ : '([^']*)'", text)
    why = m.group(1) if m else text
    return AnimbakeError(f"{path}: cannot write the USD layer ({shorten(printable(why), 160)})")


def time_codes(times: np.ndarray, fps: float) -> np.ndarray:
    """(F,) float64 USD time codes of the frame grid ``times`` (seconds) at ``fps``.

    Frame k is ``first + k`` (``first`` = ``times[0] * fps``, a whole number when
    it is one within rounding): the time codes of a frame-based DCC. A frame
    whose time is off that grid by more than the float32 rounding of key times
    (``defaults.FRAME_COUNT_EPS`` plus 2^-22 of the span, as :func:`frame_times`
    counts frames), such as a clip end between two frames, keeps ``t * fps``.
    """
    t = np.asarray(times, np.float64)
    exact = t * fps
    if exact.size == 0:
        return exact
    eps = defaults.FRAME_COUNT_EPS + max(abs(float(exact[-1] - exact[0])), 1.0) * 2.0 ** -22
    first = float(exact[0])
    if abs(first - round(first)) <= eps:
        first = float(round(first))
    grid = first + np.arange(t.size, dtype=np.float64)
    return np.where(np.abs(exact - grid) <= eps, grid, exact)


def triangles(prim) -> np.ndarray | None:
    """(T, 3) int32 triangle vertex indices of a primitive (3.7.2.1 modes 4-6),
    or None for points and lines."""
    v = prim.vertex_count
    idx = np.arange(v, dtype=np.int64) if prim.indices is None else \
        np.asarray(prim.indices, np.int64)
    if prim.mode == 4:
        n = idx.size // 3
        return idx[:3 * n].reshape(n, 3).astype(np.int32)
    if prim.mode == 5:   # strip: keep the winding of every other triangle
        if idx.size < 3:
            return np.zeros((0, 3), np.int32)
        k = np.arange(idx.size - 2)
        even = k % 2 == 0
        t = np.stack([idx[k], np.where(even, idx[k + 1], idx[k + 2]),
                      np.where(even, idx[k + 2], idx[k + 1])], 1)
        return t.astype(np.int32)
    if prim.mode == 6:   # fan
        if idx.size < 3:
            return np.zeros((0, 3), np.int32)
        k = np.arange(1, idx.size - 1)
        return np.stack([np.full(k.size, idx[0]), idx[k], idx[k + 1]], 1).astype(np.int32)
    return None


#: Bytes of one float32 in a .usda layer: printed with up to 9 significant
#: digits, a sign, a point, an exponent sometimes and ", " between values.
USDA_FLOAT_BYTES = 16


def estimate_bytes(model, prims, frames: int, ext: str = ".usdc") -> int:
    """Bytes a USD cache of ``prims`` over ``frames`` frames needs, about.

    Per frame and vertex: the points, the normals when the primitive has
    them; the extent per frame; the static topology and ``st``. A ``.usda``
    layer is text: each float takes :data:`USDA_FLOAT_BYTES` instead of 4,
    and each time sample its own line.
    """
    text = ext.lower() == ".usda"
    fb = USDA_FLOAT_BYTES if text else 4
    n = 0
    for inst, p, _, v in prims:
        prim = model.meshes[inst.mesh].primitives[p]
        per = v * 3 * fb * (2 if prim.normals is not None else 1) + 6 * fb + \
            (96 if text else 64)
        idx = prim.indices.size if prim.indices is not None else v
        static = idx * (12 if text else 4) + v * 2 * fb * (1 if prim.texcoords else 0)
        n += frames * per + static + 1024
    return n + 65536


class UsdStream(CommitOnExit):
    """Writer of the USD point cache (same calls as the npz/npy streams, plus
    :meth:`setup` and :meth:`write_normals`)."""

    def __init__(self, path: str, arrays, inputs=()):
        self.Sdf, self.Tf, self.Usd, self.UsdGeom, self.Vt = _pxr(path)
        self.path = path
        # pxr creates the layer file itself: the name is reserved, not created
        self.pending = PendingFiles([path], inputs, create=False, reserve=PXR_TEMP_EXTRA)
        self.tmp = self.pending.tmps[0]
        self.crate = not self.tmp.lower().endswith(".usda")
        try:
            self.stage = self.Usd.Stage.CreateNew(self.tmp)
        except Exception as e:  # Tf.ErrorException
            self.pending.abort()
            raise _usd_error(path, e) from None
        if self.stage is None:
            self.pending.abort()
            raise AnimbakeError(f"{path}: cannot create a USD stage")
        self.meshes: dict = {}
        self.unsaved = 0
        self.tc = None

    def setup(self, model, prims, times: np.ndarray, fps: float) -> None:
        """Define the prims and their static data."""
        st, UsdGeom, Vt = self.stage, self.UsdGeom, self.Vt
        self.tc = time_codes(times, fps)
        st.SetTimeCodesPerSecond(fps)
        st.SetFramesPerSecond(fps)
        st.SetStartTimeCode(float(self.tc[0]))
        st.SetEndTimeCode(float(self.tc[-1]))
        UsdGeom.SetStageUpAxis(st, UsdGeom.Tokens.y)
        UsdGeom.SetStageMetersPerUnit(st, 1.0)
        root = UsdGeom.Xform.Define(st, "/Root")
        st.SetDefaultPrim(root.GetPrim())
        names: dict[int, str] = {}
        used: set = set()
        for inst, p, key, v in prims:
            if inst.node not in names:
                raw = model.rig.names[inst.node]
                base = self.Tf.MakeValidIdentifier(raw) if raw else f"node{inst.node}"
                name, k = base, 1
                while name in used:
                    k += 1
                    name = f"{base}_{k}"
                used.add(name)
                names[inst.node] = name
                UsdGeom.Xform.Define(st, f"/Root/{name}")
            prim = model.meshes[inst.mesh].primitives[p]
            mesh = UsdGeom.Mesh.Define(st, f"/Root/{names[inst.node]}/prim{p}")
            mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)
            tri = triangles(prim)
            if tri is None:
                tri = np.zeros((0, 3), np.int32)
            mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(
                np.full(tri.shape[0], 3, np.int32)))
            mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(tri.reshape(-1)))
            self._primvars(mesh, prim)
            nattr = None
            if prim.normals is not None:
                nattr = mesh.CreateNormalsAttr()
                mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
            p_ = mesh.GetPrim()
            p_.SetCustomDataByKey("animbake:name", key)
            p_.SetCustomDataByKey("animbake:node", int(inst.node))
            p_.SetCustomDataByKey("animbake:primitive", int(p))
            self.meshes[key] = (mesh.CreatePointsAttr(), nattr, mesh.CreateExtentAttr())

    def _primvars(self, mesh, prim) -> None:
        """Static per-vertex primvars: every TEXCOORD_n (``st``, ``st1``, ..) and
        COLOR_0 (``displayColor``, ``displayOpacity``), vertex interpolation (one
        value per point, as glTF attributes are)."""
        UsdGeom, Vt, Sdf = self.UsdGeom, self.Vt, self.Sdf
        api = UsdGeom.PrimvarsAPI(mesh)
        for k, tc in enumerate(prim.texcoords):
            uv = np.asarray(tc, np.float32).copy()
            uv[:, 1] = 1.0 - uv[:, 1]  # glTF v runs down the image, USD t up
            pv = api.CreatePrimvar("st" if k == 0 else f"st{k}",
                                   Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex)
            pv.Set(Vt.Vec2fArray.FromNumpy(uv))
        if prim.colors is not None:
            c = np.ascontiguousarray(prim.colors, np.float32)
            # glTF 3.7.2.1: COLOR_0 is linear RGB(A), as USD's displayColor
            pv = mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.vertex)
            pv.Set(Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(c[:, :3])))
            if c.shape[1] == 4 and (c[:, 3] != 1).any():
                pv = mesh.CreateDisplayOpacityPrimvar(UsdGeom.Tokens.vertex)
                pv.Set(Vt.FloatArray.FromNumpy(np.ascontiguousarray(c[:, 3])))

    def write(self, name: str, frame: int, a: np.ndarray) -> None:
        """Positions (F', V, 3) float32 of frames ``frame ..`` (``times`` is the time codes)."""
        if name == "times":
            return
        pts, _, ext = self.meshes[name]
        Vt = self.Vt
        for k in range(a.shape[0]):
            tc = float(self.tc[frame + k])
            x = np.ascontiguousarray(a[k], np.float32)
            pts.Set(Vt.Vec3fArray.FromNumpy(x), tc)
            if x.shape[0]:
                ext.Set(Vt.Vec3fArray.FromNumpy(np.stack([x.min(0), x.max(0)])), tc)
        self._count(a.nbytes)

    def write_normals(self, name: str, frame: int, n: np.ndarray) -> None:
        _, nattr, _ = self.meshes[name]
        if nattr is None:
            return
        for k in range(n.shape[0]):
            nattr.Set(self.Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(n[k], np.float32)),
                      float(self.tc[frame + k]))
        self._count(n.nbytes)

    def _count(self, nbytes: int) -> None:
        self.unsaved += nbytes
        if self.crate and self.unsaved >= SAVE_BYTES:
            self._save()

    def _save(self) -> None:
        try:
            ok = self.stage.GetRootLayer().Save()
        except Exception as e:  # Tf.ErrorException: a full disk, say
            raise _usd_error(self.path, e) from None
        if not ok:
            raise AnimbakeError(f"{self.path}: cannot write the USD layer")
        self.unsaved = 0

    def total_bytes(self) -> int:
        return os.path.getsize(self.tmp) if os.path.exists(self.tmp) else 0

    def commit(self) -> None:
        try:
            self._save()
            self.stage = None
            self.pending.publish()
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        self.stage = None
        self.pending.abort()
