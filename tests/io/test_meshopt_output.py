"""bake -o --compress meshopt: EXT_meshopt_compression output that our reader,
the pinned gltf-transform and the Khronos validator read, within the bound
measured on what a decoder reads back."""

import json
import subprocess

import numpy as np
import pytest

from animbake.baking.vertex_cache import VertexCacheOptions, bake_vertex_cache
from animbake.io import load
from compressed import BIN, nearest_index, peers_or_skip, split_glb, validator_errors
from helpers import SAMPLES, assert_clean_error


def _bake(run_cli, src, out, *extra):
    code, text, err = run_cli("bake", src, "-o", out, "--compress", "meshopt", "--json", *extra)
    assert code == 0, err
    return json.loads(text)["gltf"]


def _vertex_error(a, b, fps=60):
    """Max distance of every vertex of ``a`` from its counterpart in ``b`` over
    every frame at ``fps``; ``b`` may have merged and reordered vertices, so
    each vertex is matched once to b's vertex of the nearest trajectory
    (positions in 8 frames spread over the clip, as one point)."""
    ca = bake_vertex_cache(a, VertexCacheOptions(fps=fps, animation="all", device="cpu"))
    cb = bake_vertex_cache(b, VertexCacheOptions(fps=fps, animation="all", device="cpu"))
    worst = 0.0
    for k in ca:
        if k == "times":
            continue
        x, y = ca[k], cb[k]
        # the writer reorders vertices (vertex-cache order) even when none merge
        f = np.linspace(0, len(x) - 1, 8).astype(int)
        y = y[:, nearest_index(x[f].transpose(1, 0, 2).reshape(x.shape[1], -1),
                               y[f].transpose(1, 0, 2).reshape(y.shape[1], -1))]
        worst = max(worst, float(np.linalg.norm(x.astype(np.float64) - y, axis=-1).max()))
    return worst


@pytest.fixture(scope="module")
def fox_out(tmp_path_factory):
    from click.testing import CliRunner
    from animbake.cli import cli
    d = tmp_path_factory.mktemp("meshopt")
    out = d / "fox.glb"
    r = CliRunner().invoke(cli, ["bake", str(SAMPLES / "Fox.glb"), "-o", str(out), "--compress",
                                 "meshopt", "--tolerance", "0.02%", "--json"],
                           catch_exceptions=False)
    assert r.exit_code == 0, r.stderr
    return out, json.loads(r.stdout)["gltf"]


def test_output_is_compressed_with_a_fallback_buffer_without_bytes(fox_out):
    out, rep = fox_out
    doc, _ = split_glb(out.read_bytes())
    assert "EXT_meshopt_compression" in doc["extensionsRequired"]
    assert len(doc["buffers"]) == 2
    fb = doc["buffers"][1]
    assert "uri" not in fb and fb["extensions"]["EXT_meshopt_compression"]["fallback"] is True
    filters = {bv["extensions"]["EXT_meshopt_compression"].get("filter", "NONE")
               for bv in doc["bufferViews"] if "extensions" in bv}
    assert {"QUATERNION", "EXPONENTIAL"} <= filters, filters
    for bv in doc["bufferViews"]:
        ext = bv.get("extensions", {}).get("EXT_meshopt_compression")
        if ext:  # the spec's rule: the parent holds count x byteStride bytes
            assert bv["buffer"] == 1 and bv["byteLength"] == ext["count"] * ext["byteStride"]
    assert rep["bytes_after"] < 0.6 * rep["bytes_before"], rep["bytes_after"]


def test_error_of_the_decoded_output_is_within_the_tolerance(fox_out):
    out, rep = fox_out
    assert rep["max_error"] <= rep["tolerance"], rep
    # an independent check: our reader's vertex cache of the file at 60 fps, every vertex
    err = _vertex_error(load(str(SAMPLES / "Fox.glb")), load(str(out)))
    assert err <= rep["tolerance"] * 1.0001, f"{err} > {rep['tolerance']}"
    assert err > 0, "the filters quantise: some error is expected"


