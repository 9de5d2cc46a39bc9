"""``drake-vic bench``: where the time goes, measured in one process and one run so that
ratios hold on a noisy, shared machine.

Figures:

* real-time factor (simulated s per wall s) of the closed loop on a fixed 30 s
  teach-then-run scenario, of the same station with the same contact and a constant joint
  command instead of the controller (the physics alone), and their ratio; the two are
  advanced in turns (0.25 s each), so that the machine's drift hits both alike;
* per control cycle, each of the five systems' update time and the whole stack's (the sum
  of the five in the same cycle), median and 99th percentile, measured inside the loop;
* OSQP's update + solve time per cycle, median and 99th percentile;
* peak resident memory, and memory growth and wall time as the simulated duration doubles
  (with the log's size and the growth of the number of Python objects: the log is one C++
  buffer, no Python object per sample) and as the number of DMP kernels grows.

The timers wrap the systems' ``_update`` callbacks (and ``TankQPCore.osqp_solve``, the one
OSQP call of both TankQP cores, and ``InputPort.Eval`` to split each update into its input
evaluations and its own work) only for the duration of a measurement, with
``time.perf_counter``; they add ~1 us per call, so the real-time factors come from a run
without them and the per-system figures from a second run of the same closed loop with them.
"""

from __future__ import annotations

import contextlib
import json
import platform
import resource
import sys
import time
from pathlib import Path

import numpy as np

from drake_vic.perf.timing import percentiles

__all__ = ["run_benchmark", "bench_scenario", "physics_alone_simulator", "UpdateTimers", "main"]

SYSTEMS = {
    "PeriodicDMP": ("drake_vic.control.periodic_dmp", "PeriodicDMP"),
    "AFO": ("drake_vic.control.afo", "AFO"),
    "AutonomyRegulator": ("drake_vic.control.autonomy_regulator", "AutonomyRegulator"),
    "TankQP": ("drake_vic.control.tank_qp", "TankQP"),
    "FDCC": ("drake_vic.control.fdcc", "FDCC"),
}


def _class(module: str, name: str):
    import importlib

    return getattr(importlib.import_module(module), name)


class UpdateTimers(contextlib.AbstractContextManager):
    """Times every call of the five systems' ``_update`` and of the OSQP solve.

    An ``_update`` evaluates its input ports, and an input evaluated first in the cycle
    runs the upstream output callbacks (e.g. the station's forward kinematics, another
    system's output computed from its state): that time is counted in the update, and is
    also recorded apart (``input_times``, the top-level ``InputPort.Eval`` calls made
    inside each update), so that a system's own cost is ``update - inputs``.
    """

    def __init__(self):
        self.times: dict[str, list[float]] = {name: [] for name in SYSTEMS}
        self.times["OSQP"] = []
        self.input_times: dict[str, list[float]] = {name: [] for name in SYSTEMS}
        self._patches: list[tuple[type, str, object]] = []
        self._inputs_of_call: list[float] | None = None  # input time of the running update

    def _wrap(self, cls, attr, key):
        original = getattr(cls, attr)
        sink = self.times[key]
        clock = time.perf_counter

        def timed(*args, **kwargs):
            t0 = clock()
            out = original(*args, **kwargs)
            sink.append(clock() - t0)
            return out

        setattr(cls, attr, timed)
        self._patches.append((cls, attr, original))

    def _wrap_update(self, cls, key):
        original = cls._update
        sink = self.times[key]
        inputs = self.input_times[key]
        clock = time.perf_counter
        timers = self

        def timed(*args, **kwargs):
            outer = timers._inputs_of_call
            timers._inputs_of_call = acc = [0.0]
            t0 = clock()
            try:
                return original(*args, **kwargs)
            finally:
                sink.append(clock() - t0)
                inputs.append(acc[0])
                timers._inputs_of_call = outer

        cls._update = timed
        self._patches.append((cls, "_update", original))

    def _wrap_input_eval(self):
        from pydrake.systems.framework import InputPort

        original = InputPort.Eval
        clock = time.perf_counter
        timers = self

        def timed_eval(port, context):
            acc = timers._inputs_of_call
            if acc is None:
                return original(port, context)
            timers._inputs_of_call = None  # nested evaluations belong to this one
            t0 = clock()
            try:
                return original(port, context)
            finally:
                acc[0] += clock() - t0
                timers._inputs_of_call = acc

        InputPort.Eval = timed_eval
        self._patches.append((InputPort, "Eval", original))

    def __enter__(self):
        for key, (module, name) in SYSTEMS.items():
            self._wrap_update(_class(module, name), key)
        self._wrap(_class("drake_vic.control.tank_qp_core", "TankQPCore"), "osqp_solve", "OSQP")
        self._wrap_input_eval()
        return self

    def __exit__(self, *exc):
        for cls, attr, original in reversed(self._patches):
            setattr(cls, attr, original)
        self._patches.clear()
        return False

    def stack_samples(self) -> np.ndarray:
        """Seconds per cycle spent in the five updates together (sum over the systems)."""
        n = min(len(v) for k, v in self.times.items() if k != "OSQP")
        return np.sum([np.asarray(v[:n]) for k, v in self.times.items() if k != "OSQP"],
                      axis=0)

    def stats_us(self) -> dict[str, dict[str, float]]:
        """Per system, OSQP and the stack (the five summed per cycle): median, p99 in us."""
        out = {key: percentiles(values) for key, values in self.times.items()}
        out["stack"] = percentiles(self.stack_samples())
        return out

    def own_stats_us(self) -> dict[str, dict[str, float]]:
        """Per system: its input evaluations and its update without them, and the stack's
        own time (median, p99 in us)."""
        out = {}
        n = min(len(v) for v in self.input_times.values())
        stack = np.zeros(n)
        for key, values in self.input_times.items():
            inputs = np.asarray(values)
            own = np.asarray(self.times[key][: len(values)]) - inputs
            out[key] = {"inputs": percentiles(inputs), "own": percentiles(own)}
            stack += own[:n]
        out["stack"] = {"own": percentiles(stack)}
        return out


