"""Forward Dynamics Compliance Control (FDCC) for the position-controlled UR5e.

The UR5e takes joint position commands, so the paper (Sec. III-A) renders its impedance
law ``eq:impedancemodel`` through FDCC (Scherzinger, Roennau, Dillmann, "Forward Dynamics
Compliance Control (FDCC): A new approach to Cartesian compliance for robotic
manipulators", IROS 2017, doi:10.1109/IROS.2017.8206325): a *virtual* copy of the arm
with almost massless links is driven by the net wrench at the TCP,

    f_net = s (K x_tilde + D dx_tilde/dt + h_measured)          (all in the TCP frame T)
    q_ddot = H_v(q)^-1 J(q)^T [R_BT f_net]                      (J, R_BT in the base B)

and its integrated joint positions are the command. ``x_tilde`` and ``dx_tilde/dt`` are
the paper's error (position difference and quaternion Log, ``pose_math.pose_error_tcp``
and ``twist_error_tcp``) of the TCP pose and twist computed by forward kinematics at the
*measured* joints; nothing else of the robot is read (no simulator ground truth).

What is taken from FZI's public reference implementation ``cartesian_controllers``
(``cartesian_controller_base/src/ForwardDynamicsSolver.cpp``,
``cartesian_controller_base/src/cartesian_controller_base.cpp``,
``cartesian_compliance_controller/src/cartesian_compliance_controller.cpp``):

* the virtual model: every moving link ``link_mass`` = 0.1 kg with a tiny rotational
  inertia (``ip_min`` = 1e-6 kg m^2, centre of mass at the link frame), fixed segments
  massless, and only the last segment (here ``tool0``) a generic 1 kg, 1 kg m^2 (their
  motivation: arXiv:1908.06252). We put the end mass at the TCP instead of the tool0
  origin, so the translational inertia the virtual arm renders at the compliance frame
  is close to the 1 kg ``energy_tank`` uses to pick ``D = 2 d_r sqrt(K Lambda)`` (about
  1.2-1.4 kg with the links' 0.1 kg);
* ``q_ddot = H^-1 J^T f_net`` (their class comment) and a global velocity damping
  ``v *= 0.9`` per step "against unwanted null space motion". The design notes measured
  ~10 mm lag at 0.12 m/s with 0.9 per 2 ms cycle (a virtual damper of
  ``-ln(0.9)/2 ms = 53 N s/m`` on the 1 kg end mass) and small lag with 0.99
  (5 N s/m): 0.99 per cycle is our default;
* ``solver.error_scale`` (a scalar gain on the net wrench, default 1) and
  ``solver.iterations`` (internal steps per control cycle, default 1);
* position limits clamped after integration (their ``applyJointLimits``); the virtual
  arm starts at the measured joints with zero velocity (their ``setStartState``).

Where we differ, and why:

* FZI integrates with a fixed internal period of 0.02 s "deliberately independent of the
  outer control cycle". We integrate in real time (``time_step / substeps`` per
  sub-step), so that ``Lambda``, ``D`` and ``K`` keep their physical units and the
  impedance the tank books (``eq:tank_dynamics``) is the one rendered.
* FZI's ROS 2 compliance controller re-synchronises the virtual joint positions with the
  measured ones every cycle. With a position servo that needs a tracking offset to hold a
  contact force, that makes the steady contact force depend on the servo gains; we let
  the virtual arm run free (the measured pose closes the loop through ``x_tilde``) and
  bound how far it may run ahead of the measured joints (``max_tracking_error``), which
  stops wind-up when the real arm is blocked by something the F/T sensor does not see.
* Semi-implicit Euler (velocity first, then position with the new velocity) instead of
  explicit Euler: it is stable for the undamped spring at any ``K`` this cell uses.
* Joint velocity limits and a bounded command step per cycle, and non-finite input
  handling (hold the last command, flag, recover), as FZI's ``test_nans.py`` expects.
* Wrench conditioning (below), which FZI leaves to the sensor driver, and plausibility
  checks of the raw F/T sample (:mod:`drake_vic.control.wrench_conditioning`: non-finite, saturated, stuck,
  dropped, implausible jump), reported on ``sensor_fault``. On a fault the last command
  is held with the virtual arm at rest (a position-controlled arm yields only through its
  F/T reading, so without a trustworthy reading the safe state is to stop where it is,
  not to keep integrating a stale or phantom force); the first good sample resumes, with
  the filter restarted at it. A dropped sample is bridged with the last conditioned wrench.
* The impedance wrench ``K x~ + D dx~`` is clipped to ``[wrench_min, wrench_max]`` (the
  tank's ``[h_min, h_max]``, set by ``diagram.add_controller``). The QP keeps it there
  whenever it is feasible; when it is not (measured: a 100 N shove of the autonomous robot
  moved the TCP at ~1 m/s, so ``D dx~`` alone exceeded 40 N, and the fallback stiffness
  commanded 56 N) the clip is the last safety layer. It only lowers the wrench, so the
  robot resists less (yields more) than the tank booked.
* The end body's rotational inertia is 0.05 kg m^2, not FZI's 1 kg m^2. With 1 kg m^2
  the sponge pressed on the board at rest (K_z = 500 N/m, friction 0.25, station
  defaults) went into a 12 Hz stick-slip limit cycle: contact force 3.34 N +- 0.26 N
  (peak-to-peak 0.78 N), friction flipping sign at the slip limit. 0.05 kg m^2 makes the
  rotational natural frequency under ``K_am`` equal the translational one
  (``(K_rot / 2) / I = 30 / 0.05 = K_trans / m = 600 / 1`` s^-2; the ``/2`` is the
  half-angle Log of ``x_tilde``) and the contact force steady (std 0.013 N). With the
  tank's default rotational ``Lambda`` of 1 kg m^2 the rotation is then over-damped
  (converges without overshoot); set ``end_rotational_inertia = 1`` for FZI's model.

Wrench conditioning (a real cell needs it; design notes, prototype: a 0.3 N bias moved a
``K_min`` = 1 N/m robot 0.66 m in 12 s):

1. *tare*: for the first ``tare_duration`` seconds the command is held at the measured
   start configuration and the F/T readings are averaged; that mean is the bias
   subtracted from then on (the robot must be still and untouched at start, as when a
   real sensor is zeroed);
2. *low-pass*: first-order filter ``y += alpha (u - y)``, ``alpha = 1 - exp(-2 pi f_c dt)``,
   cutoff ``wrench_lowpass_cutoff`` = 60 Hz (0.2 N white noise at 500 Hz -> 0.12 N per
   axis). A lower cutoff adds phase lag inside the contact loop (with FZI's 1 kg m^2 end
   inertia the sponge contact force ripple was 0.29 N std at 10 Hz, 0.26 N at 30 Hz,
   0.18 N unfiltered; with 0.05 kg m^2, 0.013 N at 60 Hz); without the filter the
   deadband alone let a K_min robot drift 3.4 mm in 30 s against 0.1 mm with it
   (station, 0.2 N noise);
3. *deadband* on the norms of the force and of the torque, in a continuous form that
   fades out quickly: ``|out| = 0`` for ``|u| <= d``, else ``|u| - d^2/|u|`` (a 5 N
   contact reads 4.95 N with ``d`` = 0.5 N, a 10 N push 9.975 N).
"""

