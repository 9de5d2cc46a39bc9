"""The ``drake-vic`` command.

``drake-vic run [SCENARIO_OR_FILE] [--out DIR] [--replay] [--meshcat] [--duration S]
[--profile P] [--force]`` runs a scenario closed loop and writes ``log.npz``,
``summary.json``, ``figure.png`` (and ``replay.html`` with ``--replay`` or ``--meshcat``),
and prints each phase's acceptance figures judged against
:mod:`drake_vic.experiment.acceptance`. ``drake-vic scenarios`` lists the shipped scenarios.
``drake-vic sweep SPEC [--out DIR] [--workers N] [--scheduler ADDRESS]
[--resume] [--keep-logs] [--samples N] [--duration S] [--scenario ID]`` runs a sweep on Dask
(``drake_vic.experiment.sweep``). Bad input exits with status 2 and a one-line error, no traceback.
"""

from __future__ import annotations

import argparse
import datetime
import math
import sys
import tempfile
from pathlib import Path

from drake_vic import __version__

EXIT_BAD_INPUT = 2
EXIT_INCOMPLETE = 3


def _sweep_names() -> list[str]:
    """The shipped sweep specs (``experiment/sweeps/*.yaml``; read without importing the
    sweep modules, so ``--help`` stays quick)."""
    return sorted(p.stem for p in (Path(__file__).parent / "experiment" / "sweeps").glob("*.yaml"))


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
                     help="a live Meshcat view (its address printed) and replay.html")
    run.add_argument("--replay", action="store_true",
                     help="write replay.html, a standalone 3-D replay of the run for a browser "
                     "(no live view needed; the run takes longer)")
    run.add_argument("--duration", type=float, default=None,
                     help="simulate only the first S seconds")
    run.add_argument("--profile", choices=["default", "paper"], default=None,
                     help="controller parameters: tuned default, or exactly the paper's")
    run.add_argument("--force", action="store_true",
                     help="write into an output directory that already holds a run")
    run.add_argument("--tasks", type=Path, default=None, metavar="DIR",
                     help="a task library: read before the run (recognized, recalled), the "
                     "tasks the robot took over written back at the end (default: the "
                     "scenario's tasks; none)")
    run.add_argument("--no-figure", action="store_true", help="skip figure.png")
    run.add_argument("--quiet", action="store_true", help="no progress bar")

    sub.add_parser("scenarios", help="list the shipped scenarios")

    sweep = sub.add_parser(
        "sweep", help="many randomized runs of a scenario on Dask, one results row per run",
        description="Draw every run of a sweep spec, run them on a Dask cluster (by default a "
        "LocalCluster with one single-threaded worker process per core) and write "
        "results.parquet (one row per run), report.md and report.png into --out.")
    sweep.add_argument("spec", nargs="?", default=None,
                       help=f"a shipped sweep spec ({', '.join(_sweep_names())}; none: list "
                       "them) or a spec YAML file")
    sweep.add_argument("--out", type=Path, default=None,
                       help="output directory (default: runs/sweep-<spec>-<timestamp>/)")
    sweep.add_argument("--workers", type=int, default=None,
                       help="worker processes of the embedded LocalCluster (default: one per "
                       "core)")
    sweep.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="run on an existing Dask cluster, e.g. tcp://127.0.0.1:8786 "
                       "(`dask scheduler` and `dask worker ADDRESS --nthreads 1`)")
    sweep.add_argument("--resume", action="store_true",
                       help="go on with the sweep in --out: skip the runs in its table")
    sweep.add_argument("--keep-logs", action="store_true",
                       help="also write each run's log.npz (and summary.json, scenario.yaml) "
                       "under OUT/logs/run-NNNNNN/")
    sweep.add_argument("--samples", type=int, default=None,
                       help="override the spec's number of random samples (the first N draws "
                       "are the same whatever N is)")
    sweep.add_argument("--duration", type=float, default=None,
                       help="cut every run to its first S seconds (overrides the spec's)")
    sweep.add_argument("--scenario", type=int, default=None, metavar="ID",
                       help="run nothing: write run ID's scenario (rebuilt from the spec) to "
                       "OUT/scenarios/run-ID.yaml and print the drake-vic run command that "
                       "reruns it alone")
    sweep.add_argument("--quiet", action="store_true", help="no progress bar")

    bench = sub.add_parser("bench", help="measure real-time factor, per-system update times, "
                           "OSQP time and memory")
    bench.add_argument("--json", type=Path, default=None, help="write the figures as JSON")
    bench.add_argument("--quick", action="store_true", help="short runs (a smoke test)")
    return parser


