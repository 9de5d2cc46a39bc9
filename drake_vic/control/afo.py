"""Online period estimation: one adaptive frequency oscillator (AFO) per pose channel.

Paper Sec. II-C (``eq:oscillator``, ``eq:period``, ``eq:periodselector``,
``eq:sigmoid``), after Petrič et al. 2011 (the paper's reference ``petrivc2011line``),
with the learning factor ``zeta`` gating every adaptation, and the corrections of
the README, "Known differences from the paper":

* the signal model is the first-order Fourier series
  ``l_hat = alpha0 + alpha cos(phi) + beta sin(phi)`` (the paper prints
  ``alpha phi omega + beta cos(phi)``); with ``e = l - l_hat``::

      dphi/dt    = omega - zeta a e_c sin(phi)
      domega/dt  =       - zeta a e_c sin(phi)
      dalpha0/dt = zeta eta e    (or the mean of the last period, alpha0_period_mean)
      dalpha/dt  = zeta eta e cos(phi)
      dbeta/dt   = zeta eta e sin(phi)

  where ``e_c = e`` (the paper's law, the default) or, with
  ``AFOConfig.normalize_coupling``, ``e_c = e / A`` with ``A`` the channel's running
  amplitude (see :class:`AFOConfig`); with ``AFOConfig.coupling_limit = c > 0`` the
  coupling rate ``a e_c`` is clipped to ``[-c omega, c omega]`` (see below);
* ``omega`` is clipped to ``[omega_min, omega_max]``, ``|alpha|, |beta|`` to
  ``amplitude_bound``; the DC term ``alpha0`` is never clipped and starts at the first
  sample;
* the 7 channels are ``(p_x, p_y, p_z, q_w, q_x, q_y, q_z)`` of ``pose_measured``; the
  quaternion's sign is kept continuous (the hemisphere of the previous sample) so that
  the component signals have no fake jumps.

Discretisation: explicit Euler at the control period ``dt`` (all right-hand sides
evaluated at the old state), then the clips; ``phi`` is wrapped to ``[0, 2 pi)``. With
``a = 50``, ``|e| <= ~0.3`` and ``dt = 2 ms`` the largest per-step coupling
``a |e| dt`` is 0.03 rad, so no sub-steps are needed.

Period selector (``eq:periodselector``): ``T_d = T_k`` with
``k = argmax_i T_i lbar_i / max_j lbar_j`` and ``lbar_i = S(Var{l_i})``
(``eq:sigmoid``). ``Var{l_i}`` is the exact variance over a sliding window held as a
decimated ring buffer in the discrete state (default 25 Hz x 10 s = 250 samples per
channel): the window covers one full period of the slowest allowed motion
(``2 pi / omega_min = 9.0 s``), the variance is recomputed exactly (no running-sum drift,
which matters for ``q_w ~ 1``), and decimation keeps white sensor noise at its full
variance while the cost is paid once every 20 control cycles.

``zeta`` gates all adaptation: with ``zeta = 0`` the phase keeps turning at ``omega``
but ``omega, alpha0, alpha, beta``, the variance window and the residual statistic are
frozen, so ``T_i`` and ``T_d`` are constant (the first sample still sets ``alpha0``: that
is initialisation, not adaptation). ``zeta`` is clipped to ``[0, 1]``. A non-finite input
holds the whole state.

Approach transients and unfitted phases (options ``coupling_limit`` and
``alpha0_period_mean``, both off by default; the edge scenario needs both). Before a
demonstration the operator drags the tool to its start (~0.2 m in ~3 s), and at the start
of the motion nothing is fitted yet. Three effects then throw the oscillator off:

1. once ``a |e_c| > omega`` (a lag of alpha0 behind the step of more than
   ``omega / a ~ 3 cm``, or a whole unfitted 6 cm oscillation), the phase equation has a
   fixed point ``a e_c sin(phi) = omega``: the phase stalls and ``omega`` decays at the
   rate ``omega`` onto ``omega_min``;
2. the learned ``alpha0`` swings with an unfitted fundamental (its regressor is 1, twice
   the mean square of ``cos(phi)``), by up to the motion amplitude; a DC error ``e_0``
   enters the coupling as a once-per-period kick ``a e_0 sin(phi)`` and swings
   ``omega`` by ``~a e_0 / omega`` (0.5 mm already gives 1 % at T = 4 s);
3. while ``omega`` is wrong the fitted fundamental's phase ``theta = atan2(beta, alpha)``
   drifts; the frequency loop gain is ``~ a A cos(theta) / 2``, which changes sign for
   ``|theta| > 90 deg``, and ``omega`` then runs to a bound.

Replaying the logged edge-scenario signal (tuned profile) shows all three: ``p_y`` sat at
``omega_min`` until ~11 s, then ran to ``omega_max = pi`` with ``theta`` ~ 120 deg, where
the 4 s motion's fundamental gives no mean coupling (``pi`` is its 2nd harmonic) and the
channel ended at ~T/2. ``coupling_limit = c`` clips the coupling rate ``a e_c`` to
``[-c omega, c omega]`` in both equations, so that ``dphi/dt >= (1 - c) omega > 0`` and a
clipped lasting error drifts ``omega`` by only ~``c^2 omega / 2`` (against 1.); it also
bounds the adaptation speed of ``omega`` to ``c omega`` rad/s^2. ``alpha0_period_mean``
replaces the learned ``alpha0`` by the mean of the last estimated period of the signal
(against 2. and the step lag). With both (``c = 0.3``) the teaching sessions of the tests
(approach step, clipped sinusoid with a 2nd harmonic, T = 2.5-6.5 s, zeta falling to 0 at
20 s) and the logged signal are estimated within 3 % before zeta freezes them; ``c`` in
0.25-0.32 passed all of them, 0.2 and 0.4 did not (measured, see the tests).

Period readout (option ``period_readout``, ``"omega"`` = the paper's ``eq:period`` by
default). Once locked, the oscillator's phase advances exactly 2 pi per signal period,
but ``omega`` ripples with the unfitted harmonics: on the teaching signal of the tests
(stick-slip turnarounds, 2nd harmonic) learnt with zeta = 1 for 40 s, the tuned
profile's ``2 pi / omega`` swings by +-3.5 / 5.3 / 7.9 % at T = 3 / 4 / 5 s long after
the lock, so the value that zeta freezes is a lottery; and in a 20 s session the
oscillator is often still converging when zeta falls. ``"phase"`` (``T_i = 2 pi x
window time / phase advance`` over the last estimated period) removes the ripple
(0.5 / 1.0 / 1.4 % there) but lags by about half a period while ``omega`` converges,
which made the short sessions worse (up to 9.6 % at T = 5.5 s). ``"window"`` measures
the period of the signal in the variance window directly, with the YIN difference
function: it needs no lock, and from ~1.5 periods of motion in the window on it is
exact for any periodic signal. While zeta falls, the autonomous motion (run by the DMP at
the current T_d) feeds back into the measured signal: in the logs of the old readout the
measured period grew from 4.0 to 4.15 s (edge-t4) and 5.0 to 5.2 s (circle-t4) during
the handover, and the window readout followed it (1.7 / 2.2 % off at the freeze), so the
readout follows the window's value only at the rate ``zeta / tau``
(``window_period_time_constant`` tau = 0.3 s): at zeta = 1 it is 0.3 s behind, and it
stops learning as zeta falls like every other adaptation. Replays (tuned profile, the
largest error of T_d after zeta < 0.1; /tmp/afo_work2/eval.py): synthetic sessions of
the tests at T = 2.5-6.5 s: ``"omega"`` up to 2.95 %, ``"window"`` <= 0.01 %; edge-t4 /
circle-t4 with their logged zeta: 3.0 / 4.0 % -> 0.96 / 0.57 % (tau = 0.5 s: 1.4 /
0.4 %, 1.5 s: too slow, 3.3 % on the T = 4 s session). Cost: one FFT autocorrelation of
the window per window sample (~100 us every 20 cycles on this busy machine, +5 us per
cycle on average).

Measured on this machine (the paper's law, ``a = 50``): a 5 cm, T = 4 s demonstration
settles within 2 % in about 9 s; at 1-2 cm and T = 2.5 s it does not settle in 60 s. The
option ``normalize_coupling`` settles every case of 1-5 cm x 2.5-7 s tried within 6-24 s.
"""

