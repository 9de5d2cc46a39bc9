"""Scenario files: the shipped ones load, bad ones are rejected naming the file and the
field, the timeline is the one worked out by hand, and the two parameter profiles are
what the README says they are."""

import dataclasses
import math

import pytest

from drake_vic.config_util import ConfigError
from drake_vic.experiment.scenario import (
    PROFILES,
    ControllerConfig,
    build_timeline,
    controller_profile,
    load_scenario,
    scenario_names,
)

SHIPPED = {"paper-wiping", "edge", "circle", "board-disturbance", "tilted"}


def test_shipped_scenarios_load():
    assert SHIPPED <= set(scenario_names())
    for name in scenario_names():
        s = load_scenario(name)
        assert s.name == name
        assert s.profile in PROFILES


def test_paper_wiping_is_the_papers_sequence():
    s = load_scenario("paper-wiping")
    tl = build_timeline(s)
    assert tl.phase_names == ["standstill", "teach:edge", "auto:edge", "teach:circle",
                              "auto:circle", "teach:tilted", "auto:tilted"]
    assert [d.surface for d in s.demonstrations] == ["table", "board", "tslot"]
    assert s.demonstrations[2].shape == "tilt" and s.demonstrations[2].tilt_deg > 0
    # the board is moved while the circle runs alone
    assert s.board_moves and s.board_moves[0].after_demonstration == 1


def test_timeline_by_hand(tmp_path):
    f = tmp_path / "s.yaml"
    f.write_text("""
standstill: 2.0
operator: {approach_time: 1.5}
demonstrations:
  - {name: a, period: 4.0, cycles: 3, autonomous_duration: 10.0}
  - {name: b, shape: circle, surface: board, size: [0.05], period: 5.0, cycles: 2,
     autonomous_duration: 7.0}
""")
    tl = build_timeline(load_scenario(f))
    # grasp a at 2.0, path from 3.5, release 3.5 + 12 = 15.5, alone until 25.5;
    # grasp b at 25.5, path from 27.0, release 27 + 10 = 37.0, alone until 44.0
    assert [(p.name, p.start, p.end) for p in tl.phases] == [
        ("standstill", 0.0, 2.0), ("teach:a", 2.0, 15.5), ("auto:a", 15.5, 25.5),
        ("teach:b", 25.5, 37.0), ("auto:b", 37.0, 44.0)]
    assert tl.releases == [15.5, 37.0]
    assert tl.segments[1].path_start_time == 27.0
    assert tl.duration == 44.0


@pytest.mark.parametrize("text, field", [
    ("bogus_field: 1\n", "bogus_field"),
    ("standstill: fast\n", "bad.yaml:1: standstill = fast: expected a number"),
    ("demonstrations:\n  - {period: -1.0}\n", "demonstrations[0].period"),
    ("demonstrations:\n  - {surface: floor}\n", "demonstrations[0].surface"),
    ("demonstrations:\n  - {center: [0.1]}\n", "demonstrations[0].center"),
    ("profile: fancy\n", "profile"),
    ("controller:\n  tank:\n    T_min: -1.0\n", "T_min"),
    ("controller:\n  dmp:\n    forgetting_factor: 1.5\n", "forgetting_factor"),
    ("controller:\n  fdcc:\n    stuck_samples: [2]\n", "stuck_samples"),
    ("board_moves:\n  - {after_demonstration: 3}\n", "board_moves[0].after_demonstration"),
    ("demonstrations: []\n", "demonstrations"),
])
def test_bad_scenario_names_file_and_field(tmp_path, text, field):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert str(f) in msg
    assert field in msg


