"""The three animated-image containers: GIF, WebP and APNG, written frame by frame.

Each muxer encodes one frame (:meth:`encode`, run on a writer thread: Pillow
for GIF and WebP, :func:`encode_png` for APNG), then writes the container's
header, per-frame chunks and trailer to an open binary file, in frame order. The streaming, the atomic rename
and the writer threads are :class:`animbake.rendering.output.AnimatedWriter`'s.

Input -> output example (GIF at 12 fps, two 64x48 frames)::

    m = GifMuxer(fps=12)
    m.header(f, (64, 48)); m.frame(f, 0, m.encode(px0)); m.frame(f, 1, m.encode(px1))
    m.end(f)     # -> GIF89a, NETSCAPE loop, 2 x (GCE + image), trailer 0x3b
"""

from __future__ import annotations

import io
import struct
import zlib
from fractions import Fraction

import numpy as np
from PIL import Image

from .. import defaults
from ..errors import UsageError


def image(px: np.ndarray) -> Image.Image:
    """(H, W, 4) uint8 RGBA as a Pillow image (no copy)."""
    return Image.fromarray(px, "RGBA")


PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def encode_png(px: np.ndarray, level: int = defaults.PNG_COMPRESSION) -> bytes:
    """(H, W, 4) uint8 RGBA -> PNG bytes: 8-bit RGBA (colour type 6), every row
    filtered with "Up" (PNG spec 9.2, filter type 2), one IDAT compressed at zlib
    ``level`` 0-9, and no other chunks (no timestamps: the same frame, the same bytes).

    A rendered frame changes little from row to row, so the one vectorised
    subtraction of "Up" compresses within ~3% of libpng's per-row adaptive
    choice (Pillow's), in 30-45% less time (benchmarks/bench_render.py); zlib
    releases the GIL, so the writer threads encode in parallel. Level 1 (the
    default) deflates with zlib's run-length strategy (``Z_RLE``): on rendered
    frames, whose filtered rows are mostly runs of zeros, it is both smaller and
    no slower than level 1's default strategy.
    """
    px = np.ascontiguousarray(px, np.uint8)
    h, w = px.shape[:2]
    rows = px.reshape(h, w * 4)
    raw = np.empty((h, w * 4 + 1), np.uint8)
    raw[:, 0] = 2
    raw[0, 1:] = rows[0]
    np.subtract(rows[1:], rows[:-1], out=raw[1:, 1:])  # modulo 256, as the filter is defined
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0)  # 8 bits, RGBA, deflate, no interlace
    return (PNG_SIGNATURE + _chunk(b"IHDR", ihdr, True)
            + _chunk(b"IDAT", _deflate(raw.data, int(level)), True)
            + _chunk(b"IEND", b"", True))


def _deflate(data, level: int) -> bytes:
    """zlib stream of ``data`` at ``level`` 0-9 (level 1: the run-length strategy)."""
    co = zlib.compressobj(level, zlib.DEFLATED, 15, 8,
                          zlib.Z_RLE if level == 1 else zlib.Z_DEFAULT_STRATEGY)
    return co.compress(data) + co.flush()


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


def _chunk(tag: bytes, body: bytes, png: bool = False) -> bytes:
    if png:
        return struct.pack(">I", len(body)) + tag + body + \
            struct.pack(">I", zlib.crc32(tag + body) & 0xFFFFFFFF)
    return tag + struct.pack("<I", len(body)) + body + (b"\0" if len(body) & 1 else b"")


class _Muxer:
    """Common part: the frame rate and the per-frame delays in the container's unit."""

    #: delay unit in milliseconds
    unit_ms = 1.0

    def __init__(self, fps: float, count: int | None = None):
        self.fps, self.count = fps, count
        self._delays = spread_delays(count or 0, fps, self.unit_ms) if count else None

    def delay(self, i: int) -> int:
        """Delay of frame ``i`` in ``unit_ms`` units (the running sum stays on time)."""
        if self._delays is not None and i < len(self._delays):
            return self._delays[i]
        return spread_delays(i + 1, self.fps, self.unit_ms)[i]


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


