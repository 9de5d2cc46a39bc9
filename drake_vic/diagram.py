"""The closed loop of paper Fig. 1: the station, the five controller systems, the simulated
operator, the disturbances and the loggers, wired in one named Diagram.

::

    station.pose_measured ──► PeriodicDMP, AFO, AutonomyRegulator, TankQP
    PeriodicDMP.pose_desired ─► AutonomyRegulator; (PressOffset) ─► TankQP, FDCC
    AFO.period ─► PeriodicDMP          AutonomyRegulator.learning_factor ─► PeriodicDMP, AFO
    AutonomyRegulator.autonomy ─► TankQP     TankQP.tank_power ─► AutonomyRegulator
    TankQP.stiffness, damping ─► FDCC        station.wrench_measured, joints ─► FDCC
    station.pose_measured, twist_measured ─► FDCC (its FK at the joints otherwise)
    FDCC.joint_position_command ─► station   operator + push ─► station.operator_wrench

The controller's five systems can be built apart from the station with
:func:`add_controller` (e.g. for a real UR5e driver): it takes the ports that a real cell
offers and returns the command port.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, OutputPort
from pydrake.systems.primitives import Adder, LogVectorOutput, Multiplexer

from drake_vic.autonomy import AutonomyRegulator
from drake_vic.disturbances import BoardMove, DisturbanceSource, Push
from drake_vic.energy_tank import TankQP
from drake_vic.faults import SensorFaultInjector
from drake_vic.fdcc import FDCC
from drake_vic.frequency_oscillator import AFO
from drake_vic.operator import SimulatedOperator
from drake_vic.periodic_dmp import PeriodicDMP
from drake_vic.scenario import ControllerConfig, Scenario, Timeline, build_timeline
from drake_vic.station import MakeWipingStation, X_tool0_handle, tcp_offset, ur5e_tcp_pose_twist

__all__ = [
    "LOGGED_SIGNALS",
    "LOGGER",
    "LOG_MUX",
    "ControllerSystems",
    "PressOffset",
    "ZeroSource",
    "add_controller",
    "build_wiping_diagram",
    "initial_tcp_pose",
]


class PressOffset(LeafSystem):
    """Optional remedy for the low contact force at shallow learned depth: moves the desired
    pose ``gamma * offset`` metres along the desired TCP z axis (into the surface).

    .. pydrake_system::

        name: PressOffset
        input_ports:
        - pose_desired
        - autonomy
        output_ports:
        - pose_desired_pressed

    ``pose_desired`` [7] base frame (p, q_wxyz); ``autonomy`` [1] (gamma);
    ``pose_desired_pressed`` [7] base frame. With ``offset = 0`` it is the identity (the
    paper's method; :func:`add_controller` then leaves it out and wires the DMP's pose
    directly). Direct feedthrough: both inputs come from state outputs (DMP, regulator),
    so no algebraic loop.
    """

    def __init__(self, offset: float):
        super().__init__()
        self._offset = float(offset)
        self._pose_in = self.DeclareVectorInputPort("pose_desired", 7)
        self._gamma_in = self.DeclareVectorInputPort("autonomy", 1)
        self.DeclareVectorOutputPort("pose_desired_pressed", 7, self._calc)

    def _calc(self, context, output):
        # in floats (numpy's per-call cost dominates on a 7-vector); the same operations
        px, py, pz, w, x, y, z = pose = self._pose_in.Eval(context).tolist()
        if self._offset != 0.0 and math.isfinite(sum(pose)):
            d = self._gamma_in.Eval(context).tolist()[0] * self._offset
            # the desired TCP z axis: the third column of quat_to_rotation(q)
            pose[0] = px + d * (2 * (x * z + w * y))
            pose[1] = py + d * (2 * (y * z - w * x))
            pose[2] = pz + d * (1 - 2 * (x * x + y * y))
        output.get_mutable_value()[:] = pose


class ZeroSource(LeafSystem):
    """A zero vector of ``size``, computed once: its output depends on nothing, so systems
    downstream (e.g. the station's board reference) are not recomputed every step. (Drake's
    ``ConstantVectorSource`` output depends on all sources, time included, in drake 1.51.)

    .. pydrake_system::

        name: ZeroSource
        output_ports:
        - y0
    """

    def __init__(self, size: int):
        super().__init__()
        self.DeclareVectorOutputPort("y0", int(size), lambda context, output: output.SetZero(),
                                     prerequisites_of_calc={self.nothing_ticket()})


@dataclass
class ControllerSystems:
    """Handles of the five controller systems added by :func:`add_controller`."""

    dmp: PeriodicDMP
    afo: AFO
    regulator: AutonomyRegulator
    tank: TankQP
    fdcc: FDCC
    press: PressOffset | None  # None when config.press_offset == 0 (the identity)
    joint_position_command: OutputPort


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
) -> ControllerSystems:
    """Add the five systems of paper Fig. 1 to ``builder``, wired to a cell's ports.

    ``initial_pose`` (7, base frame) is the DMP's start and goal (paper Sec. III-A).
    """
    dmp = builder.AddNamedSystem(
        "periodic_dmp", PeriodicDMP(initial_pose=initial_pose, config=config.dmp,
                                    time_step=time_step))
    afo = builder.AddNamedSystem("afo", AFO(config=config.afo, time_step=time_step))
    regulator = builder.AddNamedSystem(
        "autonomy_regulator", AutonomyRegulator(config=config.autonomy, time_step=time_step))
    tank = builder.AddNamedSystem("tank_qp", TankQP(config=config.tank, time_step=time_step))
    # FDCC saturates the impedance wrench at the tank's bounds (fdcc.py, last safety layer)
    fdcc_config = dataclasses.replace(config.fdcc, wrench_max=list(config.tank.h_max),
                                      wrench_min=list(config.tank.h_min_vector()))
    fdcc = builder.AddNamedSystem(
        "fdcc", FDCC(model_file, config=fdcc_config, time_step=time_step))
    # the press offset only when it is used (with 0 it is the identity: skip its callback)
    press = None
    if config.press_offset != 0.0:
        press = builder.AddNamedSystem("press_offset", PressOffset(config.press_offset))

    c = builder.Connect
    for port in (dmp.GetInputPort("pose_measured"), afo.GetInputPort("pose_measured"),
                 regulator.GetInputPort("pose_measured"), tank.GetInputPort("pose_measured")):
        c(pose_measured, port)
    c(twist_measured, regulator.GetInputPort("twist_measured"))
    c(twist_measured, tank.GetInputPort("twist_measured"))
    c(regulator.GetOutputPort("learning_factor"), dmp.GetInputPort("learning_factor"))
    c(regulator.GetOutputPort("learning_factor"), afo.GetInputPort("learning_factor"))
    c(afo.GetOutputPort("period"), dmp.GetInputPort("period"))
    c(dmp.GetOutputPort("pose_desired"), regulator.GetInputPort("pose_desired"))
    pose_desired = dmp.GetOutputPort("pose_desired")
    if press is not None:
        c(pose_desired, press.GetInputPort("pose_desired"))
        c(regulator.GetOutputPort("autonomy"), press.GetInputPort("autonomy"))
        pose_desired = press.GetOutputPort("pose_desired_pressed")
    c(pose_desired, tank.GetInputPort("pose_desired"))
    c(pose_desired, fdcc.GetInputPort("pose_desired"))
    c(dmp.GetOutputPort("twist_desired"), tank.GetInputPort("twist_desired"))
    c(dmp.GetOutputPort("twist_desired"), fdcc.GetInputPort("twist_desired"))
    c(regulator.GetOutputPort("autonomy"), tank.GetInputPort("autonomy"))
    c(tank.GetOutputPort("tank_power"), regulator.GetInputPort("tank_power"))
    c(tank.GetOutputPort("stiffness"), fdcc.GetInputPort("stiffness"))
    c(tank.GetOutputPort("damping"), fdcc.GetInputPort("damping"))
    c(wrench_measured, fdcc.GetInputPort("wrench_measured"))
    c(joint_position_measured, fdcc.GetInputPort("joint_position_measured"))
    c(joint_velocity_measured, fdcc.GetInputPort("joint_velocity_measured"))
    # the cell's TCP measurement: FDCC then skips its own FK at the measured joints
    c(pose_measured, fdcc.GetInputPort("pose_measured"))
    c(twist_measured, fdcc.GetInputPort("twist_measured"))
    return ControllerSystems(dmp, afo, regulator, tank, fdcc, press,
                             fdcc.GetOutputPort("joint_position_command"))


def initial_tcp_pose(station_config) -> np.ndarray:
    """TCP pose (7, base frame) at the station's initial joint positions (FK)."""
    q0 = np.asarray(station_config.initial_joint_positions, float)
    pose, _ = ur5e_tcp_pose_twist(q0, np.zeros(6))
    return pose


