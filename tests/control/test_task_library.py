"""The task library (task_library.py): a task's files round trip, the manifest, the digest,
the errors that name the file, and the learned cycle against a motion worked out by hand."""

import json
import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.control.periodic_dmp_core import DMPConfig
from drake_vic.control.task_library import (
    CYCLE_SAMPLES,
    MANIFEST,
    Task,
    TaskLibrary,
    learned_cycle,
    tool_axis_of,
)

PHASES = 2.0 * np.pi * np.arange(CYCLE_SAMPLES) / CYCLE_SAMPLES
GOAL = np.array([0.4, 0.0, 0.1, 0.0, 1.0, 0.0, 0.0])  # tool pointing down (z axis -z)


def sine_weights(amplitude: float, config: DMPConfig, row: int = 1) -> np.ndarray:
    """Weights whose forcing term is, at each kernel centre, the f_d that makes
    ``y = g + a sin(phi)`` a solution of eq:singledmp in the phase (Omega = 1 per radian):
    ``y'' - alpha (beta (g - y) - y') = a (alpha beta - 1) sin + alpha a cos``."""
    n = config.num_kernels
    c = 2.0 * np.pi * np.arange(n) / n
    w = np.zeros((6, n))
    w[row] = amplitude * ((config.alpha * config.beta - 1.0) * np.sin(c)
                          + config.alpha * np.cos(c))
    return w


def a_task(name="edge", amplitude=0.05, period=4.0) -> Task:
    config = DMPConfig()
    w = sine_weights(amplitude, config)
    cycle, quaternions = learned_cycle(w, GOAL, config)
    rng = np.random.default_rng(3)
    return Task(name=name, weights=w, covariance=rng.uniform(0.01, 1.0, w.shape), goal=GOAL,
                period=period, cycle=cycle, tool_axis=tool_axis_of(quaternions),
                metadata={"surface": "table", "stored_by_run": "test"})


def test_learned_cycle_is_the_motion_the_weights_were_made_for():
    # the limit cycle of a DMP whose forcing term was computed by hand for g + a sin(phi):
    # the kernels' interpolation and the Euler steps leave ~1 % of the amplitude
    a = 0.05
    cycle, quaternions = learned_cycle(sine_weights(a, DMPConfig()), GOAL, DMPConfig())
    assert cycle.shape == (CYCLE_SAMPLES, 3)
    assert np.max(np.abs(cycle[:, 1] - a * np.sin(PHASES))) < 0.03 * a
    np.testing.assert_allclose(cycle[:, [0, 2]], np.tile(GOAL[[0, 2]], (CYCLE_SAMPLES, 1)),
                               atol=1e-12)  # the other rows have no forcing: at g
    np.testing.assert_allclose(tool_axis_of(quaternions), [0.0, 0.0, -1.0], atol=1e-12)


def test_task_files_round_trip(tmp_path):
    task = a_task()
    entry = task.save(tmp_path)
    back = Task.load(tmp_path, entry)
    for field in ("weights", "covariance", "goal", "cycle", "tool_axis"):
        np.testing.assert_array_equal(getattr(back, field), getattr(task, field))
    assert back.period == task.period and back.metadata == task.metadata
    assert back.digest() == entry["digest"] == task.digest()
    npz, meta_file = (tmp_path / f for f in entry["files"])
    assert npz.name == f"edge.{entry['digest'][:12]}.npz"  # named by its content
    meta = json.loads(meta_file.read_text())  # readable with json alone
    assert meta["format"] == 1 and meta["num_kernels"] == 25 and meta["period_s"] == 4.0
    with np.load(npz) as data:  # ... and numpy alone
        np.testing.assert_array_equal(data["weights"], task.weights)


def test_library_round_trip_and_digest(tmp_path):
    library = TaskLibrary([a_task("edge"), a_task("circle", amplitude=0.03, period=5.0)])
    library.save(tmp_path / "lib")
    back = TaskLibrary.load(tmp_path / "lib")
    assert back.names() == ["edge", "circle"]
    assert back.digest() == library.digest()
    # the digest is of the content: another period is another library
    other = TaskLibrary([a_task("edge"), a_task("circle", amplitude=0.03, period=5.1)])
    assert other.digest() != library.digest()
    manifest = json.loads((tmp_path / "lib" / MANIFEST).read_text())
    assert [e["name"] for e in manifest["tasks"]] == ["edge", "circle"]
    assert not list((tmp_path / "lib").glob(".*tmp*"))  # nothing half-written left
    assert len(list((tmp_path / "lib").glob("*.npz"))) == 2


