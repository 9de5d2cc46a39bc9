"""Autonomy level regulator, the readable core: the autonomy factor gamma, the learning
factor zeta and the low-passed tank power xi (Drake-free, numpy only).

Paper Sec. II-D: the gamma dynamics (the cases before ``eq:autonomyrate``)::

    dgamma/dt = max(gamma_r, 0) if gamma = 0;  gamma_r if 0 < gamma < 1;
                min(gamma_r, 0) if gamma = 1

    gamma_r = S_m(||xdot||_G^2) (gamma_r_min + k_r gamma)
              (1 - nu1 ||x_tilde||_L^2 - nu2 max(0, xi - xi_min))      (eq:autonomyrate)

    dxi/dt = (dT/dt - xi) / tau_xi                                     (eq:lowpass)

and ``zeta = (1 - gamma)^2`` (Sec. III-A); the paper adapts the progressive-automation
dynamics of Dimeas et al. 2020 (its reference ``Dimes2020Progressive``).

**No autonomy without a task period, learned** (not in the paper, whose period selector
always has a period): until the robot has taken over (and again after each hand-back to
gamma = 0, :meth:`AutonomyCore.holds_task`), while the AFO's fundamental selector has not
found the task period
(its ``demonstration_phase`` is not finite), and, with the DMP's phase locked, while the DMP
has learned less than one period of it (its ``learned_periods``), gamma may fall but not
rise, ``dgamma/dt = min(gamma_r, 0)`` (input ``rise_allowed`` of :meth:`update`). What the
DMP holds then is not a learned periodic motion (locked, it waits at the hand, so the
error is small by construction; uncoupled, at most a stroke or two learned against a phase
that is not the demonstration's), so the robot must not take over on it: a person who lets
go early leaves a compliant robot (measured: docs/design/autonomy_regulator.md).

**A held task resumed** (option ``resume_quiet_time > 0``; not in the paper, where any
power a person puts in hands the autonomy back for good): a push on the running robot
makes it compliant as a grasp does, but nobody then moves it, and in the paper it would
stand compliant from then on. The regulator *holds* the task from the takeover on (state
``held``); after a hand-back (gamma at 0) it *resumes* it once the robot has been still
(``||xdot||_G^2`` below the motion sigmoid's threshold ``x_0``) with ``xi <= xi_min`` for
``resume_quiet_time`` (state ``clock``). While it resumes (state ``resuming``, output
``resuming``) the desired pose is held where the robot stands
(:class:`~drake_vic.control.task_resume.TaskResume`), nothing is learned (``zeta = 0``: no
one demonstrates), and gamma rises as ``dgamma/dt = r_res (bracket)`` with the bracket of
``eq:autonomyrate`` (its error and tank terms, no motion gate: the robot is meant to be
still). At :data:`RESUME_RETURN_GAMMA` the robot, stiff, walks back onto the learned
motion (TaskResume; gamma held there until it is back, input ``back_on_task``), then gamma
reaches ``takeover_gamma`` and the task runs again: what counts as alone is the task.
Motion while held, or gamma falling (the bracket negative: the robot held against its way
back), for :data:`RESUME_HELD_TIME` (``clock`` counts it), or ``xi > xi_min`` while it
resumes (a person took the robot) ends the resume and drops the task: a resume goes one way,
once. A new demonstration after the hand-back (:data:`NEW_DEMONSTRATION_PERIODS` learned by
the DMP while the robot moved, state ``demonstrated``) drops it too: a person who teaches a
new task and lets go before it is learned leaves a compliant robot, not the old task. With
the resume the DMP keeps the weights it ran alone with and puts them back when a resume
begins (its input ``task``, output :meth:`AutonomyCore.task_mode`), and TaskResume holds the
period it ran at: what a push taught while it had handed the robot back is not the task.

Choices where the paper is silent (the README, "Known differences from the paper"):

* ``x_tilde = pose_error_tcp(pose_desired, pose_measured)`` and the twist are both
  expressed in the measured TCP frame, so that ``L`` and ``G`` are diagonal in the same
  (compliance) frame as ``K``, ``Q``, ``R``: ``L``'s 0.2 weighs the TCP z, the surface
  normal. (The default ``G`` is isotropic per block, so its frame does not matter.)
* ``S_m(x) = 1 / (1 + exp(-a_m (x - x_0)))``, the form of ``eq:sigmoid`` with its own
  steepness ``a_m`` and threshold ``x_0`` (see :class:`AutonomyConfig` for the values).

Discretisation at the control period ``dt``: explicit Euler for gamma with all terms at the
old state (``xi`` too), then clipping to ``[0, 1]``, which is exactly the three cases
above (gamma can never leave ``[0, 1]``); the first-order ``xi`` filter is discretised
exactly for an input held over the period, ``xi += (1 - exp(-dt / tau_xi)) (dT/dt - xi)``.
A non-finite input (or a zero quaternion) holds the state, so no NaN can reach an output.

The per-cycle float form of the same maths (bitwise today's loop) is the private fast path
``drake_vic.control._autonomy_regulator_fast``; :mod:`drake_vic.control.fast_paths` picks one.
"""

