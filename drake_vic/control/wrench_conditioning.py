"""F/T wrench conditioning on the controller's side: what FDCC makes of the raw F/T reading.

:class:`WrenchConditioner` is the first of FDCC's three parts of a cycle
(:mod:`drake_vic.control.fdcc_core`): the raw sample's plausibility checks
(:class:`WrenchFaultDetector`), then tare, low-pass and deadband (the measured reasons for
each: the module docstring of :mod:`drake_vic.control.fdcc_core`). Drake-free.

The detector runs once a cycle on the raw reading, before the tare/filter/deadband
conditioning. What can be seen in one sample, and what cannot (codes on FDCC's
``sensor_fault`` output, :data:`SENSOR_FAULT_CODES`):

* non-finite (code 1): at once (FDCC's own input check);
* saturated (2): ``|w_i| >= ft_range_i`` on any axis, at once (a reading at the rail);
* stuck (3) / dropped (4): a real sensor's reading is noisy, so an exactly repeated sample
  was not refreshed: a repeated whole sample is a drop (at once), ``stuck_samples``
  consecutive repeats of any axis a stuck sensor; off unless ``stuck_samples >= 1`` (a
  noiseless simulated sensor repeats whenever the robot is still);
* implausible jump (5, a bias step): the force norm changing by more than
  ``max_force_step`` (torque: ``max_torque_step``) between two consecutive good samples,
  more than a hand or a soft sponge produces in one cycle. Latched until the opposite step
  arrives, the reading is back within half the threshold of the last sample before the
  jump, or ``hold_cycles`` cycles have passed (a real collision also jumps: after the hold
  the new level is taken as real). A persistent bias step, one below the threshold or a
  slow drift cannot be told from a real force by the F/T sensor alone.

The measurements behind the thresholds and these limits: ``docs/design/wrench_conditioning.md``.

What FDCC does (:meth:`WrenchConditioner.step` and ``FDCCCore.step``): on codes 1,
2, 3 and 5 it holds the last joint command with the virtual arm at rest (a protective
hold: a position-controlled arm is compliant only through its F/T reading, so without a
trustworthy reading the safe state is no motion; on a jump for at most
``FDCCConfig.jump_hold_time``), does not feed the bad sample to the filter and resumes on
the first good sample with the filter restarted at that sample; on a drop (4) it keeps
integrating with the last conditioned wrench (a 2 ms zero-order hold).
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from drake_vic.control.state_layout import StateLayout


class ConditioningConfig(Protocol):
    """The fields the conditioner reads (``fdcc_core.FDCCConfig`` has them; this module
    does not import it, fdcc_core imports this one)."""

    tare_duration: float
    wrench_lowpass_cutoff: float
    deadband_force: float
    deadband_torque: float
    ft_range: object
    stuck_samples: int
    max_force_step: float
    max_torque_step: float
    jump_hold_time: float

__all__ = [
    "CONDITIONER_LAYOUT",
    "DETECTOR_LAYOUT",
    "HOLD_CODES",
    "SENSOR_DROPPED",
    "SENSOR_FAULT_CODES",
    "SENSOR_JUMP",
    "SENSOR_NONFINITE",
    "SENSOR_OK",
    "SENSOR_SATURATED",
    "SENSOR_STUCK",
    "WrenchConditioner",
    "WrenchFaultDetector",
    "deadband_wrench",
]

# FDCC's sensor_fault output: 0 good; the others as in the module docstring.
SENSOR_OK = 0
SENSOR_NONFINITE = 1
SENSOR_SATURATED = 2
SENSOR_STUCK = 3
SENSOR_DROPPED = 4
SENSOR_JUMP = 5
SENSOR_FAULT_CODES = {
    SENSOR_OK: "ok",
    SENSOR_NONFINITE: "non-finite",
    SENSOR_SATURATED: "saturated",
    SENSOR_STUCK: "stuck",
    SENSOR_DROPPED: "dropped",
    SENSOR_JUMP: "implausible jump (bias step)",
}
# Codes on which FDCC holds the command (a drop is bridged instead).
HOLD_CODES = (SENSOR_NONFINITE, SENSOR_SATURATED, SENSOR_STUCK, SENSOR_JUMP)

_ZEROS6 = [0.0] * 6
_TWO_PI = 2.0 * math.pi

# The detector's state (a part of FDCC's state vector).
DETECTOR_LAYOUT = StateLayout(
    previous=6,  # the last raw sample
    repeats=6,  # consecutive exact repeats, per axis
    jump=6,  # the latched jump (sample - previous)
    jump_reference=6,  # the last sample before the latched jump
    previous_fresh=(),  # 1 if `previous` is a fresh sample to compare with (repeats)
    latched=(),  # 1 while a jump is latched
    jump_comparable=(),  # 1 if a jump from `previous` means something (not right after a hold)
    held=(),  # cycles the jump has been latched
)
# its parts as plain indices for the per-cycle float code (attribute lookups cost there)
_PREVIOUS = DETECTOR_LAYOUT.previous
_REPEATS = DETECTOR_LAYOUT.repeats
_R0 = _REPEATS.start
_JUMP = DETECTOR_LAYOUT.jump
_JUMP_REFERENCE = DETECTOR_LAYOUT.jump_reference
_PREVIOUS_FRESH = DETECTOR_LAYOUT.previous_fresh
_LATCHED = DETECTOR_LAYOUT.latched
_JUMP_COMPARABLE = DETECTOR_LAYOUT.jump_comparable
_HELD = DETECTOR_LAYOUT.held


class WrenchFaultDetector:
    """Per-cycle plausibility checks of a finite raw F/T sample (Drake-free).

    State: a vector of :data:`DETECTOR_LAYOUT` (:attr:`layout`): the last raw sample,
    per-axis repeat counts, the latched jump and its reference sample, whether the previous
    sample may be compared, whether a jump is latched and for how long. :meth:`check`
    updates it in place and returns the code (:data:`SENSOR_FAULT_CODES`).
    """

    layout = DETECTOR_LAYOUT

    def __init__(self, ft_range, stuck_samples: int, max_force_step: float,
                 max_torque_step: float, hold_cycles: int = 25):
        self.range = np.asarray(ft_range, dtype=float)
        self._range = [float(v) for v in ft_range]
        self.hold = int(hold_cycles)
        self.stuck = int(stuck_samples)
        self.df = float(max_force_step)
        self.dt = float(max_torque_step)

    def reset(self, s) -> None:
        """Forget the history (after a hold on a non-finite input): the next sample is
        compared with nothing. ``s``: the state, an array or a list of floats."""
        s[_PREVIOUS_FRESH] = 0.0
        s[_JUMP_COMPARABLE] = 0.0
        s[_REPEATS] = _ZEROS6

    def check(self, s: np.ndarray, w: np.ndarray) -> int:
        """Code of the finite raw sample ``w`` (6,); updates the state ``s`` in place.

        :meth:`check_floats` on arrays.
        """
        st = s.tolist()
        code = self.check_floats(st, w.tolist())
        s[:] = st
        return code

    def check_floats(self, st: list, x: list) -> int:
        """:meth:`check` on lists of floats: the state ``st`` (updated in place), the sample
        ``x`` (six floats).

        Scalar Python arithmetic on lists (cheaper than numpy on 6-vectors, see
        ``docs/design/wrench_conditioning.md``).
        """
        prev = st[_PREVIOUS]
        rng = self._range
        for i in range(6):
            if abs(x[i]) >= rng[i]:
                st[_PREVIOUS] = x
                st[_REPEATS] = _ZEROS6
                st[_PREVIOUS_FRESH] = 0.0
                st[_JUMP_COMPARABLE] = 0.0
                return SENSOR_SATURATED
        if self.stuck > 0 and st[_PREVIOUS_FRESH] > 0.5:
            all_eq = True
            most = 0.0
            for i in range(6):
                if x[i] == prev[i]:
                    n = st[_R0 + i] + 1.0
                    most = n if n > most else most
                else:
                    n = 0.0
                    all_eq = False
                st[_R0 + i] = n
            if most >= self.stuck:
                # the force may change while the command is held: the first fresh
                # sample after the hold is not compared for a jump
                st[_JUMP_COMPARABLE] = 0.0
                st[_PREVIOUS] = x
                return SENSOR_STUCK
            if all_eq:
                return SENSOR_DROPPED
        d = [x[i] - prev[i] for i in range(6)]
        code = SENSOR_OK
        half_f, half_t = 0.5 * self.df, 0.5 * self.dt
        if st[_LATCHED] > 0.5:
            j = st[_JUMP]
            r = st[_JUMP_REFERENCE]
            back = (math.sqrt((d[0] + j[0]) ** 2 + (d[1] + j[1]) ** 2 + (d[2] + j[2]) ** 2)
                    < half_f
                    and math.sqrt((d[3] + j[3]) ** 2 + (d[4] + j[4]) ** 2 + (d[5] + j[5]) ** 2)
                    < half_t)
            near = (math.sqrt((x[0] - r[0]) ** 2 + (x[1] - r[1]) ** 2 + (x[2] - r[2]) ** 2)
                    < half_f
                    and math.sqrt((x[3] - r[3]) ** 2 + (x[4] - r[4]) ** 2 + (x[5] - r[5]) ** 2)
                    < half_t)
            st[_HELD] += 1.0
            if back or near or st[_HELD] > self.hold:
                st[_LATCHED] = 0.0
            else:
                code = SENSOR_JUMP
        elif st[_JUMP_COMPARABLE] > 0.5 and (
                math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) > self.df
                or math.sqrt(d[3] * d[3] + d[4] * d[4] + d[5] * d[5]) > self.dt):
            st[_LATCHED] = 1.0
            st[_HELD] = 1.0
            st[_JUMP] = d
            st[_JUMP_REFERENCE] = prev
            code = SENSOR_JUMP
        st[_PREVIOUS] = x
        st[_PREVIOUS_FRESH] = 1.0
        st[_JUMP_COMPARABLE] = 1.0
        return code


def _tare_floats(bias: list, n_tare: float, w: list) -> tuple[list, float]:
    """:meth:`WrenchConditioner.tare` on lists of floats."""
    n = n_tare + 1.0
    return [b + (wi - b) / n for b, wi in zip(bias, w)], n


def _deadband_gain(r: float, d: float) -> float:
    """Gain ``|out| / |u|`` of the continuous deadband: 0 below ``d``, ``1 - d^2/r^2`` above."""
    if r <= d:
        return 0.0
    return 1.0 - (d * d) / (r * r)


def deadband_wrench(w: np.ndarray, d_force: float, d_torque: float) -> np.ndarray:
    """Deadband on ``|f|`` and ``|tau|`` of a wrench ``(f, tau)``, shape (6,) -> (6,).

    ``|out| = 0`` for ``|u| <= d`` else ``|u| - d^2/|u|`` (continuous, direction kept).
    """
    out = np.empty(6)
    a, b, c, d, e, f = w.tolist()
    out[:3] = w[:3] * _deadband_gain(math.sqrt(a * a + b * b + c * c), d_force)
    out[3:] = w[3:] * _deadband_gain(math.sqrt(d * d + e * e + f * f), d_torque)
    return out


# The conditioner's own state vector (FDCC keeps the same parts in its own, in its order).
CONDITIONER_LAYOUT = StateLayout(
    wrench_conditioned=6,  # h: tared, filtered, deadbanded, at T in T (f N, tau N m)
    wrench_filtered=6,  # low-pass state (tared, before the deadband)
    wrench_bias=6,  # tare bias
    tare_count=(),  # tare samples averaged
    detector=DETECTOR_LAYOUT.size,  # the plausibility checks' state (DETECTOR_LAYOUT)
    sensor_fault=(),  # this cycle's code (SENSOR_FAULT_CODES)
    sensor_faults=(),  # cycles with a sensor fault
)


class WrenchConditioner:
    """The raw F/T wrench ``w`` to the conditioned wrench ``h`` FDCC uses, a cycle at a time.

    One cycle (:meth:`step`, in floats :meth:`step_floats`):

    * the plausibility checks of the raw sample (:class:`WrenchFaultDetector`); on a hold
      code (:data:`HOLD_CODES`) nothing else changes;
    * during the first :attr:`tare_samples` cycles (the tare window, the robot held still):
      the running mean of the good samples is the bias, ``bias += (w - bias) / n``, and
      ``h = 0``;
    * then the first-order low-pass of the tared wrench,
      ``y += alpha (w - bias - y)`` with ``alpha = 1 - exp(-2 pi f_c dt)``, restarted at
      ``y = w - bias`` on the first good sample after a hold, and the continuous deadband
      on ``|f|`` and ``|tau|`` (:func:`deadband_wrench`): ``h = deadband(y)``;
    * a dropped sample leaves ``h`` as it was (a zero-order hold over the gap).

    State: the parts of :data:`CONDITIONER_LAYOUT` (``wrench_conditioned``,
    ``wrench_filtered``, ``wrench_bias``, ``tare_count``, ``detector``, ``sensor_fault``,
    ``sensor_faults``) of a state vector described by ``layout``: by default the
    conditioner's own, or a larger layout with these parts (FDCC's).

    Args:
        config: a :class:`ConditioningConfig`, e.g. an
            :class:`~drake_vic.control.fdcc_core.FDCCConfig`.
        time_step: the control period, s.
        layout: the state vector's layout (default :data:`CONDITIONER_LAYOUT`).
    """

    def __init__(self, config: ConditioningConfig, time_step: float,
                 layout: StateLayout | None = None):
        self.tare_samples = round(config.tare_duration / time_step)
        fc = config.wrench_lowpass_cutoff
        self.alpha = 1.0 if fc <= 0.0 else 1.0 - math.exp(-_TWO_PI * fc * time_step)
        self.d_force = config.deadband_force
        self.d_torque = config.deadband_torque
        self.detector = WrenchFaultDetector(
            config.ft_range, config.stuck_samples, config.max_force_step,
            config.max_torque_step, int(round(config.jump_hold_time / time_step)))
        self.layout = CONDITIONER_LAYOUT if layout is None else layout
        for name in CONDITIONER_LAYOUT.names:
            if name not in self.layout or (
                    self.layout.shape(name) != CONDITIONER_LAYOUT.shape(name)):
                raise ValueError(f"WrenchConditioner: expected a layout with the part {name!r} "
                                 f"of shape {CONDITIONER_LAYOUT.shape(name)}")
        # the parts' indices for the per-cycle float code
        L = self.layout
        self._cond, self._filt, self._bias = L.wrench_conditioned, L.wrench_filtered, L.wrench_bias
        self._n, self._det = L.tare_count, L.detector
        self._code, self._codes = L.sensor_fault, L.sensor_faults

    def taring(self, x) -> bool:
        """Whether state ``x`` is in the tare window (fewer than :attr:`tare_samples`)."""
        return bool(x[self._n] < self.tare_samples)

    def tare(self, bias: np.ndarray, n_tare: float, w: np.ndarray) -> tuple[np.ndarray, float]:
        """Running mean: the bias after one more sample ``w`` and the new count."""
        n = n_tare + 1.0
        return bias + (w - bias) / n, n

    def condition(self, filtered: np.ndarray | None, bias: np.ndarray,
                  w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One filter step and the deadband: ``(new filter state y, h = deadband(y))``,
        shapes (6,). ``filtered`` None: the filter restarts at ``y = w - bias`` (the first
        good sample after a hold)."""
        u = w - bias
        filtered = u if filtered is None else filtered
        filtered = filtered + self.alpha * (u - filtered)  # y += alpha (u - y)
        return filtered, deadband_wrench(filtered, self.d_force, self.d_torque)

    def step(self, x: np.ndarray, w: np.ndarray) -> tuple[int, bool]:
        """One cycle on the finite raw sample ``w`` (6,): updates the conditioner's parts of
        the state ``x`` (an array) in place; returns ``(code, taring)``, ``taring`` as it
        was before this cycle's sample (the cycle belongs to the tare window).
        """
        return self._cycle(x, w, self.detector.check, self.tare, self.condition, 0.0)

    def step_floats(self, st: list, w: list) -> tuple[int, bool]:
        """:meth:`step` on lists of floats: the state ``st`` (updated in place) and the
        sample ``w`` (six floats); the same cycle with the arithmetic on floats, the same
        operations in the same order (bitwise, tested)."""
        return self._cycle(st, w, self.detector.check_floats, _tare_floats,
                           self._condition_floats, _ZEROS6)  # fmt: skip

    def _cycle(self, st, w, check, tare, condition, zeros) -> tuple[int, bool]:
        """The cycle, written once: ``st`` an array or a list of floats, ``check``,
        ``tare`` and ``condition`` the arithmetic on that kind of operand."""
        resumed = st[self._code] in HOLD_CODES  # the previous cycle's code
        det = st[self._det]  # a view of an array (checked in place), a copy of a list
        code = check(det, w)
        st[self._det] = det
        st[self._code] = float(code)
        if code != SENSOR_OK:
            st[self._codes] += 1.0
        taring = bool(st[self._n] < self.tare_samples)
        if code in HOLD_CODES:
            return code, taring
        if taring:
            if code == SENSOR_OK:
                st[self._bias], st[self._n] = tare(st[self._bias], st[self._n], w)
            st[self._cond] = zeros
        elif code != SENSOR_DROPPED:  # a dropped sample: h as it was
            st[self._filt], st[self._cond] = condition(
                None if resumed else st[self._filt], st[self._bias], w)
        return code, taring

    def _condition_floats(self, filtered: list | None, bias: list,
                          w: list) -> tuple[list, list]:
        """:meth:`condition` on lists of six floats (the deadband's gains inlined)."""
        if filtered is None:
            filtered = [wi - b for wi, b in zip(w, bias)]
        alpha = self.alpha
        f = [fi + alpha * ((wi - bi) - fi) for fi, bi, wi in zip(filtered, bias, w)]
        a, b, c, d, e, g = f
        r = math.sqrt(a * a + b * b + c * c)
        db = self.d_force
        gf = 0.0 if r <= db else 1.0 - (db * db) / (r * r)
        r = math.sqrt(d * d + e * e + g * g)
        db = self.d_torque
        gt = 0.0 if r <= db else 1.0 - (db * db) / (r * r)
        return f, [a * gf, b * gf, c * gf, d * gt, e * gt, g * gt]

    def skip(self, x, wrench_finite: bool) -> int:
        """A cycle the controller holds for a non-finite input: the sample is neither checked
        nor conditioned. The code is :data:`SENSOR_NONFINITE` if the wrench itself is
        non-finite (the detector then forgets its history), else :data:`SENSOR_OK`.
        ``x``: the state, an array or a list of floats (updated in place).
        """
        if wrench_finite:
            x[self._code] = float(SENSOR_OK)
            return SENSOR_OK
        x[self._code] = float(SENSOR_NONFINITE)
        x[self._codes] += 1.0
        det = x[self._det]  # a view of an array, a copy of a list
        self.detector.reset(det)
        x[self._det] = det
        return SENSOR_NONFINITE
