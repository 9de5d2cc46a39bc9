"""Properties of the autonomy regulator (the gamma cases, eq:autonomyrate, eq:lowpass),
each checked against a closed form or a hand-worked value, for the readable core and its fast
path; the fast path against the readable core on random and on in-loop inputs; the Drake
system against the core."""

import dataclasses
import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError, load_config
from drake_vic.control._autonomy_regulator_fast import AutonomyCoreFast
from drake_vic.control.autonomy_regulator import AutonomyRegulator
from drake_vic.control.autonomy_regulator_core import (
    AutonomyConfig,
    AutonomyCore,
    motion_sigmoid,
)
from drake_vic.control.fast_paths import fast_paths

DT = 0.002
# TCP rotated 90 deg about base x: R_BT = [[1, 0, 0], [0, 0, -1], [0, 1, 0]], so the
# TCP z axis is base -y.
Q_TCP = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])
POSE = np.r_[0.5, 0.1, 0.3, Q_TCP]
TWIST_MOVING = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])  # 10 cm/s: S_m = 1 - e^-188


@pytest.fixture(params=[AutonomyCore, AutonomyCoreFast], ids=["readable", "fast"])
def Core(request):
    """Each property holds for the readable core and for its fast path."""
    return request.param


def _run_constant(core, x, steps, pose_desired, twist, power):
    gammas = np.empty(steps)
    xis = np.empty(steps)
    for k in range(steps):
        core.update(x, POSE, pose_desired, twist, power)
        gammas[k], xis[k] = x
    return gammas, xis


def test_gamma_rises_as_the_closed_form(Core):
    # 1 cm error along base y = TCP -z (L_z = 0.2): ||x_tilde||_L^2 = 0.2e-4, so
    # c = 1 - 450 * 0.2e-4 = 0.991 (a base-frame L would give L_y = 1, c = 0.955).
    cfg = AutonomyConfig()
    core = Core(cfg, DT)
    desired = POSE.copy()
    desired[1] += 0.01
    c = 1.0 - cfg.nu1 * 0.2 * 0.01**2
    x = core.initial_state()
    gammas, xis = _run_constant(core, x, 3000, desired, TWIST_MOVING, 0.5)  # 0.5 W < xi_min
    assert np.all(xis < cfg.xi_min)
    # gamma' = c (g_min + k_r gamma), gamma(0) = 0  =>  gamma(t) = (g_min/k_r)(e^{c k_r t} - 1)
    g_min, k_r = cfg.gamma_r_min, cfg.k_r
    n = np.arange(2000) + 1  # up to 4 s, before saturation
    closed_form = (g_min / k_r) * (np.exp(c * k_r * n * DT) - 1.0)
    # Euler's error: (1 + h)^n vs e^{nh}, relative ~ t c k_r (c k_r dt) / 2 = 2.5e-4 at 4 s
    np.testing.assert_allclose(gammas[:2000], closed_form, rtol=5e-4)
    # and exactly the discrete solution gamma_n = (g_min/k_r)((1 + c k_r dt)^n - 1)
    np.testing.assert_allclose(gammas[:2000], (g_min / k_r) * ((1 + c * k_r * DT) ** n - 1),
                               rtol=1e-10)
    # saturates at exactly 1 at t_1 = ln(1 + k_r/g_min) / (c k_r) = 5.057 s, and stays
    t_one = math.log(1.0 + k_r / g_min) / (c * k_r)
    first = np.flatnonzero(gammas == 1.0)[0]
    assert abs((first + 1) * DT - t_one) < 3 * DT
    assert np.all(gammas[first:] == 1.0)


