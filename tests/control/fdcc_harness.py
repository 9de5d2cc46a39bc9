"""Closed-loop test harnesses for FDCC: a bare UR5e plant, and the wiping station.

The bare harness: ``ur5e.urdf`` welded to the world, joint position servos (PD
actuators of the discrete plant, desired velocity from the command's discrete
derivative) with gravity feed-forward, an external wrench pushed at the TCP
(``ExternallyAppliedSpatialForce``) and an ideal F/T sensor reporting that wrench at the
TCP in the TCP frame, sampled every cycle, plus optional Gaussian noise and bias.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import (
    ExternallyAppliedSpatialForce_,
    MultibodyPlant,
)
from pydrake.multibody.tree import JointActuatorIndex, JointIndex, PdControllerGains
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import (
    Demultiplexer,
    StateInterpolatorWithDiscreteDerivative,
    VectorLogSink,
)

from drake_vic.control.fdcc import FDCC, FDCCConfig, VirtualArm
from drake_vic.control.pose_math import rotation_to_quat
from drake_vic.paths import model_path

DT = 0.002
# TCP pointing down, elbow up, in front of the base (UR joint zero convention).
Q_START = np.array([0.0, -1.9, 1.9, -1.57079633, -1.57079633, 0.0])
K_AM = np.array([600.0, 600.0, 600.0, 60.0, 60.0, 70.0])
K_MIN = np.array([1.0, 1.0, 1.0, 0.001, 0.001, 0.001])


def damping_for(K, Lambda=(1.0, 1.0, 1.0, 1.0, 1.0, 1.0), ratio=0.707):
    """``D = 2 d_r sqrt(K Lambda)`` (design notes, as ``tank_qp_core`` computes it)."""
    return 2.0 * ratio * np.sqrt(np.asarray(K) * np.asarray(Lambda))


class _GravityFF(LeafSystem):
    """``-g(q)`` of the real plant: the servo's gravity feed-forward, N m."""

    def __init__(self, plant):
        super().__init__()
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()
        self._x = self.DeclareVectorInputPort("state", 12)
        self.DeclareVectorOutputPort("tau", 6, self._calc)

    def _calc(self, context, out):
        self._plant.SetPositionsAndVelocities(self._ctx, self._x.Eval(context))
        out.SetFromVector(-self._plant.CalcGravityGeneralizedForces(self._ctx))


class _Pusher(LeafSystem):
    """Applies ``push`` [6] (f N, tau N m, world frame) at the TCP; reports it as an F/T
    sensor would (TCP frame), sampled every ``DT``, plus noise and bias."""

    def __init__(self, plant, tool0_body, p_tool0_tcp, noise_std=(0.0, 0.0), bias=None,
                 seed=0):
        super().__init__()
        self._plant = plant
        self._ctx = plant.CreateDefaultContext()
        self._body = tool0_body
        self._p = np.asarray(p_tool0_tcp, dtype=float)
        self._std = np.array([noise_std[0]] * 3 + [noise_std[1]] * 3)
        self._bias = np.zeros(6) if bias is None else np.asarray(bias, dtype=float)
        self._rng = np.random.default_rng(seed)
        self._push = self.DeclareVectorInputPort("push", 6)
        self._x = self.DeclareVectorInputPort("state", 12)
        forces = AbstractValue.Make([ExternallyAppliedSpatialForce_[float]()])
        self.DeclareAbstractOutputPort("forces", lambda: forces.Clone(), self._calc_forces)
        self._ft = self.DeclareDiscreteState(6)
        self.DeclarePeriodicDiscreteUpdateEvent(DT, 0.0, self._sample)
        self.DeclareStateOutputPort("wrench_measured", self._ft)

    def _calc_forces(self, context, out):
        w = self._push.Eval(context)
        f = ExternallyAppliedSpatialForce_[float]()
        f.body_index = self._body.index()
        f.p_BoBq_B = self._p
        f.F_Bq_W = SpatialForce(w[3:], w[:3])
        out.set_value([f])

    def _sample(self, context, discrete_state):
        w = self._push.Eval(context)
        self._plant.SetPositionsAndVelocities(self._ctx, self._x.Eval(context))
        X_WT = self._body.body_frame().CalcPoseInWorld(self._ctx).multiply(
            RigidTransform(self._p))
        R = X_WT.rotation().matrix()
        ft = np.empty(6)
        ft[:3] = R.T @ w[:3]
        ft[3:] = R.T @ w[3:]
        ft += self._bias + self._std * self._rng.standard_normal(6)
        discrete_state.set_value(self._ft, ft)


