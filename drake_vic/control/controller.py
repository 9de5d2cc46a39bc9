"""The controller of paper Fig. 1 as one unit: its configuration (the two profiles) and
:func:`add_controller`, which adds the five systems to a builder and wires them to the ports
a UR5e cell offers (the simulated station of :mod:`drake_vic.sim.station`, or a real arm's
driver). Nothing here knows of the simulation.

::

    pose_measured ──► PeriodicDMP, AFO, AutonomyRegulator, TankQP, FDCC
    PeriodicDMP.pose_desired ─► AutonomyRegulator; (PressOffset, FrictionLead) ─► TankQP, FDCC
    AFO.period, AFO.demonstration_phase ─► PeriodicDMP
    AutonomyRegulator.learning_factor ─► PeriodicDMP, AFO
    AutonomyRegulator.autonomy ─► TankQP, FDCC   TankQP.tank_power ─► AutonomyRegulator
    TankQP.stiffness, damping ─► FDCC        wrench_measured, joints ─► FDCC
    FDCC.joint_position_command ─► the arm
"""

# No ``from __future__ import annotations``: yaml_load_typed needs ControllerConfig's real
# field types (it is a section of a scenario file).

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import DiagramBuilder, LeafSystem, OutputPort

from drake_vic.config_util import ConfigError, require_in_range
from drake_vic.control.afo import AFO
from drake_vic.control.afo_core import AFOConfig, FundamentalSelector
from drake_vic.control.autonomy_regulator import AutonomyRegulator
from drake_vic.control.autonomy_regulator_core import AutonomyConfig
from drake_vic.control.fdcc import FDCC
from drake_vic.control.fdcc_core import FDCCConfig
from drake_vic.control.timing_follower import TimingFollower, TimingFollowerConfig
from drake_vic.control.friction_lead import FrictionLead, FrictionLeadConfig
from drake_vic.control.periodic_dmp import PeriodicDMP
from drake_vic.control.periodic_dmp_core import DMPConfig
from drake_vic.control.tank_qp import TankQP
from drake_vic.control.tank_qp_core import TankQPConfig
from drake_vic.control.task_recall import TaskRecall
from drake_vic.control.task_resume import TaskResume

__all__ = [
    "PROFILES",
    "ControllerConfig",
    "ControllerSystems",
    "PressOffset",
    "add_controller",
    "controller_profile",
]

PROFILES = ("default", "paper")


@dataclass
class ControllerConfig:
    """The five systems' configurations, plus the optional remedies (off in ``paper``)."""

    dmp: DMPConfig = field(default_factory=DMPConfig)
    afo: AFOConfig = field(default_factory=AFOConfig)
    autonomy: AutonomyConfig = field(default_factory=AutonomyConfig)
    tank: TankQPConfig = field(default_factory=TankQPConfig)
    fdcc: FDCCConfig = field(default_factory=FDCCConfig)
    # Remedy for the contact force while alone (PressOffset): the desired pose handed to
    # TankQP and FDCC pressed gamma * d along the desired TCP z (into the surface), the
    # depth d starting at press_offset and following the force error at press_force_gain
    # (0: fixed), within [0, press_depth_max]. Both 0 = the paper's method.
    press_offset: float = 0.0  # m, d_0
    press_force_gain: float = 0.0  # m/(N s), k_f
    press_depth_max: float = 0.05  # m, d_max
    # Remedy for the lag behind sliding friction (friction_lead.py): the desired pose handed
    # to TankQP and FDCC moved ahead along the desired motion by gamma f_hat / K_am, f_hat
    # the friction measured while the robot slides alone. Off = the paper's method.
    friction_lead: FrictionLeadConfig = field(default_factory=FrictionLeadConfig)
    # Remedy for a person who keeps guiding after the takeover (timing_follower.py): the
    # period the DMP runs at follows the person's lead while the robot runs alone. Off = the
    # paper's method.
    timing_follower: TimingFollowerConfig = field(default_factory=TimingFollowerConfig)

    def validate(self) -> None:
        for name in ("dmp", "afo", "autonomy", "tank", "fdcc", "friction_lead",
                     "timing_follower"):
            try:
                getattr(self, name).validate()
            except ConfigError as e:  # name the section: controller.tank.K_min ...
                raise ConfigError(f"controller.{name}.{e}") from None
        if self.timing_follower.enabled and not self.friction_lead.enabled:
            # without the lead the sliding lag f_t / K reads as a person's lead behind the
            # motion, and the follower would slow the robot down (by up to max_rate_change)
            raise ConfigError(
                "controller.timing_follower.enabled = true: needs "
                "controller.friction_lead.enabled = true (the friction lead keeps the "
                "sliding lag off the lead it follows)")
        require_in_range("controller.press_offset", self.press_offset, 0.0, 0.05)
        require_in_range("controller.press_force_gain", self.press_force_gain, 0.0, 0.05)
        require_in_range("controller.press_depth_max", self.press_depth_max,
                         self.press_offset, 0.1)


