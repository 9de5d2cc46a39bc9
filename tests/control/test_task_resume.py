"""A held task resumed after a hand-back that nobody followed (the regulator's option
``resume_quiet_time``, autonomy_regulator_core.py) and the desired pose TaskResume holds and
leads back (task_resume.py): each rule against values worked out by hand, for the readable
core and its fast path."""

import math

import numpy as np
import pytest
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from drake_vic.config_util import ConfigError
from drake_vic.control._autonomy_regulator_fast import AutonomyCoreFast
from drake_vic.control.autonomy_regulator_core import (
    NEW_DEMONSTRATION_PERIODS,
    RESUME_HELD_TIME,
    RESUME_RETURN_GAMMA,
    AutonomyConfig,
    AutonomyCore,
)
from drake_vic.control.pose_math import quat_error_rotation_vector, quat_exp, quat_multiply
from drake_vic.control.task_resume import LAYOUT, TaskResume, shrink

DT = 0.002
Q = np.array([1.0, 0.0, 0.0, 0.0])
POSE = np.r_[0.5, 0.1, 0.3, Q]
STILL = np.zeros(6)
MOVING = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])  # 10 cm/s, far above the 2.5 cm/s gate
CONFIG = dict(nu1=4500.0, timing_tolerance_speed=0.01, gamma_r_min=0.2,
              motion_gate_rise_only=True, xi_min=0.2, resume_quiet_time=1.0)


@pytest.fixture(params=[AutonomyCore, AutonomyCoreFast], ids=["readable", "fast"])
def Core(request):
    return request.param


def _handed_back(core):
    """A state that took over and was then pushed back to gamma 0 (xi high: the push)."""
    L = core.layout
    x = core.state(1.0, 0.0, taken_over=1.0)
    assert x[L.held] == 1.0
    for _ in range(round(3.0 / DT)):
        core.update(x, POSE, POSE, MOVING, 2.0, learned_periods=6.0)  # 2 W pushed in
        if x[L.gamma] == 0.0:
            break
    assert x[L.gamma] == 0.0 and x[L.taken_over] == 0.0 and x[L.held] == 1.0
    assert x[L.demonstrated] == 0.0 and x[L.learned_before] == 6.0
    return x


def _settle_xi(core, x):
    """xi back below xi_min with the robot moving (so no quiet time yet)."""
    L = core.layout
    while x[L.xi] > core.config.xi_min:
        core.update(x, POSE, POSE, MOVING, 0.0, rise_allowed=False, learned_periods=6.0)
    assert x[L.clock] == 0.0 and x[L.resuming] == 0.0 and x[L.gamma] == 0.0


def _resumed(core):
    """A handed-back state at the cycle its resume begins (still, xi settled)."""
    x = _handed_back(core)
    _settle_xi(core, x)
    while x[core.layout.resuming] == 0.0:
        core.update(x, POSE, POSE, STILL, 0.0)
    return x


def test_the_option_off_is_the_state_without_it():
    assert AutonomyCore(AutonomyConfig(), DT).layout.names == ("gamma", "xi")
    tolerant = AutonomyCore(AutonomyConfig(timing_tolerance_speed=0.01), DT)
    assert tolerant.layout.names == ("gamma", "xi", "taken_over")
    resumes = AutonomyCore(AutonomyConfig(resume_quiet_time=1.0), DT)
    assert resumes.layout.names == ("gamma", "xi", "taken_over", "held", "clock", "resuming",
                                    "demonstrated", "learned_before")
    with pytest.raises(ConfigError, match="resume_quiet_time"):
        AutonomyConfig(resume_quiet_time=-1.0).validate()
    with pytest.raises(ConfigError, match="resume_rate"):
        AutonomyConfig(resume_rate=0.0).validate()


