"""Write rendered frames: PNG sequences, GIF/WebP/APNG, MP4, contact sheets.

Every file is written under a temporary name beside its target and renamed
when complete (:func:`animbake.fsutil.atomic_path`). Frames are encoded on
writer threads (:class:`EncodePool`) while the next ones render, and written
in frame order; at most ``defaults.ENCODE_QUEUE`` frames wait, so memory
stays flat whatever the frame count. Animated images are streamed to disk
frame by frame (GIF, WebP and APNG containers are written here, each frame
encoded by Pillow), never collected in memory. The bytes never depend on
thread timing and carry no timestamps.
"""

from __future__ import annotations

import collections
import io
import os
import struct
import subprocess
import zlib
from concurrent.futures import ThreadPoolExecutor
from fractions import Fraction

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .. import defaults
from ..errors import AnimbakeError, UsageError
from ..fsutil import atomic_path, check_output_path
from .frames import frame_name, frame_ranges, is_pattern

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


def _image(px: np.ndarray) -> Image.Image:
    return Image.fromarray(px, "RGBA")


def encode_png(px: np.ndarray, level: int = defaults.PNG_COMPRESSION) -> bytes:
    """(H, W, 4) uint8 RGBA -> PNG bytes (zlib ``level`` 0-9, no timestamp chunks)."""
    buf = io.BytesIO()
    _image(px).save(buf, format="PNG", compress_level=int(level))
    return buf.getvalue()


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

def spread_delays(n: int, fps: float, unit_ms: float) -> list[int]:
    """Per-frame delays in ``unit_ms`` units whose running sum stays on the true times.

    At 30 fps in 10 ms units: 3, 3, 4, 3, 3, 4, ... (the total stays right).
    """
    ticks = np.round(np.arange(n + 1) * (1000.0 / fps) / unit_ms)
    return [int(x) for x in np.diff(ticks)]


