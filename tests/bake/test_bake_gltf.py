"""bake -o: round trip, reduction under a measured bound, everything else kept."""

import json
import os
import subprocess

import numpy as np
import pygltflib
import pytest
from click.testing import CliRunner

from animbake.anim.sample import pose_clip
from animbake.quaternion import hemisphere_continuous
from animbake.cli import cli
from animbake.evaluate import Evaluation, frame_times
from animbake.io import load
from animbake.oracles.world import local_matrices, world_from_local
from helpers import ROOT, SAMPLE_FILES, SAMPLES, assert_clean_error
from gltfbuild import Builder, triangle_mesh
from animbake.skin.deformer import deform

IDS = lambda p: p.split("samples/")[-1]  # noqa: E731


def _world(model, clip, times):
    pose = pose_clip(model, clip, times)
    return world_from_local(model.rig, local_matrices(model.rig, pose))


def _bake(run_cli, src, out, *args):
    code, o, err = run_cli("bake", src, "-o", out, "--json", *args)
    assert code == 0, err
    return json.loads(o)["gltf"]


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_round_trip_reproduces_source_at_grid(path, run_cli, tmp_path):
    out = tmp_path / "baked.glb"
    rep = _bake(run_cli, path, out, "--fps", "30")
    src, dst = load(path), load(str(out))
    assert [c.name for c in dst.clips] == [c.name for c in src.clips], "order and names kept"
    for cs, cd in zip(src.clips, dst.clips):
        assert cd.end == pytest.approx(cs.end, abs=1e-6), "exact clip end, not cut to frames"
        assert cd.start == pytest.approx(cs.start, abs=1e-6)
        # the grid as the file stores it: glTF key times are float32
        grid = frame_times(cs.start, cs.end, 30).astype(np.float32).astype(np.float64)
        ws, wd = _world(src, cs, grid), _world(dst, cd, grid)
        scale = max(1.0, float(np.abs(ws[..., :3, 3]).max()))
        err = float(np.abs(ws - wd).max())
        assert err <= 1e-6 * scale * 4, f"{cs.name}: world matrices differ by {err}"
        ps, pd = pose_clip(src, cs, grid), pose_clip(dst, cd, grid)
        for n, w in ps.weights.items():
            np.testing.assert_allclose(pd.weights[n], w, atol=1e-6)
    # the report measures the source between grid points too (the grid's floor)
    assert rep["max_error"] >= 0 and rep["fps"] == "30"
    # the source's own keys at tolerance 0 reproduce it: error is float32 round-off
    rep = _bake(run_cli, path, tmp_path / "src.glb")
    assert rep["fps"] == "source"
    assert rep["max_error"] <= 1e-5 * max(1.0, float(np.abs(ws[..., :3, 3]).max())), \
        f"tolerance 0 at the source's keys: error {rep['max_error']}"


def test_cubic_spline_error_between_grid_points_is_bounded(run_cli, tmp_path):
    path = SAMPLES / "blender-io/01_cs_rotate/01_cs_rotate.gltf"
    for fps, bound in ((10, 2e-2), (30, 3e-3), (120, 2.5e-4)):
        out = tmp_path / f"b{fps}.glb"
        _bake(run_cli, path, out, "--fps", str(fps))
        src, dst = load(str(path)), load(str(out))
        t = np.linspace(0, src.clips[0].end, 997)  # mostly between grid points
        ws, wd = _world(src, src.clips[0], t), _world(dst, dst.clips[0], t)
        err = float(np.abs(ws - wd).max())
        assert err < bound, f"{fps} fps: {err} between grid points"


