"""Any turn of the wrist (issue 29, item 4): the quaternion DMP's ``2 Log(g * conj(q))`` kept
continuous as ``q`` turns past 180 deg from the goal ``g`` ("The continuous log" in
periodic_dmp_equations.py).

Expected values are worked out by hand: a rotation by ``theta`` about ``u`` from ``g`` has
``e_g = theta u`` for every ``theta`` up to 2 pi along a continuous turn (the shortest
rotation would give ``(theta - 2 pi) u`` past pi); and a DMP is linear in the amplitude of
a turn about a fixed axis, so a turn passing 180 deg from its start should be learned with
the error of its scaled-down version times the scale (the second method: the same motion at
a tenth of the amplitude, which never comes near 180 deg).
"""

import math

import numpy as np
import pytest

from drake_vic.control import pose_math as pm
from drake_vic.control._periodic_dmp_fast import PeriodicDMPFastCore
from drake_vic.control.controller import controller_profile
from drake_vic.control.periodic_dmp_catch_up import _rotation_vectors
from drake_vic.control.periodic_dmp_core import DMPConfig
from drake_vic.control.periodic_dmp_equations import goal_error
from drake_vic.control.quaternion_floats import rotation_error_near

DT = 0.002
IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def _turned(g, theta, u):
    """``q`` with ``g * conj(q) = Exp(theta u / 2)``: ``q = Exp(-theta u / 2) * g``."""
    return pm.quat_multiply(pm.quat_exp(-0.5 * theta * u), g)


# a turn from g by 0, 10, ..., 340 deg about u, each q given with a random sign
_G = pm.quat_normalize(np.array([0.3, 0.8, -0.2, 0.4]))
_U = np.array([2.0, -1.0, 2.0]) / 3.0
_THETAS = np.radians(np.arange(0.0, 341.0, 10.0))
_SIGNS = np.random.default_rng(5).choice([-1.0, 1.0], size=len(_THETAS))


def test_the_log_grows_continuously_past_pi():
    # readable form: goal_error with the last product; the angle of e_g is theta (past pi,
    # up to 340 deg), along u, whatever the sign each q comes with
    last = IDENTITY.copy()
    for theta, sign in zip(_THETAS, _SIGNS):
        q = sign * _turned(_G, theta, _U)
        e_g = goal_error(np.zeros(3), _G, np.zeros(3), q, previous_product=last)
        np.testing.assert_allclose(e_g[3:], theta * _U, rtol=0, atol=1e-12)
        shortest = goal_error(np.zeros(3), _G, np.zeros(3), q)[3:]  # the old rule, jumps
        want = theta if theta <= math.pi else theta - 2.0 * math.pi
        np.testing.assert_allclose(shortest, want * _U, rtol=0, atol=1e-12)
    # the float form of the fast path, the same
    last = tuple(IDENTITY)
    for theta, sign in zip(_THETAS, _SIGNS):
        q = sign * _turned(_G, theta, _U)
        *e, w, x, y, z = rotation_error_near(*_G, *q, *last)
        last = (w, x, y, z)
        np.testing.assert_allclose(e, theta * _U, rtol=0, atol=1e-12)


def test_the_batch_log_is_continuous_back_from_the_newest():
    # the catch-up's batch form on past samples in time order: the turn from 340 deg back
    # to 0 (the newest at the goal), anchored at the newest (its product in the hemisphere
    # of the identity); the last product is the newest's
    qs = np.array([s * _turned(_G, t, _U) for t, s in zip(_THETAS[::-1], _SIGNS)])
    last = IDENTITY.copy()
    r = _rotation_vectors(_G, qs, last)
    np.testing.assert_allclose(r, _THETAS[::-1, None] * _U, rtol=0, atol=1e-12)
    np.testing.assert_allclose(last, IDENTITY, rtol=0, atol=1e-15)


# -- a wrist turning +-90 deg about its mean, from one extreme: 180 deg from its start ------

PERIOD = 4.0  # s