def test_a_still_robot_resumes_after_the_quiet_time_and_gamma_rises_at_the_resume_rate(Core):
    core = Core(AutonomyConfig(**CONFIG), DT)
    L = core.layout
    x = _handed_back(core)
    _settle_xi(core, x)
    # still: 1.0 s of quiet is 500 cycles (by hand: 1.0 / 0.002), then it resumes
    n = 0
    while x[L.resuming] == 0.0:
        # (the AFO lost the task period in the push: gamma may not rise by the paper's rate)
        core.update(x, POSE, POSE, STILL, 0.0, rise_allowed=False, learned_periods=6.0)
        n += 1
        assert x[L.gamma] == 0.0 and n <= 502
    assert abs(n - 500) <= 1
    assert core.learning_factor(x) == 0.0  # nobody demonstrates: nothing is learned
    assert core.holds_task(x)
    # zero error, xi <= xi_min: the bracket is 1, so gamma = r_res t (r_res 1 / s), still
    xi = float(x[L.xi])
    for k in range(1, 401):
        core.update(x, POSE, POSE, STILL, 0.0, rise_allowed=False)  # (a held task: ignored)
        assert x[L.gamma] == pytest.approx(k * DT * 1.0, abs=1e-12)
    assert xi <= core.config.xi_min
    # ... until the takeover, where it runs the task again (zeta back to (1 - gamma)^2)
    while x[L.taken_over] == 0.0:
        core.update(x, POSE, POSE, STILL, 0.0)
    assert x[L.gamma] == pytest.approx(0.95, abs=DT) and x[L.resuming] == 0.0
    assert core.learning_factor(x) == pytest.approx((1.0 - x[L.gamma]) ** 2)


def test_the_quiet_time_restarts_when_the_robot_moves_or_xi_is_high(Core):
    core = Core(AutonomyConfig(**CONFIG), DT)
    L = core.layout
    x = _handed_back(core)
    _settle_xi(core, x)
    for _ in range(400):  # 0.8 s still
        core.update(x, POSE, POSE, STILL, 0.0)
    assert x[L.clock] == pytest.approx(0.8, abs=1e-9)
    core.update(x, POSE, POSE, MOVING, 0.0)  # moved: again from 0
    assert x[L.clock] == 0.0
    x[L.xi] = 0.3  # above xi_min (0.2): a person pushing on a still robot
    core.update(x, POSE, POSE, STILL, 0.3)
    assert x[L.clock] == 0.0 and x[L.resuming] == 0.0


def test_a_person_who_moves_the_robot_while_it_resumes_keeps_it(Core):
    core = Core(AutonomyConfig(**CONFIG), DT)
    L = core.layout
    x = _resumed(core)
    for _ in range(100):
        core.update(x, POSE, POSE, STILL, 0.0)
    gamma = float(x[L.gamma])
    assert gamma == pytest.approx(0.2, abs=DT)
    # moved, 2 cm from the held pose: gamma falls at the paper's rate (bracket 1 - 4500 x
    # 0.02^2 = -0.8, S_m not gating a fall); a moment's motion (the sponge settling under
    # the held pose) is not a person: the resume ends after RESUME_HELD_TIME of it (100
    # cycles, by hand 0.2 / 0.002), the task dropped
    away = np.r_[POSE[:3] + [0.0, 0.02, 0.0], Q]
    n = 0
    while x[L.resuming] == 1.0:
        core.update(x, POSE, away, MOVING, 0.0)
        n += 1
        assert n <= 101
    assert abs(n - round(RESUME_HELD_TIME / DT)) <= 1
    assert x[L.held] == 0.0 and x[L.gamma] < gamma
    for _ in range(round(5.0 / DT)):  # and never resumes again, however still
        core.update(x, POSE, POSE if x[L.gamma] == 0.0 else away, STILL, 0.0)
    assert x[L.resuming] == 0.0 and x[L.gamma] == 0.0


def test_a_resumed_gamma_waits_at_the_return_level_until_back_on_task(Core):
    core = Core(AutonomyConfig(**CONFIG), DT)
    L = core.layout
    x = _resumed(core)
    for _ in range(round(1.0 / DT)):  # held, still (TaskResume not yet back): up to 0.9
        core.update(x, POSE, POSE, STILL, 0.0, back_on_task=False)
    assert x[L.gamma] == RESUME_RETURN_GAMMA
    for _ in range(round(2.0 / DT)):  # on its way back (moving): held at 0.9, not aborted
        core.update(x, POSE, POSE, MOVING, 0.0, back_on_task=False)
    assert x[L.gamma] == RESUME_RETURN_GAMMA and x[L.resuming] == 1.0 and x[L.held] == 1.0
    assert x[L.taken_over] == 0.0
    core.update(x, POSE, POSE, MOVING, 0.0, back_on_task=True)  # back: it rises on
    assert x[L.gamma] == pytest.approx(RESUME_RETURN_GAMMA + DT * 1.0, abs=1e-12)
    while x[L.taken_over] == 0.0:
        core.update(x, POSE, POSE, MOVING, 0.0)
    assert x[L.resuming] == 0.0 and x[L.held] == 1.0