def test_resample_keeps_hemisphere_and_step_keys(tmp_path):
    q = np.array([[0, 0, 0, 1], [0, 0, -0.1, -0.99], [0, 0, 0.2, 0.98]], float)
    h = hemisphere_continuous(q)
    assert (np.einsum("ij,ij->i", h[1:], h[:-1]) >= 0).all()
    # STEP stays at its own times; --step-as-linear puts it on the grid
    b = Builder()
    b.doc["nodes"] = [{}]
    b.animation([(0, "translation", [0, 0.37, 1.0], [[0, 0, 0], [1, 0, 0], [2, 0, 0]], "STEP")])
    src = b.save(tmp_path / "s.gltf")
    for extra, kind, keys in (((), "STEP", 3), (("--step-as-linear", "--keep-grid"), "LINEAR",
                                                11)):
        out = tmp_path / f"{kind}.glb"
        r = CliRunner().invoke(cli, ["bake", str(src), "-o", str(out), "--fps", "10", *extra],
                               catch_exceptions=False)
        assert r.exit_code == 0, r.stderr
        ch = load(str(out)).clips[0].channels[0]
        assert ch.interpolation == kind and ch.times.size == keys, (kind, ch.times)
        if kind == "STEP":
            np.testing.assert_allclose(ch.times, [0, 0.37, 1.0], atol=1e-7)


def _glb_json(path):
    data = open(path, "rb").read()
    n = int.from_bytes(data[12:16], "little")
    return json.loads(data[20:20 + n]), n


def test_linear_samplers_leave_the_default_implicit(tmp_path, run_cli):
    """3.11: LINEAR is the default; written samplers omit it, as exporters do, so a
    bake at --tolerance 0 does not grow the source's JSON."""
    b = Builder()
    b.doc["nodes"] = [{}, {}]
    b.animation([(0, "translation", [0, 0.5, 1.0], [[0, 0, 0], [1, 0, 0], [2, 1, 0]], "LINEAR"),
                 (1, "translation", [0, 0.37, 1.0], [[0, 0, 0], [1, 0, 0], [2, 0, 0]], "STEP")])
    src = b.save(tmp_path / "s.gltf")
    out = tmp_path / "o.glb"
    _bake(run_cli, src, out, "--fps", "10")
    doc, _ = _glb_json(out)
    smps = doc["animations"][0]["samplers"]
    kinds = sorted(s.get("interpolation", "(implicit)") for s in smps)
    assert kinds == ["(implicit)", "STEP"], kinds
    # the independent reader reads the implicit one as LINEAR
    g = pygltflib.GLTF2().load(str(out))
    assert sorted(s.interpolation for s in g.animations[0].samplers) == ["LINEAR", "STEP"]
    fox = tmp_path / "fox.glb"
    _bake(run_cli, SAMPLES / "Fox.glb", fox, "--tolerance", "0")
    (_, n_src), (_, n_out) = _glb_json(SAMPLES / "Fox.glb"), _glb_json(fox)
    assert n_out <= n_src, f"Fox's JSON grew from {n_src} to {n_out} bytes at --tolerance 0"


@pytest.mark.parametrize("sample,tol", [("CesiumMan.glb", "0.5%"), ("Fox.glb", "0.2%"),
                                        ("blender-io/03_skinned_cylinder/03_skinned_cylinder.gltf",
                                         "1%"),
                                        ("MorphStressTest.gltf", "0.5%"),
                                        ("blender-io/01_cs_translate/01_cs_translate.gltf", "1%")])
def test_tolerance_drops_keys_with_error_under_bound(sample, tol, run_cli, tmp_path):
    out = tmp_path / "r.glb"
    full = _bake(run_cli, SAMPLES / sample, tmp_path / "full.glb")
    rep = _bake(run_cli, SAMPLES / sample, out, "--tolerance", tol)
    T = rep["tolerance"]
    assert T > 0
    # fewer bytes (a CUBICSPLINE source may trade its 3 keys for more, smaller LINEAR ones)
    assert rep["animation_bytes_after"] < full["animation_bytes_after"], "bytes dropped"
    assert rep["max_error"] <= T + 1e-9 and rep["p99_error"] <= rep["max_error"]
    # check independently: joint origins and skinned vertices of both files at the grid
    src, dst = load(str(SAMPLES / sample)), load(str(out))
    for cs, cd in zip(src.clips, dst.clips):
        grid = frame_times(cs.start, cs.end, 30)
        ws, wd = _world(src, cs, grid), _world(dst, cd, grid)
        e = np.linalg.norm(ws[..., :3, 3] - wd[..., :3, 3], axis=-1).max()
        assert e <= T * 1.0001, f"{cs.name}: joint error {e} > {T}"
    rep_v = _bake(run_cli, SAMPLES / sample, tmp_path / "v.glb", "--tolerance", tol,
                  "--error-metric", "vertices")
    dst = load(str(tmp_path / "v.glb"))
    for cs, cd in zip(src.clips, dst.clips):
        grid = frame_times(cs.start, cs.end, 30)
        a = Evaluation.create(src, str(cs.index), grid)
        b = Evaluation.create(dst, str(cd.index), grid)
        for ia, ib in zip(a.instances, b.instances):
            for da, db in zip(deform(a, ia, False), deform(b, ib, False)):
                e = np.linalg.norm(da.positions - db.positions, axis=-1).max()
                assert e <= rep_v["tolerance"] * 1.001 + 1e-6, f"vertex error {e}"


