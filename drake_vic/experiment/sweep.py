"""Sweeps: many randomized runs of a scenario on Dask, one row of results per run.

:func:`run_sweep` draws every run of a :class:`~drake_vic.experiment.sweep_spec.Sweep`,
submits each valid one as a task (``run_scenario`` is a pure function of its scenario) to
a ``dask.distributed`` cluster, and writes one row per finished run to ``results.parquet``
in the output directory, rewritten atomically after every row (a crash loses only the runs
in flight). A run that raises, or whose worker dies, is a row with the error; a sampled
scenario that fails validation is a ``rejected`` row with the validation's message.

The cluster: by default a ``LocalCluster`` with one single-threaded worker process per
core; or any running cluster given by its scheduler address (``dask scheduler`` and ``dask
worker`` started by hand, or a batch system's). With ``keep_logs`` the worker writes each
run's ``log.npz`` under ``logs/`` of the output directory, so on a cluster of several
machines that directory must be on a file system they share.

Output directory:

* ``sweep.json``: the spec (its text, the run count, the parameter columns, a fingerprint
  that ``resume`` checks), the rerun recipe;
* ``results.parquet``: one row per run (columns: :data:`ROW_COLUMNS`, then each swept
  parameter by its path, then every figure of ``summary.json`` flattened: overall
  ``tank_min_J``, ``constraint_violations.tank_below_T_min``, ... and per phase
  ``standstill.*``, ``teach[i].*``, ``auto[i].*`` with ``i`` the demonstration index);
* ``report.md``, ``report.png`` (:mod:`drake_vic.experiment.sweep_report`);
* ``scenarios/run-NNNNNN.yaml``: the scenario of a run, for ``drake-vic run`` (written for
  the worst runs by the report, and for any run by ``drake-vic sweep SPEC --scenario ID``).
"""

from __future__ import annotations

import functools
import json
import os
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from drake_vic.config_util import ConfigError
from drake_vic.experiment.sweep_files import (  # noqa: F401 (re-exported)
    fingerprint,
    read_rows,
    rerun_command,
    scenario_path,
    write_scenario,
)
from drake_vic.experiment.sweep_spec import Sample, Sweep

__all__ = ["ROW_COLUMNS", "SweepResult", "code_version", "flatten_summary", "read_results", "read_rows",
           "rerun_command", "run_sweep", "run_task", "warm_worker", "write_scenario"]

RESULTS = "results.parquet"
# bookkeeping columns, first in every row
ROW_COLUMNS = ("run_id", "sample", "seed", "status", "error", "complete", "reason",
               "wall_time_s", "task_time_s", "worker", "code_version")
# status: ok (complete), incomplete (the simulation stopped early: `reason`), rejected (the
# sampled scenario failed validation: `error`), error (the run raised or its worker died)
STATUSES = ("ok", "incomplete", "rejected", "error")
_INTERRUPTED = "interrupted (SIGINT)"  # a run cut by Ctrl-C is in flight, not a result


# ------------------------------------------------------------------------------------
# one run, on a worker
# ------------------------------------------------------------------------------------


def flatten_summary(summary: dict) -> dict:
    """``summary.json`` as flat columns: nested mappings joined with ``.``; each phase under
    ``standstill``, ``teach[i]`` or ``auto[i]`` (``i``: its demonstration's index, so the
    columns do not depend on the demonstrations' names)."""
    out: dict = {}
    count = {"teach": 0, "autonomous": 0}
    for key, value in summary.items():
        if key in ("phases", "complete", "reason", "wall_time_s", "scenario"):
            continue
        if isinstance(value, dict):
            for k, v in value.items():
                if isinstance(v, list):  # the task library's names (stored: their entries)
                    v = "; ".join(e["name"] if isinstance(e, dict) else str(e) for e in v)
                out[f"{key}.{k}"] = v
        elif isinstance(value, list) and all(isinstance(v, str) for v in value):
            out[key] = "; ".join(value)  # notes (the clearance's): one text column
        else:
            out[key] = value
    for phase in summary.get("phases", []):
        kind = phase["kind"]
        if kind == "standstill":
            prefix = "standstill"
        else:
            prefix = f"{'auto' if kind == 'autonomous' else 'teach'}[{count[kind]}]"
            count[kind] += 1
        for k, v in phase.items():
            if k != "kind":
                out[f"{prefix}.{k}"] = v
    return out


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


