"""Forward Dynamics Compliance Control (FDCC) for the position-controlled UR5e: the LeafSystem.

:class:`FDCC` reads its ports and its discrete state, calls the core's cycle and writes the
state back. The control law, its three parts, FZI's virtual model and the measured choices
(virtual inertia 0.05 kg m^2, velocity damping, wrench conditioning) are in
:mod:`drake_vic.control.fdcc_core` (Drake-free); the virtual arm (Drake) is
:mod:`drake_vic.control.virtual_arm`; the F/T conditioning and fault detector
:mod:`drake_vic.control.wrench_conditioning`.
"""

from __future__ import annotations

import dataclasses
import struct

from pydrake.systems.framework import BasicVector, LeafSystem

from drake_vic.control._fdcc_fast import FDCCFastCore
from drake_vic.control.fast_paths import use_fast_path
from drake_vic.control.fdcc_core import STATE_LAYOUT, FDCCConfig, FDCCCore
from drake_vic.control.virtual_arm import VirtualArm

__all__ = ["FDCC"]

# a state list into a float64 buffer, bit for bit (half the cost of ndarray.__setitem__)
_pack_state = struct.Struct(f"={STATE_LAYOUT.size}d").pack_into


class FDCC(LeafSystem):
    """Forward Dynamics Compliance Control: impedance at the TCP to joint commands.

    .. pydrake_system::

        name: FDCC
        input_ports:
        - pose_desired
        - twist_desired
        - stiffness
        - damping
        - wrench_measured
        - joint_position_measured
        - joint_velocity_measured
        - pose_measured
        - twist_measured
        - autonomy
        output_ports:
        - joint_position_command
        - wrench_commanded
        - input_fault
        - wrench_conditioned
        - wrench_net
        - virtual_joint_velocity
        - taring
        - sensor_fault

    Inputs: ``pose_desired`` [7] TCP pose in base_link (p m, q wxyz);
    ``twist_desired`` [6] TCP twist in base_link (v m/s, w rad/s); ``stiffness`` [6]
    and ``damping`` [6] diagonals in the TCP frame (N/m, N m/rad; N s/m, N m s/rad);
    ``wrench_measured`` [6] F/T at the TCP in the TCP frame (f N, tau N m);
    ``joint_position_measured`` [6] rad, ``joint_velocity_measured`` [6] rad/s;
    optional ``pose_measured`` [7] and ``twist_measured`` [6], the TCP's measured pose and
    twist in base_link (connect both or neither): a cell that already computes them (the
    station, a UR controller's ``actual_TCP_pose``/``actual_TCP_speed``) saves FDCC its own
    forward kinematics at the measured joints, which it uses when they are unconnected.
    They must be the same TCP as the model's ``tcp`` frame. ``autonomy`` [1] the autonomy
    level gamma, for the compliant robot's damping to the world ``(1 - gamma^2) D_c``
    (``compliant_damping``): required when ``D_c`` is not 0, else unused.

    Outputs (all from discrete state, updated every ``time_step``):
    ``joint_position_command`` [6] rad; ``wrench_commanded`` [6] the impedance
    wrench ``K x~ + D dx~/dt - D_w xdot`` at the TCP in the TCP frame; ``input_fault`` [1] 1
    while holding because of a non-finite input; ``wrench_conditioned`` [6] the
    tared, filtered, deadbanded F/T wrench used (TCP frame); ``wrench_net`` [6]
    ``s (h_imp + h)`` (TCP frame); ``virtual_joint_velocity`` [6] rad/s;
    ``taring`` [1] 1 during the tare window at start (command held);
    ``sensor_fault`` [1] the F/T fault code of this cycle
    (:data:`drake_vic.control.wrench_conditioning.SENSOR_FAULT_CODES`: 0 good, 1 non-finite, 2 saturated,
    3 stuck, 4 dropped, 5 implausible jump; on 1, 2, 3, 5 the command is held).

    The virtual arm is set to the measured joints by an initialization event (and on
    the first cycle with finite joints). The cycle is :meth:`FDCCCore.step
    <drake_vic.control.fdcc_core.FDCCCore.step>` (the readable core, or its fast path
    ``_fdcc_fast.FDCCFastCore``, chosen by ``fast_paths.use_fast_path("FDCC")`` when the
    system is built). Non-semantic caches: the controller-side MultibodyPlant and its
    context (:class:`~drake_vic.control.virtual_arm.VirtualArm`, ``core.arm``) are Python
    attributes.
    """

    def __init__(self, model_file_or_plant=None, *, config: FDCCConfig = None,
                 time_step: float = 0.002):
        super().__init__()
        config = dataclasses.replace(config) if config is not None else FDCCConfig()
        config.validate()
        self.config = config
        self.time_step = float(time_step)
        core_class = FDCCFastCore if use_fast_path("FDCC") else FDCCCore
        self._core = core_class(VirtualArm(model_file_or_plant, config), config, time_step)
        L = self._core.layout

        self._pose_desired = self.DeclareVectorInputPort("pose_desired", 7)
        self._twist_desired = self.DeclareVectorInputPort("twist_desired", 6)
        self._stiffness = self.DeclareVectorInputPort("stiffness", 6)
        self._damping = self.DeclareVectorInputPort("damping", 6)
        self._wrench = self.DeclareVectorInputPort("wrench_measured", 6)
        self._q_meas = self.DeclareVectorInputPort("joint_position_measured", 6)
        self._v_meas = self.DeclareVectorInputPort("joint_velocity_measured", 6)
        # optional: the cell's measured TCP pose and twist (else FK of the joints)
        self._pose_meas = self.DeclareVectorInputPort("pose_measured", 7)
        self._twist_meas = self.DeclareVectorInputPort("twist_measured", 6)
        # gamma, for the compliant robot's damping to the world (read only when D_c > 0)
        self._autonomy = self.DeclareVectorInputPort("autonomy", 1)
        self._damps_compliant = self._core.damps_compliant

        self._state = self.DeclareDiscreteState(L.size)
        self._state_group = int(self._state)  # a plain int: the cheaper binding
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self.time_step, offset_sec=0.0, update=self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)

        # the outputs: parts of the state (no direct feedthrough)
        output = self._declare_state_output
        self._q_cmd_out = output("joint_position_command", L.q_command)
        self._w_cmd_out = output("wrench_commanded", L.wrench_commanded)
        self._fault_out = output("input_fault", L.input_fault)
        self._w_cond_out = output("wrench_conditioned", L.wrench_conditioned)
        self._w_net_out = output("wrench_net", L.wrench_net)
        self._v_virtual_out = output("virtual_joint_velocity", L.v_virtual)
        self._sensor_fault_out = output("sensor_fault", L.sensor_fault)
        taring = self._core.conditioner.taring

        def calc_taring(context, out):
            x = context.get_discrete_state(self._state).value()
            out.SetAtIndex(0, 1.0 if taring(x) else 0.0)

        self._taring_out = self.DeclareVectorOutputPort(
            "taring", BasicVector(1), calc_taring, prerequisites_of_calc={self.xd_ticket()})

    @property
    def core(self) -> FDCCCore:
        """The control law (:class:`~drake_vic.control.fdcc_core.FDCCCore` or its fast
        path), its virtual arm ``core.arm``."""
        return self._core

    def _declare_state_output(self, name, index):
        """An output port of the state's part at ``index`` (an int or a slice)."""
        sl = index if isinstance(index, slice) else slice(index, index + 1)

        def calc(context, out):
            out.SetFromVector(context.get_discrete_state(self._state).value()[sl])

        return self.DeclareVectorOutputPort(name, BasicVector(sl.stop - sl.start), calc,
                                            prerequisites_of_calc={self.xd_ticket()})

    def _initialize(self, context, discrete_state):
        """Start the virtual arm at the measured joints, still."""
        x = context.get_discrete_state(self._state).value().copy()
        if self._q_meas.HasValue(context):
            self._core.initialize(x, self._q_meas.Eval(context))
        discrete_state.set_value(self._state, x)

    def _update(self, context, discrete_state):
        """One FDCC control cycle (:meth:`FDCCCore.step_floats`) on the state as floats.

        ``discrete_state`` holds the current state on entry (Drake initialises the update's
        output with it): read from it and packed back into it, one view for both.
        """
        x = discrete_state.get_mutable_value(self._state_group)
        st = x.tolist()
        if self._pose_meas.HasValue(context):
            pose, twist = self._pose_meas.Eval(context), self._twist_meas.Eval(context)
        else:
            pose = twist = None
        self._core.step_floats(
            st,
            self._pose_desired.Eval(context),
            self._twist_desired.Eval(context),
            self._stiffness.Eval(context),
            self._damping.Eval(context),
            self._wrench.Eval(context),
            self._q_meas.Eval(context),
            self._v_meas.Eval(context),
            pose,
            twist,
            self._autonomy.Eval(context)[0] if self._damps_compliant else 1.0,
        )
        # struct packs the floats into the vector's buffer at half the cost of
        # ndarray.__setitem__ from a list (the same doubles)
        _pack_state(x, 0, *st)
