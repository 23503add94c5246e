"""Key reduction under an error bound measured against the source.

Input -> output example::

    Fox "Walk", 378 LINEAR source keys, --tolerance 0.1% (of the diagonal)
    -> 122 keys (LINEAR); max vertex error against the source 0.0998 % of
       the diagonal, measured at every source key time, every output key
       time, the midpoints between output keys, on every vertex

Method:

1. Candidates. ``fps=None`` ("source", the default): each channel keeps the
   source's own key times (a CUBICSPLINE source is sampled at its keys and
   at ``defaults.REDUCE_SAMPLE_FPS``); ``fps=N``: the clip's N fps grid. The
   error of the candidates alone (the grid's floor) is measured; when it
   exceeds T a warning gives it.
2. Per-track tolerances. A track's tolerance is T divided by how far its
   error travels: a translation by the parent's world scale, a rotation or
   scale by the *reach* of the node (its farthest descendant point), morph
   weights by the largest displacement a unit of weight makes. The tracks
   are refined all at once (:mod:`animbake.bake.keys`), LINEAR and, with
   ``interpolation="cubic"``, CUBICSPLINE; each channel keeps the smaller in
   bytes (a CUBICSPLINE source also competes as it is).
3. Measurement. The whole clip is evaluated against the source on a
   measuring subset of vertices (:mod:`animbake.bake.measure`) at the
   candidates' times, the source keys, and the midpoints; the per-track
   tolerances are scaled (halved while over T, doubled while within,
   then bisected) to the loosest that holds.
4. Final check on every vertex at every source key time, every candidate
   time, every output key time and the midpoints between consecutive output
   keys (and, with CUBICSPLINE outputs, a 60 fps grid); its max and 99th
   percentile are what the report says. If it is over T, the tolerances shrink and 3-4 rerun.

Values are rounded to what the file will hold (float32, or the int16/uint16
of ``quantize``) before they are measured.

Where each step lives: candidates (:mod:`~animbake.bake.candidates`),
per-track tolerances (:mod:`~animbake.bake.tolerances`), one attempt at a
scale (:mod:`~animbake.bake.attempt`), quantisation and byte sizes
(:mod:`~animbake.bake.quantize`), the search and the final check
(:mod:`~animbake.bake.search`), the key selection itself
(:mod:`~animbake.bake.keys`, C kernel; oracle :mod:`animbake.oracles.refine`).
"""

from __future__ import annotations

import numpy as np

from ..errors import AnimbakeError
from ..model import Channel, Clip, Model
from .candidates import candidates
from .quantize import QUANT_BYTES, QUANT_MAX, clip_bytes, quantize_values, source_bytes
from .reduce_options import INTERPOLATIONS, PATHS, ReduceOptions, ReduceResult
from .search import KeySearch, check_times, percentile99

__all__ = ["INTERPOLATIONS", "PATHS", "QUANT_BYTES", "QUANT_MAX", "ReduceOptions",
           "ReduceResult", "check_times", "clip_bytes", "quantize_values", "reduce_clip"]


def reduce_clip(model: Model, source: Clip, opts: ReduceOptions) -> ReduceResult:
    """Reduce the keys of ``source`` under ``opts.tolerance`` (model units).

    Raises
    ------
    AnimbakeError
        When the model's values are so large that the error cannot be
        measured in floating point.
    """
    with np.errstate(all="ignore"):  # extreme values are caught by the check below
        cands, ctimes = candidates(source, model.rig, opts.fps, opts.step_as_linear)
        ks = KeySearch(model, source, cands, ctimes, opts)
        best = ks.run()
        p99 = percentile99(best.hist, ks.hscale, best.max_error)
    if not (np.isfinite(best.max_error) and np.isfinite(p99)):
        raise AnimbakeError(f"animation {source.index}: values too large to measure the "
                            "reduction error in floating point")
    a = best.attempt
    cand_clip = Clip(source.name, source.index, [
        Channel(c.src.node, c.src.path, c.interpolation, c.times, c.values) for c in cands])
    return ReduceResult(
        clip=a.clip, max_error=best.max_error, p99_error=min(p99, best.max_error),
        floor=ks.floor, keys_before=_count(source), keys_candidate=_count(cand_clip),
        keys_after=_count(a.clip), interpolation=a.interp,
        bytes_before=source_bytes(model, source), bytes_after=a.bytes,
        rotation_only_bytes_saved=a.ro_bytes, rotation_only_tracks=a.ro_tracks,
        quantized=a.quantized, rounds=ks.rounds, check_times=int(best.times.size),
        check_seconds=ks.check_seconds)


def _count(clip: Clip) -> dict:
    """Keys per path of ``clip``."""
    out = dict.fromkeys(PATHS, 0)
    for ch in clip.channels:
        out[ch.path] += int(ch.times.size)
    return out