# Each row: a bad input a user wrote, and the one line it must give (worked out from the
# schema by hand: the file and line, the field's full path, the value, what is allowed).
@pytest.mark.parametrize("text, expected", [
    ("demonstrations:\n  - name: c\n    period: fast\n",
     "bad.yaml:3: demonstrations[0].period = fast: expected a number (default 4.0)"),
    ("demonstrations:\n  - name: c\n    perod: 3\n",
     "bad.yaml:3: demonstrations[0].perod: unknown field; did you mean 'period'? allowed: "
     "name, shape, surface, center, size, direction_deg, yaw_deg, period, cycles, "
     "press_depth, tilt_deg, autonomous_duration, recording, quaternion, frame, human"),
    ("demonstrations:\n  - {center: 0.1}\n",
     "bad.yaml:2: demonstrations[0].center = 0.1: expected a list of numbers in brackets "
     "(default [0.0, 0.0])"),
    ("demonstrations:\n  - {human: {perid_jitter: 0.1}}\n",
     "bad.yaml:2: demonstrations[0].human.perid_jitter: unknown field; did you mean "
     "'period_jitter'?"),
    ("controller:\n  tank:\n    T_mni: 0.2\n",
     "bad.yaml:3: controller.tank.T_mni: unknown field; did you mean 'T_min'?"),
    ("controller:\n  fdcc: {stuck_samples: [2]}\n",
     "bad.yaml:2: controller.fdcc.stuck_samples = [2]: expected an integer (default 0)"),
    ("demonstrations: {name: c}\n",
     "bad.yaml:1: demonstrations = {name: c}: expected a list of DemonstrationConfig "
     "mappings, one per '- ' item"),
    # values out of range or not among the choices: the line of the field, found by its path
    ("demonstrations:\n  - name: c\n    shape: circle\n    period: -1.0\n",
     "bad.yaml:4: demonstrations[0].period = -1.0: expected > 0"),
    ("demonstrations:\n  - name: c\n    shape: circel\n",
     "bad.yaml:3: demonstrations[0].shape = 'circel': expected one of ('line', 'circle',"),
    ("demonstrations:\n  - {name: c, human: {period_jitter: 0.5}}\n",
     "bad.yaml:2: demonstrations[0].human.period_jitter = 0.5: expected in [0.0, 0.1]"),
    ("controller:\n  tank:\n    K_min: [1, 1, -1, 0.001, 0.001, 0.001]\n",
     "bad.yaml:3: controller.tank.K_min"),
    ("demonstrations:\n  - {shape: circle, recording: my.csv}\n",
     "bad.yaml:2: demonstrations[0].recording = 'my.csv': a recording is replayed only with "
     "shape: recorded"),
    ("demonstrations:\n  - name: c\n   shape: circle\n",
     "bad.yaml:3: not valid YAML: expected <block end>"),
    ("pushes:\n  - after_demonstration: 0\n    wrench: [1, 2, x, 0, 0, 0]\n",
     "bad.yaml:3: pushes[0].wrench[2] = x: expected a number"),
    ("standstill: [1, 2]\n", "bad.yaml:1: standstill = [1, 2]: expected a number"),
    ("xyzzy: 1\n", "bad.yaml:1: xyzzy: unknown field; allowed: name, description,"),
    ("controller:\n  afo:\n    selector: !Fundamental {}\n",
     "bad.yaml:3: controller.afo.selector: unknown tag !Fundamental; allowed: "
     "!PaperSelector, !FundamentalSelector"),
    ("controller:\n  afo:\n    selector: !FundamentalSelector {period_windw: 30}\n",
     "bad.yaml:3: controller.afo.selector.period_windw: unknown field; did you mean "
     "'period_window'?"),
])
def test_bad_field_is_one_line_naming_the_line_path_value_and_allowed(tmp_path, text,
                                                                      expected):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{tmp_path}/{expected}"), msg


@pytest.mark.parametrize("demo", ["name: c\n    shape: circle\n    size: 0.04\n    surface: board",
                                  "name: c\n    shape: circle\n    size: [0.04]\n    surface: board",
                                  "{shape: circle, size: 0.04, surface: board}"])
def test_bare_size_reads_as_a_one_element_list(tmp_path, demo):
    f = tmp_path / "circle.yaml"
    f.write_text(f"demonstrations:\n  - {demo}\n")
    d = load_scenario(f).demonstrations[0]
    assert (d.shape, d.size) == ("circle", [0.04])


def test_missing_scenario_is_a_clear_error():
    with pytest.raises(ConfigError, match="not a shipped scenario"):
        load_scenario("no-such-scenario")


def test_paper_profile_is_the_module_defaults():
    # the paper profile must be exactly the dataclass defaults (= paper Sec. III-A values)
    assert controller_profile("paper") == ControllerConfig()
    assert controller_profile("paper").autonomy.nu1 == 450.0
    assert controller_profile("paper").press_offset == 0.0


