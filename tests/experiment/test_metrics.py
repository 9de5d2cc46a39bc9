"""The summary's "learned" per demonstration and its reasons, on logs written by hand (a
release before autonomy, autonomy by or after the release, a log cut in the teaching), and
the demonstrated period as the mean of the last three cycles."""

import math

import numpy as np
import pytest

from drake_vic.experiment import metrics
from drake_vic.experiment.metrics import learning_outcome
from drake_vic.experiment.scenario import (
    DemonstrationConfig,
    HumanConfig,
    Scenario,
    build_timeline,
    controller_profile,
)

DT = 0.002


def _scenario(cycles=1.0, **demo):
    d = DemonstrationConfig(name="short", shape="line", surface="table", center=[0.3, 0.0],
                            size=[0.12], period=4.0, cycles=cycles, autonomous_duration=6.0,
                            **demo)
    return Scenario(standstill=1.0, demonstrations=[d], controller=controller_profile("default"))


def _log(timeline, gamma, period=4.0, xi=0.0, desired_offset=0.0, speed=0.1, end=None):
    """A log at 2 ms: the TCP moving along x at ``speed`` [m/s] (still after the release),
    the DMP ``desired_offset`` [m] beside it in y (across the motion: off the path, which the
    default profile's timing tolerance does not count less); ``gamma``, ``period`` and
    ``xi`` are functions of time (or numbers)."""
    end = timeline.duration if end is None else end
    t = np.arange(0.0, end, DT)
    release = timeline.releases[0]
    def ev(v):
        return np.array([v(s) for s in t]) if callable(v) else np.full(t.size, float(v))

    moving = t < release
    x = np.where(moving, 0.3 + 0.05 * np.sin(speed / 0.05 * t), 0.3 + 0.05 * math.sin(
        speed / 0.05 * release))
    # after the release the TCP creeps 3 mm along y over the autonomous phase (by hand: the
    # largest distance from where it was let go is 3.0 mm)
    y = np.where(moving, 0.0, 0.003 * (t - release) / (timeline.duration - release))
    q_down = [0.0, 1.0, 0.0, 0.0]
    pose = np.column_stack([x, y, np.full(t.size, 0.2), np.tile(q_down, (t.size, 1))])
    desired = pose.copy()
    desired[:, 1] += desired_offset
    vx = np.where(moving, speed * np.cos(speed / 0.05 * t), 0.0)
    twist = np.column_stack([vx, np.zeros((t.size, 5))])
    return {"t": t, "autonomy": ev(gamma), "period": ev(period), "pose": pose,
            "pose_desired": desired, "twist": twist, "tank_power_filtered": ev(xi),
            "stiffness": np.tile([1.0, 1.0, 1.0, 0.001, 0.001, 0.001], (t.size, 1))}


