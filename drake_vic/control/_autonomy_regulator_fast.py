"""The autonomy regulator's fast path: :class:`AutonomyCoreFast`, the arithmetic of
:class:`drake_vic.control.autonomy_regulator_core.AutonomyCore`'s cycle in floats (Drake-free).

The cycle (holds, ``eq:autonomyrate``'s Euler step and saturation, ``eq:lowpass``, the
takeover mark) is the readable core's :meth:`~AutonomyCore.update`; this class overrides
only :meth:`rate`, :meth:`weighted_norms` (one rotation for the pose error and the twist,
:func:`drake_vic.control.pose_math.tcp_errors` with a zero desired twist, whose
``d(x_tilde)/dt`` is ``-(R^T v, R^T w / 2)``; the norms unrolled over the six axes) and the
input check. Tested against the readable core in ``tests/control/test_autonomy_regulator.py``;
chosen by :func:`drake_vic.control.fast_paths.use_fast_path`.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.autonomy_regulator_core import (
    AutonomyConfig,
    AutonomyCore,
    motion_sigmoid,
)
from drake_vic.control.pose_math import tcp_errors

__all__ = ["AutonomyCoreFast"]

_ZERO_TWIST = np.zeros(6)  # desired twist for tcp_errors: d(x_tilde)/dt = -(R^T v, R^T w / 2)


def _normalized_pose(pose: np.ndarray, norm: float) -> np.ndarray:
    """``pose`` with its quaternion divided by ``norm``, a new array of shape (7,)."""
    px, py, pz, qw, qx, qy, qz = pose.tolist()
    return np.array((px, py, pz, qw / norm, qx / norm, qy / norm, qz / norm))


class AutonomyCoreFast(AutonomyCore):
    """:class:`AutonomyCore` with its per-cycle methods in float form (same interface)."""

    def __init__(self, config: AutonomyConfig | None = None, time_step: float = 0.002,
                 recall: bool = False):
        super().__init__(config, time_step, recall=recall)
        config = self.config
        # The configuration is read here, once (a cycle then works on plain floats).
        self._L_list = [float(v) for v in config.L]
        self._G_list = [float(v) for v in config.G]
        self._v0 = float(config.timing_tolerance_speed)
        self._rate_constants = (
            float(config.nu1), float(config.nu2), float(config.xi_min),
            bool(config.motion_gate_rise_only), float(config.motion_sigmoid_steepness),
            float(config.motion_sigmoid_threshold), float(config.gamma_r_min),
            float(config.k_r))

    def rate(self, gamma: float, xi: float, error_sq: float, speed_sq: float) -> float:
        """``gamma_r`` of ``eq:autonomyrate`` from ``||x_tilde||_L^2`` and ``||xdot||_G^2``."""
        nu1, nu2, xi_min, rise_only, steepness, threshold, gamma_r_min, k_r = (
            self._rate_constants)
        bracket = 1.0 - nu1 * error_sq - nu2 * max(0.0, xi - xi_min)
        if rise_only and bracket < 0.0:
            s = 1.0
        else:
            s = motion_sigmoid(speed_sq, steepness, threshold)
        return s * (gamma_r_min + k_r * gamma) * bracket

    def weighted_norms(
        self, pose_measured: np.ndarray, pose_desired: np.ndarray, twist_measured: np.ndarray,
        timing_tolerance: bool = True,
    ) -> tuple[float, float] | None:
        """``(||x_tilde||_L^2, ||xdot||_G^2)``, both in the measured TCP frame."""
        # (the quaternion norms with numpy's dot, whose rounding the results depend on)
        q = pose_measured[3:7]
        n = math.sqrt(q.dot(q))
        q = pose_desired[3:7]
        nd = math.sqrt(q.dot(q))
        if not (n > 1e-9 and nd > 1e-9):
            return None
        # (a unit norm, the usual case, leaves the quaternion as it is: no copy)
        pose = pose_measured if n == 1.0 else _normalized_pose(pose_measured, n)
        desired = pose_desired if nd == 1.0 else _normalized_pose(pose_desired, nd)
        x_tilde, dx_tilde = tcp_errors(desired, _ZERO_TWIST, pose, twist_measured)
        e0, e1, e2, e3, e4, e5 = x_tilde.tolist()
        v0, v1, v2, v3, v4, v5 = dx_tilde.tolist()
        if self._v0 > 0.0 and timing_tolerance:  # error_across_motion (dx_tilde's translation is -v: the same)
            c = (e0 * v0 + e1 * v1 + e2 * v2) / (v0 * v0 + v1 * v1 + v2 * v2
                                                 + self._v0 * self._v0)
            e0, e1, e2 = e0 - c * v0, e1 - c * v1, e2 - c * v2
        L0, L1, L2, L3, L4, L5 = self._L_list
        G0, G1, G2, G3, G4, G5 = self._G_list
        error_sq = (L0 * e0 * e0 + L1 * e1 * e1 + L2 * e2 * e2
                    + L3 * e3 * e3 + L4 * e4 * e4 + L5 * e5 * e5)
        # the rotational part of dx_tilde is half the angular velocity: 4x its square
        speed_sq = (G0 * v0 * v0 + G1 * v1 * v1 + G2 * v2 * v2
                    + 4.0 * (G3 * v3 * v3 + G4 * v4 * v4 + G5 * v5 * v5))
        return error_sq, speed_sq

    def _inputs_finite(self, tank_power: float, *vectors: np.ndarray) -> bool:
        """Only the tank power is checked here: a non-finite pose or twist makes the
        weighted norms non-finite (or None, a NaN quaternion norm), and the cycle holds
        there, as the readable core holds on the inputs (no per-entry check per cycle)."""
        return math.isfinite(tank_power)
