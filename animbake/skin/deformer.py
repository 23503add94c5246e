"""The one deformer interface: CPU and GPU deformation behind one call.

A deformer takes an evaluation chunk (:class:`animbake.evaluate.Evaluation`
over some frames) and gives every drawn primitive's world-space positions
and normals. The vertex cache, VAT and render ask it for frames chunk by
chunk::

    d = make_deformer("cpu", model)            # or "gpu"; skinning="lbs"
    for inst, prims in d.deform(ev_chunk, normals=False):
        prims[p].positions                     # (F, V, 3) float32
    d.close()

Skinning methods plug in by name: ``skinning="lbs"`` is linear blend
skinning (glTF 2.0 3.7.3); ``"dqs"`` uses ``animbake.skin.dqs.skin`` (same
signature as :func:`animbake.skin.compiled.skin`) on the CPU and the
``SKINNING_DQS`` switch of shaders/skinning.glsl (``skin_dqs`` in
shaders/dqs.glsl) on the GPU. Nothing in ``skin/`` imports ``render/``;
the GPU deformer's OpenGL code lives in :mod:`animbake.gl`.
"""

from __future__ import annotations

import numpy as np

from ..deformed import Deformed, check_finite, primitive_name
from ..errors import AnimbakeError, UsageError
from ..evaluate import Evaluation
from ..oracles import lbs as cpu
from .contract import SkinFunction
from .weights import primitive_weights

#: Skinning methods a deformer may be asked for.
SKINNING = ("lbs", "dqs")


def skin_function(skinning: str) -> SkinFunction:
    """The CPU skinning function of a method (see module doc)."""
    if skinning not in SKINNING:
        raise UsageError(f"--skinning {skinning}: choose one of {', '.join(SKINNING)}")
    if skinning == "lbs":
        from .compiled import skin
        return skin
    from .dqs import skin  # dual quaternions
    return skin


