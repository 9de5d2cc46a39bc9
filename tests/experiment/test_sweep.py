"""Sweeps (issue 15): the spec parser (distributions, dotted paths, allowed ranges read from
validation, bad input), the rows of a sweep against the same runs done one by one, resume,
Ctrl-C, a failing run and a dying worker recorded without stopping the sweep, and the quick
spec on a real ``dask scheduler`` with two ``dask worker`` processes.

Runs are cut to a fraction of a second to a few seconds: the machinery is under test here,
not the controller."""

import functools
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.control.controller import controller_profile
from drake_vic.experiment.scenario import load_scenario
from drake_vic.experiment.sweep_spec import (
    Interval,
    allowed_range,
    load_sweep,
    parse_distribution,
    parse_path,
    sweep_names,
)

distributed = pytest.importorskip("distributed")
pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

from drake_vic.experiment.sweep import (  # noqa: E402
    code_version,
    flatten_summary,
    read_results,
    run_sweep,
    write_scenario,
)

ROOT = Path(__file__).resolve().parents[2]
TIMING = {"wall_time_s", "task_time_s", "real_time_factor", "worker", "code_version"}


def _spec(tmp_path, text: str, name="s.yaml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ------------------------------------------------------------------------------------
# the spec
# ------------------------------------------------------------------------------------


def test_paths_parse_and_resolve_against_the_scenario_dataclasses():
    assert parse_path("controller.tank.K_am[2]") == ["controller", "tank", "K_am", 2]
    assert parse_path("demonstrations[0].period") == ["demonstrations", 0, "period"]
    for bad in ("", "a..b", "a[x]", "[0]", "a.0", "a[-1]"):
        with pytest.raises(ConfigError, match="path"):
            parse_path(bad)


def test_recording_ranges_collects_the_require_checks_inside_the_block_only():
    from drake_vic.config_util import CheckedRange, recording_ranges, require_in_range

    require_in_range("before", 1.0, 0.0, 2.0)
    with recording_ranges() as records:
        require_in_range("x", 1.0, 0.0, 2.0, high_open=True)
        with pytest.raises(ConfigError):  # recorded even when the check fails
            require_in_range("y", 5.0, -1.0, 1.0)
    require_in_range("after", 1.0, 0.0, 2.0)
    assert records == [CheckedRange("x", 0.0, 2.0, False, True),
                       CheckedRange("y", -1.0, 1.0, False, False)]


def test_allowed_ranges_are_those_of_the_validation():
    s = load_scenario("edge")
    # StationConfig.validate: require_in_range("friction", ..., 0.0, 2.0, low_open=True)
    assert allowed_range(s, parse_path("station.friction")) == Interval(0.0, 2.0, True, False)
    # DemonstrationConfig.validate names its fields with the whole path
    assert allowed_range(s, parse_path("demonstrations[0].press_depth")) == Interval(0.0, 0.05)
    assert allowed_range(s, parse_path("demonstrations[0].size[0]")) == Interval(0.0, 0.4)
    # TankQPConfig: K_am > 0 (elementwise); OperatorConfig: "operator.stiffness" > 0
    assert allowed_range(s, parse_path("controller.tank.K_am[2]")) == Interval(
        0.0, math.inf, True, False)
    assert allowed_range(s, parse_path("operator.stiffness")).low_open
    # ControllerConfig names it "controller.press_offset"
    assert allowed_range(s, parse_path("controller.press_offset")) == Interval(0.0, 0.05)
    # no check: unbounded
    assert allowed_range(s, parse_path("demonstrations[0].direction_deg")) == Interval()
    clip = Interval(0.0, 2.0, True, False).clip
    assert clip(-1.0) > 0.0 and clip(-1.0) == math.nextafter(0.0, 1.0)
    assert clip(5.0) == 2.0 and clip(0.3) == 0.3


@pytest.mark.parametrize("text, kind, args", [
    ("uniform(0.1, 0.5)", "uniform", (0.1, 0.5)),
    ("loguniform(1.5e3, 6.0e3)", "loguniform", (1500.0, 6000.0)),
    (" normal( 0 , 0.5 ) ", "normal", (0.0, 0.5)),
])
def test_numeric_distributions_parse(text, kind, args):
    d = parse_distribution(text)
    assert (d.kind, d.args) == (kind, args)


def test_choice_and_grid_take_yaml_flow_values():
    d = parse_distribution("choice([line, {shape: circle, size: [0.05]}, 3])")
    assert d.values == ["line", {"shape": "circle", "size": [0.05]}, 3]
    assert parse_distribution("grid([default, paper])").values == ["default", "paper"]


@pytest.mark.parametrize("text, match", [
    ("uniform(0.5, 0.1)", "a < b"),
    ("uniform(0.1)", "2 finite numbers"),
    ("loguniform(0, 1)", "0 < a < b"),
    ("normal(0, 0)", "sigma > 0"),
    ("choice([])", "non-empty list"),
    ("gauss(0, 1)", "unknown distribution 'gauss'"),
    ("0.3", "expected one of uniform"),
])
def test_bad_distributions_are_one_line_errors(text, match):
    with pytest.raises(ConfigError, match=match) as e:
        parse_distribution(text)
    assert "\n" not in str(e.value)


def test_draws_follow_their_distribution_and_depend_on_seed_sample_and_path_only(tmp_path):
    text = ("base: edge\nseed: 3\nsamples: 400\nparameters:\n"
            "  - {path: station.friction, distribution: 'uniform(0.2, 0.3)'}\n"
            "  - {path: station.sponge_hydroelastic_modulus, distribution: 'loguniform(1e2, 1e4)'}\n"
            "  - {path: station.ft_force_noise_std, distribution: 'normal(0.0, 1.0)'}\n"
            "  - {path: 'demonstrations[0].period', distribution: 'choice([3.0, 5.0])'}\n")
    sweep = load_sweep(_spec(tmp_path, text))
    rows = [sweep.sample(i).columns(sweep) for i in sweep.run_ids()]
    friction = np.array([r["station.friction"] for r in rows])
    assert friction.min() >= 0.2 and friction.max() <= 0.3
    assert abs(friction.mean() - 0.25) < 0.005  # 400 uniforms: sd of the mean 0.0014
    log_e = np.log10([r["station.sponge_hydroelastic_modulus"] for r in rows])
    assert 2.0 <= log_e.min() and log_e.max() <= 4.0 and abs(log_e.mean() - 3.0) < 0.1
    noise = np.array([r["station.ft_force_noise_std"] for r in rows])
    # normal(0, 1) clipped to what StationConfig allows (>= 0): half the draws land on 0
    assert noise.min() == 0.0 and 0.4 < np.mean(noise == 0.0) < 0.6
    assert set(r["demonstrations[0].period"] for r in rows) == {3.0, 5.0}
    # the same runs from a spec with fewer samples and one more parameter
    again = load_sweep(_spec(tmp_path, text.replace("samples: 400", "samples: 5") + (
        "  - {path: operator.stiffness, distribution: 'uniform(100, 500)'}\n"), "again.yaml"))
    for i in range(5):
        a, b = sweep.sample(i), again.sample(i)
        assert a.seed == b.seed and a.scenario.station == b.scenario.station
        assert a.scenario.station.seed == a.seed  # the run seed is the F/T noise seed
    other = load_sweep(_spec(tmp_path, text.replace("seed: 3", "seed: 4"), "other.yaml"))
    assert other.sample(0).columns(other) != sweep.sample(0).columns(sweep)


def test_grid_is_crossed_with_the_samples(tmp_path):
    sweep = load_sweep(_spec(tmp_path, (
        "base: edge\nsamples: 3\nparameters:\n"
        "  - {path: station.friction, distribution: 'uniform(0.2, 0.3)'}\n"
        "  - {path: profile, distribution: 'grid([default, paper])'}\n"
        "  - {path: 'controller.tank.K_am[2]', distribution: 'grid([400, 500, 600])'}\n")))
    assert sweep.n_runs == 3 * 2 * 3
    cells = [sweep.sample(i) for i in sweep.run_ids()]
    keys = [(c.sample, c.scenario.profile, c.scenario.controller.tank.K_am[2]) for c in cells]
    assert len(set(keys)) == 18
    # every cell of a sample sees the same random draw (a paired comparison)
    for c in cells:
        assert c.scenario.station.friction == cells[6 * c.sample].scenario.station.friction
    # the profile reloads the base: the paper's K_am (600) elsewhere, the default's x, y
    paper = next(c for c in cells if c.scenario.profile == "paper")
    assert paper.scenario.controller.tank.K_am[0] == 600.0
    default = next(c for c in cells if c.scenario.profile == "default")
    assert default.scenario.controller.tank.K_am[0] == controller_profile("default").tank.K_am[0]
    assert default.scenario.controller.tank.K_am[0] != 600.0


def test_a_mapping_overrides_a_dataclass_and_later_paths_refine_it(tmp_path):
    sweep = load_sweep(_spec(tmp_path, (
        "base: edge\nsamples: 20\nparameters:\n"
        "  - path: demonstrations[0]\n"
        "    distribution: >-\n"
        "      choice([{shape: circle, surface: board, center: [0.0, -0.05], size: [0.05]},\n"
        "              {shape: line, surface: table, center: [0.47, -0.06]}])\n"
        "  - {path: 'demonstrations[0].size[0]', distribution: 'uniform(0.04, 0.06)'}\n")))
    seen = set()
    for i in sweep.run_ids():
        s = sweep.sample(i)
        d = s.scenario.demonstrations[0]
        seen.add(d.shape)
        assert 0.04 <= d.size[0] <= 0.06 and not s.rejected
        cols = s.columns(sweep)
        assert cols["demonstrations[0].shape"] == d.shape
        assert cols["demonstrations[0].size"] == d.size  # as run, after the refinement
        assert d.direction_deg == 90.0  # the base's, not overridden by the mapping
    assert seen == {"circle", "line"}


def test_an_invalid_sample_is_rejected_with_the_validation_message(tmp_path):
    # a 12 cm circle on the board: off its top face for the validation
    sweep = load_sweep(_spec(tmp_path, (
        "base: circle\nsamples: 1\nparameters:\n"
        "  - {path: 'demonstrations[0].size[0]', distribution: 'choice([0.12])'}\n")))
    s = sweep.sample(0)
    assert "demonstrations[0].center" in s.rejected and "off the board" in s.rejected


def test_a_path_missing_after_a_mapping_rejects_that_sample_only(tmp_path):
    # figure8 has size [a, b]; a line drawn by the mapping has one size: no size[1]
    sweep = load_sweep(_spec(tmp_path, (
        "base: figure8\nsamples: 12\nparameters:\n"
        "  - {path: 'demonstrations[0]', distribution: 'choice([{shape: figure8}, "
        "{shape: line, size: [0.1]}])'}\n"
        "  - {path: 'demonstrations[0].size[1]', distribution: 'uniform(0.04, 0.06)'}\n")))
    samples = [sweep.sample(i) for i in sweep.run_ids()]
    lines = [s for s in samples if s.scenario.demonstrations[0].shape == "line"]
    assert lines and all("size[1]: index 1 out of range" in s.rejected for s in lines)
    assert all(not s.rejected for s in samples if s not in lines)
    assert lines[0].columns(sweep)["demonstrations[0].size[1]"] is None


def test_a_conditioned_parameter_applies_where_its_condition_holds_only(tmp_path):
    text = (
        "base: edge\nsamples: 40\nparameters:\n"
        "  - path: demonstrations[0]\n"
        "    distribution: >-\n"
        "      choice([{shape: circle, surface: board, center: [0.0, -0.08], size: [0.05]},\n"
        "              {shape: line, surface: table, center: [0.2, -0.06], direction_deg: 0.0}])\n"
        "  - {path: 'demonstrations[0].size[0]', when: 'demonstrations[0].shape == line',\n"
        "     distribution: 'uniform(0.20, 0.25)'}\n"
        "  - {path: 'demonstrations[0].size[0]', when: 'demonstrations[0].shape == circle',\n"
        "     distribution: 'uniform(0.02, 0.03)'}\n"
        "  - {path: 'demonstrations[0].period', when: 'demonstrations[0].shape != line',\n"
        "     distribution: 'uniform(6.0, 7.0)'}\n"
        "  - {path: station.friction, distribution: 'uniform(0.2, 0.3)'}\n")
    sweep = load_sweep(_spec(tmp_path, text))
    base_period = load_scenario("edge").demonstrations[0].period
    shapes = set()
    for i in sweep.run_ids():
        s = sweep.sample(i)
        d = s.scenario.demonstrations[0]
        shapes.add(d.shape)
        assert not s.rejected, s.rejected
        if d.shape == "line":
            assert 0.20 <= d.size[0] <= 0.25 and d.period == base_period
        else:
            assert 0.02 <= d.size[0] <= 0.03 and 6.0 <= d.period <= 7.0
        assert s.values["demonstrations[0].size[0]"] == d.size[0]  # the one applied
    assert shapes == {"circle", "line"}
    # the other parameters draw as without the conditioned ones
    plain = load_sweep(_spec(tmp_path, (
        "base: edge\nsamples: 40\nparameters:\n"
        "  - {path: station.friction, distribution: 'uniform(0.2, 0.3)'}\n"), "plain.yaml"))
    for i in (0, 7, 39):
        assert sweep.sample(i).scenario.station.friction == plain.sample(i).scenario.station.friction


def test_a_recording_in_a_spec_is_relative_to_the_spec_file(tmp_path):
    import shutil

    folder = tmp_path / "specs"
    folder.mkdir()
    shutil.copy(ROOT / "drake_vic/experiment/recordings/board-kidney.npz",
                tmp_path / "kidney.npz")
    sweep = load_sweep(_spec(folder, (
        "base: edge\nsamples: 1\nparameters:\n"
        "  - path: demonstrations[0]\n"
        "    distribution: >-\n"
        "      choice([{shape: recorded, surface: board, center: [0.0, 0.0],\n"
        "               recording: ../kidney.npz, period: 0.0, direction_deg: 0.0}])\n")))
    s = sweep.sample(0)
    assert not s.rejected, s.rejected
    assert Path(s.scenario.demonstrations[0].recording) == (tmp_path / "kidney.npz").resolve()
    assert s.scenario.demonstrations[0].nominal_period() == 5.0  # the recording's own


def test_a_written_scenario_names_its_recording_relative_to_itself(tmp_path):
    sweep = load_sweep("people", samples=1)
    kidney = next(i for i in sweep.run_ids()
                  if sweep.sample(i).scenario.demonstrations[0].name == "kidney")
    path = write_scenario(sweep, kidney, tmp_path / "out")
    line = next(x for x in path.read_text().splitlines() if "recording:" in x)
    assert not Path(line.split("recording:")[1].strip().strip("'\"")).is_absolute(), line
    # and drake-vic run finds it (a scenario file's recording is relative to the file)
    recording = load_scenario(str(path)).demonstrations[0].recording
    assert Path(recording) == (ROOT / "drake_vic/experiment/recordings/board-kidney.npz"
                               ).resolve()


@pytest.mark.parametrize("body, match", [
    ("parameters:\n  - {path: station.friction, when: 'station.friction = 0.2', "
     "distribution: 'uniform(0.1, 0.2)'}",
     r"parameters\[0\].when = 'station.friction = 0.2': expected PATH == VALUE"),
    ("parameters:\n  - {path: station.friction, when: 'station.frictoin == 0.2', "
     "distribution: 'uniform(0.1, 0.2)'}",
     r"parameters\[0\].when = .*no field 'frictoin'"),
    ("parameters:\n  - {path: station.friction, when: 'demonstrations[0].shape == line', "
     "distribution: 'grid([0.1, 0.2])'}",
     r"parameters\[0\].when = 'demonstrations\[0\].shape == line': only with a random"),
    ("parameters:\n  - {path: station.friction, when: 'demonstrations[0].shape == line', "
     "distribution: 'uniform(0.1, 0.2)'}\n"
     "  - {path: station.friction, when: 'demonstrations[0].shape == line', "
     "distribution: 'uniform(0.1, 0.2)'}",
     r"parameters\[1\].path = 'station.friction': given twice with when 'demonstrations"),
    ("parameters:\n  - {path: 'demonstrations[0]', distribution: 'choice([{shape: circle}, "
     "{shape: line}])'}\n"
     "  - {path: station.friction, when: 'demonstrations[0].shape == cirlce', "
     "distribution: 'uniform(0.1, 0.2)'}",
     r"parameters\[1\].when = .*'cirlce' is never there \(the base and the parameters "
     r"before it give 'circle', 'line'\)"),
])
def test_bad_conditions_are_one_line_errors(tmp_path, body, match):
    path = _spec(tmp_path, body + "\n")
    with pytest.raises(ConfigError, match=match) as e:
        load_sweep(path)
    assert str(e.value).startswith(str(path)) and "\n" not in str(e.value)


@pytest.mark.parametrize("body, match", [
    ("parameters:\n  - {path: station.frictoin, distribution: 'uniform(0.1, 0.2)'}",
     r"parameters\[0\].path = 'station.frictoin'.*no field 'frictoin'.*did you mean friction"),
    ("parameters:\n  - {path: station.friction, distribution: 'uniform(0.1, 5.0)'}",
     r"'uniform\(0.1, 5.0\)': bounds outside what station.friction allows, \(0, 2\]"),
    ("parameters:\n  - {path: station.friction, distribution: 'normal(-1, 1)'}",
     r"mean outside what station.friction allows"),
    ("parameters:\n  - {path: 'demonstrations[0].shape', distribution: 'uniform(0, 1)'}",
     r"uniform needs a number, demonstrations\[0\].shape is a str"),
    ("parameters:\n  - {path: 'demonstrations[0].period', distribution: 'choice([fast])'}",
     r"choice value 0: demonstrations\[0\].period = 'fast': expected a number"),
    ("parameters:\n  - {path: 'demonstrations[3].period', distribution: 'choice([1])'}",
     r"demonstrations\[3\]: index 3 out of range"),
    ("parameters:\n  - {path: station.friction, distribution: 'grid([0.2, 3.0])'}",
     r"3.0 is outside what station.friction allows"),
    # the open end of (0, 2]: 0.0 would pass a closed interval and then fail every run
    ("parameters:\n  - {path: station.friction, distribution: 'grid([0.0, 0.2])'}",
     r"distribution = 'grid\(\[0.0, 0.2\]\)': 0.0 is outside what station.friction "
     r"allows, \(0, 2\]$"),
    ("parameters:\n  - {path: profile, distribution: 'choice([fast])'}",
     r"profile takes choice or grid of \['default', 'paper'\]"),
    ("parameters:\n  - {path: station.friction, distributoin: 'uniform(0.1, 0.2)'}",
     r"parameters\[0\].distributoin: unknown field \(did you mean distribution\?\)"),
    ("parameters:\n  - {path: station.friction, distribution: 'uniform(0.1, 0.2)'}\n"
     "  - {path: station.friction, distribution: 'uniform(0.1, 0.2)'}", "given twice"),
    ("samples: 0", r"samples = 0: expected an integer >= 1"),
    ("sample: 3", r"sample: unknown field \(did you mean samples\?\)"),
    ("base: nowhere", r"base = 'nowhere': scenario 'nowhere': not a file"),
    ("scenario:\n  standstill: -1.0", r"scenario \(the base 'edge'.*standstill = -1.0"),
    ("scenario:\n  standstil: 1.0",
     r"yaml:\d+: scenario.standstil: unknown field; did you mean 'standstill'\?"),
    ("scenario:\n  demonstrations:\n    - {period: fast}",
     r"yaml:\d+: scenario.demonstrations\[0\].period = fast: expected a number"),
])
def test_bad_specs_are_one_line_errors_naming_file_field_and_value(tmp_path, body, match):
    path = _spec(tmp_path, body + "\n")
    with pytest.raises(ConfigError, match=match) as e:
        load_sweep(path)
    assert str(e.value).startswith(str(path)) and "\n" not in str(e.value)


def test_shipped_specs_load_and_every_robustness_draw_is_valid():
    assert {"quick", "robustness"} <= set(sweep_names())
    quick = load_sweep("quick")
    assert quick.n_runs == 4 and quick.spec.duration <= 3.0
    robust = load_sweep("robustness")
    assert robust.n_runs >= 200
    shapes = set()
    for i in robust.run_ids():
        s = robust.sample(i)
        assert not s.rejected, s.rejected
        shapes.add(s.scenario.demonstrations[0].shape)
    assert shapes == {"line", "circle", "figure8", "tilt"}
    # issue 14's family: the six people-* kinds, paired, each in its own ranges
    people = load_sweep("people", samples=8)
    kinds = {}
    for i in people.run_ids():
        s = people.sample(i)
        assert not s.rejected, s.rejected
        d = s.scenario.demonstrations[0]
        assert d.human.release_when_autonomous and d.human.period_jitter <= 0.03
        kinds.setdefault(d.name, []).append(d)
    assert set(kinds) == {"line", "circle", "figure8", "tilt", "kidney", "loop"}
    assert all(2.0 <= d.period <= 10.0 for ds in kinds.values() for d in ds)
    assert all(d.human.dwell == 0.0 and d.shape == "recorded"
               for d in kinds["kidney"] + kinds["loop"])
    assert all(0.10 <= d.size[0] <= 0.25 for d in kinds["line"])
    assert all(7.0 <= d.period for d in kinds["loop"])


def test_a_run_rebuilt_from_its_id_is_the_scenario_drake_vic_run_loads(tmp_path):
    sweep = load_sweep("robustness")
    path = write_scenario(sweep, 17, tmp_path)
    assert path == tmp_path / "scenarios" / "run-000017.yaml"
    assert load_scenario(path) == sweep.sample(17).scenario


# ------------------------------------------------------------------------------------
# sweeps on a cluster
# ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def client():
    """Two single-threaded worker processes shared by the tests below; a task whose worker
    dies is not retried (allowed-failures 0), as in a short test one death is enough. At most
    one task is sent to a worker at a time (worker-saturation 1.0, as the sweep itself runs):
    otherwise a task queued behind one that kills its worker dies with it, and which task
    was queued where depends on the machine's load."""
    import logging

    import dask
    from distributed import Client, LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 0,
                          "distributed.scheduler.worker-saturation": 1.0}):
        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
    c = Client(cluster)
    try:
        yield c
    finally:
        c.close()
        cluster.close()


