"""Build small glTF files in code for tests.

    b = Builder()
    pos = b.accessor(np.zeros((3, 3), np.float32))
    b.doc["meshes"] = [{"primitives": [{"attributes": {"POSITION": pos}}]}]
    b.doc["nodes"] = [{"mesh": 0}]
    path = b.save(tmp_path / "m.gltf")        # data URI
    path = b.save(tmp_path / "m.glb")         # GLB
    path = b.save(tmp_path / "m.gltf", external=True)  # + m.bin
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

CTYPE = {np.dtype("int8"): 5120, np.dtype("uint8"): 5121, np.dtype("int16"): 5122,
         np.dtype("uint16"): 5123, np.dtype("uint32"): 5125, np.dtype("float32"): 5126}
ATYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 9: "MAT3", 16: "MAT4"}


class Builder:
    def __init__(self):
        self.doc: dict = {"asset": {"version": "2.0", "generator": "animbake tests"}}
        self.bin = bytearray()

    # -- raw data ---------------------------------------------------------
    def view(self, data: bytes, stride: int | None = None) -> int:
        """Append bytes as a new bufferView (4-byte aligned); returns its index."""
        while len(self.bin) % 4:
            self.bin.append(0)
        v = {"buffer": 0, "byteOffset": len(self.bin), "byteLength": len(data)}
        if stride:
            v["byteStride"] = stride
        self.bin += data
        self.doc.setdefault("bufferViews", []).append(v)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, arr, atype: str | None = None, normalized: bool = False,
                 stride: int | None = None, minmax: bool = False, **extra) -> int:
        """Add an accessor holding ``arr`` (shape (count,) or (count, n))."""
        a = np.asarray(arr)
        if a.dtype == np.float64:
            a = a.astype(np.float32)
        a2 = a.reshape(len(a), -1)
        n = a2.shape[1]
        atype = atype or ATYPE[n]
        if stride and stride > a2.itemsize * n:
            rows = bytearray()
            for r in a2:
                b = r.tobytes()
                rows += b + bytes(stride - len(b))
            data = bytes(rows)
        else:
            data = a2.tobytes()
        acc = {"bufferView": self.view(data, stride), "componentType": CTYPE[a2.dtype],
               "count": len(a2), "type": atype}
        if normalized:
            acc["normalized"] = True
        if minmax:
            acc["min"] = a2.min(0).tolist()
            acc["max"] = a2.max(0).tolist()
        acc.update(extra)
        self.doc.setdefault("accessors", []).append(acc)
        return len(self.doc["accessors"]) - 1

    def times(self, t) -> int:
        return self.accessor(np.asarray(t, np.float32), minmax=True)

    def animation(self, channels: list[tuple], name: str = "anim") -> int:
        """channels: (node, path, times, values, interpolation)."""
        samplers, chans = [], []
        for node, path, t, v, interp in channels:
            samplers.append({"input": self.times(t), "output": self.accessor(
                np.asarray(v, np.float32)), "interpolation": interp})
            chans.append({"sampler": len(samplers) - 1,
                          "target": {"node": node, "path": path}})
        self.doc.setdefault("animations", []).append(
            {"name": name, "samplers": samplers, "channels": chans})
        return len(self.doc["animations"]) - 1

    # -- output -----------------------------------------------------------
    def _finish(self) -> dict:
        doc = json.loads(json.dumps(self.doc))
        while len(self.bin) % 4:
            self.bin.append(0)
        if self.bin:
            doc["buffers"] = [{"byteLength": len(self.bin)}]
        return doc

    def save(self, path, external: bool = False) -> str:
        path = Path(path)
        doc = self._finish()
        if path.suffix == ".glb":
            js = json.dumps(doc).encode()
            js += b" " * ((-len(js)) % 4)
            out = bytearray(struct.pack("<III", 0x46546C67, 2, 0))
            out += struct.pack("<II", len(js), 0x4E4F534A) + js
            if self.bin:
                out += struct.pack("<II", len(self.bin), 0x004E4942) + self.bin
            struct.pack_into("<I", out, 8, len(out))
            path.write_bytes(bytes(out))
        else:
            if self.bin:
                if external:
                    binname = path.with_suffix(".bin")
                    binname.write_bytes(bytes(self.bin))
                    doc["buffers"][0]["uri"] = binname.name
                else:
                    doc["buffers"][0]["uri"] = ("data:application/octet-stream;base64,"
                                                + base64.b64encode(bytes(self.bin)).decode())
            path.write_text(json.dumps(doc))
        return str(path)


def triangle_mesh(b: Builder, positions, **attrs) -> int:
    """Add a mesh with one primitive; returns the mesh index."""
    a = {"POSITION": b.accessor(np.asarray(positions, np.float32), minmax=True)}
    a.update(attrs)
    b.doc.setdefault("meshes", []).append({"primitives": [{"attributes": a}]})
    return len(b.doc["meshes"]) - 1


def synthetic_rig(path, vertices=50_000, joints=60, influences=4, keys=60, duration=10.0,
                  seed=0, branching=3) -> str:
    """A skinned rig built in code, saved to ``path`` (.glb or .gltf).

    Joint tree: joint 0 is the root; joint k's parent is (k - 1) // branching,
    each offset 0.1 along +y from its parent. A mesh node (skin 0) sits
    beside the joint root. Vertices are scattered in the joints' bounding
    box; each takes ``influences`` joints (JOINTS_0.. / WEIGHTS_0.. in sets
    of 4) with random weights that sum to 1. Every joint has a LINEAR
    rotation track of ``keys`` keys over ``duration`` seconds.
    """
    rng = np.random.default_rng(seed)
    b = Builder()
    parents = [-1] + [(k - 1) // branching for k in range(1, joints)]
    children = [[] for _ in range(joints)]
    for k, p in enumerate(parents):
        if p >= 0:
            children[p].append(k)
    nodes = []
    world = np.zeros((joints, 3))
    for k in range(joints):
        off = [0.0, 0.0, 0.0] if k == 0 else [0.05 * ((k % 3) - 1), 0.1, 0.0]
        if k:
            world[k] = world[parents[k]] + off
        nd = {"name": f"joint{k}", "translation": off}
        if children[k]:
            nd["children"] = children[k]
        nodes.append(nd)
    nodes.append({"name": "mesh", "mesh": 0, "skin": 0})
    b.doc["nodes"] = nodes
    b.doc["scenes"] = [{"nodes": [0, joints]}]
    # a closed-ish tube around the joint tree: rings x segments, like a limb
    lo, hi = world.min(0) - 0.1, world.max(0) + 0.1
    seg = 64
    rings = -(-vertices // seg)
    k = np.arange(rings * seg)[:vertices]
    theta = 2 * np.pi * (k % seg) / seg
    y = lo[1] + (hi[1] - lo[1]) * (k // seg) / max(1, rings - 1)
    radius = 0.5 * max(hi[0] - lo[0], hi[2] - lo[2], 0.2)
    pos = np.stack([radius * np.cos(theta), y, radius * np.sin(theta)], 1).astype(np.float32)
    nrm = np.stack([np.cos(theta), 0 * theta, np.sin(theta)], 1).astype(np.float32)
    sets = -(-influences // 4)
    jidx = np.zeros((vertices, sets * 4), np.uint16)
    wts = np.zeros((vertices, sets * 4), np.float32)
    jidx[:, :influences] = rng.integers(0, joints, size=(vertices, influences))
    w = rng.random((vertices, influences)).astype(np.float32) + 0.05
    wts[:, :influences] = w / w.sum(1, keepdims=True)
    attrs = {"POSITION": b.accessor(pos, minmax=True), "NORMAL": b.accessor(nrm)}
    for s in range(sets):
        attrs[f"JOINTS_{s}"] = b.accessor(jidx[:, 4 * s:4 * s + 4])
        attrs[f"WEIGHTS_{s}"] = b.accessor(wts[:, 4 * s:4 * s + 4])
    r, c = np.meshgrid(np.arange(rings - 1), np.arange(seg), indexing="ij")
    a = r * seg + c
    b_ = r * seg + (c + 1) % seg
    quads = np.stack([a, a + seg, b_, b_, a + seg, b_ + seg], -1).reshape(-1, 3)
    tri = quads[(quads < vertices).all(1)].reshape(-1).astype(np.uint32)
    b.doc["meshes"] = [{"primitives": [{"attributes": attrs, "indices": b.accessor(tri)}]}]
    ibm = np.tile(np.eye(4, dtype=np.float32), (joints, 1, 1))
    ibm[:, :3, 3] = -world
    b.doc["skins"] = [{"joints": list(range(joints)), "inverseBindMatrices": b.accessor(
        ibm.transpose(0, 2, 1).reshape(joints, 16), atype="MAT4")}]
    t = np.linspace(0, duration, keys)
    chans = []
    for k in range(joints):
        ax = rng.normal(size=3)
        ax /= np.linalg.norm(ax)
        ang = 0.4 * np.sin(2 * np.pi * t / duration * (1 + k % 3) + k)
        q = np.concatenate([ax[None] * np.sin(ang / 2)[:, None], np.cos(ang / 2)[:, None]], 1)
        chans.append((k, "rotation", t, q, "LINEAR"))
    b.animation(chans, name="synthetic")
    return b.save(path)


def quad_mesh(b: Builder) -> int:
    """A 2x2 quad in the z = 0 plane facing +z (two triangles); returns the mesh index."""
    m = triangle_mesh(b, [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]])
    b.doc["meshes"][m]["primitives"][0]["indices"] = b.accessor(
        np.array([0, 1, 2, 0, 2, 3], np.uint16))
    return m


def box_mesh(b: Builder, half_width: float, height: float) -> int:
    """A box mesh standing on the ground (y from 0 to ``height``, x and z within
    +-``half_width``), 12 triangles; returns the mesh index."""
    w = half_width
    c = np.array([[x, y, z] for x in (-w, w) for y in (0, height) for z in (-w, w)], np.float32)
    tri = np.array([0, 1, 3, 0, 3, 2, 4, 6, 7, 4, 7, 5, 0, 4, 5, 0, 5, 1, 2, 3, 7, 2, 7, 6,
                    0, 2, 6, 0, 6, 4, 1, 5, 7, 1, 7, 3], np.uint16)
    b.doc.setdefault("meshes", []).append(
        {"primitives": [{"attributes": {"POSITION": b.accessor(c, minmax=True)},
                         "indices": b.accessor(tri)}]})
    return len(b.doc["meshes"]) - 1
