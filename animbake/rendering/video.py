"""H.264 MP4 through imageio-ffmpeg's bundled ffmpeg, streamed frame by frame.

Input -> output example::

    w = VideoWriter("walk.mp4", 24, (512, 512), count=18)
    for n, px in frames: w.add(n, px)      # raw RGB piped to ffmpeg
    w.close()                              # -> ["walk.mp4"], boxes checked, renamed
"""

from __future__ import annotations

import os
import struct
import subprocess
import tempfile
from fractions import Fraction

import numpy as np

from ..errors import AnimbakeError, UsageError
from ..fsutil import atomic_path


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
