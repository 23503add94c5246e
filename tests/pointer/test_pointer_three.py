"""A second evaluator of node and weight pointers: three.js 0.187 with the pinned
@needle-tools/three-animation-pointer plugin (tools/three-peer)."""

import json
import shutil
import subprocess

import numpy as np
import pytest
from helpers import ROOT, SAMPLES
from pointerize import edited_copy, name_nodes, pointerized_copy

from animbake.io import load

PEER = ROOT / "tools" / "three-peer"
FPS = 30


def _peer(path, frames: int, end: float, out, pointer: bool) -> dict:
    if shutil.which("node") is None:
        pytest.skip("Node.js is not installed: the three.js pointer evaluator cannot run")
    if not (PEER / "node_modules" / "@needle-tools" / "three-animation-pointer").exists():
        pytest.skip("@needle-tools/three-animation-pointer is not installed "
                    "(`make three-peer` installs the pinned npm packages when node is present)")
    cmd = ["node", str(PEER / "peer.mjs"), str(path), "--fps", str(FPS), "--frames",
           str(frames), "--end", repr(end), "--out", str(out)]
    r = subprocess.run(cmd + (["--animation-pointer"] if pointer else []),
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    data = np.fromfile(out, np.float32)
    index = json.loads(open(f"{out}.json").read())
    return {e["name"]: data[e["offset"]:e["offset"] + frames * e["vertices"] * 3].reshape(
        frames, e["vertices"], 3) for e in index}


#: The plugin (1.0.7) leaves /nodes/N/weights pointers static on both morph samples here
#: (measured: the plain file's weights move the vertices by up to 1.0, the pointer
#: file's by 0): its weights track binds ``.nodes.<name>.morphTargetInfluences`` as
#: one number, and for a multi-primitive mesh (a three.js Group) it only looks at
#: SkinnedMesh children. Strict: the test fails once a plugin update evaluates them.
PLUGIN_WEIGHTS = pytest.mark.xfail(strict=True, reason="@needle-tools/three-animation-pointer "
                                   "1.0.7 does not animate /nodes/N/weights pointers")


@pytest.mark.parametrize("src", [
    SAMPLES / "CesiumMan.glb", SAMPLES / "Fox.glb",
    pytest.param(SAMPLES / "MorphStressTest.gltf", marks=PLUGIN_WEIGHTS),
    pytest.param(SAMPLES / "blender-io/01_morphed_cube/01_morphed_cube.gltf",
                 marks=PLUGIN_WEIGHTS)], ids=lambda p: p.stem)
def test_three_animation_pointer_plugin_agrees_with_animbake(src, tmp_path, run_cli):
    # the plugin binds its tracks by node name (unnamed nodes all bind to one):
    # both files get named nodes, which animbake's evaluation does not look at
    plain = edited_copy(src, tmp_path / "n", name_nodes)
    ptr = pointerized_copy(src, tmp_path / "p", named=True)
    clip = load(ptr).clips[0]
    vc = tmp_path / "v.npz"
    code, _, err = run_cli("bake", ptr, "--animation", "0", "--fps", str(FPS), "--vertices", vc)
    assert code == 0, err
    with np.load(vc) as z:
        ours = {k: z[k] for k in z.files if k != "times"}
        frames = z["times"].size
    three_ptr = _peer(ptr, frames, clip.end, tmp_path / "tp.bin", pointer=True)
    three_plain = _peer(plain, frames, clip.end, tmp_path / "tn.bin", pointer=False)
    assert three_ptr.keys() == ours.keys(), (three_ptr.keys(), ours.keys())
    moved = 0.0
    for k in ours:
        # the plugin plays the pointer file as three.js plays the plain one
        assert np.array_equal(three_ptr[k], three_plain[k]), f"{k}: plugin != plain three.js"
        # ... and as animbake does, within float32 evaluation noise of the model's size
        size = float(np.ptp(ours[k].reshape(-1, 3), axis=0).max())
        err = float(np.abs(three_ptr[k] - ours[k]).max())
        assert err <= 1e-4 * size, f"{k}: three.js with the plugin differs by {err:g} " \
                                   f"({err / size:.2e} of the size)"
        moved = max(moved, float(np.abs(ours[k] - ours[k][:1]).max()) / size)
    assert moved > 1e-2, "the clip moves some vertices (else the comparison shows nothing)"
