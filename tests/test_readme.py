"""The README is a user manual that stays true: its Python example runs as written, its
set-up commands are the ones CI runs, its scenario file and recording load, every command
and module it names exists, every link resolves, its field tables are those the
dataclasses generate, and it stays short (no development diary)."""

import importlib.util
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()


def test_readme_python_example_runs_as_written():
    blocks = re.findall(r"```python\n(.*?)```", README, flags=re.S)
    assert blocks, "the README has no Python example"
    namespace: dict = {}
    exec(compile(blocks[0], "README.md", "exec"), namespace)  # noqa: S102
    # what the example reads back is real: a finite tank energy and a unit quaternion
    result = namespace["result"]
    assert result.complete
    assert result.summary["tank_min_J"] >= 0.1
    pose = namespace["dmp"].GetOutputPort("pose_desired").Eval(namespace["context"])
    assert abs(sum(c * c for c in pose[3:]) - 1.0) < 1e-9


def test_ci_runs_the_readme_test_command():
    bash = re.findall(r"```bash\n(.*?)```", README, flags=re.S)
    test_cmd = [b for b in bash if "pytest" in b]
    assert test_cmd, "the README has no test command"
    line = [ln for ln in test_cmd[0].splitlines() if "pytest" in ln][0]
    install_and_test = line.split("&& ", 3)[-1].strip()  # after venv creation + activation
    ci = (ROOT / ".ci" / "run").read_text()
    assert install_and_test in ci


def test_a_manual_not_a_diary():
    lines = README.splitlines()
    assert len(lines) <= 370
    module_map = next(i for i, line in enumerate(lines) if line.startswith("## Module map"))
    assert module_map < 150
    assert not re.search(r"\bissues? \d+|\bsession\b", README, flags=re.I)
    hashes = set(re.findall(r"`([0-9a-f]{7,40})`", README))
    assert len(hashes) <= 1, hashes  # the one commit the results were measured on


def test_the_readmes_scenario_file_loads(tmp_path):
    from drake_vic.experiment.scenario import load_scenario

    (block,) = re.findall(r"```yaml\n(.*?)```", README, flags=re.S)
    path = tmp_path / "mine.yaml"
    path.write_text(block)
    scenario = load_scenario(path)
    d = scenario.demonstrations[0]
    assert (d.shape, d.surface, d.size, d.period) == ("circle", "board", [0.04], 3.5)


def test_the_readmes_recording_loads_and_fits_the_table(tmp_path):
    from drake_vic.experiment.scenario import DemonstrationConfig

    block = re.search(r"```\n(t,x,y,z,qw,qx,qy,qz\n.*?)```", README, flags=re.S).group(1)
    path = tmp_path / "line.csv"
    path.write_text(block)
    d = DemonstrationConfig(shape="recorded", recording=str(path), surface="table",
                            period=0.0)
    d.validate("demonstrations[0]")  # read, one period, closed, pointing into the surface
    assert d.nominal_period() == 4.0


def test_every_command_and_module_the_readme_names_exists():
    from drake_vic.cli import build_parser

    commands = set(build_parser()._subparsers._group_actions[0].choices)
    for cmd in re.findall(r"drake-vic ([a-z]+)", README):
        assert cmd in commands, cmd
    for module in set(re.findall(r"python -m ([\w.]+)", README)) - {"venv", "pytest", "pip"}:
        assert importlib.util.find_spec(module) is not None, module
    for path in re.findall(r"`((?:drake_vic|control|sim|experiment)/[\w/.*]+\.(?:py|yaml))`",
                           README):
        if "*" in path or "/" not in path:
            continue
        full = ROOT / path if path.startswith("drake_vic/") else ROOT / "drake_vic" / path
        assert full.exists(), path


def test_every_link_and_picture_resolves():
    for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", README):
        if target.startswith("http"):
            continue
        assert (ROOT / target).exists(), target


def test_the_field_tables_are_those_the_dataclasses_generate():
    from drake_vic.experiment.reference import BEGIN, END, scenario_tables

    inside = README[README.index(BEGIN) + len(BEGIN):README.index(END)]
    assert inside == "\n" + scenario_tables(), (
        "run `python -m drake_vic.experiment.reference` to regenerate README.md's tables")


def test_the_acceptance_table_is_the_one_the_code_judges_by():
    from drake_vic.experiment.acceptance import ACCEPTANCE
    from drake_vic.experiment.reference import ACCEPTANCE_BEGIN, ACCEPTANCE_END

    inside = README[README.index(ACCEPTANCE_BEGIN) + len(ACCEPTANCE_BEGIN):
                    README.index(ACCEPTANCE_END)]
    rows = [line for line in inside.splitlines() if line.startswith("| ")][2:]
    assert len(rows) == len(ACCEPTANCE)
    for row, c in zip(rows, ACCEPTANCE):  # label, bound and key as the code has them
        assert row.startswith(f"| {c.label} | {c.test} |") and f"`{c.column}`" in row, row


@pytest.mark.parametrize("name", ["Scenario", "DemonstrationConfig", "HumanConfig",
                                  "BoardMoveConfig", "PushConfig"])
def test_every_scenario_field_is_in_the_reference(name):
    import dataclasses

    from drake_vic.experiment import scenario

    cls = getattr(scenario, name)
    for f in dataclasses.fields(cls):
        if f.name in ("demonstrations", "board_moves", "pushes", "sensor_faults", "human",
                      "operator", "station", "controller"):
            continue
        assert re.search(rf"\| `([\w\[\].]*\.)?{f.name}` \|", README), (name, f.name)
