"""The in-loop fast-path benchmark runs both cores and reports finite, positive times (no
speed is asserted: timing belongs in benchmarks)."""

import math

from drake_vic.perf.fast_paths_bench import format_table, measure


def test_measure_runs_both_cores_in_the_loop():
    figures = measure(duration=0.3, repeats=1, systems=["AutonomyRegulator"])
    f = figures["AutonomyRegulator"]
    assert len(f["runs"]["fast"]) == len(f["runs"]["readable"]) == 1
    for key in ("fast_us", "readable_us", "step_fast_us", "step_readable_us"):
        assert math.isfinite(f[key]) and f[key] > 0
    assert "AutonomyRegulator" in format_table(figures)
