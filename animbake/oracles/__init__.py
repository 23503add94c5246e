"""The numpy oracles of the compiled kernels: one module per kernel.

Each module is named after the C kernel it checks (``lbs`` for
``skin/_lbs.c``, ``world`` for ``skeleton/_world.c``, ``interp`` for
``anim/_interp.c``, ``refine`` for ``bake/_refine.c``, ``resolve`` for
``rendering/_resolve.c``), and each oracle
function has the same name and signature as the compiled entry point it
checks (or the wrapper of it in the package's ``compiled.py``), so the
tests compare the two call for call, and a wrapper whose extension is not
built (:mod:`animbake.backend`) calls its oracle instead. The oracles follow
the glTF 2.0 specification literally, in plain numpy; speed is the compiled
kernels' job.
"""
