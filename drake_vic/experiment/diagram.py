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

The controller's five systems are added by :func:`drake_vic.control.controller.add_controller`,
which can also wire them to a real UR5e driver: it takes the ports that a real cell
offers and returns the command port.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import Adder, LogVectorOutput, Multiplexer

from drake_vic.control.controller import ControllerSystems, PressOffset, add_controller
from drake_vic.experiment.scenario import Scenario, Timeline, build_timeline
from drake_vic.sim.disturbances import BoardMove, DisturbanceSource, Push
from drake_vic.sim.fault_injection import SensorFaultInjector
from drake_vic.sim.operator import SimulatedOperator
from drake_vic.sim.station import MakeWipingStation
from drake_vic.sim.ur5e_kinematics import X_tool0_handle, tcp_offset, ur5e_tcp_pose_twist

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
    # the desired pose the controller tracks: the DMP's, or while a held task resumes the
    # pose TaskResume holds and leads back
    "pose_desired": ("desired_source", "pose_desired"),
    "twist_desired": ("desired_source", "twist_desired"),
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
    "tank_pose_error": ("tank_qp", "pose_error"),
    "tank_twist_error": ("tank_qp", "twist_error"),
    "tank_sigma": ("tank_qp", "sigma"),
    "tank_violations": ("tank_qp", "tank_violations"),
    "tank_floor_uses": ("tank_qp", "tank_floor_uses"),
    "tank_power_filtered": ("autonomy_regulator", "tank_power_filtered"),
    "autonomy": ("autonomy_regulator", "autonomy"),
    "learning_factor": ("autonomy_regulator", "learning_factor"),
    "resuming": ("autonomy_regulator", "resuming"),  # 1 while a held task resumes
    # the task period the robot has: the AFO's, or with the timing follower its estimate of
    # the person's (T / (1 + s), without the proportional phase correction the DMP also gets);
    # from a resume of a held task on, T is the task's (TaskResume)
    "period": ("period_source", "period"),
    "periods": ("afo", "periods"),
    "selected_channel": ("afo", "selected_channel"),
    "fundamental_period": ("afo", "fundamental_period"),
    "learned_periods": ("periodic_dmp", "learned_periods"),
    "operator_wrench": ("operator_wrench_sum", None),
    "operator_grasping": ("operator", "grasping"),
    "hand_target": ("operator", "hand_target"),
    "friction_estimate": ("friction_lead", "friction_estimate"),  # zeros without the lead
    "press_depth": ("press_offset", "press_depth"),  # zeros without the press
    "timing_rate": ("timing_follower", "timing_rate"),  # zeros without the follower
    # the task recalled (its slot; -1 none) and the match's score: zeros without a library
    "recalled_task": ("task_recall", "recalled_task"),
    "recall_score": ("task_recall", "recall_score"),
}


def _add_sensor_faults(builder: DiagramBuilder, scenario: Scenario, wrench_measured):
    """The F/T reading corrupted on its way to the controller, when the scenario has faults."""
    if not scenario.sensor_faults:
        return wrench_measured
    injector = builder.AddNamedSystem(
        "sensor_fault_injector",
        SensorFaultInjector(scenario.sensor_faults, time_step=scenario.station.time_step))
    builder.Connect(wrench_measured, injector.GetInputPort("wrench_in"))
    return injector.GetOutputPort("wrench_out")


def _add_operator(builder: DiagramBuilder, scenario: Scenario, timeline: Timeline, station,
                  ctrl: ControllerSystems) -> SimulatedOperator:
    """The simulated person holding the handle, who feels the robot's autonomy."""
    X_TH = RigidTransform(tcp_offset()).inverse().multiply(X_tool0_handle()).GetAsMatrix4()
    operator = builder.AddNamedSystem(
        "operator", SimulatedOperator(timeline.segments, config=scenario.operator,
                                      X_TH=X_TH, time_step=scenario.station.time_step))
    builder.Connect(station.GetOutputPort("handle_pose"), operator.GetInputPort("handle_pose"))
    builder.Connect(station.GetOutputPort("handle_twist"), operator.GetInputPort("handle_twist"))
    # what the person feels of the robot taking over (read by a hand that lets go then)
    builder.Connect(ctrl.regulator.GetOutputPort("autonomy"),
                    operator.GetInputPort("perceived_autonomy"))
    return operator


