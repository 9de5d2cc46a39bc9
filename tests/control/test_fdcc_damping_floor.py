"""The compliant robot (``K_min``) with the default profile's damping floor, on the bare UR5e
+ FDCC loop in free space: a person guides its TCP at 0.3 m/s with at most 10 N, and a
15 N, 0.5 s push moves it at most 25 cm.

By hand, the TCP as a damped mass ``m x'' = F - D x'`` (the 1 N/m of ``K_min`` is
negligible over these distances): an impulse ``J`` moves it ``J / D`` whatever ``m`` (15 N for
0.5 s: 25 cm at 30 N s/m), a constant ``F`` runs it at ``F / D`` (10 N: 0.33 m/s at 30). FDCC's
velocity damping (0.997 per cycle on the virtual arm, ~2.6 N s/m) adds to ``D``; the
deadband takes ``0.5^2 / F`` N off the force. With the paper's damping at ``K_min``
(``2 0.707 sqrt(1 N/m 1 kg)`` = 1.4 N s/m) the same push would move it metres.
"""

import numpy as np
import pytest

from drake_vic.control.controller import controller_profile
from drake_vic.control.tank_qp_core import TankQPCore

from fdcc_harness import BareArmHarness

PUSH_START = 0.3  # s, after FDCC's 0.2 s tare window


def compliant_harness() -> BareArmHarness:
    cfg = controller_profile("default")
    h = BareArmHarness(config=cfg.fdcc)
    # the damping the QP books at K_min: the floor (2 0.707 sqrt(1 N/m 1 kg) is below it)
    damping = TankQPCore(cfg.tank).damping_of(np.asarray(cfg.tank.K_min, dtype=float))
    np.testing.assert_array_equal(damping, cfg.tank.D_floor)
    h.set(stiffness=np.asarray(cfg.tank.K_min, dtype=float), damping=damping)
    return h


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)], ids=["x", "y"])
def test_a_push_moves_the_compliant_robot_at_most_25_cm(direction):
    h = compliant_harness()
    h.advance(PUSH_START)
    h.push(15.0 * np.asarray(direction))
    h.advance(PUSH_START + 0.5)
    h.push(np.zeros(3))
    h.advance(PUSH_START + 2.5)
    t, p = h.tcp_positions()
    moved = p - p[np.searchsorted(t, PUSH_START)]
    travel = np.linalg.norm(moved, axis=1).max()
    # J / D: 7.5 N s over 29 + ~2.6 N s/m = 0.24 m; at most 25 cm, at least J / (D + 20)
    assert 0.15 < travel <= 0.25, travel
    # it has stopped: the last 0.5 s moved less than 5 mm
    assert np.linalg.norm(moved[-1] - moved[np.searchsorted(t, t[-1] - 0.5)]) < 0.005
    assert np.dot(moved[-1], direction) > 0.9 * travel  # along the push
    assert np.all(np.isfinite(h.log("q_cmd")[1]))


def test_10_N_guides_the_compliant_tcp_at_0_3_m_per_s():
    h = compliant_harness()
    h.advance(PUSH_START)
    h.push([0.0, 10.0, 0.0])
    h.advance(PUSH_START + 1.2)
    t, p = h.tcp_positions()
    late = t >= PUSH_START + 0.7  # after the ~40 ms transient m / D, well settled
    speed = np.linalg.norm(p[late][-1] - p[late][0]) / (t[late][-1] - t[late][0])
    # F / D: (10 - 0.025) N over 29 + ~2.6 N s/m = 0.32 m/s; at least 0.3 (10 N
    # suffices), below 10 / 25 (the floor acts)
    assert 0.3 <= speed < 0.4, speed
