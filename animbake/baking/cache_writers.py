"""Streaming writers of per-frame vertex arrays: frames arrive chunk by chunk,
in any order of primitives, and go straight to disk.

* :class:`NpzStream`: one uncompressed ``.npz`` (a zip of ``.npy`` entries,
  what ``numpy.load`` reads). Every entry's size is known up front, so the
  layout is fixed before the first byte: each chunk is written at its place
  (entries interleave freely) and each entry's CRC-32 runs along. Zip64
  records throughout, so entries and files beyond 4 GiB are fine.
* :class:`NpyDirStream`: ``DIR/times.npy`` and ``DIR/<name>.npy``.

Both write under temporary names and rename only when complete
(:func:`commit`, through :class:`animbake.fsutil.PendingFiles`, so the files
of a ``DIR/`` cache appear together or not at all); :func:`abort` removes
what was written.
"""

from __future__ import annotations

import os
import struct
import zlib

import numpy as np

from ..errors import AnimbakeError
from ..fsutil import NPZ_DATE_TIME, PendingFiles


def npy_header(shape: tuple, dtype: str) -> bytes:
    """The .npy (format 1.0) header of a C-order array, padded to 64 bytes."""
    d = "{'descr': '%s', 'fortran_order': False, 'shape': %s, }" % (
        np.dtype(dtype).str, repr(tuple(int(x) for x in shape)))
    n = 10 + len(d) + 1
    d += " " * ((-n) % 64) + "\n"
    if len(d) >= 65536:
        raise AnimbakeError("array header too long")
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(d)) + d.encode("latin1")


