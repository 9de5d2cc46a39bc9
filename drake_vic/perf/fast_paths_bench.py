"""Each controller core's fast path against its readable core, measured in the closed loop.

For each of the five systems, the bench scenario's closed loop (``drake-vic bench``'s
teach-then-run line) is run with that system's readable core and with its fast path (every
other system on its default), in turns, ``--repeats`` times, with the per-system update
timers of :class:`drake_vic.perf.bench.UpdateTimers`. Reported per system: the median time of
its update inside the loop with each core, the saving, and the closed loop's microseconds per
2 ms step with each. A fast path that saves under 10 us per cycle is not worth its code
(``docs/performance.md``)::

    python -m drake_vic.perf.fast_paths_bench [--duration 12] [--repeats 2] [--json FILE]
        [--systems AFO TankQP]

Figures are medians of medians over the repeats; compare them only within one run.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from drake_vic.control.fast_paths import DEFAULT_FAST_PATHS, fast_paths

__all__ = ["measure", "main"]


def _one_run(system: str, fast: bool, duration: float) -> tuple[float, float]:
    """(median us of ``system``'s update in the loop, closed-loop us per step)."""
    from pydrake.systems.analysis import Simulator

    from drake_vic.experiment.diagram import build_wiping_diagram
    from drake_vic.perf.bench import UpdateTimers, bench_scenario

    scenario = bench_scenario(max(duration, 30.0))
    # the update callbacks are bound when a system is built: time from before the build
    with UpdateTimers() as timers, fast_paths(**{system: fast}):
        diagram = build_wiping_diagram(scenario=scenario)
        simulator = Simulator(diagram)
        simulator.set_target_realtime_rate(0.0)
        simulator.Initialize()
        start = time.perf_counter()
        simulator.AdvanceTo(duration)
        wall = time.perf_counter() - start
        samples = np.asarray(timers.times[system])
    steps = duration / scenario.station.time_step
    warm = len(samples) // 10
    return 1e6 * float(np.median(samples[warm:])), 1e6 * wall / steps


def measure(duration: float = 12.0, repeats: int = 2, systems=None, progress=None) -> dict:
    """Per system: ``fast_us``/``readable_us`` (its update in the loop), ``saving_us``, and
    ``step_fast_us``/``step_readable_us`` (the loop's us per step); medians over repeats."""
    systems = list(systems or DEFAULT_FAST_PATHS)
    rows: dict[str, dict[str, list[float]]] = {
        s: {"fast": [], "readable": [], "step_fast": [], "step_readable": []} for s in systems}
    for r in range(repeats):
        for s in systems:
            for fast in ((True, False) if r % 2 == 0 else (False, True)):
                update, step = _one_run(s, fast, duration)
                key = "fast" if fast else "readable"
                rows[s][key].append(update)
                rows[s][f"step_{key}"].append(step)
                if progress:
                    progress(f"{s:18s} {key:8s} update {update:7.1f} us   step {step:7.1f} us")
    out = {}
    for s, v in rows.items():
        med = {k: float(np.median(x)) for k, x in v.items()}
        out[s] = {"fast_us": med["fast"], "readable_us": med["readable"],
                  "saving_us": med["readable"] - med["fast"],
                  "step_fast_us": med["step_fast"], "step_readable_us": med["step_readable"],
                  "default": "fast" if DEFAULT_FAST_PATHS[s] else "readable",
                  "runs": v}
    return out


def format_table(figures: dict) -> str:
    lines = ["system              update in the loop [us]         closed loop [us/step]   default",
             "                     readable     fast   saving     readable     fast"]
    for s, f in figures.items():
        lines.append(f"{s:18s} {f['readable_us']:9.1f} {f['fast_us']:8.1f} {f['saving_us']:8.1f}"
                     f"   {f['step_readable_us']:10.0f} {f['step_fast_us']:8.0f}   {f['default']}")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m drake_vic.perf.fast_paths_bench",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=12.0, help="simulated s per run")
    parser.add_argument("--repeats", type=int, default=2, help="runs per core and system")
    parser.add_argument("--systems", nargs="*", default=None, choices=list(DEFAULT_FAST_PATHS))
    parser.add_argument("--json", default=None, help="write the figures as JSON")
    args = parser.parse_args(argv)
    if args.duration <= 0 or args.repeats < 1:
        parser.error("--duration must be > 0 and --repeats >= 1")
    figures = measure(args.duration, args.repeats, args.systems,
                      progress=lambda m: print(m, file=sys.stderr))
    print(format_table(figures))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(figures, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
