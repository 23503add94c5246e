"""What every public function shares: models from a path, bytes or a
:class:`~animbake.model.Model`; warnings through :mod:`warnings`; error
messages in the caller's terms.

Library code reports problems with ``warn(message, kind=None)`` callables and
names command-line options in its error messages (``--time 99: outside the
clip``). The public functions pass :func:`warn`/:func:`note` down, which raise
:class:`~animbake.errors.AnimbakeWarning` through :mod:`warnings`; the command
line catches those and prints them once per kind (:mod:`animbake.diagnostics`).
An error that escapes a public function called from Python names the
function's keyword instead of the option (``time=99: outside the clip``); the
command line, which runs the same functions inside :func:`command_line`, keeps
the option names.
"""

from __future__ import annotations

import functools
import os
import re
from typing import Callable, Union

from ..modelcache import load as load_path  # every model read: batch cache, protected files
from ..errors import AnimbakeError
from ..io import load_bytes
from ..model import Model
from .context import _CLI, collected, command_line, note, warn

__all__ = ["ModelLike", "load", "inputs_of", "warn", "note", "collected", "command_line",
           "in_python_terms", "public"]

#: What every public function accepts as a model: a file path, the bytes of a
#: .glb or .gltf (a .gltf with only data URIs or a GLB's own buffer), or a
#: model returned by :func:`animbake.load`.
ModelLike = Union[str, "os.PathLike[str]", bytes, Model]

#: ``-o``/``-a`` and the options whose keyword differs from the option's name
_SHORT = {"-o": "output", "-a": "animation"}
_VALUED = re.compile(r"(?<![\w-])--([a-z][a-z0-9-]*) (?=[^\s:;,]+:)")
_FLAG = re.compile(r"(?<![\w-])--([a-z][a-z0-9-]*)")
_SHORT_FLAG = re.compile(r"(?<![\w-])(-o|-a)(?= |$|:)")


def load(model: ModelLike) -> Model:
    """Read and validate a glTF 2.0 file.

    Parameters
    ----------
    model : str, os.PathLike, bytes or Model
        A ``.gltf``/``.glb`` path, or the file's bytes; a Model is returned as
        it is.

    Returns
    -------
    Model
        Plain data: node TRS, meshes as numpy arrays, skins, clips. The file's
        own problems that animbake worked around are raised as
        :class:`~animbake.errors.AnimbakeWarning` (once per load).

    Raises
    ------
    AnimbakeError
        A file that is not valid glTF 2.0; the message names the place
        (``Fox.glb: accessors[3].count: ...``).

    Examples
    --------
    >>> m = animbake.load("samples/Fox.glb")
    >>> [c.name for c in m.clips]
    ['Survey', 'Walk', 'Run']
    """
    if isinstance(model, Model):
        return model
    if isinstance(model, (bytes, bytearray, memoryview)):
        m = load_bytes(bytes(model))
    elif isinstance(model, (str, os.PathLike)):
        m = load_path(os.fspath(model))
    else:
        raise TypeError(f"model: expected a path, bytes or an animbake Model, not "
                        f"{type(model).__name__}")
    for w in m.warnings:
        warn(w)
    return m


def inputs_of(model: Model) -> tuple[str, ...]:
    """The files a model was read from, which no output may replace."""
    return (model.path,) if model.path and os.path.exists(model.path) else ()


def in_python_terms(message: str) -> str:
    """``message`` with the command-line option names replaced by keywords.

    >>> in_python_terms("--time 99: outside the clip (0 to 2.5 s)")
    'time=99: outside the clip (0 to 2.5 s)'
    >>> in_python_terms("--start/--end apply to --vertices")
    'start/end apply to vertices'
    """
    def kw(name: str) -> str:
        return name.replace("-", "_")
    message = _VALUED.sub(lambda m: kw(m.group(1)) + "=", message)
    message = _FLAG.sub(lambda m: kw(m.group(1)), message)
    return _SHORT_FLAG.sub(lambda m: _SHORT[m.group(1)], message)


def public(fn: Callable) -> Callable:
    """Mark a function of the public API: errors escaping it to a Python
    caller speak of keywords, not command-line options."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if _CLI.get():
            return fn(*args, **kwargs)
        try:
            return fn(*args, **kwargs)
        except AnimbakeError as e:
            text = in_python_terms(str(e))
            if text == str(e):
                raise
            raise type(e)(text) from None
    return wrapper
