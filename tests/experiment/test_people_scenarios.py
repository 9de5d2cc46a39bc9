"""The ``people-*`` scenarios (issue 14) as shipped (the default profile, which carries
issue 14's controller), closed loop (slow: ~3 min each): demonstrations as people give
them (jittered, drifting, resting hands; two recorded motions), taught by a person who lets
go a moment after feeling the robot take over.

The issue's figures, each asserted with the issue's own bound (the README's table has the
measured values):

* taught: gamma >= 0.95 by the release or after it, and the period estimated at the
  release within 2 % of the mean of the last three demonstrated cycles (issue: the same;
  measured -1.4 to +1.2 % on the shipped seeds; -3.0 % on the figure-eight with another
  hand seed, README);
* the selected channel changes at most once after the first two periods (issue: once);
* while autonomous: tracking under 2 mm RMS in the surface plane, the executed path within
  3 mm RMS of the hand's last three taught cycles, the contact force median 5 +- 1 N and in
  the 5 +- 5 N band 90 % of the time (issue: the same), no tank or power violation
  (recomputed from the log, :mod:`drake_vic.experiment.passivity`).

The tracking was measured 1.17-1.75 mm (the slow loop the most: the arm's lag behind the
sliding sponge's friction, 1.8 N over the autonomous stiffness; README). The periods to
autonomy are asserted within the issue's 5 from the first stroke: measured 2.2-3.6
(README: the task period is found two periods into the strokes, the DMP catches up the two
periods it was found in, gamma rises in 3.1 s, and while the person teaches their timing is
not held against the learned motion).
"""

import pytest

from drake_vic.experiment.run import run_scenario
from drake_vic.experiment.scenario import load_scenario

# scenario: the most periods from the first stroke to gamma >= 0.95 asserted
PEOPLE = {
    "people-circle": 5.0,
    "people-kidney": 5.0,
    "people-tilt": 5.0,
    "people-line": 5.0,
    "people-slow-loop": 5.0,
    "people-figure8": 5.0,
}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PEOPLE))
def test_people_scenario_is_taught_and_run_alone(name):
    result = run_scenario(load_scenario(name))
    assert result.complete, result.reason
    s = result.summary
    teach = next(p for p in s["phases"] if p["kind"] == "teach")
    auto = next(p for p in s["phases"] if p["kind"] == "autonomous")
    assert s["constraint_violations"]["tank_below_T_min"] == 0  # recomputed from the log
    assert s["constraint_violations"]["power_below_rho"] == 0
    assert teach["channel_changes_after_two_periods"] <= 1
    assert teach["learned"] is True, teach.get("not_learned_reasons")
    assert teach["released_on_takeover"] is True  # the person felt it and let go
    assert teach["periods_stroke_to_autonomy"] <= PEOPLE[name]
    assert abs(teach["period_error_at_release_pct"]) < 2.0
    assert auto["tracking_rms_plane_mm"] < 2.0
    assert auto["path_distance_rms_mm"] < 3.0
    assert 4.0 <= auto["force_median_N"] <= 6.0
    assert auto["force_in_band_fraction"] >= 0.9
