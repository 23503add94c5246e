"""Atomic output: write under a temporary name, rename when complete.

A failure at any point leaves no file that looks complete, and never
touches anything but the temporary file and the path the user named.
"""

from __future__ import annotations

import contextlib
import os
import tempfile

from .errors import AnimbakeError


def check_output_path(path: str, inputs: tuple[str, ...] = ()) -> str:
    """Validate an output path; returns its absolute form.

    Refuses to overwrite an input and to write into a directory path.
    Creates missing parent folders of the named path.
    """
    if not path:
        raise AnimbakeError("empty output path")
    ap = os.path.abspath(path)
    for i in inputs:
        if os.path.exists(i) and os.path.exists(ap) and os.path.samefile(i, ap):
            raise AnimbakeError(f"{path}: output would overwrite the input file")
    if os.path.isdir(ap):
        raise AnimbakeError(f"{path}: is a directory")
    parent = os.path.dirname(ap)
    try:
        os.makedirs(parent, exist_ok=True)
    except OSError as e:
        raise AnimbakeError(f"{path}: cannot create folder {parent} ({e.strerror})") from None
    return ap


@contextlib.contextmanager
def atomic_path(path: str, inputs: tuple[str, ...] = ()):
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    The temporary name keeps the extension, for writers that look at it.
    """
    ap = check_output_path(path, inputs)
    d, base = os.path.split(ap)
    stem, ext = os.path.splitext(base)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".part{ext}", dir=d)
    except OSError as e:
        raise AnimbakeError(f"{path}: cannot write ({e.strerror})") from None
    os.close(fd)
    try:
        yield tmp
        # mkstemp makes 0600 files; outputs get the usual umask-based mode
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, ap)
    except OSError as e:
        _unlink(tmp)
        raise AnimbakeError(f"{path}: cannot write ({e.strerror})") from None
    except BaseException:
        _unlink(tmp)
        raise


@contextlib.contextmanager
def atomic_paths(paths: list[str], inputs: tuple[str, ...] = ()):
    """Several files of one output, which appear together or not at all.

    Every path is checked before anything is written (a folder in the way of
    the third file fails before the first is made). Yields the temporary
    paths, in order; on success all are renamed into place; on any failure
    none is left, and those already renamed are removed again.
    """
    if len(set(map(os.path.abspath, paths))) != len(paths):
        raise AnimbakeError("two files of one output have the same name")
    for p in paths:
        check_output_path(p, inputs)
    with contextlib.ExitStack() as stack:
        tmps = []
        for p in paths:
            ap = os.path.abspath(p)
            d, base = os.path.split(ap)
            stem, ext = os.path.splitext(base)
            try:
                fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".part{ext}", dir=d)
            except OSError as e:
                raise AnimbakeError(f"{p}: cannot write ({e.strerror})") from None
            os.close(fd)
            stack.callback(_unlink, tmp)  # a no-op for the renamed ones
            tmps.append(tmp)
        yield tmps
        mask = os.umask(0)
        os.umask(mask)
        done = []
        try:
            for p, tmp in zip(paths, tmps):
                os.chmod(tmp, 0o666 & ~mask)
                os.replace(tmp, os.path.abspath(p))
                done.append(p)
        except OSError as e:
            for q in done:
                _unlink(os.path.abspath(q))
            raise AnimbakeError(f"{p}: cannot write ({e.strerror})") from None


def _unlink(p: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(p)