def _dos_time() -> tuple[int, int]:
    # a fixed stamp (fsutil.NPZ_DATE_TIME), never the clock: the same arrays, the same bytes
    y, mo, d, h, mi, sec = NPZ_DATE_TIME
    return ((h << 11) | (mi << 5) | (sec // 2), ((y - 1980) << 9) | (mo << 5) | d)


class _Entry:
    def __init__(self, name: str, shape: tuple, dtype: str):
        self.name = name
        self.shape = tuple(int(x) for x in shape)
        self.dtype = np.dtype(dtype)
        self.header = npy_header(self.shape, dtype)
        self.frame_bytes = int(np.prod(self.shape[1:], dtype=np.int64)) * self.dtype.itemsize
        self.size = len(self.header) + self.shape[0] * self.frame_bytes
        self.crc = zlib.crc32(self.header)
        self.next_frame = 0   # frames must arrive in order per entry (running CRC)
        self.offset = 0       # of the local header
        self.data = 0         # of the .npy header


class CommitOnExit:
    """A streamed output as a context manager: ``commit()`` when the block
    ends normally (the file appears), ``abort()`` on any error (nothing is left)."""

    def __enter__(self):
        return self

    def __exit__(self, et, ev, tb):
        if et is None:
            self.commit()
        else:
            self.abort()


class _Stream(CommitOnExit):
    """Common part: entries, ordered frame writes, temporary files."""

    def __init__(self, path: str, arrays: list[tuple[str, tuple, str]], inputs=()):
        self.path = path
        self.inputs = inputs
        self.entries = {n: _Entry(n, s, d) for n, s, d in arrays}
        self.bytes_written = 0

    def _check(self, name: str, frame: int, a: np.ndarray) -> _Entry:
        e = self.entries[name]
        if frame != e.next_frame or a.shape[1:] != e.shape[1:] or \
                frame + a.shape[0] > e.shape[0]:
            raise ValueError(f"{name}: frames {frame}.. of shape {a.shape} do not follow "
                             f"frame {e.next_frame} of {e.shape}")
        e.next_frame += a.shape[0]
        return e

    def total_bytes(self) -> int:
        raise NotImplementedError


class NpzStream(_Stream):
    """Stream arrays into one uncompressed .npz (see module doc)."""

    def __init__(self, path: str, arrays: list[tuple[str, tuple, str]], inputs=()):
        super().__init__(path, arrays, inputs)
        pos = 0
        for e in self.entries.values():
            e.offset = pos
            e.data = pos + 30 + len(self._arcname(e)) + 20
            pos = e.data + e.size
        self.cd_offset = pos
        self.pending = PendingFiles([path], inputs)
        self.tmp = self.pending.tmps[0]
        try:
            self.fd = os.open(self.tmp, os.O_WRONLY)
        except OSError as e:
            self.pending.abort()
            raise AnimbakeError(f"{path}: cannot write ({e.strerror})") from None
        self.time = _dos_time()

    @staticmethod
    def _arcname(e: _Entry) -> bytes:
        return (e.name + ".npy").encode("utf-8")

    def total_bytes(self) -> int:
        n = sum(46 + len(self._arcname(e)) + 28 for e in self.entries.values())
        return self.cd_offset + n + 56 + 20 + 22

    def _pwrite(self, data, offset: int) -> None:
        if len(data) == 0 if isinstance(data, (bytes, bytearray)) else data.nbytes == 0:
            return
        mv = memoryview(data).cast("B")
        try:
            while mv.nbytes:
                k = os.pwrite(self.fd, mv, offset)
                mv, offset = mv[k:], offset + k
                self.bytes_written += k
        except OSError as e:
            raise AnimbakeError(f"{self.path}: cannot write ({e.strerror})") from None

    def write(self, name: str, frame: int, a: np.ndarray) -> None:
        """Frames ``frame .. frame + len(a)`` of entry ``name`` (in order per entry)."""
        e = self._check(name, frame, a)
        a = np.ascontiguousarray(a, e.dtype)
        if frame == 0:
            self._pwrite(e.header, e.data)
        e.crc = zlib.crc32(a, e.crc)
        self._pwrite(a, e.data + len(e.header) + frame * e.frame_bytes)

    def commit(self) -> None:
        """Write the headers and the central directory; rename over ``path``."""
        try:
            for e in self.entries.values():
                if e.next_frame != e.shape[0]:
                    raise ValueError(f"{e.name}: {e.next_frame} of {e.shape[0]} frames written")
            cd = bytearray()
            for e in self.entries.values():
                nm = self._arcname(e)
                # local header: sizes in the zip64 extra field (4.5.3 of APPNOTE)
                lh = struct.pack("<IHHHHHIIIHH", 0x04034B50, 45, 0, 0, *self.time, e.crc,
                                 0xFFFFFFFF, 0xFFFFFFFF, len(nm), 20)
                lh += nm + struct.pack("<HHQQ", 1, 16, e.size, e.size)
                self._pwrite(lh, e.offset)
                cd += struct.pack("<IHHHHHHIIIHHHHHII", 0x02014B50, 45, 45, 0, 0, *self.time,
                                  e.crc, 0xFFFFFFFF, 0xFFFFFFFF, len(nm), 28, 0, 0, 0,
                                  0o644 << 16, 0xFFFFFFFF)
                cd += nm + struct.pack("<HHQQQ", 1, 24, e.size, e.size, e.offset)
            n = len(self.entries)
            end = self.cd_offset + len(cd)
            cd += struct.pack("<IQHHIIQQQQ", 0x06064B50, 44, 45, 45, 0, 0, n, n, len(cd),
                              self.cd_offset)
            cd += struct.pack("<IIQI", 0x07064B50, 0, end, 1)
            cd += struct.pack("<IHHHHIIH", 0x06054B50, 0, 0, 0xFFFF, 0xFFFF, 0xFFFFFFFF,
                              0xFFFFFFFF, 0)
            self._pwrite(cd, self.cd_offset)
            os.close(self.fd)
            self.fd = -1
            self.pending.publish()
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1
        self.pending.abort()


class NpyDirStream(_Stream):
    """Stream arrays into ``DIR/<name>.npy`` files (see module doc)."""

    def __init__(self, path: str, arrays: list[tuple[str, tuple, str]], inputs=()):
        super().__init__(path, arrays, inputs)
        d = os.path.abspath(path)
        if os.path.exists(d) and not os.path.isdir(d):
            raise AnimbakeError(f"{path}: exists and is not a folder")
        finals = [os.path.join(d, name + ".npy") for name in self.entries]
        shown = [os.path.join(path, name + ".npy") for name in self.entries]
        # every file is checked (a folder in the way of one fails before any is made)
        self.pending = PendingFiles(finals, inputs, shown)
        self.dir = d
        self.files: dict[str, tuple[int, str, str]] = {}
        try:
            for name, tmp, final in zip(self.entries, self.pending.tmps, finals):
                self.files[name] = (os.open(tmp, os.O_WRONLY), tmp, final)
        except OSError as e:
            self.abort()
            raise AnimbakeError(f"{path}: cannot write ({e.strerror})") from None
        except BaseException:
            self.abort()
            raise

    def total_bytes(self) -> int:
        return sum(e.size for e in self.entries.values())

    def write(self, name: str, frame: int, a: np.ndarray) -> None:
        e = self._check(name, frame, a)
        fd = self.files[name][0]
        a = np.ascontiguousarray(a, e.dtype)
        try:
            if frame == 0:
                os.pwrite(fd, e.header, 0)
            if a.nbytes == 0:  # a primitive without vertices: the header is the file
                return
            mv = memoryview(a).cast("B")
            off = len(e.header) + frame * e.frame_bytes
            while mv.nbytes:
                k = os.pwrite(fd, mv, off)
                mv, off = mv[k:], off + k
                self.bytes_written += k
        except OSError as err:
            raise AnimbakeError(f"{self.path}: cannot write ({err.strerror})") from None

    def commit(self) -> None:
        try:
            for e in self.entries.values():
                if e.next_frame != e.shape[0]:
                    raise ValueError(f"{e.name}: {e.next_frame} of {e.shape[0]} frames written")
            for name, (fd, tmp, final) in list(self.files.items()):
                os.close(fd)
                self.files[name] = (-1, tmp, final)
            self.pending.publish()  # all files, or none
            self.files = {}
        except BaseException:
            self.abort()
            raise

    def abort(self) -> None:
        for fd, _, _ in self.files.values():
            if fd >= 0:
                os.close(fd)
        self.files = {}
        self.pending.abort()
