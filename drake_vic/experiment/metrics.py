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
* demonstrated period: the mean of the last three complete cycles the hand demonstrated
  (their durations from the timeline: with a human-like timing they vary; the exact
  ``period`` otherwise); the period errors are relative to it;
* learned: whether the robot became autonomous (gamma >= 0.95) by the release or in the
  autonomous phase after it; when not, the reasons read from the log over the last
  demonstrated period before the release (:func:`learning_outcome`) and what the robot did
  after the release;
* constraint violations: from the independent check of :mod:`drake_vic.experiment.passivity`
  (the tank recomputed from the logged errors, stiffness, damping and sigma with
  ``eq:tank_dynamics``: cycles below ``T_min``, and cycles whose translational or rotational
  tank power is below ``rho_p`` or ``rho_q``), and the cycles TankQP itself booked below
  ``T_min`` (``tank_violations``).
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.autonomy_regulator_core import AutonomyCore
from drake_vic.control.fundamental_period import FundamentalSelector
from drake_vic.control.pose_math import pose_error_tcp
from drake_vic.experiment.passivity import check_passivity
from drake_vic.sim.operator import hand_timing

__all__ = ["AUTONOMOUS_GAMMA", "compute_summary", "contact_force", "learning_outcome",
           "tracking_errors"]

AUTONOMOUS_GAMMA = 0.95
TEACHING_GAMMA = 0.05
CONTACT_THRESHOLD = 0.2  # N: below it the sponge counts as not in contact
# the period estimate counts as settled when it spans at most 5 % over the last
# demonstrated period and is within 5 % of that period (the autonomy needs a steady phase)
PERIOD_SETTLED = 0.05
# gamma "could not rise" for more than this fraction of the last demonstrated period: the
# bracket of eq:autonomyrate was <= 0 (or the robot too slow for the motion sigmoid)
BLOCKED_FRACTION = 0.3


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


def learning_outcome(log: dict, scenario, timeline, i: int) -> dict:
    """Whether demonstration ``i`` was learned, and if not why and what the robot did.

    ``learned``: gamma >= 0.95 at the release (the last sample before it) or at some time
    in the autonomous phase after it; ``None`` while the log ends before the release. When
    not learned, ``not_learned_reasons`` (a list of sentences, read over the last
    demonstrated period before the release; ``learned_note`` says why ``learned`` is
    ``None``): gamma at the release; the period estimate not
    settled or off the demonstrated period; gamma kept from rising by the terms of
    ``eq:autonomyrate`` (the tracking error, the filtered tank power of a person still
    pushing, a robot too slow for the motion sigmoid), no task period found yet (the
    fundamental selector; gamma does not rise without one) or else still rising (released
    too early). ``after_release``: the robot in the autonomous phase: the largest gamma, the
    median translational stiffness, how far its TCP went from where it was at the release (at
    most, and at the end of the logged phase), and how far it went at most in the 2 s after
    the hand let go (the end of its ramp-out).
    """
    t = np.asarray(log["t"])
    gamma = np.asarray(log["autonomy"])
    teach = next(p for p in timeline.phases if p.kind == "teach" and p.demonstration == i)
    auto = next(p for p in timeline.phases if p.kind == "autonomous" and p.demonstration == i)
    release = teach.end
    before = np.flatnonzero(t < release)
    out: dict = {"learned": None, "gamma_at_release": None, "autonomous_at_release": None}
    if t.size == 0 or t[-1] < release or before.size == 0:
        out["learned_note"] = "not released yet (the log ends in the teaching)"
        return out
    k = int(before[-1])
    g_rel = float(gamma[k])
    after = (t >= auto.start) & (t < auto.end)
    autonomous_after = bool(np.any(gamma[after] >= AUTONOMOUS_GAMMA))
    out["gamma_at_release"] = g_rel
    out["autonomous_at_release"] = bool(g_rel >= AUTONOMOUS_GAMMA)
    out["learned"] = bool(g_rel >= AUTONOMOUS_GAMMA or autonomous_after)
    if out["learned"]:
        out["not_learned_reasons"] = []
        return out
    # the last demonstrated period before the release
    periods = timeline.cycle_periods[i] if i < len(timeline.cycle_periods) else []
    d = scenario.demonstrations[i]
    T_demo = timeline.demonstrated_period(i) or d.nominal_period()
    T_last = _last_cycles_span(timeline.segments[i], len(periods), 1) if periods else T_demo
    win = (t >= max(release - T_last, teach.start)) & (t < release)
    reasons = [f"gamma {g_rel:.2f} below {AUTONOMOUS_GAMMA} at release"]
    T_est = np.asarray(log["period"])[win]
    if T_est.size:
        lo, hi, T_rel = float(T_est.min()), float(T_est.max()), float(T_est[-1])
        if hi - lo > PERIOD_SETTLED * float(np.median(T_est)):
            reasons.append(f"period not settled: the estimate ran from {lo:.2f} to {hi:.2f} s "
                           "over the last demonstrated period")
        if abs(T_rel - T_demo) > PERIOD_SETTLED * T_demo:
            reasons.append(f"period estimate {T_rel:.2f} s at release, "
                           f"{100.0 * abs(T_rel - T_demo) / T_demo:.0f} % off the "
                           f"demonstrated {T_demo:.2f} s")
    reasons.append(_why_gamma_stayed_low(log, scenario, win))
    out["not_learned_reasons"] = reasons
    if after.any():
        p = np.asarray(log["pose"])[after, :3]
        K = np.asarray(log["stiffness"])[after, :3]
        moved = np.linalg.norm(p - np.asarray(log["pose"])[k, :3], axis=1)
        out["after_release"] = {
            "gamma_max": float(np.max(gamma[after])),
            "stiffness_median_N_per_m": float(np.median(K)),  # translational
            "tcp_max_distance_from_release_mm": 1e3 * float(np.max(moved)),
            "tcp_distance_from_release_at_end_mm": 1e3 * float(moved[-1]),
        }
        # the hand no longer touches the robot at the end of its ramp-out: how far from
        # there the robot went (at most) in the next 2 s
        let_go = release + scenario.operator.ramp_time
        j, j2 = np.searchsorted(t, [let_go, let_go + 2.0])
        if j2 < t.size and t[j2] < auto.end:
            p_all = np.asarray(log["pose"])[:, :3]
            out["after_release"]["tcp_moved_in_2s_after_let_go_mm"] = 1e3 * float(
                np.max(np.linalg.norm(p_all[j:j2 + 1] - p_all[j], axis=1)))
    return out