def test_released_before_autonomy_says_why():
    s = _scenario()
    tl = build_timeline(s)  # grasp 1, path 4, release 8, alone until 14
    release = tl.releases[0]
    assert release == 8.0
    # the period estimate swings between 3.3 and 5.4 s over the last period; the person
    # pumps 1.5 W into the tank (above xi_min + 1/nu2 where gamma falls)
    log = _log(tl, gamma=0.0, period=lambda s: 4.35 + 1.05 * math.sin(s), xi=1.5)
    out = learning_outcome(log, s, tl, 0)
    assert out["learned"] is False and out["autonomous_at_release"] is False
    assert out["gamma_at_release"] == 0.0
    reasons = out["not_learned_reasons"]
    assert reasons[0] == "gamma 0.00 below 0.95 at release"
    assert any(r.startswith("period not settled: the estimate ran from 3.30 to 5.40 s")
               for r in reasons), reasons
    # at the release (t = 7.998 s): 4.35 + 1.05 sin(7.998) = 5.39 s, 35 % off 4 s
    assert any(r.startswith("period estimate 5.39 s at release, 35 % off the demonstrated "
                            "4.00 s") for r in reasons), reasons
    assert any(r.startswith("the person still pushing") for r in reasons), reasons
    after = out["after_release"]
    assert after["gamma_max"] == 0.0
    assert after["stiffness_median_N_per_m"] == 1.0
    assert after["tcp_max_distance_from_release_mm"] == pytest.approx(3.0, abs=0.01)
    assert after["tcp_distance_from_release_at_end_mm"] == pytest.approx(3.0, abs=0.01)
    # the hand let go at the end of its 0.5 s ramp-out (8.5 s); by 10.5 s the creep of
    # 3 mm over 6 s moved it 1.0 mm
    assert s.operator.ramp_time == 0.5
    assert after["tcp_moved_in_2s_after_let_go_mm"] == pytest.approx(1.0, abs=0.01)
    # a robot that goes 2 mm out and comes back within those 2 s (peak at 9.5 s) went 2 mm
    t = log["t"]
    log["pose"][:, 1] = np.where(t >= release, 0.002 * np.maximum(0.0, 1.0 - np.abs(t - 9.5)),
                                 0.0)
    after = learning_outcome(log, s, tl, 0)["after_release"]
    assert after["tcp_moved_in_2s_after_let_go_mm"] == pytest.approx(2.0, abs=0.01)


def test_a_far_learned_path_or_an_early_release_are_named():
    s = _scenario()
    tl = build_timeline(s)
    # 6 cm from the hand, across its motion: nu1 |x_tilde|^2 = 4500 x 0.0036 = 16 > 1, gamma
    # falls
    out = learning_outcome(_log(tl, gamma=0.0, desired_offset=0.06), s, tl, 0)
    assert any(r.startswith("the learned path still off the hand's: 60 mm")
               for r in out["not_learned_reasons"]), out
    # nothing against it, gamma rising from 0.3 to 0.8 over the last period: too early
    out = learning_outcome(_log(tl, gamma=lambda t: min(0.3 + 0.125 * max(t - 4.0, 0.0), 0.8)),
                           s, tl, 0)
    assert out["not_learned_reasons"][-1] == ("released too early: gamma was still rising "
                                              "(0.30 to 0.80 over the last demonstrated period)")
    assert len(out["not_learned_reasons"]) == 2  # gamma, and that (the period was steady)


def test_autonomous_by_or_after_the_release_is_learned():
    s = _scenario()
    tl = build_timeline(s)
    out = learning_outcome(_log(tl, gamma=lambda t: 1.0 if t > 7.0 else 0.0), s, tl, 0)
    assert out["learned"] is True and out["autonomous_at_release"] is True
    assert out["not_learned_reasons"] == []
    out = learning_outcome(_log(tl, gamma=lambda t: 0.96 if t > 10.0 else 0.5), s, tl, 0)
    assert out["learned"] is True and out["autonomous_at_release"] is False
    assert out["gamma_at_release"] == 0.5


def test_a_log_that_ends_in_the_teaching_does_not_say():
    s = _scenario()
    tl = build_timeline(s)
    out = learning_outcome(_log(tl, gamma=1.0, end=6.0), s, tl, 0)
    assert out["learned"] is None
    assert out["learned_note"] == "not released yet (the log ends in the teaching)"


def test_demonstrated_period_is_the_mean_of_the_last_three_cycles():
    s = _scenario(cycles=5.0, human=HumanConfig(period_jitter=0.05, period_drift=0.1, seed=1))
    tl = build_timeline(s)
    periods = tl.cycle_periods[0]
    assert len(periods) == 5 and len(set(periods)) == 5
    assert tl.demonstrated_period(0) == pytest.approx(np.mean(periods[2:]), rel=1e-15)
    exact = build_timeline(_scenario(cycles=5.0))
    assert exact.demonstrated_period(0) == 4.0 and exact.cycle_periods == [[4.0] * 5]


