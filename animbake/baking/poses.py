"""Pose arrays: local TRS of animated nodes and world matrices of skin joints.

Input -> output example::

    Fox.glb --fps 30 -a Walk --poses walk.npz
    -> times                 (22,)           float64 seconds
       nodes                 (A,)            int32   animated node indices
       node_names            (A,)            str
       translation           (22, A, 3)      float32 local, per animated node
       rotation              (22, A, 4)      float32 local quaternion (x, y, z, w)
       scale                 (22, A, 3)      float32 local
       skin0_joints          (24,)           int32   node index of each joint
       skin0_joint_names     (24,)           str
       skin0_world           (22, 24, 4, 4)  float32 world matrices of the joints
       skin0_inverse_bind    (24, 4, 4)      float32
"""

from __future__ import annotations

import numpy as np

from ..evaluate import Evaluation


def pose_arrays(ev: Evaluation) -> dict[str, np.ndarray]:
    m = ev.model
    a = np.flatnonzero(ev.pose.animated).astype(np.int32)
    out: dict[str, np.ndarray] = {
        "times": ev.times,
        "nodes": a,
        "node_names": np.array([m.rig.names[i] for i in a], dtype=str),
        "translation": ev.pose.translation[:, a].astype(np.float32),
        "rotation": ev.pose.rotation[:, a].astype(np.float32),
        "scale": ev.pose.scale[:, a].astype(np.float32),
    }
    for s, skin in enumerate(m.skins):
        out[f"skin{s}_joints"] = skin.joints.astype(np.int32)
        out[f"skin{s}_joint_names"] = np.array([m.rig.names[j] for j in skin.joints], dtype=str)
        out[f"skin{s}_world"] = ev.world[:, skin.joints].astype(np.float32)
        out[f"skin{s}_inverse_bind"] = skin.inverse_bind.astype(np.float32)
    return out
