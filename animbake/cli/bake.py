"""``animbake bake MODEL``: baked glTF (-o), vertex cache, poses, VAT."""

from __future__ import annotations

import math
import os
import time

import click

from .. import defaults
from ..errors import UsageError
from ..evaluate import Evaluation, animation_note, selection_times
from ..batch.cache import load  # the batch worker's model cache (off outside batch)
from .options import (animation_option, device_opt, end_opt, json_opt, model_arg,
                      diagnostics, note, path_option, quiet_opt, set_quiet, start_opt, warn)
from .options import finish_report, skinning_opt

def _parse_fps(fps: str | None, gltf: bool) -> tuple[float | None, float]:
    """(fps of -o: None = the source's keys, fps of the other outputs)."""
    if fps is None:
        return None, defaults.FPS
    if str(fps).strip().lower() == "source":
        if gltf:
            return None, defaults.FPS
        raise UsageError("--fps source applies to -o only; --vertices, --poses and --vat "
                         "need a number of frames per second")
    try:
        v = float(fps)
    except ValueError:
        raise UsageError(f"--fps {fps!r}: give a positive number or 'source'") from None
    if not (math.isfinite(v) and v > 0):
        raise UsageError(f"--fps {fps}: must be a positive number (or 'source' for -o)")
    return v, v


@click.command()
@model_arg
@path_option("-o", "--output", help="Write the baked model (.glb, or .gltf + .bin).")
@click.option("--fps", default=None, metavar="FPS|source",
              help="Frames per second of the frame grid [default: source for -o (the "
                   f"source's own key times), {defaults.FPS:g} for the others].")
@animation_option(default=None,
                  help="Animations to bake [default: all for -o, each kept as its own; 0 for "
                       "the vertex cache, poses and VAT].")
@start_opt
@end_opt
@click.option("--tolerance", default=None, metavar="T|T%",
              help="-o: remove keys while the error against the source stays <= T model "
                   "units (or T% of the bounding-box diagonal) [default: 0, keeps every key].")
@click.option("--error-metric", type=click.Choice(["vertices", "joints"]), default=None,
              help="-o: measure the error on the skinned and morphed vertices, or on joints "
                   "and points offset from them [default: vertices].")
@click.option("--interpolation", type=click.Choice(["auto", "linear", "cubic"]), default=None,
              help="-o: LINEAR keys (auto also keeps a CUBICSPLINE source as it is when "
                   "smaller), or also fit CUBICSPLINE keys (cubic) [default: auto].")
@click.option("--quantize", is_flag=True,
              help="-o: store rotations as normalised int16 and weights as normalised "
                   "uint16 where the tolerance allows.")
@click.option("--rotation-only", is_flag=True,
              help="-o: drop non-root translation tracks that stay within the tolerance of "
                   "the rest offset.")
@click.option("--step-as-linear", is_flag=True,
              help="-o with --fps N: resample STEP channels onto the grid.")
@click.option("--keep-weights", is_flag=True,
              help="-o: keep skin weights as they are (default: renormalise them to sum to 1).")
@click.option("--keep-grid", is_flag=True,
              help="-o with --fps N: keep every grid key (default: only the keys that change "
                   "the result).")
@click.option("--vertices", type=click.Path(), default=None,
              help="Write a vertex cache, streamed: OUT.npz, DIR/ (one .npy per array) or "
                   "OUT.usdc|.usda|.usd (USD point cache); world-space positions per frame.")
@path_option("--poses",
             help="Write pose arrays (.npz): local TRS and joint world matrices per frame.")
