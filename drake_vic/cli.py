"""The ``drake-vic`` command.

``drake-vic run [SCENARIO_OR_FILE] [--out DIR] [--meshcat] [--duration S] [--profile P]
[--force]`` runs a scenario closed loop and writes ``log.npz``, ``summary.json``,
``figure.png`` (and ``replay.html`` with ``--meshcat``). ``drake-vic scenarios`` lists the
shipped scenarios. Bad input exits with status 2 and a one-line error, no traceback.
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path

from drake_vic import __version__

EXIT_BAD_INPUT = 2
EXIT_INCOMPLETE = 3


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="drake-vic",
        description="Passivity-based variable impedance control of periodic wiping tasks "
        "(Dalle Vedove et al.) on a simulated UR5e in Drake.",
    )
    parser.add_argument("--version", action="version", version=f"drake-vic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    run = sub.add_parser("run", help="run a wiping scenario closed loop and write its results")
    run.add_argument("scenario", nargs="?", default="paper-wiping",
                     help="a shipped scenario name (see `drake-vic scenarios`) or a YAML file "
                     "(default: paper-wiping)")
    run.add_argument("--out", type=Path, default=None,
                     help="output directory (default: runs/<scenario>-<timestamp>/)")
    run.add_argument("--meshcat", action="store_true",
                     help="live Meshcat view and a standalone replay.html")
    run.add_argument("--duration", type=float, default=None,
                     help="simulate only the first S seconds")
    run.add_argument("--profile", choices=["default", "paper"], default=None,
                     help="controller parameters: tuned default, or exactly the paper's")
    run.add_argument("--force", action="store_true",
                     help="write into an output directory that already holds a run")
    run.add_argument("--no-figure", action="store_true", help="skip figure.png")
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    sub.add_parser("scenarios", help="list the shipped scenarios")

    bench = sub.add_parser("bench", help="measure real-time factor, per-system update times, "
                           "OSQP time and memory")
    bench.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    bench.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    return parser


def _progress_printer(stream):
    def show(p):
        width = 30
        frac = min(p.sim_time / p.duration, 1.0) if p.duration > 0 else 1.0
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        stream.write(f"\r[{bar}] {p.sim_time:7.1f}/{p.duration:.1f} s  RTF {p.real_time_factor:4.2f}"
                     f"  {p.phase:<22s} gamma {p.autonomy:4.2f}")
        stream.flush()
    return show


def _cmd_scenarios() -> int:
    from drake_vic.experiment.scenario import load_scenario, scenario_names

    for name in scenario_names():
        s = load_scenario(name)
        print(f"{name:<20s} {s.description}")
    return 0


def _cmd_run(args) -> int:
    from drake_vic.config_util import ConfigError
    from drake_vic.experiment.run import run_scenario, write_run
    from drake_vic.experiment.scenario import load_scenario

    try:
        scenario = load_scenario(args.scenario, profile=args.profile)
    except (ConfigError, FileNotFoundError) as e:
        print(f"drake-vic run: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.duration is not None and not args.duration > 0:
        print(f"drake-vic run: error: --duration = {args.duration}: expected > 0", file=sys.stderr)
        return EXIT_BAD_INPUT
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = args.out or Path("runs") / f"{scenario.name}-{stamp}"
    if out.exists() and any(out.iterdir()) and not args.force:
        print(f"drake-vic run: error: output directory {out} is not empty "
              "(give --force to overwrite)", file=sys.stderr)
        return EXIT_BAD_INPUT
    meshcat = None
    if args.meshcat:
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
        print(f"Meshcat: {meshcat.web_url()}")
    print(f"scenario {scenario.name} ({scenario.profile} profile) -> {out}")
    progress = None if args.quiet else _progress_printer(sys.stderr)
    try:
        result = run_scenario(scenario, duration=args.duration, meshcat=meshcat,
                              progress=progress)
    except KeyboardInterrupt:  # before the simulation started (while building): nothing to keep
        print("\ndrake-vic run: interrupted before the simulation started; nothing written",
              file=sys.stderr)
        return EXIT_INCOMPLETE
    if progress is not None:
        sys.stderr.write("\n")
    write_run(result, out, figure=not args.no_figure)
    s = result.summary
    print(f"wrote {out}/log.npz, summary.json" + ("" if args.no_figure else ", figure.png")
          + (", replay.html" if result.replay_html else ""))
    print(f"real-time factor {s.get('real_time_factor') or 0:.2f}, tank min {s['tank_min_J']:.3f} J, "
          f"violations {json.dumps(s['constraint_violations'])}")
    for ph in s["phases"]:
        if ph["kind"] == "autonomous":
            print(f"  {ph['name']:<20s} T_est {ph.get('period_estimated_s', float('nan')):.2f} s "
                  f"(demo {ph.get('period_demonstrated_s', float('nan')):.2f}), "
                  f"to autonomy {ph.get('time_release_to_autonomy_s')}, "
                  f"track rms {ph.get('tracking_rms_plane_mm')} mm, "
                  f"force in band {ph.get('force_in_band_fraction')}")
    if not result.complete:
        print(f"drake-vic run: run incomplete: {result.reason}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    if args.command == "scenarios":
        return _cmd_scenarios()
    if args.command == "run":
        return _cmd_run(args)
    if args.command == "bench":
        from drake_vic.perf.bench import main as bench_main

        return bench_main((["--json", str(args.json)] if args.json else [])
                          + (["--quick"] if args.quick else []))
    parser.error(f"unknown command {args.command}")
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
