"""glTF input and output: the only package that knows the file format."""

from .reader import SUPPORTED_REQUIRED, load, load_bytes, load_stream

__all__ = ["load", "load_bytes", "load_stream", "SUPPORTED_REQUIRED"]
