"""Properties of the autonomy regulator (the gamma cases, eq:autonomyrate, eq:lowpass),
each checked against a closed form or a hand-worked value."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError, load_config
from drake_vic.control.autonomy_regulator import (
    AutonomyConfig,
    AutonomyCore,
    AutonomyRegulator,
    motion_sigmoid,
)

DT = 0.002
# TCP rotated 90 deg about base x: R_BT = [[1, 0, 0], [0, 0, -1], [0, 1, 0]], so the
# TCP z axis is base -y.
Q_TCP = np.array([math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0])
POSE = np.r_[0.5, 0.1, 0.3, Q_TCP]
TWIST_MOVING = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.0])  # 10 cm/s: S_m = 1 - e^-188


def _run_constant(core, x, steps, pose_desired, twist, power):
    gammas = np.empty(steps)
    xis = np.empty(steps)
    for k in range(steps):
        core.update(x, POSE, pose_desired, twist, power)
        gammas[k], xis[k] = x
    return gammas, xis


def test_gamma_rises_as_the_closed_form():
    # 1 cm error along base y = TCP -z (L_z = 0.2): ||x_tilde||_L^2 = 0.2e-4, so
    # c = 1 - 450 * 0.2e-4 = 0.991 (a base-frame L would give L_y = 1, c = 0.955).
    cfg = AutonomyConfig()
    core = AutonomyCore(cfg, DT)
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


def test_tank_power_burst_drives_gamma_down():
    cfg = AutonomyConfig(initial_gamma=1.0)
    core = AutonomyCore(cfg, DT)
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


def test_still_robot_does_not_gain_autonomy():
    # Jitter of a K_min arm under F/T noise: |v| <= 1 cm/s, |omega| <= 0.02 rad/s per axis.
    cfg = AutonomyConfig()
    core = AutonomyCore(cfg, DT)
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


def test_gamma_stays_in_unit_interval_under_random_inputs():
    core = AutonomyCore(AutonomyConfig(initial_gamma=0.5), DT)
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


def test_nan_input_holds_state():
    core = AutonomyCore(AutonomyConfig(initial_gamma=0.3, initial_xi=0.2), DT)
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


def test_leaf_system_matches_core_stepped_by_hand():
    from pydrake.systems.analysis import Simulator

    dut = AutonomyRegulator(time_step=DT)
    for name, size in {"pose_measured": 7, "pose_desired": 7, "twist_measured": 6,
                       "tank_power": 1}.items():
        assert dut.GetInputPort(name).size() == size
    for name in ("autonomy", "learning_factor", "tank_power_filtered"):
        assert dut.GetOutputPort(name).size() == 1
    context = dut.CreateDefaultContext()
    simulator = Simulator(dut, context)
    core = AutonomyCore(AutonomyConfig(), DT)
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


def test_weighted_norms_match_pose_math():
    # second method: the array functions of pose_math and an explicit R_BT^T
    from drake_vic.control.pose_math import pose_error_tcp, quat_to_rotation

    cfg = AutonomyConfig(L=[1.0, 2.0, 0.2, 0.1, 0.3, 0.5], G=[1.0, 0.5, 2.0, 0.1, 0.2, 0.4])
    core = AutonomyCore(cfg, DT)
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


def test_weighted_norms_normalise_the_quaternions():
    core = AutonomyCore(AutonomyConfig(), DT)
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


def test_rise_only_motion_gate_lets_a_still_grasp_take_autonomy_away():
    # A person holds the robot still (speed 0) with a 3 cm error along TCP x (L = 1 there):
    # nu1 e^2 = 4500 * 9e-4 = 4.05, so the bracket is 1 - 4.05 = -3.05 (xi = 0).
    # With the option, gamma' = -3.05 (0.1 + 0.25 gamma): by hand,
    # gamma(t) = (gamma0 + 0.4) exp(-0.7625 t) - 0.4.
    # In the paper's form the motion sigmoid S(0) = 1/(1 + e^12.5) = 3.7e-6 freezes gamma.
    desired = POSE.copy()
    desired[:3] += np.array([1.0, 0.0, 0.0]) * 0.03  # base x = TCP x for this R_BT
    still = np.zeros(6)
    steps = 500  # 1 s
    gate = AutonomyCore(AutonomyConfig(nu1=4500.0, motion_gate_rise_only=True,
                                       initial_gamma=1.0), DT)
    x = gate.initial_state()
    gammas, _ = _run_constant(gate, x, steps, desired, still, 0.0)
    expected = 1.4 * math.exp(-0.7625 * 1.0) - 0.4
    assert gammas[-1] == pytest.approx(expected, abs=2e-3)
    paper = AutonomyCore(AutonomyConfig(nu1=4500.0, initial_gamma=1.0), DT)
    x = paper.initial_state()
    gammas, _ = _run_constant(paper, x, steps, desired, still, 0.0)
    assert gammas[-1] > 1.0 - 1e-4
    # the option does not change the rise: a still robot with no error still does not learn
    x = np.array([0.0, 0.0])
    gammas, _ = _run_constant(gate, x, steps, POSE, still, 0.0)
    assert gammas[-1] < 1e-5
