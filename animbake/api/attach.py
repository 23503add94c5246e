"""Attach: dress a body with parts made for its skeleton (outfits, levels of
detail), rebound to its joints by name.

    >>> animbake.attach("body.glb", ["helm.glb"], "dressed.glb")["parts"][0]["meshes"]
    [0]
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

from ..attaching.attach import AttachOptions, attach as attach_parts
from ..errors import UsageError
from ..retargeting.match import load_map
from .common import ModelLike, inputs_of, load, public, warn


@dataclass
class AttachCommand:
    """``animbake attach``: PARTS bound to BODY's skeleton, written to ``output``."""

    body: ModelLike
    parts: list = field(default_factory=list)
    output: str = ""
    #: a JSON file (the CLI's --map) or a dict of part joint name -> body joint name
    joint_map: str | dict | None = None
    drop_unmapped: bool = False
    to: str | None = None

    def run(self) -> dict:
        """Attach and write; returns the report (``attach --json`` without
        ``seconds`` and ``warnings``)."""
        from ..io.writer import check_model_path, write_model
        check_model_path(self.output)
        if not self.parts:
            raise UsageError("give at least one PART to attach")
        jm = self.joint_map if isinstance(self.joint_map, dict) else load_map(self.joint_map)
        body = load(self.body)
        parts = [load(p) for p in self.parts]
        model, rep = attach_parts(body, parts, AttachOptions(
            joint_map=jm, drop_unmapped=self.drop_unmapped, to=self.to, warn=warn))
        inputs = inputs_of(body) + tuple(f for p in parts for f in inputs_of(p))
        wr = write_model(model, self.output, {}, inputs=inputs)
        rep["output"] = self.output
        rep["bytes_after"] = wr.bytes_after
        return rep


@public
def attach(body: ModelLike, parts, output: str | os.PathLike, *,
           joint_map: str | dict | None = None, drop_unmapped: bool = False,
           to: str | None = None) -> dict:
    """Add ``parts``' meshes (with materials and textures) to ``body``, rebound to
    its joints by name, and write the result (``animbake attach``).

    Returns
    -------
    dict
        The report of ``attach --json``: per part its ``meshes``, ``joints``
        (part joint -> body joint, inverse bind kept or recomputed) and
        ``dropped`` weights, then ``output`` and ``bytes_after``.
    """
    return AttachCommand(body, list(parts), os.fspath(output), joint_map=joint_map,
                         drop_unmapped=drop_unmapped, to=to).run()
