"""Forward Dynamics Compliance Control (FDCC) for the position-controlled UR5e: the maths.

The UR5e takes joint position commands, so the paper (Sec. III-A) renders its impedance law
``eq:impedancemodel`` through FDCC (Scherzinger, Roennau, Dillmann, IROS 2017,
doi:10.1109/IROS.2017.8206325): a *virtual* copy of the arm with almost massless links is
driven by the net wrench at the TCP, and its integrated joint positions are the command::

    f_net = s (h_imp + h),  h_imp = clip(K x_tilde + D dx_tilde/dt - D_w xdot, h_min, h_max)
    D_w = (1 - gamma^2) D_c                                                        (in T)
    q_ddot = H_v(q)^-1 J(q)^T [R_BT f_net]                          (J, R_BT in the base B)

``x_tilde``, ``dx_tilde/dt``: the paper's error of the measured TCP pose and twist
(``pose_math.tcp_errors``); ``h``: the conditioned F/T wrench; ``xdot`` the measured TCP
twist (in T) and ``D_w`` the damping to the world of the compliant robot (below). One cycle
(:meth:`FDCCCore.step`): (1) condition the wrench, ``h = deadband(lowpass(w - bias))``
(:class:`~drake_vic.control.wrench_conditioning.WrenchConditioner`: plausibility checks,
tare, first-order low-pass, deadband ``|u| - d^2/|u|``); (2) the impedance wrench
(:meth:`FDCCCore.impedance_wrench`, ``eq:impedancemodel`` without its inertia term, which
the virtual arm renders; the bounds of ``eq:general_QP_formulation``); (3) the virtual arm,
one semi-implicit Euler step under ``f_net``: velocity damping, velocity limits (optionally
the TCP's speed, :func:`tcp_speed_scale`), position limits, the bounds of the command
(:meth:`FDCCCore.integrate_virtual_arm`). Drake-free: the virtual arm
(:class:`drake_vic.control.virtual_arm.VirtualArm`) is passed in.

From FZI's ``cartesian_controllers``: the virtual model (moving links 0.1 kg with a tiny
inertia, an end mass, here at the TCP), ``v *= velocity_damping`` per cycle, the gain
``error_scale``, position limits after integration, the start at the measured joints.
Departures, and why (measurements: docs/design/fdcc.md):

* one step of ``time_step`` per cycle (FZI: a fixed 0.02 s), so that ``K``, ``D`` and
  ``Lambda`` keep their units and the impedance the tank books is the one rendered;
* the virtual arm runs free (FZI re-synchronises it with the measured joints, which makes
  the contact force depend on the servo gains), bounded by ``max_tracking_error``;
* semi-implicit Euler, joint velocity limits, a bounded command step, and a hold on a
  non-finite input or an implausible F/T sample (the safe state of a position-controlled
  arm without a trustworthy reading is to stop);
* wrench conditioning (FZI leaves it to the driver): a bias moves a compliant robot;
* ``h_imp`` clipped to ``[h_min, h_max]``, the last safety layer when the QP was infeasible;
* the compliant robot damped to the world, ``-D_w xdot`` with ``D_w = (1 - gamma^2) D_c``
  (``compliant_damping``, 0 in the paper; gamma the autonomy level, the complement of
  ``eq:Kdes``'s blend): at ``K_min`` the paper's ``D = 2 d_r sqrt(K Lambda)`` is ~1.4 N s/m,
  so a robot let go while moving glides on and a push flings it. A damped mass moves
  ``J / D`` under an impulse ``J`` and runs at ``F / D`` under a force ``F``: a 15 N, 0.5 s
  push within 25 cm needs ``D >= 30 N s/m``, guiding at 0.3 m/s with at most 10 N needs
  ``D <= 33``. To the world, not to the desired motion: ``D dx_tilde`` would drive the
  person's guidance towards the DMP's not yet learned motion (tried as a floor on ``D``: a
  figure-eight was learned at twice its period). Damping only dissipates (its power is
  ``-xdot D_w xdot <= 0``), so the tank, which books the paper's impedance, is unchanged;
  it fades out as the robot takes over, where ``D`` damps the task motion;
* the end body's rotational inertia 0.05 kg m^2 (FZI: 1), which makes the rotational
  natural frequency under ``K_am`` the translational one and ends a stick-slip limit cycle.

The cycle is written once, :meth:`FDCCCore._cycle`; the private fast path
:mod:`drake_vic.control._fdcc_fast` overrides only its arithmetic.
"""