def bench_scenario(duration: float = 30.0, num_kernels: int | None = None):
    """The fixed teach-then-run scenario: 2 s still, a line taught for 4 periods of 4 s
    (after a 3 s approach), then the robot alone until ``duration``."""
    from drake_vic.experiment.scenario import load_scenario

    s = load_scenario("edge")
    s.name = "bench"
    s.standstill = 2.0
    d = s.demonstrations[0]
    d.cycles = 4
    release = s.standstill + s.operator.approach_time + d.cycles * d.period
    d.autonomous_duration = max(duration - release, 0.0)
    if num_kernels is not None:
        s.controller.dmp.num_kernels = num_kernels
    return s


def _rss_mb() -> float:
    """Current resident memory (MB) from /proc, or the peak where /proc is missing."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        import os

        return pages * os.sysconf("SC_PAGE_SIZE") / 1e6
    except (OSError, ValueError):
        return _peak_rss_mb()


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1e6 if sys.platform == "darwin" else peak / 1e3


def _closed_loop(scenario, duration):
    """``run_scenario`` and its simulation's wall time (AdvanceTo, as for the physics
    alone: not the diagram's build nor the metrics after the run)."""
    from drake_vic.experiment.run import run_scenario

    result = run_scenario(scenario, duration=duration)
    return result, result.wall_time


