"""Per-phase metrics of a run, computed from its log alone (so they can be recomputed from
``log.npz`` in a notebook).

Definitions (the paper's Sec. III-B figures):

* autonomous samples: gamma >= 0.95 and nobody grasping the handle;
* tracking error: ``x_tilde = pose_error_tcp(pose_desired, pose)``; "in the surface plane"
  is its TCP x, y part (the TCP z is the surface normal); orientation error is the rotation
  angle ``2 |Log|`` in degrees;
* contact force: the normal force the surface exerts on the sponge, ``-f_z`` of the ground
  truth contact wrench in the TCP frame; "in the band" means in contact (> 0.2 N) and within
  ``band`` of the 5 N target;
* time to autonomy: from the release to the first gamma >= 0.95; time to teaching mode:
  from the grasp to the first gamma <= 0.05;
* constraint violations: from the independent check of :mod:`drake_vic.experiment.passivity`
  (the tank recomputed from the logged errors, stiffness, damping and sigma with
  ``eq:tank_dynamics``: cycles below ``T_min``, and cycles whose translational or rotational
  tank power is below ``rho_p`` or ``rho_q``), and the cycles TankQP itself booked below
  ``T_min`` (``tank_violations``).
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.pose_math import pose_error_tcp
from drake_vic.experiment.passivity import check_passivity

__all__ = ["AUTONOMOUS_GAMMA", "compute_summary", "contact_force", "tracking_errors"]

AUTONOMOUS_GAMMA = 0.95
TEACHING_GAMMA = 0.05
CONTACT_THRESHOLD = 0.2  # N: below it the sponge counts as not in contact


def tracking_errors(pose_desired: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """``x_tilde`` in the TCP frame for each row, shape (n, 6)."""
    return np.array([pose_error_tcp(pd, p) for pd, p in zip(pose_desired, pose)]).reshape(-1, 6)


def contact_force(contact_wrench: np.ndarray) -> np.ndarray:
    """Normal force (N) the surface exerts on the sponge: ``-f_z`` in the TCP frame."""
    return -np.asarray(contact_wrench)[:, 2]


def _first_time(t: np.ndarray, mask: np.ndarray, t0: float) -> float | None:
    idx = np.flatnonzero(mask & (t >= t0))
    return float(t[idx[0]] - t0) if idx.size else None


def _stats(x: np.ndarray) -> tuple[float | None, float | None]:
    if x.size == 0:
        return None, None
    return float(np.sqrt(np.mean(x**2))), float(np.max(np.abs(x)))


def compute_summary(log: dict, scenario, timeline, *, force_target: float = 5.0,
                    band: float = 5.0) -> dict:
    """Metrics per phase and overall, as a JSON-ready dict."""
    t = np.asarray(log["t"])
    gamma = np.asarray(log["autonomy"])
    grasp = np.asarray(log["operator_grasping"]).astype(bool)
    tank = scenario.controller.tank
    T_min = float(tank.T_min)
    rho = float(tank.rho_p) + float(tank.rho_q)
    phases_out = []
    if t.size == 0:
        return {"scenario": scenario.name, "profile": scenario.profile, "phases": []}
    auto = (gamma >= AUTONOMOUS_GAMMA) & ~grasp
    force = contact_force(log["contact_wrench"])
    for p in timeline.phases:
        sel = (t >= p.start) & (t < p.end)
        if not sel.any():
            continue
        entry: dict = {"name": p.name, "kind": p.kind, "start_s": p.start, "end_s": p.end,
                       "simulated_to_s": float(t[sel][-1])}
        if p.demonstration >= 0:
            d = scenario.demonstrations[p.demonstration]
            entry["period_demonstrated_s"] = d.period
        if p.kind == "teach":
            entry["time_grasp_to_teaching_s"] = _first_time(t, gamma <= TEACHING_GAMMA, p.start)
            entry["period_estimated_at_release_s"] = float(log["period"][sel][-1])
        if p.kind == "autonomous":
            d = scenario.demonstrations[p.demonstration]
            entry["time_release_to_autonomy_s"] = _first_time(
                t, (gamma >= AUTONOMOUS_GAMMA) & sel, p.start)
            T_est = float(np.median(log["period"][sel]))
            entry["period_estimated_s"] = T_est
            entry["period_error_pct"] = 100.0 * abs(T_est - d.period) / d.period
            a = sel & auto
            entry["autonomous_fraction"] = float(a.sum() / sel.sum())
            if a.any():
                e = tracking_errors(log["pose_desired"][a], log["pose"][a])
                plane = np.linalg.norm(e[:, :2], axis=1)
                rot = np.degrees(2.0 * np.linalg.norm(e[:, 3:], axis=1))
                entry["tracking_rms_plane_mm"] = 1e3 * float(np.sqrt(np.mean(plane**2)))
                entry["tracking_max_plane_mm"] = 1e3 * float(np.max(plane))
                entry["tracking_rms_normal_mm"] = 1e3 * _stats(e[:, 2])[0]
                entry["orientation_rms_deg"] = _stats(rot)[0]
                entry["orientation_max_deg"] = _stats(rot)[1]
                f = force[a]
                in_contact = f > CONTACT_THRESHOLD
                in_band = in_contact & (np.abs(f - force_target) <= band)
                entry["contact_fraction"] = float(in_contact.mean())
                entry["force_in_band_fraction"] = float(in_band.mean())
                entry["force_median_N"] = float(np.median(f))
                entry["force_error_rms_N"] = float(np.sqrt(np.mean((f - force_target) ** 2)))
        entry["tank_min_J"] = float(np.min(log["tank_energy"][sel]))
        phases_out.append(entry)
    passivity = check_passivity(log, tank, dt=float(scenario.station.time_step))
    booked = np.asarray(log.get("tank_violations", [0.0]))
    floor_uses = np.asarray(log.get("tank_floor_uses", [0.0]))
    summary = {
        "scenario": scenario.name,
        "profile": scenario.profile,
        "duration_s": float(timeline.duration),
        "phases": phases_out,
        "tank_min_J": float(np.min(log["tank_energy"])),
        "T_min_J": T_min,
        "tank_power_min_W": float(np.min(log["tank_power"])),
        "rho_W": rho,
        "constraint_violations": {"tank_below_T_min": passivity.tank_violations,
                                  "power_below_rho": passivity.power_violations,
                                  "booked_below_T_min": int(np.max(booked)),
                                  "tank_floor_uses": int(np.max(floor_uses))},
        "passivity_check": passivity.as_dict(),
        "qp_failures": int(np.max(log["qp_failures"])) if "qp_failures" in log else None,
        "peak_contact_force_N": float(np.max(np.abs(force))),
        "peak_commanded_force_N": float(np.max(np.linalg.norm(log["wrench_commanded"][:, :3],
                                                               axis=1))),
    }
    return summary


def _finite_or_none(x):
    return x if x is not None and math.isfinite(x) else None
