"""The simulated wiping cell: a ceiling-mounted UR5e with a wrist F/T sensor, a handle and a
dish sponge, above a table with a straight edge, a movable wooden board and a T-slot
aluminium profile (paper Sec. III-A, Fig. 2).

The robot is **ceiling-mounted as in the paper**: ``base_link`` hangs from the ceiling with
its z axis pointing down (world -z). The controller side sees only what a real UR5e cell
offers: joint position servos taking a 6-vector command at 500 Hz, measured joints, the
TCP pose/twist from forward kinematics of the measured joints, and the wrist F/T sensor.
Ground truth (contact wrench, world poses) is exported for analysis and the simulated
operator only.

Physics: a discrete ``MultibodyPlant`` (2 ms, hydroelastic with point-contact fallback,
contact approximation "lagged" by default, see ``StationConfig``). Joint servos are the
plant's implicit PD actuators (stiff gains like a real UR, clipped at the URDF effort
limits) tracking ``[q_cmd, v_cmd]`` with ``v_cmd`` the finite difference of the command,
plus gravity feed-forward (of the arm with the tool, and of the board) on the actuation
port. The sponge is a compliant hydroelastic box (9 x 6 x 3 cm, 3e3 Pa, friction 0.25)
against rigid hydroelastic surfaces: pressed 1 cm into the board it holds 6.8 N with no
measurable ripple (a single box in point contact chatters; stiffer sponges chattered with
FDCC in a prototype). Drake's box pressure field is ``E d / h`` (``d`` the distance to the
box's boundary, ``h`` its smallest half size): it peaks at half the box's thickness, and a
sponge pressed deeper than that holds less force the deeper it goes, until it passes through
the surface. The collision box therefore reaches 3 cm up from the sponge's top (9 x 6 x 6
cm, its contact face the sponge's, ``h`` = 3 cm) with the modulus times
``SPONGE_MODULUS_SCALE`` = 2: the same ``E d / 1.5 cm`` as the 3 cm box in the sponge's lower
half, then growing on through its whole thickness (12.4 N at 2.5 cm on a rigid plane, where
the 3 cm box held 0.7 N); past 3 cm, where a real holder would touch, it falls in its turn.

The cell as data: which models are loaded and where they are welded is Drake model
directives, ``models/wiping_station.dmd.yaml`` (``package://drake_vic_models/...``, the
``models/`` folder). :func:`station_directives` loads that file and sets the weld poses of
the robot base and of the surfaces (:mod:`drake_vic.sim.surfaces`) from ``StationConfig``,
which keeps them with the physics and sensor parameters; the file's own poses are the
defaults. Default layout (world, m): base_link at (0, 0, 1.70), z down; table top centre
(0.15, 0, 0.75) with its straight edge along y at x = 0.65; board (0.40 x 0.30 x 0.018)
top centre (0.38, 0.18, 0.768); T-slot profile (90 x 90 mm, 0.45 m along x) top centre
(0.38, -0.20, 0.84), 45 deg chamfers on its top edges. Initial joints: TCP pointing down
(tcp z = world -z, tcp x = world x) 5 cm above the board's centre, wrist_2 at -pi/2.
The ports are documented in :func:`MakeWipingStation`.

Frames (world W: z up, floor at z = 0):
  base_link B (z down), tool0 (flange), ft_sensor (sensor body, welded to tool0),
  tool (tool body, child of the weld ``ft_sensor_weld``), tcp T (sponge contact face,
  ``X_tool0_tcp = (0, 0, 0.16) m``), handle H (operator grasp). The UR5e's DH chain and
  the tool's fixed offsets are in :mod:`drake_vic.sim.ur5e_kinematics`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from drake_vic.config_util import (
    ConfigError,
    require_finite,
    require_in_range,
    require_length,
    require_nonnegative,
    require_positive,
)
from drake_vic.control.pose_math import quat_to_rotation, rotation_to_quat
from drake_vic.paths import add_models_package, model_path
from drake_vic.sim.ft_reading import ft_reading_at_tcp, shift_wrench
from drake_vic.sim.surfaces import SURFACES, surface_by_name
from drake_vic.sim.ur5e_kinematics import UR5E_JOINT_NAMES, solve_tcp_ik, ur5e_tcp_pose_twist

__all__ = [
    "X_WB",
    "AddWipingStation",
    "MakeWipingStation",
    "StationConfig",
    "WipingStationHandles",
    "demo",
    "ft_reading_at_tcp",
    "press_configuration",
    "shift_wrench",
    "station_directives",
    "surface_top_frame",
]

# --------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------


@dataclass
class StationConfig:
    """The simulated cell. Poses are world frame (z up, floor at 0), angles roll-pitch-yaw
    (rad, fixed axes X-Y-Z). Surface poses are the centre of each surface's top face, z up."""

    time_step: float = 0.002  # [s] plant step and 500 Hz command/sensor rate (paper: UR5e)
    # the plant's discrete contact approximation, lagged | similar | sap. Lagged: the friction
    # cone at the previous step's normal force (under sap a sliding sponge pressed harder the
    # faster it slid: docs/design/safety.md)
    discrete_contact_approximation: str = "lagged"
    # ceiling mount: base_link 1.70 m above the floor, z down
    base_position: list[float] = field(default_factory=lambda: [0.0, 0.0, 1.70])  # [m]
    base_rpy: list[float] = field(default_factory=lambda: [math.pi, 0.0, 0.0])  # [rad]
    # TCP pointing down (tcp z = world -z, tcp x = world x) 5 cm above the board centre;
    # wrist_2 at -pi/2 (far from the wrist singularity), elbow bent
    initial_joint_positions: list[float] = field(
        default_factory=lambda: [-0.11979, -2.93874, 1.67141, 2.83813, -1.57080, -1.45101]
    )  # [rad]
    # joint position servos (PD of the discrete plant's actuators, SAP: implicit)
    servo_kp: list[float] = field(
        default_factory=lambda: [20000.0, 20000.0, 10000.0, 2000.0, 2000.0, 1000.0]
    )  # [N m/rad]
    servo_kd: list[float] = field(
        default_factory=lambda: [400.0, 400.0, 200.0, 20.0, 20.0, 10.0]
    )  # [N m s/rad]
    # desired joint velocity fed to the servos: finite difference of the command (True)
    # or zero (False). Measured, TCP following a 5 cm / 2 s sine pressed on the board:
    # max TCP error 0.76 mm (True) vs 4.8 mm (False)
    servo_velocity_from_command: bool = True
    # sponge: compliant hydroelastic, 9 x 6 x 3 cm (Drake gets twice this on a 6 cm box, station.py)
    sponge_hydroelastic_modulus: float = 3.0e3  # [Pa]
    sponge_hunt_crossley_dissipation: float = 10.0  # [s/m] used by "lagged" and "similar"
    sponge_relaxation_time: float = 0.01  # [s] linear dissipation, used by "sap" only
    friction: float = 0.25  # [-] Coulomb, sponge and all surfaces (combined = this value)
    # surfaces: centre of the top face, z up
    table_top_position: list[float] = field(
        default_factory=lambda: [0.15, 0.0, 0.75]
    )  # [m] 1.0 x 1.2 m top, straight edge along y at x = 0.65
    table_rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # [rad]
    board_top_position: list[float] = field(
        default_factory=lambda: [0.38, 0.18, 0.768]
    )  # [m] 18 mm board lying on the table
    board_rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # [rad]
    tslot_top_position: list[float] = field(
        default_factory=lambda: [0.38, -0.20, 0.84]
    )  # [m] 90 x 90 mm profile on the table, along world x
    tslot_rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # [rad]
    # board actuators (3 prismatic joints x, y, z)
    board_kp: float = 2.0e5  # [N/m]
    board_kd: float = 1.0e3  # [N s/m]
    # wrist F/T sensor (BOTA SensONE-like)
    ft_force_noise_std: float = 0.0  # [N] per axis, Gaussian
    ft_torque_noise_std: float = 0.0  # [N m] per axis, Gaussian
    ft_bias: list[float] = field(default_factory=lambda: [0.0] * 6)  # (f [N], tau [N m]), TCP
    seed: int = 0  # noise seed

    def validate(self) -> None:
        require_in_range("time_step", self.time_step, 1e-4, 0.05)
        if self.discrete_contact_approximation not in ("sap", "lagged", "similar"):
            # (tamsi: the plant's PD servos are supported by the SAP-based ones only)
            raise ConfigError(f"discrete_contact_approximation = "
                              f"{self.discrete_contact_approximation!r}: expected one of "
                              "'sap', 'lagged', 'similar'")
        for name in ("base_position", "base_rpy", "table_top_position", "table_rpy",
                     "board_top_position", "board_rpy", "tslot_top_position", "tslot_rpy"):
            require_length(name, getattr(self, name), 3)
            require_finite(name, getattr(self, name))
        for name in ("initial_joint_positions", "servo_kp", "servo_kd", "ft_bias"):
            require_length(name, getattr(self, name), 6)
        require_in_range("initial_joint_positions", self.initial_joint_positions,
                         -2 * math.pi, 2 * math.pi)
        require_positive("servo_kp", self.servo_kp)
        require_nonnegative("servo_kd", self.servo_kd)
        require_in_range("sponge_hydroelastic_modulus", self.sponge_hydroelastic_modulus,
                         1.0, 1e9)
        require_nonnegative("sponge_hunt_crossley_dissipation",
                            self.sponge_hunt_crossley_dissipation)
        require_nonnegative("sponge_relaxation_time", self.sponge_relaxation_time)
        require_in_range("friction", self.friction, 0.0, 2.0, low_open=True)
        require_positive("board_kp", self.board_kp)
        require_nonnegative("board_kd", self.board_kd)
        require_nonnegative("ft_force_noise_std", self.ft_force_noise_std)
        require_nonnegative("ft_torque_noise_std", self.ft_torque_noise_std)
        require_finite("ft_bias", self.ft_bias)
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ConfigError(f"seed = {self.seed!r}: expected an integer >= 0")




