"""The AFO bank and period selector: the readable, Drake-free core of the :class:`AFO` system.

Paper Sec. II-C, after Petric et al. 2011, on the 7 channels ``l_i`` = ``(p_x, p_y, p_z,
q_w, q_x, q_y, q_z)`` of ``pose_measured``, with ``e = l - l_hat`` and the learning factor
``zeta`` gating every adaptation::

    l_hat      = alpha0 + alpha cos(phi) + beta sin(phi)
    dphi/dt    = omega - zeta a e_c sin(phi)                      (eq:oscillator)
    domega/dt  =       - zeta a e_c sin(phi)
    dalpha0/dt = zeta eta e,  dalpha/dt = zeta eta e cos(phi),  dbeta/dt = zeta eta e sin(phi)
    T_i = 2 pi / omega_i                                          (eq:period)
    T_d = T_k,  k = argmax_i T_i lbar_i / max_j lbar_j            (eq:periodselector)
    lbar_i = S(Var{l_i}),  S(v) = 1 / (1 + exp(-a_l (v - sigma0^2)))   (eq:sigmoid)

Departures from the paper (README, "Known differences"; the measurements behind each:
``docs/design/afo.md``): the signal model is the first-order Fourier series above (the paper
prints ``alpha phi omega + beta cos(phi)``); ``omega`` is clipped to ``[omega_min,
omega_max]``, ``|alpha|, |beta|`` to ``amplitude_bound``; ``alpha0`` starts at the first
sample; the quaternion keeps the previous sample's hemisphere. Options of the default
profile: ``e_c = e / A`` (``normalize_coupling``), ``a e_c`` clipped to ``+-c omega``
(``coupling_limit``), ``alpha0`` the mean of the last period (``alpha0_period_mean``),
unfitted channels left out of ``eq:periodselector`` (``selector_guard``), and the selector a
:class:`~drake_vic.control.fundamental_period.FundamentalSelector` (its own module).

Explicit Euler at ``dt`` (right-hand sides at the old state), then the clips; ``phi``
wrapped to ``[0, 2 pi)``. ``Var{l_i}`` is exact over a decimated ring buffer (25 Hz x 10 s).
``zeta = 0`` freezes everything but the phase; a non-finite input holds the state.

:class:`AFOCore` writes the cycle once (the events, the window, the bookkeeping) and calls
small arithmetic steps (``_oscillator_step``, ``_window_variance``, ``_period_mean``,
``_window_periods``, ``_relax_readout``, ``_store_selection``) that the private fast path
``_afo_fast.AFOFastCore`` overrides with the same numbers (``drake_vic.control.fast_paths``).
Drake-free (numpy only).
"""

# No ``from __future__ import annotations``: yaml_load_typed needs the dataclass field
# types as real types, not strings.

import dataclasses
import math

import numpy as np

from drake_vic.config_util import (
    ConfigError,
    require_in_range,
    require_nonnegative,
    require_positive,
)
from drake_vic.control.fundamental_period import (
    FundamentalPeriodEstimator,
    FundamentalSelector,
    WindowLags,
    WindowReadout,
    window_periods,
)
from drake_vic.control.state_layout import StateLayout

__all__ = [
    "N_CHANNELS",
    "AFOConfig",
    "AFOCore",
    "FundamentalSelector",
    "OmegaReadout",
    "PaperSelector",
    "WindowReadout",
    "channel_weights",
    "select_period",
    "variance_sigmoid",
]

N_CHANNELS = 7  # l_i: (p_x, p_y, p_z, q_w, q_x, q_y, q_z) of the measured TCP pose
TWO_PI = 2.0 * math.pi


@dataclasses.dataclass
class OmegaReadout:
    """``T_i = 2 pi / omega_i``, the paper's ``eq:period``."""

    def validate(self) -> None:
        """Nothing to check."""  # (so that every readout validates alike)


@dataclasses.dataclass
class PaperSelector:
    """``eq:periodselector`` as printed, on ``T_i`` read by ``readout`` (the paper's
    ``eq:period``, or a :class:`WindowReadout`)."""

    readout: OmegaReadout | WindowReadout = dataclasses.field(default_factory=OmegaReadout)

    def validate(self) -> None:
        """Raise ConfigError naming the first bad field."""
        if not isinstance(self.readout, (OmegaReadout, WindowReadout)):
            raise ConfigError(f"selector.readout = {self.readout!r}: expected !OmegaReadout "
                              "or !WindowReadout")
        self.readout.validate()