from __future__ import annotations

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
from drake_vic.control.pose_math import quat_to_rotation, rotation_to_quat, tcp_errors
from drake_vic.control.state_layout import StateLayout
from drake_vic.control.wrench_conditioning import (
    DETECTOR_LAYOUT,
    HOLD_CODES,
    WrenchConditioner,
)

__all__ = ["STATE_LAYOUT", "FDCCConfig", "FDCCCore", "tcp_speed_scale"]

_TWO_PI = 2.0 * math.pi


@dataclass
class FDCCConfig:
    """FDCC parameters (FZI ``cartesian_controllers`` defaults where they have one)."""

    # Virtual model (FZI ForwardDynamicsSolver: link_mass 0.1 kg, ip_min 1e-6, end 1 kg/1).
    link_mass: float = 0.1  # kg, every moving link but the end
    link_rotational_inertia: float = 1e-6  # kg m^2, about each axis, at the link frame
    end_mass: float = 1.0  # kg, on tool0, centre of mass at the TCP
    end_rotational_inertia: float = 0.05  # kg m^2, about each axis through the TCP (FZI: 1)
    error_scale: float = 1.0  # gain s on the net wrench (FZI solver.error_scale)
    velocity_damping: float = 0.99  # fraction of virtual joint velocity kept per cycle
    # D_c: the compliant robot's damping to the world, (1 - gamma^2) D_c (N s/m, N m s/rad);
    # not in the paper (0); needs the autonomy level gamma (input port autonomy)
    compliant_damping: list[float] = field(default_factory=lambda: [0.0] * 6)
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
    # The virtual arm's TCP speed (an option, off in both profiles: README, Parameters):
    # each sub-step's joint velocity is scaled down so that the TCP moves at most
    # tcp_speed_limit [m/s] and turns at most tcp_angular_speed_limit [rad/s] (0: not
    # limited, FZI's solver): a compliant robot shoved by a hand otherwise runs up to the
    # joint velocity limits (docs/design/fdcc.md).
    tcp_speed_limit: float = 0.0  # m/s
    tcp_angular_speed_limit: float = 0.0  # rad/s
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
    # bias step (drake_vic.control.wrench_conditioning; measured peaks:
    # docs/design/wrench_conditioning.md).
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
        require_positive("error_scale", self.error_scale)
        require_in_range("velocity_damping", self.velocity_damping, 0.0, 1.0, low_open=True)
        require_length("compliant_damping", self.compliant_damping, 6)
        require_finite("compliant_damping", list(self.compliant_damping))
        require_nonnegative("compliant_damping", list(self.compliant_damping))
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
        require_nonnegative("tcp_speed_limit", self.tcp_speed_limit)
        require_nonnegative("tcp_angular_speed_limit", self.tcp_angular_speed_limit)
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


# FDCC's state: one vector, so that the LeafSystem keeps it as one discrete-state group.
STATE_LAYOUT = StateLayout(
    q_virtual=6,  # virtual joint positions q, rad
    v_virtual=6,  # virtual joint velocities dq/dt, rad/s
    q_command=6,  # the last joint position command, rad
    wrench_commanded=6,  # impedance wrench h_imp = K x~ + D dx~ - D_w xdot (clipped), T in T
    wrench_conditioned=6,  # conditioned F/T wrench h at T in T
    wrench_filtered=6,  # low-pass state (tared, before the deadband)
    wrench_bias=6,  # tare bias
    wrench_net=6,  # net wrench f_net = s (h_imp + h) at T in T
    initialized=(),  # 1 once the virtual arm has been set to the measured joints
    tare_count=(),  # tare samples averaged
    input_fault=(),  # 1 while holding because of a non-finite input
    input_faults=(),  # number of cycles held because of a non-finite input
    detector=DETECTOR_LAYOUT.size,  # the F/T plausibility checks' state
    sensor_fault=(),  # sensor fault code of this cycle (wrench_conditioning.SENSOR_FAULT_CODES)
    sensor_faults=(),  # number of cycles with a sensor fault
)


_ZEROS6 = (0.0,) * 6  # a still virtual arm, no net wrench (an array's or a list's part)


def _finite(u: np.ndarray) -> bool:
    """Whether ``u`` and the sum of its entries are finite (entries so large that their sum
    overflows count as non-finite)."""
    return math.isfinite(np.sum(u))


