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
at rest at ``g``, so the robot does not move. (With the phase locked, a DMP that waits for
the demonstration's phase waits at the hand, and ``g`` with it: below.) ``g`` is part of the
state.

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

**The phase locked to the demonstration** (option ``phase_coupling = k_psi > 0``; the
paper's first future work, Sec. Conclusion: join the DMP with the AFO). The uncoupled
phase integrates ``Omega = 2 pi / T_d``, so while ``T_d`` is still moving the samples of a
demonstration are learned at phases that drift against the motion, and what is learned is
warped. Coupled, the phase follows the demonstration phase ``psi`` of the AFO's selected
oscillator (input ``demonstration_phase``, continuous when the selection changes,
:meth:`~drake_vic.control.afo_core.AFOCore.demonstration_phase`) while learning::

    dphi/dt = Omega + clip(zeta k_psi wrap(psi - phi), -c Omega, c Omega)     (eq:phase_lock)

with ``wrap`` to ``(-pi, pi]`` and ``c = phase_coupling_limit < 1``, so ``phi`` always
advances and stays continuous; ``zeta = 0`` (autonomy) is the paper's ``dphi/dt = Omega``.
Only the phase is locked: the transformation system (``h = Omega dt``), ``f_d`` and the
twist keep ``Omega``.
While the demonstration has no phase (a non-finite ``psi``: the AFO's fundamental
selector has no task period yet, or lost it), nothing is learned: the weights and
covariances are held, so the DMP does not learn the hand's path against a phase that is not
the demonstration's and starts learning, with its initial covariance, when the period is
known.
While nothing is learned (the weights still zero) the phase takes ``psi`` at once (the
output does not depend on the phase yet), not over up to a period of locking. And while
learning is held before a whole period has been learned (state ``learned_phase``, ``Omega``
x the time spent learning, below 2 pi),
the DMP waits at the demonstration, having forgotten what part of a period it learned: at
rest at the filtered demonstration pose, and its goal ``g`` with it (the goal is the
pose the DMP starts from; locked, it starts when it starts to learn), so a robot the person
lets go of before the period is known stays, compliant, where it was let go instead of
creeping back to where it started, and learning starts from the hand's pose (at rest: the
output steps there by what the forgotten part of a period had learned, while the robot is
compliant in the hand).

**Catching up** (option ``catch_up_periods > 0``, with the phase locked). The demonstration
phase is found some periods into the strokes (the AFO's fundamental selector needs two), and
the waiting DMP has seen them: thrown away, they cost a period of learning before the robot
may take over. So while it waits the DMP keeps the filtered demonstration ``(p_hat, q_hat,
v_hat, omega_hat)`` of the last ``catch_up_window`` seconds, one sample every
``catch_up_sample_time`` (state ``demonstration_buffer``, a ring), and on the cycle the
phase is found it learns the last ``catch_up_periods`` periods of it at once: every control
cycle of them again, the filter's samples interpolated linearly between the kept ones (the
acceleration that of the interpolated twist), by the RLS of ``eq:dmpupdate``, with the goal
``g`` where the DMP waits (the filtered pose now). The phases: the newest sample's is
``psi - Omega (age + tau)`` (``tau`` the filter delay, as for every sample), and back from
it each past cycle is as long as the hand made it, read from the buffer where the pose
repeats (:func:`past_cycle_lengths`), the phase linear in time within it. (At one period
``2 pi / Omega`` for all, a person's cycles, several % apart, warped what was learned: on
``people-figure8`` outside the loop, 11.5 mm RMS off the hand over the period after the
catch-up, against 9.4 mm learning from nothing; with the cycles read, 3.4 mm, and 3.6 mm
at the hand's true phase.) Then it runs on from the demonstration as it is: phase ``psi``,
pose and twist the filter's. ``learned_phase`` counts the replay (so the autonomy
regulator's learned-period gate opens with it); ``replayed_phase`` keeps its part, which
the wait does not count: a phase found for a moment, caught up and lost before a whole
period has been learned live is forgotten like a part of a period (the hand's approach can
look periodic for a moment). With ``zeta = 1`` (as while the DMP waits) the replay is done
in one weighted sum (the RLS is linear in ``1 / P`` and ``w / P``; private ``_replay_batch``,
tested against the cycle-by-cycle ``_replay``): 20-40 ms for 6-20 s of demonstration here,
where cycle by cycle it took 0.1-0.4 s. Either is many 2 ms control cycles: in the
simulation the cycle just takes longer; a driver for a real arm must run it beside the
control loop (the DMP's output may wait at the hand for those cycles). The buffer (30 s at
25 Hz, 13 floats a row: 9,763 floats of state, which Drake copies each update) made the
DMP system's update 53 -> 68 us (median of 5 runs of 2000 cycles, both in one run,
``PeriodicDMP`` alone, waiting).

**Guard rails.** A non-finite ``pose_measured`` (or a zero quaternion) leaves the filter,
the weights and the covariances unchanged; a non-finite ``learning_factor`` leaves the
weights and covariances unchanged (``zeta`` is clipped to [0, 1] otherwise); a
non-finite or non-positive ``period`` keeps the last valid ``Omega``, and a positive
period is clipped to ``[min_period, max_period]``. The DMP itself never reads the
measurement, so its outputs stay finite whatever the inputs.

**Accuracy with the paper's parameters** (5 cm circle + 10 deg rotation, ``zeta = 1``,
true period, after 6 periods; ``tests/control/test_periodic_dmp.py``): 1.8 / 2.1 / 3.5 / 5.2 mm
and 0.34 / 0.42 / 0.70 / 1.0 deg for periods of 1 / 2 / 4 / 8 s. Two causes, both of the
paper's scheme rather than of the integration (Euler sub-steps change < 0.02 mm): the
kernels smooth the motion (first harmonic times ``(I_1(h) / I_0(h))^2 = 0.984`` for
``h = 62.5``), and the forgetting RLS learns each kernel mostly from the samples already
seen in the current pass once the memory ``dt / (1 - lambda) = 2 s`` is shorter than the
period, so the learned motion lags (10 ms at 2 s, 40 ms at 4 s); ``lambda = 0.9999``
gives 1.2 mm at 4 s. The twist ripples at harmonics ``N - 1`` and ``N + 1`` of the task
(kernel spacing), 10-15 % of the speed amplitude, while the pose ripple is 0.14 mm.

