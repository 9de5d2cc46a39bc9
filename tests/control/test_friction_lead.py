"""FrictionLead: the friction estimate and the lead, checked against values worked out by
hand (a desired TCP frame turned 90 degrees about the base z, so that TCP x is base y)."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.control.friction_lead import (
    FrictionLead,
    FrictionLeadConfig,
    friction_along_motion,
)

DT = 0.002
K_AM = (1400.0, 1000.0)
# R_BD = Rz(90 deg): TCP x_D = base +y, y_D = base -x, z_D = base z
Q_RZ90 = [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)]
POSE = np.array([0.4, -0.1, 0.8] + Q_RZ90)
TWIST = np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.0])  # 5 cm/s along base y = TCP x


def _lead(config=None):
    dut = FrictionLead(K_am_xy=K_AM, config=config or FrictionLeadConfig(enabled=True),
                       time_step=DT)
    context = dut.CreateDefaultContext()
    return dut, context


def _fix(dut, context, pose=POSE, twist=TWIST, gamma=1.0, wrench=(-2.0, 0.3, -5.0, 0, 0, 0)):
    dut.GetInputPort("pose_desired").FixValue(context, np.asarray(pose, float))
    dut.GetInputPort("twist_desired").FixValue(context, np.asarray(twist, float))
    dut.GetInputPort("autonomy").FixValue(context, [gamma])
    dut.GetInputPort("wrench_conditioned").FixValue(context, np.asarray(wrench, float))


def _step(dut, context, n):
    for _ in range(n):
        context.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(context))


def test_friction_along_the_motion_by_hand():
    # u = R^T v = (0.05, 0) in the TCP frame; f_xy = (-2, 0.3): f_t = -(-2 * 0.05) / 0.05
    f_t, s = friction_along_motion(POSE, TWIST, [-2.0, 0.3, -5.0])
    assert s == pytest.approx(0.05, abs=1e-12)
    assert f_t == pytest.approx(2.0, abs=1e-12)


def test_a_tilted_tool_does_not_count_the_normal_force_as_friction():
    # the tool tilted 15 deg about base x (R_BD = Rx(15 deg)), sliding along base y on a
    # horizontal surface: the surface pushes up 5 N (base +z) and back 1.2 N (base -y)
    a = math.radians(15.0)
    pose = np.array([0.4, -0.1, 0.8, math.cos(a / 2), math.sin(a / 2), 0.0, 0.0])
    twist = np.array([0.0, 0.05, 0.0, 0, 0, 0])
    f_B = np.array([0.0, -1.2, 5.0])
    R = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    f_T = R.T @ f_B  # (0, -1.2 cos a + 5 sin a, ...): in the TCP plane, 0.13 N forward
    f_t, s = friction_along_motion(pose, twist, f_T)
    assert f_t == pytest.approx(1.2, abs=1e-12) and s == pytest.approx(0.05, abs=1e-12)
    # the lead: 1.2 N along base y is (0, 1.2 cos a, -1.2 sin a) in the TCP frame; only its
    # TCP x, y part is led, (0, 1.2 cos a / K_y, 0), i.e. (0, cos a, sin a) 1.2 cos a / K_y
    from drake_vic.control.friction_lead import lead_offset

    d = lead_offset(pose, twist, 1.0, 1.2, K_AM, 0.0)
    np.testing.assert_allclose(d, [0.0, 1.2 * math.cos(a) ** 2 / K_AM[1],
                                   1.2 * math.cos(a) * math.sin(a) / K_AM[1]], atol=1e-15)


def test_the_estimate_follows_the_friction_and_the_pose_leads_by_it():
    dut, context = _lead()
    _fix(dut, context)
    n = 500  # 1 s: one time constant
    _step(dut, context, n)
    f_hat = float(dut.GetOutputPort("friction_estimate").Eval(context)[0])
    assert f_hat == pytest.approx(2.0 * (1.0 - math.exp(-n * DT / 1.0)), rel=1e-9)
    led = dut.GetOutputPort("pose_desired_led").Eval(context)
    # along TCP x (base y) by f_hat s / sqrt(s^2 + v0^2) / K_am,x; nothing else moves
    lead = f_hat * 0.05 / math.hypot(0.05, 0.01) / K_AM[0]
    np.testing.assert_allclose(led - POSE, [0.0, lead, 0.0, 0, 0, 0, 0], atol=1e-12)
    # the twist handed on has the lead's rate since the previous cycle, whose lead was made
    # with the estimate of n - 1 cycles
    f_before = 2.0 * (1.0 - math.exp(-(n - 1) * DT / 1.0))
    rate = (f_hat - f_before) * 0.05 / math.hypot(0.05, 0.01) / K_AM[0] / DT
    twist = dut.GetOutputPort("twist_desired_led").Eval(context)
    np.testing.assert_allclose(twist - TWIST, [0.0, rate, 0.0, 0, 0, 0], atol=1e-12)
    assert rate > 0.0
    # gamma scales it; a stopped motion has none
    _fix(dut, context, gamma=0.25)
    led = dut.GetOutputPort("pose_desired_led").Eval(context)
    assert led[1] - POSE[1] == pytest.approx(0.25 * lead, rel=1e-9)
    _fix(dut, context, twist=np.zeros(6))
    np.testing.assert_array_equal(dut.GetOutputPort("pose_desired_led").Eval(context), POSE)


def test_motion_along_tcp_y_leads_by_its_own_stiffness():
    dut, context = _lead()
    twist = np.array([-0.05, 0.0, 0.0, 0, 0, 0])  # base -x = TCP +y
    _fix(dut, context, twist=twist, wrench=(0.0, -1.5, -5.0, 0, 0, 0))  # friction along -y_D
    _step(dut, context, 2000)
    f_hat = float(dut.GetOutputPort("friction_estimate").Eval(context)[0])
    assert f_hat == pytest.approx(1.5 * (1.0 - math.exp(-4.0)), rel=1e-9)
    led = dut.GetOutputPort("pose_desired_led").Eval(context)
    lead = f_hat * 0.05 / math.hypot(0.05, 0.01) / K_AM[1]
    np.testing.assert_allclose(led[:3] - POSE[:3], [-lead, 0.0, 0.0], atol=1e-12)


def test_non_finite_inputs_pass_the_pose_and_twist_through():
    dut, context = _lead()
    _fix(dut, context)
    _step(dut, context, 200)
    for change in (dict(gamma=float("nan")), dict(twist=[float("nan")] * 6),
                   dict(pose=[0.4, -0.1, 0.8, 0.0, 0.0, 0.0, 0.0])):
        _fix(dut, context, **change)
        pose = dut.GetOutputPort("pose_desired_led").Eval(context)
        np.testing.assert_array_equal(
            pose, dut.GetInputPort("pose_desired").Eval(context))
        np.testing.assert_array_equal(dut.GetOutputPort("twist_desired_led").Eval(context),
                                      dut.GetInputPort("twist_desired").Eval(context))
        before = context.get_discrete_state().get_vector(0).value().copy()
        _step(dut, context, 1)  # held
        np.testing.assert_array_equal(context.get_discrete_state().get_vector(0).value(),
                                      before)


def test_the_led_pose_does_not_depend_directly_on_the_wrench():
    # so that FDCC's wrench_conditioned can feed it without an algebraic loop
    dut, _ = _lead()
    wrench = dut.GetInputPort("wrench_conditioned").get_index()
    for name in ("pose_desired_led", "twist_desired_led", "friction_estimate"):
        port = dut.GetOutputPort(name).get_index()
        assert not dut.HasDirectFeedthrough(wrench, port), name
    assert dut.HasDirectFeedthrough(dut.GetInputPort("pose_desired").get_index(),
                                    dut.GetOutputPort("pose_desired_led").get_index())


@pytest.mark.parametrize("change", [
    dict(gamma=0.9),  # below the takeover: a person teaching or grasping pulls on the tool
    dict(twist=[0.0, 0.005, 0.0, 0, 0, 0]),  # 5 mm/s: not sliding
    dict(wrench=(float("nan"), 0.0, -5.0, 0, 0, 0)),  # non-finite
])
def test_the_estimate_is_held_while_teaching_slow_or_without_a_reading(change):
    dut, context = _lead()
    _fix(dut, context)
    _step(dut, context, 100)
    before = float(dut.GetOutputPort("friction_estimate").Eval(context)[0])
    assert before > 0.0
    _fix(dut, context, **change)
    _step(dut, context, 100)
    assert float(dut.GetOutputPort("friction_estimate").Eval(context)[0]) == before


def test_the_estimate_is_bounded_and_never_negative():
    dut, context = _lead(FrictionLeadConfig(enabled=True, max_force=3.0))
    _fix(dut, context, wrench=(-40.0, 0.0, -5.0, 0, 0, 0))  # 40 N against the motion
    _step(dut, context, 10000)
    assert float(dut.GetOutputPort("friction_estimate").Eval(context)[0]) == pytest.approx(
        3.0, rel=1e-6)
    led = dut.GetOutputPort("pose_desired_led").Eval(context)
    # at the bound: 3 N s / sqrt(s^2 + v0^2) / K_am,x along TCP x (base y)
    assert led[1] - POSE[1] == pytest.approx(3.0 * 0.05 / math.hypot(0.05, 0.01) / K_AM[0],
                                            rel=1e-6)
    _fix(dut, context, wrench=(+40.0, 0.0, -5.0, 0, 0, 0))  # pushed along it: not friction
    _step(dut, context, 10000)
    assert float(dut.GetOutputPort("friction_estimate").Eval(context)[0]) == pytest.approx(
        0.0, abs=1e-6)


@pytest.mark.parametrize("field, value, match", [
    ("time_constant", 0.0, "time_constant"),
    ("min_speed", -1.0, "min_speed"),
    ("min_autonomy", 1.5, "min_autonomy"),
    ("max_force", 0.0, "max_force"),
])
def test_bad_parameters_name_the_field(field, value, match):
    with pytest.raises(ConfigError, match=match):
        FrictionLead(K_am_xy=K_AM, config=FrictionLeadConfig(**{field: value}))
    with pytest.raises(ConfigError, match="K_am_xy"):
        FrictionLead(K_am_xy=[1400.0, 0.0])
