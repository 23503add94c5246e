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
   are refined all at once (:mod:`animbake.baking.keys`), LINEAR and, with
   ``interpolation="cubic"``, CUBICSPLINE; each channel keeps the smaller in
   bytes (a CUBICSPLINE source also competes as it is).
3. Measurement. The whole clip is evaluated against the source on a
   measuring subset of vertices (:mod:`animbake.baking.measure`) at the
   candidates' times, the source keys, and the midpoints; the per-track
   tolerances are scaled (halved while over T, doubled while within,
   then bisected) to the loosest that holds.
4. Final check on every vertex at every source key time, every candidate
   time, every output key time and the midpoints between consecutive output
   keys (and, with CUBICSPLINE outputs, a 60 fps grid); its max and 99th
   percentile are what the report says. If it is over T, the tolerances shrink and 3-4 rerun.

Values are rounded to what the file will hold (float32, or the int16/uint16
of ``quantize``) before they are measured.

Where each step lives: candidates (:mod:`~animbake.baking.candidates`),
per-track tolerances (:mod:`~animbake.baking.tolerances`), one attempt at a
scale (:mod:`~animbake.baking.attempt`), quantisation and byte sizes
(:mod:`~animbake.baking.quantize`), the search and the final check
(:mod:`~animbake.baking.search`), the key selection itself
(:mod:`~animbake.baking.keys`, C kernel; oracle :mod:`animbake.oracles.refine`).
"""

from __future__ import annotations

import numpy as np

from ..anim.select import merge_clips
from ..errors import AnimbakeError
from ..model import Channel, Clip, Model
from .attempt import keep_span
from .candidates import candidates
from .quantize import QUANT_BYTES, QUANT_MAX, clip_bytes, quantize_values, source_bytes
from .reduce_options import INTERPOLATIONS, PATHS, ReduceOptions, ReduceResult
from .search import KeySearch, check_times, percentile99

__all__ = ["INTERPOLATIONS", "PATHS", "QUANT_BYTES", "QUANT_MAX", "ReduceOptions",
           "ReduceResult", "check_times", "clip_bytes", "disjoint", "quantize_values",
           "reduce_clip", "reduce_together"]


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


def disjoint(clips: list[Clip]) -> bool:
    """No two of ``clips`` drive the same node property (played together, none
    overrides another)."""
    seen = set()
    for c in clips:
        mine = {(ch.node, ch.path) for ch in c.channels}
        if mine & seen:
            return False
        seen |= mine
    return True


def reduce_together(model: Model, clips: list[Clip], opts: ReduceOptions) -> list[ReduceResult]:
    """Reduce ``clips`` (:func:`disjoint`) as they play together: one search and
    one final check over the merged timeline (every clip from time 0, each
    holding its last pose after its end), so the bound holds for what is seen
    when they play at once; the budget is shared between them.

    Each clip keeps its own channels, its own candidate grid and its own span.
    Returns one ReduceResult per clip, in order; each carries the merged
    timeline's error (the rotation-only savings are counted on the first).

    Raises
    ------
    AnimbakeError
        As :func:`reduce_clip`.
    """
    merged, _ = merge_clips(clips)
    owner, cands, ctimes = {}, [], []
    with np.errstate(all="ignore"):
        for k, c in enumerate(clips):
            cs, ct = candidates(c, model.rig, opts.fps, opts.step_as_linear)
            owner.update({(x.src.node, x.src.path): k for x in cs})
            cands += cs
            ctimes.append(ct)
        ks = KeySearch(model, merged, cands, np.unique(np.concatenate(ctimes)), opts,
                       keep_span=False)
        best = ks.run()
        p99 = percentile99(best.hist, ks.hscale, best.max_error)
    if not (np.isfinite(best.max_error) and np.isfinite(p99)):
        raise AnimbakeError(f"animations {clips[0].index}-{clips[-1].index} played together: "
                            "values too large to measure the reduction error in floating point")
    a = best.attempt
    parts = [([], [], {}) for _ in clips]
    for ch, q in zip(a.clip.channels, a.quantized):
        chans, quant, interp = parts[owner[(ch.node, ch.path)]]
        chans.append(ch)
        quant.append(q)
        interp[f"node {ch.node} {ch.path}"] = ch.interpolation
    out = []
    for k, (c, (chans, quant, interp)) in enumerate(zip(clips, parts)):
        part = keep_span(Clip(c.name, c.index, chans, list(c.skipped)), c, quant)
        for ch in part.channels[len(interp):]:  # a channel added to keep the span
            interp[f"node {ch.node} {ch.path}"] = ch.interpolation
        cand_clip = Clip(c.name, c.index, [
            Channel(x.src.node, x.src.path, x.interpolation, x.times, x.values)
            for x in cands if owner[(x.src.node, x.src.path)] == k])
        out.append(ReduceResult(
            clip=part, max_error=best.max_error, p99_error=min(p99, best.max_error),
            floor=ks.floor, keys_before=_count(c), keys_candidate=_count(cand_clip),
            keys_after=_count(part), interpolation=interp,
            bytes_before=source_bytes(model, c), bytes_after=clip_bytes(part, quant),
            rotation_only_bytes_saved=a.ro_bytes if k == 0 else 0,
            rotation_only_tracks=a.ro_tracks if k == 0 else 0,
            quantized=quant, rounds=ks.rounds, check_times=int(best.times.size),
            check_seconds=ks.check_seconds))
    return out


def _count(clip: Clip) -> dict:
    """Keys per path of ``clip``."""
    out = dict.fromkeys(PATHS, 0)
    for ch in clip.channels:
        out[ch.path] += int(ch.times.size)
    return out
