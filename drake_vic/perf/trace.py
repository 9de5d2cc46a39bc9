"""Record the five controller systems' inputs and states in a closed loop, and replay them.

A regression check for optimisations of the per-cycle code: ``record`` runs the bench
scenario (``drake-vic bench``'s teach-then-run line) and stores, for every control cycle of
each of the five systems, the values of its input ports, its discrete state before the
update and after it. ``check`` builds the same systems afresh and replays each system's
updates in order on the recorded inputs and states, one system at a time (open loop, so a
difference cannot feed back), and reports per system the largest absolute difference of the
updated state, the number of cycles that are not bitwise the same, and the median and 99th
percentile time of one update on these recorded inputs (the system alone, outside the loop).

    python -m drake_vic.perf.trace record TRACE.npz [--duration 20]
    python -m drake_vic.perf.trace check TRACE.npz [--systems FDCC TankQP] [--tolerance 0]
        [--after-plant-step]

``check`` exits with 1 if a system differs by more than ``--tolerance`` (default 0: bitwise).
Replay is sequential with each system's own Python object, so non-semantic history (OSQP's
warm start) is rebuilt as in the loop. ``--after-plant-step`` advances a separate station
(sponge in contact) by one 2 ms step before each timed update, as happens between two
cycles of the loop: the difference to the plain replay is what the physics' use of the CPU
caches costs the update.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from drake_vic.perf.timing import percentiles

SYSTEM_NAMES = {
    "PeriodicDMP": "periodic_dmp",
    "AFO": "afo",
    "AutonomyRegulator": "autonomy_regulator",
    "TankQP": "tank_qp",
    "FDCC": "fdcc",
}


def _build(duration: float):
    from drake_vic.experiment.diagram import build_wiping_diagram
    from drake_vic.perf.bench import bench_scenario

    scenario = bench_scenario(max(duration, 30.0))
    return scenario, build_wiping_diagram(scenario=scenario)


def _state_groups(context) -> list[np.ndarray]:
    return [context.get_discrete_state(i).get_value().copy()
            for i in range(context.num_discrete_state_groups())]


def record(path: str, duration: float = 20.0) -> dict[str, int]:
    """Run the bench scenario for ``duration`` s, store every cycle of the five systems."""
    arrays = record_arrays(duration)
    np.savez_compressed(path, **arrays)
    return {key: len(arrays.get(f"{key}/x0/0", [])) for key in SYSTEM_NAMES}


def record_arrays(duration: float = 20.0) -> dict[str, np.ndarray]:
    """What :func:`record` stores, in memory (``"{system}/in/{port}"``, ``"{system}/x0/{i}"``,
    ``"{system}/x1/{i}"``, ``"duration"``). Compressing the file takes as long as the run:
    the DMP's state holds its catch-up buffer, ~10k floats per cycle."""
    from pydrake.systems.analysis import Simulator

    from drake_vic.perf.bench import SYSTEMS, _class

    # the update callbacks are bound when a system is built: patch the classes first
    rows: dict[str, dict[str, list]] = {key: {} for key in SYSTEM_NAMES}
    patched = []
    for key in SYSTEM_NAMES:
        cls = _class(*SYSTEMS[key])
        original = cls._update
        store = rows[key]

        def recording(self, context, discrete_state, _original=original, _store=store):
            for i in range(self.num_input_ports()):
                port = self.get_input_port(i)
                if not port.HasValue(context):
                    continue  # an optional input left unconnected (a task library's)
                _store.setdefault(f"in/{port.get_name()}", []).append(
                    np.array(port.Eval(context), float))
            for i, x in enumerate(_state_groups(context)):
                _store.setdefault(f"x0/{i}", []).append(x)
            out = _original(self, context, discrete_state)
            for i in range(discrete_state.num_groups()):
                _store.setdefault(f"x1/{i}", []).append(
                    discrete_state.get_vector(i).get_value().copy())
            return out

        cls._update = recording
        patched.append((cls, original))
    try:
        _, diagram = _build(duration)
        simulator = Simulator(diagram)
        simulator.set_target_realtime_rate(0.0)
        simulator.Initialize()
        simulator.AdvanceTo(duration)
    finally:
        for cls, original in patched:
            cls._update = original
    arrays = {f"{key}/{name}": np.array(values) for key, store in rows.items()
              for name, values in store.items()}
    arrays["duration"] = np.array(duration)
    return arrays


