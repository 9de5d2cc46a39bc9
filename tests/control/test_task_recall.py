"""Recognizing and recalling stored tasks (task_recall_core.py, task_recall.py) and the
DMP's recall input: a hand replaying a stored cycle (another period, place and start phase)
is recognized within a period at the phase it is at; another shape never is; a recall the
hand disagrees with is dropped; storing makes a new task or updates the one it matches and
leaves the others alone."""

import math

import numpy as np
import pytest

from drake_vic.control.periodic_dmp_core import DMPConfig, PeriodicDMPCore
from drake_vic.control.task_recall_core import DROP_PERIODS, TaskRecallCore, cycle_residuals
from test_task_library import GOAL, a_task, sine_weights

DT = 0.002
TWO_PI = 2.0 * math.pi


def hand_pose(t: float, *, period: float, phase0: float, offset, amplitude: float = 0.05,
              shape: str = "line") -> np.ndarray:
    """The stored task's motion (y = g + a sin(phi), tool down) at ``period``, from phase
    ``phase0``, moved by ``offset``; or (``circle``) another shape of the same size."""
    phi = phase0 + TWO_PI * t / period
    p = GOAL[:3] + np.asarray(offset, float)
    if shape == "line":
        p = p + [0.0, amplitude * math.sin(phi), 0.0]
    else:
        p = p + [amplitude * math.cos(phi), amplitude * math.sin(phi), 0.0]
    return np.r_[p, GOAL[3:]]


def run(core, x, duration, t0=0.0, gamma=0.0, learned=None, **hand):
    """Step ``core`` for ``duration`` s; returns the time of the first recall (or None)."""
    recalled_at = None
    serial0 = x[core.layout.serial]
    for k in range(int(round(duration / DT))):
        t = t0 + k * DT
        core.step(x, t, hand_pose(t, **hand), gamma, 4.0, math.nan, learned)
        if recalled_at is None and x[core.layout.serial] != serial0 and x[core.layout.mode] == 1:
            recalled_at = t
    return recalled_at


@pytest.fixture
def core():
    return TaskRecallCore([a_task()], dmp_config=DMPConfig(), takeover_gamma=0.95,
                          time_step=DT)


def test_cycle_residuals_find_the_phase_and_the_translation():
    cycle = a_task().cycle
    n, s, o = 48, 17, np.array([0.01, -0.02, 0.003])
    window = cycle[(s - n + 1 + np.arange(n)) % len(cycle)] + o  # last row at phase s
    r, offsets = cycle_residuals(window, cycle)
    assert int(np.argmin(r)) == s and r[s] < 1e-12
    np.testing.assert_allclose(offsets[s], o, atol=1e-12)


@pytest.mark.parametrize("scale, phase0", [(1.0, 0.0), (1.1, 2.0), (0.9, 4.5), (1.075, 1.0)])
def test_the_stored_motion_is_recalled_within_a_period_at_its_phase(core, scale, phase0):
    T = 4.0 * scale
    x = core.initial_state([a_task()])
    offset = [0.01, 0.008, 0.0]  # another place on the same surface
    recalled_at = run(core, x, 1.5 * T, period=T, phase0=phase0, offset=offset)
    assert recalled_at is not None
    assert recalled_at < T  # within one period of the first stroke (the bound)
    L = core.layout
    assert x[L.active] == 0.0
    true_phase = (phase0 + TWO_PI * (1.5 * T - DT) / T) % TWO_PI
    # the recall's own phase, followed since: within 2 cycle samples (11 deg)
    error = math.remainder(core.phase_out(x, math.nan) - true_phase, TWO_PI)
    assert abs(error) < 2 * TWO_PI / 64
    np.testing.assert_allclose(x[L.offset], offset, atol=0.004)
    # the period it hands on (no AFO period yet): the hand's, between the candidates
    assert abs(core.period_out(x, 4.0, math.nan) / T - 1.0) < 0.02
    # what the DMP is given: the task's weights, its goal moved by the offset
    v = core.recall_vector(x)
    n6 = 6 * 25
    np.testing.assert_array_equal(v[2:2 + n6], a_task().weights.ravel())
    np.testing.assert_allclose(v[2 + 2 * n6:2 + 2 * n6 + 3], GOAL[:3] + offset, atol=0.004)