LOG_MUX = "log_signals"  # the Multiplexer stacking the logged signals
LOGGER = "log"  # the VectorLogSink sampling that stack

# log key -> (system name, output port name)
LOGGED_SIGNALS = {
    "pose": ("wiping_station", "pose_measured"),
    "twist": ("wiping_station", "twist_measured"),
    "pose_desired": ("periodic_dmp", "pose_desired"),
    "twist_desired": ("periodic_dmp", "twist_desired"),
    "wrench_measured": ("wiping_station", "wrench_measured"),
    "contact_wrench": ("wiping_station", "contact_wrench"),
    "tcp_pose_world": ("wiping_station", "tcp_pose_world"),
    "board_pose": ("wiping_station", "board_pose"),
    "joint_position_measured": ("wiping_station", "joint_position_measured"),
    "joint_position_command": ("fdcc", "joint_position_command"),
    "wrench_commanded": ("fdcc", "wrench_commanded"),
    "input_fault": ("fdcc", "input_fault"),
    "sensor_fault": ("fdcc", "sensor_fault"),
    "stiffness": ("tank_qp", "stiffness"),
    "damping": ("tank_qp", "damping"),
    "stiffness_desired": ("tank_qp", "stiffness_desired"),
    "tank_energy": ("tank_qp", "tank_energy"),
    "tank_power": ("tank_qp", "tank_power"),
    "qp_failures": ("tank_qp", "qp_failures"),
    "tank_power_filtered": ("autonomy_regulator", "tank_power_filtered"),
    "autonomy": ("autonomy_regulator", "autonomy"),
    "learning_factor": ("autonomy_regulator", "learning_factor"),
    "period": ("afo", "period"),
    "periods": ("afo", "periods"),
    "operator_wrench": ("operator_wrench_sum", None),
    "operator_grasping": ("operator", "grasping"),
    "hand_target": ("operator", "hand_target"),
}


