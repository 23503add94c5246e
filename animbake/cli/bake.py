"""``animbake bake MODEL --fps F --vertices OUT.npz``."""

from __future__ import annotations

import time

import click

from ..bake.vertex_cache import VertexCacheOptions, bake_vertex_cache, write_npz
from ..errors import AnimbakeError
from ..io import load
from .options import (animation_opt, device_opt, end_opt, fps_opt, model_arg, quiet_opt,
                      start_opt, warn)


@click.command()
@model_arg
@fps_opt
@animation_opt
@start_opt
@end_opt
@click.option("--vertices", type=click.Path(dir_okay=False), default=None,
              help="Write a vertex cache (.npz): world-space positions per frame.")
@device_opt
@quiet_opt
def bake(model, fps, animation, start, end, vertices, device, quiet):
    """Bake MODEL's animation onto a fixed frame grid."""
    if vertices is None:
        raise AnimbakeError("nothing to write: give --vertices OUT.npz")
    if not vertices.lower().endswith(".npz"):
        raise AnimbakeError(f"--vertices {vertices}: the vertex cache is an .npz file")
    t0 = time.perf_counter()
    m = load(model)
    if not quiet:
        for w in m.warnings:
            warn(w)
    dev = device
    if device == "auto":
        from ..render.context import gl_available
        dev = "gpu" if gl_available() else "cpu"
    elif device == "gpu":
        from ..render.context import get_context
        get_context()  # a clear error now when there is no GL
    opts = VertexCacheOptions(fps=fps, animation=animation, start=start, end=end, device=dev)
    arrays = bake_vertex_cache(m, opts)
    write_npz(vertices, arrays, inputs=(model,))
    if not quiet:
        n = arrays["times"].size
        verts = sum(a.shape[1] for k, a in arrays.items() if k != "times")
        click.echo(f"wrote {vertices}: {n} frames x {verts} vertices in "
                   f"{len(arrays) - 1} primitive(s), {time.perf_counter() - t0:.2f}s", err=True)
