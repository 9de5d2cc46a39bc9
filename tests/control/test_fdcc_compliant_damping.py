"""The compliant robot (``K_min``, gamma 0) with the default profile's damping to the world
(``compliant_damping``), on the bare UR5e + FDCC loop in free space: a person guides its TCP
at 0.3 m/s with at most 10 N, and a 15 N, 0.5 s push moves it at most 25 cm; autonomous
(gamma 1), the damping to the world is gone.

By hand, the TCP as a damped mass ``m x'' = F - D x'`` (the 1 N/m of ``K_min`` is
negligible over these distances): an impulse ``J`` moves it ``J / D`` whatever ``m`` (15 N for
0.5 s: 25 cm at 30 N s/m), a constant ``F`` runs it at ``F / D`` (10 N: 0.33 m/s at 30). ``D``
is the damping to the world (27.5 N s/m), the paper's at ``K_min`` (1.4 N s/m) and FDCC's
velocity damping (0.997 per cycle on the virtual arm, ~2.6 N s/m): ~31.5 N s/m; the
deadband takes ``0.5^2 / F`` N off the force. With the paper's damping at ``K_min`` alone
(``2 0.707 sqrt(1 N/m 1 kg)`` = 1.4 N s/m) the same push moves it metres.
"""

import numpy as np
import pytest

from drake_vic.control.controller import controller_profile
from drake_vic.control.tank_qp_core import TankQPCore

from fdcc_harness import BareArmHarness

PUSH_START = 0.3  # s, after FDCC's 0.2 s tare window


def compliant_harness(gamma: float = 0.0) -> BareArmHarness:
    cfg = controller_profile("default")
    assert cfg.fdcc.compliant_damping[:3] == [27.5, 27.5, 27.5]
    h = BareArmHarness(config=cfg.fdcc)
    K_min = np.asarray(cfg.tank.K_min, dtype=float)
    # the paper's damping at K_min, as the QP gives it: 1.4 N s/m
    damping = TankQPCore(cfg.tank).damping_of(K_min)
    np.testing.assert_allclose(damping[:3], 2 * 0.707 * 1.0, rtol=1e-12)
    h.set(stiffness=K_min, damping=damping, autonomy=[gamma])
    return h


def push_travel(h: BareArmHarness, direction) -> tuple[float, np.ndarray, np.ndarray]:
    """15 N along ``direction`` for 0.5 s, then 2 s: the largest travel, the times and the
    displacements from where the push began."""
    h.advance(PUSH_START)
    h.push(15.0 * np.asarray(direction))
    h.advance(PUSH_START + 0.5)
    h.push(np.zeros(3))
    h.advance(PUSH_START + 2.5)
    t, p = h.tcp_positions()
    moved = p - p[np.searchsorted(t, PUSH_START)]
    return float(np.linalg.norm(moved, axis=1).max()), t, moved


@pytest.mark.parametrize("direction", [(1.0, 0.0, 0.0), (0.0, 1.0, 0.0)], ids=["x", "y"])
def test_a_push_moves_the_compliant_robot_at_most_25_cm(direction):
    travel, t, moved = push_travel(compliant_harness(), direction)
    # J / D: 7.5 N s over ~31.5 N s/m = 0.24 m; at most 25 cm, at least J / (D + 20)
    assert 0.15 < travel <= 0.25, travel
    # it has stopped: the last 0.5 s moved less than 5 mm
    assert np.linalg.norm(moved[-1] - moved[np.searchsorted(t, t[-1] - 0.5)]) < 0.005
    assert np.dot(moved[-1], direction) > 0.9 * travel  # along the push


def test_the_autonomous_robot_is_not_damped_to_the_world():
    # gamma 1 at K_min (the tank empty, say): D_w = 0, so the push moves it as the paper's
    # 1.4 N s/m and FDCC's ~2.6 let it: J / 4 N s/m ~ 1.9 m if nothing stopped it; here it
    # passes 0.5 m within the 2.5 s (2x the damped bound, whatever the arm's limits do)
    travel, _, _ = push_travel(compliant_harness(gamma=1.0), (1.0, 0.0, 0.0))
    assert travel > 0.5, travel


