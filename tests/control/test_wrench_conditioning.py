"""The controller's F/T conditioning: the fault detector's codes on hand-made sequences, the
conditioner's cycle (its float form against its array form), and what FDCC does on each
code."""

import math

import numpy as np
import pytest

from drake_vic.control.fdcc_core import STATE_LAYOUT, FDCCConfig, FDCCCore
from drake_vic.control.virtual_arm import VirtualArm
from drake_vic.control.wrench_conditioning import (
    CONDITIONER_LAYOUT,
    DETECTOR_LAYOUT,
    SENSOR_DROPPED,
    SENSOR_FAULT_CODES,
    SENSOR_JUMP,
    SENSOR_NONFINITE,
    SENSOR_OK,
    SENSOR_SATURATED,
    SENSOR_STUCK,
    WrenchConditioner,
    WrenchFaultDetector,
    deadband_wrench,
)

DT = 0.002
L = STATE_LAYOUT


def _samples(n, seed=0):
    """n noisy, distinct F/T samples (rows of 6)."""
    rng = np.random.default_rng(seed)
    return np.array([1.0, -2.0, 5.0, 0.1, 0.0, -0.05]) + 0.2 * rng.standard_normal((n, 6))


# ------------------------------------------------------------------ the detector


def _detector(stuck=3):
    return WrenchFaultDetector([100.0] * 3 + [10.0] * 3, stuck, 20.0, 2.0)


def test_detector_codes_by_hand():
    det = _detector()
    s = DETECTOR_LAYOUT.zeros()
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
    s = DETECTOR_LAYOUT.zeros()
    w = np.ones(6)
    assert [det.check(s, w) for _ in range(10)] == [SENSOR_OK] * 10


# ------------------------------------------------------------------ the conditioner


def test_deadband_by_hand():
    # |f| = 5 N with d = 0.5 N: |out| = 5 - 0.25/5 = 4.95 N, same direction.
    out = deadband_wrench(np.array([3.0, 4.0, 0.0, 0.0, 0.0, 0.0]), 0.5, 0.05)
    np.testing.assert_allclose(out[:3], np.array([3.0, 4.0, 0.0]) * 4.95 / 5.0)
    # Below the deadband: zero; the torque part on its own norm.
    out = deadband_wrench(np.array([0.3, 0.0, -0.3, 0.0, 0.1, 0.0]), 0.5, 0.05)
    np.testing.assert_allclose(out[:3], 0.0)
    assert out[4] == pytest.approx(0.1 - 0.05**2 / 0.1)
    # Continuous at the threshold.
    assert np.linalg.norm(deadband_wrench(np.array([0.5 + 1e-9, 0, 0, 0, 0, 0]), 0.5, 0.05)) < 1e-8


def test_conditioner_tare_lowpass_and_noise():
    cfg = FDCCConfig(wrench_lowpass_cutoff=30.0, deadband_force=0.0, deadband_torque=0.0)
    c = WrenchConditioner(cfg, DT)
    assert c.tare_samples == 100
    rng = np.random.default_rng(0)
    bias, n = np.zeros(6), 0.0
    samples = 0.3 + 0.2 * rng.standard_normal((100, 6))
    for w in samples:
        bias, n = c.tare(bias, n, w)
    np.testing.assert_allclose(bias, samples.mean(axis=0), atol=1e-12)
    # Step response of the first-order filter: 1 - (1 - alpha)^k, alpha = 1 - e^(-2 pi fc dt).
    alpha = 1.0 - math.exp(-2 * math.pi * 30.0 * DT)
    filt = np.zeros(6)
    step = np.array([1.0, 0, 0, 0, 0, 0])
    for _ in range(10):
        filt, h = c.condition(filt, np.zeros(6), step)
    assert h[0] == pytest.approx(1.0 - (1.0 - alpha) ** 10)
    # White noise std is reduced by sqrt(alpha / (2 - alpha)).
    filt = np.zeros(6)
    out = []
    for w in 0.2 * rng.standard_normal((20000, 6)):
        filt, h = c.condition(filt, np.zeros(6), w)
        out.append(h)
    std = np.std(np.array(out)[1000:], axis=0)
    np.testing.assert_allclose(std, 0.2 * math.sqrt(alpha / (2 - alpha)), rtol=0.08)


