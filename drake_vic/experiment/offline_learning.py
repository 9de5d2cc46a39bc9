"""Learning outside the loop: ``PeriodicDMP`` + ``AFO`` fed a demonstration's hand path.

The closed loop hides where an error comes from (the hand, the robot, the contact, the
estimate). Here the two learning systems' cores are fed the operator's hand path itself
(``drake_vic.sim.operator.hand_path_pose``, the same path the simulated hand follows, human
timing and recordings included) at the control period, with the learning factor 1 for the
taught cycles and 0 after, as the autonomy regulator would hand over, and no robot::

    python -m drake_vic.experiment.offline_learning people-slow-loop --cycles 10
    python -m drake_vic.experiment.offline_learning --markdown people-circle people-figure8

What is measured, per demonstration (:class:`OfflineResult`):

* the period estimate ``T_d`` at the release against the mean demonstrated period of the
  last three cycles, and how often the selected channel changes after the first two periods;
* the **learned shape error**: after the release the DMP runs alone for ``alone_cycles`` of
  its periods; its last period is compared with one demonstrated period (the exact,
  non-human path: what was meant) at the best time shift, after both are mapped to a phase
  fraction of their own period, so a phase offset or a period error alone is not counted;
  RMS position [m] and orientation [rad] error;
* the same with the DMP fed the true period (``period_source = "true"``: the nominal
  period, or with a human-like timing the hand's instantaneous period ``1 / (dpsi/dtau)``,
  so that the uncoupled phase is the hand's path phase): what the DMP itself can learn,
  the reference of issue 14's figure (within 1.3 x of it).

``period_source``: ``"afo"`` (the system as built: the AFO's ``T_d`` and, with
``DMPConfig.phase_coupling > 0``, its demonstration phase) or ``"true"`` (the nominal period,
no phase lock).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from dataclasses import dataclass

import numpy as np

from drake_vic.control._afo_fast import AFOFastCore
from drake_vic.control._periodic_dmp_fast import PeriodicDMPFastCore
from drake_vic.control.afo_core import AFOConfig, AFOCore, PaperSelector, WindowReadout
from drake_vic.control.controller import ControllerConfig, controller_profile
from drake_vic.control.fast_paths import use_fast_path
from drake_vic.control.periodic_dmp_core import PeriodicDMPCore
from drake_vic.control.pose_math import quat_error_rotation_vector, rotation_to_quat
from drake_vic.sim.human import HumanConfig
from drake_vic.sim.operator import (
    HandSegment,
    hand_path_pose,
    hand_timing,
    segment_recording,
    segment_replace,
)

__all__ = ["OfflineResult", "batch_reference", "harmonic_family", "shape_error", "teach_offline"]

PERIOD_SOURCES = ("afo", "true")


@dataclass
class OfflineResult:
    """What :func:`teach_offline` measured (times from the hand's first stroke)."""

    period_source: str
    release_time: float  # s
    demonstrated_period: float  # mean of the last three cycles [s]
    period_at_release: float  # T_d [s]
    period_error: float  # relative, at the release [1]
    channel_changes: int  # changes of the selected channel after the first two periods
    channel: int  # the selected channel at the release
    shape_error_position: float  # RMS [m], at the best time shift
    shape_error_orientation: float  # RMS [rad], at that shift
    path_error_position: float  # RMS distance to the demonstrated path, time-free [m]
    t: np.ndarray  # s, every cycle
    period: np.ndarray  # T_d [s], every cycle
    selected_channel: np.ndarray  # every cycle

    def summary(self) -> dict:
        return {k: v for k, v in dataclasses.asdict(self).items()
                if not isinstance(v, np.ndarray)}  # fmt: skip


def _pose7(seg: HandSegment, tau: float, timing, recording) -> np.ndarray:
    p, R = hand_path_pose(seg, tau, timing=timing, recording=recording)
    return np.r_[p, rotation_to_quat(R)]


def shape_error(dmp_t: np.ndarray, dmp_pose: np.ndarray, dmp_period: float,
                seg: HandSegment, *, samples: int = 400) -> tuple[float, float]:
    """RMS position and orientation error of one DMP period against one period of the
    exact demonstrated path, at the best time shift: the DMP's samples ``dmp_pose`` (n, 7)
    at the times ``dmp_t`` (spanning one period ``dmp_period``) are mapped to the phase
    fraction ``u = (t - t_0) / dmp_period``, the demonstration to ``tau = u T + s``; the
    shift ``s`` minimising the position error wins (searched on ``samples`` shifts per
    period, then refined to 1/10 of that step)."""
    exact = segment_replace(seg, human=HumanConfig())  # the path meant, repeated exactly
    recording = _recording(exact)
    T = seg.period
    u = (dmp_t - dmp_t[0]) / dmp_period
    # the demonstration on a fine grid of one period, interpolated (periodic)
    grid = np.arange(4 * samples) * (T / (4 * samples))
    demo = np.array([_pose7(exact, tau, None, recording) for tau in grid])

    def demo_at(taus):
        f = (taus % T) / T * len(grid)
        i = np.floor(f).astype(int) % len(grid)
        j = (i + 1) % len(grid)
        w = (f - np.floor(f))[:, None]
        return demo[i] * (1 - w) + demo[j] * w

    def pos_rms(s):
        d = demo_at(u * T + s)[:, :3] - dmp_pose[:, :3]
        return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))

    shifts = np.arange(samples) * (T / samples)
    errors = [pos_rms(s) for s in shifts]
    best = shifts[int(np.argmin(errors))]
    fine = best + np.linspace(-1, 1, 21) * (T / samples)
    errors = [pos_rms(s) for s in fine]
    best = fine[int(np.argmin(errors))]
    demo_best = demo_at(u * T + best)
    angles = [np.linalg.norm(quat_error_rotation_vector(a[3:], b[3:]))
              for a, b in zip(demo_best, dmp_pose)]  # fmt: skip
    return min(errors), float(np.sqrt(np.mean(np.square(angles))))


