"""The Drake system :class:`TaskRecall`: stored tasks recognized while a person teaches,
recalled into the DMP, and the tasks the robot took over stored (the maths and the rules:
:mod:`drake_vic.control.task_recall_core`)."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_vic.control.periodic_dmp_core import DMPConfig
from drake_vic.control.task_recall_core import TaskRecallCore

__all__ = ["TaskRecall"]


class TaskRecall(LeafSystem):
    """Recognize and recall stored tasks; store the ones the robot takes over.

    .. pydrake_system::

        name: TaskRecall
        input_ports:
        - pose_measured
        - autonomy
        - period
        - demonstration_phase
        - learned_task
        - resuming
        output_ports:
        - period_recalled
        - demonstration_phase_recalled
        - recall
        - recalled_task
        - recall_mode
        - recall_score

    Input ports:

    - ``pose_measured`` (7): the TCP pose ``(p [m], q_wxyz)``, base frame.
    - ``autonomy`` (1): gamma.
    - ``period`` (1), ``demonstration_phase`` (1): the AFO's ``T_d`` [s] and ``psi`` [rad]
      (NaN: no task period yet).
    - ``learned_task`` (12 N + 8): the DMP's ``(w, P, g, Omega)``, read when gamma reaches
      ``takeover_gamma`` (PeriodicDMP's output of that name).
    - ``resuming`` (1, optional): the regulator's, 1 while it resumes a held task (not a
      teaching: nothing recognized or stored; a recall not yet taken over ends).

    Output ports:

    - ``period_recalled`` (1), ``demonstration_phase_recalled`` (1): what the DMP and the
      regulator take instead of the AFO's: the AFO's (its phase shifted by the last
      recall's offset), or a recalled task's own while the AFO has none (direct
      feedthrough of the AFO's; the AFO's outputs are state outputs).
    - ``recall`` (2 + 12 N + 7): ``(serial, mode, w, P, g)`` for PeriodicDMP's input
      ``recall`` (state).
    - ``recalled_task`` (1): the slot recalled (the library's order, then the tasks stored
      in the run), -1 for none (state).
    - ``recall_mode`` (1): 1 while a recall is not yet taken over, 2 once it is, 0 else
      (state; for the regulator: a recalled task rises faster, a dropped one hands back).
    - ``recall_score`` (1): the last evaluation's score of ``eq:task_match`` (state; NaN
      before the first).

    The state is one discrete vector, :attr:`TaskRecallCore.layout` (the hand's buffer,
    the recall, and one slot per task); the tasks stored or updated are read back from a
    context with :meth:`stored_tasks`.
    """

    def __init__(self, tasks, *, dmp_config: DMPConfig, takeover_gamma: float,
                 time_step: float = 0.002):
        super().__init__()
        self._core = core = TaskRecallCore(tasks, dmp_config=dmp_config,
                                           takeover_gamma=takeover_gamma,
                                           time_step=time_step)
        self._tasks = list(tasks)
        n = dmp_config.num_kernels
        self._pose_input = self.DeclareVectorInputPort("pose_measured", 7)
        self._autonomy_input = self.DeclareVectorInputPort("autonomy", 1)
        self._period_input = self.DeclareVectorInputPort("period", 1)
        self._phase_input = self.DeclareVectorInputPort("demonstration_phase", 1)
        self._learned_input = self.DeclareVectorInputPort("learned_task", 12 * n + 8)
        self._resuming_input = self.DeclareVectorInputPort("resuming", 1)
        self._state_index = self.DeclareDiscreteState(BasicVector(core.initial_state(tasks)))
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=time_step, offset_sec=0.0,
                                                update=self._update)
        ticket = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "period_recalled", 1, self._calc_period,
            prerequisites_of_calc={self.xd_ticket(), self._period_input.ticket(),
                                   self._phase_input.ticket()})
        self.DeclareVectorOutputPort(
            "demonstration_phase_recalled", 1, self._calc_phase,
            prerequisites_of_calc={self.xd_ticket(), self._phase_input.ticket()})
        self.DeclareVectorOutputPort("recall", core.recall_size, self._calc_recall,
                                     prerequisites_of_calc=ticket)
        layout = core.layout
        self.DeclareVectorOutputPort("recalled_task", 1, self._copy(layout.active),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("recall_mode", 1, self._copy(layout.mode),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("recall_score", 1, self._copy(layout.score),
                                     prerequisites_of_calc=ticket)

    @property
    def core(self) -> TaskRecallCore:
        return self._core

    def _state(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    def _update(self, context, discrete_state) -> None:
        """One cycle of :meth:`TaskRecallCore.step`."""
        x = discrete_state.get_mutable_value(self._state_index)
        n6 = 6 * self._core.num_kernels

        def learned_task():
            v = self._learned_input.Eval(context)
            return v[:n6], v[n6:2 * n6], v[2 * n6:2 * n6 + 7], float(v[-1])

        self._core.step(x, context.get_time(), self._pose_input.Eval(context),
                        float(self._autonomy_input.Eval(context)[0]),
                        float(self._period_input.Eval(context)[0]),
                        float(self._phase_input.Eval(context)[0]), learned_task,
                        self._resuming_input.HasValue(context)
                        and self._resuming_input.Eval(context)[0] == 1.0)

    def _calc_period(self, context, output) -> None:
        output.SetAtIndex(0, self._core.period_out(
            self._state(context), float(self._period_input.Eval(context)[0]),
            float(self._phase_input.Eval(context)[0])))

    def _calc_phase(self, context, output) -> None:
        output.SetAtIndex(0, self._core.phase_out(
            self._state(context), float(self._phase_input.Eval(context)[0])))

    def _calc_recall(self, context, output) -> None:
        output.SetFromVector(self._core.recall_vector(self._state(context)))

    def _copy(self, index: int):
        def calc(context, output) -> None:
            output.SetAtIndex(0, self._state(context)[index])
        return calc

    def stored_tasks(self, context) -> list[tuple[int, float, int]]:
        """``(slot, created_time, stored_time, updates)`` of each task stored or updated so far
        (slots below ``len(tasks)`` are the library's own; their ``created_time`` NaN)."""
        return self._core.stored_slots(self._state(context))
