"""IK solvers on whole clips: two-bone (analytic, pole) and FABRIK chains."""

import numpy as np
import pytest

from animbake.ik import apply_two_bone, fabrik, two_bone_ik
from animbake.ik.geometry import rotation_between


def _leg(f, rng):
    root = rng.normal(size=(f, 3))
    d1 = rng.normal(size=(f, 3))
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 = rng.normal(size=(f, 3))
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    mid = root + 0.45 * d1
    end = mid + 0.4 * d2
    return root, mid, end


def test_two_bone_reaches_keeps_lengths_and_pole_side():
    rng = np.random.default_rng(1)
    f = 2000
    root, mid, end = _leg(f, rng)
    chain = 0.85
    # reachable targets: distance in (|l1 - l2|, l1 + l2)
    u = rng.normal(size=(f, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    target = root + u * rng.uniform(0.1, 0.84, size=(f, 1))
    pole = root + rng.normal(size=(f, 3))
    m2, e2 = two_bone_ik(root, mid, end, target, pole)
    miss = np.linalg.norm(e2 - target, axis=1).max()
    assert miss <= 1e-5 * chain, f"target missed by {miss:.3g}"
    l1 = np.abs(np.linalg.norm(m2 - root, axis=1) - 0.45).max()
    l2 = np.abs(np.linalg.norm(e2 - m2, axis=1) - 0.4).max()
    assert l1 <= 1e-6 and l2 <= 1e-6, f"bone lengths changed by {l1:.3g}, {l2:.3g}"
    # the knee is on the pole's side of the root-target line
    axis = target - root
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)

    def perp(p):
        v = p - root
        return v - np.einsum("ij,ij->i", v, axis)[:, None] * axis
    side = np.einsum("ij,ij->i", perp(m2), perp(pole))
    assert (side > 0).all(), f"{(side <= 0).sum()} knees on the wrong side of the pole"


def test_two_bone_unreachable_is_straight_toward_the_target():
    rng = np.random.default_rng(2)
    f = 500
    root, mid, end = _leg(f, rng)
    u = rng.normal(size=(f, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    target = root + u * rng.uniform(0.9, 5.0, size=(f, 1))
    m2, e2 = two_bone_ik(root, mid, end, target, mid)
    # straight: knee and ankle on the ray toward the target, chain fully extended
    assert np.allclose(m2, root + 0.45 * u, atol=1e-9)
    assert np.allclose(e2, root + 0.85 * u, atol=1e-9)


def test_apply_two_bone_rotates_joints_and_keeps_the_foot_orientation():
    # a leg along -y: hip at origin, knee at (0, -1, 0.1), ankle at (0, -2, 0)
    f = 3
    world = np.tile(np.eye(4), (f, 3, 1, 1))
    world[:, 1, :3, 3] = [0, -1, 0.1]
    world[:, 2, :3, 3] = [0, -2, 0]
    r = rotation_between(np.array([0, 0, 1.0]), np.array([0, 1.0, 1.0]))
    world[:, 2, :3, :3] = r
    target = np.array([[0, -1.5, 0.3]] * f)
    root, mid, end = (world[:, j, :3, 3] for j in range(3))
    m2, e2 = two_bone_ik(root, mid, end, target, mid + np.array([0, 0, 1.0]))
    local = apply_two_bone(world, np.tile(np.eye(4), (f, 1, 1)), (0, 1, 2), m2, e2)
    w0 = local[0]
    w1 = w0 @ local[1]
    w2 = w1 @ local[2]
    assert np.allclose(w1[:, :3, 3], m2, atol=1e-12)
    assert np.allclose(w2[:, :3, 3], target, atol=1e-12)
    assert np.allclose(w2[:, :3, :3], r, atol=1e-12), "the foot's world orientation is kept"


@pytest.mark.parametrize("n", [3, 5, 8])
def test_fabrik_reaches_and_keeps_lengths(n):
    rng = np.random.default_rng(n)
    f = 400
    steps = rng.normal(size=(f, n - 1, 3))
    lengths = rng.uniform(0.2, 1.0, size=(f, n - 1))
    steps *= (lengths / np.linalg.norm(steps, axis=2))[..., None]
    pts = np.concatenate([np.zeros((f, 1, 3)), np.cumsum(steps, 1)], 1)
    total = lengths.sum(1)
    u = rng.normal(size=(f, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    reach = rng.uniform(0.2, 1.3, size=f)          # some beyond the chain's length
    target = u * (reach * total)[:, None]
    out, it = fabrik(pts, target, iterations=1000, tolerance=1e-7)
    got = np.linalg.norm(np.diff(out, axis=1), axis=2)
    assert np.abs(got - lengths).max() <= 1e-6, "bone lengths changed"
    assert np.allclose(out[:, 0], 0), "the root stays"
    # reachable: between the folded reach (2 * longest - total) and the full length
    fold = np.maximum(0, 2 * lengths.max(1) - total)
    ok = (reach < 0.99) & (reach * total > fold + 0.01 * total)
    assert ok.sum() > f // 2
    miss = np.linalg.norm(out[ok, -1] - target[ok], axis=1)
    assert miss.max() <= 1e-5 * total[ok].max(), f"reachable targets missed by {miss.max():.3g}"
    far = reach > 1.0
    # unreachable: straight toward the target
    dirs = np.diff(out[far], axis=1)
    dirs /= np.linalg.norm(dirs, axis=2, keepdims=True)
    assert np.allclose(dirs, u[far][:, None], atol=1e-9)
    assert it <= 1000
