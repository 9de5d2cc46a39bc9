"""The locked periodic DMP catching up: what the hand did while the DMP waited, learned
when the demonstration phase is found. Drake-free.

Not in the paper. The AFO's fundamental selector finds the demonstration phase some periods
into the strokes; a locked DMP waits at the hand until then
(:mod:`~drake_vic.control.periodic_dmp_phase_lock`), and thrown away, those strokes cost a
period of learning. With ``DMPConfig.catch_up_periods > 0`` it keeps the filtered
demonstration ``(p_hat, q_hat, v_hat, omega_hat)`` of the last ``catch_up_window`` seconds,
one row every ``catch_up_sample_time`` (state ``demonstration_buffer``, a ring), and on the
cycle the phase is found it learns the last ``catch_up_periods`` periods of it by the RLS of
``eq:dmpupdate``: every control cycle again, the samples interpolated linearly (the
acceleration that of the interpolated twist), the goal ``g`` where the DMP waits. The newest
sample's phase is ``psi - Omega (age + tau)``; back from it each past cycle is as long as
the hand made it (:func:`past_cycle_lengths`), the phase linear in time within it. Then the
DMP runs on from the demonstration: phase ``psi``, pose and twist the filter's.
``learned_phase`` counts the replay; ``replayed_phase`` keeps its part, which a wait does not
count (a phase caught up and lost before a period is learned live is forgotten).

With ``zeta = 1`` the replay is one weighted sum (:func:`_replay_batch`: the RLS is linear
in ``1 / P`` and ``w / P``), tested against the cycle-by-cycle :meth:`CatchUp._replay`.
Measurements: docs/design/periodic_dmp.md.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control import pose_math as pm
from drake_vic.control.periodic_dmp_equations import (
    forcing_target,
    goal_error,
    goal_product,
    periodic_kernels,
    rls_update,
)
from drake_vic.control.quaternion_floats import product

__all__ = ["CatchUp", "past_cycle_lengths"]

_TWO_PI = 2.0 * math.pi
_BUFFER_COLUMNS = 13  # (p_hat, q_hat, v_hat, omega_hat)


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




class CatchUp:
    """The catch-up's buffer and replay: a base of ``PeriodicDMPCore``, reading its
    ``config``, ``layout``, gains and kernels (off unless ``catches_up``)."""

    def _catch_up_parts(self, config, time_step: float) -> dict:
        """Set ``catches_up``, ``catch_up_decimation`` (cycles per kept row) and
        ``catch_up_rows`` (the ring's length); the state parts the catch-up adds."""
        self.catches_up = config.catch_up_periods > 0.0 and config.phase_coupling > 0.0
        self.catch_up_decimation = max(1, round(config.catch_up_sample_time / time_step))
        self.catch_up_rows = (
            math.ceil(config.catch_up_window / (self.catch_up_decimation * time_step)) + 1
            if self.catches_up else 0)  # fmt: skip
        if not self.catches_up:
            return {}
        return dict(replayed_phase=(), buffer_count=(), buffer_clock=(),
                    demonstration_buffer=(self.catch_up_rows, _BUFFER_COLUMNS))  # fmt: skip

    def record_demonstration(self, x: np.ndarray) -> None:
        """Keep the filter's ``(p_hat, q_hat, v_hat, omega_hat)`` of state ``x`` in the
        ring buffer every ``catch_up_decimation`` cycles, in place (called each cycle the
        DMP waits at the hand; nothing without ``catches_up``)."""
        L = self.layout
        if not self.catches_up:
            return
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
        last_product = L.view(x, "learning_goal_product")  # f_d's log, continuous
        if zeta == 1.0:  # (the usual case: gamma is 0 while the DMP waits) the batch form
            _replay_batch(self, w, P, samples, ages, phases, omega, g_p, g_q, last_product)
        else:
            self._replay(w, P, samples, ages, phases, omega, g_p, g_q, zeta, last_product)
        replayed = float(phases[-1] - phases[0]) if len(phases) > 1 else 0.0
        x[L.learned_phase] += replayed
        x[L.replayed_phase] += replayed
        self.empty_buffer(x)
        x[L.phase] = psi % _TWO_PI
        x[self._pose] = x[L.span("filter_position", "filter_quaternion")]
        x[self._scaled_twist] = x[self._filter_twist] / omega
        x[L.integration_goal_product] = (1.0, 0.0, 0.0, 0.0)  # q = g: the shortest again

    def _replay(self, w, P, samples, ages, phases, omega, g_p, g_q, zeta,
                last_product) -> None:
        """The replay of :meth:`catch_up`, cycle by cycle (the readable form): between
        consecutive kept samples ``a``, ``b`` (``cycles`` control cycles apart), each cycle's
        pose, twist and phase interpolated linearly, the acceleration that of the
        interpolated twist, and one RLS step (``eq:dmpupdate``) on ``w``, ``P`` in place.
        ``f_d``'s log is continuous in time order (``last_product`` (4,), read and written: the
        last product, as the live cycle's). The goal is where the newest sample is, so the
        chain is anchored there: the kept samples' products, from the newest back, each in
        the hemisphere of the next (the newest in that of ``last_product``), give the first
        cycle's hemisphere; from it each cycle's is continuous with the one before."""
        c, dt = self.config, self.time_step
        anchor = last_product.copy()
        for row in samples[::-1]:
            anchor = goal_product(g_q, row[3:7], anchor)
        first = True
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
                if first:  # (the chain's hemisphere for the first cycle: the anchor)
                    last_product[:] = anchor
                    first = False
                e_g = goal_error(g_p, g_q, p, q, previous_product=last_product)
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
        the phase is linear in time (a person's cycles differ by several %). Where the
        samples run out (or the last sample, after the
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


def _replay_batch(core: CatchUp, w, P, samples, ages, phases, omega, g_p, g_q,
                  last_product) -> None:
    """:meth:`PeriodicDMPCore._replay` with ``zeta = 1``, all cycles at once (private; the
    same to rounding, tested). With ``zeta = 1`` the RLS of ``eq:dmpupdate`` is linear in
    ``Q = 1 / P`` and ``S = w Q``: ``P <- P / (lambda + Psi P)`` is ``Q <- lambda Q + Psi``,
    and ``w <- w + Psi P_new (f_d - w)`` is ``S <- lambda S + Psi f_d``. So after the
    cycles ``t = 0 .. n - 1``, ``Q_n = lambda^n Q_0 + sum_t lambda^(n-1-t) Psi_t`` and
    likewise ``S_n``, and ``w = S_n / Q_n``: one weighted sum instead of ``n`` updates.
    ``f_d``'s log continuous in time order, anchored at the newest cycle
    (:func:`_rotation_vectors`; ``last_product`` (4,) read and written as :meth:`_replay`)."""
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
    e_g[:, 3:] = _rotation_vectors(g_q, q, last_product)  # 2 Log(g_q * conj(q)), continuous
    f_d = forcing_target(e_g, v, acceleration, omega, core.alpha, core.beta)  # (n, 6)
    psi = np.exp(core.widths * (np.cos(phi[:, None] - core.centers) - 1.0))  # (n, N)
    n = len(s)
    decay = lam ** (n - 1 - np.arange(n))  # lambda^(n-1-t)
    Q0 = 1.0 / P
    Q = lam ** n * Q0 + (decay @ psi)[None, :]  # (6, N): the same Psi on every row
    S = lam ** n * (w * Q0) + ((decay[:, None] * f_d).T @ psi)  # (6, N)
    P[:] = 1.0 / Q
    w[:] = S / Q


def _rotation_vectors(g_q: np.ndarray, q: np.ndarray, last_product: np.ndarray) -> np.ndarray:
    """``2 Log(g_q * conj(q_t))`` for the rows ``q_t`` of ``q`` (n, 4), oldest first, base
    frame, (n, 3), the log continuous in time (``goal_error``'s with a previous product):
    the newest product in the hemisphere of ``last_product`` (4,), each older one in that of the
    next newer; ``last_product`` is then set to the newest (read and written)."""
    # the float product of quaternion_floats on columns: numpy arrays in, arrays out
    w, x, y, z = product(*g_q, q[:, 0], -q[:, 1], -q[:, 2], -q[:, 3])  # g_q * conj(q)
    r = np.column_stack((x, y, z))
    # sign_t = sign_newest x the flips between neighbours from t up to the newest
    p = np.column_stack((w, r))
    flips = np.where(np.sum(p[:-1] * p[1:], axis=1) < 0.0, -1.0, 1.0)
    newest = -1.0 if float(p[-1] @ last_product) < 0.0 else 1.0
    sign = newest * np.append(np.cumprod(flips[::-1])[::-1], 1.0)
    flip = sign < 0.0
    w = np.where(flip, -w, w)
    r[flip] = -r[flip]
    last_product[:] = (w[-1], *r[-1])
    nv = np.linalg.norm(r, axis=1)
    safe = nv > 1e-12
    scale = np.where(safe, 2.0 * np.arctan2(nv, w) / np.where(safe, nv, 1.0),
                     2.0 / np.where(np.abs(w) > 1e-12, w, np.inf))
    return r * scale[:, None]
