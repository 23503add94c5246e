"""animbake: bake and render glTF 2.0 animation, headless.

The public API (stable; everything else is internal)::

    import animbake

    m = animbake.load("Fox.glb")                      # path, bytes or Model
    v = animbake.vertices(m, [0.0, 0.5, 1.0], animation="Walk")
    v["node1_prim0"].shape                            # (3, 1728, 3) float32
    animbake.render(m, "walk.gif", animation="Walk", fps=24).files
    animbake.bake(m, "fox_baked.glb", tolerance="0.1%").max_error
    animbake.bake_vertices(m, "fox.npz", animation="Run")

Errors are :class:`AnimbakeError` (bad input; :class:`UsageError` for a bad
argument), with the message the command line prints after ``error:``.
Problems worked around are :class:`AnimbakeWarning` through :mod:`warnings`
(:class:`AnimbakeNote` for advice). docs/api.md documents each function.

Data flows one way: read (:mod:`animbake.io`) -> sample (:mod:`animbake.anim`)
-> pose (:mod:`animbake.skeleton`) -> deform (:mod:`animbake.skin`) -> render
(:mod:`animbake.rendering`) or write (:mod:`animbake.baking`, :mod:`animbake.io`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from .errors import AnimbakeError, AnimbakeNote, AnimbakeWarning, UsageError

__version__ = "0.1.0"

#: public name -> module of animbake.api that defines it
_LAZY = {
    "load": "common", "vertices": "bake", "bake": "bake", "bake_vertices": "bake",
    "bake_poses": "bake", "bake_vat": "bake", "render": "render", "retarget": "retarget",
    "attach": "attach", "describe": "inspect", "curves": "inspect",
    "BakeCommand": "bake", "RenderCommand": "render", "RetargetCommand": "retarget",
    "AttachCommand": "attach", "CurvesCommand": "inspect", "InfoCommand": "inspect",
}

__all__ = ["__version__", "AnimbakeError", "UsageError", "AnimbakeWarning", "AnimbakeNote",
           *_LAZY]


def __getattr__(name: str):
    # The functions are imported on first use, not here: `animbake --version` and
    # batch scripts that run the command thousands of times must not pay for numpy,
    # the reader and the renderer when they need none of them.
    mod = _LAZY.get(name)
    if mod is None:
        raise AttributeError(f"module 'animbake' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".api.{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # for type checkers and editors: the same names, eagerly
    from .api.bake import (BakeCommand, bake, bake_poses, bake_vat, bake_vertices,
                           vertices)
    from .api.common import load
    from .api.inspect import CurvesCommand, InfoCommand, curves, describe
    from .api.render import RenderCommand, render
    from .api.attach import AttachCommand, attach
    from .api.retarget import RetargetCommand, retarget
