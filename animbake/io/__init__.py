"""glTF input and output: the only package that knows the file format."""

from .reader import SUPPORTED_REQUIRED, load

__all__ = ["load", "SUPPORTED_REQUIRED"]