def _strip(doc):
    d = json.loads(json.dumps(doc))
    for k in ("animations", "accessors", "bufferViews", "buffers"):
        d.pop(k, None)
    for m in d.get("meshes", []):
        for p in m.get("primitives", []):
            p.pop("attributes", None)
            p.pop("indices", None)
            p.pop("targets", None)
    for s in d.get("skins", []):
        s.pop("inverseBindMatrices", None)
    for im in d.get("images", []):
        im.pop("bufferView", None)
        im.pop("uri", None)
    return d


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
@pytest.mark.parametrize("ext", [".glb", ".gltf"])
def test_everything_else_is_preserved(path, ext, run_cli, tmp_path):
    out = tmp_path / "sub" / f"baked{ext}"
    _bake(run_cli, path, out, "--tolerance", "0.5%", "--keep-weights")
    src, dst = load(path), load(str(out))
    assert _strip(dst.gltf) == _strip(src.gltf), "non-animation JSON unchanged"
    for ms, md in zip(src.meshes, dst.meshes):
        for ps, pd in zip(ms.primitives, md.primitives):
            for f in ("positions", "normals", "tangents", "colors", "joints", "weights",
                      "indices"):
                a, b = getattr(ps, f), getattr(pd, f)
                assert (a is None) == (b is None), f
                if a is not None:
                    np.testing.assert_array_equal(a, b, err_msg=f)
            for a, b in zip(ps.texcoords, pd.texcoords):
                np.testing.assert_array_equal(a, b)
            if ps.targets.positions is not None:
                np.testing.assert_array_equal(ps.targets.positions, pd.targets.positions)
    for ss, sd in zip(src.skins, dst.skins):
        np.testing.assert_array_equal(ss.joints, sd.joints)
        np.testing.assert_array_equal(ss.inverse_bind, sd.inverse_bind)
    from animbake.io.materials import decode_image
    for i in range(len(src.gltf.get("images", []))):
        np.testing.assert_array_equal(decode_image(src, i), decode_image(dst, i))
    # no orphans: every accessor and bufferView is referenced
    from animbake.io.writer import _accessor_refs, _view_refs
    d = dst.gltf
    assert {c[k] for c, k in _accessor_refs(d)} == set(range(len(d.get("accessors", []))))
    assert {c[k] for c, k in _view_refs(d)} == set(range(len(d.get("bufferViews", []))))
    if ext == ".gltf":
        assert (tmp_path / "sub" / "baked.bin").exists()


def test_weights_renormalised_on_write_by_default(run_cli, tmp_path):
    rep = _bake(run_cli, SAMPLES / "CesiumMan.glb", tmp_path / "a.glb")
    assert rep["weights_renormalized"] == 210
    w = load(str(tmp_path / "a.glb")).meshes[0].primitives[0].weights
    np.testing.assert_allclose(w.sum(1), 1.0, atol=2e-7 * 4)
    rep = _bake(run_cli, SAMPLES / "CesiumMan.glb", tmp_path / "b.glb", "--keep-weights")
    assert rep["weights_renormalized"] == 0
    np.testing.assert_array_equal(load(str(tmp_path / "b.glb")).meshes[0].primitives[0].weights,
                                  load(str(SAMPLES / "CesiumMan.glb")).meshes[0].primitives[0]
                                  .weights)


