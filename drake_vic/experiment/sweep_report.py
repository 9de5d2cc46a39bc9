"""The report of a sweep: ``report.md`` (pass rates against the acceptance bounds of
:mod:`drake_vic.experiment.acceptance`, counted over the runs that measured each figure;
passivity over all runs, the worst runs with their rerun commands) and ``report.png``
(distributions of the figures, their scatter against the main swept parameters, the tank
minimum of every run against ``T_min``).

    python -m drake_vic.experiment.sweep_report runs/robustness   # rewrite both from the table

Per run, a figure measured on several autonomous phases (``auto[0]``, ``auto[1]``, ...)
counts with its worst phase: the largest tracking error, period error and time to autonomy,
the force median farthest from the 5 N target.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import numpy as np

from drake_vic.experiment.acceptance import ACCEPTANCE, FORCE_TARGET

__all__ = ["ACCEPTANCE", "per_run_figures", "write_report"]


def _phase_columns(df, phase: str, key: str) -> list[str]:
    kind = "teach" if phase == "grasp" else phase
    pattern = re.compile(rf"{kind}\[(\d+)\]\.{re.escape(key)}$")
    cols = [(int(m.group(1)), c) for c in df.columns if (m := pattern.match(c))]
    # teach[0]: the first grasp meets a robot that is not autonomous (nothing to take away)
    return [c for i, c in sorted(cols) if not (phase == "grasp" and i == 0)]


def _simulated_to_end(row, column: str) -> bool:
    """Whether the phase of a per-phase ``column`` (``teach[0].…``) ran to its end."""
    prefix = column.rsplit(".", 1)[0]
    end, to = row.get(f"{prefix}.end_s"), row.get(f"{prefix}.simulated_to_s")
    try:  # (simulated_to_s: the phase's last logged sample, a log period before end_s)
        return float(to) >= float(end) - 0.01
    except (TypeError, ValueError):
        return False


def _numeric(df, column):
    import pandas as pd

    return pd.to_numeric(df[column], errors="coerce")


def per_run_figures(df):
    """One value per run of each figure of the report (the worst over its phases)."""
    import pandas as pd

    out = pd.DataFrame(index=df.index)

    def worst(key, how):
        cols = _phase_columns(df, "auto", key)
        if not cols:
            return pd.Series(np.nan, index=df.index)
        block = pd.concat([_numeric(df, c) for c in cols], axis=1)
        return how(block)

    out["tracking_rms_plane_mm"] = worst("tracking_rms_plane_mm", lambda b: b.max(axis=1))
    out["period_error_pct"] = worst("period_error_pct", lambda b: b.max(axis=1))
    out["time_release_to_autonomy_s"] = worst("time_release_to_autonomy_s",
                                              lambda b: b.max(axis=1))

    def farthest(b):
        d = (b - FORCE_TARGET).abs()
        idx = d.fillna(-1).to_numpy().argmax(axis=1)
        vals = b.to_numpy()[np.arange(len(b)), idx] if len(b) else np.array([])
        return pd.Series(vals, index=b.index)

    out["force_median_N"] = worst("force_median_N", farthest)
    for c in ("tank_min_J", "T_min_J", "tank_power_min_W", "rho_W",
              "constraint_violations.tank_below_T_min",
              "constraint_violations.power_below_rho", "qp_failures"):
        out[c] = _numeric(df, c) if c in df.columns else np.nan
    return out


def _evaluate(df, criteria=ACCEPTANCE):
    """Per run and criterion: True (passes on every phase measured), False, None (not
    measured)."""
    results = {}
    for crit in criteria:
        cols = _phase_columns(df, crit.phase, crit.column)
        col = []
        for _, row in df.iterrows():
            vals = [row[c] for c in cols]
            missing = crit.missing_fails and any(
                _missing(v) and _simulated_to_end(row, c) for v, c in zip(vals, cols))
            vals = [float(v) for v in vals if not _missing(v)]
            col.append(False if missing else None if not vals else all(
                crit.ok(v) for v in vals))
        results[crit.label] = col
    return results


def _rate_row(label: str, bound: str, verdicts: list, ran, n_ran: int) -> str:
    """A table row: the runs that pass, "n of m" that measured it, the pass rate."""
    v = [x for x, r in zip(verdicts, ran) if r and x is not None]
    rate = f"{100 * sum(v) / len(v):.0f} %" if v else "—"
    return f"| {label} | {bound} | {sum(v)} | {len(v)} of {n_ran} | {rate} |"


def why_unmeasured(df) -> str:
    """Why no run measured the robot alone, in a sentence ("" where some run did): every
    run ends before its first release, or none became autonomous."""
    if not len(df) or any(c.startswith("auto[") and c.endswith(".autonomous_fraction")
                          and (_numeric(df, c) > 0).any() for c in df.columns):
        return ""
    end = _numeric(df, "simulated_time_s") if "simulated_time_s" in df.columns else None
    release = _numeric(df, "teach[0].end_s") if "teach[0].end_s" in df.columns else None
    if end is not None and release is not None and (end < release - 0.01).all():
        return (f"No run measured the robot alone: every run ends (at {end.max():.3g} s) "
                f"before its first release (from {release.min():.3g} s).")
    return "No run measured the robot alone: no run became autonomous (γ ≥ 0.95)."


def _missing(v) -> bool:
    return v is None or (isinstance(v, float) and math.isnan(v))


def _fmt(x, digits=2):
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "—"
    return f"{x:.{digits}f}"


def _header_lines(sweep, df, ran, spec_arg: str) -> list[str]:
    """The title, the spec's run counts, the runs per status, worker time and code versions."""
    lines = [f"# Sweep `{sweep.spec.name}`", ""]
    if sweep.spec.description:
        lines += [sweep.spec.description, ""]
    lines += [
        f"Spec `{spec_arg}` (seed {sweep.spec.seed}): {sweep.spec.samples} samples × "
        f"{sweep.n_cells} grid cell(s) = {sweep.n_runs} runs"
        + (f", each cut to {sweep.spec.duration:g} s" if sweep.spec.duration else "")
        + f"; {len(df)} in the table.", "",
        "| status | runs |", "| --- | --- |"]
    for status in ("ok", "incomplete", "rejected", "error"):
        lines.append(f"| {status} | {int((df['status'] == status).sum())} |")
    wall = _numeric(df, "task_time_s") if "task_time_s" in df.columns else None
    if wall is not None and wall.notna().any():
        lines += ["", f"Run time (one worker, build + simulation): median {wall.median():.1f} s,"
                  f" total {wall.sum() / 3600:.2f} h of worker time."]
    if "code_version" in df.columns:  # which code ran the rows (older tables: unknown)
        versions = df.loc[ran, "code_version"].fillna("").replace("", "not recorded")
        if len(versions):
            counts = versions.value_counts()
            lines += ["", "Code: " + ", ".join(f"`{v}` ({n} runs)" for v, n in counts.items())
                      + "."]
    return lines


