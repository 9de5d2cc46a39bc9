"""The simulated F/T fault injector: its corruption worked out sample by sample, the system
against its core, and the config's errors naming the field."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.sim.fault_injection import (
    FAULT_KINDS,
    FaultInjectorCore,
    SensorFaultConfig,
    SensorFaultInjector,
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


