"""The Drake system :class:`PeriodicDMP`: the periodic DMP of paper Sec. II-B (``ssec:pDMP``).

A thin ``LeafSystem``: it declares the ports and the discrete state, reads them, and steps
the Drake-free core (:mod:`drake_vic.control.periodic_dmp_core`: the cycle and the state
layout; the maths in the modules it names).
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_vic.control._periodic_dmp_fast import PeriodicDMPFastCore
from drake_vic.control.fast_paths import use_fast_path
from drake_vic.control.periodic_dmp_core import DMPConfig, PeriodicDMPCore

__all__ = ["PeriodicDMP"]


class PeriodicDMP(LeafSystem):
    """Incrementally learned periodic DMP for the TCP pose (paper Sec. II-B).

    .. pydrake_system::

        name: PeriodicDMP
        input_ports:
        - pose_measured
        - learning_factor
        - period
        - demonstration_phase
        - task
        - recall
        output_ports:
        - pose_desired
        - twist_desired
        - phase
        - forcing_weights
        - demonstration_twist
        - learned_periods
        - learned_task

    Input ports:

    - ``pose_measured`` (7): measured TCP pose ``(p [m], q_wxyz)`` in the base frame: the
      demonstration the DMP learns from.
    - ``learning_factor`` (1): ``zeta`` in [0, 1] weighting the RLS update of
      ``eq:dmpupdate``; 0 freezes the weights.
    - ``period`` (1): task period ``T_d`` [s]; ``Omega = 2 pi / T_d``.
    - ``demonstration_phase`` (1): ``psi`` [rad], the AFO's demonstration phase; read only
      with ``DMPConfig.phase_coupling > 0`` (``eq:phase_lock``: the phase locks to it
      while learning), else it may stay unconnected.
    - ``task`` (1, optional): the autonomy regulator's (``AutonomyCore.task_mode``): 1 while
      the robot runs its task alone, 2 while it resumes a held one, 0 else. While 1 the
      weights and covariances are kept aside (a second state group: the task it holds);
      on entering 2 they are put back: what the DMP learned while a push had handed the
      robot back (zeta near 1 for a moment) is not the task. Unconnected: nothing kept.
    - ``recall`` (2 + 12 N + 7, optional): TaskRecall's ``(serial, mode, w, P, g)``. When
      ``serial`` changes: mode 1 takes the stored task (:meth:`PeriodicDMPCore.recall`, at
      the ``demonstration_phase`` given), mode 0 forgets it (:meth:`PeriodicDMPCore.forget`).
      While mode is 1 (recalled, not yet taken over) the demonstration is still kept for
      the catch-up, so a recall dropped costs nothing of it. Unconnected: no recall.

    Output ports (all computed from the discrete state only, no direct feedthrough):

    - ``pose_desired`` (7): DMP pose ``(p [m], q_wxyz)`` in the base frame, unit quaternion.
    - ``twist_desired`` (6): DMP twist ``(v [m/s], omega [rad/s])`` in the base frame.
    - ``phase`` (1): ``phi`` in [0, 2 pi) [rad].
    - ``forcing_weights`` (6 N): the weights, rows ``x, y, z, r_x, r_y, r_z`` flattened
      row-major (for analysis).
    - ``demonstration_twist`` (6): the filtered demonstration twist ``(v, omega)``, base
      frame [m/s, rad/s] (for analysis).
    - ``learned_periods`` (1): how many periods the DMP has learned, ``learned_phase /
      2 pi`` (``Omega`` x the time spent learning); below 1 a locked DMP waits at the hand,
      and the autonomy regulator does not let gamma rise.
    - ``learned_task`` (12 N + 8): ``(w, P, g, Omega)`` (:meth:`PeriodicDMPCore.learned_task`),
      what a task library stores.

    The state is one discrete state vector laid out as :attr:`PeriodicDMPCore.layout`
    documents, updated every ``time_step`` by :meth:`PeriodicDMPCore.step`. The core
    (the readable :class:`PeriodicDMPCore`, or its fast path when
    ``use_fast_path("PeriodicDMP")``; config, kernel centres, work buffers) is a
    non-semantic Python attribute, :attr:`core`.

    Args:
        initial_pose: shape (7,), start and goal ``g`` of the DMP (paper Sec. III-A).
        config: :class:`DMPConfig` (validated).
        time_step: control period [s].
        initial_period: ``T_d`` until the first valid ``period`` sample [s].
    """

    def __init__(
        self,
        *,
        initial_pose,
        config: DMPConfig | None = None,
        time_step: float = 0.002,
        initial_period: float = 4.0,
    ) -> None:
        super().__init__()
        core_class = PeriodicDMPFastCore if use_fast_path("PeriodicDMP") else PeriodicDMPCore
        self._core = core_class(
            initial_pose=initial_pose,
            config=config,
            time_step=time_step,
            initial_period=initial_period,
        )
        core = self._core
        layout = core.layout
        self._pose_input = self.DeclareVectorInputPort("pose_measured", 7)
        self._learning_factor_input = self.DeclareVectorInputPort("learning_factor", 1)
        self._period_input = self.DeclareVectorInputPort("period", 1)
        # psi of eq:phase_lock; read only with config.phase_coupling > 0 (else it may be
        # left unconnected)
        self._demonstration_phase_input = self.DeclareVectorInputPort("demonstration_phase", 1)
        self._coupled = core.config.phase_coupling > 0.0
        # the ports' bound Eval methods, looked up once (the update runs every cycle)
        self._eval_inputs = tuple(port.Eval for port in (
            self._pose_input, self._learning_factor_input, self._period_input,
            self._demonstration_phase_input))  # fmt: skip
        self._state_index = self.DeclareDiscreteState(BasicVector(core.initial_state()))
        # the task held: weights, covariances (as the core's layout has them) and the last
        # task input
        self._task_input = self.DeclareVectorInputPort("task", 1)
        self._task_parts = (layout.weights, layout.covariance)
        x0 = core.initial_state()
        # ... and the last recall's serial and mode (TaskRecall)
        self._recall_input = self.DeclareVectorInputPort("recall", 2 + 12 * core.num_kernels + 7)
        self._held_index = self.DeclareDiscreteState(BasicVector(
            np.concatenate([x0[part] for part in self._task_parts] + [[0.0, 0.0, 0.0]])))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=core.time_step, offset_sec=0.0, update=self._update
        )
        ticket = {self.xd_ticket()}
        self._pose_output = self.DeclareVectorOutputPort(
            "pose_desired", 7, self._make_copy(layout.span("y", "q")),
            prerequisites_of_calc=ticket,
        )  # fmt: skip
        self._twist_output = self.DeclareVectorOutputPort(
            "twist_desired", 6, self._calc_twist, prerequisites_of_calc=ticket
        )
        self._phase_output = self.DeclareVectorOutputPort(
            "phase", 1, self._make_copy(layout.span("phase", "phase")),
            prerequisites_of_calc=ticket,
        )  # fmt: skip
        self._weights_output = self.DeclareVectorOutputPort(
            "forcing_weights", 6 * core.num_kernels, self._make_copy(layout.weights),
            prerequisites_of_calc=ticket,
        )  # fmt: skip
        self._demo_twist_output = self.DeclareVectorOutputPort(
            "demonstration_twist", 6, self._calc_demo_twist, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "learned_periods", 1, self._calc_learned_periods, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "learned_task", 12 * core.num_kernels + 8, self._calc_learned_task,
            prerequisites_of_calc=ticket)

    @property
    def core(self) -> PeriodicDMPCore:
        """The Drake-free core this system steps."""
        return self._core

    def _update(self, context, discrete_state) -> None:
        """Advance the state by one control period with :meth:`PeriodicDMPCore.step`."""
        # Drake hands the update the current state in ``discrete_state``: step it in place.
        x = discrete_state.get_mutable_value(self._state_index)
        task = self._task_input.Eval(context)[0] if self._task_input.HasValue(context) else 0.0
        if task == 2.0:
            self._held_task(discrete_state, x, restore=True)
        pose, learning_factor, period, psi = self._eval_inputs
        # (not while the held task is put back and resumed: TaskRecall ends its recall then)
        recalled = (task != 2.0 and self._recall_input.HasValue(context)
                    and self._recall(context, discrete_state, x))
        self._core.step(
            x, pose(context), learning_factor(context)[0], period(context)[0], out=x,
            demonstration_phase=psi(context)[0] if self._coupled else None,
        )
        if recalled:  # (recalled, not yet taken over) the catch-up's buffer kept
            self._core.record_demonstration(x)
        if task == 1.0:
            self._held_task(discrete_state, x, restore=False)
        if self._task_input.HasValue(context):
            discrete_state.get_mutable_value(self._held_index)[-1] = task

    def _recall(self, context, discrete_state, x) -> bool:
        """A new recall (or its drop) from TaskRecall into ``x``; whether a recall not yet
        taken over holds (mode 1)."""
        recall = self._recall_input.Eval(context)
        held = discrete_state.get_mutable_value(self._held_index)
        serial, mode = recall[0], recall[1]
        if serial != held[-3]:
            n6 = 6 * self._core.num_kernels
            if mode == 1.0:
                self._core.recall(x, recall[2:2 + n6], recall[2 + n6:2 + 2 * n6],
                                  recall[2 + 2 * n6:],
                                  self._demonstration_phase_input.Eval(context)[0])
            else:
                self._core.forget(x)
            held[-3] = serial
        if mode != held[-2] and held[-2] == 1.0 and mode == 2.0:
            self._core.empty_buffer(x)  # taken over: the wait is over for good
        held[-2] = mode
        return mode == 1.0

    def _held_task(self, discrete_state, x, *, restore: bool) -> None:
        """Keep the weights and covariances of ``x`` aside, or (``restore``, on entering a
        resume only) put them back into ``x``."""
        held = discrete_state.get_mutable_value(self._held_index)
        if restore and held[-1] == 2.0:
            return  # already put back when the resume began
        start = 0
        for part in self._task_parts:
            n = part.stop - part.start
            if restore:
                x[part] = held[start:start + n]
            else:
                held[start:start + n] = x[part]
            start += n

    def _make_copy(self, part: slice):
        """An output callback copying ``state[part]``."""
        index = self._state_index
        start, stop = part.start, part.stop

        def calc(context, output) -> None:
            output.SetFromVector(context.get_discrete_state(index).get_value()[start:stop])

        return calc

    def _calc_twist(self, context, output) -> None:
        """``twist_desired`` from the state."""
        x = context.get_discrete_state(self._state_index).get_value()
        output.SetFromVector(self._core.twist_desired(x))

    def _calc_learned_periods(self, context, output) -> None:
        """``learned_periods`` from the state."""
        x = context.get_discrete_state(self._state_index).get_value()
        output.SetAtIndex(0, self._core.learned_periods(x))

    def _calc_learned_task(self, context, output) -> None:
        """``learned_task`` from the state."""
        x = context.get_discrete_state(self._state_index).get_value()
        output.SetFromVector(self._core.learned_task(x))

    def _calc_demo_twist(self, context, output) -> None:
        """``demonstration_twist`` from the state."""
        x = context.get_discrete_state(self._state_index).get_value()
        output.SetFromVector(self._core.demonstration_twist(x))
