"""Issue 6, robustness, on closed-loop runs: F/T sensor faults detected and held safely,
operator abuse and a moving board within the wrench and tank limits, a forced QP failure,
an interrupted run that keeps its log, and bad input rejected with a clear error."""

import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from drake_vic.control.afo_core import PaperSelector, WindowReadout
from drake_vic.control.wrench_conditioning import HOLD_CODES
from drake_vic.experiment.run import run_scenario, write_run
from drake_vic.experiment.scenario import (
    BoardMoveConfig,
    DemonstrationConfig,
    PushConfig,
    build_timeline,
    load_scenario,
)
from drake_vic.sim.fault_injection import FAULT_KINDS, SensorFaultConfig

DT = 0.002
TWO_PI = 2 * math.pi
Q_LOWER = np.array([-TWO_PI, -TWO_PI, -math.pi, -TWO_PI, -TWO_PI, -TWO_PI])


def assert_safe(scenario, log):
    """Joint commands within the UR5e limits and the per-cycle step, the commanded
    impedance wrench within [h_min, h_max], the tank never below T_min."""
    tank = scenario.controller.tank
    fdcc = scenario.controller.fdcc
    q = log["joint_position_command"]
    assert np.all(np.isfinite(q))
    assert np.all(q >= Q_LOWER) and np.all(q <= -Q_LOWER)
    assert np.abs(np.diff(q, axis=0)).max() <= fdcc.max_command_step + 1e-12
    wc = log["wrench_commanded"]
    assert np.all(wc <= np.asarray(tank.h_max) + 1e-9)
    assert np.all(wc >= tank.h_min_vector() - 1e-9)
    assert np.min(log["tank_energy"]) >= tank.T_min


# ------------------------------------------------------------------ sensor faults

# One run, the faults one after another while the operator teaches the edge line (the
# sponge pressed on the table from t = 5 s): kind, start, duration, value, axes, and the
# code FDCC must report.
FAULTS = [
    ("nan", 5.6, 0.1, 0.0, [2], 1),
    ("inf", 6.2, 0.1, -1.0, [0, 4], 1),
    ("stuck", 6.8, 0.1, 0.0, [0, 1, 2, 3, 4, 5], 3),
    ("saturated", 7.4, 0.1, 1000.0, [2], 2),  # fz at the rail (ft_range[2] = 1000 N)
    ("bias_step", 8.0, 0.03, 50.0, [1], 5),  # 50 N on fy for 30 ms
    ("dropped", 8.6, 0.3, 0.5, [0, 1, 2, 3, 4, 5], 4),  # every other sample
]
STUCK_SAMPLES = 5
# A bias step longer than FDCC's jump hold (0.05 s): what the sensor alone cannot tell.
LONG_BIAS = ("bias_step", 9.2, 0.3, 40.0, [1], 5)


@pytest.fixture(scope="module")
def fault_run():
    s = load_scenario("edge")
    s.station.ft_force_noise_std = 0.2  # a real sensor's noise: repeats mean stuck/dropped
    s.station.ft_torque_noise_std = 0.01
    s.controller.fdcc.stuck_samples = STUCK_SAMPLES
    s.sensor_faults = [SensorFaultConfig(k, t0, d, v, a)
                       for k, t0, d, v, a, _ in FAULTS + [LONG_BIAS]]
    result = run_scenario(s, duration=9.8)
    assert result.complete, result.reason
    return s, result.log


