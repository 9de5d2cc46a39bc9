"""Energy tank and stiffness QP: the passivity layer of the variable impedance controller.

Paper Sec. II-A (``eq:tank_dynamics``, ``eq:variable_stiffness``,
``eq:general_QP_formulation``) with the stiffness modulation of Sec. III-A (``eq:Kdes``)
and the choices of the README, "Known differences from the paper". Each control cycle ``t`` (period ``dt``):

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
   (``K = K_min``) the rows read ``sigma dx.D_t dx + (T_{t-1} - T_min)/dt >= 0`` and ``sigma dx.D_t dx >= rho``, true
   because ``D_t >= 0``, ``rho <= 0`` and ``T_{t-1} >= T_min`` -- which is why the tank
   must book the same ``D_t`` as the QP (with another ``D`` the rows at ``K_min`` need not
   hold);
7. the tank (``eq:tank_dynamics`` with ``T = s^2/2``, ``k = -K^delta x``):
   ``dT/dt = s ds/dt = sigma dx.D_t dx + x.(K_t - K_min)dx`` with the same ``x``, ``dx``,
   ``D_t``, ``K_t`` as the QP, ``T_t = T_{t-1} + dt dT/dt`` (explicit Euler, the
   discretisation the tank row of the QP assumes).

So ``T_t >= T_min``, ``dT_p/dt >= rho_p`` and ``dT_q/dt >= rho_q`` hold exactly (to float
rounding; ``T_t`` is floored at ``T_min`` against a last-ulp rounding residue) on every
cycle, whatever OSQP returns. When the QP is infeasible, OSQP fails (``status_val != 1``)
or returns a non-finite point, the stiffness falls back to the previous ``K`` (or
``K_min``, :attr:`TankQPConfig.fallback`) clipped to the bounds (on an infeasible axis:
to the point of ``[K_min, K_max]`` nearest its wrench interval) and then scaled to what
the tank allows as in step 6; the cycle is counted in ``qp_failures``. A non-finite input
(NaN/inf anywhere, a zero quaternion) cannot be booked: that cycle outputs ``K_min``
(no tank exchange, the passive choice), leaves the tank unchanged and is counted too.

The outputs ``stiffness`` (``K_t``) and ``damping`` (``D_t``) are the pair the tank booked
in cycle ``t``, so ``damping`` lags ``stiffness`` by one cycle (``D_t`` is computed from
``K_{t-1}``, a 2 ms lag). The tank credits ``sigma dx.D_t dx`` as dissipated energy: if
the impedance applied another damping (that of ``K_t``, smaller whenever the stiffness
drops), the tank would credit energy that was never dissipated and ``T >= T_min`` would
no longer certify passivity.

Status codes on ``qp_status``: 0 the QP solution was used (exactly enforced), 1 the
fallback was used (QP infeasible, OSQP status other than solved, non-finite input).
"""

import dataclasses
import math
import struct
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_vic.config_util import (
    ConfigError,
    require_elementwise_le,
    require_finite,
    require_in_range,
    require_length,
    require_nonnegative,
    require_positive,
)
from drake_vic.control.pose_math import pose_error_tcp, tcp_errors, twist_error_tcp

__all__ = [
    "STATE_SIZE",
    "TankQP",
    "TankQPConfig",
    "TankQPCore",
]

_FALLBACKS = ("previous", "minimum")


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
    # What an infeasible or failed QP falls back to before the tank scaling: "previous"
    # (the previous K, design notes) or "minimum" (K_min).
    fallback: str = "previous"
    # OSQP settings. The default 1e-3 tolerance leaves K outside its bounds and the power
    # below rho (design notes); the exact enforcement after the solve makes the constraints
    # hold regardless, the tight tolerance keeps the solution close to the true optimum.
    osqp_eps_abs: float = 1e-7  # absolute tolerance (scaled problem units)
    osqp_eps_rel: float = 1e-7  # relative tolerance (-)
    # Iteration cap; reaching it counts as a failed solve (fallback). Typical solves take
    # 25-75 iterations (~0.15 us each here); a few cycles with the tank row binding need
    # up to ~2500, so 1000 bounds the solve near 0.2 ms at the price of a rare fallback.
    osqp_max_iter: int = 1000
    osqp_polishing: bool = False  # active-set polish (prints a line per solve when it finds no active set)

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
        if self.fallback not in _FALLBACKS:
            raise ConfigError(f"fallback = {self.fallback!r}: expected one of {_FALLBACKS}")
        require_positive("osqp_eps_abs", self.osqp_eps_abs)
        require_nonnegative("osqp_eps_rel", self.osqp_eps_rel)
        if not (isinstance(self.osqp_max_iter, int) and self.osqp_max_iter >= 1):
            raise ConfigError(f"osqp_max_iter = {self.osqp_max_iter!r}: expected an int >= 1")

    def h_min_vector(self) -> np.ndarray:
        """``h^min`` as an array, shape (6,): the field, or ``-h_max`` when it is None."""
        if self.h_min is None:
            return -np.asarray(self.h_max, dtype=float)
        return np.asarray(self.h_min, dtype=float)


