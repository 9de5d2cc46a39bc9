"""The desired pose while a held task resumes, and its way back to the learned motion (with
the regulator's option ``resume_quiet_time``; not in the paper).

While the :class:`~drake_vic.control.autonomy_regulator.AutonomyRegulator` resumes a held
task (its ``resuming`` output, ``autonomy_regulator_core``), the desired pose handed on is
held where the robot stood when the resume began, at rest, the orientation the measured one;
in contact (the F/T's normal force above :attr:`TaskResume.CONTACT_FORCE`) at the depth the
DMP's pose had below it along the TCP z, ``p_hold = p + d z_T`` with ``d = clip(z_T . (p_DMP
- p), 0, d_max)``: gamma rises on a robot that stiffens where it stands, with no error to
pull it by in the surface's plane and the press it had into the surface (the QP tracks the
contact force through ``K x~_z`` even at gamma 0: without it the sponge springs back, and
the motion ends the resume). ``d_max`` is the depth at which the held error halves the
bracket of ``eq:autonomyrate``, ``sqrt(1 / (2 nu_1 L_z))`` (2.4 cm in the default profile):
pressed deeper, gamma would not rise.

Once gamma reaches the regulator's ``RESUME_RETURN_GAMMA`` (0.9: stiff) the
pose goes back to the DMP's, and output ``back_on_task`` is 0 until it is there (the
regulator holds gamma below the takeover meanwhile: the way back is not the task), through
an offset from the DMP's pose, at that instant the held pose minus the DMP's::

    p_out = p_DMP + delta_p,   q_out = Exp(delta_r) q_DMP        (delta_r a rotation vector,
                                                                   base frame)
    delta_p = h n + delta_t     (n the DMP's TCP z axis, into the surface, when it starts)
    |delta_r| <- max(|delta_r| - w_back dt, 0)

each part shrinking along its own direction at a bounded speed (:attr:`TaskResume.BACK_SPEED`,
:attr:`TaskResume.BACK_ANGULAR_SPEED`), so the desired pose is continuous and the robot
walks back onto the learned motion, already running at its phase. The way back keeps clear
of the surfaces: it goes across (``delta_t``) at the higher of the two heights along ``n``,
so a robot above the DMP's pose (``h < 0``, pushed off the surface) first goes across and
then down, and one below it (``h > 0``, beside a raised surface) first up and then across;
a straight line would run the sponge into an edge between the two. The output twist is the
DMP's plus the offset's rate, ``v_out = v_DMP + d(delta_p)/dt`` and ``w_out = w_E + R_E
w_DMP`` (``E = Exp(delta_r)``, ``w_E = d(delta_r)/dt`` as ``delta_r`` keeps its axis), so
FDCC's damping and TankQP's booking see the rate of the pose they are given (the desired
twist itself steps from rest to the DMP's when the way back begins: the offset's speed is
bounded, not the robot's). A resume that ends while held (a person took the robot) goes back
the same way, compliant.

The task's period is held with it: what disturbed the robot also moved the oscillators (they
learn at ``zeta = (1 - gamma)^2``, near 1 once a push has handed the robot back). The
period the robot ran at alone (input ``period_estimate``, while gamma >= ``takeover_gamma``:
the timing follower's estimate, or the AFO's) is handed on in place of the AFO's ``period``,
from the resume's start until gamma next falls below the takeover level (a person took the
robot again); the timing follower, downstream, follows a person from it as from the AFO's.

The mode switches in this system's own update (its state), so that the held pose and the
offset change in the same cycle: the pose handed on never steps between two cycles.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_vic.config_util import ConfigError
from drake_vic.control.autonomy_regulator_core import RESUME_RETURN_GAMMA
from drake_vic.control.pose_math import (
    quat_error_rotation_vector,
    quat_exp,
    quat_multiply,
    quat_to_rotation,
)
from drake_vic.control.state_layout import StateLayout

__all__ = ["TaskResume", "shrink"]

_REACHED = 1e-9  # m (rad): a part of the offset this small is done (the rest is rounding)

LAYOUT = StateLayout(holding=(), hold=7, offset=6, normal=3, task_period=(), period_held=(),
                     resuming_before=())


def shrink(v: np.ndarray, step: float) -> np.ndarray:
    """``v`` shortened by ``step`` along its direction, at least to zero (a new array; zero
    within rounding of the step, ``_REACHED``)."""
    n = float(np.linalg.norm(v))
    if n <= step + _REACHED:
        return np.zeros_like(v)
    return v * ((n - step) / n)


class TaskResume(LeafSystem):
    """Holds the desired pose while a held task resumes, then leads it back (module
    docstring).

    .. pydrake_system::

        name: TaskResume
        input_ports:
        - pose_desired
        - twist_desired
        - pose_measured
        - resuming
        - autonomy
        - period
        - period_estimate
        - wrench_conditioned
        output_ports:
        - pose_desired_resumed
        - twist_desired_resumed
        - period_resumed
        - back_on_task

    ``pose_desired`` [7] and ``twist_desired`` [6], the DMP's, base frame; ``pose_measured``
    [7]; ``resuming`` [1] and ``autonomy`` [1], the regulator's (state outputs); ``period``
    [1], the AFO's, and ``period_estimate`` [1], the period the robot has (the timing
    follower's estimate, or the AFO's; read in the update only) [s]; ``wrench_conditioned``
    [6], FDCC's (TCP frame; read in the update only: no algebraic loop). Outputs the pose
    [7] and twist [6] handed on: the DMP's (plus the offset), or the held pose at rest;
    ``period_resumed`` [1], for the timing follower (or the DMP): the AFO's, or the task's
    while it is held (direct feedthrough of ``period``); ``back_on_task`` [1] (0 while the
    pose is held or on its way back; state). State (``LAYOUT``): ``holding`` (1 while the
    pose is held), ``hold`` (the held pose), ``offset`` (``delta_p, delta_r``), ``normal``
    (``n``), ``task_period`` (the period run at alone [s], NaN before), ``period_held`` (1
    while it is handed on), ``resuming_before`` (the last cycle's ``resuming``: a hold
    begins on its rise only).
    """

    BACK_SPEED = 0.05  # m/s, v_back: a few cm of offset in about a second
    BACK_ANGULAR_SPEED = 0.25  # rad/s, w_back
    CONTACT_FORCE = 1.0  # N, the normal force above which the robot presses on a surface

    def __init__(self, *, takeover_gamma: float = 0.95, max_hold_depth: float = 0.0236,
                 time_step: float = 0.002):
        super().__init__()
        if not takeover_gamma > RESUME_RETURN_GAMMA:
            raise ConfigError(f"takeover_gamma = {takeover_gamma!r}: expected > "
                              f"{RESUME_RETURN_GAMMA} (the way back's gamma)")
        self._d_max = float(max_hold_depth)
        self._takeover = float(takeover_gamma)
        self._return = RESUME_RETURN_GAMMA
        self._dt = float(time_step)
        self._pose_in = self.DeclareVectorInputPort("pose_desired", 7)
        self._twist_in = self.DeclareVectorInputPort("twist_desired", 6)
        self._measured_in = self.DeclareVectorInputPort("pose_measured", 7)
        self._resuming_in = self.DeclareVectorInputPort("resuming", 1)
        self._gamma_in = self.DeclareVectorInputPort("autonomy", 1)
        self._period_in = self.DeclareVectorInputPort("period", 1)
        self._estimate_in = self.DeclareVectorInputPort("period_estimate", 1)
        self._wrench_in = self.DeclareVectorInputPort("wrench_conditioned", 6)
        x0 = LAYOUT.zeros()
        x0[LAYOUT.hold] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        x0[LAYOUT.task_period] = np.nan
        self._state = self.DeclareDiscreteState(x0)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update)
        inputs = {self._pose_in.ticket(), self._twist_in.ticket(), self.xd_ticket()}
        self.DeclareVectorOutputPort("pose_desired_resumed", 7, self._calc_pose,
                                     prerequisites_of_calc=inputs)
        self.DeclareVectorOutputPort("twist_desired_resumed", 6, self._calc_twist,
                                     prerequisites_of_calc=inputs)
        # (the estimate is read in the update only: the follower's estimate may depend on
        # this output without an algebraic loop)
        self.DeclareVectorOutputPort("period_resumed", 1, self._calc_period,
                                     prerequisites_of_calc={self._period_in.ticket(),
                                                            self.xd_ticket()})
        self.DeclareVectorOutputPort("back_on_task", 1, self._calc_back,
                                     prerequisites_of_calc={self.xd_ticket()})

    def _update(self, context, discrete_state):
        """The mode from the regulator's ``resuming``; the offset set or shrunk; the task's
        period kept while alone, handed on from a resume until a person takes the robot."""
        x = context.get_discrete_state(self._state).value()
        new = discrete_state.get_mutable_vector(self._state).get_mutable_value()
        resuming = self._resuming_in.Eval(context)[0] == 1.0
        if x[LAYOUT.holding] == 0.0 and not resuming:
            if self._gamma_in.Eval(context)[0] < self._takeover:
                new[LAYOUT.period_held] = 0.0  # (a person has the robot, or nobody runs it)
            elif x[LAYOUT.period_held] == 0.0:  # alone: the period it runs at
                period = self._estimate_in.Eval(context)[0]
                if math.isfinite(period) and period > 0.0:
                    new[LAYOUT.task_period] = period
        gamma = self._gamma_in.Eval(context)[0]
        new[LAYOUT.resuming_before] = float(resuming)
        if resuming and x[LAYOUT.resuming_before] == 0.0:  # a resume begins: hold it here
            measured = self._measured_in.Eval(context)
            pose = self._pose_in.Eval(context)
            n = float(np.linalg.norm(measured[3:7]))
            if np.isfinite(measured).all() and np.isfinite(pose).all() and n > 1e-9:
                hold = measured.copy()
                f_n = -self._wrench_in.Eval(context)[2]  # (NaN: no reading, no contact)
                if f_n > self.CONTACT_FORCE:  # the press kept
                    z_T = quat_to_rotation(measured[3:7] / n)[:, 2]
                    d = min(max(float(z_T @ (pose[:3] - measured[:3])), 0.0), self._d_max)
                    hold[:3] += d * z_T
                new[LAYOUT.holding] = 1.0
                new[LAYOUT.hold] = hold
                new[LAYOUT.offset] = 0.0
                new[LAYOUT.period_held] = float(math.isfinite(x[LAYOUT.task_period]))
            return
        if x[LAYOUT.holding] == 1.0 and (gamma >= self._return or not resuming):
            new[LAYOUT.holding] = 0.0  # stiff: back to the DMP's; or a person took it
            pose = self._pose_in.Eval(context)
            offset = np.zeros(6)
            n = float(np.linalg.norm(pose[3:7]))
            if np.isfinite(pose).all() and n > 1e-9:  # the way back (also a person's)
                hold = x[LAYOUT.hold]
                offset[:3] = hold[:3] - pose[:3]
                offset[3:] = quat_error_rotation_vector(hold[3:7], pose[3:7])
                new[LAYOUT.normal] = quat_to_rotation(pose[3:7] / n)[:, 2]
            new[LAYOUT.offset] = offset
            return
        if x[LAYOUT.holding] == 0.0:
            new[LAYOUT.offset] = self._shrunk(x[LAYOUT.offset], x[LAYOUT.normal])

    def _shrunk(self, offset: np.ndarray, normal: np.ndarray) -> np.ndarray:
        """The offset one cycle on: across at the higher height first, or up first."""
        step = self.BACK_SPEED * self._dt
        h = float(offset[:3] @ normal)
        across = offset[:3] - h * normal
        far = float(np.linalg.norm(across)) > _REACHED
        if h < -_REACHED and far:  # above the DMP's pose: across first, then down
            position = h * normal + shrink(across, step)
        elif h > _REACHED:  # below it: up first, then across
            up = h - step
            position = (up if up > _REACHED else 0.0) * normal + across
        elif far:  # (the height done: its rounding dropped)
            position = shrink(across, step)
        else:  # across done: the height
            position = shrink(offset[:3], step)
        return np.concatenate((position,
                               shrink(offset[3:], self.BACK_ANGULAR_SPEED * self._dt)))

    def _calc_pose(self, context, output):
        """The held pose, or the DMP's plus the offset."""
        x = context.get_discrete_state(self._state).value()
        if x[LAYOUT.holding] == 1.0:
            output.SetFromVector(x[LAYOUT.hold])
            return
        pose = self._pose_in.Eval(context).copy()
        offset = x[LAYOUT.offset]
        if offset.any():
            pose[:3] += offset[:3]
            pose[3:7] = quat_multiply(quat_exp(0.5 * offset[3:]), pose[3:7])
        output.SetFromVector(pose)

    def _calc_period(self, context, output):
        """The task's period while it is held, else the input ``period``."""
        x = context.get_discrete_state(self._state).value()
        if x[LAYOUT.period_held] == 1.0:
            output.SetAtIndex(0, x[LAYOUT.task_period])
        else:
            output.SetFromVector(self._period_in.Eval(context))

    def _calc_back(self, context, output):
        """0 while the pose is held or on its way back, else 1."""
        x = context.get_discrete_state(self._state).value()
        output.SetAtIndex(0, float(x[LAYOUT.holding] == 0.0 and not x[LAYOUT.offset].any()))

    def _calc_twist(self, context, output):
        """At rest while held; else the DMP's plus the offset's rate."""
        x = context.get_discrete_state(self._state).value()
        if x[LAYOUT.holding] == 1.0:
            output.SetFromVector(np.zeros(6))
            return
        twist = self._twist_in.Eval(context).copy()
        offset = x[LAYOUT.offset]
        if offset.any():
            rate = (self._shrunk(offset, x[LAYOUT.normal]) - offset) / self._dt
            twist[:3] += rate[:3]
            twist[3:] = rate[3:] + quat_to_rotation(quat_exp(0.5 * offset[3:])) @ twist[3:]
        output.SetFromVector(twist)