def _conditioner_inputs(n, seed):
    """n raw samples with every kind of fault in them: saturated, repeated (dropped and
    stuck), bias steps and non-finite ones (rows of 6)."""
    rng = np.random.default_rng(seed)
    w = _samples(n, seed)
    for k in range(n):
        u = rng.uniform()
        if u < 0.05:
            w[k, rng.integers(6)] = 600.0 * rng.choice([-1.0, 1.0])  # at the rail
        elif u < 0.15 and k:
            w[k:k + rng.integers(1, 5)] = w[k - 1]  # not refreshed for 1 to 4 cycles
        elif u < 0.2:
            w[k:, rng.integers(3)] += rng.choice([-40.0, 40.0])  # a bias step
        elif u < 0.23:
            w[k, rng.integers(6)] = rng.choice([np.nan, np.inf])
    return w


@pytest.mark.parametrize("layout", [None, STATE_LAYOUT], ids=["own", "fdcc"])
@pytest.mark.parametrize("seed", range(3))
def test_conditioner_float_form_is_bitwise_the_array_form(layout, seed):
    # step_floats (the fast path's) against step (the readable form), cycle by cycle on
    # the same state, over samples with every fault (a non-finite one is skipped, as FDCC
    # does); the tare window short so that the filter runs
    cfg = FDCCConfig(tare_duration=0.02, stuck_samples=3, jump_hold_time=0.02)
    cond = WrenchConditioner(cfg, DT, layout)
    x = cond.layout.zeros()
    codes = set()
    for w in _conditioner_inputs(600, seed):
        st = x.tolist()
        if np.all(np.isfinite(w)):
            code, taring = cond.step(x, w)
            assert cond.step_floats(st, w.tolist()) == (code, taring)
        else:
            code = cond.skip(x, False)
            assert cond.skip(st, False) == code == SENSOR_NONFINITE
        codes.add(code)
        assert np.array(st).tobytes() == x.tobytes()
    assert codes == set(SENSOR_FAULT_CODES)  # every code was met


def test_conditioner_cycle_by_hand():
    cfg = FDCCConfig(tare_duration=3 * DT, deadband_force=0.5, deadband_torque=0.05,
                     stuck_samples=5)
    cond = WrenchConditioner(cfg, DT)
    C = CONDITIONER_LAYOUT
    x = C.zeros()
    w = _samples(10, seed=4)
    # the tare window: three samples averaged, h = 0; a dropped one is not averaged
    assert cond.step(x, w[0]) == (SENSOR_OK, True)
    assert cond.step(x, w[0]) == (SENSOR_DROPPED, True)
    assert cond.step(x, w[1]) == (SENSOR_OK, True)
    assert cond.step(x, w[2]) == (SENSOR_OK, True)
    assert not cond.taring(x)
    bias = x[C.wrench_bias].copy()
    np.testing.assert_allclose(bias, w[:3].mean(axis=0), rtol=1e-14)
    assert np.all(x[C.wrench_conditioned] == 0.0)
    # then the low-pass from y = 0: y = alpha (w - bias), h = deadband(y)
    alpha = 1.0 - math.exp(-2 * math.pi * 60.0 * DT)
    assert cond.alpha == pytest.approx(alpha, rel=1e-15)
    assert cond.step(x, w[3]) == (SENSOR_OK, False)
    y = alpha * (w[3] - bias)
    np.testing.assert_allclose(x[C.wrench_filtered], y, rtol=1e-14)
    np.testing.assert_allclose(x[C.wrench_conditioned], deadband_wrench(y, 0.5, 0.05),
                               rtol=1e-14)
    # a dropped sample: h and y as they were
    h, y = x[C.wrench_conditioned].copy(), x[C.wrench_filtered].copy()
    assert cond.step(x, w[3]) == (SENSOR_DROPPED, False)
    np.testing.assert_array_equal(x[C.wrench_conditioned], h)
    np.testing.assert_array_equal(x[C.wrench_filtered], y)
    # a saturated one: a hold, nothing but the detector's state and the counts changes
    before = x.copy()
    assert cond.step(x, w[4] + [600.0, 0, 0, 0, 0, 0]) == (SENSOR_SATURATED, False)
    changed = np.flatnonzero(x != before)
    assert set(changed) <= set(range(C.detector.start, C.detector.stop)) | {
        C.sensor_fault, C.sensor_faults}
    assert x[C.sensor_faults] == 3  # the two drops and the saturation
    # the first good sample after the hold restarts the filter at itself: y = w - bias
    assert cond.step(x, w[5]) == (SENSOR_OK, False)
    np.testing.assert_array_equal(x[C.wrench_filtered], w[5] - bias)