def _why_gamma_stayed_low(log: dict, scenario, win: np.ndarray) -> str:
    """The term of ``eq:autonomyrate`` that kept gamma from rising over the samples ``win``
    (recomputed from the log with the controller's AutonomyCore), as a sentence."""
    core = AutonomyCore(scenario.controller.autonomy)
    c = core.config
    pose, desired, twist = log["pose"][win], log["pose_desired"][win], log["twist"][win]
    xi = np.asarray(log["tank_power_filtered"])[win]
    g = np.asarray(log["autonomy"])[win]
    n = len(g)
    if n == 0:
        return "released before the demonstration began"
    afo = scenario.controller.afo
    if isinstance(afo.selector, FundamentalSelector) and "fundamental_period" in log:
        no_period = np.asarray(log["fundamental_period"])[win] == 0.0
        if no_period.mean() > BLOCKED_FRACTION:  # gamma does not rise without a task period
            return (f"no task period: the AFO had not found the demonstration's period "
                    f"{100.0 * no_period.mean():.0f} % of the last demonstrated period (it "
                    f"needs {afo.selector.detection_periods:g} periods of strokes), and without "
                    "one gamma does not rise")
    if scenario.controller.dmp.phase_coupling > 0.0 and "learned_periods" in log:
        unlearned = np.asarray(log["learned_periods"])[win] < 1.0
        if unlearned.mean() > BLOCKED_FRACTION:  # nor before the DMP has learned a period
            return (f"the DMP had learned less than one period {100.0 * unlearned.mean():.0f} % "
                    "of the last demonstrated period, and until it has gamma does not rise")
    track = np.zeros(n)
    tank = c.nu2 * np.maximum(0.0, xi - c.xi_min)
    slow = np.zeros(n, dtype=bool)
    for j in range(n):
        # (not learned: the robot had not taken over, so the timing tolerance applied)
        norms = core.weighted_norms(pose[j], desired[j], twist[j], timing_tolerance=True)
        if norms is None:
            continue
        track[j] = c.nu1 * norms[0]
        slow[j] = norms[1] < c.motion_sigmoid_threshold
    blocked = (1.0 - track - tank) <= 0.0
    if blocked.mean() > BLOCKED_FRACTION:
        share = 100.0 * blocked.mean()
        if tank[blocked].mean() >= track[blocked].mean():
            return (f"the person still pushing: the filtered tank power above "
                    f"{c.xi_min + 1.0 / c.nu2:.2f} W (where gamma falls) {share:.0f} % of the "
                    "last demonstrated period")
        e_mm = 1e3 * float(np.sqrt(np.mean(track[blocked] / c.nu1)))
        return (f"the learned path still off the hand's: {e_mm:.0f} mm (L-weighted) where "
                f"gamma falls, {share:.0f} % of the last demonstrated period")
    if slow.mean() > BLOCKED_FRACTION:
        return (f"the robot too slow for the motion sigmoid (below "
                f"{1e2 * np.sqrt(c.motion_sigmoid_threshold):.1f} cm/s) "
                f"{100.0 * slow.mean():.0f} % of the last demonstrated period")
    return (f"released too early: gamma was still rising ({float(g[0]):.2f} to "
            f"{float(g[-1]):.2f} over the last demonstrated period)")