# No ``from __future__ import annotations``: yaml_load_typed needs the dataclass field
# types as real types, not strings.

import dataclasses
import math

import numpy as np

from drake_vic.config_util import (
    ConfigError,
    require_finite,
    require_in_range,
    require_length,
    require_nonnegative,
    require_positive,
)
from drake_vic.control.pose_math import pose_error_tcp, quat_to_rotation
from drake_vic.control.state_layout import StateLayout

__all__ = ["AutonomyConfig", "AutonomyCore", "NEW_DEMONSTRATION_PERIODS", "RESUME_HELD_TIME",
           "RESUME_RETURN_GAMMA", "motion_sigmoid", "taken_over_flags"]

# periods the DMP learned while the robot moved, after a hand-back, that make it a new
# demonstration: the held task is dropped (a compliant robot dragged about by its DMP after
# a push moved ~1 period's worth in 5 s: robustness draw 0)
NEW_DEMONSTRATION_PERIODS = 1.5
# motion this long while a held task resumes: a person has taken the robot [s]
RESUME_HELD_TIME = 0.2
# gamma at which a resumed task walks back onto its motion (TaskResume); it is alone
# (takeover_gamma) only once back [1]
RESUME_RETURN_GAMMA = 0.9


@dataclasses.dataclass
class AutonomyConfig:
    """Parameters of the gamma dynamics (defaults: paper Sec. III-A).

    The motion sigmoid (not given in the paper) has its threshold at
    ``||xdot||_G^2 = (2.5 cm/s)^2`` and steepness ``2e4 s^2/m^2``: F/T noise that jitters a
    still ``K_min`` arm stays far below it, a hand demonstration far above it (the numbers:
    docs/design/autonomy_regulator.md).
    """

    gamma_r_min: float = 0.1  # gamma_{r,min} of eq:autonomyrate [1/s]
    k_r: float = 0.25  # k_r of eq:autonomyrate [1/s]
    nu1: float = 450.0  # nu_1, weight of the tracking error [1/m^2 (1/rad^2)]
    nu2: float = 15.0  # nu_2, weight of the filtered tank power [1/W]
    xi_min: float = 0.8  # xi_min, tank power threshold [W]
    tau_xi: float = 0.5  # tau_xi, time constant of eq:lowpass [s]
    L: list[float] = dataclasses.field(
        default_factory=lambda: [1.0, 1.0, 0.2, 0.1, 0.1, 0.1]
    )  # diagonal of L, TCP frame, (translation, rotation) [1]
    G: list[float] = dataclasses.field(
        default_factory=lambda: [1.0, 1.0, 1.0, 0.1, 0.1, 0.1]
    )  # diagonal of G, TCP frame, (v, omega) [1]
    motion_sigmoid_steepness: float = 2.0e4  # a_m of the motion sigmoid [s^2/m^2]
    motion_sigmoid_threshold: float = 6.25e-4  # x_0 = (2.5 cm/s)^2 [m^2/s^2]
    # Option (off = the paper's eq:autonomyrate): apply the motion sigmoid only while the
    # bracket is positive (gamma rising). In the paper it multiplies the decrease too, so a
    # person who grasps an autonomous robot and holds it still (speed below the threshold)
    # freezes gamma where it is instead of taking the autonomy away.
    motion_gate_rise_only: bool = False
    # Option (0 = the paper's x_tilde): v0 [m/s] > 0 counts the translational error less
    # along the direction of the measured motion, by |v|^2 / (|v|^2 + v0^2)
    # (error_across_motion): a person's timing varies from stroke to stroke, and on a long
    # stroke the hand is centimetres ahead of or behind a DMP that has learned the path
    # (3 % of an 8 s, 25 cm stroke: 2-3 cm), while what it has not learned is off the path.
    # Only while the person teaches: from gamma = 0 until gamma first reaches takeover_gamma
    # (state taken_over); once the robot has taken over, the paper's error, so that a person
    # who grasps the running robot takes the autonomy away as fast as without the option
    timing_tolerance_speed: float = 0.0
    takeover_gamma: float = 0.95  # [1] (timing_tolerance_speed or resume_quiet_time > 0)
    # Option (0 = the paper: handed back for good): a held task resumed after the robot has
    # been still, with xi <= xi_min, this long after a hand-back (module docstring) [s]
    resume_quiet_time: float = 0.0
    resume_rate: float = 1.0  # r_res, gamma's rate while it resumes, times the bracket [1/s]
    # kappa >= 1: a task recalled from a task library (task_recall.py), not yet taken over,
    # rises at kappa gamma_r while gamma_r > 0 (the person shows what the robot already
    # knows); read only with a library; a recall dropped hands back (gamma = 0) [1]
    recall_rate_gain: float = 1.0
    initial_gamma: float = 0.0  # gamma(0) [1]
    initial_xi: float = 0.0  # xi(0) [W]

    def validate(self) -> None:
        """Raise ConfigError naming the first bad field."""
        require_positive("gamma_r_min", self.gamma_r_min)
        require_nonnegative("k_r", self.k_r)
        require_nonnegative("nu1", self.nu1)
        require_nonnegative("nu2", self.nu2)
        require_finite("xi_min", self.xi_min)
        require_positive("tau_xi", self.tau_xi)
        for name in ("L", "G"):
            value = list(getattr(self, name))
            require_length(name, value, 6)
            require_nonnegative(name, value)
        require_positive("motion_sigmoid_steepness", self.motion_sigmoid_steepness)
        require_nonnegative("motion_sigmoid_threshold", self.motion_sigmoid_threshold)
        require_nonnegative("timing_tolerance_speed", self.timing_tolerance_speed)
        require_in_range("takeover_gamma", self.takeover_gamma, 0.0, 1.0, low_open=True)
        require_nonnegative("resume_quiet_time", self.resume_quiet_time)
        if self.resume_quiet_time > 0.0 and not self.takeover_gamma > RESUME_RETURN_GAMMA:
            raise ConfigError(
                f"takeover_gamma = {self.takeover_gamma!r}: expected > {RESUME_RETURN_GAMMA} "
                "with resume_quiet_time > 0 (a resumed task walks back at that gamma)")
        require_positive("resume_rate", self.resume_rate)
        if not (math.isfinite(self.recall_rate_gain) and self.recall_rate_gain >= 1.0):
            raise ConfigError(f"recall_rate_gain = {self.recall_rate_gain!r}: expected a "
                              "number >= 1")
        require_in_range("initial_gamma", self.initial_gamma, 0.0, 1.0)
        require_finite("initial_xi", self.initial_xi)


