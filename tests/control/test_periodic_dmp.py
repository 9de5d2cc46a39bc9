"""Properties of the periodic DMP (paper Sec. II-B): learning a periodic demonstration,
the learning factor, the unit quaternion, period changes, the demonstration filter, the
guard rails, the configuration, the Drake system against its core, and the fast path
against the readable core.

Expected values are worked out independently: the demonstrations are closed-form
functions of time, the filter's lag and gain are those of omega_f^2 / (s + omega_f)^2,
the RLS step is checked against the paper's literal formula, one cycle and one step of
the filter and of the DMP are worked out by hand.
"""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError, load_config
from drake_vic.control import pose_math as pm
from drake_vic.control._periodic_dmp_fast import PeriodicDMPFastCore
from drake_vic.control.periodic_dmp_core import DMPConfig, PeriodicDMPCore
from drake_vic.control.periodic_dmp_equations import (
    dmp_integrate,
    forcing_target,
    goal_error,
    rls_update,
)
from drake_vic.control.periodic_dmp_filter import filter_step

DT = 0.002
PERIOD = 2.0  # s
RADIUS = 0.05  # m, circle of the position demonstration
THETA = math.radians(10.0)  # rad, amplitude of the rotation demonstration
P0 = np.array([0.45, -0.1, 0.25])
Q0 = np.array([0.0, 1.0, 0.0, 0.0])  # tool pointing down: q_w = 0 (design notes)
AXIS = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])


def demo_pose(t: float, period: float = PERIOD) -> np.ndarray:
    """A circle in the base x-y plane and a sinusoidal rotation about AXIS, starting at
    (P0, Q0) at t = 0."""
    w = 2.0 * math.pi / period
    th = THETA * math.sin(w * t)
    out = np.empty(7)
    out[:3] = P0 + RADIUS * np.array([math.sin(w * t), 1.0 - math.cos(w * t), 0.0])
    out[3:] = pm.quat_multiply(pm.quat_exp(0.5 * th * AXIS), Q0)
    return out


def demo_twist(t: float, period: float = PERIOD) -> np.ndarray:
    """Analytic base-frame twist (v, omega) of :func:`demo_pose`."""
    w = 2.0 * math.pi / period
    out = np.empty(6)
    out[:3] = RADIUS * w * np.array([math.cos(w * t), math.sin(w * t), 0.0])
    out[3:] = THETA * w * math.cos(w * t) * AXIS
    return out


def rotation_angle(qa: np.ndarray, qb: np.ndarray) -> float:
    """Angle [rad] of the rotation between two unit quaternions (sign-agnostic)."""
    return 2.0 * math.acos(min(1.0, abs(float(np.dot(qa, qb)))))


@pytest.fixture(scope="module")
def learned():
    """Six periods of the demonstration with zeta = 1 and the true period.

    The measured quaternion's sign is flipped at random (q and -q are the same
    orientation), as a pose estimator may report it with q_w ~ 0.
    """
    core = PeriodicDMPCore(initial_pose=demo_pose(0.0), initial_period=PERIOD)
    x = core.initial_state()
    rng = np.random.default_rng(3)
    n = round(6 * PERIOD / DT)
    pos_err, rot_err, vel_err, ang_err = (np.empty(n) for _ in range(4))
    for k in range(n):
        t = k * DT
        d = demo_pose(t)
        pd = core.pose_desired(x)
        vd = core.twist_desired(x)
        tw = demo_twist(t)
        pos_err[k] = np.linalg.norm(pd[:3] - d[:3])
        rot_err[k] = rotation_angle(pd[3:], d[3:])
        vel_err[k] = np.linalg.norm(vd[:3] - tw[:3])
        ang_err[k] = np.linalg.norm(vd[3:] - tw[3:])
        if rng.random() < 0.5:
            d[3:] = -d[3:]
        x = core.step(x, d, 1.0, PERIOD, out=x)
    return core, x, n * DT, {"pos": pos_err, "rot": rot_err, "vel": vel_err, "ang": ang_err}


def test_reproduces_periodic_demonstration(learned):
    # Error budget with the paper's parameters at T = 2 s (N = 25, h = 62.5, lambda =
    # 0.999): kernel smoothing attenuates the first harmonic by (I1(h)/I0(h))^2 = 0.984
    # (1.6 % -> 0.8 mm radial on a 5 cm circle), and the forgetting RLS, which learns
    # each kernel from the samples already seen in the current pass, lags by ~10 ms
    # (~1.6 mm tangential). Bound: 5 % of the amplitude.
    _, _, _, err = learned
    last = slice(-round(PERIOD / DT), None)
    first = slice(0, round(PERIOD / DT))
    assert err["pos"][last].max() < 2.5e-3  # m, measured 2.1 mm
    assert err["rot"][last].max() < math.radians(0.5)  # measured 0.42 deg
    # The twist: its fundamental is off by ~4 % (the same gain and lag), but the kernel
    # sum ripples at harmonics N - 1 and N + 1 of the task (0.14 mm in position), which
    # the derivative multiplies by ~25: 18 mm/s. Bound: 15 % of the amplitude.
    assert err["vel"][last].max() < 0.15 * RADIUS * 2 * math.pi / PERIOD  # measured 14 %
    assert err["ang"][last].max() < 0.15 * THETA * 2 * math.pi / PERIOD
    # It is learned: in the first period the DMP is far behind the demonstration.
    assert err["pos"][first].max() > 4 * err["pos"][last].max()


