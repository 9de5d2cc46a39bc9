"""The controller's F/T fault detector: its codes on hand-made sequences, and what FDCC
does on each code."""

import numpy as np
import pytest

from drake_vic.control.fdcc import (
    I_FAULT,
    I_SFAULT,
    I_SFAULTS,
    Q_CMD,
    V_V,
    W_BIAS,
    W_COND,
    W_FILT,
    FDCCConfig,
    FDCCCore,
    VirtualArm,
    deadband_wrench,
)
from drake_vic.control.wrench_conditioning import (
    SENSOR_DROPPED,
    SENSOR_JUMP,
    SENSOR_NONFINITE,
    SENSOR_OK,
    SENSOR_SATURATED,
    SENSOR_STUCK,
    WrenchFaultDetector,
)

DT = 0.002


def _samples(n, seed=0):
    """n noisy, distinct F/T samples (rows of 6)."""
    rng = np.random.default_rng(seed)
    return np.array([1.0, -2.0, 5.0, 0.1, 0.0, -0.05]) + 0.2 * rng.standard_normal((n, 6))


# ------------------------------------------------------------------ the detector


def _detector(stuck=3):
    return WrenchFaultDetector([100.0] * 3 + [10.0] * 3, stuck, 20.0, 2.0)


def test_detector_codes_by_hand():
    det = _detector()
    s = np.zeros(WrenchFaultDetector.SIZE)
    w = _samples(40)
    codes = [det.check(s, w[k]) for k in range(5)]
    assert codes == [SENSOR_OK] * 5
    # saturated: one axis at the range
    x = w[5].copy()
    x[1] = -100.0
    assert det.check(s, x) == SENSOR_SATURATED
    assert det.check(s, w[6]) == SENSOR_OK  # back in range, no jump check against the rail
    # repeats: two whole repeats are drops, the third (stuck = 3) is stuck, a fresh one ok
    assert [det.check(s, w[6]) for _ in range(3)] == [SENSOR_DROPPED, SENSOR_DROPPED,
                                                      SENSOR_STUCK]
    far = w[7] + [50.0, 0, 0, 0, 0, 0]  # after a stuck hold the force may have changed
    assert det.check(s, far) == SENSOR_OK
    assert det.check(s, w[8]) == SENSOR_JUMP  # ... but then -50 N in one cycle is not
    # latched until the opposite step: small changes keep it
    assert det.check(s, w[9]) == SENSOR_JUMP
    f50 = np.array([50.0, 0, 0, 0, 0, 0])
    assert det.check(s, w[10] + f50) == SENSOR_OK  # the opposite step
    assert det.check(s, w[11] + f50) == SENSOR_OK
    # a bias step on a torque axis: 3 N m > 2 N m, latched, released when it goes away
    t3 = np.array([0, 0, 0, 0, 0, 3.0])
    assert det.check(s, w[12] + f50 + t3) == SENSOR_JUMP
    assert det.check(s, w[13] + f50 + t3) == SENSOR_JUMP
    assert det.check(s, w[14] + f50) == SENSOR_OK
    # a step just under the threshold (19 N) is a real force as far as the sensor can tell
    assert det.check(s, w[15] + f50 + [19.0, 0, 0, 0, 0, 0]) == SENSOR_OK


def test_detector_off_when_stuck_samples_zero():
    det = _detector(stuck=0)
    s = np.zeros(WrenchFaultDetector.SIZE)
    w = np.ones(6)
    assert [det.check(s, w) for _ in range(10)] == [SENSOR_OK] * 10


# ------------------------------------------------------------------ FDCC on each code


@pytest.fixture(scope="module")
def arm():
    return VirtualArm()


Q0 = np.array([-0.11979, -2.93874, 1.67141, 2.83813, -1.57080, -1.45101])


def _fdcc_inputs(arm):
    arm.set_positions(Q0)
    p, R = arm.tcp_pose()
    from drake_vic.control.pose_math import rotation_to_quat

    pose = np.concatenate([p + [0.02, 0.0, 0.0], rotation_to_quat(R)])
    K = np.array([300.0, 300.0, 300.0, 30.0, 30.0, 30.0])
    return dict(pose_desired=pose, twist_desired=np.zeros(6), stiffness=K,
                damping=2 * 0.7 * np.sqrt(K), q_measured=Q0.copy(), v_measured=np.zeros(6))