def error_across_motion(e: np.ndarray, v: np.ndarray, v0: float) -> np.ndarray:
    """The translational error ``e`` [m] (3,) without the fraction
    ``|v|^2 / (|v|^2 + v0^2)`` of its component along the velocity ``v`` [m/s] (3,):
    ``e - (e . v) / (|v|^2 + v0^2) v`` (``v0 > 0`` [m/s]; at rest, ``e`` itself; fast, its
    component across the motion). Option ``timing_tolerance_speed``."""
    return e - float(e @ v) / (float(v @ v) + v0 * v0) * v


def taken_over_flags(gammas, takeover_gamma: float) -> np.ndarray:
    """The state ``taken_over`` after each of the ``gammas`` in order, as
    :class:`AutonomyCore` sets it: 1 from a gamma >= ``takeover_gamma`` until a gamma <= 0,
    then 0 (to replay the regulator from a logged gamma)."""
    flags = np.zeros(len(gammas))
    taken = 0.0
    for k, gamma in enumerate(np.asarray(gammas, dtype=float)):
        if gamma >= takeover_gamma:
            taken = 1.0
        elif gamma <= 0.0:
            taken = 0.0
        flags[k] = taken
    return flags


def motion_sigmoid(speed_squared: float, steepness: float, threshold: float) -> float:
    """``S_m(x) = 1 / (1 + exp(-a_m (x - x_0)))``, the sigmoid of ``eq:autonomyrate``
    (the form of ``eq:sigmoid``)."""
    z = -steepness * (speed_squared - threshold)
    if z > 700.0:
        return 0.0  # exp would overflow; S_m is 0 to double precision
    return 1.0 / (1.0 + math.exp(z))