def _add_disturbances(builder: DiagramBuilder, scenario: Scenario, timeline: Timeline):
    """The board moves and pushes after their releases; returns (displacement, wrench) ports."""
    releases = timeline.releases  # the scheduled ones: a hand may let go earlier
    moves = []
    for m in scenario.board_moves:
        start = releases[m.after_demonstration] + m.start
        back = start + m.duration + m.return_after if m.return_after >= 0 else None
        moves.append(BoardMove(start, m.duration, m.displacement, back))
    pushes = [Push(releases[p.after_demonstration] + p.start, p.duration, p.wrench)
              for p in scenario.pushes]
    if moves or pushes:
        disturbances = builder.AddNamedSystem("disturbances", DisturbanceSource(moves, pushes))
        return (disturbances.GetOutputPort("board_displacement"),
                disturbances.GetOutputPort("push_wrench"))
    # nothing scheduled: zeros, computed once
    board_displacement = builder.AddNamedSystem("no_board_move", ZeroSource(3)).get_output_port()
    push_wrench = builder.AddNamedSystem("no_push", ZeroSource(6)).get_output_port()
    return board_displacement, push_wrench


def _add_operator_wrench_sum(builder: DiagramBuilder, station, operator, push_wrench) -> Adder:
    """The station's operator wrench: the person's plus a push."""
    adder = builder.AddNamedSystem("operator_wrench_sum", Adder(2, 6))
    builder.Connect(operator.GetOutputPort("operator_wrench"), adder.get_input_port(0))
    builder.Connect(push_wrench, adder.get_input_port(1))
    builder.Connect(adder.get_output_port(), station.GetInputPort("operator_wrench"))
    return adder


def ctrl_follower(systems: dict):
    """The timing follower of ``systems`` (None without it)."""
    return systems.get("timing_follower")


def _add_logger(builder: DiagramBuilder, systems: dict, log_period: float) -> None:
    """One ``VectorLogSink`` behind a ``Multiplexer`` of every signal of LOGGED_SIGNALS."""
    ports = []
    for system_name, port_name in LOGGED_SIGNALS.values():
        system = systems[system_name]
        if system is None:  # a remedy this profile leaves out (its signals are scalars): 0
            system, port_name = builder.AddNamedSystem(
                f"no_{system_name}_{port_name}", ZeroSource(1)), None
        if system_name == "period_source" and system is ctrl_follower(systems):
            port_name = "period_estimate"
        elif system_name == "period_source" and system is not systems["afo"]:
            port_name = "period_resumed"  # (TaskResume, without the follower)
        if system_name == "desired_source" and system is not systems["periodic_dmp"]:
            port_name += "_resumed"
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


def build_wiping_diagram(
    *,
    scenario: Scenario,
    meshcat=None,
    timeline: Timeline | None = None,
    log_period: float | None = None,
    tasks=None,
) -> Diagram:
    """The closed-loop wiping cell of paper Fig. 1 for ``scenario``, as a Diagram named
    ``"drake_vic_wiping"``; every signal of :data:`LOGGED_SIGNALS` is logged at the control
    rate (``log_period``) by one ``VectorLogSink`` named ``"log"`` behind a ``Multiplexer``
    named ``"log_signals"`` that stacks them in :data:`LOGGED_SIGNALS` order
    (:func:`drake_vic.experiment.run.read_logs` splits them by key). ``tasks``: a task
    library's tasks for the controller (``add_controller``), None for none."""
    timeline = timeline or build_timeline(scenario)
    dt = scenario.station.time_step
    log_period = log_period or dt
    builder = DiagramBuilder()
    station = builder.AddNamedSystem(
        "wiping_station", MakeWipingStation(scenario.station, meshcat=meshcat))
    ctrl = add_controller(
        builder,
        config=scenario.controller,
        initial_pose=initial_tcp_pose(scenario.station),
        pose_measured=station.GetOutputPort("pose_measured"),
        twist_measured=station.GetOutputPort("twist_measured"),
        wrench_measured=_add_sensor_faults(builder, scenario,
                                           station.GetOutputPort("wrench_measured")),
        joint_position_measured=station.GetOutputPort("joint_position_measured"),
        joint_velocity_measured=station.GetOutputPort("joint_velocity_measured"),
        time_step=dt,
        tasks=tasks,
    )
    builder.Connect(ctrl.joint_position_command, station.GetInputPort("joint_position_command"))
    operator = _add_operator(builder, scenario, timeline, station, ctrl)
    board_displacement, push_wrench = _add_disturbances(builder, scenario, timeline)
    builder.Connect(board_displacement, station.GetInputPort("board_displacement"))
    adder = _add_operator_wrench_sum(builder, station, operator, push_wrench)
    systems = {"wiping_station": station, "operator": operator,
               "operator_wrench_sum": adder, "periodic_dmp": ctrl.dmp, "afo": ctrl.afo,
               "autonomy_regulator": ctrl.regulator, "tank_qp": ctrl.tank, "fdcc": ctrl.fdcc,
               "friction_lead": ctrl.friction_lead, "press_offset": ctrl.press,
               "timing_follower": ctrl.timing_follower, "task_recall": ctrl.recall,
               "period_source": ctrl.timing_follower or ctrl.resume or ctrl.afo,
               "desired_source": ctrl.resume or ctrl.dmp}
    _add_logger(builder, systems, log_period)
    diagram = builder.Build()
    diagram.set_name("drake_vic_wiping")
    return diagram
