"""Markdown table of the autonomous phases of runs side by side (the README's results),
each figure beside its acceptance bound (drake_vic.experiment.acceptance) and marked ✗
where a run misses it.

    python -m drake_vic.experiment.results_table runs/paper-wiping-paper runs/paper-wiping-default
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from drake_vic.experiment.acceptance import ACCEPTANCE, judge, violations_in_words

# the acceptance criterion of a row, by the summary key it judges
_CRITERIA = {c.column: c for c in ACCEPTANCE}

# (label, cell, the per-phase key judged by the acceptance bounds or None)
ROWS = [
    ("period demonstrated / estimated [s]", lambda p: f"{p['period_demonstrated_s']:.2f} / "
     f"{p['period_estimated_s']:.2f} ({p['period_error_pct']:.1f} %)", "period_error_pct"),
    ("release → γ ≥ 0.95 [s]", lambda p: _f(p.get("time_release_to_autonomy_s"), 1), None),
    ("tracking RMS / max, surface plane [mm]", lambda p: f"{_f(p.get('tracking_rms_plane_mm'))}"
     f" / {_f(p.get('tracking_max_plane_mm'), 1)}", "tracking_rms_plane_mm"),
    ("orientation RMS [deg]", lambda p: _f(p.get("orientation_rms_deg")), None),
    ("contact force median [N]", lambda p: _f(p.get("force_median_N")), "force_median_N"),
    ("contact force error RMS (against 5 N) [N]", lambda p: _f(p.get("force_error_rms_N")),
     None),
    ("time in the 5 ± 5 N band, in contact", lambda p: _pct(p.get("force_in_band_fraction")),
     "force_in_band_fraction"),
    ("time autonomous", lambda p: _pct(p.get("autonomous_fraction")), None),
]


def _f(x, digits=2):
    return "—" if x is None else f"{x:.{digits}f}"


def _pct(x):
    return "—" if x is None else f"{100 * x:.0f} %"


def _marked(cell: str, criterion, value) -> str:
    return cell + (" ✗" if criterion is not None and judge(criterion, value) is False else "")


def table(run_dirs: list[Path]) -> str:
    summaries = [json.loads((d / "summary.json").read_text()) for d in run_dirs]
    names = [p["name"] for p in summaries[0]["phases"] if p["kind"] == "autonomous"]
    head = ("| phase | figure | bound | "
            + " | ".join(f"`{s['profile']}`" for s in summaries) + " |")
    lines = [head, "| --- | --- | --- |" + " --- |" * len(summaries)]
    for name in names:
        for label, get, key in ROWS:
            crit = _CRITERIA.get(key)
            cells = []
            for s in summaries:
                phase = next((p for p in s["phases"] if p["name"] == name), None)
                try:
                    cells.append(_marked(get(phase), crit, phase.get(key)) if phase else "—")
                except (KeyError, TypeError):
                    cells.append("—")
            bound = crit.test if crit is not None else ""
            lines.append(f"| {name} | {label} | {bound} | " + " | ".join(cells) + " |")
    grasp = _CRITERIA["time_grasp_to_teaching_s"]

    def grasps(s):  # every grasp but the first (it meets a robot not yet autonomous)
        teach = [p for p in s["phases"] if p["kind"] == "teach"][1:]
        return ", ".join(_marked(_f(p.get(grasp.column)), grasp, p.get(grasp.column))
                         for p in teach) or "—"

    for label, bound, get in [
        ("grasp → γ ≤ 0.05 [s]", grasp.test, grasps),
        ("tank minimum [J] (T_min 0.1)", "", lambda s: _f(s["tank_min_J"], 3)),
        ("constraint violations (tank, power)", "0, 0", lambda s: (
            "{tank_below_T_min}, {power_below_rho}".format(**s["constraint_violations"])
            + ("" if violations_in_words(s)[1] else " ✗"))),
        ("QP fallbacks", "", lambda s: str(s.get("qp_failures"))),
        ("peak contact force [N]", "", lambda s: _f(s.get("peak_contact_force_N"), 1)),
        ("real-time factor", "", lambda s: _f(s.get("real_time_factor"))),
    ]:
        lines.append(f"| all | {label} | {bound} | " + " | ".join(get(s) for s in summaries)
                     + " |")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    """``python -m drake_vic.experiment.results_table RUN_DIR...``: the table, or one line
    naming a folder that holds no run."""
    if not argv:
        print("usage: python -m drake_vic.experiment.results_table RUN_DIR...", file=sys.stderr)
        return 2
    dirs = [Path(a) for a in argv]
    for d in dirs:
        if not (d / "summary.json").is_file():
            print(f"error: {d}: no summary.json (expected a folder written by drake-vic run)",
                  file=sys.stderr)
            return 2
    print(table(dirs))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
