"""Timing follower (a remedy of the ``default`` profile, not in the paper): while the robot
runs alone and a person still guides it with their own timing, the period the DMP runs at
follows the person's, so the robot keeps its autonomy and takes their latest timing.

Why: once autonomous (``gamma = 1``) the paper freezes learning (``zeta = (1 - gamma)^2 =
0``), so the period the robot runs at is the one it took over with. A person who keeps
guiding with a drifting timing pulls the stiff robot ahead of (or holds it behind) its
desired pose, the disagreement grows every cycle, and either the person gives up and lets go
of a robot running at their old timing, or the error takes the autonomy away shortly before
the release and the robot is left compliant (measured: ``docs/design/keeps_going.md``).
The person's timing shows where the robot is stiff: as the measured pose ahead of or behind
the desired one along the desired motion.

The maths, per control cycle ``dt``, with the measured pose ``(p, q)``, the DMP's desired
pose ``(p_d, q_d)`` and twist ``(v_d, w_d)`` (base frame), ``c`` =
``pose_math.ORIENTATION_LENGTH`` (a rotation of 1 rad counts as ``c`` metres, as wherever the
project weighs a pose's change as one number) and the task period ``T`` (the AFO's):

* the lead of the measured pose over the desired one, as a time [s] along the motion,
  ``l = (e_p . v_d + c^2 e_r . w_d) / (|v_d|^2 + c^2 |w_d|^2 + v_0^2)``,
  ``e_p = p - p_d``, ``e_r = 2 Log(q conj(q_d))`` (the rotation vector) (the ``timing_tolerance_speed`` of the
  autonomy regulator's form, ``v_0 = min_speed``), and its fraction of a period ``l / T``;
* while the robot runs alone (``gamma >= min_autonomy``), the low-passed lead
  ``lbar += (1 - exp(-dt / tau)) (l / T - lbar)`` (``tau = lead_time_constant`` periods) and,
  once alone for ``settle_periods`` (the lag the takeover leaves, the timing the person had
  while teaching, which the regulator tolerated, settles first: a figure-eight taken over
  70 ms behind read 3 % slow without it), beyond a deadband ``delta``
  (``u = sign(lbar) max(|lbar| - delta, 0)``), a
  proportional-integral loop on the rate the period runs at:
  ``ds/dt = k_i u / T``, ``rate = 1 + s + k_p u`` within ``1 +- max_rate_change``, and the
  period handed to the DMP ``T / rate``; below ``min_autonomy`` (a person teaches or took
  the autonomy back: learning follows their timing) ``s`` and ``lbar`` are reset, the
  period passes through.

A phase-locked loop on the person's lead: the integral takes their frequency, the
proportional term damps the loop; without a hand the lead is ~0 (the friction lead keeps the
sliding lag off it) and the rate holds. The deadband and the low-pass (a fraction of a
period) keep a short push and the tracking noise out of it. The period the robot runs at,
``period_followed``, is the period it has alone.
"""

from __future__ import annotations

import dataclasses
import math

from pydrake.systems.framework import LeafSystem

from drake_vic.config_util import ConfigError, require_in_range, require_nonnegative, require_positive
from drake_vic.control.pose_math import ORIENTATION_LENGTH, quat_error_rotation_vector

__all__ = ["TimingFollower", "TimingFollowerConfig", "lead_time"]


@dataclasses.dataclass
class TimingFollowerConfig:
    """Parameters of :class:`TimingFollower` (``enabled = False``: the paper's method)."""

    enabled: bool = False
    proportional_gain: float = 10.0  # k_p, rate per period of lead [1]
    integral_gain: float = 6.0  # k_i, rate per period of lead per period [1]
    deadband: float = 0.005  # delta, periods of lead
    lead_time_constant: float = 0.25  # tau, periods
    max_rate_change: float = 0.25  # the rate within 1 +- this [1]
    min_speed: float = 0.01  # v_0 [m/s]
    min_autonomy: float = 0.95  # gamma at or above which the robot runs alone
    settle_periods: float = 0.5  # alone this long before the loop acts [periods]

    def validate(self) -> None:
        require_nonnegative("proportional_gain", self.proportional_gain)
        require_nonnegative("integral_gain", self.integral_gain)
        require_nonnegative("deadband", self.deadband)
        require_positive("lead_time_constant", self.lead_time_constant)
        require_in_range("max_rate_change", self.max_rate_change, 0.0, 0.5)
        require_positive("min_speed", self.min_speed)
        require_in_range("min_autonomy", self.min_autonomy, 0.0, 1.0)
        require_nonnegative("settle_periods", self.settle_periods)


