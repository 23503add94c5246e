"""The glTF container: .gltf JSON, .glb chunks, buffer URIs.

Everything here checks sizes against real data before trusting them, and
resolves URIs only to files inside the model's own folder.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
import re
import stat
import struct
import urllib.parse

from .. import defaults
from ..errors import AnimbakeError
from ..text import printable, shorten
from .meshopt import fallback_buffers

GLB_MAGIC = 0x46546C67  # b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942


def read_file(path: str, max_bytes: int | None = None, what: str | None = None) -> bytes:
    """Read a regular file (at most ``max_bytes`` bytes of it), turning OS
    errors into :class:`AnimbakeError`.

    The file is opened non-blocking and checked with ``fstat`` before any
    read: a FIFO, a device or a socket is refused (reading one could block
    forever or never end), and so is a file over
    :data:`animbake.defaults.MAX_FILE_BYTES`.

    Parameters
    ----------
    max_bytes : int, optional
        Read only this many bytes (a buffer's ``byteLength``); the caller
        checks the file is long enough first (see :func:`file_size`).
    what : str, optional
        How the error names the file (default: the path, shortened).
    """
    name = what or shorten(path)
    fd = _open_regular(path, name)
    with os.fdopen(fd, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        n = size if max_bytes is None else min(size, max_bytes)
        if n > defaults.MAX_FILE_BYTES:
            raise AnimbakeError(f"{name}: {n} bytes is over the {defaults.MAX_FILE_BYTES}-byte "
                                "file limit")
        try:
            data = f.read(n)
        except OSError as e:
            raise AnimbakeError(f"{name}: cannot read ({e.strerror})") from None
    if len(data) != n:
        raise AnimbakeError(f"{name}: file changed while being read ({len(data)} of {n} bytes)")
    return data


def file_size(path: str, what: str | None = None) -> int:
    """Size in bytes of the regular file ``path`` (refusing FIFOs, devices, folders)."""
    fd = _open_regular(path, what or shorten(path))
    try:
        return os.fstat(fd).st_size
    finally:
        os.close(fd)


def _open_regular(path: str, name: str) -> int:
    """An fd of ``path`` opened read-only and non-blocking, checked to be a regular file."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise AnimbakeError(f"{name}: no such file") from None
    except IsADirectoryError:
        raise AnimbakeError(f"{name}: is a directory, not a file") from None
    except OSError as e:
        raise AnimbakeError(f"{name}: cannot read ({e.strerror})") from None
    try:
        st = os.fstat(fd)
    except OSError as e:
        os.close(fd)
        raise AnimbakeError(f"{name}: cannot read ({e.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        if stat.S_ISDIR(st.st_mode):
            raise AnimbakeError(f"{name}: is a directory, not a glTF file")
        raise AnimbakeError(f"{name}: is not a regular file (a FIFO, device or socket); "
                            "only regular files are read")
    return fd


def _reject_constant(name: str):
    raise ValueError(f"invalid number {name}")


_RISKY_NUMBER = re.compile(r"[eE][+]?0*[1-9]\d\d|\d{19,}")


def _parse_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        # 1e400 parses to inf, which no JSON writer can write back
        raise ValueError(f"number {shorten(text, 40)} is outside the 64-bit float range")
    return v


def _parse_int(text: str):
    v = int(text)
    if -(1 << 63) <= v < (1 << 64):
        return v
    return _parse_float(text)  # as a float, like any JSON reader outside Python


def parse_json(text: bytes, where: str) -> dict:
    """Parse the glTF JSON.

    NaN and Infinity literals are not JSON, and numbers outside the double
    range (``1e400``) are refused too. The document must nest at most
    :data:`animbake.defaults.MAX_JSON_DEPTH` deep and every ``extensions``
    value outside ``extras`` must be an object (glTF 2.0 3.12).
    """
    if len(text) > defaults.MAX_JSON_BYTES:
        raise AnimbakeError(f"{where}: the JSON is {len(text)} bytes, over the "
                            f"{defaults.MAX_JSON_BYTES}-byte limit")
    try:
        s = text.decode("utf-8")
    except UnicodeDecodeError as e:
        raise AnimbakeError(f"{where}: JSON is not valid UTF-8 (byte {e.start})") from None
    if s.startswith("\ufeff"):
        s = s[1:]  # glTF 3.3: a BOM is tolerated by implementations
    # Number hooks cost a Python call per number: only used when some literal
    # could overflow a double (a 3-digit exponent or a very long digit run).
    hooks = {"parse_float": _parse_float, "parse_int": _parse_int} \
        if _RISKY_NUMBER.search(s) else {}
    try:
        doc = json.loads(s, parse_constant=_reject_constant, **hooks)
    except RecursionError:
        raise AnimbakeError(f"{where}: JSON nested too deeply (limit "
                            f"{defaults.MAX_JSON_DEPTH} levels)") from None
    except ValueError as e:
        msg = getattr(e, "msg", str(e))
        pos = f" at line {e.lineno} column {e.colno}" if hasattr(e, "lineno") else ""
        raise AnimbakeError(f"{where}: invalid JSON{pos}: {msg}") from None
    if not isinstance(doc, dict):
        raise AnimbakeError(f"{where}: the JSON document is not an object")
    check_structure(doc, where)
    return doc


def check_structure(doc: dict, where: str) -> None:
    """Bound the nesting depth and check ``extensions`` are objects, without recursion."""
    limit = defaults.MAX_JSON_DEPTH
    stack = [(doc, 1, False)]
    pop, push = stack.pop, stack.append
    while stack:
        obj, depth, in_extras = pop()
        if depth > limit:
            raise AnimbakeError(f"{where}: JSON nested more than {limit} levels deep at "
                                f"{_deep_path(doc, limit)} (limit MAX_JSON_DEPTH)")
        if type(obj) is dict:
            for k, v in obj.items():
                t = type(v)
                if k == "extensions" and t is not dict and not in_extras:
                    raise AnimbakeError(f"{where}: {_path_to(doc, v) or 'gltf'}.extensions "
                                        "must be an object (3.12)")
                if t is dict or t is list:
                    push((v, depth + 1, in_extras or k == "extras"))
        else:
            for v in obj:
                t = type(v)
                if t is dict or t is list:
                    push((v, depth + 1, in_extras))


def _deep_path(doc, limit: int) -> str:
    """Where the document first nests deeper than ``limit`` (for the error)."""
    stack = [(doc, 1, "")]
    while stack:
        obj, depth, path = stack.pop()
        if depth > limit:
            return printable(shorten(path or "/", 80))
        items = obj.items() if isinstance(obj, dict) else enumerate(obj)
        for k, v in items:
            if isinstance(v, (dict, list)):
                key = f".{k}" if isinstance(obj, dict) else f"[{k}]"
                stack.append((v, depth + 1, path + key if depth < 12 else path))
    return "/"


def _path_to(doc, target) -> str:
    """The JSON path of the container holding ``target`` (for the error)."""
    stack = [(doc, "")]
    while stack:
        obj, path = stack.pop()
        items = obj.items() if isinstance(obj, dict) else enumerate(obj)
        for k, v in items:
            if v is target and k == "extensions":
                return printable(shorten(path.lstrip("."), 80))
            if isinstance(v, (dict, list)):
                key = f".{k}" if isinstance(obj, dict) else f"[{k}]"
                stack.append((v, path + key))
    return ""


def split_glb(data: bytes, where: str, warn=None) -> tuple[dict, bytes | None]:
    """Split a GLB (glTF 2.0 4 "Binary glTF Layout") into JSON and BIN chunk.

    Bytes after the header's declared length are ignored with a warning
    (``warn(message)``), as the Khronos validator allows; a file shorter
    than its declared length is an error.

    Returns
    -------
    (document, bin) : dict and bytes or None
    """
    if len(data) < 12:
        raise AnimbakeError(f"{where}: truncated GLB header ({len(data)} of 12 bytes)")
    magic, version, length = struct.unpack_from("<III", data, 0)
    if magic != GLB_MAGIC:
        raise AnimbakeError(f"{where}: not a GLB file (bad magic)")
    if version != 2:
        raise AnimbakeError(f"{where}: GLB container version {version}, only 2 is supported")
    if length > len(data):
        raise AnimbakeError(
            f"{where}: GLB header says {length} bytes but the file has {len(data)}"
        )
    if length < len(data):
        if warn is not None:
            warn(f"{where}: {len(data) - length} bytes after the GLB's declared length "
                 f"({length}) are ignored")
        data = memoryview(data)[:length]
    if length < 12:
        raise AnimbakeError(f"{where}: GLB header says {length} bytes, less than the header")
    offset = 12
    chunks: list[tuple[int, bytes]] = []
    while offset < length:
        if offset + 8 > length:
            raise AnimbakeError(f"{where}: truncated GLB chunk header at byte {offset}")
        clen, ctype = struct.unpack_from("<II", data, offset)
        start = offset + 8
        if start + clen > length:
            raise AnimbakeError(
                f"{where}: GLB chunk {len(chunks)} at byte {offset} claims {clen} bytes, "
                f"only {length - start} remain"
            )
        chunks.append((ctype, bytes(data[start:start + clen])))
        offset = start + clen
        # chunks are 4-byte aligned (4.4.3); tolerate missing padding at the end
        offset += (-clen) % 4 if offset < length else 0
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise AnimbakeError(f"{where}: the first GLB chunk must be JSON")
    doc = parse_json(chunks[0][1].rstrip(b" \x00"), where)
    binchunk = None
    if len(chunks) > 1 and chunks[1][0] == CHUNK_BIN:
        binchunk = chunks[1][1]
    # unknown chunk types are ignored (4.4.3.3)
    return doc, binchunk


def decode_data_uri(uri: str, where: str) -> bytes:
    """Decode a ``data:`` URI (RFC 2397) to bytes."""
    head, sep, payload = uri.partition(",")
    if not sep:
        raise AnimbakeError(f"{where}: malformed data URI (no comma)")
    if head.endswith(";base64"):
        try:
            return base64.b64decode(payload, validate=True)
        except (binascii.Error, ValueError):
            raise AnimbakeError(f"{where}: data URI is not valid base64") from None
    return urllib.parse.unquote_to_bytes(payload)


def resolve_uri(uri: str, base_dir: str, where: str) -> str:
    """Resolve a relative URI to a path inside ``base_dir``.

    glTF 2.0 2.8 "Uniform Resource Identifiers": relative references are
    resolved against the glTF file. For safety animbake only follows them to
    files inside the model's folder: no absolute paths, no ``..`` escape, no
    scheme other than ``data:``.
    """
    if len(uri) > defaults.MAX_URI_CHARS:
        raise AnimbakeError(f"{where}: URI '{shorten(uri)}' is {len(uri)} characters long, "
                            f"over the {defaults.MAX_URI_CHARS}-character limit")
    parsed = urllib.parse.urlsplit(uri)
    if parsed.scheme or parsed.netloc:
        raise AnimbakeError(
            f"{where}: URI scheme '{shorten(parsed.scheme or '//', 40)}' is not allowed "
            "(only relative paths and data: URIs)"
        )
    rel = urllib.parse.unquote(parsed.path)
    if not rel:
        raise AnimbakeError(f"{where}: empty URI")
    if "\x00" in rel:
        raise AnimbakeError(f"{where}: URI contains a NUL character")
    if rel.startswith("/") or rel.startswith("\\") or os.path.isabs(rel) or (
        len(rel) > 1 and rel[1] == ":"
    ):
        raise AnimbakeError(f"{where}: absolute URI '{shorten(uri)}' is not allowed")
    if not base_dir:  # read from bytes with no folder: nothing outside the file itself
        raise AnimbakeError(f"{where}: URI '{shorten(uri)}' names a file, but the model was "
                            "read from bytes with no folder (embed it, or read the file by path)")
    base = os.path.realpath(base_dir)
    target = os.path.realpath(os.path.join(base, rel))
    if os.path.commonpath([base, target]) != base:
        raise AnimbakeError(f"{where}: URI '{shorten(uri)}' points outside the model's folder")
    return target


def load_buffers(doc: dict, binchunk: bytes | None, base_dir: str, where: str) -> list[bytes]:
    """Load every buffer and check it holds at least ``byteLength`` bytes."""
    buffers = doc.get("buffers", [])
    if not isinstance(buffers, list):
        raise AnimbakeError(f"{where}: 'buffers' must be an array")
    out: list[bytes] = []
    # meshopt fallback buffers are never read (their bytes may not exist):
    # they stand as empty, and the compressed bufferViews decode instead
    skip = fallback_buffers(doc)
    for i, b in enumerate(buffers):
        w = f"{where}: buffers[{i}]"
        if not isinstance(b, dict):
            raise AnimbakeError(f"{w} must be an object")
        n = b.get("byteLength")
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise AnimbakeError(f"{w}.byteLength must be an integer >= 1")
        if n > defaults.MAX_FILE_BYTES:
            raise AnimbakeError(f"{w}.byteLength {n} is over the {defaults.MAX_FILE_BYTES}-byte "
                                "limit")
        if i in skip:
            if b.get("uri") is not None and not isinstance(b.get("uri"), str):
                raise AnimbakeError(f"{w}.uri must be a string")
            out.append(b"")
            continue
        uri = b.get("uri")
        if uri is None:
            if i != 0 or binchunk is None:
                raise AnimbakeError(f"{w} has no uri and there is no GLB BIN chunk for it")
            data = binchunk
        elif not isinstance(uri, str):
            raise AnimbakeError(f"{w}.uri must be a string")
        elif uri.startswith("data:"):
            data = decode_data_uri(uri, w)
        else:
            path = resolve_uri(uri, base_dir, w)
            name = f"{w}: buffer file '{shorten(uri)}'"
            if not os.path.exists(path):
                raise AnimbakeError(f"{name} not found")
            size = file_size(path, name)
            if size < n:
                raise AnimbakeError(f"{w}: '{shorten(uri)}' has {size} bytes, byteLength says {n}")
            # only byteLength bytes, whatever lies beyond them
            data = read_file(path, max_bytes=n, what=name)
        if len(data) < n:
            raise AnimbakeError(f"{w}: holds {len(data)} bytes, byteLength says {n}")
        out.append(bytes(data[:n]) if len(data) != n else data)
    return out


def is_glb(data: bytes) -> bool:
    return len(data) >= 4 and struct.unpack_from("<I", data, 0)[0] == GLB_MAGIC


def source_files(model) -> tuple[str, ...]:
    """The files ``model`` (an :class:`animbake.model.Model`) was read from: the glTF,
    its external buffers and images."""
    out = [model.path]
    for key in ("buffers", "images"):
        for i, item in enumerate(model.gltf.get(key, [])):
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                out.append(resolve_uri(uri, model.base_dir, f"{key}[{i}]"))
    return tuple(out)
