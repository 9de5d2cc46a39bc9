"""The main job, closed loop (issue 8): teach a line along the table edge, let the robot run
it alone, grasp it again. The expected figures are the paper's (Sec. III-B) and the
issue's acceptance thresholds, checked on the run's log and summary."""

import numpy as np
import pytest

from drake_vic.experiment.metrics import tracking_errors
from drake_vic.experiment.passivity import check_passivity
from drake_vic.experiment.run import run_scenario
from drake_vic.experiment.scenario import DemonstrationConfig, build_timeline, load_scenario


@pytest.fixture(scope="module")
def edge_run():
    scenario = load_scenario("edge")
    first = scenario.demonstrations[0]
    first.autonomous_duration = 12.0
    # the operator grasps the autonomous robot again and moves it to the board (the next
    # task of the paper's sequence): teaching mode must return
    scenario.demonstrations.append(DemonstrationConfig(
        name="regrasp", shape="circle", surface="board", center=[0.0, -0.05], size=[0.05],
        period=5.0, cycles=1, autonomous_duration=1.0))
    result = run_scenario(scenario)
    return scenario, build_timeline(scenario), result


def _phase(summary, name):
    return next(p for p in summary["phases"] if p["name"] == name)


def test_run_completes_and_logs_every_signal(edge_run):
    scenario, timeline, result = edge_run
    assert result.complete, result.reason
    log = result.log
    n = len(log["t"])
    # one sample per 2 ms control step over the whole timeline
    assert n == pytest.approx(timeline.duration / 0.002, abs=2)
    for key, width in [("pose", 7), ("pose_desired", 7), ("wrench_measured", 6),
                       ("contact_wrench", 6), ("operator_wrench", 6), ("stiffness", 6),
                       ("damping", 6)]:
        assert log[key].shape == (n, width), key
    for key in ["tank_energy", "tank_power", "tank_power_filtered", "autonomy",
                "learning_factor", "period", "operator_grasping", "phase"]:
        assert log[key].shape == (n,), key
    assert log["operator_grasping"].dtype == bool
    assert list(log["phase_names"]) == timeline.phase_names
    for key in ["pose", "pose_desired", "stiffness", "tank_energy", "autonomy"]:
        assert np.all(np.isfinite(log[key])), key


def test_learned_then_executed_alone(edge_run):
    scenario, timeline, result = edge_run
    auto = _phase(result.summary, "auto:edge")
    # gamma reaches 0.95 within 15 s of the release
    assert auto["time_release_to_autonomy_s"] is not None
    assert auto["time_release_to_autonomy_s"] <= 15.0
    # the estimated period within 3 % of the demonstrated 4 s
    assert auto["period_error_pct"] < 3.0


def test_tracking_and_force_while_autonomous(edge_run):
    scenario, timeline, result = edge_run
    auto = _phase(result.summary, "auto:edge")
    # the paper's 2 mm in the surface plane
    assert auto["tracking_rms_plane_mm"] < 2.0
    # contact force in the +-5 N band around 5 N, in contact, >= 90 % of the time, median ~5 N
    assert auto["force_in_band_fraction"] >= 0.9
    assert abs(auto["force_median_N"] - 5.0) < 1.5


def test_tracking_metric_recomputed_from_the_log(edge_run):
    # the summary's RMS is recomputed here a second way: from the log, by phase index
    scenario, timeline, result = edge_run
    log = result.log
    k = timeline.phase_names.index("auto:edge")
    sel = (log["phase"] == k) & (log["autonomy"] >= 0.95) & ~log["operator_grasping"]
    e = tracking_errors(log["pose_desired"][sel], log["pose"][sel])
    rms = 1e3 * np.sqrt(np.mean(np.sum(e[:, :2] ** 2, axis=1)))
    assert rms == pytest.approx(_phase(result.summary, "auto:edge")["tracking_rms_plane_mm"])


def test_grasp_returns_teaching_mode(edge_run):
    scenario, timeline, result = edge_run
    log = result.log
    regrasp = next(p for p in timeline.phases if p.name == "teach:regrasp")
    t = log["t"]
    # the robot was autonomous when grasped ...
    before = (t > regrasp.start - 1.0) & (t < regrasp.start)
    assert np.all(log["autonomy"][before] >= 0.95)
    # ... and gamma falls to 0 within 2 s of the grasp (the robot becomes compliant)
    assert _phase(result.summary, "teach:regrasp")["time_grasp_to_teaching_s"] <= 2.0


def _floor_uses_from_log(log, tank, dt):
    """The cycles whose booking T_{t-1} + dt dT/dt fell short of T_min by at most 1e-12 J
    (TankQP's floor), counted from the logged energies and powers (one row per cycle)."""
    T = np.asarray(log["tank_energy"], dtype=float).reshape(-1)
    T_prev = np.concatenate([[tank.initial_energy], T[:-1]])
    booked = T_prev + dt * np.asarray(log["tank_power"], dtype=float).reshape(-1)
    raised = (booked < tank.T_min) & (tank.T_min - booked <= 1e-12) & (T == tank.T_min)
    return int(np.sum(raised))


def test_passivity_constraints_hold_on_the_log(edge_run):
    scenario, timeline, result = edge_run
    log, tank = result.log, scenario.controller.tank
    assert np.min(log["tank_energy"]) >= tank.T_min
    assert np.min(log["tank_power"]) >= tank.rho_p + tank.rho_q - 1e-9
    # the tank recomputed from the log (eq:tank_dynamics), not the booked value
    report = check_passivity(log, tank, dt=scenario.station.time_step)
    assert report.passed and report.booking_error_max < 1e-9, report
    assert result.summary["constraint_violations"] == {
        "tank_below_T_min": 0, "power_below_rho": 0, "booked_below_T_min": 0,
        "tank_floor_uses": _floor_uses_from_log(log, tank, scenario.station.time_step)}
    # the commanded impedance wrench never exceeds h_max
    h_max = np.asarray(tank.h_max)
    assert np.all(np.abs(log["wrench_commanded"]) <= h_max + 1e-6)
