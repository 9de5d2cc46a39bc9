"""The float quaternion helpers against a second method: rotation matrices (the product is
the composition of rotations, the error the rotation between them) and the axis-angle form
worked out by hand."""

import math

import numpy as np
import pytest

from drake_vic.control import pose_math as pm
from drake_vic.control import quaternion_floats as qf


def _random_unit(rng):
    q = rng.standard_normal(4)
    return q / np.linalg.norm(q)


def _R(q):
    return np.array(qf.to_rotation_rows(*q))


def _axis_angle(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.r_[math.cos(angle / 2), math.sin(angle / 2) * axis]


def test_product_composes_the_rotations_and_rows_round_trip():
    rng = np.random.default_rng(5)
    for _ in range(50):
        a, b = _random_unit(rng), _random_unit(rng)
        np.testing.assert_allclose(_R(qf.product(*a, *b)), _R(a) @ _R(b), atol=1e-14)
        q = qf.from_rotation_rows(_R(a).tolist())
        assert q[0] >= 0.0
        np.testing.assert_allclose(q, a if a[0] >= 0 else -a, atol=1e-14)
        q = qf.from_rotation_rows(_R(a).tolist(), reference=(-a).tolist())
        np.testing.assert_allclose(q, -a, atol=1e-14)


@pytest.mark.parametrize("angle", [0.0, 1e-13, 0.3, 2.0, math.pi - 1e-9])
def test_errors_are_the_shortest_rotation_by_hand(angle):
    # a = Exp(angle/2 * axis) b: the rotation from b to a is angle * axis, whichever sign
    # either quaternion has
    rng = np.random.default_rng(int(angle * 1000))
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    b = _random_unit(rng)
    a = np.array(qf.product(*_axis_angle(axis, angle), *b))
    for sa, sb in ((1, 1), (-1, 1), (1, -1)):
        r = np.array(qf.rotation_error(*(sa * a), *(sb * b)))
        np.testing.assert_allclose(r, angle * axis, atol=1e-12)
        np.testing.assert_allclose(qf.log_error(*(sa * a), *(sb * b)), 0.5 * angle * axis,
                                   atol=1e-12)
    np.testing.assert_allclose(qf.log_error(*b, *b), 0.0, atol=1e-15)
    assert qf.log_error(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("angle", [0.0, 1e-9, 0.4, 3.0])
def test_rotate_half_turns_by_the_rotation_vector(angle):
    rng = np.random.default_rng(2)
    b = _random_unit(rng)
    axis = np.array([-0.2, 0.9, 0.1]) / np.linalg.norm([-0.2, 0.9, 0.1])
    q = np.array(qf.rotate_half(*b, *(angle * axis)))
    assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
    # Exp(r/2) b turns b by |r| about r/|r|: R(q) = R(axis, angle) R(b)
    np.testing.assert_allclose(_R(q), _R(_axis_angle(axis, angle)) @ _R(b), atol=1e-14)


def test_float_helpers_equal_pose_math_also_at_small_angles():
    # the float forms of 2 Log(a conj(b)) (shortest rotation) and Exp(r / 2) q the fast
    # paths use, against pose_math's numpy forms, also in their small-angle branches

    rng = np.random.default_rng(21)
    for scale in (1.0, 1e-3, 1e-9, 1e-13, 0.0):
        for _ in range(50):
            a = pm.quat_normalize(rng.normal(size=4))
            b = pm.quat_normalize(a + scale * rng.normal(size=4)) if scale else a.copy()
            e = pm.quat_multiply(a, pm.quat_conjugate(b))
            want = 2.0 * pm.quat_log(e if e[0] >= 0.0 else -e)
            np.testing.assert_allclose(qf.rotation_error(*a, *b), want, rtol=1e-12, atol=1e-15)
            r = scale * rng.normal(size=3)
            want = pm.quat_normalize(pm.quat_multiply(pm.quat_exp(0.5 * r), b))
            np.testing.assert_allclose(qf.rotate_half(*b, *r), want, rtol=1e-15, atol=1e-15)
