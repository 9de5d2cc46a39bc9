"""How a person's periodic hand motion runs in time (Drake-free): the period that varies from
stroke to stroke and drifts, the amplitude that varies, the slowing down and resting at the
ends of a stroke, and a hesitation.

The simulated operator (:mod:`drake_vic.sim.operator`) moves its hand along a closed path
``path(psi)`` of period 1 in the *path phase* ``psi`` (in cycles). Today's operator runs
``psi = tau / T`` exactly; :class:`HandTiming` makes ``psi(tau)`` human-like, all seeded
and deterministic:

* **cycle periods** ``T_k = T (1 + drift k / (N - 1)) (1 + jitter n_k)``, ``k < N``
  (``N = ceil(cycles)``; ``n_k`` standard normal, clipped at 3): the period drifts linearly
  from ``T`` at the first cycle to ``T (1 + drift)`` at the last, with cycle-to-cycle
  variability of relative std ``jitter``;
* **the cycle phase** ``phi`` (in cycles, continuous and increasing): cycle ``k`` runs from
  ``phi = k`` to ``k + 1`` in exactly ``T_k`` seconds. The time of phase ``k + u``
  (``u`` in [0, 1]) is ``t_k + T_k u + (B_k - T_k) u (1 - u)^3 - (B_{k+1} - T_k) u^3 (1 - u)``
  with ``t_k = T_0 + ... + T_{k-1}`` and the boundary periods ``B_k = (T_{k-1} + T_k) / 2``
  (``B_0 = T_0``, ``B_N = T_{N-1}``): the two correction terms integrate to zero over the
  cycle and make ``dtau/dphi`` equal ``B_k`` at both sides of each boundary, so the hand's
  speed has no step when the period changes (the phase is the integral of a continuous
  frequency; the hand never jumps). Past the last cycle the period stays ``T_{N-1}``;
* **dwell** ``d``: in each cycle the path phase stands still for ``d / 2`` of the cycle at
  each of the two stroke ends (``psi = k + 1/4`` and ``k + 3/4``: the turning points of
  ``line`` and ``tilt``, the lobe tips of ``figure8``, 90 and 270 degrees on a ``circle``)
  and advances at ``1 / (1 - d)`` times the cycle rate in between, so a line is today's
  sinusoid (which slows down toward the ends) squeezed into the moving time, followed by a
  rest; ``d = 0`` is today's sinusoid. On a line or a tilt the hand's speed is zero where it
  stops, so it stays continuous; on a circle or figure-eight the hand stops from speed;
* **hesitation**: at the first stroke end of cycle ``hesitation_cycle``
  (``phi = k + 1/4``) the hand pauses ``hesitation_duration`` seconds. A pause is not a
  cycle: it is not counted in that cycle's period (:meth:`HandTiming.cycle_periods`), only
  in its time (:meth:`HandTiming.time_of_phase`);
* **amplitude** ``A(phi) = A_k + (A_{k+1} - A_k) (3 u^2 - 2 u^3)``, ``A_k = 1 + jitter m_k``
  (``m_k`` standard normal, clipped at 3): a factor on the path's size, ``A_k`` at the start
  of cycle ``k``, smooth in between (each stroke end has its own reach).

The periods and the amplitudes are drawn from separate seeded streams, so switching the
amplitude variability on does not change the periods.
"""

# No ``from __future__ import annotations``: yaml_load_typed needs real field types.

import math
from dataclasses import dataclass

import numpy as np

from drake_vic.config_util import ConfigError, require_in_range, require_nonnegative

__all__ = ["HumanConfig", "HandTiming"]

CLIP_SIGMA = 3.0  # the normal draws are clipped at 3 std (no negative periods or sizes)


