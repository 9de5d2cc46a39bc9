"""The fast path of :class:`~drake_vic.control.tank_qp_core.TankQPCore` (private).

:class:`TankQPFastCore` overrides only the per-cycle arithmetic of the readable core's cycle
(:meth:`~drake_vic.control.tank_qp_core.TankQPCore._cycle`, which it runs on the state as a
list of floats) with the same IEEE operations, element by element, written out in Python
floats; OSQP's data is one ``struct`` write into a preallocated buffer. The same bits as the
readable core (tested in ``tests/control/test_tank_qp.py``); chosen by
:func:`drake_vic.control.fast_paths.use_fast_path`. Why floats: docs/design/tank_qp.md.
"""

import math
import struct

import numpy as np

from drake_vic.control.pose_math import tcp_errors
from drake_vic.control.tank_qp_core import LAYOUT, TankQPConfig, TankQPCore

__all__ = ["TankQPFastCore"]

# Writes a state (a sequence of LAYOUT.size floats) into a float64 buffer, bit for bit:
# _pack_state(buffer, 0, *values), cheaper than a numpy slice assignment.
_pack_state = struct.Struct(f"{LAYOUT.size}d").pack_into

if LAYOUT.names != ("T", "K", "D", "T_dot", "qp_failures", "qp_status", "K_des", "x", "dx",
                    "sigma", "floor_uses", "violations"):
    raise ImportError(f"_tank_qp_fast: _state_list is written for another layout than {LAYOUT}")


def _state_list(*, T, K, D, T_dot, qp_failures, qp_status, K_des, x, dx, sigma, floor_uses,
                violations) -> list:
    """A state as a list of floats from its named parts (LAYOUT's storage order, checked
    at import)."""
    return [T, *K, *D, T_dot, qp_failures, qp_status, *K_des, *x, *dx, sigma, floor_uses,
            violations]


def _clip(k, lower, upper) -> list:
    """``np.minimum(np.maximum(k, lower), upper)`` in floats, exactly (NaN-propagating:
    ``m = max(k, lo)``, then ``min(m, hi)``); 6 floats."""
    k0, k1, k2, k3, k4, k5 = k
    l0, l1, l2, l3, l4, l5 = lower
    k0 = k0 if k0 >= l0 or k0 != k0 else l0
    k1 = k1 if k1 >= l1 or k1 != k1 else l1
    k2 = k2 if k2 >= l2 or k2 != k2 else l2
    k3 = k3 if k3 >= l3 or k3 != k3 else l3
    k4 = k4 if k4 >= l4 or k4 != k4 else l4
    k5 = k5 if k5 >= l5 or k5 != k5 else l5
    u0, u1, u2, u3, u4, u5 = upper
    return [k0 if k0 <= u0 or k0 != k0 else u0, k1 if k1 <= u1 or k1 != k1 else u1,
            k2 if k2 <= u2 or k2 != k2 else u2, k3 if k3 <= u3 or k3 != k3 else u3,
            k4 if k4 <= u4 or k4 != k4 else u4, k5 if k5 <= u5 or k5 != k5 else u5]