def test_normalized_ubyte_weights_sum_exactly(tmp_path, run_cli):
    b = Builder()
    w = np.array([[100, 100, 0, 0], [0, 0, 0, 0], [255, 0, 0, 0]], np.uint8)
    b.doc["meshes"] = [{"primitives": [{"attributes": {
        "POSITION": b.accessor(np.eye(3, dtype=np.float32), minmax=True),
        "JOINTS_0": b.accessor(np.zeros((3, 4), np.uint8)),
        "WEIGHTS_0": b.accessor(w, normalized=True)}}]}]
    b.doc["nodes"] = [{}, {"mesh": 0, "skin": 0}]
    b.doc["skins"] = [{"joints": [0]}]
    b.doc["scenes"] = [{"nodes": [0, 1]}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [1, 0, 0]], "LINEAR")])
    rep = _bake(run_cli, b.save(tmp_path / "u.gltf"), tmp_path / "o.glb")
    assert rep["weights_renormalized"] == 2
    m = load(str(tmp_path / "o.glb"))
    acc = m.gltf["accessors"][m.gltf["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"]]
    assert acc["componentType"] == 5121 and acc["normalized"]
    from animbake.io.accessors import AccessorReader
    raw = AccessorReader(m.gltf, m.buffers).raw(
        m.gltf["meshes"][0]["primitives"][0]["attributes"]["WEIGHTS_0"], "t")
    assert raw.astype(int).sum(1).tolist() == [255, 255, 255]


def test_constant_tracks_and_rest_tracks(tmp_path, run_cli):
    #   0 root: translation constant (1,2,3) (not rest) ; rotation constant = rest
    #   └── 1 child: scale animated
    b = Builder()
    b.doc["nodes"] = [{"children": [1]}, {}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(0, "translation", [0, 1, 2], [[1, 2, 3]] * 3, "LINEAR"),
                 (0, "rotation", [0, 2], [[0, 0, 0, 1]] * 2, "LINEAR"),
                 (1, "scale", [0, 1, 2], [[1, 1, 1], [2, 2, 2], [1, 1, 1]], "LINEAR")])
    _bake(run_cli, b.save(tmp_path / "c.gltf"), tmp_path / "o.glb")
    m = load(str(tmp_path / "o.glb"))
    ch = {(c.node, c.path): c for c in m.clips[0].channels}
    assert (0, "rotation") not in ch, "a constant track equal to the rest pose is dropped"
    assert ch[(0, "translation")].times.size == 1, "a constant track keeps one key"
    assert m.clips[0].end == 2.0


def test_pointer_channels_are_carried_over(tmp_path, run_cli):
    b = Builder()
    mesh = triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b.doc["nodes"] = [{"mesh": mesh}]
    b.doc["materials"] = [{}]
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [1, 0, 0]], "LINEAR")])
    an = b.doc["animations"][0]
    out = b.accessor(np.array([[1, 0, 0, 1], [0, 1, 0, 1]], np.float32))
    an["samplers"].append({"input": an["samplers"][0]["input"], "output": out})
    an["channels"].append({"sampler": 1, "target": {"path": "pointer", "extensions": {
        "KHR_animation_pointer": {"pointer": "/materials/0/pbrMetallicRoughness/baseColorFactor"}}}})
    b.doc["extensionsUsed"] = ["KHR_animation_pointer"]
    _bake(run_cli, b.save(tmp_path / "p.gltf"), tmp_path / "o.gltf")
    d = json.loads((tmp_path / "o.gltf").read_text())
    chans = d["animations"][0]["channels"]
    ptr = [c for c in chans if c["target"]["path"] == "pointer"]
    assert len(ptr) == 1
    s = d["animations"][0]["samplers"][ptr[0]["sampler"]]
    m = load(str(tmp_path / "o.gltf"))
    from animbake.io.accessors import AccessorReader
    np.testing.assert_array_equal(AccessorReader(m.gltf, m.buffers).raw(s["output"], "t"),
                                  [[1, 0, 0, 1], [0, 1, 0, 1]])