def controller_profile(name: str) -> ControllerConfig:
    """``paper``: exactly the paper's Sec. III-A values; ``default``: tuned (README lists
    every change from the paper and its reason)."""
    if name not in PROFILES:
        raise ConfigError(f"profile = {name!r}: expected one of {PROFILES}")
    config = ControllerConfig()
    if name == "paper":
        return config
    return _tune_default(config)


def _tune_default(config: ControllerConfig) -> ControllerConfig:
    """The tuned profile. Each change is listed, with its reason, in the README."""
    # gamma waits for the DMP to converge: the error term turns gamma_r negative above
    # ~1.5 cm of error instead of ~4.7 cm (design notes, prototype findings)
    config.autonomy.nu1 = 4500.0
    # a person who grasps the autonomous robot and holds it still must take the autonomy
    # away: the motion sigmoid gates only the rise of gamma (autonomy_regulator_core.py)
    config.autonomy.motion_gate_rise_only = True
    # the simulated hand (400 N/m, 40 N at most) pumps ~0.3-0.5 W into the tank when it
    # grasps the autonomous robot, under the paper's 0.8 W; autonomous wiping stays < 0.05 W
    config.autonomy.xi_min = 0.2
    # an unconverged oscillator with a large variance must not win the period selection,
    # and small motions must converge in a few periods (docs/design/afo.md)
    config.afo.selector_guard = True
    config.afo.normalize_coupling = True
    # the approach to the surface must not stall the oscillators' phase onto omega_min, and
    # the DC term must not swing with the motion (docs/design/afo.md)
    config.afo.coupling_limit = 0.3
    config.afo.alpha0_period_mean = True
    # contact force at a shallow learned depth: press gamma * 1 cm deeper along the TCP z,
    # and let the QP track the 5 N target more than it holds K_des on z; the depth follows
    # the force error while alone (a surface moved away, an edge ridden up: out of contact
    # the pose goes 5 N x 0.006 = 3 cm/s deeper, so 2 cm of lost contact is pressed again
    # within a second), at most 5 cm
    config.press_offset = 0.01
    config.press_force_gain = 0.006
    # the paper: "to reduce tracking error, it is sufficient to increase K_am"; sliding
    # friction (mu 0.25 at 5 N) alone lags a 600 N/m spring by ~2 mm; at mu 0.35 (the slow
    # loop on the table: 1.8 N along the motion) 1.5 mm of a 1.76 mm mean lag at 1200 N/m
    # (2.01 mm RMS tracking; 1.74 mm at 1400)
    config.tank.K_am = [1400.0, 1400.0, 600.0, 60.0, 60.0, 70.0]
    # ... and the part of that lag that is friction is led away, whatever the surface's
    # friction (friction_lead.py: a 14 cm line at mu 0.39 lagged 1.80 mm, 1.70 of it f_t / K)
    config.friction_lead.enabled = True
    config.tank.K_max = [1400.0, 1400.0, 1000.0, 100.0, 100.0, 100.0]
    # the paper: "if one seeks better force regulation, R^am can be accordingly adjusted":
    # the QP on z leaves R / (R + Q_z e_z^2) of the force error K_des,z e_z - 5 N; at the
    # ~1 cm of z error the press offset makes (Q_z e_z^2 ~ 0.32) R_am,z = 1 left ~3/4 of it,
    # so the force median followed how deep the DMP had learned the surface (5.0-5.7 N on
    # paper-wiping); 0.1 (R_min's) leaves ~1/4
    config.tank.R_am = [10.0, 10.0, 0.1, 10.0, 10.0, 10.0]
    # FDCC renders 0.05 kg m^2 at the TCP; with the half-angle error, Lambda = 2 I gives the
    # intended damping ratio d_r on rotation (Lambda = 1 over-damps it ~3x)
    config.tank.Lambda = [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    # the UR5e has no null space, so FDCC's global velocity damping (FZI: against null-space
    # drift) only adds lag: 0.99 per cycle is ~6.5 N s/m on the virtual arm, ~0.4 mm at 6 cm/s
    config.fdcc.velocity_damping = 0.997
    # the compliant robot stands where it is let go and a push moves it a bounded distance:
    # damped to the world by (1 - gamma^2) D_c (fdcc_core.py). An impulse J moves a damped
    # mass J / D, a force F drives it at F / D: a 15 N, 0.5 s push within 25 cm needs
    # D >= 30 N s/m, guiding it at 0.3 m/s with 10 N D <= 33; the paper's D at K_min (1.4)
    # and FDCC's velocity damping (~2.6) add ~4, so D_c 27.5, the middle (measured:
    # tests/control/test_fdcc_compliant_damping.py). On rotation the simulated hand's own
    # 0.3 N m s/rad
    config.fdcc.compliant_damping = [27.5, 27.5, 27.5, 0.3, 0.3, 0.3]
    # demonstrations as people give them (issue 14; README "Demonstrations as people give
    # them"): the task period is the fundamental of the whole pose, not the longest
    # channel's reading (eq:periodselector took sub-harmonics and wobbles: a 2 s figure-eight
    # read 4.5 s, the 10 s loop 5 s), over 1.5-12.5 s (a person aiming at 12 s runs 12.5 s;
    # the window holds three of those periods), found two periods into the strokes and
    # held through a disturbed stretch; the DMP's phase is locked to the demonstration's
    # (the paper's first future work), so a moving period estimate does not warp what it
    # learns (until there is a phase it waits, at rest, at the hand, and gamma does not
    # rise); and gamma rises from 0 to 0.95 in 3.1 s instead of 4.9 s (the paper's rate
    # floor 0.1 / s), so the robot takes over a 2-3 s motion within a few of its periods
    # ... each channel's period read from its window of samples (YIN difference function)
    # rather than 2 pi / omega, which ripples by several % on stick-slip teaching signals;
    # the detection (2 periods), the hysteresis, the analysis' start moving forward at half
    # a sample per sample (paper-wiping's edge read 1.6 % long while the robot took over)
    # and the demonstration phase of the whole pose (an oscillator's phase wobbles with
    # the harmonics it does not model): FundamentalSelector's defaults (docs/design/afo.md)
    config.afo.selector = FundamentalSelector(period_window=38.0)
    config.afo.omega_min = 2.0 * math.pi / 12.5
    config.afo.omega_max = 2.0 * math.pi / 1.5
    config.dmp.phase_coupling = 5.0
    # the strokes the period was found in are learned when it is found (the DMP kept them
    # while it waited), not thrown away: the robot may take over a period sooner
    config.dmp.catch_up_periods = 2.0
    config.autonomy.gamma_r_min = 0.2
    # while the person teaches, their timing from stroke to stroke is not held against the
    # learned motion: the error along the measured motion counts less until the robot has
    # taken over (autonomy_regulator_core.py; a 2 s figure-eight whose cycles ran 7 % apart
    # was 2-3 cm ahead of or behind it, and gamma fell back for two periods)
    config.autonomy.timing_tolerance_speed = 0.01
    # a person who keeps guiding after the takeover: the robot follows their timing alone
    config.timing_follower.enabled = True
    # a push on the running robot hands it back as a grasp does, but nobody then moves it:
    # after 1 s still (and xi <= xi_min) it resumes the task it held, stiffening where it
    # stands within ~1 s, then walking back onto the learned motion (task_resume.py); a
    # person who moves it meanwhile, or teaches a new task, keeps it
    config.autonomy.resume_quiet_time = 1.0
    # with a task library: a task the robot recognized rises twice as fast (0 to 0.95 in
    # ~1.6 s), so it runs alone within ~1.5 periods of the first stroke
    config.autonomy.recall_rate_gain = 2.0
    return config


class PressOffset(LeafSystem):
    """The contact force while the robot runs alone (a remedy of the ``default`` profile, not
    in the paper): the desired pose handed to TankQP and FDCC is moved ``gamma d`` along the
    desired TCP z axis (into the surface), the press depth ``d`` following the force error.

    Why: the QP tracks ``h_des`` only through ``K x~`` (``eq:general_QP_formulation``); where the
    learned pose lies at or above the surface (taught shallow, the surface moved away, the
    sponge ridden up an edge) ``x~_z`` is ~0 and no stiffness presses. Per control cycle ``dt``,
    with the normal force ``f_n = -w_z`` of the conditioned F/T wrench (TCP frame, what the
    surface applies to the tool) and the target ``f_des = h_des,z``::

        d <- clip(d + dt k_f (f_des - f_n), 0, d_max)   while gamma >= MIN_AUTONOMY (alone)
        d <- d + dt (d_0 - d) / tau                      else (a person teaches or grasps)

    an integral of the force error while the robot runs alone (``k_f`` m/(N s): out of
    contact the pose goes ``gamma k_f f_des`` m/s deeper until it touches again); below the
    takeover level the hand presses and pulls on the tool too, so the force is not read and
    ``d`` relaxes to ``d_0`` (``tau`` = 1 s): each takeover starts from ``d_0``. With
    ``k_f = 0`` it is the fixed offset ``gamma d_0``. The output twist is the desired one plus
    the offset's rate, ``(o(t) - o(t - dt)) / dt`` with ``o = gamma d z_D`` (state: ``d`` and
    the previous cycle's offset, NaN until the first cycle: no rate then), so FDCC's damping
    and TankQP's booking see the rate of the pose they are given. The tank covers the
    impedance's port; the depth is a force loop outside it (bounded by ``d_max``, and the
    QP's wrench and power rows still bound what the impedance does with the pose). A
    non-finite input holds the state and passes the pose and twist through (the next finite
    cycle's rate is taken against the last finite cycle's offset); a non-finite wrench
    holds ``d``.

    .. pydrake_system::

        name: PressOffset
        input_ports:
        - pose_desired
        - twist_desired
        - autonomy
        - wrench_conditioned
        output_ports:
        - pose_desired_pressed
        - twist_desired_pressed
        - press_depth

    ``pose_desired`` [7] and ``twist_desired`` [6] base frame; ``autonomy`` [1] (gamma);
    ``wrench_conditioned`` [6] FDCC's, TCP frame. Outputs the pressed pose [7] and twist [6]
    (direct feedthrough of the pose, twist and gamma, which upstream are state outputs; not of
    the wrench: no algebraic loop with FDCC) and ``press_depth`` [1] ``d`` [m] (state).
    """

    RELAX_TIME = 1.0  # s, tau: d back to d_0 while a person teaches
    MIN_AUTONOMY = 0.95  # gamma at or above which the robot runs alone (the takeover level)

    def __init__(self, offset: float, *, force_gain: float = 0.0, depth_max: float = 0.05,
                 force_target: float = 5.0, time_step: float = 0.002):
        super().__init__()
        self._d0 = float(offset)
        self._k_f = float(force_gain)
        self._d_max = float(depth_max)
        self._f_des = float(force_target)
        self._dt = float(time_step)
        self._pose_in = self.DeclareVectorInputPort("pose_desired", 7)
        self._twist_in = self.DeclareVectorInputPort("twist_desired", 6)
        self._gamma_in = self.DeclareVectorInputPort("autonomy", 1)
        self._wrench_in = self.DeclareVectorInputPort("wrench_conditioned", 6)
        self._depth = self.DeclareDiscreteState([self._d0])
        # the previous cycle's offset [m], base frame; NaN before the first cycle
        self._before = self.DeclareDiscreteState(np.full(3, np.nan))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update)
        inputs = {self._pose_in.ticket(), self._twist_in.ticket(), self._gamma_in.ticket(),
                  self.xd_ticket()}
        self.DeclareVectorOutputPort("pose_desired_pressed", 7, self._calc_pose,
                                     prerequisites_of_calc=inputs)
        self.DeclareVectorOutputPort("twist_desired_pressed", 6, self._calc_twist,
                                     prerequisites_of_calc=inputs)
        self.DeclareStateOutputPort("press_depth", self._depth)

    def _offset(self, context):
        """``(pose, twist, gamma, o)``: the inputs and the offset ``o = gamma d z_D`` (base
        frame); ``o`` is None for a non-finite input (the pose and twist pass through)."""
        pose = self._pose_in.Eval(context).tolist()
        twist = self._twist_in.Eval(context).tolist()
        gamma = self._gamma_in.Eval(context).tolist()[0]
        if not math.isfinite(sum(pose) + sum(twist) + gamma):
            return pose, twist, gamma, None
        gamma = min(max(gamma, 0.0), 1.0)
        d = gamma * context.get_discrete_state(self._depth).value().tolist()[0]
        w, x, y, z = pose[3:7]
        n2 = w * w + x * x + y * y + z * z
        if not n2 > 1e-18:
            return pose, twist, gamma, None
        # the desired TCP z axis: the third column of quat_to_rotation(q / |q|)
        d /= n2
        return pose, twist, gamma, (d * (2 * (x * z + w * y)), d * (2 * (y * z - w * x)),
                                    d * (w * w - x * x - y * y + z * z))

    def _update(self, context, discrete_state):
        """Keep this cycle's offset; ``d`` follows the force error (module docstring)."""
        _, _, gamma, o = self._offset(context)
        if o is None:
            return  # a non-finite input: held
        discrete_state.get_mutable_vector(self._before).SetFromVector(o)
        if self._k_f == 0.0:
            return  # the fixed offset
        d = discrete_state.get_mutable_vector(self._depth)
        if gamma < self.MIN_AUTONOMY:  # a person's hand on the tool: back towards d_0
            d[0] += self._dt * (self._d0 - d[0]) / self.RELAX_TIME
            return
        f_n = -self._wrench_in.Eval(context).tolist()[2]
        if math.isfinite(f_n):  # else no reading: held
            d[0] = min(max(d[0] + self._dt * self._k_f * (self._f_des - f_n), 0.0),
                       self._d_max)

    def _calc_pose(self, context, output):
        """The desired pose moved by the offset."""
        pose, _, _, o = self._offset(context)
        if o is not None:
            pose[0] += o[0]
            pose[1] += o[1]
            pose[2] += o[2]
        output.get_mutable_value()[:] = pose

    def _calc_twist(self, context, output):
        """The desired twist plus the offset's rate since the previous cycle."""
        _, twist, _, o = self._offset(context)
        if o is not None:
            before = context.get_discrete_state(self._before).value().tolist()
            if math.isfinite(before[0]):  # NaN before the first cycle: no rate yet
                for i in range(3):
                    twist[i] += (o[i] - before[i]) / self._dt
        output.get_mutable_value()[:] = twist


