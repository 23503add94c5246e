"""The glTF container: .gltf JSON, .glb chunks, buffer URIs.

Everything here checks sizes against real data before trusting them, and
resolves URIs only to files inside the model's own folder.
"""

from __future__ import annotations

import base64
import binascii
import json
import os
import struct
import urllib.parse

from ..errors import AnimbakeError

GLB_MAGIC = 0x46546C67  # b"glTF"
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942


def read_file(path: str) -> bytes:
    """Read a whole file, turning OS errors into :class:`AnimbakeError`."""
    try:
        with open(path, "rb") as f:
            return f.read()
    except FileNotFoundError:
        raise AnimbakeError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise AnimbakeError(f"{path}: is a directory, not a glTF file") from None
    except OSError as e:
        raise AnimbakeError(f"{path}: cannot read ({e.strerror})") from None


def _reject_constant(name: str):
    raise ValueError(f"invalid number {name}")


def parse_json(text: bytes, where: str) -> dict:
    """Parse the glTF JSON; NaN and Infinity literals are not JSON."""
    try:
        s = text.decode("utf-8")
    except UnicodeDecodeError as e:
        raise AnimbakeError(f"{where}: JSON is not valid UTF-8 (byte {e.start})") from None
    if s.startswith("\ufeff"):
        s = s[1:]  # glTF 3.3: a BOM is tolerated by implementations
    try:
        doc = json.loads(s, parse_constant=_reject_constant)
    except RecursionError:
        raise AnimbakeError(f"{where}: JSON nested too deeply") from None
    except ValueError as e:
        msg = getattr(e, "msg", str(e))
        pos = f" at line {e.lineno} column {e.colno}" if hasattr(e, "lineno") else ""
        raise AnimbakeError(f"{where}: invalid JSON{pos}: {msg}") from None
    if not isinstance(doc, dict):
        raise AnimbakeError(f"{where}: the JSON document is not an object")
    return doc


def split_glb(data: bytes, where: str) -> tuple[dict, bytes | None]:
    """Split a GLB (glTF 2.0 4 "Binary glTF Layout") into JSON and BIN chunk.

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
    if length != len(data):
        raise AnimbakeError(
            f"{where}: GLB header says {length} bytes but the file has {len(data)}"
        )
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
        chunks.append((ctype, data[start:start + clen]))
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
    parsed = urllib.parse.urlsplit(uri)
    if parsed.scheme or parsed.netloc:
        raise AnimbakeError(
            f"{where}: URI scheme '{parsed.scheme or '//'}' is not allowed "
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
        raise AnimbakeError(f"{where}: absolute URI '{uri}' is not allowed")
    base = os.path.realpath(base_dir)
    target = os.path.realpath(os.path.join(base, rel))
    if os.path.commonpath([base, target]) != base:
        raise AnimbakeError(f"{where}: URI '{uri}' points outside the model's folder")
    return target


def load_buffers(doc: dict, binchunk: bytes | None, base_dir: str, where: str) -> list[bytes]:
    """Load every buffer and check it holds at least ``byteLength`` bytes."""
    buffers = doc.get("buffers", [])
    if not isinstance(buffers, list):
        raise AnimbakeError(f"{where}: 'buffers' must be an array")
    out: list[bytes] = []
    for i, b in enumerate(buffers):
        w = f"{where}: buffers[{i}]"
        if not isinstance(b, dict):
            raise AnimbakeError(f"{w} must be an object")
        n = b.get("byteLength")
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise AnimbakeError(f"{w}.byteLength must be an integer >= 1")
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
            try:
                size = os.path.getsize(path)
            except OSError:
                raise AnimbakeError(f"{w}: buffer file '{uri}' not found") from None
            if size < n:
                raise AnimbakeError(f"{w}: '{uri}' has {size} bytes, byteLength says {n}")
            data = read_file(path)
        if len(data) < n:
            raise AnimbakeError(f"{w}: holds {len(data)} bytes, byteLength says {n}")
        out.append(bytes(data[:n]) if len(data) != n else data)
    return out


def is_glb(data: bytes) -> bool:
    return len(data) >= 4 and struct.unpack_from("<I", data, 0)[0] == GLB_MAGIC

