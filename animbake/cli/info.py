"""``animbake info MODEL [--json]``."""

from __future__ import annotations

import json

import click

from ..describe import describe, format_text
from ..io import load
from .options import json_opt, model_arg


@click.command()
@model_arg
@json_opt
def info(model, as_json):
    """Describe MODEL: scenes, nodes, meshes, skins, animations, extensions."""
    m = load(model)
    d = describe(m)
    if as_json:
        from ..gl.context import choose_device, gl_info
        d["gl"] = gl_info()
        dev, why = choose_device("auto", probe=True)  # the context exists already
        d["device"] = {"vertex_cache": dev, "reason": why}
        click.echo(json.dumps(d, indent=2))
    else:
        click.echo(format_text(d))
