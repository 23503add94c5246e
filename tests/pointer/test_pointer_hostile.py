"""Hostile KHR_animation_pointer channels: a clean skip or a broken animation, never a crash."""

import numpy as np
import pytest
from gltfbuild import Builder, triangle_mesh
from helpers import assert_clean_error

from animbake.io import load

PTR = "KHR_animation_pointer"


def _file(tmp_path, target, output=None, atype=None):
    b = Builder()
    triangle_mesh(b, np.eye(3))
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    b.doc["materials"] = [{"pbrMetallicRoughness": {}}]
    b.doc["cameras"] = [{"type": "perspective", "perspective": {"yfov": 1.0, "znear": 0.1}}]
    b.doc["nodes"] = [{"mesh": 0}]
    b.doc["scenes"] = [{"nodes": [0]}]
    out = np.asarray(output if output is not None else [[0, 0, 0], [1, 1, 1]], np.float32)
    b.doc["animations"] = [{"samplers": [{"input": b.times([0, 1]),
                                          "output": b.accessor(out, atype)}],
                            "channels": [{"sampler": 0, "target": target}]}]
    b.doc["extensionsUsed"] = [PTR]
    return b.save(tmp_path / "h.gltf")


def _ptr(p):
    return {"path": "pointer", "extensions": {PTR: {"pointer": p}}}


@pytest.mark.parametrize("target,skipped", [
    ({"path": "pointer"}, "without the KHR_animation_pointer extension object"),
    ({"path": "pointer", "extensions": {PTR: "x"}}, "without the"),
    ({"path": "pointer", "extensions": {PTR: {"pointer": 7}}}, "is not a JSON pointer"),
    (_ptr("nodes/0/translation"), "is not a JSON pointer"),
    (_ptr("/nodes/99999999999999999999999/translation"), "does not exist"),
    (_ptr("/nodes/\u00b2/translation"), "is not an index"),
    (_ptr("/nodes/-1/translation"), "is not an index"),
    (_ptr("/nodes/0/weights"), "no morph targets"),
    (_ptr("/meshes/5/weights"), "does not exist"),
    (_ptr("/materials/0/normalTexture/scale"), "does not define"),
    (_ptr("/cameras/0/orthographic/xmag"), "is not orthographic"),
    (_ptr("/cameras/0/perspective/zfar"), "does not define"),
    (_ptr("/extensions/KHR_lights_punctual/lights/0/intensity"), "does not exist"),
    (_ptr("/\x1b[2J/x"), "not supported"),
    (_ptr("/"), "not supported"),
    (_ptr("/nodes/0/translation/0"), "not supported"),
    (_ptr("/nodes/0/rotation~1x"), "not supported"),
])
def test_bad_pointers_are_skipped_with_a_reason(target, skipped, tmp_path, run_cli):
    path = _file(tmp_path, target)
    m = load(path)
    clip = m.clips[0]
    assert clip.broken is None and not clip.channels and not clip.properties
    assert len(clip.skipped) == 1 and skipped in clip.skipped[0], clip.skipped
    code, out, err = run_cli("info", path)
    assert code == 0 and "Traceback" not in err and "\x1b" not in out + err, err


@pytest.mark.parametrize("target,output,atype,reason", [
    (_ptr("/nodes/0/rotation"), [[0, 0, 0], [1, 1, 1]], None, "VEC3, rotation needs VEC4"),
    (_ptr("/materials/0/pbrMetallicRoughness/baseColorFactor"), [[0, 0, 0], [1, 1, 1]], None,
     "needs VEC4"),
    (_ptr("/cameras/0/perspective/yfov"), [[0.5], [np.nan]], None, "NaN"),
    (_ptr("/materials/0/alphaCutoff"), [[0.5], [0.6], [0.7]], None, "3 elements"),
])
def test_bad_pointer_samplers_break_only_their_animation(target, output, atype, reason,
                                                         tmp_path, run_cli):
    path = _file(tmp_path, target, output, atype)
    m = load(path)
    assert m.clips[0].broken and reason in m.clips[0].broken, m.clips[0].broken
    code, out, err = run_cli("bake", path, "--vertices", tmp_path / "v.npz")
    assert_clean_error(code, out, err, "broken")