from __future__ import annotations

import dataclasses
import math
import struct
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    BodyIndex,
    JacobianWrtVariable,
    JointIndex,
    RotationalInertia,
    SpatialInertia,
)
from pydrake.systems.framework import BasicVector, LeafSystem

from drake_vic.config_util import (
    ConfigError,
    require_finite,
    require_in_range,
    require_length,
    require_nonnegative,
    require_positive,
)
from drake_vic.control.pose_math import quat_from_rotation_rows, quat_to_rotation_rows
from drake_vic.control.wrench_conditioning import (
    HOLD_CODES,
    SENSOR_DROPPED,
    SENSOR_NONFINITE,
    SENSOR_OK,
    WrenchFaultDetector,
)

__all__ = [
    "FDCC",
    "FDCCConfig",
    "FDCCCore",
    "VirtualArm",
    "WrenchConditioner",
    "deadband_wrench",
    "tcp_errors",
]

_TWO_PI = 2.0 * math.pi
_ZEROS6 = (0.0,) * 6


@dataclass
class FDCCConfig:
    """FDCC parameters (FZI ``cartesian_controllers`` defaults where they have one)."""

    # Virtual model (FZI ForwardDynamicsSolver: link_mass 0.1 kg, ip_min 1e-6, end 1 kg/1).
    link_mass: float = 0.1  # kg, every moving link but the end
    link_rotational_inertia: float = 1e-6  # kg m^2, about each axis, at the link frame
    end_mass: float = 1.0  # kg, on tool0, centre of mass at the TCP
    end_rotational_inertia: float = 0.05  # kg m^2, about each axis through the TCP (FZI: 1)
    substeps: int = 1  # internal integration steps per control cycle (FZI iterations)
    error_scale: float = 1.0  # gain s on the net wrench (FZI solver.error_scale)
    velocity_damping: float = 0.99  # fraction of virtual joint velocity kept per cycle
    # UR5e limits (rad, rad/s); the elbow is +-pi, the others +-2 pi.
    joint_position_lower: list[float] = field(
        default_factory=lambda: [-_TWO_PI, -_TWO_PI, -math.pi, -_TWO_PI, -_TWO_PI, -_TWO_PI]
    )
    joint_position_upper: list[float] = field(
        default_factory=lambda: [_TWO_PI, _TWO_PI, math.pi, _TWO_PI, _TWO_PI, _TWO_PI]
    )
    joint_velocity_limit: list[float] = field(default_factory=lambda: [math.pi] * 6)  # rad/s
    max_command_step: float = 0.01  # rad, largest change of any joint command per cycle
    max_tracking_error: float = 0.1  # rad, how far the virtual arm may lead the measured
    # TCP T relative to tool0 (station contract: 0.16 m along the flange z, no rotation).
    tcp_offset_xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.16])  # m
    tcp_offset_rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # rad
    # Wrench conditioning (module docstring).
    tare_duration: float = 0.2  # s, averaging window at start, command held
    wrench_lowpass_cutoff: float = 60.0  # Hz; 0 disables the filter
    deadband_force: float = 0.5  # N, on |f|
    deadband_torque: float = 0.05  # N m, on |tau|
    # F/T plausibility checks on the raw reading (drake_vic.control.wrench_conditioning.WrenchFaultDetector).
    # A reading at or beyond the range on any axis is saturated (order of magnitude of a
    # BOTA SensONE, the paper's sensor; set from the data sheet of the sensor used).
    ft_range: list[float] = field(
        default_factory=lambda: [500.0, 500.0, 1000.0, 20.0, 20.0, 20.0])  # N, N m
    # Consecutive exact repeats of an axis that mean a stuck sensor (a repeated whole
    # sample is a drop). 0 = off: needs sensor noise (a noiseless simulated sensor repeats
    # exactly when the robot is still).
    stuck_samples: int = 0
    # Largest plausible change of |f| / |tau| in one cycle; a bigger jump is latched as a
    # bias step (drake_vic.control.wrench_conditioning). Measured peaks: wrench_conditioning.py / tests/test_robustness.py.
    max_force_step: float = 30.0  # N per cycle
    max_torque_step: float = 3.0  # N m per cycle
    jump_hold_time: float = 0.05  # s, longest protective hold on a jump (then taken as real)
    # Saturation of the impedance wrench K x~ + D dx~ (TCP frame), the last safety layer
    # when the tank's QP could not keep it within [h_min, h_max] (QP infeasible or failed,
    # e.g. the damping term alone beyond h_max when the robot is shoved at ~1 m/s).
    # add_controller sets them to the tank's h_max / h_min. wrench_min None = -wrench_max.
    wrench_max: list[float] = field(
        default_factory=lambda: [40.0, 40.0, 40.0, 10.0, 10.0, 10.0])  # N, N m
    wrench_min: list[float] | None = None  # N, N m

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first field out of range."""
        require_positive("link_mass", self.link_mass)
        require_positive("link_rotational_inertia", self.link_rotational_inertia)
        require_positive("end_mass", self.end_mass)
        require_positive("end_rotational_inertia", self.end_rotational_inertia)
        if not isinstance(self.substeps, int) or self.substeps < 1:
            raise ConfigError(f"substeps = {self.substeps!r}: expected an integer >= 1")
        require_positive("error_scale", self.error_scale)
        require_in_range("velocity_damping", self.velocity_damping, 0.0, 1.0, low_open=True)
        for name in ("joint_position_lower", "joint_position_upper", "joint_velocity_limit"):
            require_length(name, getattr(self, name), 6)
            require_finite(name, list(getattr(self, name)))
        require_positive("joint_velocity_limit", list(self.joint_velocity_limit))
        for i, (lo, hi) in enumerate(zip(self.joint_position_lower, self.joint_position_upper)):
            if not float(lo) < float(hi):
                raise ConfigError(
                    f"joint_position_lower[{i}] = {lo} >= joint_position_upper[{i}] = {hi}:"
                    " expected lower < upper"
                )
        require_positive("max_command_step", self.max_command_step)
        require_positive("max_tracking_error", self.max_tracking_error)
        require_length("tcp_offset_xyz", self.tcp_offset_xyz, 3)
        require_finite("tcp_offset_xyz", list(self.tcp_offset_xyz))
        require_length("tcp_offset_rpy", self.tcp_offset_rpy, 3)
        require_finite("tcp_offset_rpy", list(self.tcp_offset_rpy))
        require_nonnegative("tare_duration", self.tare_duration)
        require_nonnegative("wrench_lowpass_cutoff", self.wrench_lowpass_cutoff)
        require_nonnegative("deadband_force", self.deadband_force)
        require_nonnegative("deadband_torque", self.deadband_torque)
        require_length("ft_range", self.ft_range, 6)
        require_positive("ft_range", list(self.ft_range))
        if not isinstance(self.stuck_samples, int) or self.stuck_samples < 0:
            raise ConfigError(
                f"stuck_samples = {self.stuck_samples!r}: expected an integer >= 0 (0 = off)")
        require_positive("max_force_step", self.max_force_step)
        require_positive("max_torque_step", self.max_torque_step)
        require_nonnegative("jump_hold_time", self.jump_hold_time)
        require_length("wrench_max", self.wrench_max, 6)
        require_nonnegative("wrench_max", list(self.wrench_max))
        if self.wrench_min is not None:
            require_length("wrench_min", self.wrench_min, 6)
            require_finite("wrench_min", list(self.wrench_min))
            for i, (lo, hi) in enumerate(zip(self.wrench_min, self.wrench_max)):
                if not float(lo) <= float(hi):
                    raise ConfigError(f"wrench_min[{i}] = {lo} > wrench_max[{i}] = {hi}: "
                                      "expected wrench_min <= wrench_max")


# --------------------------------------------------------------------------------------
# Drake-free pieces
# --------------------------------------------------------------------------------------


def tcp_errors(pose_desired: np.ndarray, p_BT: np.ndarray, R_BT: np.ndarray,
               twist_desired: np.ndarray, twist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(x_tilde, dx_tilde/dt)`` in the TCP frame, shapes (6,), (6,).

    The same maths as ``pose_math.pose_error_tcp`` and ``twist_error_tcp``
    (eq:impedancemodel's error: ``p_des - p`` and ``Log(q_des * conj(q))`` with
    ``w >= 0``, then ``R_BT^T``; rotational rate ``R_BT^T (w_des - w) / 2``), written in
    scalars from the measured ``R_BT`` to stay cheap per cycle. ``pose_desired`` must
    carry a unit quaternion; ``twist_desired``, ``twist`` are base-frame ``(v, w)``.
    """
    x_err, dx_err = _tcp_errors_lists(
        np.asarray(pose_desired, dtype=float).tolist(), np.asarray(p_BT, dtype=float).tolist(),
        np.asarray(R_BT, dtype=float).tolist(), np.asarray(twist_desired, dtype=float).tolist(),
        np.asarray(twist, dtype=float).tolist())
    return np.array(x_err), np.array(dx_err)


