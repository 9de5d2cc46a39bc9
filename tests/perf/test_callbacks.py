"""perf/callbacks: exclusive per-callback timing of the closed loop (the attribution, not
the speed: a sleep gives a known lower bound, nothing asserts how fast anything runs)."""

import time

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from drake_vic.perf.callbacks import CallbackTimers, format_report, profile_closed_loop

SLEEP = 0.02


class _Slow(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("y", 1, self._calc_slow)

    def _calc_slow(self, context, output):
        time.sleep(SLEEP)
        output.SetAtIndex(0, context.get_time())


class _Reader(LeafSystem):
    def __init__(self):
        super().__init__()
        self._u = self.DeclareVectorInputPort("u", 1)
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(0.01, 0.0, self._update)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_value(0)[0] = self._u.Eval(context)[0]


def test_nested_callback_time_is_counted_once_in_the_callee():
    from pydrake.systems.framework import LeafSystem as Original

    declare = Original.DeclareVectorOutputPort
    with CallbackTimers() as timers:
        builder = DiagramBuilder()
        slow = builder.AddSystem(_Slow())
        reader = builder.AddSystem(_Reader())
        builder.Connect(slow.get_output_port(), reader.get_input_port())
        diagram = builder.Build()
    assert Original.DeclareVectorOutputPort is declare  # the patches are undone
    simulator = Simulator(diagram)
    simulator.AdvanceTo(0.035)  # updates at 0, 0.01, 0.02, 0.03
    calls = timers.calls
    assert calls["_Reader:_update"] == 4 and calls["_Slow:_calc_slow"] == 4
    # the sleeps are the callee's: at least 4 x SLEEP there; the reader's own time excludes
    # them (it would be over 4 x SLEEP if the nested time were not subtracted)
    assert timers.exclusive["_Slow:_calc_slow"] >= 4 * SLEEP
    assert timers.exclusive["_Reader:_update"] < 4 * SLEEP


def test_closed_loop_profile_covers_every_python_system():
    report = profile_closed_loop(0.0, 0.1)
    assert report["steps"] == 50
    rows = report["callbacks"]
    for key in ("PeriodicDMP:_update", "AFO:_update", "AutonomyRegulator:_update",
                "TankQP:_update", "FDCC:_update", "FTSensor:_update", "ArmMeasurements:_calc",
                "GroundTruthPoses:_calc_truth", "ContactWrench:_calc",
                "SimulatedOperator:_calc_hand", "SimulatedOperator:_calc_wrench"):
        assert key in rows, key
    # one update per 2 ms step (the Simulator's step at t = 0.1 s is not taken)
    assert rows["FDCC:_update"]["calls_per_step"] == pytest.approx(1.0, abs=0.03)
    total = sum(r["us_per_step"] for r in rows.values())
    assert total == pytest.approx(report["python_us_per_step"])
    assert 0.0 < total < report["wall_us_per_step"]
    assert np.all([r["us_per_step"] >= 0.0 for r in rows.values()])
    assert "Python callbacks" in format_report(report)


def test_bad_window_is_rejected():
    with pytest.raises(ValueError, match="start"):
        profile_closed_loop(2.0, 1.0)
