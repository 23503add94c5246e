"""Vertex cache: world-space positions of every drawn primitive per frame.

Input -> output example::

    CesiumMan.glb --fps 30 --animation all
    -> times         (61,)          float64   0, 1/30, ..., 2.0
       node1_prim0   (61, 3273, 3)  float32   world-space positions

Layout (other tools compare against it; keep it exactly):

* ``times``: float64 seconds, frame k at ``start + k / fps`` for
  k = 0 .. ceil((end - start) * fps), the last clamped to ``end``.
* ``node{N}_prim{P}``: one array per primitive of every mesh drawn by the
  default scene (N = glTF node index holding the mesh, P = primitive
  index), float32, shape (frames, V, 3), V = that primitive's POSITION
  count in the original vertex order; positions after morphs and skinning.

Formats, by the path given to ``--vertices``: ``OUT.npz`` (one uncompressed
zip of .npy entries), ``DIR/`` (one .npy per array), ``OUT.usdc|.usda|.usd``
(a USD point cache, :mod:`animbake.baking.usd_cache`).

Streaming: frames are evaluated, deformed and written chunk by chunk
(``defaults.VERTEX_CHUNK_BYTES`` of positions per chunk), so memory holds
the model, one chunk and a fixed overhead, whatever the frame count. Before
any work the disk's free space and the memory one frame needs are checked.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation, active_clip, selection_times
from ..skin.deformer import make_deformer
from .cache_writers import NpyDirStream, NpzStream
from ..deformed import primitive_name
from ..fsutil import atomic_path, save_npz
from ..model import Model
from ..capacity import available_memory, disk_free, human


@dataclass
class VertexCacheOptions:
    """Options of :func:`bake_vertex_cache` / :func:`write_vertex_cache`."""

    #: Frames per second of the grid.
    fps: float = defaults.FPS
    #: ``INDEX``, ``NAME`` or ``all``.
    animation: str = defaults.ANIMATION
    #: First frame time in seconds (default 0).
    start: float | None = None
    #: Last frame time in seconds (default: the selection's largest key time).
    end: float | None = None
    #: ``cpu`` (the compiled deformer) or ``gpu`` (vertex shader + transform
    #: feedback); resolve ``auto`` first (:func:`animbake.gl.context.choose_device`).
    device: str = "cpu"
    #: ``lbs`` (linear blend skinning) or another method of skin/deformer.py.
    skinning: str = "lbs"
    #: Bytes of positions per chunk of frames (memory bound of the stream).
    chunk_bytes: int = defaults.VERTEX_CHUNK_BYTES
    #: Callback for warnings (e.g. influences the GPU path had to drop).
    warn: object = None


@dataclass
class VertexCacheReport:
    """What :func:`write_vertex_cache` wrote."""

    file: str
    format: str
    frames: int
    vertices: int
    primitives: int
    device: str
    bytes: int
    chunk_frames: int
    seconds: float
    names: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"file": self.file, "format": self.format, "frames": self.frames,
                "vertices": self.vertices, "primitives": self.primitives,
                "device": self.device, "bytes": self.bytes, "chunk_frames": self.chunk_frames,
                "seconds": self.seconds}


def cache_format(path: str) -> str:
    """``npz``, ``npy`` (a folder: the path ends with a separator or is one) or ``usd``."""
    low = path.lower()
    named = low.endswith((".npz", ".usdc", ".usda", ".usd"))
    if os.path.isdir(path) and named and not path.endswith(("/", os.sep)):
        # a folder named like a file: never silently a folder cache inside it
        raise AnimbakeError(f"--vertices {path}: is an existing folder; remove it, or write "
                         f"{path}/ for a folder cache (one .npy per array)")
    if path.endswith(("/", os.sep)) or os.path.isdir(path):
        return "npy"
    if low.endswith(".npz"):
        return "npz"
    if low.endswith((".usdc", ".usda", ".usd")):
        return "usd"
    raise UsageError(f"--vertices {path}: write OUT.npz, a folder DIR/ (one .npy per array) "
                     "or OUT.usdc|.usda|.usd")


def check_npz_path(option: str, path: str) -> None:
    """Refuse an .npz output (``--poses``) with another extension."""
    if not path.lower().endswith(".npz"):
        raise UsageError(f"{option} {path}: write an .npz file")


def write_npz(path: str, arrays: dict[str, np.ndarray], inputs: tuple[str, ...] = ()) -> None:
    """Write arrays to ``path`` (.npz, uncompressed) atomically."""
    with atomic_path(path, inputs) as tmp:
        save_npz(tmp, arrays)  # fixed zip timestamps: the same arrays, the same bytes


def drawn_primitives(model: Model) -> list[tuple]:
    """(instance, primitive index, name, vertex count) of every drawn primitive."""
    out = []
    for inst in model.instances():
        for p, prim in enumerate(model.meshes[inst.mesh].primitives):
            out.append((inst, p, primitive_name(inst, p), prim.vertex_count))
    return out


def bake_vertex_cache(model: Model, opts: VertexCacheOptions,
                      times: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The whole vertex cache in memory (see module doc); for small jobs and
    tests -- :func:`write_vertex_cache` streams to disk in bounded memory.
    ``times`` (F,) float64 replaces the options' frame grid."""
    if times is None:
        times = selection_times(model, opts.animation, opts.fps, opts.start, opts.end)
    ev = Evaluation.create(model, opts.animation, times)
    out: dict[str, np.ndarray] = {"times": times}
    with make_deformer(opts.device, model, opts.skinning, opts.warn) as d:
        for inst, prims in d.deform(ev, normals=False):
            for p, x in enumerate(prims):
                out[primitive_name(inst, p)] = np.ascontiguousarray(x.positions, np.float32)
    return out