# --------------------------------------------------------------------------------------
# The cell's models and welds: models/wiping_station.dmd.yaml, poses from the config
# --------------------------------------------------------------------------------------

#: The directives file of the cell (models/, see :func:`station_directives`).
STATION_DIRECTIVES = "wiping_station.dmd.yaml"
#: Model instances of the directives besides the surfaces (drake_vic.sim.surfaces).
ARM_MODEL = "ur5e"
TOOL_MODEL = "wiping_tool"
# the sponge's collision box (models/wiping_tool.sdf) is 6 cm thick for the 3 cm sponge: its
# smallest half size, 3 cm, is twice the sponge's 1.5 cm, so E_drake = 2 E keeps E d / 1.5 cm
SPONGE_MODULUS_SCALE = 2.0


def _weld_pose(position, rpy):
    """``position`` [m] and roll-pitch-yaw ``rpy`` [rad] as a directive's ``X_PC`` (Drake's
    ``schema.Transform``, angles in degrees as in the directives file)."""
    from pydrake.common.schema import Transform

    X = Transform()
    X.translation = [float(v) for v in position]
    X.set_rotation_rpy_deg([math.degrees(float(v)) for v in rpy])
    return X


def _config_welds(config: StationConfig) -> dict:
    """The welds whose pose is config, by the welded (child) frame's scoped name:
    ``child -> (position [m], rpy [rad])`` in world."""
    welds = {f"{ARM_MODEL}::base_link": (config.base_position, config.base_rpy)}
    for s in SURFACES:
        welds[s.weld_child] = (getattr(config, s.position_field), getattr(config, s.rpy_field))
    return welds


