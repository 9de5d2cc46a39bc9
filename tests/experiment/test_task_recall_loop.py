"""The task library in the closed loop: `paper-wiping-recall` (the paper's three tasks taught
into an empty library, then each shown again in another order, 4-6 % off its period, the
circle 1 cm from where it was taught). Issue-independent expectations: a task shown the
first time is learned (nothing to recall); shown again it is recognized as itself within one
period of the first stroke and the robot runs it alone within 1.5 periods (it took 2.2-3.5
learning from zero); the library after the run holds the three, each updated once when it
was taken over again; the tank and power bounds hold."""

import math

import numpy as np
import pytest

from drake_vic.control.task_library import TaskLibrary
from drake_vic.experiment.run import run_scenario
from drake_vic.experiment.scenario import load_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def recall_run():
    scenario = load_scenario("paper-wiping-recall")
    result = run_scenario(scenario, tasks=TaskLibrary())
    assert result.complete, result.reason
    return scenario, result


def _teach(result):
    return {ph["name"].split(":", 1)[1]: ph for ph in result.summary["phases"]
            if ph["kind"] == "teach"}


def test_a_task_shown_again_is_recognized_and_taken_over_sooner(recall_run):
    _, result = recall_run
    teach = _teach(result)
    for name in ("edge", "circle", "tilted"):  # first time: learned, nothing recalled
        assert teach[name]["recalled_task"] is None
        assert teach[name]["periods_stroke_to_autonomy"] > 2.0
    for name in ("edge", "circle", "tilted"):
        again = teach[f"{name}-again"]
        assert again["recalled_task"] == name
        assert again["periods_stroke_to_recall"] <= 1.0
        assert again["periods_stroke_to_autonomy"] <= 1.5
        assert again["periods_stroke_to_autonomy"] < teach[name]["periods_stroke_to_autonomy"]


def test_alone_after_a_recall_as_when_first_learned(recall_run):
    _, result = recall_run
    auto = {ph["name"].split(":", 1)[1]: ph for ph in result.summary["phases"]
            if ph["kind"] == "autonomous"}
    for name in ("edge", "circle", "tilted"):
        first, again = auto[name], auto[f"{name}-again"]
        assert again["tracking_rms_plane_mm"] < 2.0
        assert again["tracking_rms_plane_mm"] < 1.5 * first["tracking_rms_plane_mm"] + 0.2
        assert abs(again["force_median_N"] - 5.0) <= 0.5
        assert abs(again["period_error_pct"]) <= 2.0


def test_the_library_holds_the_three_tasks_and_the_bounds_hold(recall_run):
    _, result = recall_run
    assert result.library.names() == ["edge", "circle", "tilted"]
    stored = {e["name"]: e for e in result.summary["tasks"]["stored"]}
    assert all(stored[n]["new"] and stored[n]["updates_in_run"] == 2 for n in stored)
    for task in result.library:  # taught in this run, taken over twice
        assert task.metadata["taught_by_run"] == "paper-wiping-recall"
        assert task.metadata["updates"] == 2
    v = result.summary["constraint_violations"]
    assert v["tank_below_T_min"] == 0 and v["power_below_rho"] == 0
    log = result.log
    assert np.all(np.isfinite(log["pose_desired"]))
    assert math.isfinite(result.summary["tank_min_J"])
