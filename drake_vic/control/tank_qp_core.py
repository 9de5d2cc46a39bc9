"""Energy tank and stiffness QP: the passivity layer of the variable impedance controller.

The maths of :class:`drake_vic.control.tank_qp.TankQP`, Drake-free. Paper Sec. II-A
(``eq:tank_dynamics``, ``eq:variable_stiffness``, ``eq:general_QP_formulation``) with the
stiffness modulation of Sec. III-A (``eq:Kdes``) and the choices of the README, "Known
differences from the paper". Each control cycle ``t`` (period ``dt``) of
:meth:`TankQPCore.update`:

1. errors in the TCP frame T: ``x = pose_error_tcp(x_des, x_meas)``,
   ``dx = twist_error_tcp(v_des, v_meas, x_meas)`` (:mod:`drake_vic.control.pose_math`);
2. ``K_des = K_min + gamma^2 (K_am - K_min)``, ``R = R_min + gamma^2 (R_am - R_min)``
   (``eq:Kdes``), ``gamma`` clipped to ``[0, 1]``;
3. the damping of this cycle from the *previous* stiffness,
   ``D_t = 2 d_r sqrt(K_{t-1} Lambda)`` per axis (design notes), held fixed in the QP so
   that ``h_ext = K x + D_t dx`` is linear in the diagonal ``k`` of ``K``;
4. ``sigma = 1`` while ``T_{t-1} < T_max``, else ``0`` (Ferraguti 2015, design notes);
5. if ``T_{t-1} <= T_min`` the extra input of ``eq:variable_stiffness`` is zero, so
   ``K_t = K_min`` (no stiffness variation may exchange energy with an empty tank);
   otherwise the QP of ``eq:general_QP_formulation`` over ``k`` (6 variables)::

       min 1/2 (||K x + D dx - h_des||^2_Q + ||k - k_des||^2_R)
       s.t. K_min <= k <= K_max,  h_min <= K x + D dx <= h_max,
            x.(K - K_min)dx + sigma dx.D dx + (T_{t-1} - T_min)/dt >= 0    (tank)
            p.(K_p - K_min,p)dp + sigma dp.D_p dp - rho_p >= 0               (power p)
            r.(K_r - K_min,r)dr + sigma dr.D_r dr - rho_q >= 0               (power q)

   solved with OSQP, warm-started, in a per-cycle scaled variable (see
   :meth:`TankQPCore._solve_qp`). The wrench rows are diagonal in ``k``
   (``h_i = x_i k_i + D_i dx_i``), so they are folded into the variable bounds (the same
   feasible set, 9 rows instead of 15, and bounds that can be enforced exactly by a clip);
   an axis whose wrench interval misses ``[K_min, K_max]`` (e.g. the damping term alone
   exceeds ``h_max``) makes the QP infeasible, detected in closed form. Each of the three
   tank rows is divided by its largest coefficient so the rows are well scaled for OSQP
   whatever the size of the errors;
6. exact enforcement (OSQP meets constraints only to its tolerance, design notes): clip
   ``k`` to the bounds, then, if a tank row is violated, scale ``K^delta = k - K_min`` by
   the largest factor in ``[0, 1]`` that satisfies all three rows (each row is affine in
   the factor, so the factor is a closed form), shrunk by a relative ``1e-9`` so that float
   rounding cannot undo it. (The QP's tank rows are tightened by a margin just above
   OSQP's residual, so OSQP's own solution usually meets them and the scaling, which
   moves toward ``K_min`` and can leave the wrench bounds, is seldom needed.) At factor 0
   (``K = K_min``) the rows read ``sigma dx.D_t dx + (T_{t-1} - T_min)/dt >= 0`` and
   ``sigma dx.D_t dx >= rho``, true because ``D_t >= 0``, ``rho <= 0`` and
   ``T_{t-1} >= T_min`` -- which is why the tank must book the same ``D_t`` as the QP
   (with another ``D`` the rows at ``K_min`` need not hold);
7. the tank (``eq:tank_dynamics`` with ``T = s^2/2``, ``k = -K^delta x``):
   ``dT/dt = s ds/dt = sigma dx.D_t dx + x.(K_t - K_min)dx`` with the same ``x``, ``dx``,
   ``D_t``, ``K_t`` as the QP, ``T_t = T_{t-1} + dt dT/dt`` (explicit Euler, the
   discretisation the tank row of the QP assumes).

So ``T_t >= T_min``, ``dT_p/dt >= rho_p`` and ``dT_q/dt >= rho_q`` hold exactly (to float
rounding: a shortfall of at most :data:`TANK_FLOOR` = 1e-12 J is raised to ``T_min`` and
counted; a larger one is booked as it is and counted in ``tank_violations``) on every
cycle, whatever OSQP returns. When the QP is infeasible, OSQP fails (``status_val != 1``)
or returns a non-finite point, the stiffness falls back to the previous ``K`` clipped to
the bounds (on an infeasible axis:
to the point of ``[K_min, K_max]`` nearest its wrench interval) and then scaled to what
the tank allows as in step 6; the cycle is counted in ``qp_failures``. A non-finite input
(NaN/inf anywhere, a zero quaternion) cannot be booked: that cycle outputs ``K_min``
(no tank exchange, the passive choice), leaves the tank unchanged and is counted too.

The state's ``K`` (``K_t``) and ``D`` (``D_t``) are the pair the tank booked in cycle
``t``, so ``D`` lags ``K`` by one cycle (``D_t`` is computed from ``K_{t-1}``, a 2 ms
lag). The tank credits ``sigma dx.D_t dx`` as dissipated energy: if the impedance applied
another damping (that of ``K_t``, smaller whenever the stiffness drops), the tank would
credit energy that was never dissipated and ``T >= T_min`` would no longer certify
passivity.

``qp_status``: 0 the QP solution was used (exactly enforced), 1 the fallback was used (QP
infeasible, OSQP status other than solved, non-finite input).

This module is the readable form, numpy in the paper's symbols; the loop runs by default
its fast path :mod:`drake_vic.control._tank_qp_fast` (the same cycle in Python floats,
:mod:`drake_vic.control.fast_paths`). Both build the same OSQP data in the same order:
element-wise numpy operations are the IEEE operations of the float code, and numpy adds
fewer than 8 terms (``np.sum`` of the 3- and 6-axis sums here) left to right, as the float
code does; so both cores give the same bits, and both call OSQP through
:meth:`TankQPCore.osqp_solve`, the one hook that timers and fault-injection tests wrap.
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
    # T_max: tank level above which damping is no longer stored (sigma = 0) (J). Not in the
    # paper (design notes). 2 J = twice the initial energy, about the spring energy of K^am
    # at 8 cm of error (1/2 600 0.08^2 = 1.9 J): enough to stiffen a still robot fully, while
    # a long stretch of damping (teaching) cannot bank energy that a later burst could
    # release; the rho rows bound the release rate anyway.
    T_max: float = 2.0
    rho_p: float = -1.1  # rho_p: lower bound of the translational tank power (W)
    rho_q: float = -1.4  # rho_q: rotational power bound (W); the paper prints "-1,4"
    initial_energy: float = 1.0  # T(s_0): initial tank energy (J), design notes
    damping_ratio: float = 0.707  # d_r in D = 2 d_r sqrt(K Lambda) (-)
    # Lambda: apparent inertia (kg, kg m^2)
    Lambda: list[float] = field(default_factory=lambda: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    # OSQP settings. The default 1e-3 tolerance leaves K outside its bounds and the power
    # below rho (design notes); the exact enforcement after the solve makes the constraints
    # hold regardless, the tight tolerance keeps the solution close to the true optimum.
    osqp_eps_abs: float = 1e-7  # absolute tolerance (scaled problem units)
    osqp_eps_rel: float = 1e-7  # relative tolerance (-)
    # Iteration cap; reaching it counts as a failed solve (fallback). Typical solves take
    # 25-75 iterations (~0.15 us each here); a few cycles with the tank row binding need
    # up to ~2500, so 1000 bounds the solve near 0.2 ms at the price of a rare fallback.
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

# The booking is exact, T_t = T_{t-1} + dt dT/dt (eq:tank_dynamics). Only a shortfall below
# T_min of at most this much (J) -- a last-ulp residue of the exact enforcement's float
# rounding -- is raised to T_min, and each such cycle is counted (``floor_uses``); a larger
# one is booked as it is and counted as a violation (``violations``, the ``tank_violations``
# output): nothing hides it.
TANK_FLOOR = 1e-12

# Relative margin by which the tank scaling undershoots the largest admissible factor,
# so that float rounding in the booking cannot push a row below its bound.
SCALE_MARGIN = 1e-9
OSQP_SOLVED = 1  # OSQP's status_val of a solved problem

# The three tank rows of eq:general_QP_formulation, by the axes they sum over: the tank
# (all six), the position power (p) and the orientation power (q).
_ROW_AXES = (slice(0, 6), slice(0, 3), slice(3, 6))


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


class StiffnessQPSolver:
    """OSQP, set up once with the fixed sparsity pattern of every cycle's stiffness QP.

    ``min 1/2 z.diag(Px) z + q.z`` over ``l <= A z <= u`` with 6 variables ``z`` (the
    stiffness in the per-cycle scaled variable of :meth:`TankQPCore._solve_qp`) and 9 rows:
    rows 0-5 the bounds of ``z`` (identity), row 6 the tank row (all axes), rows 7 and 8
    the position and orientation power rows (axes 0-2, 3-5). ``A`` is given by its 18
    non-zeros in CSC order, ``A[A_ROWS, A_COLUMNS]``: column ``j`` holds rows ``j``, 6 and
    7 (``j < 3``) or 8 (``j >= 3``).

    OSQP equilibrates only at setup, which is why the cores scale the variable themselves.
    ``adaptive_rho_interval`` is fixed (OSQP's default derives it from a timing, which
    makes results vary from run to run). ``compiled``: call the compiled solver behind
    ``osqp.OSQP`` directly (its public ``update()``/``solve()`` wrap the same calls with
    ~50 us of Python bookkeeping per cycle), when it has the methods needed; else, and with
    ``compiled=False``, the public API.
    """

    A_ROWS = np.array([0, 6, 7, 1, 6, 7, 2, 6, 7, 3, 6, 8, 4, 6, 8, 5, 6, 8])
    A_COLUMNS = np.repeat(np.arange(6), 3)

    def __init__(self, config: "TankQPConfig", *, compiled: bool = True):
        import osqp
        import scipy.sparse as sp

        K_min = np.array(config.K_min, dtype=float)
        A = sp.csc_matrix((np.ones(18), (self.A_ROWS, self.A_COLUMNS)), shape=(9, 6))
        if not np.array_equal(A.indices, self.A_ROWS):
            raise RuntimeError("StiffnessQPSolver: unexpected CSC order of the constraint matrix")
        l = np.concatenate([K_min, [-1.0, -1.0, -1.0]])
        u = np.concatenate([np.array(config.K_max, dtype=float), [math.inf] * 3])
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.identity(6, format="csc"), -K_min, A, l, u,
            warm_starting=True,
            polishing=False,  # (an active-set polish prints a line when it finds none)
            verbose=False,
            eps_abs=float(config.osqp_eps_abs),
            eps_rel=float(config.osqp_eps_rel),
            max_iter=int(config.osqp_max_iter),
            adaptive_rho_interval=25,
        )
        # OSQP's infinity: the upper bound of the three tank rows
        self.infinity = float(self._solver.constant("OSQP_INFTY"))
        ext = getattr(self._solver, "_solver", None) if compiled else None
        names = ("update_data_vec", "update_data_mat", "solve", "info", "solution")
        self._ext = ext if all(hasattr(ext, n) for n in names) else None
        if self._ext is not None:
            # live views of the solver's info and solution (read after each solve)
            self._ext_info = ext.info
            self._ext_solution = ext.solution

    @property
    def compiled(self) -> bool:
        """Whether solves call the compiled solver directly (else ``osqp.OSQP``'s API)."""
        return self._ext is not None

    def solve(self, q, Ax, l, u, Px) -> tuple[int, np.ndarray]:
        """Update the problem's data and solve, warm-started; ``(status_val, z)``.

        ``q`` (6,), ``Ax`` (18,) in CSC order, ``l`` and ``u`` (9,), ``Px`` (6,) the
        diagonal of ``P``. ``z`` (6,) may be the solver's own buffer: read it before the
        next solve.
        """
        ext = self._ext
        if ext is not None:
            # positional arguments: (q, l, u) and (P_x, P_i, A_x, A_i)
            ext.update_data_vec(q, l, u)
            ext.update_data_mat(Px, None, Ax, None)
            ext.solve()
            return self._ext_info.status_val, self._ext_solution.x
        self._solver.update(q=q, Px=Px, Ax=Ax, l=l, u=u)
        result = self._solver.solve(raise_error=False)
        return result.info.status_val, result.x


class TankQPCore:
    """The tank and stiffness QP of one control cycle, readable (module docstring).

    :meth:`update` maps (state, inputs) to the new state, a vector laid out by
    :attr:`layout` (``T``, ``K`` (6), ``D`` (6), ``T_dot``, ``qp_failures``,
    ``qp_status``, ``K_des`` (6), then the cycle's ``x`` (6), ``dx`` (6), ``sigma`` and the
    counts ``floor_uses`` and ``violations``: :data:`LAYOUT`). It is a pure function of them
    except for the OSQP solver object, a cache kept between calls for its warm start only.
    With the tight tolerances a warm and a cold start agree to the tolerance, and every
    constraint is enforced exactly after the solve, so the cache never affects safety;
    bitwise, results depend on the solve history (a core stepped through the same inputs
    from the same state reproduces them exactly).

    The cycle (:meth:`_cycle`: the hold on a non-finite input, the empty tank, the QP and
    its fallback, the exact enforcement, the booking and the counts) is written once, here;
    it calls per-cycle arithmetic methods (``_damping``, ``_usable_errors``,
    ``_desired_stiffness``, ``_tank_terms``, ``_stiffness_bounds``, ``_qp_terms``,
    ``_osqp_data``, ``_unscaled``, ``_clip``, ``_stiffness_change``, ``_towards_K_min``,
    ``_tank_power``, ``_new_state``) on numpy arrays, which the fast path overrides with the
    same operations on Python floats.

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
        """``(x_tilde, dx_tilde)`` in the measured TCP frame T as a cycle computes them.

        Poses shape (7,) ``(p, q_wxyz)`` and twists shape (6,) ``(v, w)`` in the base frame;
        returns two arrays of shape (6,): :func:`~drake_vic.control.pose_math.pose_error_tcp`
        and :func:`~drake_vic.control.pose_math.twist_error_tcp` (computed together by
        :func:`~drake_vic.control.pose_math.tcp_errors`), after normalising a quaternion
        that is not unit.
        """
        return tcp_errors(_unit_quaternion(pose_desired), twist_desired,
                          _unit_quaternion(pose_measured), twist_measured)

    def osqp_solve(self, q, Ax, l, u, Px) -> tuple[int, np.ndarray]:
        """The one call into OSQP of a cycle: :meth:`StiffnessQPSolver.solve`.

        Both cores (this one and its fast path) solve through this method, so it is the
        hook to wrap on the class or the instance: ``drake_vic.perf.bench`` and
        ``drake_vic.perf.module_benchmarks`` time it, tests replace it to make OSQP fail.
        Returns ``(status_val, z)``; :data:`OSQP_SOLVED` is success.
        """
        return self._qp.solve(q, Ax, l, u, Px)

    def update(self, state: np.ndarray, pose_desired: np.ndarray, twist_desired: np.ndarray,
               pose_measured: np.ndarray, twist_measured: np.ndarray,
               autonomy: float) -> np.ndarray:
        """One control cycle; returns the new state, shape (``layout.size``,).

        Poses shape (7,) ``(p, q_wxyz)`` and twists shape (6,) ``(v, w)`` in the base frame;
        ``autonomy`` is ``gamma``. ``state`` is not modified.
        """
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
        T_prev = state[L.T]
        # D_t from the previous stiffness: the damping the QP and the tank use (step 3)
        D = self._damping(state[L.K])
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
            K, status = self._stiffness(T_prev, state[L.K], x, a, h_D, c_p, c_q, gamma2,
                                        K_des)  # fmt: skip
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
        """Bounds of ``k`` from ``[K_min, K_max]`` and the wrench rows; ``(lower, upper,
        feasible)``, two arrays (6,) and a bool.

        The wrench row of axis i, ``h_min_i <= x_i k_i + D_i dx_i <= h_max_i``, is an
        interval of ``k_i`` when ``x_i != 0``. Where it misses ``[K_min, K_max]``
        (infeasible) the bounds collapse to the point of ``[K_min, K_max]`` nearest it (the
        least wrench violation); where ``x_i = 0`` they stay ``[K_min, K_max]`` (no ``k``
        changes that wrench, which is feasible or not).
        """
        K_min, K_max = self._K_min, self._K_max
        moving = x != 0.0
        with np.errstate(divide="ignore", invalid="ignore"):  # x_i = 0: set apart below
            k_a, k_b = (self._h_min - h_D) / x, (self._h_max - h_D) / x
        w_lo, w_hi = np.minimum(k_a, k_b), np.maximum(k_a, k_b)
        lower = np.where(moving, np.maximum(K_min, w_lo), K_min)
        upper = np.where(moving, np.minimum(K_max, w_hi), K_max)
        missed = lower > upper  # the wrench interval misses [K_min, K_max]
        nearest = np.where(w_hi < K_min, K_min, K_max)
        lower = np.where(missed, nearest, lower)
        upper = np.where(missed, nearest, upper)
        still = (self._h_min <= h_D) & (h_D <= self._h_max)
        feasible = not np.any(missed) and bool(np.all(moving | still))
        return lower, upper, feasible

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


def scaled_qp_data(P_diag, q, row_lower, lower, upper, a, row_margin: float,
                   infinity: float):
    """OSQP's data of the QP ``1/2 k.diag(P_diag) k + q.k`` over ``lower <= k <= upper``
    and the three tank rows ``a.k >= row_lower`` (all axes, position axes, orientation
    axes), in the variable ``z = scale k``: ``((q_z, Ax, l, u, Px), scale)``, ``Ax`` in
    :class:`StiffnessQPSolver`'s CSC order.

    ``scale_i = sqrt(P_ii max(|a_i| / max|a|, 0.01))``: between the Hessian scaling
    ``sqrt(P_ii)`` (identity Hessian) and equal tank row coefficients (when the tank row
    binds, a free axis with a small row coefficient needs a large multiplier; measured:
    docs/design/tank_qp.md). Each tank row is divided by its largest coefficient (the rows
    span many decades; a zero row reads ``0 >= -1``) and tightened by
    ``row_margin (1 + max u)``, above OSQP's residual ``eps_abs + eps_rel |Az|`` in these
    units, so that its solution meets the true rows and the exact scaling after the solve
    (toward ``K_min``, which can leave the wrench bounds) is rarely needed.
    """
    a_abs = np.abs(a)
    a_top = np.max(a_abs)
    weight = np.maximum(a_abs / a_top, 0.01) if a_top > 0.0 else 0.01
    scale = np.sqrt(P_diag * weight)
    a_z = a / scale  # the tank rows' coefficients in z
    upper_z = upper * scale
    margin = row_margin * (1.0 + np.max(upper_z))
    A = np.zeros((9, 6))
    A[:6] = np.eye(6)
    l = np.empty(9)
    u = np.full(9, infinity)
    l[:6], u[:6] = lower * scale, upper_z
    for row, (axes, row_lower_i) in enumerate(zip(_ROW_AXES, row_lower), start=6):
        top = np.max(np.abs(a_z[axes]))
        if top > 0.0:
            A[row, axes] = a_z[axes] / top
            l[row] = row_lower_i / top + margin
        else:
            l[row] = -1.0
    Ax = A[StiffnessQPSolver.A_ROWS, StiffnessQPSolver.A_COLUMNS]
    return (q / scale, Ax, l, u, P_diag / (scale * scale)), scale