def test_lag_compensation_removes_filter_delay():
    # With almost no forgetting (lambda -> 1, so the RLS is a plain kernel-weighted mean
    # and adds no lag), the learned x(t) = A sin(W t) is late by the filter's delay
    # 2/omega_f - dt (= 29.8 ms at 10 Hz) when each sample is learned at phi (the core's
    # delay set to 0), and on time when learned at phi - Omega tau (the core).
    period, amp = 2.0, 0.05
    w = 2 * math.pi / period
    filter_delay = 2.0 / (2 * math.pi * DMPConfig().filter_cutoff_hz) - DT
    delays = {}
    for compensate in (False, True):
        cfg = DMPConfig(forgetting_factor=0.99999)
        core = PeriodicDMPCore(initial_pose=np.r_[P0, 1.0, 0, 0, 0], config=cfg,
                               initial_period=period)  # fmt: skip
        assert core.filter_delay == pytest.approx(filter_delay, rel=1e-12)
        if not compensate:
            core.filter_delay = 0.0
        x = core.initial_state()
        n = round(8 * period / DT)
        ts, ys = np.arange(n) * DT, np.empty(n)
        for k in range(n):
            ys[k] = x[core.layout.y][0] - P0[0]
            meas = np.r_[P0 + [amp * math.sin(w * ts[k]), 0, 0], 1.0, 0, 0, 0]
            x = core.step(x, meas, 1.0, period, out=x)
        m = ts > 6 * period
        basis = np.stack([np.sin(w * ts[m]), np.cos(w * ts[m])], 1)
        a, b = np.linalg.lstsq(basis, ys[m], rcond=None)[0]
        delays[compensate] = math.atan2(-b, a) / w  # y ~ G sin(w (t - delay))
    assert abs(delays[False] - filter_delay) < 2e-3  # measured 31.3 ms vs 29.8 ms
    # The compensation shifts the learned motion by exactly the filter delay ...
    assert abs((delays[False] - delays[True]) - filter_delay) < 0.5e-3
    # ... which leaves it on time to within one control period (measured 1.25 ms late).
    assert abs(delays[True]) < DT


def test_zero_learning_factor_freezes_weights_and_stays_at_goal(learned):
    core = PeriodicDMPCore(initial_pose=demo_pose(0.0), initial_period=PERIOD)
    x = core.initial_state()
    goal = demo_pose(0.0)
    for k in range(round(PERIOD / DT)):
        x = core.step(x, demo_pose(k * DT), 0.0, PERIOD, out=x)
        # Nothing learned: the DMP sits exactly at rest at g (the robot does not move).
        assert np.array_equal(core.pose_desired(x), goal)
        assert np.array_equal(core.twist_desired(x), np.zeros(6))
    assert np.array_equal(core.weights(x), np.zeros((6, core.num_kernels)))
    # With learned (non-zero) weights, zeta = 0 leaves them bit-for-bit unchanged.
    core2, x2, t0, _ = learned
    x2 = x2.copy()
    w_before = core2.weights(x2)
    assert np.abs(w_before).max() > 1.0
    for k in range(500):
        x2 = core2.step(x2, demo_pose(t0 + k * DT) + 0.01, 0.0, PERIOD, out=x2)
    assert np.array_equal(core2.weights(x2), w_before)


def test_quaternion_stays_unit_over_long_run(learned):
    core, x, t0, _ = learned
    x = x.copy()
    worst = 0.0
    # 40 s (20 periods) playing the learned motion, learning a large-amplitude rotation
    # for the second half (new target: 90 deg about AXIS) at a period the AFO might send.
    for k in range(20000):
        t = t0 + k * DT
        meas = demo_pose(t)
        if k >= 10000:
            meas[3:] = pm.quat_multiply(pm.quat_exp(0.25 * math.pi * math.sin(t) * AXIS), Q0)
        x = core.step(x, meas, 1.0 if k >= 10000 else 0.0, 2 * math.pi, out=x)
        worst = max(worst, abs(np.linalg.norm(x[core.layout.q]) - 1.0))
    assert worst < 1e-12
    assert np.all(np.isfinite(x))


