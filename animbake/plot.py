"""``animbake curves``: plot animation channels over time.

One panel per animated (node, path): the evaluated curve as lines (one per
component), the source keys as dots, and -- with a baked file -- its keys as
open squares. Rotations are plotted as quaternion components (x, y, z, w),
exactly what the file stores.
"""

from __future__ import annotations

import numpy as np

from .anim.interp import evaluate
from .errors import AnimbakeError
from .evaluate import active_clip
from .fsutil import atomic_path
from .model import Model
from .retargeting.match import find_nodes

COLORS = [(230, 80, 70), (90, 190, 90), (80, 140, 235), (220, 190, 60)]
PANEL_W, PANEL_H, MARGIN = 560, 170, 44
MAX_PANELS = 48


def _font(size):
    from PIL import ImageFont  # only drawing needs Pillow (see plot_curves)
    try:
        return ImageFont.load_default(size=size)
    except TypeError:
        return ImageFont.load_default()


def select_channels(model: Model, animation: str, nodes: tuple[str, ...]):
    clip, _ = active_clip(model, animation)
    if clip is None or not clip.channels:
        raise AnimbakeError("the selected animation has no channels to plot")
    chans = clip.channels
    if nodes:
        want = set()
        for n in nodes:
            # a name as retarget matches joints (prefixes, separators, case ignored)
            names = model.rig.names
            idx = [i for i, name in enumerate(names) if name == n]
            if not idx and n.isdigit() and int(n) < model.rig.count:
                idx = [int(n)]
            if not idx:
                idx = find_nodes(names, n, "--node")
            if not idx:
                raise AnimbakeError(f"--node {n!r}: no node has that name or index (names "
                                    "are compared without prefixes, separators and case)")
            want.update(idx)
        chans = [c for c in chans if c.node in want]
        if not chans:
            raise AnimbakeError("none of the --node nodes is animated by the selection")
    order = {"translation": 0, "rotation": 1, "scale": 2, "weights": 3}
    return clip, sorted(chans, key=lambda c: (c.node, order[c.path]))


def plot_curves(model: Model, path: str, animation: str = "0", nodes: tuple = (),
                baked: Model | None = None, inputs=()) -> int:
    """Write the plot; returns the number of panels drawn."""
    if not path.lower().endswith(".png"):
        raise AnimbakeError(f"-o {path}: the plot is a .png")
    clip, chans = select_channels(model, animation, nodes)
    truncated = len(chans) > MAX_PANELS
    chans = chans[:MAX_PANELS]
    baked_ch = {}
    if baked is not None:
        if baked.rig.count != model.rig.count:
            raise AnimbakeError("--baked: the baked file has a different node count")
        bclip, _ = active_clip(baked, animation)
        if bclip is not None:
            baked_ch = {(c.node, c.path): c for c in bclip.channels}
    t0, t1 = clip.start, max(clip.end, clip.start + 1e-6)
    ts = np.linspace(t0, t1, PANEL_W - MARGIN - 10)
    font = _font(12)
    # Pillow is imported here, not at the top: the public API (animbake.api.inspect)
    # imports this module, and `animbake info` must start without it
    from PIL import Image, ImageDraw
    img = Image.new("RGB", (PANEL_W, PANEL_H * len(chans) + (20 if truncated else 0)),
                    (250, 250, 250))
    d = ImageDraw.Draw(img)
    for i, ch in enumerate(chans):
        y0 = i * PANEL_H
        vals = evaluate(ch.interpolation, ch.path, ch.times, ch.values, ts)
        keys = ch.values[:, 1] if ch.interpolation == "CUBICSPLINE" else ch.values
        b = baked_ch.get((ch.node, ch.path))
        allv = [vals, keys] + ([b.values] if b is not None else [])
        lo = min(float(v.min()) for v in allv)
        hi = max(float(v.max()) for v in allv)
        if hi - lo < 1e-9:
            lo, hi = lo - 1, hi + 1
        top, bottom = y0 + 22, y0 + PANEL_H - 18
        left, right = MARGIN, PANEL_W - 10

        def X(t):
            return left + (np.asarray(t) - t0) / (t1 - t0) * (right - left)

        def Y(v):
            return bottom - (np.asarray(v) - lo) / (hi - lo) * (bottom - top)

        d.rectangle([left, top, right, bottom], outline=(200, 200, 200), fill=(255, 255, 255))
        name = model.rig.names[ch.node] or f"node {ch.node}"
        d.text((4, y0 + 4), f"{name} . {ch.path}  ({ch.interpolation}, {ch.times.size} keys"
               + (f"; baked {b.times.size}" if b is not None else "") + ")",
               fill=(30, 30, 30), font=font)
        d.text((4, top - 2), f"{hi:.3g}", fill=(110, 110, 110), font=font)
        d.text((4, bottom - 12), f"{lo:.3g}", fill=(110, 110, 110), font=font)
        d.text((left, bottom + 2), f"{t0:.3g}s", fill=(110, 110, 110), font=font)
        d.text((right - 40, bottom + 2), f"{t1:.3g}s", fill=(110, 110, 110), font=font)
        for c in range(vals.shape[1]):
            col = COLORS[c % len(COLORS)] if ch.path != "weights" else \
                tuple(int(x) for x in np.array(COLORS[c % 4]) * (0.6 + 0.4 * (c // 4 % 2)))
            pts = list(zip(X(ts).tolist(), Y(vals[:, c]).tolist()))
            d.line(pts, fill=col, width=2)
            for t, v in zip(X(ch.times), Y(keys[:, c])):
                d.ellipse([t - 2.5, v - 2.5, t + 2.5, v + 2.5], fill=col)
            if b is not None:
                for t, v in zip(X(b.times), Y(b.values[:, c])):
                    d.rectangle([t - 3, v - 3, t + 3, v + 3], outline=(20, 20, 20))
    if truncated:
        d.text((4, img.height - 16), f"(first {MAX_PANELS} channels; use --node to choose)",
               fill=(30, 30, 30), font=font)
    with atomic_path(path, inputs) as tmp:
        img.save(tmp, format="PNG")
    return len(chans)