@dataclass
class ControllerSystems:
    """Handles of the five controller systems added by :func:`add_controller`."""

    dmp: PeriodicDMP
    afo: AFO
    regulator: AutonomyRegulator
    tank: TankQP
    fdcc: FDCC
    press: PressOffset | None  # None when press_offset and press_force_gain are 0
    friction_lead: FrictionLead | None  # None when config.friction_lead.enabled is false
    timing_follower: TimingFollower | None  # None when config.timing_follower.enabled is false
    resume: TaskResume | None  # None when config.autonomy.resume_quiet_time is 0
    recall: TaskRecall | None  # None without a task library
    joint_position_command: OutputPort


def _insert_shaper(builder: DiagramBuilder, system, pose_desired: OutputPort,
                   twist_desired: OutputPort, autonomy: OutputPort, wrench: OutputPort,
                   suffix: str) -> tuple[OutputPort, OutputPort]:
    """Wire a system that reshapes the desired pose and twist (the press offset, the friction
    lead: inputs ``pose_desired``, ``twist_desired``, ``autonomy``, ``wrench_conditioned``) and
    return its ``pose_desired_<suffix>`` and ``twist_desired_<suffix>`` outputs."""
    c = builder.Connect
    c(pose_desired, system.GetInputPort("pose_desired"))
    c(twist_desired, system.GetInputPort("twist_desired"))
    c(autonomy, system.GetInputPort("autonomy"))
    c(wrench, system.GetInputPort("wrench_conditioned"))
    return (system.GetOutputPort(f"pose_desired_{suffix}"),
            system.GetOutputPort(f"twist_desired_{suffix}"))