def test_period_change_is_smooth_and_changes_speed_only(learned):
    core, x, _, _ = learned
    x = x.copy()
    steps = {}
    path_err = []
    dphi = []
    # Switch at phi ~ 0.3 (2 pi) rad, away from 0 where a phase rescaled as Omega t would
    # coincide with the integrated one.
    for name, period in (("before", PERIOD), ("after", 0.5 * PERIOD)):
        dp, dr = [], []
        for _ in range(round(2.3 * PERIOD / DT)):
            prev = core.pose_desired(x)
            phi_prev = core.phase(x)
            x = core.step(x, np.full(7, np.nan), 0.0, period, out=x)  # no learning
            cur = core.pose_desired(x)
            dp.append(np.linalg.norm(cur[:3] - prev[:3]))
            dr.append(rotation_angle(cur[3:], prev[3:]))
            dphi.append((core.phase(x) - phi_prev) % (2 * math.pi) / (2 * math.pi / period * DT))
            if name == "after" and len(dp) > 200:  # after the DMP's transient
                # The same path as a function of phase: the circle at phi.
                phi = core.phase(x)
                circle = P0 + RADIUS * np.array([math.sin(phi), 1 - math.cos(phi), 0])
                path_err.append(np.linalg.norm(cur[:3] - circle))
        steps[name] = (np.array(dp), np.array(dr))
    # Per cycle, the pose moves at most (max speed of the reproduced motion at the new
    # period) * dt: the demonstration's speed plus the 15 % twist error bound of
    # test_reproduces_periodic_demonstration, with 5 % slack. A jump (a phase reset, or
    # phi = 2 pi t / T_d recomputed) would move it by centimetres.
    for name, period in (("before", PERIOD), ("after", 0.5 * PERIOD)):
        w = 2 * math.pi / period
        dp, dr = steps[name]
        assert dp.max() < 1.2 * RADIUS * w * DT
        assert dr.max() < 1.2 * THETA * w * DT
    # The switch step itself: dy = Omega z dt with z continuous, so it is the step before
    # times the ratio of the Omegas (2), to first order in dt.
    assert steps["after"][0][0] == pytest.approx(2.0 * steps["before"][0][-1], rel=0.05)
    # Speed doubled, path kept: in phase, d/dphi = (d/dt) / Omega turns eq:singledmp into
    # an Omega-free system, so y(phi) is the learned circle whatever the period (measured
    # 2.0 mm from the circle, the reproduction bound).
    ratio = steps["after"][0].max() / steps["before"][0].max()
    assert ratio == pytest.approx(2.0, rel=0.05)
    assert max(path_err) < 2.5e-3
    # The phase integrates Omega: every step advances it by exactly Omega dt.
    np.testing.assert_allclose(dphi, 1.0, rtol=1e-9)


def test_filter_matches_delayed_analytic_derivatives():
    # x(t) = A sin(W t) on the position and theta(t) = TH sin(W t) about AXIS on the
    # orientation. The filter omega_f^2 / (s + omega_f)^2 has gain G = 1 / (1 + (W /
    # omega_f)^2) and phase 2 atan(W / omega_f); after the transient (> 10 / omega_f)
    # every estimate must be the analytic derivative of G x(t - tau), tau = 2 atan(W /
    # omega_f) / W, within A W^k (W dt + 0.005): one sample of timing (Euler) plus
    # the cubic phase term.
    amp, th, period = 0.03, 0.3, 1.0
    w = 2 * math.pi / period
    omega_f = 2 * math.pi * 10.0
    gain = 1.0 / (1.0 + (w / omega_f) ** 2)
    tau = 2 * math.atan(w / omega_f) / w
    p, q, twist = P0.copy(), Q0.copy(), np.zeros(6)
    q_prev = Q0.copy()
    rng = np.random.default_rng(7)
    worst = np.zeros(6)
    for k in range(round(3 * period / DT)):
        t = k * DT
        meas_p = P0 + [amp * math.sin(w * t), 0, 0]
        meas_q = pm.quat_multiply(pm.quat_exp(0.5 * th * math.sin(w * t) * AXIS), Q0)
        if rng.random() < 0.5:
            meas_q = -meas_q
        meas_q = pm.quat_same_hemisphere(meas_q, q_prev)
        q_prev = meas_q
        acc = filter_step(p, q, twist, meas_p, meas_q, omega_f, DT)
        if t < 1.0:
            continue
        s = t - tau
        angle = 2 * math.asin(
            min(1.0, np.linalg.norm(pm.quat_multiply(q, pm.quat_conjugate(Q0))[1:]))
        )
        errs = [
            abs(p[0] - P0[0] - gain * amp * math.sin(w * s)) / amp,
            abs(twist[0] - gain * amp * w * math.cos(w * s)) / (amp * w),
            abs(acc[0] + gain * amp * w * w * math.sin(w * s)) / (amp * w * w),
            abs(angle - gain * th * abs(math.sin(w * s))) / th,
            np.linalg.norm(twist[3:] - gain * th * w * math.cos(w * s) * AXIS) / (th * w),
            np.linalg.norm(acc[3:] + gain * th * w * w * math.sin(w * s) * AXIS) / (th * w * w),
        ]
        worst = np.maximum(worst, errs)
    assert np.all(worst < w * DT + 0.005), worst
    # The untouched channels stay at zero.
    assert np.abs(twist[1:3]).max() < 1e-12


def test_measured_quaternion_sign_is_kept_continuous():
    # q and -q are the same orientation; the stored measured quaternion must follow the
    # continuous demonstration (whose sign at t = 0 is that of the first sample).
    core = PeriodicDMPCore(initial_pose=demo_pose(0.0), initial_period=PERIOD)
    x = core.initial_state()
    rng = np.random.default_rng(11)
    for k in range(500):
        d = demo_pose(k * DT)
        sign = rng.choice([-1.0, 1.0])
        meas = np.r_[d[:3], sign * d[3:]]
        x = core.step(x, meas, 1.0, PERIOD, out=x)
        np.testing.assert_allclose(x[core.layout.previous_quaternion], d[3:], atol=1e-12)