# No ``from __future__ import annotations``: yaml_load_typed needs the dataclass field
# types as real types, not strings.

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from drake_vic.config_util import (
    ConfigError,
    require_in_range,
    require_nonnegative,
    require_positive,
)

__all__ = ["AFO", "AFOConfig", "AFOCore", "select_period", "variance_sigmoid"]

N_CHANNELS = 7
TWO_PI = 2.0 * math.pi
PERIOD_READOUTS = ("omega", "phase", "window")


@dataclasses.dataclass
class AFOConfig:
    """Parameters of the AFO bank and the period selector (defaults: paper Sec. III-A).

    ``initial_omega`` defaults to the geometric mean of the bounds,
    ``sqrt(0.7 pi) = 1.483 rad/s`` (``T = 4.24 s``): whatever the true period in the
    allowed range, the start is off by at most the same ratio (x2.1) either way.

    The sigmoid defaults (``a_l = 1e6 1/m^2``, ``sigma0^2 = 5e-6 m^2``) sit between a
    1 cm amplitude sinusoid (variance ``A^2/2 = 5e-5 m^2``, ``S = 1 - 3e-20``) and
    0.5 mm sensor noise (variance ``2.5e-7 m^2``, ``S = 0.0086``); ``S(0) = 0.0067``. The
    threshold is the variance of a 3.2 mm amplitude sinusoid. The same sigmoid serves the
    (unitless) quaternion components: a +-10 deg tilt moves a component by ~0.09
    (variance ~4e-3, counts), 0.1 deg of orientation noise by ~1e-3 (does not).
    """

    a: float = 50.0  # a, coupling of eq:oscillator [rad/s^2 per unit of l (m or 1)]
    eta: float = 1.0  # eta, learning coefficient of alpha0, alpha, beta [1/s]
    omega_min: float = 0.7  # lower bound on omega [rad/s] (Sec. III-A)
    omega_max: float = math.pi  # upper bound on omega [rad/s] (Sec. III-A)
    amplitude_bound: float = 0.3  # bound on |alpha|, |beta| [m or 1] (Sec. III-A)
    initial_omega: float = math.sqrt(0.7 * math.pi)  # omega(0) [rad/s], see docstring
    sigmoid_steepness: float = 1.0e6  # a_l of eq:sigmoid [1/m^2]
    sigmoid_threshold: float = 5.0e-6  # sigma0^2 of eq:sigmoid [m^2]
    variance_window: float = 10.0  # length of the Var{l_i} window [s]
    variance_sample_rate: float = 25.0  # decimated sample rate of that window [Hz]
    # Option (off = the paper's law): divide the error in the phase/frequency coupling by
    # the channel's amplitude sqrt(2 Var{l_i}), floored at normalize_min_amplitude, so
    # that the frequency adapts at the same rate whatever the unit and size of the motion.
    normalize_coupling: bool = False
    normalize_reference_amplitude: float = 0.05  # amplitude with the paper's gain [m or 1]
    normalize_min_amplitude: float = 0.005  # floor of that amplitude [m or 1]
    # Option (off = the paper's rule): in eq:periodselector ignore channels whose
    # oscillator does not yet fit its signal, i.e. whose mean squared AFO error exceeds
    # guard_max_residual_ratio x Var{l_i}. If no channel passes, the paper's rule is used.
    selector_guard: bool = False
    guard_max_residual_ratio: float = 0.25  # [1]
    guard_time_constant: float = 2.0  # time constant of the mean squared AFO error [s]
    # Option (0 = off, the paper's law; 0.3 with alpha0_period_mean, see the module
    # docstring): clip the coupling rate a e_c of eq:oscillator to
    # [-coupling_limit omega, coupling_limit omega]. With a bound < 1 the phase always
    # advances (dphi/dt >= (1 - coupling_limit) omega): a lasting error of one sign (the
    # approach to the demonstration, an unfitted motion) can no longer stall the phase,
    # which would make omega decay to omega_min at the rate omega.
    coupling_limit: float = 0.0  # [1]
    # Option (off = the paper's law, alpha0 learned with eta): alpha0 is instead the mean
    # of l_i over the last T_i = 2 pi / omega_i seconds (one estimated period; at most
    # variance_window), taken from the variance window each time a sample enters it. The
    # mean over one period is the DC of a periodic signal whatever its harmonics, it
    # does not swing with an unfitted fundamental (the learned alpha0 does, by up to the
    # motion amplitude, and the swing enters the frequency coupling as a once-per-period
    # kick a e_0 sin(phi)), and a change of rest position leaves it after one period.
    alpha0_period_mean: bool = False
    # Option ("omega" = the paper's eq:period, T_i = 2 pi / omega_i): where T_i is read.
    # "phase": T_i = 2 pi x (time over one estimated period) / (phase advance over it),
    # from the unwrapped phase sampled with the variance window; a locked phase advances
    # exactly 2 pi per signal period while omega ripples with the unfitted harmonics, so
    # this is unbiased once locked, but lags while omega converges. The phase counts only
    # while zeta > 0: zeta = 0 holds it.
    # "window": T_i is the first dip (below window_period_threshold) of the cumulative
    # mean normalised difference function of the signal in the variance window (the YIN
    # pitch estimator, de Cheveigne and Kawahara 2002), between 2 pi / omega_max and
    # 2 pi / omega_min, with parabolic interpolation; 2 pi / omega_i while there is no such
    # dip (too short a window, no periodic motion). It needs no lock: from ~1.5 periods
    # of motion in the window on, it measures the period exactly, harmonics or not (see
    # the module docstring). It is frozen with the window by zeta = 0.
    period_readout: str = "omega"
    window_period_threshold: float = 0.2  # YIN's dip threshold [1]
    window_min_overlap: float = 1.0  # least overlap of the window with its lagged copy [s]
    # the dip counts only within this relative distance of 2 pi / omega_i: the oscillator
    # finds the basin, the window measures the period in it (a spurious dip at a long lag,
    # with little overlap, would otherwise win eq:periodselector's longest-period rule)
    window_period_tolerance: float = 0.25  # [1]
    # the readout follows the window's value at the rate zeta / tau (0 = at once), like
    # every adaptation gated by zeta: while zeta falls, the autonomous motion (run at the
    # current T_d) feeds back into the measured signal and must not be learnt at full rate
    window_period_time_constant: float = 0.3  # tau, at zeta = 1 [s]

    def validate(self) -> None:
        """Raise ConfigError naming the first bad field."""
        require_positive("a", self.a)
        require_positive("eta", self.eta)
        require_positive("omega_min", self.omega_min)
        require_positive("omega_max", self.omega_max)
        if not self.omega_min < self.omega_max:
            raise ConfigError(
                f"omega_min = {self.omega_min} >= omega_max = {self.omega_max}: "
                "expected omega_min < omega_max"
            )
        require_positive("amplitude_bound", self.amplitude_bound)
        require_in_range("initial_omega", self.initial_omega, self.omega_min, self.omega_max)
        require_positive("sigmoid_steepness", self.sigmoid_steepness)
        require_positive("sigmoid_threshold", self.sigmoid_threshold)
        require_positive("variance_window", self.variance_window)
        require_positive("variance_sample_rate", self.variance_sample_rate)
        if self.variance_window * self.variance_sample_rate < 2.0:
            raise ConfigError(
                f"variance_window * variance_sample_rate = "
                f"{self.variance_window * self.variance_sample_rate}: expected >= 2 samples"
            )
        for name in ("normalize_coupling", "selector_guard", "alpha0_period_mean"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"{name} = {getattr(self, name)!r}: expected true or false")
        require_positive("normalize_min_amplitude", self.normalize_min_amplitude)
        require_positive("guard_max_residual_ratio", self.guard_max_residual_ratio)
        require_positive("guard_time_constant", self.guard_time_constant)
        require_nonnegative("coupling_limit", self.coupling_limit)
        if self.period_readout not in PERIOD_READOUTS:
            raise ConfigError(
                f"period_readout = {self.period_readout!r}: expected one of {PERIOD_READOUTS}"
            )
        require_in_range("window_period_threshold", self.window_period_threshold, 0.0, 1.0)
        require_positive("window_min_overlap", self.window_min_overlap)
        require_positive("window_period_tolerance", self.window_period_tolerance)
        require_nonnegative("window_period_time_constant", self.window_period_time_constant)