def tcp_speed_scale(J: list, v: list, speed_limit: float, angular_limit: float) -> float:
    """The factor in ``(0, 1]`` that brings the TCP twist ``V = J v`` (``J`` the Jacobian as
    6 rows of 6 floats, linear rows first; ``v`` 6 joint velocities) within
    ``|V_lin| <= speed_limit`` [m/s] and ``|V_ang| <= angular_limit`` [rad/s] (a limit 0:
    that part not limited); scaling the whole joint velocity by it keeps the direction of
    the motion. In Python floats (both of FDCC's cores call it with the same J and v)."""
    V = [r[0] * v[0] + r[1] * v[1] + r[2] * v[2] + r[3] * v[3] + r[4] * v[4] + r[5] * v[5]
         for r in J]  # fmt: skip
    scale = 1.0
    if speed_limit > 0.0:
        speed = math.sqrt(V[0] * V[0] + V[1] * V[1] + V[2] * V[2])
        if speed > speed_limit:
            scale = speed_limit / speed
    if angular_limit > 0.0:
        rate = math.sqrt(V[3] * V[3] + V[4] * V[4] + V[5] * V[5])
        if rate > angular_limit:
            scale = min(scale, angular_limit / rate)
    return scale


class FDCCCore:
    """The FDCC control law over an explicit state vector (:data:`STATE_LAYOUT`), numpy.

    :meth:`step` is one control cycle in three parts (module docstring): condition the
    wrench (:attr:`conditioner`), the impedance wrench (:meth:`impedance_wrench`) from the
    measured TCP pose and twist, and the virtual arm integrated under the net wrench
    (:meth:`integrate_virtual_arm`). :meth:`step_floats` is the same cycle on the state as a
    list of floats, in place (what the LeafSystem calls).

    Args:
        arm: the virtual arm, an object with ``set_positions(q)`` and, at those joints,
            ``tcp_pose() -> (p_BT (3,), R_BT (3, 3))``, ``jacobian() -> J (6, 6)``
            (base frame, translation rows first) and ``mass_matrix() -> H_v (6, 6)``
            (:class:`drake_vic.control.virtual_arm.VirtualArm`; the fast path also uses
            its float form ``tcp_pose_floats``).
        config: the parameters (validated here).
        time_step: the control period dt, s.
    """

    layout = STATE_LAYOUT

    def __init__(self, arm, config: FDCCConfig, time_step: float):
        config.validate()
        if not time_step > 0.0:
            raise ConfigError(f"time_step = {time_step!r}: expected > 0")
        self.arm = arm
        self.config = config
        self.time_step = float(time_step)
        self.conditioner = WrenchConditioner(config, time_step, STATE_LAYOUT)
        self.error_scale = float(config.error_scale)  # s
        self.wrench_max = np.array(config.wrench_max, dtype=float)  # h_max
        self.wrench_min = (-self.wrench_max if config.wrench_min is None  # h_min
                           else np.array(config.wrench_min, dtype=float))
        self.q_lower = np.array(config.joint_position_lower, dtype=float)
        self.q_upper = np.array(config.joint_position_upper, dtype=float)
        self.v_max = np.array(config.joint_velocity_limit, dtype=float)
        self._tcp_limited = config.tcp_speed_limit > 0.0 or config.tcp_angular_speed_limit > 0.0
        self.compliant_damping = np.array(config.compliant_damping, dtype=float)  # D_c
        self.damps_compliant = bool(np.any(self.compliant_damping > 0.0))

    def initial_state(self, q_measured: np.ndarray | None = None) -> np.ndarray:
        """A state vector; initialised at ``q_measured`` (virtual arm there, still)."""
        x = STATE_LAYOUT.zeros()
        if q_measured is not None:
            self.initialize(x, q_measured)
        return x

    def initialize(self, x: np.ndarray, q_measured: np.ndarray) -> bool:
        """Set the virtual arm and the command to ``q_measured`` if finite (in place),
        clipped to the joint limits, the virtual arm at rest (FZI ``setStartState``)."""
        L = STATE_LAYOUT
        q = np.asarray(q_measured, dtype=float)
        if q.shape != (6,) or not np.all(np.isfinite(q)):
            return False
        q = np.clip(q, self.q_lower, self.q_upper)
        x[L.q_virtual] = q
        x[L.v_virtual] = 0.0
        x[L.q_command] = q
        x[L.initialized] = 1.0
        return True

    def step(self, x: np.ndarray, pose_desired, twist_desired, stiffness, damping,
             wrench_measured, q_measured, v_measured, pose_measured=None,
             twist_measured=None, autonomy: float = 1.0) -> np.ndarray:
        """One control cycle: the next state vector (a new array) from state ``x``.

        Inputs as the LeafSystem's ports (arrays): ``pose_desired`` (7,) and
        ``twist_desired`` (6,) of the TCP in the base frame B, ``stiffness`` K and
        ``damping`` D (6,) diagonals in the TCP frame T, ``wrench_measured`` w (6,) the raw
        F/T reading at T in T, ``q_measured``, ``v_measured`` (6,) the joints;
        ``pose_measured`` (7,), ``twist_measured`` (6,): optional, the measured TCP pose and
        twist in B (else the arm's forward kinematics at the joints); ``autonomy`` gamma
        (float), for the compliant robot's damping to the world (1: none).

        A non-finite input (or a zero quaternion) holds the last command and sets the
        fault flag. The raw F/T sample is then checked
        (:class:`~drake_vic.control.wrench_conditioning.WrenchFaultDetector`): a hold code
        holds the last command likewise (virtual arm at rest, the sample not filtered);
        during the tare window the command is held at the start.
        """
        x = np.array(x, dtype=float)
        self._cycle(x, pose_desired, twist_desired, stiffness, damping, wrench_measured,
                    q_measured, v_measured, pose_measured, twist_measured, autonomy)
        return x

    def step_floats(self, st: list, *inputs) -> None:
        """:meth:`step` on the state as a list of floats, updated in place (the inputs as
        :meth:`step`'s)."""
        st[:] = self.step(np.array(st), *inputs).tolist()

    def _cycle(self, x, pose_desired, twist_desired, stiffness, damping, wrench_measured,
               q_measured, v_measured, pose_measured, twist_measured, autonomy) -> None:
        """The cycle of :meth:`step` on the state ``x`` in place (read and written by
        part): the holds, the tare, the counts, the three parts of the module docstring;
        the arithmetic in the methods the fast path overrides (``_usable_inputs``,
        ``_condition``, ``_initialize``, ``_measured_tcp``, ``_errors``, ``_world_damping``,
        ``_twist_in_tcp``, ``_impedance_wrench``, ``_net_wrench``,
        ``_integrate_virtual_arm``)."""
        L = STATE_LAYOUT
        inputs = None if autonomy != autonomy else self._usable_inputs(  # gamma NaN: hold
            pose_desired, twist_desired, stiffness, damping, wrench_measured, q_measured,
            v_measured, pose_measured, twist_measured)
        if inputs is None:
            # Hold the last command; the virtual arm stops so that recovery starts from rest.
            x[L.input_fault] = 1.0
            x[L.input_faults] += 1.0
            x[L.v_virtual] = _ZEROS6
            self.conditioner.skip(x, _finite(wrench_measured))
            return
        # the inputs in the form the arithmetic takes (arrays here, float lists fast)
        X_des, twist_d, K, D, w, q_m, X_BT, V_BT = inputs
        x[L.input_fault] = 0.0

        # (1) the conditioned F/T wrench h (at T in T)
        code, taring = self._condition(x, w)
        if code in HOLD_CODES:  # a protective hold: the last command, the virtual arm at rest
            x[L.v_virtual] = _ZEROS6
            return
        q_command = x[L.q_command].copy()  # the last command (before a first initialisation)
        if x[L.initialized] < 0.5:
            self._initialize(x, q_measured)

        # (2) the impedance wrench from the measured TCP pose X_BT and twist V_BT (in B)
        X_BT, R_BT, V_BT = self._measured_tcp(q_measured, v_measured, X_BT, V_BT)
        # x~ = (p_des - p, Log(q_des * conj(q))) and its rate (eq:impedancemodel), at T in T
        x_tilde, dx_tilde = self._errors(X_des, twist_d, X_BT, R_BT, V_BT)
        # the compliant robot damped to the world: D_w = (1 - gamma^2) D_c on xdot (in T)
        D_w = self._world_damping(autonomy)
        xdot = None if D_w is None else self._twist_in_tcp(R_BT, V_BT)
        h_imp = self._impedance_wrench(x_tilde, dx_tilde, K, D, D_w, xdot)
        x[L.wrench_commanded] = h_imp
        if taring:  # the tare window: the robot is held still at the start command
            x[L.wrench_net] = _ZEROS6
            x[L.v_virtual] = _ZEROS6
            return

        # (3) the virtual arm under the net wrench f_net = s (h_imp + h) (at T in T)
        f_net = self._net_wrench(h_imp, x[L.wrench_conditioned])
        x[L.wrench_net] = f_net
        q, v = self._integrate_virtual_arm(x[L.q_virtual], x[L.v_virtual], f_net, R_BT,
                                           q_m, q_command)  # fmt: skip
        x[L.q_virtual] = q
        x[L.v_virtual] = v
        x[L.q_command] = q

    # -- the per-cycle arithmetic (the fast path overrides these) ---------------------

    def _usable_inputs(self, pose_desired, twist_desired, stiffness, damping,
                       wrench_measured, q_measured, v_measured, pose_measured,
                       twist_measured) -> tuple | None:
        """None if an input is not finite or the desired quaternion is zero; else
        ``(X_des, twist_desired, K, D, w, q_measured, pose_measured, twist_measured)``,
        ``X_des`` the desired pose with its quaternion normalised."""
        q_des = np.asarray(pose_desired[3:7], dtype=float)
        inputs = [pose_desired, twist_desired, stiffness, damping, wrench_measured,
                  q_measured, v_measured]
        if pose_measured is not None:
            inputs += [pose_measured, twist_measured]
        if not (all(_finite(u) for u in inputs) and q_des @ q_des > 1e-12):
            return None
        X_des = np.concatenate((pose_desired[:3], q_des / math.sqrt(q_des @ q_des)))
        return (X_des, twist_desired, stiffness, damping, wrench_measured, q_measured,
                pose_measured, twist_measured)

    def _condition(self, x, w) -> tuple[int, bool]:
        """Part (1): the conditioner's cycle on the raw sample ``w``; ``(code, taring)``."""
        return self.conditioner.step(x, w)

    def _initialize(self, x, q_measured) -> None:
        """:meth:`initialize` (the first cycle with finite joints)."""
        self.initialize(x, q_measured)

    def _measured_tcp(self, q_measured, v_measured, pose_measured, twist_measured):
        """``(X_BT, R_BT, V_BT)``: the measured TCP pose (7,), its rotation (3, 3) and
        twist (6,) in B: the cell's, or the arm's forward kinematics at the joints."""
        if pose_measured is None:
            self.arm.set_positions(q_measured)
            p_BT, R_BT = self.arm.tcp_pose()
            X_BT = np.concatenate((p_BT, rotation_to_quat(R_BT)))
            return X_BT, R_BT, self.arm.jacobian() @ v_measured
        return pose_measured, quat_to_rotation(pose_measured[3:7]), twist_measured

    def _errors(self, X_des, twist_desired, X_BT, R_BT, V_BT):
        """``(x~, dx~/dt)`` at T in T (:func:`~drake_vic.control.pose_math.tcp_errors`)."""
        return tcp_errors(X_des, twist_desired, X_BT, V_BT)

    def _world_damping(self, gamma):
        """:meth:`world_damping`."""
        return self.world_damping(gamma)

    def _twist_in_tcp(self, R_BT, V_BT):
        """``xdot = (R_BT^T v, R_BT^T omega)``, the measured twist in T, (6,)."""
        return np.concatenate((R_BT.T @ V_BT[:3], R_BT.T @ V_BT[3:]))

    def _impedance_wrench(self, x_tilde, dx_tilde, K, D, D_w, xdot):
        """:meth:`impedance_wrench`."""
        return self.impedance_wrench(x_tilde, dx_tilde, K, D, D_w, xdot)

    def _net_wrench(self, h_imp, h) -> np.ndarray:
        """``f_net = s (h_imp + h)``."""
        return self.error_scale * (h_imp + h)

    def _integrate_virtual_arm(self, q, v, f_net, R_BT, q_measured, q_command):
        """:meth:`integrate_virtual_arm`."""
        return self.integrate_virtual_arm(q, v, f_net, R_BT, q_measured, q_command)

    # -- the parts of the cycle, public -------------------------------------------------

    def world_damping(self, gamma: float) -> np.ndarray | None:
        """The compliant robot's damping to the world, ``D_w = (1 - gamma^2) D_c`` (6,),
        gamma clipped to [0, 1]; ``None`` where it is 0 (``D_c`` 0, as in the paper, or
        gamma 1)."""
        g = min(max(float(gamma), 0.0), 1.0)
        if not self.damps_compliant or g == 1.0:
            return None
        return (1.0 - g * g) * self.compliant_damping

    def impedance_wrench(self, x_tilde: np.ndarray, dx_tilde: np.ndarray,
                         stiffness: np.ndarray, damping: np.ndarray,
                         world_damping: np.ndarray | None = None,
                         twist: np.ndarray | None = None) -> np.ndarray:
        """The impedance wrench at T in T, (6,): eq:impedancemodel's spring and damper,
        ``h_imp = clip(K x~ + D dx~ - D_w xdot, h_min, h_max)`` with the diagonals ``K``,
        ``D`` (6,) (negative entries taken as 0), the errors ``x~``, ``dx~`` (6,) in T and,
        if given, the damping to the world ``D_w`` (:meth:`world_damping`) on the measured
        twist ``xdot`` in T (6,).

        The clip to ``[h_min, h_max]`` (``wrench_min``, ``wrench_max``: the tank's bounds of
        eq:general_QP_formulation) is the last safety layer when the QP could not keep the
        wrench there; it only lowers the wrench (the robot yields more).
        """
        K = np.maximum(stiffness, 0.0)
        D = np.maximum(damping, 0.0)
        h = K * x_tilde + D * dx_tilde  # eq:impedancemodel's K x~ + D dx~
        if world_damping is not None:
            h = h - world_damping * twist
        # within eq:general_QP_formulation's bounds
        return np.clip(h, self.wrench_min, self.wrench_max)

    def integrate_virtual_arm(self, q: np.ndarray, v: np.ndarray, f_net: np.ndarray,
                              R_BT: np.ndarray, q_measured: np.ndarray,
                              q_command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One cycle of the virtual arm from joints ``q``, velocities ``v`` (6,) under the
        net wrench ``f_net`` (6,) at T in T: the next ``(q, v)``, ``q`` the joint command.

        ``R_BT`` (3, 3) the measured TCP orientation, ``q_measured`` (6,) the measured
        joints, ``q_command`` (6,) the last command. One semi-implicit Euler step of
        ``dt``.
        """
        cfg = self.config
        arm = self.arm
        # f_net in the base frame B: (R_BT f, R_BT tau)
        f_B = np.concatenate((R_BT @ f_net[:3], R_BT @ f_net[3:]))
        dt = self.time_step
        damp = cfg.velocity_damping  # FZI's v *= 0.99 per cycle
        arm.set_positions(q)
        J = arm.jacobian()
        H_v = arm.mass_matrix()
        q_ddot = np.linalg.solve(H_v, J.T @ f_B)  # FDCC: q_ddot = H_v^-1 J^T f_net
        # semi-implicit Euler: the velocity first (damped, within the velocity limits),
        # then the position with the new velocity
        v = np.clip(damp * (v + dt * q_ddot), -self.v_max, self.v_max)
        if self._tcp_limited:  # the TCP's speed and turn rate, by one factor
            scale = tcp_speed_scale(J.tolist(), v.tolist(), cfg.tcp_speed_limit,
                                    cfg.tcp_angular_speed_limit)  # fmt: skip
            if scale < 1.0:
                v = v * scale
        q = q + dt * v
        # position limits (FZI applyJointLimits): stop the joint at its limit
        v = np.where(q < self.q_lower, np.maximum(v, 0.0),
                     np.where(q > self.q_upper, np.minimum(v, 0.0), v))
        q = np.clip(q, self.q_lower, self.q_upper)
        # The virtual arm may not lead the measured one by more than max_tracking_error
        # (wind-up guard) ...
        lead = q - q_measured
        runaway = np.abs(lead) > cfg.max_tracking_error
        q = np.where(runaway, q_measured + np.copysign(cfg.max_tracking_error, lead), q)
        v = np.where(runaway, 0.0, v)
        # ... and the command moves at most max_command_step per cycle; the virtual arm
        # follows the bounded command.
        dq = q - q_command
        big = np.abs(dq) > cfg.max_command_step
        if big.any():
            q = np.where(big, q_command + np.copysign(cfg.max_command_step, dq), q)
            v = np.where(big, (q - q_command) / self.time_step, v)
            q = np.clip(q, self.q_lower, self.q_upper)
        return q, v