# Layout of the discrete state vector (one group), shared by the core and the system.
_T = 0  # tank energy T_t (J)
_K = slice(1, 7)  # stiffness K_t, diagonal (N/m, N m/rad), TCP frame
_D = slice(7, 13)  # damping D_t booked with K_t (N s/m, N m s/rad), TCP frame
_TDOT = 13  # tank power dT/dt of cycle t (W)
_FAILURES = 14  # cumulative count of fallback cycles (-)
_STATUS = 15  # 0: QP solution used, 1: fallback this cycle
_KDES = slice(16, 22)  # K_des of eq:Kdes (N/m, N m/rad)
STATE_SIZE = 22

# Relative margin by which the tank scaling undershoots the largest admissible factor,
# so that float rounding in the booking cannot push a row below its bound.
_SCALE_MARGIN = 1e-9
_OSQP_SOLVED = 1
# Writes a state (a sequence of STATE_SIZE floats) into a float64 buffer, bit for bit:
# _pack_state(buffer, 0, *values), cheaper than a numpy slice assignment.
_pack_state = struct.Struct(f"{STATE_SIZE}d").pack_into


class TankQPCore:
    """Drake-free maths of :class:`TankQP`: one control cycle maps (state, inputs) to state.

    The state is a vector of :data:`STATE_SIZE` (layout above: ``T``, ``K`` (6), ``D`` (6),
    ``dT/dt``, failure count, status, ``K_des`` (6)); :meth:`update` is a pure function of
    it and the inputs except for the OSQP solver object, a cache kept between calls for
    its warm start only. With the tight tolerances a warm and a cold start agree to the
    tolerance, and every constraint is enforced exactly after the solve, so the cache never
    affects safety; bitwise, results depend on the solve history (a core stepped through
    the same inputs from the same state reproduces them exactly).
    """

    def __init__(self, config: TankQPConfig | None = None, time_step: float = 0.002):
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
        self._K_min_list = self._K_min.tolist()
        self._K_max_list = self._K_max.tolist()
        self._h_min_list = self._h_min.tolist()
        self._h_max_list = self._h_max.tolist()
        self._damping_gain = 2.0 * c.damping_ratio * np.sqrt(np.array(c.Lambda, dtype=float))
        self._dK_am = self._K_am - self._K_min
        self._dR_am = self._R_am - self._R_min
        self._fallback_to_minimum = c.fallback == "minimum"
        self._row_margin = 10.0 * max(c.osqp_eps_abs, c.osqp_eps_rel)
        # The per-cycle maths runs on floats: the constants as lists and floats, once.
        self._damping_gain_list = self._damping_gain.tolist()
        self._dK_am_list = self._dK_am.tolist()
        self._R_min_list = self._R_min.tolist()
        self._dR_am_list = self._dR_am.tolist()
        self._Q_list = self._Q.tolist()
        self._h_des_list = self._h_des.tolist()
        self._T_min = float(c.T_min)
        self._T_max = float(c.T_max)
        self._rho_p = float(c.rho_p)
        self._rho_q = float(c.rho_q)
        # Preallocated OSQP data: rows 0-5 the bounds of k (the wrench rows folded in),
        # row 6 the tank row, rows 7 and 8 the position and orientation power rows. The
        # vectors are views of one buffer, so that a cycle fills them with one assignment.
        self._osqp_data = np.ones(48)
        self._pack_osqp_data = struct.Struct("48d").pack_into  # (buffer, 0, *values)
        self._q = self._osqp_data[0:6]
        self._Ax = self._osqp_data[6:24]
        self._l = self._osqp_data[24:33]
        self._u = self._osqp_data[33:42]
        self._Px = self._osqp_data[42:48]
        self._solver = None
        self._ext = None
        self._setup_solver()

    # -- OSQP -------------------------------------------------------------------------
    def _setup_solver(self) -> None:
        """Create the OSQP problem once, with the sparsity pattern of every cycle.

        The problem is posed in a per-cycle scaled variable ``z = scale * k`` (see
        :meth:`_solve_qp`): OSQP equilibrates only at setup, and ``P_ii = Q_i x_i^2 + R_i``
        and the tank rows span many decades from cycle to cycle. ``adaptive_rho_interval``
        is fixed (OSQP's default derives it from a timing, which makes results vary from
        run to run).
        """
        import osqp
        import scipy.sparse as sp

        c = self.config
        # A in CSC order: column j holds rows j, 6 and 7 (j < 3) or 8 (j >= 3), so
        # Ax = [1, a0, a0, 1, a1, a1, ...].
        rows = np.empty(18, dtype=int)
        rows[0::3] = np.arange(6)
        rows[1::3] = 6
        rows[2::3] = [7, 7, 7, 8, 8, 8]
        A = sp.csc_matrix((np.ones(18), (rows, np.repeat(np.arange(6), 3))), shape=(9, 6))
        if not np.array_equal(A.indices, rows):
            raise RuntimeError("TankQPCore: unexpected CSC order of the constraint matrix")
        self._l[:6] = self._K_min
        self._l[6:] = -1.0
        self._u[:6] = self._K_max
        self._u[6:] = math.inf
        self._solver = osqp.OSQP()
        self._solver.setup(
            sp.identity(6, format="csc"), -self._K_min, A, self._l, self._u,
            warm_starting=True,
            polishing=bool(c.osqp_polishing),
            verbose=False,
            eps_abs=float(c.osqp_eps_abs),
            eps_rel=float(c.osqp_eps_rel),
            max_iter=int(c.osqp_max_iter),
            adaptive_rho_interval=25,
        )
        self._infinity = float(self._solver.constant("OSQP_INFTY"))
        self._u[6:] = self._infinity
        # The compiled solver behind osqp.OSQP: its public update()/solve() wrap the same
        # calls with ~50 us of Python bookkeeping per cycle (constant look-ups, an info
        # namespace). Used when present; otherwise the public API.
        ext = getattr(self._solver, "_solver", None)
        names = ("update_data_vec", "update_data_mat", "solve", "info", "solution")
        self._ext = ext if all(hasattr(ext, n) for n in names) else None
        if self._ext is not None:
            # live views of the solver's info and solution (read after each solve)
            self._ext_info = ext.info
            self._ext_solution = ext.solution

    def _osqp_solve(self, q, Ax, l, u, Px):
        """Update the fixed-pattern problem and solve, warm-started; ``(status_val, z)``."""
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

    def _solve_qp(self, P_diag, q, lower, upper, a, row_lower):
        """The QP of ``eq:general_QP_formulation``; ``k`` (6 floats), or None on failure.

        ``1/2 k.diag(P_diag) k + q.k`` over ``lower <= k <= upper`` and the three tank rows
        ``a.k >= row_lower`` (all axes, position axes, orientation axes). The arguments
        are sequences of floats: the per-axis maths is written out in Python floats (the
        same IEEE operations as numpy element by element, several times cheaper on
        6-vectors than arrays or list comprehensions).
        """
        sqrt = math.sqrt
        P0, P1, P2, P3, P4, P5 = P_diag
        a0, a1, a2, a3, a4, a5 = a
        # Variable scaling z = scale * k, scale_i = sqrt(P_ii) * sqrt(max(|a_i| / max|a|,
        # 0.01)): between the Hessian scaling sqrt(P_ii) (identity Hessian) and equal tank
        # row coefficients. Measured over the test sequences, this cut OSQP's 99th
        # percentile iteration count 1.5-4x against the Hessian scaling alone (when the
        # tank row binds, a free axis with a small row coefficient needs a large multiplier).
        b0, b1, b2, b3, b4, b5 = abs(a0), abs(a1), abs(a2), abs(a3), abs(a4), abs(a5)
        a_top = b0 + b1 + b2 + b3 + b4 + b5  # NaN iff one is: then NaN, as np.max
        if a_top == a_top:
            a_top = max(b0, b1, b2, b3, b4, b5)
        if a_top > 0.0:
            b0, b1, b2 = b0 / a_top, b1 / a_top, b2 / a_top
            b3, b4, b5 = b3 / a_top, b4 / a_top, b5 / a_top
            s0 = sqrt(P0 * (0.01 if b0 < 0.01 else b0))
            s1 = sqrt(P1 * (0.01 if b1 < 0.01 else b1))
            s2 = sqrt(P2 * (0.01 if b2 < 0.01 else b2))
            s3 = sqrt(P3 * (0.01 if b3 < 0.01 else b3))
            s4 = sqrt(P4 * (0.01 if b4 < 0.01 else b4))
            s5 = sqrt(P5 * (0.01 if b5 < 0.01 else b5))
        else:
            s0, s1, s2 = sqrt(P0 * 0.01), sqrt(P1 * 0.01), sqrt(P2 * 0.01)
            s3, s4, s5 = sqrt(P3 * 0.01), sqrt(P4 * 0.01), sqrt(P5 * 0.01)
        lo0, lo1, lo2, lo3, lo4, lo5 = lower
        up0, up1, up2, up3, up4, up5 = upper
        u0, u1, u2, u3, u4, u5 = up0 * s0, up1 * s1, up2 * s2, up3 * s3, up4 * s4, up5 * s5
        a0, a1, a2, a3, a4, a5 = a0 / s0, a1 / s1, a2 / s2, a3 / s3, a4 / s4, a5 / s5
        # Each tank row divided by its largest coefficient (the rows span many decades).
        # A zero row reads 0 >= -c with c >= 0: always true. The rows are tightened by a
        # margin above OSQP's residual (eps_abs + eps_rel |Az| in these units) so that its
        # solution meets the true rows and the exact scaling after the solve (toward K_min,
        # which can leave the wrench bounds) is rarely needed; the power forgone is
        # margin * max|a_i / scale_i| (W), below 1e-4 W.
        u_top = u0 + u1 + u2 + u3 + u4 + u5  # (all >= 0) NaN iff one is, as np.max
        if u_top == u_top:
            u_top = max(u0, u1, u2, u3, u4, u5)
        margin = self._row_margin * (1.0 + u_top)
        s_p = max(abs(a0), abs(a1), abs(a2))
        s_q = max(abs(a3), abs(a4), abs(a5))
        s_t = max(s_p, s_q)
        if s_t > 0.0:
            t0, t1, t2, t3, t4, t5 = a0 / s_t, a1 / s_t, a2 / s_t, a3 / s_t, a4 / s_t, a5 / s_t
            l_t = row_lower[0] / s_t + margin
        else:
            t0 = t1 = t2 = t3 = t4 = t5 = 0.0
            l_t = -1.0
        if s_p > 0.0:
            p0, p1, p2 = a0 / s_p, a1 / s_p, a2 / s_p
            l_p = row_lower[1] / s_p + margin
        else:
            p0 = p1 = p2 = 0.0
            l_p = -1.0
        if s_q > 0.0:
            p3, p4, p5 = a3 / s_q, a4 / s_q, a5 / s_q
            l_q = row_lower[2] / s_q + margin
        else:
            p3 = p4 = p5 = 0.0
            l_q = -1.0
        q0, q1, q2, q3, q4, q5 = q
        inf = self._infinity
        # One write of the buffer behind q, Ax, l, u, Px (views, see __init__).
        self._pack_osqp_data(
            self._osqp_data, 0,
            q0 / s0, q1 / s1, q2 / s2, q3 / s3, q4 / s4, q5 / s5,  # q
            # Ax, A in CSC order (see _setup_solver): column j holds (k_j, tank, power)
            1.0, t0, p0, 1.0, t1, p1, 1.0, t2, p2, 1.0, t3, p3, 1.0, t4, p4, 1.0, t5, p5,
            lo0 * s0, lo1 * s1, lo2 * s2, lo3 * s3, lo4 * s4, lo5 * s5, l_t, l_p, l_q,  # l
            u0, u1, u2, u3, u4, u5, inf, inf, inf,  # u
            P0 / (s0 * s0), P1 / (s1 * s1), P2 / (s2 * s2),  # Px
            P3 / (s3 * s3), P4 / (s4 * s4), P5 / (s5 * s5),
        )
        status, z = self._osqp_solve(self._q, self._Ax, self._l, self._u, self._Px)
        if status != _OSQP_SOLVED:
            return None
        z0, z1, z2, z3, z4, z5 = z.tolist()
        k = [z0 / s0, z1 / s1, z2 / s2, z3 / s3, z4 / s4, z5 / s5]
        if not math.isfinite(sum(k)):
            return None
        return k

    # -- the cycle --------------------------------------------------------------------
    def initial_state(self) -> np.ndarray:
        """State at ``t = 0``: ``T(s_0)``, ``K = K_min`` and its damping, zero power/count."""
        x = np.zeros(STATE_SIZE)
        x[_T] = self.config.initial_energy
        x[_K] = self._K_min
        x[_D] = self.damping_of(self._K_min)
        x[_KDES] = self._K_min
        return x

    def damping_of(self, stiffness: np.ndarray) -> np.ndarray:
        """``D = 2 d_r sqrt(K Lambda)`` per axis, shape (6,)."""
        return self._damping_gain * np.sqrt(stiffness)

    def update(
        self,
        state: np.ndarray,
        pose_desired: np.ndarray,
        twist_desired: np.ndarray,
        pose_measured: np.ndarray,
        twist_measured: np.ndarray,
        autonomy: float,
    ) -> np.ndarray:
        """One control cycle; returns the new state, shape (STATE_SIZE,).

        Poses shape (7,) ``(p, q_wxyz)`` and twists shape (6,) ``(v, w)`` in the base frame;
        ``autonomy`` is ``gamma``. ``state`` is not modified.
        """
        return np.array(self._step(np.asarray(state, dtype=float).tolist(), pose_desired,
                                   twist_desired, pose_measured, twist_measured,
                                   float(autonomy)))

    def _step(self, state, pose_desired, twist_desired, pose_measured, twist_measured,
              gamma):
        """:meth:`update` on the state as a list of floats; returns the new state as a list.

        The per-axis maths is written out in Python floats: for 6-vectors several times
        cheaper than numpy arrays or list comprehensions, and the same IEEE operations
        element by element (so the same bits). ``_i`` suffixes ``0..5`` are the axes.
        """
        dt = self.time_step
        sqrt = math.sqrt
        T_prev = state[_T]
        K_prev = state[_K]
        k0, k1, k2, k3, k4, k5 = K_prev
        g0, g1, g2, g3, g4, g5 = self._damping_gain_list
        # The damping of this cycle, from the previous stiffness (module docstring, step 3).
        try:
            D = [g0 * sqrt(k0), g1 * sqrt(k1), g2 * sqrt(k2),
                 g3 * sqrt(k3), g4 * sqrt(k4), g5 * sqrt(k5)]
        except ValueError:  # a negative stiffness in the given state: NaN, as numpy
            D = (self._damping_gain * np.sqrt(np.array(K_prev))).tolist()

        pd = pose_desired.tolist()
        pm = pose_measured.tolist()
        total = sum(pd) + sum(pm) + sum(twist_desired.tolist()) + sum(twist_measured.tolist())
        nd = pd[3] * pd[3] + pd[4] * pd[4] + pd[5] * pd[5] + pd[6] * pd[6]
        nm = pm[3] * pm[3] + pm[4] * pm[4] + pm[5] * pm[5] + pm[6] * pm[6]
        K_min = self._K_min_list
        if not (math.isfinite(total + gamma + nd + nm) and nd > 0.25 and nm > 0.25):
            # Nothing can be booked: K_min exchanges no energy with the tank.
            return ([T_prev] + K_min + D + [0.0, state[_FAILURES] + 1.0, 1.0]
                    + state[_KDES])
        if abs(nd - 1.0) > 1e-12:
            pose_desired = np.array(pose_desired, dtype=float)
            pose_desired[3:7] /= math.sqrt(nd)
        if abs(nm - 1.0) > 1e-12:
            pose_measured = np.array(pose_measured, dtype=float)
            pose_measured[3:7] /= math.sqrt(nm)

        gamma = min(max(gamma, 0.0), 1.0)
        gamma2 = gamma * gamma
        m0, m1, m2, m3, m4, m5 = K_min
        d0, d1, d2, d3, d4, d5 = self._dK_am_list
        kd0, kd1, kd2 = m0 + gamma2 * d0, m1 + gamma2 * d1, m2 + gamma2 * d2  # eq:Kdes
        kd3, kd4, kd5 = m3 + gamma2 * d3, m4 + gamma2 * d4, m5 + gamma2 * d5

        # pose_error_tcp and twist_error_tcp, in scalars with one rotation matrix
        x, dx = tcp_errors(pose_desired, twist_desired, pose_measured, twist_measured)
        x = x.tolist()
        dx = dx.tolist()
        x0, x1, x2, x3, x4, x5 = x
        v0, v1, v2, v3, v4, v5 = dx
        sigma = 1.0 if T_prev < self._T_max else 0.0
        # d(dT/dt)/dk_i: tank power per unit stiffness (m^2/s, rad^2/s)
        a0, a1, a2, a3, a4, a5 = a = [x0 * v0, x1 * v1, x2 * v2, x3 * v3, x4 * v4, x5 * v5]
        D0, D1, D2, D3, D4, D5 = D
        h0, h1, h2, h3, h4, h5 = damping_wrench = [  # (N, N m)
            D0 * v0, D1 * v1, D2 * v2, D3 * v3, D4 * v4, D5 * v5]
        # the damping power sigma dx.D dx per block (W)
        c_p = sigma * h0 * v0 + sigma * h1 * v1 + sigma * h2 * v2
        c_q = sigma * h3 * v3 + sigma * h4 * v4 + sigma * h5 * v5

        status = 0.0
        T_min = self._T_min
        if T_prev <= T_min:
            # eq:variable_stiffness: no extra input with an empty tank, K = K_min.
            K = K_min
        else:
            # Each row's value at K = K_min (all >= 0): tank, position power, orientation.
            c_rows = (c_p + c_q + (T_prev - T_min) / dt, c_p - self._rho_p,
                      c_q - self._rho_q)
            lower, upper, feasible = self._stiffness_bounds(x, damping_wrench)
            k = None
            if feasible:
                aK_p = a0 * m0 + a1 * m1 + a2 * m2
                aK_q = a3 * m3 + a4 * m4 + a5 * m5
                # a.k >= a.K_min - c_row for the three rows.
                row_lower = (aK_p + aK_q - c_rows[0], aK_p - c_rows[1], aK_q - c_rows[2])
                Q0, Q1, Q2, Q3, Q4, Q5 = self._Q_list
                Qx0, Qx1, Qx2, Qx3, Qx4, Qx5 = Q0 * x0, Q1 * x1, Q2 * x2, Q3 * x3, Q4 * x4, Q5 * x5
                r0, r1, r2, r3, r4, r5 = self._R_min_list
                e0, e1, e2, e3, e4, e5 = self._dR_am_list
                R0, R1, R2 = r0 + gamma2 * e0, r1 + gamma2 * e1, r2 + gamma2 * e2
                R3, R4, R5 = r3 + gamma2 * e3, r4 + gamma2 * e4, r5 + gamma2 * e5
                P_diag = (Qx0 * x0 + R0, Qx1 * x1 + R1, Qx2 * x2 + R2,
                          Qx3 * x3 + R3, Qx4 * x4 + R4, Qx5 * x5 + R5)
                hd0, hd1, hd2, hd3, hd4, hd5 = self._h_des_list
                q = (Qx0 * (h0 - hd0) - R0 * kd0, Qx1 * (h1 - hd1) - R1 * kd1,
                     Qx2 * (h2 - hd2) - R2 * kd2, Qx3 * (h3 - hd3) - R3 * kd3,
                     Qx4 * (h4 - hd4) - R4 * kd4, Qx5 * (h5 - hd5) - R5 * kd5)
                k = self._solve_qp(P_diag, q, lower, upper, a, row_lower)
            if k is None:
                status = 1.0
                k = K_min if self._fallback_to_minimum else K_prev
            # clip to [lower, upper], exactly np.minimum(np.maximum(k, lower), upper)
            # (NaN-propagating: m = max(k, lo), then min(m, hi))
            k0, k1, k2, k3, k4, k5 = k
            l0, l1, l2, l3, l4, l5 = lower
            k0 = k0 if k0 >= l0 or k0 != k0 else l0
            k1 = k1 if k1 >= l1 or k1 != k1 else l1
            k2 = k2 if k2 >= l2 or k2 != k2 else l2
            k3 = k3 if k3 >= l3 or k3 != k3 else l3
            k4 = k4 if k4 >= l4 or k4 != k4 else l4
            k5 = k5 if k5 >= l5 or k5 != k5 else l5
            u0, u1, u2, u3, u4, u5 = upper
            k = [k0 if k0 <= u0 or k0 != k0 else u0, k1 if k1 <= u1 or k1 != k1 else u1,
                 k2 if k2 <= u2 or k2 != k2 else u2, k3 if k3 <= u3 or k3 != k3 else u3,
                 k4 if k4 <= u4 or k4 != k4 else u4, k5 if k5 <= u5 or k5 != k5 else u5]
            K = self._scale_to_tank(k, a, c_rows)

        # eq:tank_dynamics, booked with the D, x, dx of the QP.
        K0, K1, K2, K3, K4, K5 = K
        Tdot = c_p + c_q + sum(((K0 - m0) * a0, (K1 - m1) * a1, (K2 - m2) * a2,
                                (K3 - m3) * a3, (K4 - m4) * a4, (K5 - m5) * a5))
        T = max(T_prev + dt * Tdot, T_min)  # the floor only absorbs a last-ulp residue
        return [T, K0, K1, K2, K3, K4, K5, D0, D1, D2, D3, D4, D5,  # layout: _T, _K, _D
                Tdot, state[_FAILURES] + status, status,  # _TDOT, _FAILURES, _STATUS
                kd0, kd1, kd2, kd3, kd4, kd5]  # _KDES

    def _stiffness_bounds(self, x, damping_wrench):
        """Bounds of ``k`` from ``[K_min, K_max]`` and the wrench rows, 6 floats each.

        Returns ``(lower, upper, feasible)``. The wrench row of axis i is
        ``h_min_i <= x_i k_i + D_i dx_i <= h_max_i``. On an axis where it misses
        ``[K_min, K_max]`` (infeasible) the bounds collapse to the point of
        ``[K_min, K_max]`` nearest it (the least wrench violation), or stay
        ``[K_min, K_max]`` when ``x_i = 0`` (no ``k`` changes that wrench).
        (A loop over the six axes in floats: cheaper than masked array operations.)
        """
        lower = []
        upper = []
        feasible = True
        for xi, hd, h_lo, h_hi, k_lo, k_hi in zip(
            x, damping_wrench, self._h_min_list, self._h_max_list,
            self._K_min_list, self._K_max_list,
        ):  # fmt: skip
            if xi == 0.0:
                lo, hi = k_lo, k_hi
                feasible = feasible and h_lo <= hd <= h_hi
            else:
                t_a = (h_lo - hd) / xi
                t_b = (h_hi - hd) / xi
                w_lo, w_hi = (t_a, t_b) if t_a <= t_b else (t_b, t_a)
                lo = k_lo if k_lo >= w_lo else w_lo
                hi = k_hi if k_hi <= w_hi else w_hi
                if lo > hi:  # the wrench interval misses [K_min, K_max]: nearest end
                    feasible = False
                    lo = hi = k_lo if w_hi < k_lo else k_hi
            lower.append(lo)
            upper.append(hi)
        return lower, upper, feasible

    def _scale_to_tank(self, k, a, c_rows):
        """``K_min + s (k - K_min)`` with the largest ``s`` in [0, 1] keeping the tank rows.

        ``k`` and ``a`` are 6 floats; returns 6 floats.
        """
        m0, m1, m2, m3, m4, m5 = self._K_min_list
        k0, k1, k2, k3, k4, k5 = k
        d0, d1, d2, d3, d4, d5 = k0 - m0, k1 - m1, k2 - m2, k3 - m3, k4 - m4, k5 - m5
        a0, a1, a2, a3, a4, a5 = a
        b_p = d0 * a0 + d1 * a1 + d2 * a2
        b_q = d3 * a3 + d4 * a4 + d5 * a5
        s = 1.0
        c_t, c_p, c_q = c_rows
        # each row: violated at s = 1 means b_row < 0 (as c_row >= 0)
        b_t = b_p + b_q
        if c_t + b_t < 0.0:
            s = min(s, c_t / -b_t)
        if c_p + b_p < 0.0:
            s = min(s, c_p / -b_p)
        if c_q + b_q < 0.0:
            s = min(s, c_q / -b_q)
        if s >= 1.0:
            return k
        s = max(0.0, s * (1.0 - _SCALE_MARGIN))
        # np.minimum(K_min + s delta, K_max) (NaN stays)
        h0, h1, h2, h3, h4, h5 = self._K_max_list
        v0, v1, v2 = m0 + s * d0, m1 + s * d1, m2 + s * d2
        v3, v4, v5 = m3 + s * d3, m4 + s * d4, m5 + s * d5
        return [h0 if v0 > h0 else v0, h1 if v1 > h1 else v1, h2 if v2 > h2 else v2,
                h3 if v3 > h3 else v3, h4 if v4 > h4 else v4, h5 if v5 > h5 else v5]

    def errors(self, pose_desired, twist_desired, pose_measured, twist_measured):
        """``(x_tilde, dx_tilde)`` in the TCP frame as a cycle computes them, shape (6,)."""
        return (pose_error_tcp(pose_desired, pose_measured),
                twist_error_tcp(twist_desired, twist_measured, pose_measured))


