"""Properties of the AFO bank and period selector (paper eq:oscillator, eq:period,
eq:periodselector, eq:sigmoid), each checked against a value worked out by hand."""

import dataclasses
import itertools
import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError, load_config
from drake_vic.control._afo_fast import AFOFastCore
from drake_vic.control.afo import AFO
from drake_vic.control.afo_core import (
    AFOConfig,
    AFOCore,
    FundamentalSelector,
    OmegaReadout,
    PaperSelector,
    WindowReadout,
    channel_weights,
    select_period,
    variance_sigmoid,
)
from drake_vic.control.fast_paths import fast_paths
from drake_vic.control.fundamental_period import window_periods

DT = 0.002


def _readout(name, **fields):
    """The paper's selector on the readout ``name`` ("omega": eq:period, or "window")."""
    return PaperSelector(readout=OmegaReadout() if name == "omega" else WindowReadout(**fields))


def _demonstration(duration, period, amplitude, offset=0.4, noise=5e-4, seed=0,
                   moving_channel=0):
    """Poses, shape (n, 7): one position channel ``offset + A sin(2 pi t / T)``, the other
    two constant, all three with white noise of std ``noise`` [m]; a constant orientation
    (tool pointing down, q_w ~ 0) with a little noise, renormalised."""
    rng = np.random.default_rng(seed)
    n = round(duration / DT)
    t = np.arange(n) * DT
    poses = np.empty((n, 7))
    poses[:, :3] = (0.5, 0.1, 0.3)
    poses[:, moving_channel] = offset + amplitude * np.sin(2 * math.pi * t / period)
    poses[:, :3] += noise * rng.normal(size=(n, 3))
    q = np.array([0.0, 1.0, 0.0, 0.0]) + 1e-4 * rng.normal(size=(n, 4))
    poses[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return t, poses


def _run(core, poses, zeta=1.0, every=50):
    """Step the core over ``poses``; return T_d and the winning channel every ``every``."""
    x = core.initial_state()
    t_d, winner = [], []
    for k in range(len(poses)):
        core.update(x, poses[k], zeta)
        if k % every == every - 1:
            td, i, _ = core.select(x)
            t_d.append(td)
            winner.append(i)
    return x, np.array(t_d), np.array(winner)


def _settling_time(t_d, true_period, every, tol=0.02):
    """First sample time after which T_d stays within ``tol`` of the true period."""
    ok = np.abs(t_d - true_period) <= tol * true_period
    bad = np.flatnonzero(~ok)
    first = 0 if bad.size == 0 else bad[-1] + 1
    return None if first >= len(t_d) else (first + 1) * every * DT


@pytest.mark.parametrize(
    "normalize, period, amplitude, settle_by",
    [
        # the paper's law: 5 cm, T = 4 s settles within 2 % in about 9 s (measured)
        (False, 4.0, 0.05, 15.0),
        # amplitude-normalised coupling: 1 cm at T = 2.5 s (the paper's law does not
        # settle in 60 s there) settles in about 6 s (measured)
        (True, 2.5, 0.01, 15.0),
    ],
)
def test_period_converges_on_offset_noisy_sinusoid(normalize, period, amplitude, settle_by):
    core = AFOCore(AFOConfig(normalize_coupling=normalize), DT)
    _, poses = _demonstration(30.0, period, amplitude)
    every = 50
    _, t_d, winner = _run(core, poses, every=every)
    settle = _settling_time(t_d, period, every)
    assert settle is not None and settle <= settle_by, settle
    # from then on T_d is within 2 % and comes from the moving channel p_x
    tail = t_d[int(settle_by / (every * DT)) :]
    assert np.max(np.abs(tail - period)) <= 0.02 * period
    assert np.all(winner[int(settle_by / (every * DT)) :] == 0)


def test_zeta_zero_freezes_everything_but_the_phase():
    core = AFOCore(AFOConfig(), DT)
    _, poses = _demonstration(8.0, 4.0, 0.05)
    x = core.initial_state()
    for k in range(1000):  # 2 s of learning first, so the state is not trivial
        core.update(x, poses[k], 1.0)
    before = x.copy()
    steps = len(poses) - 1000
    for k in range(1000, len(poses)):
        core.update(x, poses[k], 0.0)
    frozen = np.ones(core.layout.size, dtype=bool)
    frozen[core.layout.phi] = False
    frozen[core.layout.q_ref] = False
    np.testing.assert_array_equal(x[frozen], before[frozen])
    assert not np.array_equal(x[core.layout.q_ref], before[core.layout.q_ref])  # the input did change
    # the phase runs free at the frozen omega: phi = phi0 + n omega dt (mod 2 pi)
    expected_phi = np.mod(before[core.layout.phi] + steps * DT * before[core.layout.omega], 2 * math.pi)
    np.testing.assert_allclose(x[core.layout.phi], expected_phi, atol=1e-9)
    assert core.select(x)[0] == core.select(before)[0]


def test_noise_only_channel_does_not_win():
    # p_x moves (T = 2.5 s, 5 cm); p_z carries only 0.5 mm noise, p_y is still (noise too).
    period, noise = 2.5, 5e-4
    core = AFOCore(AFOConfig(), DT)
    _, poses = _demonstration(20.0, period, 0.05, noise=noise)
    x, t_d, winner = _run(core, poses)
    periods = core.periods(x)
    # the noise channels' oscillators sit at longer periods than the motion's, so the raw
    # argmax of T_i would pick one of them: the weighting is what must reject it
    assert max(periods[1], periods[2]) > 1.2 * period
    assert winner[-1] == 0
    assert abs(t_d[-1] - period) <= 0.02 * period
    # weight by hand: lbar_z = S(noise^2) with S of eq:sigmoid, lbar_x = S(A^2/2) = 1
    cfg = AFOConfig()
    expected = 1.0 / (1.0 + math.exp(-cfg.sigmoid_steepness * (noise**2 - cfg.sigmoid_threshold)))
    weights = core.select(x)[2]
    assert weights[0] == 1.0
    np.testing.assert_allclose(weights[2], expected, rtol=0.15)
    assert weights[2] < 0.02


def test_bounds_hold_and_are_reached():
    # x: 0.5 m amplitude at T = 1 s (omega 6.3 > pi) around 0.8 m; y: fast small motion.
    cfg = AFOConfig()
    core = AFOCore(cfg, DT)
    n = 5000
    t = np.arange(n) * DT
    poses = np.zeros((n, 7))
    poses[:, 0] = 0.8 + 0.5 * np.sin(2 * math.pi * t / 1.0)
    poses[:, 1] = 0.1 * np.sin(2 * math.pi * t / 0.5)
    poses[:, 3] = 1.0
    x = core.initial_state()
    omega_max_seen, amp_seen = 0.0, 0.0
    for k in range(n):
        core.update(x, poses[k], 1.0)
        omega = x[core.layout.omega]
        assert np.all(omega >= cfg.omega_min) and np.all(omega <= cfg.omega_max)
        assert np.all(np.abs(x[core.layout.alpha]) <= cfg.amplitude_bound)
        assert np.all(np.abs(x[core.layout.beta]) <= cfg.amplitude_bound)
        omega_max_seen = max(omega_max_seen, omega.max())
        amp_seen = max(amp_seen, np.abs(x[core.layout.alpha]).max(), np.abs(x[core.layout.beta]).max())
    assert omega_max_seen == cfg.omega_max  # the clip was active
    assert amp_seen == cfg.amplitude_bound
    assert x[core.layout.alpha0][0] > 0.6  # the DC term is not clipped to 0.3


def test_quaternion_sign_flips_are_invisible():
    core = AFOCore(AFOConfig(), DT)
    _, poses = _demonstration(2.0, 4.0, 0.05)
    flipped = poses.copy()
    flipped[1::2, 3:] *= -1.0  # the same rotations, every other sample with the other sign
    x_a, x_b = core.initial_state(), core.initial_state()
    for k in range(len(poses)):
        core.update(x_a, poses[k], 1.0)
        core.update(x_b, flipped[k], 1.0)
    np.testing.assert_array_equal(x_a, x_b)


def test_nan_input_holds_state():
    core = AFOCore(AFOConfig(), DT)
    _, poses = _demonstration(1.0, 4.0, 0.05)
    x = core.initial_state()
    for k in range(len(poses)):
        core.update(x, poses[k], 1.0)
    before = x.copy()
    bad = poses[-1].copy()
    bad[4] = math.nan
    core.update(x, bad, 1.0)
    core.update(x, poses[-1], math.nan)
    np.testing.assert_array_equal(x, before)


def test_selector_guard_skips_unfitted_channel():
    cfg = AFOConfig()
    periods = np.array([4.0, 8.0, 3.0, 2.0, 2.0, 2.0, 2.0])
    variances = np.array([1e-3, 1e-3, 1e-3, 0.0, 0.0, 0.0, 0.0])
    # channel 1 still has a mean squared AFO error of half its variance: not fitted
    residuals = np.array([1e-5, 5e-4, 1e-5, 0.0, 0.0, 0.0, 0.0])
    # paper rule: weights are S(1e-3) = 1 for 0..2, S(0) / S(1e-3) = 1/(1 + e^5) for 3..6
    t_d, k, w = select_period(periods, variances, residuals, cfg)
    assert (t_d, k) == (8.0, 1)
    np.testing.assert_allclose(w[3:], 1.0 / (1.0 + math.exp(5.0)), rtol=1e-12)
    cfg.selector_guard = True
    t_d, k, _ = select_period(periods, variances, residuals, cfg)
    assert (t_d, k) == (4.0, 0)
    # if no channel fits, the guard falls back to the paper's rule
    t_d, k, _ = select_period(periods, variances, np.ones(7), cfg)
    assert (t_d, k) == (8.0, 1)
    # a still channel (weight 1/(1 + e^5) < 0.5) that "fits" its noise does not count as
    # a fit: channels 0..2 unfitted, 3 fitted but still -> the paper's rule again
    residuals = np.array([1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0])
    t_d, k, _ = select_period(periods, variances, residuals, cfg)
    assert (t_d, k) == (8.0, 1)


def test_coupling_limit_bounds_the_phase_and_frequency_step():
    # one step from phi = pi/2 (sin = 1, cos = 0), alpha = beta = alpha0 = 0, omega = 1.5,
    # with the sample l = 1 on every channel: e = 1, a e = 50 >> omega, so the coupling
    # rate is the bound 0.05 * 1.5 = 0.075 rad/s^2 (the paper's law would use 50)
    cfg = AFOConfig(coupling_limit=0.05)
    core = AFOCore(cfg, DT)
    x = core.initial_state()
    x[core.layout.started] = 1.0
    x[core.layout.phi] = math.pi / 2
    x[core.layout.omega] = 1.5
    pose = np.array([1.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0])
    core.update(x, pose, 0.5)
    rate = 0.5 * 0.05 * 1.5  # zeta x bound
    np.testing.assert_allclose(x[core.layout.phi][:3], math.pi / 2 + 1.5 * DT - rate * DT, rtol=1e-12)
    np.testing.assert_allclose(x[core.layout.omega][:3], 1.5 - rate * DT, rtol=1e-12)
    # the same step without the option: rate zeta a e = 25
    core = AFOCore(AFOConfig(), DT)
    y = core.initial_state()
    y[core.layout.started] = 1.0
    y[core.layout.phi] = math.pi / 2
    y[core.layout.omega] = 1.5
    core.update(y, pose, 0.5)
    np.testing.assert_allclose(y[core.layout.omega][:3], 1.5 - 25.0 * DT, rtol=1e-12)


def _teaching(duration=22.0, period=4.0, seed=0):
    """A teaching session like the edge scenario's, built by hand: 0-2 s standstill; 2-5 s
    a smooth (half-cosine) approach step of (0.2, 0.2, 0.07) m; from 5 s a +-6 cm motion
    along y of period ``period`` distorted like stick-slip at the turnarounds (a clipped
    sinusoid, flat for ~1/5 of each half period, plus a 2nd harmonic); 0.1 mm position
    noise and a still, slightly noisy orientation; zeta = 1 until 15 s, then a linear
    ramp to 0 at 20 s."""
    rng = np.random.default_rng(seed)
    n = round(duration / DT)
    t = np.arange(n) * DT
    s = np.clip((t - 2.0) / 3.0, 0.0, 1.0)
    blend = 0.5 - 0.5 * np.cos(math.pi * s)
    poses = np.empty((n, 7))
    poses[:, :3] = np.array([0.38, -0.18, 0.88]) + blend[:, None] * np.array([0.2, 0.2, 0.07])
    ph = 2 * math.pi * np.clip(t - 5.0, 0.0, None) / period
    poses[:, 1] += 0.06 * (np.clip(1.3 * np.sin(ph), -1.0, 1.0) + 0.1 * np.sin(2 * ph))
    poses[:, :3] += 1e-4 * rng.normal(size=(n, 3))
    q = np.array([0.0, 1.0, 0.0, 0.0]) + 1e-4 * rng.normal(size=(n, 4))
    poses[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    zeta = np.clip((20.0 - t) / 5.0, 0.0, 1.0)
    return t, poses, zeta


def _run_teaching(cfg, every=250, period=4.0, seed=0):
    t, poses, zeta = _teaching(period=period, seed=seed)
    core = AFOCore(cfg, DT)
    x = core.initial_state()
    times, t_d, winner, omega_y = [], [], [], []
    for k in range(len(t)):
        core.update(x, poses[k], zeta[k])
        if k % every == every - 1:
            td, i, _ = core.select(x)
            times.append(t[k])
            t_d.append(td)
            winner.append(i)
            omega_y.append(x[core.layout.omega][1])
    return np.array(times), np.array(t_d), np.array(winner), np.array(omega_y)


def test_approach_step_stalls_the_paper_oscillator():
    # The approach step leaves alpha0 (eta = 1/s) several cm behind: a lasting error
    # with a |e| > omega stalls the phase (dphi/dt = omega - a e sin(phi) = 0) and omega
    # then decays onto omega_min. Seen in the closed loop (edge scenario), where p_y
    # then ended at ~T/2; this is what the options below are for.
    tuned = dict(selector_guard=True, normalize_coupling=True)
    for cfg in (AFOConfig(), AFOConfig(**tuned)):
        times, _, _, omega_y = _run_teaching(cfg)
        approach = (times > 4.0) & (times < 8.0)
        assert omega_y[approach].min() == cfg.omega_min


ROBUST = dict(coupling_limit=0.3, alpha0_period_mean=True)


@pytest.mark.parametrize(
    "options, period, seed",
    [
        # the tuned profile with the two options, at the edge scenario's period
        (dict(selector_guard=True, normalize_coupling=True, **ROBUST), 4.0, 0),
        (dict(selector_guard=True, normalize_coupling=True, **ROBUST), 3.0, 1),
        # the paper's law with only the two options
        (ROBUST, 5.5, 2),
    ],
)
def test_teaching_after_approach_step_is_estimated_before_zeta_freezes(options, period, seed):
    # zeta < 0.1 from 19.5 s: from then on T_d must be within 3 % and come from p_y
    times, t_d, winner, _ = _run_teaching(AFOConfig(**options), period=period, seed=seed)
    frozen = times >= 19.5
    assert np.max(np.abs(t_d[frozen] - period)) <= 0.03 * period, t_d[frozen]
    assert np.all(winner[frozen] == 1)


def test_alpha0_period_mean_is_the_mean_over_one_period():
    # omega held at 2 pi / 4 (a tiny coupling), 25 Hz window samples: alpha0 is the mean
    # of the last round(4 s x 25 Hz) = 100 window samples, i.e. exactly the offset for a
    # sinusoid of period 4 s, and the plain mean of those samples after a step
    cfg = AFOConfig(alpha0_period_mean=True, a=1e-9)
    core = AFOCore(cfg, DT)
    assert core.decimation == 20
    x = core.initial_state()
    x[core.layout.omega] = 2 * math.pi / 4.0
    n = 3000  # 6 s: 150 window samples
    t = np.arange(n) * DT
    poses = np.tile([0.5, 0.1, 0.3, 1.0, 0.0, 0.0, 0.0], (n, 1))
    poses[:, 0] = 0.4 + 0.05 * np.sin(2 * math.pi * t / 4.0)
    poses[:, 1] = np.where(t < 4.5, 0.1, 0.3)  # a step at 4.5 s
    for k in range(n):
        core.update(x, poses[k], 1.0)
    np.testing.assert_allclose(x[core.layout.alpha0][0], 0.4, atol=1e-12)
    # the window samples are the poses at k = 0, 20, 40, ...; the last 100 of them
    samples = poses[::20][-100:, 1]
    np.testing.assert_allclose(x[core.layout.alpha0][1], samples.mean(), rtol=1e-12)
    assert 0.1 < x[core.layout.alpha0][1] < 0.3
    np.testing.assert_allclose(x[core.layout.alpha0][2], 0.3, rtol=1e-12)  # constant channel


def test_sigmoid_defaults_separate_motion_from_noise():
    cfg = AFOConfig()
    s = variance_sigmoid(np.array([0.01**2 / 2, 5e-4**2]), cfg.sigmoid_steepness,
                         cfg.sigmoid_threshold)
    assert s[0] > 0.999  # 1 cm amplitude: variance A^2 / 2
    assert s[1] < 0.01  # 0.5 mm noise std


@pytest.mark.parametrize(
    "field, value",
    [
        ("a", -1.0),
        ("eta", 0.0),
        ("omega_min", 0.0),
        ("omega_max", 0.5),
        ("amplitude_bound", -0.3),
        ("initial_omega", 5.0),
        ("sigmoid_steepness", 0.0),
        ("sigmoid_threshold", -1.0),
        ("variance_window", 0.0),
        ("variance_sample_rate", math.inf),
        ("normalize_min_amplitude", 0.0),
        ("guard_max_residual_ratio", -1.0),
        ("coupling_limit", -0.1),
        ("selector", "fundamental"),
        ("selector", PaperSelector(readout="window")),
        ("threshold", 1.5),
        ("min_overlap", 0.0),
        ("tolerance", 0.0),
        ("time_constant", -0.3),
        ("time_constant", 0.0),
        ("detection_periods", 1.0),
        ("period_window", 5.0),
    ],
)
def test_config_errors_name_the_field(field, value):
    cfg = AFOConfig(selector=FundamentalSelector())
    if hasattr(cfg.selector.readout, field):
        setattr(cfg.selector.readout, field, value)
    elif hasattr(cfg.selector, field) and field != "readout":
        setattr(cfg.selector, field, value)
    else:
        setattr(cfg, field, value)
    field = "readout" if isinstance(value, PaperSelector) else field
    with pytest.raises(ConfigError, match=rf"\b{field}\b"):
        cfg.validate()
    with pytest.raises(ValueError, match=rf"\b{field}\b"):
        AFO(config=cfg)


def test_config_loads_from_yaml():
    cfg = load_config(AFOConfig, data="a: 20.0\nnormalize_coupling: true\n"
                      "selector: !PaperSelector {readout: !WindowReadout {threshold: 0.1}}\n"
                      "coupling_limit: 0.3\nalpha0_period_mean: true\n")
    assert cfg.a == 20.0 and cfg.normalize_coupling and cfg.eta == 1.0
    assert cfg.coupling_limit == 0.3 and cfg.alpha0_period_mean
    assert cfg.selector == PaperSelector(readout=WindowReadout(threshold=0.1))
    assert load_config(AFOConfig, data="a: 20.0\n").selector == PaperSelector()  # untagged
    cfg = load_config(AFOConfig, data="selector: !FundamentalSelector {span_growth: 1.0}\n")
    assert cfg.selector == FundamentalSelector(span_growth=1.0)
    with pytest.raises(ConfigError, match="span_growth"):
        load_config(AFOConfig, data="selector: !FundamentalSelector {span_growth: 2.0}\n")
    with pytest.raises(ConfigError, match=r"\beta\b"):
        load_config(AFOConfig, data="eta: -2.0\n")


def test_leaf_system_matches_core_stepped_by_hand():
    from pydrake.systems.analysis import Simulator

    dut = AFO(time_step=DT)
    assert dut.get_input_port(0).get_name() == "pose_measured"
    sizes = {"pose_measured": 7, "learning_factor": 1}
    for name, size in sizes.items():
        assert dut.GetInputPort(name).size() == size
    outputs = {"period": 1, "periods": 7, "omegas": 7, "channel_weights": 7,
               "selected_channel": 1}
    for name, size in outputs.items():
        assert dut.GetOutputPort(name).size() == size
    context = dut.CreateDefaultContext()
    simulator = Simulator(dut, context)
    core = AFOCore(AFOConfig(), DT)
    x = core.initial_state()
    # before the first step the outputs already hold the selection of the initial state
    t_d, k, w = core.select(x)
    assert dut.GetOutputPort("period").Eval(context)[0] == t_d
    assert dut.GetOutputPort("selected_channel").Eval(context)[0] == k
    np.testing.assert_array_equal(dut.GetOutputPort("channel_weights").Eval(context), w)
    _, poses = _demonstration(1.2, 1.0, 0.05)
    poses[100, 2] = math.nan  # a dropped sample: held
    poses[200:, 3:] *= -1.0  # a sign flip of the measured quaternion
    zetas = np.clip(1.0 - np.arange(len(poses)) / 400.0, 0.0, 1.0)  # reaches 0 at 0.8 s
    pose_port = dut.GetInputPort("pose_measured")
    zeta_port = dut.GetInputPort("learning_factor")
    for k in range(len(poses)):
        pose_port.FixValue(context, poses[k])
        zeta_port.FixValue(context, [zetas[k]])
        simulator.AdvanceTo((k + 1) * DT)
        core.update(x, poses[k], zetas[k])
        # the selection stored by every update is the one of the new state, exactly
        t_d, k_sel, w = core.select(x)
        stored = core.selected(x)
        assert stored[0] == t_d and stored[1] == k_sel, k
        np.testing.assert_array_equal(stored[2], w)
    np.testing.assert_array_equal(context.get_discrete_state_vector().value(), x)
    t_d, k, w = core.select(x)
    assert dut.GetOutputPort("period").Eval(context)[0] == t_d
    assert dut.GetOutputPort("selected_channel").Eval(context)[0] == k
    np.testing.assert_array_equal(dut.GetOutputPort("channel_weights").Eval(context), w)
    np.testing.assert_array_equal(dut.GetOutputPort("periods").Eval(context),
                                  2 * math.pi / x[core.layout.omega])
    np.testing.assert_array_equal(dut.GetOutputPort("omegas").Eval(context), x[core.layout.omega])


def test_window_readout_is_held_by_zeta_zero():
    # with zeta = 0 the phase keeps turning but the window is frozen: T_i stays constant
    cfg = AFOConfig(selector=_readout("window"))
    core = AFOCore(cfg, DT)
    _, poses = _demonstration(12.0, 4.0, 0.05)
    x = core.initial_state()
    for k in range(4000):
        core.update(x, poses[k], 1.0)
    before = core.periods(x)
    assert np.all(np.isfinite(before))
    # it is the window readout, not 2 pi / omega (the transient makes them differ)
    assert abs(before[0] - 2 * math.pi / x[core.layout.omega][0]) > 0.01
    for k in range(4000, len(poses)):
        core.update(x, poses[k], 0.0)
    np.testing.assert_array_equal(core.periods(x), before)


@pytest.mark.parametrize("period, seed", [(5.0, 5), (6.5, 4), (3.0, 1)])
def test_window_readout_measures_the_teaching_period(period, seed):
    # The teaching session (approach step, stick-slip turnarounds with a 2nd harmonic,
    # zeta falling to 0 at 20 s) is exactly periodic from 5 s on, so the difference
    # function of the window has its dip at the true period: T_d within 0.5 % once zeta
    # freezes it (measured: within 0.02 %), whatever the oscillator's transient. The
    # tuned profile's 2 pi / omega ends 2.95 % off at T = 5 s (seed 5, measured).
    tuned = dict(selector_guard=True, normalize_coupling=True, **ROBUST)
    for readout in ("omega", "window"):
        times, t_d, winner, _ = _run_teaching(
            AFOConfig(selector=_readout(readout), **tuned), period=period, seed=seed
        )
        frozen = times >= 19.5
        error = np.max(np.abs(t_d[frozen] - period)) / period
        if readout == "window":
            assert error <= 0.005, t_d[frozen]
            assert np.all(winner[frozen] == 1)
        elif period == 5.0:
            assert error > 0.015, t_d[frozen]


def test_window_readout_of_a_clean_periodic_signal():
    # a sawtooth-like periodic signal of period 3.3 s (fundamental + 2nd + 3rd harmonic,
    # so 2 pi / omega ripples), 0.1 mm noise: from 1.5 periods of motion in the window on
    # the window readout of p_x is 3.3 s within 0.3 %; p_y, p_z and the orientation do
    # not move (no dip in their difference functions): they keep 2 pi / omega
    period = 3.3
    n = round(14.0 / DT)
    t = np.arange(n) * DT
    rng = np.random.default_rng(7)
    ph = 2 * math.pi * t / period
    poses = np.tile([0.5, 0.1, 0.3, 1.0, 0.0, 0.0, 0.0], (n, 1))
    poses[:, 0] += 0.04 * (np.sin(ph) - 0.5 * np.sin(2 * ph) + 0.33 * np.sin(3 * ph))
    poses[:, :3] += 1e-4 * rng.normal(size=(n, 3))
    core = AFOCore(AFOConfig(selector=_readout("window")), DT)
    x = core.initial_state()
    for k in range(n):
        core.update(x, poses[k], 1.0)
        if t[k] >= 1.5 * period + 1.0 + 0.5 and k % 100 == 0:
            assert abs(core.periods(x)[0] - period) <= 0.003 * period, (t[k], core.periods(x))
    # (2 pi / omega at the last window sample, up to 19 steps ago: omega moved a little)
    np.testing.assert_allclose(core.periods(x)[1:], 2 * math.pi / x[core.layout.omega][1:], rtol=1e-3)


def test_window_readout_follows_the_window_at_the_rate_zeta_over_tau():
    # The target of each window sample is window_periods of the window and 2 pi / omega
    # right after the sample (tested on its own in test_afo_fundamental.py); the readout
    # must be the first-order recursion T += (zeta dt_w / tau) (target - T).
    zeta, tau = 0.5, 0.3
    core = AFOCore(AFOConfig(selector=_readout("window", time_constant=tau)), DT)
    L = core.layout
    x = core.initial_state()
    _, poses = _demonstration(12.0, 3.0, 0.05)
    gain = zeta * 20 * DT / tau  # 20 cycles per window sample
    expected = None
    moved = 0.0
    for k in range(len(poses)):
        core.update(x, poses[k], zeta)
        if k % 20 == 0:  # a window sample was pushed
            filled, w = int(x[L.filled]), (int(x[L.write]) - 1) % core.window_length
            window = L.view(x, "buffer")
            oldest = window[(w + 1 - filled + np.arange(filled)) % core.window_length]
            target = window_periods(oldest, 2 * math.pi / x[L.omega], core.lags,
                                    core.readout, core.sample_dt)  # fmt: skip
            expected = target.copy() if expected is None else expected + gain * (
                target - expected)
            np.testing.assert_allclose(x[L.readout], expected, rtol=1e-12)
            moved = max(moved, np.abs(target - expected).max())
    assert moved > 0.01  # the two differed: the recursion was exercised


def test_stored_selection_is_the_fresh_one_with_every_option():
    # the tuned profile's options (guard, window readout, period-mean DC, normalised and
    # limited coupling): the selection stored by each update equals select() of the new
    # state, bit for bit, while learning, on a held sample and once zeta is 0
    cfg = AFOConfig(selector_guard=True, normalize_coupling=True, coupling_limit=0.3,
                    alpha0_period_mean=True, selector=_readout("window"))
    core = AFOCore(cfg, DT)
    x = core.initial_state()
    _, poses = _demonstration(6.0, 2.0, 0.05)
    poses[700, 1] = math.nan
    zetas = np.clip(2.0 - np.arange(len(poses)) / 1250.0, 0.0, 1.0)  # 0 after 5 s
    seen_t_d, seen_w = set(), set()
    for k in range(len(poses)):
        core.update(x, poses[k], zetas[k])
        t_d, k_sel, w = core.select(x)
        stored = core.selected(x)
        assert stored[0] == t_d and stored[1] == k_sel, k
        np.testing.assert_array_equal(stored[2], w)
        seen_t_d.add(t_d)
        seen_w.add(tuple(w))
    # not a still selection: T_d (window readout) and the weights moved with the window
    # samples (one in 20 steps, 250 while zeta > 0), the residuals of the guard every step
    assert len(seen_t_d) > 50 and len(seen_w) > 50


# --- the readable core against the paper, worked by hand ----------------------------------


@pytest.mark.parametrize("options, offsets", [
    # the discrete state's order and sizes (a contract: a saved state must stay readable;
    # the phase offset, and the fundamental selector's parts, came after the weights)
    ({}, dict(phi=0, omega=7, alpha0=14, alpha=21, beta=28, residual=35, variance=42,
              q_ref=49, started=53, count=54, write=55, filled=56, buffer=57, readout=1807,
              T_d=1807, k=1808, weights=1809, phase_offset=1816, size=1817)),
    ({"selector": _readout("window")},
     dict(buffer=57, readout=1807, T_d=1814, size=1824)),
    # 25 Hz x 30 s = 750 window samples
    ({"selector": FundamentalSelector(period_window=30.0)},
     dict(buffer=57, readout=5307, T_d=5314, phase_offset=5323, T_f=5324,
          aperiodicity=5325, T_f_lost=5332, T_f_span=5333,
          psi=5334, psi_correction=5335, phase_template=5336, phase_period=5350, size=5351)),
])
def test_state_layout_is_the_flat_vector_of_today(options, offsets):
    core = AFOCore(AFOConfig(**options), DT)
    L = core.layout
    for name, start in offsets.items():
        if name == "size":
            assert L.size == start
        else:
            index = L[name]
            assert (index if isinstance(index, int) else index.start) == start, name
    assert L.shape("buffer") == (core.window_length, 7)
    assert L.size == len(core.initial_state())


def _hand_set_state(core, phi, omega, alpha0, alpha, beta, variance):
    L = core.layout
    x = core.initial_state()
    x[L.started] = 1.0
    x[L.phi], x[L.omega], x[L.alpha0] = phi, omega, alpha0
    x[L.alpha], x[L.beta], x[L.variance] = alpha, beta, variance
    return x


PHI = [0.3, 1.0, 2.0, 3.5, 4.0, 5.5, 6.28]
OMEGA = [0.8, 1.0, 1.5, 2.0, 2.5, 3.0, 3.1]
ALPHA0 = [0.40, 0.10, 0.30, 0.70, 0.05, -0.6, 0.01]
ALPHA = [0.03, -0.02, 0.0, 0.01, 0.05, 0.0, -0.04]
BETA = [-0.01, 0.04, 0.02, 0.0, -0.03, 0.01, 0.02]
VARIANCE = [2e-3, 1e-6, 5e-4, 1e-4, 3e-3, 0.0, 8e-4]
SAMPLE = [0.45, 0.08, 0.31, 0.72, 0.02, -0.58, 0.05]  # q_w > 0: the hemisphere of q_ref


@pytest.mark.parametrize("normalize", [False, True])
def test_one_euler_step_of_eq_oscillator_by_hand(normalize):
    # eq:oscillator with l_hat = alpha0 + alpha cos(phi) + beta sin(phi), one explicit Euler
    # step at the old state, written out channel by channel with math's scalars
    cfg = AFOConfig(normalize_coupling=normalize)
    core = AFOCore(cfg, DT)
    L = core.layout
    x = _hand_set_state(core, PHI, OMEGA, ALPHA0, ALPHA, BETA, VARIANCE)
    zeta = 0.7
    core.update(x, np.array(SAMPLE), zeta)
    for i in range(7):
        phi, omega, l = PHI[i], OMEGA[i], SAMPLE[i]
        e = l - (ALPHA0[i] + ALPHA[i] * math.cos(phi) + BETA[i] * math.sin(phi))
        if normalize:  # e / A with A = sqrt(2 Var{l_i}) >= 5 mm, at the gain of A = 5 cm
            e_c = e / max(math.sqrt(2.0 * VARIANCE[i]), 0.005) * 0.05
        else:
            e_c = e
        phi_dot = omega - zeta * cfg.a * e_c * math.sin(phi)
        omega_dot = -zeta * cfg.a * e_c * math.sin(phi)
        assert 0.7 < omega + DT * omega_dot < math.pi  # inside the bounds: no clip
        np.testing.assert_allclose(x[L.phi][i], (phi + DT * phi_dot) % (2 * math.pi),
                                   rtol=1e-12)
        np.testing.assert_allclose(x[L.omega][i], omega + DT * omega_dot, rtol=1e-12)
        np.testing.assert_allclose(x[L.alpha0][i], ALPHA0[i] + DT * zeta * cfg.eta * e,
                                   rtol=1e-12)
        np.testing.assert_allclose(
            x[L.alpha][i], ALPHA[i] + DT * zeta * cfg.eta * e * math.cos(phi), rtol=1e-12,
            atol=1e-15)
        np.testing.assert_allclose(
            x[L.beta][i], BETA[i] + DT * zeta * cfg.eta * e * math.sin(phi), rtol=1e-12)
        # the residual: a first-order low-pass of e^2 (time constant 2 s) from 0
        gain = 1.0 - math.exp(-DT / cfg.guard_time_constant)
        np.testing.assert_allclose(x[L.residual][i], gain * e * e, rtol=1e-12)
    assert x[L.phi][6] < 0.01  # 6.28 + 3.1 dt passed 2 pi: wrapped
    # the first cycle also pushed the first window sample: Var of one sample is 0
    np.testing.assert_array_equal(L.view(x, "buffer")[0], SAMPLE)
    np.testing.assert_array_equal(x[L.variance], 0.0)
    assert (x[L.write], x[L.filled], x[L.count]) == (1.0, 1.0, 1.0)


def test_zeta_is_clipped_to_zero_one():
    core = AFOCore(AFOConfig(), DT)
    for zeta, clipped in ((1.7, 1.0), (-0.5, 0.0)):
        x = _hand_set_state(core, PHI, OMEGA, ALPHA0, ALPHA, BETA, VARIANCE)
        y = x.copy()
        core.update(x, np.array(SAMPLE), zeta)
        core.update(y, np.array(SAMPLE), clipped)
        np.testing.assert_array_equal(x, y)


def test_variance_is_that_of_the_last_window_samples():
    # one window sample every 20 cycles (25 Hz at 2 ms), 250 of them (10 s): after 14 s
    # Var{l_i} is the variance of the poses at cycles 0, 20, 40, ... of the last 10 s
    core = AFOCore(AFOConfig(), DT)
    L = core.layout
    assert (core.decimation, core.window_length) == (20, 250)
    _, poses = _demonstration(14.0, 3.0, 0.05, moving_channel=2)
    x = core.initial_state()
    for k in range(len(poses)):
        core.update(x, poses[k], 1.0)
    samples = poses[::20][-250:]
    assert (x[L.filled], x[L.write]) == (250.0, 350 % 250)
    np.testing.assert_allclose(x[L.variance], samples.var(axis=0), rtol=1e-9)
    assert x[L.variance][2] > 1e-3 > x[L.variance][0]  # the moving channel


def test_channel_weights_by_hand():
    # lbar_i = S(Var) with a_l = 1e6, sigma0^2 = 5e-6: S(5e-6) = 1/2, S(0) = 1/(1 + e^5)
    cfg = AFOConfig()
    w = channel_weights(np.array([5e-6, 0.0, 5e-6, 0.0, 0.0, 0.0, 0.0]), cfg)
    np.testing.assert_allclose(w[:3], [1.0, 2.0 / (1.0 + math.exp(5.0)), 1.0], rtol=1e-12)


# --- the fast path against the readable core ----------------------------------------------


def test_fast_paths_choose_the_core():
    assert type(AFO().core) is AFOFastCore
    with fast_paths(AFO=False):
        assert type(AFO().core) is AFOCore
    with pytest.raises(AttributeError):
        AFO().core = None  # read-only


def _reference_inputs(n, seed):
    """Teaching-like poses (a 3.7 s motion with a 2nd harmonic on two channels, a rotation,
    noise, random quaternion signs) and a zeta that is 1, 0, in between, or NaN."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    poses = np.empty((n, 7))
    w = 2 * math.pi / 3.7
    poses[:, 0] = 0.4 + 0.05 * np.sin(w * t) + 0.01 * np.sin(2 * w * t + 0.3)
    poses[:, 1] = 0.1 + 0.03 * np.cos(w * t)
    poses[:, 2] = 0.3 + 2e-4 * rng.normal(size=n)
    half = 0.5 * math.radians(8.0) * np.sin(w * t)
    poses[:, 3:] = np.c_[np.sin(half), np.cos(half), np.zeros(n), np.zeros(n)]
    poses[:, 3:] += 1e-4 * rng.normal(size=(n, 4))
    poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    poses[rng.random(n) < 0.3, 3:] *= -1.0
    poses[::997, 4] = math.nan
    zeta = np.where(t < 0.6 * t[-1], 1.0, np.clip(3.0 - 4.0 * t / t[-1], 0.0, 1.0))
    zeta[::613] = math.nan
    zeta[50:90] = 0.0
    return poses, zeta


# every selector and readout that remains, on the profile whose omega range it runs with
SELECTORS = {
    "paper": ("paper", PaperSelector()),
    "paper+window readout": ("paper", PaperSelector(readout=WindowReadout())),
    "fundamental": ("default", FundamentalSelector()),
}
FLAGS = [dict(selector_guard=g, normalize_coupling=nc, alpha0_period_mean=m, coupling_limit=c)
         for g, nc, m, c in itertools.product((False, True), (False, True), (False, True),
                                              (0.0, 0.3))]  # fmt: skip


def _closed_loop_like(duration, seed):
    """Poses as the loop measures them (a figure-eight with a tilt, noise, random quaternion
    signs, a dropped sample), its period 2 s, then a 1.5 s pause at rest, then 1.6 s; zeta 1
    with a stretch of 0, NaNs and a fall to 0 at the end."""
    rng = np.random.default_rng(seed)
    n = round(duration / DT)
    t = np.arange(n) * DT
    rate = np.where(t < 6.0, 0.5, np.where(t < 7.5, 0.0, 1.0 / 1.6))  # cycles per second
    psi = 2 * math.pi * np.cumsum(rate) * DT
    poses = np.empty((n, 7))
    poses[:, 0] = 0.4 + 0.03 * np.sin(psi)
    poses[:, 1] = 0.1 + 0.04 * np.sin(2 * psi)
    poses[:, 2] = 0.3 + 2e-4 * rng.normal(size=n)
    poses[:, :2] += 3e-4 * rng.normal(size=(n, 2))
    half = 0.5 * math.radians(3.0) * np.sin(psi)
    poses[:, 3:] = np.c_[np.sin(half), np.cos(half), np.zeros(n), np.zeros(n)]
    poses[:, 3:] += 1e-4 * rng.normal(size=(n, 4))
    poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
    poses[rng.random(n) < 0.3, 3:] *= -1.0
    poses[rng.integers(n, size=3), rng.integers(7, size=3)] = math.nan
    zeta = np.clip((duration - t) / 1.0, 0.0, 1.0)
    zeta[rng.integers(n, size=5)] = math.nan
    zeta[1000:1100] = 0.0
    return poses, zeta


@pytest.mark.parametrize("flags", FLAGS, ids=lambda f: "-".join(
    k for k, v in f.items() if v) or "none")  # fmt: skip
@pytest.mark.parametrize("selector", SELECTORS)
def test_fast_path_is_bitwise_the_readable_core(selector, flags):
    """Every combination of the remaining flags and selectors (both profiles' AFOs among
    them): the fast path's arithmetic steps give bitwise the states of the readable core,
    cycle by cycle, through the window's filling, the period's detection, its loss in the
    pause and its change. (The window and YIN code the fast path shares with the readable
    core when the fundamental selector runs is tested on its own, against values worked
    out by hand, in test_afo_fundamental.py: this test cannot check it.)"""
    from drake_vic.control.controller import controller_profile

    profile, chosen = SELECTORS[selector]
    cfg = dataclasses.replace(controller_profile(profile).afo, selector=chosen, **flags)
    fast, readable = AFOFastCore(cfg, DT), AFOCore(cfg, DT)
    poses, zeta = _closed_loop_like(12.0, seed=FLAGS.index(flags))
    x, y = fast.initial_state(), readable.initial_state()
    assert np.array_equal(x, y)
    found = 0
    for k in range(len(poses)):
        fast.update(x, poses[k], zeta[k])
        readable.update(y, poses[k], zeta[k])
        assert np.array_equal(x, y), k
        found += fast.fundamental_period(x) > 0.0
    assert fast.selected(x)[0] == readable.select(y)[0]
    psi = fast.demonstration_phase(x), readable.demonstration_phase(y)
    assert psi[0] == psi[1] or (math.isnan(psi[0]) and math.isnan(psi[1]))
    if profile == "default":
        assert found > 0  # the task period was found: the selector's branches ran


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_fast_path_is_bitwise_the_readable_core_on_overflowing_inputs():
    """Finite but overflowing samples (inf and NaN inside the update) give the readable
    core's states too: the float clips and the selection keep numpy's NaN rules."""
    cfg = AFOConfig(selector_guard=True, normalize_coupling=True, coupling_limit=0.3,
                    alpha0_period_mean=True, selector=_readout("window"), variance_window=2.0)
    for options in ({}, {"tuned": cfg}):
        c = options.get("tuned", AFOConfig())
        fast, readable = AFOFastCore(c, DT), AFOCore(c, DT)
        poses, zeta = _reference_inputs(3000, seed=1)
        poses[1500:1600, 1] = 1e300
        poses[1700:1750, 0] = -1e305
        x, y = fast.initial_state(), readable.initial_state()
        for k in range(len(poses)):
            fast.update(x, poses[k], zeta[k])
            readable.update(y, poses[k], zeta[k])
            assert np.array_equal(x, y, equal_nan=True), k
        assert np.isnan(x).any()  # the overflow did reach the state
        if options:
            continue  # (alpha0_period_mean cannot round a NaN omega to a sample count)
        # a state that is already not finite: inf - inf in e, NaN in the clips and scores
        L = fast.layout
        x[L.alpha0.start + 2] = math.inf
        x[L.alpha.start + 5] = math.nan
        x[L.variance.start + 4] = math.nan
        # the stored weights are those of Var{l_i}, as in every state an update leaves (the
        # fast path reuses them between window samples, the readable core recomputes them)
        x[L.weights] = channel_weights(x[L.variance], c)
        y[:] = x
        for k in range(60):
            fast.update(x, poses[k], 1.0)
            readable.update(y, poses[k], 1.0)
            assert np.array_equal(x, y, equal_nan=True), k


def test_fast_path_is_bitwise_the_readable_core_in_the_loop(loop_trace):
    """Every cycle of the AFO in a 10 s closed loop (the bench scenario's tuned profile:
    guard, normalised and limited coupling, period-mean DC, window readout), replayed from
    its recorded state with its recorded inputs: both cores give the recorded new state."""
    from drake_vic.perf.bench import bench_scenario

    cfg = bench_scenario().controller.afo
    assert isinstance(cfg.selector, FundamentalSelector) and cfg.alpha0_period_mean
    fast, readable = AFOFastCore(cfg, DT), AFOCore(cfg, DT)
    x0, x1 = loop_trace["AFO/x0/0"], loop_trace["AFO/x1/0"]
    poses = loop_trace["AFO/in/pose_measured"]
    zetas = loop_trace["AFO/in/learning_factor"][:, 0]
    assert x0.shape[1] == fast.layout.size and len(x0) >= 4000
    assert zetas.max() > 0.0 and np.ptp(x1[:, fast.layout.T_d]) > 0.0  # it did learn
    for k in range(len(x0)):
        x, y = x0[k].copy(), x0[k].copy()
        fast.update(x, poses[k], zetas[k])
        readable.update(y, poses[k], zetas[k])
        assert np.array_equal(x, y, equal_nan=True), k
        assert np.array_equal(x, x1[k], equal_nan=True), k


def _two_channel_motion(duration, channels, seed=0, noise=3e-4):
    """Poses (n, 7): ``channels`` maps a position index to ``(amplitude m, period s)``,
    each ``A sin(2 pi t / T)`` about its rest value, white noise of std ``noise`` on all
    three; a constant orientation with a little noise."""
    rng = np.random.default_rng(seed)
    n = round(duration / DT)
    t = np.arange(n) * DT
    poses = np.empty((n, 7))
    poses[:, :3] = (0.5, 0.1, 0.3)
    for i, (amplitude, period) in channels.items():
        poses[:, i] += amplitude * np.sin(2 * math.pi * t / period)
    poses[:, :3] += noise * rng.normal(size=(n, 3))
    q = np.array([0.0, 1.0, 0.0, 0.0]) + 1e-4 * rng.normal(size=(n, 4))
    poses[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return poses


def _tuned_afo():
    from drake_vic.control.controller import controller_profile

    return controller_profile("default").afo


@pytest.mark.parametrize("core_class", [AFOFastCore, AFOCore], ids=["fast", "readable"])
@pytest.mark.parametrize("profile", ["paper", "default"])
def test_selector_takes_the_fundamental_over_a_larger_harmonic_channel(core_class, profile):
    # A figure-eight-like motion: x runs at the task's 2nd harmonic (T/2 = 3 s) with the
    # larger amplitude (4 cm), y at the task period T = 6 s with 1.5 cm. Both variances
    # (A^2 / 2 = 8e-4, 1.1e-4 m^2) saturate the sigmoid (sigma_0^2 = 5e-6), so the weights
    # are equal and eq:periodselector's argmax of T_i lbar_i picks the longer period: the
    # task's T from channel y, not the harmonic of the first, larger channel.
    config = _tuned_afo() if profile == "default" else AFOConfig(normalize_coupling=True)
    core = core_class(config)
    poses = _two_channel_motion(40.0, {0: (0.04, 3.0), 1: (0.015, 6.0)})
    x, t_d, winner = _run(core, poses)
    last = slice(-100, None)  # the last 10 s
    assert np.all(np.abs(t_d[last] - 6.0) < 0.03 * 6.0)
    assert np.all(winner[last] == 1)  # channel y
    periods = core.periods(x)
    assert abs(periods[0] - 3.0) < 0.03 * 3.0  # the x oscillator found its own harmonic


@pytest.mark.parametrize("core_class", [AFOFastCore, AFOCore], ids=["fast", "readable"])
def test_selector_with_channels_of_different_amplitudes_and_one_period(core_class):
    # x 1 cm and y 5 cm, both at T = 3 s (a tilted line): whichever channel wins, the task
    # period is the one period both share
    core = core_class(_tuned_afo())
    poses = _two_channel_motion(40.0, {0: (0.01, 3.0), 1: (0.05, 3.0)}, seed=1)
    x, t_d, winner = _run(core, poses)
    assert np.all(np.abs(t_d[-100:] - 3.0) < 0.03 * 3.0)
    assert set(winner[-100:]) <= {0, 1}
