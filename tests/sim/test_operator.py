"""The simulated operator: its hand paths, its spring-damper wrench and its grasp schedule,
each against values worked out by hand."""

import math

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RollPitchYaw, RotationMatrix

from drake_vic.config_util import ConfigError
from drake_vic.sim.operator import HandSegment, OperatorConfig, SimulatedOperator, hand_path_pose


def _segment(**kw):
    base = dict(grasp_time=1.0, path_start_time=2.0, release_time=10.0, shape="line",
                surface_xyz=[0.5, 0.1, 0.3], surface_rpy=[0.0, 0.0, 0.0], size=[0.2, 0.0],
                period=4.0, press_depth=0.01)
    base.update(kw)
    return HandSegment(**base)


def test_line_path_by_hand():
    seg = _segment(direction_deg=90.0)
    # a quarter period in: sin = 1, so half the length along the path direction (base +y)
    p, R = hand_path_pose(seg, 1.0)
    np.testing.assert_allclose(p, [0.5, 0.1 + 0.1, 0.3 - 0.01], atol=1e-12)
    # TCP z points into the surface (world -z for a horizontal surface)
    np.testing.assert_allclose(R[:, 2], [0, 0, -1], atol=1e-12)
    # the tool's yaw does not follow the path direction: TCP x stays along the surface x
    np.testing.assert_allclose(R[:, 0], [1, 0, 0], atol=1e-12)
    # periodic with the given period
    p2, _ = hand_path_pose(seg, 1.0 + 4.0)
    np.testing.assert_allclose(p, p2, atol=1e-12)


def test_circle_and_figure8_by_hand():
    p, _ = hand_path_pose(_segment(shape="circle", size=[0.05]), 2.0)  # half a period
    np.testing.assert_allclose(p, [0.5, 0.1 + 0.1, 0.29], atol=1e-12)  # (r sin pi, r(1-cos pi))
    p, _ = hand_path_pose(_segment(shape="figure8", size=[0.1, 0.06]), 0.5)  # w t = pi/4
    np.testing.assert_allclose(p, [0.5 + 0.1 * math.sin(math.pi / 4), 0.1 + 0.03, 0.29],
                               atol=1e-12)


def test_tilt_rocks_about_path_direction():
    seg = _segment(shape="tilt", tilt_deg=20.0)
    _, R0 = hand_path_pose(seg, 0.0)
    _, R1 = hand_path_pose(seg, 1.0)  # sin = 1: full tilt
    rel = RotationMatrix(R0.T @ R1).ToAngleAxis()
    assert rel.angle() == pytest.approx(math.radians(20.0), abs=1e-9)
    # the axis is the path direction (world x here), seen in either frame
    np.testing.assert_allclose(np.abs(R0 @ rel.axis()), [1, 0, 0], atol=1e-9)


def test_tilted_surface_normal():
    # a surface tilted 30 deg about x: TCP z = -(surface normal)
    seg = _segment(surface_rpy=[math.radians(30), 0, 0])
    _, R = hand_path_pose(seg, 0.3)
    n = RotationMatrix(RollPitchYaw(math.radians(30), 0, 0)).matrix()[:, 2]
    np.testing.assert_allclose(R[:, 2], -n, atol=1e-12)


def _pose(p, R):
    return np.r_[p, RotationMatrix(R).ToQuaternion().wxyz()]


def test_wrench_is_the_hand_spring_with_limits():
    cfg = OperatorConfig(stiffness=400.0, damping=40.0, force_limit=40.0, ramp_time=0.5)
    seg = _segment()
    op = SimulatedOperator([seg], config=cfg)  # X_TH = identity: handle at the TCP
    t = 3.0  # on the path, grasp fully on
    p_t, R_t = hand_path_pose(seg, t - seg.path_start_time)
    ctx = op.CreateDefaultContext()
    ctx.SetTime(t)
    op.GetInputPort("handle_twist").FixValue(ctx, np.zeros(6))
    # handle 5 cm short of the target along x: f = 400 * 0.05 = 20 N along +x
    op.GetInputPort("handle_pose").FixValue(ctx, _pose(p_t - [0.05, 0, 0], R_t))
    w = op.GetOutputPort("operator_wrench").Eval(ctx)
    np.testing.assert_allclose(w, [20.0, 0, 0, 0, 0, 0], atol=1e-9)
    # and moving at 0.1 m/s along +x: damping takes 40 * 0.1 = 4 N off
    op.GetInputPort("handle_twist").FixValue(ctx, [0.1, 0, 0, 0, 0, 0])
    w = op.GetOutputPort("operator_wrench").Eval(ctx)
    np.testing.assert_allclose(w[:3], [16.0, 0, 0], atol=1e-9)
    # 30 cm away: capped at the 40 N limit, same direction
    op.GetInputPort("handle_twist").FixValue(ctx, np.zeros(6))
    op.GetInputPort("handle_pose").FixValue(ctx, _pose(p_t - [0.0, 0.3, 0], R_t))
    w = op.GetOutputPort("operator_wrench").Eval(ctx)
    np.testing.assert_allclose(w[:3], [0, 40.0, 0], atol=1e-9)