def test_another_shape_is_never_recalled(core):
    x = core.initial_state([a_task()])
    assert run(core, x, 12.0, period=4.0, phase0=0.0, offset=[0, 0, 0], shape="circle") is None
    assert x[core.layout.active] == -1.0


def test_another_surface_is_never_recalled(core):
    # the same motion 2 cm above the plane it was taught on (the board is 18 mm thick)
    x = core.initial_state([a_task()])
    assert run(core, x, 8.0, period=4.0, phase0=0.0, offset=[0, 0, 0.02]) is None


def test_a_recall_the_hand_disagrees_with_is_dropped(core):
    x = core.initial_state([a_task()])
    t1 = run(core, x, 4.0, period=4.0, phase0=0.0, offset=[0, 0, 0])
    assert t1 is not None
    serial = x[core.layout.serial]
    # the person goes on with another motion: dropped after DROP_PERIODS (and the window's
    # refill), the DMP told to forget (a new serial, mode 0), and not recalled again
    run(core, x, 8.0, t0=4.0, period=4.0, phase0=0.0, offset=[0, 0, 0], shape="circle")
    L = core.layout
    assert x[L.active] == -1.0 and x[L.mode] == 0.0 and x[L.serial] == serial + 1
    assert run(core, x, 8.0, t0=12.0, period=4.0, phase0=0.0, offset=[0, 0, 0]) is None
    assert DROP_PERIODS * 4.0 < 8.0


def test_storing_makes_a_new_task_or_updates_the_one_it_matches(core):
    config = DMPConfig()
    x = core.initial_state([a_task()])
    L, S = core.layout, core.slot
    slots = L.view(x, "slots")
    given = slots[0].copy()

    def learned(amplitude, row=1):
        w = sine_weights(amplitude, config, row)
        return lambda: (w.ravel(), np.full(150, 0.5), GOAL, TWO_PI / 4.2)

    # a takeover (gamma at 0.95) on another motion (along x): a new task in the next slot;
    # the task given is not changed
    core.step(x, 1.0, GOAL, 0.96, 4.0, math.nan, learned(0.05, row=0))
    assert slots[1, S.in_use] == 1.0
    np.testing.assert_array_equal(slots[0], given)
    # handed back (gamma 0), then taken over on (nearly) the given task: it is updated
    core.step(x, 2.0, GOAL, 0.0, 4.0, math.nan, None)
    core.step(x, 3.0, GOAL, 0.96, 4.0, math.nan, learned(0.051))
    assert slots[0, S.updates] == 1.0 and slots[0, S.stored_time] == 3.0
    assert slots[0, S.period] == pytest.approx(4.2)
    assert slots[2, S.in_use] == 0.0
    # once per teaching: no second store while it runs alone; its period kept the one the
    # DMP runs at (a timing follower refining it)
    w = sine_weights(0.051, config).ravel()
    for k in range(2 * core.evaluate_every):
        core.step(x, 3.1 + k * DT, GOAL, 0.97, 4.0, math.nan,
                  lambda: (w, np.full(150, 0.5), GOAL, TWO_PI / 4.3))
    assert [e[0] for e in core.stored_slots(x)] == [0, 1]
    assert slots[0, S.period] == pytest.approx(4.3) and slots[0, S.updates] == 1.0