def station_directives(config: StationConfig | None = None):
    """The cell's ``ModelDirectives``: ``models/wiping_station.dmd.yaml`` (the models, the
    tool on the flange, the welds) with the weld poses of the robot base and of the three
    surfaces replaced by the config's (``base_position``/``base_rpy``,
    ``{surface}_top_position``/``{surface}_rpy``)."""
    from pydrake.multibody.parsing import LoadModelDirectives, ModelDirectives

    config = config or StationConfig()
    poses = _config_welds(config)
    directives = []
    for directive in LoadModelDirectives(model_path(STATION_DIRECTIVES)).directives:
        weld = directive.add_weld  # (a copy: pybind11 returns the optional by value)
        if weld is not None and weld.child in poses:
            weld.X_PC = _weld_pose(*poses.pop(weld.child))
            directive.add_weld = weld
        directives.append(directive)
    if poses:
        raise RuntimeError(f"{STATION_DIRECTIVES}: no add_weld of {sorted(poses)}")
    return ModelDirectives(directives=directives)


def X_WB(config: StationConfig | None = None):
    """World pose of ``base_link`` (ceiling mount: z down), the weld of the directives."""
    config = config or StationConfig()
    return _weld_pose(config.base_position, config.base_rpy).GetDeterministicValue()


def surface_top_frame(config: StationConfig | None, name: str):
    """World pose of the centre of the top face of ``"table"``, ``"board"`` (at zero
    displacement) or ``"tslot"``, z up (normal out of the face): the surface's weld."""
    config = config or StationConfig()
    s = surface_by_name(name)
    return _weld_pose(getattr(config, s.position_field),
                      getattr(config, s.rpy_field)).GetDeterministicValue()


