"""``animbake info MODEL [--json]``."""

from __future__ import annotations

import json

import click

from ..api.inspect import InfoCommand
from ..describe import format_text
from .options import command_of, json_opt, model_arg


@click.command()
@model_arg
@json_opt
def info(model, as_json):
    """Describe MODEL: scenes, nodes, meshes, skins, animations, extensions."""
    d = command_of(InfoCommand, click.get_current_context().params).run()
    if as_json:
        from ..gl.context import choose_device, gl_info
        d["gl"] = gl_info()
        dev, why = choose_device("auto", probe=True)  # the context exists already
        d["device"] = {"vertex_cache": dev, "reason": why}
        click.echo(dumps(d))
    else:
        click.echo(format_text(d))


def dumps(d: dict) -> str:
    """The JSON text of ``info --json``: one top-level key per line group,
    each item of a list (nodes, meshes, ...) compact on its own line.

    The same document as ``json.dumps(d, indent=2)`` would give, written by
    json's C encoder (the indenting encoder is pure Python: 6 s for a file
    of 100k nodes instead of 0.3 s).
    """
    enc = json.JSONEncoder(separators=(", ", ": "))
    out = []
    for k, v in d.items():
        if isinstance(v, list) and v:
            items = ",\n".join("    " + enc.encode(x) for x in v)
            body = "[\n" + items + "\n  ]"
        else:
            body = json.dumps(v, indent=2).replace("\n", "\n  ")
        out.append(f"  {json.dumps(k)}: {body}")
    return "{\n" + ",\n".join(out) + "\n}"
