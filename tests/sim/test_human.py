"""The human-like timing of a demonstration: periods that vary and drift, a phase that stays
continuous (and a speed without steps) across cycle boundaries, the rests at the stroke ends,
the hesitation, the size variability; each against values worked out by hand or measured
from the phase itself."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.sim.human import HandTiming, HumanConfig


def _phases(timing, taus):
    return np.array([timing.phase(t) for t in taus])


def test_defaults_are_off():
    assert not HumanConfig().active
    assert not HumanConfig(seed=7, hesitation_cycle=2).active  # a pause of 0 s is none
    assert HumanConfig(hesitation_cycle=1, hesitation_duration=0.5).active
    assert HumanConfig(period_drift=-0.1).active


def test_exact_timing_is_tau_over_T():
    timing = HandTiming(4.0, 3.0, HumanConfig())
    for tau in (0.0, 0.3, 3.99, 4.0, 7.1, 11.9, 15.0):
        assert timing.phase(tau) == pytest.approx(tau / 4.0, abs=1e-14)
        assert timing.path_phase(timing.phase(tau)) == timing.phase(tau)
        assert timing.amplitude(timing.phase(tau)) == 1.0
    assert timing.cycle_periods() == [4.0, 4.0, 4.0]
    assert timing.duration == 12.0


def test_drift_is_linear_from_the_first_to_the_last_cycle():
    # 5 cycles, drift +10 %: T_k = 4 (1 + 0.1 k / 4) = 4.0, 4.1, 4.2, 4.3, 4.4
    timing = HandTiming(4.0, 5.0, HumanConfig(period_drift=0.1))
    np.testing.assert_allclose(timing.cycle_periods(), [4.0, 4.1, 4.2, 4.3, 4.4], rtol=1e-14)
    assert timing.duration == pytest.approx(21.0, rel=1e-14)
    # a fractional demonstration ends at the phase it names, 4.5 cycles: half of the last
    # cycle, u = 1/2, with its boundary term (B_4 - T_4) u (1 - u)^3 = (4.35 - 4.4) / 16
    half = HandTiming(4.0, 4.5, HumanConfig(period_drift=0.1))
    assert half.duration == pytest.approx(4.0 + 4.1 + 4.2 + 4.3 + 0.5 * 4.4 - 0.05 / 16,
                                          rel=1e-14)
    assert len(half.cycle_periods()) == 4


def test_jitter_is_seeded_and_has_the_relative_std_asked_for():
    a = HandTiming(5.0, 4000.0, HumanConfig(period_jitter=0.05, seed=11))
    b = HandTiming(5.0, 4000.0, HumanConfig(period_jitter=0.05, seed=11))
    c = HandTiming(5.0, 4000.0, HumanConfig(period_jitter=0.05, seed=12))
    np.testing.assert_array_equal(a.T, b.T)
    assert not np.array_equal(a.T, c.T)
    rel = a.T / 5.0 - 1.0
    assert np.std(rel) == pytest.approx(0.05, rel=0.05)  # 4000 draws: std within 5 %
    assert abs(np.mean(rel)) < 0.005
    # switching the size variability on leaves the periods as they were (separate streams)
    d = HandTiming(5.0, 4000.0, HumanConfig(period_jitter=0.05, amplitude_jitter=0.1, seed=11))
    np.testing.assert_array_equal(a.T, d.T)
    assert np.std(d.A - 1.0) == pytest.approx(0.1, rel=0.05)


def test_period_and_amplitude_draws_are_uncorrelated():
    # The periods and the sizes come from separate streams: over 10 seeds of 1000 cycles the
    # correlation of each cycle's relative period deviation with its size deviation is
    # ~N(0, 1/sqrt(n)), std 0.01 pooled over 10000 draws (0.032 per seed); one stream for
    # both gives 1.0. Margins: 0.08 pooled, 0.2 per seed (over 6 std).
    rel_T, rel_A = [], []
    for seed in range(10):
        timing = HandTiming(5.0, 1000.0, HumanConfig(period_jitter=0.05, amplitude_jitter=0.1,
                                                     seed=seed))
        dT, dA = timing.T / 5.0 - 1.0, timing.A[:-1] - 1.0
        assert abs(np.corrcoef(dT, dA)[0, 1]) < 0.2
        rel_T.append(dT)
        rel_A.append(dA)
    assert abs(np.corrcoef(np.concatenate(rel_T), np.concatenate(rel_A))[0, 1]) < 0.08


def test_phase_is_the_inverse_of_the_time_of_phase():
    timing = HandTiming(3.0, 6.0, HumanConfig(period_jitter=0.08, period_drift=-0.2, seed=3))
    for phi in np.linspace(0.0, 7.5, 301):
        assert timing.phase(timing.time_of_phase(phi)) == pytest.approx(phi, abs=1e-12)
    # each cycle lasts exactly its drawn period
    np.testing.assert_allclose(timing.cycle_periods(), timing.T, rtol=1e-13)


def test_phase_and_speed_are_continuous_across_cycle_boundaries():
    # strong variability: the periods change by over 10 % from one cycle to the next
    timing = HandTiming(2.0, 8.0, HumanConfig(period_jitter=0.1, seed=5))
    assert np.max(np.abs(np.diff(timing.T))) > 0.2
    h = 1e-6
    for k in range(1, 8):
        t_k = timing.time_of_phase(float(k))
        # the phase is continuous (no jump of the hand) ...
        assert timing.phase(t_k - 1e-12) == pytest.approx(k, abs=1e-9)
        # ... and so is its rate: dphi/dtau = 1 / B_k from both sides (B_k the mean of the
        # two cycles' periods)
        left = (timing.phase(t_k) - timing.phase(t_k - h)) / h
        right = (timing.phase(t_k + h) - timing.phase(t_k)) / h
        B_k = 0.5 * (timing.T[k - 1] + timing.T[k])
        assert left == pytest.approx(1.0 / B_k, rel=1e-4)
        assert right == pytest.approx(1.0 / B_k, rel=1e-4)
    # and it never runs backwards
    assert np.all(np.diff(_phases(timing, np.linspace(0.0, 20.0, 4001))) >= 0.0)


def test_dwell_rests_at_the_stroke_ends_for_the_fraction_asked_for():
    d = 0.3
    timing = HandTiming(4.0, 2.0, HumanConfig(dwell=d))
    taus = np.arange(0.0, 8.0, 1e-3)
    psi = np.array([timing.path_phase(p) for p in _phases(timing, taus)])
    still = np.diff(psi) == 0.0
    assert still.mean() == pytest.approx(d, abs=2e-3)
    # where it rests: the stroke ends k + 1/4 and k + 3/4
    rest_values = np.unique(np.round(psi[1:][still], 12))
    np.testing.assert_allclose(rest_values, [0.25, 0.75, 1.25, 1.75], atol=1e-12)
    # by hand: u = 0.1 of a cycle is before the first rest (which starts at (1 - d)/4 =
    # 0.175), so psi = 0.1 / (1 - d); u = 0.5 is after it, psi = (0.5 - d/2) / (1 - d)
    assert timing.path_phase(0.1) == pytest.approx(0.1 / 0.7, abs=1e-15)
    assert timing.path_phase(0.5) == pytest.approx(0.5, abs=1e-15)
    assert timing.path_phase(0.2) == pytest.approx(0.25, abs=1e-15)  # in the rest
    assert timing.path_phase(1.0) == pytest.approx(1.0, abs=1e-15)
    # the period is unchanged
    assert timing.cycle_periods() == [4.0, 4.0]


def test_hesitation_pauses_at_the_first_stroke_end_of_its_cycle():
    timing = HandTiming(4.0, 4.0, HumanConfig(hesitation_cycle=2, hesitation_duration=1.5))
    # cycle 2 starts at 8 s; its first stroke end (phase 2.25) is at 9 s; paused to 10.5 s
    for tau in (9.0, 9.7, 10.49):
        assert timing.phase(tau) == pytest.approx(2.25, abs=1e-12)
    assert timing.phase(10.5 + 1.0) == pytest.approx(2.5, abs=1e-12)
    # a pause is not a cycle: the hand's own periods are 4 s each, the cycle's time 5.5 s
    assert timing.cycle_periods() == pytest.approx([4.0, 4.0, 4.0, 4.0], abs=1e-12)
    assert timing.time_of_phase(3.0) - timing.time_of_phase(2.0) == pytest.approx(5.5, abs=1e-12)
    assert timing.duration == pytest.approx(17.5, abs=1e-12)


def test_amplitude_is_smooth_and_starts_each_cycle_at_its_draw():
    timing = HandTiming(4.0, 5.0, HumanConfig(amplitude_jitter=0.1, seed=4))
    for k in range(5):
        assert timing.amplitude(float(k)) == pytest.approx(timing.A[k], abs=1e-15)
    # halfway: the mean of the two draws (smoothstep(1/2) = 1/2)
    assert timing.amplitude(1.5) == pytest.approx(0.5 * (timing.A[1] + timing.A[2]), abs=1e-15)
    a = [timing.amplitude(p) for p in np.linspace(0.0, 5.0, 5001)]
    assert np.max(np.abs(np.diff(a))) < 1e-3  # no step


@pytest.mark.parametrize("field, value, allowed", [
    ("period_jitter", 0.3, "[0.0, 0.1]"),
    ("amplitude_jitter", -0.1, "[0.0, 0.2]"),
    ("period_drift", 0.8, "[-0.5, 0.5]"),
    ("dwell", 0.6, "[0.0, 0.5]"),
    ("hesitation_duration", -1.0, "[0.0, 30.0]"),
    ("hesitation_cycle", 5, "0 .. 4"),
    ("hesitation_cycle", -2, "0 .. 4"),
])
def test_bad_values_are_named(field, value, allowed):
    with pytest.raises(ConfigError) as info:
        HumanConfig(**{field: value}).validate("demonstrations[0].human", cycles=5)
    msg = str(info.value)
    assert f"demonstrations[0].human.{field} = {value}" in msg and allowed in msg


def test_clipped_draws_keep_every_period_positive():
    timing = HandTiming(1.5, 20000.0, HumanConfig(period_jitter=0.1, period_drift=-0.5,
                                                   seed=1))
    assert timing.T.min() > 0.0
    assert timing.T.min() >= 1.5 * 0.5 * (1.0 - 0.3) - 1e-12  # drift and the 3-std clip
    assert math.isfinite(timing.duration)
