"""F/T wrench conditioning on the controller's side: the fault detector FDCC runs.

The detector (:class:`WrenchFaultDetector`) is the controller's side: FDCC calls it once a
cycle on the raw reading, before the tare/filter/deadband conditioning. What can be seen
in one sample, and what cannot (codes on FDCC's ``sensor_fault`` output,
:data:`SENSOR_FAULT_CODES`):

* non-finite (code 1): at once (FDCC's own input check);
* saturated (2): ``|w_i| >= ft_range_i`` on any axis, at once (a reading at the rail);
* stuck (3) / dropped (4): a real sensor's reading is noisy, so an exactly repeated sample
  is one that was not refreshed. A repeated whole sample is a drop (detected at once);
  ``stuck_samples`` consecutive repeats of any axis are a stuck sensor (detected after
  ``stuck_samples`` cycles, 10 ms at 5). This needs noise: a noiseless simulated sensor
  repeats exactly whenever the robot is still (measured: 881 of the first 2000 samples of
  ``edge``), so these checks are off unless ``stuck_samples >= 1``;
* implausible jump (5, a bias step): a change of the force norm by more than
  ``max_force_step`` (or of the torque by ``max_torque_step``) between two consecutive
  good samples is more than a hand or a soft sponge produces in one cycle (largest changes
  measured, per cycle: 8.6 N / 0.6 N m during a 100 N shove with 50 ms edges, 17.6 N
  when a 100 N hand yanks the tool at 1.8 m/s, 24.7 N when the board is driven back 6 cm
  into the sponge in 0.1 s; defaults 30 N / 3 N m). It is latched
  until the opposite step arrives (the offset went away), the reading is back within half
  the threshold of the last sample before the jump, or ``hold_cycles`` cycles have passed:
  a real collision also jumps (measured: 369 N in one cycle when a shove threw the tool
  against the T-slot profile), and a robot held for longer would fight the person or the
  obstacle, so after the hold the new level is taken as real. What the sensor alone cannot
  tell: a persistent bias step (longer than the hold), one smaller than the threshold, or
  a slow drift is indistinguishable from a real force; it then acts as a phantom force
  (measured, 40 N on fy for 0.3 s: the autonomous robot was pushed 19 cm off its path
  and gamma fell to 0; a person holding the handle stopped it at the hand's 40 N). The
  remedy is a second, independent measurement (e.g. the UR5e's joint-current wrench
  estimate) to cross-check the F/T reading; with the F/T sensor alone it cannot be done.

What FDCC does (``FDCCCore.step``; module docstring of :mod:`drake_vic.control.fdcc`): on codes 1,
2, 3 and 5 it holds the last joint command with the virtual arm at rest (a protective
hold: a position-controlled arm is compliant only through its F/T reading, so without a
trustworthy reading the safe state is no motion; on a jump for at most
``FDCCConfig.jump_hold_time``), does not feed the bad sample to the filter and resumes on
the first good sample with the filter restarted at that sample; on a drop (4) it keeps
integrating with the last conditioned wrench (a 2 ms zero-order hold).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "HOLD_CODES",
    "SENSOR_FAULT_CODES",
    "WrenchFaultDetector",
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


class WrenchFaultDetector:
    """Per-cycle plausibility checks of a finite raw F/T sample (Drake-free).

    State (a slice of FDCC's state vector, :attr:`SIZE` entries, layout below): the last
    raw sample, per-axis repeat counts, whether the previous sample may be compared, the
    latched jump and its reference sample. :meth:`check` updates it in place and returns
    the code (:data:`SENSOR_FAULT_CODES`).
    """

    PREV = slice(0, 6)  # last raw sample
    REPEATS = slice(6, 12)  # consecutive exact repeats, per axis
    JUMP = slice(12, 18)  # the latched jump (sample - previous)
    REF = slice(18, 24)  # the last sample before the latched jump
    PREV_OK = 24  # 1 if PREV is a fresh sample to compare with (repeats)
    LATCHED = 25  # 1 while a jump is latched
    JUMP_OK = 26  # 1 if a jump from PREV is meaningful (not the first sample after a hold)
    HELD = 27  # cycles the jump has been latched
    SIZE = 28

    def __init__(self, ft_range, stuck_samples: int, max_force_step: float,
                 max_torque_step: float, hold_cycles: int = 25):
        self.range = np.asarray(ft_range, dtype=float)
        self._range = [float(v) for v in ft_range]
        self.hold = int(hold_cycles)
        self.stuck = int(stuck_samples)
        self.df = float(max_force_step)
        self.dt = float(max_torque_step)

    def reset(self, s: np.ndarray) -> None:
        """Forget the history (after a hold on a non-finite input)."""
        s[self.PREV_OK] = 0.0
        s[self.JUMP_OK] = 0.0
        s[self.REPEATS] = 0.0

    def check(self, s: np.ndarray, w: np.ndarray) -> int:
        """Code of the finite raw sample ``w`` (6,); updates the state slice ``s``.

        Scalar Python arithmetic on lists (~4 us a call; numpy on 6-vectors took ~20 us).
        """
        st = s.tolist()
        x = w.tolist()
        prev = st[0:6]
        code = self._check(st, x, prev)
        s[:] = st
        return code

    def _check(self, st: list, x: list, prev: list) -> int:
        rng = self._range
        for i in range(6):
            if abs(x[i]) >= rng[i]:
                st[0:6] = x
                st[6:12] = _ZEROS6
                st[self.PREV_OK] = 0.0
                st[self.JUMP_OK] = 0.0
                return SENSOR_SATURATED
        if self.stuck > 0 and st[self.PREV_OK] > 0.5:
            all_eq = True
            most = 0.0
            for i in range(6):
                if x[i] == prev[i]:
                    n = st[6 + i] + 1.0
                    most = n if n > most else most
                else:
                    n = 0.0
                    all_eq = False
                st[6 + i] = n
            if most >= self.stuck:
                # the force may change while the command is held: the first fresh
                # sample after the hold is not compared for a jump
                st[self.JUMP_OK] = 0.0
                st[0:6] = x
                return SENSOR_STUCK
            if all_eq:
                return SENSOR_DROPPED
        d = [x[i] - prev[i] for i in range(6)]
        code = SENSOR_OK
        half_f, half_t = 0.5 * self.df, 0.5 * self.dt
        if st[self.LATCHED] > 0.5:
            j = st[12:18]
            r = st[18:24]
            back = (math.sqrt((d[0] + j[0]) ** 2 + (d[1] + j[1]) ** 2 + (d[2] + j[2]) ** 2)
                    < half_f
                    and math.sqrt((d[3] + j[3]) ** 2 + (d[4] + j[4]) ** 2 + (d[5] + j[5]) ** 2)
                    < half_t)
            near = (math.sqrt((x[0] - r[0]) ** 2 + (x[1] - r[1]) ** 2 + (x[2] - r[2]) ** 2)
                    < half_f
                    and math.sqrt((x[3] - r[3]) ** 2 + (x[4] - r[4]) ** 2 + (x[5] - r[5]) ** 2)
                    < half_t)
            st[self.HELD] += 1.0
            if back or near or st[self.HELD] > self.hold:
                st[self.LATCHED] = 0.0
            else:
                code = SENSOR_JUMP
        elif st[self.JUMP_OK] > 0.5 and (
                math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) > self.df
                or math.sqrt(d[3] * d[3] + d[4] * d[4] + d[5] * d[5]) > self.dt):
            st[self.LATCHED] = 1.0
            st[self.HELD] = 1.0
            st[12:18] = d
            st[18:24] = prev
            code = SENSOR_JUMP
        st[0:6] = x
        st[self.PREV_OK] = 1.0
        st[self.JUMP_OK] = 1.0
        return code