def test_tank_power_burst_drives_gamma_down(Core):
    cfg = AutonomyConfig(initial_gamma=1.0)
    core = Core(cfg, DT)
    x = core.initial_state()
    power, steps = 3.0, 1000
    gammas, xis = _run_constant(core, x, steps, POSE, TWIST_MOVING, power)
    # eq:lowpass with a step input: xi(t) = P (1 - e^{-t/tau}), exact at the samples
    t = (np.arange(steps) + 1) * DT
    np.testing.assert_allclose(xis, power * (1.0 - np.exp(-t / cfg.tau_xi)), rtol=1e-12,
                               atol=1e-14)
    # gamma_r < 0 once 1 - nu2 (xi - xi_min) < 0, i.e. xi > xi_min + 1/nu2 = 0.8667 W, at
    # t_0 = -tau ln(1 - (xi_min + 1/nu2)/P) = 0.1705 s; until then gamma stays at 1.
    t_0 = -cfg.tau_xi * math.log(1.0 - (cfg.xi_min + 1.0 / cfg.nu2) / power)
    assert np.all(gammas[t < t_0 - DT] == 1.0)
    assert np.all(gammas[t > t_0 + 2 * DT] < 1.0)
    # time at which gamma reaches 0: integrate gamma' = (g_min + k_r g)(1 - nu2 (xi(t) -
    # xi_min)) from t_0 with xi(t) in closed form, on a 10x finer grid
    g, tt, h = 1.0, t_0, DT / 10
    while g > 0.0:
        xi = power * (1.0 - math.exp(-tt / cfg.tau_xi))
        g += h * (cfg.gamma_r_min + cfg.k_r * g) * (1.0 - cfg.nu2 * (xi - cfg.xi_min))
        tt += h
    first_zero = t[np.flatnonzero(gammas == 0.0)[0]]
    assert abs(first_zero - tt) < 3 * DT
    assert np.all(gammas[t >= first_zero] == 0.0)


def test_no_task_period_lets_gamma_fall_but_not_rise(Core):
    # the same rising inputs as the closed-form test: without a task period gamma stays
    # at 0 (from 0) or at 0.6 (from 0.6); a tank power burst still takes it down, at the
    # rate it has with a task period (gamma_r < 0 is not gated)
    for start in (0.0, 0.6):
        core = Core(AutonomyConfig(initial_gamma=start), DT)
        x = core.initial_state()
        for _ in range(1000):
            core.update(x, POSE, POSE, TWIST_MOVING, 0.5, rise_allowed=False)
        assert x[core.layout.gamma] == start
    # with xi = 3 W held (above xi_min + 1 / nu2 = 0.867 W from the start), 50 steps of
    # gamma' = (g_min + k_r gamma)(1 - nu2 (xi - xi_min)) by hand, gated or not
    cfg = AutonomyConfig(initial_gamma=0.6, initial_xi=3.0)
    g = 0.6
    for _ in range(50):
        xi = 3.0  # dT/dt = 3 W = xi: eq:lowpass keeps it
        g += DT * (cfg.gamma_r_min + cfg.k_r * g) * (1.0 - cfg.nu2 * (xi - cfg.xi_min))
    for known in (True, False):
        core = Core(cfg, DT)
        x = core.initial_state()
        for _ in range(50):
            core.update(x, POSE, POSE, TWIST_MOVING, 3.0, rise_allowed=known)
        assert float(x[core.layout.gamma]) == pytest.approx(g, rel=1e-12)
    assert g < 0.6 - 0.05  # it fell (by 0.066)


def test_leaf_system_gamma_waits_for_a_task_period_and_a_learned_period():
    from pydrake.systems.analysis import Simulator

    # the port left unconnected (the paper's: no gate), a finite psi, a NaN psi
    gamma_after = {}
    for psi in (None, 1.0, math.nan):
        dut = AutonomyRegulator(time_step=DT)
        context = dut.CreateDefaultContext()
        for name, value in (("pose_measured", POSE), ("pose_desired", POSE),
                            ("twist_measured", TWIST_MOVING), ("tank_power", [0.0])):
            dut.GetInputPort(name).FixValue(context, value)
        if psi is not None:
            dut.GetInputPort("demonstration_phase").FixValue(context, [psi])
        simulator = Simulator(dut, context)
        simulator.AdvanceTo(1.0)
        known = psi is None or math.isfinite(psi)
        gamma_after.setdefault(known, []).append(dut.GetOutputPort("autonomy").Eval(context)[0])
    # gamma' = g_min + k_r gamma from 0: (g_min / k_r)(e^{k_r t} - 1) = 0.1136 at 1 s
    np.testing.assert_allclose(gamma_after[True], 0.4 * math.expm1(0.25), rtol=2e-3)
    assert gamma_after[False] == [0.0]
    # a finite psi, and the DMP's learned periods 0.99 (held) or 1.0 (rises as above)
    for learned, rises in ((0.99, False), (1.0, True)):
        dut = AutonomyRegulator(time_step=DT)
        context = dut.CreateDefaultContext()
        for name, value in (("pose_measured", POSE), ("pose_desired", POSE),
                            ("twist_measured", TWIST_MOVING), ("tank_power", [0.0]),
                            ("demonstration_phase", [1.0]), ("learned_periods", [learned])):
            dut.GetInputPort(name).FixValue(context, value)
        Simulator(dut, context).AdvanceTo(1.0)
        gamma = dut.GetOutputPort("autonomy").Eval(context)[0]
        assert gamma == (pytest.approx(0.4 * math.expm1(0.25), rel=2e-3) if rises else 0.0)


