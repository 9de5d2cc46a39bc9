"""Properties of the shared quaternion / pose-error maths, checked against Drake's own
RotationMatrix / RollPitchYaw and against hand-worked values."""

import math

import numpy as np
import pytest

from drake_vic.control import pose_math as pm


def _random_quat(rng):
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_multiply_matches_drake():
    from pydrake.common.eigen_geometry import Quaternion

    rng = np.random.default_rng(1)
    for _ in range(50):
        a, b = _random_quat(rng), _random_quat(rng)
        expected = (Quaternion(a).multiply(Quaternion(b))).wxyz()
        np.testing.assert_allclose(pm.quat_multiply(a, b), expected, atol=1e-12)


def test_rotation_matches_drake():
    from pydrake.common.eigen_geometry import Quaternion
    from pydrake.math import RotationMatrix

    rng = np.random.default_rng(2)
    for _ in range(50):
        q = _random_quat(rng)
        np.testing.assert_allclose(
            pm.quat_to_rotation(q), RotationMatrix(Quaternion(q)).matrix(), atol=1e-12
        )


def test_log_is_half_rotation_vector():
    # A rotation of angle theta about unit axis u is q = (cos(theta/2), sin(theta/2) u);
    # the half-angle Log is (theta/2) u by hand.
    u = np.array([1.0, 2.0, -2.0]) / 3.0
    for theta in [1e-9, 0.1, 1.0, 3.0]:
        q = np.r_[math.cos(theta / 2), math.sin(theta / 2) * u]
        np.testing.assert_allclose(pm.quat_log(q), 0.5 * theta * u, atol=1e-12)
        np.testing.assert_allclose(pm.quat_exp(pm.quat_log(q)), q, atol=1e-12)


