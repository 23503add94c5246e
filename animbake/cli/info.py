"""``animbake info MODEL [--json]``."""

from __future__ import annotations

import json
import os
import shutil
import sys

import click

from .. import backend
from ..api.inspect import InfoCommand
from ..description import format_text
from ..errors import UsageError
from ..io import load_stream
from .options import command_of, json_opt, model_arg, warn


@click.command()
@model_arg
@json_opt
def info(model, as_json):
    """Describe MODEL: scenes, nodes, meshes, skins, animations, extensions.

    MODEL - reads the model from standard input (relative URIs resolve
    against the current folder).
    """
    params = dict(click.get_current_context().params)
    if model == "-":
        params["model"] = _stdin_model()
    d = command_of(InfoCommand, params).run()
    if as_json:
        click.echo(dumps(with_machine(d)))
    else:
        click.echo(format_text(d, terminal_width()))


def with_machine(d: dict) -> dict:
    """``info --json``'s document: the model's description and what this machine
    runs it with (kernels, OpenGL, the vertex cache's device)."""
    # GL only for --json: `animbake info` stays light (no context, no moderngl)
    from ..gl.context import choose_device, gl_info
    d["backend"] = {"kernels": backend.in_use(), "each": backend.kernels()}
    d["gl"] = gl_info()
    dev, why = choose_device("auto", probe=True)  # the context exists already
    d["device"] = {"vertex_cache": dev, "reason": why}
    return d


def terminal_width() -> int | None:
    """The terminal's columns when stdout is one (or COLUMNS is set), else None:
    piped or redirected output keeps every name whole."""
    if os.environ.get("COLUMNS") or sys.stdout.isatty():
        return shutil.get_terminal_size().columns
    return None


def _stdin_model():
    """The model on standard input (a Model: its warnings are said here)."""
    stream = click.get_binary_stream("stdin")
    if stream.isatty():
        raise UsageError("info -: standard input is a terminal; pipe a model in "
                         "(animbake info - < model.glb)")
    m = load_stream(stream)
    for w in m.warnings:
        warn(w)
    return m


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
