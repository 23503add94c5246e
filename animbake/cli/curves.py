"""``animbake curves MODEL -o curves.png``."""

from __future__ import annotations

import click

from ..curves import plot_curves
from ..modelcache import load  # every model read: the batch cache, protected files
from .options import animation_opt, model_arg, path_option, quiet_opt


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
    m = load(model)
    b = load(baked) if baked else None
    n = plot_curves(m, output, animation, tuple(nodes), b, inputs=(model,) + ((baked,) if baked
                                                                                else ()))
    if not quiet:
        click.echo(f"wrote {output}: {n} channel(s)", err=True)
