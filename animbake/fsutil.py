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
    with atomic_paths([path], inputs) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_paths(paths: list[str], inputs: tuple[str, ...] = ()):
    """Several files of one output, which appear together or not at all.

    Every path is checked before anything is written (a folder in the way of
    the third file fails before the first is made). Yields the temporary
    paths beside them, in order, keeping each extension; on success all are
    renamed into place; on any failure none is left, and those already
    renamed are removed again. An OSError while writing is an
    :class:`AnimbakeError` naming the file.
    """
    if len(set(map(os.path.abspath, paths))) != len(paths):
        raise AnimbakeError("two files of one output have the same name")
    finals = [check_output_path(p, inputs) for p in paths]
    tmps: list[str] = []
    current = paths[0]
    try:
        for p, ap in zip(paths, finals):
            current = p
            d, base = os.path.split(ap)
            stem, ext = os.path.splitext(base)
            fd, tmp = tempfile.mkstemp(prefix=f".{stem}.", suffix=f".part{ext}", dir=d)
            os.close(fd)
            tmps.append(tmp)
        current = paths[0] if len(paths) == 1 else ", ".join(paths)
        yield list(tmps)
        # mkstemp makes 0600 files; outputs get the usual umask-based mode
        mask = os.umask(0)
        os.umask(mask)
        done = []
        try:
            for p, ap, tmp in zip(paths, finals, tmps):
                current = p
                os.chmod(tmp, 0o666 & ~mask)
                os.replace(tmp, ap)
                done.append(ap)
        except OSError:
            for ap in done:
                _unlink(ap)
            raise
    except OSError as e:
        raise AnimbakeError(f"{current}: cannot write ({e.strerror})") from None
    finally:
        for tmp in tmps:
            _unlink(tmp)  # a no-op for the renamed ones


def _unlink(p: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(p)


#: The zip timestamp of every .npz entry (the earliest a zip can store), so the
#: same arrays give the same bytes whenever and wherever they are written.
NPZ_DATE_TIME = (1980, 1, 1, 0, 0, 0)


def save_npz(file, arrays: dict) -> None:
    """``np.savez`` (uncompressed, readable by ``np.load``) with fixed zip timestamps.

    ``np.savez`` stamps each entry with the current time, so two runs give
    different bytes; here every entry gets :data:`NPZ_DATE_TIME` and mode 0644.

    Parameters
    ----------
    file : a path or a binary file object opened for writing
    arrays : dict of name -> numpy array (any shape and dtype but object)
    """
    import zipfile

    import numpy as np

    with zipfile.ZipFile(file, mode="w", compression=zipfile.ZIP_STORED, allowZip64=True) as z:
        for name, a in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=NPZ_DATE_TIME)
            info.compress_type = zipfile.ZIP_STORED
            info.external_attr = 0o644 << 16
            with z.open(info, "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(a), allow_pickle=False)