def _passivity_lines(figures, ran, tank_v, power_v) -> list[str]:
    """The passivity table: the guarantee counted over every sample of every run."""
    return ["", "## Passivity over all runs", "",
            "| figure | value |", "| --- | --- |",
            f"| samples with T < T_min (all runs) | {int(np.nansum(tank_v))} in "
            f"{int((tank_v > 0).sum())} run(s) |",
            f"| samples with dT/dt < ρ (all runs) | {int(np.nansum(power_v))} in "
            f"{int((power_v > 0).sum())} run(s) |",
            f"| tank minimum over all runs [J] | {_fmt(figures['tank_min_J'][ran].min(), 3)}"
            f" (T_min {_fmt(figures['T_min_J'][ran].min(), 3)}) |",
            f"| QP fallbacks | {int(np.nansum(figures['qp_failures'][ran]))} in "
            f"{int((figures['qp_failures'][ran] > 0).sum())} run(s) |"]


def _failed_criteria(df, verdicts, tank_v, power_v) -> list[list[str]]:
    """Per run, the figures it fails, a tank/power violation, an incomplete or error status."""
    failed = []
    for i in range(len(df)):
        f = [c.label for c in ACCEPTANCE if verdicts[c.label][i] is False]
        if (tank_v.get(i, 0) or 0) > 0 or (power_v.get(i, 0) or 0) > 0:
            f.append("tank/power violation")
        if df["status"][i] in ("incomplete", "error"):
            f.append(df["status"][i])
        failed.append(f)
    return failed


