"""perf/trace: the replay of recorded closed-loop cycles reproduces the loop bitwise (the
systems are deterministic functions of their inputs and state), and a changed system is
reported."""

import numpy as np

from drake_vic.perf import trace


def test_replay_reproduces_the_loop_and_detects_a_change(tmp_path):
    path = tmp_path / "trace.npz"
    counts = trace.record(str(path), duration=0.2)
    assert counts == {key: 100 for key in trace.SYSTEM_NAMES}  # one update per 2 ms
    report = trace.check(str(path))
    for key, r in report.items():
        assert r["cycles"] == 100, key
        assert r["max_abs_diff"] == 0.0 and r["cycles_not_bitwise"] == 0, key
    # corrupt one recorded post-update state: the check must see exactly that cycle
    data = dict(np.load(path))
    data["TankQP/x1/0"][50, 0] += 1.0
    np.savez(path, **data)
    r = trace.check(str(path), ["TankQP"], after_plant_step=True)["TankQP"]
    assert r["cycles_not_bitwise"] == 1 and abs(r["max_abs_diff"] - 1.0) < 1e-9
