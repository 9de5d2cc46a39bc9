"""The ``drake-vic`` command as a user runs it: help, version, errors without tracebacks,
no silent overwrite, and a short run that writes every promised file."""

import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

import drake_vic


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "drake_vic", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=600)


def test_help_and_version():
    r = _cli("--help")
    assert r.returncode == 0 and "run" in r.stdout
    r = _cli("--version")
    assert r.returncode == 0 and drake_vic.__version__ in r.stdout


def test_bad_scenario_exits_nonzero_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("demonstrations:\n  - {period: -2.0}\n")
    r = _cli("run", str(bad), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert str(bad) in r.stderr and "demonstrations[0].period" in r.stderr
    r = _cli("run", "no-such-scenario")
    assert r.returncode == 2 and "Traceback" not in r.stderr


def _one_line_error(r, command="run"):
    """A bad input's answer: status 2 and exactly one line on stderr, no traceback."""
    assert r.returncode == 2, (r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"drake-vic {command}: error: "), r.stderr
    return lines[0]


# Each row: what a user wrote in a scenario, and what the one line must say
@pytest.mark.parametrize("demo, says", [
    ("{period: fast}", "bad.yaml:2: demonstrations[0].period = fast: expected a number"),
    ("{perod: 3}", "demonstrations[0].perod: unknown field; did you mean 'period'? allowed: "
     "name, shape,"),
    ("{shape: circle, size: zero}", "demonstrations[0].size = zero: expected a list"),
])
def test_bad_field_is_one_line(tmp_path, demo, says):
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"demonstrations:\n  - {demo}\n")
    line = _one_line_error(_cli("run", str(bad), "--out", str(tmp_path / "out")))
    assert says in line and str(bad) in line


def test_out_on_a_file_or_under_one_is_one_line(tmp_path):
    a_file = tmp_path / "a_file"
    a_file.write_text("mine")
    line = _one_line_error(_cli("run", "edge", "--duration", "0.1", "--out", str(a_file)))
    assert line.endswith(f"--out {a_file}: is a file; expected a directory (a new one, or "
                         "an empty one)")
    line = _one_line_error(_cli("run", "edge", "--duration", "0.1",
                                "--out", str(a_file / "sub")))
    assert line.endswith(f"--out {a_file / 'sub'}: cannot write there (Not a directory)")
    line = _one_line_error(_cli("sweep", "quick", "--out", str(a_file)), "sweep")
    assert f"--out {a_file}: is a file" in line
    assert a_file.read_text() == "mine"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into a read-only directory")
def test_out_in_a_read_only_directory_is_one_line(tmp_path):
    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        line = _one_line_error(_cli("run", "edge", "--duration", "0.1",
                                    "--out", str(locked / "out")))
    finally:
        locked.chmod(0o700)
    assert "cannot write there (Permission denied)" in line


def test_sweep_without_its_extra_says_what_to_install(tmp_path):
    # pandas made unimportable (None in sys.modules), as where the extra is not installed
    code = ("import sys; sys.modules['pandas'] = None; from drake_vic.cli import main; "
            f"sys.exit(main(['sweep', 'quick', '--out', {str(tmp_path / 'sweep')!r}]))")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       timeout=600)
    line = _one_line_error(r, "sweep")
    assert line.startswith("drake-vic sweep: error: pandas not installed")
    assert line.endswith('pip install -e ".[sweep]"')
    assert not (tmp_path / "sweep" / "results.parquet").exists()


def test_existing_output_is_not_overwritten(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "log.npz").write_bytes(b"precious")
    r = _cli("run", "edge", "--duration", "0.1", "--out", str(out))
    assert r.returncode == 2 and "--force" in r.stderr
    assert (out / "log.npz").read_bytes() == b"precious"


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "edge"
    r = _cli("run", "edge", "--duration", "1.0", "--out", str(out), "--quiet")
    return r, out


