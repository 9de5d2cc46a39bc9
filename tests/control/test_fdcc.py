"""Tests of FDCC: the readable core (drake_vic.control.fdcc_core) by hand, its fast path
(drake_vic.control._fdcc_fast) against it, the virtual arm (drake_vic.control.virtual_arm),
the LeafSystem (drake_vic.control.fdcc) against the core, and closed loops (bare UR5e
harness, wiping station)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from fdcc_harness import (
    DT,
    K_AM,
    K_MIN,
    Q_START,
    BareArmHarness,
    StationHarness,
    damping_for,
    station_available,
    tcp_pose_from,
)
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import Simulator

from drake_vic.config_util import ConfigError
from drake_vic.control._fdcc_fast import (
    FDCCFastCore,
    _tcp_errors_floats,
    _wrench_to_base_floats,
)
from drake_vic.control.fast_paths import fast_paths
from drake_vic.control.fdcc import FDCC
from drake_vic.control.fdcc_core import STATE_LAYOUT, FDCCConfig, FDCCCore
from drake_vic.control.virtual_arm import VirtualArm
from drake_vic.control.pose_math import (
    pose_error_tcp,
    quat_multiply,
    quat_to_rotation,
    rotation_to_quat,
    twist_error_tcp,
)

CFG = FDCCConfig()
L = STATE_LAYOUT
LOWER = np.array(CFG.joint_position_lower)
UPPER = np.array(CFG.joint_position_upper)


@pytest.fixture(scope="module")
def arm():
    return VirtualArm()


def assert_commands_safe(q_cmd: np.ndarray, config: FDCCConfig = CFG) -> None:
    """Every cycle's command finite, within the joint limits, steps bounded."""
    assert np.all(np.isfinite(q_cmd))
    assert np.all(q_cmd >= np.array(config.joint_position_lower) - 1e-12)
    assert np.all(q_cmd <= np.array(config.joint_position_upper) + 1e-12)
    steps = np.abs(np.diff(q_cmd, axis=0))
    assert steps.max() <= config.max_command_step + 1e-12
    # The virtual velocity limit bounds the step too: |dq| <= v_max dt.
    assert steps.max() <= max(config.joint_velocity_limit) * DT + 1e-9


# ---------------------------------------------------------------- configuration


def test_default_config_is_valid_and_fzi_like():
    CFG.validate()
    assert CFG.link_mass == 0.1 and CFG.end_mass == 1.0  # FZI's virtual model
    assert CFG.joint_position_upper[2] == pytest.approx(math.pi)
    assert CFG.joint_position_upper[0] == pytest.approx(2 * math.pi)
    assert CFG.tcp_offset_xyz == [0.0, 0.0, 0.16]


@pytest.mark.parametrize(
    "field, value",
    [
        ("link_mass", 0.0),
        ("velocity_damping", 0.0),
        ("velocity_damping", 1.5),
        ("joint_velocity_limit", [1.0] * 5),
        ("joint_position_lower", [7.0] * 6),
        ("max_command_step", -1.0),
        ("tcp_offset_xyz", [0.0, float("nan"), 0.0]),
        ("deadband_force", -0.1),
        ("tcp_speed_limit", -0.5),
        ("tcp_angular_speed_limit", float("nan")),
    ],
)
def test_config_rejects_out_of_range(field, value):
    cfg = FDCCConfig(**{field: value})
    with pytest.raises(ConfigError, match=field.split("_")[0]):
        cfg.validate()
    with pytest.raises(ConfigError):
        FDCC(config=cfg)


def test_config_loads_from_yaml():
    from drake_vic.config_util import load_config

    cfg = load_config(FDCCConfig, data="end_mass: 2.0\nerror_scale: 0.5\n"
                      "tcp_offset_xyz: [0.0, 0.0, 0.2]\n")
    assert cfg.end_mass == 2.0 and cfg.error_scale == 0.5 and cfg.tcp_offset_xyz == [0, 0, 0.2]
    with pytest.raises(ConfigError, match="velocity_damping"):
        load_config(FDCCConfig, data="velocity_damping: 2.0\n")


# ---------------------------------------------------------------- Drake-free pieces


def _tcp_errors_fast(pose_desired, p_BT, R_BT, twist_desired, twist):
    """The fast path's float form of the errors on arrays."""
    e, de = _tcp_errors_floats(pose_desired.tolist(), p_BT.tolist(), R_BT.tolist(),
                               twist_desired.tolist(), twist.tolist())
    return np.array(e), np.array(de)


def test_rotation_to_quat_matches_drake():
    rng = np.random.default_rng(1)
    cases = [RotationMatrix(RollPitchYaw(rng.uniform(-3, 3, 3))) for _ in range(50)]
    cases += [RotationMatrix.MakeXRotation(math.pi), RotationMatrix.MakeZRotation(math.pi),
              RotationMatrix(quat_to_rotation(np.array([0.0, -1, -1, 0]) / math.sqrt(2)))]
    for R in cases:
        q = rotation_to_quat(R.matrix())
        q_ref = R.ToQuaternion().wxyz()
        assert abs(abs(np.dot(q, q_ref)) - 1.0) < 1e-12
        np.testing.assert_allclose(quat_to_rotation(q), R.matrix(), atol=1e-12)
        assert q[0] >= 0.0


def test_fast_tcp_errors_match_pose_math():
    # the fast path's errors from R_BT equal pose_math's array functions of the quaternion
    rng = np.random.default_rng(5)
    for k in range(200):
        R = RotationMatrix(RollPitchYaw(rng.uniform(-3, 3, 3))).matrix()
        p = rng.normal(size=3)
        q = rotation_to_quat(R)
        pd = np.empty(7)
        pd[:3] = p + rng.normal(scale=0.1, size=3)
        qd = rng.normal(size=4) if k % 3 else q + 1e-9 * rng.normal(size=4)
        pd[3:] = qd / np.linalg.norm(qd) * (-1 if k % 2 else 1)  # both signs
        tw_d, tw = rng.normal(size=6), rng.normal(size=6)
        e, de = _tcp_errors_fast(pd, p, R, tw_d, tw)
        pose = np.concatenate([p, q])
        np.testing.assert_allclose(e, pose_error_tcp(pd, pose), atol=1e-12)
        np.testing.assert_allclose(de, twist_error_tcp(tw_d, tw, pose), atol=1e-12)


def _tcp_errors_matmul(pose_desired, p_BT, R_BT, twist_desired, twist):
    """The fast path's errors with the rotations as matrix products (and the products'
    magnitudes returned with them)."""
    qw, qx, qy, qz = rotation_to_quat(R_BT).tolist()
    aw, ax, ay, az = pose_desired[3:].tolist()
    w = aw * qw + ax * qx + ay * qy + az * qz
    x = -aw * qx + ax * qw - ay * qz + az * qy
    y = -aw * qy + ax * qz + ay * qw - az * qx
    z = -aw * qz - ax * qy + ay * qx + az * qw
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    s = math.atan2(n, w) / n if n > 1e-12 else (1.0 / w if w > 1e-12 else 0.0)
    v = np.array([x, y, z])
    E = np.array([pose_desired[:3] - p_BT, s * v])
    dV = (twist_desired - twist).reshape(2, 3)
    dx = (dV @ R_BT).reshape(6)
    dx[3:] *= 0.5
    return (E @ R_BT).reshape(6), dx, np.abs(E) @ np.abs(R_BT), np.abs(dV) @ np.abs(R_BT)


