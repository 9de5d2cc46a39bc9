"""Recognizing a stored task while the person teaches, and recalling it: the Drake-free core
of :class:`~drake_vic.control.task_recall.TaskRecall` (the paper's second future work,
continual learning; the tasks: :mod:`drake_vic.control.task_library`).

**The match.** The hand's TCP positions ``h(t)`` are kept every :data:`SAMPLE_TIME`. For a
stored task with learned cycle ``c_k = y(phi_k)`` (``phi_k = 2 pi k / M``) and a candidate
period ``T``, the last ``n = WINDOW_PERIODS M T_task / T`` samples of the hand at spacing
``T / M``
(``h_j``, the last ``j = n - 1``, linear interpolation) are compared with the cycle at every
phase ``phi_s`` the hand may be at now, up to a translation::

    r(s, T) = min_{a, o} sqrt(1/n sum_j |h_j - a c_{(s - n + 1 + j) mod M} - o|^2)
                                        a in [0.8, 1.25]                    (eq:task_match)
    score   = min_{s, T} r(s, T) / RMS_k |c_k - mean c|

the residual of the best phase and translation as a fraction of the cycle's size (0: the
same motion). The period is searched over ``T_task (1 + PERIOD_SCALES)``. A match also needs
the same surface: the hand's mean TCP z axis within :data:`AXIS_TOLERANCE_DEG` of the task's
and its translation ``o`` along that axis within :data:`PLANE_TOLERANCE` (the board stands
18 mm on the table). So a task is recognized up to its phase, its place on the surface
(any translation in the plane), its size within -20 / +25 % and a period within +-15 %; not
up to a larger change of size, direction of travel or orientation (a circle twice as large,
or run the other way, is another task). A task is recalled at the size it was learned (the
DMP's learning then follows the person's).

**Recall.** The best task with ``score <= MATCH_SCORE`` on :data:`CONFIRMATIONS`
successive evaluations (every :data:`EVALUATION_TIME`) is recalled: the DMP takes its
weights and covariances, its goal moved by ``o`` and the phase ``phi_s`` (output
``recall``). Until the AFO has a task period, this core gives the phase and the period:
``psi_r`` advancing at ``2 pi / T_r``, both following each evaluation's ``phi_s`` (a
phase-locked loop: half the phase error, and ``2 pi / T_r`` by :data:`FREQUENCY_GAIN`
times it); the recall's first period between the candidates from the parabola through the
best score and its neighbours'. Once the AFO has one, its phase is used with the offset that keeps the output
continuous (state ``phase_offset``; kept after the recall, so the learned weights stay
aligned with it). While the robot has not taken over, a recalled task whose score (at any phase and
period, as when it was recognized: the hand no longer shows it) stays above
:data:`DROP_SCORE` for :data:`DROP_PERIODS` periods is dropped: the DMP forgets it and learns from the person as without it; it is not
recalled again until the next hand-back.

**Storing.** When gamma reaches ``takeover_gamma`` (the robot runs the task alone: the
person confirmed it) the DMP's weights, covariances, goal and period become a task: its
learned cycle (:func:`~drake_vic.control.task_library.learned_cycle`) is compared with
every stored cycle (``eq:task_match`` over a whole cycle, ``n = M``, and the surface test):
a match is that task updated, else a new one in a free slot. A task is stored once per
teaching (from a hand-back, gamma at 0, to the next takeover); while the robot then runs it
alone its period is kept the DMP's (the timing follower's, where it follows a person).

The library lives in the state, one slot per task (the tasks given plus
:data:`NEW_TASK_SLOTS`), so a task stored early in a run may be recalled later in it and a
run's state is one vector.
"""

from __future__ import annotations

import math

import numpy as np

from drake_vic.control import pose_math as pm
from drake_vic.control.periodic_dmp_core import DMPConfig
from drake_vic.control.state_layout import StateLayout
from drake_vic.control.task_library import (
    CYCLE_SAMPLES,
    Task,
    learned_cycle,
    tool_axis_of,
)

