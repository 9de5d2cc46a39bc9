"""Micro-benchmark: one control cycle of each of the five controller systems, alone.

Each system gets a context with fixed, plausible inputs (the TCP pointing down, moving at
10 cm/s with a 5 mm error, gamma = 0.5, a 3 N contact), and its periodic discrete update is
evaluated repeatedly through Drake (``EvalUniquePeriodicDiscreteUpdate``, the same callback
the Simulator runs each 2 ms). Medians and 99th percentiles over ``--cycles`` calls, in us.
The closed-loop figures (all five inside the loop, the RTF) are ``drake-vic bench``.

    python -m drake_vic.perf.microbench [--cycles 3000] [--json FILE]
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from drake_vic.perf.timing import percentiles, time_periodic_update


def _inputs():
    q_down = np.array([0.0, 1.0, 0.0, 0.0])  # TCP z pointing down (180 deg about x)
    pose = np.r_[0.4, 0.1, 0.85, q_down]
    pose_d = pose.copy()
    pose_d[:3] += [0.005, 0.0, 0.002]
    twist = np.array([0.1, 0.0, 0.0, 0.0, 0.0, 0.05])
    return {
        "pose_measured": pose, "pose_desired": pose_d, "twist_measured": twist,
        "twist_desired": twist * 0.9, "learning_factor": [0.25], "period": [4.0],
        "autonomy": [0.5], "tank_power": [0.1], "stiffness": [600, 600, 600, 60, 60, 70],
        "damping": [35, 35, 35, 3.5, 3.5, 3.5], "wrench_measured": [0.2, 0.1, -3.0, 0, 0, 0],
    }


def _systems():
    from drake_vic import AFO, FDCC, AutonomyRegulator, PeriodicDMP, TankQP
    from drake_vic.sim.station import StationConfig

    q0 = np.asarray(StationConfig().initial_joint_positions)
    pose = _inputs()["pose_measured"]
    return {
        "PeriodicDMP": (PeriodicDMP(initial_pose=pose), {}),
        "AFO": (AFO(), {}),
        "AutonomyRegulator": (AutonomyRegulator(), {}),
        "TankQP": (TankQP(), {}),
        "FDCC": (FDCC(), {"joint_position_measured": q0, "joint_velocity_measured": np.zeros(6)}),
    }


def measure(cycles: int = 3000) -> dict:
    out = {}
    values = _inputs()
    for name, (system, extra) in _systems().items():
        context = system.CreateDefaultContext()
        for i in range(system.num_input_ports()):
            port = system.get_input_port(i)
            value = extra.get(port.get_name(), values.get(port.get_name()))
            port.FixValue(context, np.asarray(value, float))
        # the same state every call (only the time advances, invalidating the cached update)
        p = percentiles(time_periodic_update(system, context, cycles, advance_state=False))
        out[name] = {"median_us": p["median"], "p99_us": p["p99"]}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cycles", type=int, default=3000)
    p.add_argument("--json", default=None)
    args = p.parse_args(argv)
    figures = measure(args.cycles)
    print(f"{'system (one 2 ms cycle)':<24s} {'median us':>10s} {'p99 us':>10s}")
    for name, f in figures.items():
        print(f"{name:<24s} {f['median_us']:10.1f} {f['p99_us']:10.1f}")
    total = sum(f["median_us"] for f in figures.values())
    print(f"{'sum of medians':<24s} {total:10.1f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(figures, fh, indent=2)
    return 0 if all(math.isfinite(f["median_us"]) for f in figures.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