def test_float_rotations_equal_matrix_products_to_rounding():
    # the fast path's errors and wrench rotation are written in floats; against the
    # matrix-product form they may differ only by the rounding of a 3-term dot product,
    # bounded by 3 eps sum_k |a_k| |b_k| (BLAS may fuse multiply-adds, the floats do not).
    rng = np.random.default_rng(11)
    eps = np.finfo(float).eps
    for k in range(300):
        R = RotationMatrix(RollPitchYaw(rng.uniform(-3, 3, 3))).matrix()
        p = rng.normal(size=3)
        pd = np.empty(7)
        pd[:3] = p + rng.normal(scale=0.1, size=3)
        qd = rng.normal(size=4)
        pd[3:] = qd / np.linalg.norm(qd)
        tw_d, tw = rng.normal(size=6), rng.normal(size=6)
        e, de = _tcp_errors_fast(pd, p, R, tw_d, tw)
        e_ref, de_ref, e_mag, de_mag = _tcp_errors_matmul(pd, p, R, tw_d, tw)
        assert np.all(np.abs(e - e_ref) <= 3 * eps * e_mag.reshape(6) + 1e-300)
        de_mag = de_mag.reshape(6)
        de_mag[3:] *= 0.5
        assert np.all(np.abs(de - de_ref) <= 3 * eps * de_mag + 1e-300)
        f = rng.normal(scale=10.0, size=6)
        f_ref = (f.reshape(2, 3) @ R.T).reshape(6)
        f_mag = (np.abs(f).reshape(2, 3) @ np.abs(R).T).reshape(6)
        assert np.all(np.abs(_wrench_to_base_floats(R.tolist(), f.tolist()) - f_ref) <= 3 * eps * f_mag)


def test_tcp_pose_equals_matrix_products_to_rounding():
    # VirtualArm.tcp_pose composes tool0's pose with the TCP offset in floats; against the
    # previous matrix-product form: the rounding of 3-term dot products only.
    rng = np.random.default_rng(12)
    eps = np.finfo(float).eps
    arm = VirtualArm(config=FDCCConfig(tcp_offset_xyz=[0.01, -0.02, 0.16],
                                       tcp_offset_rpy=[0.3, -0.2, 0.1]))
    X_0T = RigidTransform(RollPitchYaw(0.3, -0.2, 0.1), [0.01, -0.02, 0.16])
    R_0T, p_0T = X_0T.rotation().matrix(), X_0T.translation()
    for _ in range(50):
        arm.set_positions(rng.uniform(-3, 3, 6))
        p, R = arm.tcp_pose()
        M = arm.plant.CalcRelativeTransform(
            arm.context, arm.plant.GetFrameByName("base_link"),
            arm.plant.GetFrameByName("tool0")).GetAsMatrix34()
        R_B0 = M[:, :3]
        p_ref, R_ref = M[:, 3] + R_B0 @ p_0T, R_B0 @ R_0T
        assert np.all(np.abs(R - R_ref) <= 3 * eps * (np.abs(R_B0) @ np.abs(R_0T)))
        p_mag = np.abs(M[:, 3]) + np.abs(R_B0) @ np.abs(p_0T)
        assert np.all(np.abs(p - p_ref) <= 4 * eps * p_mag)


class _PointArm:
    """A stand-in virtual arm, Drake-free: J = I (each joint moves the TCP along one axis
    of B) and H_v = diag(m)."""

    def __init__(self, m):
        self.m = np.asarray(m, float)
        self.q = None

    def set_positions(self, q):
        self.q = np.array(q, float)

    def jacobian(self):
        return np.eye(6)

    def mass_matrix(self):
        return np.diag(self.m)


def test_impedance_wrench_by_hand():
    core = FDCCCore(_PointArm(np.ones(6)), FDCCConfig(), DT)
    x_tilde = np.array([0.01, -0.02, 0.1, 0.1, 0.0, -0.3])
    dx_tilde = np.array([0.1, 0.0, 0.0, 0.0, 0.5, 0.0])
    K = np.array([600.0, 600.0, -5.0, 60.0, 60.0, 70.0])  # a negative entry is taken as 0
    D = np.array([10.0, 10.0, 10.0, 1.0, 1.0, 1.0])
    # 600 0.01 + 10 0.1 = 7 N; -12 N; 0; 6 N m; 0.5 N m; -21 N m clipped at -10 N m
    np.testing.assert_allclose(core.impedance_wrench(x_tilde, dx_tilde, K, D),
                               [7.0, -12.0, 0.0, 6.0, 0.5, -10.0], rtol=1e-15)
    cfg = FDCCConfig(wrench_min=[-1.0] * 6, wrench_max=[5.0] * 6)
    core = FDCCCore(_PointArm(np.ones(6)), cfg, DT)
    np.testing.assert_allclose(core.impedance_wrench(x_tilde, dx_tilde, K, D),
                               [5.0, -1.0, 0.0, 5.0, 0.5, -1.0], rtol=1e-15)


def test_integrate_virtual_arm_by_hand():
    # J = I, H_v = diag(m), R_BT a rotation about z by 90 deg: f_B = (R f, R tau),
    # q_ddot = f_B / m, v1 = 0.99 (v0 + dt q_ddot), q1 = q0 + dt v1 (semi-implicit Euler)
    m = np.array([1.0, 2.0, 4.0, 0.5, 0.5, 0.25])
    core = FDCCCore(_PointArm(m), FDCCConfig(), DT)
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    f_net = np.array([1.0, 2.0, 3.0, 0.1, 0.3, -0.2])
    f_B = np.array([-2.0, 1.0, 3.0, -0.3, 0.1, -0.2])
    q0, v0 = np.full(6, 0.5), np.array([0.01, -0.01, 0.01, 0.02, -0.02, 0.02])
    q, v = core.integrate_virtual_arm(q0, v0, f_net, R, q0, q0)
    v1 = 0.99 * (v0 + DT * f_B / m)
    np.testing.assert_allclose(v, v1, rtol=1e-14)
    np.testing.assert_allclose(q, q0 + DT * v1, rtol=1e-14)
    # the wind-up guard: joint 5 measured 1 mrad behind, led by at most 0.1 mrad
    cfg = FDCCConfig(max_tracking_error=1e-4)
    core = FDCCCore(_PointArm(m), cfg, DT)
    q_measured = q0 - np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1e-3])
    q, v = core.integrate_virtual_arm(q0, v0, f_net, R, q_measured, q0)
    assert np.all(np.abs(DT * v1) < 1e-4)  # the others lead by less
    np.testing.assert_allclose(q[:5], (q0 + DT * v1)[:5], rtol=1e-14)
    assert q[5] == q_measured[5] + 1e-4 and v[5] == 0.0
    # the command step: every joint moves 1e-6 rad, the virtual arm with it
    core = FDCCCore(_PointArm(m), FDCCConfig(max_command_step=1e-6), DT)
    q, v = core.integrate_virtual_arm(q0, v0, f_net, R, q0, q0)
    assert np.all(np.abs(DT * v1) > 1e-6)
    np.testing.assert_allclose(q, q0 + 1e-6 * np.sign(v1), rtol=1e-15)
    np.testing.assert_allclose(v, (q - q0) / DT, rtol=1e-15)


# ---------------------------------------------------------------- virtual arm


def test_tcp_pose_and_jacobian_match_drake_frames(arm):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.multibody.tree import FixedOffsetFrame

    from drake_vic.paths import model_path

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(model_path("ur5e.urdf")))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    tcp = plant.AddFrame(FixedOffsetFrame("tcp", plant.GetFrameByName("tool0"),
                                          RigidTransform([0.0, 0.0, 0.16])))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(2)
    for _ in range(5):
        q = rng.uniform(-2, 2, 6)
        plant.SetPositions(ctx, q)
        X = tcp.CalcPoseInWorld(ctx)
        arm.set_positions(q)
        p, R = arm.tcp_pose()
        np.testing.assert_allclose(p, X.translation(), atol=1e-12)
        np.testing.assert_allclose(R, X.rotation().matrix(), atol=1e-12)
        # Jacobian, translation rows first, against central differences of the pose.
        J = arm.jacobian().copy()
        eps = 1e-6
        for i in range(6):
            dq = np.zeros(6)
            dq[i] = eps
            arm.set_positions(q + dq)
            p1, R1 = arm.tcp_pose()
            arm.set_positions(q - dq)
            p0, R0 = arm.tcp_pose()
            np.testing.assert_allclose(J[:3, i], (p1 - p0) / (2 * eps), atol=1e-7)
            W = (R1 - R0) / (2 * eps) @ R.T  # skew(omega)
            np.testing.assert_allclose(J[3:, i], [W[2, 1], W[0, 2], W[1, 0]], atol=1e-7)


