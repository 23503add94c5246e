"""Bake transforms: one per file, each with an options object and defaults."""
