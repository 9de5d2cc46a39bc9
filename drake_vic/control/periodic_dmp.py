"""Periodic DMP with incremental learning: paper Sec. II-B (``ssec:pDMP``).

A position DMP (``eq:singledmp``, 3 coordinates) and a quaternion DMP
(``eq:quaterniondmp``, the paper's reference abu2021periodic: Abu-Dakka, Saveriano,
Kyrki 2021, periodic DMP for quaternion trajectories) share one
phase ``phi`` with ``dphi/dt = Omega = 2 pi / T_d`` (design notes: ``Omega`` is the
angular frequency, so ``phi`` covers ``2 pi`` per period). Their forcing terms are
normalised sums of ``N`` periodic Gaussian kernels (the kernel equations after
``eq:singledmp``),

    f(phi) = sum_i Psi_i(phi) w_i / sum_i Psi_i(phi),
    Psi_i(phi) = exp(h_i (cos(phi - c_i) - 1)),  c_i = 2 pi i / N,  h_i = 2.5 N,

one weight vector per degree of freedom (``x, y, z`` and the three components of the
quaternion forcing term, uncoupled as the paper says), learned on line by the per-kernel
recursive least squares of ``eq:dmpupdate`` with forgetting factor ``lambda`` and the
learning factor ``zeta``.

The goal ``g`` is the initial pose (paper Sec. III-A): with no weights learned the DMP sits
at rest at ``g``, so the robot does not move.

Quaternion DMP, with the design-note correction of the spring term::

    d(eta)/dt = Omega (alpha_z (beta_z 2 Log(g * conj(q)) - eta) + f_q(phi))
    dq/dt     = Omega / 2 eta * q

where ``eta = omega / Omega`` and ``omega`` is the angular velocity in the base frame
(``dq/dt = 1/2 omega * q``). Differentiating ``eta_d = omega_d / Omega`` along a
demonstration and solving the first line for ``f`` gives the target the RLS learns,

    f_d = d(omega_d)/dt / Omega^2 - alpha_z (beta_z 2 Log(g * conj(q_d)) - omega_d / Omega),

the exact analogue of the position target
``f_d = ddot y_d / Omega^2 - alpha (beta (g - y_d) - dot y_d / Omega)``: with ``f = f_d``
along the demonstration, the demonstration is a solution of the DMP, and the DMP
(critically damped for ``beta = alpha / 4``) converges to it.

**Demonstration derivatives.** ``pose_measured`` is passed through a second-order,
critically damped state-variable filter (SVF) with natural frequency
``omega_f = 2 pi filter_cutoff_hz``::

    ddot x_hat = omega_f^2 (x - x_hat) - 2 omega_f dot x_hat

(transfer function ``omega_f^2 / (s + omega_f)^2`` from ``x`` to ``x_hat``), integrated
with semi-implicit Euler at the control period. Its states are the filtered position,
its velocity and acceleration. For the orientation the same filter runs on the manifold:
the error is the rotation vector ``2 Log(q * conj(q_hat))`` (base frame), the filtered
quaternion is integrated as ``q_hat <- Exp(dt omega_hat / 2) * q_hat``, so ``omega_hat``
is exactly ``2 Log(q_hat_{k+1} * conj(q_hat_k)) / dt``, the finite-difference angular
velocity of consecutive filtered samples. The measured quaternion's sign is kept
continuous (flipped to the hemisphere of the previous sample, ``quat_same_hemisphere``),
because with the tool pointing down ``q_w ~ 0`` and the sign of the measured quaternion
is arbitrary.

**Filter lag.** Using the *filtered* pose (not the raw one) in ``f_d`` makes pose,
velocity and acceleration consistent: all three are the demonstration delayed by about
the filter's group delay ``2 / omega_f`` (32 ms at 10 Hz) and attenuated by
``1 / (1 + (Omega / omega_f)^2)`` at the task frequency (0.25 % for a 2 s period). The
position term dominates ``f_d`` (``alpha beta = 576``), and after a semi-implicit Euler
step the filtered position lags the sample just fed by ``tau = 2 / omega_f - dt``
(measured 29.8 ms at 10 Hz, 2 ms). With ``compensate_filter_lag`` each sample is
therefore learned at the phase it was demonstrated at, ``phi - Omega tau``; otherwise the
learned motion is ``tau`` late (0.094 rad of phase at 2 s).

**Integration.** Semi-implicit (symplectic) Euler at ``time_step / integration_substeps``:
``z += h (...)`` then ``y += h z`` with ``h = Omega dt``; the quaternion is advanced on
the manifold, ``q <- Exp(h eta / 2) * q``, and renormalised, so it stays unit norm.
``phi`` integrates ``Omega``, so a change of the period changes the speed only: the
state, and so the desired pose, is continuous.

**Guard rails.** A non-finite ``pose_measured`` (or a zero quaternion) leaves the filter,
the weights and the covariances unchanged; a non-finite ``learning_factor`` leaves the
weights and covariances unchanged (``zeta`` is clipped to [0, 1] otherwise); a
non-finite or non-positive ``period`` keeps the last valid ``Omega``, and a positive
period is clipped to ``[min_period, max_period]``. The DMP itself never reads the
measurement, so its outputs stay finite whatever the inputs.

**Accuracy with the paper's parameters** (5 cm circle + 10 deg rotation, ``zeta = 1``,
true period, after 6 periods; ``tests/test_periodic_dmp.py``): 1.8 / 2.1 / 3.5 / 5.2 mm
and 0.34 / 0.42 / 0.70 / 1.0 deg for periods of 1 / 2 / 4 / 8 s. Two causes, both of the
paper's scheme rather than of the integration (Euler sub-steps change < 0.02 mm): the
kernels smooth the motion (first harmonic times ``(I_1(h) / I_0(h))^2 = 0.984`` for
``h = 62.5``), and the forgetting RLS learns each kernel mostly from the samples already
seen in the current pass once the memory ``dt / (1 - lambda) = 2 s`` is shorter than the
period, so the learned motion lags (10 ms at 2 s, 40 ms at 4 s); ``lambda = 0.9999``
gives 1.2 mm at 4 s. The twist ripples at harmonics ``N - 1`` and ``N + 1`` of the task
(kernel spacing), 10-15 % of the speed amplitude, while the pose ripple is 0.14 mm.

The maths is in Drake-free functions and :class:`PeriodicDMPCore`; :class:`PeriodicDMP`
is a thin Drake ``LeafSystem`` over it.
"""

