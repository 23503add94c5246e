"""Streaming vertex cache: formats, chunking, bounded memory, disk and memory checks,
the device choice."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from animbake.baking import vertex_cache as vc
from animbake.baking.vertex_cache import VertexCacheOptions, bake_vertex_cache, write_vertex_cache
from animbake.io import load
from gltfbuild import synthetic_rig
from helpers import ROOT, SAMPLE_FILES, assert_clean_error

IDS = lambda p: p.split("samples/")[-1]  # noqa: E731


@pytest.mark.parametrize("path", SAMPLE_FILES, ids=IDS)
def test_streamed_npz_and_npy_equal_the_in_memory_cache(path, tmp_path):
    m = load(path)
    opts = VertexCacheOptions(fps=24, animation="all" if m.clips else "0", device="cpu")
    want = bake_vertex_cache(m, opts) if m.clips else None
    if want is None:
        pytest.skip("no animation")
    # a chunk of ~3 frames: many chunks, primitives interleaved in the zip
    frame = sum(a.shape[1] * 12 for k, a in want.items() if k != "times")
    opts.chunk_bytes = 3 * frame
    r = write_vertex_cache(m, opts, str(tmp_path / "v.npz"))
    assert r.chunk_frames == 3 or r.frames < 3
    z = np.load(tmp_path / "v.npz")
    assert sorted(z.files) == sorted(want), "same arrays"
    for k, a in want.items():
        assert z[k].dtype == a.dtype and np.array_equal(z[k], a), f"{k} differs"
    write_vertex_cache(m, opts, str(tmp_path / "d") + "/")
    for k, a in want.items():
        assert np.array_equal(np.load(tmp_path / "d" / f"{k}.npy"), a), f"{k}.npy differs"
    assert not [f for f in os.listdir(tmp_path) if ".part" in f], "no temporary left"


def test_zip_is_valid_for_an_independent_reader(tmp_path):
    import zipfile
    m = load(str(ROOT / "samples" / "CesiumMan.glb"))
    write_vertex_cache(m, VertexCacheOptions(fps=30, chunk_bytes=1 << 16), str(tmp_path / "c.npz"))
    with zipfile.ZipFile(tmp_path / "c.npz") as z:
        assert z.testzip() is None, "every CRC matches"
        assert sorted(z.namelist()) == ["node1_prim0.npy", "times.npy"]


def _peak_rss_kb(args):
    """Peak RSS of the CLI in a fresh process: VmHWM, the high-water mark of the
    process's own memory map (ru_maxrss would include the forking parent's)."""
    code = ("import sys; from animbake.cli import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
            "print(next(ln.split()[1] for ln in open('/proc/self/status') "
            "if ln.startswith('VmHWM:')))")
    r = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return int(r.stdout.strip().splitlines()[-1])


def test_peak_memory_is_independent_of_the_frame_count(tmp_path):
    """10x the frames stays within 1.2x the peak RSS (the CLI in a subprocess)."""
    rig = synthetic_rig(str(tmp_path / "r.glb"), vertices=20000, joints=40, keys=20,
                        duration=10.0)
    frame_mb = 20000 * 12 / 2 ** 20
    # both runs past two 32 MiB chunks (143 frames each), so both double buffers
    # are in use: what is left to grow with the frame count is the leak we test for
    short = _peak_rss_kb(["bake", rig, "--vertices", tmp_path / "a.npz", "--fps", 30,
                          "--device", "cpu", "-q"])   # 301 frames = 69 MiB of output
    long = _peak_rss_kb(["bake", rig, "--vertices", tmp_path / "b.npz", "--fps", 300,
                         "--device", "cpu", "-q"])    # 3001 frames = 687 MiB of output
    assert os.path.getsize(tmp_path / "b.npz") > 3000 * frame_mb * 2 ** 20
    print(f"peak RSS: {short} KiB at 301 frames, {long} KiB at 3001 frames")
    assert long <= 1.2 * short, f"peak RSS {long} KiB at 10x the frames vs {short} KiB"


def test_full_disk_is_refused_before_any_work(tmp_path, run_cli, monkeypatch):
    """A 2000-vertex clip at --fps 1000 asks for GiBs: say so at once."""
    rig = synthetic_rig(str(tmp_path / "r.glb"), vertices=2000, joints=4, keys=2,
                        duration=999.0)
    import shutil
    from collections import namedtuple
    du = namedtuple("du", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: du(1 << 40, 0, 5 << 30))
    code, out, err = run_cli("bake", rig, "--vertices", tmp_path / "v.npz", "--fps", 1000)
    # 999,001 frames x 2000 vertices x 12 bytes
    assert_clean_error(code, out, err, "the cache needs 22.3 GiB (999001 frames x 2000 vertices)")
    assert "5.0 GiB free" in err, err
    assert sorted(os.listdir(tmp_path)) == ["r.glb"], "nothing written"


def test_a_frame_larger_than_memory_is_said_clearly(tmp_path, run_cli, monkeypatch):
    rig = synthetic_rig(str(tmp_path / "r.glb"), vertices=2000, joints=4, keys=2)
    monkeypatch.setattr(vc, "available_memory", lambda: 10_000)
    code, out, err = run_cli("bake", rig, "--vertices", tmp_path / "v.npz")
    assert_clean_error(code, out, err, "one frame needs 46.9 KiB of memory and 9.8 KiB")


def test_device_auto_is_cpu_on_llvmpipe_and_reported(run_cli, gl):
    from animbake.gl.context import choose_device, is_software
    renderer = gl.info["GL_RENDERER"]
    if "llvmpipe" not in renderer:
        pytest.skip(f"not llvmpipe: {renderer}")
    assert is_software(renderer) and not is_software("NVIDIA H100 PCIe/PCIe/SSE2")
    dev, why = choose_device("auto", probe=True)
    assert dev == "cpu" and "llvmpipe" in why and "software renderer" in why, why
    path = str(ROOT / "samples" / "CesiumMan.glb")
    code, out, err = run_cli("info", path, "--json")
    assert code == 0, err
    d = json.loads(out)["device"]
    assert d == {"vertex_cache": "cpu", "reason": why}, d
    import tempfile
    with tempfile.TemporaryDirectory() as td:
        code, out, err = run_cli("bake", path, "--vertices", os.path.join(td, "v.npz"), "--json")
        assert code == 0, err
        rep = json.loads(out)["vertices"]
        assert rep["device"] == "cpu" and rep["device_reason"].startswith("auto:"), rep
        code, out, err = run_cli("bake", path, "--vertices", os.path.join(td, "g.npz"), "--json",
                                 "--device", "gpu")
        rep = json.loads(out)["vertices"]
        assert rep["device"] == "gpu" and llvm_named(rep["device_reason"]), rep
        a, b = np.load(os.path.join(td, "v.npz")), np.load(os.path.join(td, "g.npz"))
        np.testing.assert_allclose(a["node1_prim0"], b["node1_prim0"], atol=2e-5)


def llvm_named(reason):
    return "llvmpipe" in reason


def test_device_auto_skips_the_context_without_a_gpu_device(monkeypatch):
    from animbake.gl import context
    monkeypatch.setattr(context, "_CTX", None)
    monkeypatch.setattr(context, "gpu_device_nodes", lambda: [])
    monkeypatch.setattr(context, "get_context", lambda: pytest.fail("made a context"))
    dev, why = context.choose_device("auto")
    assert dev == "cpu" and "no GPU device" in why


def test_bad_vertices_path_is_a_usage_error(run_cli, tmp_path):
    code, out, err = run_cli("bake", str(ROOT / "samples" / "CesiumMan.glb"), "--vertices",
                             tmp_path / "v.txt")
    assert_clean_error(code, out, err, "--vertices", exit_code=2)


def test_empty_primitive_streams_an_empty_array(tmp_path):
    from gltfbuild import Builder, triangle_mesh
    b = Builder()
    m0 = triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b.doc["meshes"][m0]["primitives"].append(
        {"attributes": {"NORMAL": b.accessor(np.zeros((2, 3), np.float32))}})  # no POSITION
    b.doc["nodes"] = [{"mesh": m0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    m = load(b.save(str(tmp_path / "e.gltf")))
    assert m.meshes[0].primitives[1].vertex_count == 0, "the reader keeps it, empty"
    for out in ("e.npz", "ed/"):
        write_vertex_cache(m, VertexCacheOptions(fps=4), f"{tmp_path}/{out}")
    z = np.load(tmp_path / "e.npz")
    assert z["node0_prim1"].shape == (1, 0, 3) and z["node0_prim0"].shape == (1, 3, 3)
    assert np.load(tmp_path / "ed" / "node0_prim1.npy").shape == (1, 0, 3)


def test_bake_larger_than_a_memory_cap_streams_through(tmp_path):
    """Under a memory cap a bake bigger than the cap used to fail with
    `error: out of memory`; streamed, 720 MB of output passes under a 400 MB cap."""
    import resource
    rig = synthetic_rig(str(tmp_path / "r.glb"), vertices=20000, joints=40, keys=20,
                        duration=10.0)
    cap = 400 << 20

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    out = tmp_path / "v.npz"
    r = subprocess.run([sys.executable, "-m", "animbake", "bake", rig, "--vertices", str(out),
                        "--fps", "300", "--device", "cpu", "-q"], preexec_fn=limit,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    size = os.path.getsize(out)
    assert size > 3001 * 20000 * 12 > cap, f"{size} bytes written under a {cap}-byte cap"
    import zipfile
    with zipfile.ZipFile(out) as z, z.open("node40_prim0.npy") as f:
        np.lib.format.read_magic(f)
        shape, _, dtype = np.lib.format.read_array_header_1_0(f)
        assert (shape, dtype) == ((3001, 20000, 3), np.float32)
        f.seek(1234 * 20000 * 12, 1)  # a frame in the middle reads back finite
        frame = np.frombuffer(f.read(20000 * 12), np.float32)
        assert np.isfinite(frame).all() and np.abs(frame).max() > 0
