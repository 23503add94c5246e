"""The vectorised meshopt encoders write the same bytes as the straightforward
per-block, per-byte encoders they replace (kept here as the reference), and
what they write decodes back exactly."""

import numpy as np
import pytest

from animbake.io import meshopt as M
from animbake.io.accessors import AccessorReader
from compressed import split_glb
from helpers import SAMPLES


def _reference_groups(vals, out):
    """One byte stream's header and groups, as the codec was first written."""
    g = len(vals)
    s2, s4 = vals >= 3, vals >= 15
    sizes = np.stack([np.where(vals.max(1) == 0, 0, 1 << 30), 4 + s2.sum(1), 8 + s4.sum(1),
                      np.full(g, 16)], 1)
    choice = np.argmin(sizes, 1)
    header = np.zeros((g + 3) // 4 * 4, np.uint8)
    header[:g] = choice
    header = header.reshape(-1, 4)
    out += (header[:, 0] | (header[:, 1] << 2) | (header[:, 2] << 4)
            | (header[:, 3] << 6)).astype(np.uint8).tobytes()
    for gi in range(g):  # one group at a time, in order
        v = vals[gi]
        c = int(choice[gi])
        if c == 0:
            continue
        if c == 3:
            out += v.tobytes()
            continue
        bits = 2 if c == 1 else 4
        top = (1 << bits) - 1
        q = np.minimum(v, top).astype(np.uint16)
        per = 8 // bits
        for b in range(2 * bits):
            byte = 0
            for k in range(per):
                byte |= int(q[b * per + k]) << (bits * (per - 1 - k))
            out.append(byte)
        out += bytes(int(x) for x in v if x >= top)


def _reference_encode_attributes(raw):
    raw = np.ascontiguousarray(raw, np.uint8)
    count, stride = raw.shape
    out = bytearray(b"\xa0")
    prev = np.concatenate([raw[:1], raw[:-1]])
    d = (raw.astype(np.int16) - prev.astype(np.int16)).astype(np.uint8)
    deltas = ((d << 1) ^ (0 - (d >> 7)).astype(np.uint8)).astype(np.uint8)
    per = M.block_elements(stride)
    for b0 in range(0, count, per):
        n = min(per, count - b0)
        ng = (n + 15) // 16
        blk = np.zeros((ng * 16, stride), np.uint8)
        blk[:n] = deltas[b0:b0 + n]
        for k in range(stride):
            _reference_groups(blk[:, k].reshape(ng, 16), out)
    out += b"\0" * max(0, 32 - stride)
    out += raw[0].tobytes()
    return bytes(out)


def _sample_streams():
    """(name, (count, stride) uint8) of every accessor of the samples, as stored."""
    out = []
    for name in ("Fox.glb", "CesiumMan.glb"):
        doc, bins = split_glb((SAMPLES / name).read_bytes())
        r = AccessorReader(doc, [bins])
        for i, a in enumerate(doc["accessors"]):
            raw = np.ascontiguousarray(r.raw(i, "")).view(np.uint8).reshape(a["count"], -1)
            if raw.shape[1] % 4 == 0:
                out.append((f"{name} accessor {i}", raw))
    return out


def test_attribute_encoder_matches_the_reference_on_the_samples():
    streams = _sample_streams()
    assert len(streams) > 20, "the samples' accessors were not found"
    for name, raw in streams:
        enc = M.encode_attributes(raw)
        assert enc == _reference_encode_attributes(raw), f"{name}: bytes differ"
        back = M.decode_attributes(enc, raw.shape[0], raw.shape[1], name)
        assert np.array_equal(back, raw), f"{name}: decodes to other bytes"


@pytest.mark.parametrize("stride", [4, 8, 12, 16, 32, 64, 100, 256])
def test_attribute_encoder_matches_the_reference_on_every_block_shape(stride):
    rng = np.random.default_rng(stride)
    per = M.block_elements(stride)
    for count in (1, 15, 16, 17, per - 1, per, per + 1, 3 * per, 3 * per + 7):
        # smooth data (small deltas: 0-, 2- and 4-bit groups) with noisy stretches
        base = np.cumsum(rng.integers(-2, 3, (count, stride)), 0)
        noisy = rng.random(count) < 0.2
        base[noisy] += rng.integers(-100, 100, (int(noisy.sum()), stride))
        base[rng.random(count) < 0.3] = 7
        raw = (base % 256).astype(np.uint8)
        enc = M.encode_attributes(raw)
        assert enc == _reference_encode_attributes(raw), f"stride {stride}, {count}: bytes"
        back = M.decode_attributes(enc, count, stride, "test")
        assert np.array_equal(back, raw), f"stride {stride}, {count}: decodes differently"
