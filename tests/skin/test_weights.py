"""The one skin-weight rule (glTF 2.0 3.7.3.3): evaluator, GPU, writer and info agree."""

import json
import subprocess

import numpy as np
import pytest

from animbake import defaults
from animbake.description import describe
from animbake.io import load
from animbake.skin.weights import normalize_weights, off_sum
from helpers import ROOT, SAMPLE_FILES

IDS = lambda p: p.split("samples/")[-1]  # noqa: E731


def test_rule_is_the_spec_bound_per_nonzero_weight():
    eps = defaults.SPEC_WEIGHT_EPS
    w = np.array([[0.5, 0.5 + 1.5 * eps, 0, 0],      # off 1.5e-7 < 2 * 2e-7: kept
                  [0.5, 0.5 + 5 * eps, 0, 0],        # off 1e-6 > 4e-7: renormalised
                  [1.001, 0, 0, 0],                  # sums of 1.002, as real exporters write
                  [0, 0, 0, 0]], np.float32)
    j = np.zeros((4, 4), np.uint32)
    assert off_sum(w).tolist() == [False, True, True, True]
    out, rep = normalize_weights(j, w)
    assert (rep.renormalized, rep.zero) == (2, 1)
    assert np.array_equal(out[0], w[0]), "a row within the bound is kept bit for bit"
    assert not off_sum(out).any(), "every returned row satisfies the spec's bound"
    assert out[3].tolist() == [1, 0, 0, 0]


def test_renormalised_rows_meet_the_bound_after_float32_rounding():
    rng = np.random.default_rng(7)
    w = rng.random((20000, 12)).astype(np.float32) * (rng.random((20000, 12)) < 0.6)
    w[:, 0] += 1e-3
    out, rep = normalize_weights(np.zeros(w.shape, np.uint32), w)
    assert rep.renormalized == int(off_sum(w).sum())
    bad = np.flatnonzero(off_sum(out))
    assert bad.size == 0, f"rows {bad[:5]} still break the bound after renormalising"


def test_info_counts_with_the_same_rule():
    m = load(str(ROOT / "samples" / "CesiumMan.glb"))
    want = sum(int(off_sum(p.weights).sum()) for me in m.meshes for p in me.primitives
               if p.joints is not None)
    assert want > 0, "CesiumMan has weights outside the spec's bound"
    assert describe(m)["skins"][0]["weights_renormalized"] == want


def _validator_errors(path):
    mod = ROOT / "tools" / "validator" / "node_modules" / "gltf-validator"
    if not mod.exists():
        pytest.skip("glTF-Validator not installed (needs Node.js)")
    r = subprocess.run(["node", str(ROOT / "tools" / "validator" / "validate.mjs"), str(path)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return [m for m in json.loads(r.stdout)["issues"]["messages"]
            if m["code"] == "ACCESSOR_WEIGHTS_NON_NORMALIZED"]


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_baked_output_has_no_weight_normalisation_errors(path, run_cli, tmp_path):
    out = tmp_path / "o.glb"
    code, _, err = run_cli("bake", path, "-o", out, "--quiet")
    assert code == 0, err
    errs = _validator_errors(out)
    assert not errs, f"{len(errs)} ACCESSOR_WEIGHTS_NON_NORMALIZED, first {errs[:2]}"


def test_primitive_weights_are_the_rule_computed_once():
    """Deformers ask primitive_weights: the same array as the rule gives, made once."""
    from animbake.io import load
    from animbake.skin.weights import normalize_weights, primitive_weights
    from helpers import SAMPLES
    m = load(str(SAMPLES / "CesiumMan.glb"))
    prim = next(p for mesh in m.meshes for p in mesh.primitives if p.joints is not None)
    w = primitive_weights(prim)
    assert np.array_equal(w, normalize_weights(prim.joints, prim.weights)[0])
    assert primitive_weights(prim) is w, "computed once per primitive"
