"""The fast path of :class:`~drake_vic.control.periodic_dmp_core.PeriodicDMPCore` (private).

:class:`PeriodicDMPFastCore` computes the same control cycle as the readable core, but in
Python floats on the 3/4/6-vectors (numpy's per-call cost dominates on such small arrays),
with the two kernel vectors of a cycle evaluated as one (2, N) array and the RLS written
into preallocated (6, N) buffers. It is the per-cycle code of the package before the
readable core was split off, kept bitwise as it was (the closed-loop trace check), and
tested against the readable core (``tests/control/test_periodic_dmp.py``). The quaternion
maths of ``pose_math`` (``2 Log(a * conj(b))``, ``Exp(r / 2) * q``) is written out here on
floats (:func:`_rotvec_f`, :func:`_rotate_f`). Drake-free.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.periodic_dmp_core import DMPConfig, PeriodicDMPCore, periodic_kernels

__all__ = ["PeriodicDMPFastCore"]

_TWO_PI = 2.0 * math.pi


def _rotvec_f(aw, ax, ay, az, bw, bx, by, bz) -> tuple[float, float, float]:
    """``2 Log(a * conj(b))`` of the quaternions ``a = (aw, ax, ay, az)``, ``b`` given as
    floats, as three floats: the shortest rotation from ``b`` to ``a``."""
    # conj(b) = (bw, -bx, -by, -bz), signs folded in below
    w = aw * bw + ax * bx + ay * by + az * bz
    x = -aw * bx + ax * bw - ay * bz + az * by
    y = -aw * by + ax * bz + ay * bw - az * bx
    z = -aw * bz - ax * by + ay * bx + az * bw
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    nv = math.sqrt(x * x + y * y + z * z)
    # atan2(nv, w) / nv -> 1 / w as nv -> 0 (w ~ 1 there)
    s = 2.0 * math.atan2(nv, w) / nv if nv > 1e-12 else 2.0 / max(w, 1e-12)
    return s * x, s * y, s * z


def _rotate_f(bw, bx, by, bz, rx, ry, rz) -> tuple[float, float, float, float]:
    """``Exp(r / 2) * b`` for ``b = (bw, bx, by, bz)`` and ``r`` as floats, renormalised."""
    rx, ry, rz = 0.5 * rx, 0.5 * ry, 0.5 * rz
    n = math.sqrt(rx * rx + ry * ry + rz * rz)
    if n > 1e-8:
        aw = math.cos(n)
        s = math.sin(n) / n
    else:  # Taylor series, exact to rounding for n < 1e-8
        aw = 1.0 - 0.5 * n * n
        s = 1.0
    ax, ay, az = s * rx, s * ry, s * rz
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return w * inv, x * inv, y * inv, z * inv


class PeriodicDMPFastCore(PeriodicDMPCore):
    """:class:`PeriodicDMPCore` with the per-cycle :meth:`step` in floats (same interface,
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
        config = self.config
        L = self.layout
        n = self.num_kernels
        # The state's head (phase .. eta) and tail (the filter and the previous quaternion)
        # are read and written as float lists, the weights and covariances as (6, N) views.
        # Constants as floats or as arrays of the operands' shape (numpy's scalar and
        # broadcast operands cost more than equal shapes); like the gains they are taken
        # from the config at construction (the goal is read from the state).
        assert L.names[0] == "phase" and L.eta.stop == L.weights.start and (
            L.filter_position.start == L.covariance.stop) and (
            L.goal_position.start == L.filter_initialized + 1
            and L.learned_phase == L.goal_quaternion.stop)  # fmt: skip
        self._head = L.weights.start
        self._tail = L.filter_position.start
        self._tail_stop = L.goal_position.start
        self._goal = L.span("goal_position", "goal_quaternion")
        self._learned_phase = L.learned_phase
        self._w_slice = L.weights
        self._p_slice = L.covariance
        self._psi = np.empty(n)
        self._kernels2 = np.empty((2, n))  # rows: Psi(phi - Omega tau), Psi(phi)
        self._psi_learn, self._psi_phi = self._kernels2  # views of the two rows
        self._centers2 = np.tile(self.centers, (2, 1))
        self._widths2 = np.tile(self.widths, (2, 1))
        self._ones2 = np.ones((2, n))
        self._forget6 = np.full((6, n), config.forgetting_factor)
        self._psi6 = np.empty((6, n))
        self._gain6 = np.empty((6, n))
        self._err6 = np.empty((6, n))
        self._err6_columns = self._err6.T  # (N, 6) view: a 6-tuple fills every column
        self._alpha6_f = self.alpha.tolist()
        self._beta6_f = self.beta.tolist()
        self._alpha_beta6_f = self.alpha_beta.tolist()
        self._filter_gains = (self.omega_filter * self.omega_filter, 2.0 * self.omega_filter)

    def step(
        self,
        x: np.ndarray,
        pose_measured: np.ndarray,
        learning_factor: float,
        period: float,
        out: np.ndarray | None = None,
        demonstration_phase: float | None = None,
    ) -> np.ndarray:
        """State after one control period, shape (state_size,).

        Order: update ``Omega`` from ``period``; filter ``pose_measured``; one RLS step
        (``eq:dmpupdate``) at the lag-compensated phase; integrate the DMP
        (``eq:singledmp``, ``eq:quaterniondmp``) with the new weights from ``phi``.
        ``out`` (shape (state_size,), may be ``x`` itself) is written and returned if
        given; otherwise ``x`` is left unchanged and a new array is returned.

        The per-cycle path: the maths of :meth:`PeriodicDMPCore.step` (``filter_step``,
        ``goal_error``, ``forcing_target``, ``rls_update``, ``forcing_term``,
        ``dmp_integrate``) in Python floats on the 3/4/6-vectors, with the two kernel
        vectors of a cycle evaluated as one (2, N) array. Bitwise the code before the
        restructure; the readable core's state to rounding (1e-12, tested: e.g. here the
        quaternions are renormalised by a multiplication with the inverse norm, there by
        ``pose_math.quat_normalize``'s division).
        """
        c = self.config
        if out is None:
            out = x.copy()
        elif out is not x:
            out[:] = x
        n = self.num_kernels
        head, tail, tail_stop = self._head, self._tail, self._tail_stop
        if self.catches_up and self.catches_up_now(out, learning_factor,
                                                   demonstration_phase):  # fmt: skip
            self._take_period(out, period)  # (as the readable core: Omega first)
            self.catch_up(out, learning_factor, demonstration_phase)  # (the phase: psi)
        elif c.phase_coupling != 0.0 and self.starts_at_demonstration_phase(
                out, learning_factor, demonstration_phase):
            out[self.layout.phase] = float(demonstration_phase)
            self.empty_buffer(out)  # (as the readable core: the wait is over)
        w = out[self._w_slice].reshape(6, n)
        p_cov = out[self._p_slice].reshape(6, n)
        dt = self.time_step
        # phase, Omega, y, q, (z, eta)
        phi, omega, yx, yy, yz, qw, qx, qy, qz, z0, z1, z2, z3, z4, z5 = out[:head].tolist()

        # Omega: keep the last valid value on a non-finite or non-positive period.
        period = float(period)
        if math.isfinite(period) and period > 0.0:
            period = min(max(period, c.min_period), c.max_period)
            omega = _TWO_PI / period

        # Demonstration filter and learning (eq:dmpupdate). The checks and the sign of the
        # measured quaternion in floats (per-cycle path).
        px, py, pz, mw, mx, my, mz = np.asarray(pose_measured, dtype=float).tolist()
        qn = math.sqrt(mw * mw + mx * mx + my * my + mz * mz)
        # false if any element is NaN or inf, or the quaternion is (near) zero
        pose_ok = math.isfinite(px + py + pz + mw + mx + my + mz) and qn > 1e-6
        learn = False
        gx, gy, gz, gw, gqx, gqy, gqz = out[self._goal].tolist()
        if pose_ok:
            inv = 1.0 / qn
            mw, mx, my, mz = mw * inv, mx * inv, my * inv, mz * inv
            # filter position, quaternion, velocity, angular velocity; previous quaternion
            (hx, hy, hz, hw, hqx, hqy, hqz, vx, vy, vz, wx, wy, wz,
             rw, rx, ry, rz, initialized) = out[tail:tail_stop].tolist()  # fmt: skip
            # Sign continuity of the measured quaternion (q_w ~ 0 with the tool down);
            # the first sample is taken in the hemisphere of the goal (initial_state).
            if mw * rw + mx * rx + my * ry + mz * rz < 0.0:
                mw, mx, my, mz = -mw, -mx, -my, -mz
            # (mw, mx, my, mz) is the new previous quaternion: the filter's input
            if initialized == 0.0:
                hx, hy, hz = px, py, pz
                hw, hqx, hqy, hqz = mw, mx, my, mz
                vx = vy = vz = wx = wy = wz = 0.0
                initialized = 1.0
            # filter_step: a = omega_f^2 e - 2 omega_f v, twist += dt a, pose += dt twist
            k2, k1 = self._filter_gains
            ex, ey, ez = _rotvec_f(mw, mx, my, mz, hw, hqx, hqy, hqz)  # 2 Log(q_m conj(q))
            a0 = k2 * (px - hx) - k1 * vx
            a1 = k2 * (py - hy) - k1 * vy
            a2 = k2 * (pz - hz) - k1 * vz
            a3, a4, a5 = k2 * ex - k1 * wx, k2 * ey - k1 * wy, k2 * ez - k1 * wz
            vx, vy, vz = vx + dt * a0, vy + dt * a1, vz + dt * a2
            wx, wy, wz = wx + dt * a3, wy + dt * a4, wz + dt * a5
            hx, hy, hz = hx + dt * vx, hy + dt * vy, hz + dt * vz
            hw, hqx, hqy, hqz = _rotate_f(hw, hqx, hqy, hqz, dt * wx, dt * wy, dt * wz)
            out[tail:tail_stop] = (hx, hy, hz, hw, hqx, hqy, hqz, vx, vy, vz, wx, wy, wz,
                          mw, mx, my, mz, initialized)  # fmt: skip
            zeta = float(learning_factor)
            if math.isfinite(zeta) and not self.holds_learning(demonstration_phase):
                learn = True
                out[self._learned_phase] += omega * dt  # how far the DMP has learned
                zeta = min(max(zeta, 0.0), 1.0)
                # both kernel vectors of this cycle at once (rows as periodic_kernels)
                k = self._kernels2
                self._psi_learn.fill(phi - omega * self.filter_delay)
                self._psi_phi.fill(phi)
                np.subtract(k, self._centers2, out=k)
                np.cos(k, out=k)
                np.subtract(k, self._ones2, out=k)
                np.multiply(k, self._widths2, out=k)
                np.exp(k, out=k)
                # rls_update: P <- P / (lambda + Psi P) (whatever zeta), then with zeta > 0
                # w <- w + zeta Psi P (f_d - w)
                psi6, gain, err = self._psi6, self._gain6, self._err6
                psi6[:] = self._psi_learn
                np.multiply(psi6, p_cov, out=gain)
                np.add(self._forget6, gain, out=gain)
                np.divide(p_cov, gain, out=p_cov)
                if zeta > 0.0:
                    # f_d = a / Omega^2 - alpha (beta e_g - v / Omega) (forcing_target, goal_error)
                    # written into every column of the error buffer
                    e3, e4, e5 = _rotvec_f(gw, gqx, gqy, gqz, hw, hqx, hqy, hqz)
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

        # DMP integration: eq:singledmp (position) and eq:quaterniondmp (orientation),
        # dmp_integrate in floats: (z, eta)_i += ((alpha beta)_i e_g,i - alpha_i (z, eta)_i
        # + f_i) h, y += h z, q <- Exp(h eta / 2) q.
        m = c.integration_substeps
        h = omega * dt / m
        if c.phase_coupling == 0.0:
            h_phi = h  # dphi/dt = Omega
        else:  # eq:phase_lock
            h_phi = self.phase_rate(phi, omega, learning_factor, demonstration_phase) * dt / m
        al0, al1, al2, al3, al4, al5 = self._alpha6_f
        b0, b1, b2, b3, b4, b5 = self._alpha_beta6_f
        for i in range(m):
            if i == 0 and learn:
                psi = self._psi_phi
            else:
                psi = periodic_kernels(phi, self.centers, self.widths, self._psi)
            # forcing_term: f = W Psi / sum(Psi)
            f0, f1, f2, f3, f4, f5 = (w @ psi).tolist()
            s = 1.0 / float(psi.sum())
            ex, ey, ez = _rotvec_f(gw, gqx, gqy, gqz, qw, qx, qy, qz)  # 2 Log(g * conj(q))
            z0 += (b0 * (gx - yx) - al0 * z0 + f0 * s) * h
            z1 += (b1 * (gy - yy) - al1 * z1 + f1 * s) * h
            z2 += (b2 * (gz - yz) - al2 * z2 + f2 * s) * h
            z3 += (b3 * ex - al3 * z3 + f3 * s) * h
            z4 += (b4 * ey - al4 * z4 + f4 * s) * h
            z5 += (b5 * ez - al5 * z5 + f5 * s) * h
            yx, yy, yz = yx + h * z0, yy + h * z1, yz + h * z2
            qw, qx, qy, qz = _rotate_f(qw, qx, qy, qz, h * z3, h * z4, h * z5)
            phi += h_phi
        out[:head] = (math.fmod(phi, _TWO_PI), omega, yx, yy, yz, qw, qx, qy, qz,
                      z0, z1, z2, z3, z4, z5)  # fmt: skip
        if c.phase_coupling != 0.0 and self.waits_at_demonstration(out, demonstration_phase):
            self.follow_demonstration(out)
        return out
