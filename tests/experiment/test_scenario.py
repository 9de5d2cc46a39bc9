"""Scenario files: the shipped ones load, bad ones are rejected naming the file and the
field, the timeline is the one worked out by hand, and the two parameter profiles are
what the README says they are."""

import dataclasses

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
    ("standstill: fast\n", "could not convert"),
    ("demonstrations:\n  - {period: -1.0}\n", "demonstrations[0].period"),
    ("demonstrations:\n  - {surface: floor}\n", "demonstrations[0].surface"),
    ("demonstrations:\n  - {center: [0.1]}\n", "demonstrations[0].center"),
    ("profile: fancy\n", "profile"),
    ("controller:\n  tank:\n    T_min: -1.0\n", "T_min"),
    ("controller:\n  dmp:\n    forgetting_factor: 1.5\n", "forgetting_factor"),
    ("controller:\n  fdcc:\n    substeps: [2]\n", "substeps"),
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


def test_profile_override_on_load():
    s = load_scenario("edge", profile="paper")
    assert s.profile == "paper"
    assert s.controller == controller_profile("paper")
