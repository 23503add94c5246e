"""``animbake curves MODEL -o curves.png``."""

from __future__ import annotations

import click

from ..api.inspect import CurvesCommand
from .options import animation_opt, command_of, model_arg, path_option, quiet_opt


@click.command()
@model_arg
@path_option("-o", "--output", required=True, help="The plot (.png).")
@animation_opt
@click.option("--node", "nodes", multiple=True, metavar="NAME|INDEX",
              help="Plot only these nodes (repeatable) [default: every animated node].")
@path_option("--baked", help="Overlay the keys of a baked file (same node order).")
@quiet_opt
def curves(model, output, animation, nodes, baked, quiet):
    """Plot MODEL's animation curves: source keys, evaluated curve, baked keys."""
    n = command_of(CurvesCommand, click.get_current_context().params).run()
    if not quiet:
        click.echo(f"wrote {output}: {n} channel(s)", err=True)