@dataclasses.dataclass
class AFOConfig:
    """Parameters of the AFO bank and the period selector (defaults: paper Sec. III-A).

    ``initial_omega`` defaults to the geometric mean of the bounds,
    ``sqrt(0.7 pi) = 1.483 rad/s`` (``T = 4.24 s``): whatever the true period in the
    allowed range, the start is off by at most the same ratio (x2.1) either way.

    The sigmoid defaults (``a_l = 1e6 1/m^2``, ``sigma0^2 = 5e-6 m^2``) sit between a 1 cm
    sinusoid (variance ``5e-5 m^2``, ``S = 1``) and 0.5 mm noise (``S = 0.0086``).

    ``selector`` is a type, chosen in YAML by its tag (``selector: !FundamentalSelector
    {}``); the first, untagged, is the paper's.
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
    # Option (off = the paper's law): e_c = e / sqrt(2 Var{l_i}) (floored at
    # normalize_min_amplitude), at the gain of normalize_reference_amplitude, so that the
    # frequency adapts at the same rate whatever the unit and size of the motion
    normalize_coupling: bool = False
    normalize_reference_amplitude: float = 0.05  # amplitude with the paper's gain [m or 1]
    normalize_min_amplitude: float = 0.005  # floor of that amplitude [m or 1]
    # Option (off = the paper's rule): eq:periodselector leaves out the moving channels whose
    # mean squared AFO error exceeds guard_max_residual_ratio x Var{l_i} (all: the paper's)
    selector_guard: bool = False
    guard_max_residual_ratio: float = 0.25  # [1]
    guard_time_constant: float = 2.0  # time constant of the mean squared AFO error [s]
    # Option (0 = off, the paper's law): a e_c clipped to [-c omega, c omega], so the phase
    # always advances (dphi/dt >= (1 - c) omega)
    coupling_limit: float = 0.0  # c [1]
    # Option (off = the paper's law): alpha0 the mean of l_i over the last T_i (one
    # estimated period, at most the window), at each window sample
    alpha0_period_mean: bool = False
    selector: PaperSelector | FundamentalSelector = dataclasses.field(
        default_factory=PaperSelector)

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
        if not isinstance(self.selector, (PaperSelector, FundamentalSelector)):
            raise ConfigError(f"selector = {self.selector!r}: expected !PaperSelector or "
                              "!FundamentalSelector")
        self.selector.validate()
        if isinstance(self.selector, FundamentalSelector):
            window = self.selector.period_window
            if window < self.variance_window:
                raise ConfigError(f"selector.period_window = {window}: expected >= "
                                  f"variance_window = {self.variance_window} [s]")


def variance_sigmoid(variance: np.ndarray, steepness: float, threshold: float) -> np.ndarray:
    """``S(x) = 1 / (1 + exp(-a_l (x - sigma0^2)))`` of ``eq:sigmoid``, elementwise.

    variance : array, shape (7,) (``Var{l_i}``); the exponent is clipped to +-700 so that
    ``exp`` does not overflow (``S`` is 0 or 1 to double precision well before).
    """
    z = np.clip(-steepness * (np.asarray(variance, dtype=float) - threshold), -700.0, 700.0)
    return 1.0 / (1.0 + np.exp(z))  # eq:sigmoid


def channel_weights(variances: np.ndarray, config: AFOConfig) -> np.ndarray:
    """The weights ``lbar_i / max_j lbar_j`` of ``eq:periodselector``, shape (7,), with
    ``lbar_i = S(Var{l_i})`` (``eq:sigmoid``)."""
    lbar = variance_sigmoid(variances, config.sigmoid_steepness, config.sigmoid_threshold)
    return lbar / lbar.max()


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
    weights = channel_weights(variances, config)
    score = periods * weights  # eq:periodselector: T_i lbar_i / max_j lbar_j
    if config.selector_guard:
        fits = residuals <= config.guard_max_residual_ratio * variances
        fits &= weights >= 0.5
        if fits.any():
            score[~fits] = -np.inf
    k = int(score.argmax())  # the first maximum (the first NaN, if any)
    return float(periods[k]), k, weights


class AFOCore:
    """The AFO bank and its period selector over a flat state vector (the AFO system's
    discrete state), in the paper's symbols: numpy on the 7 channels, one step per
    equation.

    :meth:`update` advances the state by one control period in place; :meth:`periods`,
    :meth:`select` and :meth:`selected` read it. ``layout`` (a
    :class:`~drake_vic.control.state_layout.StateLayout`) names its parts, in storage
    order: per channel ``phi, omega, alpha0, alpha, beta`` (``eq:oscillator``), the mean
    squared AFO error ``residual`` and ``variance`` ``Var{l_i}``; ``q_ref`` (the previous
    quaternion, for its hemisphere); ``started``, ``count`` (cycles since the last window
    sample), ``write`` (the ring buffer's next row), ``filled`` (its samples); ``buffer``
    the window, shape ``(window_length, 7)``; with a :class:`WindowReadout` its ``readout``
    ``T_i`` (empty otherwise); the selection ``T_d, k, weights``; ``phase_offset`` (the
    paper's selector's ``psi = phi_k + phase_offset``); and with the fundamental selector
    its parts (``T_f``,
    ``aperiodicity``, ``T_f_lost``, ``T_f_span``, ``psi``, ``psi_correction``,
    ``phase_template``, ``phase_period``; empty otherwise).
    """

    def __init__(self, config: AFOConfig | None = None, time_step: float = 0.002):
        config = AFOConfig() if config is None else config
        config.validate()
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise ConfigError(f"time_step = {time_step!r}: expected > 0")
        self.config = config
        self.time_step = float(time_step)  # dt [s]
        n = N_CHANNELS
        selector = config.selector
        self.readout = selector.readout  # how T_i is read: OmegaReadout or WindowReadout
        fundamental = isinstance(selector, FundamentalSelector)
        # the variance window: one sample every `decimation` cycles, `window_length` samples
        self.decimation = max(1, round(1.0 / (config.variance_sample_rate * time_step)))
        self.sample_dt = self.decimation * self.time_step  # dt_w, between window samples [s]
        # Var{l_i} over the newest variance_length samples of a window of window_length
        self.variance_length = max(2, round(config.variance_window / self.sample_dt))
        window = selector.period_window if fundamental else config.variance_window
        self.window_length = max(self.variance_length, round(window / self.sample_dt))
        # the residual's first-order low-pass, per cycle
        self.residual_gain = 1.0 - math.exp(-time_step / config.guard_time_constant)
        own = n if fundamental else 0  # the fundamental selector's parts
        self.layout = StateLayout(
            phi=n, omega=n, alpha0=n, alpha=n, beta=n, residual=n, variance=n,
            q_ref=4, started=(), count=(), write=(), filled=(),
            buffer=(self.window_length, n),
            readout=n if isinstance(self.readout, WindowReadout) else 0,
            T_d=(), k=(), weights=n,
            phase_offset=(),
            # T_f (0 until found or while lost), each channel's aperiodicity, 1 while a T_f
            # found is lost (T_d held), the window samples the motion at T_f has been in
            # view; eq:pose_phase: psi, the correction being phased in, the template u
            # (real parts, then imaginary) and T_f at the last phase step
            T_f=own // n, aperiodicity=own, T_f_lost=own // n, T_f_span=own // n,
            psi=own // n, psi_correction=own // n, phase_template=2 * own,
            phase_period=own // n,
        )  # fmt: skip
        self.lags = None
        if isinstance(self.readout, WindowReadout):
            self.lags = WindowLags(self.readout, self.sample_dt, self.window_length,
                                   config.omega_min, config.omega_max)  # fmt: skip
        # the fundamental selector's estimator (None: eq:periodselector every cycle)
        self.estimator = None
        if fundamental:
            self.estimator = FundamentalPeriodEstimator(
                selector, self.layout, self.lags, self.sample_dt, self.window_length,
                self.variance_length, config.guard_max_residual_ratio, config.omega_min,
                config.omega_max)  # fmt: skip
        self._channels = np.arange(n)

    def initial_state(self) -> np.ndarray:
        """State before the first sample: ``omega = initial_omega``, ``q_ref`` the identity,
        all else zero, and the selection of that state."""
        L = self.layout
        x = L.zeros()
        x[L.omega] = self.config.initial_omega
        x[L.q_ref] = (1.0, 0.0, 0.0, 0.0)
        self._store_selection(x)
        return x

    # the cycle, written once (the fast path overrides only the arithmetic steps below)
    def update(self, x: np.ndarray, pose_measured: np.ndarray, zeta: float) -> None:
        """Advance state ``x`` in place by one period with the sample ``pose_measured`` (7,)
        (``p_xyz`` [m], ``q_wxyz``) and the learning factor ``zeta`` (clipped to [0, 1]).
        A non-finite input holds the state."""
        zeta = float(zeta)
        l = self._finite_sample(pose_measured, zeta)  # l_i, the 7 channels
        if l is None:
            return
        zeta = min(max(zeta, 0.0), 1.0)
        L = self.layout
        l = self._continue_hemisphere(x, l)
        if x[L.started] == 0.0:  # alpha0 starts at the first sample (initialisation)
            x[L.alpha0] = l
            x[L.started] = 1.0
        self._oscillator_step(x, l, zeta)
        if self.estimator is not None and x[L.T_f][0] > 0.0:
            self._advance_phase(x, zeta)
        if zeta == 0.0:
            # no adaptation: the window, the residuals and (omega being exactly frozen)
            # the inputs of the selection are unchanged, so the stored selection is current
            return
        count = int(x[L.count])
        sampled = count % self.decimation == 0
        if sampled:
            self._push_window_sample(x, l, zeta)
        x[L.count] = (count + 1) % self.decimation
        if self.estimator is None:  # (the fundamental selector selects with a window sample)
            self._store_selection(x, weights_changed=sampled)

    def _push_window_sample(self, x: np.ndarray, l, zeta: float) -> None:
        """Write ``l`` into the window (a ring buffer), recompute ``Var{l_i}`` exactly, and
        what else is read from the window (``alpha0_period_mean``, the readout, the
        fundamental selector)."""
        L = self.layout
        w = int(x[L.write])  # the row of the new sample
        filled = min(int(x[L.filled]) + 1, self.window_length)
        window = L.view(x, "buffer")
        window[w] = l
        x[L.write] = (w + 1) % self.window_length
        x[L.filled] = filled
        x[L.variance] = self._window_variance(window, w, filled)  # Var{l_i} of eq:sigmoid
        if self.config.alpha0_period_mean:
            x[L.alpha0] = self._period_mean(window, w, filled, x[L.omega])
        if self.estimator is not None:
            self._select_fundamental(x, window, w, filled, zeta)
        elif isinstance(self.readout, WindowReadout):
            target = self._window_periods(window, w, filled, x[L.omega])
            self._relax_readout(x, target, filled, zeta)

    def _select_fundamental(self, x: np.ndarray, window: np.ndarray, w: int, filled: int,
                            zeta: float) -> None:  # fmt: skip
        """The fundamental selector's window sample: the readout, then the selection (the
        paper's rule until there is a task period), then the whole pose's phase."""
        weights = channel_weights(x[self.layout.variance], self.config)
        target, choice = self.estimator.select(x, window, w, filled, weights, zeta)
        self._relax_readout(x, target, filled, zeta)
        if choice is None:
            self._store_selection(x)
            return
        T_d, k, has_phase, found_now = choice
        self._store(x, T_d, k, weights)
        if has_phase:
            self.estimator.phase_step(x, window, w, found_now)

    # the arithmetic steps (each overridden by the fast path with the same numbers)
    def _finite_sample(self, pose_measured, zeta: float):
        """The sample as 7 floats, or ``None`` if it or ``zeta`` is not finite."""
        l = np.array(pose_measured, dtype=float)
        if not (math.isfinite(zeta) and np.isfinite(l).all()):
            return None
        return l

    def _continue_hemisphere(self, x: np.ndarray, l):
        """``l`` with the quaternion in the hemisphere of the previous sample (no fake
        jumps), which becomes ``q_ref``."""
        L = self.layout
        if sum(l[3:7] * x[L.q_ref]) < 0.0:
            l[3:7] *= -1.0
        x[L.q_ref] = l[3:7]
        return l

    def _oscillator_step(self, x: np.ndarray, l, zeta: float) -> None:
        """One explicit Euler step of eq:oscillator (all right-hand sides at the old state),
        then the clips; with ``zeta > 0`` the residual's low-pass of ``e^2``."""
        cfg, L, dt = self.config, self.layout, self.time_step
        phi, omega = x[L.phi].copy(), x[L.omega].copy()
        alpha0, alpha, beta = x[L.alpha0].copy(), x[L.alpha].copy(), x[L.beta].copy()
        cos_phi, sin_phi = np.cos(phi), np.sin(phi)
        # l_hat = alpha0 + alpha cos(phi) + beta sin(phi) (the README's correction)
        e = l - alpha0 - alpha * cos_phi - beta * sin_phi
        coupling = (zeta * dt) * self._coupling_rate(e, omega, x[L.variance]) * sin_phi
        learn = (zeta * cfg.eta * dt) * e
        # eq:oscillator: dphi = (omega - zeta a e_c sin(phi)) dt, phi wrapped to [0, 2 pi)
        x[L.phi] = np.mod(phi + (omega * dt - coupling), TWO_PI)
        # eq:oscillator: domega = -zeta a e_c sin(phi) dt, omega in [omega_min, omega_max]
        x[L.omega] = np.clip(omega - coupling, cfg.omega_min, cfg.omega_max)
        if not cfg.alpha0_period_mean:  # else: the mean of one period (_push_window_sample)
            x[L.alpha0] = alpha0 + learn  # dalpha0 = zeta eta e dt, never clipped
        b = cfg.amplitude_bound
        x[L.alpha] = np.clip(alpha + learn * cos_phi, -b, b)  # dalpha = zeta eta e cos(phi) dt
        x[L.beta] = np.clip(beta + learn * sin_phi, -b, b)  # dbeta = zeta eta e sin(phi) dt
        if zeta > 0.0:  # the mean squared AFO error, low-pass filtered (selector_guard)
            r = x[L.residual]
            x[L.residual] = r + self.residual_gain * (e * e - r)

    def _advance_phase(self, x: np.ndarray, zeta: float) -> None:
        """``psi += 2 pi dt / T_d`` plus, with ``zeta > 0``, this cycle's share of the last
        window sample's correction (``eq:pose_phase``), wrapped to ``[0, 2 pi)``: the share
        is taken on the cycles that count towards the next window sample, so the whole
        correction is taken once (``zeta = 0`` holds the count: the correction waits)."""
        L = self.layout
        step = TWO_PI * self.time_step / x[L.T_d]
        if zeta > 0.0:
            step += x[L.psi_correction][0] / self.decimation
        x[L.psi] = math.fmod(x[L.psi][0] + step + TWO_PI, TWO_PI)

    def _coupling_rate(self, e: np.ndarray, omega: np.ndarray, variance: np.ndarray):
        """``a e_c`` of eq:oscillator: ``e_c = e`` (the paper), or with
        ``normalize_coupling`` ``e / A`` at the gain of the reference amplitude, with
        ``A = sqrt(2 Var{l_i})`` floored; with ``coupling_limit = c > 0`` clipped to
        ``[-c omega, c omega]``."""
        cfg = self.config
        if cfg.normalize_coupling:
            amplitude = np.maximum(np.sqrt(2.0 * variance), cfg.normalize_min_amplitude)
            rate = (cfg.a * cfg.normalize_reference_amplitude) * (e / amplitude)
        else:
            rate = cfg.a * e
        if cfg.coupling_limit > 0.0:
            bound = cfg.coupling_limit * omega
            rate = np.clip(rate, -bound, bound)
        return rate

    def _window_variance(self, window: np.ndarray, w: int, filled: int) -> np.ndarray:
        """``Var{l_i}`` over the newest ``variance_length`` samples (before the first
        wrap-around the samples are rows ``0 .. w``)."""
        if self.variance_length == self.window_length:
            return window[:filled].var(axis=0)
        m = min(filled, self.variance_length)
        return window[(w - np.arange(m)) % self.window_length].var(axis=0)

    def _period_mean(self, window: np.ndarray, w: int, filled: int, omega: np.ndarray):
        """The mean of each channel over its last estimated period, the newest
        ``m_i = round(T_i / dt_w)`` window samples (at least 1, at most ``filled``)."""
        newest_first = window[(w - np.arange(filled)) % self.window_length]
        sums = np.cumsum(newest_first, axis=0)  # row j: the sum of the newest j + 1
        m = np.rint(1.0 / omega * (TWO_PI / self.sample_dt))
        m = np.clip(m, 1, filled).astype(int)
        return sums[m - 1, self._channels] / m

    def _window_periods(self, window: np.ndarray, w: int, filled: int, omega: np.ndarray):
        """The :class:`WindowReadout`'s target ``T_i`` from the whole window (the paper's
        selector)."""
        oldest_first = window[(w + 1 - filled + np.arange(filled)) % self.window_length]
        return window_periods(oldest_first, TWO_PI / omega, self.lags, self.readout,
                              self.sample_dt)  # fmt: skip

    def _relax_readout(self, x: np.ndarray, target, filled: int, zeta: float) -> None:
        """Move the readout towards ``target`` (7,) by the gain ``zeta dt_w / tau`` (at most
        1; at once for the first window sample)."""
        L = self.layout
        if filled <= 1:
            x[L.readout] = target
            return
        gain = min(1.0, zeta * self.decimation * self.time_step / self.readout.time_constant)
        x[L.readout] += gain * (target - x[L.readout])

    def _store_selection(self, x: np.ndarray, weights_changed: bool = True) -> None:
        """Store :func:`select_period` of ``x`` in its parts ``T_d, k, weights`` (the fast
        path reuses the stored weights unless ``weights_changed``)."""
        self._store(x, *select_period(self.periods(x), x[self.layout.variance],
                                      x[self.layout.residual], self.config))  # fmt: skip

    def _store(self, x: np.ndarray, T_d: float, k: int, weights: np.ndarray) -> None:
        """Store the selection ``(T_d, k, weights)``; when the channel changes from ``j`` to
        ``k``, the phase offset takes ``phi_j - phi_k`` so that the demonstration phase
        ``psi = phi_k + offset`` is continuous."""
        L = self.layout
        j = int(x[L.k])
        if k != j:
            x[L.phase_offset] = math.fmod(x[L.phase_offset] + x[L.phi][j] - x[L.phi][k],
                                          TWO_PI)  # fmt: skip
        x[L.T_d], x[L.k], x[L.weights] = T_d, k, weights

    # readouts, from the state only
    def periods(self, x: np.ndarray) -> np.ndarray:
        """``T_i = 2 pi / omega_i`` (``eq:period``) [s], shape (7,), or the
        :class:`WindowReadout`'s (``2 pi / omega_i`` until the first window sample)."""
        L = self.layout
        if isinstance(self.readout, WindowReadout) and x[L.filled] != 0.0:
            return x[L.readout].copy()
        return TWO_PI / x[L.omega]  # eq:period

    def select(self, x: np.ndarray) -> tuple[float, int, np.ndarray]:
        """``(T_d, winning channel, channel weights)`` of ``eq:periodselector`` (with the
        fundamental selector, which depends on the previous selection: the stored one)."""
        L = self.layout
        if self.estimator is not None:
            return self.selected(x)
        return select_period(self.periods(x), x[L.variance], x[L.residual], self.config)

    def demonstration_phase(self, x: np.ndarray) -> float:
        """``psi`` in ``[0, 2 pi)`` [rad], the demonstration phase the DMP's phase locks to
        (``DMPConfig.phase_coupling``): with the fundamental selector the whole pose's
        (``eq:pose_phase``), NaN while it has no task period (``T_f = 0``: not found yet, or
        lost: the demonstration has no phase then, and a DMP locked to it does not learn);
        with the paper's selector the selected oscillator's ``phi_k + offset``, continuous
        when the selected channel changes."""
        L = self.layout
        if self.estimator is not None:
            return float(x[L.psi][0]) if x[L.T_f][0] > 0.0 else math.nan
        psi = x[L.phi][int(x[L.k])] + x[L.phase_offset]
        return math.fmod(psi + 2.0 * TWO_PI, TWO_PI)

    def fundamental_period(self, x: np.ndarray) -> float:
        """``T_f`` of the fundamental selector [s] (0 until found or while lost, and with
        the paper's selector)."""
        return float(x[self.layout.T_f][0]) if self.estimator is not None else 0.0

    def selected(self, x: np.ndarray) -> tuple[float, int, np.ndarray]:
        """``(T_d, winning channel, channel weights)`` stored in ``x`` by :meth:`update`
        (equal to :meth:`select` of the same state)."""
        L = self.layout
        return float(x[L.T_d]), int(x[L.k]), x[L.weights].copy()
