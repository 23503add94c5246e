"""Retarget: play one character's clips on another, joints matched by name.

    >>> rep = animbake.retarget("Fox.glb", "other_fox.glb", "out.glb", animation="Walk")
    >>> rep["animations"][0]["name"], rep["root_scale"]
    ('Walk', 1.0)
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from ..errors import UsageError
from ..retargeting.match import load_map
from ..retargeting.retarget import RetargetOptions, retarget as retarget_clips
from .common import ModelLike, inputs_of, load, public, warn

_R = RetargetOptions()


@dataclass
class RetargetCommand:
    """``animbake retarget``: SOURCE's animations onto TARGET, written to ``output``."""

    source: ModelLike
    target: ModelLike
    output: str
    animation: str | int = "all"
    #: a JSON file (the CLI's --map) or a dict of source joint name -> target joint name
    joint_map: str | dict | None = None
    #: drop the target's own animations; None: only when none of them plays anything
    replace: bool | None = None
    scale_root: str | float = _R.scale_root
    foot_lock: bool = False
    #: "LEFT,RIGHT" or a (left, right) pair of foot joint names (implies foot_lock)
    feet: str | tuple | None = None
    contact_speed: float = _R.contact_speed
    contact_height: float = _R.contact_height
    blend_frames: int = _R.blend_frames
    fps: float | None = None
    tolerance: str | float = _R.tolerance

    def options(self) -> RetargetOptions:
        """The retarget options, every value checked that needs no model."""
        from ..io.writer import check_model_path
        check_model_path(self.output)
        feet = self.feet
        if isinstance(feet, str):
            parts = [p.strip() for p in feet.split(",")]
            if len(parts) != 2 or not all(parts):
                raise UsageError(f"--feet {feet!r}: give two joint names, LEFT,RIGHT")
            feet = tuple(parts)
        elif feet is not None:
            feet = tuple(feet)
        if not (self.contact_speed > 0):
            raise UsageError(f"--contact-speed {self.contact_speed:g}: must be positive")
        if not (self.contact_height >= 0):
            raise UsageError(f"--contact-height {self.contact_height:g}: must be zero or "
                             "positive")
        if not 0 <= self.blend_frames <= 1000:
            raise UsageError(f"--blend-frames {self.blend_frames}: must be in [0, 1000]")
        jm = self.joint_map if isinstance(self.joint_map, dict) else load_map(self.joint_map)
        return RetargetOptions(
            animation=str(self.animation), joint_map=jm, replace=self.replace,
            scale_root=str(self.scale_root), foot_lock=self.foot_lock or feet is not None,
            feet=feet, contact_speed=self.contact_speed, contact_height=self.contact_height,
            blend_frames=self.blend_frames, fps=self.fps, tolerance=str(self.tolerance),
            warn=warn)

    def run(self) -> dict:
        """Retarget and write; returns the report (``retarget --json`` without
        ``seconds`` and ``warnings``)."""
        from ..io.writer import write_model
        opts = self.options()
        src, dst = load(self.source), load(self.target)
        res = retarget_clips(src, dst, opts)
        wr = write_model(res.model, self.output, res.clips,
                         inputs=inputs_of(src) + inputs_of(dst))
        rep = res.report
        rep["output"] = self.output
        rep["bytes_after"] = wr.bytes_after
        return rep


@public
def retarget(source: ModelLike, target: ModelLike, output: str | os.PathLike, *,
             animation: str | int = "all", joint_map: str | dict | None = None,
             replace: bool | None = None, scale_root: str | float = _R.scale_root,
             foot_lock: bool = False, feet: tuple | None = None,
             contact_speed: float = _R.contact_speed,
             contact_height: float = _R.contact_height, blend_frames: int = _R.blend_frames,
             fps: float | None = None, tolerance: str | float = _R.tolerance) -> dict:
    """Play ``source``'s animations on ``target`` (joints matched by name) and
    write the result (``animbake retarget``).

    Returns
    -------
    dict
        The report of ``retarget --json``: ``mapping`` (source -> target joints
        and how each was matched), ``unmatched_source``/``unmatched_target``,
        ``root_scale``, ``animations`` (each one's ``index`` in the output, frames,
        tracks, keys, foot-lock and ground figures), ``replaced`` and
        ``replaced_why``, ``playback`` (the ``-a`` value that plays each new
        animation, and a note when animation 0 is the target's own),
        ``output`` and ``bytes_after``. ``replace`` None (the default) drops the
        target's own animations only when none of them plays anything.
    """
    return RetargetCommand(source, target, os.fspath(output), animation=animation,
                           joint_map=joint_map, replace=replace, scale_root=scale_root,
                           foot_lock=foot_lock, feet=feet, contact_speed=contact_speed,
                           contact_height=contact_height, blend_frames=blend_frames, fps=fps,
                           tolerance=tolerance).run()