class TankQPFastCore(TankQPCore):
    """:class:`TankQPCore` with the per-cycle arithmetic in floats; the cycle is the readable
    core's :meth:`~TankQPCore._cycle`, on the state as a list of floats."""

    def __init__(self, config: TankQPConfig | None = None, time_step: float = 0.002):
        super().__init__(config, time_step)
        # The per-cycle maths runs on floats: the constants as lists and floats, once.
        self._K_min_list = self._K_min.tolist()
        self._K_max_list = self._K_max.tolist()
        self._h_min_list = self._h_min.tolist()
        self._h_max_list = self._h_max.tolist()
        self._damping_gain_list = self._damping_gain.tolist()
        self._dK_am_list = (self._K_am - self._K_min).tolist()
        self._R_min_list = self._R_min.tolist()
        self._dR_am_list = (self._R_am - self._R_min).tolist()
        self._Q_list = self._Q.tolist()
        self._h_des_list = self._h_des.tolist()
        self._infinity = self._qp.infinity
        self._cycle_K_min = self._K_min_list
        self._cycle_zeros = [0.0] * 6
        # Preallocated OSQP data (StiffnessQPSolver's rows: 0-5 the bounds of k, 6 the tank
        # row, 7 and 8 the position and orientation power rows). The vectors are views of
        # one buffer, so that a cycle fills them with one assignment.
        self._osqp_buffer = np.ones(48)
        self._pack_osqp_data = struct.Struct("48d").pack_into  # (buffer, 0, *values)
        b = self._osqp_buffer
        self._osqp_views = (b[0:6], b[6:24], b[24:33], b[33:42], b[42:48])  # q Ax l u Px

    def update(self, state, pose_desired, twist_desired, pose_measured, twist_measured,
               autonomy) -> np.ndarray:
        """:meth:`TankQPCore.update`, the same bits."""
        return np.array(self._cycle(np.asarray(state, dtype=float).tolist(), pose_desired,
                                    twist_desired, pose_measured, twist_measured,
                                    float(autonomy)))

    def update_in_place(self, state, pose_desired, twist_desired, pose_measured,
                        twist_measured, autonomy) -> None:
        """:meth:`TankQPCore.update_in_place`, the same bits."""
        _pack_state(state, 0, *self._cycle(
            state.tolist(), pose_desired, twist_desired, pose_measured, twist_measured,
            float(autonomy)))

    _new_state = staticmethod(_state_list)
    _clip = staticmethod(_clip)

    def _damping(self, K_prev) -> list:
        """``D = 2 d_r sqrt(K Lambda)`` per axis of the previous stiffness, 6 floats."""
        sqrt = math.sqrt
        k0, k1, k2, k3, k4, k5 = K_prev
        g0, g1, g2, g3, g4, g5 = self._damping_gain_list
        try:
            return [g0 * sqrt(k0), g1 * sqrt(k1), g2 * sqrt(k2),
                    g3 * sqrt(k3), g4 * sqrt(k4), g5 * sqrt(k5)]
        except ValueError:  # a negative stiffness in the given state: NaN, as numpy
            return (self._damping_gain * np.sqrt(np.array(K_prev))).tolist()

    def _usable_errors(self, pose_desired, twist_desired, pose_measured, twist_measured,
                       gamma):
        """:meth:`TankQPCore._usable_errors`; two lists of 6 floats, or None."""
        pd = pose_desired.tolist()
        pm = pose_measured.tolist()
        total = sum(pd) + sum(pm) + sum(twist_desired.tolist()) + sum(twist_measured.tolist())
        nd = pd[3] * pd[3] + pd[4] * pd[4] + pd[5] * pd[5] + pd[6] * pd[6]
        nm = pm[3] * pm[3] + pm[4] * pm[4] + pm[5] * pm[5] + pm[6] * pm[6]
        if not (math.isfinite(total + gamma + nd + nm) and nd > 0.25 and nm > 0.25):
            return None
        if abs(nd - 1.0) > 1e-12:
            pose_desired = np.array(pose_desired, dtype=float)
            pose_desired[3:7] /= math.sqrt(nd)
        if abs(nm - 1.0) > 1e-12:
            pose_measured = np.array(pose_measured, dtype=float)
            pose_measured[3:7] /= math.sqrt(nm)
        # pose_error_tcp and twist_error_tcp, in scalars with one rotation matrix
        x, dx = tcp_errors(pose_desired, twist_desired, pose_measured, twist_measured)
        return x.tolist(), dx.tolist()

    def _desired_stiffness(self, gamma2) -> list:
        """``K_des`` of ``eq:Kdes``, 6 floats."""
        m0, m1, m2, m3, m4, m5 = self._K_min_list
        d0, d1, d2, d3, d4, d5 = self._dK_am_list
        return [m0 + gamma2 * d0, m1 + gamma2 * d1, m2 + gamma2 * d2,
                m3 + gamma2 * d3, m4 + gamma2 * d4, m5 + gamma2 * d5]

    @staticmethod
    def _tank_terms(x, dx, D, sigma) -> tuple:
        """:meth:`TankQPCore._tank_terms` in floats: ``(a, h_D, c_p, c_q)``."""
        x0, x1, x2, x3, x4, x5 = x
        v0, v1, v2, v3, v4, v5 = dx
        D0, D1, D2, D3, D4, D5 = D
        h0, h1, h2, h3, h4, h5 = h_D = (D0 * v0, D1 * v1, D2 * v2, D3 * v3, D4 * v4, D5 * v5)
        c_p = sigma * h0 * v0 + sigma * h1 * v1 + sigma * h2 * v2
        c_q = sigma * h3 * v3 + sigma * h4 * v4 + sigma * h5 * v5
        return (x0 * v0, x1 * v1, x2 * v2, x3 * v3, x4 * v4, x5 * v5), h_D, c_p, c_q

    def _stiffness_bounds(self, x, damping_wrench):
        """:meth:`TankQPCore._stiffness_bounds` in floats: ``(lower, upper, feasible)``.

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

    def _qp_terms(self, x, a, h_D, gamma2, K_des, c_rows) -> tuple:
        """:meth:`TankQPCore._qp_terms` in floats: ``(P_diag, q, row_lower)``."""
        x0, x1, x2, x3, x4, x5 = x
        a0, a1, a2, a3, a4, a5 = a
        m0, m1, m2, m3, m4, m5 = self._K_min_list
        aK_p = a0 * m0 + a1 * m1 + a2 * m2
        aK_q = a3 * m3 + a4 * m4 + a5 * m5
        row_lower = (aK_p + aK_q - c_rows[0], aK_p - c_rows[1], aK_q - c_rows[2])
        Q0, Q1, Q2, Q3, Q4, Q5 = self._Q_list
        Qx0, Qx1, Qx2, Qx3, Qx4, Qx5 = Q0 * x0, Q1 * x1, Q2 * x2, Q3 * x3, Q4 * x4, Q5 * x5
        r0, r1, r2, r3, r4, r5 = self._R_min_list
        e0, e1, e2, e3, e4, e5 = self._dR_am_list
        R0, R1, R2 = r0 + gamma2 * e0, r1 + gamma2 * e1, r2 + gamma2 * e2
        R3, R4, R5 = r3 + gamma2 * e3, r4 + gamma2 * e4, r5 + gamma2 * e5
        P_diag = (Qx0 * x0 + R0, Qx1 * x1 + R1, Qx2 * x2 + R2,
                  Qx3 * x3 + R3, Qx4 * x4 + R4, Qx5 * x5 + R5)
        h0, h1, h2, h3, h4, h5 = h_D
        hd0, hd1, hd2, hd3, hd4, hd5 = self._h_des_list
        kd0, kd1, kd2, kd3, kd4, kd5 = K_des
        q = (Qx0 * (h0 - hd0) - R0 * kd0, Qx1 * (h1 - hd1) - R1 * kd1,
             Qx2 * (h2 - hd2) - R2 * kd2, Qx3 * (h3 - hd3) - R3 * kd3,
             Qx4 * (h4 - hd4) - R4 * kd4, Qx5 * (h5 - hd5) - R5 * kd5)
        return P_diag, q, row_lower

    def _osqp_data(self, P_diag, q, row_lower, lower, upper, a):
        """:func:`~drake_vic.control.tank_qp_core.scaled_qp_data` in floats, written with
        one ``struct`` write into the preallocated buffer behind OSQP's five vectors."""
        scale = s0, s1, s2, s3, s4, s5 = _variable_scale(P_diag, a)
        a0, a1, a2, a3, a4, a5 = a
        lo0, lo1, lo2, lo3, lo4, lo5 = lower
        up0, up1, up2, up3, up4, up5 = upper
        u0, u1, u2, u3, u4, u5 = up0 * s0, up1 * s1, up2 * s2, up3 * s3, up4 * s4, up5 * s5
        a_z = (a0 / s0, a1 / s1, a2 / s2, a3 / s3, a4 / s4, a5 / s5)
        u_top = u0 + u1 + u2 + u3 + u4 + u5  # (all >= 0) NaN iff one is, as np.max
        if u_top == u_top:
            u_top = max(u0, u1, u2, u3, u4, u5)
        margin = self._row_margin * (1.0 + u_top)
        (t0, t1, t2, t3, t4, t5), l_t, (p0, p1, p2, p3, p4, p5), l_p, l_q = (
            _tank_rows(a_z, row_lower, margin))
        q0, q1, q2, q3, q4, q5 = q
        P0, P1, P2, P3, P4, P5 = P_diag
        inf = self._infinity
        self._pack_osqp_data(
            self._osqp_buffer, 0,
            q0 / s0, q1 / s1, q2 / s2, q3 / s3, q4 / s4, q5 / s5,  # q
            # Ax, A in CSC order (StiffnessQPSolver.A_ROWS): column j holds (k_j, tank, power)
            1.0, t0, p0, 1.0, t1, p1, 1.0, t2, p2, 1.0, t3, p3, 1.0, t4, p4, 1.0, t5, p5,
            lo0 * s0, lo1 * s1, lo2 * s2, lo3 * s3, lo4 * s4, lo5 * s5, l_t, l_p, l_q,  # l
            u0, u1, u2, u3, u4, u5, inf, inf, inf,  # u
            P0 / (s0 * s0), P1 / (s1 * s1), P2 / (s2 * s2),  # Px
            P3 / (s3 * s3), P4 / (s4 * s4), P5 / (s5 * s5),
        )
        return self._osqp_views, scale

    @staticmethod
    def _unscaled(z, scale):
        """``k = z / scale`` (6 floats), or None if it is not finite."""
        z0, z1, z2, z3, z4, z5 = z.tolist()
        s0, s1, s2, s3, s4, s5 = scale
        k = [z0 / s0, z1 / s1, z2 / s2, z3 / s3, z4 / s4, z5 / s5]
        return k if math.isfinite(sum(k)) else None

    def _stiffness_change(self, k, a) -> tuple:
        """:meth:`TankQPCore._stiffness_change` in floats: ``(K^delta, b_p, b_q)``."""
        m0, m1, m2, m3, m4, m5 = self._K_min_list
        k0, k1, k2, k3, k4, k5 = k
        d0, d1, d2, d3, d4, d5 = K_delta = (k0 - m0, k1 - m1, k2 - m2, k3 - m3, k4 - m4,
                                            k5 - m5)
        a0, a1, a2, a3, a4, a5 = a
        return K_delta, d0 * a0 + d1 * a1 + d2 * a2, d3 * a3 + d4 * a4 + d5 * a5

    def _towards_K_min(self, K_delta, s) -> list:
        """``min(K_min + s K^delta, K_max)`` in floats (NaN stays)."""
        m0, m1, m2, m3, m4, m5 = self._K_min_list
        d0, d1, d2, d3, d4, d5 = K_delta
        h0, h1, h2, h3, h4, h5 = self._K_max_list
        v0, v1, v2 = m0 + s * d0, m1 + s * d1, m2 + s * d2
        v3, v4, v5 = m3 + s * d3, m4 + s * d4, m5 + s * d5
        return [h0 if v0 > h0 else v0, h1 if v1 > h1 else v1, h2 if v2 > h2 else v2,
                h3 if v3 > h3 else v3, h4 if v4 > h4 else v4, h5 if v5 > h5 else v5]

    def _tank_power(self, K, a, c_p, c_q) -> float:
        """``eq:tank_dynamics``'s ``dT/dt`` in floats."""
        m0, m1, m2, m3, m4, m5 = self._K_min_list
        K0, K1, K2, K3, K4, K5 = K
        a0, a1, a2, a3, a4, a5 = a
        return c_p + c_q + sum(((K0 - m0) * a0, (K1 - m1) * a1, (K2 - m2) * a2,
                                (K3 - m3) * a3, (K4 - m4) * a4, (K5 - m5) * a5))


