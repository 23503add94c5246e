"""Interpolators against hand-computed values (glTF 2.0 Appendix C)."""

import math

import numpy as np
import pytest

from animbake.anim import interp

KEYS = np.array([1.0, 2.0, 4.0])
VALS = np.array([[0.0, 10.0], [2.0, 20.0], [6.0, 0.0]])


def test_step_before_at_between_after():
    t = np.array([0.0, 1.0, 1.5, 2.0, 3.999, 4.0, 9.0])
    got = interp.step(KEYS, VALS, t)
    want = [[0, 10], [0, 10], [0, 10], [2, 20], [2, 20], [6, 0], [6, 0]]
    np.testing.assert_array_equal(got, want, err_msg="STEP holds the last key at or before t")


def test_lerp_before_at_between_after():
    t = np.array([-5.0, 1.0, 1.25, 2.0, 3.0, 4.0, 100.0])
    got = interp.lerp(KEYS, VALS, t)
    want = [[0, 10], [0, 10], [0.5, 12.5], [2, 20], [4, 10], [6, 0], [6, 0]]
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12,
                               err_msg="LINEAR clamps outside, lerps inside")


def test_single_key_is_constant():
    k = np.array([0.5])
    v = np.array([[3.0, 4.0, 5.0]])
    for f in (interp.step, interp.lerp):
        np.testing.assert_array_equal(f(k, v, np.array([0.0, 0.5, 7.0])), np.repeat(v, 3, 0))
    c = np.array([[[9.0, 9, 9], [3.0, 4, 5], [9.0, 9, 9]]])
    np.testing.assert_array_equal(interp.hermite(k, c, np.array([0.0, 1.0])), np.repeat(v, 2, 0))


def _q(axis, deg):
    a = math.radians(deg) / 2
    ax = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.array([*(ax * math.sin(a)), math.cos(a)])


def _angle_z(q):
    return math.degrees(2 * math.atan2(q[2], q[3]))


def test_slerp_halfway_and_quarter():
    keys = np.array([0.0, 1.0])
    vals = np.stack([_q([0, 0, 1], 0), _q([0, 0, 1], 90)])
    got = interp.slerp(keys, vals, np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0]))
    angles = [_angle_z(q) for q in got]
    np.testing.assert_allclose(angles, [0, 0, 22.5, 45, 90, 90], atol=1e-9,
                               err_msg="slerp rotates at constant angular speed")
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-12)


def test_slerp_across_sign_flip_takes_shorter_arc():
    # 170 deg and -170 deg about z: the short way is 20 deg through 180.
    q0 = _q([0, 0, 1], 170)
    q1 = -_q([0, 0, 1], 190)  # same rotation as 190 deg, stored in the other hemisphere
    assert np.dot(q0, q1) < 0
    got = interp.slerp(np.array([0.0, 1.0]), np.stack([q0, q1]), np.array([0.5]))[0]
    # halfway on the short arc is 180 deg about z: (0, 0, +-1, 0)
    assert abs(abs(got[2]) - 1) < 1e-12 and abs(got[3]) < 1e-12, got


def test_slerp_nearly_equal_quaternions_uses_nlerp():
    q0 = _q([1, 0, 0], 10)
    q1 = _q([1, 0, 0], 10.001)
    got = interp.slerp(np.array([0.0, 1.0]), np.stack([q0, q1]), np.array([0.5]))[0]
    np.testing.assert_allclose(got, _q([1, 0, 0], 10.0005), atol=1e-9)


def test_hermite_scales_tangents_by_interval():
    # One dimension, keys at t=0 and t=2 (interval td = 2).
    # p(s) = (2s^3-3s^2+1) v0 + td (s^3-2s^2+s) b0 + (-2s^3+3s^2) v1 + td (s^3-s^2) a1
    keys = np.array([0.0, 2.0])
    vals = np.array([[[0.0], [1.0], [3.0]],    # a0 (unused), v0 = 1, b0 = 3
                     [[-1.0], [5.0], [0.0]]])  # a1 = -1, v1 = 5, b1 (unused)
    t = np.array([-1.0, 0.0, 0.5, 1.0, 2.0, 3.0])
    s = np.clip(t / 2, 0, 1)

    def p(s):
        return ((2 * s**3 - 3 * s**2 + 1) * 1 + 2 * (s**3 - 2 * s**2 + s) * 3
                + (-2 * s**3 + 3 * s**2) * 5 + 2 * (s**3 - s**2) * -1)

    got = interp.hermite(keys, vals, t)[:, 0]
    np.testing.assert_allclose(got, [p(x) for x in s], atol=1e-12)
    # by hand at s = 0.5: 0.5*1 + 2*0.125*3 + 0.5*5 + 2*(-0.125)*(-1) = 4.0
    assert got[3] == pytest.approx(4.0, abs=1e-12)
    assert got[1] == 1.0 and got[4] == 5.0, "the spline passes through its keys"


def test_hermite_rotation_is_normalised():
    keys = np.array([0.0, 1.0])
    z = np.zeros(4)
    vals = np.array([[z, _q([0, 1, 0], 0), z], [z, _q([0, 1, 0], 120), z]])
    got = interp.evaluate("CUBICSPLINE", "rotation", keys, vals, np.linspace(0, 1, 7))
    np.testing.assert_allclose(np.linalg.norm(got, axis=1), 1.0, atol=1e-12)


def test_evaluate_step_rotation_normalises():
    v = np.array([[0.0, 0.0, 0.0, 2.0]])
    got = interp.evaluate("STEP", "rotation", np.array([0.0]), v, np.array([0.0]))
    np.testing.assert_array_equal(got, [[0, 0, 0, 1]])


def test_locate_intervals():
    i, u = interp.locate(KEYS, np.array([0.0, 1.0, 1.5, 2.0, 4.0, 5.0]))
    np.testing.assert_array_equal(i, [0, 0, 0, 1, 1, 1])
    np.testing.assert_allclose(u, [0, 0, 0.5, 0, 1, 1])