# --- issue 14's figures: from the first stroke, at the release, the executed path -------


def test_teaching_figures_from_the_first_stroke_by_hand():
    s = _scenario(cycles=5.0)
    tl = build_timeline(s)
    seg = tl.segments[0]
    t = np.arange(0.0, tl.duration, DT)
    stroke, release = seg.path_start_time, seg.release_time  # 4 s, 24 s
    gamma = np.where(t >= stroke + 9.0, 1.0, 0.0)  # autonomous 9 s = 2.25 periods in
    period = np.where(t < release - 1.0, 4.0, 4.1)  # 4.1 s at the release: +2.5 %
    channel = np.zeros(len(t))
    channel[(t > stroke + 1.0) & (t < stroke + 2.0)] = 1  # in the first two periods: free
    channel[(t > stroke + 12.0)] = 2  # one change after them
    log = {"t": t, "autonomy": gamma, "period": period, "selected_channel": channel}
    out = metrics.teaching_figures(log, tl, 0)
    assert out["time_stroke_to_autonomy_s"] == pytest.approx(9.0, abs=DT)
    assert out["periods_stroke_to_autonomy"] == pytest.approx(9.0 / 4.0, abs=DT)
    assert out["period_last_three_cycles_s"] == 4.0
    assert out["period_error_at_release_pct"] == pytest.approx(2.5)
    assert out["channel_changes_after_two_periods"] == 1
    assert out["channel_at_release"] == 2


@pytest.mark.parametrize("drift", [0.0, 0.2])
def test_a_pause_is_not_a_cycle_in_the_teaching_figures(drift):
    # 5 cycles from 4 s, drifting to 4 (1 + drift) (T_k = 4 (1 + drift k / 4)), with a
    # 1.5 s pause at the first stroke end of cycle 1 (phase 1.25): the hand's own periods
    # are T_k, the pause not in them; autonomous 9 s after the first stroke, the hand has
    # shown 1 + (9 - 1.5 - 4) / T_1 cycles (to the drift's smoothing, ~0.01 s), not 9 / 4;
    # of the cycles completed by then only the first (4 s; the second ends at 4 + T_1 +
    # 1.5 > 9 s, where the periods alone would end it at 4 + T_1 < 9 s with the drift);
    # the last three cycles' mean (T_2 + T_3 + T_4) / 3 against the 4.2 s estimate
    s = _scenario(cycles=5.0, human=HumanConfig(period_drift=drift, hesitation_cycle=1,
                                                hesitation_duration=1.5))
    tl = build_timeline(s)
    seg = tl.segments[0]
    stroke, release = seg.path_start_time, seg.release_time
    T = [4.0 * (1.0 + drift * k / 4.0) for k in range(5)]
    assert release - stroke == pytest.approx(sum(T) + 1.5, abs=1e-9)
    assert tl.cycle_periods[0] == pytest.approx(T, abs=1e-9)
    t = np.arange(0.0, tl.duration, DT)
    gamma = np.where(t >= stroke + 9.0, 1.0, 0.0)
    log = {"t": t, "autonomy": gamma, "period": np.full(len(t), 4.2),
           "selected_channel": np.zeros(len(t))}
    out = metrics.teaching_figures(log, tl, 0)
    assert out["periods_stroke_to_autonomy"] == pytest.approx(1.0 + 3.5 / T[1], abs=0.005)
    last_three = sum(T[2:]) / 3.0
    assert out["period_last_three_cycles_s"] == pytest.approx(last_three, abs=1e-9)
    assert out["period_error_at_release_pct"] == pytest.approx(
        100.0 * (4.2 - last_three) / last_three, abs=1e-6)
    assert out["period_last_three_before_autonomy_s"] == pytest.approx(4.0, abs=1e-9)