def test_virtual_mass_matrix_is_the_fzi_model(arm):
    """Kinetic energy 1/2 v^T H_v v equals that of 0.1 kg link points (+1e-6 inertia)
    and a 1 kg, 0.05 kg m^2 body at the TCP, computed from each body's own Jacobian."""
    plant, ctx = arm.plant, arm.context
    W = plant.world_frame()
    rng = np.random.default_rng(3)
    q = rng.uniform(-2, 2, 6)
    v = rng.normal(size=6)
    arm.set_positions(q)
    H = arm.mass_matrix()
    ke = 0.0
    for name in ("shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link",
                 "wrist_2_link", "wrist_3_link"):
        frame = plant.GetFrameByName(name)
        Jl = plant.CalcJacobianSpatialVelocity(ctx, JacobianWrtVariable.kV, frame,
                                               np.zeros(3), W, W)
        V = Jl @ v
        ke += 0.5 * 0.1 * V[3:] @ V[3:] + 0.5 * 1e-6 * V[:3] @ V[:3]
    J = arm.jacobian()
    V = J @ v
    ke += 0.5 * 1.0 * V[:3] @ V[:3] + 0.5 * CFG.end_rotational_inertia * V[3:] @ V[3:]
    assert 0.5 * v @ H @ v == pytest.approx(ke, rel=1e-9)


# ---------------------------------------------------------------- core


def _inputs(arm, q, dp=(0.0, 0.0, 0.0), K=K_AM, D=None, wrench=None):
    arm.set_positions(q)
    p, R = arm.tcp_pose()
    pose = np.empty(7)
    pose[:3] = p + np.asarray(dp)
    pose[3:] = rotation_to_quat(R)
    return {
        "pose_desired": pose, "twist_desired": np.zeros(6), "stiffness": np.asarray(K, float),
        "damping": damping_for(K) if D is None else np.asarray(D, float),
        "wrench_measured": np.zeros(6) if wrench is None else np.asarray(wrench, float),
        "q_measured": np.array(q, float), "v_measured": np.zeros(6)}


def _run(core, x, n, **inp):
    for _ in range(n):
        x = core.step(x, **inp)
    return x


def test_core_at_rest_nothing_moves(arm):
    core = FDCCCore(arm, FDCCConfig(), DT)
    x = core.initial_state(Q_START)
    x = _run(core, x, 300, **_inputs(arm, Q_START))
    np.testing.assert_allclose(x[L.q_command], Q_START, rtol=0, atol=1e-12)  # round-off only


