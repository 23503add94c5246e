"""Fuzz the reader and evaluator: truncations, bit flips, JSON mutations.

A seeded loop (reproducible; ANIMBAKE_FUZZ_CASES scales it). Every case must
end in success or one clean 'error:' line -- never a traceback, never an
'internal error', never a hang.
"""

import copy
import json
import os
import random
import struct

import pytest
from click.testing import CliRunner

from animbake.cli import cli
from helpers import SAMPLES

CASES = int(os.environ.get("ANIMBAKE_FUZZ_CASES", "4000"))
SOURCES = ["SimpleSkin.gltf", "blender-io/01_cs_rotate/01_cs_rotate.gltf",
           "blender-io/01_morphed_cube/01_morphed_cube.gltf", "CesiumMan.glb", "Fox.glb",
           "blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf"]

NASTY = [None, -1, 0, 1, 2, 3, 7, 2**31, 2**32 + 1, 10**12, -(2**40), 0.5, 1e308, -1e-300,
         "", "x", "../../etc/passwd", [], [1, 2], [None], {}, {"a": 1}, True, False,
         "SCALAR", "MAT4", "CUBICSPLINE", "STEP", "rotation", "weights", 5126, 5121, 5120, 5125,
         "data:application/octet-stream;base64,AAAA"]


def _paths(obj, prefix=()):
    if isinstance(obj, dict):
        for k, v in obj.items():
            yield prefix + (k,)
            yield from _paths(v, prefix + (k,))
    elif isinstance(obj, list):
        for i, v in enumerate(obj):
            yield prefix + (i,)
            yield from _paths(v, prefix + (i,))


def _set(doc, path, value, delete=False):
    o = doc
    for k in path[:-1]:
        o = o[k]
    if delete:
        del o[path[-1]]
    else:
        o[path[-1]] = value


def _split(data: bytes):
    if data[:4] == b"glTF":
        jl = struct.unpack_from("<I", data, 12)[0]
        return json.loads(data[20:20 + jl]), data[20 + jl:]
    return json.loads(data), None


def _join(doc, rest):
    js = json.dumps(doc).encode()
    if rest is None:
        return js
    js += b" " * ((-len(js)) % 4)
    body = struct.pack("<II", len(js), 0x4E4F534A) + js + rest
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def _mutant(rng: random.Random, src: bytes, doc, rest, paths):
    kind = rng.random()
    if kind < 0.15:
        return src[:rng.randrange(len(src))]
    if kind < 0.35:
        b = bytearray(src)
        for _ in range(rng.randint(1, 8)):
            i = rng.randrange(len(b))
            b[i] ^= 1 << rng.randrange(8)
        return bytes(b)
    if kind < 0.45 and rest is not None:
        # flip bytes in the binary chunk only: keeps the JSON valid
        b = bytearray(rest)
        for _ in range(rng.randint(1, 32)):
            i = rng.randrange(len(b))
            b[i] = rng.randrange(256)
        return _join(doc, bytes(b))
    d = copy.deepcopy(doc)
    for _ in range(rng.randint(1, 3)):
        p = rng.choice(paths)
        try:
            if rng.random() < 0.3:
                _set(d, p, None, delete=True)
            else:
                _set(d, p, rng.choice(NASTY))
        except (KeyError, IndexError, TypeError):
            pass
    return _join(d, rest)


@pytest.mark.parametrize("shard", range(4))
def test_fuzz_ends_in_success_or_clean_error(shard, tmp_path):
    rng = random.Random(1234 + shard)
    srcs = []
    for s in SOURCES:
        p = SAMPLES / s
        data = p.read_bytes()
        doc, rest = _split(data)
        srcs.append((p, data, doc, rest, list(_paths(doc))))
    runner = CliRunner()
    outcomes = {0: 0, 1: 0}
    n = CASES // 4
    for case in range(n):
        p, data, doc, rest, paths = srcs[case % len(srcs)]
        mutant = _mutant(rng, data, doc, rest, paths)
        # keep external .bin files resolvable: write beside a copy of them
        target = tmp_path / p.name
        for sib in p.parent.iterdir():
            if sib.suffix == ".bin" and not (tmp_path / sib.name).exists():
                (tmp_path / sib.name).write_bytes(sib.read_bytes())
        target.write_bytes(mutant)
        out = tmp_path / "v.npz"
        if case % 10 == 5:
            out = tmp_path / "r.png"
            cmd = ["render", str(target), "--time", "0.3", "--size", "24x24", "-o", str(out)]
        elif case % 10 == 7:
            out = tmp_path / "b.glb"
            cmd = ["bake", str(target), "--fps", "6", "-o", str(out), "--tolerance", "1%"]
        elif case % 2:
            cmd = ["bake", str(target), "--fps", "4", "--vertices", str(out), "-a", "all"]
        else:
            cmd = ["info", "--json", str(target)]
        r = runner.invoke(cli, cmd, catch_exceptions=False)
        err = r.stderr
        assert r.exit_code in (0, 1), f"case {case} ({p.name}): exit {r.exit_code}: {err}"
        assert "Traceback" not in err and "internal error" not in err, f"case {case}: {err}"
        if r.exit_code == 1:
            lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
            assert len(lines) == 1, f"case {case}: {err}"
            assert not out.exists() or out.stat().st_mtime >= 0
        outcomes[r.exit_code] += 1
        if out.exists():
            out.unlink()
    assert outcomes[1] > n // 4, f"the mutations should break most files: {outcomes}"