def test_grasp_schedule_ramps_and_releases():
    cfg = OperatorConfig(ramp_time=0.5)
    op = SimulatedOperator([_segment()], config=cfg)
    ctx = op.CreateDefaultContext()
    port = op.GetOutputPort("grasping")
    # min-jerk ramp: 0 before the grasp, 0.5 at mid-ramp, 1 after; mirrored at release
    for t, expected in [(0.9, 0.0), (1.25, 0.5), (1.6, 1.0), (10.25, 0.5), (10.6, 0.0)]:
        ctx.SetTime(t)
        assert port.Eval(ctx)[0] == pytest.approx(expected, abs=1e-12), t
    ctx.SetTime(20.0)
    op.GetInputPort("handle_pose").FixValue(ctx, _pose([0, 0, 0], np.eye(3)))
    op.GetInputPort("handle_twist").FixValue(ctx, np.zeros(6))
    np.testing.assert_array_equal(op.GetOutputPort("operator_wrench").Eval(ctx), np.zeros(6))


def test_approach_starts_where_the_tool_was_grasped():
    from pydrake.systems.analysis import Simulator

    seg = _segment()
    op = SimulatedOperator([seg], config=OperatorConfig())
    sim = Simulator(op)
    ctx = sim.get_mutable_context()
    start_pose = _pose([0.4, 0.0, 0.5], RotationMatrix.MakeXRotation(math.pi).matrix())
    op.GetInputPort("handle_pose").FixValue(ctx, start_pose)
    op.GetInputPort("handle_twist").FixValue(ctx, np.zeros(6))
    sim.AdvanceTo(1.004)  # just after the grasp: the hand target is still the grasp pose
    target = op.GetOutputPort("hand_target").Eval(ctx)
    # min-jerk after 4 ms of a 1 s approach moves 10 (0.004)^3 of the way: < 1e-8 m here
    np.testing.assert_allclose(target[:3], [0.4, 0.0, 0.5], atol=1e-7)
    sim.AdvanceTo(2.5)  # on the path
    p_t, _ = hand_path_pose(seg, 0.5)
    np.testing.assert_allclose(op.GetOutputPort("hand_target").Eval(ctx)[:3], p_t, atol=1e-12)


def test_bad_schedule_is_rejected():
    with pytest.raises(ConfigError, match="shape"):
        SimulatedOperator([_segment(shape="spiral")])
    with pytest.raises(ConfigError, match="period"):
        SimulatedOperator([_segment(period=0.0)])
    with pytest.raises(ConfigError, match="operator.force_limit"):
        SimulatedOperator([_segment()], config=OperatorConfig(force_limit=-1.0))


def test_fast_hand_path_agrees_with_hand_path_pose():
    # the system's path from per-segment constants is the readable hand_path_pose, for
    # every shape on a tilted, turned surface with a yawed tool (rounding only)
    from drake_vic.sim.operator import _hand_path_pose_fast, _PathConstants

    for shape in ("line", "circle", "figure8", "tilt"):
        seg = _segment(shape=shape, surface_rpy=[0.3, -0.4, 1.1], size=[0.12, 0.05],
                       direction_deg=35.0, yaw_deg=-50.0, tilt_deg=15.0, press_depth=0.02)
        consts = _PathConstants(seg)
        for tau in (0.0, 0.37, 1.0, 2.9, 7.3):
            p, R = hand_path_pose(seg, tau)
            p_fast, R_fast = _hand_path_pose_fast(consts, tau)
            np.testing.assert_allclose(p_fast, p, rtol=0, atol=1e-15)
            np.testing.assert_allclose(R_fast, R, rtol=0, atol=1e-15)


