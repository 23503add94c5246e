"""Moved to :mod:`animbake.gl.context` (shared by render and GPU skinning); kept so
``from animbake.render.context import ...`` keeps working."""

from ..gl.context import *  # noqa: F401,F403