def build_wiping_diagram(
    *,
    scenario: Scenario,
    meshcat=None,
    timeline: Timeline | None = None,
    log_period: float | None = None,
) -> Diagram:
    """The closed-loop wiping cell of paper Fig. 1 for ``scenario``, as a Diagram named
    ``"drake_vic_wiping"``; every signal of :data:`LOGGED_SIGNALS` is logged at the control
    rate (``log_period``) by one ``VectorLogSink`` named ``"log"`` behind a ``Multiplexer``
    named ``"log_signals"`` that stacks them in :data:`LOGGED_SIGNALS` order
    (:func:`drake_vic.run.read_logs` splits them by key)."""
    timeline = timeline or build_timeline(scenario)
    dt = scenario.station.time_step
    log_period = log_period or dt
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(
        "wiping_station", MakeWipingStation(scenario.station, meshcat=meshcat))
    wrench_measured = station.GetOutputPort("wrench_measured")
    if scenario.sensor_faults:  # the F/T reading corrupted on its way to the controller
        injector = builder.AddNamedSystem(
            "sensor_fault_injector", SensorFaultInjector(scenario.sensor_faults, time_step=dt))
        builder.Connect(wrench_measured, injector.GetInputPort("wrench_in"))
        wrench_measured = injector.GetOutputPort("wrench_out")
    ctrl = add_controller(
        builder,
        config=scenario.controller,
        initial_pose=initial_tcp_pose(scenario.station),
        pose_measured=station.GetOutputPort("pose_measured"),
        twist_measured=station.GetOutputPort("twist_measured"),
        wrench_measured=wrench_measured,
        joint_position_measured=station.GetOutputPort("joint_position_measured"),
        joint_velocity_measured=station.GetOutputPort("joint_velocity_measured"),
        time_step=dt,
    )
    builder.Connect(ctrl.joint_position_command, station.GetInputPort("joint_position_command"))

    X_TH = RigidTransform(tcp_offset()).inverse().multiply(X_tool0_handle()).GetAsMatrix4()
    operator = builder.AddNamedSystem(
        "operator", SimulatedOperator(timeline.segments, config=scenario.operator,
                                      X_TH=X_TH, time_step=dt))
    builder.Connect(station.GetOutputPort("handle_pose"), operator.GetInputPort("handle_pose"))
    builder.Connect(station.GetOutputPort("handle_twist"), operator.GetInputPort("handle_twist"))

    releases = timeline.releases
    moves = []
    for m in scenario.board_moves:
        start = releases[m.after_demonstration] + m.start
        back = start + m.duration + m.return_after if m.return_after >= 0 else None
        moves.append(BoardMove(start, m.duration, m.displacement, back))
    pushes = [Push(releases[p.after_demonstration] + p.start, p.duration, p.wrench)
              for p in scenario.pushes]
    if moves or pushes:
        disturbances = builder.AddNamedSystem("disturbances", DisturbanceSource(moves, pushes))
        board_displacement = disturbances.GetOutputPort("board_displacement")
        push_wrench = disturbances.GetOutputPort("push_wrench")
    else:  # nothing scheduled: zeros, computed once
        board_displacement = builder.AddNamedSystem(
            "no_board_move", ZeroSource(3)).get_output_port()
        push_wrench = builder.AddNamedSystem("no_push", ZeroSource(6)).get_output_port()
    builder.Connect(board_displacement, station.GetInputPort("board_displacement"))
    adder = builder.AddNamedSystem("operator_wrench_sum", Adder(2, 6))
    builder.Connect(operator.GetOutputPort("operator_wrench"), adder.get_input_port(0))
    builder.Connect(push_wrench, adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), station.GetInputPort("operator_wrench"))

    systems = {"wiping_station": station, "operator": operator,
               "operator_wrench_sum": adder, "periodic_dmp": ctrl.dmp, "afo": ctrl.afo,
               "autonomy_regulator": ctrl.regulator, "tank_qp": ctrl.tank, "fdcc": ctrl.fdcc}
    ports = []
    for system_name, port_name in LOGGED_SIGNALS.values():
        system = systems[system_name]
        ports.append(system.get_output_port() if port_name is None
                     else system.GetOutputPort(port_name))
    # One logger for all the signals: a Multiplexer stacks them in LOGGED_SIGNALS order
    # (C++, one copy) and one VectorLogSink samples the stack; 26 sinks, each with its own
    # publish event, cost ~150 us per 2 ms step (measured). read_logs splits the columns.
    mux = builder.AddNamedSystem(LOG_MUX, Multiplexer([p.size() for p in ports]))
    for i, port in enumerate(ports):
        builder.Connect(port, mux.get_input_port(i))
    logger = LogVectorOutput(mux.get_output_port(), builder, log_period)
    logger.set_name(LOGGER)
    diagram = builder.Build()
    diagram.set_name("drake_vic_wiping")
    return diagram
