"""Modified copies of Fox for the retarget/attach tests, built with animbake's own
writer (nodes and inverse bind matrices changed in the document and buffer)."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np

from animbake.io import load
from animbake.io.accessors import AccessorReader
from animbake.io.writer import write_model
from animbake.model import Channel, Clip
from animbake.skeleton.transforms import compose_trs
from helpers import SAMPLES

FOX = str(SAMPLES / "Fox.glb")


def axis_angle_quat(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    h = np.radians(deg) / 2
    return np.array([*(a * np.sin(h)), np.cos(h)])


def qmul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz])


def _world(doc):
    nodes = doc["nodes"]
    parents = [-1] * len(nodes)
    for i, n in enumerate(nodes):
        for c in n.get("children", []):
            parents[c] = i
    local = []
    for n in nodes:
        if "matrix" in n:
            local.append(np.array(n["matrix"], float).reshape(4, 4).T)
        else:
            local.append(compose_trs(np.array(n.get("translation", [0, 0, 0]), float),
                                     np.array(n.get("rotation", [0, 0, 0, 1]), float),
                                     np.array(n.get("scale", [1, 1, 1]), float)))
    world = [None] * len(nodes)

    def w(i):
        if world[i] is None:
            world[i] = local[i] if parents[i] < 0 else w(parents[i]) @ local[i]
        return world[i]
    return np.array([w(i) for i in range(len(nodes))])


def fox_copy(out, prefix="rig:", rotate=None, scale=1.0, scale_if=None, keep_animations=False,
             as_matrix=False):
    """Write a copy of Fox: joints renamed ``prefix + name``, local rotations
    pre-multiplied by ``rotate[name] = (axis, degrees)``, joint translations
    times ``scale`` (for joints whose name passes ``scale_if``), inverse bind
    matrices recomputed from the new rest pose."""
    m = load(FOX)
    doc = copy.deepcopy(m.gltf)
    joints = set(int(j) for s in m.skins for j in s.joints)
    for j in joints:
        nd = doc["nodes"][j]
        name = nd.get("name", "")
        if rotate and name in rotate:
            ax, deg = rotate[name]
            nd["rotation"] = [float(x) for x in qmul(axis_angle_quat(ax, deg),
                                                       np.array(nd.get("rotation", [0, 0, 0, 1])))]
        if scale != 1.0 and (scale_if is None or scale_if(name)) and "translation" in nd:
            nd["translation"] = [float(x) * scale for x in nd["translation"]]
        nd["name"] = prefix + name
    world = _world(doc)
    if as_matrix:  # joints given by a matrix instead of TRS
        for j in joints:
            nd = doc["nodes"][j]
            local = compose_trs(np.array(nd.pop("translation", [0, 0, 0]), float),
                                np.array(nd.pop("rotation", [0, 0, 0, 1]), float),
                                np.array(nd.pop("scale", [1, 1, 1]), float))
            nd["matrix"] = [float(x) for x in local.T.reshape(-1)]
    buf = bytearray(m.buffers[0])
    reader = AccessorReader(m.gltf, m.buffers)
    for si, s in enumerate(doc["skins"]):
        acc = doc["accessors"][s["inverseBindMatrices"]]
        view = doc["bufferViews"][acc["bufferView"]]
        off = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
        ibm = np.linalg.inv(world[s["joints"]]).astype(np.float32)
        raw = ibm.transpose(0, 2, 1).reshape(-1).tobytes()  # column-major
        assert view.get("byteStride", 64) == 64
        buf[off:off + len(raw)] = raw
    if not keep_animations:
        doc.pop("animations", None)
    model = dataclasses.replace(m, gltf=doc, buffers=[bytes(buf)])
    write_model(model, str(out), {})
    return str(out)


def fox_walking_forward(out, cycles=3):
    """Fox whose Walk moves forward: the hips advance at the speed the planted
    hind feet slide back in the in-place walk (so they nearly stay put), over
    ``cycles`` repetitions of the cycle. Written as animation 1 ('Walk')."""
    from animbake.evaluate import Evaluation
    m = load(FOX)
    walk = m.clips[1]
    keys = walk.channels[0].times
    period = float(walk.end)
    ev = Evaluation.from_clip(m, walk, keys)
    # the hind feet (b_LeftFoot01_017, b_RightFoot01_021) while they are low
    feet = [m.rig.names.index("b_LeftFoot01_017"), m.rig.names.index("b_RightFoot01_021")]
    vz = []
    for f in feet:
        p = ev.world[:, f, :3, 3]
        low = p[:, 1] <= p[:, 1].min() + 3.0
        dz = np.gradient(p[:, 2], keys)
        vz.append(np.median(dz[low]))
    speed = -float(np.mean(vz))
    n = len(keys)
    times = np.concatenate([keys[:-1] + c * period for c in range(cycles)] + [keys[-1:] +
                                                                               (cycles - 1) * period])
    chans = []
    for ch in walk.channels:
        v = np.concatenate([ch.values[:-1]] * cycles + [ch.values[-1:]])
        if ch.path == "translation":
            v = v.copy()
            # world +z displacement in the hip's parent frame (b_Root_00 is rotated)
            par = int(m.rig.parents[ch.node])
            r = ev.world[0, par, :3, :3]
            v += (np.linalg.inv(r) @ np.array([0.0, 0.0, 1.0]))[None] * (speed * times)[:, None]
        chans.append(Channel(ch.node, ch.path, ch.interpolation, times.copy(), v, ch.sampler))
    write_model(m, str(out), {1: Clip(walk.name, 1, chans)})
    return str(out), speed