@functools.cache
def code_version(package_dir: str | None = None) -> str:
    """Which code ran: the git commit of the checkout holding the ``drake_vic`` package
    (a 12-digit hash, with ``-dirty`` when the package's own files differ from it: changed,
    added or untracked; the rest of the checkout, e.g. a results table being written, does
    not count), or the installed package's version outside a git checkout.

    A row carries its worker's value, so a table resumed after the code changed (or filled
    by workers of different installs) says which rows ran on what."""
    import subprocess

    import drake_vic

    root = str(package_dir or Path(drake_vic.__file__).parent)

    def git(*args):
        try:
            out = subprocess.run(["git", "-C", root, *args], capture_output=True, text=True,
                                 timeout=10)
        except (OSError, subprocess.SubprocessError):
            return None
        return out.stdout.strip() if out.returncode == 0 else None

    head = git("rev-parse", "--short=12", "HEAD")
    if not head:
        return f"drake_vic {drake_vic.__version__}"
    changed = git("status", "--porcelain", "--untracked-files=normal", "--", ".")
    return head + ("-dirty" if changed else "")


def run_task(scenario, duration: float | None, log_dir: str | None,
             runner: Callable | None = None) -> dict:
    """Run one scenario (on a worker) and return its row's result columns. Never raises
    for a failure of the run itself: the row says what went wrong."""
    t0 = time.perf_counter()
    row = {"worker": _worker_name(), "code_version": code_version()}
    try:
        if runner is None:
            from drake_vic.experiment.run import run_scenario as runner
        tasks = _library_of(scenario)
        result = (runner(scenario, duration=duration) if tasks is None
                  else runner(scenario, duration=duration, tasks=tasks))
        if log_dir is not None:
            from drake_vic.experiment.run import write_run

            write_run(result, log_dir, figure=False)
        row.update(status="ok" if result.complete else "incomplete", error="",
                   complete=bool(result.complete), reason=result.reason,
                   wall_time_s=float(result.wall_time))
        row.update(flatten_summary(result.summary))
    except Exception as e:  # the row carries the error; the sweep goes on
        tb = traceback.extract_tb(e.__traceback__)
        where = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        row.update(status="error", error=f"{type(e).__name__}: {e}{where}", complete=False,
                   reason="")
    row["task_time_s"] = time.perf_counter() - t0
    return row


def _library_of(scenario):
    """The task library a sweep's run reads (its scenario's ``tasks``; "run": an empty one in
    memory), or None. A sweep never writes a library back: no races between workers."""
    if not scenario.tasks:
        return None
    from drake_vic.control.task_library import TaskLibrary
    from drake_vic.experiment.scenario import TASKS_IN_RUN

    return TaskLibrary() if scenario.tasks == TASKS_IN_RUN else TaskLibrary.load(scenario.tasks)


def warm_worker() -> None:
    """Import the simulation on a worker before its first task (pydrake takes seconds)."""
    import drake_vic.experiment.run  # noqa: F401


# ------------------------------------------------------------------------------------
# the table
# ------------------------------------------------------------------------------------


def read_results(out_dir: str | Path):
    """``results.parquet`` of a sweep directory as a pandas DataFrame (one row per run)."""
    import pandas as pd

    return pd.read_parquet(Path(out_dir) / RESULTS)


def _frame(rows: list[dict]):
    import pandas as pd

    df = pd.DataFrame(rows)
    if not df.empty:
        df = df.sort_values("run_id", kind="stable").reset_index(drop=True)
    return df


def _write_table(rows: list[dict], path: Path) -> None:
    """Write the rows atomically: a reader (or a crash) sees the old table or the new."""
    import pyarrow as pa

    df = _frame(rows)
    for column in df.columns:  # a column mixing types (None and str, str and float) ...
        if df[column].dtype == object:
            try:
                pa.array(df[column].tolist())
            except (pa.ArrowInvalid, pa.ArrowTypeError):  # ... is kept as its JSON text
                df[column] = [json.dumps(v, default=str) for v in df[column]]
    tmp = path.with_name(path.name + ".tmp")
    df.to_parquet(tmp, index=False)
    os.replace(tmp, path)


# ------------------------------------------------------------------------------------
# the sweep
# ------------------------------------------------------------------------------------


@dataclass
class SweepResult:
    """What a sweep did: its rows (all of the table), and this call's figures."""

    out_dir: Path
    rows: list[dict]
    ran: int = 0  # runs executed by this call (not resumed, not rejected)
    interrupted: bool = False
    wall_s: float = 0.0  # from the first submission to the last row written
    cluster_s: float = 0.0  # starting the cluster and warming its workers
    n_workers: int = 0
    write_s: float = 0.0  # time spent writing the table
    counts: dict = field(default_factory=dict)
    rerun_commands: list[str] = field(default_factory=list)  # of the worst runs (report)

    @property
    def frame(self):
        return _frame(self.rows)