__all__ = ["TaskRecallCore", "cycle_residuals", "MATCH_SCORE", "DROP_SCORE"]

SAMPLE_TIME = 0.02  # the hand's positions kept this often [s]
EVALUATION_TIME = 0.1  # the match evaluated this often while the person teaches [s]
# the span compared, in periods of the stored task: recognized within a period of the
# first stroke
WINDOW_PERIODS = 0.75
PERIOD_SCALES = np.linspace(-0.15, 0.15, 7)  # T / T_task - 1 searched [1]
MATCH_SCORE = 0.15  # a match: the residual at most this fraction of the cycle's RMS size [1]
# the cycle's size fitted within these factors: a person's stroke is not the size the robot
# learned, and over part of a period a size error reads as a period error (a circle drawn
# smaller than learned matched best 13 % slow)
SIZE_SCALES = (0.8, 1.25)
RECALL_PERIOD_SCALE = 0.05  # the recall's first period within +-5 % of the stored one [1]
CONFIRMATIONS = 3  # successive evaluations the same task matches before it is recalled
DROP_SCORE = 0.4  # a recalled task the hand disagrees with by more than this fraction ...
DROP_PERIODS = 0.5  # ... for this many periods, before the takeover, is dropped
AXIS_TOLERANCE_DEG = 15.0  # the hand's mean tool axis within this of the task's [deg]
PLANE_TOLERANCE = 0.01  # the translation along the tool axis at most this [m]
NEW_TASK_SLOTS = 8  # tasks a run may store beyond those it was given
# the recall's own phase and period, a phase-locked loop on each evaluation's phase error
# e: phase += PHASE_GAIN e, 2 pi / T += FREQUENCY_GAIN e (critically damped: FREQUENCY_GAIN
# EVALUATION_TIME = PHASE_GAIN^2 / 4)
PHASE_GAIN = 0.5  # [1]
FREQUENCY_GAIN = PHASE_GAIN ** 2 / (4.0 * EVALUATION_TIME)  # [rad/s per rad]
_BUFFER_TIME = 16.0  # s of the hand kept: WINDOW_PERIODS x 1.15 x 12.5 s, and a margin
_TWO_PI = 2.0 * math.pi


