"""Plain in-memory description of an animated model.

:mod:`animbake.io` builds these from glTF; every later stage (sampling,
skeleton, skinning, rendering, writing) reads them. They hold numpy arrays
and Python scalars only, so each stage can be tested with rigs built in code.

Nodes are stored as separate arrays (structure of arrays) and indexed by
their glTF node index; :attr:`Rig.order` lists the same indices parents-first,
so one loop over ``order`` always finds a parent's world matrix finished.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Animation target paths animbake evaluates (glTF 2.0 3.11 "Animations").
PATHS = ("translation", "rotation", "scale", "weights")

#: Interpolation modes (glTF 2.0 3.11, Appendix C).
INTERPOLATIONS = ("STEP", "LINEAR", "CUBICSPLINE")


@dataclass
class Rig:
    """The node hierarchy and its rest pose.

    Attributes
    ----------
    names : list[str]
        Node names; ``""`` where the file gives none.
    parents : (N,) int32
        Parent node index, -1 for roots.
    order : (N,) int32
        All node indices, parents before children (roots in file order, then
        depth-first). Computed once at load time.
    translation : (N, 3) float64
        Rest translation (glTF 3.5.2 "Transformations"; from ``matrix`` by
        decomposition when the node has one).
    rotation : (N, 4) float64
        Rest rotation, unit quaternion ``(x, y, z, w)``.
    scale : (N, 3) float64
        Rest scale.
    matrix : (N, 4, 4) float64
        Rest local matrix; exactly the node's ``matrix`` when it has one,
        else ``T * R * S``.
    has_matrix : (N,) bool
        Whether the node was given by ``matrix``. Such nodes keep their exact
        matrix unless an animation targets them.
    """

    names: list[str]
    parents: np.ndarray
    order: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray
    scale: np.ndarray
    matrix: np.ndarray
    has_matrix: np.ndarray

    @property
    def count(self) -> int:
        """Number of nodes, N."""
        return len(self.names)


class MorphTargets:
    """Morph target deltas of one primitive (glTF 3.7.2.2 "Morph Targets").

    The reader validates every target's accessors at load but decodes the
    deltas only on first use (``info`` never does): a file can declare
    thousands of targets over a large mesh, gigabytes decoded, in a few
    bytes of JSON.

    Attributes
    ----------
    count : int
        Number of targets, T.
    positions : (T, V, 3) float32 or None
    normals : (T, V, 3) float32 or None
    tangents : (T, V, 3) float32 or None
        Deltas for the xyz of TANGENT (the w handedness is not morphed).
        Each is decoded on first access; None where no target has it.
    """

    FIELDS = ("positions", "normals", "tangents")

    def __init__(self, count: int, positions=None, normals=None, tangents=None,
                 loader=None, present=()):
        self.count = count
        self._data = {"positions": positions, "normals": normals, "tangents": tangents}
        #: loader(field) -> (T, V, 3) float32: decodes a field named in ``present``
        self._loader = loader
        self._present = set(present)

    def has(self, field: str) -> bool:
        """Whether some target has ``field``, without decoding it."""
        return self._data[field] is not None or field in self._present

    def _get(self, field):
        if self._data[field] is None and field in self._present and self._loader is not None:
            self._data[field] = self._loader(field)
            self._present.discard(field)
        return self._data[field]

    def _set(self, field, value):
        self._data[field] = value
        self._present.discard(field)

    positions = property(lambda self: self._get("positions"),
                         lambda self, v: self._set("positions", v))
    normals = property(lambda self: self._get("normals"),
                       lambda self, v: self._set("normals", v))
    tangents = property(lambda self: self._get("tangents"),
                        lambda self, v: self._set("tangents", v))

    def __repr__(self) -> str:
        have = [f for f in self.FIELDS if self.has(f)]
        return f"MorphTargets(count={self.count}, {'/'.join(have) or 'no deltas'})"


@dataclass
class Primitive:
    """One mesh primitive, its vertex attributes decoded to float arrays.

    Attributes
    ----------
    positions : (V, 3) float32
        POSITION in the original vertex order.
    normals : (V, 3) float32 or None
    tangents : (V, 4) float32 or None
    texcoords : list of (V, 2) float32
        TEXCOORD_0, TEXCOORD_1, ...
    colors : (V, 4) float32 or None
        COLOR_0, RGB expanded with alpha 1.
    joints : (V, K) uint32 or None
        JOINTS_0..n concatenated; K = 4 * number of sets.
    weights : (V, K) float32 or None
        WEIGHTS_0..n concatenated, as stored (not renormalised).
    indices : (I,) uint32 or None
        Index buffer, None for non-indexed primitives.
    mode : int
        glTF primitive mode (4 = TRIANGLES).
    material : int or None
        Index into the document's materials.
    """

    positions: np.ndarray
    normals: np.ndarray | None = None
    tangents: np.ndarray | None = None
    texcoords: list = field(default_factory=list)
    colors: np.ndarray | None = None
    joints: np.ndarray | None = None
    weights: np.ndarray | None = None
    indices: np.ndarray | None = None
    mode: int = 4
    material: int | None = None
    targets: MorphTargets = field(default_factory=lambda: MorphTargets(0))

    @property
    def vertex_count(self) -> int:
        return int(self.positions.shape[0])


@dataclass
class Mesh:
    """A glTF mesh: primitives plus default morph weights.

    Attributes
    ----------
    weights : (T,) float64
        Default morph target weights (mesh ``weights``, else zeros).
    """

    name: str
    primitives: list[Primitive]
    weights: np.ndarray


@dataclass
class Skin:
    """A glTF skin (3.7.3 "Skins").

    Attributes
    ----------
    joints : (J,) int32
        Node index of each joint.
    inverse_bind : (J, 4, 4) float64
        Inverse bind matrices; identity where the file gives none.
    """

    name: str
    joints: np.ndarray
    inverse_bind: np.ndarray
    skeleton: int | None = None


@dataclass
class Channel:
    """One animation channel with its sampler's keys decoded.

    Attributes
    ----------
    times : (K,) float64
        Strictly increasing key times in seconds.
    values : (K, C) float64, or (K, 3, C) for CUBICSPLINE
        Output values; C = 3 (translation, scale), 4 (rotation) or the
        morph target count (weights). CUBICSPLINE keys hold
        ``[in_tangent, value, out_tangent]`` along axis 1.
    """

    node: int
    path: str
    interpolation: str
    times: np.ndarray
    values: np.ndarray
    sampler: int = 0
    #: The KHR_animation_pointer JSON pointer this channel was read from
    #: (``/nodes/N/rotation``, ``/meshes/M/weights``, ...), None for a plain
    #: channel. It is evaluated exactly as a plain channel; ``bake -o``
    #: writes it back as a pointer.
    pointer: str | None = None


@dataclass
class PropertyTrack:
    """A KHR_animation_pointer channel on a property other than node TRS and weights.

    Attributes
    ----------
    pointer : str
        The JSON pointer as the file wrote it, e.g.
        ``/materials/0/pbrMetallicRoughness/baseColorFactor``.
    kind : str
        "material", "camera" or "light" (what :attr:`index` counts).
    index : int
        Material, camera or ``KHR_lights_punctual`` light index.
    prop : str
        The property below the object, with the pointer's ``/`` kept, e.g.
        ``pbrMetallicRoughness/baseColorFactor``, ``perspective/yfov``,
        ``spot/outerConeAngle``.
    times : (K,) float64
        Strictly increasing key times in seconds.
    values : (K, C) float64, or (K, 3, C) for CUBICSPLINE
        C = the property's component count (1 for a float).
    """

    pointer: str
    kind: str
    index: int
    prop: str
    interpolation: str
    times: np.ndarray
    values: np.ndarray
    sampler: int = 0
    #: index of the channel in the file's animation
    channel: int = 0

    @property
    def comps(self) -> int:
        return int(self.values.shape[-1])


@dataclass
class Clip:
    """A glTF animation: its evaluable channels and the ones skipped."""

    name: str
    index: int
    channels: list[Channel]
    skipped: list[str] = field(default_factory=list)
    #: Why the animation cannot be evaluated (non-increasing key times, a bad
    #: accessor, ...), or None. A broken clip has no channels; ``info`` lists
    #: it with this reason and selecting it is an error.
    broken: str | None = None
    #: (start, end) of the clips this one was merged from, overriding the
    #: channels' own range (overridden channels still count for the span).
    span: tuple[float, float] | None = None
    #: KHR_animation_pointer tracks of materials, cameras and lights
    #: (node and weight pointers are in ``channels``).
    properties: list[PropertyTrack] = field(default_factory=list)
    #: unsupported pointers: pointer pattern (indices as ``{}``) -> channel count
    unsupported: dict = field(default_factory=dict)
    #: single morph weight pointers (``/nodes/N/weights/K``) read into the
    #: whole-array weights channels of ``channels``
    consumed: list = field(default_factory=list)

    @property
    def start(self) -> float:
        """Smallest key time over all channels and property tracks (seconds)."""
        if self.span is not None:
            return self.span[0]
        tracks = [*self.channels, *self.properties]
        if not tracks:
            return 0.0
        return float(min(c.times[0] for c in tracks))

    @property
    def end(self) -> float:
        """Largest key time over all channels and property tracks (seconds)."""
        if self.span is not None:
            return self.span[1]
        tracks = [*self.channels, *self.properties]
        if not tracks:
            return 0.0
        return float(max(c.times[-1] for c in tracks))


@dataclass
class Instance:
    """A mesh drawn by the default scene: the node that holds it."""

    node: int
    mesh: int
    skin: int | None


@dataclass
class Model:
    """Everything animbake knows of one glTF file."""

    path: str
    rig: Rig
    meshes: list[Mesh]
    skins: list[Skin]
    clips: list[Clip]
    scenes: list[dict]
    scene: int | None
    node_mesh: np.ndarray  # (N,) int32, -1 where the node has no mesh
    node_skin: np.ndarray  # (N,) int32, -1 where the node has no skin
    node_weights: dict  # node index -> (T,) float64 node 'weights'
    cameras: list[dict]
    node_camera: np.ndarray  # (N,) int32, -1 where none
    extensions_used: list[str]
    extensions_required: list[str]
    warnings: list[str]
    gltf: dict  # the parsed JSON document, untouched
    buffers: list[bytes]
    base_dir: str

    def scene_nodes(self) -> list[int]:
        """Nodes reachable from the default scene (all roots if no scene)."""
        if self.scene is None:
            roots = [i for i in range(self.rig.count) if self.rig.parents[i] < 0]
        else:
            roots = list(self.scenes[self.scene].get("nodes", []))
        children: dict[int, list[int]] = {}
        for i, p in enumerate(self.rig.parents):
            if p >= 0:
                children.setdefault(int(p), []).append(i)
        out: list[int] = []
        stack = list(reversed(roots))
        while stack:
            n = stack.pop()
            out.append(n)
            stack.extend(reversed(children.get(n, [])))
        return out

    def instances(self) -> list[Instance]:
        """Mesh instances drawn by the default scene, in traversal order."""
        out = []
        for n in self.scene_nodes():
            m = int(self.node_mesh[n])
            if m >= 0:
                s = int(self.node_skin[n])
                out.append(Instance(n, m, s if s >= 0 else None))
        return out