def _tcp_errors_lists(pd: list, p: list, rows: list, td: list, tw: list) -> tuple[list, list]:
    """:func:`tcp_errors` on lists: ``pd`` (7), ``p`` (3), ``rows`` (R_BT, 3 x 3), ``td``,
    ``tw`` (6); returns two lists of six floats."""
    qw, qx, qy, qz = quat_from_rotation_rows(rows)
    dx, dy, dz, aw, ax, ay, az = pd
    px, py, pz = p
    # q_err = q_des * conj(q)
    w = aw * qw + ax * qx + ay * qy + az * qz
    x = -aw * qx + ax * qw - ay * qz + az * qy
    y = -aw * qy + ax * qz + ay * qw - az * qx
    z = -aw * qz - ax * qy + ay * qx + az * qw
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    s = math.atan2(n, w) / n if n > 1e-12 else (1.0 / w if w > 1e-12 else 0.0)
    # Row vectors times R_BT (each row r becomes R_BT^T r), in floats: the sums are those
    # of a matrix product, equal to it to rounding (BLAS may fuse multiply-adds).
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
    ex, ey, ez = dx - px, dy - py, dz - pz
    rx, ry, rz = s * x, s * y, s * z
    vx, vy, vz = td[0] - tw[0], td[1] - tw[1], td[2] - tw[2]
    wx, wy, wz = 0.5 * (td[3] - tw[3]), 0.5 * (td[4] - tw[4]), 0.5 * (td[5] - tw[5])
    return ([ex * r00 + ey * r10 + ez * r20, ex * r01 + ey * r11 + ez * r21,
             ex * r02 + ey * r12 + ez * r22, rx * r00 + ry * r10 + rz * r20,
             rx * r01 + ry * r11 + rz * r21, rx * r02 + ry * r12 + rz * r22],
            [vx * r00 + vy * r10 + vz * r20, vx * r01 + vy * r11 + vz * r21,
             vx * r02 + vy * r12 + vz * r22, wx * r00 + wy * r10 + wz * r20,
             wx * r01 + wy * r11 + wz * r21, wx * r02 + wy * r12 + wz * r22])