def test_a_missing_folder_is_an_empty_library(tmp_path):
    assert len(TaskLibrary.load(tmp_path / "nothing-here")) == 0


def test_unique_names():
    library = TaskLibrary([a_task("edge")])
    assert library.unique_name("edge") == "edge-2"
    assert library.unique_name("circle on board") == "circle-on-board"
    with pytest.raises(ConfigError, match="already in the library"):
        library.add(a_task("edge"))


@pytest.mark.parametrize("name", ["../x", "a/b", "", ".hidden", "x" * 65])
def test_bad_task_names_are_refused(name):
    with pytest.raises(ConfigError, match="task name"):
        a_task(name)


def test_faults_name_the_file(tmp_path):
    TaskLibrary([a_task()]).save(tmp_path)
    manifest = json.loads((tmp_path / MANIFEST).read_text())
    meta_file = tmp_path / manifest["tasks"][0]["files"][1]
    meta_file.write_text(meta_file.read_text().replace('"period_s": 4.0', '"period_s": 4.5'))
    with pytest.raises(ConfigError, match="changed since it was written"):
        TaskLibrary.load(tmp_path)
    for broken, says in (("{not json", MANIFEST), ("[1, 2]", "expected a mapping"),
                         ('{"format": 1, "tasks": [{"nom": "x"}]}', "a task entry"),
                         ('{"format": 1, "tasks": 3}', "expected a list")):
        (tmp_path / MANIFEST).write_text(broken)
        with pytest.raises(ConfigError, match=says):
            TaskLibrary.load(tmp_path)


def test_an_update_replaces_the_files_and_the_manifest_last(tmp_path):
    library = TaskLibrary([a_task("edge"), a_task("circle", amplitude=0.03)])
    library.save(tmp_path)
    before = {p.name for p in tmp_path.iterdir()}
    library.replace(0, a_task("edge", period=3.8))
    library.save(tmp_path)
    after = {p.name for p in tmp_path.iterdir()}
    # the circle's files untouched, the edge's old ones gone, the new ones listed
    assert len(after) == len(before) and len(after - before) == 2
    assert TaskLibrary.load(tmp_path).tasks[0].period == 3.8
    (tmp_path / "notes.txt").write_text("mine")  # a file of the user's is left alone
    library.save(tmp_path)
    assert (tmp_path / "notes.txt").read_text() == "mine"


def test_a_library_another_dmp_learned_is_refused():
    from drake_vic.control.task_library import check_compatible, dmp_metadata

    task = a_task()
    task.metadata["dmp"] = dmp_metadata(DMPConfig())
    check_compatible(TaskLibrary([task]), DMPConfig())  # the same: fine
    with pytest.raises(ConfigError, match="num_kernels = 30"):
        check_compatible(TaskLibrary([task]), DMPConfig(num_kernels=30))
    with pytest.raises(ConfigError, match=r"dmp\.alpha = 48"):
        check_compatible(TaskLibrary([task]), DMPConfig(alpha=40.0))


def test_bad_arrays_are_refused():
    task = a_task()
    with pytest.raises(ConfigError, match="goal"):
        Task(name="x", weights=task.weights, covariance=task.covariance, goal=np.zeros(6),
             period=4.0, cycle=task.cycle, tool_axis=task.tool_axis)
    with pytest.raises(ConfigError, match="period"):
        Task(name="x", weights=task.weights, covariance=task.covariance, goal=GOAL,
             period=math.nan, cycle=task.cycle, tool_axis=task.tool_axis)
    with pytest.raises(ConfigError, match="unit quaternion"):
        Task(name="x", weights=task.weights, covariance=task.covariance,
             goal=np.r_[GOAL[:3], 0.0, 0.0, 0.0, 0.0], period=4.0, cycle=task.cycle,
             tool_axis=task.tool_axis)