def physics_alone_simulator(scenario):
    """The station with the sponge pressed on the board by a constant command (no
    controller, no operator, no disturbance: the zero sources of the closed loop)."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from drake_vic.experiment.diagram import ZeroSource
    from drake_vic.sim.station import MakeWipingStation, press_configuration

    builder = DiagramBuilder()
    station = builder.AddSystem(MakeWipingStation(scenario.station))
    q_press = press_configuration(scenario.station, depth=0.01)
    command = builder.AddSystem(ConstantVectorSource(np.asarray(q_press, float)))
    builder.Connect(command.get_output_port(), station.GetInputPort("joint_position_command"))
    for name, size in (("operator_wrench", 6), ("board_displacement", 3)):
        zero = builder.AddSystem(ZeroSource(size))
        builder.Connect(zero.get_output_port(), station.GetInputPort(name))
    sim = Simulator(builder.Build())
    sim.set_target_realtime_rate(0.0)
    sim.Initialize()
    return sim


def _memory_run(scenario, duration: float) -> dict:
    """Wall time, resident-memory growth and Python-object growth of one closed-loop run
    of ``duration``, measured with the diagram (and its log) still alive; ``log_mb`` is
    the logged data itself (samples x logged floats x 8 bytes)."""
    import gc

    from pydrake.systems.analysis import Simulator

    from drake_vic.experiment.diagram import LOGGER, build_wiping_diagram

    diagram = build_wiping_diagram(scenario=scenario)
    sim = Simulator(diagram)
    sim.set_target_realtime_rate(0.0)
    sim.Initialize()
    gc.collect()
    rss0, objects0 = _rss_mb(), len(gc.get_objects())
    t0 = time.perf_counter()
    sim.AdvanceTo(duration)
    wall = time.perf_counter() - t0
    gc.collect()
    rss1, objects1 = _rss_mb(), len(gc.get_objects())
    log = diagram.GetSubsystemByName(LOGGER).FindLog(sim.get_context())
    return {"simulated_s": duration, "wall_s": wall, "rss_growth_mb": rss1 - rss0,
            "python_objects_growth": objects1 - objects0,
            "log_mb": log.data().size * 8 / 1e6}


def _interleaved_rtf(scenario, duration: float, chunk: float = 0.25) -> tuple[float, float]:
    """Real-time factors of the closed loop and of the physics alone, advanced in turns by
    ``chunk`` simulated seconds, so that a change of the machine's speed during the
    measurement (shared machines drift by 2x over minutes) hits both alike."""
    from pydrake.systems.analysis import Simulator

    from drake_vic.experiment.diagram import build_wiping_diagram

    loop = Simulator(build_wiping_diagram(scenario=scenario))
    loop.set_target_realtime_rate(0.0)
    loop.Initialize()
    physics = physics_alone_simulator(scenario)
    walls = [0.0, 0.0]
    t = 0.0
    clock = time.perf_counter
    while t < duration - 1e-9:
        t = min(t + chunk, duration)
        for i, sim in enumerate((loop, physics)):
            t0 = clock()
            sim.AdvanceTo(t)
            walls[i] += clock() - t0
    return duration / walls[0], duration / walls[1]


def run_benchmark(quick: bool = False, progress=print) -> dict:
    """All the figures of the module docstring, as a JSON-ready dict."""
    duration = 3.0 if quick else 30.0
    sweep = [1.0, 2.0, 4.0] if quick else [10.0, 20.0, 40.0]
    kernels = [25, 50, 100]
    kernel_duration = 1.0 if quick else 10.0

    scenario = bench_scenario(duration)
    # the real-time factors without the timers (they wrap every InputPort.Eval, ~1 us
    # each), closed loop and physics alone in turns; then the closed loop again with the
    # timers for the per-system figures
    progress(f"closed loop and physics alone in turns, {duration:g} s each ...")
    rtf_loop, rtf_physics = _interleaved_rtf(scenario, duration)
    progress(f"closed loop with the update timers, {duration:g} s ...")
    with UpdateTimers() as timers:
        timed_result, timed_wall = _closed_loop(scenario, duration)
    steps = round(duration / scenario.station.time_step)
    stats = timers.stats_us()
    step_us = {"closed_loop": 1e6 * duration / rtf_loop / steps,
               "physics_alone": 1e6 * duration / rtf_physics / steps,
               "five_updates_mean": float(np.mean(1e6 * np.asarray(timers.stack_samples())))}
    # what is neither the plant nor the five updates: the station's Python measurement
    # systems, the operator, the systems' output callbacks, the logger, the framework
    step_us["rest"] = (step_us["closed_loop"] - step_us["physics_alone"]
                       - step_us["five_updates_mean"])
    figures = {
        "scenario": "bench (edge line: 2 s still, 3 s approach, 4 x 4 s taught, then alone)",
        "simulated_s": duration,
        "real_time_factor": {"closed_loop": rtf_loop, "physics_alone": rtf_physics,
                             "ratio": rtf_loop / rtf_physics},
        "step_us": step_us,
        "update_us": stats,
        "update_split_us": timers.own_stats_us(),
        "run_complete": timed_result.complete,
        "real_time_factor_with_timers": duration / timed_wall,
    }
    rows = []
    for d in sweep:
        progress(f"duration sweep, {d:g} s ...")
        rows.append(_memory_run(bench_scenario(max(d, duration)), d))
    figures["duration_sweep"] = rows
    rows = []
    for n in kernels:
        progress(f"kernel sweep, N = {n} ...")
        with UpdateTimers() as t:
            _, w = _closed_loop(bench_scenario(duration, num_kernels=n), kernel_duration)
        rows.append({"num_kernels": n, "simulated_s": kernel_duration, "wall_s": w,
                     "dmp_update_median_us": t.stats_us()["PeriodicDMP"]["median"]})
    figures["kernel_sweep"] = rows
    figures["peak_rss_mb"] = _peak_rss_mb()
    figures["machine"] = _machine()
    return figures


def _machine() -> dict:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {}
    for pkg in ("drake", "numpy", "osqp", "drake-vic"):
        try:
            from importlib.metadata import version

            versions[pkg] = version(pkg)
        except Exception:
            versions[pkg] = None
    import os

    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "versions": versions}


def format_table(f: dict) -> str:
    u = f["update_us"]
    r = f["real_time_factor"]
    lines = [
        f"closed loop on {f['simulated_s']:g} s of '{f['scenario']}'",
        f"{'real-time factor':<28s} closed loop {r['closed_loop']:.2f}   physics alone "
        f"{r['physics_alone']:.2f}   ratio {r['ratio']:.2f}   (with the timers "
        f"{f.get('real_time_factor_with_timers', float('nan')):.2f})",
        f"{'per-cycle update [us]':<28s} {'median':>8s} {'p99':>8s}",
    ]
    split = f.get("update_split_us")
    if split:
        lines[-1] += f" {'inputs':>8s} {'own':>8s}   (medians: input evaluation, the rest)"
    for key in list(SYSTEMS) + ["stack", "OSQP"]:
        label = {"stack": "all five systems", "OSQP": "OSQP update+solve"}.get(key, key)
        line = f"  {label:<26s} {u[key]['median']:8.1f} {u[key]['p99']:8.1f}"
        if split and key in split:
            inputs = split[key].get("inputs")
            line += f" {inputs['median']:8.1f}" if inputs else f" {'':8s}"
            line += f" {split[key]['own']['median']:8.1f}"
        lines.append(line)
    st = f.get("step_us")
    if st:
        lines.append(f"{'per 2 ms step [us] (means)':<28s} closed loop {st['closed_loop']:.0f} = "
                     f"physics alone {st['physics_alone']:.0f} + five updates "
                     f"{st['five_updates_mean']:.0f} + the rest {st['rest']:.0f}")
        lines.append(f"{'':<28s} (the rest: station measurements, operator, output "
                     "callbacks, logger, framework)")
    lines.append(f"{'duration sweep':<28s} {'sim s':>8s} {'wall s':>8s} {'RSS +MB':>8s} "
                 f"{'log MB':>8s} {'+objects':>9s}")
    for row in f["duration_sweep"]:
        lines.append(f"  {'':<26s} {row['simulated_s']:8.1f} {row['wall_s']:8.2f} "
                     f"{row['rss_growth_mb']:8.1f} {row['log_mb']:8.1f} "
                     f"{row['python_objects_growth']:9d}")
    lines.append(f"{'DMP kernels':<28s} {'N':>8s} {'wall s':>8s} {'DMP us':>8s}")
    for row in f["kernel_sweep"]:
        lines.append(f"  {'':<26s} {row['num_kernels']:8d} {row['wall_s']:8.2f} "
                     f"{row['dmp_update_median_us']:8.1f}")
    lines.append(f"peak resident memory {f['peak_rss_mb']:.0f} MB; {f['machine']['cpu']}, "
                 f"{f['machine']['cores']} cores; drake {f['machine']['versions']['drake']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="drake-vic bench", description=__doc__.splitlines()[0])
    p.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    p.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    args = p.parse_args(argv)
    figures = run_benchmark(quick=args.quick, progress=lambda m: print(m, file=sys.stderr))
    print(format_table(figures))
    if args.json:
        args.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