def gif_delay_note(fps: float) -> str | None:
    """What the report says when GIF's 10 ms delays cannot hold ``fps`` exactly."""
    ms = 1000.0 / fps
    if abs(ms / 10 - round(ms / 10)) < 1e-9:
        return None
    lo, hi = int(ms // 10) * 10, int(ms // 10) * 10 + 10
    return (f"GIF stores delays in 10 ms units: {fps:g} fps ({ms:.2f} ms a frame) is written as "
            f"alternating {lo} and {hi} ms delays that keep the total time right")


def check_gif_fps(fps: float) -> None:
    if 1000.0 / fps < 10.0 - 1e-9:
        raise UsageError(f"--fps {fps:g} with a .gif: GIF delays are whole 10 ms units, so "
                         "at most 100 fps (use .webp, .apng or .mp4)")


class _GifFrame:
    """One frame encoded by Pillow as a single-image GIF, split into its parts."""

    def __init__(self, data: bytes):
        if data[:3] != b"GIF":
            raise RuntimeError("Pillow did not write a GIF")
        packed = data[10]
        pos = 13
        table = b""
        if packed & 0x80:
            size = 3 << ((packed & 7) + 1)
            table, pos = data[pos:pos + size], pos + size
        self.transparent = None
        while True:
            b = data[pos]
            if b == 0x21:  # extension: keep only the transparency of a GCE
                label, pos = data[pos + 1], pos + 2
                first = True
                while data[pos]:
                    ln = data[pos]
                    if label == 0xF9 and first and data[pos + 1] & 1:
                        self.transparent = data[pos + 4]
                    first = False
                    pos += ln + 1
                pos += 1
            elif b == 0x2C:
                desc = bytearray(data[pos:pos + 10])
                pos += 10
                if desc[9] & 0x80:  # a local table of its own
                    size = 3 << ((desc[9] & 7) + 1)
                    table, pos = data[pos:pos + size], pos + size
                if not table:
                    raise RuntimeError("GIF frame without a colour table")
                bits = (len(table) // 3).bit_length() - 2
                desc[9] = 0x80 | (desc[9] & 0x40) | bits  # local table, keep interlace
                start = pos
                pos += 1  # LZW minimum code size
                while data[pos]:
                    pos += data[pos] + 1
                pos += 1
                self.image = bytes(desc) + table + data[start:pos]
                return
            else:
                raise RuntimeError(f"unexpected GIF block 0x{b:02x}")


def _encode_gif(px: np.ndarray) -> _GifFrame:
    buf = io.BytesIO()
    _image(px).save(buf, format="GIF")
    return _GifFrame(buf.getvalue())


def _encode_webp(px: np.ndarray) -> tuple[bytes, bool]:
    """One frame as WebP frame data (ALPH + VP8/VP8L chunks) and whether it has alpha."""
    buf = io.BytesIO()
    _image(px).save(buf, format="WEBP", lossless=False, quality=90, method=4)
    data = buf.getvalue()
    if data[:4] != b"RIFF" or data[8:12] != b"WEBP":
        raise RuntimeError("Pillow did not write a WebP")
    pos, keep, alpha = 12, [], False
    while pos + 8 <= len(data):
        tag = data[pos:pos + 4]
        size = struct.unpack("<I", data[pos + 4:pos + 8])[0]
        chunk = data[pos:pos + 8 + size + (size & 1)]
        if tag in (b"ALPH", b"VP8 ", b"VP8L"):
            keep.append(chunk)
            alpha |= tag in (b"ALPH", b"VP8L")
        pos += 8 + size + (size & 1)
    return b"".join(keep), alpha


def _png_chunks(data: bytes):
    pos = 8
    while pos < len(data):
        size = struct.unpack(">I", data[pos:pos + 4])[0]
        yield data[pos + 4:pos + 8], data[pos + 8:pos + 8 + size]
        pos += 12 + size


def _chunk(tag: bytes, body: bytes, png: bool = False) -> bytes:
    if png:
        return struct.pack(">I", len(body)) + tag + body + \
            struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)
    return tag + struct.pack("<I", len(body)) + body + (b"\0" if len(body) & 1 else b"")


class AnimatedWriter:
    """GIF / WebP / APNG at the frame rate, streamed to disk one frame at a time.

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
        if self.ext == ".gif":
            check_gif_fps(fps)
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
        unit = 10.0 if self.ext == ".gif" else 1.0
        self._delays = spread_delays(count or 0, fps, unit) if count else None
        self._alpha = False
        self._seq = 0
        self._ended = False

    def _delay(self, i: int) -> int:
        if self._delays is not None and i < len(self._delays):
            return self._delays[i]
        unit = 10.0 if self.ext == ".gif" else 1.0
        return spread_delays(i + 1, self.fps, unit)[i]

    def add(self, n: int, px: np.ndarray) -> None:
        if self.size is None:
            self.size = (px.shape[1], px.shape[0])
            try:
                self._header()
            except OSError as e:
                raise AnimbakeError(f"{self.path}: cannot write ({e.strerror})") from None
        enc = {".gif": _encode_gif, ".webp": _encode_webp}.get(self.ext)
        if enc is None:
            self.pool.submit(encode_png, self._write, px, self.level)
        else:
            self.pool.submit(enc, self._write, px)
        self.added += 1

    def _header(self) -> None:
        w, h = self.size
        f = self._f
        if self.ext == ".gif":
            f.write(b"GIF89a" + struct.pack("<HHBBB", w, h, 0, 0, 0))
            f.write(b"\x21\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00")  # loop forever
        elif self.ext == ".webp":
            # RIFF size and the alpha flag are patched at close
            f.write(b"RIFF\0\0\0\0WEBP")
            vp8x = struct.pack("<B3x", 0x02) + (w - 1).to_bytes(3, "little") + \
                (h - 1).to_bytes(3, "little")
            f.write(_chunk(b"VP8X", vp8x))
            f.write(_chunk(b"ANIM", struct.pack("<IH", 0, 0)))
        else:
            if self.count is None:
                raise RuntimeError("APNG needs the frame count up front")
            f.write(b"\x89PNG\r\n\x1a\n")

    def _write(self, enc) -> None:
        try:
            self._write_frame(enc)
        except OSError as e:
            raise AnimbakeError(f"{self.path}: cannot write ({e.strerror}); nothing was "
                                "written") from None

    def _write_frame(self, enc) -> None:
        i, f = self.done, self._f
        w, h = self.size
        if self.ext == ".gif":
            # 27.c Graphic Control Extension: disposal 2 (restore to background)
            packed = (2 << 2) | (1 if enc.transparent is not None else 0)
            f.write(struct.pack("<BBBBHBB", 0x21, 0xF9, 4, packed, self._delay(i),
                                enc.transparent or 0, 0))
            f.write(enc.image)
        elif self.ext == ".webp":
            data, alpha = enc
            self._alpha |= alpha
            head = (0).to_bytes(3, "little") * 2 + (w - 1).to_bytes(3, "little") + \
                (h - 1).to_bytes(3, "little") + self._delay(i).to_bytes(3, "little") + \
                bytes([0b10 | 0b1])  # do not blend, dispose to background
            f.write(_chunk(b"ANMF", head + data))
        else:
            chunks = list(_png_chunks(enc))
            if i == 0:
                f.write(_chunk(b"IHDR", dict(chunks)[b"IHDR"], True))
                f.write(_chunk(b"acTL", struct.pack(">II", self.count, 0), True))
            num, den = self._apng_delay()
            f.write(_chunk(b"fcTL", struct.pack(">IIIIIHHBB", self._seq, w, h, 0, 0, num, den,
                                                0, 0), True))
            self._seq += 1
            for tag, body in chunks:
                if tag != b"IDAT":
                    continue
                if i == 0:
                    f.write(_chunk(b"IDAT", body, True))
                else:
                    f.write(_chunk(b"fdAT", struct.pack(">I", self._seq) + body, True))
                    self._seq += 1
        self.done += 1

    def _apng_delay(self) -> tuple[int, int]:
        d = Fraction(1) / Fraction(self.fps).limit_denominator(1000)
        if d.numerator > 65535 or d.denominator > 65535:
            return int(round(1000 / self.fps)), 1000
        return d.numerator, d.denominator

    def close(self) -> list[str]:
        self.pool.drain()
        f = self._f
        try:
            if self.done == 0:
                raise AnimbakeError(f"{self.path}: no frame to write")
            if self.count is not None and self.done != self.count:
                raise RuntimeError(f"{self.done} frames written, {self.count} declared")
            if self.ext == ".gif":
                f.write(b"\x3b")
            elif self.ext == ".webp":
                end = f.tell()
                f.seek(4)
                f.write(struct.pack("<I", end - 8))
                if self._alpha:
                    f.seek(20)
                    f.write(bytes([0x02 | 0x10]))
            else:
                f.write(_chunk(b"IEND", b"", True))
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


class VideoWriter:
    """H.264 MP4 through imageio-ffmpeg's bundled ffmpeg.

    ffmpeg's exit status is checked and the file's MP4 boxes are read
    back (``ftyp``, ``moov`` and ``mdat`` present, sizes adding up to the
    file's length) before it is renamed into place; on a full disk nothing
    is left.
    """

    def __init__(self, path: str, fps: float, size: tuple[int, int], inputs=(),
                 count: int | None = None):
        try:
            import imageio_ffmpeg
        except ImportError:
            raise AnimbakeError("MP4 output needs imageio-ffmpeg: pip install "
                                "'animbake[video]'") from None
        w, h = size
        if w % 2 or h % 2:
            raise UsageError(f"--size {w}x{h}: H.264 needs even width and height")
        self.path, self.inputs, self.count, self.size = path, inputs, count, size
        self.added = 0
        self._ended = False
        try:
            exe = imageio_ffmpeg.get_ffmpeg_exe()
        except RuntimeError as e:
            raise AnimbakeError(f"{path}: no ffmpeg for MP4 output ({e})") from None
        self._ctx = atomic_path(path, inputs)
        self._tmp = self._ctx.__enter__()
        import tempfile
        self._log = tempfile.TemporaryFile()
        rate = Fraction(fps).limit_denominator(1001)
        cmd = [exe, "-y", "-nostdin", "-v", "error",
               "-f", "rawvideo", "-vcodec", "rawvideo", "-s", f"{w}x{h}", "-pix_fmt", "rgb24",
               "-r", f"{rate.numerator}/{rate.denominator}", "-i", "-", "-an",
               "-vcodec", "libx264", "-pix_fmt", "yuv420p", "-crf", "18",
               "-fflags", "+bitexact", "-flags:v", "+bitexact", "-map_metadata", "-1",
               "-movflags", "+faststart", "-f", "mp4", self._tmp]
        try:
            self._p = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                                       stderr=self._log)
        except OSError as e:
            self._ctx.__exit__(type(e), e, None)
            raise AnimbakeError(f"{path}: cannot run ffmpeg ({e.strerror})") from None

    def add(self, n: int, px: np.ndarray) -> None:
        rgb = px[..., :3]
        if px[..., 3].min() < 255:  # composite transparent renders on black
            a = px[..., 3:4].astype(np.float32) / 255
            rgb = (px[..., :3].astype(np.float32) * a).astype(np.uint8)
        try:
            self._p.stdin.write(np.ascontiguousarray(rgb).tobytes())
        except (BrokenPipeError, OSError):
            self._p.wait()
            raise AnimbakeError(f"{self.path}: the encoder stopped after {self.added} "
                                f"frame(s) ({self._ffmpeg_said()}); nothing was written") \
                from None
        self.added += 1

    def _ffmpeg_said(self) -> str:
        self._log.seek(0)
        lines = [ln.strip() for ln in self._log.read().decode(errors="replace").splitlines()
                 if ln.strip()]
        rc = self._p.returncode
        tail = "; ".join(lines[-2:]) if lines else "no message"
        return f"ffmpeg exit status {rc}: {tail}"

    def close(self) -> list[str]:
        try:
            try:
                self._p.stdin.close()
            except (BrokenPipeError, OSError):
                pass
            rc = self._p.wait()
            if rc != 0:
                raise AnimbakeError(f"{self.path}: the encoder failed ({self._ffmpeg_said()}); "
                                    "nothing was written")
            problem = check_mp4(self._tmp)
            if problem:
                raise AnimbakeError(f"{self.path}: the encoded file is incomplete ({problem}); "
                                    "nothing was written")
        except BaseException as e:
            self.abort(e)
            raise
        self._ended = True
        self._log.close()
        self._ctx.__exit__(None, None, None)
        return [self.path]

    def abort(self, exc) -> None:
        """Stop ffmpeg and drop the partial file; idempotent."""
        if self._ended:
            return
        self._ended = True
        try:
            if self._p.poll() is None:
                self._p.kill()
            self._p.wait()
        finally:
            self._log.close()
            self._ctx.__exit__(type(exc), exc, None)


def check_mp4(path: str) -> str | None:
    """None when the file's top-level MP4 boxes are whole; else what is wrong (ISO 14496-12)."""
    try:
        size = os.path.getsize(path)
        seen = []
        with open(path, "rb") as f:
            pos = 0
            while pos < size:
                f.seek(pos)
                head = f.read(16)
                if len(head) < 8:
                    return f"a box header is cut at byte {pos}"
                n, tag = struct.unpack(">I4s", head[:8])
                if n == 1:
                    if len(head) < 16:
                        return f"a box header is cut at byte {pos}"
                    n = struct.unpack(">Q", head[8:16])[0]
                elif n == 0:
                    n = size - pos
                if n < 8 or pos + n > size:
                    return f"box '{tag.decode('latin-1')}' at byte {pos} runs past the end"
                seen.append(tag)
                pos += n
    except OSError as e:
        return e.strerror
    for need in (b"ftyp", b"moov", b"mdat"):
        if need not in seen:
            return f"no '{need.decode()}' box"
    return None


def contact_sheet(path: str, frames: list[tuple[int, float, np.ndarray]], inputs=(),
                  columns: int | None = None, level: int = defaults.PNG_COMPRESSION) -> None:
    """Tile frames with their number and time printed under each."""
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
        tile = _image(px)
        sheet.alpha_composite(tile, (x, y))
        draw.text((x + 4, y + h + 2), f"frame {num}   t={t:.3f}s", fill=(230, 230, 230, 255),
                  font=font)
    write_bytes(path, encode_png(np.asarray(sheet), level), inputs)


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()