@pytest.mark.parametrize("shape", ["line", "tilt"])
def test_wrench_matches_a_pydrake_computation(shape):
    # the whole spring-damper with a handle offset X_TH, on the path and in the approach,
    # against the same law written with pydrake's RigidTransform and AngleAxis (limits
    # high enough not to clip)
    from pydrake.math import RigidTransform
    from pydrake.systems.analysis import Simulator

    cfg = OperatorConfig(force_limit=1e3, torque_limit=1e3)
    seg = _segment(shape=shape, surface_rpy=[0.2, -0.1, 0.4], direction_deg=30.0,
                   yaw_deg=25.0, tilt_deg=12.0)
    X_TH = RigidTransform(RollPitchYaw(0.3, -0.2, 0.9), [0.01, -0.02, 0.12])
    op = SimulatedOperator([seg], config=cfg, X_TH=X_TH.GetAsMatrix4())
    sim = Simulator(op)
    ctx = sim.get_mutable_context()
    X_WH0 = RigidTransform(RollPitchYaw(math.pi, 0.1, -0.3), [0.45, 0.05, 0.45])
    op.GetInputPort("handle_pose").FixValue(ctx, _pose(X_WH0.translation(),
                                                       X_WH0.rotation().matrix()))
    op.GetInputPort("handle_twist").FixValue(ctx, np.zeros(6))
    sim.AdvanceTo(1.002)  # the grasp pose is recorded
    X_WT0 = X_WH0.multiply(X_TH.inverse())
    R_H = RotationMatrix(RollPitchYaw(3.0, 0.2, -0.5))
    p_H = np.array([0.5, 0.12, 0.31])
    V = np.array([0.02, -0.01, 0.03, 0.1, -0.2, 0.05])
    for t in (1.5, 3.0, 4.7):
        ctx.SetTime(t)
        op.GetInputPort("handle_pose").FixValue(ctx, _pose(p_H, R_H.matrix()))
        op.GetInputPort("handle_twist").FixValue(ctx, V)
        p_path, R_path = hand_path_pose(seg, max(t - seg.path_start_time, 0.0))
        X_WT = RigidTransform(RotationMatrix(R_path), p_path)
        if t < seg.path_start_time:  # min-jerk blend from the grasp pose
            s = (t - seg.grasp_time) / (seg.path_start_time - seg.grasp_time)
            s = s ** 3 * (10 - 15 * s + 6 * s * s)
            aa = X_WT.rotation().multiply(X_WT0.rotation().inverse()).ToAngleAxis()
            R = RotationMatrix(AngleAxis(s * aa.angle(), aa.axis())).multiply(X_WT0.rotation())
            X_WT = RigidTransform(R, (1 - s) * X_WT0.translation() + s * p_path)
        X_WHt = X_WT.multiply(X_TH)
        err = X_WHt.rotation().multiply(R_H.inverse()).ToAngleAxis()
        f = cfg.stiffness * (X_WHt.translation() - p_H) - cfg.damping * V[:3]
        tau = cfg.rotational_stiffness * err.axis() * err.angle() - cfg.rotational_damping * V[3:]
        w = op.GetOutputPort("operator_wrench").Eval(ctx)
        np.testing.assert_allclose(w, np.r_[f, tau], rtol=0, atol=1e-12)
        target = op.GetOutputPort("hand_target").Eval(ctx)
        np.testing.assert_allclose(target[:3], X_WT.translation(), rtol=0, atol=1e-14)
        np.testing.assert_allclose(target[3:], X_WT.rotation().ToQuaternion().wxyz(), rtol=0,
                                   atol=1e-14)


def test_human_like_line_by_hand():
    # cycle k's stroke end (phase k + 1/4) is at the time HandTiming gives, at the reach
    # half the length times the size factor there; between cycles the hand never jumps
    from drake_vic.sim.human import HumanConfig
    from drake_vic.sim.operator import hand_timing

    human = HumanConfig(period_jitter=0.08, amplitude_jitter=0.1, period_drift=0.1, seed=9)
    seg = _segment(direction_deg=90.0, cycles=2.0, human=human)
    timing = hand_timing(seg)
    for k in range(2):
        phi = k + 0.25
        p, _ = hand_path_pose(seg, timing.time_of_phase(phi))
        reach = 0.5 * 0.2 * timing.amplitude(phi)
        np.testing.assert_allclose(p, [0.5, 0.1 + reach, 0.3 - 0.01], atol=1e-12)
    t_1 = timing.time_of_phase(1.0)  # the cycle boundary
    p_a, _ = hand_path_pose(seg, t_1 - 1e-9)
    p_b, _ = hand_path_pose(seg, t_1 + 1e-9)
    assert np.linalg.norm(p_b - p_a) < 1e-9
    # the given timing is the one the segment makes
    np.testing.assert_array_equal(hand_path_pose(seg, 3.3, timing=timing)[0],
                                  hand_path_pose(seg, 3.3)[0])


