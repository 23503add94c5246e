"""Compressed copies of the samples, made by the pinned peers at test time.

``gltf-transform draco|meshopt`` (tools/reduce-peers, @gltf-transform/cli)
and ``gltfpack -c|-cc`` (with ``-ce khr`` for KHR_meshopt_compression).
Tests that need them skip, saying why, only when Node.js or the npm install
is missing (``make reduce-peers`` installs them).
"""

import json
import shutil
import struct
import subprocess

import numpy as np
import pytest

from helpers import ROOT, SAMPLES

BIN = ROOT / "tools" / "reduce-peers" / "node_modules" / ".bin"
VALIDATOR = ROOT / "tools" / "validator" / "validate.mjs"

#: encoder name -> (tool, arguments before the input, between input and output)
ENCODERS = {
    "gltf-transform-draco": ("gltf-transform", ["draco"], []),
    "gltf-transform-meshopt": ("gltf-transform", ["meshopt"], []),
    "gltfpack-c": ("gltfpack", ["-c", "-i"], ["-o"]),
    "gltfpack-cc": ("gltfpack", ["-cc", "-i"], ["-o"]),
    "gltfpack-cc-khr": ("gltfpack", ["-cc", "-ce", "khr", "-i"], ["-o"]),
}


def peers_or_skip():
    if shutil.which("node") is None:
        pytest.skip("Node.js is missing: the pinned gltf-transform and gltfpack cannot run")
    if not (BIN / "gltfpack").exists() or not (BIN / "gltf-transform").exists():
        pytest.skip("the pinned peers are not installed (make reduce-peers)")


def compress(encoder: str, src, out) -> str:
    """Run ``encoder`` on sample file ``src`` (a name in samples/) into ``out``."""
    peers_or_skip()
    tool, pre, mid = ENCODERS[encoder]
    cmd = [str(BIN / tool), *pre, str(SAMPLES / src), *mid, str(out)]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and out.exists(), f"{' '.join(cmd)}: {r.stderr[-2000:]}"
    return str(out)


def validator_errors(path) -> list:
    if shutil.which("node") is None or not (VALIDATOR.parent / "node_modules"
                                              / "gltf-validator").exists():
        pytest.skip("glTF-Validator not installed (needs Node.js; make test installs it)")
    r = subprocess.run(["node", str(VALIDATOR), str(path)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    return [m for m in rep["issues"]["messages"] if m["severity"] == 0]


def split_glb(data: bytes):
    jl = struct.unpack_from("<I", data, 12)[0]
    return json.loads(data[20:20 + jl]), data[20 + jl + 8:]


def join_glb(doc, binchunk: bytes) -> bytes:
    js = json.dumps(doc).encode()
    js += b" " * ((-len(js)) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js
    body += struct.pack("<II", len(binchunk), 0x004E4942) + binchunk
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def nearest(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a),) distance from each point of a (P, 3) to the nearest of b (Q, 3)."""
    a = a.astype(np.float64)
    b = b.astype(np.float64)
    bb = (b * b).sum(1)
    out = np.empty(len(a))
    for s in range(0, len(a), 1024):
        x = a[s:s + 1024]
        d = (x * x).sum(1)[:, None] + bb[None, :] - 2.0 * x @ b.T
        out[s:s + 1024] = np.sqrt(np.maximum(d.min(1), 0.0))
    return out


def nearest_index(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a),) index of the point of b (Q, 3) nearest to each point of a (P, 3)."""
    a = a.astype(np.float64)
    b = b.astype(np.float64)
    bb = (b * b).sum(1)
    out = np.empty(len(a), np.int64)
    for s in range(0, len(a), 1024):
        x = a[s:s + 1024]
        out[s:s + 1024] = np.argmin(bb[None, :] - 2.0 * x @ b.T, axis=1)
    return out


def point_set_distance(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Per frame, the symmetric nearest-neighbour (Hausdorff) distance between
    point sets p (F, P, 3) and q (F, Q, 3): (F,) float64."""
    return np.array([max(nearest(p[f], q[f]).max(), nearest(q[f], p[f]).max())
                     for f in range(len(p))])
