"""``animbake bake MODEL``: baked glTF (-o), vertex cache, poses, VAT."""

from __future__ import annotations

import json
import time

import click

from ..bake.gltf_bake import BakeOptions, bake_gltf, format_report
from ..bake.poses import pose_arrays
from ..bake.vat import check_vat_path, write_vat
from ..bake.vertex_cache import (VertexCacheOptions, cache_format, check_npz_path,
                                 write_vertex_cache, write_npz)
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation, selection_times
from ..batch.cache import load  # the batch worker's model cache (off outside batch)
from ..io.writer import check_model_path
from .options import (animation_option, device_opt, end_opt, fps_opt, json_opt, model_arg,
                      diagnostics, path_option, quiet_opt, set_quiet, start_opt, warn)
from .options import skinning_opt

_B = BakeOptions()


@click.command()
@model_arg
@path_option("-o", "--output", help="Write the baked model (.glb, or .gltf + .bin).")
@fps_opt
@animation_option(default=None,
                  help="Animations to bake [default: all for -o, each kept as its own; 0 for "
                       "the vertex cache, poses and VAT].")
@start_opt
@end_opt
@click.option("--tolerance", default=_B.tolerance, show_default=True, metavar="T|T%",
              help="Remove keys while the error stays <= T model units (or T% of the "
                   "bounding-box diagonal); 0 keeps every frame.")
@click.option("--error-metric", type=click.Choice(["joints", "vertices"]),
              default=_B.error_metric, show_default=True,
              help="Measure the error on joints (and points offset from them) or on vertices.")
@click.option("--step-as-linear", is_flag=True, help="Resample STEP channels onto the grid.")
@click.option("--keep-weights", is_flag=True,
              help="Keep skin weights as they are (default: renormalise them to sum to 1).")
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
def bake(model, output, fps, animation, start, end, tolerance, error_metric, step_as_linear,
         keep_weights, vertices, poses, vat, device, skinning, as_json, quiet):
    """Bake MODEL's animation onto a fixed frame grid."""
    if not any((output, vertices, poses, vat)):
        raise UsageError("nothing to write: give -o OUT.glb, --vertices, --poses or --vat")
    # every output name is checked before any work, so a bad one never follows a good write
    if vertices is not None:
        cache_format(vertices)
    if poses is not None:
        check_npz_path("--poses", poses)
    if vat is not None:
        check_vat_path(vat)
    if output is not None:
        check_model_path(output)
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
        r = bake_gltf(m, BakeOptions(fps=fps, animation=animation or "all", tolerance=tolerance,
                                     error_metric=error_metric, step_as_linear=step_as_linear,
                                     keep_weights=keep_weights), output, inputs=(model,))
        report["gltf"] = r.as_dict()
        if talk:
            click.echo(format_report(r), err=True)
    anim = animation or "0"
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
    report["seconds"] = time.perf_counter() - t0
    report["warnings"] = diagnostics().as_list()
    if as_json:
        click.echo(json.dumps(report, indent=2))