class AutonomyCore:
    """The gamma / xi dynamics over the state vector ``x = (gamma, xi)``, shape (2,) (with
    the timing tolerance ``(gamma, xi, taken_over)``, shape (3,); resuming a held task adds
    ``held``, ``clock`` [s], ``resuming``, ``demonstrated`` [periods] and ``learned_before``
    [periods]).

    Args:
        config: the parameters (validated here); the paper's defaults if ``None``.
        time_step: the control period ``dt`` [s].

    ``layout`` names the state's parts (``gamma``, ``xi``; with ``timing_tolerance_speed >
    0`` or ``resume_quiet_time > 0`` a third, ``taken_over``: 1 from when gamma reaches
    ``takeover_gamma`` until it is back at 0, while the timing tolerance does not apply;
    and the resume's four, module docstring). The core holds no state of its
    own: :meth:`update` advances a state vector in place.
    """

    def __init__(self, config: AutonomyConfig | None = None, time_step: float = 0.002,
                 recall: bool = False):
        config = AutonomyConfig() if config is None else config
        config.validate()
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise ConfigError(f"time_step = {time_step!r}: expected > 0")
        self.config = config
        self.time_step = float(time_step)
        # the timing tolerance (option) applies while the person teaches: state taken_over
        self.tolerates_timing = config.timing_tolerance_speed > 0.0
        self.resumes = config.resume_quiet_time > 0.0  # option: a held task resumed
        self.marks_takeover = self.tolerates_timing or self.resumes
        parts = dict(gamma=(), xi=())
        if self.marks_takeover:
            parts["taken_over"] = ()
        if self.resumes:
            parts.update(held=(), clock=(), resuming=(), demonstrated=(), learned_before=())
        self.recalls = bool(recall)  # with a task library: the last recall mode (TaskRecall)
        if self.recalls:
            parts["recall_mode"] = ()
        self.layout = StateLayout(**parts)
        self.L = np.array(config.L, dtype=float)  # diagonal of L, TCP frame
        self.G = np.array(config.G, dtype=float)  # diagonal of G, TCP frame
        # eq:lowpass discretised exactly for dT/dt held over one period
        self.xi_gain = 1.0 - math.exp(-self.time_step / config.tau_xi)

    def initial_state(self) -> np.ndarray:
        """``(gamma(0), xi(0))`` (and ``taken_over``, 1 if ``gamma(0)`` is at
        ``takeover_gamma`` already), shape (``layout.size``,)."""
        c = self.config
        return self.state(c.initial_gamma, c.initial_xi,
                          taken_over=float(c.initial_gamma >= c.takeover_gamma))

    def state(self, gamma: float, xi: float, taken_over: float = 0.0) -> np.ndarray:
        """The state vector of ``gamma``, ``xi`` (and ``taken_over``, with the timing
        tolerance; see :func:`taken_over_flags` to rebuild it from a logged gamma)."""
        x = self.layout.zeros()
        x[self.layout.gamma] = gamma
        x[self.layout.xi] = xi
        if self.marks_takeover:
            x[self.layout.taken_over] = taken_over
        if self.resumes:
            x[self.layout.held] = taken_over
        return x

    def rate(self, gamma: float, xi: float, error_sq: float, speed_sq: float) -> float:
        """``gamma_r`` of ``eq:autonomyrate`` from ``||x_tilde||_L^2`` and ``||xdot||_G^2``."""
        c = self.config
        bracket = 1.0 - c.nu1 * error_sq - c.nu2 * max(0.0, xi - c.xi_min)
        if c.motion_gate_rise_only and bracket < 0.0:
            # option: a person holding the robot still must still take autonomy away
            S_m = 1.0
        else:
            S_m = motion_sigmoid(speed_sq, c.motion_sigmoid_steepness,
                                 c.motion_sigmoid_threshold)
        return S_m * (c.gamma_r_min + c.k_r * gamma) * bracket  # eq:autonomyrate

    def weighted_norms(
        self, pose_measured: np.ndarray, pose_desired: np.ndarray, twist_measured: np.ndarray,
        timing_tolerance: bool = True,
    ) -> tuple[float, float] | None:
        """``(||x_tilde||_L^2, ||xdot||_G^2)`` of ``eq:autonomyrate``, both in the measured
        TCP frame T (with ``timing_tolerance`` and the option ``timing_tolerance_speed`` the
        translational error along the motion counted less, :func:`error_across_motion`).

        ``pose_measured`` ``X_BT`` and ``pose_desired`` ``X_BD``, shape (7,): base-frame
        poses ``(p, q_wxyz)``; ``twist_measured`` ``V_BT``, shape (6,): ``(v, omega)`` in
        the base frame. The quaternions are normalised here (the inputs are not modified);
        ``None`` is returned for a zero quaternion.
        """
        q_BT, q_BD = pose_measured[3:7], pose_desired[3:7]
        n_T, n_D = float(np.linalg.norm(q_BT)), float(np.linalg.norm(q_BD))
        if not (n_T > 1e-9 and n_D > 1e-9):
            return None
        X_BT = np.concatenate((pose_measured[:3], q_BT / n_T))
        X_BD = np.concatenate((pose_desired[:3], q_BD / n_D))
        x_tilde = pose_error_tcp(X_BD, X_BT)  # (p_des - p, Log(q_des conj(q))) in T
        R_BT = quat_to_rotation(X_BT[3:])
        xdot = np.concatenate((R_BT.T @ twist_measured[:3], R_BT.T @ twist_measured[3:6]))
        v0 = self.config.timing_tolerance_speed
        if v0 > 0.0 and timing_tolerance:  # option: a person's timing counted less
            x_tilde[:3] = error_across_motion(x_tilde[:3], xdot[:3], v0)
        error_sq = float(np.sum(self.L * x_tilde * x_tilde))  # ||x_tilde||_L^2
        speed_sq = float(np.sum(self.G * xdot * xdot))  # ||xdot||_G^2
        return error_sq, speed_sq

    def update(
        self,
        x: np.ndarray,
        pose_measured: np.ndarray,
        pose_desired: np.ndarray,
        twist_measured: np.ndarray,
        tank_power: float,
        rise_allowed: bool = True,
        learned_periods: float | None = None,
        back_on_task: bool = True,
        recall_mode: float = 0.0,
    ) -> None:
        """Advance ``x = (gamma, xi)`` in place by one control period ``dt``.

        The inputs are those of :meth:`weighted_norms` and the tank power ``dT/dt`` [W];
        with ``rise_allowed`` false gamma does not rise (``min(gamma_r, 0)``);
        ``learned_periods``, the DMP's (None: not known), drops a held task once a new
        demonstration has been learned after the hand-back; ``back_on_task`` false (the
        robot still on its way back, TaskResume) keeps a resumed gamma at most
        :data:`RESUME_RETURN_GAMMA`; ``recall_mode`` (TaskRecall's, with ``recall``): 1 (a
        task recalled from a library, not yet taken over) multiplies a rising gamma's rate
        by ``recall_rate_gain``; from 1 to 0 outside a resume (the recall dropped: what the
        robot ran is not the person's task) hands back, gamma = 0.
        """
        T_dot = float(tank_power)
        if not self._inputs_finite(T_dot, pose_measured, pose_desired, twist_measured):
            return  # hold: a non-finite input
        teaching = (self.tolerates_timing and x[self.layout.taken_over] == 0.0
                    and not self.is_resuming(x))
        norms = self.weighted_norms(pose_measured, pose_desired, twist_measured,
                                    timing_tolerance=teaching)  # fmt: skip
        if norms is None:
            return  # hold: no orientation
        error_sq, speed_sq = norms
        if not (math.isfinite(error_sq) and math.isfinite(speed_sq)):
            return  # hold: the norms overflowed
        gamma, xi = float(x[self.layout.gamma]), float(x[self.layout.xi])
        if self.resumes and x[self.layout.resuming] == 1.0:  # a held task resumed
            gamma_r = self.resume_rate(xi, error_sq)
        else:
            gamma_r = self.rate(gamma, xi, error_sq, speed_sq)  # eq:autonomyrate, old state
            if not rise_allowed:  # no autonomy without a task period, learned
                gamma_r = min(gamma_r, 0.0)
            elif recall_mode == 1.0 and gamma_r > 0.0:
                gamma_r *= self.config.recall_rate_gain  # a recalled task rises faster
        # the cases of dgamma/dt: explicit Euler, then the saturations at 0 and 1
        gamma_max = 1.0
        if not back_on_task and self.is_resuming(x):  # on its way back: not yet alone
            gamma_max = max(min(gamma, 1.0), RESUME_RETURN_GAMMA)
        x[self.layout.gamma] = min(max(gamma + self.time_step * gamma_r, 0.0), gamma_max)
        if self.recalls:
            if (x[self.layout.recall_mode] == 1.0 and recall_mode == 0.0
                    and not self.is_resuming(x)):
                x[self.layout.gamma] = 0.0  # a recall dropped: the person teaches
            x[self.layout.recall_mode] = recall_mode
        x[self.layout.xi] = xi + self.xi_gain * (T_dot - xi)  # eq:lowpass
        if self.resumes:  # the held task, from the old state's xi and this cycle's motion
            self._resume(x, xi, speed_sq, learned_periods, gamma_r < 0.0)
        if self.marks_takeover:  # taken over at takeover_gamma, until back at 0
            self._mark_takeover(x, learned_periods)

    def resume_rate(self, xi: float, error_sq: float) -> float:
        """``dgamma/dt`` while a held task resumes: ``r_res (1 - nu1 ||x_tilde||_L^2 - nu2
        max(0, xi - xi_min))``, the bracket of ``eq:autonomyrate`` without the motion gate."""
        c = self.config
        return c.resume_rate * (1.0 - c.nu1 * error_sq - c.nu2 * max(0.0, xi - c.xi_min))

    def _resume(self, x: np.ndarray, xi: float, speed_sq: float,
                learned_periods: float | None, falling: bool = False) -> None:
        """The held task's states (module docstring): the quiet time after a hand-back, the
        resume it starts, and the drops (someone moved the robot, or held it against its
        way back, while it resumed: ``falling``, a negative bracket; a new demonstration
        learned since the hand-back)."""
        L, c = self.layout, self.config
        if x[L.held] == 0.0 or x[L.taken_over] == 1.0:
            return  # no task held, or the robot runs it
        still = speed_sq < c.motion_sigmoid_threshold
        if x[L.resuming] == 1.0:
            # moved while held (below RESUME_RETURN_GAMMA; then it walks back), or gamma
            # falling (the error or xi: held against its way), for RESUME_HELD_TIME on end, or
            # xi > xi_min: a person took the robot (the time lets pass the sponge's settling
            # when the pose is first held)
            agrees = (still or x[L.gamma] >= RESUME_RETURN_GAMMA) and not falling
            x[L.clock] = 0.0 if agrees else x[L.clock] + self.time_step
            if xi > c.xi_min or x[L.clock] >= RESUME_HELD_TIME:
                x[L.resuming] = x[L.held] = x[L.clock] = 0.0
            return
        # what the DMP learned while someone moved the robot (its learned_periods run
        # whenever it has a phase, a still robot's too): a new demonstration drops the task
        learned = learned_periods if learned_periods is not None else math.nan
        if not still and math.isfinite(learned) and math.isfinite(x[L.learned_before]):
            x[L.demonstrated] += max(learned - x[L.learned_before], 0.0)
        x[L.learned_before] = learned
        if x[L.demonstrated] >= NEW_DEMONSTRATION_PERIODS:
            x[L.held] = x[L.clock] = 0.0  # a new demonstration: the old task is dropped
            return
        x[L.clock] = x[L.clock] + self.time_step if still and xi <= c.xi_min else 0.0
        if x[L.clock] >= c.resume_quiet_time:
            x[L.resuming], x[L.clock] = 1.0, 0.0

    def _inputs_finite(self, tank_power: float, *vectors: np.ndarray) -> bool:
        """Whether the tank power and every entry of the pose and twist inputs are finite."""
        return math.isfinite(tank_power) and all(np.isfinite(u).all() for u in vectors)

    def _mark_takeover(self, x: np.ndarray, learned_periods: float | None = None) -> None:
        """``taken_over``: 1 once gamma reaches ``takeover_gamma``, 0 again at gamma 0 (the
        hand-back); with the resume, the task held from the takeover on, what is demonstrated
        counted from the hand-back, and a resume ended at the takeover."""
        L = self.layout
        gamma = float(x[L.gamma])
        if gamma >= self.config.takeover_gamma:
            x[L.taken_over] = 1.0
            if self.resumes:
                x[L.held], x[L.resuming], x[L.clock] = 1.0, 0.0, 0.0
        elif gamma <= 0.0 and x[L.taken_over] == 1.0:
            x[L.taken_over] = 0.0
            if self.resumes:  # counted from here: what is demonstrated after it
                x[L.demonstrated] = 0.0
                x[L.learned_before] = (learned_periods if learned_periods is not None
                                       else math.nan)

    def holds_task(self, x: np.ndarray) -> bool:
        """Whether the robot took over (``taken_over``) and has not been handed back since
        (gamma not yet at 0), or resumes a held task: the task stays its own, so gamma may
        rise again whatever the AFO's selector reads meanwhile (a disturbed stretch may lose
        its period for a while)."""
        return self.marks_takeover and (
            x[self.layout.taken_over] == 1.0 or self.is_resuming(x))

    def is_resuming(self, x: np.ndarray) -> bool:
        """Whether a held task is being resumed (state ``resuming``)."""
        return self.resumes and x[self.layout.resuming] == 1.0

    def task_mode(self, x: np.ndarray) -> float:
        """2 while a held task resumes, 1 while the robot runs alone (gamma >=
        ``takeover_gamma``), else 0 (the DMP keeps the task it runs alone, and puts it back
        when it resumes)."""
        if self.is_resuming(x):
            return 2.0
        return 1.0 if x[self.layout.gamma] >= self.config.takeover_gamma else 0.0

    def learning_factor(self, x: np.ndarray) -> float:
        """``zeta = (1 - gamma)^2`` (Sec. III-A) of the state ``x``; 0 while a held task
        resumes (nobody demonstrates)."""
        if self.is_resuming(x):
            return 0.0
        return (1.0 - float(x[self.layout.gamma])) ** 2