def test_default_profile_changes_only_what_the_readme_lists():
    paper = dataclasses.asdict(controller_profile("paper"))
    tuned = dataclasses.asdict(controller_profile("default"))
    changed = set()
    for section, values in tuned.items():
        if isinstance(values, dict):
            changed |= {f"{section}.{k}" for k, v in values.items() if paper[section][k] != v}
        elif paper[section] != values:
            changed.add(section)
    from pathlib import Path

    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    for name in changed:
        assert f"`{name}`" in readme, f"tuned parameter {name} is not listed in the README"


def test_a_tagged_selector_loads_onto_the_profile(tmp_path):
    # a file written by a run (its sections tagged) loads back: the tag picks the type,
    # the field given replaces the profile's, the profile's others stay
    f = tmp_path / "tagged.yaml"
    f.write_text("controller:\n  afo:\n    selector: !FundamentalSelector\n"
                 "      period_window: 30.0\n")
    selector = load_scenario(f).controller.afo.selector
    assert type(selector).__name__ == "FundamentalSelector"
    assert selector.period_window == 30.0


def test_profile_override_on_load():
    s = load_scenario("edge", profile="paper")
    assert s.profile == "paper"
    assert s.controller == controller_profile("paper")


# --- human-like and recorded demonstrations -------------------------------------------

def _copy_recording(folder, name="table-slow-loop.csv"):
    import shutil

    from drake_vic.sim.make_recordings import recordings_dir

    folder.mkdir(parents=True, exist_ok=True)
    return shutil.copy(recordings_dir() / name, folder / name)


def test_recording_path_is_relative_to_the_scenario_file(tmp_path):
    _copy_recording(tmp_path / "motions")
    f = tmp_path / "scenarios" / "s.yaml"
    f.parent.mkdir()
    f.write_text("""
standstill: 1.0
operator: {approach_time: 2.0}
demonstrations:
  - {name: r, shape: recorded, recording: ../motions/table-slow-loop.csv, period: 0,
     cycles: 2, surface: board, yaw_deg: 10, autonomous_duration: 5.0}
""")
    s = load_scenario(f)
    assert s.demonstrations[0].recording == str(tmp_path / "motions" / "table-slow-loop.csv")
    tl = build_timeline(s)
    # period 0: the recording's own 9 s; grasp at 1, path from 3, release 3 + 2 x 9 = 21
    assert tl.segments[0].period == 9.0
    assert tl.releases == [21.0]
    assert tl.cycle_periods == [[9.0, 9.0]] and tl.demonstrated_period(0) == 9.0


def test_human_like_demonstration_releases_when_its_cycles_are_done(tmp_path):
    from drake_vic.sim.human import HandTiming

    f = tmp_path / "s.yaml"
    f.write_text("""
standstill: 2.0
operator: {approach_time: 1.5}
demonstrations:
  - name: a
    period: 4.0
    cycles: 5
    autonomous_duration: 10.0
    human: {period_jitter: 0.05, period_drift: 0.1, dwell: 0.2, hesitation_cycle: 1,
            hesitation_duration: 0.8, seed: 4}
""")
    s = load_scenario(f)
    tl = build_timeline(s)
    timing = HandTiming(4.0, 5.0, s.demonstrations[0].human)
    assert tl.releases == [3.5 + timing.duration]
    assert tl.segments[0].human == s.demonstrations[0].human
    periods = tl.cycle_periods[0]
    assert periods == timing.cycle_periods() and len(periods) == 5
    assert periods[1] == pytest.approx(timing.T[1])  # the hesitation's cycle, its pause not in
    assert tl.demonstrated_period(0) == pytest.approx(sum(periods[-3:]) / 3.0)
    assert tl.phases[-1].end == tl.releases[0] + 10.0


def _one_demonstration_timeline(tmp_path, demonstration: str):
    """The timeline of a scenario with a 2 s standstill, a 1.5 s approach and the one
    ``demonstration`` (a YAML flow mapping)."""
    f = tmp_path / "s.yaml"
    f.write_text("standstill: 2.0\noperator: {approach_time: 1.5}\n"
                 f"demonstrations:\n  - {demonstration}\n")
    return build_timeline(load_scenario(f))