# --------------------------------------------------------------------------------------
# The station
# --------------------------------------------------------------------------------------


@dataclass
class WipingStationHandles:
    """What :func:`AddWipingStation` adds: plant, scene graph, model instances, frames,
    systems and the ports to connect/export (``inputs``/``outputs`` map the station port
    names to ports of systems inside the builder)."""

    plant: object
    scene_graph: object
    arm: object
    tool: object
    table: object
    board: object
    tslot: object
    base_frame: object
    tool0_frame: object
    tcp_frame: object
    handle_frame: object
    ft_sensor_weld: object
    tool_body: object
    inputs: dict = dataclasses.field(default_factory=dict)
    outputs: dict = dataclasses.field(default_factory=dict)
    systems: dict = dataclasses.field(default_factory=dict)
    config: StationConfig | None = None

    def set_default_state(self, plant_context, q=None) -> None:
        """Arm at ``q`` (default: the configured initial joints), at rest; board at rest."""
        q = self.config.initial_joint_positions if q is None else q
        self.plant.SetPositions(plant_context, self.arm, np.asarray(q, dtype=float))
        self.plant.SetVelocities(plant_context, self.arm, np.zeros(6))


def _override_proximity(scene_graph, plant, geometry_ids, *, modulus=None, hc=None,
                        relaxation=None, friction=None):
    """Replaces the given geometries' contact material values from the config."""
    from pydrake.geometry import RoleAssign
    from pydrake.multibody.plant import CoulombFriction

    inspector = scene_graph.model_inspector()
    for gid in geometry_ids:
        props = inspector.GetProximityProperties(gid)
        if props is None:
            continue
        props = props.__class__(props)
        if modulus is not None:
            props.UpdateProperty("hydroelastic", "hydroelastic_modulus", float(modulus))
        if hc is not None:
            props.UpdateProperty("material", "hunt_crossley_dissipation", float(hc))
        if relaxation is not None:
            props.UpdateProperty("material", "relaxation_time", float(relaxation))
        if friction is not None:
            props.UpdateProperty("material", "coulomb_friction",
                                 CoulombFriction(float(friction), float(friction)))
        scene_graph.AssignRole(plant.get_source_id(), gid, props, RoleAssign.kReplace)


def _actuator_of(plant, joint):
    """The actuator of ``joint`` (the plant not finalized yet: GetJointActuatorIndices
    needs Finalize)."""
    from pydrake.multibody.tree import JointActuatorIndex

    for i in range(plant.num_actuators()):
        actuator = plant.get_joint_actuator(JointActuatorIndex(i))
        if actuator.joint().index() == joint.index():
            return actuator
    raise RuntimeError(f"joint {joint.name()} has no actuator in its model file")


def _add_plant(builder, config: StationConfig):
    """The plant with the directives' models and welds, the servos' and board drives' PD
    gains, the contact materials and the collision filters; returns ``(plant, scene_graph,
    sponge_ids)``."""
    from pydrake.geometry import CollisionFilterDeclaration
    from pydrake.multibody.parsing import Parser, ProcessModelDirectives
    from pydrake.multibody.plant import (
        AddMultibodyPlant,
        MultibodyPlantConfig,
    )
    from pydrake.multibody.tree import PdControllerGains

    plant, scene_graph = AddMultibodyPlant(
        MultibodyPlantConfig(time_step=config.time_step,
                             discrete_contact_approximation=config.discrete_contact_approximation,
                             contact_model="hydroelastic_with_fallback"),
        builder,
    )
    plant.set_name("plant")
    # the models and welds (models/wiping_station.dmd.yaml, poses from the config)
    parser = Parser(plant)
    add_models_package(parser)
    ProcessModelDirectives(station_directives(config), parser)
    arm = plant.GetModelInstanceByName(ARM_MODEL)
    tool = plant.GetModelInstanceByName(TOOL_MODEL)
    table, board, tslot = (plant.GetModelInstanceByName(surface_by_name(name).model)
                           for name in ("table", "board", "tslot"))

    # PD gains on the actuators (before Finalize): the arm's joint position servos (the
    # URDF's transmissions give one actuator per joint with UR's effort limits) and the
    # board drives (the SDF's effort limits give one actuator per prismatic joint)
    for i, name in enumerate(UR5E_JOINT_NAMES):
        _actuator_of(plant, plant.GetJointByName(name, arm)).set_controller_gains(
            PdControllerGains(p=config.servo_kp[i], d=config.servo_kd[i]))
    for name in ("board_x", "board_y", "board_z"):
        _actuator_of(plant, plant.GetJointByName(name, board)).set_controller_gains(
            PdControllerGains(p=config.board_kp, d=config.board_kd))

    # contact materials from the config
    tool_body = plant.GetBodyByName("tool", tool)
    sponge_ids = plant.GetCollisionGeometriesForBody(tool_body)
    _override_proximity(scene_graph, plant, sponge_ids,
                        modulus=SPONGE_MODULUS_SCALE * config.sponge_hydroelastic_modulus,
                        hc=config.sponge_hunt_crossley_dissipation,
                        relaxation=config.sponge_relaxation_time, friction=config.friction)
    surface_ids = []
    for instance in (table, board, tslot):
        for body_index in plant.GetBodyIndices(instance):
            surface_ids += plant.GetCollisionGeometriesForBody(plant.get_body(body_index))
    _override_proximity(scene_graph, plant, surface_ids, friction=config.friction)

    plant.Finalize()

    # collision filters: robot-robot, robot-tool; board-table/tslot (the board floats)
    def body_set(*instances):
        bodies = [plant.get_body(b) for m in instances for b in plant.GetBodyIndices(m)]
        return plant.CollectRegisteredGeometries(bodies)

    filters = scene_graph.collision_filter_manager()
    filters.Apply(CollisionFilterDeclaration().ExcludeWithin(body_set(arm, tool)))
    filters.Apply(CollisionFilterDeclaration().ExcludeBetween(body_set(board),
                                                              body_set(table, tslot)))
    filters.Apply(CollisionFilterDeclaration().ExcludeBetween(body_set(table), body_set(tslot)))
    return plant, scene_graph, sponge_ids