class GifMuxer(_Muxer):
    """GIF89a: every frame its own local colour table, looping forever."""

    unit_ms = 10.0

    def __init__(self, fps: float, count: int | None = None):
        check_gif_fps(fps)
        super().__init__(fps, count)

    def encode(self, px: np.ndarray) -> _GifFrame:
        buf = io.BytesIO()
        image(px).save(buf, format="GIF")
        return _GifFrame(buf.getvalue())

    def header(self, f, size: tuple[int, int]) -> None:
        w, h = size
        f.write(b"GIF89a" + struct.pack("<HHBBB", w, h, 0, 0, 0))
        f.write(b"\x21\xff\x0bNETSCAPE2.0\x03\x01\x00\x00\x00")  # loop forever

    def frame(self, f, i: int, enc: _GifFrame) -> None:
        # 27.c Graphic Control Extension: disposal 2 (restore to background)
        packed = (2 << 2) | (1 if enc.transparent is not None else 0)
        f.write(struct.pack("<BBBBHBB", 0x21, 0xF9, 4, packed, self.delay(i),
                            enc.transparent or 0, 0))
        f.write(enc.image)

    def end(self, f) -> None:
        f.write(b"\x3b")


class WebpMuxer(_Muxer):
    """Animated WebP (RIFF, VP8X + ANIM + one ANMF per frame), lossy at quality 90."""

    def __init__(self, fps: float, count: int | None = None):
        super().__init__(fps, count)
        self._alpha = False
        self._size = (0, 0)

    def encode(self, px: np.ndarray) -> tuple[bytes, bool]:
        """One frame as WebP frame data (ALPH + VP8/VP8L chunks) and whether it has alpha."""
        buf = io.BytesIO()
        image(px).save(buf, format="WEBP", lossless=False, quality=90, method=4)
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

    def header(self, f, size: tuple[int, int]) -> None:
        w, h = self._size = size
        # RIFF size and the alpha flag are patched at the end
        f.write(b"RIFF\0\0\0\0WEBP")
        vp8x = struct.pack("<B3x", 0x02) + (w - 1).to_bytes(3, "little") + \
            (h - 1).to_bytes(3, "little")
        f.write(_chunk(b"VP8X", vp8x))
        f.write(_chunk(b"ANIM", struct.pack("<IH", 0, 0)))

    def frame(self, f, i: int, enc: tuple[bytes, bool]) -> None:
        w, h = self._size
        data, alpha = enc
        self._alpha |= alpha
        head = (0).to_bytes(3, "little") * 2 + (w - 1).to_bytes(3, "little") + \
            (h - 1).to_bytes(3, "little") + self.delay(i).to_bytes(3, "little") + \
            bytes([0b10 | 0b1])  # do not blend, dispose to background
        f.write(_chunk(b"ANMF", head + data))

    def end(self, f) -> None:
        end = f.tell()
        f.seek(4)
        f.write(struct.pack("<I", end - 8))
        if self._alpha:
            f.seek(20)
            f.write(bytes([0x02 | 0x10]))


def _png_chunks(data: bytes):
    pos = 8
    while pos < len(data):
        size = struct.unpack(">I", data[pos:pos + 4])[0]
        yield data[pos + 4:pos + 8], data[pos + 8:pos + 8 + size]
        pos += 12 + size


class ApngMuxer(_Muxer):
    """APNG: the frame count is declared up front (acTL), every frame one fcTL."""

    def __init__(self, fps: float, count: int | None = None,
                 level: int = defaults.PNG_COMPRESSION):
        super().__init__(fps, count)
        self.level = level
        self._seq = 0
        self._size = (0, 0)

    def encode(self, px: np.ndarray) -> bytes:
        return encode_png(px, self.level)

    def header(self, f, size: tuple[int, int]) -> None:
        if self.count is None:
            raise RuntimeError("APNG needs the frame count up front")
        self._size = size
        f.write(PNG_SIGNATURE)

    def frame(self, f, i: int, enc: bytes) -> None:
        w, h = self._size
        chunks = list(_png_chunks(enc))
        if i == 0:
            f.write(_chunk(b"IHDR", dict(chunks)[b"IHDR"], True))
            f.write(_chunk(b"acTL", struct.pack(">II", self.count, 0), True))
        num, den = self._frame_delay()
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

    def _frame_delay(self) -> tuple[int, int]:
        d = Fraction(1) / Fraction(self.fps).limit_denominator(1000)
        if d.numerator > 65535 or d.denominator > 65535:
            return int(round(1000 / self.fps)), 1000
        return d.numerator, d.denominator

    def end(self, f) -> None:
        f.write(_chunk(b"IEND", b"", True))


#: The muxer of each animated-image extension.
MUXERS = {".gif": GifMuxer, ".webp": WebpMuxer, ".apng": ApngMuxer}


def muxer(ext: str, fps: float, count: int | None, level: int = defaults.PNG_COMPRESSION
          ) -> _Muxer:
    """The muxer for ``ext`` (".gif", ".webp" or ".apng")."""
    if ext == ".apng":
        return ApngMuxer(fps, count, level)
    return MUXERS[ext](fps, count)