class BareArmHarness:
    """UR5e + servos + FDCC closed loop. Inputs fixed with :meth:`set`; logs every cycle.

    Logged (sampled every ``DT``): ``q_cmd`` (FDCC command), ``x`` (plant state),
    ``fault`` (FDCC input_fault), ``w_cond`` (conditioned wrench).
    """

    def __init__(self, q_start=Q_START, config: FDCCConfig | None = None, *,
                 noise_std=(0.0, 0.0), bias=None, seed=0, servo_omega=60.0):
        config = config or FDCCConfig()
        builder = DiagramBuilder()
        plant = builder.AddSystem(MultibodyPlant(DT))
        Parser(plant).AddModels(str(model_path("ur5e.urdf")))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
        if plant.num_actuators() == 0:  # the shipped URDF may declare its actuators
            for j in range(plant.num_joints()):
                joint = plant.get_joint(JointIndex(j))
                if joint.num_velocities() == 1:
                    plant.AddJointActuator(joint.name() + "_actuator", joint, 1000.0)
        plant.Finalize()
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, q_start)
        M = plant.CalcMassMatrix(ctx)
        # Critically damped servos of bandwidth servo_omega on each joint's own inertia.
        for i in range(plant.num_actuators()):
            m_ii = max(M[i, i], 0.05)
            plant.get_joint_actuator(JointActuatorIndex(i)).set_controller_gains(
                PdControllerGains(p=m_ii * servo_omega**2, d=2.0 * m_ii * servo_omega))
        self.plant = plant

        fdcc = builder.AddSystem(FDCC(config=config, time_step=DT))
        self.fdcc = fdcc
        interp = builder.AddSystem(StateInterpolatorWithDiscreteDerivative(
            6, DT, suppress_initial_transient=True))
        builder.Connect(fdcc.GetOutputPort("joint_position_command"), interp.get_input_port())
        builder.Connect(interp.get_output_port(), plant.get_desired_state_input_port(
            plant.GetModelInstanceByName("ur5e")))
        gff = builder.AddSystem(_GravityFF(plant))
        builder.Connect(plant.get_state_output_port(), gff.get_input_port())
        builder.Connect(gff.get_output_port(), plant.get_actuation_input_port())
        pusher = builder.AddSystem(_Pusher(plant, plant.GetBodyByName("tool0"),
                                           config.tcp_offset_xyz, noise_std, bias, seed))
        builder.Connect(plant.get_state_output_port(), pusher.GetInputPort("state"))
        builder.Connect(pusher.GetOutputPort("forces"),
                        plant.get_applied_spatial_force_input_port())
        builder.Connect(pusher.GetOutputPort("wrench_measured"),
                        fdcc.GetInputPort("wrench_measured"))
        demux = builder.AddSystem(Demultiplexer([6, 6]))
        builder.Connect(plant.get_state_output_port(), demux.get_input_port())
        builder.Connect(demux.get_output_port(0), fdcc.GetInputPort("joint_position_measured"))
        builder.Connect(demux.get_output_port(1), fdcc.GetInputPort("joint_velocity_measured"))
        for name in ("pose_desired", "twist_desired", "stiffness", "damping", "autonomy"):
            builder.ExportInput(fdcc.GetInputPort(name), name)
        builder.ExportInput(pusher.GetInputPort("push"), "push")

        def log(port, n):
            sink = builder.AddSystem(VectorLogSink(n, DT))
            builder.Connect(port, sink.get_input_port())
            return sink

        self._logs = {
            "q_cmd": log(fdcc.GetOutputPort("joint_position_command"), 6),
            "x": log(plant.get_state_output_port(), 12),
            "fault": log(fdcc.GetOutputPort("input_fault"), 1),
            "w_cond": log(fdcc.GetOutputPort("wrench_conditioned"), 6),
        }
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.simulator.set_target_realtime_rate(0.0)
        self.context = self.simulator.get_mutable_context()
        plant.SetPositions(plant.GetMyMutableContextFromRoot(self.context), q_start)
        self.kinematics = VirtualArm(None, config)
        self.q_start = np.asarray(q_start, dtype=float)
        self.start_pose = self.tcp_pose(self.q_start)
        self.set(pose_desired=self.start_pose, twist_desired=np.zeros(6), stiffness=K_AM,
                 damping=damping_for(K_AM), autonomy=[1.0], push=np.zeros(6))

    def tcp_pose(self, q) -> np.ndarray:
        """TCP pose 7-vector in base (= world) at joints ``q`` (forward kinematics)."""
        self.kinematics.set_positions(np.asarray(q, dtype=float))
        p, R = self.kinematics.tcp_pose()
        out = np.empty(7)
        out[:3] = p
        out[3:] = rotation_to_quat(R)
        return out

    def set(self, **values) -> None:
        """Fix exported inputs by name (pose_desired, twist_desired, stiffness, damping,
        autonomy, push)."""
        for name, value in values.items():
            self.diagram.GetInputPort(name).FixValue(self.context, np.asarray(value, float))

    def advance(self, t: float) -> None:
        self.simulator.AdvanceTo(t)

    def log(self, name: str):
        """``(times (n,), data (n, dim))`` of a logged signal."""
        sink = self._logs[name].FindLog(self.context)
        return sink.sample_times(), sink.data().T

    def poses(self) -> tuple[np.ndarray, np.ndarray]:
        """``(times, poses (n, 7))`` of the TCP (FK of the plant's joints), base frame."""
        t, x = self.log("x")
        return t, np.array([self.tcp_pose(q) for q in x[:, :6]])

    def tcp_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """``(times, p (n, 3))`` of the measured TCP position along the run."""
        t, pose = self.poses()
        return t, pose[:, :3]

    def push(self, f_world) -> None:
        """A pure force ``f_world`` [3] N at the TCP (world = base frame here)."""
        w = np.zeros(6)
        w[:3] = f_world
        self.set(push=w)


