"""The independent passivity check on logs worked out by hand: it recomputes the tank from
eq:tank_dynamics, so a logged (or clamped) tank energy cannot hide a violation."""

import numpy as np
import pytest

from drake_vic.control.tank_qp_core import TankQPConfig
from drake_vic.experiment.passivity import check_passivity, recompute_tank

DT = 0.002


def _log(n, x_axis0, dx_axis0, K0, D0, sigma, T_logged):
    x = np.zeros((n, 6))
    dx = np.zeros((n, 6))
    x[:, 0], dx[:, 0] = x_axis0, dx_axis0
    K = np.tile([1.0, 1.0, 1.0, 0.001, 0.001, 0.001], (n, 1))
    K[:, 0] = K0
    D = np.zeros((n, 6))
    D[:, 0] = D0
    return {"tank_pose_error": x, "tank_twist_error": dx, "stiffness": K, "damping": D,
            "tank_sigma": np.full(n, sigma), "tank_energy": np.asarray(T_logged, float)}


def test_a_shrinking_error_at_high_stiffness_drains_the_tank_by_hand():
    # one axis: x = 1 cm, dx = -0.1 m/s (shrinking), K^delta = 1000 N/m, D = 10 N s/m:
    # dT/dt = sigma dx D dx + x K^delta dx = 0.1 - 1.0 = -0.9 W, i.e. -1.8 mJ per cycle;
    # from 0.105 J: 0.1032, 0.1014, 0.0996 (below T_min = 0.1 on the third cycle)
    config = TankQPConfig(initial_energy=0.105)
    n = 5
    by_hand = 0.105 - 0.0018 * np.arange(1, n + 1)
    clamped = np.maximum(by_hand, config.T_min)  # what a hidden clamp would log
    log = _log(n, 0.01, -0.1, 1001.0, 10.0, 1.0, clamped)
    T = recompute_tank(log["tank_pose_error"], log["tank_twist_error"], log["stiffness"],
                       log["damping"], log["tank_sigma"], K_min=config.K_min,
                       initial_energy=config.initial_energy, dt=DT)
    np.testing.assert_allclose(T, by_hand, rtol=0, atol=1e-15)
    report = check_passivity(log, config, dt=DT)
    assert report.tank_violations == 3  # cycles 3, 4, 5: 0.0996, 0.0978, 0.0960 J
    assert report.tank_recomputed_min == pytest.approx(0.105 - 5 * 0.0018, abs=1e-15)
    assert report.power_p_min == pytest.approx(-0.9, abs=1e-12)
    assert report.power_violations == 0  # -0.9 W >= rho_p = -1.1 W
    assert report.booking_error_max == pytest.approx(0.1 - (0.105 - 5 * 0.0018), abs=1e-15)
    assert not report.passed


def test_power_row_below_rho_is_a_violation():
    # x K^delta dx = 0.02 * 1000 * (-0.1) = -2.0 W < rho_p = -1.1 W; sigma = 0 (full tank)
    config = TankQPConfig(initial_energy=1.5)
    log = _log(4, 0.02, -0.1, 1001.0, 10.0, 0.0, 1.5 - 0.004 * np.arange(1, 5))
    report = check_passivity(log, config, dt=DT)
    assert report.power_violations == 4 and report.tank_violations == 0
    assert report.power_p_min == pytest.approx(-2.0, abs=1e-12)
    assert report.booking_error_max < 1e-12  # the logged tank was booked as recomputed
    assert not report.passed


def test_growing_error_and_damping_fill_the_tank_and_nan_cycles_exchange_nothing():
    # x = 1 cm growing at 0.1 m/s, K^delta 1000, D 10: 0.1 + 1.0 = 1.1 W = 2.2 mJ per cycle
    config = TankQPConfig(initial_energy=0.2)
    log = _log(4, 0.01, 0.1, 1001.0, 10.0, 1.0, [0.2022, 0.2022, 0.2044, 0.2066])
    log["tank_pose_error"][1] = np.nan  # a non-finite input: no exchange on cycle 2
    report = check_passivity(log, config, dt=DT)
    assert report.non_finite_cycles == 1
    assert report.tank_violations == 0 and report.power_violations == 0 and report.passed
    assert report.tank_recomputed_min == pytest.approx(0.2022, abs=1e-15)
    assert report.booking_error_max < 1e-12


def _rotational_log(n, x_rx, dx_rx, K_delta_rx, T0):
    """A log whose only exchange is on the rotation about TCP x: no damping (sigma = 0)."""
    log = _log(n, 0.0, 0.0, 1.0, 0.0, 0.0, np.zeros(n))
    log["tank_pose_error"][:, 3], log["tank_twist_error"][:, 3] = x_rx, dx_rx
    log["stiffness"][:, 3] = 0.001 + K_delta_rx
    power = x_rx * K_delta_rx * dx_rx
    log["tank_energy"] = T0 + DT * power * np.arange(1, n + 1)
    return log


@pytest.mark.parametrize("x_rx, power, violated", [(0.2, -2.0, True), (0.13, -1.3, False)])
def test_rotational_power_row_is_checked_against_rho_q(x_rx, power, violated):
    # x K^delta dx about TCP x: 0.2 rad * 100 N m/rad * (-0.1 rad/s) = -2.0 W, below
    # rho_q = -1.4 W (a violation); 0.13 rad gives -1.3 W, above rho_q (but below rho_p =
    # -1.1 W, so a check of the wrong bound would fail it). The translational row is 0 W and
    # the tank, from 1.5 J, loses at most 16 mJ: only the rotational row can fail.
    config = TankQPConfig(initial_energy=1.5)
    assert (config.rho_p, config.rho_q) == (-1.1, -1.4)
    log = _rotational_log(4, x_rx, -0.1, 100.0, 1.5)
    report = check_passivity(log, config, dt=DT)
    assert report.power_q_min == pytest.approx(power, abs=1e-12)
    assert report.power_p_min == 0.0
    assert report.tank_violations == 0 and report.booking_error_max < 1e-12
    assert report.power_violations == (4 if violated else 0)
    assert report.passed is not violated