def test_a_settling_moment_or_a_push_while_it_resumes(Core):
    core = Core(AutonomyConfig(**CONFIG), DT)
    L = core.layout
    x = _resumed(core)
    for _ in range(50):  # 0.1 s of motion, then still: it goes on resuming
        core.update(x, POSE, POSE, MOVING, 0.0)
    core.update(x, POSE, POSE, STILL, 0.0)
    assert x[L.resuming] == 1.0 and x[L.clock] == 0.0
    x[L.xi] = 0.3  # above xi_min: power put in by a person
    core.update(x, POSE, POSE, STILL, 0.3)
    assert x[L.resuming] == 0.0 and x[L.held] == 0.0


def test_a_new_demonstration_drops_the_held_task(Core):
    # what the DMP learned while the robot moved counts, not while it stood still (its
    # learned_periods run whenever it has a phase): 1.4 periods learned still, then 1.4
    # moving keep the task; 0.1 more while moving is NEW_DEMONSTRATION_PERIODS (1.5): dropped
    core = Core(AutonomyConfig(**CONFIG), DT)
    L = core.layout
    x = _handed_back(core)
    _settle_xi(core, x)  # (moved at 6.0 learned: nothing demonstrated yet)
    assert x[L.demonstrated] == 0.0
    core.update(x, POSE, POSE, STILL, 0.0, rise_allowed=False, learned_periods=7.4)
    assert x[L.demonstrated] == 0.0 and x[L.held] == 1.0
    core.update(x, POSE, POSE, MOVING, 0.0, rise_allowed=False, learned_periods=8.8)
    assert x[L.demonstrated] == pytest.approx(1.4) and x[L.held] == 1.0
    core.update(x, POSE, POSE, MOVING, 0.0, rise_allowed=False, learned_periods=math.nan)
    assert x[L.demonstrated] == pytest.approx(1.4) and x[L.held] == 1.0  # (no reading)
    core.update(x, POSE, POSE, MOVING, 0.0, rise_allowed=False, learned_periods=8.9)
    assert x[L.demonstrated] == pytest.approx(1.4)  # (after a NaN: counted from here on)
    core.update(x, POSE, POSE, MOVING, 0.0, rise_allowed=False, learned_periods=9.0)
    assert x[L.held] == 0.0  # 1.5 demonstrated: a new task, the old one dropped
    for _ in range(round(2.0 / DT)):
        core.update(x, POSE, POSE, STILL, 0.0, rise_allowed=False, learned_periods=9.0)
    assert x[L.resuming] == 0.0


def test_a_resume_needs_a_takeover_above_the_way_back():
    with pytest.raises(ConfigError, match="takeover_gamma"):
        AutonomyConfig(resume_quiet_time=1.0, takeover_gamma=0.9).validate()
    AutonomyConfig(resume_quiet_time=0.0, takeover_gamma=0.9).validate()  # (off: any)
    with pytest.raises(ConfigError, match="takeover_gamma"):
        TaskResume(takeover_gamma=0.85)


def test_the_first_demonstration_let_go_holds_no_task(Core):
    # never taken over: still for 5 s after the hand let go, gamma stays 0 (it stands
    # compliant where it was let go)
    core = Core(AutonomyConfig(**CONFIG), DT)
    L = core.layout
    x = core.initial_state()
    for _ in range(round(5.0 / DT)):
        core.update(x, POSE, POSE, STILL, 0.0, rise_allowed=False, learned_periods=0.0)
    assert x[L.held] == 0.0 and x[L.resuming] == 0.0 and x[L.gamma] == 0.0


# -- TaskResume ------------------------------------------------------------------------