def path_error_position(dmp_pose: np.ndarray, seg: HandSegment, samples: int = 2000) -> float:
    """RMS distance [m] of the DMP's positions ``dmp_pose`` (n, 7) to the exact
    demonstrated path (one period on ``samples`` points, a closed polyline): the shape in
    space alone, whatever the timing along it (a rest at a stroke end, say)."""
    from drake_vic.experiment.metrics import distance_to_polyline

    exact = segment_replace(seg, human=HumanConfig())
    recording = _recording(exact)
    taus = np.arange(samples + 1) * (seg.period / samples)
    path = np.array([_pose7(exact, tau, None, recording)[:3] for tau in taus])
    d = distance_to_polyline(np.asarray(dmp_pose)[:, :3], path)
    return float(np.sqrt(np.mean(d * d)))


def _recording(seg: HandSegment):
    if seg.shape != "recorded":
        return None
    return segment_recording(seg)


def teach_offline(seg: HandSegment, controller: ControllerConfig | None = None, *,
                  cycles: float | None = None, alone_cycles: float = 3.0,
                  period_source: str = "afo", time_step: float = 0.002) -> OfflineResult:
    """Feed the hand path of ``seg`` (from its first stroke, ``tau = 0``) for ``cycles``
    demonstrated periods (default ``seg.cycles``) with the learning factor 1, then run the
    DMP alone (learning factor 0) for ``alone_cycles`` of its periods; see the module."""
    if period_source not in PERIOD_SOURCES:
        raise ValueError(f"period_source = {period_source!r}: expected one of {PERIOD_SOURCES}")
    controller = controller_profile("default") if controller is None else controller
    cycles = seg.cycles if cycles is None else cycles
    if not cycles > 0:
        raise ValueError(f"cycles = {cycles!r}: expected > 0")
    seg = segment_replace(seg, cycles=float(cycles))
    timing = hand_timing(seg)
    recording = _recording(seg)
    if timing is None:
        cycle_periods = [seg.period] * int(math.floor(cycles + 1e-9))
        release = cycles * seg.period
    else:
        cycle_periods = timing.cycle_periods()
        release = timing.duration
    dmp_config = controller.dmp
    if period_source == "true":
        dmp_config = dataclasses.replace(dmp_config, phase_coupling=0.0)
    first = _pose7(seg, 0.0, timing, recording)
    dmp_class = PeriodicDMPFastCore if use_fast_path("PeriodicDMP") else PeriodicDMPCore
    afo_class = AFOFastCore if use_fast_path("AFO") else AFOCore
    dmp = dmp_class(initial_pose=first, config=dmp_config, time_step=time_step,
                    initial_period=seg.period if period_source == "true" else 4.0)  # fmt: skip
    afo = afo_class(controller.afo, time_step)
    xd, xa = dmp.initial_state(), afo.initial_state()
    n_teach = int(round(release / time_step))
    ts, periods, channels = [], [], []
    pose = first
    for k in range(n_teach):
        tau = k * time_step
        pose = _pose7(seg, tau, timing, recording)
        afo.update(xa, pose, 1.0)
        T_d, channel, _ = afo.selected(xa)
        if period_source == "afo":
            period = T_d
        elif timing is None:
            period = seg.period
        else:  # the hand's instantaneous period 1 / (dpsi/dtau) (a rest: max_period)
            rate = (timing(tau + time_step)[0] - timing(tau)[0]) / time_step
            period = 1.0 / rate if rate > 0.0 else dmp_config.max_period
        dmp.step(xd, pose, 1.0, period, out=xd,
                 demonstration_phase=afo.demonstration_phase(xa))  # fmt: skip
        ts.append(tau)
        periods.append(T_d)
        channels.append(channel)
    T_final = seg.period if period_source == "true" else float(afo.selected(xa)[0])
    # alone: learning factor 0, the period frozen; the last DMP period is compared
    n_alone = int(round(alone_cycles * T_final / time_step))
    n_last = int(round(T_final / time_step))
    last_t, last_pose = [], []
    for k in range(n_alone):
        dmp.step(xd, pose, 0.0, T_final, out=xd)
        if k >= n_alone - n_last:
            last_t.append((n_teach + k) * time_step)
            last_pose.append(dmp.pose_desired(xd))
    pos, rot = shape_error(np.array(last_t), np.array(last_pose), T_final, seg)
    path_error = path_error_position(np.array(last_pose), seg)
    t = np.array(ts)
    channels_a = np.array(channels)
    after = channels_a[t >= 2.0 * seg.period]
    changes = int(np.count_nonzero(np.diff(after))) if len(after) > 1 else 0
    demonstrated = float(np.mean(cycle_periods[-3:]))
    T_rel = float(periods[-1]) if period_source == "afo" else seg.period
    return OfflineResult(
        period_source=period_source, release_time=release, demonstrated_period=demonstrated,
        period_at_release=T_rel, period_error=T_rel / demonstrated - 1.0,
        channel_changes=changes, channel=int(channels_a[-1]),
        shape_error_position=pos, shape_error_orientation=rot,
        path_error_position=path_error,
        t=t, period=np.array(periods), selected_channel=channels_a)