def variance_sigmoid(variance: np.ndarray, steepness: float, threshold: float) -> np.ndarray:
    """``S(x) = 1 / (1 + exp(-a_l (x - sigma0^2)))`` of ``eq:sigmoid``, elementwise."""
    z = -steepness * (np.asarray(variance, dtype=float) - threshold)
    np.minimum(z, 700.0, out=z)  # the clip to [-700, 700] (np.clip is slower on 7 values)
    np.maximum(z, -700.0, out=z)
    return 1.0 / (1.0 + np.exp(z))


def select_period(
    periods: np.ndarray,
    variances: np.ndarray,
    residuals: np.ndarray,
    config: AFOConfig,
) -> tuple[float, int, np.ndarray]:
    """``eq:periodselector``: return ``(T_d, winning channel, lbar_i / max_j lbar_j)``.

    periods, variances, residuals : arrays, shape (7,) (``T_i`` [s], ``Var{l_i}``, mean
    squared AFO error). With ``config.selector_guard`` the channels whose residual exceeds
    ``guard_max_residual_ratio * Var{l_i}`` are left out, and a channel counts as fitted
    only if it moves (weight ``>= 0.5``): otherwise a still channel whose oscillator fits
    its noise would beat every moving one. If no moving channel fits, the paper's rule.
    """
    lbar = variance_sigmoid(variances, config.sigmoid_steepness, config.sigmoid_threshold)
    return _select_weighted(periods, variances, residuals, lbar / lbar.max(), config)


