"""World matrices from the root down, on rigs built in code."""

import math

import numpy as np

from animbake.anim.sample import pose_clip
from animbake.evaluate import Evaluation
from animbake.io import load
from animbake.skeleton.transforms import compose_trs
from animbake.oracles.world import local_matrices, world_from_local
from gltfbuild import Builder, triangle_mesh
from animbake.skin.deformer import deform


def _qz(deg):
    a = math.radians(deg) / 2
    return [0.0, 0.0, math.sin(a), math.cos(a)]


def revolver(tmp_path):
    """A mechanism animated by its node hierarchy alone (no skin).

        0 body        (translation (10, 0, 0), moves +x by 2 over 1 s)
        ├── 1 cylinder (at (0, 1, 0) in body space; rotates 0 -> 90 deg about z)
        │   └── 3 chamber (at (1, 0, 0) in cylinder space; a rigid mesh)
        └── 2 hammer   (at (-1, 1, 0); slides -x by 0.5, STEP at t = 0.5)

    Nodes are listed children-first in the file (3 before 1) to check the
    parents-first ordering done at load time.
    """
    b = Builder()
    mesh = triangle_mesh(b, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    b.doc["nodes"] = [
        {"name": "body", "children": [1, 2], "translation": [10, 0, 0]},
        {"name": "cylinder", "children": [3], "translation": [0, 1, 0]},
        {"name": "hammer", "translation": [-1, 1, 0]},
        {"name": "chamber", "translation": [1, 0, 0], "mesh": mesh},
    ]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([
        (0, "translation", [0, 1], [[10, 0, 0], [12, 0, 0]], "LINEAR"),
        (1, "rotation", [0, 1], [_qz(0), _qz(90)], "LINEAR"),
        (2, "translation", [0, 0.5], [[-1, 1, 0], [-1.5, 1, 0]], "STEP"),
    ])
    return load(b.save(tmp_path / "revolver.gltf"))


def test_parents_first_order(tmp_path):
    m = revolver(tmp_path)
    pos = {int(n): i for i, n in enumerate(m.rig.order)}
    for n, p in enumerate(m.rig.parents):
        if p >= 0:
            assert pos[p] < pos[n], f"parent {p} must come before child {n}"


def test_mechanism_world_positions(tmp_path):
    m = revolver(tmp_path)
    times = np.array([-1.0, 0.0, 0.5, 1.0, 2.0])  # before, at, between, at last, after
    pose = pose_clip(m, m.clips[0], times)
    world = world_from_local(m.rig, local_matrices(m.rig, pose))
    origin = world[:, :, :3, 3]
    # body: 10 -> 12 along x
    np.testing.assert_allclose(origin[:, 0], [[10, 0, 0], [10, 0, 0], [11, 0, 0],
                                              [12, 0, 0], [12, 0, 0]], atol=1e-12)
    # cylinder rides on the body, one unit up
    np.testing.assert_allclose(origin[:, 1], origin[:, 0] + [0, 1, 0], atol=1e-12)
    # chamber: cylinder + R_z(angle) * (1, 0, 0); angle 0, 0, 45, 90, 90
    ang = np.radians([0, 0, 45, 90, 90])
    want = origin[:, 1] + np.stack([np.cos(ang), np.sin(ang), 0 * ang], 1)
    np.testing.assert_allclose(origin[:, 3], want, atol=1e-12,
                               err_msg="a moving parent carries its children")
    # hammer: STEP switches at t = 0.5 exactly
    np.testing.assert_allclose(origin[:, 2, 0] - origin[:, 0, 0], [-1, -1, -1.5, -1.5, -1.5])


def test_rigid_mesh_follows_its_node(tmp_path):
    m = revolver(tmp_path)
    ev = Evaluation.create(m, "0", np.array([1.0]))
    (inst,) = ev.instances
    assert inst.node == 3
    p = deform(ev, inst)[0].positions[0]
    # at t = 1: chamber origin (12, 2, 0), rotated 90 deg: local x -> world y
    np.testing.assert_allclose(p, [[12, 2, 0], [12, 3, 0], [11, 2, 0]], atol=1e-5)


def test_animated_mesh_node_inside_skeleton(tmp_path):
    """A mesh whose own node is animated, under an animated parent.

        0 root (scale 2)
        └── 1 arm (mesh; translation animated (0,0,0) -> (0,0,1), rotation rest)
    """
    b = Builder()
    mesh = triangle_mesh(b, [[1, 0, 0], [0, 1, 0], [0, 0, 0]])
    b.doc["nodes"] = [{"children": [1], "scale": [2, 2, 2]}, {"mesh": mesh}]
    b.doc["scenes"] = [{"nodes": [0]}]
    b.animation([(1, "translation", [0, 1], [[0, 0, 0], [0, 0, 1]], "LINEAR")])
    m = load(b.save(tmp_path / "m.glb"))
    ev = Evaluation.create(m, "0", np.array([0.5]))
    p = deform(ev, ev.instances[0])[0].positions[0]
    np.testing.assert_allclose(p, [[2, 0, 1], [0, 2, 1], [0, 0, 1]], atol=1e-6)


def test_matrix_nodes_keep_exact_matrix(tmp_path):
    # 0 (matrix with shear, not expressible as TRS) -> 1 (TRS)
    shear = np.eye(4)
    shear[0, 1] = 0.5
    b = Builder()
    b.doc["nodes"] = [{"children": [1], "matrix": shear.T.reshape(-1).tolist()},
                      {"translation": [0, 2, 0]}]
    m = load(b.save(tmp_path / "m.gltf"))
    pose = pose_clip(m, None, np.array([0.0]))
    world = world_from_local(m.rig, local_matrices(m.rig, pose))
    np.testing.assert_allclose(world[0, 0], shear)
    np.testing.assert_allclose(world[0, 1, :3, 3], [1, 2, 0])


def test_world_equals_chain_product_random():
    from animbake.model import Rig
    rng = np.random.default_rng(1)
    n = 12
    parents = np.array([-1, 0, 0, 1, 3, 3, 2, -1, 7, 8, 4, 10], np.int32)
    t = rng.normal(size=(4, n, 3))
    q = rng.normal(size=(4, n, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    s = rng.uniform(0.5, 2, size=(4, n, 3))
    local = compose_trs(t, q, s)
    rig = Rig(names=[""] * n, parents=parents, order=np.array([0, 1, 2, 3, 4, 5, 6, 7, 8, 9,
                                                               10, 11], np.int32),
              translation=t[0], rotation=q[0], scale=s[0], matrix=local[0],
              has_matrix=np.zeros(n, bool))
    world = world_from_local(rig, local)
    for f in range(4):
        for i in range(n):
            m, j = np.eye(4), i
            while j >= 0:
                m = local[f, j] @ m
                j = parents[j]
            np.testing.assert_allclose(world[f, i], m, atol=1e-10)


def test_depth_levels_group_nodes_by_depth():
    from animbake.oracles.world import depth_levels
    #   0      5
    #   ├─1    └─6
    #   │ └─2
    #   │   └─7
    #   └─3
    #     └─4
    parents = np.array([-1, 0, 1, 0, 3, -1, 5, 2])
    assert [lv.tolist() for lv in depth_levels(parents)] == [[0, 5], [1, 3, 6], [2, 4], [7]]
    assert depth_levels(np.zeros(0, int)) == []


def test_depth_levels_match_a_walk_on_random_forests():
    from animbake.oracles.world import depth_levels
    rng = np.random.default_rng(3)
    for n in (1, 2, 50, 5000):
        parents = np.array([-1 if (i == 0 or rng.random() < 0.05) else rng.integers(0, i)
                            for i in range(n)])
        depth = np.zeros(n, int)
        for i in range(n):  # parents have smaller indices here
            depth[i] = 0 if parents[i] < 0 else depth[parents[i]] + 1
        levels = depth_levels(parents)
        assert sum(lv.size for lv in levels) == n
        for d, lv in enumerate(levels):
            assert (depth[lv] == d).all(), f"n={n}: level {d}"


def test_world_matrices_by_level_equal_the_per_node_product():
    # a random forest, listed in random order, random local matrices
    rng = np.random.default_rng(5)
    n, f = 300, 4
    perm = rng.permutation(n)
    par_sorted = [-1 if (i == 0 or rng.random() < 0.1) else int(rng.integers(0, i))
                  for i in range(n)]
    parents = np.full(n, -1)
    for i, p in enumerate(par_sorted):
        parents[perm[i]] = -1 if p < 0 else perm[p]
    local = np.tile(np.eye(4), (f, n, 1, 1))
    local[..., :3, :] = rng.normal(size=(f, n, 3, 4)) * 0.5
    from animbake.model import Rig
    rig = Rig(names=[""] * n, parents=parents.astype(np.int32), order=np.zeros(n, np.int32),
              translation=np.zeros((n, 3)), rotation=np.zeros((n, 4)), scale=np.ones((n, 3)),
              matrix=np.tile(np.eye(4), (n, 1, 1)), has_matrix=np.zeros(n, bool))
    world = world_from_local(rig, local)
    for i in range(n):
        chain, k = [], i
        while k >= 0:
            chain.append(k)
            k = parents[k]
        expect = np.tile(np.eye(4), (f, 1, 1))
        for k in reversed(chain):
            expect = expect @ local[:, k]
        np.testing.assert_allclose(world[:, i], expect, rtol=1e-10, atol=1e-10,
                                   err_msg=f"node {i}")