def _resume_system(dmp_pose, dmp_twist, measured, normal_force=5.0):
    builder = DiagramBuilder()
    dut = builder.AddSystem(TaskResume(time_step=DT))
    sources = {}
    for name, value in (("pose_desired", dmp_pose), ("twist_desired", dmp_twist),
                        ("pose_measured", measured), ("resuming", [1.0]), ("autonomy", [0.0]),
                        ("period", [3.0]), ("period_estimate", [3.0]),
                        ("wrench_conditioned", [0.0, 0.0, -normal_force, 0.0, 0.0, 0.0])):
        sources[name] = builder.AddSystem(ConstantVectorSource(np.asarray(value, float)))
        builder.Connect(sources[name].get_output_port(), dut.GetInputPort(name))
    diagram = builder.Build()
    return diagram, dut, sources


def _step(diagram, dut, context, sources, resuming, gamma, period=3.0, estimate=None):
    estimate = period if estimate is None else estimate
    for name, value in (("resuming", resuming), ("autonomy", gamma), ("period", period),
                        ("period_estimate", estimate)):
        src = sources[name]
        src.get_mutable_source_value(
            diagram.GetMutableSubsystemContext(src, context)).SetFromVector([value])
    sub = diagram.GetMutableSubsystemContext(dut, context)
    state = dut.EvalUniquePeriodicDiscreteUpdate(sub)
    sub.SetDiscreteState(state.value(0))
    pose = dut.GetOutputPort("pose_desired_resumed").Eval(sub)
    twist = dut.GetOutputPort("twist_desired_resumed").Eval(sub)
    return pose, twist, sub.get_discrete_state(0).value()


def test_task_resume_holds_then_leads_back_at_the_bounded_speed():
    # the DMP's pose 5 cm along x, 1 cm along the TCP z (the measured TCP z is base z) and
    # 0.2 rad (about z) from where the robot stands when it resumes
    angle = 0.2
    q_dmp = np.array([math.cos(angle / 2), 0.0, 0.0, math.sin(angle / 2)])
    dmp_pose = np.r_[0.55, 0.1, 0.31, q_dmp]
    dmp_twist = np.array([0.06, 0.0, 0.0, 0.0, 0.0, 0.1])
    diagram, dut, sources = _resume_system(dmp_pose, dmp_twist, POSE)
    context = diagram.CreateDefaultContext()
    pose, twist, x = _step(diagram, dut, context, sources, 1.0, 0.0)
    # held where it stands in the plane, with the DMP's depth along the TCP z, at rest
    measured = np.r_[0.5, 0.1, 0.31, Q]
    np.testing.assert_allclose(pose, measured, atol=1e-15)
    np.testing.assert_array_equal(twist, np.zeros(6))
    for _ in range(10):
        pose, twist, x = _step(diagram, dut, context, sources, 1.0, 0.5)
    np.testing.assert_allclose(pose, measured, atol=1e-15)
    back = dut.GetOutputPort("back_on_task")
    assert back.Eval(diagram.GetMutableSubsystemContext(dut, context))[0] == 0.0
    # stiff (gamma at the return level, 0.9): the pose does not step (still the held one) ...
    pose, twist, x = _step(diagram, dut, context, sources, 1.0, 0.9)
    np.testing.assert_allclose(pose[:3], measured[:3], atol=1e-15)
    assert abs(quat_error_rotation_vector(pose[3:], measured[3:])[2]) < 1e-12
    # ... and goes back at 5 cm/s and 0.25 rad/s: after n cycles the offset is 5 cm - n
    # 0.1 mm and 0.2 rad - n 0.5 mrad (by hand), the twist the DMP's plus that rate
    for n in range(1, 301):
        pose, twist, x = _step(diagram, dut, context, sources, 1.0, 0.9)
        left = max(0.05 - n * DT * TaskResume.BACK_SPEED, 0.0)
        assert pose[0] - dmp_pose[0] == pytest.approx(-left, abs=1e-12)
        turn = max(angle - n * DT * TaskResume.BACK_ANGULAR_SPEED, 0.0)
        # (the held orientation is the identity: offset -0.2 rad about z shrinking)
        assert quat_error_rotation_vector(pose[3:], q_dmp)[2] == pytest.approx(-turn,
                                                                               abs=1e-12)
        if left > DT * TaskResume.BACK_SPEED:
            assert twist[0] == pytest.approx(0.06 + TaskResume.BACK_SPEED, abs=1e-9)
        if turn > DT * TaskResume.BACK_ANGULAR_SPEED:
            assert twist[5] == pytest.approx(0.1 + TaskResume.BACK_ANGULAR_SPEED, abs=1e-9)
    # 0.05 / 0.05 = 1.0 s: back on the DMP's pose (500 cycles), the orientation at 0.8 s
    sub = diagram.GetMutableSubsystemContext(dut, context)
    assert back.Eval(sub)[0] == 0.0  # on its way back
    for _ in range(250):
        pose, twist, x = _step(diagram, dut, context, sources, 1.0, 0.9)
    np.testing.assert_allclose(pose, dmp_pose, atol=1e-12)
    np.testing.assert_allclose(twist, dmp_twist, atol=1e-12)
    assert not x[LAYOUT.offset].any() and back.Eval(sub)[0] == 1.0
    # back, and taken over: the resume ends, the DMP's pose goes through (no new hold)
    pose, _, x = _step(diagram, dut, context, sources, 1.0, 0.95)
    pose, _, x = _step(diagram, dut, context, sources, 0.0, 0.96)
    np.testing.assert_array_equal(pose, dmp_pose)
    assert x[LAYOUT.holding] == 0.0


