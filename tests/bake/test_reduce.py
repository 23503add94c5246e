"""bake -o key reduction: the bound holds against the source, measured densely
by an evaluation independent of the reducer (the written file read back)."""

import json

import numpy as np
import pytest

from animbake.evaluate import Evaluation
from animbake.io import load
from gltfbuild import Builder, triangle_mesh
from helpers import SAMPLE_FILES, SAMPLES, assert_clean_error
from test_bake_gltf import _issues, _validator
from animbake.skin.deformer import deform

IDS = lambda p: p.split("samples/")[-1]  # noqa: E731


def _bake(run_cli, src, out, *args):
    code, o, err = run_cli("bake", src, "-o", out, "--json", *args)
    assert code == 0, err
    return json.loads(o)


def dense_vertex_error(src_path, out_path) -> list:
    """Per animation: max distance between every vertex of source and output at
    every source key, every output key, the output-key midpoints and a 60 fps grid."""
    src, dst = load(str(src_path)), load(str(out_path))
    out = []
    for cs, cd in zip(src.clips, dst.clips):
        parts = [c.times for c in cs.channels] + [c.times for c in cd.channels]
        parts += [0.5 * (c.times[1:] + c.times[:-1]) for c in cd.channels]
        parts.append(np.arange(cs.start, cs.end, 1 / 60))
        parts.append(np.array([cs.start, cs.end]))
        t = np.unique(np.concatenate(parts))
        t = t[(t >= cs.start) & (t <= cs.end)]
        a = Evaluation.from_clip(src, cs, t)
        b = Evaluation.from_clip(dst, cd, t)
        e = 0.0
        for ia, ib in zip(a.instances, b.instances):
            for da, db in zip(deform(a, ia, False), deform(b, ib, False)):
                if da.positions.size:
                    e = max(e, float(np.linalg.norm(
                        da.positions.astype(np.float64) - db.positions, axis=-1).max()))
        out.append(e)
    return out


@pytest.mark.parametrize("interp", ["auto", "cubic"])
@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_report_equals_dense_measurement(path, interp, run_cli, tmp_path):
    out = tmp_path / "o.glb"
    rep = _bake(run_cli, path, out, "--tolerance", "0.5%", "--interpolation", interp)["gltf"]
    T = rep["tolerance"]
    dense = dense_vertex_error(path, out)
    for a, d in zip(rep["animations"], dense):
        bound = max(T, a["floor"])
        assert a["max_error"] <= bound * (1 + 1e-6), f"{a['name']}: {a['max_error']} > {bound}"
        assert d <= bound * 1.001, f"{a['name']}: dense error {d} > {bound}"
        # the report is the dense measurement (within 1%, float32 round-off aside)
        assert abs(a["max_error"] - d) <= 0.01 * max(d, a["max_error"]) + 1e-6 * T / 0.005, \
            f"{a['name']}: report {a['max_error']} vs dense {d}"


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_joints_metric_holds_on_vertices(path, run_cli, tmp_path):
    """The joints metric measures points as far out as the vertices a joint moves,
    so it does not under-report where the mesh is."""
    out = tmp_path / "o.glb"
    rep = _bake(run_cli, path, out, "--tolerance", "0.5%", "--error-metric", "joints")["gltf"]
    T = rep["tolerance"]
    for a, d in zip(rep["animations"], dense_vertex_error(path, out)):
        bound = max(T, a["floor"])
        assert a["max_error"] <= bound * (1 + 1e-6)
        assert d <= bound * 1.05, f"{a['name']}: vertices moved {d} > {bound} (joints metric)"


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_linear_source_never_gains_keys(path, run_cli, tmp_path):
    src = load(str(path))
    for fps in ("30", "source"):
        rep = _bake(run_cli, path, tmp_path / f"o{fps}.glb", "--fps", fps, "--tolerance",
                    "0.1%")["gltf"]
        dst = load(str(tmp_path / f"o{fps}.glb"))
        for cs, cd in zip(src.clips, dst.clips):
            ks = {(c.node, c.path): c.times.size for c in cs.channels
                  if c.interpolation == "LINEAR"}
            for c in cd.channels:
                if (c.node, c.path) in ks:
                    assert c.times.size <= ks[(c.node, c.path)], \
                        f"--fps {fps} {cs.name} node {c.node} {c.path}: {c.times.size} keys " \
                        f"> {ks[(c.node, c.path)]} in the source"
        assert rep["fps"] == fps