def _recording(tmp_path):
    """An ellipse recorded 0.8 m up (a table's height) with the tool straight down."""
    from drake_vic.control.pose_math import rotation_to_quat
    from drake_vic.sim.recordings import save_recording

    t = np.linspace(0.0, 6.0, 121)
    th = 2.0 * math.pi * t / 6.0
    p = np.column_stack([0.5 + 0.02 * np.cos(th), 0.7 + 0.01 * np.sin(th), 0.8 + 0 * th])
    q = np.tile(rotation_to_quat(RotationMatrix.MakeXRotation(math.pi).matrix()), (121, 1))
    return save_recording(tmp_path / "ellipse.npz", t, p, q)


def test_recorded_path_placed_by_hand(tmp_path):
    rec = _recording(tmp_path)
    seg = _segment(shape="recorded", recording=str(rec), period=6.0, yaw_deg=90.0)
    # t = 0: 2 cm along the recording's x from its mean; turned 90 deg about the normal
    # that is world +y; the mean lands on the surface point, the hand aims 1 cm below
    p, R = hand_path_pose(seg, 0.0)
    np.testing.assert_allclose(p, [0.5, 0.1 + 0.02, 0.3 - 0.01], atol=1e-12)
    R_expected = (RotationMatrix.MakeZRotation(math.pi / 2)
                  @ RotationMatrix.MakeXRotation(math.pi)).matrix()
    np.testing.assert_allclose(R, R_expected, atol=1e-12)
    # a quarter period: 1 cm along the recording's y, i.e. world -x
    p, _ = hand_path_pose(seg, 1.5)
    np.testing.assert_allclose(p, [0.5 - 0.01, 0.1, 0.29], atol=1e-12)
    # replayed at another period: the time scaled
    p_slow, _ = hand_path_pose(_segment(shape="recorded", recording=str(rec), period=12.0,
                                        yaw_deg=90.0), 3.0)
    np.testing.assert_allclose(p_slow, p, atol=1e-12)
    # on a surface tilted 30 deg about world x: the offsets turn with it, the hand aims
    # along its normal
    tilt = math.radians(30.0)
    seg_t = _segment(shape="recorded", recording=str(rec), period=6.0,
                     surface_rpy=[tilt, 0.0, 0.0])
    p, R = hand_path_pose(seg_t, 1.5)
    R_WS = RotationMatrix.MakeXRotation(tilt).matrix()
    np.testing.assert_allclose(p, [0.5, 0.1, 0.3] + R_WS @ [0.0, 0.01, -0.01], atol=1e-12)
    np.testing.assert_allclose(R[:, 2], -R_WS[:, 2], atol=1e-12)
    # periodic: one period later, the same pose
    np.testing.assert_allclose(hand_path_pose(seg_t, 7.5)[0], p, atol=1e-12)


def test_system_follows_the_human_and_recorded_paths(tmp_path):
    from pydrake.systems.analysis import Simulator

    from drake_vic.sim.human import HumanConfig

    rec = _recording(tmp_path)
    human = HumanConfig(period_jitter=0.05, dwell=0.2, hesitation_cycle=0,
                        hesitation_duration=0.7, seed=2)
    segs = [_segment(cycles=2.0, human=human, release_time=11.0),
            _segment(shape="recorded", recording=str(rec), period=6.0, grasp_time=12.0,
                     path_start_time=13.0, release_time=20.0, yaw_deg=20.0)]
    op = SimulatedOperator(segs, config=OperatorConfig())
    sim = Simulator(op)
    ctx = sim.get_mutable_context()
    op.GetInputPort("handle_pose").FixValue(ctx, _pose([0.4, 0.0, 0.5], np.eye(3)))
    op.GetInputPort("handle_twist").FixValue(ctx, np.zeros(6))
    for t, i in ((2.5, 0), (4.1, 0), (9.9, 0), (12.999, None), (13.5, 1), (18.2, 1)):
        sim.AdvanceTo(t)
        if i is None:  # in the approach: nearly onto the path's start
            p0, _ = hand_path_pose(segs[1], 0.0)
            assert np.linalg.norm(op.GetOutputPort("hand_target").Eval(ctx)[:3] - p0) < 1e-6
            continue
        seg = segs[i]
        p, R = hand_path_pose(seg, t - seg.path_start_time)
        target = op.GetOutputPort("hand_target").Eval(ctx)
        np.testing.assert_allclose(target[:3], p, atol=1e-14)
        np.testing.assert_allclose(RotationMatrix(Quaternion_(target[3:])).matrix(), R,
                                   atol=1e-12)