class Deformer:
    """Base class: ``deform(ev, normals) -> [(Instance, [Deformed, ...]), ...]``."""

    #: ``cpu`` or ``gpu``.
    device = "cpu"

    def __init__(self, model, skinning: str = "lbs", warn=None):
        self.model = model
        self.skinning = skinning
        self.warn = warn

    def deform(self, ev: Evaluation, normals: bool = True, out: dict | None = None,
               instances: list | None = None) -> list:
        """Deform every primitive the evaluation draws.

        Parameters
        ----------
        ev : an evaluation over F frames (one chunk)
        normals : also give normals (when the primitive has them)
        out : optional ``{primitive_name: (F, V, 3) float32 C-contiguous}``
            buffers for the positions (the caller reuses them chunk after
            chunk, so memory is not requested from the system each time)
        instances : the instances to deform (default: all of ``ev.instances``)

        Returns
        -------
        list of (Instance, list of :class:`~animbake.evaluate.Deformed`)
        """
        raise NotImplementedError

    def close(self) -> None:
        """Release what the deformer holds (GPU resources)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class CpuDeformer(Deformer):
    """The compiled CPU deformer (:mod:`animbake.skin.compiled`); morphs and rigid
    meshes in numpy, skinning in C on all cores."""

    device = "cpu"

    def __init__(self, model, skinning: str = "lbs", warn=None):
        super().__init__(model, skinning, warn)
        self._skin = skin_function(skinning)

    def deform(self, ev: Evaluation, normals: bool = True, out: dict | None = None,
               instances: list | None = None) -> list:
        res = []
        for inst in (ev.instances if instances is None else instances):
            bufs = None
            if out is not None:
                bufs = [out.get(primitive_name(inst, p))
                        for p in range(len(self.model.meshes[inst.mesh].primitives))]
            res.append((inst, deform_instance(ev, inst, normals, self._skin,
                                              bufs)))
        return res


def deform(ev: Evaluation, inst, normals: bool = True, skinning: str = "lbs"
           ) -> list[Deformed]:
    """Every primitive of one instance deformed by the compiled CPU deformer
    (:mod:`animbake.skin.compiled`, all cores); ``skinning="dqs"``: dual
    quaternions (:mod:`animbake.skin.dqs`). The numpy oracle is
    :func:`animbake.oracles.lbs.deform`.

    Returns
    -------
    list of Deformed
        Per primitive: positions (F, V, 3) float32 world space, and normals
        (F, V, 3) float32 or None.
    """
    return deform_instance(ev, inst, normals, skin_function(skinning))


def deform_gpu(ev: Evaluation, inst, normals: bool = True, skinning: str = "lbs",
               warn=None) -> list[Deformed]:
    """:func:`deform` on the GPU: the vertex shader with transform feedback
    (:class:`GpuDeformer`), for one instance; same returns."""
    with GpuDeformer(ev.model, skinning, warn=warn) as d:
        return d.deform(ev, normals, instances=[inst])[0][1]


def deform_instance(ev: Evaluation, inst, normals: bool, skin_fn: SkinFunction,
                    out_positions: list | None = None) -> list[Deformed]:
    """Deform one instance's primitives with ``skin_fn`` (a
    :class:`~animbake.skin.contract.SkinFunction`); weights come from
    :func:`~animbake.skin.weights.primitive_weights`."""
    mesh = ev.model.meshes[inst.mesh]
    f = ev.times.size
    wts = ev.morph_weights(inst)
    smats = ev.skin_matrices(inst.skin) if inst.skin is not None else None
    out = []
    for pi, prim in enumerate(mesh.primitives):
        buf = out_positions[pi] if out_positions else None
        with np.errstate(all="ignore"):  # overflow is checked in the pass / just below
            pos = _morphed(prim.positions, prim.targets.positions, wts, f)
            nrm = None
            if normals and prim.normals is not None:
                nrm = _morphed(prim.normals, prim.targets.normals, wts, f)
            if prim.vertex_count == 0:
                out.append(Deformed(np.zeros((f, 0, 3), np.float32), None))
                continue
            if smats is not None and prim.joints is not None:
                p, n, bad = skin_fn(pos, nrm, prim.joints, primitive_weights(prim), smats,
                                    out_positions=buf)
                if bad is not None:
                    raise AnimbakeError(
                        f"positions of node {inst.node} primitive {pi}, vertex {bad[1]} is not "
                        f"finite at t={ev.times[bad[0]]:g}s (values in the file overflow "
                        "32-bit floats)")
            else:
                p, n = cpu.rigid(pos, nrm, ev.world[:, inst.node])
                check_finite(p, ev.times, f"positions of node {inst.node} primitive {pi}, vertex")
                if buf is not None:
                    buf[...] = p
                    p = buf
        out.append(Deformed(p, n))
    return out


def _morphed(base, deltas, weights, frames):
    """Morphed attribute: (F, V, 3) float32, or the (V, 3) base when nothing morphs
    (the kernel reads a static base once instead of F copies)."""
    if deltas is None or weights is None or deltas.shape[0] == 0:
        return base
    return cpu.morph(base, deltas, weights, frames)


class GpuDeformer(Deformer):
    """Vertex-shader deformation read back by transform feedback (OpenGL via
    :mod:`animbake.gl.deformer`, which owns the GPU resources)."""

    device = "gpu"

    def __init__(self, model, skinning: str = "lbs", warn=None):
        super().__init__(model, skinning, warn)
        if skinning not in SKINNING:
            raise UsageError(f"--skinning {skinning}: choose one of {', '.join(SKINNING)}")
        from ..gl.deformer import TransformFeedback
        self._tf = TransformFeedback(model, skinning)
        self._warned: set = set()

    def deform(self, ev: Evaluation, normals: bool = True, out: dict | None = None,
               instances: list | None = None) -> list:
        res = self._tf.deform(ev, normals, instances)
        for node, p in sorted(self._tf.limited - self._warned):
            self._warned.add((node, p))
            if self.warn:
                self.warn(f"node {node} primitive {p}: more than 16 influences per vertex; "
                          "the GPU keeps the 16 largest (use --device cpu for all of them)",
                          "gpu-influences")
        if out is not None:
            for inst, prims in res:
                for p, d in enumerate(prims):
                    buf = out.get(primitive_name(inst, p))
                    if buf is not None and d.positions.shape[1]:
                        buf[...] = d.positions
                        prims[p] = Deformed(buf, d.normals)
        return res

    def close(self) -> None:
        self._tf.release()


def make_deformer(device: str, model, skinning: str = "lbs", warn=None) -> Deformer:
    """The deformer of a resolved device (``cpu`` or ``gpu``)."""
    if device == "gpu":
        return GpuDeformer(model, skinning, warn)
    if device == "cpu":
        return CpuDeformer(model, skinning, warn)
    raise UsageError(f"--device {device}: choose cpu or gpu (or auto)")
