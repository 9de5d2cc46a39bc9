"""The timing follower (drake_vic.control.timing_follower): the lead along the motion by hand,
and the loop's arithmetic on constant inputs (each value worked out from the module's
equations, not from a run of the code)."""

import math

import numpy as np
import pytest

from drake_vic.control.timing_follower import TimingFollower, TimingFollowerConfig, lead_time

DT = 0.002
T = 4.0  # s, the AFO's period input
V = 0.1  # m/s along base x, the desired speed
IDENTITY = [1.0, 0.0, 0.0, 0.0]


def test_lead_time_by_hand():
    # 1 cm ahead along a 0.1 m/s motion: 0.001 / (0.01 + 0.01^2) s
    lead = lead_time([0.01, 0.0, 0.0] + IDENTITY, [0.0] * 3 + IDENTITY,
                     [V, 0.0, 0.0, 0.0, 0.0, 0.0], 0.01, 0.1)
    assert lead == pytest.approx(0.001 / 0.0101, rel=1e-12)
    # across the motion: no lead
    assert lead_time([0.0, 0.01, 0.0] + IDENTITY, [0.0] * 3 + IDENTITY,
                     [V, 0.0, 0.0, 0.0, 0.0, 0.0], 0.01, 0.1) == 0.0
    # 0.1 rad ahead about z along a 1 rad/s turn, at a 0.1 m lever: 0.01 * 0.1 / (0.01 +
    # 0.01^2) s, the same
    half = 0.05
    ahead = [math.cos(half), 0.0, 0.0, math.sin(half)]
    lead = lead_time([0.0] * 3 + ahead, [0.0] * 3 + IDENTITY, [0.0] * 5 + [1.0], 0.01, 0.1)
    assert lead == pytest.approx(0.001 / 0.0101, rel=1e-9)


class Follower:
    """A TimingFollower on fixed inputs, stepped by forced discrete updates."""

    def __init__(self, lead_s: float, gamma: float = 1.0, **config):
        self.config = TimingFollowerConfig(enabled=True, **config)
        self.system = TimingFollower(self.config, time_step=DT)
        self.context = self.system.CreateDefaultContext()
        # the measured pose lead_s ahead along the 0.1 m/s desired motion
        ahead = lead_s * (V * V + self.config.min_speed ** 2) / V
        fix = self.system.GetInputPort
        fix("period").FixValue(self.context, [T])
        fix("pose_measured").FixValue(self.context, [ahead, 0.0, 0.0] + IDENTITY)
        fix("pose_desired").FixValue(self.context, [0.0] * 3 + IDENTITY)
        fix("twist_desired").FixValue(self.context, [V, 0.0, 0.0, 0.0, 0.0, 0.0])
        fix("autonomy").FixValue(self.context, [gamma])

    def state(self) -> np.ndarray:
        return self.context.get_discrete_state(0).value().copy()

    def set_state(self, s: float, lbar: float, rate: float, alone: float = 100.0) -> None:
        self.context.SetDiscreteState(0, [s, lbar, rate, alone])

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            x = self.system.EvalUniquePeriodicDiscreteUpdate(self.context)
            self.context.SetDiscreteState(0, x.get_vector(0).value().copy())

    def period(self) -> float:
        return self.system.GetOutputPort("period_followed").Eval(self.context)[0]


def test_a_steady_lead_beyond_the_deadband_speeds_the_period_up_by_hand():
    cfg = TimingFollowerConfig()
    lam = 0.02  # periods of lead: 80 ms at 4 s
    f = Follower(lam * T)
    f.set_state(0.0, lam, 1.0)  # the low-pass settled: it stays at lam
    n = 500  # 1 s
    f.step(n)
    s, lbar, rate, _ = f.state()
    u = lam - cfg.deadband
    assert lbar == pytest.approx(lam, rel=1e-12)
    # ds/dt = k_i u / T for 1 s; rate = 1 + s + k_p u
    assert s == pytest.approx(cfg.integral_gain * u / T * n * DT, rel=1e-9)
    assert rate == pytest.approx(1.0 + s + cfg.proportional_gain * u, rel=1e-12)
    assert f.period() == pytest.approx(T / rate, rel=1e-15)  # ahead: a shorter period


def test_a_lead_behind_slows_it_down_and_the_rate_is_bounded():
    cfg = TimingFollowerConfig()
    f = Follower(-0.05 * T)
    f.step(int(60.0 / DT))  # a minute behind by 5 % of a period
    s, _, rate, _ = f.state()
    assert s == pytest.approx(-cfg.max_rate_change)
    assert rate == pytest.approx(1.0 - cfg.max_rate_change)
    assert f.period() == pytest.approx(T / (1.0 - cfg.max_rate_change))


def test_within_the_deadband_nothing_changes():
    f = Follower(0.004 * T)  # under the 0.005-period deadband
    f.step(int(5.0 / DT))
    s, lbar, rate, _ = f.state()
    assert (s, rate) == (0.0, 1.0)
    assert 0.0 < lbar <= 0.004
    assert f.period() == T  # bitwise the AFO's


def test_below_the_takeover_level_it_resets_and_passes_the_period_through():
    f = Follower(0.05 * T, gamma=0.9)
    f.set_state(0.1, 0.03, 1.2)
    f.step()
    assert list(f.state()) == [0.0, 0.0, 1.0, 0.0]
    assert f.period() == T
    assert f.system.GetOutputPort("period_estimate").Eval(f.context)[0] == T


def test_a_non_finite_pose_holds_the_state():
    f = Follower(0.02 * T)
    f.set_state(0.01, 0.02, 1.1)
    f.system.GetInputPort("pose_measured").FixValue(f.context, [np.nan] * 7)
    f.step()
    assert list(f.state()) == [0.01, 0.02, 1.1, 100.0]


def test_the_loop_waits_a_period_alone_before_it_acts():
    cfg = TimingFollowerConfig()
    f = Follower(0.05 * T)  # well beyond the deadband, from the takeover on
    n = int(round(cfg.settle_periods * T / DT)) - 1
    f.step(n)  # just under settle_periods alone: the lead low-passed, the rate untouched
    s, lbar, rate, alone = f.state()
    assert (s, rate) == (0.0, 1.0) and lbar > 0.04
    assert alone == pytest.approx(n * DT)
    f.step(2)
    assert f.state()[2] > 1.0  # then it acts


def test_the_follower_needs_the_friction_lead():
    from drake_vic.config_util import ConfigError
    from drake_vic.control.controller import controller_profile

    config = controller_profile("default")
    config.validate()  # both on
    config.friction_lead.enabled = False
    with pytest.raises(ConfigError, match="controller.timing_follower.enabled.*friction_lead"):
        config.validate()
