"""The demonstration filter of the periodic DMP: its derivatives, Drake-free.

``pose_measured`` passes through a second-order, critically damped state-variable filter
(SVF, transfer function ``omega_f^2 / (s + omega_f)^2``, ``omega_f = 2 pi filter_cutoff_hz``)::

    ddot x_hat = omega_f^2 (x - x_hat) - 2 omega_f dot x_hat

integrated with semi-implicit Euler at the control period. Its states are the filtered
pose, twist and (returned) acceleration: the ``y_d``, ``dot y_d``, ``ddot y_d`` of
``f_d`` (``eq:singledmp``, ``eq:quaterniondmp``), all three delayed alike. On the
orientation it runs on the manifold: the error is ``2 Log(q * conj(q_hat))`` (base frame),
``q_hat <- Exp(dt omega_hat / 2) * q_hat``, so ``omega_hat`` is the finite-difference
angular velocity of consecutive filtered samples.

Not in the paper (it does not say how the derivatives are obtained). The filtered pose lags
the sample just fed by ``tau = 2 / omega_f - dt`` (the group delay less the one sample the
semi-implicit position update gains): each sample is learned at ``phi - Omega tau``, the
phase it was demonstrated at (:func:`filter_delay`; measurements: docs/design/periodic_dmp.md).
"""

from __future__ import annotations

import numpy as np

from drake_vic.control.periodic_dmp_equations import goal_error, rotate

__all__ = ["filter_delay", "filter_step"]


def filter_delay(omega_f: float, dt: float) -> float:
    """``tau = 2 / omega_f - dt`` [s]: how far the filtered position lags the sample just
    fed (the SVF's group delay less one sample; the position term dominates ``f_d``)."""
    return 2.0 / omega_f - dt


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
    (6,) = ``(v, omega)`` [m/s, rad/s] are the filter state; ``error`` (6,), if given, is
    written with the error ``(p_meas - p, 2 Log(q_meas * conj(q)))`` before the step.
    """
    e = goal_error(measured_position, measured_quaternion, position, quaternion)
    accel = omega_f * omega_f * e - 2.0 * omega_f * twist  # ddot x_hat of the SVF
    twist += dt * accel
    position += dt * twist[:3]
    rotate(quaternion, dt * twist[3:])
    if error is not None:
        error[:] = e
    return accel