def test_morph_weights_are_reduced(run_cli, tmp_path):
    path = SAMPLES / "MorphStressTest.gltf"
    full = _bake(run_cli, path, tmp_path / "f.glb")["gltf"]
    rep = _bake(run_cli, path, tmp_path / "r.glb", "--tolerance", "0.5%")["gltf"]
    assert full["keys_after"]["weights"] > 0
    assert rep["keys_after"]["weights"] < full["keys_after"]["weights"], \
        f"weights {full['keys_after']['weights']} -> {rep['keys_after']['weights']}"
    assert rep["max_error"] <= rep["tolerance"]


def _smooth(tmp_path):
    """A swinging arm with a mesh at its tip, keyed LINEAR at 30 fps."""
    b = Builder()
    b.doc["nodes"] = [{"children": [1]}, {"translation": [0, 1, 0], "mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    triangle_mesh(b, [[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0]])
    t = np.arange(0, 4.0001, 1 / 30)
    ang = 0.8 * np.sin(2 * np.pi * t / 2.0)
    q = np.stack([0 * t, 0 * t, np.sin(ang / 2), np.cos(ang / 2)], 1)
    tr = np.stack([0.3 * np.sin(2 * np.pi * t / 3), 0 * t, 0 * t], 1)
    b.animation([(0, "rotation", t.tolist(), q.tolist(), "LINEAR"),
                 (0, "translation", t.tolist(), tr.tolist(), "LINEAR")])
    return b.save(tmp_path / "smooth.gltf")


def test_cubic_fit_is_within_tolerance_and_smaller(run_cli, tmp_path):
    src = _smooth(tmp_path)
    lin = _bake(run_cli, src, tmp_path / "l.glb", "--tolerance", "0.1%",
                "--interpolation", "linear")["gltf"]
    cub = _bake(run_cli, src, tmp_path / "c.glb", "--tolerance", "0.1%",
                "--interpolation", "cubic")["gltf"]
    assert cub["interpolation"].get("CUBICSPLINE", 0) >= 1
    assert cub["max_error"] <= cub["tolerance"]
    d = dense_vertex_error(src, tmp_path / "c.glb")[0]
    assert d <= cub["tolerance"] * 1.001, f"dense error of the cubic fit {d}"
    assert cub["animation_bytes_after"] < 0.8 * lin["animation_bytes_after"], \
        f"cubic {cub['animation_bytes_after']} B vs linear {lin['animation_bytes_after']} B"
    m = load(str(tmp_path / "c.glb"))
    for c in m.clips[0].channels:
        if c.path == "rotation" and c.interpolation == "CUBICSPLINE":
            q = Evaluation.from_clip(m, m.clips[0], np.linspace(0, 4, 97)).pose.rotation
            np.testing.assert_allclose(np.linalg.norm(q[:, c.node], axis=1), 1, atol=1e-6)


@pytest.mark.parametrize("path", [SAMPLES / "Fox.glb", SAMPLES / "CesiumMan.glb",
                                  SAMPLES / "MorphStressTest.gltf"], ids=lambda p: p.name)
def test_cubic_never_costs_bytes(path, run_cli, tmp_path):
    """--interpolation cubic keeps a cubic fit only where it is smaller: never more
    animation bytes than LINEAR, within the same bound (measured densely)."""
    for tol in ("0.1%", "0.5%"):
        lin = _bake(run_cli, path, tmp_path / "l.glb", "--tolerance", tol)["gltf"]
        out = tmp_path / "c.glb"
        cub = _bake(run_cli, path, out, "--tolerance", tol, "--interpolation", "cubic")["gltf"]
        for a, b in zip(lin["animations"], cub["animations"]):
            assert b["animation_bytes_after"] <= a["animation_bytes_after"], \
                f"{path.name} {tol} {a['name']}: cubic {b['animation_bytes_after']} B > " \
                f"linear {a['animation_bytes_after']} B"
        assert max(dense_vertex_error(path, out)) <= cub["tolerance"] * 1.001


def test_cubicspline_source_kept_when_smaller(run_cli, tmp_path):
    path = SAMPLES / "blender-io/01_cs_morph/01_cs_morph.gltf"
    src = load(str(path))
    rep = _bake(run_cli, path, tmp_path / "o.glb", "--tolerance", "5%")["gltf"]
    dst = load(str(tmp_path / "o.glb"))
    n_src = sum(c.times.size for c in src.clips[0].channels)
    assert sum(rep["keys_after"].values()) <= n_src
    assert rep["animation_bytes_after"] <= rep["animation_bytes_before"]
    assert all(c.interpolation in ("CUBICSPLINE", "LINEAR") for c in dst.clips[0].channels)


@pytest.mark.parametrize("path", [SAMPLES / "Fox.glb", SAMPLES / "MorphStressTest.gltf",
                                  SAMPLES / "CesiumMan.glb"], ids=lambda p: p.name)
def test_quantized_output_is_valid_and_smaller(path, run_cli, tmp_path):
    plain = _bake(run_cli, path, tmp_path / "p.glb", "--tolerance", "0.5%")["gltf"]
    out = tmp_path / "q.glb"
    rep = _bake(run_cli, path, out, "--tolerance", "0.5%", "--quantize")["gltf"]
    assert rep["quantized_channels"] > 0
    assert rep["animation_bytes_after"] < plain["animation_bytes_after"]
    assert rep["max_error"] <= rep["tolerance"]
    d = max(dense_vertex_error(path, out))
    assert abs(d - rep["max_error"]) <= 0.01 * d + 1e-9
    script = _validator()
    before, after = _issues(script, path), _issues(script, out)
    new = {k: v for k, v in after.items() if v > before.get(k, 0)}
    assert not new, f"new validator errors {new}"
    doc = load(str(out)).gltf
    ctypes = {doc["accessors"][s["output"]]["componentType"]
              for a in doc["animations"] for s in a["samplers"]}
    assert ctypes & {5121, 5122, 5123}, "normalised integer outputs written"


def test_eight_bit_weights_where_their_rounding_fits(run_cli, tmp_path):
    """MorphStressTest at 0.1%: 8-bit normalised weights (glTF 2.0 3.11), keys chosen
    for the budget left after rounding, within T by a dense measurement, and
    smaller than 16-bit weights; at a tolerance below the 8-bit step, 16 bits."""
    path = SAMPLES / "MorphStressTest.gltf"
    out = tmp_path / "q.glb"
    rep = _bake(run_cli, path, out, "--tolerance", "0.1%", "--quantize")["gltf"]
    kinds = [q for a in rep["animations"] for q in a["quantized"].values()]
    assert kinds == ["uint8"] * 3, kinds
    dense = dense_vertex_error(path, out)
    assert max(dense) <= rep["tolerance"] * 1.001, (dense, rep["tolerance"])
    doc = load(str(out)).gltf
    ctypes = [doc["accessors"][s["output"]]["componentType"]
              for a in doc["animations"] for s in a["samplers"]]
    assert ctypes == [5121] * 3, ctypes
    script = _validator()
    before, after = _issues(script, path), _issues(script, out)
    assert not {k: v for k, v in after.items() if v > before.get(k, 0)}, after
    # 16-bit weights and the same keys would take (4 + 2 x 8) bytes per key
    keys = sum(sum(a["keys_after"].values()) for a in rep["animations"])
    assert rep["animation_bytes_after"] < keys * 20, rep["animation_bytes_after"]
    fine = _bake(run_cli, path, tmp_path / "f.glb", "--tolerance", "0.001%", "--quantize")["gltf"]
    assert {q for a in fine["animations"] for q in a["quantized"].values()} == {"uint16"}


def _revolute(tmp_path):
    """Root moves; child joint only rotates but its translation is keyed (mocap style)."""
    b = Builder()
    b.doc["nodes"] = [{"children": [1]}, {"translation": [0, 1, 0], "mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    triangle_mesh(b, [[0, 0, 0], [0.5, 0, 0], [0, 0.5, 0]])
    t = np.arange(0, 2.0001, 1 / 24)
    ang = 0.5 * np.sin(2 * np.pi * t)
    q = np.stack([0 * t, 0 * t, np.sin(ang / 2), np.cos(ang / 2)], 1)
    tr1 = np.tile([0, 1, 0], (t.size, 1)) + 1e-7 * np.sin(7 * t)[:, None]
    tr0 = np.stack([t, 0 * t, 0 * t], 1)
    b.animation([(0, "translation", t.tolist(), tr0.tolist(), "LINEAR"),
                 (1, "rotation", t.tolist(), q.tolist(), "LINEAR"),
                 (1, "translation", t.tolist(), tr1.tolist(), "LINEAR")])
    return b.save(tmp_path / "rev.gltf")


def test_rotation_only_drops_joint_translations(run_cli, tmp_path):
    src = _revolute(tmp_path)
    rep = _bake(run_cli, src, tmp_path / "o.glb", "--tolerance", "0.1%",
                "--rotation-only")["gltf"]
    m = load(str(tmp_path / "o.glb"))
    paths = {(c.node, c.path) for c in m.clips[0].channels}
    assert (1, "translation") not in paths and (0, "translation") in paths
    assert rep["rotation_only_bytes_saved"] > 0
    assert rep["max_error"] <= rep["tolerance"]


def test_default_output_name(run_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, o, err = run_cli("bake", SAMPLES / "SimpleSkin.gltf", "--tolerance", "0.5%")
    assert code == 0, err
    assert (tmp_path / "SimpleSkin_baked.glb").exists()
    assert "SimpleSkin_baked.glb" in err
    # an existing output is replaced (atomically, by the writer)
    code, o, err = run_cli("bake", SAMPLES / "SimpleSkin.gltf", "--fps", "30")
    assert code == 0, err
    assert load(str(tmp_path / "SimpleSkin_baked.glb")).clips


@pytest.mark.parametrize("args,name", [
    (["--tolerance", "1%"], "--tolerance"), (["--error-metric", "joints"], "--error-metric"),
    (["--interpolation", "cubic"], "--interpolation"), (["--quantize"], "--quantize"),
    (["--rotation-only"], "--rotation-only"), (["--keep-weights"], "--keep-weights"),
    (["--fps", "source"], "--fps")])
def test_gltf_only_options_without_o_are_usage_errors(args, name, run_cli, tmp_path):
    v = tmp_path / "v.npz"
    code, o, err = run_cli("bake", SAMPLES / "SimpleSkin.gltf", "--vertices", v, *args)
    assert_clean_error(code, o, err, name, exit_code=2)
    assert not v.exists()


def test_step_as_linear_needs_a_grid(run_cli, tmp_path):
    code, o, err = run_cli("bake", SAMPLES / "SimpleSkin.gltf", "-o", tmp_path / "o.glb",
                           "--step-as-linear")
    assert_clean_error(code, o, err, "--step-as-linear", exit_code=2)


def test_percent_tolerance_of_a_model_without_nodes(run_cli, tmp_path):
    b = Builder()
    b.doc["animations"] = []
    p = b.save(tmp_path / "empty.gltf")
    code, o, err = run_cli("bake", p, "-o", tmp_path / "o.glb", "--tolerance", "1%", "--json")
    assert code == 0, err
    rep = json.loads(o)
    assert rep["gltf"]["tolerance"] == 0.0
    assert any("acts as 0" in w["message"] for w in rep["warnings"]), rep["warnings"]


def test_grid_floor_is_warned(run_cli, tmp_path):
    """A 7 fps grid over 24 fps keys cannot hold 0.01%: the floor is said."""
    code, o, err = run_cli("bake", SAMPLES / "Fox.glb", "-o", tmp_path / "o.glb", "--fps", "7",
                           "--tolerance", "0.01%", "--json", "-a", "Run")
    assert code == 0, err
    rep = json.loads(o)
    floors = [a["floor"] for a in rep["gltf"]["animations"]]
    assert max(floors) > rep["gltf"]["tolerance"]
    assert any("fps grid alone misses the source" in w["message"] for w in rep["warnings"]), rep["warnings"]