def test_external_image_survives_a_move(tmp_path, run_cli):
    from PIL import Image
    b = Builder()
    triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    p = b.doc["meshes"][0]["primitives"][0]
    p["attributes"]["TEXCOORD_0"] = b.accessor(np.zeros((3, 2), np.float32))
    p["material"] = 0
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    b.doc["textures"] = [{"source": 0}]
    b.doc["images"] = [{"uri": "tex%201.png"}]
    b.doc["nodes"] = [{"mesh": 0}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [1, 0, 0]], "LINEAR")])
    (tmp_path / "src").mkdir()
    Image.new("RGBA", (4, 4), (10, 20, 30, 255)).save(tmp_path / "src" / "tex 1.png")
    src = b.save(tmp_path / "src" / "m.gltf")
    from animbake.io.materials import decode_image
    for out in (tmp_path / "elsewhere" / "o.gltf", tmp_path / "elsewhere" / "o.glb"):
        _bake(run_cli, src, out)
        px = decode_image(load(str(out)), 0)
        assert tuple(px[0, 0]) == (10, 20, 30, 255)


def _validator():
    script = ROOT / "tools" / "validator" / "validate.mjs"
    mod = ROOT / "tools" / "validator" / "node_modules" / "gltf-validator"
    if not mod.exists():
        pytest.skip("glTF-Validator not installed (needs Node.js; `make test` installs the "
                    "pinned npm package when node is present)")
    return script