def test_fault_run_is_safe_and_has_no_false_alarms(fault_run):
    s, log = fault_run
    assert_safe(s, log)
    t, code = log["t"], log["sensor_fault"]
    outside = np.ones(len(t), bool)
    for _, t0, d, *_ in FAULTS + [LONG_BIAS]:
        outside &= ~((t >= t0) & (t <= t0 + d + 0.06))
    assert np.all(code[outside] == 0)  # noise on, stuck detection on: no false alarm


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_each_sensor_fault_detected_held_and_resumed(fault_run, kind):
    s, log = fault_run
    _, t0, d, value, axes, expected = next(f for f in FAULTS if f[0] == kind)
    code, q = log["sensor_fault"], log["joint_position_command"]
    # the log row at t shows the state updated at t - dt: the sample at t0 is row t0 + dt
    k0 = int(round(t0 / DT)) + 1
    k1 = int(round((t0 + d) / DT)) + 1  # the first row of a good sample again
    assert np.all(code[k0 - 20:k0] == 0)
    window = code[k0:k1]
    if kind == "stuck":  # repeats are drops (bridged) until STUCK_SAMPLES, then stuck
        assert np.all(window[:STUCK_SAMPLES - 1] == 4)
        assert np.all(window[STUCK_SAMPLES - 1:] == 3)
    elif kind == "dropped":  # one drop in two, each detected when it happens
        assert np.all(window[1::2] == 4) and np.all(window[0::2] == 0)
    elif kind == "bias_step":  # latched from the step until the opposite step
        assert np.all(window == 5)
    else:
        assert np.all(window == expected)  # from the first faulty sample: within one cycle
    held = np.isin(code, HOLD_CODES)
    held[:k0] = False
    held[k1:] = False
    idx = np.flatnonzero(held)
    if len(idx):  # the command is held exactly while the reading is not trusted
        np.testing.assert_array_equal(q[idx], np.tile(q[idx[0] - 1], (len(idx), 1)))
    # good again: resumed at once, and the robot moves with the hand again
    assert np.all(code[k1:k1 + 50] == 0)
    assert np.abs(q[k1 + 50] - q[k1]).max() > 1e-4


def test_long_bias_step_held_then_taken_as_real(fault_run):
    # Documented limitation (control/wrench_conditioning.py): a jump is held at most jump_hold_time (25 cycles),
    # since a real collision jumps as well; a bias that outlasts it acts as a real force.
    s, log = fault_run
    _, t0, d, *_ = LONG_BIAS
    code, q = log["sensor_fault"], log["joint_position_command"]
    hold = int(round(s.controller.fdcc.jump_hold_time / DT))
    k0, k1 = int(round(t0 / DT)) + 1, int(round((t0 + d) / DT)) + 1
    assert np.all(code[k0:k0 + hold] == 5)
    np.testing.assert_array_equal(q[k0:k0 + hold], np.tile(q[k0 - 1], (hold, 1)))
    assert np.all(code[k0 + hold:k1] == 0)  # taken as real: the robot moves under it
    assert np.all(code[k1:k1 + hold] == 5)  # the step back is a jump again, held as long
    assert np.all(code[k1 + hold:k1 + hold + 50] == 0)


# ------------------------------------------------------------------ operator abuse


@pytest.fixture(scope="module")
def abuse_run():
    """A yank (the hand drags the tool 0.3 m back and forth in 0.6 s with up to 100 N),
    then a 100 N shove sideways on the released, compliant robot."""
    s = load_scenario("edge")
    s.standstill = 0.5
    s.operator.approach_time = 0.5
    s.operator.stiffness = 2000.0
    s.operator.force_limit = 100.0
    s.demonstrations = [DemonstrationConfig(
        name="yank", shape="line", surface="table", center=[0.3, -0.06], size=[0.3],
        direction_deg=0.0, period=0.6, cycles=2, autonomous_duration=2.0)]
    s.pushes = [PushConfig(0, 0.5, 0.3, [0.0, 100.0, 0.0, 0.0, 0.0, 0.0])]
    s.validate()
    result = run_scenario(s)
    assert result.complete, result.reason
    return s, build_timeline(s), result.log


def test_yank_and_shove_stay_within_limits(abuse_run):
    s, tl, log = abuse_run
    assert_safe(s, log)
    t = log["t"]
    v = np.linalg.norm(log["twist"][:, :3], axis=1)
    teach = (t > 1.0) & (t < tl.releases[0])
    assert v[teach].max() > 1.0  # it was a yank: the TCP moved at > 1 m/s


def test_shove_moves_the_compliant_robot(abuse_run):
    s, tl, log = abuse_run
    t = log["t"]
    start = tl.releases[0] + 0.5
    i0, i1 = np.searchsorted(t, start), np.searchsorted(t, start + 0.4)
    # 100 N along world +y on the handle: the robot gives way along +y (yields, centimetres)
    dy = log["tcp_pose_world"][i1, 1] - log["tcp_pose_world"][i0, 1]
    assert dy > 0.02
    assert np.all(log["autonomy"][i0:i1] < 0.05)


# ------------------------------------------------------------------ QP failure forced


