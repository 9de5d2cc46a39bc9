"""Autonomy level regulator: the autonomy factor gamma and the learning factor zeta.

Paper Sec. II-D: the gamma dynamics (the cases before ``eq:autonomyrate``)::

    dgamma/dt = max(gamma_r, 0) if gamma = 0;  gamma_r if 0 < gamma < 1;
                min(gamma_r, 0) if gamma = 1

    gamma_r = S_m(||xdot||_G^2) (gamma_r_min + k_r gamma)
              (1 - nu1 ||x_tilde||_L^2 - nu2 max(0, xi - xi_min))      (eq:autonomyrate)

    dxi/dt = (dT/dt - xi) / tau_xi                                     (eq:lowpass)

and ``zeta = (1 - gamma)^2`` (Sec. III-A); the paper adapts the progressive-automation
dynamics of Dimeas et al. 2020 (its reference ``Dimes2020Progressive``).

Choices where the paper is silent (the README, "Known differences from the paper"):

* ``x_tilde = pose_error_tcp(pose_desired, pose_measured)`` and the twist are both
  expressed in the measured TCP frame, so that ``L`` and ``G`` are diagonal in the same
  (compliance) frame as ``K``, ``Q``, ``R``: ``L``'s 0.2 weighs the TCP z, the surface
  normal. (The default ``G`` is isotropic per block, so its frame does not matter.)
* ``S_m(x) = 1 / (1 + exp(-a_m (x - x_0)))``, the form of ``eq:sigmoid`` with its own
  steepness ``a_m`` and threshold ``x_0`` (see :class:`AutonomyConfig` for the values).

Discretisation at the control period ``dt``: explicit Euler for gamma with all terms at the
old state (``xi`` too), then clipping to ``[0, 1]``, which is exactly the three cases
above (gamma can never leave ``[0, 1]``); the first-order ``xi`` filter is discretised
exactly for an input held over the period, ``xi += (1 - exp(-dt / tau_xi)) (dT/dt - xi)``.
A non-finite input (or a zero quaternion) holds the state, so no NaN can reach an output.
"""

# No ``from __future__ import annotations``: yaml_load_typed needs the dataclass field
# types as real types, not strings.

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_vic.config_util import (
    ConfigError,
    require_finite,
    require_in_range,
    require_length,
    require_nonnegative,
    require_positive,
)
from drake_vic.control.pose_math import tcp_errors

__all__ = ["AutonomyConfig", "AutonomyCore", "AutonomyRegulator", "motion_sigmoid"]

_ZERO_TWIST = np.zeros(6)  # desired twist for tcp_errors: d(x_tilde)/dt = -(R^T v, R^T w / 2)