def _issues(script, path):
    r = subprocess.run(["node", str(script), str(path)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stderr
    rep = json.loads(r.stdout)
    errs = {}
    for m in rep["issues"]["messages"]:
        if m["severity"] == 0:
            errs[m["code"]] = errs.get(m["code"], 0) + 1
    return errs


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_output_passes_the_khronos_validator(path, run_cli, tmp_path):
    script = _validator()
    before = _issues(script, path)
    for ext, args in ((".glb", ["--tolerance", "0.5%"]), (".gltf", [])):
        out = tmp_path / f"o{ext}"
        _bake(run_cli, path, out, *args)
        after = _issues(script, out)
        new = {k: v for k, v in after.items() if v > before.get(k, 0)}
        assert not new, f"{os.path.basename(path)} -> {ext}: new validator errors {new}"


@pytest.mark.parametrize("args,contains,exit_code", [
    (["--fps", "0"], "--fps", 2),
    (["--fps", "-1"], "--fps", 2),
    (["--tolerance", "-1"], "--tolerance", 2),
    (["--tolerance", "abc"], "--tolerance", 2),
    (["--tolerance", "-2%"], "--tolerance", 2),
    (["-a", "Dance"], "no animation", 1),
    (["--start", "1"], "--start", 2),
])
def test_bad_options_write_nothing(args, contains, exit_code, run_cli, tmp_path):
    out = tmp_path / "o.glb"
    code, o, err = run_cli("bake", SAMPLES / "Fox.glb", "-o", out, *args)
    assert_clean_error(code, o, err, contains, exit_code)
    assert list(tmp_path.iterdir()) == []


def test_bad_output_names(run_cli, tmp_path):
    for args, c in ((["-o", tmp_path / "x.fbx"], ".glb or .gltf"),
                    (["--poses", tmp_path / "p.txt"], ".npz"),
                    (["--vat", tmp_path / "v.exr"], "16-bit"),
                    (["-o", tmp_path / "a.glb", "--poses", tmp_path / "a.glb"], ".npz"),
                    (["--vertices", tmp_path / "a.npz", "--poses", tmp_path / "a.npz"],
                     "same file")):
        code, o, err = run_cli("bake", SAMPLES / "Fox.glb", *args)
        assert_clean_error(code, o, err, c, exit_code=2)  # a wrong output name is a usage error
    assert list(tmp_path.iterdir()) == []


def test_failure_mid_write_leaves_nothing(run_cli, tmp_path, monkeypatch):
    import animbake.io.writer as W
    real = W.json.dumps
    calls = {"n": 0}

    def boom(*a, **k):
        calls["n"] += 1
        if calls["n"] == 2:  # the .gltf document, after the .bin is written
            raise OSError(28, "No space left on device")
        return real(*a, **k)
    monkeypatch.setattr(W.json, "dumps", boom)
    out = tmp_path / "o.gltf"
    code, o, err = run_cli("bake", SAMPLES / "Fox.glb", "-o", out)
    assert code == 1 and "error:" in err
    assert list(tmp_path.iterdir()) == [], "neither the .gltf nor the .bin is left"


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
@pytest.mark.parametrize("fps", [24, 30, 60])
def test_grid_is_strictly_increasing_in_float32(path, fps):
    """A float32 end time a hair past a frame (MorphStressTest 'Pulse': 6.3333335 s
    at 30 fps) must not add a frame that collapses onto the previous one."""
    from animbake.baking.resample import clip_grid
    for clip in load(path).clips:
        g = clip_grid(clip, fps)
        assert (np.diff(g.astype(np.float32)) > 0).all(), clip.name
        assert g[0] == clip.start and g[-1] == np.float32(clip.end)


def test_frame_times_float32_end():
    assert frame_times(0, float(np.float32(6.3333333)), 30).size == 191
    assert frame_times(0, 1.0, 30).size == 31


def test_never_overwrites_the_sources_bin(tmp_path, run_cli):
    import shutil
    src = SAMPLES / "blender-io/01_cs_rotate"
    for f in src.iterdir():
        shutil.copy(f, tmp_path / f.name)
    before = (tmp_path / "01_cs_rotate.bin").read_bytes()
    # -o 01_cs_rotate.glb is fine; -o <stem>.gltf whose .bin is the source's own is not
    code, o, err = run_cli("bake", tmp_path / "01_cs_rotate.gltf", "-o",
                           tmp_path / "sub" / ".." / "01_cs_rotate.gltf")
    assert_clean_error(code, o, err, "overwrite")
    import json as _j
    d = _j.loads((tmp_path / "01_cs_rotate.gltf").read_text())
    d["buffers"][0]["uri"] = "shared.bin"
    (tmp_path / "shared.bin").write_bytes(before)
    (tmp_path / "a.gltf").write_text(_j.dumps(d))
    code, o, err = run_cli("bake", tmp_path / "a.gltf", "-o", tmp_path / "shared.gltf")
    assert_clean_error(code, o, err, "overwrite")
    assert (tmp_path / "shared.bin").read_bytes() == before
    assert not (tmp_path / "shared.gltf").exists()


@pytest.mark.parametrize("ext", [".glb", ".gltf"])
def test_a_third_party_reader_reads_the_output(ext, run_cli, tmp_path):
    """pygltflib, an independent implementation, parses what bake -o writes."""
    import pygltflib
    out = tmp_path / f"fox{ext}"
    _bake(run_cli, SAMPLES / "Fox.glb", out, "--tolerance", "0.2%")
    g = pygltflib.GLTF2().load(str(out))
    mine = load(str(out))
    assert [a.name for a in g.animations] == ["Survey", "Walk", "Run"]
    assert len(g.accessors) == len(mine.gltf["accessors"])
    assert len(g.nodes) == 26 and len(g.meshes) == 1 and len(g.skins) == 1
    # decode one animation input through pygltflib's own buffer handling
    acc = g.accessors[g.animations[1].samplers[0].input]
    view = g.bufferViews[acc.bufferView]
    blob = g.binary_blob() if ext == ".glb" else (tmp_path / "fox.bin").read_bytes()
    t = np.frombuffer(blob, np.float32, acc.count, view.byteOffset + (acc.byteOffset or 0))
    np.testing.assert_array_equal(t, mine.clips[1].channels[0].times.astype(np.float32))
    assert acc.max[0] == pytest.approx(mine.clips[1].end)


def test_report_gives_keys_error_bytes_and_time(run_cli, tmp_path):
    out = tmp_path / "r.glb"
    rep = _bake(run_cli, SAMPLES / "Fox.glb", out, "--tolerance", "0.2%")
    assert set(rep["keys_before"]) == set(rep["keys_after"]) == {
        "translation", "rotation", "scale", "weights"}
    assert rep["keys_before"]["rotation"] == 2520 > rep["keys_after"]["rotation"]
    assert rep["bytes_before"] == (SAMPLES / "Fox.glb").stat().st_size
    assert rep["bytes_after"] == out.stat().st_size
    assert rep["seconds"] > 0 and 0 <= rep["p99_error"] <= rep["max_error"] <= rep["tolerance"]
    assert [a["name"] for a in rep["animations"]] == ["Survey", "Walk", "Run"]
    code, o, err = run_cli("bake", SAMPLES / "Fox.glb", "-o", tmp_path / "t.glb")
    assert code == 0 and "keys before" in err and "bytes:" in err and "error against the source (measured)" in err
