"""The period read from the AFO's window of samples, and the fundamental selector's estimator.

YIN (de Cheveigne and Kawahara 2002) on the decimated window of the 7 pose channels: the
difference function ``d_i(tau)``, mean of ``(l_i(t) - l_i(t - tau))^2`` over the overlap, and
``d'_i(tau) = d_i(tau) tau / sum_{j <= tau} d_i(j)``; a channel's period is the first dip of
``d'_i`` below a threshold, refined by a parabola. Not in the paper: its ``eq:period`` reads
``T_i = 2 pi / omega_i``, which ripples by several % with the unfitted harmonics.

The fundamental selector (a departure from ``eq:periodselector``, whose longest weighted
period takes any sub-harmonic): the task period ``T_f`` is the first dip of ``d'`` of the
pose's difference function ``sum_i c_i d_i`` over the moving channels (``c_i`` the lever arm
of :func:`~drake_vic.control.pose_math.pose_feature_scale`); found two periods into the
strokes (the detection), followed while the pose repeats near it and lost when it does not
(the hysteresis); ``T_d`` follows ``T_f`` at the rate ``zeta / tau``, the selected channel
``k`` is reported (its oscillator no longer gives the phase). Why each step, and what was
measured: ``docs/design/afo.md``.

The demonstration phase of the whole pose (``eq:pose_phase``, not in the paper): at each
window sample with a task period, the fundamental at ``Omega_f = 2 pi / T_f`` of every
channel over the newest period of the window, weighted by its lever arm (``m = T_f / dt_w``
samples ``l_i(t - j dt_w)``, newest first, their mean ``lbar_i`` removed)::

    C_i  = sqrt(c_i) (2 / m) sum_j (l_i(t - j dt_w) - lbar_i) exp(i Omega_f j dt_w)
    psi_w = arg sum_i conj(u_i) C_i                                   (eq:pose_phase)
    u   <- normalise(u + (dt_w / T_f) (C exp(-i psi_w) / |C| - u))

``u`` is the pose's fundamental shape, a unit complex 7-vector. It is set when there is none
at this period: when a task period is found, ``u = C exp(-i arg C_r) / |C|`` (``r =
argmax_i |C_i|``, the channel moving most); when ``T_f`` moves by more than
``channel_match_tolerance`` between window samples (an octave), ``u = C exp(-i psi) / |C|``,
so ``psi`` stays continuous. A task period lost and found again at the same period keeps
its ``u``, and with it the phase the DMP learned against. For a periodic motion
``C(t) = C_0 exp(i Omega t)`` exactly (the harmonics are orthogonal over one period), so
``psi_w`` advances at the
motion's rate whatever its harmonics: every moving channel counts by its share of the
motion, no channel is selected, and a channel that stops moving leaves it continuous. The
AFO advances ``psi`` at ``2 pi / T_d`` each control cycle and phases in ``wrap(psi_w -
psi)`` over the cycles to the next window sample; a task period found (first, or again after
a loss, ``u`` kept) takes ``psi_w`` at once. Why not the selected oscillator's phase: it
runs at ``omega_k`` and wobbles within a cycle with the harmonics the oscillator does not
model, so a DMP locked to it learns a warped motion (``docs/design/afo.md``).
Drake-free (numpy only).
"""

# No ``from __future__ import annotations``: yaml_load_typed needs the dataclass field
# types as real types, not strings.

import dataclasses
import math
from typing import NamedTuple

import numpy as np

from drake_vic.config_util import (
    require_in_range,
    require_nonnegative,
    require_positive,
)
from drake_vic.control import pose_math as pm
from drake_vic.control.state_layout import StateLayout

__all__ = [
    "FundamentalPeriodEstimator",
    "FundamentalSelector",
    "WindowLags",
    "WindowReadout",
    "cumulative_mean_normalized",
    "cumulative_mean_normalized_difference",
    "difference_function",
    "first_dips",
    "fundamental_vector",
    "window_periods",
]

TWO_PI = 2.0 * math.pi