def cycle_residuals(window: np.ndarray, cycle: np.ndarray,
                    scales: tuple[float, float] = (1.0, 1.0)
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``eq:task_match`` at every phase: ``window`` (n, 3), its last row at phase ``phi_s``,
    and ``cycle`` (M, 3), the cycle scaled about its points' mean by the least-squares
    factor clipped to ``scales``. Returns ``r(s)`` (M,) [m] and the translations ``o(s)``
    (M, 3) of the unscaled cycle onto the window."""
    M, n = len(cycle), len(window)
    index = (np.arange(M)[:, None] - (n - 1) + np.arange(n)[None, :]) % M  # (M, n)
    c = cycle[index]  # (M, n, 3)
    offsets = window.mean(axis=0)[None, :] - c.mean(axis=1)
    h = window - window.mean(axis=0)
    c = c - c.mean(axis=1)[:, None, :]
    cc = np.einsum("snk,snk->s", c, c)
    a = np.clip(np.einsum("nk,snk->s", h, c) / np.maximum(cc, 1e-18), *scales)
    r = h[None, :, :] - a[:, None, None] * c
    return np.sqrt(np.einsum("snk,snk->s", r, r) / n), offsets


def cycle_size(cycle: np.ndarray) -> float:
    """``RMS_k |c_k - mean c|`` [m]."""
    d = cycle - cycle.mean(axis=0)
    return float(np.sqrt(np.einsum("ij,ij->", d, d) / len(cycle)))


class TaskRecallCore:
    """The recognizer's state and cycle (module docstring). ``tasks``: the library given (a
    list of :class:`Task`, all with the DMP's number of kernels)."""

    def __init__(self, tasks, *, dmp_config: DMPConfig, takeover_gamma: float,
                 time_step: float = 0.002):
        tasks = list(tasks)
        self.dmp_config = dmp_config
        self.num_kernels = n = dmp_config.num_kernels
        for task in tasks:
            if task.num_kernels != n or task.cycle.shape[0] != CYCLE_SAMPLES:
                raise ValueError(
                    f"task {task.name!r}: {task.num_kernels} kernels and a cycle of "
                    f"{task.cycle.shape[0]} phases: expected the DMP's {n} kernels and "
                    f"{CYCLE_SAMPLES} phases")
        self.given = len(tasks)
        self.capacity = self.given + NEW_TASK_SLOTS
        self.takeover_gamma = float(takeover_gamma)
        self.time_step = float(time_step)
        self.sample_every = max(1, round(SAMPLE_TIME / time_step))
        self.evaluate_every = max(1, round(EVALUATION_TIME / time_step))
        self.rows = int(math.ceil(_BUFFER_TIME / (self.sample_every * time_step)))
        self.slot = StateLayout(weights=6 * n, covariance=6 * n, goal=7, period=(),
                                cycle=3 * CYCLE_SAMPLES, tool_axis=3, cycle_size=(), in_use=(),
                                created_time=(), stored_time=(), updates=(),
                                rejected=())
        self.layout = StateLayout(
            buffer=(self.rows, 6), buffer_count=(), clock=(), armed=(), active=(), mode=(),
            serial=(), phase=(), period=(), phase_offset=(), offset=3, candidate=(),
            confirmations=(), disagree_time=(), score=(), stored_slot=(),
            slots=(self.capacity,
                                                                 self.slot.size))
        self.recall_size = 2 + 12 * n + 7

    # -- state -----------------------------------------------------------------------

    def initial_state(self, tasks) -> np.ndarray:
        L = self.layout
        x = L.zeros()
        x[L.armed] = 1.0  # gamma(0) = 0: teaching
        x[L.active] = x[L.candidate] = x[L.stored_slot] = -1.0
        x[L.phase_offset] = math.nan
        x[L.score] = math.nan
        slots = L.view(x, "slots")
        for i, task in enumerate(tasks):
            self._write_slot(slots[i], task.weights, task.covariance, task.goal, task.period,
                             task.cycle, task.tool_axis, created_time=math.nan,
                             stored_time=math.nan, updates=0.0)
        return x

    def _write_slot(self, s, weights, covariance, goal, period, cycle, tool_axis, *,
                    created_time, stored_time, updates) -> None:
        S = self.slot
        s[S.weights] = np.ravel(weights)
        s[S.covariance] = np.ravel(covariance)
        s[S.goal] = goal
        s[S.period] = period
        s[S.cycle] = np.ravel(cycle)
        s[S.tool_axis] = tool_axis
        s[S.cycle_size] = cycle_size(np.reshape(cycle, (-1, 3)))
        s[S.in_use] = 1.0
        s[S.created_time] = created_time
        s[S.stored_time] = stored_time
        s[S.updates] = updates

    def slot_task(self, x: np.ndarray, i: int, name: str, metadata: dict) -> Task:
        """Slot ``i`` of ``x`` as a :class:`Task` named ``name``."""
        S, n = self.slot, self.num_kernels
        s = self.layout.view(x, "slots")[i]
        return Task(name=name, weights=s[S.weights].reshape(6, n),
                    covariance=s[S.covariance].reshape(6, n), goal=s[S.goal].copy(),
                    period=float(s[S.period]), cycle=s[S.cycle].reshape(-1, 3),
                    tool_axis=s[S.tool_axis].copy(), metadata=metadata)

    def stored_slots(self, x: np.ndarray) -> list[tuple[int, float, float, int]]:
        """``(slot, created_time, stored_time, updates)`` [s] of every slot stored or updated
        in this run (``created_time`` NaN for a task of the library given)."""
        S = self.slot
        slots = self.layout.view(x, "slots")
        return [(i, float(s[S.created_time]), float(s[S.stored_time]), int(s[S.updates]))
                for i, s in enumerate(slots) if s[S.in_use] and math.isfinite(s[S.stored_time])]

    # -- outputs ---------------------------------------------------------------------

    def phase_out(self, x: np.ndarray, afo_phase: float) -> float:
        """The demonstration phase handed on: the AFO's (shifted by the recall's offset, once
        there is one); while a recall runs and the AFO has no phase, the recall's own."""
        L = self.layout
        offset = x[L.phase_offset]
        if math.isfinite(afo_phase):
            return afo_phase if math.isnan(offset) else math.fmod(afo_phase + offset, _TWO_PI)
        return float(x[L.phase]) if x[L.mode] > 0.0 else afo_phase

    def period_out(self, x: np.ndarray, afo_period: float, afo_phase: float) -> float:
        """The task period handed on: the AFO's, or the recall's while the AFO has none."""
        if x[self.layout.mode] > 0.0 and not math.isfinite(afo_phase):
            return float(x[self.layout.period])
        return afo_period

    def recall_vector(self, x: np.ndarray) -> np.ndarray:
        """``(serial, mode, w, P, g)`` (``recall_size``,): the DMP takes ``w``, ``P`` and
        ``g`` when ``serial`` changes with mode 1, forgets what it learned with mode 0."""
        L, S = self.layout, self.slot
        out = np.zeros(self.recall_size)
        out[0], out[1] = x[L.serial], x[L.mode]
        active = int(x[L.active])
        if active >= 0:
            s = self.layout.view(x, "slots")[active]
            n6 = 6 * self.num_kernels
            out[2:2 + n6] = s[S.weights]
            out[2 + n6:2 + 2 * n6] = s[S.covariance]
            goal = s[S.goal].copy()
            goal[:3] += x[L.offset]
            out[2 + 2 * n6:] = goal
        return out

    # -- one control cycle -----------------------------------------------------------

    def step(self, x: np.ndarray, t: float, pose_measured: np.ndarray, gamma: float,
             afo_period: float, afo_phase: float, learned_task,
             resuming: bool = False) -> None:
        """Advance ``x`` in place by one control cycle at time ``t``. ``learned_task()``
        returns the DMP's ``(w, P, g, Omega)`` (called only when a task is stored).
        ``resuming`` (the regulator resumes the task it held after a push): not a teaching;
        a recall not yet taken over ends (the DMP keeps the task it puts back), nothing is
        recognized or stored until the next hand-back."""
        L = self.layout
        if not (np.all(np.isfinite(pose_measured)) and math.isfinite(gamma)):
            return  # hold
        # the recall's offset to the AFO's phase, taken when the AFO finds (again) a phase
        # while a recall runs, so that what is handed on stays continuous; dropped when lost
        if x[L.mode] > 0.0 and math.isfinite(afo_phase) and math.isnan(x[L.phase_offset]):
            x[L.phase_offset] = math.remainder(float(x[L.phase]) - afo_phase, _TWO_PI)
        elif x[L.mode] > 0.0 and not math.isfinite(afo_phase) and math.isfinite(
                x[L.phase_offset]):
            x[L.phase_offset] = math.nan
        psi_out = self.phase_out(x, afo_phase)
        period_out = self.period_out(x, afo_period, afo_phase)
        if math.isfinite(psi_out):  # the recall's own phase follows what is handed on
            x[L.phase] = psi_out
        if x[L.mode] > 0.0 and math.isfinite(period_out) and period_out > 0.0:
            x[L.phase] = math.fmod(x[L.phase] + _TWO_PI * self.time_step / period_out,
                                   _TWO_PI)
        clock = int(x[L.clock])
        if clock % self.sample_every == 0:
            self._keep_sample(x, pose_measured)
        x[L.clock] = (clock + 1) % (self.sample_every * self.evaluate_every)
        if resuming:
            if x[L.mode] == 1.0:  # ended without a forget: the held task is put back
                x[L.mode], x[L.active] = 0.0, -1.0
            x[L.armed] = 0.0
            return
        # teaching (from gamma 0 to the takeover) and the takeover
        if gamma <= 0.0 and x[L.armed] == 0.0:
            self._hand_back(x)
        if x[L.armed] == 1.0 and gamma >= self.takeover_gamma:
            self._store(x, t, learned_task())
            x[L.armed] = 0.0
            if x[L.mode] == 1.0:
                x[L.mode] = 2.0  # confirmed: no drop from here on
        elif x[L.armed] == 1.0 and clock % self.evaluate_every == 0:
            self._evaluate(x, period_out, afo_phase)
        elif (x[L.stored_slot] >= 0.0 and gamma >= self.takeover_gamma
              and clock % self.evaluate_every == 0):
            # alone: the task's period is the one it runs at (the DMP's, which the timing
            # follower may still be refining)
            omega = float(learned_task()[3])
            if math.isfinite(omega) and omega > 0.0:
                L.view(x, "slots")[int(x[L.stored_slot]), self.slot.period] = _TWO_PI / omega

    def _keep_sample(self, x: np.ndarray, pose: np.ndarray) -> None:
        L = self.layout
        row = int(x[L.buffer_count]) % self.rows
        buffer = L.view(x, "buffer")
        buffer[row, :3] = pose[:3]
        buffer[row, 3:] = pm.quat_to_rotation(pm.quat_normalize(pose[3:7]))[:, 2]
        x[L.buffer_count] += 1.0

    def _hand_back(self, x: np.ndarray) -> None:
        """gamma back at 0 after a takeover: a new teaching; the recall ends (its phase
        offset stays), and no task is rejected any more."""
        L, S = self.layout, self.slot
        x[L.armed] = 1.0
        x[L.mode] = 0.0
        x[L.stored_slot] = -1.0
        x[L.active] = x[L.candidate] = -1.0
        x[L.confirmations] = x[L.disagree_time] = 0.0
        L.view(x, "slots")[:, S.rejected] = 0.0

    def _window(self, x: np.ndarray, period: float,
                n: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The hand's last ``n`` positions at spacing ``period / M`` (n, 3), and its mean
        tool axis over them (3,); None while the buffer is shorter."""
        L = self.layout
        count = int(x[L.buffer_count])
        spacing = period / CYCLE_SAMPLES
        step = self.sample_every * self.time_step
        span = (n - 1) * spacing / step  # in buffer samples
        if count < span + 2 or span + 2 > self.rows:
            return None
        # only the newest samples the window spans (and the one before it): interpolation
        # reads no others
        kept = min(count, int(math.ceil(span)) + 2)
        order = (count - kept + np.arange(kept)) % self.rows
        samples = L.view(x, "buffer")[order]
        times = -(kept - 1 - np.arange(kept)) * step  # [s] before now, oldest first
        at = -(n - 1 - np.arange(n)) * spacing
        window = np.column_stack([np.interp(at, times, samples[:, k]) for k in range(3)])
        axis = samples[1:, 3:].mean(axis=0)
        return window, axis / max(np.linalg.norm(axis), 1e-12)

    def _match(self, x: np.ndarray, i: int, periods, phase_index: int | None = None):
        """``(score, s, T, o)`` of slot ``i`` at the candidate ``periods``: eq:task_match,
        over every phase or (``phase_index``) within 3 samples of one, ``s`` refined between
        samples (:func:`_vertex`); None if the surface differs or the buffer is short."""
        S = self.slot
        s = self.layout.view(x, "slots")[i]
        cycle = s[S.cycle].reshape(-1, 3)
        axis_task = s[S.tool_axis]
        best, scores = None, []
        for period in periods:
            # the same span of time, WINDOW_PERIODS of the task's period, at each candidate
            n = int(round(WINDOW_PERIODS * CYCLE_SAMPLES * s[S.period] / period))
            got = self._window(x, period, min(n, CYCLE_SAMPLES))
            if got is None:
                continue
            window, axis = got
            if _angle_deg(axis, axis_task) > AXIS_TOLERANCE_DEG:
                return None
            r, offsets = cycle_residuals(window, cycle, SIZE_SCALES)
            if phase_index is not None:
                near = (phase_index + np.arange(-3, 4)) % CYCLE_SAMPLES
                k = int(near[np.argmin(r[near])])
            else:
                k = int(np.argmin(r))
            if abs(float(offsets[k] @ axis_task)) > PLANE_TOLERANCE:
                continue
            score = float(r[k]) / max(float(s[S.cycle_size]), 1e-6)
            scores.append((float(period), score))
            if best is None or score < best[0]:
                best = (score, k + _vertex(r, k), float(period), offsets[k].copy())
        if best is not None and len(scores) == len(periods) and len(periods) >= 3:
            # the period between the candidates: the vertex of the parabola through the
            # best and its neighbours (evenly spaced)
            j = [p for p, _ in scores].index(best[2])
            if 0 < j < len(scores) - 1:
                shift = _vertex(np.sqrt([sc for _, sc in scores[j - 1:j + 2]]), 1)
                step = scores[j + 1][0] - scores[j][0]
                best = (best[0], best[1], best[2] + shift * step, best[3])
        return best

    def _evaluate(self, x: np.ndarray, period_out: float, afo_phase: float) -> None:
        """Every EVALUATION_TIME while teaching: recognize, confirm, recall; or, with a
        recall not yet taken over, check the hand still agrees with it."""
        L, S = self.layout, self.slot
        slots = L.view(x, "slots")
        active = int(x[L.active])
        if active >= 0:
            if x[L.mode] != 1.0:
                return
            k_now = int(round(x[L.phase] / _TWO_PI * CYCLE_SAMPLES)) % CYCLE_SAMPLES
            got = self._match(x, active, [period_out], phase_index=k_now)
            # the hand still shows the task (at any phase and period, as when it was
            # recognized): a drop is for another motion, not for the recall's tracking
            T_task = float(L.view(x, "slots")[active, S.period])
            shown = self._match(x, active, T_task * (1.0 + PERIOD_SCALES))
            score = shown[0] if shown is not None else math.inf
            x[L.score] = score
            if score > DROP_SCORE:
                x[L.disagree_time] += EVALUATION_TIME
                if x[L.disagree_time] >= DROP_PERIODS * period_out:
                    self._drop(x, active)
                return
            x[L.disagree_time] = 0.0
            if got is not None:
                # the recall's own phase and period follow the hand's (used until the AFO
                # has a task period): a phase-locked loop on the measured phase
                # on the phase at the window's centre, D before now (unbiased by an error
                # of the period the window is resampled at, as the phase at its end is not)
                delay = 0.5 * WINDOW_PERIODS * T_task
                error = math.remainder(_TWO_PI * got[1] / CYCLE_SAMPLES - x[L.phase], _TWO_PI)
                omega_old = _TWO_PI / x[L.period]
                omega = min(max(omega_old + FREQUENCY_GAIN * error,
                                _TWO_PI / (T_task * (1.0 + PERIOD_SCALES[-1]))),
                            _TWO_PI / (T_task * (1.0 + PERIOD_SCALES[0])))
                x[L.phase] = math.fmod(x[L.phase] + PHASE_GAIN * error
                                       + (omega - omega_old) * delay + 2.0 * _TWO_PI, _TWO_PI)
                x[L.period] = _TWO_PI / omega
            return
        best = None
        for i in range(self.capacity):
            s = slots[i]
            if not s[S.in_use] or s[S.rejected]:
                continue
            got = self._match(x, i, s[S.period] * (1.0 + PERIOD_SCALES))
            if got is not None and (best is None or got[0] < best[1][0]):
                best = (i, got)
        if best is None or best[1][0] > MATCH_SCORE:
            x[L.candidate], x[L.confirmations] = -1.0, 0.0
            x[L.score] = best[1][0] if best is not None else math.nan
            return
        i, (score, k, period, offset) = best
        x[L.score] = score
        x[L.confirmations] = x[L.confirmations] + 1.0 if x[L.candidate] == i else 1.0
        x[L.candidate] = i
        if x[L.confirmations] >= CONFIRMATIONS:
            self._recall(x, i, k, period, offset, afo_phase)

    def _recall(self, x, i, k, period, offset, afo_phase) -> None:
        L = self.layout
        x[L.active], x[L.mode] = float(i), 1.0
        x[L.serial] += 1.0
        # within RECALL_PERIOD_SCALE of the stored one: over part of a period a shape drawn
        # unlike the learned one can read far off (a circle 13 % slow); the loop follows on
        T_task = float(L.view(x, "slots")[i, self.slot.period])
        x[L.period] = min(max(period, T_task * (1.0 - RECALL_PERIOD_SCALE)),
                          T_task * (1.0 + RECALL_PERIOD_SCALE))
        x[L.offset] = offset
        x[L.phase] = _TWO_PI * k / CYCLE_SAMPLES  # (an evaluation keeps a sample: now)
        # the AFO's phase, if it has one, shifted onto the task's from here on
        x[L.phase_offset] = (math.remainder(x[L.phase] - afo_phase, _TWO_PI)
                             if math.isfinite(afo_phase) else math.nan)
        x[L.disagree_time] = 0.0

    def _drop(self, x: np.ndarray, i: int) -> None:
        L, S = self.layout, self.slot
        L.view(x, "slots")[i, S.rejected] = 1.0
        x[L.active], x[L.mode] = -1.0, 0.0
        x[L.serial] += 1.0
        x[L.phase_offset] = math.nan
        x[L.candidate], x[L.confirmations], x[L.disagree_time] = -1.0, 0.0, 0.0

    def _store(self, x: np.ndarray, t: float, learned) -> None:
        """The DMP's task stored at the takeover (module docstring, Storing)."""
        L, S = self.layout, self.slot
        weights, covariance, goal, omega = learned
        cycle, quaternions = learned_cycle(np.reshape(weights, (6, -1)), goal, self.dmp_config)
        axis = tool_axis_of(quaternions)
        slots = L.view(x, "slots")
        size = cycle_size(cycle)
        target, best = None, MATCH_SCORE
        for i in range(self.capacity):
            s = slots[i]
            if not s[S.in_use] or _angle_deg(axis, s[S.tool_axis]) > AXIS_TOLERANCE_DEG:
                continue
            r, offsets = cycle_residuals(cycle, s[S.cycle].reshape(-1, 3), SIZE_SCALES)
            r = np.where(np.abs(offsets @ s[S.tool_axis]) <= PLANE_TOLERANCE, r, np.inf)
            k = int(np.argmin(r))
            score = float(r[k]) / max(float(s[S.cycle_size]), size, 1e-6)
            if score <= best:
                target, best = i, score
        updates, created = 1.0, t
        if target is None:
            free = [i for i in range(self.capacity) if not slots[i, S.in_use]]
            if not free:
                return  # the run's new slots are full: nothing stored
            target = free[0]
        else:
            updates += slots[target, S.updates]
            created = float(slots[target, S.created_time])
        self._write_slot(slots[target], weights, covariance, goal, _TWO_PI / omega, cycle,
                         axis, created_time=created, stored_time=t, updates=updates)
        x[L.stored_slot] = target


def _vertex(r: np.ndarray, k: int) -> float:
    """The sub-sample shift in ``[-0.5, 0.5]`` of the minimum of ``r**2`` (quadratic in a
    small shift) from the parabola through ``k - 1, k, k + 1`` (cyclic)."""
    a, b, c = (float(r[(k + d) % len(r)]) ** 2 for d in (-1, 0, 1))
    curvature = a - 2.0 * b + c
    return min(max(0.5 * (a - c) / curvature, -0.5), 0.5) if curvature > 0.0 else 0.0


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-12)
    return math.degrees(math.acos(min(max(c, -1.0), 1.0)))
