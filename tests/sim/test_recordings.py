"""Recorded motions: the shipped files (what the script makes, closed, slow and large, turning
about all three axes), the loader's one-line errors, the closure, the periodic replay, and a
file of several periods refused and cut to one."""

import math
import re

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.control.pose_math import (
    quat_error_rotation_vector,
    quat_to_rotation,
    rotation_to_quat,
    rpy_to_rotation,
)
from drake_vic.sim.make_recordings import RECORDINGS, make_all, recordings_dir
from drake_vic.sim.recordings import (
    CLOSURE_TOLERANCE_M,
    COLUMNS,
    QUATERNION_TOLERANCE,
    load_recording,
    save_recording,
)

DOWN = rotation_to_quat(rpy_to_rotation((math.pi, 0.0, 0.0)))


def _curve(th):
    """The ellipse and rocking tool at the phases ``th`` [rad]."""
    p = np.column_stack([0.03 * np.cos(th), 0.02 * np.sin(th), 0.001 * np.sin(2 * th)])
    q = np.array([rotation_to_quat(rpy_to_rotation((0.1 * math.sin(a), 0.05 * math.cos(a),
                                                    0.2 * math.sin(a))) @ quat_to_rotation(DOWN))
                  for a in th])
    return p, q


def _loop(n=200, period=4.0, gap=(0.0, 0.0, 0.0), flip_signs=False):
    """A small ellipse with a rocking tool, one period, ``gap`` added to the last point."""
    t = np.linspace(0.0, period, n + 1)
    p, q = _curve(2.0 * math.pi * t / period)
    p[-1] += gap
    q[-1] = q[0]
    if flip_signs:
        q[1::2] *= -1.0
    return t, p, q


def _write_csv(path, header, rows):
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(str(v) for v in r)
                                                        for r in rows) + "\n")
    return path


def test_shipped_recordings_are_what_the_script_makes(tmp_path):
    make_all(tmp_path)
    for name in RECORDINGS:
        shipped = load_recording(recordings_dir() / name)
        fresh = load_recording(tmp_path / name)
        np.testing.assert_allclose(shipped.t, fresh.t, atol=1e-9)
        np.testing.assert_allclose(shipped.p, fresh.p, atol=1e-9)
        np.testing.assert_allclose(shipped.q, fresh.q, atol=1e-9)


def test_shipped_recordings_slow_large_and_turning_about_every_axis():
    slow = load_recording(recordings_dir() / "table-slow-loop.csv")
    board = load_recording(recordings_dir() / "board-kidney.npz")
    assert slow.period >= 8.0
    extent = slow.p.max(axis=0) - slow.p.min(axis=0)
    assert max(extent[:2]) >= 0.20
    for rec in (slow, board):
        # several harmonics: the x coordinate's spectrum has more than one line
        spectrum = np.abs(np.fft.rfft(rec.p[:-1, 0] - rec.p[:-1, 0].mean()))
        assert np.sum(spectrum > 0.05 * spectrum.max()) >= 2
        # the tool turns about all three axes of the recording frame (> 5 deg each way)
        R0 = quat_to_rotation(rec.q[0])
        rv = np.array([_rotvec(R0.T @ quat_to_rotation(q)) for q in rec.q])
        rv_world = rv @ R0.T
        assert np.all(np.degrees(rv_world.max(axis=0) - rv_world.min(axis=0)) > 5.0)


def _rotvec(R):
    from drake_vic.control.pose_math import rotation_vector

    return rotation_vector(R)


def test_replay_is_periodic_and_passes_through_the_samples(tmp_path):
    t, p, q = _loop()
    rec = load_recording(save_recording(tmp_path / "r.npz", t, p, q))
    assert rec.period == 4.0
    for i in (0, 17, 100, 199):
        s = t[i] / 4.0
        p_i, R_i = rec.pose(s)
        np.testing.assert_allclose(p_i, p[i], atol=1e-12)
        np.testing.assert_allclose(R_i, quat_to_rotation(q[i]), atol=1e-12)
    for s in (0.0, 0.123, 0.5, 0.99):
        for k in (1, 2, -1):
            p_a, R_a = rec.pose(s)
            p_b, R_b = rec.pose(s + k)
            np.testing.assert_allclose(p_b, p_a, atol=1e-12)
            np.testing.assert_allclose(R_b, R_a, atol=1e-12)
    # between samples: close to the curve the samples came from (200 samples per period)
    th = 2.0 * math.pi * 0.3
    np.testing.assert_allclose(rec.pose(0.3)[0], [0.03 * math.cos(th), 0.02 * math.sin(th),
                                                  0.001 * math.sin(2 * th)], atol=1e-6)


