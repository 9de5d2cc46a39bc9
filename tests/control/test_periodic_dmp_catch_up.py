"""The locked DMP catching up (``DMPConfig.catch_up_periods``, "Catching up" in
periodic_dmp_catch_up.py): it keeps the demonstration while it waits at the hand and learns the
last periods of it when the demonstration phase is found. Checked against the DMP that
learned the same periods live (a second method) and against ages and rows worked out by
hand."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.control import pose_math as pm
from drake_vic.control._periodic_dmp_fast import PeriodicDMPFastCore
from drake_vic.control.periodic_dmp_catch_up import past_cycle_lengths
from drake_vic.control.periodic_dmp_core import DMPConfig, PeriodicDMPCore

DT = 0.002
TWO_PI = 2.0 * math.pi
CENTER = np.array([0.4, 0.0, 0.2])
Q_DOWN = np.array([0.0, 1.0, 0.0, 0.0])
CORES = pytest.mark.parametrize("core_class", [PeriodicDMPFastCore, PeriodicDMPCore],
                                ids=["fast", "readable"])


def _hand(phi, rocking_deg=10.0):
    """A 5 cm loop with a second harmonic in z and a +-rocking_deg rocking about x, tool
    down."""
    p = CENTER + np.array([0.05 * math.sin(phi), 0.05 * (1.0 - math.cos(phi)),
                           0.01 * math.sin(2.0 * phi)])
    a = math.radians(rocking_deg) * math.sin(phi) / 2.0  # half angle of the rocking about x
    q = np.array([math.cos(a), math.sin(a), 0.0, 0.0])
    # Q_DOWN rotated about the base x axis: (cos a, sin a, 0, 0) * (0, 1, 0, 0)
    w0, x0, y0, z0 = q
    return np.r_[p, -x0, w0, z0, -y0]


def _run(core_class, config, psi_from, steps, T=3.0):
    """Step a DMP through ``steps`` cycles of the hand (period T) with the demonstration
    phase given (the true one) from cycle ``psi_from`` on; returns the core, its state and
    the RMS position error [m] of its output against the hand over the last period."""
    core = core_class(initial_pose=_hand(0.0), config=config, time_step=DT, initial_period=T)
    x = core.initial_state()
    omega = TWO_PI / T
    errors = []
    for n in range(steps):
        phi = omega * n * DT
        psi = math.fmod(phi, TWO_PI) if n >= psi_from else math.nan
        core.step(x, _hand(phi), 1.0, T, out=x, demonstration_phase=psi)
        errors.append(np.linalg.norm(core.pose_desired(x)[:3] - _hand(phi + omega * DT)[:3]))
    last = np.array(errors[-round(T / DT):])
    return core, x, float(np.sqrt(np.mean(last ** 2)))


@CORES
def test_catching_up_learns_what_learning_live_would_have(core_class):
    # Phase found 3 periods into the hand's loop. Caught up (2 periods replayed at once),
    # against a DMP given the phase 2 periods earlier, which learned those periods live with
    # its goal at the same pose (the loop is periodic, so the pose there is the same): the
    # forcing terms agree to what the 25 Hz interpolation and the replay's straight phase
    # leave, and over the period after, both follow the hand alike.
    T, found = 3.0, round(3 * 3.0 / DT)
    caught = DMPConfig(phase_coupling=5.0, catch_up_periods=2.0)
    live = DMPConfig(phase_coupling=5.0)
    a_core, a, a_err = _run(core_class, caught, found, found + round(T / DT))
    b_core, b, b_err = _run(core_class, live, found - round(2 * T / DT), found + round(T / DT))
    phis = np.linspace(0.0, TWO_PI, 200, endpoint=False)
    fa = np.array([a_core.forcing(a, p) for p in phis])
    fb = np.array([b_core.forcing(b, p) for p in phis])
    # f is ~ alpha beta x the pose (576 x 5 cm = 29 on position): 0.2 % of its range
    # (measured 0.008 %)
    scale = np.ptp(fb, axis=0)
    assert np.all(np.abs(fa - fb).max(axis=0) < 0.002 * scale + 1e-3), (
        np.abs(fa - fb).max(axis=0), scale)
    # measured: both 2.9 mm (the kernels' smoothing and the forgetting's lag)
    assert a_err == pytest.approx(b_err, abs=0.5e-3), (a_err, b_err)
    assert a_err < 5e-3


@CORES
def test_without_catching_up_the_first_period_after_the_phase_is_not_yet_learned(core_class):
    # the same demonstration, the phase found 3 periods in: over the first period after it
    # the DMP that caught up follows the hand as it will later (measured 2.9 mm RMS), the
    # one that did not is still learning its first period (9.2 mm: it starts from the hand
    # at rest and learns the loop as it goes)
    T, found = 3.0, round(3 * 3.0 / DT)
    _, x, caught = _run(core_class, DMPConfig(phase_coupling=5.0, catch_up_periods=2.0),
                        found, found + round(T / DT))  # fmt: skip
    _, y, fresh = _run(core_class, DMPConfig(phase_coupling=5.0), found, found + round(T / DT))
    assert caught < 0.5 * fresh, (caught, fresh)


@CORES
def test_after_catching_up_the_dmp_runs_on_from_the_demonstration(core_class):
    # on the cycle the phase is found: the phase is psi (advanced by that cycle), the pose
    # the filter's, the twist the filter's; learned_periods counts the replay (two periods,
    # to one control cycle), replayed_phase holds it, and the buffer is emptied
    T, found = 3.0, round(3 * 3.0 / DT)
    core, x, _ = _run(core_class, DMPConfig(phase_coupling=5.0, catch_up_periods=2.0),
                      found, found + 1)  # fmt: skip
    L = core.layout
    omega = TWO_PI / T
    psi = math.fmod(omega * found * DT, TWO_PI)
    # after the cycle the phase has advanced by dphi/dt dt from psi (lock error 0)
    assert core.phase(x) == pytest.approx(psi + omega * DT, abs=1e-9)
    assert x[L.buffer_count] == 0.0
    # two periods replayed from the kept sample at or before their start (so up to one
    # sample spacing, 0.04 s, more), less the control cycle that found the phase (it learns
    # its own sample live); the past cycles' lengths are read from the buffer (to a fraction
    # of the spacing: 0.01 s of 3 s is 0.02 rad)
    replayed = x[L.replayed_phase]
    assert 2.0 * TWO_PI - omega * DT - 0.02 <= replayed <= 2.0 * TWO_PI + omega * 0.04 + 0.02
    assert core.learned_periods(x) == pytest.approx((replayed + omega * DT) / TWO_PI, abs=1e-12)
    # the output moves with the hand (10.5 cm/s), within the filter's lag (~30 ms: 3 mm)
    hand_now = _hand(omega * (found + 1) * DT)
    assert np.linalg.norm(core.pose_desired(x)[:3] - hand_now[:3]) < 5e-3
    v_hand = 0.05 * omega  # the loop's speed at phase 0 is its radius x omega (z: 2 x 1 cm)
    assert np.linalg.norm(core.twist_desired(x)[:3]) == pytest.approx(
        math.hypot(v_hand, 0.02 * omega), rel=0.1)


def test_the_buffer_rows_and_ages_by_hand():
    # dt 2 ms, one sample every 0.04 s (20 cycles), a 0.2 s window: ceil(0.2 / 0.04) + 1 = 6
    # rows. The waiting DMP keeps a sample on its cycles 0, 20, 40, ...; after 130 cycles it
    # kept 7 (0 .. 120), the ring holds the last 6 (20 .. 120), the newest 10 cycles ago
    cfg = DMPConfig(phase_coupling=5.0, catch_up_periods=1.0, catch_up_window=0.2,
                    catch_up_sample_time=0.04)  # fmt: skip
    core = PeriodicDMPCore(initial_pose=_hand(0.0), config=cfg, time_step=DT, initial_period=3.0)
    assert core.catch_up_decimation == 20 and core.catch_up_rows == 6
    x = core.initial_state()
    L = core.layout
    kept = {}
    for n in range(130):
        core.step(x, _hand(0.01 * n), 1.0, 3.0, out=x, demonstration_phase=math.nan)
        if n % 20 == 0:
            kept[n] = x[L.span("filter_position", "filter_angular_velocity")].copy()
    assert x[L.buffer_count] == 7.0
    samples, ages = core.buffered_demonstration(x)
    np.testing.assert_array_equal(samples, np.array([kept[n] for n in range(20, 121, 20)]))
    # ages at the end of the next cycle (cycle 130): 130 - 120 = 10 cycles, then + 20 each
    np.testing.assert_allclose(ages, DT * np.array([110, 90, 70, 50, 30, 10]), atol=1e-15)


def _catching_up(core_class, T):
    """A locked DMP that catches up two periods (period T), its layout, initial state and
    ``Omega``."""
    core = core_class(initial_pose=_hand(0.0),
                      config=DMPConfig(phase_coupling=5.0, catch_up_periods=2.0),
                      time_step=DT, initial_period=T)  # fmt: skip
    return core, core.layout, core.initial_state(), TWO_PI / T


@CORES
def test_a_phase_caught_up_and_lost_before_a_period_learned_live_is_forgotten(core_class):
    # the phase found 3 periods in for 0.5 s (the approach looked periodic for a moment),
    # then lost: the catch-up is forgotten like a part of a period (weights 0, P(0),
    # learned 0) and the DMP waits at the hand again, keeping a new buffer; a phase then
    # kept is caught up again
    T, found = 3.0, round(3 * 3.0 / DT)
    core, L, x, omega = _catching_up(core_class, T)
    for n in range(found + 250 + 1000):
        phi = omega * n * DT
        given = found <= n < found + 250
        core.step(x, _hand(phi), 1.0, T, out=x,
                  demonstration_phase=math.fmod(phi, TWO_PI) if given else math.nan)
        if n == found:
            assert core.learned_periods(x) > 1.9
    assert not x[L.weights].any() and core.learned_periods(x) == 0.0
    assert x[L.replayed_phase] == 0.0
    assert np.all(x[L.covariance] == DMPConfig().initial_covariance)
    assert x[L.buffer_count] == pytest.approx(1000 / 20, abs=1)  # buffering again
    hand = _hand(omega * (found + 1249) * DT)
    assert np.linalg.norm(core.pose_desired(x)[:3] - hand[:3]) < 5e-3


def test_fast_path_agrees_with_the_readable_core_through_a_catch_up_and_a_loss():
    cfg = DMPConfig(phase_coupling=5.0, catch_up_periods=1.5)
    fast = PeriodicDMPFastCore(initial_pose=_hand(0.0), config=cfg, initial_period=3.0)
    readable = PeriodicDMPCore(initial_pose=_hand(0.0), config=cfg, initial_period=3.0)
    x, y = fast.initial_state(), readable.initial_state()
    omega = TWO_PI / 2.8
    given = np.zeros(9000, bool)
    given[4000:4200] = given[6500:] = True  # found and lost (forgotten), found again
    for n in range(9000):
        psi = math.fmod(omega * n * DT + 0.4, TWO_PI) if given[n] else math.nan
        pose = _hand(omega * n * DT)
        fast.step(x, pose, 1.0, 2.9, out=x, demonstration_phase=psi)
        readable.step(y, pose, 1.0, 2.9, out=y, demonstration_phase=psi)
    assert fast.learned_periods(x) > 1.5
    np.testing.assert_allclose(x, y, rtol=0, atol=1e-10)


def test_catching_up_off_leaves_the_state_as_it_was():
    # the option off (the default, and the paper's DMP), or the phase not locked (the DMP
    # does not wait, so it has nothing to catch up: the option is not read): no buffer
    for cfg in (DMPConfig(phase_coupling=5.0), DMPConfig(catch_up_periods=2.0)):
        core = PeriodicDMPCore(initial_pose=_hand(0.0), config=cfg)
        assert not core.catches_up
        assert "demonstration_buffer" not in core.layout
        assert core.layout.names[-1] == "integration_goal_product"


@pytest.mark.parametrize("changes, match", [
    (dict(catch_up_periods=-1.0, phase_coupling=5.0), "catch_up_periods"),
    (dict(catch_up_periods=1.0, phase_coupling=5.0, catch_up_window=0.0), "catch_up_window"),
    (dict(catch_up_periods=1.0, phase_coupling=5.0, catch_up_sample_time=-0.1),
     "catch_up_sample_time"),
    (dict(catch_up_periods=1.0, phase_coupling=5.0, catch_up_window=1.0,
          catch_up_sample_time=2.0), "catch_up_sample_time = 2.0: expected at most"),
])
def test_config_errors_name_the_field(changes, match):
    with pytest.raises(ConfigError, match=match):
        DMPConfig(**changes).validate()


def _cycles(lengths, spacing, harmonic=0.3):
    """Samples (oldest first, every ``spacing`` s) of a 2-D loop whose cycles last
    ``lengths`` s (oldest first), the phase linear in time within each, ending at a cycle's
    end; a second harmonic makes the loop unlike a circle."""
    ends = np.cumsum(lengths)
    # back from the last cycle's end, so that the newest sample is that end exactly
    t = np.sort(ends[-1] - np.arange(0.0, ends[-1] + 1e-9, spacing))
    starts = np.concatenate(([0.0], ends[:-1]))
    k = np.clip(np.searchsorted(ends, t, side="left"), 0, len(lengths) - 1)
    phi = TWO_PI * (k + (t - starts[k]) / np.asarray(lengths)[k])
    return np.column_stack((np.sin(phi) + harmonic * np.sin(2.0 * phi), np.cos(phi)))


def test_past_cycle_lengths_read_each_cycle_as_it_was_made():
    # cycles of 2.1, 1.86, 2.06 s (a person's: -11 % and +11 % from one to the next),
    # sampled at 25 Hz, newest first. The segment before a cycle's end is compared with the
    # cycle before, played at another speed, so the least-squares lag leans towards the
    # segment's middle: by ~ segment / 2 x the relative difference of the two cycles'
    # lengths (0.25 s x 11 % = 0.014 s; measured 0.016 and 0.020 s, and 0.008 s for the 5 %
    # step): within 0.025 s, where the guess (2.0 s) is 0.06-0.14 s off
    lengths = [2.0, 2.1, 1.86, 2.06]
    features = _cycles(lengths, 0.04)
    read = past_cycle_lengths(features, 0.04, 2.0, 3)
    assert len(read) == 3
    np.testing.assert_allclose(read, [2.06, 1.86, 2.1], atol=0.025)


def test_past_cycle_lengths_stop_where_the_samples_run_out_and_fall_back_at_a_rest():
    features = _cycles([2.0, 2.0], 0.04)
    # two cycles of samples: the second one's search (back to 1.25 periods before its
    # segment) needs more: one length
    assert len(past_cycle_lengths(features, 0.04, 2.0, 2)) == 1
    # a motion at rest: no lag is better than another, so each cycle is the period
    still = np.zeros((400, 2))
    assert past_cycle_lengths(still, 0.04, 2.0, 2) == [2.0, 2.0]


@pytest.mark.parametrize("rocking_deg, found_periods", [(10.0, 3.0), (91.0, 3.25)],
                         ids=["small", "past_180"])
def test_the_batch_replay_is_the_cycle_by_cycle_replay(rocking_deg, found_periods):
    # the replay with zeta = 1 is done at once (the RLS is linear in 1 / P and w / P); the
    # readable cycle-by-cycle replay on the same buffer gives the same weights and
    # covariances (to rounding: 1e-9 relative). past_180: the phase is found with the hand at
    # one extreme of a +-91 deg rocking (the goal there), so the replayed samples turn
    # about 181 deg from the goal: both replays keep f_d's log continuous (anchored at the
    # newest sample, in time order, each their own way) and end at the same last product
    T, found = 2.7, round(found_periods * 2.7 / DT)
    core, L, x, omega = _catching_up(PeriodicDMPCore, T)
    for n in range(found):
        core.step(x, _hand(omega * n * DT + 0.1 * math.sin(0.7 * n * DT), rocking_deg), 1.0,
                  T, out=x, demonstration_phase=math.nan)
    # the branch this case is for: the shortest rotation from the goal jumps (by ~2 pi)
    g_p, g = x[L.goal_position], x[L.goal_quaternion]
    shortest = np.array([pm.pose_error(np.r_[g_p, g], row[:7])[3:]
                         for row in core.buffered_demonstration(x)[0]])
    jumps = np.linalg.norm(np.diff(shortest, axis=0), axis=1).max() > 1.5
    assert jumps == (rocking_deg > 90.0)
    # a DMP that learned something already (weights and covariances not at their start)
    rng = np.random.default_rng(1)
    x[L.weights] = rng.normal(size=x[L.weights].shape)
    x[L.covariance] = rng.uniform(0.2, 1.0, size=x[L.covariance].shape)
    # every third buffered quaternion in the other hemisphere (q and -q are one rotation):
    # the interpolation and the goal error take the sign of the pair as they must
    buffer = L.view(x, "demonstration_buffer")
    buffer[::3, 3:7] *= -1.0
    batch, loop = x.copy(), x.copy()
    psi = 1.3
    core.catch_up(batch, 1.0, psi)
    samples, ages = core.buffered_demonstration(loop)
    now = loop[L.span("filter_position", "filter_angular_velocity")]
    samples, ages = np.vstack((samples, now)), np.append(ages, DT)
    phases = core.replay_phases(samples, ages, omega, psi)
    first = max(0, int(np.searchsorted(phases, phases[-1] - 2.0 * TWO_PI, side="right")) - 1)
    w, P = L.view(loop, "weights"), L.view(loop, "covariance")
    core._replay(w, P, samples[first:], ages[first:], phases[first:], omega,
                 loop[L.goal_position], loop[L.goal_quaternion], 1.0,
                 L.view(loop, "learning_goal_product"))
    np.testing.assert_allclose(batch[L.weights], loop[L.weights], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(batch[L.learning_goal_product], loop[L.learning_goal_product],
                               rtol=0, atol=1e-12)
    np.testing.assert_allclose(batch[L.covariance], loop[L.covariance], rtol=1e-9, atol=1e-15)


def _jittered_phase(lengths):
    """The hand's phase [rad] as a function of time for cycles of ``lengths`` s, linear in
    time within each cycle (a person's cycles of different lengths)."""
    ends = np.cumsum(lengths)
    starts = ends - np.asarray(lengths)

    def phase(t):
        k = min(int(np.searchsorted(ends, t, side="right")), len(lengths) - 1)
        return TWO_PI * (k + (t - starts[k]) / lengths[k])
    return phase


def _run_jittered(core_class, config, phase, psi_from, steps, T):
    core = core_class(initial_pose=_hand(0.0), config=config, time_step=DT, initial_period=T)
    x = core.initial_state()
    errors = []
    for n in range(steps):
        phi = phase(n * DT)
        psi = math.fmod(phi, TWO_PI) if n >= psi_from else math.nan
        core.step(x, _hand(phi), 1.0, T, out=x, demonstration_phase=psi)
        errors.append(np.linalg.norm(core.pose_desired(x)[:3] - _hand(phase((n + 1) * DT))[:3]))
    last = np.array(errors[-round(T / DT):])
    return float(np.sqrt(np.mean(last ** 2)))


@CORES
def test_catching_up_a_persons_uneven_cycles_learns_them_at_their_own_phase(core_class,
                                                                           monkeypatch):
    # cycles of 3.0, 2.6, 3.3, 2.9 s (13 % apart from one to the next), the phase found at
    # the end of the third, then the fourth. The DMP that caught up the two cycles before
    # (each read at its own length) follows the hand over the fourth at least as well as
    # the one that learned from the first cycle's end live at the hand's phase (measured
    # 1.7 mm against 3.7 mm); replayed at one period for both (the period input, 2.95 s:
    # past_cycle_lengths finding nothing), twice as far off (7.5 mm)
    lengths = [3.0, 2.6, 3.3, 2.9, 3.0]
    phase = _jittered_phase(lengths)
    found = round(sum(lengths[:3]) / DT)
    steps = round(sum(lengths[:4]) / DT)
    config = DMPConfig(phase_coupling=5.0, catch_up_periods=2.0)
    caught = _run_jittered(core_class, config, phase, found, steps, 2.95)
    live = _run_jittered(core_class, DMPConfig(phase_coupling=5.0), phase,
                         round(lengths[0] / DT), steps, 2.95)  # fmt: skip
    assert caught <= live + 0.5e-3 and caught < 5e-3, (caught, live)
    import drake_vic.control.periodic_dmp_catch_up as dmp_catch_up

    monkeypatch.setattr(dmp_catch_up, "past_cycle_lengths", lambda *args, **kwargs: [])
    one_period = _run_jittered(core_class, config, phase, found, steps, 2.95)
    assert one_period > 2.0 * caught, (one_period, caught)


@CORES
def test_a_wait_after_a_start_keeps_only_its_own_samples(core_class):
    # The phase found at cycle 5, when the wait's buffer holds one row (kept at cycle 0,
    # the next due at cycle 20), learned for 0.3 s, then lost: the new wait's buffer starts
    # empty, so after its first cycle it holds one row, the filter as it is then (a row of
    # the old wait, 0.3 s before, would be read as continuous with the new ones).
    T = 2.0
    core = core_class(initial_pose=_hand(0.0), initial_period=T, time_step=DT,
                      config=DMPConfig(phase_coupling=5.0, catch_up_periods=2.0))
    L, x, omega = core.layout, core.initial_state(), TWO_PI / T
    for n in range(151):
        psi = math.fmod(omega * n * DT, TWO_PI) if 5 <= n < 150 else math.nan
        core.step(x, _hand(omega * n * DT), 1.0, T, out=x, demonstration_phase=psi)
        if n == 4:
            assert x[L.buffer_count] == 1.0
    assert x[L.buffer_count] == 1.0
    samples, ages = core.buffered_demonstration(x)
    np.testing.assert_array_equal(samples[0], x[L.span("filter_position",
                                                       "filter_angular_velocity")])
    assert ages.tolist() == [pytest.approx(DT, rel=1e-12)]