@path_option("--vat", help="Write a vertex animation texture (16-bit .png + .json).")
@device_opt
@skinning_opt
@json_opt
@quiet_opt
def bake(model, output, fps, animation, start, end, tolerance, error_metric, interpolation,
         quantize, rotation_only, step_as_linear, keep_weights, vertices, poses, vat, device,
         skinning, as_json, quiet, keep_grid=False):
    """Bake MODEL's animation: a reduced glTF (-o), a vertex cache, poses or a VAT.

    With no output option, writes ./<stem>_baked.glb (as -o).
    """
    # each output's modules are imported only when it is asked for: `animbake info`,
    # `--help` and a vertex cache (run thousands of times by batch scripts) stay light
    if not any((output, vertices, poses, vat)):
        output = os.path.basename(os.path.splitext(model)[0]) + "_baked.glb"
    fps_value = _parse_fps(fps, output is not None)
    if output is None:
        # options only -o uses: meaningless otherwise, so never silently ignored
        for name, given in (("--tolerance", tolerance is not None),
                            ("--error-metric", error_metric is not None),
                            ("--interpolation", interpolation is not None),
                            ("--quantize", quantize), ("--rotation-only", rotation_only),
                            ("--step-as-linear", step_as_linear),
                            ("--keep-weights", keep_weights), ("--keep-grid", keep_grid)):
            if given:
                raise UsageError(f"{name} applies to -o (the baked glTF) only")
    elif step_as_linear and fps_value[0] is None:
        raise UsageError("--step-as-linear needs --fps N (a grid to resample STEP channels "
                         "onto); with the source's key times STEP keys stay as they are")
    # every output name is checked before any work, so a bad one never follows a good write
    if vertices is not None:
        from ..bake.vertex_cache import VertexCacheOptions, cache_format, write_vertex_cache
        cache_format(vertices)
    if poses is not None:
        from ..bake.vertex_cache import check_npz_path, write_npz
        from ..bake.poses import pose_arrays
        check_npz_path("--poses", poses)
    if vat is not None:
        from ..bake.vat import check_vat_path, write_vat
        check_vat_path(vat)
    if output is not None:
        from ..bake.gltf_bake import BakeOptions, bake_gltf, format_report
        from ..io.writer import check_model_path
        check_model_path(output)
        _B = BakeOptions()
    outs = [p for p in (output, vertices, poses, vat) if p]
    if len(set(outs)) != len(outs):
        raise UsageError("two outputs name the same file")
    t0 = time.perf_counter()
    set_quiet(quiet or as_json)
    m = load(model)
    talk = not quiet and not as_json
    diagnostics().extend(m.warnings)
    report: dict = {}
    if output is not None:
        if start is not None or end is not None:
            raise UsageError("--start/--end apply to --vertices/--poses/--vat; -o bakes "
                                "whole clips")
        r = bake_gltf(m, BakeOptions(
            fps=fps_value[0], animation=animation, keep_grid=keep_grid,
            tolerance=_B.tolerance if tolerance is None else tolerance,
            error_metric=error_metric or _B.error_metric,
            interpolation=interpolation or _B.interpolation, quantize=quantize,
            rotation_only=rotation_only, step_as_linear=step_as_linear,
            keep_weights=keep_weights, warn=warn), output, inputs=(model,))
        report["gltf"] = r.as_dict()
        if talk:
            click.echo(format_report(r), err=True)
    anim = animation or "0"
    fps = fps_value[1]
    if animation is None and (vertices or poses or vat):
        msg = animation_note(m, anim)  # e.g. CesiumMan: animation 0 moves 1 node of 19
        if msg:
            note(msg)
    if vertices:
        from ..gl.context import choose_device
        dev, why = choose_device(device)
        r = write_vertex_cache(m, VertexCacheOptions(
            fps=fps, animation=anim, start=start, end=end, device=dev, warn=warn,
            skinning=skinning), vertices, inputs=(model,))
        report["vertices"] = dict(r.as_dict(), device_reason=why, skinning=skinning)
        if talk:
            click.echo(f"wrote {vertices}: {r.frames} frames x {r.vertices} vertices in "
                       f"{r.primitives} primitive(s) ({dev}: {why})", err=True)
    if poses or vat:
        times = selection_times(m, anim, fps, start, end)
        ev = Evaluation.create(m, anim, times)
        if poses:
            arr = pose_arrays(ev)
            write_npz(poses, arr, inputs=(model,))
            report["poses"] = {"file": poses, "frames": int(times.size),
                               "animated_nodes": int(arr["nodes"].size)}
            if talk:
                click.echo(f"wrote {poses}: {times.size} frames, {arr['nodes'].size} "
                           f"animated nodes, {len(m.skins)} skin(s)", err=True)
        if vat:
            files = write_vat(vat, ev, fps, inputs=(model,), warn=warn,
                              skinning=skinning)  # --skinning (issue 10)
            report["vat"] = {"files": files, "frames": int(times.size)}
            if talk:
                click.echo(f"wrote {', '.join(files)}", err=True)
    finish_report(report, t0, as_json)