def test_short_run_writes_everything(short_run):
    r, out = short_run
    assert r.returncode == 0, r.stderr
    for name in ["log.npz", "summary.json", "figure.png", "scenario.yaml"]:
        assert (out / name).is_file(), name
    log = np.load(out / "log.npz")
    required = ["t", "pose", "pose_desired", "wrench_measured", "contact_wrench",
                "operator_wrench", "stiffness", "damping", "tank_energy", "tank_power",
                "tank_power_filtered", "autonomy", "learning_factor", "period",
                "operator_grasping", "phase", "phase_names"]
    for key in required:
        assert key in log.files, key
    # 1 s at the 2 ms control rate: samples at 0, 2, ..., 1000 ms
    assert log["t"].shape == (501,)
    np.testing.assert_allclose(np.diff(log["t"]), 0.002, atol=1e-9)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["complete"] is True
    assert summary["scenario"] == "edge"
    assert summary["simulated_time_s"] == pytest.approx(1.0)
    assert "tasks" not in summary  # no library: nothing read, nothing stored


def test_learned_in_words():
    from drake_vic.cli import _learned_in_words

    assert _learned_in_words({"learned": True, "autonomous_at_release": True}) == (
        "learned: autonomous by the release")
    assert _learned_in_words({"learned": True, "autonomous_at_release": False}) == (
        "learned: autonomous after the release")
    assert "not released yet" in _learned_in_words(
        {"learned": None, "learned_note": "not released yet (the log ends in the teaching)"})
    text = _learned_in_words({
        "learned": False, "not_learned_reasons": ["gamma 0.02 below 0.95 at release",
                                                  "period not settled"],
        "after_release": {"gamma_max": 0.03, "stiffness_median_N_per_m": 1.2,
                          "tcp_max_distance_from_release_mm": 4.3,
                          "tcp_distance_from_release_at_end_mm": 2.0,
                          "tcp_moved_in_2s_after_let_go_mm": 0.44}})
    assert text == ("NOT LEARNED: gamma 0.02 below 0.95 at release; period not settled. "
                    "After the release: gamma at most 0.03, median stiffness 1 N/m, the TCP at "
                    "most 4.3 mm from where the release began (2.0 mm at the end), 0.4 mm in "
                    "the 2 s after the hand let go")


def test_printed_summary_judges_each_figure_against_the_acceptance_bounds():
    from drake_vic.cli import summary_lines

    # a user's own 4 cm circle: tracked well, in the band, but pressing 3.42 N (5 +- 1 N
    # is allowed); the second grasp took 2.5 s to give the robot back (<= 2 s allowed)
    auto = {"name": "auto:circle", "kind": "autonomous", "period_estimated_s": 3.52,
            "period_demonstrated_s": 3.5, "time_release_to_autonomy_s": 0.4,
            "period_error_pct": 0.57, "tracking_rms_plane_mm": 0.46,
            "force_median_N": 3.42, "force_in_band_fraction": 1.0, "learned": True,
            "autonomous_at_release": True}
    summary = {"phases": [
        {"name": "standstill", "kind": "standstill"},
        {"name": "teach:circle", "kind": "teach", "time_grasp_to_teaching_s": 0.1},
        auto,
        {"name": "teach:again", "kind": "teach", "time_grasp_to_teaching_s": 2.5},
        {"name": "auto:again", "kind": "autonomous", "period_error_pct": 2.5},
    ], "constraint_violations": {"tank_below_T_min": 3, "power_below_rho": 0},
        "T_min_J": 0.1, "rho_W": -2.5, "rho_p_W": -1.1, "rho_q_W": -1.4}
    lines = [" ".join(line.split()) for line in summary_lines(summary)]
    assert lines[:11] == [
        "teach:circle",  # its teaching figures, none in this summary
        "periods to autonomy - ≤ 5 not measured",
        "period at release - ≤ 2 % not measured",
        "channel changes - ≤ 1 not measured",
        "auto:circle: period estimated 3.52 s, demonstrated 3.50 s; release to autonomy 0.4 s",
        "period error 0.6 % ≤ 2 % pass",
        "tracking RMS 0.46 mm < 2 mm pass",
        "path from taught - ≤ 3 mm not measured",
        "force median 3.42 N 5 ± 1 N FAIL",
        "in the 5 ± 5 N band 100 % ≥ 90 % pass",
        "learned: autonomous by the release",
    ]
    assert "grasp → γ ≤ 0.05 2.50 s ≤ 2 s FAIL" in lines  # the second grasp only
    assert not any("0.10 s" in line for line in lines)  # the first grasp is not judged
    assert "period error 2.5 % ≤ 2 % FAIL" in lines
    assert "tracking RMS - < 2 mm not measured" in lines
    assert lines[-1] == ("violations: 3 cycles with the tank below T_min = 0.1 J, no cycle "
                         "with its translational power below rho_p = -1.1 W or its rotational "
                         "below rho_q = -1.4 W (recomputed from the log) FAIL")


