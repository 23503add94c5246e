"""Moved to :mod:`animbake.gl.deformer` (shared by render and GPU skinning); kept so
``from animbake.render.deformer import ...`` keeps working."""

from ..gl.deformer import *  # noqa: F401,F403