def _wrench_to_base(R_BT: np.ndarray, f_T) -> np.ndarray:
    """``(R_BT f, R_BT tau)``, shape (6,), of a wrench ``(f, tau)`` (six floats) in T.

    In floats: equal to ``(f_T.reshape(2, 3) @ R_BT.T).reshape(6)`` to rounding (BLAS may
    fuse multiply-adds), at a fraction of its cost on 3-vectors. (``FDCCCore`` inlines it.)
    """
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_BT.tolist()
    fx, fy, fz, tx, ty, tz = f_T
    return np.array((r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz,
                     r20 * fx + r21 * fy + r22 * fz, r00 * tx + r01 * ty + r02 * tz,
                     r10 * tx + r11 * ty + r12 * tz, r20 * tx + r21 * ty + r22 * tz))


def _deadband_norm(r: float, d: float) -> float:
    """Gain ``|out| / |u|`` of the continuous deadband: 0 below ``d``, ``1 - d^2/r^2`` above."""
    if r <= d:
        return 0.0
    return 1.0 - (d * d) / (r * r)


def deadband_wrench(w: np.ndarray, d_force: float, d_torque: float) -> np.ndarray:
    """Deadband on ``|f|`` and ``|tau|`` of a wrench ``(f, tau)``, shape (6,) -> (6,).

    ``|out| = 0`` for ``|u| <= d`` else ``|u| - d^2/|u|`` (continuous, direction kept).
    """
    out = np.empty(6)
    a, b, c, d, e, f = w.tolist()
    rf = math.sqrt(a * a + b * b + c * c)
    rt = math.sqrt(d * d + e * e + f * f)
    out[:3] = w[:3] * _deadband_norm(rf, d_force)
    out[3:] = w[3:] * _deadband_norm(rt, d_torque)
    return out


class WrenchConditioner:
    """Tare, low-pass and deadband of the F/T wrench (module docstring), Drake-free.

    Stateless over explicit state arrays so the LeafSystem can keep them in its discrete
    state: ``bias`` (6,), ``n_tare`` (samples averaged so far), ``filtered`` (6,).
    """

    def __init__(self, config: FDCCConfig, time_step: float):
        self.tare_samples = round(config.tare_duration / time_step)
        fc = config.wrench_lowpass_cutoff
        self.alpha = 1.0 if fc <= 0.0 else 1.0 - math.exp(-_TWO_PI * fc * time_step)
        self.d_force = config.deadband_force
        self.d_torque = config.deadband_torque

    def tare(self, bias: np.ndarray, n_tare: float, w: np.ndarray) -> tuple[np.ndarray, float]:
        """Running mean: the bias after one more sample ``w`` and the new count."""
        n = n_tare + 1.0
        return bias + (w - bias) / n, n

    def condition(self, filtered: np.ndarray, bias: np.ndarray, w: np.ndarray):
        """One filter step: ``(new filtered state, conditioned wrench)``, shapes (6,)."""
        filt, h = self._condition_lists(
            np.asarray(filtered, dtype=float).tolist(), np.asarray(bias, dtype=float).tolist(),
            np.asarray(w, dtype=float).tolist())
        return np.array(filt), np.array(h)

    def _tare_lists(self, bias: list, n_tare: float, w: list) -> tuple[list, float]:
        """:meth:`tare` on lists of six floats (the same operations)."""
        n = n_tare + 1.0
        return [b + (wi - b) / n for b, wi in zip(bias, w)], n

    def _condition_lists(self, filtered: list, bias: list, w: list) -> tuple[list, list]:
        """:meth:`condition` on lists of six floats (the array form's operations, in order:
        ``filtered + alpha ((w - bias) - filtered)``, then :func:`deadband_wrench`)."""
        alpha = self.alpha
        f = [fi + alpha * ((wi - bi) - fi) for fi, bi, wi in zip(filtered, bias, w)]
        a, b, c, d, e, g = f
        # _deadband_norm of |f| and |tau|, inlined
        r = math.sqrt(a * a + b * b + c * c)
        db = self.d_force
        gf = 0.0 if r <= db else 1.0 - (db * db) / (r * r)
        r = math.sqrt(d * d + e * e + g * g)
        db = self.d_torque
        gt = 0.0 if r <= db else 1.0 - (db * db) / (r * r)
        return f, [a * gf, b * gf, c * gf, d * gt, e * gt, g * gt]


# --------------------------------------------------------------------------------------
# The virtual arm (compiled pydrake kinematics)
# --------------------------------------------------------------------------------------


_ROWS_LINEAR_FIRST = np.array([3, 4, 5, 0, 1, 2])  # Drake's spatial rows are (w, v)