SWEEP_PACKAGES = ("dask", "distributed", "pandas", "pyarrow")


def _missing_sweep_packages() -> list[str]:
    """The packages of the ``sweep`` extra that do not import."""
    import importlib

    missing = []
    for name in SWEEP_PACKAGES:
        try:
            importlib.import_module(name)
        except ImportError:
            missing.append(name)
    return missing


def _writable_out(out: Path, *, refuse_nonempty: bool) -> str | None:
    """Why the directory ``out`` cannot take the results (one line), or None; it is created
    (before a long run, so that writing at its end cannot fail for want of a directory)."""
    if out.exists() and not out.is_dir():
        return f"--out {out}: is a file; expected a directory (a new one, or an empty one)"
    if refuse_nonempty and out.is_dir() and any(out.iterdir()):
        return f"--out {out}: output directory is not empty (give --force to overwrite)"
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        return f"--out {out}: cannot write there ({e.strerror or type(e).__name__})"
    return None


def _clock(seconds: float) -> str:
    """``m:ss`` (or ``h:mm:ss``) of a wall-clock duration."""
    seconds = max(0, int(round(seconds)))
    h, rest = divmod(seconds, 3600)
    return f"{h}:{rest // 60:02d}:{rest % 60:02d}" if h else f"{rest // 60}:{rest % 60:02d}"


def _progress_printer(stream):
    def show(p):
        width = 30
        frac = min(p.sim_time / p.duration, 1.0) if p.duration > 0 else 1.0
        bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
        rtf = p.real_time_factor
        left = (f"{_clock((p.duration - p.sim_time) / rtf)} left"
                if rtf and math.isfinite(rtf) and rtf > 0 else "")
        stream.write(f"\r[{bar}] {p.sim_time:7.1f}/{p.duration:.1f} s  RTF {rtf:4.2f} "
                     f"{left:>10s}  {p.phase:<22s} gamma {p.autonomy:4.2f}  {p.status:<62s}")
        stream.flush()
    return show


OUT_OF_CONTACT_SAID = 0.5  # s alone without contact before the printed summary says so


def summary_lines(s: dict) -> list[str]:
    """The printed summary of a run: per phase each acceptance figure with its bound and a
    pass/FAIL mark (drake_vic.experiment.acceptance), then the violations in words."""
    from drake_vic.experiment.acceptance import ACCEPTANCE, judge, shown, violations_in_words

    lines = []
    first_teach = next((ph["name"] for ph in s["phases"] if ph["kind"] == "teach"), None)
    for ph in s["phases"]:
        if ph["kind"] == "standstill":
            continue
        kind = "auto" if ph["kind"] == "autonomous" else "teach"
        # the first grasp meets a robot not yet autonomous: no grasp figure to judge there
        kinds = (kind,) if kind == "auto" or ph["name"] == first_teach else (kind, "grasp")
        head = f"  {ph['name']}"
        if kind == "auto":
            head += (f": period estimated {_num(ph.get('period_estimated_s'), '.2f')} s, "
                     f"demonstrated {_num(ph.get('period_demonstrated_s'), '.2f')} s; "
                     f"release to autonomy {_num(ph.get('time_release_to_autonomy_s'), '.1f')}"
                     " s")
        lines.append(head)
        for c in (c for c in ACCEPTANCE if c.phase in kinds):
            value = ph.get(c.column)
            mark = {True: "pass", False: "FAIL", None: "not measured"}[judge(c, value)]
            lines.append(f"    {c.short:<22s} {shown(c, value):>10s}   {c.test:<9s} {mark}")
        if kind == "teach" and ph.get("recalled_task"):
            lines.append(f"    recalled {ph['recalled_task']} (score "
                         f"{ph['recall_score']:.2f}) "
                         f"{_num(ph.get('periods_stroke_to_recall'), '.2f')} periods after "
                         "the first stroke")
        if kind == "auto":
            out = ph.get("longest_out_of_contact_s") or 0.0
            if out > OUT_OF_CONTACT_SAID:  # the robot wiped air: say so
                lines.append(f"    OUT OF CONTACT while alone for {out:.1f} s at most")
            lines.append(f"    {_learned_in_words(ph)}")
    lines.extend(f"  near: {note}" for note in s.get("clearance", []))
    for task in s.get("tasks", {}).get("stored", []):
        again = task["updates_in_run"] - 1 if task["new"] else task["updates_in_run"]
        lines.append((f"  new task stored as {task['name']}" if task["new"] else
                      f"  task {task['name']} updated")
                     + (f" (updated when taken over again: {again}x)" if again > 0 and
                        task["new"] else ""))
    text, clean = violations_in_words(s)
    lines.append(f"  violations: {text}   {'pass' if clean else 'FAIL'}")
    return lines