def _variable_scale(P_diag, a) -> tuple:
    """The variable scaling of :func:`~drake_vic.control.tank_qp_core.scaled_qp_data` in
    floats, 6 floats: ``scale_i = sqrt(P_ii max(|a_i| / max|a|, 0.01))``."""
    sqrt = math.sqrt
    P0, P1, P2, P3, P4, P5 = P_diag
    a0, a1, a2, a3, a4, a5 = a
    b0, b1, b2, b3, b4, b5 = abs(a0), abs(a1), abs(a2), abs(a3), abs(a4), abs(a5)
    a_top = b0 + b1 + b2 + b3 + b4 + b5  # NaN iff one is: then NaN, as np.max
    if a_top == a_top:
        a_top = max(b0, b1, b2, b3, b4, b5)
    if a_top > 0.0:
        b0, b1, b2 = b0 / a_top, b1 / a_top, b2 / a_top
        b3, b4, b5 = b3 / a_top, b4 / a_top, b5 / a_top
        return (sqrt(P0 * (0.01 if b0 < 0.01 else b0)),
                sqrt(P1 * (0.01 if b1 < 0.01 else b1)),
                sqrt(P2 * (0.01 if b2 < 0.01 else b2)),
                sqrt(P3 * (0.01 if b3 < 0.01 else b3)),
                sqrt(P4 * (0.01 if b4 < 0.01 else b4)),
                sqrt(P5 * (0.01 if b5 < 0.01 else b5)))
    return (sqrt(P0 * 0.01), sqrt(P1 * 0.01), sqrt(P2 * 0.01),
            sqrt(P3 * 0.01), sqrt(P4 * 0.01), sqrt(P5 * 0.01))


