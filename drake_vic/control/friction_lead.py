"""Friction lead (a remedy of the ``default`` profile, not in the paper): the desired pose
handed to TankQP and FDCC is moved ahead along the desired motion by the spring stretch
that the sliding friction needs, so the executed motion is the learned one.

Why: an impedance sliding the sponge at a steady speed lags the desired pose by the friction
force over the stiffness, ``f_t / K``; the paper's remedy (a larger ``K_am``) stiffens the
robot everywhere for one friction (the measurement: ``docs/design/friction_lead.md``).

The maths, per control cycle, with the desired TCP frame ``D`` (``R_BD`` from the desired pose;
the F/T wrench is in the measured TCP frame, within a degree or two of ``D``, taken as ``D``):

* the friction force along the desired motion (speed ``s = |v_des|``),
  ``f_t = -(R_BD f_T) . v_des / s``: the F/T force is what the environment applies to the
  tool, so sliding friction makes it positive; the contact's normal force is perpendicular to
  a motion along the surface, so it does not count, even with the tool tilted (a desired
  velocity ``v_n`` into the surface would count ``N v_n / s`` of it);
* while the robot runs alone (``gamma >= min_autonomy``, the takeover level: a person's hand
  pulls on the tool too, and a grasp takes gamma below it within a fraction of a second) and
  slides (``s > min_speed``), the estimate follows it,
  ``f_hat += (1 - exp(-dt / time_constant)) (clip(f_t, 0, max_force) - f_hat)``; else it is held;
* the force to lead by, ``F_D = R_BD^T v_des gamma f_hat / sqrt(s^2 + min_speed^2)``
  (``gamma f_hat`` along the motion at speed, fading to 0 as the motion stops at a stroke's
  end), and the lead ``delta_D = (F_D,x / K_am,x, F_D,y / K_am,y, 0)`` (the autonomous
  stiffness; nothing along the tool's z, where the QP tracks the contact force): at most
  ``max_force / K_am``;
* the output pose ``p + R_BD delta_D`` (the orientation unchanged), and the output twist the
  desired one plus the lead's rate, ``(delta_B(t) - delta_B(t - dt)) / dt``, so that FDCC's
  damping and TankQP's booking see the rate of the pose they are given (state: the lead of
  the previous cycle).

``gamma`` fades the lead in and out with the autonomy: at ``gamma = 1`` it is ``f_hat / K_am``;
while the stiffness is lower (``K_des`` grows like ``gamma^2``) the force it adds, ``K
delta``, is smaller still; a robot handed back to a person (``gamma -> 0``) has none.
Passivity: TankQP books ``K x~`` and ``D dx~`` against this pose and twist, as for the press
offset. The estimate starts at 0: the first second or two alone lag as without it. A
non-finite pose, twist or gamma holds the state and passes the pose and twist through (FDCC
holds its command on them anyway; the next finite cycle's rate is taken against the last
finite cycle's lead); a non-finite F/T reading holds ``f_hat`` only.
"""

from __future__ import annotations

import dataclasses
import math

from pydrake.systems.framework import LeafSystem

from drake_vic.config_util import ConfigError, require_in_range, require_positive
from drake_vic.control.pose_math import quat_to_rotation_rows

__all__ = ["FrictionLead", "FrictionLeadConfig", "friction_along_motion", "lead_offset"]


@dataclasses.dataclass
class FrictionLeadConfig:
    """Parameters of :class:`FrictionLead` (``enabled = False``: the paper's method)."""

    enabled: bool = False
    time_constant: float = 1.0  # s, of the friction estimate f_hat
    min_speed: float = 0.01  # m/s, sliding above it; also the lead's fade speed
    min_autonomy: float = 0.95  # gamma at or above which the robot counts as running alone
    max_force: float = 5.0  # N, the estimate's bound (so the lead's: max_force / K_am)

    def validate(self) -> None:
        require_positive("time_constant", self.time_constant)
        require_positive("min_speed", self.min_speed)
        require_in_range("min_autonomy", self.min_autonomy, 0.0, 1.0)
        require_positive("max_force", self.max_force)


