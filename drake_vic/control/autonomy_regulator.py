"""Autonomy level regulator: the Drake system of the autonomy factor gamma, the learning
factor zeta = (1 - gamma)^2 and the low-passed tank power xi.

The maths (the gamma cases, ``eq:autonomyrate``, ``eq:lowpass``, the motion sigmoid, the
choices where the paper is silent) is the readable core
:mod:`drake_vic.control.autonomy_regulator_core`; this module reads the ports and the state,
calls the core and writes the state. The core is the readable one or its fast path
(:mod:`drake_vic.control.fast_paths`).
"""

from __future__ import annotations

import math

from pydrake.systems.framework import LeafSystem

from drake_vic.control._autonomy_regulator_fast import AutonomyCoreFast
from drake_vic.control.autonomy_regulator_core import AutonomyConfig, AutonomyCore
from drake_vic.control.fast_paths import use_fast_path

__all__ = ["AutonomyRegulator"]


class AutonomyRegulator(LeafSystem):
    """Autonomy factor gamma, learning factor zeta and filtered tank power xi.

    .. pydrake_system::

        name: AutonomyRegulator
        input_ports:
        - pose_measured
        - pose_desired
        - twist_measured
        - tank_power
        - demonstration_phase
        - learned_periods
        - back_on_task
        - recall_mode
        output_ports:
        - autonomy
        - learning_factor
        - tank_power_filtered
        - resuming
        - task

    Input ``pose_measured`` (7) and ``pose_desired`` (7): TCP poses ``(p_xyz [m], q_wxyz)``
    in the robot base frame. Input ``twist_measured`` (6): TCP twist ``(v [m/s],
    omega [rad/s])`` in the base frame. Input ``tank_power`` (1): ``dT/dt`` of the energy
    tank [W]. Input ``demonstration_phase`` (1, optional): the AFO's ``psi`` [rad]; while it
    is not finite (the fundamental selector has no task period yet) gamma does not rise
    (``autonomy_regulator_core``: no autonomy without a task period); left unconnected, no
    such gate (the paper's). Input ``learned_periods`` (1, optional): the DMP's; below 1
    gamma does not rise either (wired for a phase-locked DMP, which waits at the hand, so
    its error is small, until it has learned a period). Input ``back_on_task`` (1,
    optional): TaskResume's, 0 while a resumed task walks back onto its motion (gamma held
    at ``RESUME_RETURN_GAMMA`` meanwhile). Input ``recall_mode`` (1, with ``recall``):
    TaskRecall's, 1 while a stored task is recalled and not yet taken over (a rising gamma's
    rate is ``recall_rate_gain`` times ``gamma_r``); from 1 to 0 outside a resume, the
    recall was dropped: gamma = 0. Output ``autonomy`` (1): gamma in
    ``[0, 1]``. Output ``learning_factor`` (1):
    ``zeta = (1 - gamma)^2`` (0 while a held task resumes). Output ``tank_power_filtered``
    (1): xi [W] (``eq:lowpass``). Output ``resuming`` (1): 1 while a held task resumes (option
    ``resume_quiet_time``; always 0 without it), for
    :class:`~drake_vic.control.task_resume.TaskResume`, which holds the desired pose then.
    Output ``task`` (1): 2 while a held task resumes, 1 while the robot runs alone, 0 else
    (``AutonomyCore.task_mode``; the DMP keeps the task it runs alone and puts it back).

    The discrete state is ``(gamma, xi)`` (with the timing tolerance or the resume, more
    parts: ``core.layout``), updated every ``time_step``; the
    outputs are computed from it only. The core holds no state of its own.
    """

    def __init__(self, *, config: AutonomyConfig | None = None, time_step: float = 0.002,
                 recall: bool = False):
        super().__init__()
        config = AutonomyConfig() if config is None else config
        config.validate()
        core_class = AutonomyCoreFast if use_fast_path("AutonomyRegulator") else AutonomyCore
        self._core = core_class(config, time_step, recall=recall)
        self._pose_measured_input = self.DeclareVectorInputPort("pose_measured", 7)
        self._pose_desired_input = self.DeclareVectorInputPort("pose_desired", 7)
        self._twist_input = self.DeclareVectorInputPort("twist_measured", 6)
        self._tank_power_input = self.DeclareVectorInputPort("tank_power", 1)
        self._phase_input = self.DeclareVectorInputPort("demonstration_phase", 1)
        self._learned_input = self.DeclareVectorInputPort("learned_periods", 1)
        self._back_input = self.DeclareVectorInputPort("back_on_task", 1)
        self._recall_input = self.DeclareVectorInputPort("recall_mode", 1)
        # the ports' bound Eval methods, looked up once (the update runs every cycle)
        self._eval_inputs = tuple(port.Eval for port in (
            self._pose_measured_input, self._pose_desired_input, self._twist_input,
            self._tank_power_input))
        self._state_index = self.DeclareDiscreteState(self._core.initial_state())
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update
        )
        ticket = {self.xd_ticket()}
        self._autonomy_output = self.DeclareVectorOutputPort(
            "autonomy", 1, self._calc_autonomy, prerequisites_of_calc=ticket
        )
        self._learning_factor_output = self.DeclareVectorOutputPort(
            "learning_factor", 1, self._calc_learning_factor, prerequisites_of_calc=ticket
        )
        self._xi_output = self.DeclareVectorOutputPort(
            "tank_power_filtered", 1, self._calc_xi, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "resuming", 1, self._calc_resuming, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "task", 1, self._calc_task, prerequisites_of_calc=ticket)

    @property
    def core(self) -> AutonomyCore:
        """The core (readable or fast path) that computes the updates."""
        return self._core

    def _state(self, context):
        return context.get_discrete_state(self._state_index).value()

    def _update(self, context, discrete_state):
        """Advance gamma and xi by one period."""
        pose_measured, pose_desired, twist, tank_power = self._eval_inputs
        # the only state group, so no index (cheaper); Drake initialises it to the state
        x = discrete_state.get_mutable_value()
        learned = (self._learned_input.Eval(context).tolist()[0]
                   if self._learned_input.HasValue(context) else None)
        rise_allowed = True
        if not self._core.holds_task(x):  # else: its task until handed back (gamma 0)
            if self._phase_input.HasValue(context):  # a task period
                rise_allowed = math.isfinite(self._phase_input.Eval(context).tolist()[0])
            if rise_allowed and learned is not None:  # learned a period
                rise_allowed = learned >= 1.0
        back = (not self._back_input.HasValue(context)
                or self._back_input.Eval(context).tolist()[0] == 1.0)
        recall_mode = (self._recall_input.Eval(context).tolist()[0]
                       if self._recall_input.HasValue(context) else 0.0)
        self._core.update(x, pose_measured(context), pose_desired(context), twist(context),
                          tank_power(context).tolist()[0], rise_allowed, learned, back,
                          recall_mode)

    def _calc_autonomy(self, context, output):
        """gamma."""
        output.SetAtIndex(0, self._state(context)[self._core.layout.gamma])

    def _calc_learning_factor(self, context, output):
        """zeta = (1 - gamma)^2."""
        output.SetAtIndex(0, self._core.learning_factor(self._state(context)))

    def _calc_xi(self, context, output):
        """xi of eq:lowpass."""
        output.SetAtIndex(0, self._state(context)[self._core.layout.xi])

    def _calc_task(self, context, output):
        """The task mode (``AutonomyCore.task_mode``)."""
        output.SetAtIndex(0, self._core.task_mode(self._state(context)))

    def _calc_resuming(self, context, output):
        """1 while a held task resumes, else 0."""
        output.SetAtIndex(0, float(self._core.is_resuming(self._state(context))))