def test_output_is_validator_clean(fox_out):
    out, _ = fox_out
    errs = validator_errors(out)
    assert not errs, errs[:5]


def test_gltf_transform_decodes_the_same_data(fox_out, tmp_path):
    """The pinned gltf-transform decodes our streams (copy writes them plain):
    its decoded file and ours give the same vertex cache."""
    peers_or_skip()
    out, _ = fox_out
    plain = tmp_path / "plain.glb"
    r = subprocess.run([str(BIN / "gltf-transform"), "copy", str(out), str(plain)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "EXT_meshopt_compression" not in split_glb(plain.read_bytes())[0].get(
        "extensionsRequired", [])
    err = _vertex_error(load(str(out)), load(str(plain)), fps=10)
    # the filters are specified to one unit in the last place of the int16
    # they decode to (Appendix B): 1/32767 of a rotation, far below 1e-5 of
    # the model's size
    assert err < 1e-5 * 182.8, f"gltf-transform decodes differently: {err}"


@pytest.mark.parametrize("ext", [".gltf", ".glb"])
def test_tolerance_zero_is_near_exact_and_gltf_works(ext, run_cli, tmp_path):
    src = SAMPLES / "CesiumMan.glb"
    out = tmp_path / f"o{ext}"
    rep = _bake(run_cli, src, out)
    m = load(str(out))
    assert "EXT_meshopt_compression" in m.extensions_required
    err = _vertex_error(load(str(src)), m, fps=10)
    assert err < 1e-5, err
    assert rep["bytes_after"] < rep["bytes_before"]
    if ext == ".gltf":
        doc = json.loads(out.read_text())
        assert doc["buffers"][0]["uri"] == "o.bin" and "uri" not in doc["buffers"][1]


def test_compress_needs_o(run_cli, tmp_path):
    code, out, err = run_cli("bake", SAMPLES / "Fox.glb", "--vertices", tmp_path / "v.npz",
                             "--compress", "meshopt")
    assert_clean_error(code, out, err, "--compress", exit_code=2)


def test_round_trip_of_our_own_output(fox_out, run_cli, tmp_path):
    """Our output baked again, plain: the same animation, no codec left."""
    out, _ = fox_out
    again = tmp_path / "again.glb"
    code, text, err = run_cli("bake", out, "-o", again)
    assert code == 0, err
    m = load(str(again))
    assert "EXT_meshopt_compression" not in m.extensions_required
    assert _vertex_error(load(str(out)), m, fps=10) < 1e-6 * 182.8  # float rounding


@pytest.mark.parametrize("name", ["MorphStressTest.gltf", "SimpleSkin.gltf",
                                  "blender-io/01_cs_morph/01_cs_morph.gltf",
                                  "blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf"])
def test_every_kind_of_sample_compresses_validly(name, run_cli, tmp_path):
    """Morph targets, a rigid node animation, skins: within the bound, validator-clean."""
    out = tmp_path / "o.glb"
    rep = _bake(run_cli, SAMPLES / name, out, "--tolerance", "0.1%")
    assert rep["max_error"] <= rep["tolerance"], rep
    m = load(str(out))
    assert "EXT_meshopt_compression" in m.extensions_required
    assert not validator_errors(out)


def test_pointer_channels_stay_pointers_when_compressed(run_cli, tmp_path):
    """KHR_animation_pointer channels are kept as pointers, their data
    compressed like any other animation data, within the bound."""
    import sys
    sys.path.insert(0, str(SAMPLES.parent / "tests" / "pointer"))
    from pointerize import pointerized_copy
    src = pointerized_copy(SAMPLES / "Fox.glb", tmp_path)
    out = tmp_path / "o.glb"
    rep = _bake(run_cli, src, out, "--tolerance", "0.05%")
    doc, _ = split_glb(out.read_bytes())
    paths = {ch["target"].get("path") for an in doc["animations"] for ch in an["channels"]}
    assert paths == {"pointer"}, paths
    assert "EXT_meshopt_compression" in doc["extensionsRequired"]
    assert rep["max_error"] <= rep["tolerance"], rep
    assert not validator_errors(out)