def _cycle_ends(seg, n: int, timing=None) -> np.ndarray:
    """The end times of the first ``n`` cycles of segment ``seg`` after its first stroke
    [s]: the hand's, a pause in the cycle's time (its period without it:
    ``HandTiming.cycle_periods``); ``timing``: ``hand_timing(seg)``, if already built."""
    timing = hand_timing(seg) if timing is None else timing
    if timing is None:
        return seg.period * np.arange(1.0, n + 1.0)
    return np.array([timing.time_of_phase(k + 1.0) for k in range(n)])


def _last_cycles_span(seg, n_cycles: int, last: int) -> float:
    """The time [s] the last ``last`` of ``n_cycles`` complete cycles took (a pause in)."""
    ends = np.concatenate(([0.0], _cycle_ends(seg, n_cycles)))
    return float(ends[-1] - ends[max(0, n_cycles - last)])


def teaching_figures(log: dict, timeline, i: int) -> dict:
    """Issue 14's teaching figures of demonstration ``i``, from the hand's first stroke on
    the surface (the end of the approach, ``path_start``): when gamma first reached 0.95
    (s, and in cycles the hand demonstrated by then: its phase, a pause not counted; nominal
    periods for an exact repetition); the period estimate at the release against the mean
    of the last three demonstrated cycles (the hand's own periods, a pause not counted),
    and at that first autonomy against the three cycles completed before it (the estimate
    freezes there when the robot takes over before the hand lets go); how often the AFO's
    selected channel changed after the first two periods. The release's figures are left out where the log ends before it."""
    t = np.asarray(log["t"])
    seg = timeline.segments[i]
    stroke, release, T = seg.path_start_time, seg.release_time, seg.period
    gamma = np.asarray(log["autonomy"])
    out: dict = {}
    after = t >= stroke
    reached = np.flatnonzero(after & (gamma >= AUTONOMOUS_GAMMA))
    timing = hand_timing(seg)
    out["time_stroke_to_autonomy_s"] = float(t[reached[0]] - stroke) if reached.size else None
    out["periods_stroke_to_autonomy"] = None
    if reached.size:
        tau = out["time_stroke_to_autonomy_s"]
        out["periods_stroke_to_autonomy"] = timing.phase(tau) if timing is not None else tau / T
    cycles = timeline.cycle_periods[i] if i < len(timeline.cycle_periods) else []
    before = np.flatnonzero(t < release)
    # the figures "at the release" only where the log reaches it (a run cut short does not)
    released = bool(t.size) and float(t[-1]) >= release - 0.01
    if cycles and before.size and released:
        last_three = float(np.mean(cycles[-3:]))
        T_rel = float(np.asarray(log["period"])[before[-1]])
        out["period_last_three_cycles_s"] = last_three
        out["period_error_at_release_pct"] = 100.0 * (T_rel - last_three) / last_three
    if cycles and reached.size:
        # the robot may take over before the hand lets go: the estimate then froze at
        # autonomy, so it is also compared with the three cycles completed before it
        ends = stroke + _cycle_ends(seg, len(cycles), timing)
        t_auto = float(t[reached[0]])
        done = [T_k for T_k, end in zip(cycles, ends) if end <= t_auto]
        if done:
            ref = float(np.mean(done[-3:]))
            T_auto = float(np.asarray(log["period"])[reached[0]])
            out["period_last_three_before_autonomy_s"] = ref
            out["period_error_at_autonomy_pct"] = 100.0 * (T_auto - ref) / ref
    if "selected_channel" in log and released:
        k = np.asarray(log["selected_channel"]).reshape(-1)
        w = (t >= stroke + 2.0 * T) & (t < release)
        out["channel_changes_after_two_periods"] = (
            int(np.count_nonzero(np.diff(k[w]))) if w.sum() > 1 else 0)
        if before.size:
            out["channel_at_release"] = int(k[before[-1]])
    return out


