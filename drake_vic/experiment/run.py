"""Run a scenario: a pure function of a typed :class:`~drake_vic.experiment.scenario.Scenario`
returning its results (log arrays and metrics); writing them to disk is separate.

``run_scenario`` advances Drake's ``Simulator`` in chunks, so a progress callback can show
simulated time, real-time factor, phase and gamma, and so that an interruption (Ctrl-C or an
exception in a system) still returns everything computed up to that moment, marked
incomplete with the reason.
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator

from drake_vic.control.task_library import TaskLibrary, check_compatible, dmp_metadata
from drake_vic.experiment.diagram import LOG_MUX, LOGGED_SIGNALS, LOGGER, build_wiping_diagram
from drake_vic.experiment.metrics import AUTONOMOUS_GAMMA, compute_summary
from drake_vic.experiment.scenario import Scenario, Timeline, build_timeline, clearance_notes

__all__ = ["LearningStatus", "Progress", "RunResult", "read_logs", "run_scenario",
           "write_run"]


@dataclass
class Progress:
    """What the progress callback is told after each chunk."""

    sim_time: float
    duration: float
    real_time_factor: float
    phase: str
    autonomy: float
    status: str = ""  # in words: learning, autonomous, not learned (LearningStatus)


class LearningStatus:
    """What the progress line says about learning, from gamma at the ends of the chunks:
    "learning" / "learned: autonomous" while taught, "autonomous" after a release at or
    after which gamma reached 0.95, and "NOT LEARNED ..." when the person let go before
    (the summary's ``learned`` reads the same from the whole log)."""

    def __init__(self, timeline: Timeline):
        self.timeline = timeline  # the run's (set anew when a hand let go early)
        self._autonomous: dict[int, bool] = {}  # per demonstration, by the release or after

    def __call__(self, t: float, gamma: float) -> str:
        phase = self.timeline.phases[self.timeline.phase_index(t)]
        i = phase.demonstration
        if phase.kind == "teach":
            self._autonomous[i] = gamma >= AUTONOMOUS_GAMMA  # the latest before the release
            return "learned: autonomous" if gamma >= AUTONOMOUS_GAMMA else "learning"
        if phase.kind != "autonomous":
            return ""
        if gamma >= AUTONOMOUS_GAMMA:
            self._autonomous[i] = True
        if self._autonomous.get(i, False):
            return "autonomous" if gamma >= AUTONOMOUS_GAMMA else "autonomous, gamma reduced"
        return "NOT LEARNED: let go before autonomy; the robot stays compliant"


@dataclass
class RunResult:
    """Everything a run computed."""

    scenario: Scenario
    log: dict[str, np.ndarray]
    summary: dict
    complete: bool = True
    reason: str = ""
    wall_time: float = 0.0
    replay_html: str | None = field(default=None, repr=False)
    library: TaskLibrary | None = field(default=None, repr=False)  # updated; None: none given


def read_logs(diagram, context, timeline: Timeline) -> dict[str, np.ndarray]:
    """The loggers' data as ``{key: array [n, size]}``, one row per control step, with
    ``t``, ``phase`` (int), ``phase_names`` and ``operator_grasping`` (bool) added."""
    logger = diagram.GetSubsystemByName(LOGGER)
    mux = diagram.GetSubsystemByName(LOG_MUX)
    data = logger.FindLog(context)
    values = np.array(data.data()).T  # [n, sum of sizes], columns in LOGGED_SIGNALS order
    log: dict[str, np.ndarray] = {"t": np.array(data.sample_times())}
    start = 0
    for i, key in enumerate(LOGGED_SIGNALS):
        size = mux.get_input_port(i).size()
        block = values[:, start:start + size]
        log[key] = block[:, 0].copy() if size == 1 else block.copy()
        start += size
    log["operator_grasping_weight"] = log["operator_grasping"].astype(float)
    log["operator_grasping"] = log["operator_grasping"] > 0.5
    log["phase"] = np.array([timeline.phase_index(t) for t in log["t"]], dtype=np.int32)
    log["phase_names"] = np.array(timeline.phase_names)
    return log


def run_scenario(
    scenario: Scenario,
    *,
    duration: float | None = None,
    meshcat=None,
    progress: Callable[[Progress], None] | None = None,
    chunk: float = 0.5,
    tasks: TaskLibrary | None = None,
) -> RunResult:
    """Build the closed-loop diagram for ``scenario``, simulate it and return the results.

    ``duration`` (s) cuts the run short (default: the scenario's whole timeline).
    ``tasks``: a task library the controller recognizes and recalls; the result's
    ``library`` is it with the tasks the run stored or updated (None: no library, the
    loop as without one). Nothing is written to disk. A ``KeyboardInterrupt`` or an exception inside the simulation stops
    the run and returns the log up to that moment with ``complete=False`` and the reason.
    """
    scenario.validate()
    if tasks is not None:  # weights another DMP learned are another motion: refused
        check_compatible(tasks, scenario.controller.dmp)
    timeline = build_timeline(scenario)
    end = timeline.duration if duration is None else min(float(duration), timeline.duration)
    if not end > 0.0:
        raise ValueError(f"duration = {duration}: expected > 0")
    diagram = build_wiping_diagram(scenario=scenario, meshcat=meshcat, timeline=timeline,
                                   tasks=None if tasks is None else list(tasks))
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(0.0)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    if meshcat is not None:
        meshcat.StartRecording()
    complete, reason = True, ""
    wall0 = time.perf_counter()
    regulator = diagram.GetSubsystemByName("autonomy_regulator")
    operator = diagram.GetSubsystemByName("operator")
    scheduled = timeline

    def as_run() -> Timeline:  # the releases as they happened (a hand may let go early)
        return scheduled.with_releases(
            operator.release_times(operator.GetMyContextFromRoot(context)))

    status = LearningStatus(timeline)
    recall = diagram.GetSubsystemByName("task_recall") if tasks is not None else None
    said = RecallWords(tasks) if tasks is not None else None
    try:
        t = 0.0
        while t < end - 1e-9:
            t = min(t + chunk, end)
            simulator.AdvanceTo(t)
            if progress is not None:
                wall = time.perf_counter() - wall0
                gamma = float(regulator.GetOutputPort("autonomy").Eval(
                    regulator.GetMyContextFromRoot(context))[0])
                status.timeline = as_run()
                phase = status.timeline.phases[status.timeline.phase_index(t)].name
                words = status(t, gamma)
                if recall is not None:
                    words = said(recall, recall.GetMyContextFromRoot(context), words)
                progress(Progress(t, end, t / wall if wall > 0 else math.inf, phase, gamma,
                                  words))
    except KeyboardInterrupt:
        complete, reason = False, f"interrupted (SIGINT) at t = {context.get_time():.3f} s"
    except Exception as e:  # a system raised: keep what was computed
        complete, reason = False, f"{type(e).__name__} at t = {context.get_time():.3f} s: {e}"
    wall = time.perf_counter() - wall0
    replay = None
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        replay = meshcat.StaticHtml()
    timeline = as_run()
    log = read_logs(diagram, context, timeline)
    summary = compute_summary(log, scenario, timeline)
    sim_time = float(log["t"][-1]) if len(log["t"]) else 0.0
    summary["real_time_factor"] = sim_time / wall if wall > 0 else None
    summary["wall_time_s"] = wall
    summary["simulated_time_s"] = sim_time
    summary["complete"] = complete
    summary["reason"] = reason
    summary["clearance"] = clearance_notes(scenario)  # paths that pass near another object
    library = None
    if tasks is not None:
        library = _library_after(tasks, recall, recall.GetMyContextFromRoot(context),
                                 scenario, timeline, summary, log)
    return RunResult(scenario, log, summary, complete, reason, wall, replay, library)


class RecallWords:
    """What the progress line says of the task library: "recalled NAME (score S)" while a
    recall holds."""

    def __init__(self, tasks: TaskLibrary):
        self.names = tasks.names()

    def __call__(self, recall, context, words: str) -> str:
        slot = int(recall.GetOutputPort("recalled_task").Eval(context)[0])
        if slot < 0:
            return words
        name = self.names[slot] if slot < len(self.names) else f"the task stored at {slot}"
        score = float(recall.GetOutputPort("recall_score").Eval(context)[0])
        return f"recalled {name} (score {score:.2f}); {words}"


def _library_after(tasks: TaskLibrary, recall, context, scenario: Scenario,
                   timeline: Timeline, summary: dict, log: dict) -> TaskLibrary:
    """The library with the tasks the run stored (named after the demonstration they were
    stored in) or updated; the summary's ``tasks`` and each teaching phase's
    ``recalled_task``, ``recall_score`` and ``periods_stroke_to_recall``."""
    core = recall.core
    x = context.get_discrete_state(0).get_value()
    library = TaskLibrary(tasks)
    names = library.names()  # per slot
    stored = []
    for slot, created, t_stored, updates in core.stored_slots(x):  # (new ones in order)
        new = slot >= len(tasks)
        phase = timeline.phases[timeline.phase_index(created if new else t_stored)]
        d = scenario.demonstrations[phase.demonstration] if phase.demonstration >= 0 else None
        name = names[slot] if not new else library.unique_name(d.name if d else "task")
        metadata = dict(tasks.tasks[slot].metadata) if not new else {
            "surface": d.surface if d else None, "taught_by_run": scenario.name,
            "taught_at_s": created, "dmp": dmp_metadata(scenario.controller.dmp)}
        metadata.update({"taken_over_by_run": scenario.name, "taken_over_at_s": t_stored,
                         "updates": metadata.get("updates", 0) + updates})
        task = core.slot_task(x, slot, name, metadata)
        if new:
            while len(names) < slot:
                names.append(None)
            names.append(name)
            library.add(task)
        else:
            library.replace(slot, task)
        stored.append({"name": name, "new": new, "time_s": t_stored,
                       "updates_in_run": updates, "phase": phase.name})
    summary["tasks"] = {"library_digest": tasks.digest(), "given": tasks.names(),
                        "stored": stored, "digest_after": library.digest()}
    t = np.asarray(log["t"])
    slots = np.asarray(log["recalled_task"])
    scores = np.asarray(log["recall_score"])
    for entry, p in zip(summary["phases"], [p for p in timeline.phases
                                            if ((t >= p.start) & (t < p.end)).any()]):
        if p.kind != "teach":
            continue
        seg = timeline.segments[p.demonstration]
        # the recall this teaching ended with (the slot at its last sample, recalled in it:
        # one made in the last teaching lasts until gamma is back at 0 after the grasp),
        # and the recalls dropped in it
        inside = np.flatnonzero((t >= p.start) & (t < p.end))
        rises = (inside[(slots[inside] >= 0) & (slots[np.maximum(inside - 1, 0)] < 0)]
                 if inside.size else inside)
        kept = inside.size and slots[inside[-1]] >= 0 and rises.size
        entry["recalled_task"] = None
        entry["recall_score"] = None
        entry["recalls_dropped"] = int(rises.size - (1 if kept else 0))
        if kept:
            k = rises[-1]
            slot = int(slots[k])
            entry["recalled_task"] = names[slot] if slot < len(names) else None
            entry["recall_score"] = float(scores[k])
            entry["time_stroke_to_recall_s"] = float(t[k] - seg.path_start_time)
            entry["periods_stroke_to_recall"] = float(t[k] - seg.path_start_time) / seg.period
    return library


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    raise TypeError(type(o))


# Decimals a summary figure carries, by its key's unit suffix: a control step is 2 ms, a
# tracking error is known to the micrometre, a force to the millinewton.
_DECIMALS = (("_N_per_m", 1), ("_pct", 2), ("_fraction", 4), ("_s", 3), ("_mm", 3),
             ("_deg", 3), ("_N", 3), ("_J", 4), ("_W", 4), ("gamma_at_release", 3),
             ("gamma_max", 3),
             ("real_time_factor", 3), ("periods_stroke_to_autonomy", 3))
_SIGNIFICANT = 4  # a float whose key names no unit: four significant digits


def round_figure(x: float, decimals: int) -> float:
    """``x`` rounded to ``decimals``, with more where fewer would change how ``x`` (or
    ``100 x``, a fraction in percent) prints at any coarser number of decimals: a table that
    prints the rounded value shows the digits the unrounded one gives."""
    for d in range(decimals, decimals + 8):
        r = round(x, d)
        if all(f"{r:.{j}f}" == f"{x:.{j}f}" for j in range(d + 1)) and all(
                f"{100 * r:.{j}f}" == f"{100 * x:.{j}f}" for j in range(d - 1)):
            return r
    return x


def _decimals_of(key: str, x: float) -> int:
    for suffix, decimals in _DECIMALS:
        if key.endswith(suffix):
            return decimals
    if x == 0.0:
        return 0
    return max(0, _SIGNIFICANT - 1 - math.floor(math.log10(abs(x))))


def rounded_summary(o, key: str = ""):
    """The summary with every float rounded to the digits its measurement carries
    (:func:`round_figure`, by the key's unit), non-finite floats as None."""
    if isinstance(o, dict):
        return {k: rounded_summary(v, k) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [rounded_summary(v, key) for v in o]
    if isinstance(o, (np.integer, np.bool_)):
        return o.item()
    if isinstance(o, (float, np.floating)):
        x = float(o)
        return round_figure(x, _decimals_of(key, x)) if math.isfinite(x) else None
    return o


def write_run(result: RunResult, out_dir: str | Path, *, figure: bool = True) -> Path:
    """Write ``log.npz``, ``summary.json``, ``scenario.yaml``, ``figure.png`` (and
    ``replay.html`` when recorded) into ``out_dir`` (created; must not hold a run already)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(out / "log.npz", **result.log)
    (out / "summary.json").write_text(
        json.dumps(rounded_summary(result.summary), indent=2, default=_json_default) + "\n")
    try:
        from pydrake.common.yaml import yaml_dump_typed

        (out / "scenario.yaml").write_text(yaml_dump_typed(result.scenario))
    except Exception as e:  # the log and summary are what matters; say why it is missing
        print(f"warning: scenario.yaml not written: {e}", file=sys.stderr)
    if result.replay_html:
        (out / "replay.html").write_text(result.replay_html)
    if figure and len(result.log["t"]) > 1:
        from drake_vic.experiment.figures import plot_run

        plot_run(result.log, result.summary, out / "figure.png")
    return out


def scenario_to_dict(scenario: Scenario) -> dict:
    return dataclasses.asdict(scenario)
