"""The AFO's fast path: :class:`AFOFastCore`, the arithmetic steps of :class:`AFOCore` in
Python floats (private; the AFO system's default, ``drake_vic.control.fast_paths``).

The cycle (events, window, bookkeeping, the fundamental selector's estimator) is the
readable core's; only its per-cycle arithmetic steps are overridden. On 7 channels numpy's
per-call cost dominates, so the oscillators, the clips and the selection run per channel in
Python floats, with the operations of the readable core's array form in the same order
(numpy's NaN rules of ``np.clip`` and ``argmax`` included), and the window readout evaluates
only the lags its dip search reads: the states are bitwise those of :class:`AFOCore`
(``tests/control/test_afo.py``). Drake-free.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.afo_core import N_CHANNELS, TWO_PI, AFOConfig, AFOCore

__all__ = ["AFOFastCore"]


class AFOFastCore(AFOCore):
    """:class:`AFOCore` with its arithmetic steps in floats (bitwise the same)."""

    def __init__(self, config: AFOConfig | None = None, time_step: float = 0.002):
        super().__init__(config, time_step)
        L = self.layout
        # the oscillators' parts, read and written as one span; offsets within it by name
        self._oscillators = L.span("phi", "variance")
        base = L.phi.start
        names = ("phi", "omega", "alpha0", "alpha", "beta", "residual", "variance")
        self._at = {name: L[name].start - base for name in names}
        # the readout (empty with OmegaReadout) up to the selection's weights: one span
        self._selection = L.span("readout", "weights")
        s = self._selection.start
        self._T_d_at, self._k_at = L.T_d - s, L.k - s
        self._weights_at = L.weights.start - s
        self._window_readout = L.shape("readout") != (0,)
        if self.lags is not None:
            self._lag_values = np.arange(1, self.window_length, dtype=float)
        self._cols = np.arange(N_CHANNELS)
        self._abc_offsets = np.array([[0], [1], [2]])
        self._arange_window = np.arange(self.window_length)

    def _finite_sample(self, pose_measured, zeta: float):
        """The sample as a list of 7 floats, or ``None`` if it or ``zeta`` is not finite."""
        l = np.asarray(pose_measured, dtype=float).tolist()
        if not (math.isfinite(zeta) and math.isfinite(sum(l))):
            # a sum of finite values may overflow: then check each value
            if not (math.isfinite(zeta) and all(map(math.isfinite, l))):
                return None
        return l

    def _continue_hemisphere(self, x: np.ndarray, l):
        """``l`` with the quaternion in the hemisphere of ``q_ref``, which it becomes."""
        L = self.layout
        q = x[L.q_ref].tolist()
        if l[3] * q[0] + l[4] * q[1] + l[5] * q[2] + l[6] * q[3] < 0.0:
            l[3], l[4], l[5], l[6] = -l[3], -l[4], -l[5], -l[6]
        x[L.q_ref] = l[3:7]
        return l

    def _oscillator_step(self, x: np.ndarray, l, zeta: float) -> None:
        """eq:oscillator per channel in floats: e = l - alpha0 - alpha cos(phi) - beta
        sin(phi), rate = a e_c (clipped), coupling = zeta dt rate sin(phi), learn = zeta eta
        dt e; the clips as ``np.clip`` (``np.minimum(np.maximum(a, lo), hi)``, NaN kept)."""
        cfg, dt, at = self.config, self.time_step, self._at
        s = x[self._oscillators].tolist()
        o_phi, o_omega, o_alpha0 = at["phi"], at["omega"], at["alpha0"]
        o_alpha, o_beta, o_res, o_var = at["alpha"], at["beta"], at["residual"], at["variance"]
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
        for i in range(N_CHANNELS):
            phi, omega, alpha0 = s[o_phi + i], s[o_omega + i], s[o_alpha0 + i]
            cos_phi, sin_phi = cos(phi), sin(phi)
            e = l[i] - alpha0 - s[o_alpha + i] * cos_phi - s[o_beta + i] * sin_phi
            if normalize:
                amp = math.sqrt(2.0 * s[o_var + i])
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
            s[o_phi + i] = (phi + (omega * dt - coupling)) % TWO_PI  # np.mod
            v = omega - coupling
            v = omin if v < omin else v
            s[o_omega + i] = omax if v > omax else v
            if learn_alpha0:
                s[o_alpha0 + i] = alpha0 + learn
            v = s[o_alpha + i] + learn * cos_phi
            v = nb if v < nb else v
            s[o_alpha + i] = b if v > b else v
            v = s[o_beta + i] + learn * sin_phi
            v = nb if v < nb else v
            s[o_beta + i] = b if v > b else v
            if active:
                r = s[o_res + i]
                s[o_res + i] = r + rg * (e * e - r)
        x[self._oscillators] = s

    def _window_variance(self, window: np.ndarray, w: int, filled: int) -> np.ndarray:
        """``window[:filled].var(axis=0)`` by the ufuncs np.var calls (the same operations);
        a variance window shorter than the sample window: the readable core's."""
        if self.variance_length != self.window_length:
            return AFOCore._window_variance(self, window, w, filled)
        rows = window[:filled]
        mean = np.add.reduce(rows, axis=0, keepdims=True)
        np.true_divide(mean, filled, out=mean)
        dev = np.subtract(rows, mean)
        np.square(dev, out=dev)
        var = np.add.reduce(dev, axis=0)
        np.true_divide(var, filled, out=var)
        return var

    def _period_mean(self, window: np.ndarray, w: int, filled: int, omega: np.ndarray):
        """The mean of the newest ``m_i`` samples (one period ``T_i``): their running sum,
        newest first (np.cumsum adds row by row, so only the rows up to ``max(m)``)."""
        length = self.window_length
        scale = TWO_PI / (self.decimation * self.time_step)
        # omega ** -1 is numpy's reciprocal (1 / omega; Python's pow may differ)
        m = [min(max(round(1.0 / om * scale), 1), filled)  # np.rint: half to even
             for om in omega.tolist()]  # fmt: skip
        top = max(m)
        if top <= w + 1:  # rows w, w - 1, ..., w - top + 1
            newest = window[w + 1 - top : w + 1][::-1]
        else:  # rows w .. 0, then length - 1 down
            newest = np.concatenate((window[w::-1], window[: length - 1 - (top - w - 1) : -1]))
        csum = np.add.accumulate(newest, axis=0)  # np.cumsum
        return [csum.item(mi - 1, i) / mi for i, mi in enumerate(m)]

    def _window_periods(self, window: np.ndarray, w: int, filled: int, omega: np.ndarray):
        """:func:`~drake_vic.control.fundamental_period.window_periods` evaluating only the
        lags the dip search reads (``d`` up to ``lag_hi + 1``, ``d'`` from ``lag_min - 1``),
        each with the operations of the full-length form, on the transposed (7, n) samples
        (elementwise operations, each line's FFT and cumsum are the same in either layout),
        the per-channel tail in floats."""
        readout, lags = self.readout, self.lags
        fallback = [TWO_PI / om for om in omega.tolist()]
        lag_min = lags.lag_min
        lag_hi = lags.upper(filled)
        if lag_hi - lag_min < 2:
            return fallback
        n = filled
        length = self.window_length
        if n == length:  # rows w + 1 .. length - 1, then 0 .. w
            s = np.concatenate((window[w + 1 :], window[: w + 1]))
        else:
            s = window[(w + 1 - n + self._arange_window[:n]) % length]
        mean = np.add.reduce(s, axis=0)  # s.mean(axis=0): a sum row by row
        np.true_divide(mean, n, out=mean)
        st = np.ascontiguousarray(s.T)
        np.subtract(st, mean[:, None], out=st)
        spec = np.fft.rfft(st, n=lags.nfft, axis=1)
        rows = lag_hi + 1  # d(tau) for tau = 1 .. lag_hi + 1: columns 0 .. lag_hi
        r = np.fft.irfft(spec.real**2 + spec.imag**2, n=lags.nfft, axis=1)[:, 1 : rows + 1]
        sq = np.zeros((N_CHANNELS, n + 1))
        np.square(st, out=st)
        np.add.accumulate(st, axis=1, out=sq[:, 1:])  # np.cumsum
        lag_values = self._lag_values[:rows]
        # columns k = 1 .. rows of sq[n - k] + sq[n] - sq[k] - 2 r, per overlap n - k
        d = np.add(sq[:, n - 1 : n - 1 - rows : -1], sq[:, n : n + 1])
        np.subtract(d, sq[:, 1 : rows + 1], out=d)
        np.multiply(r, 2.0, out=r)
        np.subtract(d, r, out=d)
        np.true_divide(d, n - lag_values, out=d)
        lo = lag_min - 2  # lags lag_min - 1 .. lag_hi + 1 of d'
        with np.errstate(divide="ignore", invalid="ignore"):
            cs = np.add.accumulate(d, axis=1)  # np.cumsum
            seg = np.multiply(d[:, lo:], lag_values[lo:])
            np.true_divide(seg, cs[:, lo:], out=seg)
            mid = seg[:, 1:-1]
            dip = mid <= seg[:, :-2]
            dip &= mid <= seg[:, 2:]
            dip &= mid < readout.threshold
        first = np.argmax(dip, axis=1)  # first dip, 0 where there is none
        found = dip[self._cols, first].tolist()  # dip.any(axis=1)
        abc = seg[self._cols, first + self._abc_offsets].tolist()  # seg[col, i + (0, 1, 2)]
        tol = readout.tolerance
        target = []
        for i, a, b, c, ok, fb in zip(first.tolist(), *abc, found, fallback):
            curv = a - 2.0 * b + c
            shift = 0.5 * (a - c) / curv if curv > 0.0 else 0.0
            if shift < -0.5:  # np.clip(shift, -0.5, 0.5), NaN kept
                shift = -0.5
            elif shift > 0.5:
                shift = 0.5
            period = (lag_min + i + shift) * self.sample_dt
            ok = ok and abs(period - fb) <= tol * fb
            target.append(period if ok else fb)
        return target

    def _relax_readout(self, x: np.ndarray, target, filled: int, zeta: float) -> None:
        """The readout towards ``target`` by the gain ``zeta dt_w / tau``, in floats."""
        L = self.layout
        if filled <= 1:
            x[L.readout] = target
            return
        gain = min(1.0, zeta * self.decimation * self.time_step / self.readout.time_constant)
        x[L.readout] = [r + gain * (t - r) for r, t in zip(x[L.readout].tolist(), target)]

    def _store_selection(self, x: np.ndarray, weights_changed: bool = True) -> None:
        """eq:periodselector in floats; the stored weights are reused unless
        ``weights_changed`` (``variance_sigmoid`` with numpy's exp, then floats)."""
        cfg, L, n = self.config, self.layout, N_CHANNELS
        at = self._at
        s = x[self._oscillators].tolist()
        omegas = s[at["omega"] : at["omega"] + n]
        residuals = s[at["residual"] : at["residual"] + n]
        variances = s[at["variance"] : at["variance"] + n]
        tail = x[self._selection].tolist()  # the readout (maybe empty), T_d, k, weights
        if weights_changed:
            a_l, sigma0 = cfg.sigmoid_steepness, cfg.sigmoid_threshold
            z = [-a_l * (v - sigma0) for v in variances]
            z = [(700.0 if v > 700.0 else v) for v in z]  # np.minimum, np.maximum
            z = [(-700.0 if v < -700.0 else v) for v in z]
            lbar = [1.0 / (1.0 + e) for e in np.exp(z).tolist()]
            top = max(lbar) if not math.isnan(sum(lbar)) else math.nan  # lbar.max()
            weights = [v / top for v in lbar]
            x[L.weights] = weights
        else:
            weights = tail[self._weights_at :]
        if self._window_readout and x[L.filled] != 0.0:
            periods = tail[:n]
        else:
            periods = [TWO_PI / omega for omega in omegas]  # eq:period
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
        x[L.T_d] = periods[k]
        j = int(tail[self._k_at])
        if k != j:  # AFOCore._store: psi = phi_k + offset stays continuous
            phi = s[at["phi"] : at["phi"] + n]
            x[L.phase_offset] = math.fmod(x[L.phase_offset] + phi[j] - phi[k], TWO_PI)
        x[L.k] = k
