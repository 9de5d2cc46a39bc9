"""The passivity layer at work in the closed loop (scenario ``tank-stress``): a tank started
2 mJ above T_min that may bank damping only 4 mJ above it, drawn down by pulls and a twist of
the handle released at high stiffness (the stiffening of the guided robot drew it down too
while the press offset's rate was missing from the twist TankQP booked against). The tank is recomputed from the log
with eq:tank_dynamics (drake_vic.experiment.passivity), independently of TankQP's booking:
it must reach T_min where the stiffness draws from it (so the tank row is active), the power rows
must reach rho_p and rho_q, and the recomputed tank must never go below T_min."""

import numpy as np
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
    dt = scenario.station.time_step
    T = recompute_tank(log["tank_pose_error"], log["tank_twist_error"], log["stiffness"],
                       log["damping"], log["tank_sigma"], K_min=tank.K_min,
                       initial_energy=tank.initial_energy, dt=dt)
    # within 0.1 mJ of T_min: the tank row is what limits the stiffness there
    low = T < tank.T_min + 1e-4
    assert low.sum() >= 5
    # there the stiffness draws from the tank (its power x.(K - K_min)dx < 0) and takes what
    # the tank holds, no more: the recomputed tank row (with the damping power and
    # (T_{t-1} - T_min) / dt) is ~0, i.e. T_t ~ T_min, on at least 5 such cycles. (With the
    # press offset's rate in the twist, the guided stiffening no longer drains this tank,
    # so it is empty only after the pulls, with gamma ~0 and K_des = K_min: the stiffness
    # held below K_des is no longer reached here; docs/design/contact_press.md.)
    x, dx = log["tank_pose_error"], log["tank_twist_error"]
    stiffness_power = np.sum(x * (log["stiffness"] - np.asarray(tank.K_min)) * dx, axis=1)
    drawing = low & (stiffness_power < -1e-3)
    at_T_min = T - tank.T_min < 1e-3 * dt * np.maximum(1.0, -stiffness_power)
    assert (drawing & at_T_min).sum() >= 5


def test_the_power_rows_are_reached(stress):
    scenario, result = stress
    tank = scenario.controller.tank
    report = check_passivity(result.log, tank, dt=scenario.station.time_step)
    # the releases at high stiffness draw the tank power down to its bounds (within 10 mW)
    assert report.power_p_min < tank.rho_p + 0.01
    assert report.power_q_min < tank.rho_q + 0.01
