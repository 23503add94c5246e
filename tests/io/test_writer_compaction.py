"""bake -o drops the bytes nothing reads any more: an interleaved view whose
old skin weights were replaced by renormalised ones is written without them."""

import subprocess

import numpy as np

from animbake.baking.vertex_cache import VertexCacheOptions, bake_vertex_cache
from animbake.io import load
from compressed import BIN, peers_or_skip, split_glb, validator_errors
from helpers import SAMPLES


def _interleaved(tmp_path):
    peers_or_skip()
    out = tmp_path / "il.glb"
    # gltf-transform writes interleaved vertex data by default
    subprocess.run([str(BIN / "gltf-transform"), "copy", str(SAMPLES / "CesiumMan.glb"),
                    str(out)], check=True, capture_output=True, timeout=300)
    doc, _ = split_glb(out.read_bytes())
    assert any(v.get("byteStride") for v in doc["bufferViews"]), "expected interleaved data"
    return out


def test_bake_o_does_not_grow_an_interleaved_file(run_cli, tmp_path):
    src = _interleaved(tmp_path)
    out = tmp_path / "o.glb"
    code, text, err = run_cli("bake", src, "-o", out, "--json")
    assert code == 0, err
    import json
    rep = json.loads(text)["gltf"]
    assert rep["weights_renormalized"] > 0, "the sample's weights need renormalising"
    assert out.stat().st_size <= src.stat().st_size, \
        f"{src.stat().st_size} -> {out.stat().st_size} bytes"
    doc, _ = split_glb(out.read_bytes())
    # the interleaved view no longer carries the old WEIGHTS_0 column
    prim = doc["meshes"][0]["primitives"][0]
    w = doc["accessors"][prim["attributes"]["WEIGHTS_0"]]
    p = doc["accessors"][prim["attributes"]["POSITION"]]
    stride = doc["bufferViews"][p["bufferView"]].get("byteStride")
    assert w["bufferView"] != p["bufferView"], "renormalised weights have their own view"
    src_doc, _ = split_glb(src.read_bytes())
    sp = src_doc["accessors"][src_doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]]
    old_stride = src_doc["bufferViews"][sp["bufferView"]]["byteStride"]
    assert stride < old_stride, f"stride {stride}, was {old_stride}"
    assert not validator_errors(out)
    # and it reads back as the source does (renormalised weights aside, exact)
    a = bake_vertex_cache(load(str(src)), VertexCacheOptions(fps=5, device="cpu"))
    b = bake_vertex_cache(load(str(out)), VertexCacheOptions(fps=5, device="cpu"))
    for k in a:
        if k != "times":
            assert np.abs(a[k] - b[k]).max() < 1e-5, k
