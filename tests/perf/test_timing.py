"""drake_vic.perf.timing: the percentile summary against values worked out by hand, and the
update timer's two modes (the state advances, or only the time)."""

import math

import numpy as np
import pytest
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_vic.perf.timing import benchmark_figures, percentiles, time_periodic_update


def test_percentiles_by_hand():
    # 1..100 us: median 50.5 us; p99 by linear interpolation at rank 0.99 * 99 = 98.01
    # between 99 and 100 us: 99.01 us
    p = percentiles(np.arange(1, 101) * 1e-6)
    assert math.isclose(p["median"], 50.5) and math.isclose(p["p99"], 99.01)
    assert p["count"] == 100
    empty = percentiles([])
    assert empty["count"] == 0 and math.isnan(empty["median"])
    # two samples 2 and 4 us: median 3, p99 = 2 + 0.99 * (4 - 2) = 3.98
    f = benchmark_figures([("x", [2e-6, 4e-6])])
    assert f == {"x_median_us": 3.0, "x_p99_us": pytest.approx(3.98)}


class _Counter(LeafSystem):
    def __init__(self):
        super().__init__()
        self.DeclareDiscreteState(BasicVector([0.0]))
        self.DeclarePeriodicDiscreteUpdateEvent(0.002, 0.0, self._update)

    def _update(self, context, discrete_state):
        discrete_state.get_mutable_vector(0).SetAtIndex(
            0, context.get_discrete_state(0).GetAtIndex(0) + 1.0)


def test_time_periodic_update_modes():
    system = _Counter()
    context = system.CreateDefaultContext()
    times = time_periodic_update(system, context, 7)
    assert times.shape == (7,) and np.all(times > 0)
    assert context.get_discrete_state(0).GetAtIndex(0) == 7.0  # ran on 7 times
    time_periodic_update(system, context, 5, advance_state=False)
    assert context.get_discrete_state(0).GetAtIndex(0) == 7.0  # the state left alone