def test_csv_and_npz_are_the_same_recording_and_quaternion_signs_do_not_matter(tmp_path):
    t, p, q = _loop()
    a = load_recording(save_recording(tmp_path / "a.csv", t, p, q))
    b = load_recording(save_recording(tmp_path / "b.npz", t, p, q))
    t2, p2, q2 = _loop(flip_signs=True)
    c = load_recording(save_recording(tmp_path / "c.npz", t2, p2, q2))
    for s in (0.0, 0.31, 0.77):
        np.testing.assert_allclose(a.pose(s)[0], b.pose(s)[0], atol=1e-6)  # CSV: 7 decimals
        np.testing.assert_allclose(a.pose(s)[1], b.pose(s)[1], atol=1e-6)
        np.testing.assert_allclose(c.pose(s)[1], b.pose(s)[1], atol=1e-12)


def test_a_small_gap_is_spread_over_the_period(tmp_path):
    gap = np.array([0.003, -0.002, 0.0])
    t, p, q = _loop(gap=gap)
    rec = load_recording(save_recording(tmp_path / "g.npz", t, p, q))
    # the replay is continuous at the wrap: just before the end is just after the start
    np.testing.assert_allclose(rec.pose(1.0 - 1e-9)[0], rec.pose(0.0)[0], atol=1e-9)
    # halfway through, half of the gap's correction: p(t) - (t / T) gap
    np.testing.assert_allclose(rec.p[100], p[100] - 0.5 * gap, atol=1e-15)


def test_columns_in_any_order_and_extra_columns(tmp_path):
    t, p, q = _loop(n=20)
    header = ["qz", "label", "t", "qy", "x", "qx", "y", "qw", "z"]
    cols = dict(zip(COLUMNS, [t, *p.T, *q.T]))
    rows = [[cols["qz"][i], "a", t[i], cols["qy"][i], p[i, 0], cols["qx"][i], p[i, 1],
             cols["qw"][i], p[i, 2]] for i in range(len(t))]
    rec = load_recording(_write_csv(tmp_path / "o.csv", header, rows))
    np.testing.assert_allclose(rec.p, p, atol=1e-15)


def _one_line(msg):
    assert "\n" not in msg
    return msg


@pytest.mark.parametrize("case, expected", [
    ("missing", "missing columns ['qz'] (expected t, x, y, z, qw, qx, qy, qz"),
    ("time", "time not increasing at sample 5"),
    ("quaternion", f"norm 0.9: expected a unit quaternion (norm within {QUATERNION_TOLERANCE}"),
    ("open", "not a closed curve: the last pose is 30.0 mm"),
    ("cell", "row 4, column y = 'abc': expected a number"),
    ("short", "2 samples: expected at least 4"),
    ("suffix", "expected a .csv or .npz file"),
    ("nofile", "no such file"),
])
def test_bad_files_get_one_line_errors(tmp_path, case, expected):
    t, p, q = _loop(n=20)
    rows = [[t[i], *p[i], *q[i]] for i in range(len(t))]
    header = list(COLUMNS)
    name = "bad.csv"
    if case == "missing":
        header = header[:-1]
        rows = [r[:-1] for r in rows]
    elif case == "time":
        rows[5][0] = rows[4][0]
    elif case == "quaternion":
        rows[3][4:8] = [0.9 * v for v in rows[3][4:8]]
    elif case == "open":
        rows[-1][1] += 0.03
    elif case == "cell":
        rows[2][2] = "abc"
    elif case == "short":
        rows = rows[:2]
    elif case == "suffix":
        name = "bad.txt"
    path = tmp_path / name
    if case != "nofile":
        _write_csv(path, header, rows)
    with pytest.raises(ConfigError) as info:
        load_recording(path, "demonstrations[1]", shown="rec/bad.csv")
    msg = _one_line(str(info.value))
    assert msg.startswith("demonstrations[1].recording = 'rec/bad.csv': "), msg
    assert expected in msg, msg


