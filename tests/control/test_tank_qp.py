"""Tests of the energy tank and stiffness QP (drake_vic.control.tank_qp).

Expected values are worked out in the tests: the closed-form minimiser of the separable QP
at zero velocity error, the tank balance recomputed from the outputs, an independent
solver (SLSQP) on the QP written out here, and the core stepped by hand against the system.
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_vic.config_util import ConfigError, load_config
from drake_vic.control.tank_qp import STATE_SIZE, TankQP, TankQPConfig, TankQPCore

DT = 0.002
# State layout (module docstring): T, K(6), D(6), dT/dt, failures, status, K_des(6).
T_, K_, D_, TDOT_, FAIL_, STATUS_, KDES_ = 0, slice(1, 7), slice(7, 13), 13, 14, 15, slice(16, 22)

K_MIN = np.array([1, 1, 1, 0.001, 0.001, 0.001])
K_MAX = np.array([1000, 1000, 1000, 100, 100, 100.0])
H_MAX = np.array([40, 40, 40, 10, 10, 10.0])


def rot_z(angle):
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def qmul(a, b):
    aw, av = a[0], np.asarray(a[1:])
    bw, bv = b[0], np.asarray(b[1:])
    out = np.empty(4)
    out[0] = aw * bw - av @ bv
    out[1:] = aw * bv + bw * av + np.cross(av, bv)
    return out


def qexp(r):
    n = np.linalg.norm(r)
    if n == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate([[math.cos(n)], math.sin(n) * np.asarray(r) / n])


def poses_with_tcp_error(x_tcp, yaw=0.7, position=(0.4, 0.1, 0.3)):
    """(pose_desired, pose_measured) whose TCP-frame error is ``x_tcp`` (built by hand).

    Measured TCP rotated by ``yaw`` about the base z; ``x_tilde_B = R_BT x_tilde_T`` and
    ``q_des = Exp(x_rot_B) * q``, so that ``Log(q_des conj(q)) = x_rot_B``.
    """
    R = rot_z(yaw)
    q = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    pose_measured = np.concatenate([position, q])
    pose_desired = np.empty(7)
    pose_desired[:3] = np.asarray(position) + R @ x_tcp[:3]
    pose_desired[3:] = qmul(qexp(R @ x_tcp[3:]), q)
    return pose_desired, pose_measured


# --- configuration -------------------------------------------------------------------


def test_defaults_are_the_paper_values():
    c = TankQPConfig()
    c.validate()
    assert c.h_des == [0, 0, 5, 0, 0, 0]
    assert c.K_min == [1, 1, 1, 0.001, 0.001, 0.001]
    assert c.K_am == [600, 600, 600, 60, 60, 70]
    assert c.K_max == [1000, 1000, 1000, 100, 100, 100]
    assert c.Q == [3200, 3200, 3200, 32, 32, 32]
    assert c.R_min == [0.1, 0.1, 0.1, 0.01, 0.01, 0.01]
    assert c.R_am == [10, 10, 1, 10, 10, 10]
    assert c.h_max == [40, 40, 40, 10, 10, 10]
    assert np.array_equal(c.h_min_vector(), -np.array(c.h_max))
    assert (c.T_min, c.rho_p, c.rho_q, c.initial_energy) == (0.1, -1.1, -1.4, 1.0)
    assert c.damping_ratio == 0.707 and c.Lambda == [1] * 6


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("K_min", [-1, 1, 1, 0.001, 0.001, 0.001], "K_min"),
        ("K_min", [2000, 1, 1, 0.001, 0.001, 0.001], "K_min[0]"),
        ("K_max", [1000, 1000, 1000, 100, 100, 50], "K_am[5]"),
        ("K_am", [600, 600, 600, 60, 60], "K_am: expected 6 elements"),
        ("Q", [3200, -1, 3200, 32, 32, 32], "Q"),
        ("R_min", [0.1, 0.1, 0.0, 0.01, 0.01, 0.01], "R_min"),
        ("h_min", [-40, -40, 50, -10, -10, -10], "h_min[2]"),
        ("h_max", [40, 40, float("nan"), 10, 10, 10], "h_max"),
        ("T_min", 0.0, "T_min"),
        ("T_max", 0.05, "T_max"),
        ("initial_energy", 0.05, "initial_energy"),
        ("rho_p", 0.5, "rho_p"),
        ("rho_q", 0.1, "rho_q"),
        ("damping_ratio", -0.1, "damping_ratio"),
        ("Lambda", [1, 1, 1, 0, 1, 1], "Lambda"),
        ("fallback", "hold", "fallback"),
        ("osqp_eps_abs", 0.0, "osqp_eps_abs"),
    ],
)
def test_validation_names_the_field(field, value, message):
    config = TankQPConfig()
    setattr(config, field, value)
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        config.validate()
    with pytest.raises(ValueError, match=field):
        TankQP(config=config)


def test_time_step_must_be_positive():
    with pytest.raises(ConfigError, match="time_step"):
        TankQP(time_step=0.0)


def test_exported_from_the_package():
    import drake_vic

    assert drake_vic.TankQP is TankQP and drake_vic.TankQPConfig is TankQPConfig


def test_loads_from_yaml():
    config = load_config(TankQPConfig, data="T_max: 3.0\nh_min: [-1, -2, -3, -4, -5, -6]\n")
    assert config.T_max == 3.0
    assert np.array_equal(config.h_min_vector(), [-1, -2, -3, -4, -5, -6])
    assert load_config(TankQPConfig, data="{}").h_min is None
    with pytest.raises(ConfigError, match="T_min"):
        load_config(TankQPConfig, data="T_min: -1\n")


# --- the QP at zero velocity error: a closed form ------------------------------------

# TCP-frame error used below (m, and half-angle rad).
X_TCP = np.array([0.1, -0.05, 0.02, 0.5, 0.02, -0.1])


@pytest.mark.parametrize(
    "gamma, expected",
    [
        # gamma = 1: K_des = K_am, R = R_am; k_i = (Q x h_des + R K_am) / (Q x^2 + R).
        (
            1.0,
            [
                10 * 600 / (3200 * 0.01 + 10),  # 142.857, |f_x| = 14.3 N inside 40 N
                10 * 600 / (3200 * 0.0025 + 10),  # 333.33, |f_y| = 16.7 N
                (3200 * 0.02 * 5 + 1 * 600) / (3200 * 0.0004 + 1),  # 403.51, f_z = 8.07 N
                10 / 0.5,  # unconstrained 600/18 = 33.3 gives 16.7 N m > 10: wrench bound
                10 * 60 / (32 * 0.0004 + 10),  # 59.92
                10 * 70 / (32 * 0.01 + 10),  # 67.83
            ],
        ),
        # gamma = 0: K_des = K_min, R = R_min; x, y and rotations fall below K_min.
        (
            0.0,
            [
                1.0,  # 0.1 * 1 / (32 + 0.1) = 0.003 < K_min
                1.0,
                (3200 * 0.02 * 5 + 0.1 * 1) / (3200 * 0.0004 + 0.1),  # 231.96
                0.001,
                0.001,
                0.001,
            ],
        ),
    ],
)
def test_zero_velocity_error_gives_the_closed_form_minimiser(gamma, expected):
    core = TankQPCore()
    pose_desired, pose_measured = poses_with_tcp_error(X_TCP)
    twist = np.array([0.1, -0.2, 0.05, 0.3, 0.0, -0.1])  # same twist: zero velocity error
    state = core.update(core.initial_state(), pose_desired, twist, pose_measured, twist, gamma)
    np.testing.assert_allclose(state[K_], expected, rtol=1e-6, atol=1e-6)
    assert state[STATUS_] == 0.0
    # No velocity error: no damping and no stiffness power, the tank is unchanged.
    assert state[TDOT_] == pytest.approx(0.0, abs=1e-12)
    assert state[T_] == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(state[KDES_], K_MIN + gamma**2 * (np.array(
        [600, 600, 600, 60, 60, 70]) - K_MIN))


def test_zero_velocity_error_stiffness_bound_active():
    # h_des_z = 30 N: (3200 0.02 30 + 600) / 2.28 = 1105 > K_max = 1000, and 1000 * 0.02 =
    # 20 N stays inside h_max, so the minimiser is K_max.
    config = TankQPConfig(h_des=[0, 0, 30, 0, 0, 0])
    core = TankQPCore(config)
    pose_desired, pose_measured = poses_with_tcp_error(np.array([0, 0, 0.02, 0, 0, 0]))
    zero = np.zeros(6)
    state = core.update(core.initial_state(), pose_desired, zero, pose_measured, zero, 1.0)
    np.testing.assert_allclose(state[K_], [600, 600, 1000, 60, 60, 70], rtol=1e-6, atol=1e-6)
    assert state[K_][2] <= 1000.0


# --- the QP with motion: an independent solver ---------------------------------------


def reference_qp(x, dx, D, T_prev, gamma):
    """The QP of eq:general_QP_formulation written out directly, solved with SLSQP."""
    c = TankQPConfig()
    from scipy.optimize import minimize

    K_min, K_am, K_max = (np.array(v, float) for v in (c.K_min, c.K_am, c.K_max))
    Q, h_des = np.array(c.Q, float), np.array(c.h_des, float)
    R = np.array(c.R_min) + gamma**2 * (np.array(c.R_am) - np.array(c.R_min))
    K_des = K_min + gamma**2 * (K_am - K_min)
    sigma = 1.0 if T_prev < c.T_max else 0.0

    def h_ext(k):
        return k * x + D * dx

    def cost(k):
        e = h_ext(k) - h_des
        return 0.5 * (np.sum(Q * e * e) + np.sum(R * (k - K_des) ** 2))

    def tank_terms(k, axes):
        return sum(sigma * D[i] * dx[i] ** 2 + x[i] * (k[i] - K_min[i]) * dx[i] for i in axes)

    def cost_gradient(k):
        return Q * (h_ext(k) - h_des) * x + R * (k - K_des)

    def row_gradient(axes):
        g = np.zeros(6)
        g[list(axes)] = (x * dx)[list(axes)]
        return lambda k: g

    # Exact gradients: with finite differences SLSQP often stops ("positive directional
    # derivative") at a point that depends on the last bits of the data.
    constraints = [
        {"type": "ineq", "fun": lambda k: H_MAX - h_ext(k), "jac": lambda k: -np.diag(x)},
        {"type": "ineq", "fun": lambda k: h_ext(k) + H_MAX, "jac": lambda k: np.diag(x)},
        {"type": "ineq", "fun": lambda k: tank_terms(k, range(6)) + (T_prev - c.T_min) / DT,
         "jac": row_gradient(range(6))},
        {"type": "ineq", "fun": lambda k: tank_terms(k, range(3)) - c.rho_p,
         "jac": row_gradient(range(3))},
        {"type": "ineq", "fun": lambda k: tank_terms(k, range(3, 6)) - c.rho_q,
         "jac": row_gradient(range(3, 6))},
    ]
    best = None
    for k0 in (K_des, K_min, np.clip(K_des, K_min, K_max) * 0.5):
        res = minimize(cost, k0, jac=cost_gradient, method="SLSQP",
                       bounds=list(zip(K_min, K_max)),
                       constraints=constraints, options={"ftol": 1e-14, "maxiter": 500})
        if res.success and (best is None or res.fun < best.fun):
            best = res
    return best


def test_moving_qp_matches_an_independent_solver():
    rng = np.random.default_rng(7)
    core = TankQPCore()
    state = core.initial_state()
    state[K_] = [500, 400, 300, 40, 50, 60]
    checked = active = 0
    for _ in range(40):
        x_tcp = rng.normal(0, [0.03, 0.03, 0.03, 0.1, 0.1, 0.1])
        # A shrinking error (x dx < 0) draws stiffness power from the tank.
        dx_tcp = -rng.uniform(1, 10) * x_tcp + rng.normal(0, [0.05] * 3 + [0.1] * 3)
        gamma = float(rng.uniform(0.3, 1))
        pose_desired, pose_measured = poses_with_tcp_error(x_tcp)
        # twist_error_tcp: translation R^T (v_d - v), rotation R^T (w_d - w) / 2.
        R = rot_z(0.7)
        twist_measured = rng.normal(0, 0.1, 6)
        twist_desired = twist_measured.copy()
        twist_desired[:3] += R @ dx_tcp[:3]
        twist_desired[3:] += 2 * R @ dx_tcp[3:]
        x, dx = core.errors(pose_desired, twist_desired, pose_measured, twist_measured)
        np.testing.assert_allclose(x, x_tcp, atol=1e-12)
        np.testing.assert_allclose(dx, dx_tcp, atol=1e-12)
        D = 2 * 0.707 * np.sqrt(state[K_])
        new = core.update(state, pose_desired, twist_desired, pose_measured, twist_measured,
                          gamma)
        ref = reference_qp(x, dx, D, state[T_], gamma)
        if ref is None or new[STATUS_] != 0.0:
            state = new
            continue
        checked += 1
        k = new[K_]
        # Power rows active at the reference optimum (the interesting case).
        p_power = np.sum(D[:3] * dx[:3] ** 2 + x[:3] * (ref.x[:3] - K_MIN[:3]) * dx[:3])
        q_power = np.sum(D[3:] * dx[3:] ** 2 + x[3:] * (ref.x[3:] - K_MIN[3:]) * dx[3:])
        active += abs(p_power + 1.1) < 1e-3 or abs(q_power + 1.4) < 1e-3
        # SLSQP is accurate to ~1e-6 of the stiffness range here.
        assert np.all(np.abs(k - ref.x) <= 1e-4 * K_MAX), (k, ref.x)
        state = new
    assert checked >= 30
    assert active >= 5  # the tank rows were exercised, not only the bounds


# --- every constraint over long random sequences --------------------------------------


def check_step(c, state, new, x, dx, sigma_expected=None):
    """Assert every constraint of one cycle from its inputs and outputs; returns flags."""
    K_min, K_max = np.array(c.K_min), np.array(c.K_max)
    K, D = new[K_], new[D_]
    # D is the damping of the previous stiffness, the one the tank books.
    np.testing.assert_array_equal(D, 2 * c.damping_ratio * np.sqrt(state[K_] * c.Lambda))
    assert np.all(K >= K_min) and np.all(K <= K_max)
    sigma = 1.0 if state[T_] < c.T_max else 0.0
    power_axes = sigma * D * dx * dx + (K - K_min) * x * dx
    power_p, power_q = power_axes[:3].sum(), power_axes[3:].sum()
    assert new[TDOT_] == pytest.approx(power_p + power_q, abs=1e-9)
    assert power_p >= c.rho_p - 1e-12
    assert power_q >= c.rho_q - 1e-12
    assert new[T_] >= c.T_min  # exact, no tolerance
    assert new[T_] == pytest.approx(max(state[T_] + DT * new[TDOT_], c.T_min), abs=1e-12)
    if state[T_] <= c.T_min:
        np.testing.assert_array_equal(K, K_min)  # eq:variable_stiffness: empty tank
    assert new[FAIL_] == state[FAIL_] + new[STATUS_]
    wrench = K * x + D * dx
    if new[STATUS_] == 0.0 and state[T_] > c.T_min:
        assert np.all(wrench <= H_MAX + 1e-6) and np.all(wrench >= -H_MAX - 1e-6)
    return (abs(power_p - c.rho_p) < 1e-4, abs(power_q - c.rho_q) < 1e-4,
            new[T_] - c.T_min < 1e-6)


def random_inputs(rng, n, scale):
    """A smooth random walk of poses, twists and gamma (base frame)."""
    position = np.array([0.4, 0.1, 0.3])
    q = np.array([0.0, 1.0, 0.0, 0.0])  # tool pointing down
    err = np.zeros(6)
    twist_err = np.zeros(6)
    gamma = 0.5
    for _ in range(n):
        err = 0.98 * err + rng.normal(0, scale * np.array([0.005] * 3 + [0.02] * 3))
        twist_err = 0.9 * twist_err + rng.normal(0, scale * np.array([0.03] * 3 + [0.1] * 3))
        gamma = float(np.clip(gamma + rng.normal(0, 0.05), -0.1, 1.1))  # also outside [0,1]
        pose_measured = np.concatenate([position + rng.normal(0, 0.01, 3), q])
        pose_desired = np.concatenate([pose_measured[:3] + err[:3], qmul(qexp(err[3:]), q)])
        twist_measured = rng.normal(0, 0.05, 6)
        yield pose_desired, twist_measured + twist_err, pose_measured, twist_measured, gamma


@pytest.mark.parametrize("seed, scale", [(1, 1.0), (2, 3.0), (3, 8.0)])
def test_random_sequences_keep_every_constraint(seed, scale):
    c = TankQPConfig()
    core = TankQPCore(c)
    state = core.initial_state()
    rng = np.random.default_rng(seed)
    hits = np.zeros(3, int)
    for inputs in random_inputs(rng, 2500, scale):
        x, dx = core.errors(*inputs[:4])
        new = core.update(state, *inputs)
        hits += check_step(c, state, new, x, dx)
        state = new
    # The sequences reach the power bounds (else this test could not fail on them).
    assert hits[0] > 20 and hits[1] > 20
    assert 0 <= state[FAIL_] < 2500


def test_drain_to_T_min_and_hold():
    # The error keeps shrinking fast (x dx < 0 on every axis): stiffness would pull energy
    # out of the tank at up to rho_p + rho_q = -2.5 W until T_min, and then hold there.
    c = TankQPConfig()
    core = TankQPCore(c)
    state = core.initial_state()
    state[K_] = c.K_am
    x_tcp = np.array([0.05, -0.04, 0.03, 0.2, -0.2, 0.15])
    dx_tcp = np.array([-0.1, 0.08, -0.06, -0.3, 0.3, -0.25])
    pose_desired, pose_measured = poses_with_tcp_error(x_tcp, yaw=0.0)
    twist_measured = np.zeros(6)
    twist_desired = np.concatenate([dx_tcp[:3], 2 * dx_tcp[3:]])
    energies = []
    for _ in range(1500):  # 3 s
        x, dx = core.errors(pose_desired, twist_desired, pose_measured, twist_measured)
        new = core.update(state, pose_desired, twist_desired, pose_measured, twist_measured, 1.0)
        check_step(c, state, new, x, dx)
        state = new
        energies.append(state[T_])
    energies = np.array(energies)
    # Draining at the power bound: 0.9 J at <= 2.5 W needs >= 0.36 s (180 cycles).
    first = int(np.argmax(energies < c.T_min + 1e-6))
    assert energies[first] < c.T_min + 1e-6 and first >= 180
    assert np.all(energies >= c.T_min)
    assert np.all(energies[first:] < c.T_min + 1e-3)  # held at T_min
    # OSQP may hit its iteration cap on a few of these cycles (safe fallback, checked).
    assert state[FAIL_] <= 15


def test_empty_tank_gives_K_min_and_only_fills():
    c = TankQPConfig()
    core = TankQPCore(c)
    state = core.initial_state()
    state[T_] = c.T_min
    state[K_] = [600, 600, 600, 60, 60, 70]
    x_tcp = np.array([0.05, 0.0, 0.02, 0.1, 0.0, 0.0])
    dx_tcp = np.array([-0.1, 0.2, -0.05, -0.2, 0.1, 0.0])
    pose_desired, pose_measured = poses_with_tcp_error(x_tcp, yaw=0.0)
    twist_desired = np.concatenate([dx_tcp[:3], 2 * dx_tcp[3:]])
    new = core.update(state, pose_desired, twist_desired, pose_measured, np.zeros(6), 1.0)
    np.testing.assert_array_equal(new[K_], K_MIN)
    # dT/dt = sigma dx.D dx with D = 2 0.707 sqrt(K_prev): the damping of the previous K.
    D = 2 * 0.707 * np.sqrt(np.array([600, 600, 600, 60, 60, 70]))
    expected = float(np.sum(D * dx_tcp**2))
    assert new[TDOT_] == pytest.approx(expected, rel=1e-12)
    assert new[T_] == pytest.approx(c.T_min + DT * expected, rel=1e-12)


def test_sigma_stops_storing_damping_above_T_max():
    c = TankQPConfig()
    core = TankQPCore(c)
    dx_tcp = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.2])
    pose = np.array([0.4, 0.1, 0.3, 1.0, 0.0, 0.0, 0.0])  # x_tilde = 0: no stiffness power
    twist_desired = np.concatenate([dx_tcp[:3], 2 * dx_tcp[3:]])
    D = 2 * 0.707 * np.sqrt(K_MIN)
    for T0, sigma in ((1.5, 1.0), (2.5, 0.0)):
        state = core.initial_state()
        state[T_] = T0
        new = core.update(state, pose, twist_desired, pose, np.zeros(6), 0.0)
        assert new[TDOT_] == pytest.approx(sigma * (D[0] * 0.01 + D[5] * 0.04), abs=1e-15)


# --- failures and non-finite inputs -----------------------------------------------------


def nominal_inputs():
    pose_desired, pose_measured = poses_with_tcp_error(np.array([0.01, 0, 0.02, 0.05, 0, 0]))
    return [pose_desired, np.array([0.05, 0, 0, 0, 0, 0.1]), pose_measured, np.zeros(6), 1.0]


@pytest.mark.parametrize("index", range(5))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_input_gives_a_safe_finite_output(index, bad):
    core = TankQPCore()
    state = core.initial_state()
    for _ in range(20):
        state = core.update(state, *nominal_inputs())
    inputs = nominal_inputs()
    if index == 4:
        inputs[4] = bad
    else:
        inputs[index] = inputs[index].copy()
        inputs[index][index % 3] = bad
    new = core.update(state, *inputs)
    assert np.all(np.isfinite(new))
    np.testing.assert_array_equal(new[K_], K_MIN)  # K_min books nothing
    assert new[T_] == state[T_]  # the tank is not touched
    assert new[STATUS_] == 1.0 and new[FAIL_] == state[FAIL_] + 1
    after = core.update(new, *nominal_inputs())  # recovers on good inputs
    assert np.all(np.isfinite(after)) and after[STATUS_] == 0.0 and after[T_] >= 0.1


def test_zero_quaternion_is_rejected_safely():
    core = TankQPCore()
    inputs = nominal_inputs()
    inputs[2] = inputs[2].copy()
    inputs[2][3:] = 0.0
    new = core.update(core.initial_state(), *inputs)
    assert np.all(np.isfinite(new)) and new[STATUS_] == 1.0
    np.testing.assert_array_equal(new[K_], K_MIN)


@pytest.mark.parametrize("fallback", ["previous", "minimum"])
def test_mocked_solver_failure_uses_the_fallback(monkeypatch, fallback):
    core = TankQPCore(TankQPConfig(fallback=fallback))
    state = core.initial_state()
    # A still robot with a small error: gamma = 1 stiffens it, no power flows (dx = 0).
    pose_desired, pose_measured = poses_with_tcp_error(np.array([0.01, 0, 0.02, 0.05, 0, 0]))
    zero = np.zeros(6)
    for _ in range(5):
        state = core.update(state, pose_desired, zero, pose_measured, zero, 1.0)
    K_before = state[K_].copy()
    assert K_before[0] > 100

    def failing_solve(*args):
        return -3, np.full(6, math.nan)  # OSQP_PRIMAL_INFEASIBLE with a garbage point

    monkeypatch.setattr(core, "_osqp_solve", failing_solve)
    for i in range(3):
        state = core.update(state, pose_desired, zero, pose_measured, zero, 1.0)
        assert state[STATUS_] == 1.0 and state[FAIL_] == i + 1
        assert np.all(np.isfinite(state))
        # dx = 0: no tank row binds, the wrench bounds hold at K_before, so the fallback is
        # K_before itself (or K_min).
        np.testing.assert_array_equal(state[K_], K_MIN if fallback == "minimum" else K_before)


def test_failure_fallback_is_scaled_to_the_tank(monkeypatch):
    c = TankQPConfig()
    core = TankQPCore(c)
    state = core.initial_state()
    state[K_] = c.K_am
    monkeypatch.setattr(core, "_osqp_solve", lambda *args: (-2, np.zeros(6)))  # max iter
    # The error shrinks fast along x: holding K_x = 600 would extract
    # 599 * 0.05 * 0.3 = 9 W >> 1.1 W, so the fallback K^delta is scaled to rho_p.
    x_tcp = np.array([0.05, 0, 0, 0, 0, 0])
    pose_desired, pose_measured = poses_with_tcp_error(x_tcp, yaw=0.0)
    twist_measured = np.array([0.3, 0, 0, 0, 0, 0])
    new = core.update(state, pose_desired, np.zeros(6), pose_measured, twist_measured, 1.0)
    x, dx = core.errors(pose_desired, np.zeros(6), pose_measured, twist_measured)
    check_step(c, state, new, x, dx)
    D = 2 * 0.707 * np.sqrt(600.0)
    # Binding row: D dx^2 + 0.05 * (-0.3) * (K_x - 1) = rho_p  =>  K_x by hand.
    K_x = 1 + (D * 0.09 + 1.1) / 0.015
    assert new[K_][0] == pytest.approx(K_x, rel=1e-8)
    assert new[STATUS_] == 1.0 and new[FAIL_] == 1


def test_damping_alone_above_h_max_is_infeasible_and_falls_back():
    c = TankQPConfig()
    core = TankQPCore(c)
    state = core.initial_state()
    state[K_] = c.K_am
    pose = np.array([0.4, 0.1, 0.3, 1.0, 0.0, 0.0, 0.0])  # x_tilde = 0
    # D_z dx_z = 2 0.707 sqrt(600) 1.5 = 52 N > 40 N whatever K is.
    twist_desired = np.array([0, 0, 1.5, 0, 0, 0])
    new = core.update(state, pose, twist_desired, pose, np.zeros(6), 1.0)
    assert new[STATUS_] == 1.0 and new[FAIL_] == 1
    # x = 0: no stiffness power, nothing to scale: the previous K is kept.
    np.testing.assert_array_equal(new[K_], c.K_am)
    assert np.all(np.isfinite(new))


def test_negative_stiffness_in_the_given_state_gives_nan_damping_not_an_error():
    # The cycle works on floats (math.sqrt raises on a negative); a corrupted state must
    # still give what np.sqrt gives (NaN on that axis), not an exception.
    core = TankQPCore()
    state = core.initial_state()
    state[1] = -1.0
    with np.errstate(invalid="ignore"):
        new = core.update(state, *nominal_inputs())
    assert math.isnan(new[D_][0]) and np.all(np.isfinite(new[D_][1:]))


def test_non_unit_quaternions_are_normalised():
    core_a, core_b = TankQPCore(), TankQPCore()
    s_a, s_b = core_a.initial_state(), core_b.initial_state()
    for inputs in random_inputs(np.random.default_rng(3), 40, 1.0):
        scaled = list(inputs)
        scaled[0] = np.r_[inputs[0][:3], 1.5 * inputs[0][3:]]
        scaled[2] = np.r_[inputs[2][:3], 0.7 * inputs[2][3:]]
        s_a = core_a.update(s_a, *inputs)
        s_b = core_b.update(s_b, *scaled)
        np.testing.assert_allclose(s_b, s_a, rtol=1e-6, atol=1e-9)


def test_public_and_compiled_osqp_paths_agree():
    fast = TankQPCore()
    public = TankQPCore()
    public._ext = None  # force osqp.OSQP.update()/solve()
    s_fast = fast.initial_state()
    s_public = public.initial_state()
    for inputs in random_inputs(np.random.default_rng(5), 200, 2.0):
        s_fast = fast.update(s_fast, *inputs)
        s_public = public.update(s_public, *inputs)
        np.testing.assert_allclose(s_fast, s_public, rtol=1e-12, atol=1e-12)


# --- the LeafSystem ---------------------------------------------------------------------


def test_system_ports_and_no_feedthrough():
    dut = TankQP()
    sizes_in = {"pose_desired": 7, "twist_desired": 6, "pose_measured": 7,
                "twist_measured": 6, "autonomy": 1}
    sizes_out = {"stiffness": 6, "damping": 6, "tank_energy": 1, "tank_power": 1,
                 "stiffness_desired": 6, "qp_failures": 1, "qp_status": 1}
    assert {dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
            for i in range(dut.num_input_ports())} == sizes_in
    assert {dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
            for i in range(dut.num_output_ports())} == sizes_out
    assert not any(dut.HasDirectFeedthrough(i, o) for i in range(5) for o in range(7))
    context = dut.CreateDefaultContext()
    assert dut.GetOutputPort("tank_energy").Eval(context)[0] == 1.0
    np.testing.assert_array_equal(dut.GetOutputPort("stiffness").Eval(context), K_MIN)
    assert context.get_discrete_state_vector().size() == STATE_SIZE


def test_system_matches_the_core_stepped_by_hand():
    dut = TankQP(time_step=DT)
    context = dut.CreateDefaultContext()
    simulator = Simulator(dut, context)
    core = TankQPCore(TankQPConfig(), DT)
    state = core.initial_state()
    names = ("pose_desired", "twist_desired", "pose_measured", "twist_measured", "autonomy")
    for n, inputs in enumerate(random_inputs(np.random.default_rng(11), 60, 3.0)):
        for name, value in zip(names, inputs):
            dut.GetInputPort(name).FixValue(context, np.atleast_1d(value))
        simulator.AdvanceTo((n + 1) * DT)  # one periodic update, at t = n dt
        state = core.update(state, *inputs)
        out = {name: dut.GetOutputPort(name).Eval(context) for name in (
            "stiffness", "damping", "tank_energy", "tank_power", "stiffness_desired",
            "qp_failures", "qp_status")}
        np.testing.assert_array_equal(out["stiffness"], state[K_])
        np.testing.assert_array_equal(out["damping"], state[D_])
        np.testing.assert_array_equal(out["stiffness_desired"], state[KDES_])
        assert out["tank_energy"][0] == state[T_]
        assert out["tank_power"][0] == state[TDOT_]
        assert out["qp_failures"][0] == state[FAIL_]
        assert out["qp_status"][0] == state[STATUS_]


def test_system_with_nan_input_emits_finite_outputs():
    dut = TankQP()
    context = dut.CreateDefaultContext()
    inputs = nominal_inputs()
    inputs[3] = np.full(6, math.nan)
    for name, value in zip(("pose_desired", "twist_desired", "pose_measured",
                            "twist_measured", "autonomy"), inputs):
        dut.GetInputPort(name).FixValue(context, np.atleast_1d(value))
    Simulator(dut, context).AdvanceTo(10 * DT)
    for i in range(dut.num_output_ports()):
        assert np.all(np.isfinite(dut.get_output_port(i).Eval(context)))
    assert dut.GetOutputPort("qp_failures").Eval(context)[0] == 10
    assert dut.GetOutputPort("tank_energy").Eval(context)[0] == 1.0