def _add_servo_inputs(builder, plant, arm, config: StationConfig):
    """The joint position servos' desired state ``[q_cmd, v_cmd]`` from the command and the
    gravity feed-forward of every actuated joint; returns ``(command_input, interpolator,
    gravity)`` (``interpolator`` None when ``v_cmd = 0``)."""
    from pydrake.systems.controllers import InverseDynamics
    from pydrake.systems.primitives import (
        ConstantVectorSource,
        MatrixGain,
        Multiplexer,
        StateInterpolatorWithDiscreteDerivative,
    )

    # joint position servos: command -> desired state [q_cmd, v_cmd]
    if config.servo_velocity_from_command:
        interpolator = builder.AddNamedSystem(
            "joint_command_interpolator",
            StateInterpolatorWithDiscreteDerivative(6, config.time_step,
                                                    suppress_initial_transient=True))
        command_input = interpolator.get_input_port()
        builder.Connect(interpolator.get_output_port(), plant.get_desired_state_input_port(arm))
    else:
        mux = builder.AddNamedSystem("joint_command_mux", Multiplexer([6, 6]))
        zero = builder.AddNamedSystem("zero_velocity", ConstantVectorSource(np.zeros(6)))
        builder.Connect(zero.get_output_port(), mux.get_input_port(1))
        command_input = mux.get_input_port(0)
        builder.Connect(mux.get_output_port(), plant.get_desired_state_input_port(arm))
        interpolator = None

    # gravity feed-forward of every actuated joint (arm incl. tool, board)
    gravity = builder.AddNamedSystem(
        "gravity_feedforward",
        InverseDynamics(plant, InverseDynamics.InverseDynamicsMode.kGravityCompensation))
    builder.Connect(plant.get_state_output_port(), gravity.get_input_port_estimated_state())
    B = plant.MakeActuationMatrix()  # [nv, nu], one actuator per joint: B^T selects
    select = builder.AddNamedSystem("gravity_to_actuators", MatrixGain(B.T))
    builder.Connect(gravity.get_output_port_generalized_force(), select.get_input_port())
    builder.Connect(select.get_output_port(), plant.get_actuation_input_port())
    return command_input, interpolator, gravity


