"""FDCC's fast path (private): :class:`FDCCFastCore`, the readable core's arithmetic in floats.

The cycle is the readable core's :meth:`~drake_vic.control.fdcc_core.FDCCCore._cycle`, run on
the state as a list of floats; this subclass overrides only its arithmetic (the input check,
the conditioning's float form, the errors, the impedance wrench, the virtual arm's step),
written in Python floats except for the virtual arm's kinematics and dynamics (Drake) and the
products with ``J`` and ``H_v^-1`` (numpy). The same state to rounding (the float sums of
the rotations may round apart from BLAS's), tested in ``tests/control/test_fdcc.py``; chosen
by ``fast_paths.use_fast_path("FDCC")``. Why floats: docs/design/fdcc.md.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.fdcc_core import STATE_LAYOUT, FDCCConfig, FDCCCore, tcp_speed_scale
from drake_vic.control.quaternion_floats import from_rotation_rows, log_error, to_rotation_rows

__all__ = ["FDCCFastCore"]

_ZEROS6 = (0.0,) * 6

try:  # numpy's LAPACK gesv without the wrapper's checks (docs/design/fdcc.md)
    from numpy.linalg import _umath_linalg

    def _solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
        return _umath_linalg.solve1(A, b)

    _solve(np.eye(2), np.ones(2))
except (ImportError, AttributeError, TypeError):  # pragma: no cover - other numpy
    _solve = np.linalg.solve

# the parts the first cycle's initialisation writes
Q_V, V_V, Q_CMD = STATE_LAYOUT.q_virtual, STATE_LAYOUT.v_virtual, STATE_LAYOUT.q_command
I_INIT = STATE_LAYOUT.initialized


def _tcp_errors_floats(pd: list, p: list, rows: list, td: list,
                       tw: list) -> tuple[list, list]:
    """``(x_tilde, dx_tilde/dt)`` in the TCP frame from floats: ``pd`` (7, a unit
    quaternion), ``p`` (3), ``rows`` (R_BT, 3 x 3), ``td``, ``tw`` (6, base-frame twists);
    two lists of six floats.

    ``pose_math.tcp_errors`` from the measured ``R_BT`` instead of a quaternion (its
    quaternion by ``from_rotation_rows``, the rotations by ``R_BT`` itself).
    """
    qw, qx, qy, qz = from_rotation_rows(rows)
    dx, dy, dz, aw, ax, ay, az = pd
    px, py, pz = p
    rx, ry, rz = log_error(aw, ax, ay, az, qw, qx, qy, qz)  # Log(q_des * conj(q))
    # Row vectors times R_BT (each row r becomes R_BT^T r), in floats: the sums are those
    # of a matrix product, equal to it to rounding (BLAS may fuse multiply-adds).
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
    ex, ey, ez = dx - px, dy - py, dz - pz
    vx, vy, vz = td[0] - tw[0], td[1] - tw[1], td[2] - tw[2]
    wx, wy, wz = 0.5 * (td[3] - tw[3]), 0.5 * (td[4] - tw[4]), 0.5 * (td[5] - tw[5])
    return ([ex * r00 + ey * r10 + ez * r20, ex * r01 + ey * r11 + ez * r21,
             ex * r02 + ey * r12 + ez * r22, rx * r00 + ry * r10 + rz * r20,
             rx * r01 + ry * r11 + rz * r21, rx * r02 + ry * r12 + rz * r22],
            [vx * r00 + vy * r10 + vz * r20, vx * r01 + vy * r11 + vz * r21,
             vx * r02 + vy * r12 + vz * r22, wx * r00 + wy * r10 + wz * r20,
             wx * r01 + wy * r11 + wz * r21, wx * r02 + wy * r12 + wz * r22])


def _wrench_to_base_floats(rows: list, f_T: list) -> np.ndarray:
    """``(R_BT f, R_BT tau)``, shape (6,), of a wrench ``(f, tau)`` (six floats) at T in T,
    ``rows`` R_BT (3 x 3 floats); equal to the matrix products to rounding."""
    (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
    fx, fy, fz, tx, ty, tz = f_T
    return np.array((r00 * fx + r01 * fy + r02 * fz, r10 * fx + r11 * fy + r12 * fz,
                     r20 * fx + r21 * fy + r22 * fz, r00 * tx + r01 * ty + r02 * tz,
                     r10 * tx + r11 * ty + r12 * tz, r20 * tx + r21 * ty + r22 * tz))


def _sums_finite(*vectors: list | None) -> bool:
    """Whether each list's Python float sum is finite (``None`` skipped): the verdicts of
    ndarray.sum unless entries near the float maximum overflow in one summation order and
    not in the other."""
    return all(u is None or math.isfinite(sum(u)) for u in vectors)


class FDCCFastCore(FDCCCore):
    """:class:`FDCCCore` with its cycle in Python floats (:meth:`step_floats`)."""

    def __init__(self, arm, config: FDCCConfig, time_step: float):
        super().__init__(arm, config, time_step)
        self._damp = float(config.velocity_damping)
        self._step = float(config.max_command_step)
        self._track = float(config.max_tracking_error)
        self._lower_l = self.q_lower.tolist()
        self._upper_l = self.q_upper.tolist()
        self._vmax_l = self.v_max.tolist()
        self._speed_limit = float(config.tcp_speed_limit)
        self._angular_limit = float(config.tcp_angular_speed_limit)
        self._w_min_l = self.wrench_min.tolist()
        self._w_max_l = self.wrench_max.tolist()
        self._D_c_l = self.compliant_damping.tolist()

    def step(self, x: np.ndarray, pose_desired, twist_desired, stiffness, damping,
             wrench_measured, q_measured, v_measured, pose_measured=None,
             twist_measured=None, autonomy: float = 1.0) -> np.ndarray:
        """:meth:`FDCCCore.step` by :meth:`step_floats`."""
        st = np.asarray(x, dtype=float).tolist()
        if pose_measured is not None:
            pose_measured = np.asarray(pose_measured, dtype=float)
            twist_measured = np.asarray(twist_measured, dtype=float)
        self.step_floats(st, pose_desired, twist_desired, stiffness, damping,
                         wrench_measured, q_measured, v_measured, pose_measured,
                         twist_measured, autonomy)
        return np.array(st)

    def step_floats(self, st: list, pose_desired, twist_desired, stiffness, damping,
                    wrench_measured, q_measured, v_measured, pose_measured=None,
                    twist_measured=None, autonomy: float = 1.0) -> None:
        """:meth:`FDCCCore.step` on the state as a list of floats, updated in place: the
        readable core's cycle (:meth:`FDCCCore._cycle`) on the list, with this class's
        arithmetic. The inputs are arrays, as the ports give them."""
        self._cycle(st, pose_desired, twist_desired, stiffness, damping, wrench_measured,
                    q_measured, v_measured, pose_measured, twist_measured, autonomy)

    def _usable_inputs(self, pose_desired, twist_desired, stiffness, damping,
                       wrench_measured, q_measured, v_measured, pose_measured,
                       twist_measured):
        """:meth:`FDCCCore._usable_inputs` with the inputs as lists of floats."""
        pl = pose_desired.tolist()
        td = twist_desired.tolist()
        kl = stiffness.tolist()
        dl = damping.tolist()
        wl = wrench_measured.tolist()
        qm = q_measured.tolist()
        pm = tm = None
        if pose_measured is not None:
            pm, tm = pose_measured.tolist(), twist_measured.tolist()
        qn = pl[3] * pl[3] + pl[4] * pl[4] + pl[5] * pl[5] + pl[6] * pl[6]
        if not (qn > 1e-12
                and _sums_finite(wl, pl, td, kl, dl, qm, v_measured.tolist(), pm, tm)):
            return None
        r = math.sqrt(qn)  # unit quaternion of the desired pose
        pd = [pl[0], pl[1], pl[2], pl[3] / r, pl[4] / r, pl[5] / r, pl[6] / r]
        return pd, td, kl, dl, wl, qm, pm, tm

    def _condition(self, st, w) -> tuple[int, bool]:
        """:meth:`FDCCCore._condition` on the list state and sample."""
        return self.conditioner.step_floats(st, w)

    def _initialize(self, st: list, q_measured: np.ndarray) -> None:
        """:meth:`FDCCCore.initialize` on the list state (the virtual arm and the command
        at the measured joints)."""
        qm = q_measured.tolist()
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

    def _measured_tcp(self, q_measured, v_measured, pm, tm):
        """:meth:`FDCCCore._measured_tcp` in floats: ``(p_BT, R_BT rows, V_BT)``."""
        if pm is None:  # forward kinematics at the measured joints
            arm = self.arm
            arm.set_positions(q_measured)
            p_BT, R_BT = arm.tcp_pose_floats(finite=True)  # q_measured is finite here
            return p_BT, R_BT, (arm.jacobian() @ v_measured).tolist()
        # the cell's measurement of the same (saves four Drake calls per cycle)
        px, py, pz, w, x, y, z = pm
        return [px, py, pz], to_rotation_rows(w, x, y, z), tm

    @staticmethod
    def _errors(pd, td, p_BT, R_BT, twist):
        """:meth:`FDCCCore._errors` in floats (:func:`_tcp_errors_floats`)."""
        return _tcp_errors_floats(pd, p_BT, R_BT, td, twist)

    def _world_damping(self, gamma: float) -> list | None:
        """:meth:`FDCCCore.world_damping` in floats, six floats or ``None``."""
        g = 0.0 if 0.0 > gamma else (1.0 if gamma > 1.0 else float(gamma))
        if not self.damps_compliant or g == 1.0:
            return None
        scale = 1.0 - g * g
        return [scale * d for d in self._D_c_l]

    @staticmethod
    def _twist_in_tcp(rows: list, tw: list) -> list:
        """``(R_BT^T v, R_BT^T omega)`` in floats, ``rows`` R_BT (3 x 3), six floats."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = rows
        vx, vy, vz, wx, wy, wz = tw
        return [vx * r00 + vy * r10 + vz * r20, vx * r01 + vy * r11 + vz * r21,
                vx * r02 + vy * r12 + vz * r22, wx * r00 + wy * r10 + wz * r20,
                wx * r01 + wy * r11 + wz * r21, wx * r02 + wy * r12 + wz * r22]

    def _impedance_wrench(self, e: list, de: list, kl: list, dl: list,
                          D_w: list | None, xdot: list | None) -> list:
        """:meth:`FDCCCore.impedance_wrench` in floats, six floats.

        ``min(max(max(K, 0) x~ + max(D, 0) dx~ - D_w xdot, w_min), w_max)`` (the safety
        clip), with the builtins written out: max(a, b) is (b if b > a else a), min(a, b)
        is (b if b < a else a), also for NaN and signed zeros."""
        w_imp = []
        if D_w is None:
            for k, ei, d, di, lo, hi in zip(kl, e, dl, de, self._w_min_l, self._w_max_l):
                w = (0.0 if 0.0 > k else k) * ei + (0.0 if 0.0 > d else d) * di
                w = lo if lo > w else w
                w_imp.append(hi if hi < w else w)
            return w_imp
        for k, ei, d, di, dw, v, lo, hi in zip(kl, e, dl, de, D_w, xdot, self._w_min_l,
                                              self._w_max_l):
            w = (0.0 if 0.0 > k else k) * ei + (0.0 if 0.0 > d else d) * di - dw * v
            w = lo if lo > w else w
            w_imp.append(hi if hi < w else w)
        return w_imp

    def _net_wrench(self, w_imp: list, h: list) -> list:
        """``f_net = s (h_imp + h)`` in floats (``s = 1``: the sum alone, the same bits)."""
        f_T = [a + b for a, b in zip(w_imp, h)]
        if self.error_scale != 1.0:
            scale = self.error_scale
            f_T = [a * scale for a in f_T]
        return f_T

    def _integrate_virtual_arm(self, q, v, f_net, R_BT, qm, q_command):
        """:meth:`FDCCCore.integrate_virtual_arm` on lists of floats: ``J`` and ``H_v`` of
        the virtual arm at ``q`` (Drake), the forward dynamics, the limits and the guards."""
        arm = self.arm
        arm.set_positions(np.array(q))
        J = arm.jacobian()
        H = arm.mass_matrix()
        q, v = self._integrate_floats(q, v, _wrench_to_base_floats(R_BT, f_net), J, H)
        return self._guard_floats(q, v, qm, q_command), v

    def _integrate_floats(self, q: list, v: list, f_B: np.ndarray, J: np.ndarray,
                          H: np.ndarray) -> tuple[list, list]:
        """The virtual arm's forward dynamics, one semi-implicit Euler step, on ``q`` and
        ``v`` (lists of six floats, updated in place and returned); ``J`` and ``H`` at
        ``q``."""
        h = self.time_step
        damp = self._damp
        lower, upper, vmax = self._lower_l, self._upper_l, self._vmax_l
        qdd = _solve(H, J.T @ f_B).tolist()  # q_ddot = H_v^-1 J^T f_net
        # the joint velocities v = min(max(damp (v + h q_ddot), -v_max), v_max) (builtins
        # written out), then (an option) the TCP's speed and turn rate by one factor,
        # then the positions: the readable core's order
        vs = []
        for i in range(6):
            vi = damp * (v[i] + h * qdd[i])
            vm = vmax[i]
            vi = -vm if -vm > vi else vi
            vs.append(vm if vm < vi else vi)
        if self._tcp_limited:
            scale = tcp_speed_scale(J.tolist(), vs, self._speed_limit,
                                    self._angular_limit)  # fmt: skip
            if scale < 1.0:
                vs = [vi * scale for vi in vs]
        for i in range(6):
            vi = vs[i]
            qi = q[i] + h * vi
            # Position limits (FZI applyJointLimits): stop the joint at its limit.
            if qi < lower[i]:
                qi = lower[i]
                vi = 0.0 if 0.0 > vi else vi  # max(vi, 0.0)
            elif qi > upper[i]:
                qi = upper[i]
                vi = 0.0 if 0.0 < vi else vi  # min(vi, 0.0)
            q[i] = qi
            v[i] = vi
        return q, v

    def _guard_floats(self, q: list, v: list, qm: list, q_prev: list) -> list:
        """The wind-up guard and the command step bound on ``q`` and ``v`` (``v`` updated
        in place); returns the positions (a new list when the step bound clipped them).

        The virtual arm may not run away from the measured one; then the command step per
        cycle is bounded, and the virtual arm follows the bounded command."""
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
            q = [min(max(qi, lo), hi) for qi, lo, hi in zip(q, self._lower_l, self._upper_l)]
        return q