@dataclasses.dataclass
class WindowReadout:
    """``T_i`` read from the window: the first dip of YIN's ``d'`` below ``threshold`` at a
    lag in ``[2 pi / omega_max, 2 pi / omega_min]`` with at least ``min_overlap`` of
    overlap, within ``tolerance`` of ``2 pi / omega_i`` (the oscillator finds the basin,
    the window measures the period in it); ``2 pi / omega_i`` where there is none. The
    readout follows that value at the rate ``zeta / time_constant``."""

    threshold: float = 0.2  # YIN's dip threshold [1]
    min_overlap: float = 1.0  # least overlap of the window with its lagged copy [s]
    tolerance: float = 0.25  # |T - 2 pi / omega_i| <= this x 2 pi / omega_i [1]
    time_constant: float = 0.3  # tau, at zeta = 1 [s]

    def validate(self) -> None:
        """Raise ConfigError naming the first bad field."""
        require_in_range("threshold", self.threshold, 0.0, 1.0)
        require_positive("min_overlap", self.min_overlap)
        require_positive("tolerance", self.tolerance)
        require_positive("time_constant", self.time_constant)


@dataclasses.dataclass
class FundamentalSelector:
    """The fundamental selector (module docstring); its defaults are the default profile's.

    ``T_i`` is the :class:`WindowReadout` of the newest ``analysis_periods x T_f`` of a
    window ``period_window`` long (before ``T_f``: the longest moving oscillator's period,
    at least the variance window; the detection: the shortest ``detection_periods`` trial
    periods in which the pose repeats)."""

    readout: WindowReadout = dataclasses.field(default_factory=WindowReadout)
    aperiodicity_limit: float = 0.3  # a channel is periodic if its deepest d' is below [1]
    # the pose's difference function counts a rotation at this lever arm [m]
    orientation_length: float = pm.ORIENTATION_LENGTH
    channel_match_tolerance: float = 0.1  # |T_i - T_f| <= this x T_f: a candidate [1]
    channel_switch_margin: float = 0.1  # fit margin another candidate needs to take over [1]
    # a candidate carries at least this share of the largest channel's motion [1]
    candidate_motion_share: float = 0.1
    analysis_periods: float = 3.0  # the analysis: the newest this x T_f [1]
    detection_periods: float = 2.0  # T_f is found in this many of its periods [1]
    # once T_f is found the analysis grows by this many samples per window sample [1]
    span_growth: float = 0.5
    period_window: float = 36.0  # the window of samples, >= the variance window [s]

    def validate(self) -> None:
        """Raise ConfigError naming the first bad field."""
        self.readout.validate()
        require_in_range("aperiodicity_limit", self.aperiodicity_limit, 0.0, 1.0,
                         low_open=True)  # fmt: skip
        require_positive("orientation_length", self.orientation_length)
        require_positive("channel_match_tolerance", self.channel_match_tolerance)
        require_nonnegative("channel_switch_margin", self.channel_switch_margin)
        require_in_range("candidate_motion_share", self.candidate_motion_share, 0.0, 1.0)
        require_positive("analysis_periods", self.analysis_periods)
        require_in_range("detection_periods", self.detection_periods, 1.5, 10.0)
        require_in_range("span_growth", self.span_growth, 0.0, 1.0, low_open=True)
        require_positive("period_window", self.period_window)


def difference_function(samples: np.ndarray, nfft: int) -> np.ndarray:
    """YIN's difference function ``d(tau)`` of each column of ``samples``, for the lags
    ``tau = 1 .. n - 1`` (in samples).

    samples : array, shape (n, channels), oldest first. ``d(tau)`` is the mean of
    ``(l(t) - l(t - tau))^2`` over the ``n - tau`` overlapping samples, with the
    autocorrelation by an FFT of length ``nfft >= 2 n - 1``. Returns shape (n - 1, channels).
    """
    n = len(samples)
    s = samples - samples.mean(axis=0)  # the mean removed (q_w ~ 1: keep the precision)
    spectrum = np.fft.rfft(s, n=nfft, axis=0)
    # r(tau) = sum_t s(t) s(t + tau), for tau = 1 .. n - 1
    r = np.fft.irfft(spectrum.real**2 + spectrum.imag**2, n=nfft, axis=0)[1:n]
    sq = np.zeros((n + 1, s.shape[1]))  # sq[k] = sum_{t < k} s(t)^2
    np.cumsum(s * s, axis=0, out=sq[1:])
    lags = np.arange(1, n, dtype=float)[:, None]
    k = np.arange(1, n)
    # sum of s(t)^2 over t < n - tau plus over t >= tau, minus 2 r(tau), per overlap
    return (sq[n - k] + sq[n] - sq[k] - 2.0 * r) / (n - lags)