class VirtualArm:
    """Controller-side UR5e model: TCP kinematics at the measured joints and the virtual
    dynamics ``H_v(q)``, ``J(q)`` with the FDCC link inertias.

    The plant is our own (built from the model file) or the caller's (used read-only:
    the virtual inertias live in our own context's parameters). It must have exactly six
    positions/velocities and frames ``base_link`` and ``tool0``.
    """

    def __init__(self, model_file_or_plant=None, config: FDCCConfig | None = None):
        config = config or FDCCConfig()
        if model_file_or_plant is None:
            from drake_vic.paths import model_path

            model_file_or_plant = model_path("ur5e.urdf")
        if isinstance(model_file_or_plant, (str, Path)):
            plant = MultibodyPlant(0.0)
            Parser(plant).AddModels(str(model_file_or_plant))
            plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("base_link"))
            plant.Finalize()
        else:
            plant = model_file_or_plant
            if not plant.is_finalized():
                raise ValueError("FDCC: expected a finalized MultibodyPlant")
        if plant.num_positions() != 6 or plant.num_velocities() != 6:
            raise ValueError(
                "FDCC: expected a plant of the arm alone with 6 positions and velocities, got "
                f"{plant.num_positions()} and {plant.num_velocities()}"
            )
        self.plant = plant
        self.context = plant.CreateDefaultContext()
        self._base = plant.GetFrameByName("base_link")
        self._tool0 = plant.GetFrameByName("tool0")
        self._kV = JacobianWrtVariable.kV
        X_tool0_tcp = RigidTransform(RollPitchYaw(list(config.tcp_offset_rpy)),
                                     list(config.tcp_offset_xyz))
        self._R_tool0_tcp = X_tool0_tcp.rotation().matrix().copy()
        self._p_tool0_tcp = X_tool0_tcp.translation().copy()
        self._p_tool0_tcp_col = self._p_tool0_tcp.reshape(3, 1)
        self._p_tool0_tcp_l = self._p_tool0_tcp.tolist()
        self._R_tool0_tcp_l = self._R_tool0_tcp.tolist()
        self._tcp_on_flange_z = bool(
            np.array_equal(self._R_tool0_tcp, np.eye(3)) and self._p_tool0_tcp_l[0] == 0.0
            and self._p_tool0_tcp_l[1] == 0.0)

        # FZI buildGenericModel: moving links link_mass with ip_min, fixed segments
        # massless, the last (tool0) a generic end mass (here centred at the TCP).
        tool0_body = self._tool0.body()
        world = plant.world_body()
        for i in range(plant.num_bodies()):
            body = plant.get_body(BodyIndex(i))
            if body.index() == world.index() or body.index() == self._base.body().index():
                continue
            if body.index() == tool0_body.index():
                p_BoTcp_B = self._tool0.GetFixedPoseInBodyFrame().multiply(self._p_tool0_tcp)
                I = config.end_rotational_inertia
                M = SpatialInertia.MakeFromCentralInertia(
                    config.end_mass, p_BoTcp_B, RotationalInertia(I, I, I))
            elif _has_moving_inboard_joint(plant, body):
                i_min = config.link_rotational_inertia
                M = SpatialInertia.MakeFromCentralInertia(
                    config.link_mass, np.zeros(3), RotationalInertia(i_min, i_min, i_min))
            else:
                M = SpatialInertia.Zero()
            body.SetSpatialInertiaInBodyFrame(self.context, M)

        # the per-cycle pybind calls with their fixed arguments bound once
        ctx = self.context
        self._set_q = partial(plant.SetPositions, ctx)
        self._calc_X_B0 = partial(plant.CalcRelativeTransform, ctx, self._base, self._tool0)
        self._calc_J_drake = partial(  # rows (w, v), Drake's order
            plant.CalcJacobianSpatialVelocity, ctx, self._kV, self._tool0,
            self._p_tool0_tcp_col, self._base, self._base)
        self._calc_H = partial(plant.CalcMassMatrix, ctx)

    def set_positions(self, q: np.ndarray) -> None:
        """Set the model's joint positions, rad, (6,); the calls below use them."""
        self._set_q(q)

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """``(p_BT (3,), R_BT (3, 3))`` of the TCP in base_link."""
        p, R = self._tcp_pose_lists()
        return np.array(p), np.array(R)

    def _tcp_pose_lists(self, finite: bool = False) -> tuple[list, list]:
        """:meth:`tcp_pose` as lists: ``p_BT`` (3 floats), ``R_BT`` (3 rows of 3 floats).

        ``finite``: the positions set are finite (a shortcut below relies on it).
        """
        X = self._calc_X_B0()
        # One conversion instead of rotation().matrix(), translation(); then
        # p_BT = p_B0 + R_B0 p_0T and R_BT = R_B0 R_0T in floats (equal to the matrix
        # products to rounding; numpy's on 3-vectors cost more than the kinematics).
        (a0, a1, a2, px), (b0, b1, b2, py), (c0, c1, c2, pz) = X.GetAsMatrix34().tolist()
        tx, ty, tz = self._p_tool0_tcp_l
        if finite and self._tcp_on_flange_z:
            # R_0T = I and p_0T = (0, 0, tz) (the station's TCP): the products below then
            # add signed zeros (finite entries times 0) to one term, which leaves it
            # unchanged unless that term is itself zero; so when no term is zero they are
            # R_B0 and p_B0 + tz z_B0 exactly (bitwise), at a third of the cost.
            ta, tb, tc = a2 * tz, b2 * tz, c2 * tz
            if a0 and a1 and a2 and b0 and b1 and b2 and c0 and c1 and c2 and ta and tb and tc:
                return [px + ta, py + tb, pz + tc], [[a0, a1, a2], [b0, b1, b2], [c0, c1, c2]]
        (s00, s01, s02), (s10, s11, s12), (s20, s21, s22) = self._R_tool0_tcp_l
        return ([px + (a0 * tx + a1 * ty + a2 * tz), py + (b0 * tx + b1 * ty + b2 * tz),
                 pz + (c0 * tx + c1 * ty + c2 * tz)],
                [[a0 * s00 + a1 * s10 + a2 * s20, a0 * s01 + a1 * s11 + a2 * s21,
                  a0 * s02 + a1 * s12 + a2 * s22],
                 [b0 * s00 + b1 * s10 + b2 * s20, b0 * s01 + b1 * s11 + b2 * s21,
                  b0 * s02 + b1 * s12 + b2 * s22],
                 [c0 * s00 + c1 * s10 + c2 * s20, c0 * s01 + c1 * s11 + c2 * s21,
                  c0 * s02 + c1 * s12 + c2 * s22]])

    def jacobian(self) -> np.ndarray:
        """TCP spatial-velocity Jacobian in base_link, translation rows first, (6, 6).

        A new C-ordered array each call.
        """
        return self._calc_J_drake().take(_ROWS_LINEAR_FIRST, 0)

    def mass_matrix(self) -> np.ndarray:
        """Virtual joint-space inertia ``H_v(q)``, kg m^2, (6, 6)."""
        return self._calc_H()


def _has_moving_inboard_joint(plant, body) -> bool:
    for j in range(plant.num_joints()):
        joint = plant.get_joint(JointIndex(j))
        if joint.child_body().index() == body.index():
            return joint.num_velocities() > 0
    return False


# --------------------------------------------------------------------------------------
# The FDCC core: one control cycle over an explicit state vector
# --------------------------------------------------------------------------------------

try:  # numpy's LAPACK gesv without the wrapper's checks (~2 us instead of ~9 us)
    from numpy.linalg import _umath_linalg

    def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
        return _umath_linalg.solve1(A, b)

    _solve(np.eye(2), np.ones(2))
except (ImportError, AttributeError, TypeError):  # pragma: no cover - other numpy
    _solve = np.linalg.solve