def Quaternion_(wxyz):
    from pydrake.common.eigen_geometry import Quaternion

    return Quaternion(np.asarray(wxyz) / np.linalg.norm(wxyz))


def test_recorded_segment_needs_its_file():
    with pytest.raises(ConfigError, match="recording"):
        SimulatedOperator([_segment(shape="recorded")])


def test_fast_human_timed_path_agrees_with_hand_path_pose():
    # the system's path of a human-timed formula shape (its constants at the timing's phase
    # and size) is the readable hand_path_pose, for every shape (rounding only)
    from drake_vic.sim.human import HumanConfig
    from drake_vic.sim.operator import _hand_path_pose_phase, _PathConstants, hand_timing

    human = HumanConfig(period_jitter=0.05, amplitude_jitter=0.1, period_drift=-0.1,
                        dwell=0.15, seed=6)
    for shape in ("line", "circle", "figure8", "tilt"):
        seg = _segment(shape=shape, surface_rpy=[0.3, -0.4, 1.1], size=[0.12, 0.05],
                       direction_deg=35.0, yaw_deg=-50.0, tilt_deg=15.0, press_depth=0.02,
                       cycles=2.0, human=human)
        consts, timing = _PathConstants(seg), hand_timing(seg)
        for tau in (0.0, 0.37, 1.0, 2.9, 7.3):
            psi, size = timing(tau)
            p, R = hand_path_pose(seg, tau)
            p_fast, R_fast = _hand_path_pose_phase(consts, 2.0 * math.pi * psi, size)
            np.testing.assert_allclose(p_fast, p, rtol=0, atol=1e-15)
            np.testing.assert_allclose(R_fast, R, rtol=0, atol=1e-15)