def _clean(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMING and not (
        isinstance(v, float) and math.isnan(v)) and v is not None}


def test_code_version_is_the_checkouts_commit_dirty_when_changed_else_the_version(tmp_path):
    import importlib.metadata

    def git(*args):
        return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@example.org",
                               *args], check=True, capture_output=True, text=True).stdout.strip()

    inside_a_checkout = subprocess.run(["git", "-C", str(tmp_path), "rev-parse"],
                                       capture_output=True).returncode == 0
    if not inside_a_checkout:  # outside git: the installed package's version
        version = importlib.metadata.version("drake_vic")
        assert code_version(str(tmp_path)) == f"drake_vic {version}"
    repo = tmp_path / "repo"
    (repo / "pkg").mkdir(parents=True)
    (repo / "pkg" / "a.py").write_text("x = 1\n")
    (repo / "table.txt").write_text("rows\n")
    git("init", "-q", str(repo))
    git("-C", str(repo), "add", ".")
    git("-C", str(repo), "-c", "commit.gpgsign=false", "commit", "-q", "-m", "one")
    head = git("-C", str(repo), "rev-parse", "--short=12", "HEAD")
    version = code_version.__wrapped__
    assert version(str(repo / "pkg")) == head
    (repo / "table.txt").write_text("more rows\n")  # outside the package: still clean
    assert version(str(repo / "pkg")) == head
    (repo / "pkg" / "b.py").write_text("y = 1\n")  # an untracked module: dirty
    assert version(str(repo / "pkg")) == head + "-dirty"
    (repo / "pkg" / "b.py").unlink()
    (repo / "pkg" / "a.py").write_text("x = 2\n")  # a changed one: dirty
    assert version(str(repo / "pkg")) == head + "-dirty"


