"""The meshopt codec: ``EXT_meshopt_compression`` and ``KHR_meshopt_compression``.

Both extensions compress whole bufferViews (KHR_meshopt_compression,
Appendix A "Bitstream" and Appendix B "Filters"; EXT_meshopt_compression is
its version-0 subset). This module decodes all three modes (ATTRIBUTES
version 0 and 1, TRIANGLES, INDICES) and the four filters (OCTAHEDRAL,
QUATERNION, EXPONENTIAL, COLOR), and encodes ATTRIBUTES version 0 and
INDICES with the OCTAHEDRAL-free subset of filters animbake writes
(QUATERNION, EXPONENTIAL).

Everything is plain Python and numpy: the group headers of an attribute
stream are walked in Python (the sizes are sequential), the bytes of all
groups are then unpacked at once with numpy. A stream that ends early, has
bytes left over before its tail, or breaks a rule of the spec raises
:class:`~animbake.errors.AnimbakeError` naming the bufferView; the decoded
size is the parent bufferView's ``byteLength``, checked before anything is
allocated.

Example
-------
>>> import numpy as np
>>> raw = np.arange(64, dtype=np.uint8).reshape(16, 4)
>>> enc = encode_attributes(raw)
>>> bytes(decode_attributes(enc, 16, 4, "bufferViews[0]")) == raw.tobytes()
True
"""

from __future__ import annotations

import numpy as np

from .. import defaults
from ..errors import AnimbakeError
from . import schema as S

EXT = "EXT_meshopt_compression"
KHR = "KHR_meshopt_compression"
EXTENSIONS = (EXT, KHR)
MODES = ("ATTRIBUTES", "TRIANGLES", "INDICES")
FILTERS = ("NONE", "OCTAHEDRAL", "QUATERNION", "EXPONENTIAL", "COLOR")

_BLOCK_BYTES = 8192      # Appendix A, mode 0: maxBlockElements
_BLOCK_MAX = 256
_BITS_V0 = (0, 2, 4, 8)  # header bits -> delta width (version 0)
_BITS_V1 = ((0, 1, 2, 4), (1, 2, 4, 8))  # control modes 0 and 1 (version 1)


def _unpack_table(bits: int) -> np.ndarray:
    """(256, 8 // bits) uint8: the deltas one packed byte holds.

    2- and 4-bit deltas are stored most significant first, 1-bit deltas
    least significant first (Appendix A, mode 0)."""
    per = 8 // bits
    b = np.arange(256, dtype=np.uint16)[:, None]
    if bits == 1:
        shifts = np.arange(per)[None, :]
    else:
        shifts = (np.arange(per)[::-1] * bits)[None, :]
    return ((b >> shifts) & ((1 << bits) - 1)).astype(np.uint8)


_UNPACK = {b: _unpack_table(b) for b in (1, 2, 4)}
#: sentinels per packed byte, by width: how many extra bytes a byte calls for
_SENTINELS = {b: bytes(int((t == (1 << b) - 1).sum()) for t in _UNPACK[b])
              for b in (1, 2, 4)}