def test_timeline_as_run_when_the_hand_let_go_early(tmp_path):
    tl = _one_demonstration_timeline(
        tmp_path, "{name: a, period: 4.0, cycles: 5, autonomous_duration: 10.0, "
                  "human: {release_when_autonomous: true}}")
    # scheduled: path from 3.5, release 3.5 + 20 = 23.5, alone until 33.5
    assert tl.releases == [23.5] and tl.scheduled_releases == [23.5]
    run = tl.with_releases([14.0])  # let go 10.5 s into the path: 2 whole cycles done
    assert [(p.name, p.start, p.end) for p in run.phases] == [
        ("standstill", 0.0, 2.0), ("teach:a", 2.0, 14.0), ("auto:a", 14.0, 33.5)]
    assert run.releases == [14.0] and run.scheduled_releases == [23.5]
    assert run.segments[0].release_time == 14.0 and tl.segments[0].release_time == 23.5
    assert run.cycle_periods == [[4.0, 4.0]] and run.demonstrated_period(0) == 4.0
    assert run.duration == tl.duration == 33.5
    # a release at the schedule (or later) changes nothing
    same = tl.with_releases([23.5])
    assert [(p.start, p.end) for p in same.phases] == [(p.start, p.end) for p in tl.phases]
    assert same.cycle_periods == tl.cycle_periods
    # as run twice: the schedule stays the first one's
    assert run.with_releases([12.0]).scheduled_releases == [23.5]


def test_timeline_as_run_counts_the_human_cycles_done_by_the_release(tmp_path):
    import itertools

    tl = _one_demonstration_timeline(
        tmp_path, "{name: a, period: 4.0, cycles: 6, autonomous_duration: 10.0, human: "
                  "{period_jitter: 0.05, period_drift: 0.1, seed: 3, "
                  "release_when_autonomous: true}}")
    periods = tl.cycle_periods[0]
    ends = [3.5 + e for e in itertools.accumulate(periods)]  # each cycle's end, path at 3.5
    # let go 0.1 s after the third cycle ends: three cycles done
    run = tl.with_releases([ends[2] + 0.1])
    assert run.cycle_periods[0] == periods[:3]
    assert run.demonstrated_period(0) == pytest.approx(sum(periods[:3]) / 3.0)


def _bad_recording(folder, kind):
    import numpy as np

    from drake_vic.control.pose_math import rotation_to_quat, rpy_to_rotation
    from drake_vic.sim.recordings import save_recording

    t = np.linspace(0.0, 4.0, 81)
    th = 2 * np.pi * t / 4.0
    z = 0.03 * np.sin(th) if kind in ("lifts", "plane") else 0 * th
    p = np.column_stack([0.02 * np.cos(th), 0.02 * np.sin(th), z])
    # tilted: 63 deg; plane: the tool turned with the lifts path's plane (about x)
    tilt = {"tilted": 1.1, "plane": math.atan2(0.03, 0.02)}.get(kind, 0.0)
    q = np.tile(rotation_to_quat(rpy_to_rotation((np.pi + tilt, 0.0, 0.0))), (81, 1))
    folder.mkdir(parents=True, exist_ok=True)
    return save_recording(folder / f"{kind}.npz", t, p, q)


