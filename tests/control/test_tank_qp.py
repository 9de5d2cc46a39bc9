"""Tests of the energy tank and stiffness QP: the readable core
(drake_vic.control.tank_qp_core), its fast path (drake_vic.control._tank_qp_fast) and the
system (drake_vic.control.tank_qp).

Expected values are worked out in the tests: the closed-form minimiser of the separable QP
at zero velocity error, the tank balance recomputed from the outputs, the exact minimiser of
QPs built so that chosen tank rows bind (a one-dimensional root of the KKT conditions), and
the core stepped by hand against the system. The core tests run on both cores; the fast
path is checked against the readable core bit for bit, on random inputs (the OSQP data and
the state of every cycle, and with a stub in place of OSQP) and on inputs recorded in the
loop.
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_vic.config_util import ConfigError, load_config
from drake_vic.control._tank_qp_fast import TankQPFastCore
from drake_vic.control.fast_paths import fast_paths
from drake_vic.control.tank_qp import TankQP
from drake_vic.control.tank_qp_core import LAYOUT, StiffnessQPSolver, TankQPConfig, TankQPCore

DT = 0.002
# The state's parts (LAYOUT): T, K(6), D(6), dT/dt, failures, status, K_des(6).
T_, K_, D_, TDOT_, FAIL_, STATUS_, KDES_ = (LAYOUT[name] for name in LAYOUT.names[:7])

K_MIN = np.array([1, 1, 1, 0.001, 0.001, 0.001])
K_MAX = np.array([1000, 1000, 1000, 100, 100, 100.0])
H_MAX = np.array([40, 40, 40, 10, 10, 10.0])


@pytest.fixture(params=[TankQPCore, TankQPFastCore], ids=["readable", "fast"])
def make_core(request):
    """The core class under test: the readable core or its fast path (same numbers)."""
    return request.param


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
def test_zero_velocity_error_gives_the_closed_form_minimiser(make_core, gamma, expected):
    core = make_core()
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


def test_zero_velocity_error_stiffness_bound_active(make_core):
    # h_des_z = 30 N: (3200 0.02 30 + 600) / 2.28 = 1105 > K_max = 1000, and 1000 * 0.02 =
    # 20 N stays inside h_max, so the minimiser is K_max.
    config = TankQPConfig(h_des=[0, 0, 30, 0, 0, 0])
    core = make_core(config)
    pose_desired, pose_measured = poses_with_tcp_error(np.array([0, 0, 0.02, 0, 0, 0]))
    zero = np.zeros(6)
    state = core.update(core.initial_state(), pose_desired, zero, pose_measured, zero, 1.0)
    np.testing.assert_allclose(state[K_], [600, 600, 1000, 60, 60, 70], rtol=1e-6, atol=1e-6)
    assert state[K_][2] <= 1000.0


# --- the QP with motion: the exact minimiser where a tank row binds ---------------------

P_AXES, Q_AXES, ALL_AXES = slice(0, 3), slice(3, 6), slice(0, 6)
BINDING_ROWS = {"position": ("p",), "orientation": ("q",), "both": ("p", "q"), "tank": ("t",)}


def qp_terms(x, dx, D, gamma):
    """The QP of eq:general_QP_formulation in the diagonal ``k`` of K, from the paper.

    Cost ``1/2 sum_i Q_i (x_i k_i + D_i dx_i - h_des_i)^2 + R_i (k_i - K_des_i)^2``, i.e.
    ``sum_i 1/2 P_i k_i^2 + q_i k_i`` + const; ``K_min <= k <= K_max`` and the wrench rows
    ``-h_max <= x_i k_i + D_i dx_i <= h_max`` as one box ``lo <= k <= hi``. Returns
    ``(P, q, lo, hi, cost)`` with ``cost(k)`` the paper's cost.
    """
    c = TankQPConfig()
    Q, h_des = np.array(c.Q), np.array(c.h_des)
    R = np.array(c.R_min) + gamma**2 * (np.array(c.R_am) - np.array(c.R_min))
    K_des = K_MIN + gamma**2 * (np.array(c.K_am) - K_MIN)
    P = Q * x**2 + R
    q = Q * x * (D * dx - h_des) - R * K_des
    k_a, k_b = (-H_MAX - D * dx) / x, (H_MAX - D * dx) / x  # x_i != 0 in these cases
    lo = np.maximum(K_MIN, np.minimum(k_a, k_b))
    hi = np.minimum(K_MAX, np.maximum(k_a, k_b))

    def cost(k):
        return 0.5 * (np.sum(Q * (k * x + D * dx - h_des) ** 2) + np.sum(R * (k - K_des) ** 2))

    return P, q, lo, hi, cost


def row_power(k, x, dx, D, axes):
    """``sigma dx.D dx + x.(K - K_min)dx`` over ``axes`` (sigma = 1): a tank row's power (W)."""
    return float(np.sum(D[axes] * dx[axes] ** 2 + x[axes] * (k[axes] - K_MIN[axes]) * dx[axes]))


