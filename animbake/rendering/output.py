"""Write rendered frames: PNG sequences, GIF/WebP/APNG, MP4, contact sheets.

Every file is written under a temporary name beside its target and renamed
when complete (:func:`animbake.fsutil.atomic_path`). Frames are encoded on
writer threads (:class:`EncodePool`) while the next ones render, and written
in frame order; at most ``defaults.ENCODE_QUEUE`` frames wait, so memory
stays flat whatever the frame count. Animated images are streamed to disk
frame by frame (the GIF, WebP and APNG containers are :mod:`.muxers`, each
frame encoded by Pillow; MP4 is :mod:`.video`), never collected in memory.
The bytes never depend on thread timing and carry no timestamps.
"""

from __future__ import annotations

import collections
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from PIL import Image

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..fsutil import atomic_path, check_output_path
from .frames import frame_name, frame_ranges, is_pattern
from .muxers import check_gif_fps, encode_png, gif_delay_note, image, muxer  # noqa: F401
from .video import VideoWriter, check_mp4  # noqa: F401  (re-exported: one import for writers)

ANIMATED = (".gif", ".webp", ".apng")
VIDEO = (".mp4",)
STILL = (".png",)


def output_kind(path: str, frames: int) -> str:
    """'sequence', 'still', 'animated' or 'video' for an output path."""
    ext = os.path.splitext(path)[1].lower()
    if ext in ANIMATED or ext in VIDEO:
        if is_pattern(path):
            raise UsageError(f"-o {path}: a frame-number pattern (#### or %d) names a PNG "
                             f"sequence; {ext} is one file holding every frame")
        return "animated" if ext in ANIMATED else "video"
    if ext in STILL:
        if is_pattern(path):
            return "sequence"
        if frames == 1:
            return "still"
        raise UsageError(f"-o {path}: {frames} frames need a pattern such as "
                            f"{os.path.splitext(path)[0]}_####.png (or one --time)")
    raise UsageError(f"-o {path}: unknown output type '{ext}' "
                        "(use .png, a #### .png pattern, .gif, .webp, .apng or .mp4)")


def write_bytes(path: str, data: bytes, inputs=()) -> None:
    with atomic_path(path, inputs) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)


class EncodePool:
    """Run ``encode(*args)`` on writer threads; hand results to ``sink`` in submit order.

    At most ``queue`` submissions wait; ``submit`` blocks (handing finished
    results on) beyond that, so memory stays flat. ``threads`` 0 encodes
    inline.
    """

    def __init__(self, threads: int = defaults.ENCODE_THREADS,
                 queue: int = defaults.ENCODE_QUEUE):
        self._ex = ThreadPoolExecutor(threads, thread_name_prefix="encode") if threads > 0 \
            else None
        self._queue = max(1, queue)
        self._pending: collections.deque = collections.deque()

    def submit(self, encode, sink, *args) -> None:
        if self._ex is None:
            sink(encode(*args))
            return
        self._pending.append((self._ex.submit(encode, *args), sink))
        while len(self._pending) > self._queue:
            self._pop()

    def _pop(self) -> None:
        fut, sink = self._pending.popleft()
        sink(fut.result())

    def drain(self) -> None:
        while self._pending:
            self._pop()

    def close(self) -> None:
        """Drop what is still queued (after a failure) and stop the threads."""
        for fut, _ in self._pending:
            fut.cancel()
        self._pending.clear()
        if self._ex is not None:
            self._ex.shutdown(wait=True)
            self._ex = None


class SequenceWriter:
    """One PNG per frame, named by the pattern; frames written in order."""

    def __init__(self, pattern: str, inputs=(), level: int = defaults.PNG_COMPRESSION,
                 pool: EncodePool | None = None, total: int | None = None):
        self.pattern, self.inputs, self.level = pattern, inputs, level
        self.pool = pool or EncodePool(0)
        self.total = total
        self.written: list[str] = []
        self.frames: list[int] = []
        self._write_failed = False

    def add(self, n: int, px: np.ndarray) -> None:
        self.pool.submit(encode_png, lambda data, n=n: self._write(n, data), px, self.level)

    def _write(self, n: int, data: bytes) -> None:
        p = frame_name(self.pattern, n)
        try:
            write_bytes(p, data, self.inputs)
        except BaseException:
            self._write_failed = True  # no more writes: the frames on disk stay a prefix
            raise
        self.written.append(p)
        self.frames.append(n)

    def close(self) -> list[str]:
        self.pool.drain()
        return self.written

    def abort(self, exc) -> None:
        """After a failure: write the frames already rendered (a farm resumes after them)."""
        if isinstance(exc, Exception) and not self._write_failed:
            try:
                self.pool.drain()
            except Exception:  # the disk is full, say: what is on disk is reported
                pass
        self.pool.close()

    def written_note(self) -> str:
        """Which frames are on disk (for the error line of a failed sequence)."""
        total = f" of {self.total}" if self.total else ""
        if not self.frames:
            return f"no frame{total} was written"
        return (f"frames {frame_ranges(self.frames)} ({len(self.frames)}{total}) were written "
                f"to {self.pattern}, the rest were not")