@pytest.mark.parametrize("bad, code", [
    (lambda w: np.where(np.arange(6) == 2, np.nan, w), SENSOR_NONFINITE),
    (lambda w: np.where(np.arange(6) == 0, 500.0, w), SENSOR_SATURATED),
    (lambda w: w + [40.0, 0, 0, 0, 0, 0], SENSOR_JUMP),
])
def test_fdcc_holds_on_a_fault_and_resumes(arm, bad, code):
    core = FDCCCore(arm, FDCCConfig(tare_duration=0.0, stuck_samples=3), DT)
    inp = _fdcc_inputs(arm)
    w = _samples(60, seed=1)
    x = core.initial_state(Q0)
    for k in range(20):  # moving toward the target, 2 cm away
        x = core.step(x, wrench_measured=w[k], **inp)
    assert np.abs(x[V_V]).max() > 0
    q_held = x[Q_CMD].copy()
    filt_before = x[W_FILT].copy()
    for k in range(20, 30):
        x = core.step(x, wrench_measured=bad(w[k]), **inp)
        assert x[I_SFAULT] == code  # detected on the first faulty sample
        np.testing.assert_array_equal(x[Q_CMD], q_held)  # held exactly
        assert np.all(x[V_V] == 0.0)
        np.testing.assert_array_equal(x[W_FILT], filt_before)  # bad samples not filtered
    assert x[I_SFAULTS] == 10
    assert x[I_FAULT] == (1.0 if code == SENSOR_NONFINITE else 0.0)
    # The sensor is good again (a jump is released by the opposite step)
    x = core.step(x, wrench_measured=w[30], **inp)
    assert x[I_SFAULT] == SENSOR_OK
    # the filter restarted at this sample: conditioned = deadband(w - bias), by hand
    np.testing.assert_allclose(x[W_FILT], w[30] - x[W_BIAS])
    np.testing.assert_allclose(x[W_COND], deadband_wrench(w[30] - x[W_BIAS], 0.5, 0.05))
    assert 0 < np.abs(x[Q_CMD] - q_held).max() <= core.config.max_command_step


def test_fdcc_stuck_and_dropped(arm):
    core = FDCCCore(arm, FDCCConfig(tare_duration=0.0, stuck_samples=3), DT)
    inp = _fdcc_inputs(arm)
    w = _samples(40, seed=2)
    x = core.initial_state(Q0)
    for k in range(10):
        x = core.step(x, wrench_measured=w[k], **inp)
    # a dropped sample: integration goes on with the last conditioned wrench, unfiltered
    cond, filt, q = x[W_COND].copy(), x[W_FILT].copy(), x[Q_CMD].copy()
    x = core.step(x, wrench_measured=w[9], **inp)
    assert x[I_SFAULT] == SENSOR_DROPPED
    np.testing.assert_array_equal(x[W_COND], cond)
    np.testing.assert_array_equal(x[W_FILT], filt)
    assert np.abs(x[Q_CMD] - q).max() > 0  # not held
    x = core.step(x, wrench_measured=w[9], **inp)
    assert x[I_SFAULT] == SENSOR_DROPPED
    q_before = x[Q_CMD].copy()
    x = core.step(x, wrench_measured=w[9], **inp)  # third repeat: stuck, held
    assert x[I_SFAULT] == SENSOR_STUCK
    np.testing.assert_array_equal(x[Q_CMD], q_before)
    x = core.step(x, wrench_measured=w[10], **inp)
    assert x[I_SFAULT] == SENSOR_OK


def test_fdcc_sensor_fault_port(arm):
    from drake_vic.control.fdcc import FDCC

    dut = FDCC(config=FDCCConfig(tare_duration=0.0))
    ctx = dut.CreateDefaultContext()
    inp = _fdcc_inputs(arm)
    names = {"q_measured": "joint_position_measured", "v_measured": "joint_velocity_measured"}
    for k, v in inp.items():
        dut.GetInputPort(names.get(k, k)).FixValue(ctx, v)
    dut.GetInputPort("wrench_measured").FixValue(ctx, [0, 0, 2000.0, 0, 0, 0])
    ctx.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value())
    assert dut.GetOutputPort("sensor_fault").Eval(ctx)[0] == SENSOR_SATURATED


