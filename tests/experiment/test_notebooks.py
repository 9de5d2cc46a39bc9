"""The notebooks (issue 7) run top to bottom with a short scenario and draw what they
promise, so they cannot rot.

Each notebook is executed by nbclient in a kernel that runs this interpreter (a kernelspec
written to a temporary ``JUPYTER_PATH``, so a fresh ``pip install -e ".[test]"`` venv works
without ``ipykernel install``), in a temporary working directory. Parameters are injected
as a cell after the one tagged ``parameters`` (as papermill does).
"""

import json
import re
import sys
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")

NOTEBOOKS = Path(__file__).resolve().parents[2] / "notebooks"


def _execute(name: str, parameters: str, tmp_path: Path, monkeypatch) -> "nbformat.NotebookNode":
    kernels = tmp_path / "jupyter" / "kernels" / "python3"
    kernels.mkdir(parents=True)
    (kernels / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (tests)", "language": "python"}))
    monkeypatch.setenv("JUPYTER_PATH", str(tmp_path / "jupyter"))  # searched first
    monkeypatch.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend draws PNGs
    monkeypatch.setenv("TMPDIR", str(tmp_path))  # where a notebook writes its own run
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    for cell in nb.cells:  # outputs are not committed
        assert cell.cell_type != "code" or not cell.outputs, f"{name}: committed outputs"
    index = next(i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", []))
    nb.cells.insert(index + 1, nbformat.v4.new_code_cell(parameters))
    work = tmp_path / "work"
    work.mkdir()
    client = nbclient.NotebookClient(nb, timeout=600, kernel_name="python3",
                                     resources={"metadata": {"path": str(work)}})
    client.execute()  # raises CellExecutionError with the cell's traceback
    return nb


def _images(nb) -> int:
    return sum("image/png" in out.get("data", {}) for cell in nb.cells
               if cell.cell_type == "code" for out in cell.outputs)


def _stdout(nb) -> str:
    return "".join(out.get("text", "") for cell in nb.cells if cell.cell_type == "code"
                   for out in cell.outputs if out.get("name") == "stdout")


def test_wiping_analysis_notebook(tmp_path, monkeypatch):
    # 1 s still, 3 s approach, 5 periods of 4 s taught, 5 s alone: gamma crosses 0.95
    # before the run ends, so the zoom shows a real transition and the autonomous rows exist
    nb = _execute("wiping_analysis.ipynb", "RUN_DIR = None\nCYCLES = 5\nAUTONOMOUS_S = 5.0",
                  tmp_path, monkeypatch)
    text = _stdout(nb)
    # Fig. 3, the transition zoom, the AFO periods, K against K_des
    assert _images(nb) == 4
    # the run was written to and read back from a run directory
    run_dirs = list(tmp_path.glob("drake_vic_edge_*"))
    assert len(run_dirs) == 1
    assert {"log.npz", "summary.json", "scenario.yaml"} <= {p.name for p in run_dirs[0].iterdir()}
    # the metrics table: a column per phase, the rows of the summary
    header = next(line for line in text.splitlines() if line.startswith("metric"))
    assert header.split()[1:] == ["standstill", "teach:edge", "auto:edge"]
    for row in ("release -> gamma>=0.95 [s]", "tracking RMS, plane [mm]", "force median [N]"):
        assert row in text
    # the regulator's core replayed on the logged inputs gives the logged gamma: the closed
    # loop's gamma is eq:autonomyrate + eq:lowpass of those signals, nothing else
    replay = float(re.search(r"replayed γ vs logged γ in the window: max \|Δ\| = (\S+)",
                             text).group(1))
    assert replay < 1e-9
    # the logged K_des is eq:Kdes of the logged gamma, on every axis
    kdes = re.search(r"eq:Kdes\(γ\)\| per axis: \[([^\]]*)\]", text).group(1)
    assert len(kdes.split()) == 6
    assert max(float(v) for v in kdes.split()) < 1e-9
    # the summary's tracking RMS recomputed from log.npz alone
    m = re.search(r"recomputed from log.npz ([\d.]+) mm \(summary ([\d.]+) mm\)", text)
    assert m and m.group(1) == m.group(2)


@pytest.mark.slow  # two 26 s closed loops: in the slow suite (CI runs it)
def test_tuning_notebook(tmp_path, monkeypatch):
    # QUICK: nu1 in {450, 4500} (the paper's and the tuned default), 2 x 26 s simulated
    nb = _execute("tuning.ipynb", "QUICK = True", tmp_path, monkeypatch)
    text = _stdout(nb)
    # the sweep summary, the gamma traces with the push zoom, the offline replay
    assert _images(nb) == 3
    rows = {}
    for line in text.splitlines():
        fields = line.split()
        if len(fields) == 7 and fields[0] in ("450", "4500"):
            rows[fields[0]] = [float("inf") if f == "never" else float(f) for f in fields]
    assert set(rows) == {"450", "4500"}, text
    # columns: value, time to autonomy, tracking RMS, gamma before the push, min gamma
    # after it, gamma at the end, max deviation. With the same demonstration, a smaller
    # nu1 turns the error term of eq:autonomyrate negative only at a larger error (4.7 cm
    # against 1.5 cm): it is autonomous sooner ...
    assert rows["450"][1] < rows["4500"][1], text
    # ... and the same push costs it less autonomy
    assert rows["450"][4] >= rows["4500"][4], text
    # the offline replay with the run's own parameters reproduces the logged gamma
    replay = float(re.search(r"max \|γ_replay − γ_log\| = (\S+)", text).group(1))
    assert replay < 1e-9


def test_sweep_analysis_notebook(tmp_path, monkeypatch):
    # a tiny quick sweep made by the notebook itself: 2 runs of 1 s on one local worker
    pytest.importorskip("distributed")
    nb = _execute("sweep_analysis.ipynb", "SWEEP_DIR = None\nSAMPLES = 1\nDURATION = 1.0",
                  tmp_path, monkeypatch)
    text = _stdout(nb)
    assert _images(nb) == 1  # tank minimum against T_min, a figure against a parameter
    sweeps = list(tmp_path.glob("drake_vic_sweep_*"))
    assert len(sweeps) == 1 and (sweeps[0] / "results.parquet").is_file()
    assert "rows: 2," in text and "status: {'ok': 2}" in text
    # the table shows the swept parameters by their paths
    header = next(line for line in text.splitlines() if line.split()[:2] == ["run_id", "status"])
    assert "station.friction" in header and "controller.tank.K_am[2]" in header
    assert "tank/power violations over 2 runs: 0" in text
    assert text.count("--scenario") == 2


def test_notebooks_need_nothing_outside_the_repository():
    # every path a notebook names that climbs out of notebooks/ must land in the repository
    # (a clone has no ../shared/...); the paper is cited by its title instead
    root = NOTEBOOKS.parent
    for path in sorted(NOTEBOOKS.glob("*.ipynb")):
        nb = json.loads(path.read_text())
        text = "".join("".join(c["source"]) for c in nb["cells"])
        assert "/work/" not in text, path.name
        for ref in re.findall(r"\.\./[\w./-]+", text):
            assert (NOTEBOOKS / ref).resolve().is_relative_to(root), (path.name, ref)
            assert (NOTEBOOKS / ref).exists(), (path.name, ref)