def test_core_demonstration_twist_is_the_filter():
    # The core's filter state, stepped through PeriodicDMPCore, equals filter_step
    # stepped by hand (the core feeds it the sign-continuous measured quaternion).
    core = PeriodicDMPCore(initial_pose=demo_pose(0.0), initial_period=PERIOD)
    x = core.initial_state()
    p, q, twist = P0.copy(), Q0.copy(), np.zeros(6)
    for k in range(300):
        meas = demo_pose(k * DT)
        x = core.step(x, meas, 1.0, PERIOD, out=x)
        filter_step(p, q, twist, meas[:3], meas[3:], core.omega_filter, DT)
    np.testing.assert_allclose(core.demonstration_twist(x), twist, atol=1e-12)
    np.testing.assert_allclose(x[core.layout.filter_position], p, atol=1e-12)


def test_forcing_target_makes_the_demonstration_a_dmp_solution():
    # Check of the f_d derivations (position and quaternion): driving the DMP with
    # f(t) = f_d(t) of an analytic demonstration, from the demonstration's initial state,
    # must reproduce the demonstration (up to the integrator's O(h) error). The rotation
    # has a time-varying axis and 60 deg amplitude, so the Log map's nonlinearity and
    # the base-frame omega matter.
    omega = 2 * math.pi / 2.0
    g = np.r_[P0, pm.quat_normalize(np.array([0.3, 0.8, -0.2, 0.4]))]

    def pose(t):
        r = math.radians(60) * np.array([math.sin(omega * t), 0.5 * math.sin(2 * omega * t),
                                         0.3 * (1 - math.cos(omega * t))])  # fmt: skip
        p = g[:3] + [0.05 * math.sin(omega * t), 0.02 * (1 - math.cos(2 * omega * t)), 0.0]
        return p, pm.quat_multiply(pm.quat_exp(0.5 * r), g[3:])

    def derivs(t, d=1e-4):
        # base-frame angular velocity and acceleration by central differences of the
        # analytic quaternion, 2 Log(q(t+d) conj(q(t-d))) / 2d
        def wv(s):
            return (
                pm.quat_log(pm.quat_multiply(pose(s + d)[1], pm.quat_conjugate(pose(s - d)[1]))) / d
            )

        p_m, p_0, p_p = pose(t - d)[0], pose(t)[0], pose(t + d)[0]
        return (
            (p_p - p_m) / (2 * d),
            (p_p - 2 * p_0 + p_m) / d**2,
            wv(t),
            (wv(t + d) - wv(t - d)) / (2 * d),
        )

    dt = 1e-4
    h = omega * dt
    y, q = pose(0.0)
    y, q = y.copy(), q.copy()
    v0, _, w0, _ = derivs(0.0)
    scaled = np.r_[v0, w0] / omega
    worst_p = worst_r = 0.0
    for k in range(round(2.0 / dt)):
        t = k * dt
        v, a, wv, wd = derivs(t)
        p_t, q_t = pose(t)
        f = forcing_target(goal_error(g[:3], g[3:], p_t, q_t), np.r_[v, wv], np.r_[a, wd],
                           omega, 48.0, 12.0)  # fmt: skip
        dmp_integrate(y, q, scaled, f, g[:3], g[3:], h, 48.0, 48.0 * 12.0)
        p_t, q_t = pose(t + dt)
        worst_p = max(worst_p, np.linalg.norm(y - p_t))
        worst_r = max(worst_r, rotation_angle(q, q_t))
    assert worst_p < 1e-5  # m, vs a 5 cm motion (measured 1.2e-6)
    assert worst_r < math.radians(0.01)  # vs a 60 deg motion (measured 0.0016 deg)


def test_rls_update_matches_paper_formula():
    # eq:dmpupdate literally, one kernel and one degree of freedom at a time.
    rng = np.random.default_rng(0)
    w = rng.normal(size=(6, 25))
    P = rng.uniform(0.01, 3.0, size=(6, 25))
    psi = np.exp(62.5 * (np.cos(rng.uniform(0, 2 * np.pi, 25)) - 1.0))
    f_d = rng.normal(size=6)
    lam, zeta = 0.999, 0.7
    w_ref, P_ref = w.copy(), P.copy()
    for d in range(6):
        for i in range(25):
            P_new = (P[d, i] - P[d, i] ** 2 / (lam / psi[i] + P[d, i])) / lam
            w_ref[d, i] = w[d, i] + zeta * psi[i] * P_new * (f_d[d] - w[d, i])
            P_ref[d, i] = P_new
    rls_update(w, P, psi, f_d, zeta, lam)
    np.testing.assert_allclose(P, P_ref, rtol=1e-12)
    np.testing.assert_allclose(w, w_ref, rtol=1e-12, atol=1e-14)


