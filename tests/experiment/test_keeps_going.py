"""Closed loop, default profile (slow: a 64 s run): ``people-keeps-going``, a person who keeps
guiding the autonomous robot for 8 more cycles, 12 % slower by the end, then lets go. The
issue's figures: alone after the release for at least 90 % of the phase, at the person's
latest timing (the period within 2 % of the mean of their last three cycles), no tank or
power violation (recomputed from the log). Before the timing follower: gamma fell 1.5 s
before the release (the person, 42 mm and 18 N off the robot, took the autonomy back) and the
robot was left compliant, its period 7 % off (docs/design/keeps_going.md)."""

import pytest

from drake_vic.experiment.run import run_scenario
from drake_vic.experiment.scenario import load_scenario


@pytest.mark.slow
def test_a_person_who_keeps_going_leaves_the_robot_running_at_their_latest_timing():
    result = run_scenario(load_scenario("people-keeps-going"))
    assert result.complete, result.reason
    s = result.summary
    teach = next(p for p in s["phases"] if p["kind"] == "teach")
    auto = next(p for p in s["phases"] if p["kind"] == "autonomous")
    assert teach["released_on_takeover"] is False  # they kept going for all 11 cycles
    assert len(teach["demonstrated_periods_s"]) == 11
    last_three = sum(teach["demonstrated_periods_s"][-3:]) / 3.0
    assert last_three > 1.05 * 3.8  # their timing did drift
    assert auto["autonomous_fraction"] >= 0.9
    assert abs(auto["period_error_pct"]) <= 2.0
    assert auto["period_demonstrated_s"] == pytest.approx(last_three, rel=1e-3)
    assert s["constraint_violations"]["tank_below_T_min"] == 0
    assert s["constraint_violations"]["power_below_rho"] == 0
