"""Energy tank and stiffness QP: the passivity layer of the variable impedance controller.

The maths of :class:`drake_vic.control.tank_qp.TankQP`, Drake-free: paper Sec. II-A and the
stiffness modulation of Sec. III-A. Each control cycle (period ``dt``), in the measured TCP
frame T (errors by :func:`~drake_vic.control.pose_math.tcp_errors`)::

    K_des = K_min + gamma^2 (K_am - K_min),  R = R_min + gamma^2 (R_am - R_min)   (eq:Kdes)
    D_t = 2 d_r sqrt(K_{t-1} Lambda),  sigma = 1 if T_{t-1} < T_max else 0
    K_t = argmin_k 1/2 (||K x + D_t dx - h_des||^2_Q + ||k - K_des||^2_R)
          s.t. K_min <= k <= K_max,  h_min <= K x + D_t dx <= h_max,
               x.(K - K_min)dx + sigma dx.D_t dx + (T_{t-1} - T_min)/dt >= 0      (tank)
               p.(K_p - K_min,p)dp + sigma dp.D_p dp >= rho_p                    (power p)
               r.(K_r - K_min,r)dr + sigma dr.D_r dr >= rho_q                    (power q)
                                                        (eq:general_QP_formulation)
    dT/dt = sigma dx.D_t dx + x.(K_t - K_min) dx,  T_t = T_{t-1} + dt dT/dt  (eq:tank_dynamics)

with ``T = s^2/2``, and ``K_t = K_min`` when ``T_{t-1} <= T_min`` (``eq:variable_stiffness``:
no stiffness variation may exchange energy with an empty tank).

Departures from the paper, and why (README, "Known differences from the paper";
measurements in docs/design/tank_qp.md):

* ``D_t`` comes from the previous stiffness and is held in the QP, so the wrench is linear in
  ``k``; the tank books the same ``D_t`` (another ``D`` would credit energy that was never
  dissipated). The state's ``D`` therefore lags its ``K`` by one cycle.
* ``sigma`` (Ferraguti 2015): above ``T_max`` damping is no longer stored.
* The wrench rows are diagonal in ``k`` and become bounds of ``k``; an axis whose wrench
  interval misses ``[K_min, K_max]`` makes the QP infeasible (found in closed form). OSQP
  solves in a scaled variable (:mod:`drake_vic.control.stiffness_qp`).
* Exact enforcement, since OSQP meets constraints only to its tolerance: ``k`` is clipped to
  its bounds, then ``K^delta = k - K_min`` is scaled by the largest factor in ``[0, 1]``
  (less :data:`SCALE_MARGIN`) that keeps the three tank rows. At factor 0 they hold because
  ``D_t >= 0``, ``rho <= 0`` and ``T_{t-1} >= T_min``. A shortfall of at most
  :data:`TANK_FLOOR` (float rounding) is raised to ``T_min`` and counted (``floor_uses``); a
  larger one is booked as it is and counted (``violations``).
* Fallback (QP infeasible, OSQP not solved, a non-finite point): the previous ``K``, then
  the enforcement (``qp_status`` 1, counted in ``qp_failures``). A non-finite input or a zero
  quaternion gives ``K_min`` and leaves the tank unchanged (counted too).

The cycle is written once, :meth:`TankQPCore._cycle`; the private fast path
:mod:`drake_vic.control._tank_qp_fast` overrides only its arithmetic (the same bits), and
both solve through :meth:`TankQPCore.osqp_solve`.
"""

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from drake_vic.config_util import (
    ConfigError,
    require_elementwise_le,
    require_finite,
    require_in_range,
    require_length,
    require_nonnegative,
    require_positive,
)
from drake_vic.control.pose_math import tcp_errors
from drake_vic.control.state_layout import StateLayout
from drake_vic.control.stiffness_qp import (
    OSQP_SOLVED,
    StiffnessQPSolver,
    scaled_qp_data,
    stiffness_bounds,
)

__all__ = [
    "LAYOUT",
    "OSQP_SOLVED",
    "SCALE_MARGIN",
    "StiffnessQPSolver",
    "TankQPConfig",
    "TankQPCore",
]