def test_leaf_system_a_robot_that_took_over_may_rise_again_without_a_task_period():
    from pydrake.systems.analysis import Simulator

    # with the timing tolerance (the taken_over state): gamma 0.9 after the robot had taken
    # over, the selector's period lost (psi NaN). Held by the task: gamma rises as
    # gamma' = g_min + k_r gamma, (0.9 + g_min / k_r) e^{k_r t} - g_min / k_r, up to 1; not
    # taken over (a person teaching from gamma 0 reached 0.9): held at 0.9
    cfg = AutonomyConfig(timing_tolerance_speed=0.01)
    expected = min((0.9 + cfg.gamma_r_min / cfg.k_r) * math.exp(cfg.k_r * 0.2)
                   - cfg.gamma_r_min / cfg.k_r, 1.0)
    for taken_over, gamma_end in ((1.0, expected), (0.0, 0.9)):
        dut = AutonomyRegulator(config=cfg, time_step=DT)
        context = dut.CreateDefaultContext()
        for name, value in (("pose_measured", POSE), ("pose_desired", POSE),
                            ("twist_measured", TWIST_MOVING), ("tank_power", [0.0]),
                            ("demonstration_phase", [math.nan]), ("learned_periods", [5.0])):
            dut.GetInputPort(name).FixValue(context, value)
        context.SetDiscreteState(0, dut.core.state(0.9, 0.0, taken_over=taken_over))
        Simulator(dut, context).AdvanceTo(0.2)
        gamma = dut.GetOutputPort("autonomy").Eval(context)[0]
        assert gamma == pytest.approx(gamma_end, rel=2e-3), taken_over
    assert expected > 0.95


def test_still_robot_does_not_gain_autonomy(Core):
    # Jitter of a K_min arm under F/T noise: |v| <= 1 cm/s, |omega| <= 0.02 rad/s per axis.
    cfg = AutonomyConfig()
    core = Core(cfg, DT)
    rng = np.random.default_rng(3)
    steps = 30000  # 60 s
    x = core.initial_state()
    for _ in range(steps):
        v = rng.normal(size=3)
        v *= rng.uniform(0.0, 0.01) / np.linalg.norm(v)
        twist = np.r_[v, rng.uniform(-0.02, 0.02, size=3)]
        core.update(x, POSE, POSE, twist, 0.0)
    # bound: ||xdot||_G^2 <= (0.01)^2 + 0.1 * 3 * 0.02^2 = 2.2e-4 m^2/s^2, so
    # S_m <= S_max and gamma <= (g_min/k_r)(e^{S_max k_r t} - 1) (Euler stays below e^{nh})
    s_max = 1.0 / (1.0 + math.exp(-cfg.motion_sigmoid_steepness
                                  * (2.2e-4 - cfg.motion_sigmoid_threshold)))
    bound = (cfg.gamma_r_min / cfg.k_r) * (math.exp(s_max * cfg.k_r * steps * DT) - 1.0)
    assert 0.0 < x[0] <= bound
    assert bound < 2e-3  # under 0.2 % of autonomy after a minute
    # the same 60 s at a demonstration speed of 5 cm/s reach gamma = 1
    x = core.initial_state()
    for _ in range(steps):
        core.update(x, POSE, POSE, np.array([0.0, 0.05, 0, 0, 0, 0]), 0.0)
    assert x[0] == 1.0