def _acceptance_lines(df, verdicts, failed, ran, unmeasured: str
                      ) -> tuple[list[str], list[bool]]:
    """The acceptance table, and per run whether it passed every figure it measured."""
    n_ran = int(ran.sum())
    lines = ["", "## Acceptance figures, over the runs that measured them", "",
             "A figure passes only where a run measured it; a run passes where it measured "
             "at least one figure, every figure it measured passed, and nothing was "
             "violated." + (f" {unmeasured}" if unmeasured else ""), "",
             "| figure | bound | pass | measured | rate |", "| --- | --- | --- | --- | --- |"]
    for crit in ACCEPTANCE:
        lines.append(_rate_row(crit.label, crit.test, verdicts[crit.label], ran, n_ran))
    measured_any = [any(verdicts[c.label][i] is not None for c in ACCEPTANCE)
                    for i in range(len(df))]
    all_pass = [bool(ran[i] and measured_any[i] and not failed[i]) for i in range(len(df))]
    lines.append(_rate_row("every figure it measured, and no violation", "",
                           [all_pass[i] if measured_any[i] else None for i in range(len(df))],
                           ran, n_ran))
    return lines, all_pass


def _pass_rate_by_value_lines(df, params: list[str], ran, all_pass) -> list[str]:
    """A pass-rate table per swept parameter of strings (a shape, a recording) that varies."""
    categorical = [c for c in params if df[c].map(lambda v: isinstance(v, str)).all()
                   and df[c].nunique() > 1]
    lines = []
    for c in categorical:
        lines += ["", f"### Pass rate by `{c}`", "", "| value | pass | runs |",
                  "| --- | --- | --- |"]
        for value in sorted(df[c].dropna().unique()):
            sel = [i for i in range(len(df)) if df[c][i] == value and ran[i]]
            shown = Path(value).name if c.endswith("recording") and value else value
            lines.append(f"| {shown} | {sum(all_pass[i] for i in sel)} | {len(sel)} |")
    return lines


def _worst_runs(df, figures, failed) -> list[int]:
    """The worst runs' rows: every tank/power violation (a bug to find), then 5 more failed."""
    # errors and violations first, then the most failed figures, then the largest tracking
    # error
    score = sorted(range(len(df)), key=lambda i: (
        df["status"][i] == "rejected", -("tank/power violation" in failed[i]),
        -(df["status"][i] == "error"), -len(failed[i]),
        -(np.nan_to_num(figures["tracking_rms_plane_mm"][i], nan=-1.0))))
    violating = [i for i in score if "tank/power violation" in failed[i]]
    return violating + [i for i in score if df["status"][i] != "rejected"
                        and failed[i] and i not in violating][:5]


def _worst_run_lines(sweep, df, figures, failed, worst, out: Path, spec_arg: str
                     ) -> tuple[list[str], list[str]]:
    """The worst runs' table and rerun commands; writes each one's scenario file."""
    from drake_vic.experiment.sweep_files import rerun_command, write_scenario

    lines = ["", "## Worst runs", ""]
    if worst:
        lines += ["| run | status | fails | tracking RMS [mm] | force median [N] | period "
                  "error [%] | tank min [J] |", "| --- | --- | --- | --- | --- | --- | --- |"]
    else:
        lines += ["No run failed a figure it measured, errored or violated a constraint."]
    commands = []
    for i in worst:
        rid = int(df["run_id"][i])
        reason = df["error"][i] if df["status"][i] == "error" else ""
        lines.append(
            f"| {rid} | {df['status'][i]} | {', '.join(failed[i]) or '—'}"
            f"{' (' + str(reason)[:80] + ')' if reason else ''} | "
            f"{_fmt(figures['tracking_rms_plane_mm'][i])} | {_fmt(figures['force_median_N'][i])}"
            f" | {_fmt(figures['period_error_pct'][i])} | {_fmt(figures['tank_min_J'][i], 3)} |")
        write_scenario(sweep, rid, out)
        commands.append(rerun_command(sweep, rid, out))
    if commands:
        lines += ["", "Rerun one alone (its scenario, rebuilt from the spec and the run id, is "
                  f"in `{out / 'scenarios'}`; `drake-vic sweep {spec_arg} --scenario ID --out "
                  f"{out}` writes it for any run):", "", "```"] + commands + ["```"]
    return lines, commands


def _rejected_lines(df) -> list[str]:
    """The first 10 rejected samples with the validation's message."""
    rejected = df[df["status"] == "rejected"]
    if not len(rejected):
        return []
    lines = ["", f"## Rejected samples ({len(rejected)})", ""]
    for _, r in rejected.head(10).iterrows():
        lines.append(f"- run {int(r['run_id'])}: {r['error']}")
    return lines