def test_closure_tolerance_is_the_stated_one(tmp_path):
    t, p, q = _loop(gap=(0.9 * CLOSURE_TOLERANCE_M, 0.0, 0.0))
    load_recording(save_recording(tmp_path / "ok.npz", t, p, q))
    t, p, q = _loop(gap=(1.1 * CLOSURE_TOLERANCE_M, 0.0, 0.0))
    with pytest.raises(ConfigError, match="not a closed curve"):
        load_recording(save_recording(tmp_path / "no.npz", t, p, q))


# a person's cycles of that curve, recorded at 50 Hz: 20 s, the lengths +-8 % around 4 s
CYCLES = (4.0, 3.7, 4.3, 3.9, 4.1)


def _person(cycles=CYCLES, rate=50.0, noise=2e-4):
    """Several recorded periods of :func:`_curve`, each at its own length, with 0.2 mm of
    seeded position noise (the last sample closes the last cycle)."""
    starts = np.r_[0.0, np.cumsum(cycles)]
    t = np.arange(0.0, starts[-1] + 1e-9, 1.0 / rate)
    k = np.minimum(np.searchsorted(starts, t, side="right") - 1, len(cycles) - 1)
    th = 2.0 * math.pi * (t - starts[k]) / np.asarray(cycles)[k]
    p, q = _curve(th)
    p += np.random.default_rng(3).normal(0.0, noise, p.shape)
    return t, p, q


def test_a_file_of_several_periods_is_refused_with_their_number_and_length(tmp_path):
    from drake_vic.sim.recordings import repetition

    t, p, q = _person()
    count, period = repetition(t, p, q)
    # by hand: 20 s of five cycles of 3.7-4.3 s, 4 s on average
    assert 3.7 <= period <= 4.3 and 4.6 <= count <= 5.4
    path = save_recording(tmp_path / "person.csv", t, p, q)
    with pytest.raises(ConfigError) as info:
        load_recording(path, "demonstrations[0]", shown="person.csv")
    msg = _one_line(str(info.value))
    assert msg.startswith("demonstrations[0].recording = 'person.csv': holds ~"), msg
    # the cut command names the file by its full path (the scenario's is relative to it)
    assert "periods of ~" in msg and f"recordings cut {path} ONE_PERIOD.csv" in msg, msg
    # an open end (the person stopped mid-stroke) says the same, not "not a closed curve"
    cut = t <= 18.0
    with pytest.raises(ConfigError, match="holds ~4.5 periods"):
        load_recording(save_recording(tmp_path / "open.npz", t[cut], p[cut], q[cut]))


def test_one_period_does_not_repeat_within_itself():
    from drake_vic.sim.recordings import repetition

    assert repetition(*_loop()) is None
    # a figure-eight: its y runs at twice the frequency, its pose does not repeat at T / 2
    t = np.linspace(0.0, 2.0, 201)
    w = math.pi
    p = np.column_stack([0.03 * np.sin(w * t), 0.015 * np.sin(2 * w * t), 0.0 * t])
    assert repetition(t, p, np.tile(DOWN, (len(t), 1))) is None
    for name in RECORDINGS:
        r = load_recording(recordings_dir() / name)
        assert repetition(r.t, r.p, r.q) is None


