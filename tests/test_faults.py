"""F/T sensor faults, piece by piece: the injector's corruption worked out sample by sample,
the injector system against its core, the detector's codes on hand-made sequences, what
FDCC does on each code, and the scenario fields that configure them."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.faults import (
    FAULT_KINDS,
    SENSOR_DROPPED,
    SENSOR_JUMP,
    SENSOR_NONFINITE,
    SENSOR_OK,
    SENSOR_SATURATED,
    SENSOR_STUCK,
    FaultInjectorCore,
    SensorFaultConfig,
    SensorFaultInjector,
    WrenchFaultDetector,
)
from drake_vic.fdcc import (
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

DT = 0.002


def _samples(n, seed=0):
    """n noisy, distinct F/T samples (rows of 6)."""
    rng = np.random.default_rng(seed)
    return np.array([1.0, -2.0, 5.0, 0.1, 0.0, -0.05]) + 0.2 * rng.standard_normal((n, 6))


def _inject(faults, w):
    core = FaultInjectorCore(faults, DT)
    out = np.empty_like(w)
    codes = np.empty(len(w), dtype=int)
    last = np.zeros(6)
    for k in range(len(w)):
        out[k], codes[k] = core.apply(k, w[k], last)
        last = out[k]
    return out, codes


# ------------------------------------------------------------------ the injector


def test_injector_windows_and_kinds_by_hand():
    w = _samples(20)
    # start 0.01 s = sample 5, duration 0.01 s: samples 5..9
    for kind, value, axes in [("nan", 0.0, [2]), ("inf", -1.0, [0, 4]), ("stuck", 0.0, [0]),
                              ("saturated", 500.0, [1, 2]), ("bias_step", 30.0, [1]),
                              ("dropped", 0.5, [0])]:
        out, codes = _inject([SensorFaultConfig(kind, 0.01, 0.01, value, axes)], w)
        inside = np.zeros(20, bool)
        inside[5:10] = True
        np.testing.assert_array_equal(out[~inside], w[~inside])
        assert np.all(codes[inside] == 1 + FAULT_KINDS.index(kind))
        assert np.all(codes[~inside] == 0)
        win = out[inside]
        others = [a for a in range(6) if a not in axes]
        if kind == "nan":
            assert np.all(np.isnan(win[:, 2]))
            np.testing.assert_array_equal(win[:, others], w[inside][:, others])
        elif kind == "inf":
            assert np.all(win[:, [0, 4]] == -math.inf)
        elif kind == "stuck":  # every axis frozen at sample 4
            np.testing.assert_array_equal(win, np.tile(w[4], (5, 1)))
        elif kind == "saturated":  # w[:, 1] ~ -2 < 0, w[:, 2] ~ 5 > 0
            assert np.all(win[:, 1] == -500.0) and np.all(win[:, 2] == 500.0)
        elif kind == "bias_step":
            np.testing.assert_allclose(win[:, 1], w[inside][:, 1] + 30.0)
        elif kind == "dropped":  # half the samples, evenly: j = 1, 3 -> samples 6, 8
            np.testing.assert_array_equal(out[6], w[5])
            np.testing.assert_array_equal(out[8], w[7])
            for k in (5, 7, 9):
                np.testing.assert_array_equal(out[k], w[k])


def test_injector_system_matches_core():
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import LogVectorOutput, Sine

    faults = [SensorFaultConfig("stuck", 0.02, 0.02), SensorFaultConfig("dropped", 0.05, 0.02, 0.5),
              SensorFaultConfig("bias_step", 0.08, 0.01, 7.0, [2])]
    builder = DiagramBuilder()
    amp, freq, phase = np.arange(1.0, 7.0), np.full(6, 30.0), np.zeros(6)
    src = builder.AddSystem(Sine(amp, freq, phase))
    inj = builder.AddSystem(SensorFaultInjector(faults, time_step=DT))
    builder.Connect(src.get_output_port(0), inj.GetInputPort("wrench_in"))
    log = LogVectorOutput(inj.GetOutputPort("wrench_out"), builder, DT)
    code_log = LogVectorOutput(inj.GetOutputPort("fault_injected"), builder, DT)
    diagram = builder.Build()
    sim = Simulator(diagram)
    sim.AdvanceTo(0.1)
    ctx = sim.get_context()
    data = log.FindLog(ctx)
    t = data.sample_times()
    got = data.data().T
    codes = code_log.FindLog(ctx).data()[0]
    true = amp * np.sin(np.outer(t, freq))
    want, want_codes = _inject(faults, true)
    np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_array_equal(codes, want_codes)
    assert (want_codes > 0).sum() == 10 + 10 + 5  # the windows were exercised


@pytest.mark.parametrize("over, field", [
    ({"kind": "smoke"}, "kind"), ({"duration": 0.0}, "duration"), ({"start": -1.0}, "start"),
    ({"axes": [6]}, "axes"), ({"axes": []}, "axes"),
    ({"kind": "saturated", "value": 0.0}, "value"),
    ({"kind": "dropped", "value": 1.5}, "value"), ({"kind": "dropped", "value": 0.0}, "value"),
])
def test_fault_config_errors_name_the_field(over, field):
    with pytest.raises(ConfigError) as info:
        SensorFaultConfig(**over).validate("sensor_faults[3]")
    assert f"sensor_faults[3].{field}" in str(info.value)
    assert "expected" in str(info.value)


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
    from drake_vic.fdcc import rotation_to_quat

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
    from drake_vic.fdcc import FDCC

    dut = FDCC(config=FDCCConfig(tare_duration=0.0))
    ctx = dut.CreateDefaultContext()
    inp = _fdcc_inputs(arm)
    names = {"q_measured": "joint_position_measured", "v_measured": "joint_velocity_measured"}
    for k, v in inp.items():
        dut.GetInputPort(names.get(k, k)).FixValue(ctx, v)
    dut.GetInputPort("wrench_measured").FixValue(ctx, [0, 0, 2000.0, 0, 0, 0])
    ctx.SetDiscreteState(dut.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().value())
    assert dut.GetOutputPort("sensor_fault").Eval(ctx)[0] == SENSOR_SATURATED


# ------------------------------------------------------------------ scenario fields


def test_scenario_sensor_faults_from_yaml(tmp_path):
    from drake_vic.scenario import load_scenario

    f = tmp_path / "s.yaml"
    f.write_text("sensor_faults:\n  - {kind: bias_step, start: 2.5, duration: 0.3, "
                 "value: 40.0, axes: [1]}\n")
    s = load_scenario(f)
    assert s.sensor_faults == [SensorFaultConfig("bias_step", 2.5, 0.3, 40.0, [1])]
    f.write_text("sensor_faults:\n  - {kind: dropped, value: 2.0}\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert str(f) in msg and "sensor_faults[0].value" in msg and "2.0" in msg


def _box_top_extent(sdf_name, link_collisions):
    """Half-extents (x, y) of the union of the named collision boxes of a model file
    (read as text: the files use the undeclared ``drake:`` prefix)."""
    import re

    from drake_vic.paths import model_path

    text = model_path(sdf_name).read_text()
    xs, ys = [], []
    for name, body in re.findall(r'<collision name="([^"]+)">(.*?)</collision>', text, re.S):
        if name not in link_collisions:
            continue
        pose = [float(v) for v in re.search(r"<pose>(.*?)</pose>", body).group(1).split()]
        size = [float(v) for v in re.search(r"<size>(.*?)</size>", body).group(1).split()]
        xs += [pose[0] - size[0] / 2, pose[0] + size[0] / 2]
        ys += [pose[1] - size[1] / 2, pose[1] + size[1] / 2]
    return max(xs), max(ys)


def test_surface_extents_match_the_models():
    from drake_vic.scenario import SURFACE_HALF_EXTENTS

    assert SURFACE_HALF_EXTENTS["table"] == pytest.approx(
        _box_top_extent("table.sdf", {"top_collision"}))
    assert SURFACE_HALF_EXTENTS["board"] == pytest.approx(
        _box_top_extent("board.sdf", {"board_collision"}))
    # T-slot: 0.45 m long; the 90 mm profile's sides reach y = +-(0.039 + 0.006)
    hx, hy = _box_top_extent("tslot_profile.sdf", {"core_collision", "side_up_p_collision",
                                                   "side_up_n_collision"})
    assert SURFACE_HALF_EXTENTS["tslot"] == pytest.approx((hx, hy))


@pytest.mark.parametrize("demo, ok", [
    ("{surface: board, center: [0.15, 0.0], size: [0.15]}", False),  # x up to 0.225 > 0.2
    ("{surface: board, center: [0.12, 0.0], size: [0.15]}", True),  # x up to 0.195
    ("{surface: board, center: [0.0, 0.0], size: [0.15], direction_deg: 90}", True),
    ("{surface: board, shape: circle, center: [0.0, 0.1], size: [0.03]}", False),  # y 0.16
    ("{surface: tslot, center: [0.0, 0.0], size: [0.1], direction_deg: 90}", False),
    ("{surface: table, center: [0.45, 0.0], size: [0.2]}", False),  # past the table edge
])
def test_demonstration_off_its_surface(tmp_path, demo, ok):
    from drake_vic.scenario import load_scenario

    f = tmp_path / "s.yaml"
    f.write_text(f"demonstrations:\n  - {demo}\n")
    if ok:
        load_scenario(f)
        return
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert str(f) in msg and "demonstrations[0].center" in msg and "expected within" in msg
