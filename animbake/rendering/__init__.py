"""OpenGL rendering: the only package that imports moderngl."""