def test_core_one_step_by_hand(arm):
    """After the tare window, one cycle from rest: v1 = d (h H^-1 J^T f_B), q1 = q0 + h v1
    (semi-implicit Euler), f = K x~ for a pure x-offset of the desired pose."""
    cfg = FDCCConfig(tare_duration=0.0, deadband_force=0.0, deadband_torque=0.0)
    core = FDCCCore(arm, cfg, DT)
    x = core.initial_state(Q_START)
    inp = _inputs(arm, Q_START, dp=(0.01, 0.0, 0.0), D=np.zeros(6))
    x1 = core.step(x, **inp)
    arm.set_positions(Q_START)
    _, R = arm.tcp_pose()
    f_B = np.zeros(6)
    f_B[:3] = R @ (K_AM[:3] * (R.T @ np.array([0.01, 0, 0])))  # = 600 N/m * 1 cm along x
    np.testing.assert_allclose(f_B[:3], [6.0, 0.0, 0.0], atol=1e-9)
    J = arm.jacobian()
    qdd = np.linalg.solve(arm.mass_matrix(), J.T @ f_B)
    v1 = 0.99 * DT * qdd
    np.testing.assert_allclose(x1[L.v_virtual], v1, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(x1[L.q_command], Q_START + DT * v1, rtol=1e-12, atol=1e-15)
    # The TCP starts moving along +x (the direction of the force).
    dp = J[:3] @ (x1[L.q_command] - Q_START)
    assert dp[0] > 0 and abs(dp[1]) < 0.1 * dp[0] and abs(dp[2]) < 0.1 * dp[0]


def test_core_tare_holds_then_removes_bias(arm):
    core = FDCCCore(arm, FDCCConfig(), DT)
    x = core.initial_state(Q_START)
    bias = np.array([0.3, -0.3, 0.3, 0.02, -0.02, 0.02])
    inp = _inputs(arm, Q_START, K=K_MIN, wrench=bias)
    x = _run(core, x, 100, **inp)  # the tare window: 0.2 s
    np.testing.assert_array_equal(x[L.q_command], Q_START)
    np.testing.assert_allclose(x[L.wrench_bias], bias, atol=1e-12)
    x = _run(core, x, 500, **inp)
    np.testing.assert_allclose(x[L.q_command], Q_START, atol=1e-12)
    # Without the tare (window 0) the same bias is an uncompensated force ...
    core0 = FDCCCore(arm, FDCCConfig(tare_duration=0.0, deadband_force=0.0,
                                     deadband_torque=0.0), DT)
    x0 = _run(core0, core0.initial_state(Q_START), 500, **inp)
    assert np.abs(x0[L.q_command] - Q_START).max() > 1e-3  # ... that makes K_min drift


def test_core_nan_holds_flags_recovers(arm):
    core = FDCCCore(arm, FDCCConfig(tare_duration=0.0), DT)
    inp = _inputs(arm, Q_START, dp=(0.02, 0, 0))
    x = _run(core, core.initial_state(Q_START), 20, **inp)
    q_held = x[L.q_command].copy()
    for key, idx in (("stiffness", 0), ("wrench_measured", 3), ("q_measured", 1),
                     ("pose_desired", 4), ("v_measured", 5)):
        for bad in (np.nan, np.inf):
            b = dict(inp)
            b[key] = np.array(inp[key], float)
            b[key][idx] = bad
            x = core.step(x, **b)
            assert x[L.input_fault] == 1.0
            np.testing.assert_array_equal(x[L.q_command], q_held)
    x = core.step(x, **inp)
    assert x[L.input_fault] == 0.0
    assert np.all(np.isfinite(x))
    assert 0 < np.abs(x[L.q_command] - q_held).max() <= CFG.max_command_step


def test_core_limits(arm):
    # A huge wrench: joint velocities saturate at v_max, steps at v_max dt (the F/T
    # range raised so that 1e5 N is not a saturated reading, which would hold).
    cfg = FDCCConfig(tare_duration=0.0, ft_range=[1e9] * 6)
    core = FDCCCore(arm, cfg, DT)
    inp = _inputs(arm, Q_START, wrench=[1e5, 0, 0, 0, 0, 0])
    x = core.initial_state(Q_START)
    q = [x[L.q_command].copy()]
    for _ in range(40):
        x = core.step(x, **inp)
        q.append(x[L.q_command].copy())
        inp["q_measured"] = x[L.q_command].copy()  # an ideal servo
    q = np.array(q)
    assert_commands_safe(q)
    assert np.abs(x[L.v_virtual]).max() == pytest.approx(math.pi)
    # At a position limit: wrist 3 (axis = TCP z) at 2 pi - 1 mrad, twisted further
    # by a torque about the TCP z axis, stops at 2 pi.
    q0 = Q_START.copy()
    q0[5] = 2 * math.pi - 1e-3
    inp = _inputs(arm, q0, K=np.zeros(6), D=np.zeros(6), wrench=[0, 0, 0, 0, 0, 2.0])
    x = core.initial_state(q0)
    for _ in range(30):
        x = core.step(x, **inp)
        inp["q_measured"] = x[L.q_command].copy()
        assert x[L.q_command][5] <= 2 * math.pi
    assert x[L.q_command][5] == 2 * math.pi
    assert x[L.v_virtual][5] == 0.0
    # The wind-up guard: a blocked arm (measured joints frozen) is led by <= 0.1 rad.
    inp = _inputs(arm, Q_START, wrench=[20.0, 0, 0, 0, 0, 0])
    x = core.initial_state(Q_START)
    x = _run(core, x, 400, **inp)
    assert np.abs(x[L.q_command] - Q_START).max() == pytest.approx(cfg.max_tracking_error)


def test_tcp_speed_scale_by_hand():
    from drake_vic.control.fdcc_core import tcp_speed_scale

    # J v = (0.3, 0, -0.4, 0, 2, 0): |v| = 0.5 m/s (3-4-5), |omega| = 2 rad/s (J a
    # diagonal of 1, 2, 4, 1, 0.5, 1 and v chosen for it)
    J = np.diag([1.0, 2.0, 4.0, 1.0, 0.5, 1.0]).tolist()
    v = [0.3, 0.0, -0.1, 0.0, 4.0, 0.0]
    assert tcp_speed_scale(J, v, 0.0, 0.0) == 1.0  # not limited
    assert tcp_speed_scale(J, v, 0.25, 0.0) == pytest.approx(0.5)
    assert tcp_speed_scale(J, v, 0.0, 0.5) == pytest.approx(0.25)
    assert tcp_speed_scale(J, v, 0.25, 0.5) == pytest.approx(0.25)  # the tighter of the two
    assert tcp_speed_scale(J, v, 1.0, 3.0) == 1.0  # within both
    assert tcp_speed_scale(J, v, 0.1, 1.0) == pytest.approx(0.2)  # the linear one tighter
    # a full row: v_x = v0 + 2 v1 (a transposed J would give v_x = v0, v_y = 2 v0)
    J = [[1.0, 2.0, 0.0, 0.0, 0.0, 0.0]] + [[0.0] * 6] * 5
    # v = (0.1, 0.2, 0, ...): |v_lin| = 0.5 m/s (transposed: 0.22 m/s, not limited at 0.25)
    assert tcp_speed_scale(J, [0.1, 0.2, 0.0, 0.0, 0.0, 0.0], 0.25, 0.0) == pytest.approx(0.5)


def test_core_tcp_speed_limit_scales_the_joint_velocity(arm):
    # one cycle from rest under 200 N along the TCP x: unlimited, the virtual TCP runs at
    # 200 N dt / m (m the mass it renders along that axis: 0.18 m/s); with a 0.1 m/s limit
    # the joint velocity is the same vector scaled so that J(q) v is 0.1 m/s, at the
    # joints it started from
    wrench = [200.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    base = dict(tare_duration=0.0, max_command_step=1.0)
    out = {}
    for limit in (0.0, 0.1):
        core = FDCCCore(arm, FDCCConfig(tcp_speed_limit=limit, **base), DT)
        inp = _inputs(arm, Q_START, K=np.zeros(6), D=np.zeros(6), wrench=wrench)
        out[limit] = core.step(core.initial_state(Q_START), **inp)[L.v_virtual]
    arm.set_positions(Q_START)
    J = arm.jacobian()
    free, limited = J @ out[0.0], J @ out[0.1]
    assert np.linalg.norm(free[:3]) > 0.15
    assert np.linalg.norm(limited[:3]) == pytest.approx(0.1, rel=1e-9)
    ratio = out[0.1] / out[0.0]
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)  # one factor for all joints
    # the turn rate likewise: a 3 N m twist about the TCP z, limited to 0.5 rad/s
    twist = [0.0, 0.0, 0.0, 0.0, 0.0, 3.0]
    core = FDCCCore(arm, FDCCConfig(tcp_angular_speed_limit=0.5, **base), DT)
    inp = _inputs(arm, Q_START, K=np.zeros(6), D=np.zeros(6), wrench=twist)
    x = core.initial_state(Q_START)
    for _ in range(20):
        q_before = x[L.q_virtual].copy()
        x = core.step(x, **inp)
        arm.set_positions(q_before)
        assert np.linalg.norm((arm.jacobian() @ x[L.v_virtual])[3:]) <= 0.5 * (1 + 1e-9)
    arm.set_positions(q_before)
    assert np.linalg.norm((arm.jacobian() @ x[L.v_virtual])[3:]) == pytest.approx(0.5)


# ---------------------------------------------------------------- LeafSystem


def _fixed_system(arm, **over):
    dut = FDCC(config=FDCCConfig(**over), time_step=DT)
    ctx = dut.CreateDefaultContext()
    inp = _inputs(arm, Q_START, dp=(0.01, -0.02, 0.005), wrench=[1.0, 2.0, 0.5, 0.1, 0, 0])
    inp["v_measured"] = np.full(6, 0.01)
    names = {"q_measured": "joint_position_measured", "v_measured": "joint_velocity_measured"}
    for k, v in inp.items():
        dut.GetInputPort(names.get(k, k)).FixValue(ctx, v)
    return dut, ctx, inp


def test_ports_exact():
    dut = FDCC()
    ins = {dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
           for i in range(dut.num_input_ports())}
    assert ins == {"pose_desired": 7, "twist_desired": 6, "stiffness": 6, "damping": 6,
                   "wrench_measured": 6, "joint_position_measured": 6,
                   "joint_velocity_measured": 6, "pose_measured": 7, "twist_measured": 6,
                   "autonomy": 1}
    outs = {dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
            for i in range(dut.num_output_ports())}
    assert outs["joint_position_command"] == 6 and outs["wrench_commanded"] == 6
    assert outs["input_fault"] == 1 and outs["wrench_conditioned"] == 6


def test_given_plant_is_used_read_only_and_checked(arm):
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from drake_vic.paths import model_path

    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(model_path("ur5e.urdf")))
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
    plant.Finalize()
    mass_before = plant.GetBodyByName("upper_arm_link").default_mass()
    dut = FDCC(plant)
    dut.core.arm.set_positions(Q_START)
    arm.set_positions(Q_START)
    np.testing.assert_allclose(dut.core.arm.mass_matrix(), arm.mass_matrix(), atol=1e-12)
    assert plant.GetBodyByName("upper_arm_link").default_mass() == mass_before  # untouched
    with pytest.raises(ValueError, match="finalized"):
        FDCC(MultibodyPlant(0.0))
    bigger = MultibodyPlant(0.0)
    Parser(bigger).AddModels(str(model_path("ur5e.urdf")))
    bigger.Finalize()  # base_link floating: 12 velocities
    with pytest.raises(ValueError, match="6 positions"):
        FDCC(bigger)


def test_system_matches_core_stepped_by_hand(arm):
    dut, ctx, inp = _fixed_system(arm, tare_duration=0.02)
    sim = Simulator(dut, ctx)
    sim.Initialize()
    # The initialization event starts the virtual arm at the measured joints.
    np.testing.assert_array_equal(dut.GetOutputPort("joint_position_command").Eval(ctx),
                                  Q_START)
    n = 60
    sim.AdvanceTo((n - 0.5) * DT)  # n periodic updates at 0, DT, ..., (n-1) DT
    core = FDCCCore(VirtualArm(), FDCCConfig(tare_duration=0.02), DT)
    x = _run(core, core.initial_state(Q_START), n, **inp)
    np.testing.assert_allclose(ctx.get_discrete_state_vector().value(), x, rtol=0,
                               atol=1e-14)
    np.testing.assert_allclose(dut.GetOutputPort("joint_position_command").Eval(ctx),
                               x[L.q_command], atol=1e-14)
    np.testing.assert_allclose(dut.GetOutputPort("wrench_commanded").Eval(ctx),
                               x[L.wrench_commanded], atol=1e-14)
    assert not np.allclose(x[L.q_command], Q_START)