def _segment_of(name_or_file: str, demonstration: int) -> HandSegment:
    from drake_vic.experiment.scenario import build_timeline, load_scenario

    timeline = build_timeline(load_scenario(name_or_file))
    return timeline.segments[demonstration]


def _copy(controller: ControllerConfig) -> ControllerConfig:
    return dataclasses.replace(controller, afo=dataclasses.replace(controller.afo),
                               dmp=dataclasses.replace(controller.dmp))  # fmt: skip


def _paper_selector_config(controller: ControllerConfig) -> ControllerConfig:
    """``controller`` with the paper's period selector ``eq:periodselector`` over the
    paper's omega range and the uncoupled DMP (the default profile before issue 14)."""
    c = _copy(controller)
    paper = AFOConfig()
    c.afo.selector = PaperSelector(readout=WindowReadout())  # the profile's window readout
    c.afo.omega_min, c.afo.omega_max = paper.omega_min, paper.omega_max
    c.dmp.phase_coupling = 0.0
    return c


def _changed(controller: ControllerConfig, section: str, **values) -> ControllerConfig:
    c = _copy(controller)
    for name, value in values.items():
        setattr(getattr(c, section), name, value)
    return c


VARIANTS = {
    # name: (description, controller from the profile's)
    "profile": ("the profile as shipped", lambda c: _copy(c)),
    "paper selector": ("eq:periodselector over the paper's omega range, uncoupled (the "
                       "default profile before issue 14)", _paper_selector_config),
    "uncoupled": ("the profile with the paper's uncoupled DMP phase (phase_coupling 0)",
                  lambda c: _changed(c, "dmp", phase_coupling=0.0)),
}


def table(scenarios: list[str], profile: str = "default", cycles: float | None = None) -> str:
    """A markdown table: per scenario and variant (:data:`VARIANTS`), the period error at
    the release, the channel changes after two periods and the learned shape error, with
    the true-period DMP as the reference (measured here, nothing cached)."""
    lines = ["| scenario | variant | period error at release | channel changes | shape error "
             "(mm / deg) | true period (mm / deg) | ratio | path error (mm; true) |",
             "|---|---|---|---|---|---|---|---|"]
    for name in scenarios:
        seg = _segment_of(name, 0)
        reference = teach_offline(seg, controller_profile(profile), cycles=cycles,
                                  period_source="true")  # fmt: skip
        for variant, (_, make) in VARIANTS.items():
            r = teach_offline(seg, make(controller_profile(profile)), cycles=cycles)
            lines.append(
                f"| {name} | {variant} | {100 * r.period_error:+.2f} % | {r.channel_changes} | "
                f"{1e3 * r.shape_error_position:.1f} / "
                f"{math.degrees(r.shape_error_orientation):.2f} | "
                f"{1e3 * reference.shape_error_position:.1f} / "
                f"{math.degrees(reference.shape_error_orientation):.2f} | "
                f"{r.shape_error_position / reference.shape_error_position:.2f} | "
                f"{1e3 * r.path_error_position:.1f}; {1e3 * reference.path_error_position:.1f} |")
    return "\n".join(lines)