def _select_weighted(
    periods: np.ndarray,
    variances: np.ndarray,
    residuals: np.ndarray,
    weights: np.ndarray,
    config: AFOConfig,
) -> tuple[float, int, np.ndarray]:
    """:func:`select_period` given the weights ``lbar_i / max_j lbar_j`` of ``variances``."""
    score = periods * weights
    if config.selector_guard:
        fits = residuals <= config.guard_max_residual_ratio * variances
        fits &= weights >= 0.5
        if fits.any():
            score[~fits] = -np.inf
    k = int(score.argmax())
    return float(periods[k]), k, weights


class AFOCore:
    """Drake-free AFO bank over a flat state vector (the LeafSystem's discrete state).

    The state is a numpy vector, shape ``(state_size,)``, laid out as the slices below;
    :meth:`update` advances it by one control period in place. Scratch arrays are the only
    Python attributes.
    """

    def __init__(self, config: AFOConfig | None = None, time_step: float = 0.002):
        config = AFOConfig() if config is None else config
        config.validate()
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise ConfigError(f"time_step = {time_step!r}: expected > 0")
        self.config = config
        self.time_step = float(time_step)
        n = N_CHANNELS
        self.decimation = max(1, round(1.0 / (config.variance_sample_rate * time_step)))
        self.window_length = max(
            2, round(config.variance_window / (self.decimation * time_step))
        )
        self.residual_gain = 1.0 - math.exp(-time_step / config.guard_time_constant)
        # state layout
        self.phi = slice(0, n)
        self.omega = slice(n, 2 * n)
        self.alpha0 = slice(2 * n, 3 * n)
        self.alpha = slice(3 * n, 4 * n)
        self.beta = slice(4 * n, 5 * n)
        self.residual = slice(5 * n, 6 * n)  # mean squared AFO error
        self.variance = slice(6 * n, 7 * n)  # Var{l_i} over the window
        self.q_ref = slice(7 * n, 7 * n + 4)  # previous quaternion sample (hemisphere)
        i = 7 * n + 4
        self.i_started, self.i_count, self.i_write, self.i_filled = i, i + 1, i + 2, i + 3
        self.buffer = slice(i + 4, i + 4 + n * self.window_length)
        i = i + 4 + n * self.window_length
        # period_readout "phase" only (empty otherwise): the unwrapped phase counted
        # while zeta > 0 and its ring buffer (written with the variance window)
        m = n if config.period_readout == "phase" else 0
        self.theta = slice(i, i + m)
        self.theta_buffer = slice(i + m, i + m + m * self.window_length)
        i = i + m + m * self.window_length
        # period_readout "phase" or "window" (empty otherwise): the T_i read out
        m = n if config.period_readout != "omega" else 0
        self.readout = slice(i, i + m)
        i = i + m
        # the period selection of eq:periodselector, (T_d, k, weights (7)), recomputed by
        # update from the rest of the state (select(x) on the new state), so that the
        # LeafSystem's outputs are plain copies
        self.selection = slice(i, i + 2 + n)
        self.state_size = i + 2 + n
        if config.period_readout == "window":
            sample_dt = self.decimation * time_step
            self._nfft = 1 << (2 * self.window_length - 1).bit_length()
            self._lag_min = max(2, math.floor(TWO_PI / config.omega_max / sample_dt))
            self._lag_max = math.ceil(TWO_PI / config.omega_min / sample_dt)
            self._min_overlap = max(2, math.ceil(config.window_min_overlap / sample_dt))
            self._lag_values = np.arange(1, self.window_length, dtype=float)
        self._l = np.empty(n)
        self._head_size = self.buffer.start  # phi .. variance, q_ref, the counters
        assert self._head_size == 7 * n + 8 and self.i_filled == 7 * n + 7
        self._cols = np.arange(n)
        self._abc_offsets = np.array([[0], [1], [2]])
        self._arange_window = np.arange(self.window_length)
        self._buf_view_shape = (self.window_length, n)

    def initial_state(self) -> np.ndarray:
        """State before the first sample: ``omega = initial_omega``, all else zero."""
        x = np.zeros(self.state_size)
        x[self.omega] = self.config.initial_omega
        x[self.q_ref] = (1.0, 0.0, 0.0, 0.0)
        self._store_selection(x)
        return x

    def _store_selection(self, x: np.ndarray, variance_changed: bool = True) -> None:
        """Store :meth:`select` of ``x`` in ``x[selection]``; with ``variance_changed``
        False the stored weights are those of the current ``Var{l_i}`` and are reused."""
        s = self.selection.start
        if variance_changed:
            t_d, k, weights = self.select(x)
        else:
            weights = x[s + 2 : s + 2 + N_CHANNELS]
            t_d, k, _ = _select_weighted(
                self.periods(x), x[self.variance], x[self.residual], weights, self.config)
        x[s] = t_d
        x[s + 1] = k
        x[s + 2 : s + 2 + N_CHANNELS] = weights

    def selected(self, x: np.ndarray) -> tuple[float, int, np.ndarray]:
        """``(T_d, winning channel, channel weights)`` stored in ``x`` by :meth:`update`
        (equal to :meth:`select` of the same state)."""
        s = self.selection.start
        return float(x[s]), int(x[s + 1]), x[s + 2 : s + 2 + N_CHANNELS].copy()

    def update(self, x: np.ndarray, pose_measured: np.ndarray, zeta: float) -> None:
        """Advance state ``x`` in place by one period with the sample ``pose_measured`` (7,).

        Per channel in Python floats (numpy's per-call cost dominates on 7 values), with
        the operations of the array form in the same order, so the results are bitwise
        those of the vectorised equations (tested); the window is numpy.
        """
        zeta = float(zeta)
        l = np.asarray(pose_measured, dtype=float).tolist()
        if not (math.isfinite(zeta) and math.isfinite(sum(l))):
            # a sum of finite values may overflow: then check each value
            if not (math.isfinite(zeta) and all(map(math.isfinite, l))):
                return  # hold
        zeta = min(max(zeta, 0.0), 1.0)
        cfg = self.config
        dt = self.time_step
        head = x[: self._head_size].tolist()  # phi .. variance, q_ref, the counters
        # the quaternion's sign: the hemisphere of the previous sample
        if l[3] * head[49] + l[4] * head[50] + l[5] * head[51] + l[6] * head[52] < 0.0:
            l[3], l[4], l[5], l[6] = -l[3], -l[4], -l[5], -l[6]
        head[49:53] = l[3:7]
        if head[53] == 0.0:  # started: alpha0 starts at the first sample
            head[14:21] = l
            head[53] = 1.0

        # eq:oscillator, explicit Euler, right-hand sides at the old state; per channel:
        # e = l - alpha0 - alpha cos(phi) - beta sin(phi), rate = a e_c (clipped),
        # coupling = zeta dt rate sin(phi), learn = zeta eta dt e
        zdt = zeta * dt
        lrate = zeta * cfg.eta * dt
        normalize = cfg.normalize_coupling
        amp_min = cfg.normalize_min_amplitude
        gain = cfg.a * cfg.normalize_reference_amplitude if normalize else cfg.a
        limit = cfg.coupling_limit
        limited = limit > 0.0
        omin, omax = cfg.omega_min, cfg.omega_max
        b = cfg.amplitude_bound
        nb = -b
        learn_alpha0 = not cfg.alpha0_period_mean
        rg = self.residual_gain
        active = zeta > 0.0
        cos, sin = math.cos, math.sin
        advances = [] if cfg.period_readout == "phase" else None
        for i in range(N_CHANNELS):
            phi = head[i]
            omega = head[7 + i]
            alpha0 = head[14 + i]
            cos_phi = cos(phi)
            sin_phi = sin(phi)
            e = l[i] - alpha0 - head[21 + i] * cos_phi - head[28 + i] * sin_phi
            if normalize:
                amp = math.sqrt(2.0 * head[42 + i])
                rate = gain * (e / (amp_min if amp < amp_min else amp))
            else:
                rate = gain * e
            if limited:  # np.clip(rate, -bound, bound)
                bound = limit * omega
                nbound = -bound
                rate = nbound if rate < nbound else rate
                rate = bound if rate > bound else rate
            coupling = zdt * rate * sin_phi
            learn = lrate * e
            advance = omega * dt - coupling
            if advances is not None:
                advances.append(advance)
            head[i] = (phi + advance) % TWO_PI  # np.mod
            # the clips as np.clip defines them (np.minimum(np.maximum(a, lo), hi), NaN kept)
            v = omega - coupling
            v = omin if v < omin else v
            head[7 + i] = omax if v > omax else v
            if learn_alpha0:
                head[14 + i] = alpha0 + learn
            v = head[21 + i] + learn * cos_phi
            v = nb if v < nb else v
            head[21 + i] = b if v > b else v
            v = head[28 + i] + learn * sin_phi
            v = nb if v < nb else v
            head[28 + i] = b if v > b else v
            if active:
                r = head[35 + i]
                head[35 + i] = r + rg * (e * e - r)
        if not active:
            x[: self._head_size] = head
            return
        if advances is not None:
            x[self.theta] = [t + a for t, a in zip(x[self.theta].tolist(), advances)]
        count = int(head[54])
        pushed = count % self.decimation == 0
        head[54] = (count + 1) % self.decimation
        x[: self._head_size] = head
        # with zeta = 0 the inputs of the selection (T_i, Var{l_i}, the residuals) are
        # frozen exactly (omega - 0 = omega), so the stored selection stays current;
        # Var{l_i}, hence the weights, changes only with a window sample
        if pushed:
            self._l[:] = l
            self._push_sample(x, self._l, zeta)
            self._store_selection_floats(
                x, head[7:14], head[35:42], x[self.variance].tolist(), x[self.i_filled], True
            )
        else:
            self._store_selection_floats(x, head[7:14], head[35:42], head[42:49], head[56])

    def _store_selection_floats(
        self, x, omegas, residuals, variances, filled, variance_changed: bool = False
    ) -> None:
        """:meth:`_store_selection` of ``x`` in floats, given its ``omega_i``, residuals,
        ``Var{l_i}`` and window count; the stored weights are reused unless
        ``variance_changed`` (:func:`variance_sigmoid` with numpy's exp, then floats)."""
        cfg = self.config
        s = self.selection.start
        if variance_changed:
            a_l, sigma0 = cfg.sigmoid_steepness, cfg.sigmoid_threshold
            z = [-a_l * (v - sigma0) for v in variances]
            z = [(700.0 if v > 700.0 else v) for v in z]  # np.minimum, np.maximum
            z = [(-700.0 if v < -700.0 else v) for v in z]
            lbar = [1.0 / (1.0 + e) for e in np.exp(z).tolist()]
            top = max(lbar) if not math.isnan(sum(lbar)) else math.nan  # lbar.max()
            weights = [v / top for v in lbar]
            x[s + 2 : s + 2 + N_CHANNELS] = weights
            tail = x[self.readout].tolist()
        else:  # the readout (empty with "omega"), then (T_d, k, weights): one read
            tail = x[self.readout.start :].tolist()
            weights = tail[-N_CHANNELS:]
        if cfg.period_readout != "omega" and filled != 0.0:
            periods = tail[:N_CHANNELS]
        else:
            periods = [TWO_PI / omega for omega in omegas]
        score = [p * w for p, w in zip(periods, weights)]
        if cfg.selector_guard:
            ratio = cfg.guard_max_residual_ratio
            fits = [r <= ratio * v and w >= 0.5
                    for r, v, w in zip(residuals, variances, weights)]  # fmt: skip
            if True in fits:
                score = [sc if f else -math.inf for sc, f in zip(score, fits)]
        if math.isnan(sum(score)):  # np.argmax's NaN rule (the first NaN)
            k = int(np.argmax(score))
        else:
            k = score.index(max(score))  # the first maximum, as argmax
        x[s] = periods[k]
        x[s + 1] = k

    def _push_sample(self, x: np.ndarray, l: np.ndarray, zeta: float) -> None:
        """Write ``l`` into the variance ring buffer and recompute ``Var{l_i}``."""
        n = N_CHANNELS
        length = self.window_length
        w = int(x[self.i_write])
        filled = min(int(x[self.i_filled]) + 1, length)
        start = self.buffer.start + w * n
        x[start : start + n] = l
        x[self.i_write] = (w + 1) % length
        x[self.i_filled] = filled
        buf = x[self.buffer].reshape(self._buf_view_shape)
        # before the first wrap-around the samples are rows 0 .. filled - 1;
        # buf[:filled].var(axis=0) by the ufuncs np.var calls (the same operations)
        rows = buf[:filled]
        mean = np.add.reduce(rows, axis=0, keepdims=True)
        np.true_divide(mean, filled, out=mean)
        dev = np.subtract(rows, mean)
        np.square(dev, out=dev)
        var = np.add.reduce(dev, axis=0)
        np.true_divide(var, filled, out=var)
        x[self.variance] = var
        if self.config.alpha0_period_mean:
            # the mean of the newest m_i samples (one period T_i): their running sum, newest
            # first (np.cumsum adds row by row, so only the rows up to max(m) are needed)
            scale = TWO_PI / (self.decimation * self.time_step)
            # omega ** -1 is numpy's reciprocal (1 / omega; Python's pow may differ)
            m = [min(max(round(1.0 / omega * scale), 1), filled)  # np.rint: half to even
                 for omega in x[self.omega].tolist()]  # fmt: skip
            top = max(m)
            if top <= w + 1:  # rows w, w - 1, ..., w - top + 1
                newest = buf[w + 1 - top : w + 1][::-1]
            else:  # rows w .. 0, then length - 1 down
                newest = np.concatenate((buf[w::-1], buf[: length - 1 - (top - w - 1) : -1]))
            csum = np.add.accumulate(newest, axis=0)  # np.cumsum
            sums = [csum.item(mi - 1, i) for i, mi in enumerate(m)]
            x[self.alpha0] = [total / mi for total, mi in zip(sums, m)]
        if self.config.period_readout == "phase":
            self._push_phase(x, w, filled)
        elif self.config.period_readout == "window":
            self._window_period(x, buf, w, filled, zeta)

    def _window_period(
        self, x: np.ndarray, buf: np.ndarray, w: int, filled: int, zeta: float
    ) -> None:
        """Set ``T_i`` from the first dip of YIN's cumulative mean normalised difference
        ``d'(tau) = d(tau) tau / sum_{j <= tau} d(j)`` of the window samples, with
        ``d(tau)`` the mean of ``(l(t) - l(t - tau))^2`` over the overlap (autocorrelation
        by FFT); ``2 pi / omega_i`` where there is no dip below the threshold. The readout
        follows that value at the rate ``zeta / window_period_time_constant``.

        Only the lags the dip search reads are evaluated (``d`` up to ``lag_hi + 1``, ``d'``
        from ``lag_min - 1``), each with the operations of the full-length form, and the
        per-channel tail is in floats, so the results are bitwise those of the full form.
        """
        cfg = self.config
        fallback = [TWO_PI / omega for omega in x[self.omega].tolist()]
        lag_min = self._lag_min
        lag_hi = min(self._lag_max, filled - self._min_overlap)
        if lag_hi - lag_min < 2:
            self._relax_readout(x, fallback, filled, zeta)
            return
        n = filled
        length = self.window_length
        # samples oldest first, minus their mean (q_w ~ 1: keep the precision); the mean by
        # the ufuncs of s.mean(axis=0) on the (n, 7) rows (a sum row by row), the rest per
        # channel on the transposed (7, n) copy (numpy loops over the long axis faster;
        # elementwise operations, the FFT of each line and np.cumsum along it are the same
        # operations in either layout)
        if n == length:  # rows w + 1 .. length - 1, then 0 .. w
            s = np.concatenate((buf[w + 1 :], buf[: w + 1]))
        else:
            s = buf[(w + 1 - n + self._arange_window[:n]) % length]
        mean = np.add.reduce(s, axis=0)
        np.true_divide(mean, n, out=mean)
        st = np.ascontiguousarray(s.T)
        np.subtract(st, mean[:, None], out=st)
        spec = np.fft.rfft(st, n=self._nfft, axis=1)
        rows = lag_hi + 1  # d(tau) for tau = 1 .. lag_hi + 1: columns 0 .. lag_hi
        r = np.fft.irfft(spec.real**2 + spec.imag**2, n=self._nfft, axis=1)[:, 1 : rows + 1]
        sq = np.zeros((N_CHANNELS, n + 1))
        np.square(st, out=st)
        np.add.accumulate(st, axis=1, out=sq[:, 1:])  # np.cumsum
        lags = self._lag_values[:rows]
        # sum of l(t)^2 over t < n - tau plus over t >= tau, minus 2 r(tau), per overlap;
        # columns k = 1 .. rows of sq[n - k] + sq[n] - sq[k] - 2 r
        d = np.add(sq[:, n - 1 : n - 1 - rows : -1], sq[:, n : n + 1])  # rows < n - 1
        np.subtract(d, sq[:, 1 : rows + 1], out=d)
        np.multiply(r, 2.0, out=r)
        np.subtract(d, r, out=d)
        np.true_divide(d, n - lags, out=d)
        lo = lag_min - 2  # lags lag_min - 1 .. lag_hi + 1 of d'
        with np.errstate(divide="ignore", invalid="ignore"):
            cs = np.add.accumulate(d, axis=1)  # np.cumsum
            seg = np.multiply(d[:, lo:], lags[lo:])
            np.true_divide(seg, cs[:, lo:], out=seg)
            mid = seg[:, 1:-1]
            dip = mid <= seg[:, :-2]
            dip &= mid <= seg[:, 2:]
            dip &= mid < cfg.window_period_threshold
        first = np.argmax(dip, axis=1)  # first dip, 0 where there is none
        found = dip[self._cols, first].tolist()  # dip.any(axis=1)
        abc = seg[self._cols, first + self._abc_offsets].tolist()  # seg[col, i + (0, 1, 2)]
        sample_dt = self.decimation * self.time_step
        tol = cfg.window_period_tolerance
        target = []
        for i, a, b, c, ok, fb in zip(first.tolist(), *abc, found, fallback):
            curv = a - 2.0 * b + c
            shift = 0.5 * (a - c) / curv if curv > 0.0 else 0.0
            if shift < -0.5:  # np.clip(shift, -0.5, 0.5), NaN kept
                shift = -0.5
            elif shift > 0.5:
                shift = 0.5
            period = (lag_min + i + shift) * sample_dt
            ok = ok and abs(period - fb) <= tol * fb
            target.append(period if ok else fb)
        self._relax_readout(x, target, filled, zeta)

    def _relax_readout(self, x: np.ndarray, target, filled: int, zeta: float):
        """Move the readout towards ``target`` (7 floats) by the gain ``zeta dt_w / tau``
        (at most 1; at once for the first window sample or ``tau = 0``)."""
        tau = self.config.window_period_time_constant
        if filled <= 1 or tau == 0.0:
            x[self.readout] = target
            return
        gain = min(1.0, zeta * self.decimation * self.time_step / tau)
        x[self.readout] = [r + gain * (t - r) for r, t in zip(x[self.readout].tolist(), target)]

    def _push_phase(self, x: np.ndarray, w: int, filled: int) -> None:
        """Write the unwrapped phase into its ring buffer (row ``w``) and set ``T_i`` to
        2 pi x the time of the last ~one estimated period over the phase advance in it."""
        n = N_CHANNELS
        cfg = self.config
        start = self.theta_buffer.start + w * n
        theta = x[self.theta]
        x[start : start + n] = theta
        sample_dt = self.decimation * self.time_step
        if filled < 2:
            x[self.readout] = TWO_PI / x[self.omega]
            return
        m = np.rint(x[self.omega] ** -1 * (TWO_PI / sample_dt))
        m = np.clip(m, 1, filled - 1).astype(int)
        rows = (w - m) % self.window_length
        buf = x[self.theta_buffer].reshape(self._buf_view_shape)
        advance = theta - buf[rows, self._cols]
        t_min, t_max = TWO_PI / cfg.omega_max, TWO_PI / cfg.omega_min
        with np.errstate(divide="ignore", invalid="ignore"):
            periods = TWO_PI * sample_dt * m / advance
        # a phase that did not advance (cannot happen with coupling_limit < 1): 2 pi/omega
        periods = np.where(advance > 0.0, periods, TWO_PI / x[self.omega])
        x[self.readout] = np.clip(periods, t_min, t_max)

    # outputs, from the state only
    def periods(self, x: np.ndarray) -> np.ndarray:
        """``T_i = 2 pi / omega_i`` (``eq:period``) [s], shape (7,), or the readout set by
        ``period_readout`` (``2 pi / omega_i`` until the first window sample)."""
        if self.config.period_readout != "omega":
            if x[self.i_filled] == 0.0:
                return TWO_PI / x[self.omega]
            return x[self.readout].copy()
        return TWO_PI / x[self.omega]

    def select(self, x: np.ndarray) -> tuple[float, int, np.ndarray]:
        """``(T_d, winning channel, channel weights)`` of ``eq:periodselector``."""
        return select_period(self.periods(x), x[self.variance], x[self.residual], self.config)