def test_measured_pose_ports_equal_fdccs_own_kinematics(arm):
    # a second method: the station's DH forward kinematics (ur5e_tcp_pose_twist) on the
    # optional pose_measured / twist_measured ports against FDCC's own FK of the joints
    # (the Drake virtual plant); the same cycles to rounding
    from drake_vic.sim.ur5e_kinematics import ur5e_tcp_pose_twist

    dut, ctx, inp = _fixed_system(arm, tare_duration=0.02)
    pose, twist = ur5e_tcp_pose_twist(inp["q_measured"], inp["v_measured"])
    dut.GetInputPort("pose_measured").FixValue(ctx, pose)
    dut.GetInputPort("twist_measured").FixValue(ctx, twist)
    sim = Simulator(dut, ctx)
    sim.Initialize()
    n = 60
    sim.AdvanceTo((n - 0.5) * DT)
    core = FDCCCore(VirtualArm(), FDCCConfig(tare_duration=0.02), DT)
    x = _run(core, core.initial_state(Q_START), n, **inp)
    np.testing.assert_allclose(ctx.get_discrete_state_vector().value(), x, rtol=0,
                               atol=1e-11)
    assert not np.allclose(x[L.q_command], Q_START)


def test_measured_pose_port_is_used(arm):
    # the measured TCP 1 cm lower (base z) than the joints say, still arm, desired = the
    # joints' TCP: the impedance wrench is K x~ with x~ = 1 cm along base +z in the TCP
    # frame (by hand: R_BT^T (0, 0, 0.01) K)
    from drake_vic.sim.ur5e_kinematics import ur5e_tcp_pose_twist

    core = FDCCCore(arm, FDCCConfig(tare_duration=0.002), DT)
    inp = _inputs(arm, Q_START)
    pose, twist = ur5e_tcp_pose_twist(inp["q_measured"], inp["v_measured"])
    x = core.initial_state(Q_START)
    x = core.step(x, **inp)  # the tare sample
    pose_low = pose.copy()
    pose_low[2] -= 0.01
    x = core.step(x, **inp, pose_measured=pose_low, twist_measured=twist)
    arm.set_positions(Q_START)
    _, R_BT = arm.tcp_pose()
    expected = K_AM[:3] * (R_BT.T @ np.array([0.0, 0.0, 0.01]))
    np.testing.assert_allclose(x[L.wrench_commanded][:3], expected, atol=1e-9)
    x_nan = core.step(x, **inp, pose_measured=np.full(7, np.nan), twist_measured=twist)
    assert x_nan[L.input_fault] == 1.0  # a non-finite measured pose holds the command


def test_system_wrench_commanded_is_k_xtilde(arm):
    """Desired 1 cm along the TCP z axis, still robot: wrench_commanded = (0, 0, K_z 0.01)."""
    dut = FDCC(config=FDCCConfig(), time_step=DT)
    ctx = dut.CreateDefaultContext()
    arm.set_positions(Q_START)
    _, R = arm.tcp_pose()
    inp = _inputs(arm, Q_START, dp=R @ np.array([0.0, 0.0, 0.01]))
    names = {"q_measured": "joint_position_measured", "v_measured": "joint_velocity_measured"}
    for k, v in inp.items():
        dut.GetInputPort(names.get(k, k)).FixValue(ctx, v)
    sim = Simulator(dut, ctx)
    sim.AdvanceTo(0.5 * DT)
    np.testing.assert_allclose(dut.GetOutputPort("wrench_commanded").Eval(ctx),
                               [0, 0, 6.0, 0, 0, 0], atol=1e-9)


@pytest.mark.parametrize("dz, expected_fz", [(0.10, 40.0), (-0.10, -30.0), (0.02, 20.0)])
def test_system_wrench_commanded_is_clipped_at_h_max_and_h_min(arm, dz, expected_fz):
    """Desired 10 cm along the TCP z with K_z = 1000 N/m: K x~ = 100 N, clipped to
    h_max = 40 N (and to h_min = -30 N the other way); 2 cm gives 20 N, inside the bounds.
    The torque 2 N m of K_rot = 100 N m/rad on a 0.02 rad half-angle error is inside +-10."""
    K = np.array([1000.0, 1000.0, 1000.0, 100.0, 100.0, 100.0])
    config = FDCCConfig(wrench_max=[40.0, 40.0, 40.0, 10.0, 10.0, 10.0],
                        wrench_min=[-30.0, -30.0, -30.0, -10.0, -10.0, -10.0])
    dut = FDCC(config=config, time_step=DT)
    ctx = dut.CreateDefaultContext()
    arm.set_positions(Q_START)
    _, R = arm.tcp_pose()
    inp = _inputs(arm, Q_START, dp=R @ np.array([0.0, 0.0, dz]), K=K)
    half = 0.02  # rotate the desired pose 0.04 rad about the TCP x: x~_rx = 0.02
    inp["pose_desired"][3:] = quat_multiply(inp["pose_desired"][3:],
                                            np.array([math.cos(half), math.sin(half), 0, 0]))
    names = {"q_measured": "joint_position_measured", "v_measured": "joint_velocity_measured"}
    for k, v in inp.items():
        dut.GetInputPort(names.get(k, k)).FixValue(ctx, v)
    Simulator(dut, ctx).AdvanceTo(0.5 * DT)
    wrench = dut.GetOutputPort("wrench_commanded").Eval(ctx)
    np.testing.assert_allclose(wrench, [0, 0, expected_fz, 100.0 * half, 0, 0], atol=1e-6)


# ---------------------------------------------------------------- closed loops

HARNESSES = ["bare", "station"]


def make_harness(kind: str, **kw):
    if kind == "bare":
        return BareArmHarness(**kw)
    if not station_available():
        pytest.skip("drake_vic.sim.station not available")
    return StationHarness(**kw)


@pytest.mark.parametrize("kind", HARNESSES)
def test_free_space_step_converges(kind):
    """K_am, a 5 cm step of pose_desired along base x: overshoot < 10 %, within 2 mm
    one second after the step (second-order estimate with the rendered ~1.3 kg and
    D = 2 0.707 sqrt(K 1 kg): overshoot ~3 %, settling ~0.3 s)."""
    h = make_harness(kind)
    p0 = h.start_pose
    h.advance(0.3)
    h.set(pose_desired=tcp_pose_from(p0, (0.05, 0.0, 0.0)))
    h.advance(2.3)
    t, p = h.tcp_positions()
    d = p - p0[:3]
    after = t >= 0.3
    overshoot = (d[after, 0].max() - 0.05) / 0.05
    assert 0.0 <= overshoot < 0.10
    err = np.linalg.norm(d[t >= 1.3] - [0.05, 0, 0], axis=1)
    assert err.max() < 0.002
    assert_commands_safe(h.log("q_cmd")[1])


@pytest.mark.parametrize("kind", HARNESSES)
def test_k_am_deflects_f_over_k(kind):
    """A 10 N push with K_am: the TCP deflects f/k = 16.7 mm along the push (the
    deadband reads 10 - 0.5^2/10 N; with the station the tool's own inertia and the
    sponge-free hold add nothing at rest)."""
    h = make_harness(kind)
    h.advance(0.3)
    h.push([10.0, 0.0, 0.0])
    h.advance(2.3)
    _, p = h.tcp_positions()
    defl = p[-1] - h.start_pose[:3]
    expected = (10.0 - 0.5**2 / 10.0) / 600.0
    assert defl[0] == pytest.approx(expected, rel=0.02)
    assert np.abs(defl[1:]).max() < 0.05 * expected
    assert_commands_safe(h.log("q_cmd")[1])