def test_rows_equal_the_same_runs_done_one_by_one(tmp_path, client):
    from drake_vic.experiment.run import run_scenario

    sweep = load_sweep("quick", samples=1, duration=0.4)
    result = run_sweep(sweep, tmp_path / "out", client=client, progress=None, keep_logs=True)
    assert result.ran == 2 and result.counts["ok"] == 2
    df = read_results(tmp_path / "out")
    assert list(df["run_id"]) == [0, 1] and set(df["status"]) == {"ok"}
    assert df["worker"].str.startswith("tcp://").all()
    # the workers run this very checkout: they report what the driver sees
    assert set(df["code_version"]) == {code_version()}
    for _, row in df.iterrows():
        s = sweep.sample(int(row["run_id"]))
        alone = run_scenario(s.scenario, duration=0.4)
        expected = {"run_id": s.run_id, "sample": s.sample, "seed": s.seed, "status": "ok",
                    "error": "", "complete": True, "reason": "", **s.columns(sweep),
                    **flatten_summary(alone.summary)}
        got = _clean(row.to_dict())
        assert got == _clean(expected)
        # --keep-logs: the worker wrote the run's log, the same as the run alone
        log = np.load(tmp_path / "out" / "logs" / f"run-{s.run_id:06d}" / "log.npz")
        np.testing.assert_array_equal(log["wrench_measured"], alone.log["wrench_measured"])
    assert (tmp_path / "out" / "report.md").is_file()
    assert (tmp_path / "out" / "report.png").stat().st_size > 10_000
    meta = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert meta["n_runs"] == 2 and "station.friction" in meta["parameter_columns"]