class AFO(LeafSystem):
    """Online estimate of the demonstration period ``T_d`` from the measured TCP pose.

    .. pydrake_system::

        name: AFO
        input_ports:
        - pose_measured
        - learning_factor
        output_ports:
        - period
        - periods
        - omegas
        - channel_weights
        - selected_channel

    Input ``pose_measured`` (7): TCP pose ``(p_xyz [m], q_wxyz)`` in the robot base
    frame. Input ``learning_factor`` (1): ``zeta`` in ``[0, 1]`` (clipped), gating every
    adaptation. Output ``period`` (1): ``T_d`` [s] of ``eq:periodselector``. Output
    ``periods`` (7): each channel's ``T_i = 2 pi / omega_i`` [s] (``eq:period``), channel
    order ``(p_x, p_y, p_z, q_w, q_x, q_y, q_z)`` (with ``period_readout`` not
    ``"omega"``, that readout). Output ``omegas`` (7): ``omega_i``
    [rad/s]. Output ``channel_weights`` (7): ``lbar_i / max_j lbar_j`` [1]. Output
    ``selected_channel`` (1): index of the channel whose period is ``T_d``.

    The state (oscillators, variance ring buffer, hemisphere reference, and the period
    selection of the last update) is one discrete state vector laid out by
    :class:`AFOCore`, updated every ``time_step``; all outputs are copied from it. The core's scratch arrays are the only Python attributes.
    """

    def __init__(self, *, config: AFOConfig | None = None, time_step: float = 0.002):
        super().__init__()
        config = AFOConfig() if config is None else config
        config.validate()
        self._core = AFOCore(config, time_step)
        self._selection_start = self._core.selection.start
        self._pose_input = self.DeclareVectorInputPort("pose_measured", 7)
        self._zeta_input = self.DeclareVectorInputPort("learning_factor", 1)
        # the ports' bound Eval methods, looked up once (the update runs every cycle)
        self._eval_inputs = (self._pose_input.Eval, self._zeta_input.Eval)
        self._state_index = self.DeclareDiscreteState(self._core.initial_state())
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update
        )
        ticket = {self.xd_ticket()}
        self._period_output = self.DeclareVectorOutputPort(
            "period", 1, self._calc_period, prerequisites_of_calc=ticket
        )
        self._periods_output = self.DeclareVectorOutputPort(
            "periods", 7, self._calc_periods, prerequisites_of_calc=ticket
        )
        self._omegas_output = self.DeclareVectorOutputPort(
            "omegas", 7, self._calc_omegas, prerequisites_of_calc=ticket
        )
        self._weights_output = self.DeclareVectorOutputPort(
            "channel_weights", 7, self._calc_weights, prerequisites_of_calc=ticket
        )
        self._selected_output = self.DeclareVectorOutputPort(
            "selected_channel", 1, self._calc_selected, prerequisites_of_calc=ticket
        )

    @property
    def core(self) -> AFOCore:
        """The numpy core (state layout and maths)."""
        return self._core

    def _state(self, context):
        return context.get_discrete_state(self._state_index).value()

    def _update(self, context, discrete_state):
        """Advance the oscillators by one period (eq:oscillator)."""
        x = discrete_state.get_mutable_value(self._state_index)
        pose, zeta = self._eval_inputs
        self._core.update(x, pose(context), zeta(context)[0])

    def _calc_period(self, context, output):
        """T_d of eq:periodselector (selected in the update)."""
        output.SetAtIndex(0, self._state(context)[self._selection_start])

    def _calc_periods(self, context, output):
        """T_i of eq:period."""
        output.SetFromVector(self._core.periods(self._state(context)))

    def _calc_omegas(self, context, output):
        """omega_i."""
        output.SetFromVector(self._state(context)[self._core.omega])

    def _calc_weights(self, context, output):
        """lbar_i / max_j lbar_j (selected in the update)."""
        s = self._selection_start + 2
        output.SetFromVector(self._state(context)[s : s + N_CHANNELS])

    def _calc_selected(self, context, output):
        """Winning channel of eq:periodselector (selected in the update)."""
        output.SetAtIndex(0, self._state(context)[self._selection_start + 1])
