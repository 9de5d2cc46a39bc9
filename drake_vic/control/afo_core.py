"""The AFO bank and period selector: the readable, Drake-free core of the :class:`AFO` system.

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
largest error of T_d after zeta < 0.1; a scratch evaluation script, not kept): synthetic sessions of
the tests at T = 2.5-6.5 s: ``"omega"`` up to 2.95 %, ``"window"`` <= 0.01 %; edge-t4 /
circle-t4 with their logged zeta: 3.0 / 4.0 % -> 0.96 / 0.57 % (tau = 0.5 s: 1.4 /
0.4 %, 1.5 s: too slow, 3.3 % on the T = 4 s session). Cost: one FFT autocorrelation of
the window per window sample (~100 us every 20 cycles on this busy machine, +5 us per
cycle on average).

Measured on this machine (the paper's law, ``a = 50``): a 5 cm, T = 4 s demonstration
settles within 2 % in about 9 s; at 1-2 cm and T = 2.5 s it does not settle in 60 s. The
option ``normalize_coupling`` settles every case of 1-5 cm x 2.5-7 s tried within 6-24 s.

The fundamental selector (option ``selector = "fundamental"``, with the ``"window"``
readout). ``eq:periodselector`` takes the longest weighted period ``T_i lbar_i``: any
channel that reads a multiple of the task period (a sub-harmonic dip in its window, an
oscillator on ``omega_min``) wins, and channels of equal weight take turns. Seen: a 6 x 3 cm
figure-eight at 2.3-2.6 s whose period read 5.2-5.9 s, never autonomous; the slow recording
(9 s) read 4.65 s at the release with 44 changes of channel, so the DMP learned a shape
54 mm off. The task period is the smallest lag at which *every* moving channel repeats, so:

1. every window sample, the newest ``m = analysis_periods x T_ref`` samples are analysed
   (``T_ref = T_f``, so that the estimate is that of the last ~3 periods and follows a
   drift; before ``T_f`` is found, the longest moving channel's ``2 pi / omega_i`` and at
   least the variance window; the window is ``period_window`` long): YIN's
   ``d_i(tau)`` and
   ``d'_i(tau)`` per channel, each channel's own period (its first dip below
   ``window_period_threshold``) and its aperiodicity (its deepest ``d'``);
2. ``T_f``, the task period: the first dip of ``d'`` of the pose's difference function
   ``sum_i c_i d_i(tau)`` over the moving channels (``lbar_i / max lbar >= 0.5``), with
   ``c_i = 1`` for the positions [m^2] and ``(2 orientation_length)^2`` for the quaternion
   components (a change ``dq`` is a rotation of ~``2 dq`` rad, counted at that lever arm),
   so each channel counts by how far it moves, and a small wobble of the tool at another
   period does not decide the task's (the candidates below need a channel's own
   aperiodicity ``<= aperiodicity_limit``); the dip is the first below the deepest plus
   ``window_period_threshold``. A figure-eight's ``x`` does not repeat at ``T/2``, so the
   joint function has no dip there; the first dip is ``T``, not ``2T`` (with a jittered
   period the dip at ``T`` is shallow and the normalised one at ``2T`` deeper: hence the
   threshold relative to the deepest);
3. a moving, periodic channel whose oscillator does not fit it (mean squared AFO error above
   ``guard_max_residual_ratio x Var{l_i}``) and sits more than ``window_period_tolerance``
   from the channel's own period is re-seeded there (``omega_i = 2 pi / own period``): the
   frequency law, clipped by ``coupling_limit``, does not get from ~4 s to 1.5 s or 11 s
   within a demonstration (measured: still at ~4 s after 20 s of a 1.6 s motion);
4. the candidates are the channels whose own period is within ``channel_match_tolerance``
   of ``T_f``, whose oscillator fits them, and that carry at least
   ``candidate_motion_share`` of the largest channel's motion (its variance weighted by
   ``c_i``): on the figure-eight and the circle in the loop the tool's wobble in contact
   (``q_x``, ``q_y``: a fraction of a degree, 1-3e-3 of the path's share) fitted its
   oscillator best and was selected, and the DMP locked to its phase; the selected channel
   ``k`` stays while its own period is ``T_f`` (and it carries that share), and gives way
   only when its fit is worse than twice the guard's and a candidate's unexplained
   fraction is lower by ``channel_switch_margin``; a ``k`` that does not run at ``T_f``
   while no oscillator fits yet gives way to the best-fitting channel that does;
5. ``T_d`` follows ``T_f`` at the rate ``zeta / window_period_time_constant``, like the
   readout (``k`` gives the demonstration phase, not the period: one channel's own period
   is a noisier reading of the same motion than the pose's: in the loop, with 3 % jitter
   and 10 % drift, the period at the release against the last three cycles went from
   +2.1 to +1.2 % (``people-circle``) and +1.3 to +0.5 % (``people-figure8``) when ``T_d``
   followed ``T_f`` instead of ``k``'s own period; ``people-kidney`` -2.0 % both).

Three further options of this selector (off by default):

6. ``detection_periods``: before ``T_f`` is found, the analysis is the shortest
   ``detection_periods x T_j`` (trial periods ``T_j`` from ``2 pi / omega_max`` up by 10 %)
   in which the pose repeats (a dip of the joint ``d'`` below ``window_period_threshold``
   at a lag up to ``T_j``), so what came before the strokes (a standstill, the hand's
   approach) does not decide: with 2, ``T_f`` is found ~2 periods into the demonstration
   (measured 1.7 periods at 1.6-9 s after a 3 s approach, against 2.1-6 periods
   without);
7. ``fundamental_hysteresis``: a ``T_f`` found is followed while the pose still repeats
   near it (a dip within ``channel_match_tolerance``, periodic by the aperiodicity
   limit); when it no longer does, or nothing moves periodically (a hesitation, the hand
   against the autonomous robot, the release, a standstill), it is lost: ``T_d`` is held
   and ``T_f`` found again as at the start. A
   ``T_f`` is taken only with two of its periods in the analysed samples and the pose's
   deepest dip periodic, and ``T_d`` takes a period just found at once (not at the rate
   ``zeta / tau``: there was no estimate before it). Once found, the analysis reads back
   no further than the samples it was found in, one more per window sample, up to the
   ``analysis_periods x T_f`` above (state ``fundamental_span``): reading 3 ``T_f`` at once
   let the approach before the strokes into the analysis right after the detection, and
   ``T_f`` was lost and found again at every window sample for seconds (seen in the loop:
   105 times on an 8 s line, 13 on a 2 s figure-eight). A period followed is doubled
   where the pose repeats much better at twice it (:meth:`AFOCore._octave_up`: the
   detection, seeing two trial periods, can take half the period of a tall figure-eight
   whose larger channel runs at the 2nd harmonic). Without the hysteresis, the first
   dip of a disturbed analysis becomes the task period, and the analysis (3 ``T_f``) grows
   with it, letting longer lags in: seen in the loop, 2 s -> 3.7 s -> 10.9 s after a
   release. ``fundamental_span_growth`` (1: as just said) below 1 lets the analysis grow
   by that many samples per window sample, so its start moves forward at
   ``1 - growth``: the detection's two trial periods (the trial periods step by 10 %)
   reach up to a fifth of a period back before the strokes, and with the start held
   there the approach stayed in the analysis until it was ``analysis_periods x T_f``
   long: on ``paper-wiping``'s edge (T = 4 s exactly) ``T_f`` read 4.06-4.07 s for the
   4 s after the detection, while the robot took over, and 4.01 s once the approach had
   left (in the loop; outside the loop, with a standstill and an approach before the
   strokes, at most 1.9 % off after the detection, 0.0 % with 0.5).
8. ``phase_time_constant`` (0: off): the demonstration phase is corrected at each window
   sample towards the phase ``theta_r`` of a channel's fundamental at ``T_f`` over the
   newest ``T_f`` of the window (:func:`fundamental_phases`, a one-period DFT), by the
   gain ``dt_w / phase_time_constant``, and set to it when ``T_f`` is found.
   Without it ``psi`` is the selected oscillator's phase, which runs at the oscillator's
   own frequency until that has converged: seen outside the loop on ``people-figure8``,
   the oscillator of ``x`` sat at 2.15-2.36 s against the channel's 1.97 s for seconds
   after ``T_f`` was found (its fit too poor for a candidate, too close for a re-seed),
   so ``psi`` drifted 2.5 rad against the hand's phase over two periods, and a DMP
   locked to it learned a shape that moved with it (41 mm off the hand). Between window
   samples ``psi`` still advances with the oscillator, and takes each correction
   linearly over the cycles to the next window sample (state ``phase_pending``), so it
   has no step (at once only when ``T_f`` is found, when there was no ``psi``). The
   target's channel ``r`` is the one whose fundamental at ``T_f`` moves most (not ``k``:
   on a 1.6 s figure-eight ``k`` was at first the channel that runs at ``T_f / 2``, whose
   fundamental is noise), kept until another's squared amplitude is twice its; when ``r``
   changes the target's offset ``c`` takes ``theta_old - theta_new`` (states
   ``phase_channel``, ``phase_reference``). Measured in the loop (README): 0.2 s got the
   2 s figure-eight autonomous in 4.8 periods (6.5 without) but the kidney recording in
   5.7 (3.7 without), 1 s the other way round (8.0, 4.3); the default profile takes
   0.5 s (5.1, 4.6).

In this selector the demonstration phase has a value only while there is a task period (a DMP
locked to it learns only then: ``DMPConfig.phase_coupling``).

The selection changes only with a window sample, and when ``k`` changes the phase offset
takes ``phi_j - phi_k``, so the demonstration phase ``psi = phi_k + offset``
(:meth:`AFOCore.demonstration_phase`, the ``demonstration_phase`` output that the DMP's
phase can lock to) is continuous. Measured outside the loop
(:mod:`drake_vic.experiment.offline_learning`; tests in
``tests/control/test_afo_fundamental.py``): figure-eights at 1.6-5 s read within 2 % from
the fundamental channel; circles at 1.5 and 11 s within 2 %; 12 cycles with 5 % jitter and
+-10 % drift within 2 % of the last three cycles' mean; the slow recording at 9 s with 0
changes of channel. The paper's selector remains the default of :class:`AFOConfig`.

The readable core :class:`AFOCore` is numpy on the 7 channels, one paper equation per step
(grep the labels); the AFO system runs the private fast path ``_afo_fast.AFOFastCore`` by
default (the same numbers bit for bit, in Python floats: ``drake_vic.control.fast_paths``).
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
from drake_vic.control import pose_math as pm
from drake_vic.control.state_layout import StateLayout

__all__ = [
    "N_CHANNELS",
    "PERIOD_READOUTS",
    "SELECTORS",
    "AFOConfig",
    "AFOCore",
    "channel_weights",
    "cumulative_mean_normalized_difference",
    "difference_function",
    "first_dips",
    "select_period",
    "variance_sigmoid",
]

N_CHANNELS = 7  # l_i: (p_x, p_y, p_z, q_w, q_x, q_y, q_z) of the measured TCP pose
TWO_PI = 2.0 * math.pi
PERIOD_READOUTS = ("omega", "phase", "window")
SELECTORS = ("paper", "fundamental")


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
    # Option ("paper" = eq:periodselector as printed): "fundamental" (with the "window"
    # readout) takes T_d from one channel that runs at the task's fundamental period and
    # stays with it (see "The fundamental selector" in the module docstring):
    # T_f, the first dip of the joint YIN function of the periodic moving channels, is the
    # task period; the candidates are the channels whose own first dip is within
    # channel_match_tolerance of T_f and whose oscillator fits them (mean squared AFO
    # error <= guard_max_residual_ratio x Var{l_i}); the selected channel k is kept while
    # it runs at T_f, unless it fits worse than twice that and a candidate's unexplained
    # fraction is lower by channel_switch_margin; T_d follows T_f (k gives the phase).
    selector: str = "paper"
    aperiodicity_limit: float = 0.3  # a channel is periodic if its best d' dip is below [1]
    # the pose's difference function counts a rotation at this lever arm [m]
    orientation_length: float = pm.ORIENTATION_LENGTH
    channel_match_tolerance: float = 0.1  # |T_i - T_f| <= this x T_f: a candidate [1]
    channel_switch_margin: float = 0.1  # fit margin another candidate needs to take over [1]
    # a candidate carries at least this share of the largest channel's motion (variance,
    # weighted as in the pose's difference function) [1]
    candidate_motion_share: float = 0.1
    # the periods are read from the newest analysis_periods x T_ref of the sample window
    # (T_ref the longest period in play, at least variance_window), so that the estimate
    # follows a drifting period; the window itself is period_window long (0: the
    # variance window; Var{l_i} is always over the newest variance_window seconds)
    analysis_periods: float = 3.0  # [1] ("fundamental" only)
    # before T_f is found, the shortest analysis of detection_periods x a trial period in
    # which the pose repeats (0: the analysis above from the start; "fundamental" only)
    detection_periods: float = 0.0  # [1]
    # follow T_f once found while the pose repeats near it (False: the first dip each time)
    fundamental_hysteresis: bool = False
    # with the hysteresis, once T_f is found the analysis grows by this many samples per
    # window sample (1: its start stays where the period was found; less: the start moves
    # forward at 1 - this, so what the detection saw before the strokes leaves it)
    fundamental_span_growth: float = 1.0  # [1]
    period_window: float = 0.0  # [s]
    # the demonstration phase psi corrected towards the phase of the fundamental at T_f of
    # the channel that moves most at it, in the window (a DFT over the newest T_f), with
    # this time constant
    # (0: psi is the selected oscillator's phase alone; "fundamental" only; module
    # docstring, 8.)
    phase_time_constant: float = 0.0  # [s]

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
        for name in ("normalize_coupling", "selector_guard", "alpha0_period_mean",
                     "fundamental_hysteresis"):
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
        if self.selector not in SELECTORS:
            raise ConfigError(f"selector = {self.selector!r}: expected one of {SELECTORS}")
        if self.selector == "fundamental" and self.period_readout != "window":
            raise ConfigError(
                f"selector = 'fundamental' with period_readout = {self.period_readout!r}: "
                "expected period_readout = 'window' (the fundamental is read from the window)"
            )
        require_in_range("aperiodicity_limit", self.aperiodicity_limit, 0.0, 1.0,
                         low_open=True)  # fmt: skip
        require_positive("channel_match_tolerance", self.channel_match_tolerance)
        require_nonnegative("channel_switch_margin", self.channel_switch_margin)
        require_in_range("candidate_motion_share", self.candidate_motion_share, 0.0, 1.0)
        require_positive("analysis_periods", self.analysis_periods)
        if self.detection_periods != 0.0:
            require_in_range("detection_periods", self.detection_periods, 1.5, 10.0)
        require_in_range("fundamental_span_growth", self.fundamental_span_growth, 0.0, 1.0,
                         low_open=True)  # fmt: skip
        require_positive("orientation_length", self.orientation_length)
        require_nonnegative("period_window", self.period_window)
        require_nonnegative("phase_time_constant", self.phase_time_constant)
        if 0.0 < self.period_window < self.variance_window:
            raise ConfigError(
                f"period_window = {self.period_window}: expected 0 (the variance window) or "
                f">= variance_window = {self.variance_window} [s]"
            )


def fundamental_phases(newest_first: np.ndarray, omega_dt: float, with_power: bool = False):
    """The phase [rad] at the newest sample of each column's fundamental: ``arg C`` with
    ``C = sum_j (s_j - mean) exp(i omega dt_w j)`` over the samples ``s_j`` newest first
    (shape (m, 7), ``m dt_w`` one period ``2 pi / omega``; ``omega_dt = omega dt_w``),
    shape (7,). For ``s(t) = A cos(omega t + theta)`` sampled over one period it is
    ``omega t_0 + theta`` at the newest sample's time ``t_0`` (the cross term
    ``exp(-i (omega t_0 + theta)) sum_j exp(2 i omega dt_w j)`` vanishes over a whole
    period), and ``|C| = m A / 2``. With ``with_power``, also ``(2 |C| / m)^2``, the
    fundamental's squared amplitude ``A^2``, shape (7,). ``m`` is ``T / dt_w`` rounded, so
    the cross term leaks by up to ~``0.5 / m`` of the amplitude (at 1.5 s and 25 Hz, 0.013
    rad of phase at most)."""
    s = newest_first - newest_first.mean(axis=0)
    m = s.shape[0]
    c = np.exp(1j * omega_dt * np.arange(m)) @ s
    if not with_power:
        return np.angle(c)
    return np.angle(c), np.abs(2.0 * c / m) ** 2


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


def difference_function(samples: np.ndarray, nfft: int) -> np.ndarray:
    """YIN's difference function ``d(tau)`` (de Cheveigne and Kawahara 2002) of each column
    of ``samples``, for the lags ``tau = 1 .. n - 1`` (in samples).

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
    """YIN's cumulative mean normalised difference ``d'(tau)`` (de Cheveigne and Kawahara
    2002) of each column of ``samples``, for the lags ``tau = 1 .. n - 1`` (in samples):
    :func:`cumulative_mean_normalized` of :func:`difference_function`. Returns shape
    (n - 1, channels); NaN where ``d`` is 0 up to ``tau`` (a constant signal).
    """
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