@dataclasses.dataclass
class AutonomyConfig:
    """Parameters of the gamma dynamics (defaults: paper Sec. III-A).

    The motion sigmoid (not given in the paper) has its threshold at
    ``||xdot||_G^2 = (2.5 cm/s)^2`` and steepness ``2e4 s^2/m^2``: the rough closed-loop
    prototype saw 0.2 N of F/T noise jitter a ``K_min`` arm past 1 cm/s, where
    ``S_m((1 cm/s)^2) = 2.8e-5`` (and ``S_m(0) = 3.7e-6``), so a still robot's gamma grows
    by less than 3e-4 in 100 s; a hand demonstration (e.g. +-7.5 cm at T = 4 s, peak
    11.8 cm/s) is far above it: ``S_m((3 cm/s)^2) = 0.996``, ``S_m((5 cm/s)^2) = 1``.
    """

    gamma_r_min: float = 0.1  # gamma_{r,min} of eq:autonomyrate [1/s]
    k_r: float = 0.25  # k_r of eq:autonomyrate [1/s]
    nu1: float = 450.0  # nu_1, weight of the tracking error [1/m^2 (1/rad^2)]
    nu2: float = 15.0  # nu_2, weight of the filtered tank power [1/W]
    xi_min: float = 0.8  # xi_min, tank power threshold [W]
    tau_xi: float = 0.5  # tau_xi, time constant of eq:lowpass [s]
    L: list[float] = dataclasses.field(
        default_factory=lambda: [1.0, 1.0, 0.2, 0.1, 0.1, 0.1]
    )  # diagonal of L, TCP frame, (translation, rotation) [1]
    G: list[float] = dataclasses.field(
        default_factory=lambda: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    )  # diagonal of G, TCP frame, (v, omega) [1]
    motion_sigmoid_steepness: float = 2.0e4  # a_m of the motion sigmoid [s^2/m^2]
    motion_sigmoid_threshold: float = 6.25e-4  # x_0 = (2.5 cm/s)^2 [m^2/s^2]
    # Option (off = the paper's eq:autonomyrate): apply the motion sigmoid only while the
    # bracket is positive (gamma rising). In the paper it multiplies the decrease too, so a
    # person who grasps an autonomous robot and holds it still (speed below the threshold)
    # freezes gamma where it is instead of taking the autonomy away.
    motion_gate_rise_only: bool = False
    initial_gamma: float = 0.0  # gamma(0) [1]
    initial_xi: float = 0.0  # xi(0) [W]

    def validate(self) -> None:
        """Raise ConfigError naming the first bad field."""
        require_positive("gamma_r_min", self.gamma_r_min)
        require_nonnegative("k_r", self.k_r)
        require_nonnegative("nu1", self.nu1)
        require_nonnegative("nu2", self.nu2)
        require_finite("xi_min", self.xi_min)
        require_positive("tau_xi", self.tau_xi)
        for name in ("L", "G"):
            value = list(getattr(self, name))
            require_length(name, value, 6)
            require_nonnegative(name, value)
        require_positive("motion_sigmoid_steepness", self.motion_sigmoid_steepness)
        require_nonnegative("motion_sigmoid_threshold", self.motion_sigmoid_threshold)
        require_in_range("initial_gamma", self.initial_gamma, 0.0, 1.0)
        require_finite("initial_xi", self.initial_xi)


def _normalized_pose(pose: np.ndarray, norm: float) -> np.ndarray:
    """``pose`` with its quaternion divided by ``norm``, a new array of shape (7,)."""
    px, py, pz, qw, qx, qy, qz = pose.tolist()
    return np.array((px, py, pz, qw / norm, qx / norm, qy / norm, qz / norm))


def motion_sigmoid(speed_squared: float, steepness: float, threshold: float) -> float:
    """``S_m(x) = 1 / (1 + exp(-a_m (x - x_0)))``, the sigmoid of ``eq:autonomyrate``."""
    z = -steepness * (speed_squared - threshold)
    if z > 700.0:
        return 0.0
    return 1.0 / (1.0 + math.exp(z))


