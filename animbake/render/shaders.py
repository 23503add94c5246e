"""Moved to :mod:`animbake.gl.shaders` (shared by render and GPU skinning); kept so
``from animbake.render.shaders import ...`` keeps working."""

from ..gl.shaders import *  # noqa: F401,F403
