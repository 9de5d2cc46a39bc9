"""The full ``paper-wiping`` run (paper Sec. III-B, Fig. 3) with the default profile: slow
(~3 min of simulation), run with ``python -m pytest -m slow``. Each phase is checked
against the paper's figures and the issue's acceptance thresholds, on the run's log."""

import numpy as np
import pytest

from drake_vic.experiment.passivity import check_passivity
from drake_vic.experiment.run import run_scenario
from drake_vic.experiment.scenario import load_scenario

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper_run():
    scenario = load_scenario("paper-wiping")
    return scenario, run_scenario(scenario)


def test_every_demonstration_learned_and_executed_alone(paper_run):
    scenario, result = paper_run
    assert result.complete, result.reason
    autos = [p for p in result.summary["phases"] if p["kind"] == "autonomous"]
    assert [p["name"] for p in autos] == ["auto:edge", "auto:circle", "auto:tilted"]
    for p in autos:
        assert p["time_release_to_autonomy_s"] is not None, p["name"]
        assert p["time_release_to_autonomy_s"] <= 15.0, p["name"]
        assert p["period_error_pct"] < 3.0, p["name"]
        assert p["tracking_rms_plane_mm"] < 2.0, p["name"]
        assert p["force_in_band_fraction"] >= 0.9, p["name"]
        assert abs(p["force_median_N"] - 5.0) < 1.5, p["name"]


def test_grasp_makes_the_robot_compliant(paper_run):
    scenario, result = paper_run
    teach = [p for p in result.summary["phases"] if p["kind"] == "teach"]
    # the second and third grasps take an autonomous robot: gamma to 0 within 2 s
    for p in teach[1:]:
        assert p["time_grasp_to_teaching_s"] <= 2.0, p["name"]


def test_board_moved_wrench_limits_hold_and_robot_keeps_wiping(paper_run):
    scenario, result = paper_run
    log, tank = result.log, scenario.controller.tank
    assert np.all(np.abs(log["wrench_commanded"]) <= np.asarray(tank.h_max) + 1e-6)
    circle = next(p for p in result.summary["phases"] if p["name"] == "auto:circle")
    # the board moves inside this phase; the robot stays autonomous most of it
    assert circle["autonomous_fraction"] >= 0.9


def test_tank_and_power_bounds_on_the_log(paper_run):
    scenario, result = paper_run
    log, tank = result.log, scenario.controller.tank
    assert np.min(log["tank_energy"]) >= tank.T_min
    assert np.min(log["tank_power"]) >= tank.rho_p + tank.rho_q - 1e-9
    # the tank recomputed from the log (eq:tank_dynamics), not the booked value
    report = check_passivity(log, tank, dt=scenario.station.time_step)
    assert report.passed and report.booking_error_max < 1e-9, report
    violations = result.summary["constraint_violations"]
    assert (violations["tank_below_T_min"], violations["power_below_rho"],
            violations["booked_below_T_min"]) == (0, 0, 0)