def test_gamma_stays_in_unit_interval_under_random_inputs(Core):
    core = Core(AutonomyConfig(initial_gamma=0.5), DT)
    rng = np.random.default_rng(7)
    x = core.initial_state()
    seen_zero = seen_one = False
    for block in range(24):  # 24 regimes of 1 s: 7 s calm, then a 1 s disturbance
        calm = block % 8 != 7
        for _ in range(500):
            q = rng.normal(size=4)
            pose = np.r_[rng.uniform(-1, 1, size=3), q / np.linalg.norm(q)]
            desired = pose.copy()
            desired[:3] += rng.normal(scale=0.002 if calm else 0.1, size=3)
            twist = rng.normal(scale=0.2, size=6)
            power = rng.uniform(-2, 0.5) if calm else rng.uniform(-5, 20)
            core.update(x, pose, desired, twist, power)
            assert 0.0 <= x[0] <= 1.0
            assert math.isfinite(x[1])
            seen_zero |= x[0] == 0.0
            seen_one |= x[0] == 1.0
    assert seen_zero and seen_one  # both saturations were exercised


def test_nan_input_holds_state(Core):
    core = Core(AutonomyConfig(initial_gamma=0.3, initial_xi=0.2), DT)
    x = core.initial_state()
    before = x.copy()
    bad_pose = POSE.copy()
    bad_pose[2] = math.nan
    core.update(x, bad_pose, POSE, TWIST_MOVING, 0.0)
    core.update(x, POSE, bad_pose, TWIST_MOVING, 0.0)
    core.update(x, POSE, POSE, np.full(6, math.inf), 0.0)
    core.update(x, POSE, POSE, TWIST_MOVING, math.nan)
    core.update(x, np.r_[POSE[:3], 0, 0, 0, 0], POSE, TWIST_MOVING, 0.0)  # zero quaternion
    np.testing.assert_array_equal(x, before)


@pytest.mark.parametrize("gamma", [0.0, 0.3, 0.75, 1.0])
def test_learning_factor_is_one_minus_gamma_squared(gamma):
    dut = AutonomyRegulator(config=AutonomyConfig(initial_gamma=gamma))
    context = dut.CreateDefaultContext()
    assert dut.GetOutputPort("autonomy").Eval(context)[0] == gamma
    np.testing.assert_allclose(dut.GetOutputPort("learning_factor").Eval(context)[0],
                               (1.0 - gamma) * (1.0 - gamma), rtol=1e-15)


def test_motion_sigmoid_values():
    cfg = AutonomyConfig()
    a, x0 = cfg.motion_sigmoid_steepness, cfg.motion_sigmoid_threshold
    assert motion_sigmoid(x0, a, x0) == 0.5
    assert motion_sigmoid(0.01**2, a, x0) < 1e-4  # 1 cm/s jitter
    assert motion_sigmoid(0.03**2, a, x0) > 0.99  # 3 cm/s
    assert motion_sigmoid(1e6, a, x0) == 1.0 and motion_sigmoid(-1e6, a, x0) == 0.0


@pytest.mark.parametrize(
    "field, value",
    [
        ("gamma_r_min", 0.0),
        ("k_r", -0.25),
        ("nu1", -1.0),
        ("nu2", math.nan),
        ("tau_xi", 0.0),
        ("L", [1.0, 1.0, 0.2]),
        ("G", [1.0, 1.0, 1.0, -0.1, 0.1, 0.1]),
        ("motion_sigmoid_steepness", 0.0),
        ("initial_gamma", 1.5),
    ],
)
def test_config_errors_name_the_field(field, value):
    cfg = AutonomyConfig()
    setattr(cfg, field, value)
    with pytest.raises(ConfigError, match=rf"\b{field}\b"):
        cfg.validate()
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        AutonomyRegulator(config=cfg)


def test_config_loads_from_yaml():
    cfg = load_config(AutonomyConfig, data="nu1: 4500.0\nL: [1, 1, 1, 1, 1, 1]\n")
    assert cfg.nu1 == 4500.0 and cfg.L == [1, 1, 1, 1, 1, 1] and cfg.nu2 == 15.0
    with pytest.raises(ConfigError, match=r"\binitial_gamma\b"):
        load_config(AutonomyConfig, data="initial_gamma: -0.1\n")