class _RecordingDMP(PeriodicDMPCore):
    """The readable DMP core that also keeps each learned sample's kernels ``Psi(phi)`` and
    its target ``f_d`` (for :func:`batch_reference`)."""

    def initial_state(self) -> np.ndarray:
        self.rows, self.targets = [], []
        return super().initial_state()

    def _learn_sample(self, x, acceleration, zeta, omega, phi) -> None:
        from drake_vic.control.periodic_dmp_equations import (
            forcing_target, goal_error, periodic_kernels)

        L = self.layout  # f_d and Psi as the core's step computes them (the log's product
        # on a copy: the core's own step below moves it)
        e_g = goal_error(x[L.goal_position], x[L.goal_quaternion], x[L.filter_position],
                         x[L.filter_quaternion],
                         previous_product=L.view(x, "learning_goal_product").copy())
        self.targets.append(np.array(forcing_target(
            e_g, x[self._filter_twist], acceleration, omega, self.alpha, self.beta)))
        self.rows.append(periodic_kernels(phi - omega * self.filter_delay, self.centers,
                                          self.widths))  # fmt: skip
        super()._learn_sample(x, acceleration, zeta, omega, phi)


def batch_reference(seg: HandSegment, controller: ControllerConfig | None = None, *,
                    cycles: float = 2.0, time_step: float = 0.002) -> dict:
    """The incremental DMP against batch fits on the same data: the DMP (uncoupled, at the
    true period: the learning rule alone) fed ``cycles`` periods of the demonstration
    (``zeta = 1``, the RLS of ``eq:dmpupdate``), and the same samples' targets ``f_d`` at the
    same phases fitted at once with the same kernels and goal:

    * ``lwr``: each kernel's weighted mean ``w_i = sum_t Psi_i,t f_d,t / sum_t Psi_i,t``, the
      paper's per-kernel least squares over all the samples alike, as batch rhythmic DMPs
      fit it (e.g. pydmps); the RLS is the same sum with the weights ``lambda^(n-1-t)`` and
      the prior ``lambda^n / P(0)`` in the denominator (it remembers the last ~``dt / (1 -
      lambda)`` seconds most);
    * ``global``: ``W = argmin sum_t |Psi_t W / sum Psi_t - f_d,t|^2`` (the forcing term as
      a whole, numpy's lstsq: the best these kernels can do on the data).

    Each runs alone from the end of the teaching for 3 periods and its last period's shape
    error is taken as in :func:`teach_offline`. Returns the errors [m, rad] and the
    incremental one's ratio to each."""
    controller = controller_profile("default") if controller is None else controller
    seg = segment_replace(seg, cycles=float(cycles))
    timing = hand_timing(seg)
    recording = _recording(seg)
    config = dataclasses.replace(controller.dmp, phase_coupling=0.0)
    first = _pose7(seg, 0.0, timing, recording)
    dmp = _RecordingDMP(initial_pose=first, config=config, time_step=time_step,
                        initial_period=seg.period)  # fmt: skip
    x = dmp.initial_state()
    n_teach = int(round(cycles * seg.period / time_step))
    pose = first
    for k in range(n_teach):
        pose = _pose7(seg, k * time_step, timing, recording)
        dmp.step(x, pose, 1.0, seg.period, out=x)
    psi, f_d = np.array(dmp.rows), np.array(dmp.targets)  # (n, N), (n, 6)
    fits = {"lwr": (psi.T @ f_d / psi.sum(axis=0)[:, None]).T,
            "global": np.linalg.lstsq(psi / psi.sum(axis=1, keepdims=True), f_d,
                                      rcond=None)[0].T}  # fmt: skip

    def alone(state):
        n_alone = int(round(3.0 * seg.period / time_step))
        n_last = int(round(seg.period / time_step))
        t, poses = [], []
        for k in range(n_alone):
            dmp.step(state, pose, 0.0, seg.period, out=state)
            if k >= n_alone - n_last:
                t.append(k * time_step)
                poses.append(dmp.pose_desired(state))
        return shape_error(np.array(t), np.array(poses), seg.period, seg)

    result = {}
    for name, weights in fits.items():
        state = x.copy()
        dmp.layout.view(state, "weights")[:] = weights
        result[f"{name}_position"], result[f"{name}_orientation"] = alone(state)
    result["incremental_position"], result["incremental_orientation"] = alone(x)
    for name in fits:
        result[f"ratio_to_{name}"] = result["incremental_position"] / result[f"{name}_position"]
    return result


