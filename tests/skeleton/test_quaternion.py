"""The one quaternion module (animbake.quaternion): xyzw order, exact values on
small cases, and its place as a leaf."""

import ast
import math
import pathlib

import numpy as np

import animbake
from animbake import quaternion as Q

S = math.sqrt(0.5)


def test_quat_to_matrix_is_xyzw_and_acts_on_column_vectors():
    qz90 = np.array([0.0, 0.0, S, S])  # 90 deg about +z, w last (glTF 3.5.2)
    m = Q.quat_to_matrix(qz90)
    assert m.shape == (3, 3) and m.dtype == np.float64
    np.testing.assert_allclose(m @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15,
                               err_msg="+x must turn to +y under 90 deg about +z")
    # any non-zero length: normalised inside
    np.testing.assert_array_equal(Q.quat_to_matrix(qz90 * 4.0), m)
    np.testing.assert_array_equal(Q.quat_to_matrix(np.zeros(4)), np.eye(3),
                                  err_msg="a zero quaternion gives the identity")


def test_matrix_to_quat_round_trip_with_non_negative_w():
    rng = np.random.default_rng(7)
    q = rng.normal(size=(200, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    back = Q.matrix_to_quat(Q.quat_to_matrix(q))
    assert back.shape == (200, 4) and (back[:, 3] >= 0).all(), "w >= 0 by convention"
    np.testing.assert_allclose(back, q * np.sign(q[:, 3:4]), atol=1e-12)
    # a half turn about x: w = 0, the x branch of the stable choice
    np.testing.assert_allclose(Q.matrix_to_quat(np.diag([1.0, -1.0, -1.0])), [1, 0, 0, 0],
                               atol=1e-15)


def test_qmul_composes_like_the_matrices():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(2, 50, 4))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    np.testing.assert_allclose(Q.quat_to_matrix(Q.qmul(a, b)),
                               Q.quat_to_matrix(a) @ Q.quat_to_matrix(b), atol=1e-12,
                               err_msg="R(a b) must be R(a) R(b): b applied first")
    ident = np.array([0.0, 0.0, 0.0, 1.0])
    np.testing.assert_array_equal(Q.qmul(ident, a), a)


def test_slerp_pairs_shorter_arc_and_midpoint():
    q0 = np.array([[0.0, 0.0, 0.0, 1.0]])
    q1 = np.array([[0.0, 0.0, -S, -S]])  # +90 deg about z, on the far hemisphere
    mid = Q.slerp_pairs(q0, q1, np.array([0.5]))
    a = math.radians(45) / 2
    np.testing.assert_allclose(mid, [[0.0, 0.0, math.sin(a), math.cos(a)]], atol=1e-15,
                               err_msg="slerp must take the shorter arc (Appendix C)")
    np.testing.assert_array_equal(Q.slerp_pairs(q0, q1, np.array([0.0])), q0)


def test_rotation_angle_either_hemisphere():
    q = np.array([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, 1.0]])
    r = np.array([[0.0, 0.0, S, S], [0.0, 0.0, -S, -S]])
    np.testing.assert_allclose(Q.rotation_angle(q, r), [math.pi / 2] * 2, rtol=1e-15)
    np.testing.assert_array_equal(Q.rotation_angle(q, -q), [0.0, 0.0])


def test_hemisphere_continuous_flips_onto_the_previous_key():
    q = np.array([[0, 0, 0, 1], [0, 0, 0, -1], [0, 0, S, -S], [0, 0, 1, 0]], np.float32)
    got = Q.hemisphere_continuous(q)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, np.array([[0, 0, 0, 1], [0, 0, 0, 1],
                                                 [0, 0, -S, S], [0, 0, -1, 0]], np.float32))
    assert (np.einsum("ij,ij->i", got[1:], got[:-1]) >= 0).all()


def test_the_module_is_a_leaf():
    """numpy and animbake.defaults only (itself importing nothing of animbake)."""
    root = pathlib.Path(animbake.__file__).parent
    for name, allowed in (("quaternion.py", {"__future__", "numpy", "defaults"}),
                          ("defaults.py", {"__future__"})):
        tree = ast.parse((root / name).read_text())
        got = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                got |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                got |= {node.module.split(".")[0]} if node.level == 0 else \
                    {a.name for a in node.names}
        assert got <= allowed, f"{name} imports {sorted(got - allowed)}"
