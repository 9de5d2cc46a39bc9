"""``drake-vic bench --quick`` runs, prints every figure and writes every JSON key (its
numbers are machine-dependent and are not asserted)."""

import json
import math
import subprocess
import sys

import pytest


@pytest.mark.slow  # the whole bench, shortened: in the slow suite (CI runs it)
def test_bench_quick(tmp_path):
    out = tmp_path / "bench.json"
    r = subprocess.run([sys.executable, "-m", "drake_vic", "bench", "--quick", "--json",
                        str(out)], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    for label in ["real-time factor", "PeriodicDMP", "AFO", "AutonomyRegulator", "TankQP",
                  "FDCC", "all five systems", "OSQP update+solve", "duration sweep",
                  "DMP kernels", "peak resident memory", "per 2 ms step"]:
        assert label in r.stdout, label
    f = json.loads(out.read_text())
    assert set(f["real_time_factor"]) == {"closed_loop", "physics_alone", "ratio"}
    for key in ["PeriodicDMP", "AFO", "AutonomyRegulator", "TankQP", "FDCC", "stack", "OSQP"]:
        assert set(f["update_us"][key]) == {"median", "p99", "count"}
        assert f["update_us"][key]["count"] > 0 and math.isfinite(f["update_us"][key]["median"])
    # one update per system per 2 ms cycle over the closed-loop run
    assert abs(f["update_us"]["FDCC"]["count"] - f["simulated_s"] / 0.002) <= 2
    assert [row["simulated_s"] for row in f["duration_sweep"]] == [1.0, 2.0, 4.0]
    for row in f["duration_sweep"]:
        # the logged floats of one step (the sizes of the logged ports, in LOGGED_SIGNALS
        # order) x samples (one at t = 0, then one per 2 ms) x 8 bytes
        floats = 7 + 6 + 7 + 6 + 6 + 6 + 7 + 7 + 6 + 6 + 6 + 1 + 1 + 6 + 6 + 6 + 1 + 1 + 1 \
            + 6 + 6 + 1 + 1 + 1 \
            + 1 + 1 + 1 + 1 + 7 + 6 + 1 + 7 \
            + 1 + 1 \
            + 1 \
            + 1 \
            + 1 \
            + 1 \
            + 1 \
            + 1 + 1  # the AFO's selected channel and fundamental period; the DMP's learned
        # periods; the friction lead's estimate; the press depth; the timing follower's rate;
        # the regulator's resuming; the task recalled and its score (zeros: no library)
        samples = round(row["simulated_s"] / 0.002) + 1
        assert abs(row["log_mb"] - floats * samples * 8 / 1e6) < 1e-9
        # no Python object kept per sample: far fewer new objects than samples
        assert row["python_objects_growth"] < samples / 10
    assert [row["num_kernels"] for row in f["kernel_sweep"]] == [25, 50, 100]
    st = f["step_us"]
    assert set(st) == {"closed_loop", "physics_alone", "five_updates_mean", "rest"}
    # the five updates run inside the closed-loop step: a part of its time
    assert 0 < st["five_updates_mean"] < st["closed_loop"]
    assert f["peak_rss_mb"] > 0
    assert f["machine"]["versions"]["drake"]
