"""Closed loop, default profile: the person teaches one period of the edge line (too short to
learn) and lets go mid-stroke, at ~9 cm/s; the robot, compliant, stays where it was let go;
then a 15 N, 0.5 s push on its handle moves it a bounded distance.

By hand: the compliant TCP is a damped mass, ``D`` its damping to the world (27.5 N s/m,
``fdcc.compliant_damping``), the paper's at ``K_min`` (1.4) and FDCC's velocity damping
(~2.6 N s/m), ~31.5 N s/m on ~1.3 kg: let go at ``v`` it glides at most ``m v / D`` (9 cm/s:
~4 mm; the hand's ramp-out slows it first: measured 0.57 mm, where without it it glided
17.8 mm in those 2 s); an impulse ``J`` moves it at most ``J / D`` (7.5 N s: 24 cm; the sponge's friction on
the table takes some of it: measured 16.9 cm, 48.5 cm without)."""

import numpy as np
import pytest

from drake_vic import load_scenario, run_scenario
from test_closed_loop_not_learned import SCENARIO as ONE_CYCLE

RELEASE = 2.0 + 3.0 + 4.0  # standstill, the approach, one 4 s period: the hand lets go
RAMP = 0.5  # s: the hand's ramp-out; it no longer touches the robot at RELEASE + RAMP
PUSH = 3.0  # s after the release

# the one-cycle edge of test_closed_loop_not_learned (its first 9 s, bitwise), 7 s alone,
# and a push
SCENARIO = (ONE_CYCLE.replace("name: edge-one-cycle", "name: edge-let-go-and-pushed")
            .replace("autonomous_duration: 12.0", "autonomous_duration: 7.0") + f"""\
pushes:
  - after_demonstration: 0
    start: {PUSH}
    duration: 0.5
    wrench: [0.0, -15.0, 0.0, 0.0, 0.0, 0.0]
""")


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = tmp_path_factory.mktemp("let-go") / "edge-let-go-and-pushed.yaml"
    path.write_text(SCENARIO)
    scenario = load_scenario(path)
    assert scenario.operator.ramp_time == RAMP
    return run_scenario(scenario)


def after_release(run) -> dict:
    return next(p for p in run.summary["phases"] if p["name"] == "auto:edge")


def test_the_robot_stays_where_it_was_let_go(run):
    phase = after_release(run)
    after = phase["after_release"]
    assert phase["learned"] is False
    assert after["gamma_max"] < 0.1 and after["stiffness_median_N_per_m"] < 5.0
    # at most 1 cm in the 2 s after the hand let go (at most ~4 mm by hand)
    assert after["tcp_moved_in_2s_after_let_go_mm"] < 10.0, after
    t, p = run.log["t"], run.log["pose"][:, :3]
    let_go = p[np.searchsorted(t, RELEASE + RAMP)]
    before_push = (t >= RELEASE + RAMP) & (t < RELEASE + PUSH)
    assert 1e3 * np.max(np.linalg.norm(p[before_push] - let_go, axis=1)) < 10.0


def test_a_push_moves_the_compliant_robot_at_most_25_cm(run):
    t, p = run.log["t"], run.log["pose"][:, :3]
    at_push = p[np.searchsorted(t, RELEASE + PUSH)]
    after = t >= RELEASE + PUSH
    t, moved = t[after], p[after] - at_push
    travel = np.linalg.norm(moved, axis=1)
    assert travel.max() <= 0.25, (travel.max(), travel[-1])
    assert travel.max() > 0.05  # it was pushed: compliant, not stiff
    # along the push (world -y; the log is in the ceiling-mounted robot's base frame)
    assert abs(moved[-1, 1]) > 0.9 * travel[-1]
    # and stopped: the last second moved less than 5 mm
    last = t >= t[-1] - 1.0
    assert np.linalg.norm(moved[last][-1] - moved[last][0]) < 0.005