class AutonomyCore:
    """Drake-free gamma / xi dynamics over a state vector ``(gamma, xi)``, shape (2,)."""

    def __init__(self, config: AutonomyConfig | None = None, time_step: float = 0.002):
        config = AutonomyConfig() if config is None else config
        config.validate()
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise ConfigError(f"time_step = {time_step!r}: expected > 0")
        self.config = config
        self.time_step = float(time_step)
        self.xi_gain = 1.0 - math.exp(-time_step / config.tau_xi)  # exact eq:lowpass
        # The configuration is read here, once (a cycle then works on plain floats).
        self._L_list = [float(v) for v in config.L]
        self._G_list = [float(v) for v in config.G]
        self._rate_constants = (
            float(config.nu1), float(config.nu2), float(config.xi_min),
            bool(config.motion_gate_rise_only), float(config.motion_sigmoid_steepness),
            float(config.motion_sigmoid_threshold), float(config.gamma_r_min),
            float(config.k_r))

    def initial_state(self) -> np.ndarray:
        """``(gamma(0), xi(0))``."""
        return np.array([self.config.initial_gamma, self.config.initial_xi])

    def rate(self, gamma: float, xi: float, error_sq: float, speed_sq: float) -> float:
        """``gamma_r`` of ``eq:autonomyrate`` from ``||x_tilde||_L^2`` and ``||xdot||_G^2``."""
        nu1, nu2, xi_min, rise_only, steepness, threshold, gamma_r_min, k_r = (
            self._rate_constants)
        bracket = 1.0 - nu1 * error_sq - nu2 * max(0.0, xi - xi_min)
        if rise_only and bracket < 0.0:
            # option: a person holding the robot still must still take autonomy away
            s = 1.0
        else:
            s = motion_sigmoid(speed_sq, steepness, threshold)
        return s * (gamma_r_min + k_r * gamma) * bracket

    def weighted_norms(
        self, pose_measured: np.ndarray, pose_desired: np.ndarray, twist_measured: np.ndarray
    ) -> tuple[float, float] | None:
        """``(||x_tilde||_L^2, ||xdot||_G^2)``, both in the measured TCP frame.

        ``x_tilde`` is :func:`drake_vic.control.pose_math.pose_error_tcp` and the twist is rotated by
        ``R_BT^T``; both come from :func:`drake_vic.control.pose_math.tcp_errors` (one rotation, in
        scalars) with a zero desired twist, whose ``d(x_tilde)/dt`` is ``-(R^T v, R^T w / 2)``.
        The quaternions are normalised here; ``None`` is returned for a zero quaternion.
        """
        # (the quaternion norms with numpy's dot, whose rounding the results depend on)
        q = pose_measured[3:7]
        n = math.sqrt(q.dot(q))
        q = pose_desired[3:7]
        nd = math.sqrt(q.dot(q))
        if not (n > 1e-9 and nd > 1e-9):
            return None
        # (a unit norm, the usual case, leaves the quaternion as it is: no copy)
        pose = pose_measured if n == 1.0 else _normalized_pose(pose_measured, n)
        desired = pose_desired if nd == 1.0 else _normalized_pose(pose_desired, nd)
        x_tilde, dx_tilde = tcp_errors(desired, _ZERO_TWIST, pose, twist_measured)
        e0, e1, e2, e3, e4, e5 = x_tilde.tolist()
        v0, v1, v2, v3, v4, v5 = dx_tilde.tolist()
        L0, L1, L2, L3, L4, L5 = self._L_list
        G0, G1, G2, G3, G4, G5 = self._G_list
        error_sq = (L0 * e0 * e0 + L1 * e1 * e1 + L2 * e2 * e2
                    + L3 * e3 * e3 + L4 * e4 * e4 + L5 * e5 * e5)
        # the rotational part of dx_tilde is half the angular velocity: 4x its square
        speed_sq = (G0 * v0 * v0 + G1 * v1 * v1 + G2 * v2 * v2
                    + 4.0 * (G3 * v3 * v3 + G4 * v4 * v4 + G5 * v5 * v5))
        return error_sq, speed_sq

    def update(
        self,
        x: np.ndarray,
        pose_measured: np.ndarray,
        pose_desired: np.ndarray,
        twist_measured: np.ndarray,
        tank_power: float,
    ) -> None:
        """Advance ``x = (gamma, xi)`` in place by one control period."""
        tank_power = float(tank_power)
        norms = self.weighted_norms(pose_measured, pose_desired, twist_measured)
        if norms is None:
            return  # hold: no orientation
        error_sq, speed_sq = norms
        if not (math.isfinite(error_sq) and math.isfinite(speed_sq)
                and math.isfinite(tank_power)):
            return  # hold: a non-finite input (it reaches the sums or the power)
        gamma, xi = x.tolist()
        gamma_next = gamma + self.time_step * self.rate(gamma, xi, error_sq, speed_sq)
        # the saturations at 0 and 1 (the cases of dgamma/dt)
        x[0] = min(max(gamma_next, 0.0), 1.0)
        x[1] = xi + self.xi_gain * (tank_power - xi)  # eq:lowpass

    @staticmethod
    def learning_factor(x: np.ndarray) -> float:
        """``zeta = (1 - gamma)^2`` (Sec. III-A)."""
        return (1.0 - float(x[0])) ** 2