@pytest.mark.parametrize("fast", [True, False], ids=["fast", "readable"])
def test_leaf_system_matches_core_stepped_by_hand(fast):
    from pydrake.systems.analysis import Simulator

    with fast_paths(AutonomyRegulator=fast):
        dut = AutonomyRegulator(time_step=DT)
    assert type(dut.core) is (AutonomyCoreFast if fast else AutonomyCore)
    for name, size in {"pose_measured": 7, "pose_desired": 7, "twist_measured": 6,
                       "tank_power": 1}.items():
        assert dut.GetInputPort(name).size() == size
    for name in ("autonomy", "learning_factor", "tank_power_filtered"):
        assert dut.GetOutputPort(name).size() == 1
    context = dut.CreateDefaultContext()
    simulator = Simulator(dut, context)
    core = type(dut.core)(AutonomyConfig(), DT)
    x = core.initial_state()
    gammas = []
    rng = np.random.default_rng(11)
    ports = [dut.GetInputPort(n) for n in
             ("pose_measured", "pose_desired", "twist_measured", "tank_power")]
    for k in range(3000):
        desired = POSE.copy()
        desired[:3] += rng.normal(scale=0.003, size=3)
        twist = rng.normal(scale=0.08, size=6)
        power = 3.0 if 1500 <= k < 1700 else rng.normal(scale=0.2)
        if k == 100:
            power = math.nan
        values = (POSE, desired, twist, [power])
        for port, value in zip(ports, values):
            port.FixValue(context, value)
        simulator.AdvanceTo((k + 1) * DT)
        core.update(x, POSE, desired, twist, power)
        gammas.append(x[0])
    state = context.get_discrete_state_vector().value()
    np.testing.assert_array_equal(state, x)
    assert max(gammas) > 0.3 and gammas[-1] < max(gammas)  # gamma rose, then the burst
    assert dut.GetOutputPort("autonomy").Eval(context)[0] == x[0]
    assert dut.GetOutputPort("tank_power_filtered").Eval(context)[0] == x[1]
    assert dut.GetOutputPort("learning_factor").Eval(context)[0] == (1.0 - x[0]) ** 2


def test_weighted_norms_by_hand(Core):
    # R_BT = [[1, 0, 0], [0, 0, -1], [0, 1, 0]] (POSE): base y is TCP -z, base z is TCP y.
    # Desired: 1 cm along base y (TCP (0, 0, -0.01)) and turned by 0.3 rad about the TCP z
    # axis: Log(q_des conj(q)) = 0.15 (base -y) = TCP (0, 0, 0.15).
    L = [1.0, 2.0, 0.2, 0.1, 0.3, 0.5]
    G = [1.0, 2.0, 3.0, 0.1, 0.2, 0.4]
    core = Core(AutonomyConfig(L=L, G=G), DT)
    turn = np.array([math.cos(0.15), 0.0, 0.0, math.sin(0.15)])  # about TCP z
    w, x, y, z = Q_TCP
    tw, tx, ty, tz = turn
    q_des = [w * tw - z * tz, x * tw + y * tz, y * tw - x * tz, z * tw + w * tz]  # Q_TCP turn
    desired = np.r_[POSE[:3] + [0.0, 0.01, 0.0], q_des]
    # twist: v = 0.1 base x = TCP x; omega = 0.2 base z = TCP y
    twist = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.2])
    error_sq, speed_sq = core.weighted_norms(POSE, desired, twist)
    assert error_sq == pytest.approx(0.2 * 0.01**2 + 0.5 * 0.15**2, rel=1e-12)
    assert speed_sq == pytest.approx(1.0 * 0.1**2 + 0.2 * 0.2**2, rel=1e-12)


def test_fast_weighted_norms_match_pose_math():
    # second method for the float form: the array functions of pose_math, explicit R_BT^T
    from drake_vic.control.pose_math import pose_error_tcp, quat_to_rotation

    cfg = AutonomyConfig(L=[1.0, 2.0, 0.2, 0.1, 0.3, 0.5], G=[1.0, 0.5, 2.0, 0.1, 0.2, 0.4])
    core = AutonomyCoreFast(cfg, DT)
    rng = np.random.default_rng(5)
    for _ in range(200):
        qm, qd = rng.normal(size=4), rng.normal(size=4)
        pose = np.r_[rng.normal(size=3), qm / np.linalg.norm(qm)]
        desired = np.r_[rng.normal(size=3), qd / np.linalg.norm(qd)]
        twist = rng.normal(size=6)
        e = pose_error_tcp(desired, pose)
        R_BT = quat_to_rotation(pose[3:])
        v = np.r_[R_BT.T @ twist[:3], R_BT.T @ twist[3:]]
        error_sq, speed_sq = core.weighted_norms(pose, desired, twist)
        np.testing.assert_allclose(error_sq, np.dot(cfg.L, e * e), rtol=1e-10)
        np.testing.assert_allclose(speed_sq, np.dot(cfg.G, v * v), rtol=1e-10)