def _flaky_runner(scenario, *, duration, raise_seed, die_seed):
    """Raises for one run, kills its worker process for another, runs the rest briefly."""
    from drake_vic.experiment.run import run_scenario

    if scenario.station.seed == raise_seed and scenario.controller.tank.K_am[2] == 500.0:
        raise RuntimeError("injected failure")
    if scenario.station.seed == die_seed and scenario.controller.tank.K_am[2] == 500.0:
        # a result (or exception) stays on its worker until the client gathers it: a worker
        # that ran the raising task and then dies at once can take that exception with it
        # (seen under load: the raising run recorded as KilledWorker). Die after a while.
        time.sleep(3.0)
        os._exit(13)
    return run_scenario(scenario, duration=0.3)


def test_a_failing_run_and_a_dead_worker_are_rows_and_the_sweep_goes_on(tmp_path, client):
    import cloudpickle

    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import tests
    sweep = load_sweep("quick")  # 2 samples x 2 grid cells; K_am[2] 500 in runs 0 and 2
    runner = functools.partial(_flaky_runner, raise_seed=sweep.sample(0).seed,
                               die_seed=sweep.sample(2).seed)
    result = run_sweep(sweep, tmp_path / "out", client=client, runner=runner, progress=None,
                       report=False)
    df = read_results(tmp_path / "out").set_index("run_id")
    assert list(df.index) == [0, 1, 2, 3]
    assert df.loc[0, "status"] == "error"
    assert "RuntimeError: injected failure" in df.loc[0, "error"]
    assert df.loc[2, "status"] == "error" and "KilledWorker" in df.loc[2, "error"]
    assert list(df.loc[[1, 3], "status"]) == ["ok", "ok"]
    assert result.counts == {"ok": 2, "incomplete": 0, "rejected": 0, "error": 2}
    client.wait_for_workers(2, timeout=60)  # the nanny restarts the dead one