def tcp_pose_from(pose: np.ndarray, dp=(0.0, 0.0, 0.0)) -> np.ndarray:
    out = np.array(pose, dtype=float)
    out[:3] += dp
    return out


__all__ = ["DT", "K_AM", "K_MIN", "Q_START", "BareArmHarness", "StationHarness", "damping_for", "station_available", "tcp_pose_from"]


class StationHarness:
    """The wiping station (``drake_vic.sim.station``) closed around FDCC.

    FDCC reads the station's measured joints and F/T wrench and commands its servos;
    ``board_displacement`` is fixed at zero. Inputs fixed with :meth:`set` (FDCC's
    pose_desired, twist_desired, stiffness, damping and the station's operator_wrench).
    Logged every ``time_step``: ``q_cmd``, ``fault``, ``pose`` (station pose_measured,
    base frame), ``contact`` (ground-truth contact wrench, TCP frame), ``ft`` (station
    wrench_measured), ``w_cond`` (FDCC wrench_conditioned).
    """

    def __init__(self, station_config=None, config: FDCCConfig | None = None,
                 q_start=None):
        from drake_vic.sim.station import AddWipingStation, StationConfig

        self.station_config = station_config or StationConfig()
        config = config or FDCCConfig()
        dt = self.station_config.time_step
        builder = DiagramBuilder()
        st = AddWipingStation(builder, self.station_config)
        self.handles = st
        fdcc = builder.AddSystem(FDCC(config=config, time_step=dt))
        self.fdcc = fdcc
        builder.Connect(fdcc.GetOutputPort("joint_position_command"),
                        st.inputs["joint_position_command"])
        for name in ("joint_position_measured", "joint_velocity_measured", "wrench_measured"):
            builder.Connect(st.outputs[name], fdcc.GetInputPort(name))
        for name in ("pose_desired", "twist_desired", "stiffness", "damping", "autonomy"):
            builder.ExportInput(fdcc.GetInputPort(name), name)
        builder.ExportInput(st.inputs["operator_wrench"], "operator_wrench")
        builder.ExportInput(st.inputs["board_displacement"], "board_displacement")

        def log(port, n):
            sink = builder.AddSystem(VectorLogSink(n, dt))
            builder.Connect(port, sink.get_input_port())
            return sink

        self._logs = {
            "q_cmd": log(fdcc.GetOutputPort("joint_position_command"), 6),
            "fault": log(fdcc.GetOutputPort("input_fault"), 1),
            "w_cond": log(fdcc.GetOutputPort("wrench_conditioned"), 6),
            "pose": log(st.outputs["pose_measured"], 7),
            "contact": log(st.outputs["contact_wrench"], 6),
            "ft": log(st.outputs["wrench_measured"], 6),
        }
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.simulator.set_target_realtime_rate(0.0)
        self.context = self.simulator.get_mutable_context()
        q0 = (np.asarray(self.station_config.initial_joint_positions, dtype=float)
              if q_start is None else np.asarray(q_start, dtype=float))
        st.set_default_state(st.plant.GetMyMutableContextFromRoot(self.context), q0)
        self.kinematics = VirtualArm(None, config)
        self.q_start = q0
        self.start_pose = self.tcp_pose(q0)
        self.set(pose_desired=self.start_pose, twist_desired=np.zeros(6), stiffness=K_AM,
                 damping=damping_for(K_AM), autonomy=[1.0], operator_wrench=np.zeros(6),
                 board_displacement=np.zeros(3))

    tcp_pose = BareArmHarness.tcp_pose
    set = BareArmHarness.set
    advance = BareArmHarness.advance
    log = BareArmHarness.log
    tcp_positions = BareArmHarness.tcp_positions

    def poses(self) -> tuple[np.ndarray, np.ndarray]:
        """``(times, poses (n, 7))``: the station's pose_measured, base frame."""
        return self.log("pose")

    def R_world_base(self) -> np.ndarray:
        from drake_vic.sim.station import X_WB

        return X_WB(self.station_config).rotation().matrix()

    def push(self, f_base, *, at_tcp: bool = True) -> None:
        """The operator pushes the handle with force ``f_base`` [3] N (base frame). With
        ``at_tcp`` the hand also applies the moment that makes the wrench at the TCP a
        pure force (``tau_H = -(p_H - p_T) x f``); else a pure force at the handle."""
        from drake_vic.sim.ur5e_kinematics import HANDLE_OFFSET_Z, TCP_OFFSET_Z

        R_WB = self.R_world_base()
        f_W = R_WB @ np.asarray(f_base, dtype=float)
        w = np.zeros(6)
        w[:3] = f_W
        if at_tcp:
            # p_H - p_T along tool0 z (TCP z), in world, at the current measured pose.
            _, pose = self.poses() if self._logs["pose"].FindLog(self.context).num_samples() \
                else (None, self.start_pose[None, :])
            from drake_vic.control.pose_math import quat_to_rotation

            z_W = R_WB @ quat_to_rotation(pose[-1, 3:])[:, 2]
            r = (HANDLE_OFFSET_Z - TCP_OFFSET_Z) * z_W
            w[3:] = -np.cross(r, f_W)
        self.set(operator_wrench=w)


def station_available() -> bool:
    """Whether ``drake_vic.sim.station`` (the foundation issue) is importable."""
    try:
        from drake_vic.sim.station import AddWipingStation  # noqa: F401
    except ImportError:
        return False
    return True