def path_distance_rms(log: dict, timeline, i: int, executed: np.ndarray) -> float | None:
    """RMS distance [m], in the surface plane, from each executed TCP point (``executed``
    a mask of the log's samples) to the path the hand moved the tool along over the last
    three taught cycles of demonstration ``i`` (the polyline through the measured TCP
    positions then, every 10 ms). The surface plane is that normal to the mean TCP z axis
    over the taught samples (the tool points into the surface)."""
    t = np.asarray(log["t"])
    seg = timeline.segments[i]
    cycles = timeline.cycle_periods[i] if i < len(timeline.cycle_periods) else []
    span = _last_cycles_span(seg, len(cycles), 3) if cycles else 3.0 * seg.period
    taught = (t >= max(seg.release_time - span, seg.path_start_time)) & (t < seg.release_time)
    if not taught.any() or not executed.any():
        return None
    pose = np.asarray(log["pose"])
    path = pose[taught, :3][:: max(1, round(0.01 / float(np.median(np.diff(t)))))]
    q = pose[taught, 3:7]
    w, x, y, z = q.T  # TCP z axis (third column of R(q)), averaged
    normal = np.array([np.mean(2 * (x * z + w * y)), np.mean(2 * (y * z - w * x)),
                       np.mean(1 - 2 * (x * x + y * y))])  # fmt: skip
    normal /= np.linalg.norm(normal)
    flat = np.eye(3) - np.outer(normal, normal)
    d = distance_to_polyline(pose[executed, :3] @ flat, path @ flat)
    return float(np.sqrt(np.mean(d * d)))