def test_ctrl_c_keeps_the_finished_rows_and_resume_runs_only_the_rest(tmp_path, client):
    out = tmp_path / "out"
    # the default, embedded LocalCluster of one worker, through the command
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "drake_vic", "sweep", "quick", "--out", str(out), "--workers",
         "1", "--duration", "1.0", "--quiet"], cwd=tmp_path, env=env, start_new_session=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 90
        while not (out / "results.parquet").exists():
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGINT)  # Ctrl-C reaches the whole process group
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    kept = read_results(out)
    assert proc.returncode == 3, stderr  # interrupted (each run takes seconds)
    assert "--resume" in stderr and "Traceback" not in stderr
    assert 1 <= len(kept) < 4
    assert set(kept["status"]) == {"ok"}  # no row of a run cut short
    sweep = load_sweep("quick", duration=1.0)
    with pytest.raises(ConfigError, match="already holds a sweep"):
        run_sweep(sweep, out, client=client, progress=None)
    with pytest.raises(ConfigError, match="another spec"):
        run_sweep(load_sweep("quick", duration=0.4), out, client=client, resume=True,
                  progress=None)
    result = run_sweep(sweep, out, client=client, resume=True, progress=None, report=False)
    assert result.ran == 4 - len(kept)
    df = read_results(out)
    assert list(df["run_id"]) == [0, 1, 2, 3]
    before = kept.set_index("run_id")["task_time_s"]
    assert (df.set_index("run_id").loc[before.index, "task_time_s"] == before).all()
    # and once complete, a resume runs nothing; more samples run only the new ones
    assert run_sweep(sweep, out, client=client, resume=True, progress=None,
                     report=False).ran == 0
    more = load_sweep("quick", samples=3, duration=1.0)
    assert run_sweep(more, out, client=client, resume=True, progress=None,
                     report=False).ran == 2


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_quick_spec_on_a_real_scheduler_and_two_workers(tmp_path):
    dask = Path(sys.executable).with_name("dask")
    if not dask.exists():
        pytest.skip("no `dask` command beside the interpreter")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    logs = tmp_path / "logs"
    logs.mkdir()
    procs = []

    def start(name, *args):
        log = open(logs / f"{name}.log", "w")
        procs.append(subprocess.Popen([str(dask), *args], env=env, cwd=tmp_path, stdout=log,
                                      stderr=subprocess.STDOUT, start_new_session=True))

    try:
        start("scheduler", "scheduler", "--host", "127.0.0.1", "--port", str(port),
              "--dashboard-address", f"127.0.0.1:{_free_port()}", "--no-show")
        for k in range(2):
            start(f"worker{k}", "worker", address, "--nthreads", "1", "--nworkers", "1",
                  "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{k}")
        r = subprocess.run([sys.executable, "-m", "drake_vic", "sweep", "quick", "--scheduler",
                            address, "--out", str(tmp_path / "out"), "--samples", "1"],
                           env=env, cwd=tmp_path, capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, r.stderr + "".join(
            p.read_text() for p in logs.iterdir())
        assert "2 rows" in r.stdout and "2 ok" in r.stdout
        df = read_results(tmp_path / "out")
        assert set(df["status"]) == {"ok"} and list(df["run_id"]) == [0, 1]
        assert (df["simulated_time_s"] > 1.9).all()  # the quick spec's 2 s runs
        assert df["worker"].str.startswith("tcp://127.0.0.1:").all()
    finally:
        for p in reversed(procs):  # workers first, then the scheduler
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_the_command_lists_specs_writes_a_runs_scenario_and_rejects_bad_input(tmp_path,
                                                                              capsys):
    from drake_vic.cli import main

    assert main(["sweep"]) == 0
    listed = capsys.readouterr().out
    assert "robustness" in listed and "quick" in listed
    assert main(["sweep", "robustness", "--scenario", "3", "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out
    path = tmp_path / "scenarios" / "run-000003.yaml"
    assert f"drake-vic run {path}" in printed
    assert load_scenario(path) == load_sweep("robustness").sample(3).scenario
    for argv, match in [
        (["sweep", "no-such-spec"], "not a file and not a shipped sweep spec"),
        (["sweep", "quick", "--samples", "0"], "--samples = 0: expected >= 1"),
        (["sweep", "quick", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"],
         "--workers sizes the embedded LocalCluster"),
        (["sweep", "quick", "--resume"], "--resume needs the --out"),
        (["sweep", "quick", "--scenario", "99", "--out", str(tmp_path)],
         r"run id 99: expected in \[0, 3\]"),
    ]:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert re.search(match, err) and "Traceback" not in err, err


def test_teaching_figures_fail_a_run_never_autonomous_and_skip_one_cut_short():
    import pandas as pd

    from drake_vic.experiment.sweep_report import ACCEPTANCE, _evaluate

    nan = float("nan")
    df = pd.DataFrame([
        # autonomous after 3.2 periods, -1.5 % at the release, 1 channel change: passes
        # (simulated_to_s is a phase's last logged sample, a log period before end_s)
        {"teach[0].end_s": 20.0, "teach[0].simulated_to_s": 19.998,
         "teach[0].periods_stroke_to_autonomy": 3.2, "teach[0].period_error_at_release_pct":
         -1.5, "teach[0].channel_changes_after_two_periods": 1, "auto[0].force_median_N": 5.4},
        # simulated to the release, never autonomous: fails the first two
        {"teach[0].end_s": 30.0, "teach[0].simulated_to_s": 29.998,
         "teach[0].periods_stroke_to_autonomy": nan, "teach[0].period_error_at_release_pct":
         nan, "teach[0].channel_changes_after_two_periods": 3, "auto[0].force_median_N": nan},
        # cut before the release (a sweep's duration): not measured
        {"teach[0].end_s": 30.0, "teach[0].simulated_to_s": 2.0,
         "teach[0].periods_stroke_to_autonomy": nan, "teach[0].period_error_at_release_pct":
         nan, "teach[0].channel_changes_after_two_periods": 0, "auto[0].force_median_N": nan},
    ])
    v = _evaluate(df, ACCEPTANCE)
    labels = [c.label for c in ACCEPTANCE if c.phase == "teach"]
    assert [v[labels[0]][i] for i in range(3)] == [True, False, None]
    assert [v[labels[1]][i] for i in range(3)] == [True, False, None]
    assert [v[labels[2]][i] for i in range(3)] == [True, False, True]  # 3 > 1 changes
    force = next(c.label for c in ACCEPTANCE if c.column == "force_median_N")
    assert [v[force][i] for i in range(3)] == [True, None, None]


def _report_rows(measured: list[bool]) -> list[dict]:
    """Rows like the quick sweep's: runs of 2 s ending before the release at 25 s, or (where
    ``measured``) run past it with passing autonomous figures."""
    rows = []
    for i, m in enumerate(measured):
        row = {"run_id": i, "status": "ok", "error": "", "simulated_time_s": 30.0 if m else 2.0,
               "teach[0].end_s": 25.0, "teach[0].simulated_to_s": 25.0 if m else 2.0,
               "tank_min_J": 1.0, "T_min_J": 0.1, "tank_power_min_W": 0.0, "rho_W": -2.5,
               "constraint_violations.tank_below_T_min": 0,
               "constraint_violations.power_below_rho": 0, "qp_failures": 0}
        if m:
            row.update({"auto[0].autonomous_fraction": 0.8, "auto[0].period_error_pct": 0.3,
                        "auto[0].tracking_rms_plane_mm": 0.5, "auto[0].force_median_N": 5.2,
                        "auto[0].force_in_band_fraction": 1.0,
                        "auto[0].time_release_to_autonomy_s": 0.0})
        rows.append(row)
    return rows


def test_the_report_counts_a_figure_passed_only_where_it_was_measured(tmp_path):
    from drake_vic.experiment.sweep_report import write_report

    sweep = load_sweep("quick")
    md, png, commands = write_report(sweep, tmp_path, _report_rows([False] * 4),
                                     spec_arg="quick")
    text = md.read_text()
    assert ("| period estimated within 2 % of the last three cycles' mean | ≤ 2 % | 0 | 0 of 4 "
            "| — |") in text
    assert "| every figure it measured, and no violation |  | 0 | 0 of 4 | — |" in text
    assert ("No run measured the robot alone: every run ends (at 2 s) before its first "
            "release (from 25 s).") in text
    assert "No run failed a figure it measured" in text and commands == []
    assert png.is_file()
    # one run measured (and passes), one did not: 1 of 2 measured, 100 %; no reason given
    md, _, _ = write_report(sweep, tmp_path, _report_rows([True, False]), spec_arg="quick")
    text = md.read_text()
    assert ("| tracking RMS in the surface plane under 2 mm | < 2 mm | 1 | 1 of 2 | 100 % |"
            in text)
    assert "| every figure it measured, and no violation |  | 1 | 1 of 2 | 100 % |" in text
    assert "No run measured the robot alone" not in text
