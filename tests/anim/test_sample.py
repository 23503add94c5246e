"""sample_clip, pose_clip and animation selection on rigs built in code."""

import numpy as np
import pytest

from animbake.anim.sample import pose_clip, sample_clip
from animbake.anim.select import merge_clips, select_clips
from animbake.errors import AnimbakeError
from animbake.io import load
from gltfbuild import Builder


def _two_clip_model(tmp_path):
    #   node0 (root)
    #   └── node1
    b = Builder()
    b.doc["nodes"] = [{"children": [1], "name": "root"}, {"name": "child",
                                                          "translation": [0, 5, 0]}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [2, 0, 0]], "LINEAR")], name="move")
    b.animation([(0, "translation", [0, 2], [[0, 0, 0], [0, 0, 4]], "LINEAR"),
                 (1, "scale", [0, 2], [[1, 1, 1], [3, 3, 3]], "STEP")], name="other")
    return load(b.save(tmp_path / "m.gltf"))


def test_sample_clip_vectorised(tmp_path):
    m = _two_clip_model(tmp_path)
    s = sample_clip(m.clips[0], np.array([-1.0, 0.0, 0.25, 1.0, 5.0]))
    np.testing.assert_allclose(s[(0, "translation")][:, 0], [0, 0, 0.5, 2, 2])


def test_pose_keeps_rest_for_unanimated(tmp_path):
    m = _two_clip_model(tmp_path)
    p = pose_clip(m, m.clips[0], np.array([0.0, 0.5]))
    np.testing.assert_allclose(p.translation[:, 1], [[0, 5, 0], [0, 5, 0]])
    assert p.animated.tolist() == [True, False]


def test_select_by_index_name_all(tmp_path):
    m = _two_clip_model(tmp_path)
    assert [c.name for c in select_clips(m, "0")] == ["move"]
    assert [c.name for c in select_clips(m, None)] == ["move"]
    assert [c.name for c in select_clips(m, "other")] == ["other"]
    assert [c.name for c in select_clips(m, "all")] == ["move", "other"]
    with pytest.raises(AnimbakeError, match="no animation has that name"):
        select_clips(m, "nope")
    with pytest.raises(AnimbakeError, match="has 2 animation"):
        select_clips(m, "2")


def test_merge_later_wins_and_is_reported(tmp_path):
    m = _two_clip_model(tmp_path)
    clip, overrides = merge_clips(m.clips)
    assert len(overrides) == 1 and "node 0 translation" in overrides[0]
    s = sample_clip(clip, np.array([1.0, 2.0]))
    np.testing.assert_allclose(s[(0, "translation")], [[0, 0, 2], [0, 0, 4]],
                               err_msg="the later animation drives node 0")
    assert clip.end == 2.0


def test_merged_span_counts_overridden_clips(tmp_path):
    # clip 0 (3 s) is entirely overridden by clip 1 (1 s): 'all' still lasts 3 s
    b = Builder()
    b.doc["nodes"] = [{}]
    b.animation([(0, "translation", [0, 3], [[0, 0, 0], [1, 0, 0]], "LINEAR")], name="long")
    b.animation([(0, "translation", [0, 1], [[0, 0, 0], [0, 1, 0]], "LINEAR")], name="short")
    m = load(b.save(tmp_path / "m.gltf"))
    clip, overrides = merge_clips(m.clips)
    assert (clip.start, clip.end) == (0.0, 3.0)
    assert len(clip.channels) == 1 and len(overrides) == 1
