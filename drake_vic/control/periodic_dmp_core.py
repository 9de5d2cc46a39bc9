"""The periodic DMP with incremental learning (paper Sec. II-B, ``ssec:pDMP``): its
configuration and its control cycle, Drake-free.

:class:`PeriodicDMPCore` keeps a position DMP (``eq:singledmp``) and a quaternion DMP
(``eq:quaterniondmp``) sharing the phase ``phi`` (``dphi/dt = Omega = 2 pi / T_d``; ``Omega``
an angular frequency, design notes), their forcing weights learned on line by the RLS of
``eq:dmpupdate`` from a filtered demonstration, in one flat state vector
(:attr:`PeriodicDMPCore.layout`). Its :meth:`~PeriodicDMPCore.step` is the one control
cycle: ``Omega`` from the period; the start, or the catch-up, when the demonstration phase
is found; the filter; one RLS step; the Euler integration; the wait at the hand. The maths
is in the modules it calls, each with its equations:

- :mod:`~drake_vic.control.periodic_dmp_equations`: kernels, ``f(phi)``, ``f_d``,
  ``eq:dmpupdate``, one Euler step of ``eq:singledmp`` + ``eq:quaterniondmp``;
- :mod:`~drake_vic.control.periodic_dmp_filter`: the demonstration's derivatives (SVF);
- :mod:`~drake_vic.control.periodic_dmp_phase_lock`: ``eq:phase_lock`` and the wait;
- :mod:`~drake_vic.control.periodic_dmp_catch_up`: the buffer and the replay.

The goal ``g`` is the initial pose (paper Sec. III-A), part of the state (a locked DMP moves
it to where it starts to learn). The spring's and ``f_d``'s ``2 Log(g * conj(q))`` is kept
continuous past 180 deg from ``g`` (a wrist turning +-90 deg from one extreme to the other),
each with its last product in the state (:mod:`~drake_vic.control.periodic_dmp_equations`).
Integration is semi-implicit Euler at ``time_step / integration_substeps`` with
``h = Omega dt``; ``phi`` integrates ``Omega``, so a change of the period changes the speed
only. Guard rails: a non-finite ``pose_measured`` (or a zero
quaternion) leaves the filter and the weights alone; a non-finite ``learning_factor`` the
weights (``zeta`` is clipped to [0, 1] otherwise); a non-finite or non-positive ``period``
keeps the last ``Omega``, a positive one is clipped to ``[min_period, max_period]``.

The per-cycle arithmetic is in three methods (:meth:`~PeriodicDMPCore._filter_demonstration`,
:meth:`~PeriodicDMPCore._learn_sample`, :meth:`~PeriodicDMPCore._integrate`) that the private
fast path (``_periodic_dmp_fast``) overrides in floats; everything else is written once here.
Accuracy and other measurements: docs/design/periodic_dmp.md.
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
from drake_vic.control.periodic_dmp_catch_up import CatchUp
from drake_vic.control.periodic_dmp_equations import (
    dmp_integrate,
    forcing_target,
    forcing_term,
    goal_error,
    goal_product,
    periodic_kernels,
    rls_update,
)
from drake_vic.control.periodic_dmp_filter import filter_delay, filter_step
from drake_vic.control.periodic_dmp_phase_lock import PhaseLock
from drake_vic.control.state_layout import StateLayout

__all__ = ["DMPConfig", "PeriodicDMPCore"]

_TWO_PI = 2.0 * math.pi
_IDENTITY = (1.0, 0.0, 0.0, 0.0)  # g * conj(q) with q = g; in its hemisphere: the shortest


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
    min_period: float = 0.5  # smallest accepted T_d; shorter inputs are clipped [s]
    max_period: float = 60.0  # largest accepted T_d; longer inputs are clipped [s]
    integration_substeps: int = 1  # Euler sub-steps of the DMP per control period [-]
    # Option (0 = the paper's uncoupled phase, dphi/dt = Omega): while learning, lock the
    # phase to the AFO's demonstration phase psi (the paper's first future work;
    # eq:phase_lock, periodic_dmp_phase_lock.py) with this gain [rad/s]
    phase_coupling: float = 0.0
    # the lock's correction of dphi/dt is at most this fraction of Omega [1]
    phase_coupling_limit: float = 0.5
    # Option (0 = off; read only with phase_coupling > 0, as only a locked DMP waits at the
    # hand: uncoupled it learns from the first stroke): while it waits at the hand the DMP
    # keeps the filtered demonstration of the last catch_up_window seconds, sampled every
    # catch_up_sample_time; when the demonstration phase is found it learns at once the
    # last catch_up_periods periods of it, at the phases psi gives them back in time
    # (periodic_dmp_catch_up.py), instead of starting from nothing then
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


class PeriodicDMPCore(PhaseLock, CatchUp):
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
    ``learning_goal_product``    4      ``g * conj(q_hat)`` of the last sample learned,
                                        its sign continuous (periodic_dmp_equations)
    ``integration_goal_product`` 4      ``g * conj(q)`` of the last Euler step, likewise
    ===========================  =====  ================================================

    With ``catch_up_periods > 0`` (the catch-up, ``periodic_dmp_catch_up``) four parts follow:

    ===========================  =====  ================================================
    ``replayed_phase``           1      the part of ``learned_phase`` caught up [rad]
    ``buffer_count``             1      samples kept since the buffer was last emptied
    ``buffer_clock``             1      cycles since the last sample kept, modulo the
                                        decimation
    ``demonstration_buffer``     R x 13 ring buffer of ``(p_hat, q_hat, v_hat, omega_hat)``
                                        of the filter, one row per kept sample
    ===========================  =====  ================================================

    ``phase``, ``omega``, ``filter_initialized`` and ``learned_phase`` are scalars
    (``x[layout.omega]`` is a number), ``weights`` and ``covariance`` (6, N) arrays
    (``layout.view(x, "weights")``).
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
        pose = _checked_pose(initial_pose)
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
        self.locked = config.phase_coupling > 0.0  # eq:phase_lock (periodic_dmp_phase_lock)
        self.omega_filter = _TWO_PI * config.filter_cutoff_hz
        # each sample is learned at phi - Omega tau (periodic_dmp_filter)
        self.filter_delay = filter_delay(self.omega_filter, self.time_step)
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
            learning_goal_product=4, integration_goal_product=4,
        )  # fmt: skip
        parts.update(self._catch_up_parts(config, self.time_step))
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
        x[L.learning_goal_product] = x[L.integration_goal_product] = _IDENTITY  # q = g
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

    def learned_task(self, x: np.ndarray) -> np.ndarray:
        """``(w, P, g, Omega)`` of state ``x``, shape (12 N + 8,): what a task library keeps
        (:mod:`~drake_vic.control.task_library`)."""
        L = self.layout
        return np.concatenate((x[L.weights], x[L.covariance],
                               x[L.span("goal_position", "goal_quaternion")], [x[L.omega]]))

    def recall(self, x: np.ndarray, weights, covariance, goal, phase: float) -> None:
        """Take a stored task into ``x`` in place (:mod:`~drake_vic.control.task_recall`):
        its weights and covariances (6 N each, row-major), its goal ``g`` (7) and the phase
        ``phi`` the person is at; it counts as one period learned (the DMP no longer waits
        at the hand). The pose stays where it is, the logs' last products are those of the
        new ``g``."""
        L = self.layout
        x[L.weights] = weights
        x[L.covariance] = covariance
        x[L.span("goal_position", "goal_quaternion")] = goal
        g_q = x[L.goal_quaternion]
        x[L.learning_goal_product] = goal_product(g_q, x[L.filter_quaternion], _IDENTITY)
        x[L.integration_goal_product] = goal_product(g_q, x[L.q], _IDENTITY)
        x[L.learned_phase] = max(float(x[L.learned_phase]), _TWO_PI)
        if self.catches_up:
            x[L.replayed_phase] = 0.0
        x[L.phase] = math.fmod(float(phase), _TWO_PI) % _TWO_PI

    def forget(self, x: np.ndarray) -> None:
        """A recalled task dropped: ``x`` in place as if nothing had been learned (weights
        zero, covariances ``P(0)``, at rest at the filtered hand, its goal there)."""
        L = self.layout
        x[L.weights] = 0.0
        x[L.covariance] = self.config.initial_covariance
        x[L.learned_phase] = 0.0
        if self.catches_up:
            x[L.replayed_phase] = 0.0
        self.follow_demonstration(x)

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

        Order: update ``Omega`` from ``period``; with the phase locked, start at (or catch
        up to) a demonstration phase found; filter ``pose_measured``; one RLS step
        (``eq:dmpupdate``) at the lag-compensated phase; integrate the DMP
        (``eq:singledmp``, ``eq:quaterniondmp``) with the new weights from ``phi``; wait at
        the hand while learning is held before a period is learned.
        ``out`` (shape (layout.size,), may be ``x`` itself) is written and returned if
        given; otherwise ``x`` is left unchanged and a new array is returned.
        ``demonstration_phase`` (``psi`` [rad]) is read with ``phase_coupling > 0`` only
        (``eq:phase_lock``); ``None``: no lock this cycle; non-finite: no lock, and no
        learning (weights and covariances held: :meth:`holds_learning`).
        """
        L, c, psi = self.layout, self.config, demonstration_phase
        if out is None:
            out = x.copy()
        elif out is not x:
            out[:] = x
        self._take_period(out, period)
        omega = float(out[L.omega])
        locked = self.locked  # (uncoupled, the lock's rules are all off: not asked)
        if locked and self.catches_up_now(out, learning_factor, psi):
            self.catch_up(out, learning_factor, psi)  # (the phase: psi)
        elif locked and self.starts_at_demonstration_phase(out, learning_factor, psi):
            out[L.phase] = float(psi)
            self.empty_buffer(out)  # (the wait is over: a later one starts a new buffer)
        phi = float(out[L.phase])
        acceleration = self._filter_demonstration(out, pose_measured)
        zeta = float(learning_factor)
        # guard rails: an invalid pose, a non-finite zeta or no phase hold the weights
        if (acceleration is not None and math.isfinite(zeta)
                and not (locked and self.holds_learning(psi))):
            self._learn_sample(out, acceleration, min(max(zeta, 0.0), 1.0), omega, phi)
            out[L.learned_phase] += omega * self.time_step  # how far the DMP has learned
        m = c.integration_substeps
        h = omega * self.time_step / m  # h = Omega dt of eq:singledmp, eq:quaterniondmp
        rate = self.phase_rate(phi, omega, learning_factor, psi) if locked else omega
        phi = self._integrate(out, phi, h, rate * self.time_step / m, m)
        out[L.phase] = math.fmod(phi, _TWO_PI)
        if locked and self.waits_at_demonstration(out, psi):
            self.follow_demonstration(out)
            self.record_demonstration(out)  # (the catch-up's buffer; nothing if off)
        return out

    def _take_period(self, x: np.ndarray, period: float) -> None:
        """``Omega = 2 pi / T_d`` (``eq:singledmp``) into ``x``, ``T_d`` clipped to
        ``[min_period, max_period]``; the last valid one is kept (guard rail)."""
        period = float(period)
        if math.isfinite(period) and period > 0.0:
            c = self.config
            x[self.layout.omega] = _TWO_PI / min(max(period, c.min_period), c.max_period)

    # -- the per-cycle arithmetic (the fast path overrides these three) ---------------

    def _filter_demonstration(self, x: np.ndarray, pose_measured) -> np.ndarray | None:
        """One step of the demonstration filter on ``pose_measured`` (7,), in place on
        ``x``; returns its acceleration (6,), or ``None`` for a non-finite pose or a zero
        quaternion (guard rail: the filter left alone)."""
        L = self.layout
        pose = np.asarray(pose_measured, dtype=float)
        p_m, q_m = pose[:3], pose[3:]
        if not (np.all(np.isfinite(pose)) and np.linalg.norm(q_m) > 1e-6):
            return None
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
        return filter_step(p_hat, q_hat, v_hat, p_m, q_m, self.omega_filter, self.time_step)

    def _learn_sample(self, x: np.ndarray, acceleration, zeta: float, omega: float,
                      phi: float) -> None:
        """One RLS step (``eq:dmpupdate``, ``zeta`` in [0, 1]) towards ``f_d`` of the
        filtered demonstration (its ``acceleration`` (6,) from the filter), learned at the
        phase it was demonstrated at, ``phi - Omega tau``; in place on ``x``."""
        L = self.layout
        # e_g = (g - y_d, 2 Log(g * conj(q_d))), the log continuous with the last sample's
        e_g = goal_error(x[L.goal_position], x[L.goal_quaternion], x[L.filter_position],
                         x[L.filter_quaternion],
                         previous_product=L.view(x, "learning_goal_product"))  # fmt: skip
        f_d = forcing_target(e_g, x[self._filter_twist], acceleration, omega, self.alpha,
                             self.beta)  # fmt: skip
        psi = periodic_kernels(phi - omega * self.filter_delay, self.centers, self.widths)
        w, P = L.view(x, "weights"), L.view(x, "covariance")
        rls_update(w, P, psi, f_d, zeta, self.config.forgetting_factor)  # eq:dmpupdate

    def _integrate(self, x: np.ndarray, phi: float, h: float, h_phi: float,
                   substeps: int) -> float:
        """``substeps`` Euler steps of ``eq:singledmp`` + ``eq:quaterniondmp`` (``h = Omega
        dt``) with the weights of ``x``, from ``phi``, in place; returns the phase advanced
        by ``h_phi`` a step (not wrapped)."""
        L = self.layout
        y, q, w = L.view(x, "y"), L.view(x, "q"), L.view(x, "weights")
        g_p, g_q = x[L.goal_position], x[L.goal_quaternion]
        z_eta = x[self._scaled_twist]
        product = L.view(x, "integration_goal_product")  # the spring's log kept continuous
        for _ in range(substeps):
            f = forcing_term(w, periodic_kernels(phi, self.centers, self.widths))
            dmp_integrate(y, q, z_eta, f, g_p, g_q, h, self.alpha, self.alpha_beta,
                          goal_product=product)  # fmt: skip
            phi += h_phi  # dphi/dt = Omega, or eq:phase_lock
        return phi


def _checked_pose(initial_pose) -> np.ndarray:
    """``initial_pose`` as 7 floats, or a ValueError saying what is expected."""
    pose = np.asarray(initial_pose, dtype=float)
    if pose.shape != (7,) or not np.all(np.isfinite(pose)):
        raise ValueError(
            f"initial_pose: expected 7 finite numbers (p_xyz, q_wxyz), got {pose.tolist()}"
        )
    pm.check_unit_quaternion(pose[3:7], "initial_pose")
    return pose