import math
from dataclasses import dataclass

import numpy as np

from drake_vic.config_util import (
    ConfigError,
    require_in_range,
    require_positive,
)
from drake_vic.control.pose_math import check_unit_quaternion

__all__ = [  # noqa: F822 (PeriodicDMP is defined lazily by the module __getattr__)
    "DMPConfig",
    "PeriodicDMP",
    "PeriodicDMPCore",
    "dmp_integrate",
    "filter_step",
    "forcing_target",
    "forcing_term",
    "goal_error",
    "periodic_kernels",
    "rls_update",
]

_TWO_PI = 2.0 * math.pi


@dataclass
class DMPConfig:
    """Parameters of :class:`PeriodicDMP`; defaults are the paper's Sec. III-A values."""

    alpha: float = 48.0  # alpha, eq:singledmp, position DMP damping gain [-]
    beta: float = 12.0  # beta, eq:singledmp, position DMP spring gain [-]
    alpha_z: float = 48.0  # alpha_z, eq:quaterniondmp, quaternion DMP damping gain [-]
    beta_z: float = 12.0  # beta_z, eq:quaterniondmp, quaternion DMP spring gain [-]
    num_kernels: int = 25  # N, number of periodic Gaussian kernels [-]
    # h_i = kernel_width_factor * N, kernel width (design notes; authors' library default) [-]
    kernel_width_factor: float = 2.5
    forgetting_factor: float = 0.999  # lambda, eq:dmpupdate, in (0, 1] [-]
    initial_covariance: float = 1.0  # P_i(0), eq:dmpupdate [-]
    # omega_f / (2 pi), natural frequency of the critically damped demonstration filter [Hz]
    filter_cutoff_hz: float = 10.0
    # learn each sample at phi - Omega tau, tau the filter's group delay (module docstring)
    compensate_filter_lag: bool = True
    min_period: float = 0.5  # smallest accepted T_d; shorter inputs are clipped [s]
    max_period: float = 60.0  # largest accepted T_d; longer inputs are clipped [s]
    integration_substeps: int = 1  # Euler sub-steps of the DMP per control period [-]

    def validate(self) -> None:
        """Raise :class:`ConfigError` naming the field when a value is out of range."""
        for name in ("alpha", "beta", "alpha_z", "beta_z"):
            require_positive(name, getattr(self, name))
        if not isinstance(self.num_kernels, int) or self.num_kernels < 1:
            raise ConfigError(
                f"num_kernels = {self.num_kernels!r}: expected an integer >= 1 "
                "(an empty basis cannot learn)"
            )
        require_positive("kernel_width_factor", self.kernel_width_factor)
        require_in_range("forgetting_factor", self.forgetting_factor, 0.0, 1.0, low_open=True)
        require_positive("initial_covariance", self.initial_covariance)
        require_positive("filter_cutoff_hz", self.filter_cutoff_hz)
        if not isinstance(self.compensate_filter_lag, bool):
            raise ConfigError(
                f"compensate_filter_lag = {self.compensate_filter_lag!r}: expected a bool"
            )
        require_positive("min_period", self.min_period)
        require_positive("max_period", self.max_period)
        if self.max_period < self.min_period:
            raise ConfigError(
                f"max_period = {self.max_period} < min_period = {self.min_period}: "
                "expected min_period <= max_period"
            )
        if not isinstance(self.integration_substeps, int) or self.integration_substeps < 1:
            raise ConfigError(
                f"integration_substeps = {self.integration_substeps!r}: expected an integer >= 1"
            )


