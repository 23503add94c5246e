"""Looking at a model: its description (``animbake info``) and a plot of its
animation curves (``animbake curves``).

    >>> d = animbake.describe("Fox.glb")
    >>> [a["name"] for a in d["animations"]]
    ['Survey', 'Walk', 'Run']
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from ..plot import plot_curves
from ..description import describe as describe_model
from .common import ModelLike, inputs_of, load, public


@public
def describe(model: ModelLike) -> dict:
    """Scenes, nodes, meshes, skins, animations and extensions of a model, as
    plain data: the document of ``info --json`` without its ``gl`` and
    ``device`` parts (which describe this machine, not the file)."""
    return describe_model(load(model))


@dataclass
class InfoCommand:
    """``animbake info``: the description of a model (:func:`describe`)."""

    model: ModelLike

    def run(self) -> dict:
        return describe_model(load(self.model))


@dataclass
class CurvesCommand:
    """``animbake curves``: a plot of the animation curves."""

    model: ModelLike
    output: str
    animation: str | int = "0"
    #: node names or indices to plot (default: every animated node)
    nodes: tuple = ()
    #: a baked file whose keys are overlaid (same node order)
    baked: ModelLike | None = None

    def run(self) -> int:
        """Write the plot; returns the number of channels drawn."""
        m = load(self.model)
        b = load(self.baked) if self.baked is not None else None
        inputs = inputs_of(m) + (inputs_of(b) if b is not None else ())
        return plot_curves(m, self.output, str(self.animation), tuple(self.nodes), b,
                           inputs=inputs)


@public
def curves(model: ModelLike, output: str | os.PathLike, *, animation: str | int = "0",
           nodes=(), baked: ModelLike | None = None) -> int:
    """Plot ``model``'s curves to a PNG: source keys, the evaluated curve and,
    with ``baked``, its keys. Returns the number of channels drawn."""
    return CurvesCommand(model, os.fspath(output), animation, tuple(str(n) for n in nodes),
                         baked).run()