class AutonomyRegulator(LeafSystem):
    """Autonomy factor gamma, learning factor zeta and filtered tank power xi.

    .. pydrake_system::

        name: AutonomyRegulator
        input_ports:
        - pose_measured
        - pose_desired
        - twist_measured
        - tank_power
        output_ports:
        - autonomy
        - learning_factor
        - tank_power_filtered

    Input ``pose_measured`` (7) and ``pose_desired`` (7): TCP poses ``(p_xyz [m], q_wxyz)``
    in the robot base frame. Input ``twist_measured`` (6): TCP twist ``(v [m/s],
    omega [rad/s])`` in the base frame. Input ``tank_power`` (1): ``dT/dt`` of the energy
    tank [W]. Output ``autonomy`` (1): gamma in ``[0, 1]``. Output ``learning_factor`` (1):
    ``zeta = (1 - gamma)^2``. Output ``tank_power_filtered`` (1): xi [W] (``eq:lowpass``).

    The discrete state is ``(gamma, xi)``, updated every ``time_step``; the outputs are
    computed from it only. The core holds no state of its own.
    """

    def __init__(self, *, config: AutonomyConfig | None = None, time_step: float = 0.002):
        super().__init__()
        config = AutonomyConfig() if config is None else config
        config.validate()
        self._core = AutonomyCore(config, time_step)
        self._pose_measured_input = self.DeclareVectorInputPort("pose_measured", 7)
        self._pose_desired_input = self.DeclareVectorInputPort("pose_desired", 7)
        self._twist_input = self.DeclareVectorInputPort("twist_measured", 6)
        self._tank_power_input = self.DeclareVectorInputPort("tank_power", 1)
        # the ports' bound Eval methods, looked up once (the update runs every cycle)
        self._eval_inputs = tuple(port.Eval for port in (
            self._pose_measured_input, self._pose_desired_input, self._twist_input,
            self._tank_power_input))
        self._state_index = self.DeclareDiscreteState(self._core.initial_state())
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update
        )
        ticket = {self.xd_ticket()}
        self._autonomy_output = self.DeclareVectorOutputPort(
            "autonomy", 1, self._calc_autonomy, prerequisites_of_calc=ticket
        )
        self._learning_factor_output = self.DeclareVectorOutputPort(
            "learning_factor", 1, self._calc_learning_factor, prerequisites_of_calc=ticket
        )
        self._xi_output = self.DeclareVectorOutputPort(
            "tank_power_filtered", 1, self._calc_xi, prerequisites_of_calc=ticket
        )

    @property
    def core(self) -> AutonomyCore:
        """The numpy core."""
        return self._core

    def _state(self, context):
        return context.get_discrete_state(self._state_index).value()

    def _update(self, context, discrete_state):
        """Advance gamma and xi by one period."""
        pose_measured, pose_desired, twist, tank_power = self._eval_inputs
        # the only state group, so no index (cheaper); Drake initialises it to the state
        self._core.update(
            discrete_state.get_mutable_value(), pose_measured(context), pose_desired(context),
            twist(context), tank_power(context).tolist()[0])

    def _calc_autonomy(self, context, output):
        """gamma."""
        output.SetAtIndex(0, self._state(context)[0])

    def _calc_learning_factor(self, context, output):
        """zeta = (1 - gamma)^2."""
        output.SetAtIndex(0, self._core.learning_factor(self._state(context)))

    def _calc_xi(self, context, output):
        """xi of eq:lowpass."""
        output.SetAtIndex(0, self._state(context)[1])