class TankQP(LeafSystem):
    """Energy tank and stiffness QP (``eq:tank_dynamics``, ``eq:general_QP_formulation``).

    .. pydrake_system::

        name: TankQP
        input_ports:
        - pose_desired
        - twist_desired
        - pose_measured
        - twist_measured
        - autonomy
        output_ports:
        - stiffness
        - damping
        - tank_energy
        - tank_power
        - stiffness_desired
        - qp_failures
        - qp_status

    Inputs: ``pose_desired`` [7] and ``pose_measured`` [7] ``(p [m], q_wxyz)`` in the base
    frame; ``twist_desired`` [6] and ``twist_measured`` [6] ``(v [m/s], w [rad/s])`` in the
    base frame; ``autonomy`` [1] ``gamma`` in [0, 1] (clipped).

    Outputs (all from the discrete state, updated every ``time_step`` by
    :class:`TankQPCore`; module docstring for the maths): ``stiffness`` [6] diagonal of
    ``K_t`` (N/m, N m/rad) in the TCP frame; ``damping`` [6] diagonal of ``D_t`` (N s/m,
    N m s/rad) in the TCP frame, the damping the tank booked together with ``K_t``, i.e.
    ``2 d_r sqrt(K_{t-1} Lambda)`` (one cycle behind ``stiffness``); ``tank_energy`` [1]
    ``T(s)`` (J); ``tank_power`` [1] ``dT/dt`` (W); ``stiffness_desired`` [6] ``K_des`` of
    ``eq:Kdes``; ``qp_failures`` [1] the cumulative number of cycles that used the fallback
    (infeasible or failed QP, non-finite input); ``qp_status`` [1] 0 when this cycle used the
    QP solution, 1 when it used the fallback.

    The whole semantic state is one discrete-state vector (:data:`STATE_SIZE`); the OSQP
    solver inside the core is a Python-attribute cache used for its warm start only (see
    :class:`TankQPCore`).
    """

    def __init__(self, *, config: TankQPConfig | None = None, time_step: float = 0.002):
        super().__init__()
        config = TankQPConfig() if config is None else config
        config.validate()
        self._core = TankQPCore(config, time_step)
        self._pose_desired_input = self.DeclareVectorInputPort("pose_desired", 7)
        self._twist_desired_input = self.DeclareVectorInputPort("twist_desired", 6)
        self._pose_measured_input = self.DeclareVectorInputPort("pose_measured", 7)
        self._twist_measured_input = self.DeclareVectorInputPort("twist_measured", 6)
        self._autonomy_input = self.DeclareVectorInputPort("autonomy", 1)
        # the ports' bound Eval methods, looked up once (the update runs every cycle)
        self._eval_inputs = tuple(port.Eval for port in (
            self._pose_desired_input, self._twist_desired_input, self._pose_measured_input,
            self._twist_measured_input, self._autonomy_input))
        self._state_index = self.DeclareDiscreteState(self._core.initial_state())
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update)
        ticket = {self.xd_ticket()}
        self._stiffness_output = self.DeclareVectorOutputPort(
            "stiffness", 6, self._calc_stiffness, prerequisites_of_calc=ticket)
        self._damping_output = self.DeclareVectorOutputPort(
            "damping", 6, self._calc_damping, prerequisites_of_calc=ticket)
        self._tank_energy_output = self.DeclareVectorOutputPort(
            "tank_energy", 1, self._calc_tank_energy, prerequisites_of_calc=ticket)
        self._tank_power_output = self.DeclareVectorOutputPort(
            "tank_power", 1, self._calc_tank_power, prerequisites_of_calc=ticket)
        self._stiffness_desired_output = self.DeclareVectorOutputPort(
            "stiffness_desired", 6, self._calc_stiffness_desired, prerequisites_of_calc=ticket)
        self._qp_failures_output = self.DeclareVectorOutputPort(
            "qp_failures", 1, self._calc_qp_failures, prerequisites_of_calc=ticket)
        self._qp_status_output = self.DeclareVectorOutputPort(
            "qp_status", 1, self._calc_qp_status, prerequisites_of_calc=ticket)

    @property
    def core(self) -> TankQPCore:
        """The numpy core (and its OSQP cache) this system steps."""
        return self._core

    def _update(self, context, discrete_state) -> None:
        """One control cycle of the core on the input ports."""
        # discrete_state holds the context's state on entry (Drake initialises it): read
        # it and write the new state in place. (The only group, so no index: cheaper.)
        pose_desired, twist_desired, pose_measured, twist_measured, autonomy = (
            self._eval_inputs)
        x = discrete_state.get_mutable_value()
        _pack_state(x, 0, *self._core._step(
            x.tolist(), pose_desired(context), twist_desired(context),
            pose_measured(context), twist_measured(context), autonomy(context).tolist()[0]))

    def _state(self, context) -> np.ndarray:
        return context.get_discrete_state(self._state_index).get_value()

    def _calc_stiffness(self, context, output) -> None:
        """``K_t``."""
        output.SetFromVector(self._state(context)[_K])

    def _calc_damping(self, context, output) -> None:
        """``D_t``, the damping booked with ``K_t``."""
        output.SetFromVector(self._state(context)[_D])

    def _calc_tank_energy(self, context, output) -> None:
        """``T(s)``."""
        output.SetAtIndex(0, self._state(context)[_T])

    def _calc_tank_power(self, context, output) -> None:
        """``dT/dt`` of the last cycle."""
        output.SetAtIndex(0, self._state(context)[_TDOT])

    def _calc_stiffness_desired(self, context, output) -> None:
        """``K_des``."""
        output.SetFromVector(self._state(context)[_KDES])

    def _calc_qp_failures(self, context, output) -> None:
        """Cumulative fallback count."""
        output.SetAtIndex(0, self._state(context)[_FAILURES])

    def _calc_qp_status(self, context, output) -> None:
        """0 QP solution, 1 fallback."""
        output.SetAtIndex(0, self._state(context)[_STATUS])
