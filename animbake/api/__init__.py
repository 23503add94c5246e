"""The public API's implementation, one module per command; import it from
:mod:`animbake` (its functions ``render()``, ``bake()``, ...).

Each command is a dataclass (:class:`~animbake.api.bake.BakeCommand`,
:class:`~animbake.api.render.RenderCommand`, ...) holding every option with its
default, a ``check()`` of everything that needs no model, and a ``run()``. The
``animbake`` command line builds these from its options and runs them; batch
workers run them from job lines; the functions of :mod:`animbake` build them
from keywords. One path, three doors.
"""