@pytest.mark.parametrize("depth, force, kept", [
    (0.01, 5.0, 0.01),  # pressed on a surface: the DMP's 1 cm along the TCP z kept
    (0.05, 5.0, 0.0236),  # ... at most d_max (the default's: sqrt(1 / (2 x 4500 x 0.2)))
    (-0.01, 5.0, 0.0),  # (the DMP above the robot: nothing to press)
    (0.01, 0.5, 0.0),  # out of contact (0.5 N, below 1 N): held where it is
])
def test_task_resume_keeps_the_press_it_had(depth, force, kept):
    dmp_pose = np.r_[0.55, 0.1, 0.3 + depth, Q]  # (the TCP z is base z here)
    diagram, dut, sources = _resume_system(dmp_pose, np.zeros(6), POSE, normal_force=force)
    context = diagram.CreateDefaultContext()
    pose, _, _ = _step(diagram, dut, context, sources, 1.0, 0.0)
    np.testing.assert_allclose(pose, np.r_[0.5, 0.1, 0.3 + kept, Q], atol=1e-15)


def test_task_resume_ended_by_a_person_goes_back_without_a_step():
    # a person took the robot while its pose was held: the pose goes back to the DMP's as
    # on the way back, at 5 cm/s (no step of the desired pose under their hand), and no
    # new hold begins while the (ended) resume is not raised again
    dmp_pose = np.r_[0.55, 0.1, 0.3, Q]
    diagram, dut, sources = _resume_system(dmp_pose, np.zeros(6), POSE)
    context = diagram.CreateDefaultContext()
    _step(diagram, dut, context, sources, 1.0, 0.0)
    _step(diagram, dut, context, sources, 1.0, 0.3)
    pose, _, x = _step(diagram, dut, context, sources, 0.0, 0.3)  # ended while held
    np.testing.assert_allclose(pose, POSE, atol=1e-15)
    assert x[LAYOUT.holding] == 0.0
    for n in range(1, 11):
        pose, _, x = _step(diagram, dut, context, sources, 0.0, 0.2)
        assert pose[0] == pytest.approx(0.5 + n * DT * TaskResume.BACK_SPEED, abs=1e-12)
    assert x[LAYOUT.holding] == 0.0


def test_task_resume_holds_once_per_resume():
    # back on the DMP's pose while the regulator still resumes, gamma dipping below 0.9:
    # no second hold (it begins on the rise of resuming only)
    dmp_pose = np.r_[0.5001, 0.1, 0.3, Q]
    diagram, dut, sources = _resume_system(dmp_pose, np.zeros(6), POSE)
    context = diagram.CreateDefaultContext()
    _step(diagram, dut, context, sources, 1.0, 0.0)
    _, _, x = _step(diagram, dut, context, sources, 1.0, 0.9)  # the way back: 0.1 mm
    _, _, x = _step(diagram, dut, context, sources, 1.0, 0.9)
    assert not x[LAYOUT.offset].any()
    pose, _, x = _step(diagram, dut, context, sources, 1.0, 0.85)
    np.testing.assert_array_equal(pose, dmp_pose)
    assert x[LAYOUT.holding] == 0.0


