"""``animbake render MODEL -o OUTPUT``."""

from __future__ import annotations

import re
import sys

import click

from ..errors import AnimbakeError, UsageError
from ..io import load
from ..render.renderer import RenderOptions
from .options import (animation_opt, end_opt, fps_opt, model_arg, path_option, quiet_opt,
                      diagnostics, set_quiet, start_opt, verbose_opt, warn)
from .options import skinning_opt

_D = RenderOptions()


def _size(spec: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", spec or "")
    if not m:
        raise UsageError(f"--size {spec!r}: use WIDTHxHEIGHT, e.g. 512x512")
    return int(m.group(1)), int(m.group(2))


@click.command()
@model_arg
@path_option("-o", "--output",
             help="frames/walk_####.png (or %04d), one .png, .gif, .webp, .apng or .mp4.")
@path_option("--contact-sheet", help="Also write a PNG tiling the frames, numbered and timed.")
@fps_opt
@animation_opt
@start_opt
@end_opt
@click.option("--frames", default=None, metavar="LIST",
              help="Frame numbers (from 1): 1-100, 1-100x2, 1-3,5,7-20:2.")
@click.option("--time", "time_", type=float, default=None, help="Render one still at T seconds.")
@click.option("--size", default=f"{_D.width}x{_D.height}", show_default=True, metavar="WxH")
@click.option("--samples", type=int, default=_D.samples, show_default=True,
              help="MSAA samples (0 = off).")
@click.option("--background", default="dark", show_default=True,
              metavar="COLOR|transparent", help="Name, #rrggbb, r,g,b or transparent.")
@click.option("--yaw", type=float, default=_D.yaw, show_default=True, help="Orbit yaw, degrees.")
@click.option("--pitch", type=float, default=_D.pitch, show_default=True,
              help="Orbit pitch, degrees.")
@click.option("--distance", type=float, default=None, help="Orbit distance [default: fitted].")
@click.option("--zoom", type=float, default=_D.zoom, show_default=True,
              help="> 1 closer, < 1 further.")
@click.option("--turntable", is_flag=True, help="One full orbit over the frames.")
@click.option("--camera", default=None, metavar="NAME|INDEX", help="Use a glTF camera.")
@click.option("--grid", is_flag=True, help="Draw a ground grid (shows root motion).")
@skinning_opt
@quiet_opt
@verbose_opt
def render(model, output, contact_sheet, fps, animation, start, end, frames, time_, size,
           samples, background, yaw, pitch, distance, zoom, turntable, camera, grid, skinning,
           quiet, verbose):
    """Render MODEL's animation to PNG frames, GIF/WebP/APNG, MP4 or a contact sheet."""
    from ..render.job import RenderJob, parse_color, plan_times, run

    w, h = _size(size)
    if samples < 0:
        raise UsageError("--samples must be >= 0")
    opts = RenderOptions(width=w, height=h, samples=samples, background=parse_color(background),
                         yaw=yaw, pitch=pitch, distance=distance, zoom=zoom,
                         turntable=turntable, camera=camera, grid=grid, skinning=skinning)
    job = RenderJob(output=output, contact_sheet=contact_sheet, fps=fps, animation=animation,
                    start=start, end=end, frames=frames, time=time_, options=opts)
    set_quiet(quiet)
    m = load(model)
    diagnostics().extend(m.warnings)
    if not m.instances():
        warn(f"{model}: the default scene draws no mesh; the images will be empty")
    if verbose:
        from ..render.context import gl_info
        gi = gl_info()
        if gi["available"]:
            click.echo(f"OpenGL: {gi['renderer']}, {gi['version']}", err=True)
    plan = plan_times(m, job) if output or contact_sheet else None
    if plan is not None and not quiet and sys.stderr.isatty():
        with click.progressbar(length=len(plan[1]), label="rendering", file=sys.stderr) as bar:
            res = run(m, job, inputs=(model,), progress=bar.update, plan=plan)
    else:
        res = run(m, job, inputs=(model,), plan=plan)
    if not quiet:
        what = res.files[0] if len(res.files) == 1 else f"{len(res.files)} files"
        click.echo(f"wrote {what}: {res.frames} frame(s) {w}x{h}", err=True)