def test_k_am_push_on_handle_rotates_by_moment_over_k():
    """A pure 10 N force on the handle (8.65 cm above the TCP) also twists the tool: the
    moment 0.865 N m about the TCP against K_rot = 60 N m/rad on the half-angle Log gives
    a rotation of 2 tau / K = 0.0288 rad; the TCP still deflects f/k."""
    if not station_available():
        pytest.skip("drake_vic.sim.station not available")
    h = StationHarness()
    h.advance(0.3)
    h.push([10.0, 0.0, 0.0], at_tcp=False)
    h.advance(2.8)
    _, pose = h.poses()
    defl = pose[-1, :3] - h.start_pose[:3]
    assert defl[0] == pytest.approx((10.0 - 0.025) / 600.0, rel=0.03)
    angle = 2 * math.acos(min(1.0, abs(float(np.dot(pose[-1, 3:], h.start_pose[3:])))))
    tau = 10.0 * (0.16 - 0.0735)
    assert angle == pytest.approx(2 * (tau - 0.05**2 / tau) / 60.0, rel=0.05)
    # ... and about the axis of that moment: tau = r_TH x f, with the handle r_TH = -8.65 cm
    # along the TCP z (the tool points down, the handle is above the TCP), base frame. A
    # flipped torque sign in FDCC turns the tool the other way.
    from drake_vic.control.pose_math import quat_conjugate, quat_log, quat_to_rotation

    z_T = quat_to_rotation(h.start_pose[3:])[:, 2]
    tau_B = np.cross(-(0.16 - 0.0735) * z_T, [10.0, 0.0, 0.0])
    turned = 2 * quat_log(quat_multiply(pose[-1, 3:], quat_conjugate(h.start_pose[3:])))
    cosine = float(turned @ tau_B) / (np.linalg.norm(turned) * np.linalg.norm(tau_B))
    assert cosine > 0.98


def _pushed_at_k_min(kind: str, release_at: float, config: FDCCConfig | None = None):
    """A harness at K_min (and its damping) from rest, run to 1.2 s: still until 0.3 s, a
    10 N push along base y from 0.3 s to ``release_at`` [s], then released."""
    h = make_harness(kind) if config is None else make_harness(kind, config=config)
    h.set(stiffness=K_MIN, damping=damping_for(K_MIN))
    h.advance(0.3)
    h.push([0.0, 10.0, 0.0])
    h.advance(release_at)
    h.push([0.0, 0.0, 0.0])
    h.advance(1.2)
    return h


@pytest.mark.parametrize("kind", HARNESSES)
def test_k_min_yields_and_moves_with_push(kind):
    """K_min: a 10 N push moves the TCP with it (teaching mode), about
    1/2 (f / Lambda) t^2 ~ 0.1 m in 0.3 s; released, it stays (1 N/m pulls back
    only ~0.1 N over 10 cm)."""
    h = _pushed_at_k_min(kind, 0.6)
    t, p = h.tcp_positions()
    d = p - h.start_pose[:3]
    moved = d[np.searchsorted(t, 0.6)]
    assert moved[1] > 0.05
    assert abs(moved[0]) < 0.2 * moved[1] and abs(moved[2]) < 0.2 * moved[1]
    late = d[t >= 1.0]
    assert np.abs(late[-1] - late[0]).max() < 0.01
    assert late[-1, 1] > moved[1]
    assert_commands_safe(h.log("q_cmd")[1])


@pytest.mark.parametrize("kind", HARNESSES)
def test_k_min_pushed_moves_no_faster_than_the_tcp_speed_limit(arm, kind):
    """K_min, a 10 N push from 0.3 to 0.9 s: unlimited the TCP moves > 5 cm in its first
    0.3 s (test_k_min_yields_and_moves_with_push); with a 0.1 m/s limit the command's TCP
    moves at 0.1 m/s once there, never faster, so by 0.9 s no more than 0.1 m/s x 0.6 s =
    6 cm; the measured TCP follows it with the servo's lag."""
    h = _pushed_at_k_min(kind, 0.9, FDCCConfig(tcp_speed_limit=0.1))
    t_cmd, q_cmd = h.log("q_cmd")
    p_cmd = []
    for q in q_cmd:  # the command's TCP, by the virtual arm's kinematics
        arm.set_positions(q)
        p_cmd.append(arm.tcp_pose()[0])
    p_cmd = np.array(p_cmd)
    speed = np.linalg.norm(np.diff(p_cmd, axis=0), axis=1) / np.diff(t_cmd)
    assert speed.max() < 0.1 * 1.01
    pushed = (t_cmd[1:] >= 0.6) & (t_cmd[1:] <= 0.9)
    assert speed[pushed].min() > 0.1 * 0.95  # at the limit while pushed
    t, p = h.tcp_positions()
    moved = p - h.start_pose[:3]
    assert 0.02 < moved[np.searchsorted(t, 0.9), 1] < 0.1 * 0.6 + 0.005
    assert np.linalg.norm(moved[-1]) < 0.1 * 0.6 + 0.03  # (the coast after the push)
    assert_commands_safe(q_cmd)


@pytest.mark.parametrize("kind", HARNESSES)
def test_orientation_step_converges(kind):
    """K_am, a 10 deg rotation step about the TCP x axis converges (within 0.5 deg)."""
    h = make_harness(kind)
    p0 = h.start_pose
    h.advance(0.2)
    half = math.radians(10.0) / 2
    pd = p0.copy()
    pd[3:] = quat_multiply(p0[3:], np.array([math.cos(half), math.sin(half), 0, 0]))
    h.set(pose_desired=pd)
    h.advance(2.7)
    t, pose = h.poses()
    angle = np.degrees([2 * math.acos(min(1.0, abs(float(np.dot(q, pd[3:])))))
                        for q in pose[:, 3:]])
    assert angle[0] == pytest.approx(10.0, abs=1e-4)
    assert np.all(angle[t >= 1.5] < 0.5)
    # It turned about the TCP x axis: the TCP position stayed put.
    assert np.abs(pose[:, :3] - p0[:3]).max() < 0.002
    assert_commands_safe(h.log("q_cmd")[1])


@pytest.mark.parametrize("kind", HARNESSES)
def test_closed_loop_nan_hold_flag_recover(kind):
    h = make_harness(kind)
    p0 = h.start_pose
    h.advance(0.3)
    h.set(pose_desired=tcp_pose_from(p0, (0.0, 0.03, 0.0)))
    h.advance(0.4)
    bad = K_AM.copy()
    bad[2] = np.nan
    h.set(stiffness=bad)
    h.advance(0.6)
    h.set(stiffness=K_AM)
    h.advance(1.8)
    t, q_cmd = h.log("q_cmd")
    _, fault = h.log("fault")
    held = (t > 0.405) & (t < 0.6)
    assert np.all(fault[held, 0] == 1.0)
    assert np.all(fault[t > 0.61, 0] == 0.0)
    assert np.all(q_cmd[held] == q_cmd[np.searchsorted(t, 0.404)])
    assert_commands_safe(q_cmd)
    _, p = h.tcp_positions()
    assert np.linalg.norm(p[-1] - p0[:3] - [0, 0.03, 0]) < 0.002


def _sponge_force_curve(depths):
    """Contact force of the sponge at the board centre, pressed by the position servos
    alone (no FDCC) to each depth: ``(penetration (n,), force (n,))``, N and m."""
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_vic.sim.station import (
        X_WB,
        AddWipingStation,
        StationConfig,
        press_configuration,
        surface_top_frame,
    )

    cfg = StationConfig()
    board_z = surface_top_frame(cfg, "board").translation()[2]
    pen, force = [], []
    for depth in depths:
        builder = DiagramBuilder()
        st = AddWipingStation(builder, cfg)
        source = builder.AddSystem(ConstantVectorSource(press_configuration(cfg, depth)))
        builder.Connect(source.get_output_port(), st.inputs["joint_position_command"])
        diagram = builder.Build()
        sim = Simulator(diagram)
        ctx = sim.get_mutable_context()
        st.set_default_state(st.plant.GetMyMutableContextFromRoot(ctx),
                             press_configuration(cfg, 0.0))
        sim.AdvanceTo(0.6)
        port = st.outputs["tcp_pose_world"]
        z = port.Eval(diagram.GetSubsystemContext(port.get_system(), ctx))[2]
        port = st.outputs["contact_wrench"]
        f = port.Eval(diagram.GetSubsystemContext(port.get_system(), ctx))
        pen.append(board_z - z)
        force.append(-f[2])
    del X_WB
    return np.array(pen), np.array(force)


