"""glTF input and output: the only package that knows the file format."""

from .reader import load, load_bytes, load_stream
from .validate import SUPPORTED_REQUIRED

__all__ = ["load", "load_bytes", "load_stream", "SUPPORTED_REQUIRED"]