def test_guard_rails_hold_state_and_keep_outputs_finite(learned):
    core, x_learned, t0, _ = learned
    s = core.layout
    x = x_learned.copy()
    learn = ["weights", "covariance", "filter_position", "filter_quaternion", "filter_velocity",
             "filter_angular_velocity", "previous_quaternion"]  # fmt: skip
    for bad_pose in (np.full(7, np.nan), np.r_[P0, np.inf, 0, 0, 0], np.r_[P0, 0, 0, 0, 0]):
        y = core.step(x, bad_pose, 1.0, PERIOD)
        for part in learn:
            assert np.array_equal(y[s[part]], x[s[part]]), part
        assert np.all(np.isfinite(y))
        assert not np.array_equal(y[s["y"]], x[s["y"]])  # the DMP keeps playing
    # NaN learning factor: filter may run, weights and covariances hold.
    y = core.step(x, demo_pose(t0), np.nan, PERIOD)
    assert np.array_equal(y[s["weights"]], x[s["weights"]])
    assert np.array_equal(y[s["covariance"]], x[s["covariance"]])
    # Bad periods keep the last valid Omega; a valid one outside the range is clipped.
    for bad_period in (np.nan, np.inf, 0.0, -3.0):
        y = core.step(x, demo_pose(t0), 1.0, bad_period)
        assert y[s.omega] == x[s.omega]
    assert core.step(x, demo_pose(t0), 1.0, 1e-3)[s.omega] == pytest.approx(
        2 * math.pi / core.config.min_period
    )
    # A long run of garbage inputs never produces a NaN output.
    rng = np.random.default_rng(5)
    for k in range(2000):
        pose = demo_pose(t0 + k * DT) + rng.normal(scale=1e3, size=7) * (k % 3 == 0)
        if k % 7 == 0:
            pose[rng.integers(7)] = np.nan
        x = core.step(x, pose, [np.nan, 1.0, 5.0, -1.0][k % 4], [np.nan, 2.0, -1, 1e9][k % 4])
        assert np.all(np.isfinite(core.pose_desired(x)))
        assert np.all(np.isfinite(core.twist_desired(x)))


BAD_FIELDS = [
    ("alpha", -48.0),
    ("beta", 0.0),
    ("alpha_z", float("nan")),
    ("beta_z", -1.0),
    ("num_kernels", 0),
    ("kernel_width_factor", -2.5),
    ("forgetting_factor", 0.0),
    ("forgetting_factor", 1.001),
    ("initial_covariance", 0.0),
    ("filter_cutoff_hz", -1.0),
    ("min_period", 0.0),
    ("max_period", 0.1),  # below min_period
    ("integration_substeps", 0),
]


@pytest.mark.parametrize("field,value", BAD_FIELDS)
def test_config_validation_names_the_field(field, value):
    cfg = DMPConfig(**{field: value})
    with pytest.raises(ConfigError, match=field):
        cfg.validate()
    with pytest.raises(ValueError, match=field):
        PeriodicDMPCore(initial_pose=demo_pose(0.0), config=cfg)


def test_defaults_are_the_paper_values_and_load_from_yaml():
    cfg = DMPConfig()
    cfg.validate()
    assert (cfg.alpha, cfg.beta, cfg.num_kernels, cfg.forgetting_factor) == (48, 12, 25, 0.999)
    assert (cfg.alpha_z, cfg.beta_z, cfg.initial_covariance) == (48, 12, 1.0)
    core = PeriodicDMPCore(initial_pose=demo_pose(0.0))
    np.testing.assert_allclose(core.widths, 62.5)  # h_i = 2.5 N
    np.testing.assert_allclose(np.diff(core.centers), 2 * math.pi / 25)
    loaded = load_config(DMPConfig, data="num_kernels: 30\nforgetting_factor: 0.9995\n")
    assert (loaded.num_kernels, loaded.forgetting_factor, loaded.alpha) == (30, 0.9995, 48.0)
    with pytest.raises(ConfigError, match="forgetting_factor"):
        load_config(DMPConfig, data="forgetting_factor: 1.5\n")


def test_constructor_checks_pose_and_stability():
    with pytest.raises(ValueError, match="initial_pose"):
        PeriodicDMPCore(initial_pose=np.r_[P0, 1.0, 0.1, 0, 0])
    with pytest.raises(ValueError, match="initial_pose"):
        PeriodicDMPCore(initial_pose=np.r_[P0, 1.0, 0, 0])
    # Semi-implicit Euler of the critically damped DMP (alpha = 48, beta = 12) diverges
    # for Omega dt > 0.035, i.e. periods below 2 pi 0.002 / 0.035 = 0.36 s at 2 ms.
    with pytest.raises(ConfigError, match="min_period"):
        PeriodicDMPCore(initial_pose=demo_pose(0.0), config=DMPConfig(min_period=0.3))
    PeriodicDMPCore(initial_pose=demo_pose(0.0), config=DMPConfig(min_period=0.4))
    PeriodicDMPCore(initial_pose=demo_pose(0.0),
                    config=DMPConfig(min_period=0.3, integration_substeps=2))  # fmt: skip
    with pytest.raises(ConfigError, match="filter_cutoff_hz"):
        PeriodicDMPCore(initial_pose=demo_pose(0.0), config=DMPConfig(filter_cutoff_hz=100.0))