def _tank_rows(a_z, row_lower, margin) -> tuple:
    """The three tank rows in the scaled variable, each divided by its largest
    coefficient: ``(t, l_t, p, l_p, l_q)``, ``t`` the tank row's 6 coefficients, ``p`` the
    position and the orientation power rows' 3 + 3 (a zero row reads 0 >= -1)."""
    a0, a1, a2, a3, a4, a5 = a_z
    s_p = max(abs(a0), abs(a1), abs(a2))
    s_q = max(abs(a3), abs(a4), abs(a5))
    s_t = max(s_p, s_q)
    if s_t > 0.0:
        t = (a0 / s_t, a1 / s_t, a2 / s_t, a3 / s_t, a4 / s_t, a5 / s_t)
        l_t = row_lower[0] / s_t + margin
    else:
        t = (0.0,) * 6
        l_t = -1.0
    if s_p > 0.0:
        p = (a0 / s_p, a1 / s_p, a2 / s_p)
        l_p = row_lower[1] / s_p + margin
    else:
        p = (0.0,) * 3
        l_p = -1.0
    if s_q > 0.0:
        p += (a3 / s_q, a4 / s_q, a5 / s_q)
        l_q = row_lower[2] / s_q + margin
    else:
        p += (0.0,) * 3
        l_q = -1.0
    return t, l_t, p, l_p, l_q
