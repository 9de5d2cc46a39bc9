"""The per-system micro-benchmarks run and report positive, finite times (no speed is
asserted: timing belongs in benchmarks, not tests)."""

import numpy as np

from drake_vic.perf.module_benchmarks import fdcc_benchmark, tank_qp_benchmark


def test_fdcc_benchmark_runs():
    out = fdcc_benchmark(cycles=60)
    assert set(out) == {"core_median_us", "core_p99_us", "system_median_us",
                        "system_p99_us"}
    assert all(np.isfinite(v) and v > 0 for v in out.values())


def test_tank_qp_benchmark_runs():
    out = tank_qp_benchmark(cycles=60)
    assert {"osqp_median_us", "core_median_us", "system_median_us"} <= set(out)
    assert all(np.isfinite(v) and v > 0 for v in out.values())