def _forced_qp_failure_run(monkeypatch):
    """The edge scenario for 4 s with solves 1500 to 1749 of the stiffness QP failing;
    returns the scenario, the run's result and the solve counts."""
    from drake_vic.control.tank_qp_core import TankQPCore

    real = TankQPCore.osqp_solve  # the OSQP call of both cores (readable and fast path)
    calls = {"n": 0, "failed": 0}

    def failing(self, *args):
        calls["n"] += 1
        # 0.5 s of solves while the operator drags the robot toward the table (the QP
        # varies K then): OSQP reports "max iterations reached" (status 2), x = NaN
        if 1500 <= calls["n"] < 1750:
            calls["failed"] += 1
            return 2, np.full(6, np.nan)
        return real(self, *args)

    monkeypatch.setattr(TankQPCore, "osqp_solve", failing)
    s = load_scenario("edge")
    # the paper's period selector and uncoupled DMP, with which gamma rises a little and
    # the DMP stays at its goal while the hand drags the robot away, so the QP varies K (in
    # the default profile gamma waits for the task period, two periods into the strokes,
    # and the locked DMP waits at the hand: K stays at K_min for these 4 s)
    s.controller.afo.selector = PaperSelector(readout=WindowReadout())
    s.controller.dmp.phase_coupling = 0.0
    result = run_scenario(s, duration=4.0)
    return s, result, calls


def test_forced_qp_failure_safe_counted_run_continues(monkeypatch):
    s, result, calls = _forced_qp_failure_run(monkeypatch)
    assert result.complete, result.reason
    log = result.log
    assert calls["failed"] == 250
    assert log["qp_failures"][-1] == 250  # every failed solve counted, once
    assert result.summary["qp_failures"] == 250
    tank = s.controller.tank
    K = log["stiffness"]
    assert np.all(K >= np.asarray(tank.K_min) - 1e-12)
    assert np.all(K <= np.asarray(tank.K_max) + 1e-12)
    # safe stiffness: the fallback is the previous K scaled toward K_min by the tank, so
    # it never rises while the solver fails
    failing_rows = np.flatnonzero(np.diff(log["qp_failures"]) > 0) + 1
    assert len(failing_rows) == 250
    assert np.all(K[failing_rows] <= K[failing_rows - 1] + 1e-12)
    # ... while just before, with the QP working, it was varying (rotational K from ~0.01
    # to ~0.15 N m/rad as the hand turns the tool)
    assert np.ptp(K[failing_rows[0] - 250:failing_rows[0], 3:], axis=0).max() > 0.05
    assert_safe(s, log)


# ------------------------------------------------------------------ nothing lost


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "drake_vic", *args], capture_output=True,
                          text=True, timeout=600, **kw)


def test_sigint_keeps_the_log(tmp_path):
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "drake_vic", "run", "edge", "--out", str(out),
                          "--no-figure"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True)
    seen = ""
    while "RTF" not in seen:  # the progress line: the simulation is running
        c = p.stderr.read(1)
        assert c, "the run ended before it showed progress"
        seen += c
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    stdout, stderr = p.communicate(timeout=300)
    stderr = seen + stderr
    assert p.returncode == 3, stderr
    assert "Traceback" not in stderr and "interrupted (SIGINT)" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is False and "SIGINT" in summary["reason"]
    log = np.load(out / "log.npz")
    n = len(log["t"])
    assert n > 10 and summary["simulated_time_s"] == pytest.approx(log["t"][-1])
    np.testing.assert_allclose(np.diff(log["t"]), DT, atol=1e-9)  # every sample up to then


def test_exception_in_a_system_keeps_the_log(tmp_path, monkeypatch):
    from drake_vic.sim.operator import SimulatedOperator

    real = SimulatedOperator._active  # the operator's schedule, read every step

    def broken(self, t, releases):
        if t > 0.3:
            raise RuntimeError("push sensor exploded")
        return real(self, t, releases)

    monkeypatch.setattr(SimulatedOperator, "_active", broken)
    result = run_scenario(load_scenario("edge"), duration=1.0)
    assert not result.complete
    assert "push sensor exploded" in result.reason and "0.30" in result.reason
    write_run(result, tmp_path / "run", figure=False)
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["complete"] is False and "push sensor exploded" in summary["reason"]
    log = np.load(tmp_path / "run" / "log.npz")
    assert 0.29 <= log["t"][-1] <= 0.302