def test_weighted_norms_normalise_the_quaternions(Core):
    core = Core(AutonomyConfig(), DT)
    rng = np.random.default_rng(7)
    for _ in range(50):
        qm, qd = rng.normal(size=4), rng.normal(size=4)
        pose = np.r_[rng.normal(size=3), qm / np.linalg.norm(qm)]
        desired = np.r_[rng.normal(size=3), qd / np.linalg.norm(qd)]
        twist = rng.normal(size=6)
        unit = core.weighted_norms(pose, desired, twist)
        pose_s = np.r_[pose[:3], 2.5 * pose[3:]]
        desired_s = np.r_[desired[:3], 0.4 * desired[3:]]
        copies = pose_s.copy(), desired_s.copy()
        scaled = core.weighted_norms(pose_s, desired_s, twist)
        np.testing.assert_allclose(scaled, unit, rtol=1e-9)
        # the inputs are not modified
        np.testing.assert_array_equal(pose_s, copies[0])
        np.testing.assert_array_equal(desired_s, copies[1])


def test_rise_only_motion_gate_lets_a_still_grasp_take_autonomy_away(Core):
    # A person holds the robot still (speed 0) with a 3 cm error along TCP x (L = 1 there):
    # nu1 e^2 = 4500 * 9e-4 = 4.05, so the bracket is 1 - 4.05 = -3.05 (xi = 0).
    # With the option, gamma' = -3.05 (0.1 + 0.25 gamma): by hand,
    # gamma(t) = (gamma0 + 0.4) exp(-0.7625 t) - 0.4.
    # In the paper's form the motion sigmoid S(0) = 1/(1 + e^12.5) = 3.7e-6 freezes gamma.
    desired = POSE.copy()
    desired[:3] += np.array([1.0, 0.0, 0.0]) * 0.03  # base x = TCP x for this R_BT
    still = np.zeros(6)
    steps = 500  # 1 s
    gate = Core(AutonomyConfig(nu1=4500.0, motion_gate_rise_only=True, initial_gamma=1.0),
                DT)
    x = gate.initial_state()
    gammas, _ = _run_constant(gate, x, steps, desired, still, 0.0)
    expected = 1.4 * math.exp(-0.7625 * 1.0) - 0.4
    assert gammas[-1] == pytest.approx(expected, abs=2e-3)
    paper = Core(AutonomyConfig(nu1=4500.0, initial_gamma=1.0), DT)
    x = paper.initial_state()
    gammas, _ = _run_constant(paper, x, steps, desired, still, 0.0)
    assert gammas[-1] > 1.0 - 1e-4
    # the option does not change the rise: a still robot with no error still does not learn
    x = np.array([0.0, 0.0])
    gammas, _ = _run_constant(gate, x, steps, POSE, still, 0.0)
    assert gammas[-1] < 1e-5


def test_state_layout_is_gamma_then_xi(Core):
    core = Core(AutonomyConfig(initial_gamma=0.25, initial_xi=-0.5), DT)
    assert core.layout.names == ("gamma", "xi") and core.layout.size == 2
    assert (core.layout.gamma, core.layout.xi) == (0, 1)
    np.testing.assert_array_equal(core.initial_state(), [0.25, -0.5])
    assert core.learning_factor(core.initial_state()) == 0.75**2
    dut = AutonomyRegulator(config=AutonomyConfig(initial_gamma=0.25, initial_xi=-0.5))
    context = dut.CreateDefaultContext()
    assert dut.GetOutputPort("tank_power_filtered").Eval(context)[0] == -0.5


def _assert_close(fast, readable):
    """The fast path equals the readable core to 1e-12 relative (1e-15 absolute near 0)."""
    np.testing.assert_allclose(fast, readable, rtol=1e-12, atol=1e-15)