def test_the_dmp_takes_a_recalled_task_and_forgets_a_dropped_one():
    config = DMPConfig(phase_coupling=5.0, catch_up_periods=2.0)
    dmp = PeriodicDMPCore(initial_pose=GOAL, config=config, time_step=DT)
    x = dmp.initial_state()
    w = sine_weights(0.05, config)
    P = np.full((6, 25), 0.3)
    goal = GOAL.copy()
    goal[:3] += [0.01, 0.0, 0.0]
    dmp.recall(x, w.ravel(), P.ravel(), goal, phase=1.25)
    L = dmp.layout
    np.testing.assert_array_equal(dmp.weights(x), w)
    np.testing.assert_array_equal(dmp.covariance(x), P)
    np.testing.assert_array_equal(x[L.goal_position], goal[:3])
    assert dmp.learned_periods(x) >= 1.0 and dmp.phase(x) == 1.25
    # it runs the recalled motion: stepped without a demonstration phase or learning, the
    # DMP converges onto g + a sin(phi) (the cycle the weights were made for)
    errors = []
    for k in range(int(3 * 4.0 / DT)):
        dmp.step(x, GOAL, 0.0, 4.0, out=x, demonstration_phase=None)
        if k > 2 * 4.0 / DT:
            y = dmp.pose_desired(x)[:3]
            errors.append(abs(y[1] - goal[1] - 0.05 * math.sin(dmp.phase(x))))
    assert max(errors) < 0.002
    dmp.forget(x)
    assert not dmp.weights(x).any() and dmp.learned_periods(x) == 0.0
    np.testing.assert_array_equal(dmp.covariance(x), np.full((6, 25), 1.0))


def test_the_leaf_system_passes_the_afo_through_until_a_recall():
    from drake_vic.control.task_recall import TaskRecall

    dut = TaskRecall([a_task()], dmp_config=DMPConfig(), takeover_gamma=0.95, time_step=DT)
    sizes = {"pose_measured": 7, "autonomy": 1, "period": 1, "demonstration_phase": 1,
             "learned_task": 308, "resuming": 1}
    assert {dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
            for i in range(dut.num_input_ports())} == sizes
    assert dut.GetOutputPort("recall").size() == 2 + 300 + 7
    context = dut.CreateDefaultContext()
    dut.GetInputPort("pose_measured").FixValue(context, GOAL)
    dut.GetInputPort("autonomy").FixValue(context, [0.0])
    dut.GetInputPort("period").FixValue(context, [3.3])
    dut.GetInputPort("learned_task").FixValue(context, np.zeros(308))
    for psi in (1.2, math.nan):
        dut.GetInputPort("demonstration_phase").FixValue(context, [psi])
        assert dut.GetOutputPort("period_recalled").Eval(context)[0] == 3.3
        out = dut.GetOutputPort("demonstration_phase_recalled").Eval(context)[0]
        assert out == psi or (math.isnan(out) and math.isnan(psi))
    assert dut.GetOutputPort("recalled_task").Eval(context)[0] == -1.0
    # the outputs that feed the DMP and the regulator depend on the AFO's, not on the pose
    # (no algebraic loop through the DMP's pose)
    assert not dut.HasDirectFeedthrough(dut.GetInputPort("pose_measured").get_index(),
                                        dut.GetOutputPort("demonstration_phase_recalled")
                                        .get_index())


@pytest.mark.parametrize("fast", [False, True], ids=["readable", "fast"])
def test_the_regulator_rises_faster_on_a_recall_and_hands_back_on_a_drop(fast):
    from drake_vic.control._autonomy_regulator_fast import AutonomyCoreFast
    from drake_vic.control.autonomy_regulator_core import AutonomyConfig, AutonomyCore

    Core = AutonomyCoreFast if fast else AutonomyCore
    config = AutonomyConfig(recall_rate_gain=2.0, motion_gate_rise_only=True)
    pose, moving = GOAL, np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])  # at the DMP, moving

    def rise(mode):
        core = Core(config, DT, recall=True)
        x = core.initial_state()
        x[core.layout.gamma] = 0.2
        core.update(x, pose, pose, moving, 0.0, recall_mode=mode)
        return x[core.layout.gamma] - 0.2, core, x

    plain, _, _ = rise(0.0)
    recalled, core, x = rise(1.0)
    # eq:autonomyrate at zero error, no tank power, S_m ~ 1: (gamma_r_min + k_r 0.2) dt
    assert plain == pytest.approx(DT * (0.1 + 0.25 * 0.2), rel=1e-6)
    assert recalled == pytest.approx(2.0 * plain, rel=1e-9)
    # the recall dropped (mode 1 -> 0): handed back at once
    core.update(x, pose, pose, moving, 0.0, recall_mode=0.0)
    assert x[core.layout.gamma] == 0.0
    # taken over (mode 2): no gain
    taken, _, _ = rise(2.0)
    assert taken == pytest.approx(plain, rel=1e-9)


