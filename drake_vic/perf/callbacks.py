"""Where the closed loop's Python time goes: the exclusive time of every Python callback.

``drake-vic bench`` times the five controller systems' updates; this tool times *every*
Python callback the Simulator runs in the loop -- each LeafSystem's output calculations,
discrete updates, cache entries (the station's sensors and ground truth, the operator, the
press offset, the five systems' output ports) -- and reports each one's **exclusive** time
per 2 ms step: its own time minus that of the Python callbacks it triggered through
``Eval`` (an update evaluating an input runs the upstream output's callback, which is
counted there, not twice). C++ work inside a callback's ``Eval`` calls (e.g. the plant's
contact results) stays in that callback. The sum over callbacks is the loop's Python time;
the rest of the step is the physics and Drake's framework.

    python -m drake_vic.perf.callbacks [--start 8] [--stop 16] [--json FILE]

It runs the bench scenario (``drake-vic bench``'s teach-then-run line) to ``--start``
untimed, then times ``--start`` .. ``--stop``. Each timed callback costs ~1 us more through
its wrapper, so compare its figures with each other (and runs side by side), not with the
bench's real-time factors. The wrappers are installed on the ``Declare*`` methods of
``LeafSystem`` (and on ``ValueProducer``) only while the diagram is built.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
import time
from collections import defaultdict

__all__ = ["CallbackTimers", "main", "profile_closed_loop"]

# Declare* method -> (index of the callable among the positional arguments, keyword name)
_DECLARERS = {
    "DeclareVectorOutputPort": (2, "calc"),
    "DeclareAbstractOutputPort": (2, "calc"),
    "DeclarePeriodicDiscreteUpdateEvent": (2, "update"),
    "DeclarePeriodicUnrestrictedUpdateEvent": (2, "update"),
    "DeclarePeriodicPublishEvent": (2, "publish"),
    "DeclareInitializationDiscreteUpdateEvent": (0, "update"),
}


class CallbackTimers(contextlib.AbstractContextManager):
    """While active, every Python callback declared by a LeafSystem is wrapped by a timer.

    ``exclusive[key]`` (seconds) and ``calls[key]`` accumulate per callback, keyed
    ``"<system class>:<callback name>"``; :meth:`reset` clears them (e.g. after a warm-up).
    The wrappers stay on the systems built inside the ``with`` block after it exits.
    """

    def __init__(self):
        self.exclusive: dict[str, float] = defaultdict(float)
        self.calls: dict[str, int] = defaultdict(int)
        self._stack: list[float] = []  # time of the nested callbacks of each open call
        self._patches: list[tuple[object, str, object]] = []

    def reset(self) -> None:
        self.exclusive.clear()
        self.calls.clear()

    def _wrap(self, fn, key: str):
        clock = time.perf_counter
        stack = self._stack
        exclusive, calls = self.exclusive, self.calls

        def timed(*args):
            t0 = clock()
            stack.append(0.0)
            try:
                return fn(*args)
            finally:
                elapsed = clock() - t0
                nested = stack.pop()
                exclusive[key] += elapsed - nested
                calls[key] += 1
                if stack:
                    stack[-1] += elapsed  # the caller's nested time

        return timed

    def _key(self, system, fn) -> str:
        return f"{type(system).__name__}:{getattr(fn, '__name__', 'callback')}"

    def __enter__(self):
        import pydrake.systems.framework as framework

        LeafSystem = framework.LeafSystem
        timers = self
        for name, (index, keyword) in _DECLARERS.items():
            original = getattr(LeafSystem, name)

            def declare(system, *args, _original=original, _index=index, _keyword=keyword,
                        **kwargs):
                if _keyword in kwargs and callable(kwargs[_keyword]):
                    fn = kwargs[_keyword]
                    kwargs[_keyword] = timers._wrap(fn, timers._key(system, fn))
                elif len(args) > _index and callable(args[_index]):
                    args = list(args)
                    fn = args[_index]
                    args[_index] = timers._wrap(fn, timers._key(system, fn))
                return _original(system, *args, **kwargs)

            setattr(LeafSystem, name, declare)
            self._patches.append((LeafSystem, name, original))
        # cache entries take a ValueProducer(allocate, calc): wrap its calc where the
        # modules of this package look the class up
        producer = framework.ValueProducer

        def value_producer(*args, allocate=None, calc=None):
            if calc is not None:
                owner = getattr(calc, "__self__", None)  # a bound method's system
                key = (timers._key(owner, calc) if owner is not None
                       else getattr(calc, "__qualname__", "cache entry"))
                calc = timers._wrap(calc, key)
                return producer(*args, allocate=allocate, calc=calc)
            return producer(*args, allocate=allocate)

        for module in [m for n, m in sys.modules.items() if n.startswith("drake_vic")]:
            if getattr(module, "ValueProducer", None) is producer:
                setattr(module, "ValueProducer", value_producer)
                self._patches.append((module, "ValueProducer", producer))
        return self

    def __exit__(self, *exc):
        for owner, name, original in reversed(self._patches):
            setattr(owner, name, original)
        self._patches.clear()
        return False

    def per_step_us(self, steps: int) -> dict[str, dict[str, float]]:
        """``{key: {"us_per_step", "calls_per_step"}}``, largest first."""
        rows = {key: {"us_per_step": 1e6 * t / steps, "calls_per_step": self.calls[key] / steps}
                for key, t in self.exclusive.items()}
        return dict(sorted(rows.items(), key=lambda kv: -kv[1]["us_per_step"]))


def profile_closed_loop(start: float = 8.0, stop: float = 16.0, scenario=None) -> dict:
    """Exclusive per-step time of every Python callback of the closed loop between
    ``start`` and ``stop`` (simulated s) of ``scenario`` (default: the bench scenario), with
    the wall time per step of that stretch."""
    from pydrake.systems.analysis import Simulator

    import drake_vic.experiment.diagram  # noqa: F401  (import the package's modules before patching)
    import drake_vic.sim.operator  # noqa: F401
    from drake_vic.experiment.diagram import build_wiping_diagram
    from drake_vic.perf.bench import bench_scenario

    if not 0.0 <= start < stop:
        raise ValueError(f"start = {start!r}, stop = {stop!r}: expected 0 <= start < stop")
    scenario = scenario or bench_scenario(max(stop, 30.0))
    with CallbackTimers() as timers:
        diagram = build_wiping_diagram(scenario=scenario)
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(0.0)
    simulator.Initialize()
    simulator.AdvanceTo(start)
    timers.reset()
    t0 = time.perf_counter()
    simulator.AdvanceTo(stop)
    wall = time.perf_counter() - t0
    steps = int(round((stop - start) / scenario.station.time_step))
    rows = timers.per_step_us(steps)
    return {"start": start, "stop": stop, "steps": steps,
            "wall_us_per_step": 1e6 * wall / steps,
            "python_us_per_step": sum(r["us_per_step"] for r in rows.values()),
            "callbacks": rows}


def format_report(report: dict) -> str:
    lines = [f"{'us/step':>8s} {'calls':>6s}  callback  (exclusive, {report['start']:g}"
             f"-{report['stop']:g} s of the bench scenario)"]
    for key, r in report["callbacks"].items():
        lines.append(f"{r['us_per_step']:8.1f} {r['calls_per_step']:6.2f}  {key}")
    lines.append(f"Python callbacks {report['python_us_per_step']:.0f} us of "
                 f"{report['wall_us_per_step']:.0f} us per step (with the timers)")
    return "\n".join(lines)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--start", type=float, default=8.0, help="simulated s before timing")
    p.add_argument("--stop", type=float, default=16.0, help="simulated s at the end")
    p.add_argument("--json", default=None, help="write the figures as JSON")
    args = p.parse_args(argv)
    try:
        report = profile_closed_loop(args.start, args.stop)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    print(format_report(report))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
