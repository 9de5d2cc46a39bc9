"""The passivity layer at work in the closed loop (scenario ``tank-stress``): a tank started
2 mJ above T_min that may bank damping only 4 mJ above it, drawn down by the stiffening of the
guided robot and by pulls and a twist of the handle released at high stiffness. The tank is recomputed from the log
with eq:tank_dynamics (drake_vic.experiment.passivity), independently of TankQP's booking:
it must reach T_min (so the tank row is active and holds the stiffness back), the power rows
must reach rho_p and rho_q, and the recomputed tank must never go below T_min."""

import pytest

from drake_vic.experiment.passivity import check_passivity, recompute_tank
from drake_vic.experiment.run import run_scenario
from drake_vic.experiment.scenario import load_scenario


@pytest.fixture(scope="module")
def stress():
    scenario = load_scenario("tank-stress")
    return scenario, run_scenario(scenario)


def test_recomputed_tank_never_below_T_min_and_power_rows_hold(stress):
    scenario, result = stress
    tank = scenario.controller.tank
    report = check_passivity(result.log, tank, dt=scenario.station.time_step)
    assert report.passed, report
    assert report.tank_recomputed_min >= tank.T_min - 1e-9
    # the booking is the paper's eq:tank_dynamics, with nothing clamped
    assert report.booking_error_max < 1e-9
    assert result.log["tank_violations"].max() == 0
    assert result.summary["constraint_violations"]["tank_below_T_min"] == 0


def test_the_tank_runs_down_to_T_min_and_holds_the_stiffness_back(stress):
    scenario, result = stress
    tank = scenario.controller.tank
    log = result.log
    T = recompute_tank(log["tank_pose_error"], log["tank_twist_error"], log["stiffness"],
                       log["damping"], log["tank_sigma"], K_min=tank.K_min,
                       initial_energy=tank.initial_energy, dt=scenario.station.time_step)
    # within 0.1 mJ of T_min: the tank row is what limits the stiffness there
    low = T < tank.T_min + 1e-4
    assert low.sum() >= 5
    K, K_des = log["stiffness"], log["stiffness_desired"]
    held_back = low & (K[:, :3].sum(axis=1) < K_des[:, :3].sum(axis=1) - 1.0)
    assert held_back.sum() >= 5  # K below K_des by more than 1 N/m while the tank is empty


def test_the_power_rows_are_reached(stress):
    scenario, result = stress
    tank = scenario.controller.tank
    report = check_passivity(result.log, tank, dt=scenario.station.time_step)
    # the releases at high stiffness draw the tank power down to its bounds (within 10 mW)
    assert report.power_p_min < tank.rho_p + 0.01
    assert report.power_q_min < tank.rho_q + 0.01
