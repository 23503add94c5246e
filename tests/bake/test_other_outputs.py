"""--poses, --vat and the curves plot: written, read back, checked."""

import json

import numpy as np
import pytest
from PIL import Image

from animbake.evaluate import Evaluation
from animbake.io import load
from helpers import SAMPLES, assert_clean_error

FOX = SAMPLES / "Fox.glb"


def test_poses(run_cli, tmp_path):
    out = tmp_path / "p.npz"
    code, _, err = run_cli("bake", FOX, "-a", "Walk", "--fps", "10", "--poses", out)
    assert code == 0, err
    z = np.load(out)
    t = z["times"]
    m = load(str(FOX))
    ev = Evaluation.create(m, "Walk", t)
    a = z["nodes"]
    np.testing.assert_array_equal(a, np.flatnonzero(ev.pose.animated))
    assert a.size > 0
    np.testing.assert_allclose(z["rotation"], ev.pose.rotation[:, a], atol=1e-6)
    np.testing.assert_allclose(z["translation"], ev.pose.translation[:, a], rtol=1e-6,
                               atol=1e-4)
    assert z["skin0_world"].shape == (t.size, 24, 4, 4)
    np.testing.assert_allclose(z["skin0_world"], ev.world[:, m.skins[0].joints], rtol=1e-5,
                               atol=1e-3)
    assert list(z["skin0_joint_names"][:2]) == [m.rig.names[j] for j in m.skins[0].joints[:2]]
    # world * inverse bind reproduces the skinning matrices
    sk = z["skin0_world"].astype(np.float64) @ z["skin0_inverse_bind"]
    np.testing.assert_allclose(sk, ev.skin_matrices(0), atol=1e-3)


def test_vat_decodes_to_the_vertex_cache(run_cli, tmp_path):
    vat, cache = tmp_path / "crowd.png", tmp_path / "v.npz"
    code, _, err = run_cli("bake", FOX, "-a", "Run", "--fps", "12", "--vat", vat,
                           "--vertices", cache, "--device", "cpu")
    assert code == 0, err
    meta = json.loads((tmp_path / "crowd.json").read_text())
    im = Image.open(vat)
    assert im.size == (meta["vertices"], meta["frames"]) == (1728, 15)
    # 16-bit RGB PNG, read back independently of our writer
    import zlib
    raw = vat.read_bytes()
    assert raw[24] == 16 and raw[25] == 2, "bit depth 16, colour type RGB"
    idat = b"".join(raw[i + 8:i + 8 + int.from_bytes(raw[i:i + 4], "big")]
                    for i in _chunks(raw, b"IDAT"))
    rows = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(15, 1 + 1728 * 6)
    assert (rows[:, 0] == 0).all()
    texels = rows[:, 1:].copy().view(">u2").reshape(15, 1728, 3).astype(np.float64)
    lo, hi = np.array(meta["bounds_min"]), np.array(meta["bounds_max"])
    decoded = lo + texels / 65535 * (hi - lo)
    ref = np.load(cache)["node1_prim0"]
    assert np.abs(decoded - ref).max() <= (hi - lo).max() / 65535, "within one 16-bit step"
    assert meta["primitives"] == [{"name": "node1_prim0", "first": 0, "count": 1728}]
    assert meta["times"] == pytest.approx(np.load(cache)["times"].tolist())


def _chunks(raw, tag):
    i = 8
    while i < len(raw):
        n = int.from_bytes(raw[i:i + 4], "big")
        if raw[i + 4:i + 8] == tag:
            yield i  # the chunk's length field
        i += 12 + n


def test_vat_normals(run_cli, tmp_path):
    vat = tmp_path / "c.png"
    code, _, err = run_cli("bake", SAMPLES / "CesiumMan.glb", "-a", "all", "--fps", "5",
                           "--vat", vat)
    assert code == 0, err
    meta = json.loads((tmp_path / "c.json").read_text())
    assert meta["normals"] == "c_normals.png"
    assert Image.open(tmp_path / "c_normals.png").size == (3273, meta["frames"])


def test_curves_plot(run_cli, tmp_path):
    baked = tmp_path / "b.glb"
    assert run_cli("bake", FOX, "-o", baked, "--tolerance", "0.5%", "-q")[0] == 0
    out = tmp_path / "c.png"
    code, _, err = run_cli("curves", FOX, "-a", "Walk", "--node", "b_Hip_01", "--baked", baked,
                           "-o", out)
    assert code == 0, err and "2 channel" in err
    im = Image.open(out)
    assert im.size[0] == 560 and im.size[1] == 2 * 170
    px = np.asarray(im.convert("RGB")).reshape(-1, 3)
    assert (px == [230, 80, 70]).all(1).sum() > 100, "x curve drawn in red"


@pytest.mark.parametrize("args,contains", [
    (["--node", "nope"], "no node"),
    (["-a", "Dance"], "no animation"),
    (["--baked", "missing.glb"], "no such file"),
])
def test_curves_errors(args, contains, run_cli, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, o, err = run_cli("curves", FOX, "-o", "c.png", *args)
    assert_clean_error(code, o, err, contains)
    assert list(tmp_path.iterdir()) == []


def test_failed_vat_leaves_no_file_of_the_set(run_cli, tmp_path):
    """OUT.json being a folder fails before OUT.png or OUT_normals.png appear."""
    vat = tmp_path / "c.png"
    (tmp_path / "c.json").mkdir()
    code, out, err = run_cli("bake", FOX, "-a", "Run", "--fps", "4", "--vat", vat)
    assert code == 1 and err.startswith("error: ") and "c.json" in err, (code, err)
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ["c.json"], f"files left behind: {left}"


def test_atomic_paths_rolls_back_on_failure(tmp_path):
    import pytest

    from animbake.fsutil import atomic_paths
    a, b = str(tmp_path / "a.txt"), str(tmp_path / "b.txt")
    with pytest.raises(RuntimeError):
        with atomic_paths([a, b]) as (ta, tb):
            open(ta, "w").write("a")
            raise RuntimeError("mid-write")
    assert list(tmp_path.iterdir()) == [], list(tmp_path.iterdir())
    with atomic_paths([a, b]) as (ta, tb):
        open(ta, "w").write("a")
        open(tb, "w").write("b")
    assert open(a).read() == "a" and open(b).read() == "b"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]
