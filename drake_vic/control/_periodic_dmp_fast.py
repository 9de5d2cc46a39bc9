"""The fast path of :class:`~drake_vic.control.periodic_dmp_core.PeriodicDMPCore` (private).

:class:`PeriodicDMPFastCore` overrides only the per-cycle arithmetic of the readable core
(the demonstration filter, the RLS step of ``eq:dmpupdate``, the Euler steps of
``eq:singledmp`` + ``eq:quaterniondmp``) with Python floats on the 3/4/6-vectors (numpy's
per-call cost dominates on such small arrays), the two kernel vectors of a learning cycle
evaluated as one (2, N) array and the RLS written into preallocated (6, N) buffers. The
cycle itself (events, waits, catch-up, buffers, bookkeeping) is the readable core's. The
same state to rounding (1e-12, tested: e.g. here a quaternion is renormalised by a
multiplication with the inverse norm, there by ``pose_math.quat_normalize``'s division).
The float quaternion helpers are :mod:`drake_vic.control.quaternion_floats`. Drake-free.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.periodic_dmp_core import DMPConfig, PeriodicDMPCore
from drake_vic.control.periodic_dmp_equations import periodic_kernels
from drake_vic.control.quaternion_floats import rotate_half, rotation_error, rotation_error_near

__all__ = ["PeriodicDMPFastCore"]


class PeriodicDMPFastCore(PeriodicDMPCore):
    """:class:`PeriodicDMPCore` with the per-cycle arithmetic in floats (same interface,
    same state layout; equal to the readable core to rounding, tested)."""

    def __init__(
        self,
        *,
        initial_pose,
        config: DMPConfig | None = None,
        time_step: float = 0.002,
        initial_period: float = 4.0,
    ) -> None:
        super().__init__(initial_pose=initial_pose, config=config, time_step=time_step,
                         initial_period=initial_period)  # fmt: skip
        L, n = self.layout, self.num_kernels
        # the state's parts read and written as float lists
        self._dmp_state = L.span("y", "eta")  # y, q, (z, eta)
        self._filter_state = L.span("filter_position", "filter_initialized")
        self._goal = L.span("goal_position", "goal_quaternion")
        self._learning_product = L.span("learning_goal_product", "learning_goal_product")
        self._integration_product = L.span("integration_goal_product",
                                           "integration_goal_product")
        self._filter_pose = L.span("filter_position", "filter_angular_velocity")
        self._weights, self._covariance = L.weights, L.covariance  # (6, N) row-major
        self._shape6 = (6, n)
        # Constants as floats or as arrays of the operands' shape (numpy's scalar and
        # broadcast operands cost more than equal shapes), taken from the config here.
        self._psi = np.empty(n)
        self._kernels2 = np.empty((2, n))  # rows: Psi(phi - Omega tau), Psi(phi)
        self._psi_learn, self._psi_phi = self._kernels2  # views of the two rows
        self._kernels_at_phi = False  # whether _psi_phi holds Psi(phi) of this cycle
        self._centers2 = np.tile(self.centers, (2, 1))
        self._widths2 = np.tile(self.widths, (2, 1))
        self._ones2 = np.ones((2, n))
        self._forget6 = np.full((6, n), self.config.forgetting_factor)
        self._psi6 = np.empty((6, n))
        self._gain6 = np.empty((6, n))
        self._err6 = np.empty((6, n))
        self._err6_columns = self._err6.T  # (N, 6) view: a 6-tuple fills every column
        self._alpha6_f = self.alpha.tolist()
        self._beta6_f = self.beta.tolist()
        self._alpha_beta6_f = self.alpha_beta.tolist()
        self._filter_gains = (self.omega_filter * self.omega_filter, 2.0 * self.omega_filter)

    def _filter_demonstration(self, x: np.ndarray, pose_measured):
        """:meth:`PeriodicDMPCore._filter_demonstration` in floats; the acceleration as a
        6-tuple (or ``None``)."""
        px, py, pz, mw, mx, my, mz = np.asarray(pose_measured, dtype=float).tolist()
        qn = math.sqrt(mw * mw + mx * mx + my * my + mz * mz)
        # false if any element is NaN or inf, or the quaternion is (near) zero
        if not (math.isfinite(px + py + pz + mw + mx + my + mz) and qn > 1e-6):
            return None
        inv = 1.0 / qn
        mw, mx, my, mz = mw * inv, mx * inv, my * inv, mz * inv
        # filter position, quaternion, velocity, angular velocity; previous quaternion
        (hx, hy, hz, hw, hqx, hqy, hqz, vx, vy, vz, wx, wy, wz,
         rw, rx, ry, rz, initialized) = x[self._filter_state].tolist()  # fmt: skip
        # sign continuity of the measured quaternion (q_w ~ 0 with the tool down)
        if mw * rw + mx * rx + my * ry + mz * rz < 0.0:
            mw, mx, my, mz = -mw, -mx, -my, -mz
        if initialized == 0.0:  # the filter starts at the first sample, at rest
            hx, hy, hz = px, py, pz
            hw, hqx, hqy, hqz = mw, mx, my, mz
            vx = vy = vz = wx = wy = wz = 0.0
            initialized = 1.0
        # filter_step: a = omega_f^2 e - 2 omega_f v, twist += dt a, pose += dt twist
        k2, k1 = self._filter_gains
        dt = self.time_step
        ex, ey, ez = rotation_error(mw, mx, my, mz, hw, hqx, hqy, hqz)  # 2 Log(q_m conj(q))
        a0 = k2 * (px - hx) - k1 * vx
        a1 = k2 * (py - hy) - k1 * vy
        a2 = k2 * (pz - hz) - k1 * vz
        a3, a4, a5 = k2 * ex - k1 * wx, k2 * ey - k1 * wy, k2 * ez - k1 * wz
        vx, vy, vz = vx + dt * a0, vy + dt * a1, vz + dt * a2
        wx, wy, wz = wx + dt * a3, wy + dt * a4, wz + dt * a5
        hx, hy, hz = hx + dt * vx, hy + dt * vy, hz + dt * vz
        hw, hqx, hqy, hqz = rotate_half(hw, hqx, hqy, hqz, dt * wx, dt * wy, dt * wz)
        x[self._filter_state] = (hx, hy, hz, hw, hqx, hqy, hqz, vx, vy, vz, wx, wy, wz,
                                 mw, mx, my, mz, initialized)  # fmt: skip
        return a0, a1, a2, a3, a4, a5

    def _learn_sample(self, x: np.ndarray, acceleration, zeta: float, omega: float,
                      phi: float) -> None:
        """:meth:`PeriodicDMPCore._learn_sample` on (6, N) buffers, with ``Psi(phi)`` kept
        for the first Euler step of :meth:`_integrate`."""
        w = x[self._weights].reshape(self._shape6)
        p_cov = x[self._covariance].reshape(self._shape6)
        # both kernel vectors of this cycle at once (rows as periodic_kernels)
        k = self._kernels2
        self._psi_learn.fill(phi - omega * self.filter_delay)
        self._psi_phi.fill(phi)
        np.subtract(k, self._centers2, out=k)
        np.cos(k, out=k)
        np.subtract(k, self._ones2, out=k)
        np.multiply(k, self._widths2, out=k)
        np.exp(k, out=k)
        self._kernels_at_phi = True
        # rls_update: P <- P / (lambda + Psi P) (whatever zeta), then with zeta > 0
        # w <- w + zeta Psi P (f_d - w)
        psi6, gain, err = self._psi6, self._gain6, self._err6
        psi6[:] = self._psi_learn
        np.multiply(psi6, p_cov, out=gain)
        np.add(self._forget6, gain, out=gain)
        np.divide(p_cov, gain, out=p_cov)
        # 2 Log(g * conj(q_hat)), continuous with the last sample's (whatever zeta)
        hx, hy, hz, hw, hqx, hqy, hqz, vx, vy, vz, wx, wy, wz = x[self._filter_pose].tolist()
        gx, gy, gz, gw, gqx, gqy, gqz = x[self._goal].tolist()
        e3, e4, e5, *last = rotation_error_near(gw, gqx, gqy, gqz, hw, hqx, hqy, hqz,
                                                *x[self._learning_product].tolist())
        x[self._learning_product] = last
        if zeta <= 0.0:
            return
        # f_d = a / Omega^2 - alpha (beta e_g - v / Omega) (forcing_target, goal_error),
        # written into every column of the error buffer
        a0, a1, a2, a3, a4, a5 = acceleration
        al0, al1, al2, al3, al4, al5 = self._alpha6_f
        be0, be1, be2, be3, be4, be5 = self._beta6_f
        inv = 1.0 / omega
        inv2 = inv * inv
        self._err6_columns[:] = (
            a0 * inv2 - al0 * (be0 * (gx - hx) - vx * inv),
            a1 * inv2 - al1 * (be1 * (gy - hy) - vy * inv),
            a2 * inv2 - al2 * (be2 * (gz - hz) - vz * inv),
            a3 * inv2 - al3 * (be3 * e3 - wx * inv),
            a4 * inv2 - al4 * (be4 * e4 - wy * inv),
            a5 * inv2 - al5 * (be5 * e5 - wz * inv),
        )
        if zeta != 1.0:  # (zeta Psi) P; 1 Psi = Psi exactly
            np.multiply(psi6, zeta, out=psi6)
        np.multiply(psi6, p_cov, out=gain)
        np.subtract(err, w, out=err)  # f_d - w
        np.multiply(gain, err, out=gain)
        np.add(w, gain, out=w)

    def _integrate(self, x: np.ndarray, phi: float, h: float, h_phi: float,
                   substeps: int) -> float:
        """:meth:`PeriodicDMPCore._integrate` in floats: (z, eta)_i += ((alpha beta)_i
        e_g,i - alpha_i (z, eta)_i + f_i) h, y += h z, q <- Exp(h eta / 2) q."""
        w = x[self._weights].reshape(self._shape6)
        yx, yy, yz, qw, qx, qy, qz, z0, z1, z2, z3, z4, z5 = x[self._dmp_state].tolist()
        gx, gy, gz, gw, gqx, gqy, gqz = x[self._goal].tolist()
        al0, al1, al2, al3, al4, al5 = self._alpha6_f
        b0, b1, b2, b3, b4, b5 = self._alpha_beta6_f
        kernels_at_phi, self._kernels_at_phi = self._kernels_at_phi, False
        pw, px, py, pz = x[self._integration_product].tolist()  # the log kept continuous
        for i in range(substeps):
            if i == 0 and kernels_at_phi:
                psi = self._psi_phi
            else:
                psi = periodic_kernels(phi, self.centers, self.widths, self._psi)
            # forcing_term: f = W Psi / sum(Psi)
            f0, f1, f2, f3, f4, f5 = (w @ psi).tolist()
            s = 1.0 / float(psi.sum())
            # 2 Log(g * conj(q)), continuous with the last step's
            ex, ey, ez, pw, px, py, pz = rotation_error_near(gw, gqx, gqy, gqz, qw, qx, qy, qz,
                                                             pw, px, py, pz)  # fmt: skip
            z0 += (b0 * (gx - yx) - al0 * z0 + f0 * s) * h
            z1 += (b1 * (gy - yy) - al1 * z1 + f1 * s) * h
            z2 += (b2 * (gz - yz) - al2 * z2 + f2 * s) * h
            z3 += (b3 * ex - al3 * z3 + f3 * s) * h
            z4 += (b4 * ey - al4 * z4 + f4 * s) * h
            z5 += (b5 * ez - al5 * z5 + f5 * s) * h
            yx, yy, yz = yx + h * z0, yy + h * z1, yz + h * z2
            qw, qx, qy, qz = rotate_half(qw, qx, qy, qz, h * z3, h * z4, h * z5)
            phi += h_phi
        x[self._dmp_state] = (yx, yy, yz, qw, qx, qy, qz, z0, z1, z2, z3, z4, z5)
        x[self._integration_product] = (pw, px, py, pz)
        return phi