def lead_time(pose_measured, pose_desired, twist_desired, min_speed: float,
              rotation_lever: float = ORIENTATION_LENGTH) -> float:
    """``l`` [s]: how far the measured pose is ahead of the desired one along the desired
    motion, ``(e_p . v_d + c^2 e_r . w_d) / (|v_d|^2 + c^2 |w_d|^2 + v_0^2)``."""
    p, pd, v = pose_measured[:3], pose_desired[:3], twist_desired[:3]
    w = twist_desired[3:6]
    c2 = rotation_lever * rotation_lever
    er = quat_error_rotation_vector(tuple(pose_measured[3:7]), tuple(pose_desired[3:7]))
    num = sum((a - b) * vi for a, b, vi in zip(p, pd, v)) + c2 * sum(
        e * wi for e, wi in zip(er, w))
    den = sum(vi * vi for vi in v) + c2 * sum(wi * wi for wi in w) + min_speed * min_speed
    return num / den


class TimingFollower(LeafSystem):
    """The period the DMP runs at, following a person who keeps guiding the robot alone.

    .. pydrake_system::

        name: TimingFollower
        input_ports:
        - period
        - pose_measured
        - pose_desired
        - twist_desired
        - autonomy
        output_ports:
        - period_followed
        - period_estimate
        - timing_rate

    ``period`` [1] the AFO's task period [s]; ``pose_measured``, ``pose_desired`` [7] (the
    DMP's) ``(p m, q_wxyz)``, ``twist_desired`` [6] ``(v m/s, w rad/s)``, base frame;
    ``autonomy`` [1] gamma. Outputs ``period_followed`` [1] ``T / rate``, the period the DMP
    runs at (direct feedthrough of ``period``; the rate from state), ``period_estimate`` [1]
    ``T / (1 + s)``, the person's period as the loop has it (without the proportional
    term, which corrects the phase), and ``timing_rate`` [1] (state). State: ``s``,
    ``lbar``, the rate, the time alone.
    """

    def __init__(self, config: TimingFollowerConfig | None = None, time_step: float = 0.002):
        super().__init__()
        config = TimingFollowerConfig() if config is None else dataclasses.replace(config)
        config.validate()
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise ConfigError(f"time_step = {time_step!r}: expected > 0 (s)")
        self.config = config
        self._dt = float(time_step)
        self._period = self.DeclareVectorInputPort("period", 1)
        self._pose_measured = self.DeclareVectorInputPort("pose_measured", 7)
        self._pose_desired = self.DeclareVectorInputPort("pose_desired", 7)
        self._twist_desired = self.DeclareVectorInputPort("twist_desired", 6)
        self._gamma = self.DeclareVectorInputPort("autonomy", 1)
        self._state = self.DeclareDiscreteState([0.0, 0.0, 1.0, 0.0])  # s, lbar, rate, t_alone
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update)
        self.DeclareVectorOutputPort(
            "period_followed", 1, self._calc_period,
            prerequisites_of_calc={self._period.ticket(), self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "period_estimate", 1, self._calc_estimate,
            prerequisites_of_calc={self._period.ticket(), self.xd_ticket()})
        self.DeclareVectorOutputPort(
            "timing_rate", 1, self._calc_rate, prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        cfg = self.config
        x = discrete_state.get_mutable_vector(self._state)
        gamma = self._gamma.Eval(context)[0]
        T = self._period.Eval(context)[0]
        if not (gamma >= cfg.min_autonomy and math.isfinite(T) and T > 0.0):
            x.SetFromVector([0.0, 0.0, 1.0, 0.0])  # a person teaches: their timing is learned
            return
        pm = self._pose_measured.Eval(context).tolist()
        pd = self._pose_desired.Eval(context).tolist()
        td = self._twist_desired.Eval(context).tolist()
        if not math.isfinite(sum(pm) + sum(pd) + sum(td)):
            return  # held
        s, lbar, rate, alone = x.value().tolist()
        lead = lead_time(pm, pd, td, cfg.min_speed) / T
        lbar += (1.0 - math.exp(-self._dt / (cfg.lead_time_constant * T))) * (lead - lbar)
        alone += self._dt
        if alone < cfg.settle_periods * T:  # the takeover's own lag settles first
            x.SetFromVector([s, lbar, rate, alone])
            return
        u = math.copysign(max(abs(lbar) - cfg.deadband, 0.0), lbar)
        m = cfg.max_rate_change
        s = min(max(s + self._dt * cfg.integral_gain * u / T, -m), m)
        rate = min(max(1.0 + s + cfg.proportional_gain * u, 1.0 - m), 1.0 + m)
        x.SetFromVector([s, lbar, rate, alone])

    def _calc_period(self, context, output):
        rate = context.get_discrete_state(self._state).value()[2]
        output.SetAtIndex(0, self._period.Eval(context)[0] / rate)

    def _calc_estimate(self, context, output):
        s = context.get_discrete_state(self._state).value()[0]
        output.SetAtIndex(0, self._period.Eval(context)[0] / (1.0 + s))

    def _calc_rate(self, context, output):
        output.SetAtIndex(0, context.get_discrete_state(self._state).value()[2])
