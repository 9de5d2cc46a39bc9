"""The README's Python example runs as written, and its set-up commands are the ones CI runs."""

import re
from pathlib import Path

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