def test_force_overwrites_an_existing_run(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "log.npz").write_bytes(b"old")
    r = _cli("run", "edge", "--duration", "0.05", "--out", str(out), "--quiet", "--no-figure",
             "--force")
    assert r.returncode == 0, r.stderr
    assert len(np.load(out / "log.npz")["t"]) == 26  # 0, 2, ..., 50 ms


# ------------------------------------------------------------------ bad input


@pytest.mark.parametrize("text, field, value", [
    ("controller:\n  tank:\n    K_min: [2000, 1, 1, 0.001, 0.001, 0.001]\n",
     "controller.tank.K_min[0]", "2000"),
    ("controller:\n  tank:\n    h_min: [50, -40, -40, -10, -10, -10]\n",
     "controller.tank.h_min[0]", "50"),
    ("controller:\n  tank:\n    K_am: [-1, 600, 600, 60, 60, 70]\n", "controller.tank.K_am",
     "-1"),
    ("controller:\n  dmp:\n    forgetting_factor: 0.0\n", "controller.dmp.forgetting_factor",
     "0.0"),
    ("station:\n  time_step: 0.0\n", "station.time_step", "0.0"),
    ("controller:\n  fdcc:\n    ft_range: [500, 500, -1, 20, 20, 20]\n",
     "controller.fdcc.ft_range", "-1"),
    ("demonstrations:\n  - {surface: board, center: [0.15, 0.0], size: [0.15]}\n",
     "demonstrations[0].center", "[0.15, 0.0]"),
    ("sensor_faults:\n  - {kind: smoke}\n", "sensor_faults[0].kind", "smoke"),
])
def test_bad_input_names_file_field_value_and_allowed(tmp_path, capsys, text, field, value):
    from drake_vic.cli import main

    f = tmp_path / "bad.yaml"
    f.write_text(text)
    assert main(["run", str(f), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and field in err and value in err and "expected" in err
    assert not (tmp_path / "out").exists()


def test_missing_scenario_file(tmp_path, capsys):
    from drake_vic.cli import main

    f = tmp_path / "missing.yaml"
    assert main(["run", str(f), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert str(f) in err and "no such scenario file" in err


def test_unreadable_scenario_file_exits_without_traceback(tmp_path):
    f = tmp_path / "binary.yaml"
    f.write_bytes(b"\xff\xfe\x00 not text")
    r = _cli("run", str(f), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr and str(f) in r.stderr and "cannot read" in r.stderr


def test_non_unit_quaternion_is_rejected():
    from drake_vic.control.periodic_dmp import PeriodicDMP

    with pytest.raises(ValueError) as info:
        PeriodicDMP(initial_pose=[0.4, 0.0, 0.9, 2.0, 0.0, 0.0, 0.0])
    msg = str(info.value)
    assert "initial_pose" in msg and "unit quaternion" in msg and "|q| = 2.0" in msg


# ------------------------------------------------------------------ long: while executing

# After the release of the circle on the board (gamma reaches 0.95 ~2 s later), s after it:
RAISE = 12.0  # the board raised 2 cm in 0.2 s (deeper contact), back 2 s later
PULL = 17.0  # the board pulled 6 cm down in 0.1 s (contact lost, then found again) ...
PULL_BACK = 20.0  # ... and brought back up over 2 s
SIDE = 25.0  # the board yanked 8 cm sideways in 0.1 s, back 2 s later
SHOVE = 31.0  # 100 N on the handle along world +y for 0.5 s
# F/T faults while it runs alone, pressed on the board (s after the release)
AUTO_FAULTS = [("nan", 5.0, 0.1, 0.0, [2]), ("stuck", 6.0, 0.1, 0.0, [0, 1, 2, 3, 4, 5]),
               ("saturated", 7.0, 0.1, 1000.0, [2]), ("bias_step", 8.0, 0.03, 50.0, [1]),
               ("dropped", 9.0, 0.3, 0.5, [0, 1, 2, 3, 4, 5])]


@pytest.fixture(scope="module")
def board_run():
    s = load_scenario("board-disturbance")
    s.demonstrations[0].autonomous_duration = 36.0
    s.station.ft_force_noise_std = 0.2
    s.station.ft_torque_noise_std = 0.01
    s.controller.fdcc.stuck_samples = STUCK_SAMPLES
    rel = build_timeline(s).releases[0]
    s.sensor_faults = [SensorFaultConfig(k, rel + t0, d, v, a) for k, t0, d, v, a in AUTO_FAULTS]
    s.board_moves = [BoardMoveConfig(0, RAISE, 0.2, [0.0, 0.0, 0.02], 2.0),
                     BoardMoveConfig(0, PULL, 0.1, [0.0, 0.0, -0.06], -1.0),
                     BoardMoveConfig(0, PULL_BACK, 2.0, [0.0, 0.0, 0.06], -1.0),
                     BoardMoveConfig(0, SIDE, 0.1, [0.0, 0.08, 0.0], 2.0)]
    s.pushes = [PushConfig(0, SHOVE, 0.5, [0.0, 100.0, 0.0, 0.0, 0.0, 0.0])]
    result = run_scenario(s)
    assert result.complete, result.reason
    return s, build_timeline(s), result.log


def _force(log):
    return np.linalg.norm(log["contact_wrench"][:, :3], axis=1)


@pytest.mark.slow
def test_board_raised_pulled_away_and_yanked_while_executing(board_run):
    s, tl, log = board_run
    assert_safe(s, log)
    t, g, f = log["t"], log["autonomy"], _force(log)
    rel = tl.releases[0]
    h_max_z = s.controller.tank.h_max[2]

    def win(a, b):
        return (t >= rel + a) & (t < rel + b)

    assert np.all(g[win(8.0, SHOVE)] >= 0.95)  # autonomous through all the board's moves
    # raised 2 cm: a deeper contact, no spike beyond the limit
    assert f[win(RAISE, RAISE + 1.0)].max() <= h_max_z
    # pulled 6 cm away in 0.1 s: the contact is lost, then the press depth follows the force
    # error down and presses again (measured: lost from 0.02 to 0.15 s after the pull, then
    # 4.3-6.6 N from 1 s after it, through the board's return; held at its depth the robot
    # wiped air until the board came back)
    assert np.any(f[win(PULL, PULL + 0.5)] < 0.5)
    assert np.all(np.abs(f[win(PULL + 1.0, PULL_BACK + 3.0)] - 5.0) <= 2.0)
    assert f[win(PULL, PULL_BACK + 3.0)].max() <= h_max_z
    assert f[win(SIDE, SIDE + 4.0)].max() <= h_max_z
    # each time it recovers: the contact force back around the 5 N target
    for a in (RAISE + 3.5, PULL_BACK + 3.5, SIDE + 5.0):
        assert abs(np.median(f[win(a, a + 1.0)]) - 5.0) < 1.5


@pytest.mark.slow
def test_shove_while_executing_yields(board_run):
    s, tl, log = board_run
    t, g = log["t"], log["autonomy"]
    rel = tl.releases[0]
    i0, i1 = np.searchsorted(t, rel + SHOVE), np.searchsorted(t, rel + SHOVE + 0.5)
    # gamma drops (teaching mode) and the robot gives way along +y instead of fighting
    assert g[i0 - 1] >= 0.95 and g[i0:i1 + 250].min() < 0.05
    assert log["tcp_pose_world"][i1, 1] - log["tcp_pose_world"][i0, 1] > 0.02
    # the commanded wrench saturated at h_max (FDCC's clip; the QP alone could not hold it)
    # and the tank stayed above T_min: assert_safe over the whole run
    assert_safe(s, log)


@pytest.mark.slow
def test_sensor_faults_while_executing_in_contact(board_run):
    s, tl, log = board_run
    t, g, f, code = log["t"], log["autonomy"], _force(log), log["sensor_fault"]
    rel = tl.releases[0]
    for kind, t0, d, _, _ in AUTO_FAULTS:
        k0 = int(round((rel + t0) / DT)) + 1
        k1 = int(round((rel + t0 + d) / DT)) + 1
        assert np.all(code[k0 - 50:k0] == 0) and np.all(code[k1:k1 + 50] == 0), kind
        assert np.count_nonzero(code[k0:k1]) == (k1 - k0 if kind != "dropped" else
                                                 (k1 - k0) // 2), kind
        sel = (t >= rel + t0) & (t < rel + t0 + d + 1.0)
        # the hold keeps the contact: the force stays near the 5 N target, still autonomous
        assert np.all(np.abs(f[sel] - 5.0) < 3.0), kind
        assert np.all(g[sel] >= 0.95), kind
    assert np.count_nonzero(code[t < rel + 4.9]) == 0  # no false alarm with noise on
