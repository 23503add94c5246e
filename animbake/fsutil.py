"""Files animbake writes and side files it reads, safely.

Output rules (every command, every output kind):

* An output is written under a temporary name beside it and renamed into
  place when complete (:class:`PendingFiles`, the one publish helper): a
  failure at any point leaves no file that looks complete, and the several
  files of one output (``.gltf`` + ``.bin``, a ``DIR/`` vertex cache, a VAT)
  appear together or not at all.
* Temporary names are recognisably ours: ``.STEM.animbake-HOST-PID-RAND.partEXT``
  (HOST a short hash of the host name, RAND random). This process removes
  its own by exact name; the next run over the same output removes the ones
  a killed process left (:func:`remove_stale_temps`: our host and user, and
  a process id that is no longer alive). Nothing else is ever removed.
* An output is refused when it resolves (through symlinks, or as a hard link:
  the device and inode are compared) to a file this command reads: the
  model, its buffers and images, ``--load-camera``, ``--map``
  (:func:`protect` registers them as they are read).
* An output that is a folder, a FIFO, a device or a socket is refused, and
  so is one inside ``/dev``, ``/proc`` or ``/sys``.

Side files (jobs, cameras, maps) are read with :func:`read_side_file`: only
a regular file is opened (a FIFO would block ``open()`` forever), and at
most a stated number of bytes is read.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import hashlib
import os
import re
import secrets
import socket
import stat

from .errors import AnimbakeError

#: Folders no output may be written into (their files are not files).
SYSTEM_DIRS = ("/dev", "/proc", "/sys")

#: The longest path the kernel accepts (Linux PATH_MAX, terminating NUL included).
PATH_MAX = 4096

_HOST = hashlib.sha1(socket.gethostname().encode("utf-8", "replace")).hexdigest()[:4]
_TEMP = re.compile(r"^\.(?P<stem>.*)\.animbake-(?P<host>[0-9a-f]{4})-(?P<pid>\d+)-"
                   r"[0-9a-f]{8}\.part(?P<ext>.*)$", re.S)


# -- files this command reads: never an output -----------------------------------

#: (st_dev, st_ino) -> path as named, and realpath -> path as named. One per
#: process, not per thread: outputs are also written from encoder threads.
_REG: dict = {"ino": {}, "real": {}}


def _registry() -> dict:
    return _REG


def protect(paths, owner: str | None = None) -> None:
    """Register files this command reads, so that no output replaces them.

    Parameters
    ----------
    paths : iterable of str
        Files read (a model, its external buffers and images, a camera or map file).
    owner : str, optional
        What they belong to, for the error (``quad.gltf``).
    """
    reg = _registry()
    for p in paths:
        if not isinstance(p, str) or not p:
            continue
        shown = p if owner is None or p == owner else f"{p}, read for {owner}"
        with contextlib.suppress(OSError, ValueError):
            reg["real"].setdefault(os.path.realpath(p), shown)
            st = os.stat(p)
            reg["ino"].setdefault((st.st_dev, st.st_ino), shown)


def clear_protected() -> None:
    """Forget the files registered by :func:`protect` (a batch worker, between tasks)."""
    _REG["ino"].clear()
    _REG["real"].clear()


def protected_conflict(path: str, inputs=()) -> str | None:
    """The input file ``path`` would replace (as named), or None.

    ``inputs`` are checked as well as the registered files; symlinks are
    resolved and hard links found by device and inode.
    """
    reg = _registry()
    real = os.path.realpath(path)
    if real in reg["real"]:
        return reg["real"][real]
    try:
        st = os.stat(path)
    except OSError:
        st = None
    if st is not None and (st.st_dev, st.st_ino) in reg["ino"]:
        return reg["ino"][(st.st_dev, st.st_ino)]
    for i in inputs:
        if not i:
            continue
        if os.path.realpath(i) == real:
            return i
        if st is not None:
            with contextlib.suppress(OSError):
                si = os.stat(i)
                if (si.st_dev, si.st_ino) == (st.st_dev, st.st_ino):
                    return i
    return None


# -- checks of an output path ---------------------------------------------------------

#: False while a batch checks its jobs: the checks create no folder.
CREATE_FOLDERS: contextvars.ContextVar = contextvars.ContextVar("animbake_mkdirs", default=True)


def absolute(path: str) -> str:
    """``os.path.abspath``, with a clear error when the current folder was deleted."""
    try:
        return os.path.abspath(path)
    except FileNotFoundError:
        raise AnimbakeError(f"{path}: the current folder no longer exists (it was deleted "
                            "or moved); cd to an existing folder") from None


def check_cwd() -> None:
    """Refuse to run in a current folder that no longer exists."""
    try:
        os.getcwd()
    except FileNotFoundError:
        raise AnimbakeError("the current folder no longer exists (it was deleted or moved); "
                            "cd to an existing folder") from None


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _in_system_dir(real: str) -> bool:
    return any(real == d or real.startswith(d + "/") for d in SYSTEM_DIRS)


def name_max(folder: str) -> int:
    """The longest file name (bytes) the file system of an existing ``folder`` takes."""
    try:
        return int(os.pathconf(folder, "PC_NAME_MAX"))
    except (OSError, ValueError):
        return 255


def check_folder(path: str, shown: str | None = None) -> str:
    """Validate (and unless checking only, create) an output folder; returns its absolute form."""
    shown = shown or path
    ap = absolute(path)
    if len(os.fsencode(ap)) >= PATH_MAX:
        raise AnimbakeError(f"{shown}: the path is {len(os.fsencode(ap))} bytes long; the "
                            f"system's limit is {PATH_MAX - 1} (PATH_MAX)")
    if _in_system_dir(os.path.realpath(ap)):
        raise AnimbakeError(f"{shown}: refusing to write into {os.path.realpath(ap)} "
                            "(a system folder)")
    makedirs(ap, shown)
    return ap


def makedirs(ap: str, shown: str) -> None:
    """``os.makedirs`` without recursion (a path thousands of folders deep is fine)."""
    missing = []
    d = ap
    while True:
        try:
            st = os.stat(d)
        except FileNotFoundError:
            missing.append(d)
            parent = os.path.dirname(d)
            if parent == d:
                break
            d = parent
            continue
        except OSError as e:
            raise AnimbakeError(f"{shown}: cannot use folder {d} ({e.strerror})") from None
        if not stat.S_ISDIR(st.st_mode):
            raise AnimbakeError(f"{shown}: {d} is {_kind(st.st_mode)}, not a folder")
        break
    if not CREATE_FOLDERS.get():
        return
    for m in reversed(missing):
        try:
            os.mkdir(m)
        except FileExistsError:
            pass
        except OSError as e:
            raise AnimbakeError(f"{shown}: cannot create folder {m} ({e.strerror})") from None


def check_output_path(path: str, inputs: tuple[str, ...] = ()) -> str:
    """Validate an output file path; returns its absolute form.

    Refuses an empty path, a path that resolves to a file this command reads
    (``inputs`` and the files registered by :func:`protect`), a folder, a
    FIFO, device or socket, a system folder, and names or paths too long for
    the file system. Creates the missing parent folders of the named path.
    """
    if not path:
        raise AnimbakeError("empty output path")
    ap = absolute(path)
    hit = protected_conflict(ap, inputs)
    if hit is not None:
        raise AnimbakeError(f"{path}: output would overwrite an input file ({hit})")
    try:
        st = os.stat(ap)
    except OSError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        raise AnimbakeError(f"{path}: is {_kind(st.st_mode)}; the output must be a regular "
                            "file")
    if path.endswith(("/", os.sep)):
        raise AnimbakeError(f"{path}: is a folder path; name a file")
    parent, base = os.path.split(ap)
    check_folder(parent, path)
    limit = name_max(parent) if os.path.isdir(parent) else 255
    if len(os.fsencode(base)) > limit:
        raise AnimbakeError(f"{path}: the file name is {len(os.fsencode(base))} bytes; the "
                            f"file system allows {limit}")
    return ap


# -- temporary files: ours by name, removed by exact name ----------------------------

def temp_name(final: str, reserve: int = 0) -> str:
    """A fresh temporary path beside ``final`` (absolute), as long as the final
    name at most plus what the file system allows: the temporary name fits
    wherever the final name fits.

    ``.STEM.animbake-HOST-PID-RAND.partEXT``: the extension is kept, for
    writers that look at it; the stem is cut (on a character boundary) when
    the name would pass the file system's limit (less ``reserve`` bytes, for
    a writer that makes its own sibling temporary file of this name, as pxr does).
    """
    d, base = os.path.split(final)
    stem, ext = os.path.splitext(base)
    tag = f".animbake-{_HOST}-{os.getpid()}-{secrets.token_hex(4)}.part"
    limit = name_max(d) if os.path.isdir(d) else 255
    if len(os.fsencode(ext)) > 32:  # an "extension" that is most of the name
        stem, ext = base, ""
    room = limit - reserve - len(os.fsencode("." + tag + ext))
    s = stem
    while len(os.fsencode(s)) > room:
        s = s[:-1]
    return os.path.join(d, "." + s + tag + ext)


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def remove_stale_temps(final: str) -> list[str]:
    """Remove the temporary files a killed animbake left for ``final``.

    Only names of :func:`temp_name`'s form for this output (same stem, or its
    cut form, and extension) from this host and this user, whose process is
    no longer alive, and only regular files; each by its exact name. Returns
    the paths removed.
    """
    d, base = os.path.split(os.path.abspath(final))
    stem, ext = os.path.splitext(base)
    if len(os.fsencode(ext)) > 32:
        stem, ext = base, ""
    try:
        names = os.listdir(d)
    except OSError:
        return []
    uid = os.getuid() if hasattr(os, "getuid") else None
    gone = []
    for name in names:
        m = _TEMP.match(name)
        if m is None or m["host"] != _HOST or m["ext"] != ext or not m["stem"] or \
                not stem.startswith(m["stem"]):
            continue
        if _pid_alive(int(m["pid"])):
            continue
        p = os.path.join(d, name)
        try:
            st = os.lstat(p)
            if not stat.S_ISREG(st.st_mode) or (uid is not None and st.st_uid != uid):
                continue
            os.unlink(p)
            gone.append(p)
        except OSError:
            continue
    return gone


def _unlink(p: str) -> None:
    with contextlib.suppress(FileNotFoundError):
        os.unlink(p)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class PendingFiles:
    """The files of one output, written under temporary names and published
    together (the one publish helper of every writer).

    Every path is checked before anything is written (a folder in the way of
    the third file fails before the first is made); stale temporary files of
    killed runs over these outputs are removed; then a temporary file is made
    beside each (``create=False`` only reserves the name, for writers that
    must create the file themselves, like USD).

    :meth:`publish` renames them all into place (mode from the umask, not
    mkstemp's 0600); if one rename fails, those already renamed are removed
    again and nothing of the output is left. :meth:`abort` removes the
    temporary files by their exact names. An OSError is an
    :class:`AnimbakeError` naming the file.

    Parameters
    ----------
    paths : list[str]
        The final files.
    inputs : tuple[str, ...]
        Files the output must not replace (besides those :func:`protect` registered).
    shown : list[str], optional
        How each file is named in errors (default: ``paths``).
    create : bool
        Make the temporary files (False: only choose their names).
    reserve : int
        Bytes of the name limit left free (see :func:`temp_name`).
    """

    def __init__(self, paths, inputs=(), shown=None, create: bool = True, reserve: int = 0):
        paths = list(paths)
        self.shown = list(shown) if shown is not None else paths
        if len({absolute(p) for p in paths}) != len(paths):
            raise AnimbakeError("two files of one output have the same name")
        self.finals = [check_output_path(p, inputs) for p in paths]
        self.tmps: list[str] = []
        self.published = False
        for f in self.finals:
            remove_stale_temps(f)
        try:
            for f, s in zip(self.finals, self.shown):
                t = temp_name(f, reserve)
                if create:
                    try:
                        fd = os.open(t, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
                    except OSError as e:
                        raise AnimbakeError(f"{s}: cannot write ({e.strerror})") from None
                    os.close(fd)
                self.tmps.append(t)
        except BaseException:
            self.abort()
            raise

    def publish(self) -> None:
        """Rename every temporary file over its final name (all or none)."""
        mask = _umask()
        done: list[str] = []
        current = self.shown[0] if self.shown else ""
        try:
            for t, f, s in zip(self.tmps, self.finals, self.shown):
                current = s
                os.chmod(t, 0o666 & ~mask)
                os.replace(t, f)
                done.append(f)
        except OSError as e:
            for f in done:
                _unlink(f)
            self.abort()
            raise AnimbakeError(f"{current}: cannot write ({e.strerror})") from None
        self.published = True
        self.tmps = []

    def abort(self) -> None:
        """Remove the temporary files (by exact name); the finals stay as they were."""
        for t in self.tmps:
            with contextlib.suppress(OSError):
                _unlink(t)
        self.tmps = []


@contextlib.contextmanager
def atomic_path(path: str, inputs: tuple[str, ...] = ()):
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    The temporary name keeps the extension, for writers that look at it.
    """
    with atomic_paths([path], inputs) as (tmp,):
        yield tmp


@contextlib.contextmanager
def atomic_paths(paths: list[str], inputs: tuple[str, ...] = ()):
    """Several files of one output, which appear together or not at all
    (:class:`PendingFiles` as a context manager): yields the temporary paths,
    in order; on success all are published, on any failure none is left.
    An OSError while writing is an :class:`AnimbakeError` naming the file."""
    pending = PendingFiles(paths, inputs)
    try:
        yield list(pending.tmps)
    except OSError as e:
        pending.abort()
        where = paths[0] if len(paths) == 1 else ", ".join(paths)
        raise AnimbakeError(f"{where}: cannot write ({e.strerror})") from None
    except BaseException:
        pending.abort()
        raise
    pending.publish()


# -- side files: regular files only, size capped ---------------------------------------

def read_side_file(path: str, what: str, limit: int) -> bytes:
    """The bytes of a side file (a jobs file, ``--load-camera``, ``--map``).

    Only a regular file is opened (``O_NONBLOCK``, so a FIFO never blocks,
    then checked with ``fstat``); one larger than ``limit`` bytes is refused
    with its size, never read in part. The file is registered with
    :func:`protect`.

    Parameters
    ----------
    what : str
        How the file is named in errors, e.g. ``--load-camera cam.json``.
    """
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) |
                     getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        raise AnimbakeError(f"{what}: cannot read ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise AnimbakeError(f"{what}: is {_kind(st.st_mode)}; give a regular file")
        if st.st_size > limit:
            raise AnimbakeError(f"{what}: the file is {st.st_size} bytes, over the "
                                f"{limit}-byte limit")
        chunks, n = [], 0
        while True:
            b = os.read(fd, min(1 << 20, limit + 1 - n))
            if not b:
                break
            chunks.append(b)
            n += len(b)
            if n > limit:
                raise AnimbakeError(f"{what}: the file grew past the {limit}-byte limit "
                                    "while being read")
    except OSError as e:
        if e.errno == errno.EISDIR:
            raise AnimbakeError(f"{what}: is a folder; give a regular file") from None
        raise AnimbakeError(f"{what}: cannot read ({e.strerror})") from None
    finally:
        os.close(fd)
    protect([path])
    return b"".join(chunks)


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