The maths is here, Drake-free, in the paper's symbols: pure functions (the kernels,
``f(phi)``, ``f_d``, the RLS of ``eq:dmpupdate``, the demonstration filter and one Euler
step of ``eq:singledmp`` + ``eq:quaterniondmp``) and :class:`PeriodicDMPCore`, which
composes them into one control cycle (:meth:`PeriodicDMPCore.step`) on a flat state vector
(:attr:`PeriodicDMPCore.layout`). ``_periodic_dmp_fast`` computes the same cycle in floats
(the fast path, tested against this core); :class:`drake_vic.control.periodic_dmp.PeriodicDMP`
is the thin Drake ``LeafSystem`` over either.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drake_vic.config_util import (
    ConfigError,
    require_in_range,
    require_nonnegative,
    require_positive,
)
from drake_vic.control import pose_math as pm
from drake_vic.control.state_layout import StateLayout

__all__ = [
    "DMPConfig",
    "PeriodicDMPCore",
    "dmp_integrate",
    "filter_step",
    "forcing_target",
    "forcing_term",
    "goal_error",
    "past_cycle_lengths",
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
    # Option (0 = the paper's uncoupled phase, dphi/dt = Omega): while learning, lock the
    # phase to the demonstration phase psi of the AFO's selected oscillator (the paper's
    # first future work; eq:phase_lock in the module docstring) with this gain [rad/s]
    phase_coupling: float = 0.0
    # the lock's correction of dphi/dt is at most this fraction of Omega [1]
    phase_coupling_limit: float = 0.5
    # Option (off: a locked DMP learns nothing while there is no demonstration phase): learn
    # uncoupled, at the DMP's own phase, until there is one (then locked)
    learn_without_phase: bool = False
    # Option (0 = off; read only with phase_coupling > 0, as only a locked DMP waits at the
    # hand: uncoupled it learns from the first stroke): while it waits at the hand the DMP
    # keeps the filtered demonstration of the last catch_up_window seconds, sampled every
    # catch_up_sample_time; when the demonstration phase is found it learns at once the
    # last catch_up_periods periods of it, at the phases psi gives them back in time
    # ("Catching up" in the module docstring), instead of starting from nothing then
    catch_up_periods: float = 0.0  # [periods]
    # the buffer's length [s]: reading each past cycle's length needs catch_up_periods + 0.5
    # periods in it (2.5 x 12 s, the default profile's longest period; beyond, Omega)
    catch_up_window: float = 30.0
    catch_up_sample_time: float = 0.04  # [s]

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
        if not isinstance(self.learn_without_phase, bool):
            raise ConfigError(
                f"learn_without_phase = {self.learn_without_phase!r}: expected a bool")
        if not (isinstance(self.phase_coupling, (int, float))
                and math.isfinite(self.phase_coupling) and self.phase_coupling >= 0.0):
            raise ConfigError(f"phase_coupling = {self.phase_coupling!r}: expected a number "
                              ">= 0 [rad/s] (0: the paper's uncoupled phase)")
        require_in_range("phase_coupling_limit", self.phase_coupling_limit, 0.0, 1.0,
                         low_open=True, high_open=True)  # fmt: skip
        require_nonnegative("catch_up_periods", self.catch_up_periods)
        if self.catch_up_periods > 0.0:
            require_positive("catch_up_window", self.catch_up_window)
            require_positive("catch_up_sample_time", self.catch_up_sample_time)
            if self.catch_up_sample_time > self.catch_up_window:
                raise ConfigError(
                    f"catch_up_sample_time = {self.catch_up_sample_time!r}: expected at most "
                    f"catch_up_window = {self.catch_up_window!r} [s]")



# ---------------------------------------------------------------------------------------
# Pure functions (the maths)
# ---------------------------------------------------------------------------------------


def periodic_kernels(
    phi: float, centers: np.ndarray, widths: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """Kernels ``Psi_i(phi) = exp(h_i (cos(phi - c_i) - 1))``, shape (N,).

    ``centers`` (``c_i``) and ``widths`` (``h_i``) have shape (N,); ``out`` (shape (N,)) is
    written if given.
    """
    if out is None:
        out = np.empty_like(centers)
    # the kernels after eq:singledmp, in place: exp(h_i (cos(phi - c_i) - 1))
    np.subtract(phi, centers, out=out)
    np.cos(out, out=out)
    out -= 1.0
    out *= widths
    return np.exp(out, out=out)


def forcing_term(weights: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """``f = W Psi / sum(Psi)``; ``weights`` shape (D, N), ``psi`` shape (N,); returns (D,)."""
    return (weights @ psi) * (1.0 / float(psi.sum()))  # f(phi), after eq:singledmp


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
    covariance /= forgetting_factor + psi * covariance  # eq:dmpupdate, P(t_{j+1})
    if learning_factor > 0.0:
        gain = (learning_factor * psi) * covariance  # zeta Psi_i P_i(t_{j+1})
        weights += gain * (target[:, None] - weights)  # eq:dmpupdate, e = f_d - w_i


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
    inv = 1.0 / omega  # 1 / Omega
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
    ``out`` (shape (6,)) is written if given.
    """
    # pose_error: (g_p - p, Log(g_q * conj(q))), shortest rotation; the DMP's spring takes 2 Log
    error = pm.pose_error(np.concatenate((goal_position, goal_quaternion)),
                          np.concatenate((position, quaternion)))  # fmt: skip
    error[3:] *= 2.0
    if out is None:
        return error
    out[:] = error
    return out


def past_cycle_lengths(features: np.ndarray, spacing: float, period: float, cycles: int,
                       segment: float = 0.25, search: float = 0.25) -> list[float]:
    """The lengths [s] of the last ``cycles`` cycles of a periodic motion, newest first.

    ``features`` (n, m) are its samples, oldest first, every ``spacing`` s; the newest one
    ends the newest cycle. From there back, each cycle's length is the lag, within
    ``search x period`` of ``period``, at which the ``segment x period`` of samples up to the
    cycle's end best repeats (least squares over the samples, the minimum refined by a
    parabola through its neighbours); the next cycle ends there. The list is shorter where
    the samples run out, and a cycle whose best lag is not clearly better than the others
    (its least cost above half their median: the segment did not move, a rest) is
    ``period`` long."""
    n = len(features)
    m = max(2, round(segment * period / spacing))
    lo = max(1, math.floor((1.0 - search) * period / spacing))
    hi = math.ceil((1.0 + search) * period / spacing)
    lengths: list[float] = []
    end = n - 1  # the index of the newest cycle's end
    for _ in range(cycles):
        first = end - m + 1
        if first - hi < 0:
            break
        block = features[first:end + 1]
        costs = np.array([np.mean(np.sum((block - features[first - lag:end + 1 - lag]) ** 2,
                                         axis=1)) for lag in range(lo, hi + 1)])  # fmt: skip
        k = int(np.argmin(costs))
        lag = float(lo + k)
        if costs[k] >= 0.5 * float(np.median(costs)):
            lag = period / spacing  # no clear repetition: the period
        elif 0 < k < len(costs) - 1:
            curvature = costs[k - 1] - 2.0 * costs[k] + costs[k + 1]
            if curvature > 0.0:
                lag += 0.5 * (costs[k - 1] - costs[k + 1]) / curvature
        lengths.append(lag * spacing)
        end -= int(round(lag))  # (the next cycle ends at the whole sample nearest)
    return lengths


def _rotate(quaternion: np.ndarray, rotation: np.ndarray) -> None:
    """``q <- Exp(r / 2) * q`` in place for the base-frame rotation vector ``r``, renormalised."""
    quaternion[:] = pm.quat_normalize(pm.quat_multiply(pm.quat_exp(0.5 * rotation), quaternion))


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
    _rotate(quaternion, dt * twist[3:])
    if error is not None:
        error[:] = e
    return accel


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
    (``alpha``, ``alpha_z``); ``error`` (6,), if given, is written with ``e_g``.
    """
    e_g = goal_error(goal_position, goal_quaternion, position, quaternion)
    # eq:singledmp (z) and eq:quaterniondmp (eta), alpha (beta e_g - z) as alpha beta e_g - alpha z
    scaled_twist += (alpha_beta * e_g - alpha * scaled_twist + forcing) * h
    position += h * scaled_twist[:3]  # eq:singledmp, dy/dt = Omega z
    _rotate(quaternion, h * scaled_twist[3:])  # eq:quaterniondmp, dq/dt = Omega eta * q / 2
    if error is not None:
        error[:] = e_g


# ---------------------------------------------------------------------------------------
# The core: state layout and one control cycle
# ---------------------------------------------------------------------------------------


class PeriodicDMPCore:
    """Drake-free periodic DMP: the state layout and one control cycle (:meth:`step`).

    The whole state is one flat vector (so the LeafSystem keeps it as one discrete state
    group and a simulation can be saved and resumed); :attr:`layout` names its parts:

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
    ``goal_position``            3      ``g``'s position, base frame [m]
    ``goal_quaternion``          4      ``g``'s orientation (w, x, y, z), base frame
    ``learned_phase``            1      ``Omega`` x the time spent learning [rad]
    ===========================  =====  ================================================

    With ``catch_up_periods > 0`` (catching up, module docstring) four parts follow:

    ===========================  =====  ================================================
    ``replayed_phase``           1      the part of ``learned_phase`` caught up [rad]
    ``buffer_count``             1      samples kept since the buffer was last emptied
    ``buffer_clock``             1      cycles since the last sample kept, modulo the
                                        decimation
    ``demonstration_buffer``     R x 13 ring buffer of ``(p_hat, q_hat, v_hat, omega_hat)``
                                        of the filter, one row per kept sample
    ===========================  =====  ================================================

    ``phase``, ``omega``, ``filter_initialized`` and ``learned_phase`` are scalars (``x[layout.omega]`` is a
    number), ``weights`` and ``covariance`` (6, N) arrays (``layout.view(x, "weights")``).
    Adjacent parts: the pose ``layout.span("y", "q")``, the scaled twist ``(z, eta)``
    ``layout.span("z", "eta")``, the filter's twist ``layout.span("filter_velocity",
    "filter_angular_velocity")``.

    Per degree of freedom (translation first), ``alpha`` is ``(alpha, alpha, alpha,
    alpha_z, alpha_z, alpha_z)`` of the config, shape (6,), likewise ``beta``, and
    ``alpha_beta`` their product.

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
        pm.check_unit_quaternion(pose[3:7], "initial_pose")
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
        self.alpha = np.array([config.alpha] * 3 + [config.alpha_z] * 3)
        self.beta = np.array([config.beta] * 3 + [config.beta_z] * 3)
        self.alpha_beta = self.alpha * self.beta
        self._check_stability()
        parts = dict(
            phase=(), omega=(), y=3, q=4, z=3, eta=3, weights=(6, n), covariance=(6, n),
            filter_position=3, filter_quaternion=4, filter_velocity=3,
            filter_angular_velocity=3, previous_quaternion=4, filter_initialized=(),
            goal_position=3, goal_quaternion=4, learned_phase=(),
        )  # fmt: skip
        # catching up (option catch_up_periods > 0): the buffer of the filtered
        # demonstration kept while waiting, one sample every `catch_up_decimation` cycles
        self.catches_up = config.catch_up_periods > 0.0 and config.phase_coupling > 0.0
        self.catch_up_decimation = max(1, round(config.catch_up_sample_time / self.time_step))
        self.catch_up_rows = (
            math.ceil(config.catch_up_window / (self.catch_up_decimation * self.time_step)) + 1
            if self.catches_up else 0)  # fmt: skip
        if self.catches_up:
            parts.update(replayed_phase=(), buffer_count=(), buffer_clock=(),
                         demonstration_buffer=(self.catch_up_rows, 13))  # fmt: skip
        self.layout = StateLayout(**parts)
        self._pose = self.layout.span("y", "q")
        self._scaled_twist = self.layout.span("z", "eta")
        self._filter_twist = self.layout.span("filter_velocity", "filter_angular_velocity")

    def _check_stability(self) -> None:
        """Raise if semi-implicit Euler of the DMP or the filter is unstable at ``time_step``."""
        c = self.config
        h = (_TWO_PI / c.min_period) * self.time_step / c.integration_substeps
        # (the lock changes dphi/dt only; the transformation system keeps h = Omega dt)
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
        """State at rest at the goal, zero weights, ``P = P(0)``; shape (layout.size,)."""
        L = self.layout
        x = L.zeros()
        x[L.omega] = _TWO_PI / self.initial_period
        x[L.y] = self.goal_position
        x[L.q] = self.goal_quaternion
        x[L.covariance] = self.config.initial_covariance
        x[L.filter_position] = self.goal_position
        x[L.filter_quaternion] = self.goal_quaternion
        x[L.previous_quaternion] = self.goal_quaternion
        x[L.goal_position] = self.goal_position
        x[L.goal_quaternion] = self.goal_quaternion
        return x

    def pose_desired(self, x: np.ndarray) -> np.ndarray:
        """``(y, q)`` of state ``x``, shape (7,), base frame."""
        return x[self._pose].copy()

    def twist_desired(self, x: np.ndarray) -> np.ndarray:
        """``Omega (z, eta)`` = ``(v, omega)`` of state ``x``, shape (6,), base frame."""
        return x[self.layout.omega] * x[self._scaled_twist]

    def phase(self, x: np.ndarray) -> float:
        """``phi`` of state ``x`` [rad]."""
        return float(x[self.layout.phase])

    def weights(self, x: np.ndarray) -> np.ndarray:
        """Forcing weights of state ``x``, shape (6, N) (a copy)."""
        return self.layout.view(x, "weights").copy()

    def covariance(self, x: np.ndarray) -> np.ndarray:
        """RLS covariances of state ``x``, shape (6, N) (a copy)."""
        return self.layout.view(x, "covariance").copy()

    def learned_periods(self, x: np.ndarray) -> float:
        """How many periods state ``x`` has learned: ``learned_phase / 2 pi`` (``Omega`` x
        the time spent learning, over 2 pi)."""
        return float(x[self.layout.learned_phase]) / _TWO_PI

    def demonstration_twist(self, x: np.ndarray) -> np.ndarray:
        """Filtered demonstration twist ``(v_hat, omega_hat)``, shape (6,), base frame."""
        return x[self._filter_twist].copy()

    def forcing(self, x: np.ndarray, phi: float | None = None) -> np.ndarray:
        """Learned forcing term ``f(phi)``, shape (6,), at ``phi`` (default: the state's)."""
        phi = self.phase(x) if phi is None else phi
        psi = periodic_kernels(phi, self.centers, self.widths)
        return forcing_term(self.layout.view(x, "weights"), psi)

    # -- one control cycle -----------------------------------------------------------

    def step(
        self,
        x: np.ndarray,
        pose_measured: np.ndarray,
        learning_factor: float,
        period: float,
        out: np.ndarray | None = None,
        demonstration_phase: float | None = None,
    ) -> np.ndarray:
        """State after one control period, shape (layout.size,).

        Order: update ``Omega`` from ``period``; filter ``pose_measured``; one RLS step
        (``eq:dmpupdate``) at the lag-compensated phase; integrate the DMP
        (``eq:singledmp``, ``eq:quaterniondmp``) with the new weights from ``phi``.
        ``out`` (shape (layout.size,), may be ``x`` itself) is written and returned if
        given; otherwise ``x`` is left unchanged and a new array is returned.
        ``demonstration_phase`` (``psi`` [rad]) is read with ``phase_coupling > 0`` only
        (``eq:phase_lock``; while nothing is learned the phase first takes it at once);
        ``None``: no lock this cycle; non-finite: no lock, and no learning (weights and
        covariances held: :meth:`holds_learning`).
        """
        L, c = self.layout, self.config
        if out is None:
            out = x.copy()
        elif out is not x:
            out[:] = x
        self._take_period(out, period)
        omega = float(out[L.omega])
        if self.catches_up_now(out, learning_factor, demonstration_phase):
            self.catch_up(out, learning_factor, demonstration_phase)  # (the phase: psi)
        elif self.starts_at_demonstration_phase(out, learning_factor, demonstration_phase):
            out[L.phase] = float(demonstration_phase)
            self.empty_buffer(out)  # (the wait is over: a later one starts a new buffer)
        phi = float(out[L.phase])
        self._learn(out, np.asarray(pose_measured, dtype=float), learning_factor, omega, phi,
                    hold=self.holds_learning(demonstration_phase))
        # eq:singledmp + eq:quaterniondmp with the new weights, from phi, h = Omega dt
        y, q, w = L.view(out, "y"), L.view(out, "q"), L.view(out, "weights")
        g_p, g_q = out[L.goal_position], out[L.goal_quaternion]
        z_eta = out[self._scaled_twist]
        h = omega * self.time_step / c.integration_substeps
        rate = self.phase_rate(phi, omega, learning_factor, demonstration_phase)
        h_phi = rate * self.time_step / c.integration_substeps
        for _ in range(c.integration_substeps):
            f = forcing_term(w, periodic_kernels(phi, self.centers, self.widths))
            dmp_integrate(y, q, z_eta, f, g_p, g_q, h,
                          self.alpha, self.alpha_beta)  # fmt: skip
            phi += h_phi  # dphi/dt = Omega, or eq:phase_lock
        out[L.phase] = math.fmod(phi, _TWO_PI)
        if self.waits_at_demonstration(out, demonstration_phase):
            self.follow_demonstration(out)
        return out

    def _take_period(self, x: np.ndarray, period: float) -> None:
        """``Omega = 2 pi / T_d`` (``eq:singledmp``) into ``x``, ``T_d`` clipped to
        ``[min_period, max_period]``; the last valid one is kept (guard rail)."""
        period = float(period)
        if math.isfinite(period) and period > 0.0:
            c = self.config
            x[self.layout.omega] = _TWO_PI / min(max(period, c.min_period), c.max_period)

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
        demonstration's. The filter still runs. (Option ``learn_without_phase``: it learns
        uncoupled then, as the paper's DMP.)"""
        return (self.config.phase_coupling > 0.0 and not self.config.learn_without_phase
                and demonstration_phase is not None
                and not math.isfinite(float(demonstration_phase)))

    def waits_at_demonstration(self, x: np.ndarray,
                               demonstration_phase: float | None) -> bool:
        """True while learning is held (:meth:`holds_learning`) and less than one period
        has been learned (``learned_phase``, ``Omega`` x the time spent learning, below
        2 pi; what was caught up not counted, so a phase found for a moment, caught up and
        lost is forgotten like a part of a period learned): the DMP then
        waits at the demonstration (:meth:`follow_demonstration`) instead of sitting at its
        goal or running a motion learned over part of a period (a task period found for a
        moment and lost: seen on the hand's approach to the edge of the table)."""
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
        it starts to learn). With ``g`` left at the initial pose, 30 cm away, the spring
        ``alpha beta e_g`` pulled the output 6 cm off the hand in the first period of
        learning; with ``g`` moved, 1.2 cm, as from rest (tested). Following the hand's
        velocity as well made no difference to that (measured)."""
        L = self.layout
        pose = x[L.span("filter_position", "filter_quaternion")]
        x[self._pose] = pose
        x[L.span("goal_position", "goal_quaternion")] = pose
        x[self._scaled_twist] = 0.0
        if x[L.learned_phase] > 0.0:  # part of a period learned: forgotten, from scratch
            x[L.weights] = 0.0
            x[L.covariance] = self.config.initial_covariance
            x[L.learned_phase] = 0.0
            if self.catches_up:
                x[L.replayed_phase] = 0.0
        if self.catches_up:
            self.record_demonstration(x)

    # -- catching up -------------------------------------------------------------------

    def record_demonstration(self, x: np.ndarray) -> None:
        """Keep the filter's ``(p_hat, q_hat, v_hat, omega_hat)`` of state ``x`` in the
        ring buffer every ``catch_up_decimation`` cycles, in place (called each cycle the
        DMP waits at the hand)."""
        L = self.layout
        if x[L.buffer_clock] == 0.0:
            row = int(x[L.buffer_count]) % self.catch_up_rows
            L.view(x, "demonstration_buffer")[row] = x[L.span("filter_position",
                                                                "filter_angular_velocity")]
            x[L.buffer_count] += 1.0
        x[L.buffer_clock] = (x[L.buffer_clock] + 1.0) % self.catch_up_decimation

    def empty_buffer(self, x: np.ndarray) -> None:
        """Empty the demonstration buffer of ``x`` in place (when a wait ends), so that the
        samples of one wait are never read as continuous with those of a later one."""
        if self.catches_up:
            x[self.layout.buffer_count] = 0.0
            x[self.layout.buffer_clock] = 0.0

    def buffered_demonstration(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The buffer of state ``x``, oldest first: the samples (n, 13) and their ages
        [s] (n,) at the end of the next cycle (the sample that cycle filters: age 0)."""
        L = self.layout
        count, rows = int(x[L.buffer_count]), self.catch_up_rows
        n = min(count, rows)
        rows_in_order = (count - n + np.arange(n)) % rows
        samples = L.view(x, "demonstration_buffer")[rows_in_order]
        # the newest row was kept `clock` cycles ago, counting the cycle that kept it as 1
        # (clock 0: the decimation); the next cycle's sample is one later
        d = self.catch_up_decimation
        newest = ((int(x[L.buffer_clock]) - 1) % d + 1) * self.time_step
        ages = newest + (n - 1 - np.arange(n)) * (d * self.time_step)
        return samples, ages

    def catches_up_now(self, x: np.ndarray, learning_factor: float,
                       demonstration_phase: float | None) -> bool:
        """True on the cycle a waiting DMP with something buffered starts to learn: the
        first demonstration phase found (:meth:`starts_at_demonstration_phase`)."""
        return (self.catches_up and x[self.layout.buffer_count] > 1.0
                and self.starts_at_demonstration_phase(x, learning_factor,
                                                       demonstration_phase))  # fmt: skip

    def catch_up(self, x: np.ndarray, learning_factor: float,
                 demonstration_phase: float) -> None:
        """Learn the buffered demonstration, in place on ``x`` ("Catching up" in the module
        docstring): the last ``catch_up_periods`` periods of it, each control cycle of it
        again, by linear interpolation between the kept samples, at the phases
        :meth:`replay_phases` gives them (``psi`` now, back in time over the past cycles as
        long as the hand made them), by the RLS of ``eq:dmpupdate`` with
        ``zeta = learning_factor``. Then the DMP runs on from the demonstration as it is: its
        phase ``psi``, its pose the filtered pose, its twist the filtered twist; the buffer
        is emptied. ``learned_phase`` and ``replayed_phase`` count the phase replayed."""
        L, c = self.layout, self.config
        omega, psi = float(x[L.omega]), float(demonstration_phase)
        zeta = min(max(float(learning_factor), 0.0), 1.0)
        dt = self.time_step
        samples, ages = self.buffered_demonstration(x)
        # ... and the filter as it is, the sample of the cycle before the next (age dt)
        now = x[L.span("filter_position", "filter_angular_velocity")]
        samples, ages = np.vstack((samples, now)), np.append(ages, dt)
        phases = self.replay_phases(samples, ages, omega, psi)
        # the span: the last catch_up_periods periods (from the sample at or before it)
        start = phases[-1] - c.catch_up_periods * _TWO_PI
        first = max(0, int(np.searchsorted(phases, start, side="right")) - 1)
        samples, ages, phases = samples[first:], ages[first:], phases[first:]
        g_p, g_q = x[L.goal_position], x[L.goal_quaternion]
        w, P = L.view(x, "weights"), L.view(x, "covariance")
        if zeta == 1.0:  # (the usual case: gamma is 0 while the DMP waits) the batch form
            _replay_batch(self, w, P, samples, ages, phases, omega, g_p, g_q)
        else:
            self._replay(w, P, samples, ages, phases, omega, g_p, g_q, zeta)
        replayed = float(phases[-1] - phases[0]) if len(phases) > 1 else 0.0
        x[L.learned_phase] += replayed
        x[L.replayed_phase] += replayed
        self.empty_buffer(x)
        x[L.phase] = psi % _TWO_PI
        x[self._pose] = x[L.span("filter_position", "filter_quaternion")]
        x[self._scaled_twist] = x[self._filter_twist] / omega

    def _replay(self, w, P, samples, ages, phases, omega, g_p, g_q, zeta) -> None:
        """The replay of :meth:`catch_up`, cycle by cycle (the readable form): between
        consecutive kept samples ``a``, ``b`` (``cycles`` control cycles apart), each cycle's
        pose, twist and phase interpolated linearly, the acceleration that of the
        interpolated twist, and one RLS step (``eq:dmpupdate``) on ``w``, ``P`` in place."""
        c, dt = self.config, self.time_step
        for j in range(len(samples) - 1):
            a, b = samples[j], samples[j + 1]
            cycles = round((ages[j] - ages[j + 1]) / dt)
            if cycles < 1:
                continue
            acceleration = (b[7:] - a[7:]) / (cycles * dt)  # of the piecewise-linear twist
            q_b = pm.quat_same_hemisphere(b[3:7], a[3:7])
            for i in range(cycles):
                s = i / cycles
                p = a[:3] + s * (b[:3] - a[:3])
                q = pm.quat_normalize(a[3:7] + s * (q_b - a[3:7]))
                v = a[7:] + s * (b[7:] - a[7:])
                phi = phases[j] + s * (phases[j + 1] - phases[j])
                e_g = goal_error(g_p, g_q, p, q)
                f_d = forcing_target(e_g, v, acceleration, omega, self.alpha, self.beta)
                psi_k = periodic_kernels(phi, self.centers, self.widths)
                rls_update(w, P, psi_k, f_d, zeta, c.forgetting_factor)  # eq:dmpupdate

    def replay_phases(self, samples: np.ndarray, ages: np.ndarray, omega: float,
                      psi: float) -> np.ndarray:
        """The phase at which each buffered sample (``samples`` (n, 13) oldest first, their
        ``ages`` [s] at the end of the next cycle, the last one the filter now) is learned.

        The newest kept sample is at ``psi - Omega (age + tau)`` (``tau`` the filter delay,
        as every sample is learned); from it back, each past cycle is as long as the hand
        made it (:func:`past_cycle_lengths` on the kept samples, the rotation at the lever
        arm ``pose_math.ORIENTATION_LENGTH``, 0.1 m, the AFO's default, the period
        ``2 pi / Omega`` as the guess), and within a cycle
        the phase is linear in time: a person's cycles differ by several % (the phase of a
        2 s figure-eight replayed at one period drifted by 0.5 rad over a 7 % short cycle,
        and the DMP learned the drift: 11.5 mm RMS in the period after, 3.6 mm at the true
        phase, outside the loop). Where the samples run out (or the last sample, after the
        newest kept one) the phase is ``Omega`` x time."""
        period = _TWO_PI / omega
        kept = samples[:-1]
        newest = float(ages[-2]) if len(ages) > 1 else float(ages[-1])
        features = kept[:, :7] * pm.pose_feature_scale()  # (the default lever arm)
        spacing = self.catch_up_decimation * self.time_step
        cycles = math.ceil(self.config.catch_up_periods)
        lengths = past_cycle_lengths(features, spacing, period, cycles)
        anchor_ages = newest + np.concatenate(([0.0], np.cumsum(lengths)))
        phase0 = psi - omega * (newest + self.filter_delay)
        anchor_phases = phase0 - _TWO_PI * np.arange(len(anchor_ages))
        phases = np.interp(ages, anchor_ages, anchor_phases)  # (np.interp: ascending ages)
        older = ages > anchor_ages[-1]
        phases[older] = anchor_phases[-1] - omega * (ages[older] - anchor_ages[-1])
        younger = ages < newest
        phases[younger] = phase0 + omega * (newest - ages[younger])
        return phases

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

    def _learn(self, x: np.ndarray, pose: np.ndarray, learning_factor: float,
               omega: float, phi: float, hold: bool = False) -> None:  # fmt: skip
        """Filter the demonstration ``pose`` (7,) and take one RLS step (none with
        ``hold``), in place on ``x``."""
        L = self.layout
        p_m, q_m = pose[:3], pose[3:]
        # guard rail: a non-finite pose or a zero quaternion leaves filter and weights alone
        if not (np.all(np.isfinite(pose)) and np.linalg.norm(q_m) > 1e-6):
            return
        # the measured quaternion's sign kept continuous (q_w ~ 0 with the tool down); the
        # first sample is taken in the hemisphere of the goal (initial_state)
        q_prev = L.view(x, "previous_quaternion")
        q_m = pm.quat_same_hemisphere(pm.quat_normalize(q_m), q_prev)
        q_prev[:] = q_m
        p_hat, q_hat = L.view(x, "filter_position"), L.view(x, "filter_quaternion")
        v_hat = x[self._filter_twist]  # (v_hat, omega_hat)
        if x[L.filter_initialized] == 0.0:  # the filter starts at the first sample, at rest
            p_hat[:] = p_m
            q_hat[:] = q_m
            v_hat[:] = 0.0
            x[L.filter_initialized] = 1.0
        a_hat = filter_step(p_hat, q_hat, v_hat, p_m, q_m, self.omega_filter, self.time_step)
        zeta = float(learning_factor)
        if hold or not math.isfinite(zeta):  # guard rail: weights and covariances held
            return
        zeta = min(max(zeta, 0.0), 1.0)
        # f_d of the filtered demonstration, learned at the phase it was demonstrated at
        e_g = goal_error(x[L.goal_position], x[L.goal_quaternion], p_hat, q_hat)
        f_d = forcing_target(e_g, v_hat, a_hat, omega, self.alpha, self.beta)
        psi = periodic_kernels(phi - omega * self.filter_delay, self.centers, self.widths)
        w, P = L.view(x, "weights"), L.view(x, "covariance")
        rls_update(w, P, psi, f_d, zeta, self.config.forgetting_factor)  # eq:dmpupdate
        x[L.learned_phase] += omega * self.time_step  # how far the DMP has learned


def _replay_batch(core: PeriodicDMPCore, w, P, samples, ages, phases, omega, g_p, g_q) -> None:
    """:meth:`PeriodicDMPCore._replay` with ``zeta = 1``, all cycles at once (private; the
    same to rounding, tested). With ``zeta = 1`` the RLS of ``eq:dmpupdate`` is linear in
    ``Q = 1 / P`` and ``S = w Q``: ``P <- P / (lambda + Psi P)`` is ``Q <- lambda Q + Psi``,
    and ``w <- w + Psi P_new (f_d - w)`` is ``S <- lambda S + Psi f_d``. So after the
    cycles ``t = 0 .. n - 1``, ``Q_n = lambda^n Q_0 + sum_t lambda^(n-1-t) Psi_t`` and
    likewise ``S_n``, and ``w = S_n / Q_n``: one weighted sum instead of ``n`` updates (the
    replay of 20 s took ~0.4 s cycle by cycle, a control cycle's budget many times over)."""
    dt, lam = core.time_step, core.config.forgetting_factor
    rows = []
    for j in range(len(samples) - 1):
        cycles = round((ages[j] - ages[j + 1]) / dt)
        if cycles >= 1:
            rows.append((j, cycles))
    if not rows:
        return
    j_of = np.concatenate([np.full(m, j) for j, m in rows])
    s = np.concatenate([np.arange(m) / m for _, m in rows])
    m_of = np.concatenate([np.full(m, float(m)) for _, m in rows])
    a, b = samples[j_of], samples[j_of + 1]
    q_b = np.where((np.sum(a[:, 3:7] * b[:, 3:7], axis=1) < 0.0)[:, None], -b[:, 3:7],
                   b[:, 3:7])  # quat_same_hemisphere, row by row
    p = a[:, :3] + s[:, None] * (b[:, :3] - a[:, :3])
    q = a[:, 3:7] + s[:, None] * (q_b - a[:, 3:7])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    v = a[:, 7:] + s[:, None] * (b[:, 7:] - a[:, 7:])
    acceleration = (b[:, 7:] - a[:, 7:]) / (m_of[:, None] * dt)
    phi = phases[j_of] + s * (phases[j_of + 1] - phases[j_of])
    e_g = np.empty((len(s), 6))
    e_g[:, :3] = g_p - p
    e_g[:, 3:] = _rotation_vectors(g_q, q)  # 2 Log(g_q * conj(q)), shortest
    f_d = forcing_target(e_g, v, acceleration, omega, core.alpha, core.beta)  # (n, 6)
    psi = np.exp(core.widths * (np.cos(phi[:, None] - core.centers) - 1.0))  # (n, N)
    n = len(s)
    decay = lam ** (n - 1 - np.arange(n))  # lambda^(n-1-t)
    Q0 = 1.0 / P
    Q = lam ** n * Q0 + (decay @ psi)[None, :]  # (6, N): the same Psi on every row
    S = lam ** n * (w * Q0) + ((decay[:, None] * f_d).T @ psi)  # (6, N)
    P[:] = 1.0 / Q
    w[:] = S / Q


def _rotation_vectors(g_q: np.ndarray, q: np.ndarray) -> np.ndarray:
    """``2 Log(g_q * conj(q_t))`` for the rows ``q_t`` of ``q`` (n, 4): the shortest rotation
    (the product taken with ``w >= 0``), base frame, (n, 3) (``goal_error``'s rotation)."""
    gw, gx, gy, gz = g_q
    qw, qx, qy, qz = q[:, 0], -q[:, 1], -q[:, 2], -q[:, 3]  # conj(q)
    w = gw * qw - gx * qx - gy * qy - gz * qz
    r = np.column_stack((gw * qx + gx * qw + gy * qz - gz * qy,
                         gw * qy - gx * qz + gy * qw + gz * qx,
                         gw * qz + gx * qy - gy * qx + gz * qw))  # fmt: skip
    flip = w < 0.0
    w = np.where(flip, -w, w)
    r[flip] = -r[flip]
    nv = np.linalg.norm(r, axis=1)
    safe = nv > 1e-12
    scale = np.where(safe, 2.0 * np.arctan2(nv, w) / np.where(safe, nv, 1.0),
                     2.0 / np.maximum(w, 1e-12))
    return r * scale[:, None]
