"""Write rendered frames: PNG sequences, GIF/WebP/APNG, MP4, contact sheets.

Every file is written under a temporary name beside its target and renamed
when complete (:func:`animbake.fsutil.atomic_path`).
"""

from __future__ import annotations

import os

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from ..errors import AnimbakeError, UsageError
from ..fsutil import atomic_path, check_output_path
from .frames import frame_name, is_pattern

ANIMATED = (".gif", ".webp", ".apng")
VIDEO = (".mp4",)
STILL = (".png",)


def output_kind(path: str, frames: int) -> str:
    """'sequence', 'still', 'animated' or 'video' for an output path."""
    ext = os.path.splitext(path)[1].lower()
    if ext in ANIMATED:
        return "animated"
    if ext in VIDEO:
        return "video"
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


def write_png(path: str, px: np.ndarray, inputs=()) -> None:
    with atomic_path(path, inputs) as tmp:
        _image(px).save(tmp, format="PNG")


class SequenceWriter:
    """One PNG per frame, named by the pattern."""

    def __init__(self, pattern: str, inputs=()):
        self.pattern, self.inputs = pattern, inputs
        self.written: list[str] = []

    def add(self, n: int, px: np.ndarray) -> None:
        p = frame_name(self.pattern, n)
        write_png(p, px, self.inputs)
        self.written.append(p)

    def close(self) -> list[str]:
        return self.written


class AnimatedWriter:
    """GIF / WebP / APNG at the frame rate (frames kept in memory, written at close)."""

    def __init__(self, path: str, fps: float, inputs=()):
        check_output_path(path, inputs)
        self.path, self.fps, self.inputs = path, fps, inputs
        self.frames: list[Image.Image] = []

    def add(self, n: int, px: np.ndarray) -> None:
        self.frames.append(_image(px))

    def close(self) -> list[str]:
        ext = os.path.splitext(self.path)[1].lower()
        ms = 1000.0 / self.fps
        first, rest = self.frames[0], self.frames[1:]
        with atomic_path(self.path, self.inputs) as tmp:
            if ext == ".gif":
                # GIF delays are in 1/100 s: spread the rounding so the total is right
                cs = np.diff(np.round(np.arange(len(self.frames) + 1) * ms / 10)).astype(int)
                dur = [max(2, int(c)) * 10 for c in cs]
                pal = [f.convert("RGBA") for f in self.frames]
                pal[0].save(tmp, format="GIF", save_all=True, append_images=pal[1:],
                            duration=dur if len(dur) > 1 else dur[0], loop=0,
                            disposal=2, optimize=False)
            elif ext == ".webp":
                first.save(tmp, format="WEBP", save_all=True, append_images=rest,
                           duration=int(round(ms)), loop=0, lossless=False, quality=90)
            else:
                first.save(tmp, format="PNG", save_all=True, append_images=rest,
                           duration=ms, loop=0, default_image=False)
        return [self.path]


class VideoWriter:
    """H.264 MP4 through imageio-ffmpeg's bundled ffmpeg."""

    def __init__(self, path: str, fps: float, size: tuple[int, int], inputs=()):
        try:
            import imageio_ffmpeg
        except ImportError:
            raise AnimbakeError("MP4 output needs imageio-ffmpeg: pip install "
                                "'animbake[video]'") from None
        w, h = size
        if w % 2 or h % 2:
            raise UsageError(f"--size {w}x{h}: H.264 needs even width and height")
        self.path, self.inputs = path, inputs
        self._ctx = atomic_path(path, inputs)
        self._tmp = self._ctx.__enter__()
        self._gen = imageio_ffmpeg.write_frames(
            self._tmp, size, fps=fps, codec="libx264", pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p", quality=8, macro_block_size=2,
            output_params=["-movflags", "+faststart", "-f", "mp4"], ffmpeg_log_level="error")
        self._gen.send(None)

    def add(self, n: int, px: np.ndarray) -> None:
        rgb = px[..., :3]
        if px[..., 3].min() < 255:  # composite transparent renders on black
            a = px[..., 3:4].astype(np.float32) / 255
            rgb = (px[..., :3].astype(np.float32) * a).astype(np.uint8)
        self._gen.send(np.ascontiguousarray(rgb))

    def close(self) -> list[str]:
        self._gen.close()
        self._ctx.__exit__(None, None, None)
        return [self.path]

    def abort(self, exc) -> None:
        try:
            self._gen.close()
        finally:
            self._ctx.__exit__(type(exc), exc, None)


def contact_sheet(path: str, frames: list[tuple[int, float, np.ndarray]], inputs=(),
                  columns: int | None = None) -> None:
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
    with atomic_path(path, inputs) as tmp:
        sheet.save(tmp, format="PNG")


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()