def distance_to_polyline(points: np.ndarray, path: np.ndarray) -> np.ndarray:
    """The distance [m] of each of ``points`` (n, 3) to the polyline through ``path``
    (m, 3): the nearest point of its segments."""
    a, ab = path[:-1], np.diff(path, axis=0)
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
    best = np.empty(len(points))
    for start in range(0, len(points), 500):
        chunk = points[start : start + 500]
        ap = chunk[:, None, :] - a[None, :, :]
        u = np.clip((ap * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
        d = ap - u[:, :, None] * ab[None]
        best[start : start + 500] = (d * d).sum(axis=2).min(axis=1)
    return np.sqrt(best)


def _teach_phase_figures(log: dict, timeline, p, sel: np.ndarray) -> dict:
    """A teaching phase's figures: the hand-over times, the period at release, the cycles."""
    t = np.asarray(log["t"])
    gamma = np.asarray(log["autonomy"])
    entry: dict = {}
    entry["time_grasp_to_teaching_s"] = _first_time(t, gamma <= TEACHING_GAMMA, p.start)
    entry["period_estimated_at_release_s"] = float(log["period"][sel][-1])
    i = p.demonstration
    scheduled = (timeline.scheduled_releases[i]
                 if i < len(timeline.scheduled_releases) else p.end)
    # the hand let go when it felt the robot take over (human.release_when_autonomous)
    entry["released_on_takeover"] = bool(p.end < scheduled - 1e-9)
    entry["release_scheduled_s"] = float(scheduled)
    entry["demonstrated_periods_s"] = list(
        timeline.cycle_periods[p.demonstration]
        if p.demonstration < len(timeline.cycle_periods) else [])
    entry.update(teaching_figures(log, timeline, p.demonstration))
    return entry


def _longest_run(t: np.ndarray, a: np.ndarray, flag: np.ndarray) -> float:
    """The longest stretch of consecutive log samples among ``a`` (a mask of ``t``) where
    ``flag`` (one value per sample of ``a``) holds, in seconds (samples x the log period)."""
    idx = np.flatnonzero(a)[flag]
    if idx.size == 0:
        return 0.0
    breaks = np.flatnonzero(np.diff(idx) != 1)
    starts = np.r_[0, breaks + 1]
    ends = np.r_[breaks, idx.size - 1]
    period = float(t[1] - t[0]) if t.size > 1 else 0.0
    return float(np.max(ends - starts + 1)) * period


def _tracking_and_force_figures(log: dict, timeline, p, a: np.ndarray, force: np.ndarray,
                                force_target: float, band: float) -> dict:
    """Tracking, orientation, path-distance and contact-force figures over the samples ``a``."""
    entry: dict = {}
    e = tracking_errors(log["pose_desired"][a], log["pose"][a])
    plane = np.linalg.norm(e[:, :2], axis=1)
    rot = np.degrees(2.0 * np.linalg.norm(e[:, 3:], axis=1))
    entry["tracking_rms_plane_mm"] = 1e3 * float(np.sqrt(np.mean(plane**2)))
    entry["tracking_max_plane_mm"] = 1e3 * float(np.max(plane))
    entry["tracking_rms_normal_mm"] = 1e3 * _stats(e[:, 2])[0]
    entry["orientation_rms_deg"] = _stats(rot)[0]
    entry["orientation_max_deg"] = _stats(rot)[1]
    dist = path_distance_rms(log, timeline, p.demonstration, a)
    entry["path_distance_rms_mm"] = None if dist is None else 1e3 * dist
    f = force[a]
    in_contact = f > CONTACT_THRESHOLD
    in_band = in_contact & (np.abs(f - force_target) <= band)
    entry["contact_fraction"] = float(in_contact.mean())
    entry["longest_out_of_contact_s"] = _longest_run(np.asarray(log["t"]), a, ~in_contact)
    entry["force_in_band_fraction"] = float(in_band.mean())
    entry["force_median_N"] = float(np.median(f))
    entry["force_error_rms_N"] = float(np.sqrt(np.mean((f - force_target) ** 2)))
    return entry


def _autonomous_phase_figures(log: dict, timeline, p, sel: np.ndarray, auto: np.ndarray,
                              force: np.ndarray, T_demo: float, force_target: float,
                              band: float) -> dict:
    """An autonomous phase's figures: time to autonomy, period error, and its samples' own."""
    t = np.asarray(log["t"])
    gamma = np.asarray(log["autonomy"])
    entry: dict = {}
    entry["time_release_to_autonomy_s"] = _first_time(
        t, (gamma >= AUTONOMOUS_GAMMA) & sel, p.start)
    T_est = float(np.median(log["period"][sel]))
    entry["period_estimated_s"] = T_est
    entry["period_error_pct"] = 100.0 * abs(T_est - T_demo) / T_demo
    a = sel & auto
    entry["autonomous_fraction"] = float(a.sum() / sel.sum())
    if a.any():
        entry.update(_tracking_and_force_figures(log, timeline, p, a, force, force_target,
                                                 band))
    return entry


def _phase_figures(log: dict, scenario, timeline, force: np.ndarray, force_target: float,
                   band: float) -> list[dict]:
    """Per phase the log reaches: its span, learning outcome, teaching or autonomous figures."""
    t = np.asarray(log["t"])
    gamma = np.asarray(log["autonomy"])
    grasp = np.asarray(log["operator_grasping"]).astype(bool)
    auto = (gamma >= AUTONOMOUS_GAMMA) & ~grasp
    phases_out = []
    outcomes: dict[int, dict] = {}  # per demonstration, learning_outcome (teach and auto)
    for p in timeline.phases:
        sel = (t >= p.start) & (t < p.end)
        if not sel.any():
            continue
        entry: dict = {"name": p.name, "kind": p.kind, "start_s": p.start, "end_s": p.end,
                       "simulated_to_s": float(t[sel][-1])}
        T_demo = None
        if p.demonstration >= 0:
            i = p.demonstration
            d = scenario.demonstrations[i]
            T_demo = timeline.demonstrated_period(i) or d.nominal_period()
            entry["period_demonstrated_s"] = T_demo
            entry.update(outcomes.setdefault(i, learning_outcome(log, scenario, timeline, i)))
        if p.kind == "teach":
            entry.update(_teach_phase_figures(log, timeline, p, sel))
        if p.kind == "autonomous":
            entry.update(_autonomous_phase_figures(log, timeline, p, sel, auto, force, T_demo,
                                                   force_target, band))
        entry["tank_min_J"] = float(np.min(log["tank_energy"][sel]))
        phases_out.append(entry)
    return phases_out


def compute_summary(log: dict, scenario, timeline, *, force_target: float = 5.0,
                    band: float = 5.0) -> dict:
    """Metrics per phase and overall, as a JSON-ready dict."""
    t = np.asarray(log["t"])
    tank = scenario.controller.tank
    T_min = float(tank.T_min)
    rho = float(tank.rho_p) + float(tank.rho_q)
    if t.size == 0:
        return {"scenario": scenario.name, "profile": scenario.profile, "phases": []}
    force = contact_force(log["contact_wrench"])
    phases_out = _phase_figures(log, scenario, timeline, force, force_target, band)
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
        "rho_p_W": float(tank.rho_p),  # the bounds of the two power rows, each checked
        "rho_q_W": float(tank.rho_q),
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