def test_leaf_system_matches_core():
    from pydrake.systems.analysis import Simulator

    import drake_vic

    dut = drake_vic.PeriodicDMP(initial_pose=demo_pose(0.0), time_step=DT, initial_period=3.0)
    inputs = {"pose_measured": 7, "learning_factor": 1, "period": 1, "demonstration_phase": 1,
              "task": 1, "recall": 2 + 300 + 7}
    outputs = {"pose_desired": 7, "twist_desired": 6, "phase": 1, "forcing_weights": 150,
               "demonstration_twist": 6, "learned_periods": 1, "learned_task": 300 + 8}  # fmt: skip
    assert dut.num_input_ports() == len(inputs)
    for name, size in inputs.items():
        assert dut.GetInputPort(name).size() == size
    assert dut.num_output_ports() == len(outputs)
    for name, size in outputs.items():
        assert dut.GetOutputPort(name).size() == size
    assert not dut.HasAnyDirectFeedthrough()  # outputs from state: no algebraic loop

    context = dut.CreateDefaultContext()
    meas = demo_pose(0.3)
    dut.GetInputPort("pose_measured").FixValue(context, meas)
    dut.GetInputPort("learning_factor").FixValue(context, [0.8])
    dut.GetInputPort("period").FixValue(context, [PERIOD])
    simulator = Simulator(dut, context)
    simulator.Initialize()
    core = dut.core
    x = core.initial_state()
    np.testing.assert_array_equal(dut.GetOutputPort("pose_desired").Eval(context), demo_pose(0))
    n = 250
    simulator.AdvanceTo(n * DT)  # periodic updates at t = 0, dt, ..., (n - 1) dt
    for _ in range(n):
        x = core.step(x, meas, 0.8, PERIOD)
    state = context.get_discrete_state(0).get_value()
    np.testing.assert_array_equal(state, x)
    np.testing.assert_array_equal(dut.GetOutputPort("pose_desired").Eval(context),
                                  core.pose_desired(x))  # fmt: skip
    np.testing.assert_array_equal(dut.GetOutputPort("twist_desired").Eval(context),
                                  core.twist_desired(x))  # fmt: skip
    np.testing.assert_array_equal(dut.GetOutputPort("phase").Eval(context), [core.phase(x)])
    np.testing.assert_array_equal(dut.GetOutputPort("forcing_weights").Eval(context),
                                  core.weights(x).ravel())  # fmt: skip
    assert np.abs(core.weights(x)).max() > 0.0  # it learned something
    # learned_periods: Omega x the time spent learning over 2 pi, n steps at T_d = PERIOD
    learned = dut.GetOutputPort("learned_periods").Eval(context)[0]
    assert learned == pytest.approx(n * DT / PERIOD, rel=1e-9)
    # Saving and resuming: a fresh context given this state continues identically.
    context2 = dut.CreateDefaultContext()
    context2.SetDiscreteState(0, state.copy())
    dut.GetInputPort("pose_measured").FixValue(context2, meas)
    dut.GetInputPort("learning_factor").FixValue(context2, [0.8])
    dut.GetInputPort("period").FixValue(context2, [PERIOD])
    context2.SetTime(n * DT)
    sim2 = Simulator(dut, context2)
    simulator.AdvanceTo(2 * n * DT)
    sim2.AdvanceTo(2 * n * DT)
    np.testing.assert_array_equal(context2.get_discrete_state(0).get_value(),
                                  context.get_discrete_state(0).get_value())  # fmt: skip


