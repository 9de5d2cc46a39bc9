"""The controller's press offset, by hand: the pose pressed ``gamma d`` along its TCP z axis,
the twist plus the offset's rate, the depth ``d`` integrating the force error while alone
and relaxing to ``d_0`` while taught."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_vic.control.controller import PressOffset

DT = 0.002
DOWN = (0.0, 1.0, 0.0, 0.0)  # 180 deg about x: the tool's z points down (world -z)


def press_with(offset=0.01, *, gamma=1.0, f_n=5.0, quaternion=DOWN, **kw):
    """The system, its context with the inputs fixed: ``f_n`` the normal force the surface
    applies (the conditioned wrench's z in the TCP frame is ``-f_n``)."""
    press = PressOffset(offset, time_step=DT, **kw)
    context = press.CreateDefaultContext()
    press.GetInputPort("pose_desired").FixValue(context, np.r_[0.4, -0.1, 0.2, quaternion])
    press.GetInputPort("twist_desired").FixValue(context, [0.1, 0.0, 0.0, 0.0, 0.0, 0.2])
    press.GetInputPort("autonomy").FixValue(context, [gamma])
    press.GetInputPort("wrench_conditioned").FixValue(context, [0.3, 0.0, -f_n, 0, 0, 0])
    return press, context


def outputs(press, context):
    return (press.GetOutputPort("pose_desired_pressed").Eval(context),
            press.GetOutputPort("twist_desired_pressed").Eval(context),
            float(press.GetOutputPort("press_depth").Eval(context)[0]))


@pytest.mark.parametrize("quaternion, z_axis", [
    ((1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # identity
    (DOWN, (0.0, 0.0, -1.0)),
    ((math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0), (1.0, 0.0, 0.0)),  # 90 deg about y
    ((2.0, 0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # not unit: the axis of q / |q|
])
def test_the_pose_is_pressed_along_its_z_axis(quaternion, z_axis):
    # by hand: p + gamma d_0 z_D at the start (d = d_0), the orientation unchanged
    press, context = press_with(0.01, gamma=0.5, quaternion=quaternion)
    pose, _, depth = outputs(press, context)
    assert depth == 0.01
    np.testing.assert_allclose(pose[:3], [0.4, -0.1, 0.2] + 0.005 * np.asarray(z_axis),
                               atol=1e-15)
    np.testing.assert_array_equal(pose[3:], quaternion)


def test_the_twist_adds_the_offsets_rate():
    # gamma steps 0 -> 1 after the first cycle, d_0 = 1 cm, the tool down: the offset goes
    # from 0 to 1 cm along world -z in one cycle, a rate of -0.01 / 0.002 = -5 m/s on v_z
    press, context = press_with(0.01, gamma=0.0)
    sim = Simulator(press, context)
    sim.AdvanceTo(0.5 * DT)  # the cycle at t = 0 keeps its offset (0)
    press.GetInputPort("autonomy").FixValue(context, [1.0])
    _, twist, _ = outputs(press, context)
    np.testing.assert_allclose(twist, [0.1, 0.0, -5.0, 0.0, 0.0, 0.2], atol=1e-12)
    sim.AdvanceTo(1.5 * DT)  # the offset held (f_n = f_des): no rate
    _, twist, _ = outputs(press, context)
    np.testing.assert_allclose(twist, [0.1, 0.0, 0.0, 0.0, 0.0, 0.2], atol=1e-12)


def test_no_rate_before_the_first_cycle():
    # alone from the start (gamma 1): the offset is there at once, but no previous cycle's
    # offset to take a rate against, so the twist is the desired one
    press, context = press_with(0.01, gamma=1.0)
    pose, twist, _ = outputs(press, context)
    np.testing.assert_allclose(pose[:3], [0.4, -0.1, 0.19], atol=1e-15)
    np.testing.assert_array_equal(twist, [0.1, 0.0, 0.0, 0.0, 0.0, 0.2])


def test_out_of_contact_the_depth_grows_at_k_f_f_des_up_to_d_max():
    # alone, no contact: d' = k_f (5 - 0) = 0.006 x 5 = 0.03 m/s; from 1 cm, after 100
    # cycles (0.2 s) 1.6 cm; d_max 2 cm reached after 1/3 s and held
    press, context = press_with(0.01, gamma=1.0, f_n=0.0, force_gain=0.006, depth_max=0.02)
    sim = Simulator(press, context)
    sim.AdvanceTo(99.5 * DT)  # 100 updates (t = 0 ... 0.198 s)
    assert outputs(press, context)[2] == pytest.approx(0.016, abs=1e-12)
    sim.AdvanceTo(0.5)
    pose, _, depth = outputs(press, context)
    assert depth == 0.02
    np.testing.assert_allclose(pose[:3], [0.4, -0.1, 0.2 - 0.02], atol=1e-15)


def test_pressing_harder_than_the_target_takes_the_depth_back():
    # f_n = 7 N against 5 N: d' = -0.006 x 2 = -0.012 m/s; floored at 0
    press, context = press_with(0.01, gamma=1.0, f_n=7.0, force_gain=0.006)
    sim = Simulator(press, context)
    sim.AdvanceTo(49.5 * DT)  # 50 updates: 0.1 s
    assert outputs(press, context)[2] == pytest.approx(0.01 - 0.0012, abs=1e-12)
    sim.AdvanceTo(2.0)
    assert outputs(press, context)[2] == 0.0


@pytest.mark.parametrize("gamma", [0.0, 0.9])
def test_while_taught_the_depth_relaxes_to_d0_and_ignores_the_force(gamma):
    # below the takeover level 0.95 (the person's hand presses and pulls on the tool too):
    # d' = (d_0 - d) / 1 s, whatever f_n
    press, context = press_with(0.01, gamma=gamma, f_n=0.0, force_gain=0.006)
    context.get_mutable_discrete_state(0).SetFromVector([0.03])
    sim = Simulator(press, context)
    sim.AdvanceTo(499.5 * DT)  # 500 updates: 1 s
    # explicit Euler: d_0 + (d - d_0) (1 - dt / tau)^500
    expected = 0.01 + 0.02 * (1.0 - DT) ** 500
    assert outputs(press, context)[2] == pytest.approx(expected, rel=1e-12)


def test_the_fixed_offset_without_a_force_gain():
    press, context = press_with(0.01, gamma=1.0, f_n=0.0)  # force_gain 0: d stays d_0
    Simulator(press, context).AdvanceTo(0.2)
    assert outputs(press, context)[2] == 0.01


def test_a_non_finite_input_passes_through_and_holds_the_depth():
    press, context = press_with(0.01, gamma=1.0, f_n=0.0, force_gain=0.006)
    pose = np.r_[np.nan, -0.1, 0.2, DOWN]
    press.GetInputPort("pose_desired").FixValue(context, pose)
    Simulator(press, context).AdvanceTo(0.1)
    out, twist, depth = outputs(press, context)
    assert np.isnan(out[0]) and depth == 0.01
    np.testing.assert_array_equal(out[1:], pose[1:])
    np.testing.assert_array_equal(twist, [0.1, 0.0, 0.0, 0.0, 0.0, 0.2])
    # a non-finite wrench alone holds the depth, the pose is still pressed
    press, context = press_with(0.01, gamma=1.0, f_n=math.nan, force_gain=0.006)
    Simulator(press, context).AdvanceTo(0.1)
    out, _, depth = outputs(press, context)
    assert depth == 0.01
    np.testing.assert_allclose(out[:3], [0.4, -0.1, 0.19], atol=1e-15)