@dataclass
class HumanConfig:
    """How human-like one demonstration is (all off by default: today's exact repetition)."""

    period_jitter: float = 0.0  # relative std of each cycle's period [1] (0.05: +-5 %)
    amplitude_jitter: float = 0.0  # relative std of each cycle's size [1]
    period_drift: float = 0.0  # relative change of the period, first to last cycle [1]
    dwell: float = 0.0  # fraction of each cycle resting at the two stroke ends [1]
    hesitation_cycle: int = -1  # the cycle (0 = first) with a pause at its first stroke end; -1: none
    hesitation_duration: float = 0.0  # s, length of that pause
    seed: int = 0  # seed of the period and amplitude draws
    # When the person lets go (off: when the drawn cycles are done). A person who feels the
    # robot take over (the paper: "the stiffness is perceived back by the human") lets go
    # a moment later instead of going on against it: on, the hand releases
    # ``release_delay`` seconds after the robot's autonomy first reached AUTONOMY_FELT, at
    # the latest when the drawn cycles are done (the operator's ``perceived_autonomy``
    # input, :class:`~drake_vic.sim.operator.SimulatedOperator`).
    release_when_autonomous: bool = False
    release_delay: float = 1.0  # [s] (a reaction, and a moment to make sure)

    @property
    def active(self) -> bool:
        """Whether the timing differs from an exact sinusoidal repetition (the release
        option is not timing)."""
        return (self.period_jitter > 0.0 or self.amplitude_jitter > 0.0
                or self.period_drift != 0.0 or self.dwell > 0.0
                or (self.hesitation_cycle >= 0 and self.hesitation_duration > 0.0))

    def validate(self, where: str, cycles: float | None = None) -> None:
        """Raise ConfigError naming ``{where}.<field>``; ``cycles``: the demonstration's."""
        # up to 10 % std (30 % at the clip): dtau/dphi stays > 0 across every boundary
        require_in_range(f"{where}.period_jitter", self.period_jitter, 0.0, 0.1)
        require_in_range(f"{where}.amplitude_jitter", self.amplitude_jitter, 0.0, 0.2)
        require_in_range(f"{where}.period_drift", self.period_drift, -0.5, 0.5)
        require_in_range(f"{where}.dwell", self.dwell, 0.0, 0.5)
        require_in_range(f"{where}.hesitation_duration", self.hesitation_duration, 0.0, 30.0)
        require_nonnegative(f"{where}.seed", self.seed)
        require_in_range(f"{where}.release_delay", self.release_delay, 0.0, 30.0)
        n = None if cycles is None else max(1, math.ceil(cycles))
        if self.hesitation_cycle != -1 and not (
                self.hesitation_cycle >= 0 and (n is None or self.hesitation_cycle < n)):
            allowed = "-1 (none) or a cycle >= 0" if n is None else f"-1 (none) or 0 .. {n - 1}"
            raise ConfigError(
                f"{where}.hesitation_cycle = {self.hesitation_cycle}: expected {allowed}")


def _smoothstep(u: float) -> float:
    return u * u * (3.0 - 2.0 * u)