def test_contact_press_k_z_500():
    """Desired pose 1 cm below the board top, K_z = 500 N/m: the sponge is a spring
    F_s(delta) in series with K_z, so the force settles where K_z (1 cm - delta) =
    F_s(delta), F_s measured here with the servos alone (about 3.3 N, not the 5 N
    K_z x 1 cm a rigid surface would give). Steady and without chatter for 5 s."""
    if not station_available():
        pytest.skip("drake_vic.sim.station not available")
    from drake_vic.sim.station import X_WB, surface_top_frame

    pen, force = _sponge_force_curve([0.002, 0.0035, 0.005])
    # Equilibrium of the series springs, by linear interpolation of the measured curve.
    deltas = np.linspace(pen[0], pen[-1], 2001)
    f_sponge = np.interp(deltas, pen, force)
    i = np.argmin(np.abs(500.0 * (0.01 - deltas) - f_sponge))
    expected = f_sponge[i]
    assert 2.5 < expected < 4.5

    h = StationHarness()
    K = K_AM.copy()
    K[2] = 500.0
    h.set(stiffness=K, damping=damping_for(K))
    h.advance(0.3)
    cfg = h.station_config
    board_z = surface_top_frame(cfg, "board").translation()[2]
    base_z = X_WB(cfg).translation()[2]
    pd = h.start_pose.copy()
    pd[2] = base_z - (board_z - 0.01)  # base z points down: 1 cm below the board top
    h.set(pose_desired=pd)
    h.advance(7.3)
    t, contact = h.log("contact")
    fz = -contact[t >= 2.3, 2]  # 5 s in contact, after 2 s to settle
    assert fz.min() > 0.0  # never lost contact
    assert fz.mean() == pytest.approx(expected, rel=0.05)
    assert fz.std() < 0.05 and np.ptp(fz) < 0.2  # steady, no chatter
    # The rendered spring: K_z times the measured TCP depth short of the target.
    _, pose = h.poses()
    assert fz.mean() == pytest.approx(500.0 * (pd[2] - pose[t >= 2.3, 2]).mean(), rel=0.03)
    assert_commands_safe(h.log("q_cmd")[1])


@pytest.mark.slow  # 30 s of closed loop: in the slow suite (CI runs it)
def test_k_min_still_with_noise_and_bias_30s():
    """No operator, 0.2 N / 0.005 N m F/T noise plus a 0.3 N bias (the station's noise
    config), K_min: the TCP stays within 1 cm over 30 s (the prototype's 0.3 N bias
    moved it 0.66 m in 12 s)."""
    if not station_available():
        pytest.skip("drake_vic.sim.station not available")
    from drake_vic.sim.station import StationConfig

    sc = StationConfig(ft_force_noise_std=0.2, ft_torque_noise_std=0.005,
                       ft_bias=[0.3, -0.3, 0.3, 0.01, 0.01, -0.01], seed=3)
    h = StationHarness(sc)
    h.set(stiffness=K_MIN, damping=damping_for(K_MIN))
    h.advance(30.0)
    _, p = h.tcp_positions()
    drift = np.linalg.norm(p - h.start_pose[:3], axis=1)
    assert drift.max() < 0.01
    assert_commands_safe(h.log("q_cmd")[1])


def test_tcp_pose_shortcut_is_bitwise_the_general_products(arm):
    # the fast path's per-cycle TCP pose skips the products with R_0T = I and p_0T = (0, 0, tz)
    # when no term is zero (finite joints); it must be the general form bit for bit,
    # signed zeros included, also at configurations with exact zeros (q = 0)
    rng = np.random.default_rng(7)
    qs = [np.zeros(6), Q_START, np.array([0.0, -np.pi / 2, 0.0, -np.pi / 2, 0.0, 0.0])]
    qs += [rng.uniform(-7.0, 7.0, 6) for _ in range(2000)]
    qs += [np.round(rng.uniform(-4, 4, 6)) * (np.pi / 2) for _ in range(200)]
    assert arm._tcp_on_flange_z
    for q in qs:
        arm.set_positions(q)
        p0, R0 = arm.tcp_pose_floats()
        p1, R1 = arm.tcp_pose_floats(finite=True)
        assert np.array(p0).tobytes() == np.array(p1).tobytes()
        assert np.array(R0).tobytes() == np.array(R1).tobytes()


def test_first_step_initialises_at_the_clipped_measured_joints(arm):
    # a state never initialised (I_INIT 0) is set to the measured joints clipped to the
    # limits on its first good cycle (inside the limits without numpy, else initialize());
    # during the tare window the command then stays there
    core = FDCCCore(arm, FDCCConfig(), DT)
    lo = np.array(core.config.joint_position_lower)
    hi = np.array(core.config.joint_position_upper)
    rng = np.random.default_rng(5)
    qs = [Q_START, lo, hi, hi + 0.5, lo - 0.5, np.where(np.arange(6) < 3, lo, hi - 1e-3)]
    qs += [rng.uniform(-8.0, 8.0, 6) for _ in range(20)]
    for q in qs:
        inp = _inputs(arm, np.clip(q, lo, hi))
        inp["q_measured"] = np.array(q, float)
        x = core.step(L.zeros(), **inp)
        q_ref = np.clip(q, lo, hi)
        assert x[L.initialized] == 1.0
        assert x[L.q_virtual].tobytes() == q_ref.tobytes()
        assert x[L.q_command].tobytes() == q_ref.tobytes()
        assert np.all(x[L.v_virtual] == 0.0)


# ---------------------------------------------------------------- fast path vs readable core


def _random_cycle_inputs(arm, rng, q, v, push, with_pose):
    """Inputs of one cycle at the measured joints ``q``, velocities ``v``: desired pose and
    twist off the measured ones, random K and D (now and then a negative entry, taken as
    0), the F/T reading ``push`` (6,) plus noise, now and then a fault; ``with_pose`` adds
    the measured TCP pose and twist (the station's forward kinematics)."""
    from drake_vic.sim.station import ur5e_tcp_pose_twist

    inp = _inputs(arm, q, dp=rng.normal(scale=0.01, size=3),
                  K=rng.uniform([-50.0] * 3 + [-5.0] * 3, [800.0] * 3 + [80.0] * 3),
                  D=rng.uniform([-5.0] * 3 + [-0.5] * 3, [60.0] * 3 + [6.0] * 3),
                  wrench=push + rng.normal(scale=[0.3] * 3 + [0.01] * 3))
    qd = inp["pose_desired"][3:] + rng.normal(scale=0.02, size=4)
    inp["pose_desired"][3:] = qd * rng.uniform(0.5, 2.0) / np.linalg.norm(qd)  # not unit
    inp["twist_desired"] = rng.normal(scale=0.05, size=6)
    inp["v_measured"] = np.array(v, float)
    u = rng.uniform()
    if u < 0.04:
        inp["wrench_measured"][rng.integers(6)] = np.nan
    elif u < 0.08:
        inp["stiffness"][rng.integers(6)] = np.inf
    elif u < 0.12:
        inp["wrench_measured"][0] = 600.0  # saturated
    inp["pose_measured"], inp["twist_measured"] = (ur5e_tcp_pose_twist(q, v) if with_pose
                                                   else (None, None))
    # gamma: compliant, autonomous, between, outside [0, 1] (clipped), now and then NaN
    u = rng.uniform()
    inp["autonomy"] = (0.0 if u < 0.2 else 1.0 if u < 0.35 else float("nan") if u < 0.38
                       else rng.choice([-0.3, 1.4]) if u < 0.45 else rng.uniform())
    return inp


def _assert_same_state(fast, readable):
    # to rounding: the wrench's terms reach ~100 N before they cancel (K x~ + D dx~ - D_w
    # xdot), so a few ulps of theirs are ~1e-14 absolute
    np.testing.assert_allclose(fast, readable, rtol=1e-12, atol=1e-13)