def test_task_resume_holds_the_period_run_at_alone_until_a_person_takes_the_robot():
    # period: the AFO's (handed on, to the timing follower); estimate: the period the robot
    # has (the follower's), kept while alone
    diagram, dut, sources = _resume_system(np.r_[0.5, 0.1, 0.3, Q], np.zeros(6), POSE)
    context = diagram.CreateDefaultContext()
    sub = diagram.GetMutableSubsystemContext(dut, context)
    out = dut.GetOutputPort("period_resumed")

    def step(resuming, gamma, period, estimate):
        _step(diagram, dut, context, sources, resuming, gamma, period, estimate)
        return out.Eval(sub)[0]

    assert step(0.0, 0.0, 2.8, 2.9) == 2.8  # taught: the AFO's
    for _ in range(3):  # alone: the AFO's; the estimate (3.1 s, followed) kept
        assert step(0.0, 1.0, 3.33, 3.1) == 3.33
    for period in (3.2, 3.25):  # pushed back (gamma 0): the oscillators moved, passed on
        assert step(0.0, 0.0, period, period) == period
    # from the resume on, the task's 3.1 s, also once alone again ...
    for gamma in (0.0, 0.5):
        assert step(1.0, gamma, 3.3, 3.34) == 3.1
    for _ in range(3):
        assert step(0.0, 1.0, 3.3, 3.1) == 3.1
    # ... until a person takes it (gamma below the takeover): the AFO's again
    assert step(0.0, 0.9, 3.3, 3.34) == 3.3


def test_shrink_by_hand():
    np.testing.assert_allclose(shrink(np.array([3.0, 4.0, 0.0]), 1.0), [2.4, 3.2, 0.0])
    np.testing.assert_array_equal(shrink(np.array([0.3, 0.4, 0.0]), 0.5), np.zeros(3))
    # the offset pose composition: Exp(delta_r) q_DMP, delta_r = rotvec(hold conj(q_DMP))
    q_dmp = quat_exp(np.array([0.0, 0.1, 0.0]))
    hold = quat_exp(np.array([0.05, 0.0, 0.0]))
    r = np.array(quat_error_rotation_vector(hold, q_dmp))
    np.testing.assert_allclose(quat_multiply(quat_exp(0.5 * r), q_dmp), hold, atol=1e-15)


# -- the DMP keeps the task it runs alone ----------------------------------------------


def test_the_dmp_puts_back_the_task_it_ran_alone_when_it_resumes():
    from drake_vic.control.periodic_dmp import PeriodicDMP

    dmp = PeriodicDMP(initial_pose=POSE, time_step=DT)
    context = dmp.CreateDefaultContext()
    core, L = dmp.core, dmp.core.layout
    t = [0.0]

    def run(task, zeta, steps):
        """Steps on a 4 s circle of 5 cm (learned with zeta), the task input as given."""
        dmp.GetInputPort("learning_factor").FixValue(context, [zeta])
        dmp.GetInputPort("period").FixValue(context, [4.0])
        dmp.GetInputPort("task").FixValue(context, [task])
        for _ in range(steps):
            a = 2.0 * math.pi * t[0] / 4.0
            pose = POSE.copy()
            pose[:2] += 0.05 * np.array([math.cos(a), math.sin(a)])
            dmp.GetInputPort("pose_measured").FixValue(context, pose)
            state = dmp.EvalUniquePeriodicDiscreteUpdate(context)
            context.SetDiscreteState(state)
            t[0] += DT
        return context.get_discrete_state(0).get_value().copy()

    run(0.0, 1.0, 2000)  # taught for 4 s
    alone = run(1.0, 0.0, 10)  # alone: kept aside
    pushed = run(0.0, 1.0, 500)  # handed back: 1 s learned on whatever the robot did
    assert not np.array_equal(pushed[L.weights], alone[L.weights])
    resumed = run(2.0, 0.0, 1)  # the resume: the task it ran alone, weights and covariances
    np.testing.assert_array_equal(resumed[L.weights], alone[L.weights])
    # the covariances then took one RLS step, P / (lambda + Psi P) with 0 <= Psi <= 1 (by
    # hand from eq:dmpupdate): within [1 / (lambda + P), 1 / lambda] of what was kept
    P = alone[L.covariance]

    def one_step_of(Q):
        r = Q / P
        return np.all((r >= 1.0 / (0.999 + P) - 1e-12) & (r <= 1.0 / 0.999 + 1e-12))

    assert one_step_of(resumed[L.covariance]) and not one_step_of(pushed[L.covariance])
    assert resumed[L.phase] != alone[L.phase]  # (only the task: the phase ran on)
    # put back once: learning while it resumes (zeta is 0 then; here 1) is not undone
    again = run(2.0, 1.0, 5)
    assert not np.array_equal(again[L.weights], alone[L.weights])
    # without the input nothing is kept: the state as the core alone steps it
    bare = PeriodicDMP(initial_pose=POSE, time_step=DT)
    bare_context = bare.CreateDefaultContext()
    assert not bare.GetInputPort("task").HasValue(bare_context)