def test_a_resume_ends_a_recall_without_a_forget_and_stores_nothing(core):
    x = core.initial_state([a_task()])
    assert run(core, x, 4.0, period=4.0, phase0=0.0, offset=[0, 0, 0]) is not None
    L = core.layout
    serial = x[L.serial]
    core.step(x, 4.0, GOAL, 0.3, 4.0, math.nan, None, resuming=True)
    assert x[L.mode] == 0.0 and x[L.active] == -1.0 and x[L.serial] == serial  # no forget
    # its takeover is the held task's, not a teaching: nothing stored
    core.step(x, 4.1, GOAL, 0.96, 4.0, math.nan, None, resuming=False)
    assert core.stored_slots(x) == []


def test_the_phase_handed_on_stays_continuous_when_the_afo_finds_its_own(core):
    x = core.initial_state([a_task()])
    run(core, x, 4.0, period=4.0, phase0=0.0, offset=[0, 0, 0])
    before = core.phase_out(x, math.nan)
    # the AFO finds a phase (any zero): the same phase is handed on, then it follows the AFO
    t, afo = 4.0, 2.5
    core.step(x, t, hand_pose(t, period=4.0, phase0=0.0, offset=[0, 0, 0]), 0.0, 4.0, afo,
              None)
    after = core.phase_out(x, afo)
    assert abs(math.remainder(after - before, TWO_PI)) < 2.0 * TWO_PI * DT / 4.0
    assert abs(math.remainder(core.phase_out(x, afo + 0.1) - after - 0.1, TWO_PI)) < 1e-12


def test_the_dmp_leaf_takes_a_recall_once_and_not_while_resuming():
    from drake_vic.control.periodic_dmp import PeriodicDMP

    config = DMPConfig(phase_coupling=5.0, catch_up_periods=2.0)
    dmp = PeriodicDMP(initial_pose=GOAL, config=config, time_step=DT)
    context = dmp.CreateDefaultContext()
    w = sine_weights(0.05, config).ravel()
    recall = np.r_[1.0, 1.0, w, np.full(150, 0.3), GOAL]
    for name, value in (("pose_measured", GOAL), ("learning_factor", [1.0]),
                        ("period", [4.0]), ("demonstration_phase", [1.0]), ("task", [2.0]),
                        ("recall", recall)):
        dmp.GetInputPort(name).FixValue(context, value)
    from pydrake.systems.analysis import Simulator

    simulator = Simulator(dmp, context)
    simulator.Initialize()  # (the update at t = 0 runs on the first AdvanceTo)
    clock = [0.0]

    def step():  # one control cycle
        simulator.AdvanceTo(clock[0] + 0.5 * DT)
        clock[0] += DT

    step()  # resuming (task 2): the recall waits
    assert not dmp.core.weights(context.get_discrete_state(0).get_value()).any()
    dmp.GetInputPort("task").FixValue(context, [0.0])
    dmp.GetInputPort("learning_factor").FixValue(context, [0.0])
    step()  # taken (nothing learned this cycle: zeta 0)
    x = context.get_discrete_state(0).get_value()
    assert dmp.core.learned_periods(x) >= 1.0
    np.testing.assert_array_equal(dmp.core.weights(x), w.reshape(6, 25))
    dmp.GetInputPort("learning_factor").FixValue(context, [1.0])
    step()  # the same serial: not taken again (learning goes on from it)
    assert np.any(dmp.core.weights(context.get_discrete_state(0).get_value()) != w.reshape(6, 25))
    dmp.GetInputPort("recall").FixValue(context, np.r_[2.0, 0.0, recall[2:]])
    step()  # a new serial, mode 0: forgotten
    x = context.get_discrete_state(0).get_value()
    assert dmp.core.learned_periods(x) < 1.0
