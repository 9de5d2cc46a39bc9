"""The AFO's fast path: :class:`AFOFastCore`, the per-cycle update of :class:`AFOCore` in
Python floats (private; the AFO system's default, ``drake_vic.control.fast_paths``).

On 7 channels numpy's per-call cost dominates, so the oscillators, the clips and the period
selection run per channel in Python floats, with the operations of the readable core's
array form in the same order (numpy's NaN rules of ``np.clip`` and ``argmax`` included),
and the YIN readout evaluates only the lags its dip search reads: the states are bitwise
those of :class:`AFOCore` (``tests/control/test_afo.py``). Drake-free.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control.afo_core import N_CHANNELS, TWO_PI, AFOConfig, AFOCore

__all__ = ["AFOFastCore"]


class AFOFastCore(AFOCore):
    """:class:`AFOCore` with the per-cycle :meth:`update` in floats (bitwise the same)."""

    def __init__(self, config: AFOConfig | None = None, time_step: float = 0.002):
        super().__init__(config, time_step)
        L = self.layout
        n = N_CHANNELS
        # the parts read every cycle as plain attributes; the update indexes the head
        # (phi .. variance, q_ref, the counters) by the offsets of the layout checked here
        self._selection_start = L.T_d
        self._readout, self._variance, self._omega = L.readout, L.variance, L.omega
        self._alpha0, self._theta, self._buffer = L.alpha0, L.theta, L.buffer
        self._write, self._filled = L.write, L.filled
        self._head_size = L.buffer.start
        assert L.names[:12] == ("phi", "omega", "alpha0", "alpha", "beta", "residual",
                                "variance", "q_ref", "started", "count", "write", "filled")  # fmt: skip
        assert (L.q_ref, L.started, L.filled) == (slice(49, 53), 53, 56)
        assert self._head_size == 7 * n + 8 and L.weights.start == L.T_d + 2 == L.k + 1
        if self.config.period_readout == "window":
            self._lag_values = np.arange(1, self.window_length, dtype=float)
        self._l = np.empty(n)
        self._cols = np.arange(n)
        self._abc_offsets = np.array([[0], [1], [2]])
        self._arange_window = np.arange(self.window_length)
        self._buf_view_shape = (self.window_length, n)
        self._weights, self._k, self._phase_offset = L.weights, L.k, L.phase_offset
        # the fundamental selector, or a variance window shorter than the sample window:
        # the window sample (every `decimation` cycles) is the readable core's numpy
        self._readable_window = self.fundamental or self.variance_length != self.window_length

    def update(self, x: np.ndarray, pose_measured: np.ndarray, zeta: float) -> None:
        """Advance state ``x`` in place by one period with the sample ``pose_measured`` (7,).

        Per channel in Python floats (numpy's per-call cost dominates on 7 values), with
        the operations of :class:`AFOCore`'s array form in the same order, so the results
        are bitwise those of the readable core (tested); the window is numpy.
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
            x[self._theta] = [t + a for t, a in zip(x[self._theta].tolist(), advances)]
        count = int(head[54])
        pushed = count % self.decimation == 0
        head[54] = (count + 1) % self.decimation
        x[: self._head_size] = head
        # with zeta = 0 the inputs of the selection (T_i, Var{l_i}, the residuals) are
        # frozen exactly (omega - 0 = omega), so the stored selection stays current;
        # Var{l_i}, hence the weights, changes only with a window sample
        if self._readable_window:
            if pushed:
                self._l[:] = l
                AFOCore._push_window_sample(self, x, self._l, zeta)
            if not self.fundamental:  # (the fundamental selector selects with a sample)
                AFOCore._store_selection(self, x)
        elif pushed:
            self._l[:] = l
            self._push_sample_floats(x, self._l, zeta)
            self._store_selection_floats(
                x, head[7:14], head[35:42], x[self._variance].tolist(), x[self._filled], True
            )
        else:
            self._store_selection_floats(x, head[7:14], head[35:42], head[42:49], head[56])

    def _store_selection_floats(
        self, x, omegas, residuals, variances, filled, variance_changed: bool = False
    ) -> None:
        """The selection of ``eq:periodselector`` of ``x`` stored in floats, given its
        ``omega_i``, residuals, ``Var{l_i}`` and window count; the stored weights are reused
        unless ``variance_changed`` (``variance_sigmoid`` with numpy's exp, then floats)."""
        cfg = self.config
        s = self._selection_start
        if variance_changed:
            a_l, sigma0 = cfg.sigmoid_steepness, cfg.sigmoid_threshold
            z = [-a_l * (v - sigma0) for v in variances]
            z = [(700.0 if v > 700.0 else v) for v in z]  # np.minimum, np.maximum
            z = [(-700.0 if v < -700.0 else v) for v in z]
            lbar = [1.0 / (1.0 + e) for e in np.exp(z).tolist()]
            top = max(lbar) if not math.isnan(sum(lbar)) else math.nan  # lbar.max()
            weights = [v / top for v in lbar]
            x[s + 2 : s + 2 + N_CHANNELS] = weights
            tail = x[self._readout].tolist()
        else:  # the readout (empty with "omega"), then (T_d, k, weights): one read
            tail = x[self._readout.start : self._weights.stop].tolist()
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
        j = int(x[s + 1])
        if k != j:  # AFOCore._store: psi = phi_k + offset stays continuous
            phi = x[: N_CHANNELS]
            x[self._phase_offset] = math.fmod(x[self._phase_offset] + phi[j] - phi[k], TWO_PI)
        x[s + 1] = k

    def _push_sample_floats(self, x: np.ndarray, l: np.ndarray, zeta: float) -> None:
        """Write ``l`` into the variance ring buffer and recompute ``Var{l_i}``."""
        n = N_CHANNELS
        length = self.window_length
        w = int(x[self._write])
        filled = min(int(x[self._filled]) + 1, length)
        start = self._buffer.start + w * n
        x[start : start + n] = l
        x[self._write] = (w + 1) % length
        x[self._filled] = filled
        buf = x[self._buffer].reshape(self._buf_view_shape)
        # before the first wrap-around the samples are rows 0 .. filled - 1;
        # buf[:filled].var(axis=0) by the ufuncs np.var calls (the same operations)
        rows = buf[:filled]
        mean = np.add.reduce(rows, axis=0, keepdims=True)
        np.true_divide(mean, filled, out=mean)
        dev = np.subtract(rows, mean)
        np.square(dev, out=dev)
        var = np.add.reduce(dev, axis=0)
        np.true_divide(var, filled, out=var)
        x[self._variance] = var
        if self.config.alpha0_period_mean:
            # the mean of the newest m_i samples (one period T_i): their running sum, newest
            # first (np.cumsum adds row by row, so only the rows up to max(m) are needed)
            scale = TWO_PI / (self.decimation * self.time_step)
            # omega ** -1 is numpy's reciprocal (1 / omega; Python's pow may differ)
            m = [min(max(round(1.0 / omega * scale), 1), filled)  # np.rint: half to even
                 for omega in x[self._omega].tolist()]  # fmt: skip
            top = max(m)
            if top <= w + 1:  # rows w, w - 1, ..., w - top + 1
                newest = buf[w + 1 - top : w + 1][::-1]
            else:  # rows w .. 0, then length - 1 down
                newest = np.concatenate((buf[w::-1], buf[: length - 1 - (top - w - 1) : -1]))
            csum = np.add.accumulate(newest, axis=0)  # np.cumsum
            sums = [csum.item(mi - 1, i) for i, mi in enumerate(m)]
            x[self._alpha0] = [total / mi for total, mi in zip(sums, m)]
        if self.config.period_readout == "phase":
            self._push_phase(x, w, filled)
        elif self.config.period_readout == "window":
            self._window_period_floats(x, buf, w, filled, zeta)

    def _window_period_floats(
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
        fallback = [TWO_PI / omega for omega in x[self._omega].tolist()]
        lag_min = self._lag_min
        lag_hi = min(self._lag_max, filled - self._min_overlap)
        if lag_hi - lag_min < 2:
            self._relax_readout_floats(x, fallback, filled, zeta)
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
        self._relax_readout_floats(x, target, filled, zeta)

    def _relax_readout_floats(self, x: np.ndarray, target, filled: int, zeta: float):
        """Move the readout towards ``target`` (7 floats) by the gain ``zeta dt_w / tau``
        (at most 1; at once for the first window sample or ``tau = 0``)."""
        tau = self.config.window_period_time_constant
        if filled <= 1 or tau == 0.0:
            x[self._readout] = target
            return
        gain = min(1.0, zeta * self.decimation * self.time_step / tau)
        x[self._readout] = [r + gain * (t - r) for r, t in zip(x[self._readout].tolist(), target)]