def _replay_messages(html: str) -> list[dict]:
    """The Meshcat commands a replay.html embeds (base64 msgpack, one per fetch)."""
    import base64

    msgpack = pytest.importorskip("msgpack")
    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)',
                       html)
    return [msgpack.unpackb(base64.b64decode(b)) for b in blobs]


@pytest.fixture(scope="module")
def replay_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("replay") / "edge"
    r = _cli("run", "edge", "--duration", "1.0", "--replay", "--quiet", "--no-figure",
             "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "Meshcat:" not in r.stdout  # no live view was asked for
    return out / "replay.html"


def test_replay_is_written_without_a_live_view_and_animates_the_robot(replay_run):
    messages = _replay_messages(replay_run.read_text())
    objects = {m["path"] for m in messages if m["type"] == "set_object"}
    links = ["base_link", "shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link",
             "wrist_2_link", "wrist_3_link"]  # the UR5e's seven links
    for link in links:
        assert any(f"/illustration/ur5e/{link}/" in p for p in objects), link
    (animation,) = [m for m in messages if m["type"] == "set_animation"]
    wrist = next(a["clip"] for a in animation["animations"]
                 if a["path"].endswith("/illustration/ur5e/wrist_3_link"))
    last = max(k["time"] for track in wrist["tracks"] for k in track["keys"])
    assert last / wrist["fps"] == pytest.approx(1.0, abs=1.0 / wrist["fps"])  # the 1 s run


def test_replay_opens_in_a_headless_browser_with_the_robot(replay_run, tmp_path):
    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("no chromium on PATH to open replay.html headless")
    r = subprocess.run([browser, "--headless=new", "--no-sandbox", "--disable-gpu",
                        "--disable-background-networking", f"--user-data-dir={tmp_path}",
                        "--virtual-time-budget=15000", "--dump-dom",
                        replay_run.as_uri()], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    # Meshcat's controls list the scene tree: the robot's folder is there once loaded
    assert "ur5e" in r.stdout and "wrist_3_link" in r.stdout


def test_a_task_library_is_read_and_written_back(tmp_path):
    # a first run creates the library (1 s: nothing taken over, so no task in it); the
    # summary records the digest of what it was given
    tasks = tmp_path / "tasks"
    r = _cli("run", "edge", "--duration", "1.0", "--out", str(tmp_path / "a"), "--quiet",
             "--no-figure", "--tasks", str(tasks))
    assert r.returncode == 0, r.stderr
    manifest = json.loads((tasks / "library.json").read_text())
    assert manifest == {"format": 1, "tasks": []}
    summary = json.loads((tmp_path / "a" / "summary.json").read_text())
    import hashlib

    assert summary["tasks"]["library_digest"] == hashlib.sha256().hexdigest()  # empty
    assert summary["tasks"]["stored"] == []


def test_a_broken_task_library_is_one_line(tmp_path):
    tasks = tmp_path / "tasks"
    tasks.mkdir()
    (tasks / "library.json").write_text("{broken")
    line = _one_line_error(_cli("run", "edge", "--duration", "0.1", "--out",
                                str(tmp_path / "a"), "--tasks", str(tasks)))
    assert "library.json" in line