def _add_arm_measurements(builder, plant, arm, config: StationConfig):
    """The TCP pose and twist by forward kinematics, split, and the joints, split; returns
    ``(measurements, tcp_parts, joints, quat_reference_W)``."""
    from pydrake.systems.primitives import Demultiplexer

    from drake_vic.sim import station_systems

    q_initial = np.asarray(config.initial_joint_positions, dtype=float)
    quat_reference_B = ur5e_tcp_pose_twist(q_initial, np.zeros(6))[0][3:]
    # tcp and handle share the tool's orientation: one world reference serves both
    quat_reference_W = rotation_to_quat(
        X_WB(config).rotation().matrix() @ quat_to_rotation(quat_reference_B))
    measurements = builder.AddNamedSystem("arm_measurements",
                                          station_systems.ArmMeasurements(quat_reference_B))
    builder.Connect(plant.get_state_output_port(arm), measurements.get_input_port())
    tcp_parts = builder.AddNamedSystem("tcp_measured_parts", Demultiplexer([7, 6]))
    builder.Connect(measurements.get_output_port(), tcp_parts.get_input_port())
    # the joints themselves split in C++ (no Python callback per step)
    joints = builder.AddNamedSystem("arm_joints", Demultiplexer([6, 6]))
    builder.Connect(plant.get_state_output_port(arm), joints.get_input_port())
    return measurements, tcp_parts, joints, quat_reference_W


def _add_tool_wrenches(builder, plant, tool, sponge_ids, config: StationConfig):
    """The wrist F/T sensor, the contact wrench (ground truth) and the operator's applied
    wrench; returns ``(weld, ft, contact, operator, X_CT, X_CH)``."""
    from drake_vic.sim import station_systems

    tool_body = plant.GetBodyByName("tool", tool)
    weld = plant.GetJointByName("ft_sensor_weld", tool)
    if weld.child_body().index() != tool_body.index():
        raise RuntimeError("ft_sensor_weld: expected the tool body as the child")
    X_CT = plant.GetFrameByName("tcp", tool).GetFixedPoseInBodyFrame()
    X_CH = plant.GetFrameByName("handle", tool).GetFixedPoseInBodyFrame()
    ft = builder.AddNamedSystem("ft_sensor", station_systems.FTSensor(
        time_step=config.time_step, weld_index=weld.index(), tool_body_index=tool_body.index(),
        X_CJc=weld.frame_on_child().GetFixedPoseInBodyFrame(),
        tool_mass=tool_body.default_mass(),
        p_CScm=tool_body.default_com(), p_CT=X_CT.translation(),
        R_CT=X_CT.rotation().matrix(), force_std=config.ft_force_noise_std,
        torque_std=config.ft_torque_noise_std, bias=config.ft_bias, seed=config.seed))
    builder.Connect(plant.get_reaction_forces_output_port(), ft.GetInputPort("reaction_forces"))
    # its own evaluation of the plant's poses: the station alone (no ground-truth consumer)
    # pays nothing for GroundTruthPoses
    builder.Connect(plant.get_body_poses_output_port(), ft.GetInputPort("body_poses"))

    contact = builder.AddNamedSystem("contact_wrench", station_systems.ContactWrench(
        tool_body_index=tool_body.index(), tool_geometry_ids=sponge_ids))
    builder.Connect(plant.get_contact_results_output_port(),
                    contact.GetInputPort("contact_results"))

    operator = builder.AddNamedSystem("operator_wrench", station_systems.OperatorWrench(
        tool_body_index=tool_body.index(), p_CH=X_CH.translation()))
    builder.Connect(operator.get_output_port(), plant.get_applied_spatial_force_input_port())
    return weld, ft, contact, operator, X_CT, X_CH


def _add_ground_truth(builder, plant, board, measurements, contact, *, X_TH, X_W_boardbase,
                      quat_reference_W, config: StationConfig):
    """The world poses of the handle, the TCP and the board, split; the TCP's transform feeds
    the contact wrench. Returns ``(truth, truth_parts)``."""
    from pydrake.systems.primitives import Demultiplexer

    from drake_vic.sim import station_systems

    # the board's joints within its model instance's state (positions first, in the
    # plant's position order)
    board_joints = [plant.GetJointByName(name, board) for name in ("board_x", "board_y",
                                                                   "board_z")]
    starts = sorted(j.position_start() for j in board_joints)
    truth = builder.AddNamedSystem("ground_truth", station_systems.GroundTruthPoses(
        X_WB=X_WB(config), X_TH=X_TH, X_W_boardbase=X_W_boardbase,
        board_indices=[starts.index(j.position_start()) for j in board_joints],
        quat_reference=quat_reference_W))
    builder.Connect(measurements.get_output_port(), truth.GetInputPort("tcp_measured"))
    builder.Connect(plant.get_state_output_port(board), truth.GetInputPort("board_state"))
    # the TCP's pose for the contact wrench (both are ground truth for the log)
    truth_parts = builder.AddNamedSystem("ground_truth_parts",
                                         Demultiplexer(list(truth.SIZES)))
    builder.Connect(truth.GetOutputPort("ground_truth"), truth_parts.get_input_port())
    builder.Connect(truth_parts.get_output_port(4),
                    contact.GetInputPort("tcp_transform_world"))
    return truth, truth_parts