def write_report(sweep, out_dir, rows: list[dict], *, spec_arg: str
                 ) -> tuple[Path, Path, list[str]]:
    """Write ``report.md`` and ``report.png`` in ``out_dir`` from the rows, and the scenario
    files of the worst runs; returns both paths and the worst runs' rerun commands."""
    import pandas as pd

    out = Path(out_dir)
    df = pd.DataFrame(rows).sort_values("run_id").reset_index(drop=True)
    figures = per_run_figures(df)
    ran = df["status"].isin(["ok", "incomplete"])
    verdicts = _evaluate(df)
    tank_v = figures["constraint_violations.tank_below_T_min"][ran]
    power_v = figures["constraint_violations.power_below_rho"][ran]
    unmeasured = why_unmeasured(df[ran.to_numpy()])
    failed = _failed_criteria(df, verdicts, tank_v, power_v)
    acceptance, all_pass = _acceptance_lines(df, verdicts, failed, ran, unmeasured)
    params = [c for c in (sweep.sample(0).columns(sweep) if sweep.n_runs else {})
              if c in df.columns]
    worst, commands = _worst_run_lines(sweep, df, figures, failed,
                                       _worst_runs(df, figures, failed), out, spec_arg)
    lines = (_header_lines(sweep, df, ran, spec_arg)
             + _passivity_lines(figures, ran, tank_v, power_v)
             + acceptance
             + _pass_rate_by_value_lines(df, params, ran, all_pass)
             + worst + _rejected_lines(df) + recall_lines(df[ran.to_numpy()])
             + ["", "![report](report.png)", ""])
    md = out / "report.md"
    md.write_text("\n".join(lines))
    png = out / "report.png"
    _plot(df[ran.to_numpy()].reset_index(drop=True), figures[ran.to_numpy()].reset_index(
        drop=True), params, png, sweep.spec.name, unmeasured)
    return md, png, commands


def recall_lines(df) -> list[str]:
    """With a task library (the column ``tasks.given``): what each run's first teaching
    recalled against what it showed (its demonstration's name; a stored task's name, or
    another for a task not stored), as a confusion table, and the periods from the first
    stroke to the recall and to autonomy, recalled or not."""
    if "tasks.given" not in df.columns or "teach[0].recalled_task" not in df.columns:
        return []
    stored = set(str(df["tasks.given"].iloc[0]).split("; ")) if len(df) else set()
    shown = df["teach[0].name"].str.replace("teach:", "", regex=False)
    recalled = df["teach[0].recalled_task"].where(df["teach[0].recalled_task"].notna(), "none")
    kinds, names = sorted(set(shown)), sorted(set(recalled) - {"none"}) + ["none"]
    lines = ["", "## Recall (first teaching against the task library)", "",
             "| shown | stored | " + " | ".join(f"recalled {n}" for n in names) + " |",
             "| --- | --- |" + " --- |" * len(names)]
    for kind in kinds:
        sel = shown == kind
        counts = [int(((recalled == n) & sel).sum()) for n in names]
        lines.append(f"| {kind} | {'yes' if kind in stored else 'no'} | "
                     + " | ".join(str(c) for c in counts) + " |")
    is_stored = shown.isin(stored)
    correct = int((is_stored & (recalled == shown)).sum())
    false = int(((recalled != "none") & (recalled != shown)).sum())
    lines += ["", f"Correct recall: {correct} of {int(is_stored.sum())} runs showing a stored "
              f"task; false recalls (another task, or one not stored recalled): {false} of "
              f"{len(df)}.", ""]
    to_auto = _numeric(df, "teach[0].periods_stroke_to_autonomy")
    to_recall = (_numeric(df, "teach[0].periods_stroke_to_recall")
                 if "teach[0].periods_stroke_to_recall" in df.columns else to_auto * float("nan"))
    for label, sel in (("recalled", recalled != "none"), ("not recalled", recalled == "none")):
        if sel.any():
            lines.append(f"- {label} ({int(sel.sum())} runs): periods from the first stroke to "
                         f"γ ≥ 0.95, median {_fmt(to_auto[sel].median())}, at most "
                         f"{_fmt(to_auto[sel].max())}" + (
                             f"; to the recall, median {_fmt(to_recall[sel].median())}, at "
                             f"most {_fmt(to_recall[sel].max())}" if label == "recalled" else ""))
    return lines


HISTOGRAMS = (
    ("tracking_rms_plane_mm", "tracking RMS, surface plane [mm]", 2.0),
    ("force_median_N", "contact force median [N]", FORCE_TARGET),
    ("period_error_pct", "period error [%]", 1.0),
    ("time_release_to_autonomy_s", "release → γ ≥ 0.95 [s]", None),
)