def add_controller(
    builder: DiagramBuilder,
    *,
    config: ControllerConfig,
    initial_pose: np.ndarray,
    pose_measured: OutputPort,
    twist_measured: OutputPort,
    wrench_measured: OutputPort,
    joint_position_measured: OutputPort,
    joint_velocity_measured: OutputPort,
    time_step: float = 0.002,
    model_file=None,
    tasks=None,
) -> ControllerSystems:
    """Add the five systems of paper Fig. 1 to ``builder``, wired to a cell's ports.

    ``initial_pose`` (7, base frame) is the DMP's start and goal (paper Sec. III-A).
    ``tasks`` (a list of :class:`~drake_vic.control.task_library.Task`, possibly empty):
    a task library, recognized and recalled, the tasks taken over stored (TaskRecall,
    between the AFO and the systems that read its period and phase); None: no library.
    """
    dmp = builder.AddNamedSystem(
        "periodic_dmp", PeriodicDMP(initial_pose=initial_pose, config=config.dmp,
                                    time_step=time_step))
    afo = builder.AddNamedSystem("afo", AFO(config=config.afo, time_step=time_step))
    regulator = builder.AddNamedSystem(
        "autonomy_regulator", AutonomyRegulator(config=config.autonomy, time_step=time_step,
                                                recall=tasks is not None))
    tank = builder.AddNamedSystem("tank_qp", TankQP(config=config.tank, time_step=time_step))
    # FDCC saturates the impedance wrench at the tank's bounds (fdcc.py, last safety layer)
    fdcc_config = dataclasses.replace(config.fdcc, wrench_max=list(config.tank.h_max),
                                      wrench_min=list(config.tank.h_min_vector()))
    fdcc = builder.AddNamedSystem(
        "fdcc", FDCC(model_file, config=fdcc_config, time_step=time_step))
    # the press offset only when it is used (with 0 it is the identity: skip its callback)
    press = None
    if config.press_offset != 0.0 or config.press_force_gain != 0.0:
        press = builder.AddNamedSystem("press_offset", PressOffset(
            config.press_offset, force_gain=config.press_force_gain,
            depth_max=config.press_depth_max, force_target=config.tank.h_des[2],
            time_step=time_step))

    c = builder.Connect
    for port in (dmp.GetInputPort("pose_measured"), afo.GetInputPort("pose_measured"),
                 regulator.GetInputPort("pose_measured"), tank.GetInputPort("pose_measured")):
        c(pose_measured, port)
    c(twist_measured, regulator.GetInputPort("twist_measured"))
    c(twist_measured, tank.GetInputPort("twist_measured"))
    c(regulator.GetOutputPort("learning_factor"), dmp.GetInputPort("learning_factor"))
    c(regulator.GetOutputPort("learning_factor"), afo.GetInputPort("learning_factor"))
    # what the DMP wants, or, while a held task resumes, the pose held (TaskResume)
    dmp_pose, dmp_twist = dmp.GetOutputPort("pose_desired"), dmp.GetOutputPort("twist_desired")
    resume = None
    if config.autonomy.resume_quiet_time > 0.0:
        # pressed at most as deep as halves eq:autonomyrate's bracket (task_resume.py)
        weight = config.autonomy.nu1 * config.autonomy.L[2]
        resume = builder.AddNamedSystem("task_resume", TaskResume(
            takeover_gamma=config.autonomy.takeover_gamma,
            max_hold_depth=math.sqrt(0.5 / weight) if weight > 0.0 else 0.05,
            time_step=time_step))
        c(dmp_pose, resume.GetInputPort("pose_desired"))
        c(dmp_twist, resume.GetInputPort("twist_desired"))
        c(pose_measured, resume.GetInputPort("pose_measured"))
        c(regulator.GetOutputPort("resuming"), resume.GetInputPort("resuming"))
        c(regulator.GetOutputPort("autonomy"), resume.GetInputPort("autonomy"))
        c(resume.GetOutputPort("back_on_task"), regulator.GetInputPort("back_on_task"))
        c(regulator.GetOutputPort("task"), dmp.GetInputPort("task"))  # the task it holds
        c(fdcc.GetOutputPort("wrench_conditioned"), resume.GetInputPort("wrench_conditioned"))
        dmp_pose = resume.GetOutputPort("pose_desired_resumed")
        dmp_twist = resume.GetOutputPort("twist_desired_resumed")
    # the AFO's period and phase, or a recalled task's (TaskRecall)
    period = afo.GetOutputPort("period")
    demonstration_phase = afo.GetOutputPort("demonstration_phase")
    recall = None
    if tasks is not None:
        recall = builder.AddNamedSystem("task_recall", TaskRecall(
            tasks, dmp_config=config.dmp, takeover_gamma=config.autonomy.takeover_gamma,
            time_step=time_step))
        c(pose_measured, recall.GetInputPort("pose_measured"))
        c(regulator.GetOutputPort("autonomy"), recall.GetInputPort("autonomy"))
        c(period, recall.GetInputPort("period"))
        c(demonstration_phase, recall.GetInputPort("demonstration_phase"))
        c(dmp.GetOutputPort("learned_task"), recall.GetInputPort("learned_task"))
        c(recall.GetOutputPort("recall"), dmp.GetInputPort("recall"))
        c(recall.GetOutputPort("recall_mode"), regulator.GetInputPort("recall_mode"))
        c(regulator.GetOutputPort("resuming"), recall.GetInputPort("resuming"))
        period = recall.GetOutputPort("period_recalled")
        demonstration_phase = recall.GetOutputPort("demonstration_phase_recalled")
    # the task period: the AFO's (or the recall's), or from a resume on the held task's
    # (TaskResume), then followed (TimingFollower)
    if resume is not None:
        c(period, resume.GetInputPort("period"))
        period = resume.GetOutputPort("period_resumed")
    follower = None
    period_estimate = period
    if config.timing_follower.enabled:
        follower = builder.AddNamedSystem("timing_follower", TimingFollower(
            config.timing_follower, time_step=time_step))
        c(period, follower.GetInputPort("period"))
        c(pose_measured, follower.GetInputPort("pose_measured"))
        c(dmp_pose, follower.GetInputPort("pose_desired"))
        c(dmp_twist, follower.GetInputPort("twist_desired"))
        c(regulator.GetOutputPort("autonomy"), follower.GetInputPort("autonomy"))
        period = follower.GetOutputPort("period_followed")
        period_estimate = follower.GetOutputPort("period_estimate")
    if resume is not None:  # (what the robot runs at alone, read in its update)
        c(period_estimate, resume.GetInputPort("period_estimate"))
    c(period, dmp.GetInputPort("period"))
    c(demonstration_phase, dmp.GetInputPort("demonstration_phase"))
    c(demonstration_phase, regulator.GetInputPort("demonstration_phase"))
    if config.dmp.phase_coupling > 0.0:  # a locked DMP waits at the hand until it learns
        # (and a new demonstration learned drops a held task)
        c(dmp.GetOutputPort("learned_periods"), regulator.GetInputPort("learned_periods"))
    c(dmp_pose, regulator.GetInputPort("pose_desired"))
    pose_desired, twist_desired = dmp_pose, dmp_twist
    shaping_inputs = (regulator.GetOutputPort("autonomy"),
                      fdcc.GetOutputPort("wrench_conditioned"))
    if press is not None:
        pose_desired, twist_desired = _insert_shaper(
            builder, press, pose_desired, twist_desired, *shaping_inputs, "pressed")
    lead = None
    if config.friction_lead.enabled:
        lead = builder.AddNamedSystem("friction_lead", FrictionLead(
            K_am_xy=config.tank.K_am[:2], config=config.friction_lead, time_step=time_step))
        pose_desired, twist_desired = _insert_shaper(
            builder, lead, pose_desired, twist_desired, *shaping_inputs, "led")
    c(pose_desired, tank.GetInputPort("pose_desired"))
    c(pose_desired, fdcc.GetInputPort("pose_desired"))
    c(twist_desired, tank.GetInputPort("twist_desired"))
    c(twist_desired, fdcc.GetInputPort("twist_desired"))
    c(regulator.GetOutputPort("autonomy"), tank.GetInputPort("autonomy"))
    c(tank.GetOutputPort("tank_power"), regulator.GetInputPort("tank_power"))
    c(tank.GetOutputPort("stiffness"), fdcc.GetInputPort("stiffness"))
    c(tank.GetOutputPort("damping"), fdcc.GetInputPort("damping"))
    c(regulator.GetOutputPort("autonomy"), fdcc.GetInputPort("autonomy"))
    c(wrench_measured, fdcc.GetInputPort("wrench_measured"))
    c(joint_position_measured, fdcc.GetInputPort("joint_position_measured"))
    c(joint_velocity_measured, fdcc.GetInputPort("joint_velocity_measured"))
    # the cell's TCP measurement: FDCC then skips its own FK at the measured joints
    c(pose_measured, fdcc.GetInputPort("pose_measured"))
    c(twist_measured, fdcc.GetInputPort("twist_measured"))
    return ControllerSystems(dmp, afo, regulator, tank, fdcc, press, lead, follower, resume,
                             recall, fdcc.GetOutputPort("joint_position_command"))
