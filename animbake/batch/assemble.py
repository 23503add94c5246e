"""Assembly tasks: join the PNG frames of a chunked render into its outputs.

The chunks of an animated (GIF/WebP/APNG) or video (MP4) render write
lossless PNG frames into a private folder beside the output
(``.NAME.HASH.frames/``); this task feeds them, in frame order, to the render
package's own writers, so the file equals the one a whole render writes. The
output appears atomically (the writers rename a complete temporary file),
then the folder is removed.
"""

from __future__ import annotations

import contextlib
import os

import numpy as np

from .. import defaults
from ..errors import AnimbakeError


def _read(path: str) -> np.ndarray:
    """A chunk's frame, (H, W, 4) uint8 RGBA."""
    from PIL import Image
    try:
        with Image.open(path) as im:
            return np.asarray(im.convert("RGBA"))
    except (OSError, SyntaxError) as e:
        raise AnimbakeError(f"{path}: cannot read a chunk's frame ({e})") from None


def assemble(spec: dict, inputs=(), scratch: str | None = None) -> list[str]:
    """Write the animated or video output ``spec`` names from its chunks' frames.

    Parameters
    ----------
    spec : dict
        ``kind`` (``animated`` or ``video``), ``output`` (the file), ``fps``,
        ``size`` (W, H), ``level`` (``--png-compression`` or None) and
        ``frames``: [(number, time s, png path)] in order.
    inputs : the job's input files (never overwritten)
    scratch : the chunk folder to remove once the output is written

    Returns
    -------
    list[str] : the files written
    """
    from ..rendering.output import AnimatedWriter, VideoWriter
    frames = spec["frames"]
    out, kind = spec["output"], spec["kind"]
    inputs = tuple(inputs)
    if kind == "animated":
        level = spec.get("level")
        w = AnimatedWriter(out, spec["fps"], inputs, count=len(frames),
                           level=defaults.PNG_COMPRESSION if level is None else level)
    elif kind == "video":
        w = VideoWriter(out, spec["fps"], tuple(spec["size"]), inputs, count=len(frames))
    else:
        raise AnimbakeError(f"{out}: cannot assemble a '{kind}' output")
    try:
        for n, _, p in frames:
            w.add(n, _read(p))
        files = list(w.close())
    except BaseException as e:
        w.abort(e)
        raise
    if scratch:  # the chunks' frames by their exact names, then the folder if now empty
        for _, _, p in frames:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(p)
        with contextlib.suppress(OSError):
            os.rmdir(scratch)
    return files