def _physics_stepper(scenario):
    """A function advancing a separate station (the bench's physics alone) by one step."""
    from drake_vic.perf.bench import physics_alone_simulator

    simulator = physics_alone_simulator(scenario)
    dt = scenario.station.time_step
    context = simulator.get_context()
    return lambda: simulator.AdvanceTo(context.get_time() + dt)


def check(path: str, systems: list[str] | None = None, *,
          after_plant_step: bool = False) -> dict[str, dict]:
    """Replay the recorded cycles; per system the largest state difference and the number
    of cycles that are not bitwise the same.

    ``after_plant_step``: before each replayed update (outside its timing), advance a
    separate station with the sponge in contact by one 2 ms step, as the closed loop does
    between two cycles of a system: the update then runs on caches the physics has used.
    """
    data = np.load(path)
    duration = float(data["duration"])
    scenario, diagram = _build(duration)
    between = _physics_stepper(scenario) if after_plant_step else (lambda: None)
    report = {}
    for key in systems or list(SYSTEM_NAMES):
        system = diagram.GetSubsystemByName(SYSTEM_NAMES[key])
        context = system.CreateDefaultContext()
        prefix = f"{key}/"
        names = [k[len(prefix):] for k in data.files if k.startswith(prefix)]
        inputs = {n[3:]: data[prefix + n] for n in names if n.startswith("in/")}
        groups = sorted(int(n[3:]) for n in names if n.startswith("x0/"))
        x0 = [data[f"{prefix}x0/{g}"] for g in groups]
        x1 = [data[f"{prefix}x1/{g}"] for g in groups]
        ports = {name: system.GetInputPort(name) for name in inputs}
        n = len(x0[0])
        worst, differing = 0.0, 0
        times = np.empty(n)
        for k in range(n):
            for name, port in ports.items():
                port.FixValue(context, inputs[name][k])
            for g in groups:
                context.SetDiscreteState(g, x0[g][k])
            context.SetTime(0.002 * (k + 1))
            between()
            t0 = time.perf_counter()
            new = system.EvalUniquePeriodicDiscreteUpdate(context)
            times[k] = time.perf_counter() - t0
            same = True
            for g in groups:
                got = new.get_vector(g).get_value()
                diff = np.abs(got - x1[g][k])
                diff = np.where(np.isnan(got) & np.isnan(x1[g][k]), 0.0, diff)
                worst = max(worst, float(np.nanmax(diff, initial=0.0)))
                same = same and bool(np.array_equal(got, x1[g][k], equal_nan=True))
            differing += not same
        timing = percentiles(times)
        report[key] = {"cycles": n, "max_abs_diff": worst, "cycles_not_bitwise": differing,
                       "median_us": timing["median"], "p99_us": timing["p99"]}
    return report


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("record")
    r.add_argument("path")
    r.add_argument("--duration", type=float, default=20.0)
    c = sub.add_parser("check")
    c.add_argument("path")
    c.add_argument("--systems", nargs="*", choices=list(SYSTEM_NAMES), default=None)
    c.add_argument("--tolerance", type=float, default=0.0)
    c.add_argument("--after-plant-step", action="store_true",
                   help="step a separate station by 2 ms before each replayed update")
    args = p.parse_args(argv)
    if args.command == "record":
        counts = record(args.path, args.duration)
        print("recorded cycles: " + ", ".join(f"{k} {v}" for k, v in counts.items()))
        return 0
    report = check(args.path, args.systems, after_plant_step=args.after_plant_step)
    bad = False
    for key, r in report.items():
        print(f"{key:<18s} cycles {r['cycles']:6d}  max |diff| {r['max_abs_diff']:.3e}  "
              f"not bitwise {r['cycles_not_bitwise']:5d}  update median {r['median_us']:6.1f} us "
              f"p99 {r['p99_us']:6.1f} us")
        bad = bad or r["max_abs_diff"] > args.tolerance
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
