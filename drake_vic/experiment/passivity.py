"""An independent check of the passivity guarantee, from a run's log alone.

TankQP books its energy tank every cycle; this module does not trust that booking. From the
logged errors the QP used (``x`` = x̃ and ``dx`` = dx̃/dt in the TCP frame), the stiffness
``K`` and damping ``D`` it output and the damping switch ``sigma``, it integrates the paper's
``eq:tank_dynamics`` again, with ``T = s^2 / 2`` and the extra input ``k = -K^delta x``
(``K^delta = K - K_min``)::

    dT/dt = sigma dx' D dx + x' K^delta dx                      (eq:tank_dynamics)
    T_t   = T_{t-1} + dt dT/dt,   T_{-1} = T(s_0)                (explicit Euler)

and checks, on every cycle, the three rows of ``eq:general_QP_formulation`` that certify
passivity: ``T_t >= T_min`` and the translational and rotational tank powers
``x_p' K^delta_p dx_p + sigma dx_p' D_p dx_p >= rho_p`` (and ``q`` with ``rho_q``).

A run passes only if the *recomputed* tank stays at or above ``T_min`` and both power rows
hold (to ``tolerance``), whatever the logged tank energy says; the logged energy is compared
with the recomputed one too (a booking that differs is reported). A cycle whose inputs were
not finite exchanges no energy: TankQP outputs ``K_min``, leaves the tank unchanged and logs
zero errors for it, which books nothing here either; a log row with a non-finite error (a log
from elsewhere) is taken as no exchange too, and counted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PassivityReport", "check_passivity", "recompute_tank"]


@dataclass
class PassivityReport:
    """The outcome of :func:`check_passivity`; energies in J, powers in W."""

    tank_recomputed_min: float  # min over the run of the recomputed T_t
    tank_violations: int  # cycles with recomputed T_t < T_min - tolerance
    power_p_min: float  # min translational tank power
    power_q_min: float  # min rotational tank power
    power_violations: int  # cycles with a power row below rho - tolerance
    booking_error_max: float  # max |logged T_t - recomputed T_t|
    non_finite_cycles: int  # cycles without a finite error (no exchange)
    cycles: int

    @property
    def passed(self) -> bool:
        """No recomputed violation of the tank or power rows."""
        return self.tank_violations == 0 and self.power_violations == 0

    def as_dict(self) -> dict:
        d = dict(self.__dict__)
        d["passed"] = self.passed
        return d


def _powers(x, dx, K, D, sigma, K_min):
    """Per cycle: the translational and rotational parts of dT/dt, shapes (n,), (n,)."""
    K_delta = K - K_min
    per_axis = sigma[:, None] * dx * D * dx + x * K_delta * dx
    return per_axis[:, :3].sum(axis=1), per_axis[:, 3:].sum(axis=1)


def recompute_tank(x: np.ndarray, dx: np.ndarray, K: np.ndarray, D: np.ndarray,
                   sigma: np.ndarray, *, K_min, initial_energy: float,
                   dt: float) -> np.ndarray:
    """The tank energy ``T_t`` of each cycle, shape (n,), from eq:tank_dynamics.

    Args:
        x, dx: the errors x̃ and dx̃/dt the QP used, shape (n, 6), TCP frame (m, rad; m/s,
            rad/s); a row with a non-finite entry exchanges no energy.
        K, D: stiffness and damping diagonals booked on each cycle, shape (n, 6).
        sigma: the damping switch of each cycle, shape (n,).
        K_min: shape (6,). initial_energy: ``T(s_0)`` (J). dt: the control period (s).
    """
    x, dx, K, D = (np.asarray(a, dtype=float) for a in (x, dx, K, D))
    sigma = np.asarray(sigma, dtype=float).reshape(-1)
    p, q = _powers(x, dx, K, D, sigma, np.asarray(K_min, dtype=float))
    T_dot = p + q
    T_dot = np.where(np.isfinite(T_dot), T_dot, 0.0)
    return initial_energy + dt * np.cumsum(T_dot)


def check_passivity(log: dict, tank_config, *, dt: float,
                    tolerance: float = 1e-9) -> PassivityReport:
    """Recompute the tank from ``log`` and check the passivity rows.

    ``log`` needs ``tank_pose_error``, ``tank_twist_error``, ``stiffness``, ``damping``,
    ``tank_sigma`` (n rows each) and ``tank_energy``; ``tank_config`` is the run's
    :class:`~drake_vic.control.tank_qp_core.TankQPConfig` (``T_min``, ``K_min``, ``rho_p``,
    ``rho_q``, ``initial_energy``).
    """
    x = np.asarray(log["tank_pose_error"], dtype=float)
    dx = np.asarray(log["tank_twist_error"], dtype=float)
    K = np.asarray(log["stiffness"], dtype=float)
    D = np.asarray(log["damping"], dtype=float)
    sigma = np.asarray(log["tank_sigma"], dtype=float).reshape(-1)
    K_min = np.asarray(tank_config.K_min, dtype=float)
    T = recompute_tank(x, dx, K, D, sigma, K_min=K_min,
                       initial_energy=float(tank_config.initial_energy), dt=dt)
    p, q = _powers(x, dx, K, D, sigma, K_min)
    finite = np.isfinite(p) & np.isfinite(q)
    logged = np.asarray(log["tank_energy"], dtype=float).reshape(-1)
    n = len(T)
    if n == 0:
        return PassivityReport(float("nan"), 0, float("nan"), float("nan"), 0, 0.0, 0, 0)
    T_min = float(tank_config.T_min)
    p_ok, q_ok = p[finite], q[finite]
    power_bad = (p_ok < tank_config.rho_p - tolerance) | (q_ok < tank_config.rho_q - tolerance)
    return PassivityReport(
        tank_recomputed_min=float(T.min()),
        tank_violations=int(np.sum(T < T_min - tolerance)),
        power_p_min=float(p_ok.min()) if p_ok.size else float("nan"),
        power_q_min=float(q_ok.min()) if q_ok.size else float("nan"),
        power_violations=int(np.sum(power_bad)),
        booking_error_max=float(np.max(np.abs(logged - T))),
        non_finite_cycles=int(np.sum(~finite)),
        cycles=n,
    )