def _num(value, fmt: str) -> str:
    """A figure of the summary, or a dash where it has none."""
    return "-" if value is None else format(value, fmt)


def _learned_in_words(ph: dict) -> str:
    """The summary's ``learned`` of a phase as a sentence."""
    if ph.get("learned") is None:
        return f"learned: not known ({ph.get('learned_note', 'no release logged')})"
    if ph["learned"]:
        when = "by the release" if ph.get("autonomous_at_release") else "after the release"
        return f"learned: autonomous {when}"
    text = "NOT LEARNED: " + "; ".join(ph.get("not_learned_reasons", []))
    after = ph.get("after_release")
    if after:
        text += (f". After the release: gamma at most {after['gamma_max']:.2f}, median "
                 f"stiffness {after['stiffness_median_N_per_m']:.0f} N/m, the TCP at most "
                 f"{after['tcp_max_distance_from_release_mm']:.1f} mm from where the release"
                 f" began ({after['tcp_distance_from_release_at_end_mm']:.1f} mm at the end)")
        if "tcp_moved_in_2s_after_let_go_mm" in after:
            text += (f", {after['tcp_moved_in_2s_after_let_go_mm']:.1f} mm in the 2 s after"
                     " the hand let go")
    return text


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
    problem = _writable_out(out, refuse_nonempty=not args.force)
    if problem:
        print(f"drake-vic run: error: {problem}", file=sys.stderr)
        return EXIT_BAD_INPUT
    meshcat = None
    if args.meshcat or args.replay:  # (a Meshcat records without a browser connected)
        from pydrake.geometry import Meshcat

        meshcat = Meshcat()
        if args.meshcat:
            print(f"Meshcat: {meshcat.web_url()}")
    library, tasks_dir = None, args.tasks or scenario.tasks or None
    if tasks_dir is not None:
        from drake_vic.control.task_library import TaskLibrary
        from drake_vic.experiment.scenario import TASKS_IN_RUN

        tasks_dir = out / "tasks" if str(tasks_dir) == TASKS_IN_RUN else Path(tasks_dir)
        try:
            library = TaskLibrary.load(tasks_dir)
        except ConfigError as e:
            print(f"drake-vic run: error: --tasks: {e}", file=sys.stderr)
            return EXIT_BAD_INPUT
    print(f"scenario {scenario.name} ({scenario.profile} profile) -> {out}")
    if library is not None:
        print(f"  task library {tasks_dir}: {len(library)} tasks"
              + (f" ({', '.join(library.names())})" if len(library) else ""))
    for d in scenario.demonstrations:  # how a recording in another frame was placed
        if d.shape == "recorded" and d.frame == "fit":
            print(f"  {d.name}: {d.recording} placed on the {d.surface} by "
                  f"{d.load_recording().fit.describe()}")
    progress = None if args.quiet else _progress_printer(sys.stderr)
    try:
        result = run_scenario(scenario, duration=args.duration, meshcat=meshcat,
                              progress=progress, tasks=library)
    except ConfigError as e:  # (a task library the controller cannot use)
        print(f"drake-vic run: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:  # before the simulation started (while building): nothing to keep
        print("\ndrake-vic run: interrupted before the simulation started; nothing written",
              file=sys.stderr)
        return EXIT_INCOMPLETE
    if progress is not None:
        sys.stderr.write("\n")
    files = ["log.npz", "summary.json", "scenario.yaml"] + ([] if args.no_figure else
                                                             ["figure.png"])
    files += ["replay.html"] if result.replay_html else []
    print(f"writing {', '.join(files)} into {out} ...", flush=True)
    write_run(result, out, figure=not args.no_figure)
    if result.library is not None:
        try:
            result.library.save(tasks_dir)
        except OSError as e:
            print(f"drake-vic run: error: the task library {tasks_dir} not written: {e}",
                  file=sys.stderr)
            return EXIT_INCOMPLETE
        print(f"wrote the task library {tasks_dir}: {len(result.library)} tasks"
              + ("" if result.complete else " (from a run cut short)"))
    s = result.summary
    print(f"wrote {out}: real-time factor {_num(s.get('real_time_factor'), '.2f')}, "
          f"tank minimum {s['tank_min_J']:.3f} J")
    for line in summary_lines(s):
        print(line)
    if not result.complete:
        print(f"drake-vic run: run incomplete: {result.reason}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return 0


def _cmd_sweep(args) -> int:
    from drake_vic.config_util import ConfigError
    from drake_vic.experiment.sweep_spec import load_sweep, sweep_names

    def fail(msg: str) -> int:
        print(f"drake-vic sweep: error: {msg}", file=sys.stderr)
        return EXIT_BAD_INPUT

    if args.spec is None:
        for name in sweep_names():
            sweep = load_sweep(name)
            print(f"{name:<14s} {sweep.n_runs:5d} runs  {sweep.spec.description}")
        return 0
    if args.samples is not None and args.samples < 1:
        return fail(f"--samples = {args.samples}: expected >= 1")
    if args.duration is not None and not args.duration > 0:
        return fail(f"--duration = {args.duration}: expected > 0")
    if args.workers is not None and args.workers < 1:
        return fail(f"--workers = {args.workers}: expected >= 1")
    if args.workers is not None and args.scheduler:
        return fail("--workers sizes the embedded LocalCluster; with --scheduler the "
                    "cluster's own workers run the sweep")
    if args.resume and args.out is None:
        return fail("--resume needs the --out of the sweep to go on with")
    try:
        sweep = load_sweep(args.spec, samples=args.samples, duration=args.duration)
    except ConfigError as e:
        return fail(str(e))
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    out = args.out or Path("runs") / f"sweep-{sweep.spec.name}-{stamp}"
    problem = _writable_out(out, refuse_nonempty=False)
    if problem:
        return fail(problem)
    if args.scenario is not None:
        from drake_vic.experiment.sweep import rerun_command, write_scenario

        try:
            path = write_scenario(sweep, args.scenario, out)
        except ConfigError as e:
            return fail(str(e))
        print(f"wrote {path}")
        print(rerun_command(sweep, args.scenario, out))
        return 0
    missing = _missing_sweep_packages()
    if missing:
        return fail(f"{', '.join(missing)} not installed: the sweep needs the `sweep` extra "
                    "(dask[distributed], pandas, pyarrow): pip install -e \".[sweep]\"")
    from drake_vic.experiment.sweep import run_sweep
    print(f"sweep {sweep.spec.name}: {sweep.n_runs} runs ({sweep.spec.samples} samples x "
          f"{sweep.n_cells} grid cells) -> {out}")
    try:
        result = run_sweep(sweep, out, scheduler=args.scheduler, workers=args.workers,
                           resume=args.resume, keep_logs=args.keep_logs,
                           progress=None if args.quiet else sys.stderr, spec_arg=args.spec)
    except ConfigError as e:
        return fail(str(e))
    except OSError as e:  # e.g. no scheduler at the address
        return fail(f"{type(e).__name__}: {e}")
    c = result.counts
    print(f"{len(result.rows)} rows in {out / 'results.parquet'}: {c.get('ok', 0)} ok, "
          f"{c.get('incomplete', 0)} incomplete, {c.get('rejected', 0)} rejected, "
          f"{c.get('error', 0)} error ({result.ran} run now)")
    if (out / "report.md").exists():
        print(f"report: {out / 'report.md'}, {out / 'report.png'}")
    if result.rerun_commands:
        print("rerun the worst runs alone:")
        for command in result.rerun_commands[:3]:
            print(f"  {command}")
    if result.interrupted:
        print(f"drake-vic sweep: interrupted; the finished rows are kept, go on with "
              f"`drake-vic sweep {args.spec} --out {out} --resume`", file=sys.stderr)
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
    if args.command == "sweep":
        return _cmd_sweep(args)
    if args.command == "bench":
        from drake_vic.perf.bench import main as bench_main

        return bench_main((["--json", str(args.json)] if args.json else [])
                          + (["--quick"] if args.quick else []))
    parser.error(f"unknown command {args.command}")
    return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
