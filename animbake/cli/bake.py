"""``animbake bake MODEL``: baked glTF (-o), vertex cache, poses, VAT."""

from __future__ import annotations

import time

import click

from .. import defaults
from ..api.bake import BakeCommand
from .options import (animation_option, command_of, device_opt, end_opt, finish_report, json_opt,
                      model_arg, path_option, quiet_opt, say, set_quiet, skinning_opt,
                      start_opt)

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
@click.option("--compress", type=click.Choice(["meshopt"]), default=None,
              help="-o: write EXT_meshopt_compression (quantised within the tolerance; "
                   "the error is measured on the decoded file).")
@click.option("--keep-grid", is_flag=True,
              help="-o with --fps N: keep every grid key (default: only the keys that change "
                   "the result).")
@click.option("--vertices", type=click.Path(), default=None,
              help="Write a vertex cache, streamed: OUT.npz, DIR/ (one .npy per array) or "
                   "OUT.usdc|.usda|.usd (USD point cache); world-space positions per frame.")
@path_option("--poses",
             help="Write pose arrays (.npz): local TRS and joint world matrices per frame.")
@path_option("--vat", help="Write a vertex animation texture (16-bit .png + .json).")
@click.option("--vat-width", type=int, default=None, metavar="W",
              help="--vat: texels per row; more vertices wrap onto further rows of the "
                   "frame [default: at most 8192, as few rows as fit].")
@device_opt
@skinning_opt
@json_opt
@quiet_opt
def bake(model, output, fps, animation, start, end, tolerance, error_metric, interpolation,
         quantize, rotation_only, step_as_linear, keep_weights, compress, vertices, poses, vat,
         vat_width, device, skinning, as_json, quiet, keep_grid=False):
    """Bake MODEL's animation: a reduced glTF (-o), a vertex cache, poses or a VAT.

    With no output option, writes ./<stem>_baked.glb (as -o).
    """
    cmd = command_of(BakeCommand, click.get_current_context().params).check()
    t0 = time.perf_counter()
    set_quiet(quiet or as_json)
    report = cmd.run(say=None if quiet or as_json else say)
    finish_report(report, t0, as_json)