def cumulative_mean_normalized(d: np.ndarray) -> np.ndarray:
    """``d'(tau) = d(tau) tau / sum_{j <= tau} d(j)`` of a difference function ``d`` of
    shape (n - 1, channels) (lags 1 .. n - 1); NaN where ``d`` is 0 up to ``tau``."""
    lags = np.arange(1, len(d) + 1, dtype=float)[:, None]
    with np.errstate(divide="ignore", invalid="ignore"):
        return d * lags / np.cumsum(d, axis=0)


def cumulative_mean_normalized_difference(samples: np.ndarray, nfft: int) -> np.ndarray:
    """YIN's ``d'(tau)`` of each column of ``samples`` (oldest first), lags ``1 .. n - 1``:
    :func:`cumulative_mean_normalized` of :func:`difference_function`, shape (n - 1, channels);
    NaN where ``d`` is 0 up to ``tau`` (a constant signal)."""
    return cumulative_mean_normalized(difference_function(samples, nfft))


def first_dips(d_prime: np.ndarray, lag_min: int, lag_hi: int, threshold: float):
    """The first dip of each column of ``d'`` (lags 1 .. n - 1, in samples) below
    ``threshold`` at a lag in ``[lag_min, lag_hi]`` (a local minimum, ties included),
    refined by the vertex of the parabola through it and its neighbours (moved by at most
    half a sample). Returns ``(found, lag)``, shape (channels,) each; ``lag`` in samples
    (``lag_min`` where nothing is found)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        seg = d_prime[lag_min - 2 : lag_hi + 1]  # lags lag_min - 1 .. lag_hi + 1
        mid = seg[1:-1]
        dip = (mid <= seg[:-2]) & (mid <= seg[2:]) & (mid < threshold)
        found = dip.any(axis=0)
        i = np.argmax(dip, axis=0)  # the first dip (0 where there is none)
        ch = np.arange(seg.shape[1])
        a, b, c = seg[i, ch], seg[i + 1, ch], seg[i + 2, ch]
        curv = a - 2.0 * b + c
        shift = np.where(curv > 0.0, 0.5 * (a - c) / curv, 0.0)  # the parabola's vertex
    return found, lag_min + i + np.clip(shift, -0.5, 0.5)


def fundamental_vector(newest_first: np.ndarray, omega_dt: float,
                       scale: np.ndarray) -> np.ndarray:
    """``C_i`` of ``eq:pose_phase``, shape (7,) complex: ``sqrt(c_i) (2 / m) sum_j (s_ij -
    mean_i) exp(i omega dt_w j)`` over the samples ``s_j`` newest first (shape (m, 7), one
    period; ``omega_dt = omega dt_w``), ``scale = c_i``. For ``s_i(t) = A_i cos(omega t +
    theta_i)`` over one period it is ``sqrt(c_i) A_i exp(i (omega t_0 + theta_i))`` at the
    newest sample's time ``t_0``. ``m`` is ``T / dt_w`` rounded, so the phase leaks by up to
    ~``0.5 / m`` rad."""
    s = newest_first - newest_first.mean(axis=0)
    m = s.shape[0]
    return (np.exp(1j * omega_dt * np.arange(m)) @ s) * ((2.0 / m) * np.sqrt(scale))


def pose_phase(template: np.ndarray, c: np.ndarray) -> float:
    """``psi_w = arg sum_i conj(u_i) C_i`` (``eq:pose_phase``) [rad]."""
    return float(np.angle(np.vdot(template, c)))


class WindowLags:
    """The lags of the dip search, in window samples: ``T`` in ``[2 pi / omega_max,
    2 pi / omega_min]``, with at least ``min_overlap`` of overlap; ``nfft`` the FFT length
    for the whole window."""

    def __init__(self, readout: WindowReadout, sample_dt: float, window_length: int,
                 omega_min: float, omega_max: float):  # fmt: skip
        self.nfft = 1 << (2 * window_length - 1).bit_length()
        self.lag_min = max(2, math.floor(TWO_PI / omega_max / sample_dt))
        self.lag_max = math.ceil(TWO_PI / omega_min / sample_dt)
        self.min_overlap = max(2, math.ceil(readout.min_overlap / sample_dt))

    def upper(self, n: int) -> int:
        """The longest lag searched in ``n`` samples."""
        return min(self.lag_max, n - self.min_overlap)


def window_periods(oldest_first: np.ndarray, fallback: np.ndarray, lags: WindowLags,
                   readout: WindowReadout, sample_dt: float) -> np.ndarray:  # fmt: skip
    """:class:`WindowReadout`'s target ``T_i`` [s] (7,) from the window samples (n, 7) oldest
    first: the first dip within ``tolerance`` of ``fallback`` (``2 pi / omega_i``), else
    ``fallback``."""
    lag_hi = lags.upper(len(oldest_first))
    if lag_hi - lags.lag_min < 2:
        return fallback  # too few samples for a dip
    d_prime = cumulative_mean_normalized_difference(oldest_first, lags.nfft)
    found, lag = first_dips(d_prime, lags.lag_min, lag_hi, readout.threshold)
    periods = lag * sample_dt
    found &= np.abs(periods - fallback) <= readout.tolerance * fallback
    return np.where(found, periods, fallback)


class Reading(NamedTuple):
    """YIN of the analysed samples: ``d``, ``d'`` (n - 1, 7), each channel's first dip
    ``found`` and ``periods`` [s], and its aperiodicity ``depth`` (the deepest ``d'``)."""

    d: np.ndarray
    found: np.ndarray
    periods: np.ndarray
    depth: np.ndarray


class FundamentalPeriodEstimator:
    """The fundamental selector's steps on the AFO's state ``x`` (parts named by
    ``layout``: ``T_f``, ``T_f_lost``, ``T_f_span``, ``aperiodicity``, ``psi``,
    ``psi_correction``, ``phase_template``, ``phase_period``, and the AFO's ``omega``,
    ``residual``, ``variance``, ``weights``, ``T_d``, ``k``)."""

    def __init__(self, selector: FundamentalSelector, layout: StateLayout, lags: WindowLags,
                 sample_dt: float, window_length: int, variance_length: int,
                 guard_max_residual_ratio: float, omega_min: float,
                 omega_max: float):  # fmt: skip
        self.selector, self.layout, self.lags = selector, layout, lags
        self.omega_min, self.omega_max = omega_min, omega_max
        self.sample_dt, self.window_length = sample_dt, window_length
        self.variance_length = variance_length
        self.ratio = guard_max_residual_ratio
        # the weights c_i of the pose's difference function sum_i c_i d_i
        self.pose_scale = pm.pose_feature_scale(selector.orientation_length) ** 2
        # the trial periods of the detection, in window samples, 10 % apart
        self.trial_lags = lags.lag_min * 1.1 ** np.arange(
            math.ceil(math.log(lags.lag_max / lags.lag_min) / math.log(1.1)) + 1)

    def _newest(self, window: np.ndarray, w: int, n: int) -> np.ndarray:
        """The newest ``n`` samples of the ring buffer ``window`` (row ``w`` the newest),
        oldest first."""
        return window[(w + 1 - n + np.arange(n)) % self.window_length]

    def select(self, x: np.ndarray, window: np.ndarray, w: int, filled: int,
               weights: np.ndarray, zeta: float):  # fmt: skip
        """One window sample of the selector. Returns ``(target, choice)``: the readout's
        target ``T_i`` (7,), and ``None`` (no task period yet: the paper's rule) or
        ``(T_d, k, has_phase, found_now)``. Writes ``T_f`` and its bookkeeping, the
        aperiodicities and a re-seeded ``omega`` into ``x``."""
        L = self.layout
        fallback = TWO_PI / x[L.omega]  # eq:period
        T_before = float(x[L.T_f][0])
        if T_before > 0.0:  # one more sample of the motion in view (span_growth)
            x[L.T_f_span] += self.selector.span_growth
        n = self._analysis_length(x, filled)
        if T_before == 0.0:
            n = self._detection_length(weights, window, w, filled, n)
        reading = self._read(self._newest(window, w, n))
        if reading is None:  # too few samples for a dip: the paper's rule meanwhile
            return fallback, None
        x[L.aperiodicity] = reading.depth
        fit = x[L.residual] / np.maximum(x[L.variance], 1e-300)  # unexplained fraction
        fallback = self._reseed(x, reading, weights, fit, fallback)
        tol = self.selector.readout.tolerance
        near = reading.found & (np.abs(reading.periods - fallback) <= tol * fallback)
        target = np.where(near, reading.periods, fallback)
        self._task_period(x, reading, weights, n)
        T_f = float(x[L.T_f][0])
        if T_f == 0.0:
            if x[L.T_f_lost][0] > 0.0:  # lost: T_d and k held
                return target, (float(x[L.T_d]), int(x[L.k]), False, False)
            return target, None
        k = self._channel(x, reading, weights, fit, T_f)
        T_d = self._follow(float(x[L.T_d]), T_f, T_before == 0.0, zeta)
        return target, (T_d, k, True, T_before == 0.0)

    def _read(self, oldest_first: np.ndarray) -> Reading | None:
        """YIN of each channel over the analysed samples (``None``: too few for a dip)."""
        lags = self.lags
        lag_hi = lags.upper(len(oldest_first))
        if lag_hi - lags.lag_min < 2:
            return None
        d = difference_function(oldest_first, lags.nfft)
        d_prime = cumulative_mean_normalized(d)
        found, lag = first_dips(d_prime, lags.lag_min, lag_hi, self.selector.readout.threshold)
        # aperiodicity: the deepest d' at the allowed lags (1: no periodicity, or constant)
        # (a still channel's d' is rounding noise, even negative: it is not moving)
        depth = np.clip(np.nan_to_num(d_prime[lags.lag_min - 1 : lag_hi], nan=1.0), 0.0, 1.0)
        return Reading(d, found, lag * self.sample_dt, depth.min(axis=0))

    def _analysis_length(self, x: np.ndarray, filled: int) -> int:
        """The number of newest samples analysed: ``analysis_periods x T_ref``, at most
        ``filled``. Once ``T_f`` is found, ``T_ref = T_f`` and not back past where it was
        found (``T_f_span``); before, the longest period of any moving channel's oscillator
        (of all channels' if none moves), and at least the variance window."""
        sel, L = self.selector, self.layout
        T_f = float(x[L.T_f][0])
        if T_f > 0.0:  # (a longer period, up to ~2 T_f, can still be seen)
            n = min(filled, math.ceil(sel.analysis_periods * T_f / self.sample_dt))
            return min(n, int(x[L.T_f_span][0]))
        oscillator_periods = TWO_PI / x[L.omega]
        moving = x[L.weights] >= 0.5
        T_ref = float(oscillator_periods[moving].max() if moving.any()
                      else oscillator_periods.max())  # fmt: skip
        m = math.ceil(sel.analysis_periods * T_ref / self.sample_dt)
        return min(filled, max(self.variance_length, m))

    def _detection_length(self, weights: np.ndarray, window: np.ndarray, w: int,
                          filled: int, default: int) -> int:
        """Before ``T_f`` is found: the shortest ``detection_periods x T_j`` newest samples
        (trial periods ``T_j`` from ``2 pi / omega_max`` up by 10 %) whose pose difference
        function (moving channels) has a dip of ``d'`` below the threshold at a lag up to
        ``T_j``; ``default`` when there is none."""
        sel, lags = self.selector, self.lags
        moving = weights >= 0.5
        if not moving.any():
            return default
        for lag_j in self.trial_lags:
            n = math.ceil(sel.detection_periods * lag_j)
            if n > filled:
                break
            lag_hi = min(int(lag_j), n - lags.min_overlap)
            if lag_hi - lags.lag_min < 2:
                continue
            oldest_first = self._newest(window, w, n)
            d = difference_function(oldest_first[:, moving], 1 << (2 * n - 1).bit_length())
            d_joint = (d * self.pose_scale[moving]).sum(axis=1, keepdims=True)
            found, _ = first_dips(cumulative_mean_normalized(d_joint), lags.lag_min, lag_hi,
                                  sel.readout.threshold)  # fmt: skip
            if found[0]:
                return n
        return default

    def _reseed(self, x: np.ndarray, reading: Reading, weights: np.ndarray, fit: np.ndarray,
                fallback: np.ndarray) -> np.ndarray:  # fmt: skip
        """Re-seed ``omega_i = 2 pi / own period`` of a moving, periodic channel whose
        oscillator does not fit it and sits outside the tolerance of its own period (the
        clipped frequency law does not get from ~4 s to 1.5 s within a demonstration);
        returns ``2 pi / omega_i`` after it."""
        sel, L = self.selector, self.layout
        periods = reading.periods
        reseed = reading.found & (weights >= 0.5) & (reading.depth <= sel.aperiodicity_limit)
        reseed &= fit > self.ratio
        reseed &= np.abs(periods - fallback) > sel.readout.tolerance * periods
        if not reseed.any():
            return fallback
        omega = np.clip(TWO_PI / periods, self.omega_min, self.omega_max)
        x[L.omega] = np.where(reseed, omega, x[L.omega])
        return TWO_PI / x[L.omega]

    def _task_period(self, x: np.ndarray, reading: Reading, weights: np.ndarray,
                     n: int) -> None:  # fmt: skip
        """``T_f``: the first dip of ``d'`` of the pose's difference function over the moving
        channels, within the threshold of its deepest (a jittered period's dip at ``T`` is
        shallower than at ``2 T``); followed near the period found, lost when the pose no
        longer repeats there or nothing moves periodically."""
        sel, L, lags = self.selector, self.layout, self.lags
        joint = weights >= 0.5
        periodic = joint & (reading.depth <= sel.aperiodicity_limit)
        if not periodic.any():
            if x[L.T_f][0] > 0.0:  # a standstill after the release: lost, T_d held
                self._lose(x)
            return
        d_joint = (reading.d[:, joint] * self.pose_scale[joint]).sum(axis=1, keepdims=True)
        dp_joint = cumulative_mean_normalized(d_joint)
        lag_hi = lags.upper(n)
        deepest = float(np.nanmin(dp_joint[lags.lag_min - 1 : lag_hi], initial=np.inf))
        ok, lag_f = first_dips(dp_joint, lags.lag_min, lag_hi,
                               max(deepest, 0.0) + sel.readout.threshold)  # fmt: skip
        ok = self._follow_task_period(x, dp_joint, ok, lag_f, n, deepest)
        if ok[0]:
            x[L.T_f] = lag_f[0] * self.sample_dt

    def _lose(self, x: np.ndarray) -> None:
        """The task period is lost: ``T_f = 0``, found again as at the start."""
        L = self.layout
        x[L.T_f] = 0.0
        x[L.T_f_lost] = 1.0
        x[L.T_f_span] = 0.0

    def _follow_task_period(self, x: np.ndarray, dp_joint: np.ndarray, ok: np.ndarray,
                            lag_f: np.ndarray, n: int, deepest: float):  # fmt: skip
        """The hysteresis: whether the first dip ``lag_f`` (or the one near the period
        already found, written into ``lag_f``) is the task period. A period found is
        followed while a dip of ``d'`` lies within ``channel_match_tolerance`` of it; else it
        is lost. A new one needs two of its periods in the analysis and the pose's deepest
        dip periodic by the aperiodicity limit."""
        sel, L, lags = self.selector, self.layout, self.lags
        T_old = float(x[L.T_f][0])
        if T_old > 0.0:
            tol = sel.channel_match_tolerance
            lo = max(lags.lag_min, math.floor(T_old * (1.0 - tol) / self.sample_dt))
            hi = min(lags.upper(n), math.ceil(T_old * (1.0 + tol) / self.sample_dt))
            if hi - lo >= 2:
                near, lag_near = first_dips(dp_joint, lo, hi, max(
                    max(deepest, 0.0) + sel.readout.threshold, sel.aperiodicity_limit))
                if near[0]:
                    lag_f[0] = self._octave_up(dp_joint, float(lag_near[0]), n)
                    return near
            self._lose(x)
            return np.zeros(1, dtype=bool)
        ok = ok & (lag_f <= 0.5 * n) & (deepest <= sel.aperiodicity_limit)
        if ok[0]:
            x[L.T_f_lost] = 0.0
            x[L.T_f_span] = float(n)  # the samples it was found in
        return ok

    def _octave_up(self, dp_joint: np.ndarray, lag: float, n: int) -> float:
        """The period ``lag`` (in samples) followed, or its double where the pose repeats
        much better (``d'`` below a quarter of ``d'(lag)``, itself above half the threshold,
        within half of ``channel_match_tolerance`` of ``2 lag``): the detection can take
        half the period of a tall figure-eight whose larger channel runs at ``T / 2``."""
        sel, lags = self.selector, self.lags
        here = float(dp_joint[int(round(lag)) - 1, 0])
        if not here > 0.5 * sel.readout.threshold:
            return lag
        tol = 0.5 * sel.channel_match_tolerance
        lo = max(lags.lag_min, math.floor(2.0 * lag * (1.0 - tol)))
        hi = min(lags.upper(n), math.ceil(2.0 * lag * (1.0 + tol)))
        if hi - lo < 2:
            return lag
        found, lag2 = first_dips(dp_joint, lo, hi, 0.25 * here)
        return float(lag2[0]) if found[0] else lag

    def _channel(self, x: np.ndarray, reading: Reading, weights: np.ndarray, fit: np.ndarray,
                 T_f: float) -> int:  # fmt: skip
        """The selected channel ``k``: the candidates run at ``T_f`` (their own first dip),
        are periodic, carry ``candidate_motion_share`` of the motion and their oscillator
        fits them; ``k`` is kept while it runs at ``T_f``, unless it fits worse than twice
        the guard's ratio and a candidate fits better by ``channel_switch_margin``."""
        sel, L = self.selector, self.layout
        joint = weights >= 0.5
        periodic = joint & (reading.depth <= sel.aperiodicity_limit)
        own_T_f = reading.found & periodic
        own_T_f &= np.abs(reading.periods - T_f) <= sel.channel_match_tolerance * T_f
        # ... and carry a share of the motion (the tool's wobble in contact can fit its
        # oscillator best, but its phase is not the hand's)
        motion = self.pose_scale * x[L.variance]
        own_T_f &= motion >= sel.candidate_motion_share * float(motion[joint].max())
        candidates = own_T_f & (fit <= self.ratio)
        k = int(x[L.k])
        keep = bool(own_T_f[k])
        if candidates.any():
            best = int(np.argmin(np.where(candidates, fit, np.inf)))
            poor = fit[k] > 2.0 * self.ratio and fit[best] < fit[k] - sel.channel_switch_margin
            if not keep or poor:
                k = best
        elif not keep and own_T_f.any():
            # no oscillator fits yet: the best fitting channel that runs at T_f
            k = int(np.argmin(np.where(own_T_f, fit, np.inf)))
        return k

    def _follow(self, T_d: float, T_f: float, found_now: bool, zeta: float) -> float:
        """``T_d`` follows ``T_f`` at the rate ``zeta / tau``; a period just found (or a
        first ``T_d``) is taken at once."""
        if not T_d > 0.0 or found_now:
            return T_f
        gain = min(1.0, zeta * self.sample_dt / self.selector.readout.time_constant)
        return T_d + gain * (T_f - T_d)

    def phase_step(self, x: np.ndarray, window: np.ndarray, w: int, found_now: bool) -> None:
        """``eq:pose_phase`` at a window sample with a task period: ``psi_w`` of the newest
        ``T_f`` of the window, the template ``u`` moved towards this sample's shape, and
        ``psi`` set to ``psi_w`` (``found_now``, or a template set anew) or the difference
        ``wrap(psi_w - psi)`` left in ``psi_correction`` to phase in over the cycles to the
        next window sample."""
        L = self.layout
        T_f = float(x[L.T_f][0])
        m = max(2, round(T_f / self.sample_dt))
        newest_first = window[(w - np.arange(m)) % self.window_length]
        c = fundamental_vector(newest_first, TWO_PI / T_f * self.sample_dt, self.pose_scale)
        norm = float(np.linalg.norm(c))
        if not norm > 0.0:  # nothing moves at T_f in the window: psi runs on
            x[L.psi_correction] = 0.0
            return
        u = x[L.phase_template].reshape(2, -1)  # rows: real, imaginary parts
        template = u[0] + 1j * u[1]
        T_u = float(x[L.phase_period][0])  # T_f at the last window sample's phase step
        tol = self.selector.channel_match_tolerance
        new_template = not (T_u > 0.0 and abs(T_f - T_u) <= tol * T_u)
        psi = float(x[L.psi][0])
        if new_template:
            # continuous where psi runs on (an octave); on a period found, the phase of the
            # channel moving most
            psi0 = float(np.angle(c[np.argmax(np.abs(c))])) if found_now else psi
            template = c * np.exp(-1j * psi0) / norm
        psi_w = pose_phase(template, c)
        template = template + (self.sample_dt / T_f) * (c * np.exp(-1j * psi_w) / norm - template)
        template /= np.linalg.norm(template)
        u[0], u[1] = template.real, template.imag
        x[L.phase_period] = T_f
        if found_now or new_template:
            x[L.psi] = psi_w
            x[L.psi_correction] = 0.0
        else:
            x[L.psi_correction] = math.remainder(psi_w - psi, TWO_PI)