def AddWipingStation(builder, config: StationConfig | None = None, *,
                     meshcat=None) -> WipingStationHandles:
    """Adds the simulated cell to ``builder`` and returns its handles (nothing exported).

    The plant's models and welds are :func:`station_directives` of ``config``; the
    servos' and board drives' gains, the contact materials, collision filters, sensors and
    ground truth are added here."""
    from drake_vic.sim import station_systems

    config = config or StationConfig()
    config.validate()
    plant, scene_graph, sponge_ids = _add_plant(builder, config)
    arm = plant.GetModelInstanceByName(ARM_MODEL)
    tool = plant.GetModelInstanceByName(TOOL_MODEL)
    table, board, tslot = (plant.GetModelInstanceByName(surface_by_name(name).model)
                           for name in ("table", "board", "tslot"))
    X_W_boardbase = surface_top_frame(config, "board")
    command_input, interpolator, gravity = _add_servo_inputs(builder, plant, arm, config)

    # board drives
    board_reference = builder.AddNamedSystem(
        "board_reference", station_systems.BoardReference(X_W_boardbase.rotation().matrix()))
    builder.Connect(board_reference.get_output_port(), plant.get_desired_state_input_port(board))

    measurements, tcp_parts, joints, quat_reference_W = _add_arm_measurements(
        builder, plant, arm, config)
    weld, ft, contact, operator, X_CT, X_CH = _add_tool_wrenches(
        builder, plant, tool, sponge_ids, config)
    truth, truth_parts = _add_ground_truth(
        builder, plant, board, measurements, contact, X_TH=X_CT.inverse() @ X_CH,
        X_W_boardbase=X_W_boardbase, quat_reference_W=quat_reference_W, config=config)

    if meshcat is not None:
        from pydrake.visualization import AddDefaultVisualization

        AddDefaultVisualization(builder, meshcat=meshcat)

    inputs = {
        "joint_position_command": command_input,
        "operator_wrench": operator.get_input_port(),
        "board_displacement": board_reference.get_input_port(),
    }
    outputs = {
        "joint_position_measured": joints.get_output_port(0),
        "joint_velocity_measured": joints.get_output_port(1),
        "pose_measured": tcp_parts.get_output_port(0),
        "twist_measured": tcp_parts.get_output_port(1),
        "wrench_measured": ft.get_output_port(),
        "contact_wrench": contact.get_output_port(),
        "handle_pose": truth_parts.get_output_port(0),
        "handle_twist": truth_parts.get_output_port(1),
        "tcp_pose_world": truth_parts.get_output_port(2),
        "board_pose": truth_parts.get_output_port(3),
        "query_object": scene_graph.get_query_output_port(),
        "plant_state": plant.get_state_output_port(),
    }
    handles = WipingStationHandles(
        plant=plant, scene_graph=scene_graph, arm=arm, tool=tool, table=table, board=board,
        tslot=tslot, base_frame=plant.GetFrameByName("base_link", arm),
        tool0_frame=plant.GetFrameByName("tool0", arm),
        tcp_frame=plant.GetFrameByName("tcp", tool),
        handle_frame=plant.GetFrameByName("handle", tool), ft_sensor_weld=weld,
        tool_body=plant.GetBodyByName("tool", tool), inputs=inputs,
        outputs=outputs,
        systems={"interpolator": interpolator, "gravity": gravity, "measurements": measurements,
                     "ft_sensor": ft, "contact_wrench": contact, "operator": operator,
                     "board_reference": board_reference, "ground_truth": truth},
        config=config,
    )
    plant.SetDefaultPositions(arm, np.asarray(config.initial_joint_positions, dtype=float))
    return handles


