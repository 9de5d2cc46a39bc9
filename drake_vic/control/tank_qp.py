"""The energy tank and stiffness QP as a Drake system: :class:`TankQP`.

The maths (paper ``eq:tank_dynamics``, ``eq:variable_stiffness``,
``eq:general_QP_formulation``, ``eq:Kdes``), the configuration :class:`TankQPConfig` and the
state layout are in :mod:`drake_vic.control.tank_qp_core`; this module declares the ports
and the state and steps the core once per control cycle.
"""

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_vic.control._tank_qp_fast import TankQPFastCore
from drake_vic.control.fast_paths import use_fast_path
from drake_vic.control.tank_qp_core import TankQPConfig, TankQPCore

__all__ = ["TankQP"]


class TankQP(LeafSystem):
    """Energy tank and stiffness QP (``eq:tank_dynamics``, ``eq:general_QP_formulation``).

    .. pydrake_system::

        name: TankQP
        input_ports:
        - pose_desired
        - twist_desired
        - pose_measured
        - twist_measured
        - autonomy
        output_ports:
        - stiffness
        - damping
        - tank_energy
        - tank_power
        - stiffness_desired
        - qp_failures
        - qp_status
        - pose_error
        - twist_error
        - sigma
        - tank_violations
        - tank_floor_uses

    Inputs: ``pose_desired`` [7] and ``pose_measured`` [7] ``(p [m], q_wxyz)`` in the base
    frame; ``twist_desired`` [6] and ``twist_measured`` [6] ``(v [m/s], w [rad/s])`` in the
    base frame; ``autonomy`` [1] ``gamma`` in [0, 1] (clipped).

    Outputs (all from the discrete state, updated every ``time_step`` by the core;
    :mod:`drake_vic.control.tank_qp_core` for the maths): ``stiffness`` [6] diagonal of
    ``K_t`` (N/m, N m/rad) in the TCP frame; ``damping`` [6] diagonal of ``D_t`` (N s/m,
    N m s/rad) in the TCP frame, the damping the tank booked together with ``K_t``, i.e.
    ``2 d_r sqrt(K_{t-1} Lambda)`` (one cycle behind ``stiffness``); ``tank_energy`` [1]
    ``T(s)`` (J); ``tank_power`` [1] ``dT/dt`` (W); ``stiffness_desired`` [6] ``K_des`` of
    ``eq:Kdes``; ``qp_failures`` [1] the cumulative number of cycles that used the fallback
    (infeasible or failed QP, non-finite input); ``qp_status`` [1] 0 when this cycle used the
    QP solution, 1 when it used the fallback; ``pose_error`` [6] ``x_tilde`` and
    ``twist_error`` [6] ``dx_tilde/dt`` that the cycle used (TCP frame; m, rad; m/s, rad/s;
    0 on a non-finite input) and ``sigma`` [1], so that the tank can be recomputed
    independently from a log (:mod:`drake_vic.experiment.passivity`); ``tank_violations`` [1]
    the cumulative number of cycles booked below ``T_min`` by more than
    :data:`~drake_vic.control.tank_qp_core.TANK_FLOOR` (the booking is exact: nothing clamps
    the tank, so this is 0 only if the passivity layer held); ``tank_floor_uses`` [1] the
    cumulative number of cycles whose last-ulp shortfall (at most ``TANK_FLOOR``) was raised
    to ``T_min``.

    The whole semantic state is one discrete-state vector (``core.layout``,
    :data:`drake_vic.control.tank_qp_core.LAYOUT`); the OSQP solver inside the core is a
    Python-attribute cache used for its warm start only (see :class:`TankQPCore`). The core
    is the readable :class:`TankQPCore` or its fast path (the same numbers), as
    :func:`~drake_vic.control.fast_paths.use_fast_path` says when the system is built.
    """

    def __init__(self, *, config: TankQPConfig | None = None, time_step: float = 0.002):
        super().__init__()
        config = TankQPConfig() if config is None else config
        config.validate()
        core_class = TankQPFastCore if use_fast_path("TankQP") else TankQPCore
        self._core = core_class(config, time_step)
        self._pose_desired_input = self.DeclareVectorInputPort("pose_desired", 7)
        self._twist_desired_input = self.DeclareVectorInputPort("twist_desired", 6)
        self._pose_measured_input = self.DeclareVectorInputPort("pose_measured", 7)
        self._twist_measured_input = self.DeclareVectorInputPort("twist_measured", 6)
        self._autonomy_input = self.DeclareVectorInputPort("autonomy", 1)
        # the ports' bound Eval methods, looked up once (the update runs every cycle)
        self._eval_inputs = tuple(port.Eval for port in (
            self._pose_desired_input, self._twist_desired_input, self._pose_measured_input,
            self._twist_measured_input, self._autonomy_input))
        self._state_index = self.DeclareDiscreteState(self._core.initial_state())
        # the state's parts, looked up once (the output callbacks run every cycle)
        layout = self._core.layout
        self._T, self._K, self._D, self._T_dot, self._failures, self._status, self._K_des = (
            layout[name] for name in
            ("T", "K", "D", "T_dot", "qp_failures", "qp_status", "K_des"))
        self._x, self._dx, self._sigma, self._violations, self._floor_uses = (
            layout[name] for name in ("x", "dx", "sigma", "violations", "floor_uses"))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update)
        ticket = {self.xd_ticket()}
        self._stiffness_output = self.DeclareVectorOutputPort(
            "stiffness", 6, self._calc_stiffness, prerequisites_of_calc=ticket)
        self._damping_output = self.DeclareVectorOutputPort(
            "damping", 6, self._calc_damping, prerequisites_of_calc=ticket)
        self._tank_energy_output = self.DeclareVectorOutputPort(
            "tank_energy", 1, self._calc_tank_energy, prerequisites_of_calc=ticket)
        self._tank_power_output = self.DeclareVectorOutputPort(
            "tank_power", 1, self._calc_tank_power, prerequisites_of_calc=ticket)
        self._stiffness_desired_output = self.DeclareVectorOutputPort(
            "stiffness_desired", 6, self._calc_stiffness_desired, prerequisites_of_calc=ticket)
        self._qp_failures_output = self.DeclareVectorOutputPort(
            "qp_failures", 1, self._calc_qp_failures, prerequisites_of_calc=ticket)
        self._qp_status_output = self.DeclareVectorOutputPort(
            "qp_status", 1, self._calc_qp_status, prerequisites_of_calc=ticket)
        # what an independent check of the tank needs (drake_vic.experiment.passivity)
        self.DeclareVectorOutputPort(
            "pose_error", 6, self._calc_pose_error, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "twist_error", 6, self._calc_twist_error, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("sigma", 1, self._calc_sigma, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "tank_violations", 1, self._calc_tank_violations, prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort(
            "tank_floor_uses", 1, self._calc_tank_floor_uses, prerequisites_of_calc=ticket)

    @property
    def core(self) -> TankQPCore:
        """The core (and its OSQP cache) this system steps."""
        return self._core

    def _update(self, context, discrete_state) -> None:
        """One control cycle of the core on the input ports."""
        # discrete_state holds the context's state on entry (Drake initialises it): the
        # core reads it and writes the new state in place. (The only group, so no index:
        # cheaper.)
        pose_desired, twist_desired, pose_measured, twist_measured, autonomy = (
            self._eval_inputs)
        self._core.update_in_place(
            discrete_state.get_mutable_value(), pose_desired(context), twist_desired(context),
            pose_measured(context), twist_measured(context), autonomy(context).tolist()[0])

    def _state(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    def _calc_stiffness(self, context, output) -> None:
        """``K_t``."""
        output.SetFromVector(self._state(context)[self._K])

    def _calc_damping(self, context, output) -> None:
        """``D_t``, the damping booked with ``K_t``."""
        output.SetFromVector(self._state(context)[self._D])

    def _calc_tank_energy(self, context, output) -> None:
        """``T(s)``."""
        output.SetAtIndex(0, self._state(context)[self._T])

    def _calc_tank_power(self, context, output) -> None:
        """``dT/dt`` of the last cycle."""
        output.SetAtIndex(0, self._state(context)[self._T_dot])

    def _calc_stiffness_desired(self, context, output) -> None:
        """``K_des``."""
        output.SetFromVector(self._state(context)[self._K_des])

    def _calc_qp_failures(self, context, output) -> None:
        """Cumulative fallback count."""
        output.SetAtIndex(0, self._state(context)[self._failures])

    def _calc_qp_status(self, context, output) -> None:
        """0 QP solution, 1 fallback."""
        output.SetAtIndex(0, self._state(context)[self._status])

    def _calc_pose_error(self, context, output) -> None:
        """x_tilde the cycle used (TCP frame)."""
        output.SetFromVector(self._state(context)[self._x])

    def _calc_twist_error(self, context, output) -> None:
        """dx_tilde/dt the cycle used (TCP frame)."""
        output.SetFromVector(self._state(context)[self._dx])

    def _calc_sigma(self, context, output) -> None:
        """The damping switch sigma of the cycle."""
        output.SetAtIndex(0, self._state(context)[self._sigma])

    def _calc_tank_violations(self, context, output) -> None:
        """Cycles booked below T_min by more than TANK_FLOOR, cumulative."""
        output.SetAtIndex(0, self._state(context)[self._violations])

    def _calc_tank_floor_uses(self, context, output) -> None:
        """Cycles whose shortfall up to TANK_FLOOR was raised to T_min, cumulative."""
        output.SetAtIndex(0, self._state(context)[self._floor_uses])
