"""One evaluation: a model, the selected clips and a set of times, up to
poses and world matrices (read -> sample -> pose); deforming is
:mod:`animbake.skin`'s::

    ev = Evaluation.create(model, "all", frame_times(0, ev_end, 30))
    ev.world            # (F, N, 4, 4) float64 world matrices of every node
    ev.skin_rows(0)     # (F, J, 12) float32 skinning matrices of skin 0
    for inst in ev.instances:
        for p, d in enumerate(deform(ev, inst)):   # animbake.skin.deformer
            d.positions  # (F, V, 3) float32
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import defaults
from .anim.sample import Pose, pose_clip
from .anim.select import merge_clips, select_clips
from .errors import UsageError
from .capacity import check_memory
from .model import Clip, Instance, Model
from .deformed import raise_not_finite
from .skeleton import compiled as skeleton_compiled


def frame_times(start: float, end: float, fps: float) -> np.ndarray:
    """The frame grid ``start + k / fps`` for k = 0 .. ceil((end - start) * fps).

    The last frame is clamped to ``end``, so the grid always ends exactly at
    the clip's end even when the duration is not a whole number of frames.

    Returns
    -------
    (F,) float64, F >= 1
    """
    if not (math.isfinite(fps) and 0 < fps <= defaults.MAX_FPS):
        raise UsageError(f"--fps {fps:g}: must be a number in (0, {defaults.MAX_FPS:g}]")
    for opt, v in (("--start", start), ("--end", end)):
        if not (math.isfinite(v) and abs(v) <= defaults.MAX_SECONDS):
            raise UsageError(f"{opt} {v:g}: must be a number of seconds in "
                             f"[-{defaults.MAX_SECONDS:g}, {defaults.MAX_SECONDS:g}]")
    if end < start:
        raise UsageError(f"--end {end:g} is before --start {start:g}")
    span = (end - start) * fps
    # key times are float32 in glTF: an end time one float32 step past a frame
    # is that frame, not one more
    eps = defaults.FRAME_COUNT_EPS + span * 2.0 ** -22
    n = math.ceil(span - eps) if span > 0 else 0
    if n + 1 > defaults.MAX_FRAMES:
        raise UsageError(f"--fps {fps:g} over {end - start:g} s gives {n + 1} frames; the "
                         f"limit is {defaults.MAX_FRAMES} (lower --fps or set --start/--end)")
    t = start + np.arange(n + 1, dtype=np.float64) / fps
    np.minimum(t, end, out=t)
    return t


@dataclass
class Evaluation:
    """A model posed at ``times`` under the selected clips.

    Attributes
    ----------
    times : (F,) float64
    pose : Pose
    world : (F, N, 4, 4) float64 world matrices of every node
    clip : Clip or None (None: no animation selected / none in the file)
    overrides : list of str, channels overridden when clips were merged
    """

    model: Model
    clip: Clip | None
    times: np.ndarray
    pose: Pose
    world: np.ndarray
    overrides: list = field(default_factory=list)
    _rows: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @classmethod
    def create(cls, model: Model, animation: str | int | None, times: np.ndarray
               ) -> "Evaluation":
        """Evaluate the clips selected by ``animation`` (INDEX, NAME or all)."""
        clip, overrides = active_clip(model, animation)
        return cls.from_clip(model, clip, times, overrides)

    @classmethod
    def from_clip(cls, model: Model, clip: Clip | None, times: np.ndarray,
                  overrides: list | None = None) -> "Evaluation":
        """Evaluate one clip (None: the rest pose) at ``times``."""
        check_memory(evaluation_bytes(model, times.size), f"evaluating {times.size} frames "
                     f"of {model.rig.count} nodes", "lower --fps or select a shorter range")
        with np.errstate(all="ignore"):  # overflow is checked by the world pass
            pose = pose_clip(model, clip, times)
        return cls.from_pose(model, pose, clip, overrides)

    @classmethod
    def from_pose(cls, model: Model, pose: Pose, clip: Clip | None = None,
                  overrides: list | None = None) -> "Evaluation":
        """The world matrices of a given pose (one sampled from a clip, or one an
        algorithm changed afterwards, as ``retarget --foot-lock`` does)."""
        # compiled (skeleton/_world.c), checked in the same pass; the numpy oracle is
        # skeleton.world + check_finite
        world, bad = skeleton_compiled.world_matrices(model.rig, pose)
        if bad is not None:
            raise_not_finite(pose.times, "world matrix of node", *bad)
        return cls(model, clip, pose.times, pose, world, list(overrides or []))

    def frame(self, k: int) -> "Evaluation":
        """This evaluation restricted to frame ``k`` (views, no recomputation)."""
        sl = slice(k, k + 1)
        p = self.pose
        pose = Pose(p.times[sl], p.translation[sl], p.rotation[sl], p.scale[sl], p.animated,
                    {n: w[sl] for n, w in p.weights.items()})
        return Evaluation(self.model, self.clip, self.times[sl], pose, self.world[sl],
                          self.overrides)

    @property
    def instances(self) -> list[Instance]:
        return self.model.instances()

    def skin_matrices(self, skin: int) -> np.ndarray:
        """(F, J, 4, 4) float64 ``jointWorld * inverseBind`` of one skin (compiled;
        the numpy oracle is :func:`animbake.oracles.world.joint_matrices`)."""
        m, _ = self._skin(skin, rows=False)
        return m

    def skin_rows(self, skin: int) -> np.ndarray:
        """(F, J, 12) float32 rows 0-2 of :meth:`skin_matrices` (what
        :func:`animbake.skin.compiled.matrix_rows` builds), computed in the same
        pass; cached per evaluation."""
        rows = self._rows.get(skin)
        if rows is None:
            _, rows = self._skin(skin, rows=True)
            self._rows[skin] = rows
        return rows

    def _skin(self, skin: int, rows: bool) -> tuple[np.ndarray, np.ndarray | None]:
        s = self.model.skins[skin]
        m, r, bad = skeleton_compiled.joint_matrices(self.world, s.joints, s.inverse_bind,
                                                     rows)
        if bad is not None:
            raise_not_finite(self.times, f"skins[{skin}] matrix of joint", *bad)
        return m, r

    def morph_weights(self, inst: Instance) -> np.ndarray | None:
        """(F, T) float64 morph weights of an instance, or None."""
        return self.pose.weights.get(inst.node)

#: float64 values held per frame and node: TRS (10) and world matrices (16); the
#: compiled evaluation makes no local matrices
_VALUES_PER_NODE_FRAME = 26


def evaluation_bytes(model: Model, frames: int) -> int:
    """Bytes an evaluation of ``frames`` frames allocates (pose + world matrices)."""
    weights = sum(len(m.weights) for m in model.meshes) if model.meshes else 0
    return int(frames) * (model.rig.count * _VALUES_PER_NODE_FRAME + weights) * 8


def active_clip(model: Model, animation) -> tuple[Clip | None, list[str]]:
    """The selected clips merged into one (None when nothing is selected)."""
    clips = select_clips(model, animation)
    if not clips:
        return None, []
    if len(clips) == 1:
        return clips[0], []
    return merge_clips(clips)


def animation_note(model: Model, animation) -> str | None:
    """A ``note:`` when the selected animation moves few of the nodes the file animates.

    CesiumMan's exporter split one motion into 19 one-node animations:
    animation 0 alone moves 1 node of 19.
    """
    if len(model.clips) < 2:
        return None
    clip, _ = active_clip(model, animation)
    if clip is None:
        return None
    moved = {c.node for c in clip.channels}
    every = {c.node for k in model.clips for c in k.channels}
    if len(every) < 2 or len(moved) * 2 > len(every):
        return None
    name = f"animation {clip.index}" + (f" ({clip.name!r})" if clip.name else "")
    return (f"{name} moves {len(moved)} of the {len(every)} nodes this file's "
            f"{len(model.clips)} animations move; --animation all plays them together")


def selection_times(model: Model, animation, fps: float, start: float | None = None,
                    end: float | None = None) -> np.ndarray:
    """The frame grid of a selection; ``start``/``end`` default to :func:`clip_range`."""
    s0, e0 = clip_range(model, animation)
    return frame_times(s0 if start is None else start, e0 if end is None else end, fps)


def clip_range(model: Model, animation) -> tuple[float, float]:
    """Default (start, end) of a selection: 0 to the largest key time."""
    clip, _ = active_clip(model, animation)
    return 0.0, (clip.end if clip is not None else 0.0)