class HandTiming:
    """The phase of one demonstration over time (module docstring): ``period`` [s] is the
    first cycle's nominal period, ``cycles`` the number demonstrated (may be fractional).

    ``tau`` is the time since the start of the periodic path [s]; phases are in cycles.
    """

    def __init__(self, period: float, cycles: float, human: HumanConfig):
        self.period = float(period)
        self.cycles = float(cycles)
        self.human = human
        n = max(1, math.ceil(self.cycles))
        rng_period = np.random.default_rng([int(human.seed), 0])
        rng_amplitude = np.random.default_rng([int(human.seed), 1])
        draws_T = np.clip(rng_period.standard_normal(n), -CLIP_SIGMA, CLIP_SIGMA)
        draws_A = np.clip(rng_amplitude.standard_normal(n + 1), -CLIP_SIGMA, CLIP_SIGMA)
        ramp = np.arange(n) / (n - 1) if n > 1 else np.zeros(1)
        # T_k: the drift from T to T (1 + drift), times the cycle's own variability
        self.T = self.period * (1.0 + human.period_drift * ramp) * (1.0 + human.period_jitter
                                                                    * draws_T)
        self.A = 1.0 + human.amplitude_jitter * draws_A  # A_0 .. A_N
        self.t = np.concatenate([[0.0], np.cumsum(self.T)])  # t_k, cycle starts (no pause)
        self.B = np.concatenate([[self.T[0]], 0.5 * (self.T[:-1] + self.T[1:]), [self.T[-1]]])
        self.n = n
        h = human.hesitation_duration if human.hesitation_cycle >= 0 else 0.0
        self.pause = float(h)
        self.pause_phase = human.hesitation_cycle + 0.25  # phi at which the hand pauses
        self.pause_time = self._time_no_pause(self.pause_phase) if h > 0.0 else math.inf

    # --- phase -> time ---------------------------------------------------------------
    def _cycle_terms(self, k: int) -> tuple[float, float, float, float]:
        """``(t_k, T_k, B_k - T_k, B_{k+1} - T_k)`` of cycle ``k`` (past the last: its
        period, no correction)."""
        if k >= self.n:
            T = float(self.T[-1])
            return float(self.t[-1]) + (k - self.n) * T, T, 0.0, 0.0
        T = float(self.T[k])
        return float(self.t[k]), T, float(self.B[k]) - T, float(self.B[k + 1]) - T

    def _time_no_pause(self, phi: float) -> float:
        k = int(math.floor(phi))
        u = phi - k
        t_k, T, a, b = self._cycle_terms(k)
        return t_k + T * u + a * u * (1.0 - u) ** 3 - b * u ** 3 * (1.0 - u)

    def time_of_phase(self, phi: float) -> float:
        """``tau(phi)`` [s] for ``phi >= 0`` [cycles]."""
        tau = self._time_no_pause(phi)
        return tau + self.pause if phi > self.pause_phase else tau

    @property
    def duration(self) -> float:
        """The demonstrated time [s]: the time of phase ``cycles``."""
        return self.time_of_phase(self.cycles)

    def cycle_periods(self) -> list[float]:
        """The demonstrated period of each complete cycle [s], the hand's own: a pause is
        not part of it (the cycle's time from start to end less the pause in it)."""
        out = []
        for k in range(int(math.floor(self.cycles + 1e-9))):
            span = self.time_of_phase(k + 1.0) - self.time_of_phase(float(k))
            out.append(span - self.pause if k < self.pause_phase < k + 1.0 else span)
        return out

    # --- time -> phase ---------------------------------------------------------------
    def phase(self, tau: float) -> float:
        """The cycle phase ``phi(tau)`` [cycles] (the inverse of :meth:`time_of_phase`),
        continuous and non-decreasing; ``tau < 0`` is phase 0."""
        if tau <= 0.0:
            return 0.0
        if tau >= self.pause_time:
            if tau < self.pause_time + self.pause:
                return self.pause_phase
            tau -= self.pause
        if tau >= self.t[-1]:
            return self.n + (tau - float(self.t[-1])) / float(self.T[-1])
        k = int(np.searchsorted(self.t, tau, side="right")) - 1
        t_k, T, a, b = self._cycle_terms(k)
        # Newton on u (the time of the phase is increasing in u: dtau/du >= 0.4 T_k)
        u = min(max((tau - t_k) / T, 0.0), 1.0)
        for _ in range(20):
            f = t_k + T * u + a * u * (1.0 - u) ** 3 - b * u ** 3 * (1.0 - u) - tau
            df = T + a * (1.0 - u) ** 2 * (1.0 - 4.0 * u) - b * u * u * (3.0 - 4.0 * u)
            step = f / df
            u = min(max(u - step, 0.0), 1.0)
            if abs(step) < 1e-15:
                break
        return k + u

    def amplitude(self, phi: float) -> float:
        """The size factor ``A(phi)`` [1]."""
        k = int(math.floor(phi))
        if k >= self.n:
            return float(self.A[-1])
        a0, a1 = float(self.A[k]), float(self.A[k + 1])
        return a0 + (a1 - a0) * _smoothstep(phi - k)

    def path_phase(self, phi: float) -> float:
        """The path phase ``psi`` [cycles] of the cycle phase ``phi``: the dwell's rests at
        the stroke ends ``k + 1/4`` and ``k + 3/4``."""
        d = self.human.dwell
        if d <= 0.0:
            return phi
        k = math.floor(phi)
        u = phi - k
        rested = (min(max(u - 0.25 * (1.0 - d), 0.0), 0.5 * d)
                  + min(max(u - (0.75 - 0.25 * d), 0.0), 0.5 * d))
        return k + (u - rested) / (1.0 - d)

    def __call__(self, tau: float) -> tuple[float, float]:
        """``(psi, A)``: the path phase [cycles] and the size factor at time ``tau`` [s]."""
        phi = self.phase(tau)
        return self.path_phase(phi), self.amplitude(phi)