# State layout (one vector, so the LeafSystem keeps it as discrete state). FDCCCore.step
# writes Q_V, V_V, Q_CMD and W_CMD, W_COND, W_FILT each as one contiguous block.
Q_V = slice(0, 6)  # virtual joint positions, rad
V_V = slice(6, 12)  # virtual joint velocities, rad/s
Q_CMD = slice(12, 18)  # last joint position command, rad
W_CMD = slice(18, 24)  # impedance wrench K x~ + D dx~ at T in T, (f, tau)
W_COND = slice(24, 30)  # conditioned F/T wrench at T in T
W_FILT = slice(30, 36)  # low-pass state (tared, before the deadband)
W_BIAS = slice(36, 42)  # tare bias
W_NET = slice(42, 48)  # net wrench s (K x~ + D dx~ + h) at T in T
I_INIT = 48  # 1 once the virtual arm has been set to the measured joints
I_NTARE = 49  # tare samples averaged
I_FAULT = 50  # 1 while holding because of non-finite input
I_FAULTS = 51  # number of cycles held because of non-finite input
S_DETECT = slice(52, 52 + WrenchFaultDetector.SIZE)  # F/T plausibility checks' state
I_SFAULT = S_DETECT.stop  # sensor fault code of this cycle (drake_vic.control.wrench_conditioning)
I_SFAULTS = I_SFAULT + 1  # number of cycles with a sensor fault
STATE_SIZE = I_SFAULTS + 1
assert Q_V.stop == V_V.start and V_V.stop == Q_CMD.start
assert W_CMD.stop == W_COND.start and W_COND.stop == W_FILT.start
_pack_state = struct.Struct(f"={STATE_SIZE}d").pack_into  # a state list into a float64 buffer