# ---------------------------------------------------------------------------------------
# Pure functions (the maths, Drake-free)
# ---------------------------------------------------------------------------------------


def periodic_kernels(
    phi: float, centers: np.ndarray, widths: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """Kernels ``Psi_i(phi) = exp(h_i (cos(phi - c_i) - 1))``, shape (N,).

    ``centers`` and ``widths`` have shape (N,); ``out`` (shape (N,)) is written if given.
    """
    if out is None:
        out = np.empty_like(centers)
    np.subtract(phi, centers, out=out)
    np.cos(out, out=out)
    out -= 1.0
    out *= widths
    return np.exp(out, out=out)


def forcing_term(weights: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``f = W Psi / sum(Psi)``; ``weights`` shape (D, N), ``psi`` shape (N,); returns (D,)."""
    return (weights @ psi) * (1.0 / float(psi.sum()))


def rls_update(
    weights: np.ndarray,
    covariance: np.ndarray,
    psi: np.ndarray,
    target: np.ndarray,
    learning_factor: float,
    forgetting_factor: float,
) -> None:
    """One step of the per-kernel RLS of ``eq:dmpupdate``, in place, vectorised over kernels.

    ``weights`` and ``covariance`` have shape (D, N) (one row per degree of freedom),
    ``psi`` shape (N,), ``target`` (``f_d``) shape (D,). The covariance update
    ``P <- (P - P^2 / (lambda / Psi + P)) / lambda`` is evaluated in the algebraically
    equal form ``P <- P / (lambda + Psi P)``, which has no cancellation and no division
    by ``Psi`` (an inactive kernel, ``Psi -> 0``, just forgets: ``P <- P / lambda``).
    Then ``w <- w + zeta Psi P (f_d - w)`` (``e = f_d - w_i`` of ``eq:dmpupdate``), with
    ``0 <= Psi P < 1`` after the update, so a step never overshoots the target. The
    covariance is updated whatever ``zeta`` (as in the paper); ``zeta = 0`` leaves the
    weights exactly unchanged.
    """
    covariance /= forgetting_factor + psi * covariance
    if learning_factor > 0.0:
        gain = (learning_factor * psi) * covariance
        weights += gain * (target[:, None] - weights)


def forcing_target(
    goal_error: np.ndarray,
    velocity: np.ndarray,
    acceleration: np.ndarray,
    omega: float,
    alpha,
    beta,
) -> np.ndarray:
    """Forcing target ``f_d = a / Omega^2 - alpha (beta e_g - v / Omega)``, shape (D,).

    Position (the equation after the kernels of ``eq:singledmp``): ``e_g = g - y_d``,
    ``v = dy_d/dt``, ``a = d^2 y_d/dt^2``. Orientation (``eq:quaterniondmp``, module
    docstring): ``e_g = 2 Log(g * conj(q_d))``, ``v = omega_d``, ``a = d omega_d/dt``
    (base frame). ``alpha``, ``beta`` are scalars or arrays of shape (D,); all other
    arrays have shape (D,), translation first when D = 6.
    """
    inv = 1.0 / omega
    return acceleration * (inv * inv) - alpha * (beta * goal_error - velocity * inv)


def goal_error(
    goal_position: np.ndarray,
    goal_quaternion: np.ndarray,
    position: np.ndarray,
    quaternion: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """``(g_p - p, 2 Log(g_q * conj(q)))``, shape (6,), base frame [m, rad].

    The rotation part is the shortest rotation (the product is taken with ``w >= 0``), as
    the spring term of the quaternion DMP (design-note correction of ``eq:quaterniondmp``).
    """
    if out is None:
        out = np.empty(6)
    np.subtract(goal_position, position, out=out[:3])
    _rotvec_into(goal_quaternion, quaternion, out)
    return out


def filter_step(
    position: np.ndarray,
    quaternion: np.ndarray,
    twist: np.ndarray,
    measured_position: np.ndarray,
    measured_quaternion: np.ndarray,
    omega_f: float,
    dt: float,
    error: np.ndarray | None = None,
) -> np.ndarray:
    """One step of the critically damped demonstration SVF, in place; returns ``a``, (6,).

    Translation: ``a = omega_f^2 (p_meas - p) - 2 omega_f v``; rotation: the same with the
    error ``2 Log(q_meas * conj(q))`` (base frame, shortest rotation). Semi-implicit Euler:
    ``twist += dt a``, ``p += dt v``, ``q <- Exp(dt omega / 2) * q`` (renormalised), so
    ``omega = 2 Log(q_{k+1} * conj(q_k)) / dt`` is the finite-difference angular velocity
    of consecutive filtered samples. ``position`` (3,), ``quaternion`` (4,) and ``twist``
    (6,) = ``(v, omega)`` [m/s, rad/s] are the filter state; ``error`` (6,) a work buffer.
    """
    # Written in floats (numpy's per-call cost dominates on 6-vectors), with the operations
    # of the array form in the same order, so the results are bitwise the same.
    px, py, pz = position.tolist()
    mx, my, mz = measured_position.tolist()
    rx, ry, rz = _rotvec(measured_quaternion, quaternion)  # 2 Log(q_meas * conj(q))
    k2 = omega_f * omega_f
    k1 = 2.0 * omega_f
    vx, vy, vz, wx, wy, wz = twist.tolist()
    a = (k2 * (mx - px) - k1 * vx, k2 * (my - py) - k1 * vy, k2 * (mz - pz) - k1 * vz,
         k2 * rx - k1 * wx, k2 * ry - k1 * wy, k2 * rz - k1 * wz)  # fmt: skip
    vx, vy, vz = vx + dt * a[0], vy + dt * a[1], vz + dt * a[2]  # twist += dt a
    wx, wy, wz = wx + dt * a[3], wy + dt * a[4], wz + dt * a[5]
    twist[:] = (vx, vy, vz, wx, wy, wz)
    position[:] = (px + dt * vx, py + dt * vy, pz + dt * vz)
    _rotate_in_place(quaternion, dt * wx, dt * wy, dt * wz)
    if error is not None:
        error[:] = (mx - px, my - py, mz - pz, rx, ry, rz)
    return np.array(a)


def dmp_integrate(
    position: np.ndarray,
    quaternion: np.ndarray,
    scaled_twist: np.ndarray,
    forcing: np.ndarray,
    goal_position: np.ndarray,
    goal_quaternion: np.ndarray,
    h: float,
    alpha,
    alpha_beta,
    error: np.ndarray | None = None,
) -> None:
    """One semi-implicit Euler step of ``eq:singledmp`` + ``eq:quaterniondmp``, in place.

    ``scaled_twist`` (6,) = ``(z, eta)``, ``forcing`` (6,) = ``f(phi)``, ``h = Omega dt``::

        (z, eta) += h (alpha (beta e_g - (z, eta)) + f),  e_g = goal_error(g, (y, q))
        y += h z,   q <- Exp(h eta / 2) * q   (renormalised, so |q| = 1 to rounding)

    ``alpha`` and ``alpha_beta`` (= alpha beta) are scalars or arrays of shape (6,)
    (``alpha``, ``alpha_z``); ``error`` (6,) is a work buffer.
    """
    # Written in floats, with the operations of the array form in its order (bitwise the
    # same results): (z, eta)_i += ((alpha beta)_i e_g,i - alpha_i (z, eta)_i + f_i) h.
    yx, yy, yz = position.tolist()
    gx, gy, gz = goal_position.tolist()
    rx, ry, rz = _rotvec(goal_quaternion, quaternion)  # 2 Log(g * conj(q))
    a0, a1, a2, a3, a4, a5 = _six(alpha)
    b0, b1, b2, b3, b4, b5 = _six(alpha_beta)
    z0, z1, z2, z3, z4, z5 = scaled_twist.tolist()
    f0, f1, f2, f3, f4, f5 = forcing.tolist()
    z0 += (b0 * (gx - yx) - a0 * z0 + f0) * h
    z1 += (b1 * (gy - yy) - a1 * z1 + f1) * h
    z2 += (b2 * (gz - yz) - a2 * z2 + f2) * h
    z3 += (b3 * rx - a3 * z3 + f3) * h
    z4 += (b4 * ry - a4 * z4 + f4) * h
    z5 += (b5 * rz - a5 * z5 + f5) * h
    if error is not None:
        error[:] = (gx - yx, gy - yy, gz - yz, rx, ry, rz)
    scaled_twist[:] = (z0, z1, z2, z3, z4, z5)
    position[:] = (yx + h * z0, yy + h * z1, yz + h * z2)
    _rotate_in_place(quaternion, h * z3, h * z4, h * z5)


def _six(value) -> list[float]:
    """A gain given as a scalar or as shape (6,), as six floats."""
    if isinstance(value, np.ndarray) and value.shape == (6,):
        return value.tolist()
    if isinstance(value, (int, float)):
        return [float(value)] * 6
    return np.broadcast_to(np.asarray(value, dtype=float), (6,)).tolist()


# Private quaternion helpers on floats: the per-cycle path avoids small-array allocations.


def _rotvec_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """``out[3:6] = 2 Log(a * conj(b))``, the shortest rotation from ``b`` to ``a``."""
    out[3:6] = _rotvec(a, b)


def _rotvec(a: np.ndarray, b: np.ndarray) -> tuple[float, float, float]:
    """``2 Log(a * conj(b))`` as three floats, the shortest rotation from ``b`` to ``a``."""
    return _rotvec_f(*a.tolist(), *b.tolist())


def _rotvec_f(aw, ax, ay, az, bw, bx, by, bz) -> tuple[float, float, float]:
    """:func:`_rotvec` of the quaternions ``a = (aw, ax, ay, az)``, ``b`` given as floats."""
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


def _rotate_in_place(q: np.ndarray, rx: float, ry: float, rz: float) -> None:
    """``q <- Exp(r / 2) * q`` for the base-frame rotation vector ``r``, renormalised."""
    q[:] = _rotate_f(*q.tolist(), rx, ry, rz)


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


# ---------------------------------------------------------------------------------------
# The core: state layout and one control cycle
# ---------------------------------------------------------------------------------------


class PeriodicDMPCore:
    """Drake-free periodic DMP: the state layout and one control cycle (:meth:`step`).

    The whole state is one flat vector (so the LeafSystem keeps it as one discrete state
    group and a simulation can be saved and resumed); :attr:`slices` names its parts:

    ===========================  =====  ================================================
    part                         size   meaning
    ===========================  =====  ================================================
    ``phase``                    1      ``phi`` in [0, 2 pi) [rad]
    ``omega``                    1      last valid ``Omega = 2 pi / T_d`` [rad/s]
    ``y``                        3      DMP position, base frame [m]
    ``q``                        4      DMP orientation (w, x, y, z), base frame
    ``z``                        3      scaled velocity, ``dy/dt = Omega z`` [m]
    ``eta``                      3      ``omega_B / Omega``, base frame [rad]
    ``weights``                  6 N    ``w``, rows ``x, y, z, r_x, r_y, r_z``, row-major
    ``covariance``               6 N    ``P`` of ``eq:dmpupdate``, same rows
    ``filter_position``          3      SVF position ``p_hat``, base frame [m]
    ``filter_quaternion``        4      SVF orientation ``q_hat``
    ``filter_velocity``          3      SVF velocity, base frame [m/s]
    ``filter_angular_velocity``  3      SVF angular velocity, base frame [rad/s]
    ``previous_quaternion``      4      last measured quaternion, sign-continuous from g
    ``filter_initialized``       1      1.0 once the first valid sample has been seen
    ===========================  =====  ================================================

    ``slices["pose"]`` (``y, q``), ``slices["scaled_twist"]`` (``z, eta``) and
    ``slices["filter_twist"]`` (the two filter velocities) span adjacent parts.

    Args:
        initial_pose: shape (7,), ``(p, q_wxyz)`` in the base frame: the DMP's start and
            its goal ``g`` (paper Sec. III-A).
        config: the parameters; ``config.validate()`` is called.
        time_step: control period ``dt`` [s].
        initial_period: ``T_d`` used until the first valid ``period`` sample [s].
    """

    def __init__(
        self,
        *,
        initial_pose,
        config: DMPConfig | None = None,
        time_step: float = 0.002,
        initial_period: float = 4.0,
    ) -> None:
        config = DMPConfig() if config is None else config
        config.validate()
        pose = np.asarray(initial_pose, dtype=float)
        if pose.shape != (7,) or not np.all(np.isfinite(pose)):
            raise ValueError(
                f"initial_pose: expected 7 finite numbers (p_xyz, q_wxyz), got {pose.tolist()}"
            )
        check_unit_quaternion(pose[3:7], "initial_pose")
        if not (
            isinstance(time_step, (int, float)) and math.isfinite(time_step) and time_step > 0.0
        ):
            raise ValueError(f"time_step = {time_step!r}: expected a finite number > 0 [s]")
        if not (math.isfinite(initial_period) and initial_period > 0.0):
            raise ValueError(f"initial_period = {initial_period!r}: expected a finite number > 0")
        self.config = config
        self.time_step = float(time_step)
        self.initial_period = float(min(max(initial_period, config.min_period), config.max_period))
        self.goal_position = pose[:3].copy()
        self.goal_quaternion = pose[3:7] / np.linalg.norm(pose[3:7])
        n = config.num_kernels
        self.num_kernels = n
        self.centers = _TWO_PI * np.arange(n) / n  # c_i evenly on [0, 2 pi)
        self.widths = np.full(n, config.kernel_width_factor * n)  # h_i
        self.omega_filter = _TWO_PI * config.filter_cutoff_hz
        # Delay of the filtered position after a step behind the sample just fed: the group
        # delay 2 / omega_f of omega_f^2 / (s + omega_f)^2 minus one sample, because the
        # semi-implicit Euler position update already uses the new velocity (measured:
        # 29.8 ms at 10 Hz, 2 ms; velocity 30.8 ms, acceleration 31.8 ms). The position
        # term dominates f_d (alpha beta = 576), so this is the delay to compensate.
        self.filter_delay = (
            2.0 / self.omega_filter - self.time_step if config.compensate_filter_lag else 0.0
        )
        # Per-degree-of-freedom gains, translation first.
        self._alpha6 = np.array([config.alpha] * 3 + [config.alpha_z] * 3)
        self._beta6 = np.array([config.beta] * 3 + [config.beta_z] * 3)
        self._alpha_beta6 = self._alpha6 * self._beta6
        self._check_stability()

        sizes = [
            ("phase", 1), ("omega", 1), ("y", 3), ("q", 4), ("z", 3), ("eta", 3),
            ("weights", 6 * n), ("covariance", 6 * n),
            ("filter_position", 3), ("filter_quaternion", 4), ("filter_velocity", 3),
            ("filter_angular_velocity", 3), ("previous_quaternion", 4),
            ("filter_initialized", 1),
        ]  # fmt: skip
        self.slices: dict[str, slice] = {}
        start = 0
        for name, size in sizes:
            self.slices[name] = slice(start, start + size)
            start += size
        s = self.slices
        s["pose"] = slice(s["y"].start, s["q"].stop)
        s["scaled_twist"] = slice(s["z"].start, s["eta"].stop)
        s["filter_twist"] = slice(s["filter_velocity"].start, s["filter_angular_velocity"].stop)
        self.state_size = start
        self._i_phase = s["phase"].start
        self._i_omega = s["omega"].start
        # Preallocated work buffers (non-semantic).
        self._psi = np.empty(n)
        # The per-cycle path of step: the state's head (phase .. eta) and tail (the filter
        # and the previous quaternion) are read and written as float lists, the weights and
        # covariances as (6, N) views. Constants as floats or as arrays of the operands'
        # shape (numpy's scalar and broadcast operands cost more than equal shapes); like the
        # gains above they are taken from the config and the goal at construction.
        assert s["eta"].stop == s["weights"].start and s["filter_position"].start == (
            s["covariance"].stop) and s["filter_initialized"].stop == start  # fmt: skip
        self._head = s["weights"].start
        self._tail = s["filter_position"].start
        self._w_slice = s["weights"]
        self._p_slice = s["covariance"]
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
        self._goal7 = (*self.goal_position.tolist(), *self.goal_quaternion.tolist())
        self._alpha6_f = self._alpha6.tolist()
        self._beta6_f = self._beta6.tolist()
        self._alpha_beta6_f = self._alpha_beta6.tolist()
        self._filter_gains = (self.omega_filter * self.omega_filter, 2.0 * self.omega_filter)

    def _check_stability(self) -> None:
        """Raise if semi-implicit Euler of the DMP or the filter is unstable at ``time_step``."""
        c = self.config
        h = (_TWO_PI / c.min_period) * self.time_step / c.integration_substeps
        for a, b, names in (
            (c.alpha, c.beta, "alpha, beta"),
            (c.alpha_z, c.beta_z, "alpha_z, beta_z"),
        ):
            # (z, y) map of one sub-step with g = 0, f = 0.
            m = np.array([[1.0 - h * a, -h * a * b], [h * (1.0 - h * a), 1.0 - h * h * a * b]])
            if np.max(np.abs(np.linalg.eigvals(m))) >= 1.0:
                raise ConfigError(
                    f"min_period = {c.min_period} s with {names} = ({a}, {b}), time_step = "
                    f"{self.time_step} s and integration_substeps = {c.integration_substeps}: "
                    "the Euler integration of the DMP is unstable; raise min_period or "
                    "integration_substeps"
                )
        wf = self.omega_filter * self.time_step
        if wf > 0.5:
            raise ConfigError(
                f"filter_cutoff_hz = {c.filter_cutoff_hz}: expected 2 pi filter_cutoff_hz "
                f"time_step <= 0.5 (time_step = {self.time_step} s)"
            )

    # -- state -----------------------------------------------------------------------

    def initial_state(self) -> np.ndarray:
        """State at rest at the goal, zero weights, ``P = P(0)``; shape (state_size,)."""
        x = np.zeros(self.state_size)
        s = self.slices
        x[s["omega"]] = _TWO_PI / self.initial_period
        x[s["y"]] = self.goal_position
        x[s["q"]] = self.goal_quaternion
        x[s["covariance"]] = self.config.initial_covariance
        x[s["filter_position"]] = self.goal_position
        x[s["filter_quaternion"]] = self.goal_quaternion
        x[s["previous_quaternion"]] = self.goal_quaternion
        return x

    def pose_desired(self, x: np.ndarray) -> np.ndarray:
        """``(y, q)`` of state ``x``, shape (7,), base frame."""
        return x[self.slices["pose"]].copy()

    def twist_desired(self, x: np.ndarray) -> np.ndarray:
        """``Omega (z, eta)`` = ``(v, omega)`` of state ``x``, shape (6,), base frame."""
        return x[self._i_omega] * x[self.slices["scaled_twist"]]

    def phase(self, x: np.ndarray) -> float:
        """``phi`` of state ``x`` [rad]."""
        return float(x[self._i_phase])

    def weights(self, x: np.ndarray) -> np.ndarray:
        """Forcing weights of state ``x``, shape (6, N) (a copy)."""
        return x[self.slices["weights"]].reshape(6, self.num_kernels).copy()

    def covariance(self, x: np.ndarray) -> np.ndarray:
        """RLS covariances of state ``x``, shape (6, N) (a copy)."""
        return x[self.slices["covariance"]].reshape(6, self.num_kernels).copy()

    def demonstration_twist(self, x: np.ndarray) -> np.ndarray:
        """Filtered demonstration twist ``(v_hat, omega_hat)``, shape (6,), base frame."""
        return x[self.slices["filter_twist"]].copy()

    def forcing(self, x: np.ndarray, phi: float | None = None) -> np.ndarray:
        """Learned forcing term ``f(phi)``, shape (6,), at ``phi`` (default: the state's)."""
        phi = self.phase(x) if phi is None else phi
        psi = periodic_kernels(phi, self.centers, self.widths)
        return forcing_term(x[self.slices["weights"]].reshape(6, self.num_kernels), psi)

    # -- one control cycle -----------------------------------------------------------

    def step(
        self,
        x: np.ndarray,
        pose_measured: np.ndarray,
        learning_factor: float,
        period: float,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """State after one control period, shape (state_size,).

        Order: update ``Omega`` from ``period``; filter ``pose_measured``; one RLS step
        (``eq:dmpupdate``) at the lag-compensated phase; integrate the DMP
        (``eq:singledmp``, ``eq:quaterniondmp``) with the new weights from ``phi``.
        ``out`` (shape (state_size,), may be ``x`` itself) is written and returned if
        given; otherwise ``x`` is left unchanged and a new array is returned.

        The per-cycle path: the maths of :func:`filter_step`, :func:`goal_error`,
        :func:`forcing_target`, :func:`rls_update`, :func:`forcing_term` and
        :func:`dmp_integrate` with the same float operations in the same order (bitwise
        the same results, tested), in Python floats on the 3/4/6-vectors, and the two
        kernel vectors of a cycle evaluated as one (2, N) array.
        """
        c = self.config
        if out is None:
            out = x.copy()
        elif out is not x:
            out[:] = x
        n = self.num_kernels
        head, tail = self._head, self._tail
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
        gx, gy, gz, gw, gqx, gqy, gqz = self._goal7
        if pose_ok:
            inv = 1.0 / qn
            mw, mx, my, mz = mw * inv, mx * inv, my * inv, mz * inv
            # filter position, quaternion, velocity, angular velocity; previous quaternion
            (hx, hy, hz, hw, hqx, hqy, hqz, vx, vy, vz, wx, wy, wz,
             rw, rx, ry, rz, initialized) = out[tail:].tolist()  # fmt: skip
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
            out[tail:] = (hx, hy, hz, hw, hqx, hqy, hqz, vx, vy, vz, wx, wy, wz,
                          mw, mx, my, mz, initialized)  # fmt: skip
            zeta = float(learning_factor)
            if math.isfinite(zeta):
                learn = True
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
            phi += h
        out[:head] = (math.fmod(phi, _TWO_PI), omega, yx, yy, yz, qw, qx, qy, qz,
                      z0, z1, z2, z3, z4, z5)  # fmt: skip
        return out


# ---------------------------------------------------------------------------------------
# The Drake system
# ---------------------------------------------------------------------------------------


def _define_periodic_dmp():
    """Define :class:`PeriodicDMP`; pydrake is imported here, not when the core is used."""
    from pydrake.systems.framework import BasicVector, LeafSystem

    class PeriodicDMP(LeafSystem):
        """Incrementally learned periodic DMP for the TCP pose (paper Sec. II-B).

        .. pydrake_system::

            name: PeriodicDMP
            input_ports:
            - pose_measured
            - learning_factor
            - period
            output_ports:
            - pose_desired
            - twist_desired
            - phase
            - forcing_weights
            - demonstration_twist

        Input ports:

        - ``pose_measured`` (7): measured TCP pose ``(p [m], q_wxyz)`` in the base frame: the
          demonstration the DMP learns from.
        - ``learning_factor`` (1): ``zeta`` in [0, 1] weighting the RLS update of
          ``eq:dmpupdate``; 0 freezes the weights.
        - ``period`` (1): task period ``T_d`` [s]; ``Omega = 2 pi / T_d``.

        Output ports (all computed from the discrete state only, no direct feedthrough):

        - ``pose_desired`` (7): DMP pose ``(p [m], q_wxyz)`` in the base frame, unit quaternion.
        - ``twist_desired`` (6): DMP twist ``(v [m/s], omega [rad/s])`` in the base frame.
        - ``phase`` (1): ``phi`` in [0, 2 pi) [rad].
        - ``forcing_weights`` (6 N): the weights, rows ``x, y, z, r_x, r_y, r_z`` flattened
          row-major (for analysis).
        - ``demonstration_twist`` (6): the filtered demonstration twist ``(v, omega)``, base
          frame [m/s, rad/s] (for analysis).

        The state is one discrete state vector laid out as :class:`PeriodicDMPCore` documents,
        updated every ``time_step`` by :meth:`PeriodicDMPCore.step`. The core object (config,
        kernel centres, work buffers) is a non-semantic Python attribute.

        Args:
            initial_pose: shape (7,), start and goal ``g`` of the DMP (paper Sec. III-A).
            config: :class:`DMPConfig` (validated).
            time_step: control period [s].
            initial_period: ``T_d`` until the first valid ``period`` sample [s].
        """

        def __init__(
            self,
            *,
            initial_pose,
            config: DMPConfig | None = None,
            time_step: float = 0.002,
            initial_period: float = 4.0,
        ) -> None:
            super().__init__()
            self._core = PeriodicDMPCore(
                initial_pose=initial_pose,
                config=config,
                time_step=time_step,
                initial_period=initial_period,
            )
            core = self._core
            self._pose_input = self.DeclareVectorInputPort("pose_measured", 7)
            self._learning_factor_input = self.DeclareVectorInputPort("learning_factor", 1)
            self._period_input = self.DeclareVectorInputPort("period", 1)
            # the ports' bound Eval methods, looked up once (the update runs every cycle)
            self._eval_inputs = tuple(port.Eval for port in (
                self._pose_input, self._learning_factor_input, self._period_input))  # fmt: skip
            self._state_index = self.DeclareDiscreteState(BasicVector(core.initial_state()))
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=core.time_step, offset_sec=0.0, update=self._update
            )
            s = core.slices
            ticket = {self.xd_ticket()}
            self._pose_output = self.DeclareVectorOutputPort(
                "pose_desired",
                7,
                self._make_copy(s["pose"].start, s["pose"].stop),
                prerequisites_of_calc=ticket,
            )
            self._twist_output = self.DeclareVectorOutputPort(
                "twist_desired", 6, self._calc_twist, prerequisites_of_calc=ticket
            )
            self._phase_output = self.DeclareVectorOutputPort(
                "phase",
                1,
                self._make_copy(s["phase"].start, s["phase"].stop),
                prerequisites_of_calc=ticket,
            )
            self._weights_output = self.DeclareVectorOutputPort(
                "forcing_weights",
                6 * core.num_kernels,
                self._make_copy(s["weights"].start, s["weights"].stop),
                prerequisites_of_calc=ticket,
            )
            self._demo_twist_output = self.DeclareVectorOutputPort(
                "demonstration_twist", 6, self._calc_demo_twist, prerequisites_of_calc=ticket
            )

        @property
        def core(self) -> PeriodicDMPCore:
            """The Drake-free core this system steps."""
            return self._core

        def _update(self, context, discrete_state) -> None:
            """Advance the state by one control period with :meth:`PeriodicDMPCore.step`."""
            # Drake hands the update the current state in ``discrete_state``: step it in place.
            x = discrete_state.get_mutable_value(self._state_index)
            pose, learning_factor, period = self._eval_inputs
            self._core.step(
                x, pose(context), learning_factor(context)[0], period(context)[0], out=x
            )

        def _make_copy(self, start: int, stop: int):
            """An output callback copying ``state[start:stop]``."""
            index = self._state_index

            def calc(context, output) -> None:
                output.SetFromVector(context.get_discrete_state(index).get_value()[start:stop])

            return calc

        def _calc_twist(self, context, output) -> None:
            """``twist_desired`` from the state."""
            x = context.get_discrete_state(self._state_index).get_value()
            output.SetFromVector(self._core.twist_desired(x))

        def _calc_demo_twist(self, context, output) -> None:
            """``demonstration_twist`` from the state."""
            x = context.get_discrete_state(self._state_index).get_value()
            output.SetFromVector(self._core.demonstration_twist(x))

    PeriodicDMP.__module__ = __name__
    PeriodicDMP.__qualname__ = "PeriodicDMP"
    return PeriodicDMP


def __getattr__(name: str):
    # PEP 562: the LeafSystem is defined on first use, so that importing this module for
    # the Drake-free core does not load pydrake.
    if name == "PeriodicDMP":
        cls = _define_periodic_dmp()
        globals()["PeriodicDMP"] = cls
        return cls
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