def test_the_last_cycles_windows_count_a_pause_in_their_time():
    # the windows of "the last n taught cycles" (the path compared with, the last period
    # before the release) are their time, a pause in it counted: 5 cycles of 4 s with a
    # 1.5 s pause in cycle 3 (by hand: the last three 4 + 5.5 + 4 s, the last two 9.5 s)
    s = _scenario(cycles=5.0, human=HumanConfig(hesitation_cycle=3, hesitation_duration=1.5))
    tl = build_timeline(s)
    seg = tl.segments[0]
    assert metrics._last_cycles_span(seg, 5, 3) == pytest.approx(13.5, abs=1e-9)
    assert metrics._last_cycles_span(seg, 5, 1) == pytest.approx(4.0, abs=1e-9)
    assert metrics._last_cycles_span(seg, 5, 2) == pytest.approx(9.5, abs=1e-9)


def test_release_figures_are_not_measured_where_the_log_ends_before_the_release():
    s = _scenario(cycles=5.0)
    tl = build_timeline(s)  # stroke at 4 s, release at 24 s
    for end, measured in ((10.0, False), (24.0, True)):
        t = np.arange(0.0, end + DT / 2, DT)
        log = {"t": t, "autonomy": np.zeros(len(t)), "period": np.full(len(t), 4.1),
               "selected_channel": np.zeros(len(t))}
        out = metrics.teaching_figures(log, tl, 0)
        assert ("period_error_at_release_pct" in out) is measured
        assert ("channel_changes_after_two_periods" in out) is measured
        if measured:  # by hand: 4.1 against the cycles' 4 s
            assert out["period_error_at_release_pct"] == pytest.approx(2.5)
            assert out["channel_changes_after_two_periods"] == 0


def test_path_distance_in_the_surface_plane_by_hand():
    # taught: a 5 cm circle in the xy plane at 4 s per turn, tool pointing down (TCP z =
    # -world z); executed: a circle 2 mm larger and 5 mm higher (out of the plane: not
    # counted) -> 2 mm RMS, up to the sagitta of the 10 ms polyline (1.5e-3 mm here)
    s = _scenario(cycles=5.0)
    tl = build_timeline(s)
    seg = tl.segments[0]
    t = np.arange(0.0, tl.duration, DT)
    w = 2.0 * math.pi / 4.0
    r = np.where(t < seg.release_time, 0.05, 0.052)
    z = np.where(t < seg.release_time, 0.2, 0.205)
    pose = np.zeros((len(t), 7))
    pose[:, 0], pose[:, 1], pose[:, 2] = r * np.cos(w * t), r * np.sin(w * t), z
    pose[:, 4] = 1.0  # q = (0, 1, 0, 0): half a turn about x
    log = {"t": t, "pose": pose}
    executed = t >= seg.release_time
    assert metrics.path_distance_rms(log, tl, 0, executed) == pytest.approx(0.002, abs=1e-5)


def test_period_error_at_autonomy_against_the_cycles_before_it():
    # cycles of 4.0, 4.2, 4.4, 4.6, 4.8 s from the stroke at 4 s (a drift): gamma reaches
    # 0.95 at 4 + 4.0 + 4.2 + 4.4 + 1 = 17.6 s, after three complete cycles (mean 4.2 s);
    # the estimate then reads 4.284 s: +2 %
    s = _scenario(cycles=5.0)
    tl = build_timeline(s)
    tl.cycle_periods[0] = [4.0, 4.2, 4.4, 4.6, 4.8]
    stroke = tl.segments[0].path_start_time
    t = np.arange(0.0, tl.duration, DT)
    gamma = np.where(t >= stroke + 13.6, 1.0, 0.0)
    log = {"t": t, "autonomy": gamma, "period": np.full(len(t), 4.284)}
    out = metrics.teaching_figures(log, tl, 0)
    assert out["period_last_three_before_autonomy_s"] == pytest.approx(4.2)
    assert out["period_error_at_autonomy_pct"] == pytest.approx(2.0)