def test_timing_tolerant_error_by_hand(Core):
    # the TCP frame of POSE: desired 1 cm along base y = TCP -z, and 2 cm along base x =
    # TCP x; moving at 0.1 m/s along base x (TCP x). With v0 = 0.01 m/s the error along the
    # motion counts by 1 - 0.1^2 / (0.1^2 + 0.01^2) = 1/101 of itself: TCP x 0.02 / 101
    L = [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    paper = Core(AutonomyConfig(L=L), DT)
    tolerant = Core(AutonomyConfig(L=L, timing_tolerance_speed=0.01), DT)
    desired = np.r_[POSE[:3] + [0.02, 0.01, 0.0], Q_TCP]
    moving = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert paper.weighted_norms(POSE, desired, moving)[0] == pytest.approx(
        0.02**2 + 0.01**2, rel=1e-12)
    assert tolerant.weighted_norms(POSE, desired, moving)[0] == pytest.approx(
        (0.02 / 101) ** 2 + 0.01**2, rel=1e-9)
    # at rest the whole error counts; across the motion (moving along TCP z) too
    still = np.zeros(6)
    assert tolerant.weighted_norms(POSE, desired, still)[0] == pytest.approx(
        0.02**2 + 0.01**2, rel=1e-12)
    across = np.array([0.0, 0.0, 0.1, 0.0, 0.0, 0.0])  # base z = TCP y: no error there
    assert tolerant.weighted_norms(POSE, desired, across)[0] == pytest.approx(
        0.02**2 + 0.01**2, rel=1e-12)


def test_fast_path_equals_readable_core_with_the_timing_tolerance():
    config = AutonomyConfig(nu1=4500.0, timing_tolerance_speed=0.01)
    readable, fast = AutonomyCore(config, DT), AutonomyCoreFast(config, DT)
    rng = np.random.default_rng(5)
    for _ in range(500):
        q = rng.normal(size=4)
        pose = np.r_[rng.uniform(-1, 1, size=3), q / np.linalg.norm(q)]
        desired = np.r_[pose[:3] + rng.normal(scale=0.02, size=3), pose[3:]]
        twist = rng.normal(scale=0.05, size=6)
        _assert_close(fast.weighted_norms(pose, desired, twist),
                      readable.weighted_norms(pose, desired, twist))


def test_fast_path_equals_readable_core_on_random_inputs():
    config = AutonomyConfig(L=[1.0, 2.0, 0.2, 0.1, 0.3, 0.5], G=[1.0, 0.5, 2.0, 0.1, 0.2, 0.4],
                            nu1=4500.0, xi_min=0.2, initial_gamma=0.5)
    cores = [AutonomyCore(config, DT), AutonomyCoreFast(config, DT),
             AutonomyCore(dataclasses.replace(config, motion_gate_rise_only=True), DT),
             AutonomyCoreFast(dataclasses.replace(config, motion_gate_rise_only=True), DT)]
    rng = np.random.default_rng(17)
    x = [core.initial_state() for core in cores]
    saturated = set()
    for k in range(6000):
        calm = k % 2000 < 1600  # 3.2 s of teaching, then 0.8 s of disturbance
        q, qd = rng.normal(size=4), rng.normal(size=4)
        if k % 3:  # unit quaternions, and some neither unit nor zero
            q, qd = q / np.linalg.norm(q), qd / np.linalg.norm(qd)
        pose = np.r_[rng.uniform(-1, 1, size=3), q]
        desired = np.r_[pose[:3], 0.7 * q if calm else qd]
        desired[:3] += rng.normal(scale=0.002 if calm else 0.05, size=3)
        twist = rng.normal(scale=0.05, size=6)
        power = rng.normal(scale=0.1) if calm else rng.uniform(0.0, 5.0)
        norms = [core.weighted_norms(pose, desired, twist) for core in cores[:2]]
        if norms[0] is None:
            assert norms[1] is None
        else:
            _assert_close(norms[1], norms[0])
        for core, xk in zip(cores, x):
            core.update(xk, pose, desired, twist, power)
        _assert_close(x[1], x[0])
        _assert_close(x[3], x[2])
        # the fast path goes on from the readable core's state: no drift can build up
        x[1][:], x[3][:] = x[0], x[2]
        saturated.update(v for v in (x[0][0], x[2][0]) if v in (0.0, 1.0))
    assert saturated == {0.0, 1.0}  # both saturations were reached


def test_fast_path_equals_readable_core_on_loop_inputs(loop_trace):
    from drake_vic.perf.bench import bench_scenario

    scenario = bench_scenario()  # the scenario loop_trace records
    config, dt = scenario.controller.autonomy, scenario.station.time_step
    readable, fast = AutonomyCore(config, dt), AutonomyCoreFast(config, dt)
    inputs = [loop_trace[f"AutonomyRegulator/in/{port}"] for port in
              ("pose_measured", "pose_desired", "twist_measured", "tank_power",
               "demonstration_phase", "learned_periods")]
    x0, x1 = loop_trace["AutonomyRegulator/x0/0"], loop_trace["AutonomyRegulator/x1/0"]
    assert len(x0) > 4000 and x1[:, 0].max() > 0.01  # the loop taught: gamma rose
    assert not np.isfinite(inputs[4][0, 0]) and np.isfinite(inputs[4][-1, 0])  # (a period)
    for k in range(len(x0)):
        pose, desired, twist, power, psi, learned = (u[k] for u in inputs)
        known = bool(np.isfinite(psi[0])) and learned[0] >= 1.0
        x_fast, x_readable = x0[k].copy(), x0[k].copy()
        fast.update(x_fast, pose, desired, twist, power[0], known)
        readable.update(x_readable, pose, desired, twist, power[0], known)
        np.testing.assert_array_equal(x_fast, x1[k])  # the fast path is the loop's code
        _assert_close(x_fast, x_readable)


def test_the_timing_tolerance_holds_while_teaching_and_not_once_taken_over(Core):
    # desired 2 cm ahead along the motion (TCP x, moving at 10 cm/s): teaching (gamma from
    # 0), the error counts 1/101 of itself and gamma rises; once gamma has reached
    # takeover_gamma (0.95) the whole 2 cm counts (nu1 4500: 1 - 4500 x 0.02^2 = -0.8) and
    # gamma falls at the paper's rate, as in the core without the option, until it is back
    # at 0, when teaching starts again
    config = AutonomyConfig(nu1=4500.0, timing_tolerance_speed=0.01, gamma_r_min=0.2)
    tolerant, paper = Core(config, DT), Core(AutonomyConfig(nu1=4500.0, gamma_r_min=0.2), DT)
    assert tolerant.layout.names == ("gamma", "xi", "taken_over")
    desired = np.r_[POSE[:3] + [0.02, 0.0, 0.0], Q_TCP]
    x = tolerant.initial_state()
    for _ in range(round(5.0 / DT)):  # (0 to 0.95 in 3.1 s at zero error)
        tolerant.update(x, POSE, desired, TWIST_MOVING, 0.0)
        if x[tolerant.layout.gamma] >= 0.95:
            break
    assert x[tolerant.layout.gamma] >= 0.95 and x[tolerant.layout.taken_over] == 1.0
    # taken over: one cycle as the paper's core from the same (gamma, xi)
    y = np.array([x[0], x[1]])
    before = float(x[0])
    tolerant.update(x, POSE, desired, TWIST_MOVING, 0.0)
    paper.update(y, POSE, desired, TWIST_MOVING, 0.0)
    assert x[0] == pytest.approx(y[0], abs=1e-15) and x[0] < before
    # ... down to 0, where taken_over is cleared
    for _ in range(round(20.0 / DT)):
        tolerant.update(x, POSE, desired, TWIST_MOVING, 0.0)
        if x[0] == 0.0:
            break
    assert x[0] == 0.0 and x[tolerant.layout.taken_over] == 0.0
    tolerant.update(x, POSE, desired, TWIST_MOVING, 0.0)
    assert x[0] > 0.0  # teaching again: it rises


def test_fast_path_equals_readable_core_through_a_takeover_with_the_timing_tolerance():
    config = AutonomyConfig(nu1=4500.0, timing_tolerance_speed=0.01, gamma_r_min=0.2)
    readable, fast = AutonomyCore(config, DT), AutonomyCoreFast(config, DT)
    x, y = readable.initial_state(), fast.initial_state()
    ahead = np.r_[POSE[:3] + [0.02, 0.0, 0.0], Q_TCP]
    for k in range(round(12.0 / DT)):
        desired = ahead if k < round(6.0 / DT) else np.r_[POSE[:3] + [0.0, 0.02, 0.0], Q_TCP]
        readable.update(x, POSE, desired, TWIST_MOVING, 0.0)
        fast.update(y, POSE, desired, TWIST_MOVING, 0.0)
    _assert_close(y, x)