@dataclass
class TankQPConfig:
    """Parameters of the tank and the stiffness QP; defaults are the paper's Sec. III-A.

    Vectors are diagonals in the TCP frame, translation first ``(x, y, z, rx, ry, rz)``.
    """

    # h^des: target wrench (N, N m), TCP frame
    h_des: list[float] = field(default_factory=lambda: [0.0, 0.0, 5.0, 0.0, 0.0, 0.0])
    # K^min (N/m, N m/rad)
    K_min: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0, 0.001, 0.001, 0.001])
    # K^am, autonomous mode (N/m, N m/rad)
    K_am: list[float] = field(default_factory=lambda: [600.0, 600.0, 600.0, 60.0, 60.0, 70.0])
    # K^max (N/m, N m/rad)
    K_max: list[float] = field(default_factory=lambda: [1000.0] * 3 + [100.0] * 3)
    # Q: wrench weight (1/N^2, 1/(N m)^2)
    Q: list[float] = field(default_factory=lambda: [3200.0, 3200.0, 3200.0, 32.0, 32.0, 32.0])
    # R^min: stiffness weight, gamma=0
    R_min: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.1, 0.01, 0.01, 0.01])
    # R^am: stiffness weight, gamma = 1
    R_am: list[float] = field(default_factory=lambda: [10.0, 10.0, 1.0, 10.0, 10.0, 10.0])
    # h^max (N, N m), TCP frame
    h_max: list[float] = field(default_factory=lambda: [40.0, 40.0, 40.0, 10.0, 10.0, 10.0])
    # h^min (N, N m); None = -h_max, as in the paper.
    h_min: list[float] | None = None
    T_min: float = 0.1  # T_min: minimum tank energy (J)
    # T_max: tank level above which damping is no longer stored (sigma = 0) (J); not in the
    # paper (why 2 J: docs/design/tank_qp.md).
    T_max: float = 2.0
    rho_p: float = -1.1  # rho_p: lower bound of the translational tank power (W)
    rho_q: float = -1.4  # rho_q: rotational power bound (W); the paper prints "-1,4"
    initial_energy: float = 1.0  # T(s_0): initial tank energy (J), design notes
    damping_ratio: float = 0.707  # d_r in D = 2 d_r sqrt(K Lambda) (-)
    # Lambda: apparent inertia (kg, kg m^2)
    Lambda: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    # OSQP settings: tight, so that the solution is close to the true optimum (the exact
    # enforcement after the solve makes the constraints hold whatever the tolerance).
    osqp_eps_abs: float = 1e-7  # absolute tolerance (scaled problem units)
    osqp_eps_rel: float = 1e-7  # relative tolerance (-)
    # Iteration cap; reaching it counts as a failed solve (the fallback): it bounds a
    # solve's time at the price of a rare fallback (docs/design/tank_qp.md).
    osqp_max_iter: int = 1000

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the first field outside its allowed range."""
        for name in ("h_des", "K_min", "K_am", "K_max", "Q", "R_min", "R_am", "h_max",
                     "Lambda"):
            value = getattr(self, name)
            require_length(name, value, 6)
            require_finite(name, list(value))
        for name in ("K_min", "Q", "h_max"):
            require_nonnegative(name, list(getattr(self, name)))
        for name in ("K_am", "K_max", "R_min", "R_am", "Lambda"):
            require_positive(name, list(getattr(self, name)))
        require_elementwise_le("K_min", self.K_min, "K_max", self.K_max)
        require_elementwise_le("K_min", self.K_min, "K_am", self.K_am)
        require_elementwise_le("K_am", self.K_am, "K_max", self.K_max)
        if self.h_min is not None:
            require_length("h_min", self.h_min, 6)
            require_finite("h_min", list(self.h_min))
            require_elementwise_le("h_min", self.h_min, "h_max", self.h_max)
        require_positive("T_min", self.T_min)
        require_finite("T_max", self.T_max)
        if not self.T_max > self.T_min:
            raise ConfigError(
                f"T_max = {self.T_max!r}: expected > T_min = {self.T_min} (J)")
        require_finite("initial_energy", self.initial_energy)
        if not self.initial_energy >= self.T_min:
            raise ConfigError(
                f"initial_energy = {self.initial_energy!r}: expected >= T_min = {self.T_min}"
                " (J)")
        require_in_range("rho_p", self.rho_p, -math.inf, 0.0)
        require_in_range("rho_q", self.rho_q, -math.inf, 0.0)
        require_nonnegative("damping_ratio", self.damping_ratio)
        require_positive("osqp_eps_abs", self.osqp_eps_abs)
        require_nonnegative("osqp_eps_rel", self.osqp_eps_rel)
        if not (isinstance(self.osqp_max_iter, int) and self.osqp_max_iter >= 1):
            raise ConfigError(f"osqp_max_iter = {self.osqp_max_iter!r}: expected an int >= 1")

    def h_min_vector(self) -> np.ndarray:
        """``h^min`` as an array, shape (6,): the field, or ``-h_max`` when it is None."""
        if self.h_min is None:
            return -np.asarray(self.h_max, dtype=float)
        return np.asarray(self.h_min, dtype=float)



# The discrete state of TankQP (one group), in storage order.
LAYOUT = StateLayout(
    T=(),  # tank energy T_t (J)
    K=6,  # stiffness K_t, diagonal (N/m, N m/rad), TCP frame
    D=6,  # damping D_t booked with K_t (N s/m, N m s/rad), TCP frame
    T_dot=(),  # tank power dT/dt of cycle t (W)
    qp_failures=(),  # cumulative count of fallback cycles (-)
    qp_status=(),  # 0: QP solution used, 1: fallback this cycle
    K_des=6,  # K_des of eq:Kdes (N/m, N m/rad)
    x=6,  # x_tilde the cycle used, TCP frame (m, rad); 0 on a non-finite input
    dx=6,  # dx_tilde/dt the cycle used, TCP frame (m/s, rad/s); 0 on a non-finite input
    sigma=(),  # the damping switch sigma of the cycle (-)
    floor_uses=(),  # cumulative count of cycles whose T_t was raised to T_min (<= the floor)
    violations=(),  # cumulative count of cycles booked below T_min by more than the floor
)

# The booking is exact (eq:tank_dynamics); only a shortfall below T_min of at most this much
# (J), a last-ulp residue of the enforcement's rounding, is raised to T_min and counted
# (``floor_uses``); a larger one is booked as it is and counted (``violations``).
TANK_FLOOR = 1e-12

# Relative margin by which the tank scaling undershoots the largest admissible factor,
# so that float rounding in the booking cannot push a row below its bound.
SCALE_MARGIN = 1e-9


def _block_sums(v: np.ndarray) -> tuple[float, float]:
    """``(sum(v[:3]), sum(v[3:]))``: the position and the orientation block of ``v``."""
    return float(np.sum(v[:3])), float(np.sum(v[3:]))


def _quaternion_norm2(pose: np.ndarray) -> float:
    """``|q|^2`` of a pose ``(p, q_wxyz)``, shape (7,)."""
    return float(np.sum(pose[3:7] * pose[3:7]))


def _unit_quaternion(pose: np.ndarray) -> np.ndarray:
    """``pose`` (7,) with its quaternion normalised, unless it is unit to 1e-12 already."""
    n2 = _quaternion_norm2(pose)
    if abs(n2 - 1.0) <= 1e-12:
        return pose
    pose = np.array(pose, dtype=float)
    pose[3:7] /= math.sqrt(n2)
    return pose


class TankQPCore:
    """The tank and stiffness QP of one control cycle, readable (module docstring).

    :meth:`update` maps (state, inputs) to the new state, a vector laid out by
    :attr:`layout` (``T``, ``K`` (6), ``D`` (6), ``T_dot``, ``qp_failures``,
    ``qp_status``, ``K_des`` (6), then the cycle's ``x`` (6), ``dx`` (6), ``sigma`` and the
    counts ``floor_uses`` and ``violations``: :data:`LAYOUT`). It is a pure function of them
    except for the OSQP solver, a cache kept for its warm start only: every constraint is
    enforced exactly after the solve, so it never affects safety; bitwise, results depend
    on the solve history (the same inputs from the same state reproduce them exactly).

    The cycle (:meth:`_cycle`: the hold on a non-finite input, the empty tank, the QP and
    its fallback, the exact enforcement, the booking and the counts) is written once, here;
    the per-cycle arithmetic it calls (the methods below ``_scale_to_tank``) works on numpy
    arrays, and the fast path overrides it with the same operations on Python floats.

    Vectors are diagonals in the TCP frame T, translation first ``(x, y, z, rx, ry, rz)``.
    """

    def __init__(self, config: "TankQPConfig | None" = None, time_step: float = 0.002):
        config = TankQPConfig() if config is None else config
        config.validate()
        require_positive("time_step", time_step)
        self.config = dataclasses.replace(config)
        self.time_step = float(time_step)
        c = self.config
        self._h_des = np.array(c.h_des, dtype=float)
        self._K_min = np.array(c.K_min, dtype=float)
        self._K_am = np.array(c.K_am, dtype=float)
        self._K_max = np.array(c.K_max, dtype=float)
        self._Q = np.array(c.Q, dtype=float)
        self._R_min = np.array(c.R_min, dtype=float)
        self._R_am = np.array(c.R_am, dtype=float)
        self._h_max = np.array(c.h_max, dtype=float)
        self._h_min = c.h_min_vector()
        # D = 2 d_r sqrt(K Lambda) = damping_gain sqrt(K)
        self._damping_gain = 2.0 * c.damping_ratio * np.sqrt(np.array(c.Lambda, dtype=float))
        self._T_min = float(c.T_min)
        self._T_max = float(c.T_max)
        self._rho_p = float(c.rho_p)
        self._rho_q = float(c.rho_q)
        # OSQP's residual bound in the scaled units, x10: the tightening of the tank rows
        self._row_margin = 10.0 * max(c.osqp_eps_abs, c.osqp_eps_rel)
        self._qp = StiffnessQPSolver(c)
        # K_min and a zero error in the form the cycle's arithmetic takes (arrays here,
        # float lists in the fast path)
        self._cycle_K_min = self._K_min
        self._cycle_zeros = np.zeros(6)

    @property
    def layout(self) -> StateLayout:
        """The parts of the state vector (:data:`LAYOUT`)."""
        return LAYOUT

    def initial_state(self) -> np.ndarray:
        """State at ``t = 0``: ``T(s_0)``, ``K = K_min`` and its damping, zero power/count."""
        x = LAYOUT.zeros()
        x[LAYOUT.T] = self.config.initial_energy
        x[LAYOUT.K] = self._K_min
        x[LAYOUT.D] = self.damping_of(self._K_min)
        x[LAYOUT.K_des] = self._K_min
        return x

    def damping_of(self, stiffness: np.ndarray) -> np.ndarray:
        """``D = 2 d_r sqrt(K Lambda)`` per axis, shape (6,)."""
        return self._damping_gain * np.sqrt(stiffness)

    def errors(self, pose_desired, twist_desired, pose_measured, twist_measured):
        """``(x_tilde, dx_tilde)`` (6,) in the measured TCP frame T as a cycle computes them
        (:func:`~drake_vic.control.pose_math.tcp_errors`, a quaternion that is not unit
        normalised first): poses (7,) ``(p, q_wxyz)``, twists (6,) ``(v, w)`` in the base
        frame."""
        return tcp_errors(_unit_quaternion(pose_desired), twist_desired,
                          _unit_quaternion(pose_measured), twist_measured)

    def osqp_solve(self, q, Ax, l, u, Px) -> tuple[int, np.ndarray]:
        """The one call into OSQP of a cycle (:meth:`StiffnessQPSolver.solve`), for both
        cores: the hook that ``drake_vic.perf`` times and tests replace to make OSQP fail.
        Returns ``(status_val, z)``; :data:`OSQP_SOLVED` is success."""
        return self._qp.solve(q, Ax, l, u, Px)

    def update(self, state: np.ndarray, pose_desired: np.ndarray, twist_desired: np.ndarray,
               pose_measured: np.ndarray, twist_measured: np.ndarray,
               autonomy: float) -> np.ndarray:
        """One control cycle; returns the new state, shape (``layout.size``,), ``state`` left
        as it is. Poses (7,) ``(p, q_wxyz)`` and twists (6,) ``(v, w)`` in the base frame;
        ``autonomy`` is ``gamma``."""
        return self._cycle(np.asarray(state, dtype=float), pose_desired, twist_desired,
                           pose_measured, twist_measured, float(autonomy))

    def update_in_place(self, state: np.ndarray, pose_desired, twist_desired, pose_measured,
                        twist_measured, autonomy: float) -> None:
        """:meth:`update` writing the new state into ``state`` (float64, ``layout.size``)."""
        state[:] = self.update(state, pose_desired, twist_desired, pose_measured,
                               twist_measured, autonomy)

    def _cycle(self, state, pose_desired, twist_desired, pose_measured, twist_measured,
               gamma: float):
        """One control cycle on ``state`` (read by part), returning the new state from
        :meth:`_new_state`: the steps of the module docstring, the arithmetic in the
        methods the fast path overrides."""
        L = LAYOUT
        T_prev, K_prev = state[L.T], state[L.K]
        D = self._damping(K_prev)  # D_t from K_{t-1}: the damping the QP and the tank use
        errors = self._usable_errors(pose_desired, twist_desired, pose_measured,
                                     twist_measured, gamma)  # fmt: skip
        if errors is None:
            # Nothing can be booked: K_min exchanges no energy with the tank.
            return self._new_state(
                T=T_prev, K=self._cycle_K_min, D=D, T_dot=0.0,
                qp_failures=state[L.qp_failures] + 1.0, qp_status=1.0, K_des=state[L.K_des],
                x=self._cycle_zeros, dx=self._cycle_zeros, sigma=0.0,
                floor_uses=state[L.floor_uses], violations=state[L.violations])
        x, dx = errors
        gamma = min(max(gamma, 0.0), 1.0)
        gamma2 = gamma * gamma
        K_des = self._desired_stiffness(gamma2)  # eq:Kdes
        sigma = 1.0 if T_prev < self._T_max else 0.0
        a, h_D, c_p, c_q = self._tank_terms(x, dx, D, sigma)
        if T_prev <= self._T_min:
            # eq:variable_stiffness: no extra input with an empty tank
            K, status = self._cycle_K_min, 0.0
        else:
            K, status = self._stiffness(T_prev, K_prev, x, a, h_D, c_p, c_q, gamma2, K_des)
        # eq:tank_dynamics with the D_t, x, dx of the QP, by explicit Euler
        T_dot = self._tank_power(K, a, c_p, c_q)
        T, floor_used, violation = self.book_tank(T_prev, T_dot)
        return self._new_state(
            T=T, K=K, D=D, T_dot=T_dot, qp_failures=state[L.qp_failures] + status,
            qp_status=status, K_des=K_des, x=x, dx=dx, sigma=sigma,
            floor_uses=state[L.floor_uses] + floor_used,
            violations=state[L.violations] + violation)

    def book_tank(self, T_prev: float, T_dot: float) -> tuple[float, float, float]:
        """``eq:tank_dynamics`` by explicit Euler, ``T_t = T_{t-1} + dt dT/dt``: returns
        ``(T_t, floor_used, violation)``. A shortfall below ``T_min`` of at most
        :data:`TANK_FLOOR` (a last-ulp residue) is raised to ``T_min`` (``floor_used`` 1); a
        larger one is booked as it is (``violation`` 1)."""
        T = T_prev + self.time_step * T_dot
        T_min = self._T_min
        if T < T_min:
            if T_min - T <= TANK_FLOOR:
                return T_min, 1.0, 0.0
            return T, 0.0, 1.0
        return T, 0.0, 0.0

    def _stiffness(self, T_prev, K_prev, x, a, h_D, c_p, c_q, gamma2, K_des):
        """The stiffness of a cycle with ``T_{t-1} > T_min``: the QP of
        ``eq:general_QP_formulation`` (or the fallback, the previous ``K``), then the exact
        enforcement (step 6); ``(K, status)``, ``status`` 1 for the fallback."""
        # eq:general_QP_formulation's three tank rows (the tank, the position power, the
        # orientation power): each row's value at K = K_min, all >= 0
        c_rows = (c_p + c_q + (T_prev - self._T_min) / self.time_step, c_p - self._rho_p,
                  c_q - self._rho_q)
        lower, upper, feasible = self._stiffness_bounds(x, h_D)
        k = None
        if feasible:
            P_diag, q, row_lower = self._qp_terms(x, a, h_D, gamma2, K_des, c_rows)
            k = self._solve_qp(P_diag, q, row_lower, lower, upper, a)
        status = 0.0
        if k is None:  # infeasible, or OSQP failed: the previous K (design notes)
            status = 1.0
            k = K_prev
        # exact enforcement (step 6): the bounds by a clip, the tank rows by scaling K^delta
        return self._scale_to_tank(self._clip(k, lower, upper), a, c_rows), status

    def _solve_qp(self, P_diag, q, row_lower, lower, upper, a):
        """The QP of ``eq:general_QP_formulation``, ``1/2 k.diag(P_diag) k + q.k`` over
        ``lower <= k <= upper`` and the three tank rows ``a.k >= row_lower``, solved in the
        scaled variable ``z = scale k`` (:func:`scaled_qp_data`); ``k``, or None when OSQP
        fails or returns a non-finite point."""
        data, scale = self._osqp_data(P_diag, q, row_lower, lower, upper, a)
        status, z = self.osqp_solve(*data)
        if status != OSQP_SOLVED:
            return None
        return self._unscaled(z, scale)

    def _scale_to_tank(self, k, a, c_rows):
        """``K_min + s K^delta`` with the largest ``s`` in [0, 1] keeping the tank rows.

        ``K^delta = k - K_min``; each row ``c_row + s b_row >= 0`` is affine in ``s``
        (``b_row`` the row's ``x.K^delta dx``), with ``c_row >= 0``.
        """
        K_delta, b_p, b_q = self._stiffness_change(k, a)
        (c_t, c_p, c_q), b_t = c_rows, b_p + b_q
        s = 1.0
        if c_t + b_t < 0.0:  # the tank row violated at s = 1 (so b_t < 0)
            s = min(s, c_t / -b_t)
        if c_p + b_p < 0.0:  # the position power row
            s = min(s, c_p / -b_p)
        if c_q + b_q < 0.0:  # the orientation power row
            s = min(s, c_q / -b_q)
        if s >= 1.0:
            return k
        return self._towards_K_min(K_delta, max(0.0, s * (1.0 - SCALE_MARGIN)))

    # -- the per-cycle arithmetic (the fast path overrides these) ---------------------

    def _damping(self, K_prev):
        """:meth:`damping_of` the previous stiffness."""
        return self.damping_of(K_prev)

    def _usable_errors(self, pose_desired, twist_desired, pose_measured, twist_measured,
                       gamma: float):
        """:meth:`errors`, or None when an input is not finite or a quaternion is (near)
        zero: nothing can be booked."""
        inputs = np.concatenate([pose_desired, twist_desired, pose_measured, twist_measured])
        if not (np.all(np.isfinite(inputs)) and math.isfinite(gamma)
                and _quaternion_norm2(pose_desired) > 0.25
                and _quaternion_norm2(pose_measured) > 0.25):
            return None
        return self.errors(pose_desired, twist_desired, pose_measured, twist_measured)

    def _desired_stiffness(self, gamma2: float) -> np.ndarray:
        """``K_des = K_min + gamma^2 (K_am - K_min)`` (``eq:Kdes``)."""
        return self._K_min + gamma2 * (self._K_am - self._K_min)

    def _tank_terms(self, x, dx, D, sigma: float):
        """``(a, h_D, c_p, c_q)``: ``a = x dx`` per axis (the tank power per unit
        stiffness, m^2/s, rad^2/s), the damping wrench ``h_D = D_t dx`` (N, N m) and the
        damping power ``sigma dx.D_t dx`` of the position and the orientation block (W)."""
        a = x * dx
        h_D = D * dx
        c_p, c_q = _block_sums(sigma * h_D * dx)
        return a, h_D, c_p, c_q

    def _stiffness_bounds(self, x: np.ndarray, h_D: np.ndarray):
        """``(lower, upper, feasible)``: the bounds of ``k`` from ``[K_min, K_max]`` and the
        wrench rows (:func:`~drake_vic.control.stiffness_qp.stiffness_bounds`)."""
        return stiffness_bounds(x, h_D, self._K_min, self._K_max, self._h_min, self._h_max)

    def _qp_terms(self, x, a, h_D, gamma2: float, K_des, c_rows):
        """``(P_diag, q, row_lower)``: the cost of ``eq:general_QP_formulation`` as
        ``1/2 k.diag(P_diag) k + q.k`` (+ const) in the diagonal ``k`` of ``K``, with
        ``R = R_min + gamma^2 (R_am - R_min)``, and the three tank rows as
        ``a.k >= row_lower = a.K_min - c_row``."""
        aK_p, aK_q = _block_sums(a * self._K_min)
        row_lower = np.array([aK_p + aK_q - c_rows[0], aK_p - c_rows[1], aK_q - c_rows[2]])
        R = self._R_min + gamma2 * (self._R_am - self._R_min)
        P_diag = self._Q * x * x + R
        q = self._Q * x * (h_D - self._h_des) - R * K_des
        return P_diag, q, row_lower

    def _osqp_data(self, P_diag, q, row_lower, lower, upper, a):
        """OSQP's data ``(q, Ax, l, u, Px)`` of the scaled QP and the scale
        (:func:`scaled_qp_data`)."""
        return scaled_qp_data(P_diag, q, row_lower, lower, upper, a, self._row_margin,
                              self._qp.infinity)  # fmt: skip

    @staticmethod
    def _unscaled(z: np.ndarray, scale: np.ndarray) -> np.ndarray | None:
        """``k = z / scale``, or None if it is not finite."""
        k = z / scale
        return k if np.all(np.isfinite(k)) else None

    @staticmethod
    def _clip(k, lower, upper) -> np.ndarray:
        """``k`` clipped to ``[lower, upper]`` (NaN stays)."""
        return np.minimum(np.maximum(k, lower), upper)

    def _stiffness_change(self, k, a):
        """``(K^delta, b_p, b_q)``: ``K^delta = k - K_min`` and ``x.K^delta dx`` of the
        position and the orientation block."""
        K_delta = k - self._K_min
        b_p, b_q = _block_sums(K_delta * a)
        return K_delta, b_p, b_q

    def _towards_K_min(self, K_delta, s: float) -> np.ndarray:
        """``min(K_min + s K^delta, K_max)``."""
        return np.minimum(self._K_min + s * K_delta, self._K_max)

    def _tank_power(self, K, a, c_p: float, c_q: float) -> float:
        """``dT/dt = sigma dx.D_t dx + x.(K_t - K_min) dx`` (``eq:tank_dynamics``)."""
        return c_p + c_q + float(np.sum((K - self._K_min) * a))

    @staticmethod
    def _new_state(*, T, K, D, T_dot, qp_failures, qp_status, K_des, x, dx, sigma,
                   floor_uses, violations) -> np.ndarray:
        """The state vector of the named parts (:data:`LAYOUT`)."""
        L = LAYOUT
        new = L.zeros()
        new[L.T], new[L.K], new[L.D], new[L.T_dot] = T, K, D, T_dot
        new[L.qp_failures], new[L.qp_status], new[L.K_des] = qp_failures, qp_status, K_des
        new[L.x], new[L.dx], new[L.sigma] = x, dx, sigma
        new[L.floor_uses], new[L.violations] = floor_uses, violations
        return new