def _rotation_rows(pose_desired) -> tuple:
    """``R_BD`` (three rows) of the desired pose's quaternion (normalised here)."""
    w, x, y, z = (float(c) for c in pose_desired[3:7])
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not n > 1e-9:
        raise ValueError(f"pose_desired = {list(pose_desired)!r}: a zero quaternion")
    return quat_to_rotation_rows(w / n, x / n, y / n, z / n)


def friction_along_motion(pose_desired, twist_desired, force_T) -> tuple[float, float]:
    """``(f_t, s)``: the friction force along the desired motion [N] (positive against it)
    from the F/T force ``force_T`` (3, TCP frame, applied to the tool), and the desired speed
    ``s`` [m/s]. In 3-D, ``f_t = -(R_BD f_T) . v_des / s``: the contact's normal force is
    perpendicular to a motion along the surface, so a tilted tool does not count it."""
    v = [float(c) for c in twist_desired[:3]]
    s = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if s == 0.0:
        return 0.0, 0.0
    R = _rotation_rows(pose_desired)
    f = [float(c) for c in force_T[:3]]
    f_B = [R[i][0] * f[0] + R[i][1] * f[1] + R[i][2] * f[2] for i in range(3)]
    return -(f_B[0] * v[0] + f_B[1] * v[1] + f_B[2] * v[2]) / s, s


def lead_offset(pose_desired, twist_desired, gamma: float, f_hat: float,
                K_am_xy, min_speed: float) -> tuple[float, float, float]:
    """``R_BD delta_D`` [m] (base frame): the lead of the module docstring."""
    v = [float(c) for c in twist_desired[:3]]
    speed_sq = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + min_speed * min_speed
    if speed_sq == 0.0:
        return 0.0, 0.0, 0.0
    R = _rotation_rows(pose_desired)
    # F_D = R_BD^T (gamma f_hat v / sqrt(s^2 + v0^2)): the force to lead by, in D
    scale = gamma * f_hat / math.sqrt(speed_sq)
    dx = scale * (R[0][0] * v[0] + R[1][0] * v[1] + R[2][0] * v[2]) / K_am_xy[0]
    dy = scale * (R[0][1] * v[0] + R[1][1] * v[1] + R[2][1] * v[2]) / K_am_xy[1]
    return tuple(R[i][0] * dx + R[i][1] * dy for i in range(3))


