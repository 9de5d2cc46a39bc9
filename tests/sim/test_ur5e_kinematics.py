"""The UR5e's kinematics (drake_vic.sim.ur5e_kinematics): the DH forward kinematics of the
TCP against the plant's own frames and Jacobian, the per-cycle scalar form against the
array form, and the inverse kinematics against the forward kinematics."""

import math

import numpy as np
import pytest

from drake_vic.sim import ur5e_kinematics as kin
from drake_vic.sim.station import AddWipingStation, StationConfig


def _quat_to_R(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


@pytest.fixture(scope="module")
def config():
    return StationConfig()


def test_fk_core_matches_the_plant(config):
    """ur5e_tcp_pose_twist (numpy DH) against the plant's tcp frame in base_link (the URDF's
    joint origins are written to the last bit, so they agree to rounding)."""
    from pydrake.multibody.tree import JacobianWrtVariable
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    handles = AddWipingStation(builder, config)
    plant = handles.plant
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = rng.uniform(-math.pi, math.pi, 6)
        v = rng.uniform(-1.0, 1.0, 6)
        plant.SetPositions(context, handles.arm, q)
        pose, twist = kin.ur5e_tcp_pose_twist(q, v)
        X_BT = plant.CalcRelativeTransform(context, handles.base_frame, handles.tcp_frame)
        np.testing.assert_allclose(pose[:3], X_BT.translation(), atol=1e-12)
        np.testing.assert_allclose(_quat_to_R(pose[3:]), X_BT.rotation().matrix(), atol=1e-12)
        R_B_tool0, p_B_tool0 = kin.ur5e_fk(q)
        X_B_tool0 = plant.CalcRelativeTransform(context, handles.base_frame,
                                                handles.tool0_frame)
        np.testing.assert_allclose(p_B_tool0, X_B_tool0.translation(), atol=1e-12)
        np.testing.assert_allclose(R_B_tool0, X_B_tool0.rotation().matrix(), atol=1e-12)
        J = plant.CalcJacobianSpatialVelocity(context, JacobianWrtVariable.kV,
                                              handles.tcp_frame, [0, 0, 0],
                                              handles.base_frame, handles.base_frame)
        columns = [plant.GetJointByName(n, handles.arm).velocity_start()
                   for n in kin.UR5E_JOINT_NAMES]
        V = J[:, columns] @ v  # (w, v)
        np.testing.assert_allclose(twist[:3], V[3:], atol=1e-12)
        np.testing.assert_allclose(twist[3:], V[:3], atol=1e-12)


def test_scalar_fk_matches_the_array_reference():
    # the per-cycle FK is written in scalars; the numpy DH chain is the readable reference
    rng = np.random.default_rng(11)
    for _ in range(200):
        q = rng.uniform(-2 * math.pi, 2 * math.pi, 6)
        v = rng.uniform(-2.0, 2.0, 6)
        for reference in (None, rng.normal(size=4)):
            pose, twist = kin.ur5e_tcp_pose_twist(q, v, reference)
            pose_ref, twist_ref = kin.ur5e_tcp_pose_twist_reference(q, v, reference)
            np.testing.assert_allclose(pose, pose_ref, atol=1e-14)
            np.testing.assert_allclose(twist, twist_ref, atol=1e-14)
            if reference is not None:
                assert pose[3:] @ reference >= 0.0
            else:
                assert pose[3] >= 0.0


def test_tool_offsets_are_the_contract():
    np.testing.assert_array_equal(kin.tcp_offset(), [0.0, 0.0, 0.16])
    np.testing.assert_array_equal(kin.X_tool0_handle().GetAsMatrix4(),
                                  [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.0735], [0, 0, 0, 1]])


@pytest.mark.parametrize("turn", [0.0, 0.4, 2.5])
def test_ik_reaches_what_the_fk_says(config, turn):
    # targets are FK poses of perturbed joints (reachable by construction), the guess the
    # initial joints: the solution's FK is the target; a rotation of ``turn`` rad of the
    # target about its own z (up to 2.5 rad, where a small-angle error would mislead)
    q0 = np.asarray(config.initial_joint_positions)
    rng = np.random.default_rng(int(10 * turn))
    for _ in range(3):
        q_target = q0 + rng.uniform(-0.2, 0.2, 6)
        q_target[5] += turn
        pose, _ = kin.ur5e_tcp_pose_twist(q_target, np.zeros(6))
        R_target = _quat_to_R(pose[3:])
        q = kin.solve_tcp_ik(pose[:3], R_target, q0)
        found, _ = kin.ur5e_tcp_pose_twist(q, np.zeros(6))
        np.testing.assert_allclose(found[:3], pose[:3], atol=1e-9)
        np.testing.assert_allclose(_quat_to_R(found[3:]), R_target, atol=1e-9)


def test_ik_raises_when_out_of_reach(config):
    with pytest.raises(RuntimeError, match="no convergence"):
        kin.solve_tcp_ik(np.array([3.0, 0.0, 0.0]), np.eye(3),
                         np.asarray(config.initial_joint_positions), max_iterations=20)
