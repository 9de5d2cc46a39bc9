"""The DMP's phase locked to the demonstration phase (``DMPConfig.phase_coupling``,
``eq:phase_lock`` in periodic_dmp_phase_lock.py), against values worked out by hand and against
the DMP fed the true period."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.control._periodic_dmp_fast import PeriodicDMPFastCore
from drake_vic.control.periodic_dmp_core import DMPConfig, PeriodicDMPCore

DT = 0.002
TWO_PI = 2.0 * math.pi
CENTER = np.array([0.4, 0.0, 0.2])
Q_DOWN = np.array([0.0, 1.0, 0.0, 0.0])


def _circle(psi, radius=0.05):
    """Pose (7,) on a circle at the path phase ``psi`` [rad], tool pointing down."""
    return np.r_[CENTER + radius * np.array([math.sin(psi), 1.0 - math.cos(psi), 0.0]), Q_DOWN]


def test_phase_rate_by_hand():
    core = PeriodicDMPCore(initial_pose=_circle(0.0),
                           config=DMPConfig(phase_coupling=2.0, phase_coupling_limit=0.5))
    omega = 2.0
    # Omega + zeta k wrap(psi - phi): 2 + 0.5 * 2 * 0.3 = 2.3
    assert core.phase_rate(1.0, omega, 0.5, 1.3) == pytest.approx(2.3, abs=1e-15)
    # wrap: psi - phi = 2 pi - 0.2 is -0.2 -> 2 - 2 * 0.2 = 1.6
    assert core.phase_rate(0.1, omega, 1.0, 0.1 + TWO_PI - 0.2) == pytest.approx(1.6, abs=1e-12)
    # clipped at c Omega = 1: 2 + min(2 * 3, 1) = 3
    assert core.phase_rate(0.0, omega, 1.0, 3.0) == pytest.approx(3.0, abs=1e-15)
    # no lock: zeta 0, a non-finite psi, None, or the option off
    assert core.phase_rate(0.0, omega, 0.0, 1.0) == omega
    assert core.phase_rate(0.0, omega, 1.0, math.nan) == omega
    assert core.phase_rate(0.0, omega, 1.0, None) == omega
    off = PeriodicDMPCore(initial_pose=_circle(0.0))
    assert off.phase_rate(0.0, omega, 1.0, 1.0) == omega


@pytest.mark.parametrize("substeps", [1, 2])
@pytest.mark.parametrize("core_class", [PeriodicDMPFastCore, PeriodicDMPCore],
                         ids=["fast", "readable"])
def test_a_cycle_advances_the_locked_phase_by_its_rate_times_dt(core_class, substeps):
    # Whatever the Euler sub-steps, a control cycle advances phi by dphi/dt x dt. First
    # cycle: nothing learned, the phase takes psi = 1.0 and advances at Omega (no lock
    # error). Second: psi 0.3 rad ahead of phi, zeta 0.5, k 2: the rate is
    # Omega + 0.5 * 2 * 0.3 (eq:phase_lock, under the limit 0.5 Omega = 1.05 rad/s).
    T = 3.0
    omega = TWO_PI / T
    core = core_class(initial_pose=_circle(0.0), time_step=DT, initial_period=T,
                      config=DMPConfig(phase_coupling=2.0, integration_substeps=substeps))
    x = core.step(core.initial_state(), _circle(1.0), 1.0, T, demonstration_phase=1.0)
    assert core.phase(x) == pytest.approx(1.0 + omega * DT, abs=1e-12)
    assert x[core.layout.weights].any()  # (learned: the second cycle does not jump)
    phi = core.phase(x)
    x = core.step(x, _circle(1.0), 0.5, T, demonstration_phase=phi + 0.3)
    assert core.phase(x) == pytest.approx(phi + (omega + 0.3) * DT, abs=1e-12)


@pytest.mark.parametrize("core_class", [PeriodicDMPFastCore, PeriodicDMPCore],
                         ids=["fast", "readable"])
def test_locked_phase_lags_by_the_frequency_error_over_the_gain(core_class):
    # psi turns at omega = 2 pi / 3 s while T_d is 10 % long (Omega = omega / 1.1): the
    # first-order lock settles where Omega + k e = omega, e = (omega - Omega) / k
    k, T = 2.0, 3.0
    core = core_class(initial_pose=_circle(0.0), config=DMPConfig(phase_coupling=k),
                      time_step=DT, initial_period=T)  # fmt: skip
    x = core.initial_state()
    omega = TWO_PI / T
    for n in range(round(20.0 / DT)):  # 40 lock time constants
        psi = math.fmod(omega * n * DT, TWO_PI)
        core.step(x, _circle(psi), 1.0, 1.1 * T, out=x, demonstration_phase=psi)
    psi = math.fmod(omega * round(20.0 / DT) * DT, TWO_PI)
    error = math.remainder(psi - core.phase(x), TWO_PI)
    expected = (omega - omega / 1.1) / k  # 0.0952 rad
    # (the last step's psi was one step earlier than the phase read: omega dt = 4 mrad)
    assert error == pytest.approx(expected, abs=omega * DT + 1e-3)


def test_zeta_zero_is_the_uncoupled_phase():
    core = PeriodicDMPCore(initial_pose=_circle(0.0), config=DMPConfig(phase_coupling=2.0),
                           initial_period=4.0)  # fmt: skip
    free = PeriodicDMPCore(initial_pose=_circle(0.0), initial_period=4.0)
    x, y = core.initial_state(), free.initial_state()
    for n in range(500):
        core.step(x, _circle(0.3), 0.0, 4.0, out=x, demonstration_phase=2.0)
        free.step(y, _circle(0.3), 0.0, 4.0, out=y)
    np.testing.assert_array_equal(x, y)


def _learn(core, period_of_t, T=3.0, cycles=8, coupled=True):
    """Teach a 5 cm circle of period T for `cycles` with the period input
    ``period_of_t(t)`` and psi the true phase; then run alone at T_d = the last period
    input for two periods; return the RMS position error of the last period against the
    circle at the best time shift (the period fraction mapped to the circle's)."""
    x = core.initial_state()
    omega = TWO_PI / T
    n_teach = round(cycles * T / DT)
    for n in range(n_teach):
        psi = math.fmod(omega * n * DT, TWO_PI)
        core.step(x, _circle(psi), 1.0, period_of_t(n * DT), out=x,
                  demonstration_phase=psi if coupled else None)  # fmt: skip
    T_d = period_of_t(n_teach * DT)
    n_last = round(T_d / DT)
    poses = []
    for n in range(2 * n_last):
        core.step(x, _circle(0.0), 0.0, T_d, out=x)
        poses.append(core.pose_desired(x)[:3])
    last = np.array(poses[-n_last:])
    u = np.arange(n_last) / n_last  # the fraction of the DMP's period
    best = math.inf
    for shift in np.linspace(0.0, TWO_PI, 720, endpoint=False):
        ref = np.array([_circle(TWO_PI * ui + shift)[:3] for ui in u[::10]])
        best = min(best, float(np.sqrt(np.mean(np.sum((ref - last[::10]) ** 2, axis=1)))))
    return best


@pytest.mark.slow
def test_a_moving_period_estimate_does_not_warp_what_the_locked_dmp_learns():
    # the period input swings +-8 % around the true T = 3 s with a 7 s period (an estimate
    # still converging): uncoupled, the phase runs ahead and behind the motion and the
    # learned circle is warped; locked to the true phase it is learned as with the true
    # period (within 1.3 x; the true-period error is the kernels' smoothing and the RLS lag)
    T = 3.0

    def moving(t):
        return T * (1.0 + 0.08 * math.sin(TWO_PI * t / 7.0))

    def make(coupling):
        return PeriodicDMPFastCore(initial_pose=_circle(0.0), time_step=DT, initial_period=T,
                                   config=DMPConfig(phase_coupling=coupling))  # fmt: skip

    true_error = _learn(make(0.0), lambda t: T, coupled=False)
    locked = _learn(make(5.0), moving)
    uncoupled = _learn(make(0.0), moving, coupled=False)
    assert true_error < 0.003  # a few mm (module docstring: 1.8-5.2 mm at 1-8 s)
    assert locked <= 1.3 * true_error, (locked, true_error)
    assert uncoupled > 2.0 * locked, (uncoupled, locked)


def _both_cores(cfg):
    """The fast path and the readable core with ``cfg`` at ``_circle(0)``, T = 3 s, and
    their initial states."""
    fast = PeriodicDMPFastCore(initial_pose=_circle(0.0), config=cfg, initial_period=3.0)
    readable = PeriodicDMPCore(initial_pose=_circle(0.0), config=cfg, initial_period=3.0)
    return fast, readable, fast.initial_state(), readable.initial_state()


def test_fast_path_agrees_with_the_readable_core_when_locked():
    fast, readable, x, y = _both_cores(DMPConfig(phase_coupling=2.0))
    omega = TWO_PI / 2.7
    for n in range(3000):
        psi = math.fmod(omega * n * DT + 1.0, TWO_PI)
        zeta = min(1.0, n / 1000.0)
        fast.step(x, _circle(psi), zeta, 3.0, out=x, demonstration_phase=psi)
        readable.step(y, _circle(psi), zeta, 3.0, out=y, demonstration_phase=psi)
    np.testing.assert_allclose(x, y, rtol=0, atol=1e-10)
    assert fast.phase(x) == pytest.approx(readable.phase(y), abs=1e-12)


def test_fast_path_agrees_with_the_readable_core_through_waits_and_resets():
    # no phase (waiting at the hand), 0.5 period learned, none again (forgotten: a reset),
    # 1.5 periods learned, none (held), then a phase again: the same states to rounding
    fast, readable, x, y = _both_cores(DMPConfig(phase_coupling=5.0))
    omega = TWO_PI / 3.0
    given = np.zeros(6000, bool)
    given[500:1250] = given[1750:4000] = given[4500:] = True
    for n in range(6000):
        t = n * DT
        pose = _circle(omega * t) + np.r_[0.3, 0.0, 0.0, 0, 0, 0, 0]
        psi = math.fmod(omega * t + 0.5, TWO_PI) if given[n] else math.nan
        fast.step(x, pose, 1.0, 3.0, out=x, demonstration_phase=psi)
        readable.step(y, pose, 1.0, 3.0, out=y, demonstration_phase=psi)
        if n == 1300:  # 0.5 period learned, then no phase: forgotten
            assert not x[fast.layout.weights].any()
        if n == 4100:  # 1.5 periods learned, then no phase: held
            assert x[fast.layout.weights].any()
    np.testing.assert_allclose(x, y, rtol=0, atol=1e-10)


@pytest.mark.parametrize("core_class", [PeriodicDMPFastCore, PeriodicDMPCore],
                         ids=["fast", "readable"])
def test_no_demonstration_phase_holds_what_the_locked_dmp_learned(core_class):
    # 1.5 periods of a circle with psi given (learning), then 1 s with psi NaN (the AFO
    # has no task period): the weights and covariances are those of the end of the
    # learning, bitwise; the filter went on. Uncoupled, a NaN psi is not read: it learns on.
    # (Less than a period learned is forgotten instead: the test above.)
    layout_of = {}
    for k_psi in (2.0, 0.0):
        core = core_class(initial_pose=_circle(0.0), config=DMPConfig(phase_coupling=k_psi),
                          time_step=DT, initial_period=3.0)  # fmt: skip
        L = core.layout
        x = core.initial_state()
        omega = TWO_PI / 3.0
        for n in range(2750):
            psi = omega * n * DT
            given = math.fmod(psi, TWO_PI) if n < 2250 else math.nan
            if n == 2250:
                held = (x[L.weights].copy(), x[L.covariance].copy(),
                        x[L.filter_position].copy())
            core.step(x, _circle(psi), 1.0, 3.0, out=x, demonstration_phase=given)
        layout_of[k_psi] = (held, x[L.weights], x[L.covariance], x[L.filter_position])
    (w0, p0, f0), w, p_cov, f = layout_of[2.0]
    assert np.array_equal(w, w0) and np.array_equal(p_cov, p0)
    assert not np.array_equal(f, f0)
    (w0, p0, _), w, p_cov, _ = layout_of[0.0]
    assert not np.array_equal(w, w0) and not np.array_equal(p_cov, p0)


def _locked_far_from_its_goal(core_class):
    """A locked DMP (phase_coupling 5) with its goal at ``_circle(0)``, its initial state,
    the centre of a hand 30 cm from that goal, and the hand's omega (T = 3 s)."""
    core = core_class(initial_pose=_circle(0.0), config=DMPConfig(phase_coupling=5.0),
                      time_step=DT, initial_period=3.0)  # fmt: skip
    return core, core.initial_state(), CENTER + np.array([0.0, 0.3, 0.0]), TWO_PI / 3.0


@pytest.mark.parametrize("core_class", [PeriodicDMPFastCore, PeriodicDMPCore],
                         ids=["fast", "readable"])
def test_a_locked_dmp_that_learned_nothing_waits_where_the_hand_is(core_class):
    # the hand moves the robot 30 cm from the DMP's goal (its initial pose) along a circle
    # for 2 s with no demonstration phase, then lets go and the robot stands still there
    # for 4 s: the DMP's output is the hand's pose (to the filter's lag) and then the pose
    # where it was let go, not the goal (a spring at alpha beta = 576 would bring it back
    # within a period); uncoupled (phase_coupling 0) it learns as before
    core, x, far, omega = _locked_far_from_its_goal(core_class)

    def hand(t):
        return np.r_[far + 0.05 * np.array([math.sin(omega * t), math.cos(omega * t), 0.0]),
                     Q_DOWN]

    worst = 0.0
    for n in range(1000):
        core.step(x, hand(n * DT), 1.0, 3.0, out=x, demonstration_phase=math.nan)
        if n >= 250:  # after the filter's start (10 Hz critically damped: 0.5 s)
            # the filter lags a 10 cm/s motion by ~30 ms: 3 mm
            worst = max(worst, np.linalg.norm(core.pose_desired(x)[:3] - hand(n * DT)[:3]))
    assert worst < 5e-3, worst
    # at rest there (the hand moves at 2 pi 0.05 / 3 = 10.5 cm/s): a zero desired twist
    assert not core.twist_desired(x).any()
    released = hand(999 * DT)
    for _ in range(2000):
        core.step(x, released, 1.0, 3.0, out=x, demonstration_phase=math.nan)
    np.testing.assert_allclose(core.pose_desired(x)[:3], released[:3], atol=1e-4)
    assert np.linalg.norm(core.twist_desired(x)) < 1e-4
    assert not x[core.layout.weights].any()
    # uncoupled, the same inputs: it learns from the first sample (the paper's DMP)
    free = core_class(initial_pose=_circle(0.0), time_step=DT, initial_period=3.0)
    y = free.initial_state()
    for n in range(1000):
        free.step(y, hand(n * DT), 1.0, 3.0, out=y, demonstration_phase=math.nan)
    assert y[free.layout.weights].any()


@pytest.mark.parametrize("core_class", [PeriodicDMPFastCore, PeriodicDMPCore],
                         ids=["fast", "readable"])
def test_part_of_a_period_learned_is_forgotten_and_a_whole_one_is_held(core_class):
    # a phase for 0.9 of a period (a task period found for a moment), then none: the DMP
    # forgets it and waits at the hand (weights 0, covariance P(0)); a phase for 1.1
    # periods, then none: it holds what it learned and runs it (not at the hand)
    T = 3.0
    omega = TWO_PI / T
    ends = {}
    for learned in (0.9, 1.1):
        core = core_class(initial_pose=_circle(0.0), config=DMPConfig(phase_coupling=5.0),
                          time_step=DT, initial_period=T)  # fmt: skip
        L = core.layout
        x = core.initial_state()
        n_phase = round(learned * T / DT)
        for n in range(n_phase + 500):
            psi = math.fmod(omega * n * DT, TWO_PI) if n < n_phase else math.nan
            core.step(x, _circle(omega * n * DT), 1.0, T, out=x, demonstration_phase=psi)
        ends[learned] = (core, x.copy(), _circle(omega * (n_phase + 499) * DT), L)
    _, x, hand, L = ends[0.9]
    assert not x[L.weights].any() and np.all(x[L.covariance] == DMPConfig().initial_covariance)
    assert np.linalg.norm(x[L.y] - hand[:3]) < 5e-3  # at the hand, to the filter's lag
    core, x, hand, L = ends[1.1]
    assert x[L.weights].any()
    # it runs the circle it learned (10 cm/s), not waiting at rest at the hand
    assert np.linalg.norm(core.twist_desired(x)[:3]) > 0.05


@pytest.mark.parametrize("core_class", [PeriodicDMPFastCore, PeriodicDMPCore],
                         ids=["fast", "readable"])
def test_the_wait_at_the_hand_ends_when_learning_starts(core_class):
    # once there is a phase, learning starts from the hand's pose and the DMP integrates
    # again: its output moves on continuously (no jump back to the goal); a jump would be
    # >= 30 cm, the step of a 10 cm/s hand in 2 ms is 0.2 mm
    core, x, far, omega = _locked_far_from_its_goal(core_class)
    previous, largest_step, worst_first_period = None, 0.0, 0.0
    for n in range(2250):
        t = n * DT
        pose = np.r_[far + 0.05 * np.array([math.sin(omega * t), 1.0 - math.cos(omega * t),
                                            0.0]), Q_DOWN]
        psi = math.fmod(omega * t, TWO_PI) if n >= 750 else math.nan
        core.step(x, pose, 1.0, 3.0, out=x, demonstration_phase=psi)
        p = core.pose_desired(x)[:3]
        if 750 <= n < 2250:
            worst_first_period = max(worst_first_period, float(np.linalg.norm(p - pose[:3])))
        if previous is not None and n > 250:
            largest_step = max(largest_step, float(np.linalg.norm(p - previous)))
        previous = p
    assert x[core.layout.weights].any()
    assert largest_step < 5e-3, largest_step
    assert np.linalg.norm(previous - far) < 0.12  # on the hand's circle, not at the goal
    # and it learns the circle from there as a DMP starting from rest would: within the
    # hand's radius (5 cm) of it over the first period of learning (measured 1.2 cm; with
    # the goal left at the initial pose 30 cm away, 6 cm)
    assert worst_first_period < 0.03, worst_first_period


@pytest.mark.parametrize("core_class", [PeriodicDMPFastCore, PeriodicDMPCore],
                         ids=["fast", "readable"])
@pytest.mark.parametrize("forgetting", [0.999, 1.0])
def test_the_phase_starts_at_the_first_demonstration_phase_then_only_locks(core_class,
                                                                           forgetting):
    # psi NaN for 0.2 s (nothing learned), then psi = 2.0 rad: the phase is 2.0 + Omega dt
    # after that step (no lock error left to correct). Later, once learned, psi 1 rad
    # ahead is not jumped to: the phase moves by at most (1 + c) Omega dt per step (also
    # without forgetting, where a far kernel's covariance stays at its initial value)
    core = core_class(initial_pose=_circle(0.0),
                      config=DMPConfig(phase_coupling=5.0, forgetting_factor=forgetting),
                      time_step=DT, initial_period=3.0)  # fmt: skip
    x = core.initial_state()
    omega = TWO_PI / 3.0
    for _ in range(100):
        core.step(x, _circle(0.0), 1.0, 3.0, out=x, demonstration_phase=math.nan)
    core.step(x, _circle(0.0), 1.0, 3.0, out=x, demonstration_phase=2.0)
    assert core.phase(x) == pytest.approx(2.0 + omega * DT, abs=1e-12)
    for n in range(1, 500):
        psi = 2.0 + omega * n * DT
        core.step(x, _circle(psi), 1.0, 3.0, out=x, demonstration_phase=math.fmod(psi, TWO_PI))
    before = core.phase(x)
    core.step(x, _circle(psi), 1.0, 3.0, out=x,
              demonstration_phase=math.fmod(before + 1.0, TWO_PI))
    advance = math.remainder(core.phase(x) - before, TWO_PI)
    assert 0.0 < advance <= 1.5 * omega * DT + 1e-12


def test_the_demonstration_phase_is_nan_until_the_fundamental_selector_has_a_period():
    from drake_vic.control._afo_fast import AFOFastCore
    from drake_vic.control.afo_core import AFOConfig, AFOCore, FundamentalSelector

    fundamental = AFOConfig(selector=FundamentalSelector(period_window=20.0))
    for core, nan_first in ((AFOFastCore(fundamental, DT), True),
                            (AFOCore(AFOConfig(), DT), False)):
        x = core.initial_state()
        seen = []
        for n in range(round(15.0 / DT)):  # a 3 s circle: T_f is found within it
            core.update(x, _circle(TWO_PI * n * DT / 3.0), 1.0)
            seen.append((core.fundamental_period(x), core.demonstration_phase(x)))
        t_f, psi = np.array(seen).T
        assert np.all(np.isnan(psi) == (nan_first & (t_f == 0.0)))
        assert np.all(np.isfinite(psi[-100:]))
        assert (t_f[-1] > 0.0) == nan_first


@pytest.mark.parametrize("changes, match", [({"phase_coupling": -1.0}, "phase_coupling"),
                                            ({"phase_coupling_limit": 1.0},
                                             "phase_coupling_limit")])
def test_config_errors_name_the_field(changes, match):
    with pytest.raises(ConfigError, match=match):
        DMPConfig(**changes).validate()