class FrictionLead(LeafSystem):
    """Moves the desired pose ahead along the desired motion by up to ``gamma f_hat / K_am``
    (fading as the motion stops at a stroke's end).

    .. pydrake_system::

        name: FrictionLead
        input_ports:
        - pose_desired
        - twist_desired
        - autonomy
        - wrench_conditioned
        output_ports:
        - pose_desired_led
        - twist_desired_led
        - friction_estimate

    ``pose_desired`` [7]: the desired TCP pose ``(p m, q_wxyz)`` (the DMP's, or the press
    offset's), and ``twist_desired`` [6]: the DMP's twist ``(v m/s, w rad/s)``, base frame. ``autonomy`` [1]:
    gamma. ``wrench_conditioned`` [6]: the F/T wrench at the TCP in the TCP frame
    ``(f N, tau N m)``, what the environment applies to the tool, tared and filtered (FDCC's
    output of that name). Outputs ``pose_desired_led`` [7] and ``twist_desired_led`` [6],
    base frame; ``friction_estimate`` [1] ``f_hat`` [N] (from state). The discrete state is
    ``f_hat`` and the lead of the previous cycle ``delta_B`` [3] (m, base frame), updated every
    ``time_step``. The led pose and twist are the pose, twist and gamma inputs' (direct
    feedthrough; upstream they are state outputs) and the state's; they do not depend on the
    wrench, so there is no algebraic loop with FDCC.
    """

    def __init__(self, *, K_am_xy, config: FrictionLeadConfig | None = None,
                 time_step: float = 0.002):
        super().__init__()
        config = FrictionLeadConfig() if config is None else dataclasses.replace(config)
        config.validate()
        K_am_xy = [float(k) for k in K_am_xy]
        if len(K_am_xy) != 2 or not all(math.isfinite(k) and k > 0.0 for k in K_am_xy):
            raise ConfigError(f"K_am_xy = {K_am_xy!r}: expected two stiffnesses > 0 (N/m)")
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise ConfigError(f"time_step = {time_step!r}: expected > 0 (s)")
        self.config = config
        self._K_am_xy = K_am_xy
        self._dt = float(time_step)
        self._gain = 1.0 - math.exp(-time_step / config.time_constant)
        self._pose_input = self.DeclareVectorInputPort("pose_desired", 7)
        self._twist_input = self.DeclareVectorInputPort("twist_desired", 6)
        self._gamma_input = self.DeclareVectorInputPort("autonomy", 1)
        self._wrench_input = self.DeclareVectorInputPort("wrench_conditioned", 6)
        self._f_hat_index = self.DeclareDiscreteState(1)  # f_hat [N], 0 at the start
        self._lead_index = self.DeclareDiscreteState(3)  # delta_B of the previous cycle [m]
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update)
        inputs = {self._pose_input.ticket(), self._twist_input.ticket(),
                  self._gamma_input.ticket(), self.xd_ticket()}
        self.DeclareVectorOutputPort("pose_desired_led", 7, self._calc_pose,
                                     prerequisites_of_calc=inputs)
        self.DeclareVectorOutputPort("twist_desired_led", 6, self._calc_twist,
                                     prerequisites_of_calc=inputs)
        self.DeclareStateOutputPort("friction_estimate", self._f_hat_index)

    def _lead(self, context):
        """``(pose, twist, delta_B)`` of the inputs and the state's ``f_hat``; ``delta_B`` is
        ``None`` for a non-finite input (the pose and twist pass through)."""
        pose = self._pose_input.Eval(context).tolist()
        twist = self._twist_input.Eval(context).tolist()
        f_hat = context.get_discrete_state(self._f_hat_index).value().tolist()[0]
        gamma = self._gamma_input.Eval(context).tolist()[0]
        if not (math.isfinite(sum(pose) + sum(twist) + gamma)
                and math.fsum(c * c for c in pose[3:7]) > 1e-18):
            return pose, twist, None
        if f_hat == 0.0:
            return pose, twist, (0.0, 0.0, 0.0)
        return pose, twist, lead_offset(pose, twist, min(max(gamma, 0.0), 1.0), f_hat,
                                        self._K_am_xy, self.config.min_speed)

    def _update(self, context, discrete_state):
        """Keep this cycle's lead; ``f_hat`` follows the friction along the motion while the
        robot runs alone and slides."""
        cfg = self.config
        pose, twist, lead = self._lead(context)
        if lead is None:
            return  # a non-finite input: held
        discrete_state.get_mutable_vector(self._lead_index).SetFromVector(lead)
        gamma = self._gamma_input.Eval(context).tolist()[0]
        if not gamma >= cfg.min_autonomy:
            return  # a person teaching or grasping (their hand pulls on the tool too): held
        force = self._wrench_input.Eval(context).tolist()[:3]
        if not math.isfinite(sum(force)):
            return  # no reading: held
        f_t, s = friction_along_motion(pose, twist, force)
        if s <= cfg.min_speed:
            return  # not sliding (a stroke's end): held
        f_hat = discrete_state.get_mutable_vector(self._f_hat_index)
        f_hat[0] += self._gain * (min(max(f_t, 0.0), cfg.max_force) - f_hat[0])

    def _calc_pose(self, context, output):
        """The desired pose moved by the lead."""
        pose, _, lead = self._lead(context)
        if lead is not None:
            pose[0] += lead[0]
            pose[1] += lead[1]
            pose[2] += lead[2]
        output.get_mutable_value()[:] = pose

    def _calc_twist(self, context, output):
        """The desired twist plus the lead's rate since the previous cycle."""
        _, twist, lead = self._lead(context)
        if lead is not None:
            before = context.get_discrete_state(self._lead_index).value().tolist()
            for i in range(3):
                twist[i] += (lead[i] - before[i]) / self._dt
        output.get_mutable_value()[:] = twist