def _demo(amplitude, axis, q_mean):
    """A pose as a function of t: a turn ``amplitude cos(Omega t)`` about ``axis`` from
    ``q_mean`` (so it starts at one extreme and passes 2 x amplitude from its start) and a
    5 cm loop with a second harmonic in z."""
    omega = 2.0 * math.pi / PERIOD

    def pose(t):
        p = np.array([0.45, -0.1, 0.25]) + 0.05 * np.array(
            [math.sin(omega * t), math.cos(omega * t), 0.3 * math.sin(2.0 * omega * t)])
        th = amplitude * math.cos(omega * t)
        return np.r_[p, pm.quat_multiply(pm.quat_exp(0.5 * th * axis), q_mean)]
    return pose


def _learned_error_deg(pose, config, wait_periods):
    """The DMP taught 6 periods (zeta = 1, the true period; with the phase locked the true
    phase given after ``wait_periods``, the DMP waiting at the hand before), then alone for
    2: the RMS orientation error [deg] of its output against the demonstration over the last
    period, at the best time shift within +-5 % of the period."""
    core = PeriodicDMPFastCore(initial_pose=pose(0.0), config=config, initial_period=PERIOD)
    x = core.initial_state()
    omega, taught, alone = 2.0 * math.pi / PERIOD, round(6 * PERIOD / DT), round(2 * PERIOD / DT)
    q_out = np.empty((alone, 4))
    for k in range(taught + alone):
        t = k * DT
        psi = math.fmod(omega * t, 2.0 * math.pi) if t >= wait_periods * PERIOD else math.nan
        core.step(x, pose(t), 1.0 if k < taught else 0.0, PERIOD, out=x,
                  demonstration_phase=psi)
        if k >= taught:
            q_out[k - taught] = core.pose_desired(x)[3:]
    last = np.arange(alone - round(PERIOD / DT), alone)
    best = math.inf
    for shift in range(-100, 101, 2):  # samples, +-5 % of the period
        want = np.array([pose((taught + j + 1 + shift) * DT)[3:] for j in last])
        dots = np.minimum(1.0, np.abs(np.sum(q_out[last] * want, axis=1)))
        best = min(best, math.degrees(math.sqrt(np.mean((2.0 * np.arccos(dots)) ** 2))))
    return best


@pytest.mark.parametrize("profile, wait_periods", [("paper", 0.0), ("default", 2.5)])
def test_a_turn_past_180_deg_is_learned_as_well_as_a_small_one(profile, wait_periods):
    # A seeded case: a random axis and mean orientation, the turn +-A with 2 A within 1 deg
    # of 180 deg and past it (the shortest rotation from the start jumps: checked), against
    # the same motion at A / 10. The DMP is linear in A along a fixed axis (e_g = -(theta -
    # theta_0) u, eq:quaterniondmp), so the big turn's error is the small one's times 10 if
    # nothing jumps; the figure: within 1.5x of it. The paper profile's goal is the
    # start (one extreme); the default profile's the hand where it waits (the phase found
    # half a period after a start: the other extreme), its first 2 periods caught up.
    rng = np.random.default_rng(29)
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    q_mean = pm.quat_normalize(rng.normal(size=4))
    amplitude = 0.5 * math.radians(rng.uniform(180.2, 181.0))
    big, small = _demo(amplitude, axis, q_mean), _demo(0.1 * amplitude, axis, q_mean)
    start = big(0.0)
    e_start = np.array([goal_error(start[:3], start[3:], *np.split(big(t), [3]))[3:]
                        for t in np.arange(0.0, PERIOD, 0.01)])
    assert np.linalg.norm(np.diff(e_start, axis=0), axis=1).max() > 6.0  # jumps by ~2 pi
    config = controller_profile(profile).dmp if profile == "default" else DMPConfig()
    err_big = _learned_error_deg(big, config, wait_periods)
    err_small = _learned_error_deg(small, config, wait_periods)
    ratio = err_big / (10.0 * err_small)
    # measured (2 A = 180.50 deg): 1.040 deg and 0.1040 deg, ratio 1.000 in both profiles;
    # with the shortest rotation (before): 33.8 deg (paper) and 19.4 deg (default) off
    assert ratio <= 1.5 / 1.25, (err_big, err_small)
    assert err_small < 0.5  # (the small one is learned: a tenth of a degree or so)