def test_a_robot_held_against_its_way_back_gives_up_the_task(Core):
    # stiff at 0.9, walking back, but held 2 cm from where it should be (bracket 1 - 4500 x
    # 0.02^2 = -0.8: gamma falls): after RESUME_HELD_TIME of it the resume ends, dropped
    core = Core(AutonomyConfig(**CONFIG), DT)
    L = core.layout
    x = _handed_back(core)
    _settle_xi(core, x)
    while x[L.gamma] < RESUME_RETURN_GAMMA:
        core.update(x, POSE, POSE, STILL, 0.0, back_on_task=False)
    away = np.r_[POSE[:3] + [0.0, 0.02, 0.0], Q]
    n = 0
    while x[L.resuming] == 1.0:
        core.update(x, POSE, away, STILL, 0.0, back_on_task=False)
        n += 1
        assert n <= 101
    assert abs(n - round(RESUME_HELD_TIME / DT)) <= 1 and x[L.held] == 0.0
    # (a moment's disagreement does not: 0.1 s of it, then agreeing again)
    x = _handed_back(core)
    _settle_xi(core, x)
    while x[L.gamma] < RESUME_RETURN_GAMMA:
        core.update(x, POSE, POSE, STILL, 0.0, back_on_task=False)
    for _ in range(50):
        core.update(x, POSE, away, STILL, 0.0, back_on_task=False)
    core.update(x, POSE, POSE, STILL, 0.0, back_on_task=False)
    assert x[L.resuming] == 1.0 and x[L.clock] == 0.0


@pytest.mark.parametrize("h", [-0.03, 0.03])
def test_the_way_back_goes_across_at_the_higher_height(h):
    # the DMP's TCP z (into the surface) is base z: h < 0, the robot held 3 cm above the
    # DMP's pose (pushed off the surface): 4 cm across first, at its height, then 3 cm down;
    # h > 0, held 3 cm below it (beside a raised surface): 3 cm up first, then across. Each
    # at 5 cm/s: across 0.8 s, the height 0.6 s (by hand)
    dmp_pose = np.r_[0.54, 0.1, 0.3 - h, Q]
    diagram, dut, sources = _resume_system(dmp_pose, np.zeros(6), POSE, normal_force=0.0)
    context = diagram.CreateDefaultContext()
    _step(diagram, dut, context, sources, 1.0, 0.0)
    _step(diagram, dut, context, sources, 1.0, 0.9)  # the way back begins
    first, second = (0.8, 0.6) if h < 0 else (0.6, 0.8)
    for _ in range(round(first / DT)):
        pose, _, _ = _step(diagram, dut, context, sources, 1.0, 0.9)
    if h < 0:  # across done, still at its height
        np.testing.assert_allclose(pose[:3], [0.54, 0.1, 0.3], atol=1e-9)
    else:  # up done, not yet across
        np.testing.assert_allclose(pose[:3], [0.5, 0.1, 0.3 - h], atol=1e-9)
    for _ in range(round(second / DT)):
        pose, _, x = _step(diagram, dut, context, sources, 1.0, 0.9)
    np.testing.assert_allclose(pose[:3], dmp_pose[:3], atol=1e-12)
    assert not x[LAYOUT.offset].any()