@pytest.mark.parametrize("with_pose", [False, True], ids=["own_fk", "pose_ports"])
@pytest.mark.parametrize("config", [
    {},
    {"error_scale": 0.7, "velocity_damping": 0.9, "stuck_samples": 2,
     "wrench_min": [-30.0, -20.0, -40.0, -5.0, -5.0, -2.0]},
    {"max_tracking_error": 1.5e-4, "max_command_step": 2e-4, "wrench_lowpass_cutoff": 0.0},
    {"max_command_step": 1e-4},
    {"tcp_speed_limit": 0.05, "tcp_angular_speed_limit": 0.3},
    {"compliant_damping": [27.5, 20.0, 35.0, 0.3, 0.2, 0.5]},
], ids=["defaults", "scale_min", "tracking_bound", "step_bound", "tcp_speed",
        "compliant_damping"])
def test_fast_path_equals_readable_core_on_random_inputs(arm, config, with_pose):
    # each cycle from the same state (the fast path's), so that rounding does not add up;
    # the tare window short so that most cycles integrate; the readable core is the
    # reference (its parts checked by hand above)
    cfg = FDCCConfig(tare_duration=0.01, **config)
    fast, readable = FDCCFastCore(arm, cfg, DT), FDCCCore(arm, cfg, DT)
    rng = np.random.default_rng(17)
    x = fast.initial_state(Q_START)
    push = np.zeros(6)  # a hand pushing harder and softer, up to 60 N and 6 N m
    q, v = Q_START, np.zeros(6)
    moved = held = 0
    for _ in range(400):
        push = np.clip(push + rng.normal(scale=[3.0] * 3 + [0.3] * 3), -60.0, 60.0)
        push[3:] = np.clip(push[3:], -6.0, 6.0)
        inp = _random_cycle_inputs(arm, rng, q, v, push, with_pose)
        x_fast = fast.step(x, **inp)
        x_readable = readable.step(x, **inp)
        _assert_same_state(x_fast, x_readable)
        moved += not np.array_equal(x_fast[L.q_command], x[L.q_command])
        held += x_fast[L.input_fault] == 1.0 or x_fast[L.sensor_fault] != 0.0
        # a servo that follows the command, with a lag
        v = 0.5 * (x_fast[L.q_command] - q) / DT + rng.normal(scale=1e-3, size=6)
        q = q + DT * v
        x = x_fast
    assert moved > 300 and held > 20  # both branches were taken


@pytest.mark.parametrize("with_pose", [False, True], ids=["own_fk", "pose_ports"])
@pytest.mark.parametrize("wrench_min", [None, [-30.0, -20.0, -40.0, -5.0, -8.0, -2.0]],
                         ids=["minus_max", "given"])
@pytest.mark.parametrize("tcp_speed", [False, True], ids=["joint_limits", "tcp_speed"])
@pytest.mark.parametrize("profile", ["default", "paper"])
def test_fast_path_equals_readable_core_over_every_flag(arm, profile, tcp_speed, wrench_min,
                                                        with_pose):
    # Every combination of what configures FDCC's cycle in the shipped profiles and its
    # safety options: both profiles, the TCP speed limit on or off, wrench_min None
    # (-wrench_max) or given, its own forward kinematics or the pose ports; the random
    # inputs hold non-finite values and saturated F/T samples now and then, the tare window
    # opens the run
    import dataclasses

    from drake_vic.control.controller import controller_profile

    cfg = dataclasses.replace(controller_profile(profile).fdcc, tare_duration=0.01,
                              wrench_min=wrench_min)
    if tcp_speed:
        cfg.tcp_speed_limit, cfg.tcp_angular_speed_limit = 0.05, 0.3
    fast, readable = FDCCFastCore(arm, cfg, DT), FDCCCore(arm, cfg, DT)
    rng = np.random.default_rng(23)
    x = fast.initial_state(Q_START)
    push, q, v = np.zeros(6), Q_START, np.zeros(6)
    moved = held = 0
    for _ in range(300):
        push = np.clip(push + rng.normal(scale=[3.0] * 3 + [0.3] * 3), -60.0, 60.0)
        push[3:] = np.clip(push[3:], -6.0, 6.0)
        inp = _random_cycle_inputs(arm, rng, q, v, push, with_pose)
        x_fast = fast.step(x, **inp)
        _assert_same_state(x_fast, readable.step(x, **inp))
        st = x.tolist()
        fast.step_floats(st, *inp.values())  # as the system calls it
        assert np.array(st).tobytes() == x_fast.tobytes()
        moved += not np.array_equal(x_fast[L.q_command], x[L.q_command])
        held += x_fast[L.input_fault] == 1.0 or x_fast[L.sensor_fault] != 0.0
        v = 0.5 * (x_fast[L.q_command] - q) / DT + rng.normal(scale=1e-3, size=6)
        q = q + DT * v
        x = x_fast
    assert moved > 200 and held > 10  # both branches were taken


def test_fast_path_equals_readable_core_on_an_uninitialised_state(arm):
    cfg = FDCCConfig(tare_duration=0.0)
    fast, readable = FDCCFastCore(arm, cfg, DT), FDCCCore(arm, cfg, DT)
    inp = _inputs(arm, Q_START, dp=(0.01, 0.0, 0.0))
    for q in (Q_START, Q_START + [0.0, 0.0, 0.0, 0.0, 0.0, 7.0]):  # inside, beyond a limit
        inp["q_measured"] = q
        x_fast = fast.step(L.zeros(), **inp)
        assert x_fast[L.initialized] == 1.0
        _assert_same_state(x_fast, readable.step(L.zeros(), **inp))


@pytest.fixture(scope="module")
def loop_fdcc():
    """The FDCC of the closed loop the session fixture ``loop_trace`` records."""
    from drake_vic.experiment.diagram import build_wiping_diagram
    from drake_vic.perf.bench import bench_scenario

    return build_wiping_diagram(scenario=bench_scenario(30.0)).GetSubsystemByName("fdcc")


def test_fast_path_equals_readable_core_in_the_loop(loop_trace, loop_fdcc):
    # the inputs and states of a 10 s closed loop (still, approach, teaching a line): the
    # fast path reproduces the loop's updates bitwise, the readable core to rounding
    core = loop_fdcc.core
    fast = FDCCFastCore(core.arm, core.config, core.time_step)
    readable = FDCCCore(core.arm, core.config, core.time_step)
    names = {"joint_position_measured": "q_measured", "joint_velocity_measured": "v_measured"}
    inputs = {names.get(k[len("FDCC/in/"):], k[len("FDCC/in/"):]): v
              for k, v in loop_trace.items() if k.startswith("FDCC/in/")}
    inputs["autonomy"] = inputs["autonomy"][:, 0]  # the port's (1,), the core's float
    assert "pose_measured" in inputs  # the loop connects the station's TCP measurement
    x0, x1 = loop_trace["FDCC/x0/0"], loop_trace["FDCC/x1/0"]
    assert len(x0) >= 4000
    for k in range(len(x0)):
        inp = {name: values[k] for name, values in inputs.items()}
        x_fast = fast.step(x0[k], **inp)
        assert x_fast.tobytes() == x1[k].tobytes()
        _assert_same_state(x_fast, readable.step(x0[k], **inp))


def test_system_chooses_its_core_by_the_fast_path_registry():
    assert type(FDCC().core) is FDCCFastCore
    with fast_paths(FDCC=False):
        dut = FDCC()
    assert type(dut.core) is FDCCCore
    with pytest.raises(AttributeError):
        dut.core = None  # read-only
    assert dut.core.layout is STATE_LAYOUT
    assert dut.get_input_port(0).get_name() == "pose_desired"


def test_state_layout_is_the_contract():
    # the state's order and sizes (recorded traces and saved contexts depend on them)
    assert L.size == 82
    assert (L.q_virtual, L.v_virtual, L.q_command) == (slice(0, 6), slice(6, 12), slice(12, 18))
    assert (L.wrench_commanded, L.wrench_net) == (slice(18, 24), slice(42, 48))
    assert (L.initialized, L.tare_count, L.input_fault, L.input_faults) == (48, 49, 50, 51)
    assert L.detector == slice(52, 80) and (L.sensor_fault, L.sensor_faults) == (80, 81)
