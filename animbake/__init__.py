"""animbake: bake and render glTF 2.0 animation from the command line.

Data flows one way: read -> sample -> pose -> deform -> render or write.

- :mod:`animbake.io` reads (and writes) glTF; it is the only module that
  knows the file format.
- :mod:`animbake.anim` samples animation channels at arrays of times.
- :mod:`animbake.skeleton` turns local TRS into world matrices.
- :mod:`animbake.skin` deforms meshes (CPU oracle, GPU path).
- :mod:`animbake.render` draws frames with OpenGL (moderngl).
- :mod:`animbake.cli` is the ``animbake`` command.
"""

__version__ = "0.1.0"