def block_elements(stride: int) -> int:
    """Elements per attribute block: min((8192 / byteStride) & ~15, 256)."""
    return min((_BLOCK_BYTES // stride) & ~15, _BLOCK_MAX)


# ---------------------------------------------------------------------------
# decoding
class _Stream:
    """A read position in a compressed stream, with the error place."""

    def __init__(self, data: bytes, where: str, limit: int):
        self.data = data
        self.pos = 0
        self.limit = limit  # end of the encoded body (the tail starts here)
        self.where = where

    def fail(self, what: str):
        raise AnimbakeError(f"{self.where}: {what}")

    def need(self, n: int):
        if self.pos + n > self.limit:
            self.fail(f"the stream ends early (byte {self.pos} of {self.limit} needs {n} more)")


def _next_tables(data: bytes, limit: int) -> dict:
    """Width -> list over byte positions p (and one more, ``len(data)``): where
    a group of that width starting at p ends (its packed bytes, then one byte
    per sentinel), or ``len(data)`` when it would pass ``limit`` (Appendix A,
    mode 0: a group of ``b``-bit deltas is 2b bytes, then its sentinels' bytes).
    The end ``len(data)`` maps to itself, so a walk that overruns stays there."""
    size = len(data)
    p = np.arange(size + 1, dtype=np.int64)
    out = {}
    for b in (1, 2, 4, 8):
        n = 2 * b
        end = p + n
        if b == 8:
            q = end
        else:
            sent = np.frombuffer(data.translate(_SENTINELS[b]), np.uint8)
            cs = np.concatenate([[0], np.cumsum(sent, dtype=np.int64)])
            q = end + cs[np.minimum(end, size)] - cs[np.minimum(p, size)]
        out[b] = np.where((end <= limit) & (q <= limit), q, size).tolist()
    return out


def _walk_groups(st: _Stream, ngroups: int, widths, nxt: dict, starts: list,
                 bits: list) -> None:
    """Walk the header and ``ngroups`` groups of one byte stream at ``st.pos``,
    appending each group's first byte and delta width to ``starts`` and ``bits``."""
    data = st.data
    hsize = (ngroups + 3) // 4
    st.need(hsize)
    header = np.frombuffer(data, np.uint8, hsize, st.pos)
    codes = ((header[:, None] >> np.array([0, 2, 4, 6], np.uint8)) & 3).reshape(-1)[:ngroups]
    ws = np.asarray(widths, np.int64)[codes].tolist()
    pos = st.pos + hsize
    size = len(data)
    for b in ws:
        starts.append(pos)
        if b:
            pos = nxt[b][pos]
    if pos >= size:  # find the group that overran, for the message
        pos = st.pos + hsize
        for g, b in enumerate(ws):
            if b and nxt[b][pos] >= size:
                st.pos = pos
                st.fail(f"the stream ends early (group {g}, at byte {pos}, runs past byte "
                        f"{st.limit})")
            pos = nxt[b][pos] if b else pos
    bits.extend(ws)
    st.pos = pos


def _unpack_groups(data: bytes, starts: np.ndarray, bits: np.ndarray) -> np.ndarray:
    """(G, 16) uint8: the byte deltas of groups starting at ``starts`` with
    delta widths ``bits`` (0, 1, 2, 4 or 8), already walked and bounds-checked."""
    out = np.zeros((len(starts), 16), np.uint8)
    buf = np.frombuffer(data, np.uint8)
    for b in (1, 2, 4, 8):
        sel = np.flatnonzero(bits == b)
        if not sel.size:
            continue
        s = starts[sel]
        if b == 8:
            out[sel] = buf[s[:, None] + np.arange(16)]
            continue
        n = 2 * b
        packed = buf[s[:, None] + np.arange(n)]           # (G, n)
        vals = _UNPACK[b][packed].reshape(len(sel), 16)   # (G, 16)
        sent = vals == (1 << b) - 1
        extra = s[:, None] + n + np.cumsum(sent, axis=1) - 1
        vals[sent] = buf[extra[sent]]
        out[sel] = vals
    return out


def _unzigzag(v: np.ndarray) -> np.ndarray:
    return (v >> 1) ^ (0 - (v & 1)).astype(v.dtype)


def _attribute_deltas(st: _Stream, count: int, stride: int, version: int) -> np.ndarray:
    """(count, stride) uint8: the byte deltas of every block of an attribute
    stream, read from ``st`` (its position ends after the last block).

    The groups' places are walked in Python (each group's size depends on
    its bytes); all groups are then unpacked at once."""
    data = st.data
    nxt = _next_tables(data, st.limit)
    per = block_elements(stride)
    starts: list = []
    bits: list = []
    literals = []  # (block start, byte k, position, n): version 1 literal channels
    shapes = []    # (block start, n, groups)
    for b0 in range(0, count, per):
        n = min(per, count - b0)
        ng = (n + 15) // 16
        shapes.append((b0, n, ng))
        if version == 1:
            st.need(stride // 4)
            control = data[st.pos:st.pos + stride // 4]
            st.pos += stride // 4
        for k in range(stride):
            if version == 0:
                _walk_groups(st, ng, _BITS_V0, nxt, starts, bits)
                continue
            ctrl = (control[k >> 2] >> ((k & 3) << 1)) & 3
            if ctrl == 3:  # literal bytes
                st.need(n)  # the block's own count, not rounded up to groups
                literals.append((b0, k, st.pos, n))
                st.pos += n
            if ctrl < 2:
                _walk_groups(st, ng, _BITS_V1[ctrl], nxt, starts, bits)
            else:  # all deltas zero, or literals (filled in below)
                starts.extend([0] * ng)
                bits.extend([0] * ng)
    groups = _unpack_groups(data, np.asarray(starts, np.int64), np.asarray(bits, np.int8))
    deltas = np.empty((count, stride), np.uint8)
    row = 0
    for b0, n, ng in shapes:  # groups run block by block, byte by byte
        g = groups[row:row + stride * ng].reshape(stride, ng * 16)
        deltas[b0:b0 + n] = g[:, :n].T
        row += stride * ng
    buf = np.frombuffer(data, np.uint8)
    for b0, k, pos, n in literals:
        deltas[b0:b0 + n, k] = buf[pos:pos + n]
    return deltas


def decode_attributes(data: bytes, count: int, stride: int, where: str) -> np.ndarray:
    """Mode 0 (ATTRIBUTES), version 0 or 1.

    Every element is the previous one plus its delta (the first block's
    base is the tail's element, and each block continues from the last), so
    the deltas of all blocks are summed at once, per channel.

    Returns
    -------
    (count, stride) uint8
    """
    data = bytes(data)
    if not data or data[0] & 0xF0 != 0xA0:
        raise AnimbakeError(f"{where}: not an attribute stream (header byte "
                            f"{data[0] if data else 'missing'}, expected 0xa0 or 0xa1)")
    version = data[0] & 0x0F
    if version > 1:
        raise AnimbakeError(f"{where}: attribute stream version {version} (0 and 1 are known)")
    tail = stride + (stride // 4 if version == 1 else 0)
    tail_pad = max(tail, 32 if version == 0 else 24)
    if len(data) < 1 + tail_pad:
        raise AnimbakeError(f"{where}: {len(data)} bytes, too short for a {stride}-byte "
                            "attribute stream")
    st = _Stream(data, where, len(data) - tail_pad)
    st.pos = 1
    last = np.frombuffer(data, np.uint8, stride, len(data) - tail)
    channels = data[len(data) - tail + stride:] if version == 1 else b"\0" * (stride // 4)
    for c in channels:
        if (c & 3) == 3 or ((c & 3) != 2 and c >> 4):
            st.fail(f"channel mode {c:#04x} is not valid")
    deltas = _attribute_deltas(st, count, stride, version)
    if st.pos != st.limit:
        st.fail(f"{st.limit - st.pos} bytes left over before the tail")
    out = np.empty((count, stride), np.uint8)
    for c in range(stride // 4):
        mode, d = channels[c] & 3, deltas[:, 4 * c:4 * c + 4]
        base = last[4 * c:4 * c + 4]
        if mode == 0:   # byte deltas, zigzag
            out[:, 4 * c:4 * c + 4] = np.cumsum(_unzigzag(d), axis=0, dtype=np.uint8) + base
        else:
            words = np.ascontiguousarray(d).view("<u2" if mode == 1 else "<u4")  # (n, 2|1)
            p = base.copy().view("<u2" if mode == 1 else "<u4")
            if mode == 1:  # 16-bit deltas, zigzag
                v = np.cumsum(_unzigzag(words), axis=0, dtype=np.uint16) + p
            else:          # 32-bit xor of a rotated value
                r = (32 - (channels[c] >> 4)) & 31
                w = words.astype(np.uint64)
                w = ((w << r) | (w >> ((32 - r) & 31))) & 0xFFFFFFFF
                v = np.bitwise_xor.accumulate(w.astype(np.uint32), axis=0) ^ p
            out[:, 4 * c:4 * c + 4] = v.astype(v.dtype.newbyteorder("<")).view(np.uint8)
    return out


def _varint(data: bytes, pos: int, limit: int, where: str) -> tuple[int, int]:
    v = 0
    for k in range(5):
        if pos >= limit:
            raise AnimbakeError(f"{where}: the stream ends inside a varint (byte {pos})")
        b = data[pos]
        pos += 1
        v |= (b & 0x7F) << (7 * k)
        if not b & 0x80:
            return v & 0xFFFFFFFF, pos
    raise AnimbakeError(f"{where}: a varint longer than 5 bytes at byte {pos - 5}")


def decode_triangles(data: bytes, count: int, stride: int, where: str) -> np.ndarray:
    """Mode 1 (TRIANGLES): ``count`` indices (a multiple of 3) as uint16 or uint32 bytes.

    Long on purpose: the index codec's decoder as one loop in the order of the
    extension's specification (edge FIFO, vertex FIFO, codes), to be read against it.
    """
    data = bytes(data)
    ntri = count // 3
    if len(data) < 1 + ntri + 16 or data[0] != 0xE1:
        raise AnimbakeError(f"{where}: not a triangle stream (header or size)")
    codeaux = data[-16:]
    if codeaux[14] or codeaux[15] or any((b >> 4) == 15 or (b & 15) == 15 for b in codeaux):
        raise AnimbakeError(f"{where}: invalid triangle lookup table")
    limit = len(data) - 16
    dp = 1 + ntri
    out = [0] * (ntri * 3)
    ef = [(0, 0)] * 16  # edge fifo
    vf = [0] * 16       # vertex fifo
    ef_n = vf_n = 0     # entries written so far (reading past them is invalid)
    ep = vp = 0
    nxt = last = 0
    M = 0xFFFFFFFF

    def edge(x):
        if x >= ef_n:
            raise AnimbakeError(f"{where}: triangle {t} reads an edge never written")
        return ef[(ep - 1 - x) & 15]

    def vert(x):
        if x >= vf_n:
            raise AnimbakeError(f"{where}: triangle {t} reads a vertex never written")
        return vf[(vp - 1 - x) & 15]

    for t in range(ntri):
        code = data[1 + t]
        hi, lo = code >> 4, code & 15
        if hi < 15:
            a, b = edge(hi)
            if lo == 0:
                c = nxt
                nxt = (nxt + 1) & M
                push_v = True
            elif lo < 13:
                c = vert(lo)
                push_v = False
            elif lo < 15:
                c = last = (last + (-1 if lo == 13 else 1)) & M
                push_v = True
            else:
                v, dp = _varint(data, dp, limit, where)
                last = (last + ((~(v >> 1)) if v & 1 else (v >> 1))) & M
                c = last
                push_v = True
            ef[ep & 15] = (c, b)
            ef[(ep + 1) & 15] = (a, c)
            ep += 2
            ef_n += 2
            if push_v:
                vf[vp & 15] = c
                vp += 1
                vf_n += 1
        else:
            table = lo < 14
            if table:
                zw = codeaux[lo]
                explicit = False
            else:
                if dp >= limit:
                    raise AnimbakeError(f"{where}: the stream ends early at triangle {t}")
                zw = data[dp]
                dp += 1
                if zw == 0:
                    nxt = 0
                explicit = lo == 15
            z, w = zw >> 4, zw & 15
            if explicit:
                v, dp = _varint(data, dp, limit, where)
                last = (last + ((~(v >> 1)) if v & 1 else (v >> 1))) & M
                a = last
            else:
                a = nxt
                nxt = (nxt + 1) & M
            got = []
            for q in (z, w):
                if q == 0:
                    got.append(nxt)
                    nxt = (nxt + 1) & M
                elif q < 15:
                    got.append(vert(q - 1))
                else:
                    if table:
                        raise AnimbakeError(f"{where}: triangle {t}: bad lookup entry")
                    v, dp = _varint(data, dp, limit, where)
                    last = (last + ((~(v >> 1)) if v & 1 else (v >> 1))) & M
                    got.append(last)
            b, c = got
            ef[ep & 15] = (b, a)
            ef[(ep + 1) & 15] = (c, b)
            ef[(ep + 2) & 15] = (a, c)
            ep += 3
            ef_n += 3
            vf[vp & 15] = a
            vp += 1
            vf_n += 1
            if z == 0 or z == 15:
                vf[vp & 15] = b
                vp += 1
                vf_n += 1
            if w == 0 or w == 15:
                vf[vp & 15] = c
                vp += 1
                vf_n += 1
        out[3 * t:3 * t + 3] = (a, b, c)
    if dp != limit:
        raise AnimbakeError(f"{where}: {limit - dp} bytes left over after the triangles")
    arr = np.array(out, np.uint64) & M
    return _index_bytes(arr, stride)


def _index_bytes(arr: np.ndarray, stride: int) -> np.ndarray:
    dt = "<u2" if stride == 2 else "<u4"
    return (arr & (0xFFFF if stride == 2 else 0xFFFFFFFF)).astype(dt).view(np.uint8) \
        .reshape(-1, stride)


def decode_indices(data: bytes, count: int, stride: int, where: str) -> np.ndarray:
    """Mode 2 (INDICES): ``count`` indices as uint16 or uint32 bytes."""
    data = bytes(data)
    if len(data) < 1 + count + 4 or data[0] != 0xD1:
        raise AnimbakeError(f"{where}: not an index stream (header or size)")
    limit = len(data) - 4
    pos = 1
    base = [0, 0]
    out = [0] * count
    for i in range(count):
        v, pos = _varint(data, pos, limit, where)
        k = v & 1
        d = (~(v >> 2)) if v & 2 else (v >> 2)
        base[k] = (base[k] + d) & 0xFFFFFFFF
        out[i] = base[k]
    if pos != limit:
        raise AnimbakeError(f"{where}: {limit - pos} bytes left over after the indices")
    return _index_bytes(np.array(out, np.uint64), stride)


# -- filters (Appendix B) ----------------------------------------------------
def _round(x: np.ndarray) -> np.ndarray:
    """Round half away from zero."""
    return np.sign(x) * np.floor(np.abs(x) + 0.5)


def filter_octahedral(raw: np.ndarray, stride: int) -> np.ndarray:
    dt = np.dtype("<i1") if stride == 4 else np.dtype("<i2")
    v = raw.reshape(-1).view(dt).reshape(-1, 4)
    one = v[:, 2].astype(np.float32)
    one[one == 0] = 1  # unspecified input: any result, no division by zero
    x = v[:, 0] / one
    y = v[:, 1] / one
    z = 1.0 - np.abs(x) - np.abs(y)
    t = np.minimum(z, 0.0)
    x = x - np.copysign(t, x)
    y = y - np.copysign(t, y)
    n = np.sqrt(x * x + y * y + z * z)
    n[n == 0] = 1
    m = 127.0 if stride == 4 else 32767.0
    out = v.copy()
    for k, c in enumerate((x, y, z)):
        out[:, k] = np.clip(_round(c / n * m), -m, m)
    return out.view(np.uint8).reshape(-1, stride)


def filter_quaternion(raw: np.ndarray) -> np.ndarray:
    v = raw.reshape(-1).view("<i2").reshape(-1, 4)
    one = (v[:, 3] | 3).astype(np.float32)
    s = np.float32(1.0 / np.sqrt(2.0))
    xyz = v[:, :3].astype(np.float32) / one[:, None] * s
    w = np.sqrt(np.maximum(0.0, 1.0 - (xyz * xyz).sum(1)))
    mc = (v[:, 3] & 3).astype(np.int64)
    out = np.empty_like(v)
    rows = np.arange(len(v))
    for k in range(3):
        out[rows, (mc + 1 + k) % 4] = np.clip(_round(xyz[:, k] * 32767.0), -32767, 32767)
    out[rows, mc] = np.clip(_round(w * 32767.0), -32767, 32767)
    return out.view(np.uint8).reshape(-1, 8)


def filter_exponential(raw: np.ndarray) -> np.ndarray:
    v = raw.reshape(-1).view("<i4")
    e = np.clip(v >> 24, -100, 100)
    m = (v << 8) >> 8
    with np.errstate(all="ignore"):
        f = np.ldexp(m.astype(np.float64), e).astype("<f4")
    return f.view(np.uint8).reshape(raw.shape)


def filter_color(raw: np.ndarray, stride: int) -> np.ndarray:
    dt, udt, m = (("<i1", "<u1", 255.0) if stride == 4 else ("<i2", "<u2", 65535.0))
    s = raw.reshape(-1).view(dt).reshape(-1, 4).astype(np.int64)
    u = raw.reshape(-1).view(udt).reshape(-1, 4).astype(np.int64)
    a_in = u[:, 3]
    msb = np.zeros(len(u), np.int64)
    nz = a_in > 0
    msb[nz] = np.floor(np.log2(a_in[nz])).astype(np.int64)
    asc = (1 << (msb + 1)) - 1
    y, co, cg = u[:, 0], s[:, 1], s[:, 2]
    r, g, b = y + co - cg, y + cg, y - co - cg
    a = a_in & (asc >> 1)
    a = (a << 1) | (a & 1)
    ss = m / np.maximum(asc, 1).astype(np.float64)
    out = np.stack([_round(c * ss) for c in (r, g, b, a)], 1)
    return np.clip(out, 0, m).astype(udt).view(np.uint8).reshape(-1, stride)


# -- bufferViews -------------------------------------------------------------
def view_extension(bv: dict, where: str):
    """(name, extension object) of a compressed bufferView, or None."""
    ext = S.obj(bv, "extensions", where)
    found = [k for k in EXTENSIONS if k in ext]
    if not found:
        return None
    if len(found) > 1:
        raise AnimbakeError(f"{where}: uses both {EXT} and {KHR} (KHR_meshopt_compression "
                            "\"Exclusions\")")
    return found[0], S.obj(ext, found[0], f"{where}.extensions")


def fallback_buffers(doc: dict) -> set[int]:
    """Buffers no reader needs to load: those marked ``fallback``, and
    those without a uri that only compressed bufferViews reference
    ("Fallback buffers"). A GLB's buffer 0 is never one unless marked."""
    buffers = doc.get("buffers")
    views = doc.get("bufferViews")
    if not isinstance(buffers, list) or not isinstance(views, list):
        return set()
    out = set()
    plain = set()
    compressed = set()
    for bv in views:
        if not isinstance(bv, dict):
            continue
        ext = bv.get("extensions")
        has = isinstance(ext, dict) and any(k in ext for k in EXTENSIONS)
        b = bv.get("buffer")
        if type(b) is int:
            (compressed if has else plain).add(b)
    for i, b in enumerate(buffers):
        if not isinstance(b, dict):
            continue
        ext = b.get("extensions")
        marked = isinstance(ext, dict) and any(
            isinstance(ext.get(k), dict) and ext[k].get("fallback") is True for k in EXTENSIONS)
        if marked or ("uri" not in b and i > 0 and i in compressed and i not in plain):
            out.add(i)
    return out


def check_fallbacks(doc: dict, fallbacks: set[int]) -> None:
    """"Fallback buffers": a buffer marked fallback is referenced only by
    compressed bufferViews, and never as the source of compressed data."""
    for v, bv in enumerate(S.objects(doc, "bufferViews", "gltf")):
        w = f"bufferViews[{v}]"
        found = view_extension(bv, w)
        b = bv.get("buffer")
        if found is None and type(b) is int and b in fallbacks:
            raise AnimbakeError(f"{w}: reads buffers[{b}], a meshopt fallback "
                                "buffer, without a compressed stream")
        cb = found[1].get("buffer") if found is not None else None
        if type(cb) is int and cb in fallbacks:
            raise AnimbakeError(f"{w}.extensions.{found[0]}.buffer: buffers"
                                f"[{found[1]['buffer']}] is a fallback buffer (\"Fallback buffers\")")


def decode_view(doc: dict, buffers: list, v: int, decoded_so_far: int) -> np.ndarray:
    """The decoded bytes of compressed bufferView ``v``: (byteLength,) uint8.

    Every size is checked before decoding: the parent's ``byteLength`` is
    ``count * byteStride`` ("JSON schema updates"), the compressed range lies
    in its buffer, and all decoded views together stay under
    :data:`animbake.defaults.MAX_DECODED_BYTES`.
    """
    bv = doc["bufferViews"][v]
    w = f"bufferViews[{v}]"
    name, ext = view_extension(bv, w)
    we = f"{w}: {name}"
    we_json = f"{w}.extensions.{name}"
    b = S.index(ext, "buffer", len(buffers), we_json, "buffers", required=True)
    off = S.integer(ext, "byteOffset", we_json, default=0, minimum=0)
    length = S.integer(ext, "byteLength", we_json, required=True, minimum=1)
    stride = S.integer(ext, "byteStride", we_json, required=True, minimum=1)
    count = S.integer(ext, "count", we_json, required=True, minimum=1)
    mode = S.string(ext, "mode", we_json, required=True)
    filt = S.string(ext, "filter", we_json, default="NONE")
    if mode not in MODES:
        raise AnimbakeError(f"{we_json}.mode '{mode[:40]}' is not one of {', '.join(MODES)}")
    allowed = FILTERS if name == KHR else FILTERS[:4]
    if filt not in allowed:
        raise AnimbakeError(f"{we_json}.filter '{filt[:40]}' is not one of "
                            f"{', '.join(allowed)}")
    parent = S.integer(bv, "byteLength", w, required=True, minimum=1)
    if parent != count * stride:
        raise AnimbakeError(f"{we}: byteLength {parent} is not count {count} x byteStride "
                            f"{stride}")
    rules = []
    if mode == "ATTRIBUTES" and (stride % 4 or not 4 <= stride <= 256):
        rules.append("ATTRIBUTES needs a byteStride divisible by 4, from 4 to 256")
    if mode == "TRIANGLES" and count % 3:
        rules.append("TRIANGLES needs a count divisible by 3")
    if mode != "ATTRIBUTES" and stride not in (2, 4):
        rules.append(f"{mode} needs a byteStride of 2 or 4")
    if mode != "ATTRIBUTES" and filt != "NONE":
        rules.append(f"{mode} allows no filter")
    if filt in ("OCTAHEDRAL", "COLOR") and stride not in (4, 8):
        rules.append(f"{filt} needs a byteStride of 4 or 8")
    if filt == "QUATERNION" and stride != 8:
        rules.append("QUATERNION needs a byteStride of 8")
    if filt == "EXPONENTIAL" and stride % 4:
        rules.append("EXPONENTIAL needs a byteStride divisible by 4")
    if rules:
        raise AnimbakeError(f"{we}: {'; '.join(rules)} (mode {mode}, filter {filt}, "
                            f"byteStride {stride}, count {count})")
    if off + length > len(buffers[b]):
        raise AnimbakeError(f"{we}: compressed bytes {off}..{off + length} reach past "
                            f"buffers[{b}] ({len(buffers[b])} bytes)")
    total = decoded_so_far + parent
    if total > defaults.MAX_DECODED_BYTES:
        raise AnimbakeError(f"{we}: compressed bufferViews would decode to {total} bytes, "
                            f"over the {defaults.MAX_DECODED_BYTES}-byte limit "
                            "(MAX_DECODED_BYTES)")
    src = bytes(memoryview(buffers[b])[off:off + length])
    if mode == "ATTRIBUTES":
        if name == EXT and src[:1] == b"\xa1":
            raise AnimbakeError(f"{we}: attribute stream version 1 needs {KHR}")
        raw = decode_attributes(src, count, stride, we)
        if filt == "OCTAHEDRAL":
            raw = filter_octahedral(raw, stride)
        elif filt == "QUATERNION":
            raw = filter_quaternion(raw)
        elif filt == "EXPONENTIAL":
            raw = filter_exponential(raw)
        elif filt == "COLOR":
            raw = filter_color(raw, stride)
    elif mode == "TRIANGLES":
        raw = decode_triangles(src, count, stride, we)
    else:
        raw = decode_indices(src, count, stride, we)
    return np.ascontiguousarray(raw).reshape(-1)


# ---------------------------------------------------------------------------
# encoding
def _zigzag8(d: np.ndarray) -> np.ndarray:
    d = d.astype(np.uint8)
    return ((d << 1) ^ (0 - (d >> 7)).astype(np.uint8)).astype(np.uint8)


def _encode_byte_streams(vals: np.ndarray) -> bytes:
    """The header and groups of ``S`` byte streams, one after another:
    vals (S, G, 16) uint8 zigzag deltas (G groups each).

    Each group takes the width that is smallest (0, 2, 4 or 8 bits with
    sentinels, version 0; ties: the narrower); every group of every stream
    is packed at once."""
    ns, g = vals.shape[:2]
    flat = vals.reshape(ns * g, 16)
    s2, s4 = flat >= 3, flat >= 15
    sizes = np.stack([np.where(flat.max(1) == 0, 0, 1 << 30), 4 + s2.sum(1), 8 + s4.sum(1),
                      np.full(ns * g, 16)], 1)
    choice = np.argmin(sizes, 1)
    size = sizes[np.arange(ns * g), choice].reshape(ns, g)
    hsize = (g + 3) // 4
    header = np.zeros((ns, hsize * 4), np.uint8)
    header[:, :g] = choice.reshape(ns, g)
    header = header.reshape(ns, hsize, 4)
    header = (header[..., 0] | (header[..., 1] << 2) | (header[..., 2] << 4)
              | (header[..., 3] << 6)).astype(np.uint8)          # (S, hsize)
    total = hsize + size.sum(1)                                 # bytes of each stream
    start = np.concatenate([[0], np.cumsum(total)[:-1]])        # where each stream begins
    buf = np.zeros(int(total.sum()), np.uint8)
    buf[start[:, None] + np.arange(hsize)] = header
    offs = (start + hsize)[:, None] + np.cumsum(size, 1) - size  # (S, G) group starts
    offs = offs.reshape(-1)
    sel = choice == 3
    if sel.any():
        buf[offs[sel][:, None] + np.arange(16)] = flat[sel]
    for c, bits, sent in ((1, 2, s2), (2, 4, s4)):
        sel = choice == c
        if not sel.any():
            continue
        v = flat[sel]
        top = (1 << bits) - 1
        q = np.minimum(v, top).astype(np.uint8).reshape(len(v), 2 * bits, 8 // bits)
        packed = np.zeros(q.shape[:2], np.uint8)
        for k in range(8 // bits):  # most significant first
            packed |= q[:, :, k] << (bits * (8 // bits - 1 - k))
        n = 2 * bits
        o = offs[sel]
        buf[o[:, None] + np.arange(n)] = packed
        m = sent[sel]
        pos = o[:, None] + n + np.cumsum(m, axis=1) - 1
        buf[pos[m]] = v[m]
    return buf.tobytes()


def encode_attributes(raw: np.ndarray) -> bytes:
    """Mode 0 (ATTRIBUTES), version 0 (the EXT_meshopt_compression bitstream).

    Every block is a run of ``stride`` byte streams (header, then groups);
    the full blocks are encoded together, then the last, shorter one.

    Parameters
    ----------
    raw : (count, stride) uint8
        The elements; ``stride`` divisible by 4, at most 256.
    """
    raw = np.ascontiguousarray(raw, np.uint8)
    count, stride = raw.shape
    prev = np.concatenate([raw[:1], raw[:-1]])
    deltas = _zigzag8(raw.astype(np.int16) - prev.astype(np.int16))  # (count, stride)
    per = block_elements(stride)
    full = count // per
    parts = [b"\xa0"]
    if full:  # (blocks, stride, groups, 16): block-major, then byte k, as the stream runs
        d = deltas[:full * per].reshape(full, per // 16, 16, stride).transpose(0, 3, 1, 2)
        parts.append(_encode_byte_streams(d.reshape(full * stride, per // 16, 16)))
    n = count - full * per
    if n:
        ng = (n + 15) // 16
        blk = np.zeros((ng * 16, stride), np.uint8)
        blk[:n] = deltas[full * per:]
        parts.append(_encode_byte_streams(blk.T.reshape(stride, ng, 16)))
    parts.append(b"\0" * max(0, 32 - stride))
    parts.append(raw[0].tobytes())
    return b"".join(parts)


#: the lookup table the encoder writes (Appendix A, mode 1: codeaux)
_CODEAUX = bytes([0x00, 0x76, 0x87, 0x56, 0x67, 0x78, 0xa9, 0x86, 0x65, 0x89, 0x68, 0x98,
                  0x01, 0x69, 0, 0])
_ORDER = ((0, 1, 2), (1, 2, 0), (2, 0, 1))


def _varint_out(out: bytearray, v: int) -> None:
    v &= 0xFFFFFFFF
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)


def encode_triangles(idx: np.ndarray) -> bytes:
    """Mode 1 (TRIANGLES) of a triangle list (3T,) of vertex indices: one code
    byte per triangle where it shares an edge with a recent one, the
    explicit forms otherwise (the edge and vertex FIFOs of Appendix A).

    Long on purpose: the mirror of :func:`decode_triangles`, one loop in the
    specification's order.
    """
    tri = np.asarray(idx, np.int64).reshape(-1, 3).tolist()
    codes = bytearray()
    data = bytearray()
    ef = [None] * 16
    vf = [None] * 16
    ep = vp = 0
    nxt = last = 0
    aux = {b: k for k, b in enumerate(_CODEAUX[:14])}

    def zz(d):
        return ((d << 1) ^ (d >> 63)) & 0xFFFFFFFF

    def vfind(v):
        for k in range(16):
            if vf[(vp - 1 - k) & 15] == v:
                return k
        return -1

    for t in tri:
        fer = -1
        for k in range(15):  # index 15 would read as a 0xfY code
            e = ef[(ep - 1 - k) & 15]
            if e is None:
                continue
            if e == (t[0], t[1]):
                fer = k << 2
            elif e == (t[1], t[2]):
                fer = (k << 2) | 1
            elif e == (t[2], t[0]):
                fer = (k << 2) | 2
            else:
                continue
            break
        if fer >= 0:
            o = _ORDER[fer & 3]
            a, b, c = t[o[0]], t[o[1]], t[o[2]]
            fc = vfind(c)
            if 1 <= fc < 13:
                fec = fc
            elif c == nxt:
                fec = 0
                nxt += 1
            else:
                fec = 15
                if c + 1 == last:
                    fec, last = 13, c
                elif c == last + 1:
                    fec, last = 14, c
            codes.append(((fer >> 2) << 4) | fec)
            if fec == 15:
                _varint_out(data, zz(c - last))
                last = c
            if fec == 0 or fec >= 13:
                vf[vp & 15] = c
                vp += 1
            ef[ep & 15] = (c, b)
            ef[(ep + 1) & 15] = (a, c)
            ep += 2
            continue
        rot = 1 if t[1] == nxt else 2 if t[2] == nxt else 0
        o = _ORDER[rot]
        a, b, c = t[o[0]], t[o[1]], t[o[2]]
        fb, fc = vfind(b), vfind(c)
        if a == nxt:
            fea = 0
            nxt += 1
        else:
            fea = 15
        if 0 <= fb < 14:
            feb = fb + 1
        elif b == nxt:
            feb = 0
            nxt += 1
        else:
            feb = 15
        if 0 <= fc < 14:
            fec = fc + 1
        elif c == nxt:
            fec = 0
            nxt += 1
        else:
            fec = 15
        zw = (feb << 4) | fec
        k = aux.get(zw, -1)
        if fea == 0 and k >= 0:
            codes.append(0xF0 | k)
        else:
            codes.append(0xF0 | 14 | (1 if fea == 15 else 0))
            data.append(zw)
        for v, f in ((a, fea), (b, feb), (c, fec)):
            if f == 15:
                _varint_out(data, zz(v - last))
                last = v
        for v, f in ((a, fea), (b, feb), (c, fec)):
            if f == 0 or f == 15:
                vf[vp & 15] = v
                vp += 1
        ef[ep & 15] = (b, a)
        ef[(ep + 1) & 15] = (c, b)
        ef[(ep + 2) & 15] = (a, c)
        ep += 3
    return b"\xe1" + bytes(codes) + bytes(data) + _CODEAUX


def encode_indices(idx: np.ndarray) -> bytes:
    """Mode 2 (INDICES): plain deltas on baseline 0."""
    out = bytearray(b"\xd1")
    prev = 0
    for x in np.asarray(idx, np.int64).tolist():
        d = x - prev
        prev = x
        v = ((d << 1) ^ (d >> 63)) & 0x7FFFFFFF  # zigzag, 31 bits
        v <<= 1  # bit 0: baseline 0
        while v >= 0x80:
            out.append((v & 0x7F) | 0x80)
            v >>= 7
        out.append(v)
    out += b"\0\0\0\0"
    return bytes(out)


def encode_filter_quaternion(q: np.ndarray, bits: int) -> np.ndarray:
    """QUATERNION filter input for unit quaternions q (N, 4) at ``bits`` (4..16).

    Returns (N, 8) uint8 (four int16). Decoding gives int16 normalised
    quaternions within one step of ``bits``."""
    q = np.asarray(q, np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    mc = np.argmax(np.abs(q), 1)
    rows = np.arange(len(q))
    sign = np.where(q[rows, mc] < 0, -1.0, 1.0)
    q = q * sign[:, None]
    scale = (1 << (bits - 1)) - 1
    out = np.empty((len(q), 4), np.int64)
    for k in range(3):
        c = q[rows, (mc + 1 + k) % 4] * np.sqrt(2.0)
        out[:, k] = np.clip(_round(c * scale), -scale, scale)
    out[:, 3] = (scale & ~3) | mc
    return out.astype("<i2").view(np.uint8).reshape(-1, 8)


def shared_exponents(v: np.ndarray, bits: int) -> np.ndarray:
    """(C,) int64: one exponent per column of v (N, C) so that its largest
    value keeps ``bits`` bits of mantissa; the values of a column are then
    fixed-point multiples of 2^e (KHR_meshopt_compression, "Compressing
    geometry data": the same exponent for all values of a component)."""
    mx = np.abs(np.asarray(v, np.float64)).max(0) if len(v) else np.zeros(v.shape[1])
    _, e = np.frexp(mx)
    return np.clip(np.where(mx == 0, 0, e - bits), -100, 100).astype(np.int64)


def encode_filter_exponential(v: np.ndarray, bits: int,
                              exponents: np.ndarray | None = None) -> np.ndarray:
    """EXPONENTIAL filter input for float32 values (N, C) with ``bits`` of
    mantissa (1..23), one exponent per component of each element
    shared across the column's values of the same element ("separate"), or
    ``exponents`` (C,) given for every value of each column (fixed point)."""
    v = np.asarray(v, np.float64)
    if exponents is not None:
        e = np.broadcast_to(np.asarray(exponents, np.int64), v.shape)
    else:
        with np.errstate(all="ignore"):
            m, e = np.frexp(v)  # v = m * 2^e, 0.5 <= |m| < 1
        e = e - bits
        e = np.where(v == 0, 0, e)
        e = np.clip(e, -100, 100)
    mant = _round(np.ldexp(v, -e)).astype(np.int64)
    lim = (1 << 23) - 1
    over = np.abs(mant) > lim
    if over.any():  # rounding up reached 2^bits: one more exponent step
        e = np.where(over, e + 1, e)
        mant = _round(np.ldexp(v, -e)).astype(np.int64)
    mant = np.clip(mant, -lim, lim)
    word = ((e.astype(np.int64) & 0xFF) << 24) | (mant & 0xFFFFFF)
    return np.ascontiguousarray(word.astype("<u4")).view(np.uint8).reshape(len(v), -1)
