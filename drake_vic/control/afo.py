"""The AFO system: online estimate of the demonstration period from the measured TCP pose.

A thin Drake LeafSystem over the Drake-free core of :mod:`drake_vic.control.afo_core`
(paper Sec. II-C, ``eq:oscillator``, ``eq:period``, ``eq:periodselector``, ``eq:sigmoid``;
the equations and the options of :class:`~drake_vic.control.afo_core.AFOConfig` are there,
the fundamental selector in :mod:`drake_vic.control.fundamental_period`, the measurements
behind them in ``docs/design/afo.md``). The system reads its ports and its state, calls the
core, and writes the state; it runs the core's private fast path unless
``drake_vic.control.fast_paths`` chooses the readable core.
"""

from pydrake.systems.framework import LeafSystem

from drake_vic.control._afo_fast import AFOFastCore
from drake_vic.control.afo_core import AFOConfig, AFOCore
from drake_vic.control.fast_paths import use_fast_path

__all__ = ["AFO"]


class AFO(LeafSystem):
    """Online estimate of the demonstration period ``T_d`` from the measured TCP pose.

    .. pydrake_system::

        name: AFO
        input_ports:
        - pose_measured
        - learning_factor
        output_ports:
        - period
        - periods
        - omegas
        - channel_weights
        - selected_channel
        - demonstration_phase
        - fundamental_period

    Input ``pose_measured`` (7): TCP pose ``(p_xyz [m], q_wxyz)`` in the robot base
    frame. Input ``learning_factor`` (1): ``zeta`` in ``[0, 1]`` (clipped), gating every
    adaptation. Output ``period`` (1): ``T_d`` [s] of ``eq:periodselector``. Output
    ``periods`` (7): each channel's ``T_i = 2 pi / omega_i`` [s] (``eq:period``), channel
    order ``(p_x, p_y, p_z, q_w, q_x, q_y, q_z)`` (with a ``WindowReadout``, that
    readout). Output ``omegas`` (7): ``omega_i``
    [rad/s]. Output ``channel_weights`` (7): ``lbar_i / max_j lbar_j`` [1]. Output
    ``selected_channel`` (1): index of the channel whose period is ``T_d``. Output
    ``demonstration_phase`` (1): ``psi`` in ``[0, 2 pi)`` [rad], the phase the DMP's phase
    locks to (``DMPConfig.phase_coupling``). With the fundamental selector it is the whole
    pose's phase (``eq:pose_phase``, :mod:`~drake_vic.control.fundamental_period`), NaN
    while there is no task period. With the paper's selector it is the selected
    oscillator's phase, kept continuous when the selected channel changes. Output
    ``fundamental_period`` (1): ``T_f`` [s] of the
    fundamental selector (``AFOConfig.selector = FundamentalSelector()``; 0 until found,
    and with the paper's).

    The state (oscillators, variance ring buffer, hemisphere reference, and the period
    selection of the last update) is one discrete state vector laid out by
    ``core.layout`` (:class:`~drake_vic.control.afo_core.AFOCore`), updated every
    ``time_step``; all outputs are copied from it. No state is kept in Python attributes
    (the cores hold constants and scratch arrays only).
    """

    def __init__(self, *, config: AFOConfig | None = None, time_step: float = 0.002):
        super().__init__()
        config = AFOConfig() if config is None else config
        config.validate()
        core_class = AFOFastCore if use_fast_path("AFO") else AFOCore
        self._core = core_class(config, time_step)
        layout = self._core.layout
        # the state's parts the outputs copy, looked up once
        self._T_d_index, self._k_index = layout.T_d, layout.k
        self._omega_slice, self._weights_slice = layout.omega, layout.weights
        self._pose_input = self.DeclareVectorInputPort("pose_measured", 7)
        self._zeta_input = self.DeclareVectorInputPort("learning_factor", 1)
        # the ports' bound Eval methods, looked up once (the update runs every cycle)
        self._eval_inputs = (self._pose_input.Eval, self._zeta_input.Eval)
        self._state_index = self.DeclareDiscreteState(self._core.initial_state())
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update
        )
        ticket = {self.xd_ticket()}
        self._period_output = self.DeclareVectorOutputPort(
            "period", 1, self._calc_period, prerequisites_of_calc=ticket
        )
        self._periods_output = self.DeclareVectorOutputPort(
            "periods", 7, self._calc_periods, prerequisites_of_calc=ticket
        )
        self._omegas_output = self.DeclareVectorOutputPort(
            "omegas", 7, self._calc_omegas, prerequisites_of_calc=ticket
        )
        self._weights_output = self.DeclareVectorOutputPort(
            "channel_weights", 7, self._calc_weights, prerequisites_of_calc=ticket
        )
        self._selected_output = self.DeclareVectorOutputPort(
            "selected_channel", 1, self._calc_selected, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "demonstration_phase", 1, self._calc_phase, prerequisites_of_calc=ticket
        )
        self.DeclareVectorOutputPort(
            "fundamental_period", 1, self._calc_fundamental, prerequisites_of_calc=ticket
        )

    @property
    def core(self) -> AFOCore:
        """The Drake-free core (its ``layout`` names the state): the readable
        :class:`~drake_vic.control.afo_core.AFOCore` or its fast path."""
        return self._core

    def _state(self, context):
        return context.get_discrete_state(self._state_index).value()

    def _update(self, context, discrete_state):
        """Advance the oscillators by one period (eq:oscillator)."""
        x = discrete_state.get_mutable_value(self._state_index)
        pose, zeta = self._eval_inputs
        self._core.update(x, pose(context), zeta(context)[0])

    def _calc_period(self, context, output):
        """T_d of eq:periodselector (selected in the update)."""
        output.SetAtIndex(0, self._state(context)[self._T_d_index])

    def _calc_periods(self, context, output):
        """T_i of eq:period."""
        output.SetFromVector(self._core.periods(self._state(context)))

    def _calc_omegas(self, context, output):
        """omega_i."""
        output.SetFromVector(self._state(context)[self._omega_slice])

    def _calc_weights(self, context, output):
        """lbar_i / max_j lbar_j (selected in the update)."""
        output.SetFromVector(self._state(context)[self._weights_slice])

    def _calc_selected(self, context, output):
        """Winning channel of eq:periodselector (selected in the update)."""
        output.SetAtIndex(0, self._state(context)[self._k_index])

    def _calc_phase(self, context, output):
        """psi: the whole pose's (eq:pose_phase) or, with the paper's selector, phi_k + offset."""
        output.SetAtIndex(0, self._core.demonstration_phase(self._state(context)))

    def _calc_fundamental(self, context, output):
        """T_f of the fundamental selector (0 until found)."""
        output.SetAtIndex(0, self._core.fundamental_period(self._state(context)))