def write_vertex_cache(model: Model, opts: VertexCacheOptions, path: str,
                       inputs: tuple[str, ...] = ()) -> VertexCacheReport:
    """Evaluate, deform and write the vertex cache to ``path``, chunk by chunk.

    Raises
    ------
    AnimbakeError
        Before any work: when the disk cannot hold the output, or one frame
        needs more memory than is available (each message gives the size
        needed and what to change).
    """
    t0 = time.perf_counter()
    fmt = cache_format(path)
    times = selection_times(model, opts.animation, opts.fps, opts.start, opts.end)
    clip, overrides = active_clip(model, opts.animation)
    prims = drawn_primitives(model)
    if not prims:
        raise AnimbakeError(f"--vertices {path}: the default scene draws no mesh")
    f = int(times.size)
    frame_bytes = sum(v * 12 for *_, v in prims)
    arrays = [("times", (f,), "<f8")] + [(n, (f, v, 3), "<f4") for _, _, n, v in prims]
    mem = _check_capacity(model, path, fmt, prims, arrays, f, frame_bytes)
    budget = max(1, int(opts.chunk_bytes))
    if mem is not None:
        budget = min(budget, mem // 3)
    chunk = max(1, min(f, budget // max(1, frame_bytes)))
    Writer = _writer_class(fmt)
    # two sets of chunk buffers: the writer thread stores chunk i (CRC, write)
    # while the deformer fills chunk i + 1 on the other cores
    bufsets = [{n: np.empty((chunk, v, 3), np.float32) for _, _, n, v in prims}
               for _ in range(2 if f > chunk else 1)]
    try:
        written = _write_chunks(model, opts, (clip, overrides),
                                lambda: Writer(path, arrays, inputs), fmt, prims, times, bufsets)
    except MemoryError:
        raise AnimbakeError(
            f"--vertices {path}: out of memory with chunks of {chunk} frames "
            f"({human(chunk * frame_bytes)}); {human(mem) if mem is not None else 'unknown'} "
            "was available at the start") from None
    return VertexCacheReport(path, fmt, f, frame_bytes // 12, len(prims), opts.device,
                             int(written), chunk, time.perf_counter() - t0,
                             [n for _, _, n, _ in prims])


def _check_capacity(model: Model, path: str, fmt: str, prims: list, arrays: list, f: int,
                    frame_bytes: int) -> int | None:
    """Refuse, before any work, a cache the disk cannot hold or a frame the memory
    cannot; returns the available memory in bytes (None: unknown).

    ``prims`` are :func:`drawn_primitives`' rows, ``arrays`` the stream's (name,
    shape, dtype) list, ``f`` frames of ``frame_bytes`` (float32 positions)."""
    need = f * frame_bytes + f * 8 + 4096 * len(arrays)
    if fmt == "usd":
        from .usd_cache import estimate_bytes  # pxr (animbake[usd]) only when asked for
        need = estimate_bytes(model, prims, f, os.path.splitext(path)[1])
    free, where = disk_free(path)
    if need > free:
        raise AnimbakeError(
            f"--vertices {path}: the cache needs {human(need)} ({f} frames x "
            f"{frame_bytes // 12} vertices) and {where} has {human(free)} free; bake fewer "
            "frames (--fps, --start/--end) or write to a disk with room")
    # one frame of output plus the deformer's working set (morphed inputs,
    # matrices: about as much again) must fit, else nothing can be done
    mem = available_memory()
    per_frame = 2 * frame_bytes + 1
    if mem is not None and per_frame > mem:
        raise AnimbakeError(
            f"--vertices {path}: one frame needs {human(per_frame)} of memory and "
            f"{human(mem)} is available; bake fewer primitives or use a machine with more "
            "memory")
    return mem


def _writer_class(fmt: str):
    """The stream class of a cache format: ``npz``, ``npy`` (a folder) or ``usd``."""
    if fmt == "npz":
        return NpzStream
    if fmt == "npy":
        return NpyDirStream
    from .usd_cache import UsdStream  # pxr (animbake[usd]) only when asked for
    return UsdStream


def _write_chunks(model: Model, opts: VertexCacheOptions, clip_overrides: tuple, open_stream,
                  fmt: str, prims: list, times: np.ndarray, bufsets: list[dict]) -> int:
    """Deform ``times`` ((F,) float64) a chunk of frames at a time into the stream
    ``open_stream()`` makes (a :func:`_writer_class` stream, made once the deformer
    is ready); returns the bytes written.

    ``bufsets``: one or two dicts primitive name -> (chunk, V, 3) float32
    buffer; with two, the writer thread stores chunk i while the deformer
    fills chunk i + 1 into the other set.
    """
    f = int(times.size)
    clip, overrides = clip_overrides
    chunk = next(iter(bufsets[0].values())).shape[0]

    def store(a, items):
        for name, pos, nrm in items:
            w.write(name, a, pos)
            if nrm is not None:
                w.write_normals(name, a, nrm)

    with make_deformer(opts.device, model, opts.skinning, opts.warn) as d, \
            open_stream() as w, \
            ThreadPoolExecutor(1, thread_name_prefix="animbake-write") as pool:
        if fmt == "usd":
            w.setup(model, prims, times, opts.fps)
        w.write("times", 0, times)
        pending = None
        for i, a in enumerate(range(0, f, chunk)):
            b = min(f, a + chunk)
            ev = Evaluation.from_clip(model, clip, times[a:b], overrides)
            views = {n: buf[:b - a] for n, buf in bufsets[i % len(bufsets)].items()}
            items = [(primitive_name(inst, p), x.positions, x.normals)
                     for inst, res in d.deform(ev, normals=fmt == "usd", out=views)
                     for p, x in enumerate(res)]
            if pending is not None:
                pending.result()  # chunk i - 1 stored: its buffers are free again
            pending = pool.submit(store, a, items)
        if pending is not None:
            pending.result()
        return w.total_bytes()