def test_conditioner_skip_forgets_the_detectors_history():
    cond = WrenchConditioner(FDCCConfig(tare_duration=0.0, stuck_samples=3), DT)
    C = CONDITIONER_LAYOUT
    x = C.zeros()
    w = _samples(3, seed=6)
    cond.step(x, w[0])
    assert cond.skip(x, True) == SENSOR_OK  # another input was bad: the sample unchecked
    assert cond.step(x, w[0]) == (SENSOR_DROPPED, False)  # still compared with w[0]
    assert cond.skip(x, False) == SENSOR_NONFINITE
    assert x[C.sensor_faults] == 2
    # after a non-finite sample nothing is compared: a repeat or a jump is not seen
    assert cond.step(x, w[0]) == (SENSOR_OK, False)
    cond.skip(x, False)
    assert cond.step(x, w[1] + [100.0, 0, 0, 0, 0, 0]) == (SENSOR_OK, False)


def test_conditioner_needs_its_parts_in_the_layout():
    from drake_vic.control.state_layout import StateLayout

    with pytest.raises(ValueError, match="tare_count"):
        WrenchConditioner(FDCCConfig(), DT, StateLayout(
            wrench_conditioned=6, wrench_filtered=6, wrench_bias=6,
            detector=DETECTOR_LAYOUT.size, sensor_fault=(), sensor_faults=()))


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
    assert np.abs(x[L.v_virtual]).max() > 0
    q_held = x[L.q_command].copy()
    filt_before = x[L.wrench_filtered].copy()
    for k in range(20, 30):
        x = core.step(x, wrench_measured=bad(w[k]), **inp)
        assert x[L.sensor_fault] == code  # detected on the first faulty sample
        np.testing.assert_array_equal(x[L.q_command], q_held)  # held exactly
        assert np.all(x[L.v_virtual] == 0.0)
        np.testing.assert_array_equal(x[L.wrench_filtered], filt_before)  # bad samples not filtered
    assert x[L.sensor_faults] == 10
    assert x[L.input_fault] == (1.0 if code == SENSOR_NONFINITE else 0.0)
    # The sensor is good again (a jump is released by the opposite step)
    x = core.step(x, wrench_measured=w[30], **inp)
    assert x[L.sensor_fault] == SENSOR_OK
    # the filter restarted at this sample: conditioned = deadband(w - bias), by hand
    np.testing.assert_allclose(x[L.wrench_filtered], w[30] - x[L.wrench_bias])
    np.testing.assert_allclose(x[L.wrench_conditioned], deadband_wrench(w[30] - x[L.wrench_bias], 0.5, 0.05))
    assert 0 < np.abs(x[L.q_command] - q_held).max() <= core.config.max_command_step


def test_fdcc_stuck_and_dropped(arm):
    core = FDCCCore(arm, FDCCConfig(tare_duration=0.0, stuck_samples=3), DT)
    inp = _fdcc_inputs(arm)
    w = _samples(40, seed=2)
    x = core.initial_state(Q0)
    for k in range(10):
        x = core.step(x, wrench_measured=w[k], **inp)
    # a dropped sample: integration goes on with the last conditioned wrench, unfiltered
    cond, filt, q = x[L.wrench_conditioned].copy(), x[L.wrench_filtered].copy(), x[L.q_command].copy()
    x = core.step(x, wrench_measured=w[9], **inp)
    assert x[L.sensor_fault] == SENSOR_DROPPED
    np.testing.assert_array_equal(x[L.wrench_conditioned], cond)
    np.testing.assert_array_equal(x[L.wrench_filtered], filt)
    assert np.abs(x[L.q_command] - q).max() > 0  # not held
    x = core.step(x, wrench_measured=w[9], **inp)
    assert x[L.sensor_fault] == SENSOR_DROPPED
    q_before = x[L.q_command].copy()
    x = core.step(x, wrench_measured=w[9], **inp)  # third repeat: stuck, held
    assert x[L.sensor_fault] == SENSOR_STUCK
    np.testing.assert_array_equal(x[L.q_command], q_before)
    x = core.step(x, wrench_measured=w[10], **inp)
    assert x[L.sensor_fault] == SENSOR_OK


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


