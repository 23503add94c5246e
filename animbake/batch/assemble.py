"""Assembly tasks: join the PNG frames of a chunked render into its outputs.

The chunks of an animated (GIF/WebP/APNG) or video (MP4) render write
lossless PNG frames into a private folder beside the output
(``.NAME.HASH.frames/``); this task feeds them, in frame order, to the render
package's own writers, so the file equals the one a whole render writes. The
output appears atomically (the writers rename a complete temporary file),
then the folder is removed.
"""

from __future__ import annotations

import os
import shutil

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
    if scratch:
        shutil.rmtree(scratch, ignore_errors=True)
    return files


def remove_stale_parts(paths) -> int:
    """Remove temporary files a killed writer left beside any of ``paths``
    (``.STEM.XXXXXXXX.partEXT``, :func:`animbake.fsutil.atomic_path`'s names);
    returns how many."""
    wanted: dict[str, set] = {}
    for p in paths:
        d, base = os.path.split(os.path.abspath(p))
        wanted.setdefault(d, set()).add(base)
    n = 0
    for d, bases in wanted.items():
        try:
            names = os.listdir(d)
        except OSError:
            continue
        for name in names:
            if not name.startswith(".") or ".part" not in name:
                continue
            head, _, ext = name[1:].rpartition(".part")
            stem = head.rpartition(".")[0]
            if stem + ext in bases:
                try:
                    os.unlink(os.path.join(d, name))
                    n += 1
                except OSError:
                    pass
    return n