# -- animated images, streamed --------------------------------------------------

class AnimatedWriter:
    """GIF / WebP / APNG at the frame rate, streamed to disk one frame at a time.

    The container bytes are written by the format's muxer
    (:mod:`animbake.rendering.muxers`); this class streams encoded frames in
    order into a temporary file renamed into place when complete.

    Parameters
    ----------
    path : output file (.gif, .webp or .apng)
    fps : frames per second
    count : number of frames that will be added (APNG declares it up front)
    """

    def __init__(self, path: str, fps: float, inputs=(), count: int | None = None,
                 pool: EncodePool | None = None, level: int = defaults.PNG_COMPRESSION):
        check_output_path(path, inputs)
        self.path, self.fps, self.inputs, self.level = path, fps, inputs, level
        self.ext = os.path.splitext(path)[1].lower()
        self.mux = muxer(self.ext, fps, count, level)
        self.count = count
        self.pool = pool or EncodePool(0)
        self.added = 0
        self.done = 0
        self.size: tuple[int, int] | None = None
        self._ctx = atomic_path(path, inputs)
        self._tmp = self._ctx.__enter__()
        try:
            self._f = open(self._tmp, "wb")
        except OSError as e:
            self._ctx.__exit__(type(e), e, None)
            raise AnimbakeError(f"{path}: cannot write ({e.strerror})") from None
        self._ended = False

    def add(self, n: int, px: np.ndarray) -> None:
        if self.size is None:
            self.size = (px.shape[1], px.shape[0])
            try:
                self.mux.header(self._f, self.size)
            except OSError as e:
                raise AnimbakeError(f"{self.path}: cannot write ({e.strerror})") from None
        self.pool.submit(self.mux.encode, self._write, px)
        self.added += 1

    def _write(self, enc) -> None:
        try:
            self.mux.frame(self._f, self.done, enc)
        except OSError as e:
            raise AnimbakeError(f"{self.path}: cannot write ({e.strerror}); nothing was "
                                "written") from None
        self.done += 1

    def close(self) -> list[str]:
        self.pool.drain()
        f = self._f
        try:
            if self.done == 0:
                raise AnimbakeError(f"{self.path}: no frame to write")
            if self.count is not None and self.done != self.count:
                raise RuntimeError(f"{self.done} frames written, {self.count} declared")
            self.mux.end(f)
            f.flush()
            os.fsync(f.fileno())
            f.close()
        except OSError as e:
            e = AnimbakeError(f"{self.path}: cannot write ({e.strerror}); nothing was written")
            self.abort(e)
            raise e from None
        except BaseException as e:
            self.abort(e)
            raise
        self._ended = True
        self._ctx.__exit__(None, None, None)
        return [self.path]

    def abort(self, exc) -> None:
        """Drop the partial file (the error being raised says why); idempotent."""
        self.pool.close()
        if self._ended:
            return
        self._ended = True
        if not self._f.closed:
            try:
                self._f.close()
            except OSError:  # flushing onto the full disk: the file is dropped anyway
                pass
        self._ctx.__exit__(type(exc), exc, None)


def contact_sheet(path: str, frames: list[tuple[int, float, np.ndarray]], inputs=(),
                  columns: int | None = None, level: int = defaults.PNG_COMPRESSION) -> None:
    """Tile frames with their number and time printed under each."""
    # PIL's drawing and font modules load here, not at import: ~20 ms of every
    # render's start-up, for contact sheets only
    from PIL import ImageDraw
    n = len(frames)
    cols = columns or max(1, int(np.ceil(np.sqrt(n))))
    rows = -(-n // cols)
    h, w = frames[0][2].shape[:2]
    label = max(14, h // 14)
    font = _font(label - 4)
    sheet = Image.new("RGBA", (cols * w, rows * (h + label)), (20, 20, 22, 255))
    draw = ImageDraw.Draw(sheet)
    for i, (num, t, px) in enumerate(frames):
        x, y = (i % cols) * w, (i // cols) * (h + label)
        tile = image(px)
        sheet.alpha_composite(tile, (x, y))
        draw.text((x + 4, y + h + 2), f"frame {num}   t={t:.3f}s", fill=(230, 230, 230, 255),
                  font=font)
    write_bytes(path, encode_png(np.asarray(sheet), level), inputs)


def _font(size: int):
    from PIL import ImageFont  # with ImageDraw, for contact sheets only
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()
