"""``animbake render MODEL [-o OUTPUT]``."""

from __future__ import annotations

import re
import sys

import click

from .. import defaults
from ..errors import UsageError
from ..modelcache import load  # every model read: the batch cache, protected files
from ..render.renderer import RenderOptions
from .options import (animation_opt, diagnostics, end_opt, fps_opt, json_opt, model_arg, note,
                      path_option, quiet_opt, set_quiet, start_opt, verbose_opt, warn)
from .options import skinning_opt

_D = RenderOptions()


def _size(spec: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", spec or "")
    if not m:
        raise UsageError(f"--size {spec!r}: use WIDTHxHEIGHT, e.g. 512x512")
    return int(m.group(1)), int(m.group(2))


def _margin(spec: str | None) -> float | None:
    if spec is None:
        return None
    s = spec.strip()
    try:
        v = float(s[:-1]) / 100 if s.endswith("%") else float(s)
    except ValueError:
        raise UsageError(f"--margin {spec!r}: use a fraction of the frame (0.05) or a "
                         "percentage (5%), in [0, 0.45]") from None
    return v


@click.command()
@model_arg
@path_option("-o", "--output",
             help="frames/walk_####.png (or %04d), one .png, .gif, .webp, .apng or .mp4 "
                  "[default: ./<stem>_frames/<stem>_####.png].")
@path_option("--contact-sheet", help="Also write a PNG tiling 12 frames (or the --frames "
                                     "given), numbered and timed.")
@fps_opt
@animation_opt
@start_opt
@end_opt
@click.option("--frames", default=None, metavar="LIST",
              help="Frame numbers (from 1): 1-100, 1-100x2, 1-3,5,7-20:2.")
@click.option("--time", "time_", type=float, default=None, help="Render one still at T seconds.")
@click.option("--size", default=f"{_D.width}x{_D.height}", show_default=True, metavar="WxH")
@click.option("--samples", type=int, default=_D.samples, show_default=True,
              help="MSAA samples: 0 = off, or a power of two.")
@click.option("--background", default="dark", show_default=True,
              metavar="COLOR|transparent", help="Name, #rrggbb, r,g,b or transparent.")
@click.option("--yaw", type=float, default=None, help="Orbit yaw, degrees [default: 30].")
@click.option("--pitch", type=float, default=None, help="Orbit pitch, degrees [default: 15].")
@click.option("--distance", type=float, default=None, help="Orbit distance [default: fitted].")
@click.option("--zoom", type=float, default=None, help="> 1 closer, < 1 further [default: 1].")
@click.option("--margin", default=None, metavar="F|P%",
              help="Frame left free on each side by the fit [default: 5%].")
@click.option("--turntable", is_flag=True, help="One full orbit over the clip.")
@click.option("--camera", default=None, metavar="NAME|INDEX", help="Use a glTF camera.")
@path_option("--save-camera", help="Write the camera used as JSON.")
@path_option("--load-camera", help="Use a camera written by --save-camera, as is.")
@click.option("--camera-only", is_flag=True,
              help="With --save-camera: fit the shot's camera and write it; render nothing "
                   "(batch gives every chunk of a shot this one camera).")
@click.option("--png-compression", type=int, default=defaults.PNG_COMPRESSION,
              show_default=True, help="PNG zlib level 0-9 (1: faster, larger files).")
@click.option("--encode-threads", type=click.IntRange(0, 64), default=defaults.ENCODE_THREADS,
              show_default=True,
              help="Threads encoding frames while the next render (0: in the render loop).")
@click.option("--grid", is_flag=True, help="Draw a ground grid (shows root motion).")
@skinning_opt
@json_opt
@quiet_opt
@verbose_opt
@click.pass_context
def render(ctx, model, output, contact_sheet, fps, animation, start, end, frames, time_, size,
           samples, background, yaw, pitch, distance, zoom, margin, turntable, camera,
           save_camera, load_camera, camera_only, png_compression, encode_threads, grid,
           skinning, as_json, quiet, verbose):
    """Render MODEL's animation to PNG frames, GIF/WebP/APNG, MP4 or a contact sheet."""
    from ..evaluate import animation_note
    from ..render.job import RenderJob, default_output, parse_color, plan_times, run

    w, h = _size(size)
    opts = RenderOptions(width=w, height=h, samples=samples, background=parse_color(background),
                         yaw=yaw, pitch=pitch, distance=distance, zoom=zoom,
                         margin=_margin(margin), turntable=turntable, camera=camera, grid=grid,
                         skinning=skinning)
    if camera_only and (save_camera is None or output or contact_sheet):
        raise UsageError("--camera-only writes the --save-camera file only: give "
                         "--save-camera CAMERA.json, and no -o or --contact-sheet")
    if output is None and contact_sheet is None and not camera_only:
        output = default_output(model)
    job = RenderJob(output=output, contact_sheet=contact_sheet, fps=fps, animation=animation,
                    start=start, end=end, frames=frames, time=time_, options=opts,
                    save_camera=save_camera, load_camera=load_camera,
                    png_compression=png_compression, threads=encode_threads)
    set_quiet(quiet or as_json)
    m = load(model)
    diagnostics().extend(m.warnings)
    if not m.instances():
        warn(f"{model}: the default scene draws no mesh; the images will be empty")
    if ctx.get_parameter_source("animation") == click.core.ParameterSource.DEFAULT:
        msg = animation_note(m, animation)
        if msg:
            note(msg, kind="animation-all")
    if verbose:
        from ..gl.context import gl_info
        gi = gl_info()
        if gi["available"]:
            click.echo(f"OpenGL: {gi['renderer']}, {gi['version']}", err=True)
    if camera_only:  # the shot's camera, as every render of the job fits it
        from ..render.job import check_job, save_camera as write_camera, shot_camera
        check_job(job)
        write_camera(save_camera, shot_camera(m, job, warn)[0], (model,))
        if not quiet and not as_json:
            click.echo(f"wrote {save_camera}", err=True)
        return
    plan = plan_times(m, job)
    if not quiet and not as_json and sys.stderr.isatty():
        with click.progressbar(length=len(plan[1]), label="rendering", file=sys.stderr) as bar:
            res = run(m, job, inputs=(model,), progress=bar.update, plan=plan, warn=warn,
                      note=note)
    else:
        res = run(m, job, inputs=(model,), plan=plan, warn=warn, note=note)
    if as_json:
        import json
        doc = {"files": res.files, "frames": res.frames, "size": [w, h],
               "samples": res.samples, "fps": fps, "skinning": skinning,
               "camera": res.camera.to_json() if res.camera is not None else None,
               "warnings": diagnostics().as_list()}
        click.echo(json.dumps(doc, indent=2))
    elif not quiet:
        from ..render.frames import is_pattern
        seq = job.output is not None and is_pattern(job.output)
        parts = [f"{job.output} ({res.frames} PNG files)"] if seq else []
        parts += [f for f in res.files if not seq or f in (contact_sheet, save_camera)]
        what = ", ".join(parts)
        ms = f", {res.samples}x MSAA" if res.samples > 1 else ""
        click.echo(f"wrote {what}: {res.frames} frame(s) {w}x{h}{ms}", err=True)
