"""A sweep's files beside its table: the rows read back, the fingerprint that says what
the runs are, and each run's scenario and rerun command (used by :mod:`sweep` and by
:mod:`sweep_report`, which :mod:`sweep` calls: a module of its own, so neither imports the
other's caller)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from pathlib import Path

from drake_vic.experiment.sweep_spec import Sweep

__all__ = ["fingerprint", "read_rows", "rerun_command", "scenario_path", "write_scenario"]


def read_rows(path: Path) -> list[dict]:
    """The rows of a ``results.parquet`` as dicts (missing values None, lists as lists)."""
    import pandas as pd

    df = pd.read_parquet(path)
    rows = []
    for record in df.to_dict("records"):
        rows.append({k: (None if isinstance(v, float) and math.isnan(v) else
                         (v.tolist() if hasattr(v, "tolist") else v))
                     for k, v in record.items()})
    return rows


def fingerprint(sweep: Sweep) -> str:
    """Identifies what the runs are (all but the sample count, which ``resume`` may
    raise): the spec's fields, its overrides and the base scenarios."""
    from pydrake.common.yaml import yaml_dump_typed

    spec = dataclasses.asdict(sweep.spec)
    spec.pop("samples")
    spec.pop("name")
    spec.pop("description")
    for p in spec["parameters"]:  # (no condition: as before conditions existed)
        if not p["when"]:
            p.pop("when")
    text = json.dumps(spec, sort_keys=True, default=str) + sweep.overrides_yaml + "".join(
        yaml_dump_typed(b) for b in sweep.bases.values())
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def scenario_path(out_dir: str | Path, run_id: int) -> Path:
    return Path(out_dir) / "scenarios" / f"run-{run_id:06d}.yaml"


def write_scenario(sweep: Sweep, run_id: int, out_dir: str | Path) -> Path:
    """Write run ``run_id``'s scenario (rebuilt from the spec) where ``drake-vic run`` can
    take it: ``OUT/scenarios/run-NNNNNN.yaml``. A recording is named relative to that file
    (as a scenario file names it), so OUT can be moved or shipped whole."""
    import copy
    import os

    from pydrake.common.yaml import yaml_dump_typed

    sample = sweep.sample(run_id)
    path = scenario_path(out_dir, run_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    scenario = copy.deepcopy(sample.scenario)
    for d in scenario.demonstrations:
        if d.recording and Path(d.recording).is_absolute():
            d.recording = os.path.relpath(d.recording, path.parent.resolve())
    head = (f"# run {run_id} of sweep {sweep.spec.name} ({sweep.source}), sample "
            f"{sample.sample}, seed {sample.seed}\n")
    if sample.rejected:
        head += f"# rejected: {sample.rejected}\n"
    path.write_text(head + yaml_dump_typed(scenario))
    return path


def rerun_command(sweep: Sweep, run_id: int, out_dir: str | Path) -> str:
    """The ``drake-vic run`` command that reruns one row alone."""
    duration = f" --duration {sweep.spec.duration:g}" if sweep.spec.duration else ""
    return (f"drake-vic run {scenario_path(out_dir, run_id)}{duration} "
            f"--out {Path(out_dir) / 'reruns' / f'run-{run_id:06d}'}")
