"""``animbake bake MODEL``: baked glTF (-o), vertex cache, poses, VAT."""

from __future__ import annotations

import json
import time

import click

from ..bake.gltf_bake import BakeOptions, bake_gltf, format_report
from ..bake.vertex_cache import VertexCacheOptions, bake_vertex_cache, write_npz
from ..errors import AnimbakeError
from ..io import load
from .options import (device_opt, end_opt, fps_opt, json_opt, model_arg, quiet_opt, start_opt,
                      warn)

_B = BakeOptions()


@click.command()
@model_arg
@click.option("-o", "--output", type=click.Path(dir_okay=False), default=None,
              help="Write the baked model (.glb, or .gltf + .bin).")
@fps_opt
@click.option("--animation", "-a", default=None, metavar="INDEX|NAME|all",
              help="Animations to bake [default: all for -o, each kept as its own; 0 for the "
                   "vertex cache, poses and VAT].")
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
@click.option("--vertices", type=click.Path(dir_okay=False), default=None,
              help="Write a vertex cache (.npz): world-space positions per frame.")
@click.option("--poses", type=click.Path(dir_okay=False), default=None,
              help="Write pose arrays (.npz): local TRS and joint world matrices per frame.")
@click.option("--vat", type=click.Path(dir_okay=False), default=None,
              help="Write a vertex animation texture (16-bit .png + .json).")
@device_opt
@json_opt
@quiet_opt
def bake(model, output, fps, animation, start, end, tolerance, error_metric, step_as_linear,
         keep_weights, vertices, poses, vat, device, as_json, quiet):
    """Bake MODEL's animation onto a fixed frame grid."""
    if not any((output, vertices, poses, vat)):
        raise AnimbakeError("nothing to write: give -o OUT.glb, --vertices, --poses or --vat")
    for opt, path in (("--vertices", vertices), ("--poses", poses)):
        if path is not None and not path.lower().endswith(".npz"):
            raise AnimbakeError(f"{opt} {path}: write an .npz file")
    if vat is not None and not vat.lower().endswith(".png"):
        raise AnimbakeError(f"--vat {vat}: write a 16-bit .png (EXR is not supported)")
    if output is not None and not output.lower().endswith((".glb", ".gltf")):
        raise AnimbakeError(f"-o {output}: the output must be .glb or .gltf")
    outs = [p for p in (output, vertices, poses, vat) if p]
    if len(set(outs)) != len(outs):
        raise AnimbakeError("two outputs name the same file")
    t0 = time.perf_counter()
    m = load(model)
    if not quiet and not as_json:
        for w in m.warnings:
            warn(w)
    report: dict = {}
    if output is not None:
        if start is not None or end is not None:
            raise AnimbakeError("--start/--end apply to --vertices/--poses/--vat; -o bakes "
                                "whole clips")
        r = bake_gltf(m, BakeOptions(fps=fps, animation=animation or "all", tolerance=tolerance,
                                     error_metric=error_metric, step_as_linear=step_as_linear,
                                     keep_weights=keep_weights), output, inputs=(model,))
        report["gltf"] = r.as_dict()
        if not quiet and not as_json:
            click.echo(format_report(r), err=True)
    if vertices or poses or vat:
        from ..evaluate import Evaluation, clip_range, frame_times
        anim = animation or "0"
        dev = device
        if device == "auto":
            from ..render.context import gl_available
            dev = "gpu" if gl_available() else "cpu"
        elif device == "gpu":
            from ..render.context import get_context
            get_context()  # a clear error now when there is no GL
        if vertices:
            opts = VertexCacheOptions(fps=fps, animation=anim, start=start, end=end, device=dev,
                                      warn=None if quiet else warn)
            arrays = bake_vertex_cache(m, opts)
            write_npz(vertices, arrays, inputs=(model,))
            n = arrays["times"].size
            verts = sum(a.shape[1] for k, a in arrays.items() if k != "times")
            report["vertices"] = {"file": vertices, "frames": int(n), "vertices": int(verts),
                                  "device": dev}
            if not quiet and not as_json:
                click.echo(f"wrote {vertices}: {n} frames x {verts} vertices in "
                           f"{len(arrays) - 1} primitive(s) ({dev})", err=True)
        if poses or vat:
            s0, e0 = clip_range(m, anim)
            times = frame_times(s0 if start is None else start, e0 if end is None else end, fps)
            ev = Evaluation.create(m, anim, times)
            if poses:
                from ..bake.poses import pose_arrays
                arr = pose_arrays(ev)
                write_npz(poses, arr, inputs=(model,))
                report["poses"] = {"file": poses, "frames": int(times.size),
                                   "animated_nodes": int(arr["nodes"].size)}
                if not quiet and not as_json:
                    click.echo(f"wrote {poses}: {times.size} frames, {arr['nodes'].size} "
                               f"animated nodes, {len(m.skins)} skin(s)", err=True)
            if vat:
                from ..bake.vat import write_vat
                pos, nrm, names = [], [], []
                for inst in ev.instances:
                    for p, d in enumerate(ev.deform_cpu(inst)):
                        if d.positions.shape[1]:
                            pos.append(d.positions)
                            nrm.append(d.normals)
                            names.append(f"node{inst.node}_prim{p}")
                files = write_vat(vat, ev, pos, nrm, names, fps, inputs=(model,),
                                  warn=None if quiet else warn)
                report["vat"] = {"files": files, "frames": int(times.size)}
                if not quiet and not as_json:
                    click.echo(f"wrote {', '.join(files)}", err=True)
    report["seconds"] = time.perf_counter() - t0
    if as_json:
        click.echo(json.dumps(report, indent=2))