def minimise_with_one_row(P, q, lo, hi, x, dx, D, axes, bound):
    """The exact minimiser of ``sum 1/2 P k^2 + q k`` over the box on ``axes`` subject to
    ``row_power(k, axes) >= bound``; returns ``(k on axes, the row's power at the minimiser
    without the row)``.

    KKT: ``k(lam) = clip((lam a - q) / P, lo, hi)`` with ``a = x dx``, ``lam >= 0`` and
    ``lam (row - bound) = 0``. The row is continuous and nondecreasing in ``lam``, so when it
    is violated at ``lam = 0`` the multiplier is the root of ``row(k(lam)) = bound``, found
    by bracketing (always, to machine precision).
    """
    from scipy.optimize import brentq

    a = x * dx
    full = np.zeros(6)

    def k_of(lam):
        return np.clip((lam * a[axes] - q[axes]) / P[axes], lo[axes], hi[axes])

    def excess(lam):
        full[axes] = k_of(lam)
        return row_power(full, x, dx, D, axes) - bound

    free = excess(0.0) + bound
    if excess(0.0) >= 0.0:
        return k_of(0.0), free
    lam_hi = 1.0
    while excess(lam_hi) < 0.0:
        lam_hi *= 2.0
    lam = brentq(excess, 0.0, lam_hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    return k_of(lam), free


def binding_case(rng, kind):
    """``(x, dx, K_prev, gamma, T_prev)`` of a cycle in which the rows of ``kind`` bind.

    A block whose error shrinks fast (``dx = -c x``, c = 4..8 1/s) under a stiff ``K_des``
    (gamma >= 0.8) would draw ``x.(K - K_min)dx ~ -c |x|^2 K``, 2 W and more, at the
    minimiser without the rows: beyond ``rho``. A block whose error grows (``c < 0``) feeds
    the tank. For the tank row only the position block moves (c = 2..4 1/s) and
    ``(T_{t-1} - T_min) / dt`` is 0.2..0.8 W, less than ``-rho_p``. ``K_prev`` is small, so
    is the damping power.
    """
    gamma = float(rng.uniform(0.8, 1.0))
    K_prev = K_MIN * rng.uniform(1.0, 4.0, 6)
    x = rng.choice([-1.0, 1.0], 6) * np.r_[rng.uniform(0.025, 0.035, 3), rng.uniform(0.1, 0.2, 3)]
    T_prev = 1.0  # (T - T_min)/dt = 450 W: the tank row is slack
    if kind == "tank":
        c = np.r_[rng.uniform(2.0, 4.0, 3), 0.0, 0.0, 0.0]
        T_prev = 0.1 + DT * rng.uniform(0.2, 0.8)
    else:
        shrinking = np.repeat([kind in ("position", "both"), kind in ("orientation", "both")], 3)
        c = rng.uniform(4.0, 8.0, 6) * np.where(shrinking, 1.0, -1.0)
    return x, -c * x, K_prev, gamma, T_prev


@pytest.mark.parametrize("kind", list(BINDING_ROWS))
def test_binding_tank_rows_give_the_exact_minimiser(make_core, kind):
    # Cases built so that the rows of `kind` bind (the minimiser without them violates
    # them by > 0.2 W, so in the convex QP they are active at the minimiser) and the other
    # rows are slack by > 0.2 W there: the QP's minimiser is then the exact one of one row
    # per block, against which the core is checked.
    c = TankQPConfig()
    rng = np.random.default_rng(list(BINDING_ROWS).index(kind) + 7)
    core = make_core(c)
    R = rot_z(0.7)  # the measured TCP's yaw in poses_with_tcp_error
    for _ in range(10):
        x, dx, K_prev, gamma, T_prev = binding_case(rng, kind)
        D = 2 * 0.707 * np.sqrt(K_prev)
        P, q, lo, hi, cost = qp_terms(x, dx, D, gamma)
        rows = {"t": (ALL_AXES, -(T_prev - c.T_min) / DT), "p": (P_AXES, c.rho_p),
                "q": (Q_AXES, c.rho_q)}
        k_ref = np.clip(-q / P, lo, hi)  # the minimiser without the tank rows
        for name in BINDING_ROWS[kind]:
            axes, bound = rows[name]
            k_ref[axes], free = minimise_with_one_row(P, q, lo, hi, x, dx, D, axes, bound)
            assert free < bound - 0.2  # the row binds, by construction
        for name, (axes, bound) in rows.items():
            if name not in BINDING_ROWS[kind]:
                assert row_power(k_ref, x, dx, D, axes) > bound + 0.2  # slack

        pose_desired, pose_measured = poses_with_tcp_error(x)
        # twist_error_tcp: translation R^T (v_d - v), rotation R^T (w_d - w) / 2.
        twist_measured = rng.normal(0, 0.1, 6)
        twist_desired = twist_measured + np.r_[R @ dx[:3], 2 * R @ dx[3:]]
        x_core, dx_core = core.errors(pose_desired, twist_desired, pose_measured,
                                      twist_measured)
        np.testing.assert_allclose(x_core, x, atol=1e-12)
        np.testing.assert_allclose(dx_core, dx, atol=1e-12)
        state = core.initial_state()
        state[T_] = T_prev
        state[K_] = K_prev
        new = core.update(state, pose_desired, twist_desired, pose_measured, twist_measured,
                          gamma)
        assert new[STATUS_] == 0.0
        K = new[K_]
        # OSQP's tolerance leaves ~1e-5 of the stiffness range (and the core tightens the
        # rows by ~1e-5 W); the rows move k by far more (by > 0.2 W of power).
        assert np.all(np.abs(K - k_ref) <= 3e-4 * K_MAX), (K, k_ref)
        for name in BINDING_ROWS[kind]:
            axes, bound = rows[name]
            assert 0.0 <= row_power(K, x, dx, D, axes) - bound < 1e-3  # active, and met
        assert cost(K) >= cost(k_ref) * (1.0 - 1e-12)  # k_ref is the minimiser


# --- every constraint over long random sequences --------------------------------------


def check_step(c, state, new, x, dx, sigma_expected=None, wrench_bounds=True):
    """Assert every constraint of one cycle from its inputs and outputs; returns flags.

    ``wrench_bounds=False``: not the wrench bounds, which the tank scaling may leave (it
    moves toward ``K_min``) when the solution it scales did not meet the tank rows.
    """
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
    # booked exactly by eq:tank_dynamics (only a residue up to TANK_FLOOR may be raised)
    assert new[T_] == pytest.approx(state[T_] + DT * new[TDOT_], rel=0, abs=1e-12)
    if state[T_] <= c.T_min:
        np.testing.assert_array_equal(K, K_min)  # eq:variable_stiffness: empty tank
    assert new[FAIL_] == state[FAIL_] + new[STATUS_]
    wrench = K * x + D * dx
    if wrench_bounds and new[STATUS_] == 0.0 and state[T_] > c.T_min:
        assert np.all(wrench <= H_MAX + 1e-6) and np.all(wrench >= -H_MAX - 1e-6)
    # whether each power row was active (tests assert the rows are reached; the tank row at
    # T_min is reached by test_drain_to_T_min_and_hold)
    return abs(power_p - c.rho_p) < 1e-4, abs(power_q - c.rho_q) < 1e-4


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
def test_random_sequences_keep_every_constraint(make_core, seed, scale):
    c = TankQPConfig()
    core = make_core(c)
    state = core.initial_state()
    rng = np.random.default_rng(seed)
    hits = np.zeros(2, int)
    for inputs in random_inputs(rng, 2500, scale):
        x, dx = core.errors(*inputs[:4])
        new = core.update(state, *inputs)
        hits += check_step(c, state, new, x, dx)
        state = new
    # The sequences reach the power bounds (else this test could not fail on them).
    assert hits[0] > 20 and hits[1] > 20
    assert 0 <= state[FAIL_] < 2500


def test_drain_to_T_min_and_hold(make_core):
    # The error keeps shrinking fast (x dx < 0 on every axis): stiffness would pull energy
    # out of the tank at up to rho_p + rho_q = -2.5 W until T_min, and then hold there.
    c = TankQPConfig()
    core = make_core(c)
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


def test_empty_tank_gives_K_min_and_only_fills(make_core):
    c = TankQPConfig()
    core = make_core(c)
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


def test_sigma_stops_storing_damping_above_T_max(make_core):
    c = TankQPConfig()
    core = make_core(c)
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
def test_nonfinite_input_gives_a_safe_finite_output(make_core, index, bad):
    core = make_core()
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


def test_zero_quaternion_is_rejected_safely(make_core):
    core = make_core()
    inputs = nominal_inputs()
    inputs[2] = inputs[2].copy()
    inputs[2][3:] = 0.0
    new = core.update(core.initial_state(), *inputs)
    assert np.all(np.isfinite(new)) and new[STATUS_] == 1.0
    np.testing.assert_array_equal(new[K_], K_MIN)


def test_mocked_solver_failure_uses_the_fallback(make_core, monkeypatch):
    core = make_core(TankQPConfig())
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

    monkeypatch.setattr(core, "osqp_solve", failing_solve)
    for i in range(3):
        state = core.update(state, pose_desired, zero, pose_measured, zero, 1.0)
        assert state[STATUS_] == 1.0 and state[FAIL_] == i + 1
        assert np.all(np.isfinite(state))
        # dx = 0: no tank row binds, the wrench bounds hold at K_before, so the fallback is
        # K_before itself.
        np.testing.assert_array_equal(state[K_], K_before)


def test_failure_fallback_is_scaled_to_the_tank(make_core, monkeypatch):
    c = TankQPConfig()
    core = make_core(c)
    state = core.initial_state()
    state[K_] = c.K_am
    monkeypatch.setattr(core, "osqp_solve", lambda *args: (-2, np.zeros(6)))  # max iter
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


def test_damping_alone_above_h_max_is_infeasible_and_falls_back(make_core):
    c = TankQPConfig()
    core = make_core(c)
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


def test_negative_stiffness_in_the_given_state_gives_nan_damping_not_an_error(make_core):
    # The cycle works on floats (math.sqrt raises on a negative); a corrupted state must
    # still give what np.sqrt gives (NaN on that axis), not an exception.
    core = make_core()
    state = core.initial_state()
    state[1] = -1.0
    with np.errstate(invalid="ignore"):
        new = core.update(state, *nominal_inputs())
    assert math.isnan(new[D_][0]) and np.all(np.isfinite(new[D_][1:]))


def test_non_unit_quaternions_are_normalised(make_core):
    core_a, core_b = make_core(), make_core()
    s_a, s_b = core_a.initial_state(), core_b.initial_state()
    for inputs in random_inputs(np.random.default_rng(3), 40, 1.0):
        scaled = list(inputs)
        scaled[0] = np.r_[inputs[0][:3], 1.5 * inputs[0][3:]]
        scaled[2] = np.r_[inputs[2][:3], 0.7 * inputs[2][3:]]
        s_a = core_a.update(s_a, *inputs)
        s_b = core_b.update(s_b, *scaled)
        np.testing.assert_allclose(s_b, s_a, rtol=1e-6, atol=1e-9)


def recording_osqp(core):
    """Wrap ``core``'s OSQP hook; returns the list it fills with copies of each call's data
    ``(q, Ax, l, u, Px)``."""
    calls = []
    solve = core.osqp_solve

    def hook(*data):
        calls.append([np.array(v, dtype=float) for v in data])
        return solve(*data)

    core.osqp_solve = hook
    return calls


def test_public_and_compiled_osqp_paths_agree():
    core = TankQPCore()
    data = recording_osqp(core)
    state = core.initial_state()
    for inputs in random_inputs(np.random.default_rng(5), 200, 2.0):
        state = core.update(state, *inputs)
    compiled = StiffnessQPSolver(core.config)
    public = StiffnessQPSolver(core.config, compiled=False)  # osqp.OSQP.update()/solve()
    assert compiled.compiled and not public.compiled
    assert len(data) > 150
    for qp in data:
        status_c, z_c = compiled.solve(*qp)
        z_c = np.array(z_c)  # the solver's buffer: copied before the next solve
        status_p, z_p = public.solve(*qp)
        assert status_c == status_p
        np.testing.assert_allclose(z_c, z_p, rtol=1e-12, atol=1e-12)


# --- the fast path against the readable core --------------------------------------------


def test_state_layout_is_the_contract():
    # T, K(6), D(6), dT/dt, failures, status, K_des(6), then what the independent tank check
    # needs -- x(6), dx(6), sigma -- and the floor's and the violations' counts: saved
    # contexts and traces rely on it
    assert LAYOUT.names == ("T", "K", "D", "T_dot", "qp_failures", "qp_status", "K_des",
                            "x", "dx", "sigma", "floor_uses", "violations")
    assert (T_, K_, D_, TDOT_, FAIL_, STATUS_, KDES_) == (
        0, slice(1, 7), slice(7, 13), 13, 14, 15, slice(16, 22))
    assert (LAYOUT.x, LAYOUT.dx, LAYOUT.sigma, LAYOUT.floor_uses, LAYOUT.violations) == (
        slice(22, 28), slice(28, 34), 34, 35, 36)
    assert LAYOUT.size == 37
    assert TankQPCore().layout is LAYOUT and TankQPFastCore().layout is LAYOUT


@pytest.mark.parametrize("seed, scale", [(1, 1.0), (2, 3.0), (3, 8.0)])
def test_fast_path_builds_the_same_qp_and_state_as_the_readable_core(seed, scale):
    # Both cores step from the same state every cycle: the OSQP data of each solve and the
    # new state must be the same bits. Every path of a cycle is visited: the QP, an empty
    # tank (every 37th cycle), a non-finite input (every 53rd), sigma = 0 (every 41st).
    c = TankQPConfig()
    readable, fast = TankQPCore(c), TankQPFastCore(c)
    data_readable, data_fast = recording_osqp(readable), recording_osqp(fast)
    state = readable.initial_state()
    visited = {"qp": 0, "empty": 0, "non-finite": 0, "sigma=0": 0, "fallback": 0}
    for n, inputs in enumerate(random_inputs(np.random.default_rng(seed), 1500, scale)):
        state = state.copy()
        if n % 37 == 36:
            state[T_] = c.T_min
            visited["empty"] += 1
        if n % 41 == 40:
            state[T_] = c.T_max + 0.5
            visited["sigma=0"] += 1
        if n % 53 == 52:
            inputs = list(inputs)
            inputs[1] = np.r_[math.nan, inputs[1][1:]]
            visited["non-finite"] += 1
        solves = len(data_readable)
        new_readable = readable.update(state, *inputs)
        new_fast = fast.update(state, *inputs)
        assert len(data_fast) == len(data_readable)
        for qp_fast, qp_readable in zip(data_fast[solves:], data_readable[solves:]):
            for v_fast, v_readable in zip(qp_fast, qp_readable):
                np.testing.assert_array_equal(v_fast, v_readable)
        np.testing.assert_array_equal(new_fast, new_readable)
        visited["qp"] += len(data_readable) - solves
        visited["fallback"] += new_readable[STATUS_] == 1.0
        state = new_readable
    assert visited["qp"] > 1000 and visited["fallback"] >= visited["non-finite"] > 20


@pytest.mark.parametrize("seed, scale", [(4, 1.0), (5, 8.0)])
def test_fast_path_equals_the_readable_core_whatever_osqp_returns(seed, scale):
    # OSQP replaced by a stub that returns points inside and outside the bounds, failures
    # and NaN, the same on both cores: the clip, the tank scaling and the fallback compared
    # bit for bit, without a solver's digits.
    c = TankQPConfig()
    weights = np.random.default_rng(seed).uniform(-0.5, 1.5, (101, 6))

    def stubbed(core):
        calls = [0]

        def stub(q, Ax, l, u, Px):
            n = calls[0]
            calls[0] += 1
            z = l[:6] + (u[:6] - l[:6]) * weights[n % len(weights)]
            if n % 17 == 3:
                z[n % 6] = math.nan
            return (2 if n % 13 == 5 else 1), z

        core.osqp_solve = stub
        return core

    readable, fast = stubbed(TankQPCore(c)), stubbed(TankQPFastCore(c))
    state = readable.initial_state()
    hits = np.zeros(2, int)
    fallbacks = 0
    for inputs in random_inputs(np.random.default_rng(seed), 1500, scale):
        x, dx = readable.errors(*inputs[:4])
        new_readable = readable.update(state, *inputs)
        np.testing.assert_array_equal(fast.update(state, *inputs), new_readable)
        hits += check_step(c, state, new_readable, x, dx, wrench_bounds=False)
        fallbacks += new_readable[STATUS_] == 1.0
        state = new_readable
    # the scaling ran (rows at their bounds) and so did the fallback
    assert hits[0] + hits[1] > 20 and fallbacks > 50


def flaky_osqp(core):
    """Wrap ``core``'s OSQP hook so that every 5th solve fails (status 2) and every 7th
    returns a point with a NaN, the same calls on any core."""
    solve, calls = core.osqp_solve, [0]

    def hook(*data):
        calls[0] += 1
        if calls[0] % 5 == 0:
            return 2, None
        status, z = solve(*data)
        if calls[0] % 7 == 0:
            z = np.array(z)
            z[calls[0] % 6] = math.nan
        return status, z

    core.osqp_solve = hook


H_MIN_ASYMMETRIC = [-30.0, -20.0, -40.0, -5.0, -8.0, -2.0]


@pytest.mark.parametrize("osqp", ["solver", "flaky"])
@pytest.mark.parametrize("h_min", ["minus_h_max", "given"])
@pytest.mark.parametrize("profile", ["default", "paper"])
def test_fast_path_equals_the_readable_core_over_every_flag(profile, h_min, osqp):
    # Every combination of what configures a cycle -- both profiles' tanks, h_min None
    # (-h_max) or given, OSQP as it is or failing now and then -- on random inputs that
    # also visit an empty tank, sigma = 0 and non-finite inputs (a NaN, gamma inf, a zero
    # quaternion): both cores step from the same state, bit for bit, in both call forms.
    from drake_vic.control.controller import controller_profile

    c = controller_profile(profile).tank
    if h_min == "given":
        c.h_min = list(H_MIN_ASYMMETRIC)
    # (three cores, each with its own OSQP warm start, fed the same QPs)
    readable, fast, fast_in_place = TankQPCore(c), TankQPFastCore(c), TankQPFastCore(c)
    if osqp == "flaky":
        for core in (readable, fast, fast_in_place):
            flaky_osqp(core)
    state = readable.initial_state()
    statuses = set()
    nonfinite = 0
    for n, inputs in enumerate(random_inputs(np.random.default_rng(7), 600, 3.0)):
        state = state.copy()
        if n % 37 == 36:
            state[T_] = c.T_min
        if n % 41 == 40:
            state[T_] = c.T_max + 0.5
        if n % 29 == 28:
            inputs = list(inputs)
            kind = (n // 29) % 3
            if kind == 0:
                inputs[3] = np.r_[inputs[3][:5], math.nan]
            elif kind == 1:
                inputs[4] = math.inf
            else:
                inputs[0] = np.r_[inputs[0][:3], 0.0, 0.0, 0.0, 0.0]
            nonfinite += 1
        new_readable = readable.update(state, *inputs)
        np.testing.assert_array_equal(fast.update(state, *inputs), new_readable)
        in_place = state.copy()
        fast_in_place.update_in_place(in_place, *inputs)  # as the system calls it
        np.testing.assert_array_equal(in_place, new_readable)
        statuses.add(float(new_readable[STATUS_]))
        state = new_readable
    assert statuses == {0.0, 1.0} and nonfinite > 15
    if osqp == "flaky":  # the fallback of a failed solve, beyond the non-finite inputs
        assert state[FAIL_] > nonfinite + 50


def test_fast_path_and_readable_core_replay_the_loop(loop_trace):
    # The inputs and states of a 10 s closed loop (tests/control/conftest.py): both cores,
    # stepped in order from the recorded states, give the recorded updates bit for bit.
    from drake_vic.perf.bench import bench_scenario  # the scenario the fixture recorded

    config = bench_scenario().controller.tank
    names = ("pose_desired", "twist_desired", "pose_measured", "twist_measured", "autonomy")
    inputs = [loop_trace[f"TankQP/in/{name}"] for name in names]
    x0, x1 = loop_trace["TankQP/x0/0"], loop_trace["TankQP/x1/0"]
    readable, fast = TankQPCore(config, DT), TankQPFastCore(config, DT)
    state = np.empty(LAYOUT.size)
    assert len(x0) > 4000
    for k in range(len(x0)):
        args = [v[k] for v in inputs[:4]] + [inputs[4][k][0]]
        state[:] = x0[k]
        fast.update_in_place(state, *args)  # as the system calls it
        np.testing.assert_array_equal(state, x1[k])
        np.testing.assert_array_equal(readable.update(x0[k], *args), x1[k])


# --- the LeafSystem ---------------------------------------------------------------------


def test_system_builds_the_core_that_fast_paths_chooses():
    with fast_paths(TankQP=True):
        assert type(TankQP().core) is TankQPFastCore
    with fast_paths(TankQP=False):
        assert type(TankQP().core) is TankQPCore


def test_system_ports_and_no_feedthrough():
    dut = TankQP()
    sizes_in = {"pose_desired": 7, "twist_desired": 6, "pose_measured": 7,
                "twist_measured": 6, "autonomy": 1}
    sizes_out = {"stiffness": 6, "damping": 6, "tank_energy": 1, "tank_power": 1,
                 "stiffness_desired": 6, "qp_failures": 1, "qp_status": 1,
                 "pose_error": 6, "twist_error": 6, "sigma": 1, "tank_violations": 1,
                 "tank_floor_uses": 1}
    assert {dut.get_input_port(i).get_name(): dut.get_input_port(i).size()
            for i in range(dut.num_input_ports())} == sizes_in
    assert {dut.get_output_port(i).get_name(): dut.get_output_port(i).size()
            for i in range(dut.num_output_ports())} == sizes_out
    assert not any(dut.HasDirectFeedthrough(i, o) for i in range(5)
                   for o in range(dut.num_output_ports()))
    context = dut.CreateDefaultContext()
    assert dut.GetOutputPort("tank_energy").Eval(context)[0] == 1.0
    np.testing.assert_array_equal(dut.GetOutputPort("stiffness").Eval(context), K_MIN)
    assert context.get_discrete_state_vector().size() == LAYOUT.size


@pytest.mark.parametrize("fast", [False, True], ids=["readable", "fast"])
def test_system_matches_the_core_stepped_by_hand(fast):
    with fast_paths(TankQP=fast):
        dut = TankQP(time_step=DT)
    context = dut.CreateDefaultContext()
    simulator = Simulator(dut, context)
    core = (TankQPFastCore if fast else TankQPCore)(TankQPConfig(), DT)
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


# --- the booking is exact: no hidden clamp ---------------------------------------------


@pytest.mark.parametrize("broken", [False, True], ids=["enforced", "enforcement-removed"])
def test_booking_is_exact_and_a_shortfall_is_counted_not_clamped(make_core, broken):
    # A stiff robot closing a 1 cm TCP-x error at 0.2 m/s from 0.5 mJ above T_min, with
    # OSQP failing every cycle (the fallback keeps the previous K = 1000 N/m): the spring
    # term x K^delta dx = -2.0 W outweighs the damping credit dx D dx = +1.8 W, so only the
    # exact enforcement keeps T >= T_min. With it removed on purpose (the scaling of
    # K^delta returns k as it is), the tank must be booked below T_min as it is, by
    # eq:tank_dynamics, and counted -- not clamped.
    core = make_core(TankQPConfig(initial_energy=0.1005, T_max=0.2))
    core.osqp_solve = lambda *args: (0, None)  # not solved: the fallback
    if broken:  # (the cycle, the same for both cores, calls _scale_to_tank)
        core._scale_to_tank = lambda k, a, c_rows: k
    state = core.initial_state()
    state[K_] = [1000.0] * 3 + [50.0] * 3  # already stiff
    pose_desired, pose_measured = poses_with_tcp_error(np.array([0.01, 0, 0, 0, 0, 0]))
    twist_measured = np.zeros(6)
    twist_measured[:3] = rot_z(0.7) @ [0.2, 0.0, 0.0]  # closing the error along TCP x
    lowest = state[T_]
    for _ in range(4):
        prev = state
        state = core.update(prev, pose_desired, np.zeros(6), pose_measured, twist_measured,
                            1.0)
        lowest = min(lowest, state[T_])
        x, dx = state[LAYOUT.x], state[LAYOUT.dx]
        assert x[0] == pytest.approx(0.01, abs=1e-12) and dx[0] == pytest.approx(-0.2)
        D = 2.0 * 0.707 * np.sqrt(prev[K_])  # D_t from K_{t-1}, Lambda = 1
        np.testing.assert_allclose(state[D_], D, rtol=1e-15)
        sigma = 1.0 if prev[T_] < 0.2 else 0.0
        T_dot = sigma * np.sum(dx * D * dx) + np.sum(x * (state[K_] - K_MIN) * dx)
        # eq:tank_dynamics by hand: T_t = T_{t-1} + dt dT/dt, nothing else
        assert state[T_] == pytest.approx(prev[T_] + 0.002 * T_dot, rel=0, abs=1e-15)
    if broken:
        assert lowest < 0.1 - 1e-4  # booked below T_min (by 0.34 mJ) and shown
        assert state[LAYOUT.violations] >= 1
    else:
        assert lowest >= 0.1 and state[LAYOUT.violations] == 0
        assert state[K_][0] < 1000.0  # the tank held the stiffness back


def test_system_reports_the_violations_and_the_errors_it_used():
    dut = TankQP()
    context = dut.CreateDefaultContext()
    state = context.get_mutable_discrete_state_vector()
    value = state.CopyToVector()
    value[LAYOUT.violations] = 3.0
    value[LAYOUT.x] = [1, 2, 3, 4, 5, 6]
    value[LAYOUT.dx] = [-1, -2, -3, -4, -5, -6]
    value[LAYOUT.sigma] = 1.0
    state.SetFromVector(value)
    assert dut.GetOutputPort("tank_violations").Eval(context)[0] == 3.0
    np.testing.assert_array_equal(dut.GetOutputPort("pose_error").Eval(context), [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(dut.GetOutputPort("twist_error").Eval(context),
                                  [-1, -2, -3, -4, -5, -6])
    assert dut.GetOutputPort("sigma").Eval(context)[0] == 1.0


# --- the floor: a last-ulp shortfall raised to T_min, and counted -------------------------


@pytest.mark.parametrize("below, floored", [(5e-13, True), (9e-13, True), (2e-12, False),
                                            (1e-9, False)])
def test_a_shortfall_within_the_floor_is_raised_to_T_min_and_counted(make_core, below,
                                                                     floored):
    # A tank crafted just below T_min, with a pose error but no velocity error: the empty-
    # tank branch (T_{t-1} <= T_min) gives K = K_min and dT/dt = sigma dx.D dx + x.K^delta dx
    # = 0 exactly, so the booking T_{t-1} + dt 0 is T_{t-1}, below T_min by `below`. Within
    # TANK_FLOOR = 1e-12 J (9e-13 stays inside whatever the rounding of T_min - below) it
    # must be raised to T_min exactly and floor_uses rise by 1; beyond it, booked as it is
    # and counted as a violation.
    c = TankQPConfig()
    core = make_core(c)
    state = core.initial_state()
    state[T_] = c.T_min - below
    state[LAYOUT.floor_uses] = 3.0
    state[LAYOUT.violations] = 2.0
    pose_desired, pose_measured = poses_with_tcp_error(np.array([0.02, 0, 0.01, 0.1, 0, 0]))
    new = core.update(state, pose_desired, np.zeros(6), pose_measured, np.zeros(6), 1.0)
    assert new[TDOT_] == 0.0
    np.testing.assert_array_equal(new[K_], K_MIN)
    if floored:
        assert new[T_] == c.T_min  # exactly, not T_min minus a residue
        assert (new[LAYOUT.floor_uses], new[LAYOUT.violations]) == (4.0, 2.0)
    else:
        assert new[T_] == c.T_min - below
        assert (new[LAYOUT.floor_uses], new[LAYOUT.violations]) == (3.0, 3.0)
    # at T_min exactly nothing is short: the next cycle raises nothing and counts nothing
    again = core.update(new, pose_desired, np.zeros(6), pose_measured, np.zeros(6), 1.0)
    assert again[T_] == new[T_]
    assert again[LAYOUT.floor_uses] == new[LAYOUT.floor_uses]


@pytest.mark.parametrize("fast", [False, True], ids=["readable", "fast"])
def test_system_counts_each_floor_use_on_its_output(fast):
    # The system stepped 5 cycles from a tank 5e-13 J below T_min with no velocity error:
    # the first cycle is raised to T_min (one use), the next four book T_min itself (none).
    with fast_paths(TankQP=fast):
        dut = TankQP()
    context = dut.CreateDefaultContext()
    state = context.get_mutable_discrete_state_vector()
    value = state.CopyToVector()
    T_min = TankQPConfig().T_min
    value[LAYOUT.T] = T_min - 5e-13
    state.SetFromVector(value)
    pose_desired, pose_measured = poses_with_tcp_error(np.array([0.02, 0, 0, 0, 0.1, 0]))
    for name, v in (("pose_desired", pose_desired), ("twist_desired", np.zeros(6)),
                    ("pose_measured", pose_measured), ("twist_measured", np.zeros(6)),
                    ("autonomy", 1.0)):
        dut.GetInputPort(name).FixValue(context, np.atleast_1d(v))
    Simulator(dut, context).AdvanceTo(5 * DT)
    assert dut.GetOutputPort("tank_floor_uses").Eval(context)[0] == 1.0
    assert dut.GetOutputPort("tank_violations").Eval(context)[0] == 0.0
    assert dut.GetOutputPort("tank_energy").Eval(context)[0] == T_min


def test_a_ctrl_c_osqp_caught_is_raised_again():
    # OSQP catches SIGINT during a solve and returns its status OSQP_SIGINT instead (seen:
    # a run that went on after Ctrl-C): the solver raises KeyboardInterrupt for it, in
    # both call forms; the constant is OSQP's own
    import osqp

    from drake_vic.control.stiffness_qp import OSQP_SIGINT

    assert osqp.OSQP().constant("OSQP_SIGINT") == OSQP_SIGINT
    args = (np.zeros(6), np.ones(18), np.zeros(9), np.ones(9), np.ones(6))
    for compiled in (True, False):
        solver = StiffnessQPSolver(TankQPConfig(), compiled=compiled)
        status, _ = solver.solve(*args)
        assert status == 1  # a real solve first

        class Info:
            status_val = OSQP_SIGINT

        class Result:
            info, x = Info(), np.zeros(6)

        if solver.compiled:
            solver._ext = type("Ext", (), {"update_data_vec": lambda *a: None,
                                           "update_data_mat": lambda *a: None,
                                           "solve": lambda *a: None})()
            solver._ext_info = Info()
        else:
            solver._solver = type("Public", (), {"update": lambda self, **k: None,
                                                 "solve": lambda self, **k: Result()})()
        with pytest.raises(KeyboardInterrupt):
            solver.solve(*args)