class _Progress:
    """One line on a stream: done / failed / rejected / running, elapsed and time left."""

    def __init__(self, stream, total: int, already: int):
        self.stream, self.total, self.already = stream, total, already
        self.t0 = time.perf_counter()
        self.done = self.failed = self.rejected = 0
        self.last = 0.0
        self.shown = None
        # a terminal gets one line redrawn twice a second; a log file a line per row (and
        # one a minute while nothing finishes)
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())

    def show(self, running: int, force: bool = False) -> None:
        if self.stream is None:
            return
        now = time.perf_counter()
        state = (self.done, self.failed, self.rejected)
        if not force and now - self.last < (0.5 if self.tty else 60.0) and (
                self.tty or state == self.shown):
            return
        self.last, self.shown = now, state
        finished = self.done + self.failed
        todo = self.total - self.already - finished - self.rejected
        elapsed = now - self.t0
        left = "?" if finished == 0 else _hms(elapsed / finished * todo)
        count = self.already + finished + self.rejected
        width = 24
        bar = "#" * int(width * count / max(self.total, 1))
        line = (f"[{bar:<{width}s}] {count}/{self.total}  done {self.done}  failed "
                f"{self.failed}  rejected {self.rejected}  running {running}  elapsed "
                f"{_hms(elapsed)}  left {left}  ")
        self.stream.write("\r" + line if self.tty else line + "\n")
        self.stream.flush()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def _start_cluster(scheduler: str | None, workers: int | None, stream):
    import logging

    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        client = Client(scheduler, timeout="30s")
        client.wait_for_workers(1, timeout=120)
        return client, None
    n = workers or os.cpu_count() or 1
    # a task whose worker dies is retried once on another (a second death: an error row):
    # a poisonous run does not take every worker down. Saturation 1.0: a worker holds only
    # the run it executes, the next goes to whichever worker is free first (runs last from
    # seconds to minutes; queued on a busy worker they would wait behind it)
    main = threading.current_thread() is threading.main_thread()
    # the worker processes inherit an ignored SIGINT: Ctrl-C is the driver's to handle (it
    # cancels the runs and closes the cluster), not a KeyboardInterrupt in every worker
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN) if main else None
    try:
        with dask.config.set({"distributed.scheduler.allowed-failures": 1,
                              "distributed.scheduler.worker-saturation": 1.0}):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
    finally:
        if main:
            signal.signal(signal.SIGINT, previous)
    if stream is not None:
        stream.write(f"LocalCluster: {n} single-threaded worker process(es)\n")
    return Client(cluster), cluster


def _row_for_failure(run_id: int, future_error: BaseException) -> dict:
    return {"status": "error", "error": f"{type(future_error).__name__}: {future_error}",
            "complete": False, "reason": "", "worker": "", "code_version": ""}


def _rows_to_resume(sweep: Sweep, out: Path, fp: str, resume: bool) -> list[dict]:
    """The rows already in ``out``'s table, if ``resume`` and the same spec made them."""
    table = out / RESULTS
    if not table.exists():
        return []
    if not resume:
        raise ConfigError(f"{out} already holds a sweep ({RESULTS}): give --resume to "
                          "go on with it, or another --out")
    meta_path = out / "sweep.json"
    old = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    if old.get("fingerprint") != fp:
        raise ConfigError(f"{out}: its table was made by another spec (or another base, "
                          f"duration or seed) than {sweep.source}: cannot resume it")
    return read_rows(table)


def _write_meta(sweep: Sweep, meta_path: Path, fp: str, spec_arg: str | None) -> None:
    """``sweep.json``: the spec (its text and fingerprint), its run counts and parameters."""
    meta = {
        "name": sweep.spec.name, "spec": sweep.source, "spec_arg": spec_arg or sweep.source,
        "spec_text": Path(sweep.source).read_text(), "fingerprint": fp,
        "samples": sweep.spec.samples, "n_cells": sweep.n_cells, "n_runs": sweep.n_runs,
        "duration": sweep.spec.duration, "seed": sweep.spec.seed,
        "parameters": [p.path for p in sweep.parameters],
        "parameter_columns": list(sweep.sample(0).columns(sweep)) if sweep.n_runs else [],
        "rerun": "drake-vic sweep SPEC --scenario ID --out DIR, then the drake-vic run "
                 "command it prints",
    }
    meta_path.write_text(json.dumps(meta, indent=2) + "\n")


def _samples_to_run(sweep: Sweep, todo: list[int], add: Callable, base_row: Callable,
                    bar: _Progress) -> dict[int, Sample]:
    """The samples of the runs ``todo`` to run; a rejected one's row is written instead."""
    samples = {}
    for i in todo:
        s = sweep.sample(i)
        if s.rejected:
            add({**base_row(s), "status": "rejected", "error": s.rejected, "complete": False,
                 "reason": "", "worker": "", "code_version": ""})
            bar.rejected += 1
        else:
            samples[i] = s
    return samples