def test_filter_step_by_hand():
    # From rest at (p, q), a measurement offset by d and rotated by theta about u: the
    # error is (d, theta u) (2 Log of Exp(theta u / 2) q conj(q)), a = omega_f^2 (d, theta
    # u), then v = dt a, p += dt v, q <- Exp(dt omega / 2) q.
    omega_f, dt = 62.8, 0.002
    d, theta, u = np.array([0.01, -0.02, 0.005]), 0.1, AXIS
    p, q, twist = P0.copy(), Q0.copy(), np.zeros(6)
    error = np.empty(6)
    meas_q = pm.quat_multiply(pm.quat_exp(0.5 * theta * u), Q0)
    accel = filter_step(p, q, twist, P0 + d, meas_q, omega_f, dt, error)
    want_accel = omega_f**2 * np.r_[d, theta * u]
    np.testing.assert_allclose(error, np.r_[d, theta * u], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(accel, want_accel, rtol=1e-12)
    np.testing.assert_allclose(twist, dt * want_accel, rtol=1e-12)
    np.testing.assert_allclose(p, P0 + dt * dt * want_accel[:3], rtol=1e-15)
    turned = pm.quat_multiply(pm.quat_exp(0.5 * dt * dt * omega_f**2 * theta * u), Q0)
    np.testing.assert_allclose(q, turned, atol=1e-15)


def test_dmp_integrate_by_hand():
    # At rest at the goal, the spring and damper are zero: one step is z = h f, y = g +
    # h^2 f_p, q = Exp(h^2 f_q / 2) g. Then from (y, q) = (g + e_p, Exp(r / 2) g) at z = 0
    # with f = 0: z = h alpha beta (-e_p, -r) (e_g = (g - y, 2 Log(g conj(q))) = -(e_p, r)).
    g_p, g_q, h = P0, pm.quat_normalize(np.array([0.3, 0.8, -0.2, 0.4])), 0.004
    f = np.array([1.0, -2.0, 0.5, 0.3, -0.1, 0.2])
    y, q, z = g_p.copy(), g_q.copy(), np.zeros(6)
    error = np.empty(6)
    dmp_integrate(y, q, z, f, g_p, g_q, h, 48.0, 576.0, error)
    np.testing.assert_array_equal(error, np.zeros(6))
    np.testing.assert_allclose(z, h * f, rtol=1e-15)
    np.testing.assert_allclose(y, g_p + h * h * f[:3], rtol=1e-15)
    np.testing.assert_allclose(q, pm.quat_multiply(pm.quat_exp(0.5 * h * h * f[3:]), g_q),
                               atol=1e-15)  # fmt: skip
    e_p, r = np.array([0.01, 0.0, -0.02]), 0.2 * AXIS
    y, q, z = g_p + e_p, pm.quat_multiply(pm.quat_exp(0.5 * r), g_q), np.zeros(6)
    alpha = np.array([48.0, 48.0, 48.0, 30.0, 30.0, 30.0])
    dmp_integrate(y, q, z, np.zeros(6), g_p, g_q, h, alpha, alpha * 12.0, error)
    np.testing.assert_allclose(error, -np.r_[e_p, r], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(z, -h * alpha * 12.0 * np.r_[e_p, r], rtol=1e-12)


def test_first_cycle_by_hand():
    # The readable step of one cycle from rest at g, against its value worked out from the
    # paper: the first valid sample (g + d, Exp(theta u / 2) g) starts the filter at rest at
    # the sample (a = 0, v = 0), so f_d = -alpha (beta (g - y_d) - 0) = alpha beta (d,
    # theta u) (eq:singledmp's f_d; rotation 2 Log(g conj(q_d)) = -theta u). RLS from w = 0,
    # P = 1 (eq:dmpupdate): P = 1 / (lambda + Psi), w = zeta Psi P f_d, at the lag-
    # compensated phase phi - Omega tau = -Omega tau. Then the DMP from rest at g: z = h
    # f(phi = 0), y = g + h z, q = Exp(h eta / 2) g, phi = h, h = Omega dt.
    cfg = DMPConfig()
    core = PeriodicDMPCore(initial_pose=demo_pose(0.0), config=cfg, initial_period=PERIOD)
    L = core.layout
    n, lam, zeta = cfg.num_kernels, cfg.forgetting_factor, 0.6
    omega = 2 * math.pi / 3.0  # the period input, 3 s
    d, theta = np.array([0.004, -0.002, 0.001]), 0.02
    meas = np.r_[P0 + d, pm.quat_multiply(pm.quat_exp(0.5 * theta * AXIS), Q0)]
    x = core.step(core.initial_state(), meas, zeta, 3.0)

    c = 2 * math.pi * np.arange(n) / n
    tau = 2.0 / (2 * math.pi * cfg.filter_cutoff_hz) - DT
    psi_learn = np.exp(2.5 * n * (np.cos(-omega * tau - c) - 1.0))
    f_d = cfg.alpha * cfg.beta * np.r_[d, theta * AXIS]
    P = 1.0 / (lam + psi_learn)
    w = zeta * np.outer(f_d, psi_learn * P)
    psi_0 = np.exp(2.5 * n * (np.cos(0.0 - c) - 1.0))
    f = w @ psi_0 / psi_0.sum()
    h = omega * DT
    z = h * f
    np.testing.assert_allclose(core.covariance(x), np.tile(P, (6, 1)), rtol=1e-12)
    np.testing.assert_allclose(core.weights(x), w, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(x[L.span("z", "eta")], z, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(x[L.y], P0 + h * z[:3], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(x[L.q], pm.quat_multiply(pm.quat_exp(0.5 * h * z[3:]), Q0),
                               atol=1e-15)  # fmt: skip
    assert x[L.phase] == pytest.approx(h, rel=1e-15) and x[L.omega] == omega
    np.testing.assert_allclose(x[L.filter_position], P0 + d, rtol=1e-15)
    np.testing.assert_allclose(x[L.filter_quaternion], meas[3:], atol=1e-15)
    np.testing.assert_allclose(core.demonstration_twist(x), 0.0, atol=1e-12)
    np.testing.assert_array_equal(x[L.previous_quaternion], meas[3:])
    assert x[L.filter_initialized] == 1.0


def test_state_layout_is_the_documented_order():
    # the state vector's order and sizes are a contract (saved states, the loop trace)
    core = PeriodicDMPCore(initial_pose=demo_pose(0.0), config=DMPConfig(num_kernels=7))
    L = core.layout
    assert L.names == ("phase", "omega", "y", "q", "z", "eta", "weights", "covariance",
                       "filter_position", "filter_quaternion", "filter_velocity",
                       "filter_angular_velocity", "previous_quaternion",
                       "filter_initialized", "goal_position", "goal_quaternion",
                       "learned_phase", "learning_goal_product",
                       "integration_goal_product")  # fmt: skip
    sizes = [1, 1, 3, 4, 3, 3, 42, 42, 3, 4, 3, 3, 4, 1, 3, 4, 1, 4, 4]
    assert [math.prod(L.shape(name)) for name in L.names] == sizes
    assert L.size == sum(sizes) == core.initial_state().size
    assert L.shape("weights") == (6, 7)


# -- the fast path against the readable core -------------------------------------------


def assert_same_state(got, want, k=None):
    """The fast path's state equals the readable core's to rounding (1e-12)."""
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12, err_msg=f"cycle {k}")


def _random_inputs(rng, k):
    """Cycle ``k`` of a noisy demonstration with sign flips and every guard rail: zeta in
    (0, 1), 0, 1, out of range and NaN; invalid periods; non-finite and zero poses."""
    d = demo_pose(k * DT) + rng.normal(0.0, 1e-3, 7)
    if rng.random() < 0.5:
        d[3:] = -d[3:]
    zeta = [1.0, 0.0, 0.37, rng.random(), 1.5, -0.2][k % 6] if k % 97 else math.nan
    period = PERIOD + 0.1 * rng.normal() if k % 53 else [math.nan, -1.0, 0.1, 1e3][k % 4]
    if k % 61 == 5:
        d[k % 7] = math.nan
    if k % 89 == 7:
        d[3:] = 0.0
    return d, zeta, period


@pytest.mark.parametrize("substeps", [1, 3])
def test_fast_path_equals_readable_core(substeps):
    config = DMPConfig(integration_substeps=substeps)
    kwargs = dict(initial_pose=demo_pose(0.0), initial_period=PERIOD, config=config)
    readable, fast = PeriodicDMPCore(**kwargs), PeriodicDMPFastCore(**kwargs)
    assert fast.layout.names == readable.layout.names
    rng = np.random.default_rng(11)
    x = readable.initial_state()
    assert np.array_equal(fast.initial_state(), x)
    for k in range(1500):
        d, zeta, period = _random_inputs(rng, k)
        want = readable.step(x, d, zeta, period)
        got = fast.step(x, d, zeta, period)
        assert_same_state(got, want, k)
        same = x.copy()
        assert fast.step(same, d, zeta, period, out=same) is same  # in place, as in the loop
        assert np.array_equal(same, got), k
        x = got if k % 2 else want  # both cores' states go on


def test_fast_path_equals_readable_core_in_the_loop(loop_trace):
    # The inputs and states of a closed loop: the fast path reproduces the recorded update
    # bitwise (it is what ran), the readable core to rounding.
    from drake_vic.experiment.diagram import initial_tcp_pose
    from drake_vic.perf.bench import bench_scenario

    scenario = bench_scenario()
    kwargs = dict(initial_pose=initial_tcp_pose(scenario.station),
                  config=scenario.controller.dmp, time_step=scenario.station.time_step)  # fmt: skip
    readable, fast = PeriodicDMPCore(**kwargs), PeriodicDMPFastCore(**kwargs)
    x0, x1 = loop_trace["PeriodicDMP/x0/0"], loop_trace["PeriodicDMP/x1/0"]
    pose = loop_trace["PeriodicDMP/in/pose_measured"]
    zeta = loop_trace["PeriodicDMP/in/learning_factor"][:, 0]
    period = loop_trace["PeriodicDMP/in/period"][:, 0]
    psi = loop_trace["PeriodicDMP/in/demonstration_phase"][:, 0]  # NaN until T_f is found
    assert np.array_equal(x0[0], readable.initial_state())  # the loop's DMP, its goal
    assert zeta.max() > 0.0  # the loop learned
    for k in range(len(x0)):
        args = (x0[k], pose[k], zeta[k], period[k])
        assert np.array_equal(fast.step(*args, demonstration_phase=psi[k]), x1[k]), k
        assert_same_state(readable.step(*args, demonstration_phase=psi[k]), x1[k], k)


def test_leaf_system_chooses_its_core():
    from drake_vic.control.fast_paths import fast_paths
    from drake_vic.control.periodic_dmp import PeriodicDMP

    assert type(PeriodicDMP(initial_pose=demo_pose(0.0)).core) is PeriodicDMPFastCore
    with fast_paths(PeriodicDMP=False):
        dut = PeriodicDMP(initial_pose=demo_pose(0.0))
    assert type(dut.core) is PeriodicDMPCore
    with pytest.raises(AttributeError):
        dut.core = None  # read-only


@pytest.mark.parametrize("core_class", [PeriodicDMPFastCore, PeriodicDMPCore],
                         ids=["fast", "readable"])
def test_forgetting_relearns_a_demonstration_changed_mid_way(core_class):
    # Six periods of the 5 cm circle, then six of the same motion at half the size (the
    # person changes the task mid-way, at a period boundary: the position is continuous).
    # With lambda = 0.999 the RLS memory dt / (1 - lambda) = 2 s is one period, so the DMP
    # forgets the first circle and reproduces the second as well as a fresh one (< 2.5 mm,
    # test_reproduces_periodic_demonstration); without forgetting (lambda = 1) it would
    # average the two, ~1.2 cm off the second.
    def half_size(t):
        d = demo_pose(t)
        d[:3] = P0 + 0.5 * (d[:3] - P0)
        return d

    core = core_class(initial_pose=demo_pose(0.0), initial_period=PERIOD)
    x = core.initial_state()
    n = round(6 * PERIOD / DT)
    for k in range(n):
        x = core.step(x, demo_pose(k * DT), 1.0, PERIOD, out=x)
    errors = []
    for k in range(n, 2 * n):
        t = k * DT
        errors.append(np.linalg.norm(core.pose_desired(x)[:3] - half_size(t)[:3]))
        x = core.step(x, half_size(t), 1.0, PERIOD, out=x)
    last = np.array(errors[-round(PERIOD / DT):])
    assert last.max() < 2.5e-3  # m: the second demonstration, not a blend with the first
    assert max(errors[:round(0.25 * PERIOD / DT)]) > 4e-3  # at the change it was the first