class FDCCCore:
    """The FDCC control law over an explicit state vector (layout: module constants).

    ``step`` is one control cycle: condition the wrench, form ``f_net`` from the
    measured TCP pose/twist (forward kinematics of ``arm`` at the measured joints),
    integrate the virtual arm ``q_ddot = H_v^-1 J^T f_net`` and limit the command.
    """

    def __init__(self, arm: VirtualArm, config: FDCCConfig, time_step: float):
        config.validate()
        if not time_step > 0.0:
            raise ConfigError(f"time_step = {time_step!r}: expected > 0")
        self.arm = arm
        self.config = config
        self.time_step = float(time_step)
        self.conditioner = WrenchConditioner(config, time_step)
        n = config.substeps
        self._h = time_step / n
        self._n = n
        self._damp = config.velocity_damping ** (1.0 / n)  # per sub-step
        self._lower = np.array(config.joint_position_lower, dtype=float)
        self._upper = np.array(config.joint_position_upper, dtype=float)
        self._vmax = np.array(config.joint_velocity_limit, dtype=float)
        self._step = float(config.max_command_step)
        self._track = float(config.max_tracking_error)
        self._scale = float(config.error_scale)
        self.detector = WrenchFaultDetector(
            config.ft_range, config.stuck_samples, config.max_force_step,
            config.max_torque_step, int(round(config.jump_hold_time / time_step)))
        self._lower_l = self._lower.tolist()
        self._upper_l = self._upper.tolist()
        self._vmax_l = self._vmax.tolist()
        self._w_max = np.array(config.wrench_max, dtype=float)
        self._w_min = (-self._w_max if config.wrench_min is None
                       else np.array(config.wrench_min, dtype=float))
        self._w_min_l = self._w_min.tolist()
        self._w_max_l = self._w_max.tolist()

    def initial_state(self, q_measured: np.ndarray | None = None) -> np.ndarray:
        """A state vector; initialised at ``q_measured`` (virtual arm there, still)."""
        x = np.zeros(STATE_SIZE)
        if q_measured is not None:
            self.initialize(x, q_measured)
        return x

    def initialize(self, x: np.ndarray, q_measured: np.ndarray) -> bool:
        """Set the virtual arm and the command to ``q_measured`` if finite (in place)."""
        q = np.asarray(q_measured, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            return False
        q = np.clip(q, self._lower, self._upper)
        x[Q_V] = q
        x[V_V] = 0.0
        x[Q_CMD] = q
        x[I_INIT] = 1.0
        return True

    def step(self, x: np.ndarray, pose_desired, twist_desired, stiffness, damping,
             wrench_measured, q_measured, v_measured, pose_measured=None,
             twist_measured=None) -> np.ndarray:
        """One control cycle: the next state vector (a new array) from state ``x``.

        Inputs as the LeafSystem's ports (arrays, shapes (7,), (6,) x 6). A non-finite input
        (or a zero quaternion) holds the last command and sets the fault flag; values so
        large that their sum overflows count as non-finite. The raw F/T sample is then
        checked (:class:`drake_vic.control.wrench_conditioning.WrenchFaultDetector`): a hold code holds the last
        command likewise (virtual arm at rest, the sample not filtered) and the first good
        sample after it restarts the filter at itself; a dropped sample reuses the last
        conditioned wrench. ``pose_measured``, ``twist_measured``: optional, the measured
        TCP pose and twist (else this arm's FK at the joints).
        """
        st = np.asarray(x, dtype=float).tolist()
        if pose_measured is not None:
            pose_measured = np.asarray(pose_measured, dtype=float)
            twist_measured = np.asarray(twist_measured, dtype=float)
        self._step_lists(st, pose_desired, twist_desired, stiffness, damping,
                         wrench_measured, q_measured, v_measured, pose_measured,
                         twist_measured)
        return np.array(st)

    def _step_lists(self, st: list, pose_desired, twist_desired, stiffness, damping,
                    wrench_measured, q_measured, v_measured, pose_measured=None,
                    twist_measured=None) -> None:
        """:meth:`step` on the state as a list of floats, updated in place.

        Everything but the virtual arm's kinematics and dynamics (Drake) and the products
        with ``J`` and ``H_v^-1`` (numpy, so that they round as they always did) is done in
        Python floats: numpy's per-call cost dominates on 6-vectors. The operations are
        those of the array form, in the same order, so the results are bitwise the same
        (``np.maximum(a, b)`` is ``a if a >= b``, as ``max(a, b)``, and both are written
        out as conditionals; ``np.minimum`` likewise). The inputs are arrays, as the ports
        give them. ``pose_measured`` [7] and ``twist_measured`` [6] (base frame), when
        given, are the measured TCP pose and twist (the cell's own forward kinematics of
        the same joints), used instead of this arm's FK at ``q_measured``, ``v_measured``.
        """
        isfinite = math.isfinite
        pl = pose_desired.tolist()
        td = twist_desired.tolist()
        kl = stiffness.tolist()
        dl = damping.tolist()
        wl = wrench_measured.tolist()
        qm = q_measured.tolist()
        if pose_measured is not None:
            pm, tm = pose_measured.tolist(), twist_measured.tolist()
        # finiteness from Python float sums (~0.2 us each instead of ~1 us for
        # ndarray.sum; the same verdicts unless entries near the float maximum overflow
        # in one summation order and not in the other)
        qn = pl[3] * pl[3] + pl[4] * pl[4] + pl[5] * pl[5] + pl[6] * pl[6]
        w_finite = isfinite(sum(wl))
        if not (
            isfinite(sum(pl)) and isfinite(sum(td)) and isfinite(sum(kl))
            and isfinite(sum(dl)) and w_finite and isfinite(sum(qm))
            and isfinite(sum(v_measured.tolist())) and qn > 1e-12
            and (pose_measured is None or (isfinite(sum(pm)) and isfinite(sum(tm))))
        ):
            # Hold the last command; the virtual arm stops so recovery starts from rest.
            st[I_FAULT] = 1.0
            st[I_FAULTS] += 1.0
            st[V_V] = _ZEROS6
            if w_finite:
                st[I_SFAULT] = float(SENSOR_OK)
            else:
                st[I_SFAULT] = float(SENSOR_NONFINITE)
                st[I_SFAULTS] += 1.0
                det = np.array(st[S_DETECT])
                self.detector.reset(det)
                st[S_DETECT] = det.tolist()
            return
        st[I_FAULT] = 0.0
        resumed = st[I_SFAULT] in HOLD_CODES  # the previous cycle's code
        # WrenchFaultDetector.check on the list slice (its scalar core, without the
        # conversions from and to arrays)
        det = st[S_DETECT]
        code = self.detector._check(det, wl, det[0:6])
        st[S_DETECT] = det
        st[I_SFAULT] = float(code)
        if code != SENSOR_OK:
            st[I_SFAULTS] += 1.0
            if code in HOLD_CODES:
                st[V_V] = _ZEROS6
                return
        q_prev = st[Q_CMD]  # the last command (before a first initialisation sets it)
        if st[I_INIT] < 0.5:
            lower, upper = self._lower_l, self._upper_l
            if len(qm) == 6 and all(lo < qi < hi for qi, lo, hi in zip(qm, lower, upper)):
                # initialize() with the clip to the limits the identity
                st[Q_V] = qm
                st[V_V] = _ZEROS6
                st[Q_CMD] = qm
                st[I_INIT] = 1.0
            else:
                xa = np.array(st)
                self.initialize(xa, q_measured)
                st[:] = xa.tolist()

        arm = self.arm
        set_q, calc_J, calc_H = arm._set_q, arm._calc_J_drake, arm._calc_H
        if pose_measured is None:
            # Measured TCP pose and twist: forward kinematics at the measured joints.
            set_q(q_measured)
            p_BT, R_BT = arm._tcp_pose_lists(finite=True)  # q_measured is finite here
            # arm.jacobian() @ v, the Jacobian's rows reordered (v, w)
            twist = (calc_J().take(_ROWS_LINEAR_FIRST, 0) @ v_measured).tolist()
        else:  # the cell's measurement of the same (saves four Drake calls per cycle)
            px, py, pz, w, x, y, z = pm
            p_BT = [px, py, pz]
            R_BT = quat_to_rotation_rows(w, x, y, z)
            twist = tm
        cond = self.conditioner
        taring = st[I_NTARE] < cond.tare_samples
        if not taring:
            # J and H_v of the virtual arm for the first sub-step, right after the measured
            # kinematics (all the Drake calls together; they do not depend on the wrench)
            set_q(np.array(st[Q_V]))
            J = calc_J().take(_ROWS_LINEAR_FIRST, 0)  # arm.jacobian()
            H = calc_H()
        r = math.sqrt(qn)  # unit quaternion of the desired pose
        pd = [pl[0], pl[1], pl[2], pl[3] / r, pl[4] / r, pl[5] / r, pl[6] / r]
        e, de = _tcp_errors_lists(pd, p_BT, R_BT, td, twist)
        # w_imp = min(max(max(K, 0) x~ + max(D, 0) dx~, w_min), w_max) (the safety clip),
        # with the builtins written out: max(a, b) is (b if b > a else a), min(a, b) is
        # (b if b < a else a), also for NaN and signed zeros
        w_imp = []
        for k, ei, d, di, lo, hi in zip(kl, e, dl, de, self._w_min_l, self._w_max_l):
            w = (0.0 if 0.0 > k else k) * ei + (0.0 if 0.0 > d else d) * di
            w = lo if lo > w else w
            w_imp.append(hi if hi < w else w)

        if taring:
            # Tare window: the robot is held still at the start command.
            st[W_CMD] = w_imp
            if code == SENSOR_OK:
                st[W_BIAS], st[I_NTARE] = cond._tare_lists(st[W_BIAS], st[I_NTARE], wl)
            st[W_COND] = _ZEROS6
            st[W_NET] = _ZEROS6
            st[V_V] = _ZEROS6
            return
        if code == SENSOR_DROPPED:
            st[W_CMD] = w_imp
            h = st[W_COND]  # not refreshed: hold the last conditioned wrench
        else:
            bias = st[W_BIAS]
            # the filter restarts at the first good sample after a hold
            filt = [wi - b for wi, b in zip(wl, bias)] if resumed else st[W_FILT]
            filt, h = cond._condition_lists(filt, bias, wl)
            st[W_CMD.start:W_FILT.stop] = w_imp + h + filt  # one assignment, 18 floats
        f_T = [a + b for a, b in zip(w_imp, h)]
        if self._scale != 1.0:
            scale = self._scale
            f_T = [a * scale for a in f_T]
        st[W_NET] = f_T
        # (R_BT f, R_BT tau): _wrench_to_base in floats
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = R_BT
        fx, fy, fz, tx, ty, tz = f_T
        f_B = np.array((r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz,
                        r20 * fx + r21 * fy + r22 * fz, r00 * tx + r01 * ty + r02 * tz,
                        r10 * tx + r11 * ty + r12 * tz, r20 * tx + r21 * ty + r22 * tz))

        # Virtual forward dynamics, semi-implicit Euler over the sub-steps.
        q = st[Q_V]
        v = st[V_V]
        h_sub = self._h
        damp = self._damp
        lower, upper, vmax = self._lower_l, self._upper_l, self._vmax_l
        for sub in range(self._n):
            if sub:
                set_q(np.array(q))
                J = calc_J().take(_ROWS_LINEAR_FIRST, 0)  # arm.jacobian()
                H = calc_H()
            qdd = _solve(H, J.T @ f_B).tolist()  # q_ddot = H_v^-1 J^T f_net
            for i in range(6):
                # v = min(max(damp (v + h q_ddot), -v_max), v_max) (builtins written out)
                vi = damp * (v[i] + h_sub * qdd[i])
                vm = vmax[i]
                vi = -vm if -vm > vi else vi
                vi = vm if vm < vi else vi
                qi = q[i] + h_sub * vi
                # Position limits (FZI applyJointLimits): stop the joint at its limit.
                if qi < lower[i]:
                    qi = lower[i]
                    vi = 0.0 if 0.0 > vi else vi  # max(vi, 0.0)
                elif qi > upper[i]:
                    qi = upper[i]
                    vi = 0.0 if 0.0 < vi else vi  # min(vi, 0.0)
                q[i] = qi
                v[i] = vi

        # The virtual arm may not run away from the measured one (wind-up guard); then the
        # command step per cycle is bounded, and the virtual arm follows the bounded command.
        track = self._track
        step = self._step
        big = False
        for i in range(6):
            qi = q[i]
            lead = qi - qm[i]
            if abs(lead) > track:
                qi = q[i] = qm[i] + (track if lead > 0.0 else -track)
                v[i] = 0.0
            dq = qi - q_prev[i]
            if abs(dq) > step:
                big = True
                q[i] = q_prev[i] + (step if dq > 0.0 else -step)
                v[i] = (q[i] - q_prev[i]) / self.time_step
        if big:
            q = [min(max(qi, lo), hi) for qi, lo, hi in zip(q, lower, upper)]
        st[Q_V.start:Q_CMD.stop] = q + v + q  # one assignment of the three, 18 floats


# --------------------------------------------------------------------------------------
# The LeafSystem
# --------------------------------------------------------------------------------------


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
    They must be the same TCP as the model's ``tcp`` frame.

    Outputs (all from discrete state, updated every ``time_step``):
    ``joint_position_command`` [6] rad; ``wrench_commanded`` [6] the impedance
    wrench ``K x~ + D dx~/dt`` at the TCP in the TCP frame; ``input_fault`` [1] 1
    while holding because of a non-finite input; ``wrench_conditioned`` [6] the
    tared, filtered, deadbanded F/T wrench used (TCP frame); ``wrench_net`` [6]
    ``s (K x~ + D dx~/dt + h)`` (TCP frame); ``virtual_joint_velocity`` [6] rad/s;
    ``taring`` [1] 1 during the tare window at start (command held);
    ``sensor_fault`` [1] the F/T fault code of this cycle
    (:data:`drake_vic.control.wrench_conditioning.SENSOR_FAULT_CODES`: 0 good, 1 non-finite, 2 saturated,
    3 stuck, 4 dropped, 5 implausible jump; on 1, 2, 3, 5 the command is held).

    The virtual arm is set to the measured joints by an initialization event (and on
    the first cycle with finite joints). Non-semantic caches: the controller-side
    MultibodyPlant and its context (:class:`VirtualArm`) are Python attributes.
    """

    def __init__(self, model_file_or_plant=None, *, config: FDCCConfig = None,
                 time_step: float = 0.002):
        super().__init__()
        config = dataclasses.replace(config) if config is not None else FDCCConfig()
        config.validate()
        self.config = config
        self.time_step = float(time_step)
        self.arm = VirtualArm(model_file_or_plant, config)
        self.core = FDCCCore(self.arm, config, time_step)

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

        self._state = self.DeclareDiscreteState(STATE_SIZE)
        self._state_group = int(self._state)  # a plain int: the cheaper binding
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self.time_step, offset_sec=0.0, update=self._update)
        self.DeclareInitializationDiscreteUpdateEvent(self._initialize)

        deps = {self.xd_ticket()}

        def output(name, sl):
            n = sl.stop - sl.start if isinstance(sl, slice) else 1

            def calc(context, out):
                out.SetFromVector(context.get_discrete_state(self._state).value()[sl])

            return self.DeclareVectorOutputPort(
                name, BasicVector(n), calc, prerequisites_of_calc=deps)

        self._q_cmd_out = output("joint_position_command", Q_CMD)
        self._w_cmd_out = output("wrench_commanded", W_CMD)
        self._fault_out = output("input_fault", slice(I_FAULT, I_FAULT + 1))
        self._w_cond_out = output("wrench_conditioned", W_COND)
        self._w_net_out = output("wrench_net", W_NET)
        self._v_virtual_out = output("virtual_joint_velocity", V_V)
        self._sensor_fault_out = output("sensor_fault", slice(I_SFAULT, I_SFAULT + 1))

        taring_samples = self.core.conditioner.tare_samples

        def calc_taring(context, out):
            x = context.get_discrete_state(self._state).value()
            out.SetAtIndex(0, 1.0 if x[I_NTARE] < taring_samples else 0.0)

        self._taring_out = self.DeclareVectorOutputPort(
            "taring", BasicVector(1), calc_taring, prerequisites_of_calc=deps)

    def _initialize(self, context, discrete_state):
        """Start the virtual arm at the measured joints, still."""
        x = context.get_discrete_state(self._state).value().copy()
        if self._q_meas.HasValue(context):
            self.core.initialize(x, self._q_meas.Eval(context))
        discrete_state.set_value(self._state, x)

    def _update(self, context, discrete_state):
        """One FDCC control cycle (:meth:`FDCCCore.step`) on the state as a list of floats.

        ``discrete_state`` holds the current state on entry (Drake initialises the update's
        output with it): read from it and packed back into it, one view for both.
        """
        x = discrete_state.get_mutable_value(self._state_group)
        st = x.tolist()
        if self._pose_meas.HasValue(context):
            pose, twist = self._pose_meas.Eval(context), self._twist_meas.Eval(context)
        else:
            pose = twist = None
        self.core._step_lists(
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
        )
        # struct packs the floats into the vector's buffer at half the cost of
        # ndarray.__setitem__ from a list (the same doubles)
        _pack_state(x, 0, *st)
