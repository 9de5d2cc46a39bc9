"""The DMP's fast path (``_periodic_dmp_fast``) against its readable core
(``periodic_dmp_core``): the same state, cycle by cycle, to rounding (rtol 1e-12), on the
branches of the cycle the loop takes (the phase locked and waiting, caught up, lost, found
again; several Euler sub-steps). The readable core is the second method."""

import dataclasses
import itertools
import math

import numpy as np
import pytest

from drake_vic.control import pose_math as pm
from drake_vic.control.controller import controller_profile

from drake_vic.control._periodic_dmp_fast import PeriodicDMPFastCore
from drake_vic.control.periodic_dmp_core import DMPConfig, PeriodicDMPCore

DT = 0.002
TWO_PI = 2.0 * math.pi
CENTER = np.array([0.4, 0.0, 0.2])


def _hand(phi):
    """A 5 cm loop with a second harmonic in z and a 10 degree rocking about x, tool down."""
    p = CENTER + np.array([0.05 * math.sin(phi), 0.05 * (1.0 - math.cos(phi)),
                           0.01 * math.sin(2.0 * phi)])
    a = math.radians(10.0) * math.sin(phi) / 2.0
    return np.r_[p, -math.sin(a), math.cos(a), 0.0, 0.0]


_TURN_AXIS = np.array([2.0, -1.0, 2.0]) / 3.0


def _turning_hand(phi):
    """The loop of :func:`_hand` with the wrist turning +-92 deg about a fixed axis from one
    extreme (184 deg from its start, 2 Log(g * conj(q)) continuous past pi)."""
    q = pm.quat_multiply(pm.quat_exp(0.5 * math.radians(92.0) * math.cos(phi) * _TURN_AXIS),
                         np.array([0.0, 1.0, 0.0, 0.0]))  # fmt: skip
    return np.r_[_hand(phi)[:3], q]


def _both(config, T=2.0, hand=_hand):
    kwargs = dict(initial_pose=hand(0.0), config=config, time_step=DT, initial_period=T)
    return PeriodicDMPCore(**kwargs), PeriodicDMPFastCore(**kwargs)


def _assert_same(got, want, n, scale=1.0):
    """Equal to rounding: 1e-12 relative, or absolute at the state's ``scale``."""
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * scale, err_msg=f"cycle {n}")


def test_a_phase_seen_for_a_moment_lost_and_found_again():
    # The wait starts at cycle 0 and keeps its first buffered sample until cycle 20 (one
    # sample every 0.04 s): the phase found at cycle 5 starts the DMP with a buffer of one
    # sample, too short to catch up, which the start must empty. Then it learns 0.3 s, loses
    # the phase for 5.7 s (part of a period learned: forgotten, it waits and buffers again)
    # and finds it again (a catch-up from the new buffer).
    readable, fast = _both(DMPConfig(phase_coupling=5.0, catch_up_periods=2.0))
    x, y = readable.initial_state(), fast.initial_state()
    L = readable.layout
    omega = TWO_PI / 2.0
    given = np.zeros(6000, bool)
    given[5:150] = given[3000:] = True
    for n in range(len(given)):
        if n == 5:
            assert x[L.buffer_count] == 1.0  # the branch this test is for
        psi = math.fmod(omega * n * DT + 0.4, TWO_PI) if given[n] else math.nan
        pose = _hand(omega * n * DT)
        readable.step(x, pose, 1.0, 2.0, out=x, demonstration_phase=psi)
        fast.step(y, pose, 1.0, 2.0, out=y, demonstration_phase=psi)
        _assert_same(y, x, n)
    assert readable.learned_periods(x) > 2.0  # caught up, then learned live


def test_locked_phase_with_two_substeps():
    # The lock acts (psi 0.6 rad ahead, zeta below and at 1), and each cycle's phase step is
    # split over the two Euler sub-steps.
    config = DMPConfig(phase_coupling=5.0, integration_substeps=2)
    readable, fast = _both(config)
    x, y = readable.initial_state(), fast.initial_state()
    omega = TWO_PI / 2.0
    for n in range(3000):
        psi = math.fmod(omega * n * DT + 0.6, TWO_PI)
        zeta = (0.3, 1.0, 0.8)[n % 3]
        pose = _hand(omega * n * DT)
        readable.step(x, pose, zeta, 2.0, out=x, demonstration_phase=psi)
        fast.step(y, pose, zeta, 2.0, out=y, demonstration_phase=psi)
        _assert_same(y, x, n)
    assert readable.learned_periods(x) > 2.0