def test_cut_writes_one_period_that_loads_and_lies_on_the_curve(tmp_path, capsys):
    from drake_vic.sim.recordings import main

    t, p, q = _person()
    src = save_recording(tmp_path / "person.csv", t, p, q)
    out = tmp_path / "one.csv"
    assert main(["cut", str(src), str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    rec = load_recording(out)
    assert min(CYCLES) - 0.1 <= rec.period <= max(CYCLES) + 0.1
    # every cut pose is a pose of the curve: within the noise (and the spread closure gap)
    # of the nearest of 20000 points of it
    dense_p, dense_q = _curve(np.linspace(0.0, 2.0 * math.pi, 20000, endpoint=False))
    for s in np.linspace(0.0, 1.0, 40, endpoint=False):
        p_s, R_s = rec.pose(s)
        j = int(np.argmin(np.linalg.norm(dense_p - p_s, axis=1)))
        assert np.linalg.norm(dense_p[j] - p_s) < 2e-3
        angle = np.linalg.norm(quat_error_rotation_vector(dense_q[j], rotation_to_quat(R_s)))
        assert angle < math.radians(2.0)


def test_cut_errors(tmp_path):
    from drake_vic.sim.recordings import cut_period, main

    with pytest.raises(ValueError, match="do not repeat"):
        cut_period(*_loop())
    # five periods: each has room for its end (the last starts 20 - 16 s before the end)
    with pytest.raises(ValueError, match=r"cycle = 7: expected 0 \.\. 4"):
        cut_period(*_person(), cycle=7)
    src = save_recording(tmp_path / "one.csv", *_loop())
    with pytest.raises(SystemExit) as info:
        main(["cut", str(src), str(tmp_path / "out.csv")])
    assert info.value.code == 2


def _period_of_cut(t, a, b):
    return float(t[b] - t[a])


def test_cut_two_periods_a_rest_before_and_the_last_period(tmp_path):
    from drake_vic.sim.recordings import cut_period, repetition

    # exactly two periods of unequal length: both can be cut, each about its own length
    t, p, q = _person(cycles=(4.4, 3.6))
    count, _ = repetition(t, p, q)
    assert count == pytest.approx(2.0, abs=0.1)
    for cycle in (0, 1):
        a, b = cut_period(t, p, q, cycle)
        assert 3.6 - 0.3 <= _period_of_cut(t, a, b) <= 4.4 + 0.3
    # a 3 s rest at the first pose before four periods (a person who waits, then wipes):
    # still several periods, and the cut starts in the motion, not in the rest
    t4, p4, q4 = _person(cycles=(4.0, 3.8, 4.2, 4.0))
    rest = np.arange(0.0, 3.0, 0.02)
    t = np.r_[rest, t4 + 3.0]
    p = np.r_[np.tile(p4[0], (len(rest), 1)), p4]
    q = np.r_[np.tile(q4[0], (len(rest), 1)), q4]
    count, period = repetition(t, p, q)
    assert count == pytest.approx(4.0, abs=0.25) and 3.8 <= period <= 4.2
    for cycle in (0, 3):  # the first and the last period
        a, b = cut_period(t, p, q, cycle)
        assert t[a] >= 3.0 - 0.02 and 3.5 <= _period_of_cut(t, a, b) <= 4.5
    path = save_recording(tmp_path / "waits.csv", t, p, q)
    with pytest.raises(ConfigError, match="holds ~4"):
        load_recording(path)


def test_cut_cycle_counts_from_the_motion_not_the_file(tmp_path, capsys):
    from drake_vic.sim.recordings import cut_period, main

    # a 6 s rest (1.5 periods) at the first pose, then five periods of 4 s each: period K of
    # the motion (0-based) spans t = 6 + 4K .. 6 + 4K + 4 s, by construction. Counted from
    # the file's start instead, cycle K would start 6 s (1.5 periods) earlier.
    t5, p5, q5 = _person(cycles=(4.0,) * 5)
    rest = np.arange(0.0, 6.0, 0.02)
    t = np.r_[rest, t5 + 6.0]
    p = np.r_[np.tile(p5[0], (len(rest), 1)), p5]
    q = np.r_[np.tile(q5[0], (len(rest), 1)), q5]
    for cycle in range(5):
        a, b = cut_period(t, p, q, cycle)
        start = 6.0 + 4.0 * cycle
        assert start - 0.3 <= t[a] < start + 4.0 + 0.3, (cycle, t[a])
        assert 3.7 <= _period_of_cut(t, a, b) <= 4.3
    a, b = cut_period(t, p, q, 3)
    src = save_recording(tmp_path / "waits.csv", t, p, q)
    assert main(["cut", str(src), str(tmp_path / "one.csv"), "--cycle", "3"]) == 0
    assert f"rows {a}-{b} of waits.csv" in capsys.readouterr().out


def test_one_period_of_the_formula_shapes_does_not_repeat():
    from drake_vic.sim.recordings import repetition

    t = np.linspace(0.0, 4.0, 401)
    w = 2.0 * math.pi / 4.0
    down = np.tile(DOWN, (len(t), 1))
    zero = 0.0 * t
    for p in (np.column_stack([0.1 * np.sin(w * t), zero, zero]),  # a line from its middle
              np.column_stack([0.1 * np.cos(w * t), zero, zero]),  # ... from its end
              np.column_stack([0.03 * np.cos(w * t), 0.03 * np.sin(w * t), zero])):  # circle
        assert repetition(t, p, down) is None
    tilt = np.array([rotation_to_quat(rpy_to_rotation((math.pi + 0.26 * math.sin(w * s), 0, 0)))
                     for s in t])  # fmt: skip
    assert repetition(t, np.column_stack([0.06 * np.sin(w * t), zero, zero]), tilt) is None


def test_cut_refuses_bad_input_in_one_line_and_writes_nothing(tmp_path, capsys):
    from drake_vic.sim.recordings import main

    t, p, q = _person()
    q = q.copy()
    middle = len(t) // 2
    q[middle] *= 0.9  # a quaternion of norm 0.9 in the middle period
    src = save_recording(tmp_path / "badq.csv", t, p, q)
    good = save_recording(tmp_path / "good.npz", *_person())
    out = tmp_path / "one.csv"
    cases = [
        ([str(src), str(out)], f"sample {middle}: quaternion"),  # the source's own row
        ([str(tmp_path / "nope.csv"), str(out)], "nope.csv: no such file"),
        ([str(good), str(tmp_path / "one.txt")], "expected a .csv or .npz file to write"),
        ([str(good), str(tmp_path / "no" / "one.csv")], "no such folder"),
        ([str(good), str(good)], "the file to write is the recording to cut"),
    ]
    for args, expected in cases:
        with pytest.raises(SystemExit) as info:
            main(["cut", *args])
        assert info.value.code == 2
        err = capsys.readouterr().err
        assert expected in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() and good.exists()
    assert sorted(f.name for f in tmp_path.iterdir()) == ["badq.csv", "good.npz"]


def test_a_tool_turning_a_whole_turn_per_period_repeats_every_period():
    from drake_vic.sim.recordings import repetition

    # three 4 s periods, the tool turning 360 deg about its axis in each: the quaternion
    # reads -q after one period, the pose (and the rotation matrix) repeats every period
    t = np.arange(0.0, 12.0 + 1e-9, 0.02)
    th = 2.0 * math.pi * t / 4.0
    p = np.column_stack([0.03 * np.cos(th), 0.02 * np.sin(th), 0.0 * t])
    q = np.array([rotation_to_quat(quat_to_rotation(DOWN) @ rpy_to_rotation((0.0, 0.0, a)))
                  for a in th])  # fmt: skip
    count, period = repetition(t, p, q)
    assert period == pytest.approx(4.0, abs=0.05) and count == pytest.approx(3.0, abs=0.1)


# ---- recordings as robots log them: a header's names or a stated order, any frame -------

TILT_DEG = 54.0
AXIS = np.array([math.cos(0.7), math.sin(0.7), 0.0])  # the horizontal axis of the tilt


def _rodrigues(u, angle):
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def _surface_motion(n=600, period=8.0, bump=0.0):
    """A closed 3-D-ish path in its surface's frame S, x and y at harmonics 1-3, the press z
    at 4 and 5 (orthogonal to them over the period: S's xy is its least-squares plane), the
    tool turning about all axes; ``bump`` [m] a raised cosine out of the plane at t ~ T/4."""
    t = np.linspace(0.0, period, n + 1)
    th = 2.0 * math.pi * t / period
    p = np.column_stack([
        0.08 * np.sin(th) + 0.02 * np.sin(2 * th + 0.4) + 0.006 * np.cos(3 * th),
        0.07 * np.cos(th + 0.3) + 0.015 * np.sin(3 * th),
        0.003 * np.sin(4 * th + 1.0) + 0.002 * np.cos(5 * th)])
    p[:, 2] += bump * np.where(np.abs(th - 1.6) < 0.4, 0.5 + 0.5 * np.cos(np.pi * (th - 1.6)
                                                                             / 0.4), 0.0)
    R = [rpy_to_rotation((0.2 * math.sin(a), 0.15 * math.sin(2 * a + 0.5),
                          0.5 * math.sin(a) + 0.1 * math.cos(3 * a))) @ quat_to_rotation(DOWN)
         for a in th]
    return t, p, R


def _to_base(p, R):
    """The motion in a robot's base B: the plane tilted TILT_DEG about AXIS, moved."""
    R_BS = _rodrigues(AXIS, math.radians(TILT_DEG))
    return R_BS, np.array([0.4, -0.2, 0.3]) + p @ R_BS.T, [R_BS @ Ri for Ri in R]


def _log_rows(t, p_B, R_B):
    """Rows t, x, y, z, qx, qy, qz, qw with qw >= 0 (signs flip from row to row)."""
    rows = []
    for ti, pi, Ri in zip(t, p_B, R_B):
        w, x, y, z = rotation_to_quat(Ri)
        s = 1.0 if w >= 0 else -1.0
        rows.append([ti + 100.0, *pi, s * x, s * y, s * z, s * w])
    return rows


def _in_plane_rotation(R_BS):
    """By hand: the fitted frame keeps the projection of base x onto the plane, which in S
    is (R_BS^T e_x)'s x, y: the fitted frame is S turned by its angle phi about S z."""
    v = R_BS.T @ np.array([1.0, 0.0, 0.0])
    return rpy_to_rotation((0.0, 0.0, math.atan2(v[1], v[0])))


def test_a_robot_log_on_a_tilted_plane_is_placed_as_the_formula_says(tmp_path):
    t, p_S, R_S = _surface_motion()
    R_BS, p_B, R_B = _to_base(p_S, R_S)
    path = _write_csv(tmp_path / "log.csv", ["timestamp", "x", "y", "z", "qx", "qy", "qz",
                                             "qw"], _log_rows(t, p_B, R_B))
    rec = load_recording(path, frame="fit")
    assert rec.fit.tilt_deg == pytest.approx(TILT_DEG, abs=0.1)
    # the formula's poses in the fitted frame: S turned by phi, about the path's mean
    R_SR = _in_plane_rotation(R_BS)
    expected_p = (p_S - p_S[:-1].mean(axis=0)) @ R_SR  # R_SR^T (p_S - mean)
    np.testing.assert_allclose(rec.p, expected_p, atol=1e-4)
    angles = [np.linalg.norm(quat_error_rotation_vector(rotation_to_quat(R_SR.T @ Ri), qi))
              for Ri, qi in zip(R_S, rec.q)]
    assert math.degrees(max(angles)) < 0.05
    # the residual out of the plane is the press z's: RMS sqrt(0.003^2 + 0.002^2) / sqrt(2)
    assert rec.fit.rms_m == pytest.approx(math.sqrt((0.003**2 + 0.002**2) / 2), rel=0.01)
    # without a header, the order stated; its t, x, y, z and quaternion give the same poses
    rows = _log_rows(t, p_B, R_B)
    plain = tmp_path / "plain.csv"
    plain.write_text("\n".join(",".join(repr(float(v)) for v in r) for r in rows) + "\n")
    same = load_recording(plain, quaternion="xyzw", frame="fit")
    np.testing.assert_allclose(same.p, rec.p, atol=1e-12)
    np.testing.assert_allclose(same.q, rec.q, atol=1e-12)
    # read as wxyz, the same numbers are other rotations: refused or placed elsewhere
    try:
        wrong = load_recording(plain, frame="fit")
    except ConfigError:
        pass
    else:
        assert not np.allclose(wrong.q, rec.q, atol=1e-3)


def test_a_path_bumping_out_of_its_plane_is_refused_naming_the_residual(tmp_path):
    t, p_S, R_S = _surface_motion(bump=0.03)
    _, p_B, R_B = _to_base(p_S, R_S)
    path = _write_csv(tmp_path / "bump.csv", ["t", "x", "y", "z", "qx", "qy", "qz", "qw"],
                      _log_rows(t, p_B, R_B))
    with pytest.raises(ConfigError) as info:
        load_recording(path, "demonstrations[0]", shown="bump.csv", frame="fit")
    msg = _one_line(str(info.value))
    # by hand: the bump's top is ~3 cm above the mean plane (the plane shifted by its mean,
    # 3 cm x 0.4 / (2 pi) ~ 2 mm, and the press's few mm): 25-35 mm
    found = re.search(r"not planar: sample (\d+) is ([\d.]+) mm off the path's mean plane", msg)
    assert found, msg
    assert 25.0 < float(found.group(2)) < 35.0, msg
    assert abs(t[int(found.group(1))] - 1.6 * 8.0 / (2 * math.pi)) < 0.2, msg
    assert "expected within 20 mm of it" in msg, msg


def test_a_tool_far_from_the_fitted_normal_is_refused(tmp_path):
    t, p_S, R_S = _surface_motion()
    tipped = [Ri @ rpy_to_rotation((math.radians(50.0), 0.0, 0.0)) for Ri in R_S]
    _, p_B, R_B = _to_base(p_S, tipped)
    path = _write_csv(tmp_path / "tip.csv", ["t", "x", "y", "z", "qx", "qy", "qz", "qw"],
                      _log_rows(t, p_B, R_B))
    with pytest.raises(ConfigError) as info:
        load_recording(path, frame="fit")
    assert "the TCP z axis turns" in str(info.value)
    assert "from the inward normal of the path's mean plane" in str(info.value)


def test_header_names_in_common_spellings_and_wrong_ones_listed(tmp_path):
    t, p, q = _loop(n=20)
    rows = [[t[i], *p[i], *q[i, 1:], q[i, 0]] for i in range(len(t))]
    ros = ["Time [s]", "pose.position.x", "pose.position.y", "pose.position.z",
           "pose.orientation.x", "pose.orientation.y", "pose.orientation.z",
           "pose.orientation.w"]
    rec = load_recording(_write_csv(tmp_path / "ros.csv", ros, rows))
    np.testing.assert_allclose(rec.p, p, atol=1e-15)
    np.testing.assert_allclose(rec.q, load_recording(save_recording(
        tmp_path / "ref.csv", t, p, q)).q, atol=1e-7)
    wrong = ["time", "x", "y", "z", "a", "b", "c", "d"]
    with pytest.raises(ConfigError) as info:
        load_recording(_write_csv(tmp_path / "wrong.csv", wrong, rows))
    msg = _one_line(str(info.value))
    assert "missing columns ['qw', 'qx', 'qy', 'qz']" in msg, msg
    assert "accepted names: t: t|time|timestamp" in msg and "qw: qw|q_w" in msg, msg
    with pytest.raises(ConfigError) as info:
        load_recording(_write_csv(tmp_path / "twice.csv", ["t", "time", *wrong[1:4], "qw",
                                                           "qx", "qy"], rows))
    assert "columns 't' and 'time' both name t" in str(info.value)
    plain = tmp_path / "seven.csv"
    plain.write_text("\n".join(",".join(str(v) for v in r[:7]) for r in rows) + "\n")
    with pytest.raises(ConfigError) as info:
        load_recording(plain)
    assert "no header and 7 columns: expected 8 (t, x, y, z, qw, qx, qy, qz" in str(info.value)


def test_a_file_in_the_surface_frame_is_read_as_before():
    # frame surface (the default) does not move the samples: they are the file's, as read
    rec = load_recording(recordings_dir() / "board-kidney.npz")
    with np.load(recordings_dir() / "board-kidney.npz") as data:
        assert np.array_equal(rec.p[:-1], np.column_stack([data["x"], data["y"],
                                                          data["z"]])[:-1])
    assert rec.fit is None


def test_the_shipped_robot_log_is_placed_on_its_54_degree_plane():
    from drake_vic.sim.make_recordings import robot_logged_surface, robot_plane_rotation

    rec = load_recording(recordings_dir() / "robot-logged.csv", frame="fit")
    assert rec.fit.tilt_deg == pytest.approx(54.0, abs=0.1)
    t, p_S, q_S = robot_logged_surface()
    R_SR = _in_plane_rotation(robot_plane_rotation())
    np.testing.assert_allclose(rec.p, (p_S - p_S[:-1].mean(axis=0)) @ R_SR, atol=1e-4)
