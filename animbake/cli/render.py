"""``animbake render MODEL [-o OUTPUT]``."""

from __future__ import annotations

import json
import sys

import click

from .. import defaults
from ..api.render import RenderCommand
from ..rendering.options import RenderOptions  # no OpenGL until frames are drawn
from .options import (animation_opt, command_of, diagnostics, end_opt, fps_opt, json_opt, model_arg,
                      path_option, quiet_opt, set_quiet, skinning_opt, start_opt, verbose_opt)

_D = RenderOptions()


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
              help="Frame numbers (from 1), fileseq's grammar: 1-100, 1-100x2 (every 2nd), "
                   "1-100y2 (the others), 1-100:3 (all, in passes), 1-3,5.")
@click.option("--time", "time_", type=float, default=None, help="Render one still at T seconds.")
@click.option("--size", default=f"{_D.width}x{_D.height}", show_default=True, metavar="WxH")
@click.option("--samples", type=int, default=_D.samples, show_default=True,
              help="MSAA samples: 0 = off, or a power of two.")
@click.option("--antialias", type=click.Choice(["auto", "msaa", "supersample"]),
              default=_D.antialias, show_default=True,
              help="How --samples are taken: auto = msaa on a GPU, supersample (drawn "
                   "larger, box-filtered) on a software OpenGL such as llvmpipe.")
@click.option("--background", default="dark", show_default=True,
              metavar="COLOR|transparent", help="Name, #rrggbb, r,g,b or transparent.")
@click.option("--yaw", type=float, default=None, help="Orbit yaw, degrees [default: 30].")
@click.option("--pitch", type=float, default=None, help="Orbit pitch, degrees [default: 15].")
@click.option("--distance", type=float, default=None, help="Orbit distance [default: fitted].")
@click.option("--zoom", type=float, default=None, help="> 1 closer, < 1 further [default: 1].")
@click.option("--margin", default=None, metavar="F|P%",
              help="Frame left free on each side by the fit [default: 5%].")
@click.option("--turntable", is_flag=True, help="One full orbit over the clip.")
@click.option("--fit", type=click.Choice(["clip", "frame"]), default="clip", show_default=True,
              help="Frame the whole clip (every chunk gets one camera) or only the frames "
                   "rendered (thumbnails, posters).")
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
@click.option("--progress", type=click.Choice(["auto", "bar", "lines", "none"]), default="auto",
              show_default=True,
              help="auto: a bar on a terminal, nothing otherwise; lines: 'progress: N/M "
                   "frames' on stderr at most once a second (for farm managers' logs).")
@click.option("--lights", type=click.Choice(["file", "default"]), default=None,
              help="file: the scene's KHR_lights_punctual lights; default: the review "
                   "lights [default: file when the scene has lights].")
@skinning_opt
@json_opt
@quiet_opt
@verbose_opt
@click.pass_context
def render(ctx, model, output, contact_sheet, fps, animation, start, end, frames, time_, size,
           samples, antialias, background, yaw, pitch, distance, zoom, margin, turntable, fit,
           camera, save_camera, load_camera, camera_only, png_compression, encode_threads,
           grid, progress, lights, skinning, as_json, quiet, verbose):
    """Render MODEL's animation to PNG frames, GIF/WebP/APNG, MP4 or a contact sheet."""
    cmd = command_of(RenderCommand, ctx.params, animation_note=ctx.get_parameter_source(
        "animation") == click.core.ParameterSource.DEFAULT)
    job = cmd.job()
    set_quiet(quiet or as_json)
    if verbose:
        from ..gl.context import gl_info
        gi = gl_info()
        if gi["available"]:
            click.echo(f"OpenGL: {gi['renderer']}, {gi['version']}", err=True)
    if progress == "auto":
        progress = "bar" if not quiet and not as_json and sys.stderr.isatty() else "none"
    if progress == "lines":
        from ..rendering.progress import ProgressLines
        lines = []
        res = cmd.run(progress=lambda n: lines[0].update(n),
                      before=lambda m, frames: lines.append(ProgressLines(frames)))
    elif progress == "bar":
        bars = []

        def start_bar(m, frames):
            bars.append(click.progressbar(length=frames, label="rendering", file=sys.stderr))
            bars[0].__enter__()
        try:
            res = cmd.run(progress=lambda n: bars[0].update(n), before=start_bar)
        finally:
            if bars:
                bars[0].__exit__(None, None, None)
    else:
        res = cmd.run()
    w, h = job.options.width, job.options.height
    if as_json:
        doc = {"files": res.files, "frames": res.frames, "size": [w, h],
               "samples": res.samples, "antialias": res.antialias, "fps": fps, "skinning": skinning,
               "camera": res.camera.to_json() if res.camera is not None else None,
               "warnings": diagnostics().as_list()}
        click.echo(json.dumps(doc, indent=2))
    elif not quiet:
        from ..rendering.frames import is_pattern
        seq = job.output is not None and is_pattern(job.output)
        parts = [f"{job.output} ({res.frames} PNG files)"] if seq else []
        parts += [f for f in res.files if not seq or f in (contact_sheet, save_camera)]
        what = ", ".join(parts)
        ms = f", {res.samples}x MSAA" if res.samples > 1 else ""
        if res.antialias == "supersample":
            ms = f", {res.samples}x supersampled"
        click.echo(f"wrote {what}: {res.frames} frame(s) {w}x{h}{ms}", err=True)