# The phase the AFO gives while a DMP runs: (name, cycles with psi finite).
_PHASE_SEEN = {
    # seen for a moment at the start of a wait (a buffer of one row), lost for 5.7 s, found
    "brief": lambda n: 5 <= n < 150 or n >= 3000,
    # none for 7 s (the wait at the hand, the buffer full of strokes), then found for good
    "long_wait": lambda n: n >= 3500,
    # given from the first cycle (the uncoupled DMP reads none of it)
    "always": lambda n: True,
}


def _run_both(config, seen, cycles=5000, T=2.0, hand=_hand, passes=None, scale=1.0):
    """Step both cores through ``cycles`` of the hand (period T, the AFO's period estimate
    a little off, zeta 1 but 0.4 for a stretch and NaN once), psi 0.4 rad ahead where
    ``seen``; assert the states equal after every cycle; return the readable core's.
    ``passes`` (a list), if given, gets the cycles on which a continuous log was past pi
    (its last product's w < 0: the learning target's, the integration's). ``scale``: of
    the state, for the absolute tolerance (:func:`_assert_same`)."""
    readable, fast = _both(config, T, hand)
    x, y = readable.initial_state(), fast.initial_state()
    omega = TWO_PI / T
    for n in range(cycles):
        psi = math.fmod(omega * n * DT + 0.4, TWO_PI) if seen(n) else math.nan
        zeta = 0.4 if 3800 <= n < 4000 else (math.nan if n == 4100 else 1.0)
        period = T * (1.0 + 0.02 * math.sin(0.5 * n * DT))
        pose = hand(omega * n * DT)
        readable.step(x, pose, zeta, period, out=x, demonstration_phase=psi)
        fast.step(y, pose, zeta, period, out=y, demonstration_phase=psi)
        _assert_same(y, x, n, scale)
        if passes is not None:
            L = readable.layout
            passes.append((x[L.learning_goal_product][0] < 0.0,
                           x[L.integration_goal_product][0] < 0.0))
    return readable, x


@pytest.mark.parametrize(
    "phase_coupling, catch_up_periods, substeps, seen",
    list(itertools.product([0.0, 5.0], [0.0, 2.0], [1, 2], sorted(_PHASE_SEEN))))
def test_fast_path_equals_readable_core_on_every_flag(phase_coupling, catch_up_periods,
                                                       substeps, seen):
    config = DMPConfig(phase_coupling=phase_coupling, catch_up_periods=catch_up_periods,
                       integration_substeps=substeps)
    readable, x = _run_both(config, _PHASE_SEEN[seen])
    assert readable.learned_periods(x) > 0.5  # the cycles learned something
    if readable.catches_up and seen != "always":  # ... and caught up once or twice
        assert x[readable.layout.replayed_phase] > 0.0


@pytest.mark.parametrize("substeps", [1, 2])
@pytest.mark.parametrize("profile", ["paper", "default"])
def test_fast_path_equals_readable_core_in_both_profiles(profile, substeps):
    config = dataclasses.replace(controller_profile(profile).dmp,
                                 integration_substeps=substeps)
    readable, x = _run_both(config, _PHASE_SEEN["brief"])
    assert readable.learned_periods(x) > 0.5


@pytest.mark.parametrize("substeps", [1, 2])
@pytest.mark.parametrize("profile", ["paper", "default"])
def test_fast_path_equals_readable_core_past_180_deg(profile, substeps):
    # the wrist turning 184 deg from its start: both logs (f_d's and the spring's) run past
    # pi, on the branches of the cycle the loop takes (the wait, the catch-up's batch replay).
    # Its weights reach ~1200 (~50 for the small rocking), and the two forms' rounding is
    # absolute at that scale (measured: at most 5e-13, 4e-16 of it): 1e-12 of 1e3
    # (the eta near its zero crossings differ by 1.2e-12 absolute)
    config = dataclasses.replace(controller_profile(profile).dmp,
                                 integration_substeps=substeps)
    passes = []
    readable, x = _run_both(config, _PHASE_SEEN["long_wait"], hand=_turning_hand,
                            passes=passes, scale=1e3)
    learning, integration = np.array(passes).any(axis=0)
    assert learning and integration  # the branch this test is for
    assert readable.learned_periods(x) > 0.5