def main_parameters(df, figures, params: list[str], k: int = 4) -> list[str]:
    """The ``k`` numeric swept parameters (with 3 values or more) most rank-correlated
    (Spearman) with any of the histogrammed figures."""
    import pandas as pd

    scores = {}
    for c in params:
        x = pd.to_numeric(df[c], errors="coerce") if c in df.columns else None
        if x is None or x.notna().sum() < 3 or x.nunique() < 3:
            continue  # (two values, e.g. a shape's fixed tilt: the md's tables show those)
        best = 0.0
        for key, _, _ in HISTOGRAMS:
            y = figures[key]
            ok = x.notna() & y.notna()
            if ok.sum() >= 3 and y[ok].nunique() > 1:
                r = x[ok].rank().corr(y[ok].rank())
                best = max(best, abs(r) if np.isfinite(r) else 0.0)
        scores[c] = best
    return sorted(scores, key=lambda c: -scores[c])[:k]


def _plot(df, figures, params, path: Path, title: str, why: str = "") -> None:
    import pandas as pd
    from matplotlib.figure import Figure

    main = main_parameters(df, figures, params)
    n_cols = max(5, len(main))
    fig = Figure(figsize=(3.2 * n_cols, 2.6 * (1 + len(HISTOGRAMS) * bool(main))),
                 layout="constrained")
    grid = fig.add_gridspec(1 + len(HISTOGRAMS) * bool(main), n_cols)
    for j, (key, label, bound) in enumerate(HISTOGRAMS):
        ax = fig.add_subplot(grid[0, j])
        v = figures[key].dropna()
        never = int(figures[key].isna().sum())
        if len(v):
            ax.hist(v, bins=min(30, max(5, len(v) // 3)), color="#5b8fd1")
        if bound is not None:
            ax.axvline(bound, color="k", ls="--", lw=1,
                       label="target (bound ± 1 N)" if key == "force_median_N" else "bound")
            ax.legend(fontsize=7, loc="upper right")
        ax.set_xlabel(label)
        ax.set_ylabel("runs")
        if never:
            ax.set_title(f"not measured in {never} of {len(v) + never} runs", fontsize=8)
        if not len(v):
            import textwrap

            ax.text(0.5, 0.5, textwrap.fill(why or "no run measured it", 34),
                    transform=ax.transAxes, ha="center", va="center", fontsize=8)
    ax = fig.add_subplot(grid[0, len(HISTOGRAMS)])
    tank = figures["tank_min_J"]
    ax.plot(np.arange(len(tank)), tank, ".", color="#2a7a2a", label="tank minimum")
    t_min = figures["T_min_J"].dropna()
    if len(t_min):
        ax.axhline(float(t_min.min()), color="r", lw=1, label="T_min")
    ax.set_xlabel("run (table order)")
    ax.set_ylabel("tank minimum [J]")
    ax.set_ylim(bottom=0.0)
    ax.legend(fontsize=7)
    for i, (key, label, bound) in enumerate(HISTOGRAMS if main else ()):
        for j, c in enumerate(main):
            ax = fig.add_subplot(grid[1 + i, j])
            x = pd.to_numeric(df[c], errors="coerce")
            ax.plot(x, figures[key], ".", ms=4, color="#5b8fd1")
            if bound is not None:
                ax.axhline(bound, color="k", ls="--", lw=1)
            if i == len(HISTOGRAMS) - 1:
                ax.set_xlabel(c)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
    fig.suptitle(f"sweep {title}: {len(df)} runs")
    fig.savefig(path, dpi=90)


def main(argv: list[str] | None = None) -> int:
    from drake_vic.experiment.sweep_files import read_rows
    from drake_vic.experiment.sweep_spec import load_sweep

    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m drake_vic.experiment.sweep_report SWEEP_DIR", file=sys.stderr)
        return 2
    out = Path(argv[0])
    meta = json.loads((out / "sweep.json").read_text())
    # the spec file it ran from, or (another checkout) the shipped spec of that name, if
    # it still describes the same runs
    from drake_vic.experiment.sweep_files import fingerprint

    spec = meta["spec"] if Path(meta["spec"]).is_file() else meta["spec_arg"]
    sweep = load_sweep(spec, samples=meta["samples"], duration=meta["duration"])
    if fingerprint(sweep) != meta.get("fingerprint"):
        print(f"warning: spec {spec!r} no longer describes the runs of {out} (another "
              "fingerprint: the spec or a scenario field changed since); the table is "
              "reported as it is, the rerun commands may not rebuild its runs",
              file=sys.stderr)
    md, png, _ = write_report(sweep, out, read_rows(out / "results.parquet"),
                           spec_arg=meta["spec_arg"])
    print(f"wrote {md}, {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
