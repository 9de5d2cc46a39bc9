"""The min-jerk blend shared by the disturbances and the simulated operator, and the
scheduled board moves and pushes built on it."""

import numpy as np
import pytest

from drake_vic.sim.disturbances import BoardMove, DisturbanceSource, Push, min_jerk


def test_min_jerk_ends_clamps_and_is_symmetric():
    assert min_jerk(0.0) == 0.0 and min_jerk(1.0) == 1.0 and min_jerk(0.5) == 0.5
    assert min_jerk(-3.0) == 0.0 and min_jerk(7.0) == 1.0
    s = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose([min_jerk(1.0 - x) for x in s], [1.0 - min_jerk(x) for x in s],
                               atol=1e-15)
    # 10 s^3 - 15 s^4 + 6 s^5 by hand at s = 0.25: 0.15625 - 0.05859375 + 0.005859375
    assert min_jerk(0.25) == pytest.approx(0.103515625, abs=1e-15)


def test_min_jerk_starts_and_stops_with_zero_velocity_and_acceleration():
    h = 1e-4
    for s0 in (0.0, 1.0):
        velocity = (min_jerk(s0 + h) - min_jerk(s0 - h)) / (2 * h)
        acceleration = (min_jerk(s0 + h) - 2 * min_jerk(s0) + min_jerk(s0 - h)) / h**2
        assert abs(velocity) < 1e-7 and abs(acceleration) < 1e-3


def test_board_move_and_push_schedules():
    move = BoardMove(start=1.0, duration=2.0, displacement=[0.0, 0.03, 0.0], back_start=5.0)
    np.testing.assert_array_equal(move.offset(0.5), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(move.offset(2.0), [0.0, 0.015, 0.0], atol=1e-15)
    np.testing.assert_allclose(move.offset(4.0), [0.0, 0.03, 0.0], atol=1e-15)
    np.testing.assert_allclose(move.offset(8.0), [0.0, 0.0, 0.0], atol=1e-15)
    push = Push(start=1.0, duration=0.5, wrench=[0.0, 10.0, 0.0, 0.0, 0.0, 0.0])
    assert push.value(0.99)[1] == 0.0 and push.value(1.025)[1] == pytest.approx(5.0)
    assert push.value(1.3)[1] == 10.0 and push.value(1.6)[1] == 0.0
    source = DisturbanceSource([move], [push])
    context = source.CreateDefaultContext()
    context.SetTime(2.0)
    np.testing.assert_allclose(source.GetOutputPort("board_displacement").Eval(context),
                               move.offset(2.0))
