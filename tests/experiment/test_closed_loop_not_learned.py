"""Closed loop: the person lets go after one period of the edge line, long before the robot
became autonomous. The summary says per phase that it did not learn and why, the progress
line and the printed summary say it in words, and the robot stays compliant where it was
let go (the paper: gamma = 0 is "to stand still waiting for a new demonstration")."""

import json

import numpy as np
import pytest

from drake_vic.cli import main

# the shipped edge scenario, taught for one period instead of six (its first 9 s are the
# edge scenario's, bitwise: the release at 2 + 3 + 4 = 9 s changes nothing before it)
SCENARIO = """\
name: edge-one-cycle
description: "the edge line taught for one period only: too short to learn"
standstill: 2.0
demonstrations:
  - name: edge
    shape: line
    surface: table
    center: [0.47, -0.06]
    size: [0.12]
    direction_deg: 90.0
    period: 4.0
    cycles: 1
    press_depth: 0.015
    autonomous_duration: 12.0
"""


@pytest.fixture(scope="module")
def one_cycle_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("one-cycle")
    scenario = folder / "edge-one-cycle.yaml"
    scenario.write_text(SCENARIO)
    out = folder / "run"
    capture = pytest.MonkeyPatch()
    import io
    import sys

    stdout, stderr = io.StringIO(), io.StringIO()
    capture.setattr(sys, "stdout", stdout)
    capture.setattr(sys, "stderr", stderr)
    try:
        code = main(["run", str(scenario), "--out", str(out), "--no-figure"])
    finally:
        capture.undo()
    (out / "stdout.txt").write_text(stdout.getvalue())
    (out / "stderr.txt").write_text(stderr.getvalue())
    return code, out


def check_run(out) -> None:
    """The checks, on a run's folder (so they can be read again from a kept run)."""
    summary = json.loads((out / "summary.json").read_text())
    stdout, stderr = (out / "stdout.txt").read_text(), (out / "stderr.txt").read_text()
    phases = {p["name"]: p for p in summary["phases"]}
    teach, auto = phases["teach:edge"], phases["auto:edge"]
    for p in (teach, auto):
        assert p["learned"] is False, p
        assert p["autonomous_at_release"] is False
        assert p["not_learned_reasons"][0].startswith("gamma 0.0"), p["not_learned_reasons"]
        assert p["not_learned_reasons"][0].endswith("below 0.95 at release")
        assert len(p["not_learned_reasons"]) >= 2  # and at least one cause
        # one period of strokes: the fundamental selector (default profile) needs two
        assert p["not_learned_reasons"][-1].startswith("no task period"), p
    assert teach["demonstrated_periods_s"] == [4.0]
    assert auto["time_release_to_autonomy_s"] is None
    # in words: the progress line while alone, and the printed summary
    assert "NOT LEARNED: let go before autonomy; the robot stays compliant" in stderr
    assert "NOT LEARNED: gamma 0.0" in stdout
    # compliant: gamma stays low, the stiffness at K_min (1 N/m)
    after = auto["after_release"]
    assert after["gamma_max"] < 0.1
    assert after["stiffness_median_N_per_m"] < 5.0
    log = np.load(out / "log.npz")
    t, gamma, p = log["t"], log["autonomy"], log["pose"][:, :3]
    assert np.all(gamma[t >= 9.0] < 0.95)
    # let go mid-stroke at ~9 cm/s: the hand's 0.5 s ramp-out still carries it on (28.3 mm
    # from where the release began, measured), then the damping to the world stops it where
    # the hand let go: 0.57 mm in the next 2 s, measured (without it the robot glided on to
    # about the stroke's end, 59 mm). Not back towards the start pose, 35 cm away
    assert after["tcp_max_distance_from_release_mm"] < 100.0
    assert after["tcp_moved_in_2s_after_let_go_mm"] < 10.0
    # and then stands still, waiting: over the last 6 s within 5 mm of where it stopped
    rest = p[t >= t[-1] - 6.0]
    assert 1e3 * np.max(np.linalg.norm(rest - rest[0], axis=1)) < 5.0


@pytest.mark.slow  # a 21 s closed loop: in the slow suite (CI runs it)
def test_release_before_autonomy_is_reported_and_the_robot_stays_compliant(one_cycle_run):
    code, out = one_cycle_run
    assert code == 0
    check_run(out)