@pytest.mark.parametrize("demo, field", [
    ("{human: {period_jitter: 0.5}}", "demonstrations[0].human.period_jitter = 0.5: expected in "
     "[0.0, 0.1]"),
    ("{cycles: 3, human: {hesitation_cycle: 3, hesitation_duration: 1.0}}",
     "demonstrations[0].human.hesitation_cycle = 3: expected -1 (none) or 0 .. 2"),
    ("{human: {dwell: 0.7}}", "demonstrations[0].human.dwell"),
    ("{human: {release_when_autonomous: true, release_delay: -1}}",
     "demonstrations[0].human.release_delay = -1.0: expected in [0.0, 30.0]"),
    ("{human: {bogus: 1}}", "bogus"),
    # a line near the table's edge pushed off it by the size variability
    # (seed 0 draws sizes up to 1.39 x: y up to 0.5 + 0.1 x 1.39 = 0.639 m > 0.6 m)
    ("{center: [0.0, 0.5], size: [0.2], direction_deg: 90, human: {amplitude_jitter: 0.2, "
     "seed: 0}}", "up to 1.394 x by human.amplitude_jitter"),
    ("{shape: recorded}", "demonstrations[0].recording = '': shape recorded needs a recording"),
    ("{shape: recorded, recording: nothing.csv}", "nothing.csv': no such file"),
    ("{shape: recorded, recording: rec/table-slow-loop.csv, surface: board, center: [0.15, 0]}",
     "the path spans x [0.038, 0.262] m, y [-0.074, 0.068] m, off the board"),
    ("{shape: recorded, recording: rec/table-slow-loop.csv, direction_deg: 30}",
     "demonstrations[0].direction_deg = 30.0: expected 0 for a recording"),
    ("{shape: recorded, recording: rec/table-slow-loop.csv, human: {dwell: 0.1}}",
     "demonstrations[0].human.dwell = 0.1: expected 0 for a recording"),
    ("{shape: recorded, recording: rec/lifts.npz}", "z from -0.030 to 0.030 m about its mean"),
    # its path is a plane through x and (0, 0.02, 0.03): tilted acos(0.02 / 0.036) = 56.3 deg
    ("{shape: recorded, recording: rec/lifts.npz}", "frame: fit would place it by its mean "
     "plane, tilted 56.3 deg"),
    ("{shape: recorded, recording: rec/tilted.npz}", "the TCP z axis turns 63.0 deg away"),
    ("{shape: recorded, recording: rec/tilted.npz, frame: fit}", "the TCP z axis turns 63.0 "
     "deg (sample 0) from the inward normal of the path's mean plane"),
    ("{shape: recorded, recording: rec/table-slow-loop.csv, quaternion: zyxw}",
     "demonstrations[0].quaternion = 'zyxw': expected one of ('wxyz', 'xyzw')"),
    ("{shape: recorded, recording: rec/table-slow-loop.csv, frame: base}",
     "demonstrations[0].frame = 'base': expected one of ('surface', 'fit')"),
    ("{shape: circle, quaternion: xyzw}", "expected wxyz and surface (the defaults) for shape "
     "circle"),
    ("{shape: recorded, recording: rec/table-slow-loop.csv, period: -1}",
     "demonstrations[0].period = -1.0: expected >= 0"),
])
def test_bad_human_or_recorded_demonstration_names_file_and_field(tmp_path, demo, field):
    _copy_recording(tmp_path / "rec")
    _bad_recording(tmp_path / "rec", "lifts")
    _bad_recording(tmp_path / "rec", "tilted")
    f = tmp_path / "bad.yaml"
    f.write_text(f"demonstrations:\n  - {demo}\n")
    with pytest.raises(ConfigError) as info:
        load_scenario(f)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{f}: ") or str(f) in msg
    assert field in msg, msg


@pytest.mark.parametrize("name, surface", [("table-slow-loop.csv", "table"),
                                           ("board-kidney.npz", "board")])
def test_shipped_recordings_fit_their_surfaces(name, surface):
    from drake_vic.experiment.scenario import DemonstrationConfig
    from drake_vic.sim.make_recordings import recordings_dir

    d = DemonstrationConfig(shape="recorded", recording=str(recordings_dir() / name),
                            surface=surface, center=[0.0, 0.0], period=0.0, yaw_deg=30.0)
    d.validate("demonstrations[0]")
    assert d.nominal_period() == {"table": 9.0, "board": 5.0}[surface]


def test_a_tilted_recording_with_frame_fit_lies_on_its_surface(tmp_path):
    # the lifts path with its tool turned with its plane: placed on that plane by the fit
    import numpy as np

    _bad_recording(tmp_path / "rec", "plane")
    f = tmp_path / "fit.yaml"
    f.write_text("demonstrations:\n  - {shape: recorded, recording: rec/plane.npz, frame: fit, "
                 "surface: board}\n")
    d = load_scenario(f).demonstrations[0]
    rec = d.load_recording()
    assert rec.fit.tilt_deg == pytest.approx(math.degrees(math.acos(0.02 / math.hypot(0.02,
                                                                                      0.03))))
    # by hand: the ellipse's half-axes 0.02 (x) and sqrt(0.02^2 + 0.03^2) in its plane
    assert np.ptp(rec.p[:, 0]) == pytest.approx(0.04, abs=1e-4)
    assert np.ptp(rec.p[:, 1]) == pytest.approx(2 * math.hypot(0.02, 0.03), abs=1e-4)
    assert np.max(np.abs(rec.p[:, 2])) < 1e-12
    assert rec.fit.tool_deg < 1e-6