def harmonic_family(count: int, seed: int = 0, *, cycles: float = 10.0,
                    jitter: float = 0.0, profile: str = "default") -> list[dict]:
    """The demonstration phase on recorded-style motions of its own: ``count`` motions of
    :func:`~drake_vic.sim.make_recordings.harmonic_motion` (seeds ``seed ...``), periods
    drawn in [1.5, 12] s log-uniformly and sizes in [4, 20] cm, each taught ``cycles``
    periods (a human-like timing with ``jitter`` std per cycle if > 0) and learned twice:
    as built (the AFO's period and phase) and with the true phase; per motion the shape
    error of both [m, rad] and their ratio; and :func:`batch_reference` after two periods."""
    import tempfile
    from pathlib import Path

    from drake_vic.sim.make_recordings import harmonic_motion
    from drake_vic.sim.recordings import save_recording

    rng = np.random.default_rng(seed)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(count):
            period = float(math.exp(rng.uniform(math.log(1.5), math.log(12.0))))
            size = float(rng.uniform(0.04, 0.20))
            path = save_recording(Path(tmp) / f"harmonic-{seed + i}.npz",
                                  *harmonic_motion(seed + i, period, size))
            human = (HumanConfig(period_jitter=jitter, seed=seed + i) if jitter > 0
                     else HumanConfig())
            seg = HandSegment(shape="recorded", recording=str(path), period=period,
                              cycles=cycles, human=human)
            built = teach_offline(seg, controller_profile(profile), period_source="afo")
            true = teach_offline(seg, controller_profile(profile), period_source="true")
            batch = batch_reference(seg, controller_profile(profile))
            rows.append(dict(motion=seed + i, period=period, size=size,
                             two_periods_incremental=batch["incremental_position"],
                             two_periods_lwr=batch["lwr_position"],
                             two_periods_global=batch["global_position"],
                             period_error=built.period_error,
                             afo_position=built.shape_error_position,
                             afo_orientation=built.shape_error_orientation,
                             true_position=true.shape_error_position,
                             true_orientation=true.shape_error_orientation,
                             ratio=built.shape_error_position / true.shape_error_position))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("scenario", nargs="*", help="shipped scenario names or scenario files")
    parser.add_argument("--demonstration", type=int, default=0)
    parser.add_argument("--cycles", type=float, default=None,
                        help="taught periods (default: the demonstration's)")
    parser.add_argument("--profile", default="default")
    parser.add_argument("--uncoupled", action="store_true",
                        help="the paper's uncoupled DMP phase (phase_coupling 0)")
    parser.add_argument("--markdown", action="store_true",
                        help="a table of every variant (VARIANTS) for every scenario")
    parser.add_argument("--family", type=int, default=0, metavar="N",
                        help="instead of scenarios: N recorded-style motions of its own "
                             "(harmonic_family), seeds from --seed; one JSON line each")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jitter", type=float, default=0.0,
                        help="with --family: the hand's period jitter (std per cycle)")
    args = parser.parse_args(argv)
    if args.family:
        for row in harmonic_family(args.family, args.seed, jitter=args.jitter,
                                   cycles=args.cycles or 10.0, profile=args.profile):
            print(json.dumps(row), flush=True)
        return 0
    if args.markdown:
        print(table(args.scenario, args.profile, args.cycles))
        return 0
    controller = controller_profile(args.profile)
    if args.uncoupled:
        controller.dmp.phase_coupling = 0.0
    out = {}
    for name in args.scenario:
        seg = _segment_of(name, args.demonstration)
        rows = {source: teach_offline(seg, controller, cycles=args.cycles,
                                      period_source=source).summary()
                for source in PERIOD_SOURCES}  # fmt: skip
        rows["ratio"] = (rows["afo"]["shape_error_position"]
                         / rows["true"]["shape_error_position"])  # fmt: skip
        out[name] = rows
    json.dump(out, sys.stdout, indent=2)
    print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