def test_pose_error_shortest_and_tcp_frame():
    # Measured TCP rotated 90 deg about base z; desired 10 deg more about the same axis.
    q = np.array([math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    a = math.radians(100) / 2
    qd = np.array([math.cos(a), 0, 0, math.sin(a)])
    pose = np.r_[0.1, 0.2, 0.3, q]
    pose_d = np.r_[0.1, 0.25, 0.3, -qd]  # opposite sign, same rotation
    e = pm.pose_error(pose_d, pose)
    np.testing.assert_allclose(e, [0, 0.05, 0, 0, 0, math.radians(10) / 2], atol=1e-12)
    # In the TCP frame (rotated +90 deg about z), base +y is TCP -x.
    e_t = pm.pose_error_tcp(pose_d, pose)
    np.testing.assert_allclose(e_t, [0.05, 0, 0, 0, 0, math.radians(10) / 2], atol=1e-12)


def test_twist_error_is_derivative_of_pose_error():
    # Finite difference of x_tilde along a motion vs the first-order formula.
    rng = np.random.default_rng(3)
    q0 = _random_quat(rng)
    pose = np.r_[rng.normal(size=3), q0]
    pose_d = pose.copy()
    v, w = rng.normal(size=3), rng.normal(size=3)
    dt = 1e-6
    pose2 = pose.copy()
    pose2[:3] += v * dt
    pose2[3:] = pm.quat_multiply(pm.quat_exp(0.5 * w * dt), q0)
    # desired still -> d(x_tilde)/dt in base frame = -(v, w/2) at zero error
    fd = (pm.pose_error(pose_d, pose2) - pm.pose_error(pose_d, pose)) / dt
    R = pm.quat_to_rotation(q0)
    expected_tcp = pm.twist_error_tcp(np.zeros(6), np.r_[v, w], pose)
    np.testing.assert_allclose(np.r_[R.T @ fd[:3], R.T @ fd[3:]], expected_tcp, atol=1e-5)


def test_same_hemisphere_and_unit_check():
    q = np.array([0.0, 1.0, 0.0, 0.0])
    np.testing.assert_array_equal(pm.quat_same_hemisphere(-q, q), q)
    with pytest.raises(ValueError, match="initial_pose"):
        pm.check_unit_quaternion([1.0, 0.1, 0, 0], "initial_pose")


def test_scalar_tcp_errors_match_the_array_functions():
    # tcp_errors is pose_error_tcp and twist_error_tcp in scalars, one rotation for both;
    # include the shortest-rotation flip (q_des on the far hemisphere) and zero error
    rng = np.random.default_rng(4)
    for i in range(300):
        q = _random_quat(rng)
        qd = _random_quat(rng) if i % 3 else q * (-1.0 if i % 2 else 1.0)
        pose = np.r_[rng.normal(size=3), q]
        pose_d = np.r_[rng.normal(size=3), qd]
        tw, tw_d = rng.normal(size=6), rng.normal(size=6)
        x, dx = pm.tcp_errors(pose_d, tw_d, pose, tw)
        np.testing.assert_allclose(x, pm.pose_error_tcp(pose_d, pose), atol=1e-13)
        np.testing.assert_allclose(dx, pm.twist_error_tcp(tw_d, tw, pose), atol=1e-13)


def test_rotation_to_quat_inverts_quat_to_rotation_at_every_angle():
    # random unit quaternions, and the branch-critical ones (angle pi about each axis)
    rng = np.random.default_rng(4)
    qs = list(rng.standard_normal((200, 4)))
    qs += [np.array(v, float) for v in ([0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [1, 0, 0, 0],
                                        [1e-9, 1, 1e-9, 0])]
    for q in qs:
        q = q / np.linalg.norm(q)
        q = q if q[0] >= 0 else -q
        got = pm.rotation_to_quat(pm.quat_to_rotation(q))
        # w >= 0 fixes the sign except at w = 0, where q and -q both qualify
        assert min(np.abs(got - q).max(), np.abs(got + q).max()) < 1e-12
        assert got[0] >= 0.0


def test_rotation_to_quat_takes_the_reference_hemisphere():
    q = np.array([0.1, 0.7, -0.3, 0.6])
    q /= np.linalg.norm(q)
    R = pm.quat_to_rotation(q)
    np.testing.assert_allclose(pm.rotation_to_quat(R, reference=-q), -q, atol=1e-12)
    np.testing.assert_allclose(pm.rotation_to_quat(R, reference=q), q, atol=1e-12)


def test_rotation_vector_matches_drake_at_every_angle():
    # small, general and near-pi angles about random axes: the rotation vector is Drake's
    # angle-axis (its angle in [0, pi]); at exactly pi either sign of the axis is right
    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RotationMatrix

    rng = np.random.default_rng(5)
    axes = [np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])]
    axes += [a / np.linalg.norm(a) for a in rng.normal(size=(6, 3))]
    for axis in axes:
        for angle in (0.0, 1e-9, 0.3, 2.0, math.pi - 1e-6, math.pi - 1e-3):
            R = RotationMatrix(AngleAxis(angle, axis)).matrix()
            np.testing.assert_allclose(pm.rotation_vector(R), axis * angle, rtol=0,
                                       atol=1e-9 if angle > 3.0 else 1e-15)
        rv = pm.rotation_vector(RotationMatrix(AngleAxis(math.pi, axis)).matrix())
        assert min(np.abs(rv - math.pi * axis).max(), np.abs(rv + math.pi * axis).max()) < 1e-7
    np.testing.assert_array_equal(pm.rotation_vector(np.eye(3)), np.zeros(3))


def test_quat_error_rotation_vector_is_twice_the_pose_error():
    # the float form against the array pose error (which takes the shortest rotation), and
    # by hand: a turn of 0.5 rad about z against the identity is (0, 0, 0.5); scale-free
    rng = np.random.default_rng(6)
    for _ in range(100):
        a, b = _random_quat(rng), _random_quat(rng)
        expected = 2.0 * pm.pose_error(np.r_[0.0, 0.0, 0.0, a], np.r_[0.0, 0.0, 0.0, b])[3:]
        np.testing.assert_allclose(pm.quat_error_rotation_vector(a, b), expected, atol=1e-14)
        np.testing.assert_allclose(pm.quat_error_rotation_vector(3.0 * a, -0.5 * b),
                                   expected, atol=1e-14)
    turn = (math.cos(0.25), 0.0, 0.0, math.sin(0.25))
    np.testing.assert_allclose(pm.quat_error_rotation_vector(turn, (1.0, 0.0, 0.0, 0.0)),
                               (0.0, 0.0, 0.5), atol=1e-15)
    assert pm.quat_error_rotation_vector(turn, turn) == (0.0, 0.0, 0.0)


def test_rpy_to_rotation_matches_drake():
    from pydrake.math import RollPitchYaw, RotationMatrix

    rng = np.random.default_rng(7)
    for rpy in [(0.0, 0.0, 0.0), (math.pi, 0.0, 0.0)] + list(rng.uniform(-4, 4, (50, 3))):
        np.testing.assert_allclose(pm.rpy_to_rotation(rpy),
                                   RotationMatrix(RollPitchYaw(rpy)).matrix(), atol=1e-15)
    # a quarter turn about x alone, by hand: y -> z
    np.testing.assert_allclose(pm.rpy_to_rotation((math.pi / 2, 0.0, 0.0)) @ [0, 1, 0],
                               [0, 0, 1], atol=1e-16)


def test_pose_features_make_a_small_rotation_a_distance_at_the_lever_arm():
    # a pose turned by a small angle a about z, its position unchanged: the feature
    # distance is a x L (the arc at the lever arm), to second order in a
    a, length = 1e-3, 0.25
    q0 = np.array([1.0, 0.0, 0.0, 0.0])
    q1 = np.array([math.cos(a / 2), 0.0, 0.0, math.sin(a / 2)])
    p = np.array([0.3, -0.1, 0.2])
    scale = pm.pose_feature_scale(length)
    distance = np.linalg.norm((np.r_[p, q1] - np.r_[p, q0]) * scale)
    assert distance == pytest.approx(a * length, rel=1e-6)
    # and a translation counts in metres
    moved = np.r_[p + [0.0, 0.004, 0.003], q0]
    assert np.linalg.norm((moved - np.r_[p, q0]) * scale) == pytest.approx(0.005, rel=1e-12)
