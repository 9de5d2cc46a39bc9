"""The periodic DMP's phase locked to the demonstration, and its wait at the hand.

Not in the paper: its first future work (Sec. Conclusion, join the DMP with the AFO). With
``DMPConfig.phase_coupling = k_psi > 0`` the phase follows the AFO's demonstration phase
``psi`` (the whole pose's with the fundamental selector, ``eq:pose_phase``) while learning::

    dphi/dt = Omega + clip(zeta k_psi wrap(psi - phi), -c Omega, c Omega)    (eq:phase_lock)

``wrap`` to ``(-pi, pi]``, ``c = phase_coupling_limit < 1`` (``phi`` always advances);
``zeta = 0`` is the paper's ``dphi/dt = Omega``. Only the phase is locked: the
transformation system, ``f_d`` and the twist keep ``Omega``. Why: uncoupled, while ``T_d``
is still moving, a demonstration is learned at phases that drift against the motion.

Around the lock: while nothing is learned the phase takes ``psi`` at once; while ``psi`` is
not finite (no task period yet, or lost) nothing is learned; and while that is so before a
whole period has been learned the DMP waits at the hand (at rest at the filtered pose, its
goal ``g`` with it) and forgets the part of a period it learned. :class:`PhaseLock` holds
these rules as methods of :class:`~drake_vic.control.periodic_dmp_core.PeriodicDMPCore`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["PhaseLock"]

_TWO_PI = 2.0 * math.pi


class PhaseLock:
    """``eq:phase_lock`` and the wait at the hand: a base of ``PeriodicDMPCore``, reading its
    ``config`` and ``layout`` (``phase_coupling == 0``: every rule here is off)."""

    def phase_rate(self, phi: float, omega: float, learning_factor: float,
                   demonstration_phase: float | None) -> float:  # fmt: skip
        """``dphi/dt``: ``Omega``, or with ``phase_coupling = k_psi > 0`` and a finite
        ``psi`` (``demonstration_phase``) ``eq:phase_lock``:
        ``Omega + clip(zeta k_psi wrap(psi - phi), -c Omega, c Omega)``."""
        c = self.config
        if c.phase_coupling == 0.0 or demonstration_phase is None:
            return omega
        zeta, psi = float(learning_factor), float(demonstration_phase)
        if not (math.isfinite(zeta) and math.isfinite(psi)) or zeta <= 0.0:
            return omega
        zeta = min(zeta, 1.0)
        error = math.remainder(psi - phi, _TWO_PI)  # wrap(psi - phi) in [-pi, pi]
        bound = c.phase_coupling_limit * omega
        return omega + min(max(zeta * c.phase_coupling * error, -bound), bound)

    def holds_learning(self, demonstration_phase: float | None) -> bool:
        """With ``phase_coupling > 0``, a demonstration phase given but not finite (the
        AFO's fundamental selector has no task period yet, or lost it) holds the weights
        and covariances: nothing is learned against a phase that is not the
        demonstration's. The filter still runs."""
        return (self.config.phase_coupling > 0.0 and demonstration_phase is not None
                and not math.isfinite(float(demonstration_phase)))

    def waits_at_demonstration(self, x: np.ndarray,
                               demonstration_phase: float | None) -> bool:
        """True while learning is held (:meth:`holds_learning`) and less than one period
        has been learned (``learned_phase``, ``Omega`` x the time spent learning, below
        2 pi; what was caught up not counted, so a phase found for a moment, caught up and
        lost is forgotten like a part of a period learned): the DMP then
        waits at the demonstration (:meth:`follow_demonstration`) instead of sitting at its
        goal or running a motion learned over part of a period."""
        L = self.layout
        live = x[L.learned_phase] - (x[L.replayed_phase] if self.catches_up else 0.0)
        return self.holds_learning(demonstration_phase) and live < _TWO_PI

    def follow_demonstration(self, x: np.ndarray) -> None:
        """Set the DMP's pose and its goal ``g`` to the filtered demonstration pose, at
        rest (``(z, eta) = 0``), in place on ``x``. Used while
        :meth:`waits_at_demonstration`: its output is where the hand holds the robot, so a
        robot let go before the period was known stays where it was let go (compliant; the
        zero desired twist damps its glide), and learning starts from the hand's pose with
        the goal there (``g`` is the pose the DMP starts from, paper Sec. III-A: here where
        it starts to learn; why: docs/design/periodic_dmp.md). Part of a period learned is
        forgotten: weights zero, covariances ``P(0)``. The continuous logs' last products are
        the identity (``q = g``)."""
        L = self.layout
        pose = x[L.span("filter_position", "filter_quaternion")]
        x[self._pose] = pose
        x[L.span("goal_position", "goal_quaternion")] = pose
        x[self._scaled_twist] = 0.0
        # q = g: both logs start again from the shortest rotation
        x[L.learning_goal_product] = x[L.integration_goal_product] = (1.0, 0.0, 0.0, 0.0)
        if x[L.learned_phase] > 0.0:  # part of a period learned: forgotten, from scratch
            x[L.weights] = 0.0
            x[L.covariance] = self.config.initial_covariance
            x[L.learned_phase] = 0.0
            if self.catches_up:
                x[L.replayed_phase] = 0.0

    def starts_at_demonstration_phase(self, x: np.ndarray, learning_factor: float,
                                      demonstration_phase: float | None) -> bool:
        """With ``phase_coupling > 0`` and ``zeta > 0`` (the lock acts), while nothing is
        learned (the weights all still zero, as initialised, so the phase does not matter
        to the output yet) the phase takes a finite demonstration phase at once instead of
        locking to it over up to a period (``eq:phase_lock`` corrects at most
        ``phase_coupling_limit x Omega``)."""
        return (self.config.phase_coupling > 0.0 and demonstration_phase is not None
                and math.isfinite(float(demonstration_phase))
                and float(learning_factor) > 0.0  # (False for NaN)
                and not x[self.layout.weights].any())
