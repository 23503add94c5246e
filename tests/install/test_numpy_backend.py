"""Every command on the numpy backend (ANIMBAKE_BACKEND=numpy: what an
install without a C compiler runs), in a real process, with the same results
as the compiled kernels."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from animbake.io import load
from helpers import SAMPLES, cli_env

FOX = str(SAMPLES / "Fox.glb")
MAN = str(SAMPLES / "CesiumMan.glb")

#: name -> argv (after ``animbake``) writing into the folder given
COMMANDS = {
    "info": lambda o: ["info", "--json", FOX],
    "bake-o": lambda o: ["bake", FOX, "-a", "Walk", "--fps", "10", "-o", o / "b.glb"],
    "bake-vertices": lambda o: ["bake", MAN, "-a", "all", "--fps", "10", "--vertices",
                                o / "v.npz", "--device", "cpu"],
    "render": lambda o: ["render", FOX, "--time", "0.5", "--size", "64x48", "--samples", "0",
                         "-o", o / "r.png"],
    "curves": lambda o: ["curves", FOX, "-a", "Walk", "-o", o / "c.png"],
    "retarget": lambda o: ["retarget", FOX, FOX, "-o", o / "rt.glb", "--replace"],
    "attach": lambda o: ["attach", FOX, FOX, "-o", o / "at.glb"],
}


def _run(argv, backend):
    r = subprocess.run([sys.executable, "-m", "animbake", *map(str, argv)], capture_output=True,
                       text=True, env=cli_env(ANIMBAKE_BACKEND=backend), timeout=300)
    assert r.returncode == 0, f"{backend}: exit {r.returncode}: {r.stderr}"
    assert "Traceback" not in r.stderr and "error:" not in r.stderr, r.stderr
    return r.stdout


def _clips(path):
    m = load(str(path))
    return [[(c.node, c.path, c.interpolation, c.times, c.values) for c in k.channels]
            for k in m.clips]


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_command_runs_on_numpy_with_the_compiled_results(name, tmp_path):
    out = {}
    for be in ("compiled", "numpy"):
        d = tmp_path / be
        d.mkdir()
        out[be] = (_run(COMMANDS[name](d), be), d)
    (so_c, dc), (so_n, dn) = out["compiled"], out["numpy"]
    if name == "info":
        a, b = json.loads(so_c), json.loads(so_n)
        assert a.pop("backend")["kernels"] == "compiled" and b.pop("backend")["kernels"] == "numpy"
        assert a == b
    elif name in ("bake-o", "retarget", "attach"):
        f = {"bake-o": "b.glb", "retarget": "rt.glb", "attach": "at.glb"}[name]
        ca, cb = _clips(dc / f), _clips(dn / f)
        assert len(ca) == len(cb), name
        for k, (x, y) in enumerate(zip(ca, cb)):
            assert [c[:3] for c in x] == [c[:3] for c in y], f"{name} clip {k}: channels"
            for c, d in zip(x, y):
                assert c[3].shape == d[3].shape, f"{name} clip {k} {c[:2]}: key counts"
                np.testing.assert_allclose(d[3], c[3], rtol=0, atol=1e-6)
                np.testing.assert_allclose(d[4], c[4], rtol=0, atol=1e-5)
    elif name == "bake-vertices":
        a, b = np.load(dc / "v.npz"), np.load(dn / "v.npz")
        assert sorted(a.files) == sorted(b.files)
        for k in a.files:
            x, y = a[k], b[k]
            assert x.shape == y.shape and x.dtype == y.dtype, k
            if x.dtype.kind == "f":
                scale = max(1.0, float(np.abs(x).max(initial=0)))
                assert np.abs(x - y).max(initial=0) <= 1e-5 * scale, k
            else:
                np.testing.assert_array_equal(x, y, err_msg=k)
    else:
        f = {"render": "r.png", "curves": "c.png"}[name]
        a = np.asarray(Image.open(dc / f), np.int16)
        b = np.asarray(Image.open(dn / f), np.int16)
        assert a.shape == b.shape and a.std() > 0, f"{name}: an image with content"
        if name == "render":
            assert np.abs(a - b).max() <= 1, f"{name}: pixels differ by {np.abs(a - b).max()}"