def MakeWipingStation(config: StationConfig | None = None, *, meshcat=None):
    """The cell as a Diagram named ``"wiping_station"`` with the contract's exported ports.

    .. pydrake_system::

        name: wiping_station
        input_ports:
        - joint_position_command
        - operator_wrench
        - board_displacement
        output_ports:
        - joint_position_measured
        - joint_velocity_measured
        - pose_measured
        - twist_measured
        - wrench_measured
        - contact_wrench
        - handle_pose
        - handle_twist
        - tcp_pose_world
        - board_pose
        - query_object
        - plant_state

    Inputs: ``joint_position_command`` [6] rad (required); ``operator_wrench`` [6]
    (f [N], tau [N m]) in world, applied on the tool at the handle origin;
    ``board_displacement`` [3] m in world, offset of the board from its configured pose
    (both zero when unconnected).
    Outputs: joints [6] (rad, rad/s); ``pose_measured`` [7] (p [m], q_wxyz) and
    ``twist_measured`` [6] (v [m/s], w [rad/s]) of the TCP in base_link by FK of the
    measured joints; ``wrench_measured`` [6] (f [N], tau [N m]) F/T at the TCP in the TCP
    frame, what environment and operator apply to the tool, gravity-compensated, noise and
    bias added, sampled every time_step (one-step lag); ``contact_wrench`` [6] ground-truth
    sponge-surface wrench at the TCP in the TCP frame; ``handle_pose`` [7], ``handle_twist``
    [6], ``tcp_pose_world`` [7], ``board_pose`` [7] (top-face centre) ground truth in
    world; ``query_object`` (SceneGraph) and ``plant_state`` (full plant state).
    Quaternion signs are continuous around the initial orientation (see ArmMeasurements).
    """
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    handles = AddWipingStation(builder, config, meshcat=meshcat)
    for name, port in handles.inputs.items():
        builder.ExportInput(port, name)
    for name, port in handles.outputs.items():
        builder.ExportOutput(port, name)
    diagram = builder.Build()
    diagram.set_name("wiping_station")
    return diagram


# --------------------------------------------------------------------------------------
# Demo
# --------------------------------------------------------------------------------------


def demo(duration: float = 3.0, depth: float = 0.01, config: StationConfig | None = None,
         *, print_every: float = 0.5) -> np.ndarray:
    """Presses the sponge ``depth`` m into the board and prints the contact force.

    From the initial joints (TCP 5 cm above the board centre, pointing down) the joint
    command ramps in 1 s to a TCP ``depth`` below the board's top face and is then held;
    prints the ground-truth contact force and the F/T reading (TCP frame: z points into
    the board, so the pushing force is negative) and returns the last ``contact_wrench``.
    """
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import TrajectorySource
    from pydrake.trajectories import PiecewisePolynomial

    config = config or StationConfig()
    builder = DiagramBuilder()
    handles = AddWipingStation(builder, config)
    q0 = np.asarray(config.initial_joint_positions, dtype=float)
    q_press = press_configuration(config, depth)
    ramp = PiecewisePolynomial.FirstOrderHold(
        [0.0, 0.2, 1.2, 1.2 + max(duration, 1.0)], np.array([q0, q0, q_press, q_press]).T)
    source = builder.AddSystem(TrajectorySource(ramp))
    builder.Connect(source.get_output_port(), handles.inputs["joint_position_command"])
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    simulator.Initialize()
    contact = handles.outputs["contact_wrench"]
    sensor = handles.outputs["wrench_measured"]
    print(f"ramping the sponge down to {1000 * depth:.1f} mm into the board in 1 s, then "
          "holding (TCP frame, z into the board)")
    t = 0.0
    c = np.zeros(6)
    while t < duration - 1e-9:
        t = min(duration, t + print_every)
        simulator.AdvanceTo(t)
        c = contact.Eval(contact.get_system().GetMyContextFromRoot(context))
        s = sensor.Eval(sensor.get_system().GetMyContextFromRoot(context))
        print(f"t = {t:4.2f} s  contact force f_z = {c[2]:7.3f} N   F/T f_z = {s[2]:7.3f} N")
    return c


def press_configuration(config: StationConfig | None = None, depth: float = 0.01,
                        surface: str = "board") -> np.ndarray:
    """Joints of the TCP pointing down at the centre of ``surface``'s top face, ``depth``
    m below it (into it), tcp x along world x; solved from the initial joints."""
    config = config or StationConfig()
    X_B_W = X_WB(config).inverse()
    X_W_top = surface_top_frame(config, surface)
    p_W = X_W_top.translation() + X_W_top.rotation().matrix()[:, 2] * (-depth)
    R_W_T = X_W_top.rotation().matrix() @ np.diag([1.0, -1.0, -1.0])  # z into the face
    p_B = X_B_W.rotation().matrix() @ p_W + X_B_W.translation()
    R_B = X_B_W.rotation().matrix() @ R_W_T
    return solve_tcp_ik(p_B, R_B, np.asarray(config.initial_joint_positions, dtype=float))


if __name__ == "__main__":
    demo()