# --- a hand that lets go when the robot takes over (human.release_when_autonomous) ------
def _released_hand(seg, gamma_breaks, gamma_values, until):
    """Simulate the operator alone with ``perceived_autonomy`` a step function of time
    (``gamma_values[k]`` from ``gamma_breaks[k]`` on) to ``until``; its release times."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource, TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    builder = DiagramBuilder()
    op = builder.AddSystem(SimulatedOperator([seg], config=OperatorConfig()))
    breaks = list(gamma_breaks) + [1e3]
    gamma = PiecewisePolynomial.ZeroOrderHold(breaks, np.array([list(gamma_values)
                                                                + [gamma_values[-1]]]))
    source = builder.AddSystem(TrajectorySource(gamma))
    builder.Connect(source.get_output_port(), op.GetInputPort("perceived_autonomy"))
    pose = builder.AddSystem(ConstantVectorSource(_pose([0.5, 0.1, 0.3], np.eye(3))))
    builder.Connect(pose.get_output_port(), op.GetInputPort("handle_pose"))
    twist = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
    builder.Connect(twist.get_output_port(), op.GetInputPort("handle_twist"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(until)
    root = sim.get_mutable_context()
    return op, op.GetMyContextFromRoot(root), root


def test_hand_lets_go_a_moment_after_it_feels_the_takeover():
    from drake_vic.sim.human import HumanConfig

    # gamma 0.96 from 7.3 s: the hand lets go release_delay = 1 s later, at 8.3 s
    seg = _segment(release_time=30.0, human=HumanConfig(release_when_autonomous=True))
    op, ctx, root = _released_hand(seg, [0.0, 7.3], [0.0, 0.96], until=9.0)
    (release,) = op.release_times(ctx)
    assert release == pytest.approx(8.3, abs=0.005)  # the 2 ms update grid
    grasp = op.GetOutputPort("grasping")
    root.SetTime(release + 0.25)  # half-way through the 0.5 s min-jerk ramp-out
    assert grasp.Eval(ctx)[0] == pytest.approx(0.5, abs=0.02)
    root.SetTime(release + 0.6)
    assert grasp.Eval(ctx)[0] == 0.0
    assert op.GetOutputPort("segment").Eval(ctx)[0] == -1.0
    # below the felt level the hand holds on as scheduled
    op, ctx, _ = _released_hand(seg, [0.0, 7.3], [0.0, 0.94], until=9.0)
    assert op.release_times(ctx) == [30.0]
    # and before the strokes (the approach) nothing is felt: autonomy at 1.5 s, path at 2 s
    # -> the first update on the path feels it, 2.0 + 1 s
    op, ctx, _ = _released_hand(seg, [0.0, 1.5], [0.0, 0.99], until=4.0)
    assert op.release_times(ctx)[0] == pytest.approx(3.0, abs=0.005)


def test_hand_holds_on_when_the_robot_gives_the_task_back():
    from drake_vic.sim.human import HumanConfig

    # felt at 5 s (release planned at 7.5 s with a 2.5 s delay); gamma falls to 0.5 at 6 s,
    # so the hand holds on; felt again at 12 s: release at 14.5 s
    seg = _segment(release_time=30.0, human=HumanConfig(release_when_autonomous=True,
                                                        release_delay=2.5))
    op, ctx, _ = _released_hand(seg, [0.0, 5.0, 6.0, 12.0], [0.0, 0.97, 0.5, 0.97], until=11.5)
    assert op.release_times(ctx) == [30.0]
    op, ctx, _ = _released_hand(seg, [0.0, 5.0, 6.0, 12.0], [0.0, 0.97, 0.5, 0.97], until=15.0)
    assert op.release_times(ctx)[0] == pytest.approx(14.5, abs=0.005)


def test_hand_feels_a_takeover_only_after_a_compliant_robot():
    from drake_vic.sim.human import HumanConfig

    seg = _segment(release_time=30.0, human=HumanConfig(release_when_autonomous=True))
    # grasped while the robot is autonomous (gamma 0.99 throughout): no takeover felt
    op, ctx, _ = _released_hand(seg, [0.0], [0.99], until=10.0)
    assert op.release_times(ctx) == [30.0]
    # compliant from 3 s (gamma 0.3), autonomous again from 6 s: felt then, let go at 7 s;
    # a dip into 0.85 (above AUTONOMY_LOST) in between does not cancel it
    op, ctx, _ = _released_hand(seg, [0.0, 3.0, 6.0, 6.5], [0.99, 0.3, 0.99, 0.85],
                                until=10.0)
    assert op.release_times(ctx)[0] == pytest.approx(7.0, abs=0.005)


def test_a_release_not_yet_made_is_not_reported():
    from drake_vic.sim.human import HumanConfig

    # felt at 5 s, letting go at 6 s: at 5.5 s the hand still holds, and says so
    seg = _segment(release_time=30.0, human=HumanConfig(release_when_autonomous=True))
    op, ctx, _ = _released_hand(seg, [0.0, 5.0], [0.0, 0.99], until=5.5)
    assert op.release_times(ctx) == [30.0]
    assert op.GetOutputPort("grasping").Eval(ctx)[0] == 1.0


def test_hand_never_lets_go_after_the_schedule():
    from drake_vic.sim.human import HumanConfig

    # felt 0.4 s before the drawn cycles end: the scheduled release stays
    seg = _segment(release_time=10.0, human=HumanConfig(release_when_autonomous=True))
    op, ctx, _ = _released_hand(seg, [0.0, 9.6], [0.0, 0.99], until=11.0)
    assert op.release_times(ctx) == [10.0]


def test_hand_that_lets_go_needs_the_perceived_autonomy():
    from pydrake.systems.analysis import Simulator

    from drake_vic.sim.human import HumanConfig

    seg = _segment(human=HumanConfig(release_when_autonomous=True))
    op = SimulatedOperator([seg], config=OperatorConfig())
    sim = Simulator(op)
    ctx = sim.get_mutable_context()
    op.GetInputPort("handle_pose").FixValue(ctx, _pose([0.5, 0.1, 0.3], np.eye(3)))
    op.GetInputPort("handle_twist").FixValue(ctx, np.zeros(6))
    with pytest.raises(Exception, match="release_when_autonomous needs"):
        sim.AdvanceTo(3.0)