def run_sweep(
    sweep: Sweep,
    out_dir: str | Path,
    *,
    client=None,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    keep_logs: bool = False,
    progress=sys.stderr,
    runner: Callable | None = None,
    spec_arg: str | None = None,
    report: bool = True,
) -> SweepResult:
    """Run every run of ``sweep`` not yet in ``out_dir/results.parquet`` and write its row.

    The cluster: ``client`` (a ``distributed.Client`` to use as it is), else ``scheduler``
    (the address of a running cluster), else a ``LocalCluster`` of ``workers`` (default:
    one per core) single-threaded worker processes, closed at the end. ``runner`` replaces
    ``run_scenario`` (same signature; it must be importable on the workers). Ctrl-C stops
    the sweep, keeps every finished row and returns with ``interrupted=True``.
    """
    import pandas  # noqa: F401  (imported here, not at the first row written)
    import pyarrow  # noqa: F401

    out = Path(out_dir)
    table = out / RESULTS
    fp = fingerprint(sweep)
    rows = _rows_to_resume(sweep, out, fp, resume)
    out.mkdir(parents=True, exist_ok=True)
    _write_meta(sweep, out / "sweep.json", fp, spec_arg)

    done = {int(r["run_id"]) for r in rows}
    todo = [i for i in sweep.run_ids() if i not in done]
    bar = _Progress(progress, sweep.n_runs, len(done))
    result = SweepResult(out, rows)

    def add(row: dict) -> None:
        rows.append(row)
        t = time.perf_counter()
        _write_table(rows, table)
        result.write_s += time.perf_counter() - t

    def base_row(s: Sample) -> dict:
        return {"run_id": s.run_id, "sample": s.sample, "seed": s.seed, **s.columns(sweep)}

    samples = _samples_to_run(sweep, todo, add, base_row, bar)
    if samples:
        _execute(sweep, samples, out, result, bar, add, base_row, client=client,
                 scheduler=scheduler, workers=workers, keep_logs=keep_logs, runner=runner)
    bar.show(0, force=True)
    if progress is not None and bar.tty:
        progress.write("\n")
    result.counts = {s: sum(r.get("status") == s for r in rows) for s in STATUSES}
    if report and rows:
        from drake_vic.experiment.sweep_report import write_report

        _, _, result.rerun_commands = write_report(sweep, out, rows,
                                                   spec_arg=spec_arg or sweep.source)
    return result


def _execute(sweep, samples, out, result, bar, add, base_row, *, client, scheduler, workers,
             keep_logs, runner) -> None:
    from distributed import wait

    own = None
    t0 = time.perf_counter()
    futures = {}
    try:
        if client is None:
            client, own = _start_cluster(scheduler, workers, bar.stream)
        try:
            client.run(warm_worker)
        except Exception as e:  # e.g. workers started from another environment
            raise ConfigError(f"the cluster's workers cannot import the simulation "
                              f"({type(e).__name__}: {e}): start them from this environment "
                              "(the same Python and drake_vic)") from None
        result.n_workers = len(client.nthreads())
        result.cluster_s = time.perf_counter() - t0
        t1 = time.perf_counter()
        token = fingerprint(sweep)
        for i, s in samples.items():
            log_dir = str(out / "logs" / f"run-{i:06d}") if keep_logs else None
            fut = client.submit(run_task, s.scenario, sweep.spec.duration, log_dir, runner,
                                key=f"drake-vic-run-{token}-{i}", pure=False)
            futures[fut] = s
        pending = set(futures)
        threads, asked = sum(client.nthreads().values()), time.perf_counter()
        while pending:
            try:
                finished, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:
                finished = set()
            for fut in finished:
                s = futures[fut]
                try:
                    part = fut.result()
                except Exception as e:  # the worker died (KilledWorker) or the task failed
                    part = _row_for_failure(s.run_id, e)
                if part.get("reason", "").startswith(_INTERRUPTED):
                    continue  # cut by Ctrl-C: in flight, not a result (resume reruns it)
                add({**base_row(s), **part})
                result.ran += 1
                if part["status"] == "error":
                    bar.failed += 1
                else:
                    bar.done += 1
            if time.perf_counter() - asked > 5.0:  # workers may come and go
                threads, asked = sum(client.nthreads().values()), time.perf_counter()
            bar.show(min(len(pending), threads))
        result.wall_s = time.perf_counter() - t1
    except KeyboardInterrupt:
        result.interrupted = True
        result.wall_s = time.perf_counter() - t0
        for fut in futures:
            fut.cancel()
    finally:
        if own is not None:
            try:
                client.close()
                own.close()
            except Exception:  # already going down (Ctrl-C reached the workers too)
                pass

