"""The stiffness QP's data and solver: OSQP set up once, and the scaled problem of a cycle.

:class:`StiffnessQPSolver` holds OSQP with the fixed sparsity of every cycle's QP
(``eq:general_QP_formulation`` over the diagonal ``k`` of ``K``, the wrench rows folded into
the bounds of ``k``, and the three tank rows); :func:`stiffness_bounds` folds the wrench rows into the bounds of
``k``, :func:`scaled_qp_data` builds a cycle's data
in the scaled variable ``z = scale k`` (readable form; the fast path writes the same numbers
in floats, :mod:`drake_vic.control._tank_qp_fast`). Used by
:class:`drake_vic.control.tank_qp_core.TankQPCore`; measurements: docs/design/tank_qp.md.
"""

import math

import numpy as np

__all__ = ["OSQP_SOLVED", "StiffnessQPSolver", "scaled_qp_data", "stiffness_bounds"]

OSQP_SOLVED = 1  # OSQP's status_val of a solved problem
# OSQP's status_val when a SIGINT arrived during the solve: OSQP catches Ctrl-C itself and
# returns, so the interrupt is raised again here (else a run would not stop on Ctrl-C)
OSQP_SIGINT = 10

# The three tank rows of eq:general_QP_formulation, by the axes they sum over: the tank
# (all six), the position power (p) and the orientation power (q).
_ROW_AXES = (slice(0, 6), slice(0, 3), slice(3, 6))


class StiffnessQPSolver:
    """OSQP, set up once with the fixed sparsity pattern of every cycle's stiffness QP.

    ``min 1/2 z.diag(Px) z + q.z`` over ``l <= A z <= u`` with 6 variables ``z`` (the
    stiffness in the per-cycle scaled variable of :func:`scaled_qp_data`) and 9 rows:
    rows 0-5 the bounds of ``z`` (identity), row 6 the tank row (all axes), rows 7 and 8
    the position and orientation power rows (axes 0-2, 3-5). ``A`` is given by its 18
    non-zeros in CSC order, ``A[A_ROWS, A_COLUMNS]``: column ``j`` holds rows ``j``, 6 and
    7 (``j < 3``) or 8 (``j >= 3``).

    OSQP equilibrates only at setup, which is why the cores scale the variable themselves.
    ``adaptive_rho_interval`` is fixed (OSQP's default derives it from a timing, which
    makes results vary from run to run). ``compiled``: call the compiled solver behind
    ``osqp.OSQP`` directly (its public ``update()``/``solve()`` wrap the same calls with
    Python bookkeeping, docs/design/tank_qp.md) when it has the methods needed; else, and
    with ``compiled=False``, the public API. ``config``: a ``TankQPConfig`` (``K_min``,
    ``K_max`` and the ``osqp_*`` fields are read).
    """

    A_ROWS = np.array([0, 6, 7, 1, 6, 7, 2, 6, 7, 3, 6, 8, 4, 6, 8, 5, 6, 8])
    A_COLUMNS = np.repeat(np.arange(6), 3)

    def __init__(self, config, *, compiled: bool = True):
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
        next solve. A Ctrl-C that OSQP caught during the solve raises ``KeyboardInterrupt``.
        """
        ext = self._ext
        if ext is not None:
            # positional arguments: (q, l, u) and (P_x, P_i, A_x, A_i)
            ext.update_data_vec(q, l, u)
            ext.update_data_mat(Px, None, Ax, None)
            ext.solve()
            status, z = self._ext_info.status_val, self._ext_solution.x
        else:
            self._solver.update(q=q, Px=Px, Ax=Ax, l=l, u=u)
            result = self._solver.solve(raise_error=False)
            status, z = result.info.status_val, result.x
        if status == OSQP_SIGINT:
            raise KeyboardInterrupt("SIGINT during the OSQP solve")
        return status, z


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


def stiffness_bounds(x, h_D, K_min, K_max, h_min, h_max):
    """Bounds of ``k`` from ``[K_min, K_max]`` and the wrench rows; ``(lower, upper,
    feasible)``, two arrays (6,) and a bool (``h_D = D_t dx`` the damping wrench).

    The wrench row of axis i, ``h_min_i <= x_i k_i + D_i dx_i <= h_max_i``, is an interval of
    ``k_i`` when ``x_i != 0``. Where it misses ``[K_min, K_max]`` (infeasible) the bounds
    collapse to the point of ``[K_min, K_max]`` nearest it (the least wrench violation);
    where ``x_i = 0`` they stay ``[K_min, K_max]`` (no ``k`` changes that wrench, which is
    feasible or not).
    """
    moving = x != 0.0
    with np.errstate(divide="ignore", invalid="ignore"):  # x_i = 0: set apart below
        k_a, k_b = (h_min - h_D) / x, (h_max - h_D) / x
    w_lo, w_hi = np.minimum(k_a, k_b), np.maximum(k_a, k_b)
    lower = np.where(moving, np.maximum(K_min, w_lo), K_min)
    upper = np.where(moving, np.minimum(K_max, w_hi), K_max)
    missed = lower > upper  # the wrench interval misses [K_min, K_max]
    nearest = np.where(w_hi < K_min, K_min, K_max)
    lower = np.where(missed, nearest, lower)
    upper = np.where(missed, nearest, upper)
    still = (h_min <= h_D) & (h_D <= h_max)
    feasible = not np.any(missed) and bool(np.all(moving | still))
    return lower, upper, feasible