def test_10_N_guides_the_compliant_tcp_at_0_3_m_per_s():
    h = compliant_harness()
    h.advance(PUSH_START)
    h.push([0.0, 10.0, 0.0])
    h.advance(PUSH_START + 1.2)
    t, p = h.tcp_positions()
    late = t >= PUSH_START + 0.7  # after the ~40 ms transient m / D, well settled
    speed = np.linalg.norm(p[late][-1] - p[late][0]) / (t[late][-1] - t[late][0])
    # F / D: (10 - 0.025) N over ~31.5 N s/m = 0.32 m/s; at least 0.3 (10 N suffices),
    # below 10 / 25 (the damping acts)
    assert 0.3 <= speed < 0.4, speed


# ------------------------------------------------- the law by hand, on the Drake-free core


def _core(D_c):
    from drake_vic.control.fdcc_core import FDCCConfig, FDCCCore
    from drake_vic.control.virtual_arm import VirtualArm

    cfg = FDCCConfig(compliant_damping=list(D_c))
    return FDCCCore(VirtualArm(None, cfg), cfg, 0.002)


def test_world_damping_is_the_complement_of_the_stiffness_blend():
    core = _core([20.0, 20.0, 20.0, 0.4, 0.4, 0.4])
    np.testing.assert_array_equal(core.world_damping(0.0), [20.0] * 3 + [0.4] * 3)
    # (1 - 0.5^2) = 0.75 of D_c
    np.testing.assert_allclose(core.world_damping(0.5), [15.0] * 3 + [0.3] * 3, rtol=1e-15)
    assert core.world_damping(1.0) is None  # autonomous: none
    assert core.world_damping(1.3) is None  # clipped to [0, 1]
    np.testing.assert_array_equal(core.world_damping(-0.2), core.world_damping(0.0))
    assert _core([0.0] * 6).world_damping(0.0) is None  # the paper: none


def test_impedance_wrench_with_the_world_damping_by_hand():
    core = _core([20.0] * 3 + [0.4] * 3)
    x_tilde = np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0])
    dx_tilde = np.array([0.0, 0.1, 0.0, 0.0, 0.0, 0.0])
    xdot = np.array([0.2, -0.1, 0.0, 0.0, 0.0, 1.0])  # measured, in T
    K, D = np.full(6, 100.0), np.full(6, 10.0)
    h = core.impedance_wrench(x_tilde, dx_tilde, K, D, core.world_damping(0.0), xdot)
    # K x~ + D dx~ - D_w xdot: x 1 - 4, y 1 + 2, tau_z -0.4
    np.testing.assert_allclose(h, [-3.0, 3.0, 0.0, 0.0, 0.0, -0.4], atol=1e-15)
    np.testing.assert_allclose(core.impedance_wrench(x_tilde, dx_tilde, K, D),
                               [1.0, 1.0, 0.0, 0.0, 0.0, 0.0], atol=1e-15)


def test_a_nan_autonomy_holds_the_command():
    from drake_vic.control.fdcc_core import STATE_LAYOUT as L

    core = _core([20.0] * 3 + [0.4] * 3)
    q = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
    core.arm.set_positions(q)
    p, R = core.arm.tcp_pose()
    from drake_vic.control.pose_math import rotation_to_quat

    pose = np.concatenate((p + [0.01, 0.0, 0.0], rotation_to_quat(R)))
    x = core.initial_state(q)
    args = (pose, np.zeros(6), np.full(6, 100.0), np.full(6, 10.0), np.zeros(6), q,
            np.zeros(6))
    held = core.step(x, *args, autonomy=float("nan"))
    assert held[L.input_fault] == 1.0
    np.testing.assert_array_equal(held[L.q_command], x[L.q_command])
    assert core.step(x, *args, autonomy=0.0)[L.input_fault] == 0.0
