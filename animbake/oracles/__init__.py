"""Numpy oracles of the compiled kernels: one module per kernel, named after it
(lbs, world, interp, refine); each function has the name and signature of the
compiled entry point (or its wrapper) it checks, and the tests compare them."""
