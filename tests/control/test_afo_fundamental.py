"""The AFO's fundamental selector (``AFOConfig.selector = FundamentalSelector()``) and the
demonstration phase, on signals whose period is known by construction: a figure-eight's
harmonic channel, channels of the same period, human-like timing (drawn period per cycle,
drift), periods at both ends of 1.5-12 s, and a forced change of the selected channel."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.control._afo_fast import AFOFastCore
from drake_vic.control.afo_core import AFOConfig, AFOCore
from drake_vic.control.fundamental_period import (
    FundamentalSelector,
    WindowLags,
    WindowReadout,
    cumulative_mean_normalized,
    cumulative_mean_normalized_difference,
    difference_function,
    first_dips,
    fundamental_vector,
    window_periods,
)
from drake_vic.sim.human import HandTiming, HumanConfig

DT = 0.002
TWO_PI = 2.0 * math.pi


def _config(**changes) -> AFOConfig:
    """The default profile's AFO (the fundamental selector over 1.5-12.5 s), with ``changes``
    to its selector's fields (or, for the AFO's own fields, to those)."""
    from drake_vic.control.controller import controller_profile

    cfg = controller_profile("default").afo
    assert isinstance(cfg.selector, FundamentalSelector)
    cfg.initial_omega = math.sqrt(cfg.omega_min * cfg.omega_max)
    for k, v in changes.items():
        setattr(cfg.selector if hasattr(cfg.selector, k) else cfg, k, v)
    return cfg


def _poses(psi, channels, seed=0, noise=3e-4):
    """Poses (n, 7) from the path phase ``psi`` (n,) in cycles: ``channels`` maps a
    position index to ``(amplitude m, harmonic)``, ``A sin(2 pi h psi)``; white noise of std
    ``noise`` on x, y, z; a constant orientation with a little noise."""
    rng = np.random.default_rng(seed)
    n = len(psi)
    poses = np.empty((n, 7))
    poses[:, :3] = (0.5, 0.1, 0.3)
    for i, (amplitude, harmonic) in channels.items():
        poses[:, i] += amplitude * np.sin(TWO_PI * harmonic * psi)
    poses[:, :3] += noise * rng.normal(size=(n, 3))
    q = np.array([0.0, 1.0, 0.0, 0.0]) + 1e-4 * rng.normal(size=(n, 4))
    poses[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return poses


def _run(core, poses, every=50):
    x = core.initial_state()
    t_d, k_sel, psi = [], [], []
    for k in range(len(poses)):
        core.update(x, poses[k], 1.0)
        psi.append(core.demonstration_phase(x))
        if k % every == every - 1:
            td, i, _ = core.selected(x)
            t_d.append(td)
            k_sel.append(i)
    return x, np.array(t_d), np.array(k_sel), np.array(psi)


def _changes(k_sel):
    return int(np.count_nonzero(np.diff(k_sel)))


# (the readable core, 3x slower, and the 11 s circle run in the slow suite: the default
# suite stays under 10 min)
@pytest.mark.parametrize("core_class", [AFOFastCore, pytest.param(AFOCore, marks=pytest.mark.slow)],
                         ids=["fast", "readable"])
@pytest.mark.parametrize("period", [1.6, 2.6, 5.0])
def test_figure_eight_is_read_at_its_fundamental_from_the_fundamental_channel(core_class,
                                                                             period):
    # x at the task period T (3 cm), y at T/2 with the larger amplitude (4 cm): the task
    # period is T, and it comes from channel x (y's oscillator runs at T/2)
    n = round(12 * period / DT)
    psi = np.arange(n) * DT / period
    core = core_class(_config())
    x, t_d, k_sel, _ = _run(core, _poses(psi, {0: (0.03, 1), 1: (0.04, 2)}))
    t = (np.arange(len(t_d)) + 1) * 50 * DT
    late = t > 5 * period
    assert np.all(np.abs(t_d[late] / period - 1.0) < 0.02)
    assert np.all(k_sel[late] == 0)
    assert abs(core.fundamental_period(x) / period - 1.0) < 0.02


@pytest.mark.parametrize("period", [1.5, pytest.param(11.0, marks=pytest.mark.slow)])
def test_periods_at_both_ends_of_the_range(period):
    # a circle (x and y at T): within 2 % after 4 periods, at most one change of channel
    n = round(9 * period / DT)
    psi = np.arange(n) * DT / period
    core = AFOFastCore(_config())
    x, t_d, k_sel, _ = _run(core, _poses(psi, {0: (0.05, 1), 1: (0.05, 1)}))
    t = (np.arange(len(t_d)) + 1) * 50 * DT
    late = t > 5 * period
    assert np.all(np.abs(t_d[late] / period - 1.0) < 0.02)
    assert _changes(k_sel[t > 2 * period]) <= 1


@pytest.mark.parametrize("jitter, drift, seed", [(0.05, 0.0, 1), (0.0, 0.1, 2),
                                                  (0.0, -0.1, 3), (0.05, 0.1, 4)])
def test_follows_a_drifting_jittered_period(jitter, drift, seed):
    # a human-like timing (drake_vic.sim.human): cycle periods T_k drawn with relative std
    # `jitter`, drifting by `drift` over 12 cycles of T = 3 s; at the end of the cycles the
    # estimate is within 2 % of the mean of the last three drawn periods
    timing = HandTiming(3.0, 12, HumanConfig(period_jitter=jitter, period_drift=drift,
                                             seed=seed))  # fmt: skip
    n = round(timing.duration / DT)
    psi = np.array([timing(k * DT)[0] for k in range(n)])
    core = AFOFastCore(_config())
    x, t_d, k_sel, _ = _run(core, _poses(psi, {0: (0.06, 1), 2: (0.01, 2)}, seed=seed))
    target = float(np.mean(timing.cycle_periods()[-3:]))
    assert abs(t_d[-1] / target - 1.0) < 0.02, (t_d[-1], target)
    t = (np.arange(len(t_d)) + 1) * 50 * DT
    assert _changes(k_sel[t > 2 * 3.0]) <= 1


@pytest.mark.parametrize("period, seed", [(12.4, 1), (12.2, 2)])
def test_a_person_aiming_at_12_s_is_read(period, seed):
    # issue 29: a person aiming at 12 s runs up to 12.5 s; a loop at 12.4 / 12.2 s with 3 %
    # jitter over 6 cycles: the task period is found and, at the end, within 2 % of the
    # mean of the hand's last three cycles (HandTiming's draws: the reference). With the
    # range 1.5-12 s (before) the 12.4 s loop was never found, the 12.2 s one found and lost
    timing = HandTiming(period, 6, HumanConfig(period_jitter=0.03, seed=seed))
    n = round(timing.duration / DT)
    path = np.array([timing(k * DT)[0] for k in range(n)])
    poses = _poses(path, {0: (0.08, 1)})
    poses[:, 1] = 0.1 + 0.08 * np.cos(TWO_PI * path)  # a circle of 8 cm
    core = AFOFastCore(_config())
    x = core.initial_state()
    for k in range(n):
        core.update(x, poses[k], 1.0)
    target = float(np.mean(timing.cycle_periods()[-3:]))
    assert core.fundamental_period(x) == pytest.approx(target, rel=0.02)


def test_stays_with_its_channel_and_the_phase_is_continuous_when_it_must_change():
    # x and y at T = 3 s; after 30 s the selected channel stops moving: the selection moves
    # to the other channel once, and the whole pose's psi has no jump there (it advances by
    # 2 pi dt / T ~ 4 mrad per cycle; a jump would be up to pi)
    period, n = 3.0, round(60.0 / DT)
    psi_path = np.arange(n) * DT / period
    poses = _poses(psi_path, {0: (0.04, 1), 1: (0.04, 1)})
    core = AFOFastCore(_config())
    x = core.initial_state()
    k_sel, psi = [], []
    stopped = None
    for k in range(n):
        if k * DT >= 30.0 and stopped is None:
            stopped = int(x[core.layout.k])
        if stopped is not None:
            poses[k, stopped] = 0.5 if stopped == 0 else 0.1  # its rest value
        core.update(x, poses[k], 1.0)
        k_sel.append(int(x[core.layout.k]))
        psi.append(core.demonstration_phase(x))
    k_sel, psi = np.array(k_sel), np.array(psi)
    t = np.arange(n) * DT
    assert _changes(k_sel[(t > 6.0) & (t < 30.0)]) == 0  # steady: no flip
    assert k_sel[-1] != stopped and _changes(k_sel[t >= 30.0]) == 1
    step = np.abs(np.angle(np.exp(1j * np.diff(psi))))
    assert step[t[1:] > 6.0].max() < 3.0 * TWO_PI / period * DT


def test_fast_path_is_bitwise_the_readable_core_with_the_fundamental_selector():
    cfg = _config()
    fast, readable = AFOFastCore(cfg, DT), AFOCore(cfg, DT)
    n = round(30.0 / DT)
    psi = np.arange(n) * DT / 2.6
    poses = _poses(psi, {0: (0.03, 1), 1: (0.04, 2)}, seed=5)
    zeta = np.clip(1.5 - np.arange(n) * DT / 20.0, 0.0, 1.0)
    x, y = fast.initial_state(), readable.initial_state()
    for k in range(n):
        fast.update(x, poses[k], zeta[k])
        readable.update(y, poses[k], zeta[k])
        assert np.array_equal(x, y), k
    assert fast.demonstration_phase(x) == readable.demonstration_phase(y)


def test_the_paper_selector_keeps_the_phase_continuous_too():
    # the paper's rule flips freely between two equal channels; psi stays continuous
    core = AFOFastCore(AFOConfig(normalize_coupling=True))
    n = round(30.0 / DT)
    poses = _poses(np.arange(n) * DT / 3.0, {0: (0.04, 1), 1: (0.04, 1)})
    _, _, k_sel, psi = _run(core, poses, every=1)
    step = np.abs(np.angle(np.exp(1j * np.diff(psi))))
    t = np.arange(1, n) * DT
    # the oscillators' own phase steps (coupling included) stay under 0.1 rad per cycle
    assert step[t > 5.0].max() < 0.1


@pytest.mark.parametrize("changes, match", [
    ({"selector": "longest"}, "selector"),
    ({"readout": WindowReadout(threshold=1.5)}, "threshold"),
    ({"period_window": 5.0}, "period_window"),
    ({"channel_match_tolerance": 0.0}, "channel_match_tolerance"),
    ({"aperiodicity_limit": 0.0}, "aperiodicity_limit"),
])
def test_config_errors_name_the_field(changes, match):
    with pytest.raises(ConfigError, match=match):
        _config(**changes).validate()


# --- detection_periods and fundamental_hysteresis -----------------------------------------


def _approach_then_figure_eight(period, cycles, pre=3.0, approach=3.0):
    """A standstill, a 3 s min-jerk approach (10 cm in x, 5 cm in z) onto the start of a
    figure-eight (x at T, 3 cm; y at T/2, 4 cm), as the hand brings the tool to the surface;
    returns the poses and the time of the first stroke."""
    n0, n1, n2 = round(pre / DT), round(approach / DT), round(cycles * period / DT)
    psi = np.r_[np.zeros(n0 + n1), np.arange(n2) * DT / period]
    poses = _poses(psi, {0: (0.03, 1), 1: (0.04, 2)})
    s = np.clip(np.arange(n0 + n1) - n0, 0, n1) / n1
    rest = 1.0 - (10 * s**3 - 15 * s**4 + 6 * s**5)
    poses[: n0 + n1, 0] -= 0.10 * rest
    poses[: n0 + n1, 2] += 0.05 * rest
    return poses, (n0 + n1) * DT


@pytest.mark.parametrize("period", [1.6, 2.6, 5.0, pytest.param(9.0, marks=pytest.mark.slow)])
def test_detection_finds_the_task_period_two_periods_into_the_strokes(period):
    # the trial analyses are 2 T_j long for T_j up by 10 %: the first that holds two of the
    # periods after the approach is at most 2 x 1.1 T in, so T_f is found by ~2.2 periods
    # (a window sample of 40 ms later at most), within 3 % of T, at once the right one
    poses, t0 = _approach_then_figure_eight(period, 4)
    core = AFOFastCore(_config())
    x = core.initial_state()
    first, lost = None, []
    for k in range(len(poses)):
        core.update(x, poses[k], 1.0)
        if first is None and core.fundamental_period(x) > 0.0:
            first = (k * DT - t0, core.fundamental_period(x), core.selected(x)[0])
        elif first is not None and core.fundamental_period(x) == 0.0:
            lost.append(k * DT - t0)
    assert first is not None
    # and kept while the strokes go on (the analysis does not reach back into the approach)
    assert not lost, lost[:5]
    # not before a repeat can have been seen (one period of strokes), and by ~2.2 periods
    assert period <= first[0] <= 2.25 * period, first
    assert abs(first[1] / period - 1.0) < 0.03, first
    # T_d takes it at once (T_f: within 3 % too)
    assert abs(first[2] / period - 1.0) < 0.03, first
    assert abs(core.fundamental_period(x) / period - 1.0) < 0.02


def _fundamental_after_detection(poses, period, growth):
    """``T_f / period - 1`` every window sample from the detection on, and the time since
    it [s], with the detection, the hysteresis and the span growth ``growth``."""
    core = AFOFastCore(_config(span_growth=growth))  # fmt: skip
    x = core.initial_state()
    found, out = None, []
    for k in range(len(poses)):
        core.update(x, poses[k], 1.0)
        if found is None and core.fundamental_period(x) > 0.0:
            found = k
        if found is not None and k % 20 == 0:
            out.append(((k - found) * DT, core.fundamental_period(x) / period - 1.0))
    return np.array(out)


@pytest.mark.parametrize("period", [2.6, 6.0])
def test_the_approach_the_detection_saw_leaves_the_analysis_with_a_span_growth(period):
    # the detection's two trial periods reach back into the approach (a fifth of a period
    # at most); with the analysis's start held where the period was found (growth 1) the
    # approach stays in it until it is 3 T_f long, and T_f reads long by a third of a % a
    # period after the detection (measured 0.33 %, 2.6 s and 6 s); with the start moving
    # forward at half a sample per window sample (growth 0.5) it has left by then (0.03 %)
    poses, _ = _approach_then_figure_eight(period, 5)
    held = _fundamental_after_detection(poses, period, 1.0)
    moving = _fundamental_after_detection(poses, period, 0.5)
    for err in (held, moving):  # the same detection, within 1 %
        assert abs(err[0, 1]) < 0.01
    second = (held[:, 0] >= period) & (held[:, 0] < 2.0 * period)
    assert np.abs(held[second, 1]).max() > 0.002
    second = (moving[:, 0] >= period) & (moving[:, 0] < 2.0 * period)
    assert np.abs(moving[second, 1]).max() < 0.001


def test_a_tall_figure_eight_is_read_at_its_task_period_not_half():
    # x at T = 6 s with 1.5 cm, y at T/2 with 4 cm (a tall, narrow figure-eight), after a
    # standstill and an approach: the pose nearly repeats at T/2 (d' ~0.23: only the
    # smaller x differs) and repeats at T; the detection, seeing two trial periods, takes
    # T/2 here (2.97 s, measured without the octave check), and the followed analysis must
    # then find T
    period, pre = 6.0, round(6.0 / DT)
    psi = np.r_[np.zeros(pre), np.arange(round(8 * period / DT)) * DT / period]
    poses = _poses(psi, {0: (0.015, 1), 1: (0.04, 2)})
    s_ = np.clip(np.arange(pre) - pre // 2, 0, pre // 2) / (pre // 2)
    poses[:pre, 0] -= 0.10 * (1.0 - (10 * s_**3 - 15 * s_**4 + 6 * s_**5))  # the approach
    core = AFOFastCore(_config())
    x = core.initial_state()
    for k in range(len(poses)):
        core.update(x, poses[k], 1.0)
    assert abs(core.fundamental_period(x) / period - 1.0) < 0.02, core.fundamental_period(x)
    T_d, channel, _ = core.selected(x)
    assert abs(T_d / period - 1.0) < 0.03 and channel == 0  # x runs at T (y at T/2)


def _figure_eight_with_rate(rate, seed=0):
    """Poses of the figure-eight (x at T, y at T/2) whose path phase advances at
    ``rate`` (cycles per second, per sample)."""
    psi = np.cumsum(rate) * DT
    return _poses(psi, {0: (0.03, 1), 1: (0.04, 2)}, seed=seed)


def _trace(core, poses, every=50):
    x = core.initial_state()
    t_f, t_d = [], []
    for k in range(len(poses)):
        core.update(x, poses[k], 1.0)
        if k % every == 0:
            t_f.append(core.fundamental_period(x))
            t_d.append(core.selected(x)[0])
    return np.arange(0, len(poses), every) * DT, np.array(t_f), np.array(t_d)


def test_hysteresis_holds_the_period_through_a_hesitation_and_finds_it_again():
    # T = 2 s; from 16 to 20 s the hand goes at half speed (a hesitation): with the
    # hysteresis T_d stays within 5 % of 2 s (the period is lost, held, found again:
    # within 2 % at the end; without it, which no profile uses any more, T_d left by more
    # than 50 %, to 4.4 s: docs/design/afo.md)
    t = np.arange(round(30.0 / DT)) * DT
    rate = np.where((t > 16.0) & (t < 20.0), 0.25, 0.5)
    poses = _figure_eight_with_rate(rate)
    tt, t_f, t_d = _trace(AFOFastCore(_config()), poses)
    late = tt > 10.0
    assert np.all(np.abs(t_d[late] / 2.0 - 1.0) < 0.05), (t_d[late].min(), t_d[late].max())
    assert abs(t_f[-1] / 2.0 - 1.0) < 0.02 and abs(t_d[-1] / 2.0 - 1.0) < 0.02
    assert np.any(t_f[(tt > 16.0) & (tt < 26.0)] == 0.0)  # it was lost, then found again


def test_hysteresis_finds_a_new_period_that_stays():
    # T = 2 s for 16 s, then 3.5 s for good: the old period is lost and the new one found,
    # within 2 %, within 4 of the new periods (two to be seen, plus the loss and the
    # window's old samples)
    t = np.arange(round(40.0 / DT)) * DT
    rate = np.where(t < 16.0, 0.5, 1.0 / 3.5)
    poses = _figure_eight_with_rate(rate)
    tt, t_f, t_d = _trace(AFOFastCore(_config()), poses)
    after = tt > 16.0 + 4 * 3.5
    assert np.all(np.abs(t_f[after] / 3.5 - 1.0) < 0.02), t_f[after].min()
    assert np.all(np.abs(t_d[after] / 3.5 - 1.0) < 0.02)


def test_hysteresis_loses_the_period_in_a_standstill_and_holds_t_d():
    # 16 s of the figure-eight at T = 2 s, then the tool at rest: nothing moves
    # periodically, so T_f is lost (0) and the demonstration phase NaN, T_d held at 2 s
    t = np.arange(round(30.0 / DT)) * DT
    poses = _figure_eight_with_rate(np.where(t < 16.0, 0.5, 0.0))
    core = AFOFastCore(_config())
    x = core.initial_state()
    for k in range(len(poses)):
        core.update(x, poses[k], 1.0)
        if k * DT == pytest.approx(15.0):
            assert abs(core.fundamental_period(x) / 2.0 - 1.0) < 0.02
    assert core.fundamental_period(x) == 0.0 and math.isnan(core.demonstration_phase(x))
    assert abs(core.selected(x)[0] / 2.0 - 1.0) < 0.02


def test_detection_and_hysteresis_config_errors():
    with pytest.raises(ConfigError, match="detection_periods"):
        AFOCore(_config(detection_periods=1.0))
    for growth in (0.0, 1.5):
        with pytest.raises(ConfigError, match="span_growth"):
            AFOCore(_config(span_growth=growth))


def test_fundamental_vector_by_hand():
    # one period of A cos(omega t + theta) + a 2nd harmonic + a constant, sampled newest
    # first at dt_w = 40 ms, unit lever arms: the phase at the newest sample t_0 is
    # omega t_0 + theta, the modulus A; the harmonic and the constant do not count
    # (orthogonal over a period). (A period that is not a whole number of samples:
    # the leak test below.)
    dt_w, T, t0 = 0.04, 2.4, 7.3
    omega = TWO_PI / T
    t = t0 - dt_w * np.arange(round(T / dt_w))
    s = np.zeros((t.size, 7))
    s[:, 0] = 0.03 * np.cos(omega * t + 0.4) + 0.05 * np.sin(2 * omega * t) + 0.5
    s[:, 1] = 0.01 * np.sin(omega * t)  # = 0.01 cos(omega t - pi / 2)
    c = fundamental_vector(s, omega * dt_w, np.ones(7))
    theta, power = np.angle(c), np.abs(c) ** 2
    expected = np.angle(np.exp(1j * (omega * t0 + np.array([0.4, -math.pi / 2]))))
    np.testing.assert_allclose(np.angle(np.exp(1j * (theta[:2] - expected))), 0.0, atol=1e-9)
    np.testing.assert_allclose(power[:2], [0.03**2, 0.01**2], rtol=1e-9)
    assert np.all(power[2:] < 1e-20)


def _multi_harmonic_poses(path, seed=0):
    """A 3-D loop of three harmonics with the tool turning about two axes (recorded-style),
    from the path phase ``path`` (n,) in cycles: x at 1 and 2, y at 1 and 3, z at 2 times the
    path's rate, the tool rocking 8 deg at 1 and 5 deg at 2; a little noise."""
    rng = np.random.default_rng(seed)
    a = TWO_PI * np.asarray(path)
    n = len(a)
    poses = np.empty((n, 7))
    poses[:, 0] = 0.5 + 0.06 * np.cos(a) + 0.02 * np.sin(2 * a + 0.5)
    poses[:, 1] = 0.1 + 0.03 * np.sin(a) + 0.015 * np.cos(3 * a)
    poses[:, 2] = 0.3 + 0.004 * np.sin(2 * a + 1.0)
    poses[:, :3] += 2e-4 * rng.normal(size=(n, 3))
    rx, ry = np.radians(8.0) * np.sin(a), np.radians(5.0) * np.sin(2 * a)
    # the tool pointing down (R_x(pi)) rocked by small turns about x and y: to first order
    # q = (0, 1, 0, 0) x (1, rx / 2, ry / 2, 0), normalised
    q = np.c_[-rx / 2, np.ones(n), np.zeros(n), -ry / 2]  # (w, x, y, z), the product
    poses[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return poses


@pytest.mark.parametrize("shape", ["figure-eight", "multi-harmonic"])
@pytest.mark.parametrize("period", [2.6, 5.0])
def test_the_whole_pose_phase_runs_with_the_hand_from_when_the_period_is_found(period, shape):
    # from T_f found on, the demonstration phase against the path's own phase 2 pi path
    # (known by construction) stays constant within 0.05 rad over the next three periods
    # (eq:pose_phase: for a periodic motion C(t) = C_0 exp(i Omega t), whatever the
    # harmonics; the selected oscillator's phase phi_k, which the demonstration phase was
    # before, wobbles with them: 0.35 and 0.075 rad on the figure-eight); psi advances at the
    # hand's rate: its mean rate over those periods within 0.5 % of 2 pi / T
    core = AFOFastCore(_config())
    n = round(12 * period / DT)
    path = np.arange(n) * DT / period
    poses = (_poses(path, {0: (0.03, 1), 1: (0.04, 2)}) if shape == "figure-eight"
             else _multi_harmonic_poses(path))
    x = core.initial_state()
    lag = np.full(n, np.nan)
    phi_k = np.full(n, np.nan)
    for k in range(n):
        core.update(x, poses[k], 1.0)
        lag[k] = core.demonstration_phase(x) - TWO_PI * path[k]
        phi_k[k] = x[core.layout.phi][int(x[core.layout.k])] - TWO_PI * path[k]
    found = int(np.argmax(np.isfinite(lag)))
    assert np.isfinite(lag[found]) and found * DT < 5 * period
    span = slice(found, found + round(3 * period / DT))
    window = np.unwrap(np.angle(np.exp(1j * lag[span])))
    assert np.ptp(window) < 0.05, np.ptp(window)
    drift = (window[-1] - window[0]) / (TWO_PI * 3.0)  # cycles of phase per 3 cycles
    assert abs(drift) < 0.005, drift
    oscillator = np.unwrap(np.angle(np.exp(1j * phi_k[span])))
    assert np.ptp(oscillator) > 2.0 * np.ptp(window)  # what it replaced wobbles more


def test_the_whole_pose_phase_by_hand():
    # eq:pose_phase on a window worked by hand: two channels at T with amplitudes 0.03 and
    # 0.01 m and phases 0.4 and -pi/2, a second harmonic on the first (orthogonal over the
    # period), unit lever arms: C = (0.03 e^{i(w t0 + 0.4)}, 0.01 e^{i(w t0 - pi/2)}, 0...);
    # with the template u = C(t0 = 0) e^{-i 0.4} / |C|, psi_w = w t0 + 0.4 at any t0
    from drake_vic.control.fundamental_period import fundamental_vector, pose_phase

    dt_w, T = 0.04, 2.0
    omega = TWO_PI / T

    def window(t0):
        t = t0 - dt_w * np.arange(round(T / dt_w))
        s = np.zeros((t.size, 7))
        s[:, 0] = 0.03 * np.cos(omega * t + 0.4) + 0.05 * np.sin(2 * omega * t) + 0.5
        s[:, 1] = 0.01 * np.sin(omega * t)
        return s

    scale = np.ones(7)
    c0 = fundamental_vector(window(0.0), omega * dt_w, scale)
    np.testing.assert_allclose(c0[:2], [0.03 * np.exp(0.4j), 0.01 * np.exp(-0.5j * math.pi)],
                               atol=1e-12)
    template = c0 * np.exp(-0.4j) / np.linalg.norm(c0)
    for t0 in (0.3, 1.1, 7.7):
        psi = pose_phase(template, fundamental_vector(window(t0), omega * dt_w, scale))
        assert math.remainder(psi - (omega * t0 + 0.4), TWO_PI) == pytest.approx(0.0, abs=1e-9)
    # a lever arm of 4 on the second channel counts it as 2 x its amplitude (sqrt(c))
    c = fundamental_vector(window(0.0), omega * dt_w, np.r_[1.0, 4.0, np.ones(5)])
    assert abs(c[1]) == pytest.approx(0.02, rel=1e-9)


def test_fundamental_vector_leaks_with_a_fractional_period():
    # T / dt_w = 37.6 samples, rounded to 38: the phase is still within 0.5 / m rad (the
    # docstring's bound: the cross term's share) at any phase of the signal
    dt_w, T = 0.04, 1.504
    omega = TWO_PI / T
    m = round(T / dt_w)
    worst = 0.0
    for t0 in np.linspace(0.0, T, 17):
        t = t0 - dt_w * np.arange(m)
        s = np.zeros((m, 7))
        s[:, 0] = np.cos(omega * t + 0.4)
        theta = np.angle(fundamental_vector(s, omega * dt_w, np.ones(7))[0])
        worst = max(worst, abs(math.remainder(theta - (omega * t0 + 0.4), TWO_PI)))
    assert worst < 0.5 / m, worst


def test_with_zeta_zero_the_phase_runs_at_the_task_period_and_the_correction_waits():
    # once T_f is found, a second of zeta = 0 (the robot alone): no window sample, so psi
    # advances by exactly 2 pi dt / T_d each cycle (T_d frozen), none of the correction left
    # from the last sample (it waits for the cycles that count towards the next one);
    # then zeta = 1: the correction left is taken, within pi / decimation per cycle
    core = AFOFastCore(_config())
    period = 2.6
    n = round(6 * period / DT)
    poses = _poses(np.arange(n + 600) * DT / period, {0: (0.03, 1), 1: (0.04, 2)})
    L = core.layout
    x = core.initial_state()
    k, found = 0, None
    while found is None or k < found + 500 or int(x[L.count]) != 7:  # a second after T_f
        core.update(x, poses[k], 1.0)
        k += 1
        if found is None and core.fundamental_period(x) > 0.0:
            found = k
        assert k < n, "no task period"
    assert x[L.psi_correction][0] != 0.0  # a correction being taken
    T_d, before = float(x[L.T_d]), core.demonstration_phase(x)
    for j in range(500):  # 1 s alone
        core.update(x, poses[k + j], 0.0)
    expected = math.fmod(before + 500 * (TWO_PI * DT / T_d), TWO_PI)
    assert math.remainder(core.demonstration_phase(x) - expected, TWO_PI) == pytest.approx(
        0.0, abs=1e-9)
    assert float(x[L.T_d]) == T_d and int(x[L.count]) == 7


def test_the_phase_has_no_step_when_the_period_or_its_octave_changes():
    # a jittered figure-eight whose period drifts by 10 %, then the hand twice as slow (the
    # task period doubles): from T_f found on, psi advances each cycle by 2 pi dt / T_d plus
    # its share of one window sample's correction (|wrap| <= pi over decimation cycles): no
    # step (a phase set at once fails this), also where T_f moves to the new period; while
    # the period drifts (before the change) it only moves forward, at most 3 x the nominal
    # rate (the window phase does not jump between samples). (Just after the change T_f is still the old one, and psi may step back by
    # a few mrad a cycle as the window phase, at the hand's new rate, holds it back.)
    core = AFOFastCore(_config())
    timing = HandTiming(2.6, 8, HumanConfig(period_jitter=0.03, period_drift=0.1, seed=4))
    n1 = round(timing.duration / DT)
    path = [timing(k * DT)[0] for k in range(n1)]
    path += list(path[-1] + np.arange(1, round(6 * 5.2 / DT)) * DT / 5.2)
    poses = _poses(np.array(path), {0: (0.03, 1), 1: (0.04, 2)})
    L = core.layout
    x = core.initial_state()
    psi_before, found_before = math.nan, False
    steady = []
    for k in range(len(poses)):
        T_d = float(x[L.T_d])
        core.update(x, poses[k], 1.0)
        psi = core.demonstration_phase(x)
        if found_before and math.isfinite(psi):
            step = math.remainder(psi - psi_before, TWO_PI)
            assert abs(step - TWO_PI * DT / T_d) <= math.pi / core.decimation + 1e-12, k
            if k < n1:
                steady.append(step)
        psi_before, found_before = psi, math.isfinite(psi)
    assert core.fundamental_period(x) == pytest.approx(5.2, rel=0.03)  # the new period
    steady = np.array(steady)
    assert len(steady) > n1 // 2
    nominal = TWO_PI * DT / 2.6
    assert steady.min() > 0.0 and steady.max() < 3.0 * nominal


# --- the window and YIN code, which the fast path shares with the readable core -------------
# (the fast-vs-readable tests compare that code with itself: these check it against values
# worked out independently)


def test_cumulative_mean_normalized_difference_is_yins_definition():
    """Against the definition computed directly (shared code: see the section comment)."""
    # d(tau) = mean over the overlap of (l(t) - l(t - tau))^2, d'(tau) = d tau / sum d,
    # computed directly (O(n^2)) on random samples
    rng = np.random.default_rng(3)
    n = 60
    samples = rng.normal(size=(n, 3)) + np.array([0.0, 1.0, 100.0])
    got = cumulative_mean_normalized_difference(samples, nfft=128)
    assert got.shape == (n - 1, 3)
    d = np.array([np.mean((samples[tau:] - samples[:-tau]) ** 2, axis=0)
                  for tau in range(1, n)])
    expected = d * np.arange(1, n)[:, None] / np.cumsum(d, axis=0)
    np.testing.assert_allclose(got, expected, rtol=1e-9)
    # a signal of period 10 samples: d'(10) = 0, and d' of a smaller lag is not
    t = np.arange(n)
    periodic = np.c_[np.sin(2 * math.pi * t / 10) + 0.3 * np.cos(4 * math.pi * t / 10)]
    dp = cumulative_mean_normalized_difference(periodic, nfft=128)
    assert abs(dp[9, 0]) < 1e-12 and dp[:8, 0].min() > 0.1


def test_difference_function_of_a_sinusoid_by_hand():
    """d(tau) of A sin(2 pi t / P) over whole periods is A^2 (1 - cos(2 pi tau / P)): the
    mean of (2 A cos(2 pi (t + tau / 2) / P) sin(pi tau / P))^2 over the overlap, exact
    where the overlap n - tau is a whole number of half periods; and d'(P) = 0. (Shared
    code of both cores: see the section comment.)"""
    P, A = 20, 0.03
    n = 4 * P
    s = A * np.sin(2 * math.pi * np.arange(n) / P)[:, None]
    d = difference_function(s, 1 << (2 * n - 1).bit_length())[:, 0]
    for tau in (P // 4, P // 2, P, 2 * P):  # the overlap n - tau: whole half-periods
        if (n - tau) % (P // 2) == 0:
            assert d[tau - 1] == pytest.approx(A**2 * (1 - math.cos(2 * math.pi * tau / P)),
                                               rel=1e-9, abs=1e-15)
    # d'(tau) = d(tau) tau / sum_{j <= tau} d(j); at tau = P the numerator vanishes
    dp = cumulative_mean_normalized(d[:, None])[:, 0]
    assert abs(dp[P - 1]) < 1e-12
    expected = d[P // 2 - 1] * (P // 2) / d[: P // 2].sum()
    assert dp[P // 2 - 1] == pytest.approx(expected, rel=1e-12)


def test_first_dips_find_a_period_known_by_construction():
    """Shared code (section comment): two channels of periods 17.25 and 31 samples (the
    fractional one between samples), a third constant: first_dips of d' below 0.2 gives
    17.25 within a quarter sample (the parabola's vertex) and 31 within 0.05, not their
    multiples; the constant channel has no dip. window_periods keeps a dip only within
    the tolerance of the fallback."""
    n = 200
    t = np.arange(n)
    s = np.c_[np.sin(2 * math.pi * t / 17.25), np.cos(2 * math.pi * t / 31.0), np.ones(n)]
    dp = cumulative_mean_normalized_difference(s, 1 << (2 * n - 1).bit_length())
    found, lag = first_dips(dp, 5, 120, 0.2)
    assert list(found) == [True, True, False]
    assert abs(lag[0] - 17.25) < 0.25 and abs(lag[1] - 31.0) < 0.05
    lags = WindowLags(WindowReadout(min_overlap=1.0), 0.04, n, TWO_PI / 12.0, TWO_PI / 0.2)
    periods = window_periods(s, np.array([17.25, 50.0, 5.0]) * 0.04, lags, WindowReadout(),
                             0.04)  # fmt: skip
    assert abs(periods[0] / 0.04 - 17.25) < 0.25  # within 25 % of its fallback: kept
    assert periods[1] == pytest.approx(50.0 * 0.04) and periods[2] == pytest.approx(0.2)
