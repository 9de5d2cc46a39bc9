"""The acceptance bounds of a run, stated once: the printed summary of ``drake-vic run``,
the results table (:mod:`drake_vic.experiment.results_table`) and the sweep report
(:mod:`drake_vic.experiment.sweep_report`) all judge a phase by these.

:data:`ACCEPTANCE` is one set for every scenario: the paper experiment's figures (Sec.
III-B: the period learned, the path tracked, the force held while the robot works alone,
the robot given back to the person at a grasp) and those of a person's demonstration (how
soon the robot takes over, the period it read at the release, the selected channel held).
A figure a phase did not measure (a run cut short, a robot never autonomous) is neither
passed nor failed: :func:`judge` returns ``None`` for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ACCEPTANCE", "FORCE_TARGET", "Criterion", "judge", "shown",
           "violations_in_words"]

FORCE_TARGET = 5.0  # N, h_des z of both profiles


@dataclass(frozen=True)
class Criterion:
    """One acceptance figure: the per-phase summary key it reads and the bound a run must
    meet on every phase that measured it."""

    label: str
    column: str  # per-phase key of summary.json, e.g. "tracking_rms_plane_mm"
    # teach (every demonstration) | grasp (every demonstration but the first: the first
    # grasp meets a robot not yet autonomous) | auto (the robot alone after a release)
    phase: str
    test: str  # the bound, as printed
    ok: object  # value -> bool
    # a phase simulated to its end without the figure fails (the robot never became
    # autonomous), instead of not being measured
    missing_fails: bool = False
    short: str = ""  # the printed summary's name of the figure
    shown: str = "{:.2f}"  # how the printed summary shows the value (pct: 100 times it)


ACCEPTANCE = (
    # while taught (every demonstration): how soon the robot takes over, and what it read
    Criterion("γ ≥ 0.95 within 5 demonstrated periods of the first stroke",
              "periods_stroke_to_autonomy", "teach", "≤ 5", lambda v: v <= 5.0,
              missing_fails=True, short="periods to autonomy", shown="{:.1f}"),
    Criterion("period at release within 2 % of the last three cycles' mean",
              "period_error_at_release_pct", "teach", "≤ 2 %", lambda v: abs(v) <= 2.0,
              missing_fails=True, short="period at release", shown="{:+.1f} %"),
    Criterion("selected channel changes after the first two periods",
              "channel_changes_after_two_periods", "teach", "≤ 1", lambda v: v <= 1.0,
              short="channel changes", shown="{:.0f}"),
    # a grasp of the autonomous robot (every demonstration but the first) gives it back
    Criterion("γ ≤ 0.05 within 2 s of grasping the autonomous robot",
              "time_grasp_to_teaching_s", "grasp", "≤ 2 s", lambda v: v <= 2.0,
              short="grasp → γ ≤ 0.05", shown="{:.2f} s"),
    # the robot alone
    Criterion("period estimated within 2 % of the last three cycles' mean",
              "period_error_pct", "auto", "≤ 2 %", lambda v: v <= 2.0,
              short="period error", shown="{:.1f} %"),
    Criterion("tracking RMS in the surface plane under 2 mm", "tracking_rms_plane_mm", "auto",
              "< 2 mm", lambda v: v < 2.0, short="tracking RMS", shown="{:.2f} mm"),
    Criterion("executed path from the demonstrated one (RMS)", "path_distance_rms_mm",
              "auto", "≤ 3 mm", lambda v: v <= 3.0, short="path from taught",
              shown="{:.2f} mm"),
    Criterion("contact force median ~5 N", "force_median_N", "auto", "5 ± 1 N",
              lambda v: abs(v - FORCE_TARGET) <= 1.0, short="force median", shown="{:.2f} N"),
    Criterion("autonomous time in contact and in the 5 ± 5 N band", "force_in_band_fraction",
              "auto", "≥ 90 %", lambda v: v >= 0.90, short="in the 5 ± 5 N band",
              shown="{pct:.0f} %"),
)


def judge(criterion: Criterion, value) -> bool | None:
    """Whether ``value`` meets the criterion; ``None`` where it was not measured."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return None
    return bool(criterion.ok(float(value)))


def shown(criterion: Criterion, value) -> str:
    """The value as the printed summary shows it ("-" where not measured)."""
    return "-" if value is None else criterion.shown.format(value, pct=100.0 * value)


def violations_in_words(summary: dict) -> tuple[str, bool]:
    """The run's constraint violations as a sentence, and whether there were none (the
    passivity guarantee: the tank never below T_min, its power never below rho)."""
    v = summary.get("constraint_violations", {})
    tank, power = int(v.get("tank_below_T_min", 0)), int(v.get("power_below_rho", 0))
    booked, floor = int(v.get("booked_below_T_min", 0)), int(v.get("tank_floor_uses", 0))
    t_min, rho = summary.get("T_min_J"), summary.get("rho_W")

    def cycles(n: int) -> str:
        return "no cycle" if n == 0 else f"{n} cycle" + ("s" if n > 1 else "")

    rho_p, rho_q = summary.get("rho_p_W"), summary.get("rho_q_W")
    bound = (f"its translational power below rho_p = {rho_p:g} W or its rotational below "
             f"rho_q = {rho_q:g} W" if rho_p is not None and rho_q is not None
             else f"its power below rho = {rho:g} W")
    text = (f"{cycles(tank)} with the tank below T_min = {t_min:g} J, {cycles(power)} with "
            f"{bound} (recomputed from the log)")
    if booked:
        text += f"; TankQP booked {cycles(booked)} below T_min"
    if floor:
        text += f"; the tank's floor held it {floor} time" + ("s" if floor > 1 else "")
    qp = summary.get("qp_failures")
    if qp:
        text += f"; {qp} QP fallback" + ("s" if qp > 1 else "")
    return text, tank == 0 and power == 0 and booked == 0
