"""Moved to :mod:`animbake.gl.gpu_mesh` (shared by render and GPU skinning); kept so
``from animbake.render.gpu_mesh import ...`` keeps working."""

from ..gl.gpu_mesh import *  # noqa: F401,F403