class AFOCore:
    """The AFO bank and its period selector over a flat state vector (the AFO system's
    discrete state), in the paper's symbols: numpy on the 7 channels, one step per
    equation.

    :meth:`update` advances the state by one control period in place; :meth:`periods`,
    :meth:`select` and :meth:`selected` read it. ``layout`` (a
    :class:`~drake_vic.control.state_layout.StateLayout`) names its parts, in storage
    order: per channel ``phi, omega, alpha0, alpha, beta`` (``eq:oscillator``), the mean
    squared AFO error ``residual`` (``selector_guard``) and ``variance`` ``Var{l_i}``;
    ``q_ref`` (the previous quaternion sample, for its hemisphere); the flag ``started``
    and the counters ``count`` (cycles since the last window sample), ``write`` (the ring
    buffer's next row) and ``filled`` (its number of samples); ``buffer`` the window, shape
    ``(window_length, 7)``; with ``period_readout = "phase"`` the unwrapped phase
    ``theta`` and its ring buffer ``theta_buffer`` (empty otherwise); with a readout other
    than ``"omega"`` the ``readout`` ``T_i`` (empty otherwise); and the selection of
    ``eq:periodselector`` of the state, ``T_d, k, weights``, stored by each update so
    that the system's outputs are copies.
    """

    def __init__(self, config: AFOConfig | None = None, time_step: float = 0.002):
        config = AFOConfig() if config is None else config
        config.validate()
        if not (math.isfinite(time_step) and time_step > 0.0):
            raise ConfigError(f"time_step = {time_step!r}: expected > 0")
        self.config = config
        self.time_step = float(time_step)  # dt [s]
        n = N_CHANNELS
        # the variance window: one sample every `decimation` cycles, `window_length` samples
        self.decimation = max(1, round(1.0 / (config.variance_sample_rate * time_step)))
        self.sample_dt = self.decimation * self.time_step  # dt_w, between window samples [s]
        # Var{l_i} over the newest variance_length samples of a window of window_length
        self.variance_length = max(2, round(config.variance_window / self.sample_dt))
        window = max(config.variance_window, config.period_window)
        self.window_length = max(self.variance_length, round(window / self.sample_dt))
        self.fundamental = config.selector == "fundamental"
        # the residual's first-order low-pass, per cycle
        self.residual_gain = 1.0 - math.exp(-time_step / config.guard_time_constant)
        phase = n if config.period_readout == "phase" else 0
        self.layout = StateLayout(
            phi=n, omega=n, alpha0=n, alpha=n, beta=n, residual=n, variance=n,
            q_ref=4, started=(), count=(), write=(), filled=(),
            buffer=(self.window_length, n),
            theta=phase, theta_buffer=(self.window_length, phase),
            readout=n if config.period_readout != "omega" else 0,
            T_d=(), k=(), weights=n,
            # psi = phi_k + phase_offset: the demonstration phase, continuous when k changes
            phase_offset=(),
            # "fundamental" only: T_f (0 until found) and each channel's aperiodicity
            fundamental=1 if self.fundamental else 0,
            aperiodicity=n if self.fundamental else 0,
            # ... and 1 while a T_f found is lost (fundamental_hysteresis: T_d is held)
            fundamental_lost=1 if self.fundamental else 0,
            # ... and how many window samples the motion at T_f has been in view since it
            # was found (fundamental_hysteresis: the analysis reads no further back)
            fundamental_span=1 if self.fundamental else 0,
            # ... and the phase target theta_r + c (phase_time_constant): its offset c,
            # which keeps the target continuous when r changes, and its channel r
            phase_reference=1 if self.fundamental else 0,
            phase_channel=1 if self.fundamental else 0,
            # ... and the last correction of psi, phased in over the window sample's cycles
            phase_pending=1 if self.fundamental else 0,
        )  # fmt: skip
        if config.period_readout == "window":
            # the lags of the dip search, in window samples: T in [2 pi / omega_max,
            # 2 pi / omega_min], with at least window_min_overlap of overlap
            self._nfft = 1 << (2 * self.window_length - 1).bit_length()
            self._lag_min = max(2, math.floor(TWO_PI / config.omega_max / self.sample_dt))
            self._lag_max = math.ceil(TWO_PI / config.omega_min / self.sample_dt)
            self._min_overlap = max(2, math.ceil(config.window_min_overlap / self.sample_dt))
            # the weights c_i of the pose's difference function sum_i c_i d_i: metres, and
            # the quaternion components (a change dq is a rotation of ~2 dq rad) at the
            # lever arm orientation_length
            self._pose_scale = pm.pose_feature_scale(config.orientation_length) ** 2
            # the trial periods of the fundamental selector's detection, in window samples
            self._trial_lags = self._lag_min * 1.1 ** np.arange(
                math.ceil(math.log(self._lag_max / self._lag_min) / math.log(1.1)) + 1)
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

    def update(self, x: np.ndarray, pose_measured: np.ndarray, zeta: float) -> None:
        """Advance state ``x`` in place by one period with the sample ``pose_measured`` (7,)
        (``p_xyz`` [m], ``q_wxyz``) and the learning factor ``zeta`` (clipped to [0, 1]).
        A non-finite input holds the state."""
        zeta = float(zeta)
        l = np.array(pose_measured, dtype=float)  # l_i, the 7 channels
        if not (math.isfinite(zeta) and np.isfinite(l).all()):
            return
        zeta = min(max(zeta, 0.0), 1.0)
        L = self.layout
        # the quaternion's sign: the hemisphere of the previous sample (no fake jumps)
        if sum(l[3:7] * x[L.q_ref]) < 0.0:
            l[3:7] *= -1.0
        x[L.q_ref] = l[3:7]
        if x[L.started] == 0.0:  # alpha0 starts at the first sample (initialisation)
            x[L.alpha0] = l
            x[L.started] = 1.0
        e = self._oscillator_step(x, l, zeta)
        if zeta == 0.0:
            # no adaptation: the window, the residuals and (omega being exactly frozen)
            # the inputs of the selection are unchanged, so the stored selection is current
            return
        r = x[L.residual]  # mean squared AFO error, low-pass filtered (selector_guard)
        x[L.residual] = r + self.residual_gain * (e * e - r)
        count = int(x[L.count])
        if count % self.decimation == 0:
            self._push_window_sample(x, l, zeta)
        x[L.count] = (count + 1) % self.decimation
        if not self.fundamental:  # (the fundamental selector selects with a window sample)
            self._store_selection(x)

    def _oscillator_step(self, x: np.ndarray, l: np.ndarray, zeta: float) -> np.ndarray:
        """One explicit Euler step of eq:oscillator (all right-hand sides at the old state),
        then the clips; returns the error ``e = l - l_hat``, shape (7,)."""
        cfg, L, dt = self.config, self.layout, self.time_step
        phi, omega = x[L.phi].copy(), x[L.omega].copy()
        alpha0, alpha, beta = x[L.alpha0].copy(), x[L.alpha].copy(), x[L.beta].copy()
        cos_phi, sin_phi = np.cos(phi), np.sin(phi)
        # l_hat = alpha0 + alpha cos(phi) + beta sin(phi) (the README's correction)
        e = l - alpha0 - alpha * cos_phi - beta * sin_phi
        coupling = (zeta * dt) * self._coupling_rate(e, omega, x[L.variance]) * sin_phi
        learn = (zeta * cfg.eta * dt) * e
        # eq:oscillator: dphi = (omega - zeta a e_c sin(phi)) dt, phi wrapped to [0, 2 pi)
        advance = omega * dt - coupling
        x[L.phi] = np.mod(phi + advance, TWO_PI)
        if cfg.period_readout == "phase" and zeta > 0.0:
            x[L.theta] += advance  # the unwrapped phase counts while zeta > 0
        # eq:oscillator: domega = -zeta a e_c sin(phi) dt, omega in [omega_min, omega_max]
        x[L.omega] = np.clip(omega - coupling, cfg.omega_min, cfg.omega_max)
        if not cfg.alpha0_period_mean:  # else: the mean of one period (_push_window_sample)
            x[L.alpha0] = alpha0 + learn  # dalpha0 = zeta eta e dt, never clipped
        b = cfg.amplitude_bound
        x[L.alpha] = np.clip(alpha + learn * cos_phi, -b, b)  # dalpha = zeta eta e cos(phi) dt
        x[L.beta] = np.clip(beta + learn * sin_phi, -b, b)  # dbeta = zeta eta e sin(phi) dt
        return e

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

    def _push_window_sample(self, x: np.ndarray, l: np.ndarray, zeta: float) -> None:
        """Write ``l`` into the window (a ring buffer), recompute ``Var{l_i}`` exactly, and
        what else is read from the window (``alpha0_period_mean``, ``period_readout``)."""
        cfg, L = self.config, self.layout
        w = int(x[L.write])  # the row of the new sample
        filled = min(int(x[L.filled]) + 1, self.window_length)
        window = L.view(x, "buffer")
        window[w] = l
        x[L.write] = (w + 1) % self.window_length
        x[L.filled] = filled
        # Var{l_i} of eq:sigmoid; before the first wrap-around the samples are rows 0 .. w
        if self.variance_length == self.window_length:
            x[L.variance] = window[:filled].var(axis=0)
        else:  # the newest variance_length samples
            m = min(filled, self.variance_length)
            x[L.variance] = window[(w - np.arange(m)) % self.window_length].var(axis=0)
        if cfg.alpha0_period_mean:
            x[L.alpha0] = self._period_mean(window, w, filled, x[L.omega])
        if cfg.period_readout == "phase":
            self._push_phase(x, w, filled)
        elif self.fundamental:
            self._select_fundamental(x, window, w, filled, zeta)
        elif cfg.period_readout == "window":
            target = self._window_periods(window, w, filled, x[L.omega])
            self._relax_readout(x, target, filled, zeta)

    def _period_mean(self, window: np.ndarray, w: int, filled: int, omega: np.ndarray):
        """The mean of each channel over its last estimated period, the newest
        ``m_i = round(T_i / dt_w)`` window samples (at least 1, at most ``filled``)."""
        newest_first = window[(w - np.arange(filled)) % self.window_length]
        sums = np.cumsum(newest_first, axis=0)  # row j: the sum of the newest j + 1
        m = np.rint(1.0 / omega * (TWO_PI / self.sample_dt))
        m = np.clip(m, 1, filled).astype(int)
        return sums[m - 1, self._channels] / m

    def _window_periods(self, window: np.ndarray, w: int, filled: int, omega: np.ndarray):
        """``T_i`` read from the window: the first dip of YIN's ``d'`` below
        ``window_period_threshold`` at a lag in ``[2 pi / omega_max, 2 pi / omega_min]``,
        refined by a parabola through it and its neighbours, and within
        ``window_period_tolerance`` of ``2 pi / omega_i``; else ``2 pi / omega_i``."""
        cfg = self.config
        fallback = TWO_PI / omega  # eq:period
        lag_min = self._lag_min
        lag_hi = min(self._lag_max, filled - self._min_overlap)
        if lag_hi - lag_min < 2:
            return fallback  # too few samples for a dip
        oldest_first = window[(w + 1 - filled + np.arange(filled)) % self.window_length]
        d_prime = cumulative_mean_normalized_difference(oldest_first, self._nfft)
        found, lag = first_dips(d_prime, lag_min, lag_hi, cfg.window_period_threshold)
        periods = lag * self.sample_dt
        found &= np.abs(periods - fallback) <= cfg.window_period_tolerance * fallback
        return np.where(found, periods, fallback)

    def _analysis_length(self, x: np.ndarray, filled: int) -> int:
        """The number of newest window samples the fundamental selector reads:
        ``analysis_periods x T_ref``, at most ``filled``. Once ``T_f`` is found, ``T_ref``
        is ``T_f``; before, the longest period of any moving channel's oscillator (of all
        channels' if none moves), and at least the variance window."""
        cfg, L = self.config, self.layout
        oscillator_periods = TWO_PI / x[L.omega]
        moving = x[L.weights] >= 0.5
        T_f = float(x[L.fundamental][0])
        if T_f > 0.0:  # (a longer period, up to ~2 T_f, can still be seen)
            n = min(filled, math.ceil(cfg.analysis_periods * T_f / self.sample_dt))
            if cfg.fundamental_hysteresis:  # not back past where the motion was found
                n = min(n, int(x[L.fundamental_span][0]))
            return n
        T_ref = float(oscillator_periods[moving].max() if moving.any()
                      else oscillator_periods.max())  # fmt: skip
        m = math.ceil(cfg.analysis_periods * T_ref / self.sample_dt)
        return min(filled, max(self.variance_length, m))

    def _detection_length(self, weights: np.ndarray, window: np.ndarray, w: int,
                          filled: int, default: int) -> int:
        """Before ``T_f`` is found: the shortest analysis in which the pose repeats. For
        trial periods ``T_j`` from ``2 pi / omega_max`` up by 10 %, the newest
        ``detection_periods x T_j`` samples (while the window holds them): the first whose
        pose difference function (the moving channels, weighted as for ``T_f``) has a dip
        of ``d'`` below ``window_period_threshold`` at a lag up to ``T_j``. So the start of
        a demonstration is found after ~``detection_periods`` of its periods, whatever came
        before it in the window (a standstill, the hand's approach); ``default`` (the
        longer analysis) when there is none."""
        cfg = self.config
        moving = weights >= 0.5
        if not moving.any():
            return default
        for lag_j in self._trial_lags:
            n = math.ceil(cfg.detection_periods * lag_j)
            if n > filled:
                break
            lag_hi = min(int(lag_j), n - self._min_overlap)
            if lag_hi - self._lag_min < 2:
                continue
            oldest_first = window[(w + 1 - n + np.arange(n)) % self.window_length]
            d = difference_function(oldest_first[:, moving], 1 << (2 * n - 1).bit_length())
            d_joint = (d * self._pose_scale[moving]).sum(axis=1, keepdims=True)
            found, _ = first_dips(cumulative_mean_normalized(d_joint), self._lag_min, lag_hi,
                                  cfg.window_period_threshold)
            if found[0]:
                return n
        return default

    def _follow_fundamental(self, x: np.ndarray, dp_joint: np.ndarray, T_old: float,
                            ok: np.ndarray, lag_f: np.ndarray, n: int, deepest: float):
        """``fundamental_hysteresis``: whether the first dip ``lag_f`` (or the one near the
        period already found, written into ``lag_f``) is the task period.

        A period found is followed while the pose still repeats near it: a dip of ``d'``
        within ``channel_match_tolerance`` of ``T_old``, periodic by the aperiodicity limit
        (or within the threshold of the deepest), so a disturbed stretch (the hand against
        the robot, the release) does not make a dip at another lag the task period. When it
        no longer repeats there, the period is lost: ``T_f = 0``, ``T_d`` is held, and it
        is found again as at the start. A new period needs two of its periods in the
        analysed samples (``lag <= n / 2``) and the pose's deepest dip periodic by the
        aperiodicity limit."""
        cfg, L = self.config, self.layout
        if T_old > 0.0:
            tol = cfg.channel_match_tolerance
            lo = max(self._lag_min, math.floor(T_old * (1.0 - tol) / self.sample_dt))
            hi = min(self._lag_max, n - self._min_overlap,
                     math.ceil(T_old * (1.0 + tol) / self.sample_dt))
            if hi - lo >= 2:
                near, lag_near = first_dips(dp_joint, lo, hi, max(
                    max(deepest, 0.0) + cfg.window_period_threshold, cfg.aperiodicity_limit))
                if near[0]:
                    lag_f[0] = self._octave_up(dp_joint, float(lag_near[0]), n)
                    return near
            x[L.fundamental] = 0.0
            x[L.fundamental_lost] = 1.0
            x[L.fundamental_span] = 0.0
            return np.zeros(1, dtype=bool)
        # (and the pose must repeat: its deepest dip periodic by the aperiodicity limit)
        ok = ok & (lag_f <= 0.5 * n) & (deepest <= cfg.aperiodicity_limit)
        if ok[0]:
            x[L.fundamental_lost] = 0.0
            x[L.fundamental_span] = float(n)  # the samples it was found in
        return ok

    def _octave_up(self, dp_joint: np.ndarray, lag: float, n: int) -> float:
        """``fundamental_hysteresis``: the period ``lag`` (in samples) followed, or its
        double where the pose repeats much better (a dip of ``d'`` below a quarter of
        ``d'(lag)``, itself above half of ``window_period_threshold``, within half of
        ``channel_match_tolerance`` of ``2 lag``, once the analysis shows it). A larger
        channel running at the task's 2nd harmonic and a smaller one at the task period (a
        tall, narrow figure-eight) make a shallow dip at ``T / 2``, 0.23 for 4 cm at 3 s and
        1.5 cm at 6 s, which the detection, seeing only two trial periods, can take; at
        ``T`` the pose repeats (0.003). A jittered period's dip at ``2 T`` is not deeper
        than at ``T``, so the task period is not doubled."""
        cfg = self.config
        here = float(dp_joint[int(round(lag)) - 1, 0])
        if not here > 0.5 * cfg.window_period_threshold:
            return lag
        tol = 0.5 * cfg.channel_match_tolerance
        lo = max(self._lag_min, math.floor(2.0 * lag * (1.0 - tol)))
        hi = min(self._lag_max, n - self._min_overlap, math.ceil(2.0 * lag * (1.0 + tol)))
        if hi - lo < 2:
            return lag
        found, lag2 = first_dips(dp_joint, lo, hi, 0.25 * here)
        return float(lag2[0]) if found[0] else lag

    def _select_fundamental(self, x: np.ndarray, window: np.ndarray, w: int, filled: int,
                            zeta: float) -> None:  # fmt: skip
        """The fundamental selector (``selector = "fundamental"``, module docstring): read
        ``T_i``, each channel's aperiodicity and the task period ``T_f`` from the newest
        samples of the window, and store the sticky selection ``(T_d, k, weights)``."""
        cfg, L = self.config, self.layout
        x[L.phase_pending] = 0.0  # the last correction of psi is phased in by now
        weights = channel_weights(x[L.variance], cfg)
        fallback = TWO_PI / x[L.omega]  # eq:period
        T_before = float(x[L.fundamental][0])
        if cfg.fundamental_hysteresis and T_before > 0.0:
            # one more sample of the motion in view; with a growth < 1 the oldest samples
            # (the detection's, maybe from before the strokes) leave at 1 - growth
            x[L.fundamental_span] += cfg.fundamental_span_growth
        n = self._analysis_length(x, filled)
        if float(x[L.fundamental][0]) == 0.0 and cfg.detection_periods > 0.0:
            n = self._detection_length(weights, window, w, filled, n)
        lag_min = self._lag_min
        lag_hi = min(self._lag_max, n - self._min_overlap)
        if lag_hi - lag_min < 2:  # too few samples for a dip: the paper's rule meanwhile
            self._relax_readout(x, fallback, filled, zeta)
            self._store_selection(x)
            return
        oldest_first = window[(w + 1 - n + np.arange(n)) % self.window_length]
        d = difference_function(oldest_first, self._nfft)
        d_prime = cumulative_mean_normalized(d)
        found, lag = first_dips(d_prime, lag_min, lag_hi, cfg.window_period_threshold)
        periods = lag * self.sample_dt
        # aperiodicity: the deepest d' at the allowed lags (1: no periodicity, or constant)
        # (a still channel's d' is rounding noise, even negative: it is not moving)
        depth = np.clip(np.nan_to_num(d_prime[lag_min - 1 : lag_hi], nan=1.0), 0.0, 1.0)
        depth = depth.min(axis=0)
        x[L.aperiodicity] = depth
        # re-seeding: a moving channel whose oscillator does not fit it and sits outside
        # the tolerance of the channel's own period in the window starts again there
        # (the frequency law adapts at most coupling_limit omega rad/s^2 and from ~4 s
        # does not reach 1.5 s within a demonstration; the phase then locks in a period)
        fit = x[L.residual] / np.maximum(x[L.variance], 1e-300)  # unexplained fraction
        reseed = found & (weights >= 0.5) & (depth <= cfg.aperiodicity_limit)
        reseed &= fit > cfg.guard_max_residual_ratio
        reseed &= np.abs(periods - fallback) > cfg.window_period_tolerance * periods
        if reseed.any():
            omega = np.clip(TWO_PI / periods, cfg.omega_min, cfg.omega_max)
            x[L.omega] = np.where(reseed, omega, x[L.omega])
            fallback = TWO_PI / x[L.omega]
        # T_i: as the "window" readout, on the analysed samples
        near = found & (np.abs(periods - fallback) <= cfg.window_period_tolerance * fallback)
        self._relax_readout(x, np.where(near, periods, fallback), filled, zeta)
        # T_f: the first dip of d' of the pose's difference function (the moving channels)
        periodic = (weights >= 0.5) & (depth <= cfg.aperiodicity_limit)
        joint = weights >= 0.5
        if periodic.any():
            # the pose's own difference function: metres, and the quaternion components
            # (a change dq is a rotation of ~2 dq rad) at the lever arm orientation_length
            d_joint = (d[:, joint] * self._pose_scale[joint]).sum(axis=1, keepdims=True)
            dp_joint = cumulative_mean_normalized(d_joint)
            # the first dip within the threshold of the deepest: with a jittered period the
            # dip at T is shallower than YIN's threshold while that at 2 T (the normalised
            # d' falls with the lag) may not be, and 2 T must not win
            deepest = float(np.nanmin(dp_joint[lag_min - 1 : lag_hi], initial=np.inf))
            ok, lag_f = first_dips(dp_joint, lag_min, lag_hi,
                                   max(deepest, 0.0) + cfg.window_period_threshold)
            T_old = float(x[L.fundamental][0])
            if cfg.fundamental_hysteresis:
                ok = self._follow_fundamental(x, dp_joint, T_old, ok, lag_f, n, deepest)
            if ok[0]:
                x[L.fundamental] = lag_f[0] * self.sample_dt
        elif cfg.fundamental_hysteresis and x[L.fundamental][0] > 0.0:
            # nothing moves periodically any more (a standstill after the release): the
            # task period is lost, T_d held
            x[L.fundamental] = 0.0
            x[L.fundamental_lost] = 1.0
            x[L.fundamental_span] = 0.0
        T_f = float(x[L.fundamental][0])
        if T_f == 0.0:
            if cfg.fundamental_hysteresis and x[L.fundamental_lost][0] > 0.0:
                self._store(x, float(x[L.T_d]), int(x[L.k]), weights)  # lost: hold T_d
            else:  # no task period yet: the paper's rule meanwhile
                self._store_selection(x)
            return
        # the candidates run at T_f (their own first dip, harmonics and oscillators aside)
        # and their oscillator fits them (a channel at a harmonic of T_f, or whose
        # oscillator sits at a bound, does not); the selected channel is kept while it runs
        # at T_f, unless it fits worse than twice that and a candidate clearly better
        own_T_f = found & periodic & (np.abs(periods - T_f) <= cfg.channel_match_tolerance * T_f)
        # ... and carry a share of the motion: the tool's wobble in contact (a rotation of a
        # fraction of a degree on a planar path) can fit its oscillator best, but its phase
        # is not the hand's
        motion = self._pose_scale * x[L.variance]
        own_T_f &= motion >= cfg.candidate_motion_share * float(motion[joint].max())
        ratio = cfg.guard_max_residual_ratio
        candidates = own_T_f & (fit <= ratio)
        k = int(x[L.k])
        keep = bool(own_T_f[k])
        if candidates.any():
            best = int(np.argmin(np.where(candidates, fit, np.inf)))
            poor = fit[k] > 2.0 * ratio and fit[best] < fit[k] - cfg.channel_switch_margin
            if not keep or poor:
                k = best
                keep = True
        elif not keep and own_T_f.any():
            # no oscillator fits yet: the best fitting channel that runs at T_f, rather
            # than one that does not (the paper's rule's choice before T_f, a wobble)
            k = int(np.argmin(np.where(own_T_f, fit, np.inf)))
        # T_d follows T_f at the rate zeta / tau, like the readout
        target = T_f
        T_d = float(x[L.T_d])
        tau = cfg.window_period_time_constant
        # (with the hysteresis, a task period just found replaces what came before it at
        # once: the paper's rule's reading meanwhile, or the value held while it was lost)
        found_now = cfg.fundamental_hysteresis and T_before == 0.0
        if tau == 0.0 or not T_d > 0.0 or found_now:
            T_d = target
        else:
            T_d += min(1.0, zeta * self.sample_dt / tau) * (target - T_d)
        self._store(x, T_d, k, weights)
        if cfg.phase_time_constant > 0.0:
            # (psi had no value before a first T_f, with or without the hysteresis)
            self._correct_phase(x, window, w, T_f, k, T_before == 0.0)

    def _correct_phase(self, x: np.ndarray, window: np.ndarray, w: int, T_f: float,
                       k: int, found_now: bool) -> None:  # fmt: skip
        """Move the demonstration phase ``psi = phi_k + offset`` towards the target
        ``theta_r + c`` by the gain ``dt_w / phase_time_constant`` (at most 1; at once when
        ``T_f`` was just found, when there was no ``psi``), in place on ``x``.
        ``theta_i`` (:func:`fundamental_phases`) is the phase of channel ``i``'s fundamental
        at ``T_f`` over the newest ``T_f`` of the window; ``r`` (state ``phase_channel``)
        the channel whose fundamental moves most (its squared amplitude weighted as in the
        pose's difference function), kept until another's is twice it; when ``r`` changes,
        ``c`` (state ``phase_reference``) takes ``theta_old - theta_new`` so the target is
        continuous (module docstring, 8.)."""
        L = self.layout
        m = max(2, round(T_f / self.sample_dt))
        newest_first = window[(w - np.arange(m)) % self.window_length]
        theta, power = fundamental_phases(newest_first, TWO_PI / T_f * self.sample_dt,
                                          with_power=True)  # fmt: skip
        power = power * self._pose_scale
        r, best = int(x[L.phase_channel][0]), int(np.argmax(power))
        if best != r and power[best] > 2.0 * power[r]:
            x[L.phase_reference] = math.fmod(x[L.phase_reference][0] + theta[r] - theta[best],
                                             TWO_PI)  # fmt: skip
            x[L.phase_channel] = r = best
        psi = x[L.phi][k] + x[L.phase_offset]
        error = math.remainder(theta[r] + x[L.phase_reference][0] - psi, TWO_PI)
        gain = 1.0 if found_now else min(1.0, self.sample_dt / self.config.phase_time_constant)
        x[L.phase_offset] = math.fmod(x[L.phase_offset] + gain * error, TWO_PI)
        # psi takes the correction over the cycles to the next window sample (continuous;
        # at once when there was no psi)
        x[L.phase_pending] = 0.0 if found_now else gain * error

    def _relax_readout(self, x: np.ndarray, target: np.ndarray, filled: int, zeta: float):
        """Move the readout towards ``target`` (7,) by the gain ``zeta dt_w / tau`` (at most
        1; at once for the first window sample or ``tau = 0``)."""
        L = self.layout
        tau = self.config.window_period_time_constant
        if filled <= 1 or tau == 0.0:
            x[L.readout] = target
            return
        gain = min(1.0, zeta * self.decimation * self.time_step / tau)
        x[L.readout] += gain * (target - x[L.readout])

    def _push_phase(self, x: np.ndarray, w: int, filled: int) -> None:
        """Write the unwrapped phase into its ring buffer (row ``w``) and set ``T_i`` to
        2 pi x the time of the last ~one estimated period over the phase advance in it."""
        cfg, L = self.config, self.layout
        theta = x[L.theta]
        history = L.view(x, "theta_buffer")
        history[w] = theta
        if filled < 2:
            x[L.readout] = TWO_PI / x[L.omega]
            return
        # m_i window samples: one estimated period (at least 1, at most filled - 1)
        m = np.rint(x[L.omega] ** -1 * (TWO_PI / self.sample_dt))
        m = np.clip(m, 1, filled - 1).astype(int)
        advance = theta - history[(w - m) % self.window_length, self._channels]
        with np.errstate(divide="ignore", invalid="ignore"):
            periods = TWO_PI * self.sample_dt * m / advance
        # a phase that did not advance (cannot happen with coupling_limit < 1): 2 pi/omega
        periods = np.where(advance > 0.0, periods, TWO_PI / x[L.omega])
        x[L.readout] = np.clip(periods, TWO_PI / cfg.omega_max, TWO_PI / cfg.omega_min)

    def _store_selection(self, x: np.ndarray) -> None:
        """Store :meth:`select` of ``x`` in its parts ``T_d, k, weights``."""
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
        """``T_i = 2 pi / omega_i`` (``eq:period``) [s], shape (7,), or the readout set by
        ``period_readout`` (``2 pi / omega_i`` until the first window sample)."""
        L = self.layout
        if self.config.period_readout != "omega" and x[L.filled] != 0.0:
            return x[L.readout].copy()
        return TWO_PI / x[L.omega]  # eq:period

    def select(self, x: np.ndarray) -> tuple[float, int, np.ndarray]:
        """``(T_d, winning channel, channel weights)`` of ``eq:periodselector`` (with the
        fundamental selector, which depends on the previous selection: the stored one)."""
        L = self.layout
        if self.fundamental:
            return self.selected(x)
        return select_period(self.periods(x), x[L.variance], x[L.residual], self.config)

    def demonstration_phase(self, x: np.ndarray) -> float:
        """``psi = phi_k + offset`` in ``[0, 2 pi)`` [rad]: the phase of the selected
        oscillator, continuous when the selected channel changes (the DMP's phase locks to
        it, ``DMPConfig.phase_coupling``). NaN with the fundamental selector while it has
        no task period (``T_f = 0``: not found yet, or lost): the demonstration has no
        phase then, and a DMP locked to it does not learn."""
        L = self.layout
        if self.fundamental and x[L.fundamental][0] == 0.0:
            return math.nan
        psi = x[L.phi][int(x[L.k])] + x[L.phase_offset]
        if self.fundamental and x[L.phase_pending][0] != 0.0:
            # (phase_time_constant) the last correction, phased in over the cycles to the
            # next window sample: count is 1 after the sample's cycle, 0 before the next's
            count = int(x[L.count])
            done = count / self.decimation if count > 0 else 1.0
            psi -= (1.0 - done) * x[L.phase_pending][0]
        return math.fmod(psi + 2.0 * TWO_PI, TWO_PI)

    def fundamental_period(self, x: np.ndarray) -> float:
        """``T_f`` of the fundamental selector [s] (0 until found or while lost, and with
        the paper's selector)."""
        L = self.layout
        return float(x[L.fundamental][0]) if self.fundamental else 0.0

    def selected(self, x: np.ndarray) -> tuple[float, int, np.ndarray]:
        """``(T_d, winning channel, channel weights)`` stored in ``x`` by :meth:`update`
        (equal to :meth:`select` of the same state)."""
        L = self.layout
        return float(x[L.T_d]), int(x[L.k]), x[L.weights].copy()
