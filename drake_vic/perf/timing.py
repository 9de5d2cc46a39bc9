"""Timing helpers shared by the per-module ``benchmark`` functions, the micro-benchmark and
``drake-vic bench`` (medians and 99th percentiles; never asserted in tests)."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["benchmark_figures", "percentiles", "time_periodic_update"]


def time_periodic_update(system, context, cycles: int, *, advance_state: bool = True
                         ) -> np.ndarray:
    """Seconds per call of ``system``'s periodic discrete update on ``context`` (inputs
    fixed by the caller), ``cycles`` times. ``advance_state``: the update's result becomes
    the context's state (the system runs on); otherwise only the time advances, which
    invalidates the cached update so each call recomputes it from the same state."""
    times = np.empty(cycles)
    clock = time.perf_counter
    for k in range(cycles):
        if not advance_state:
            context.SetTime(0.002 * (k + 1))
        start = clock()
        values = system.EvalUniquePeriodicDiscreteUpdate(context)
        if advance_state:
            context.SetDiscreteState(values)
        times[k] = clock() - start
    return times


def percentiles(seconds) -> dict[str, float]:
    """``{"median", "p99"}`` in microseconds of the samples (seconds), ``"count"`` samples;
    NaN figures when there are none."""
    a = 1e6 * np.asarray(seconds, dtype=float)
    if a.size == 0:
        return {"median": float("nan"), "p99": float("nan"), "count": 0}
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "count": int(a.size)}


def benchmark_figures(samples) -> dict[str, float]:
    """``{f"{key}_median_us", f"{key}_p99_us"}`` for ``(key, seconds)`` pairs."""
    out = {}
    for key, seconds in samples:
        p = percentiles(seconds)
        out[f"{key}_median_us"] = p["median"]
        out[f"{key}_p99_us"] = p["p99"]
    return out
