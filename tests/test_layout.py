"""The package's layout is its architecture: the controller (``drake_vic/control``) does not
know of the simulated cell, the experiment or the benchmarks, and its maths imports without
pydrake. Read from the source files themselves (every ``import``, also inside functions)."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "drake_vic"


def _imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports, absolute (relative imports resolved)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    package = ".".join(path.relative_to(PACKAGE.parent).with_suffix("").parts[:-1])
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                name = f"{base}.{node.module}" if node.module else base
            else:
                name = node.module
            found.add(name)
            found.update(f"{name}.{alias.name}" for alias in node.names)
    return found


CONTROL_FILES = sorted((PACKAGE / "control").glob("*.py"))


@pytest.mark.parametrize("path", CONTROL_FILES, ids=lambda p: p.name)
def test_control_imports_nothing_of_sim_experiment_or_perf(path):
    forbidden = ("drake_vic.sim", "drake_vic.experiment", "drake_vic.perf", "drake_vic.cli")
    bad = sorted(m for m in _imported_modules(path) if m.startswith(forbidden))
    assert not bad, f"{path.name} imports {bad}: control/ must not depend on them"


def test_the_import_reader_sees_a_forbidden_import(tmp_path):
    # the rule above can fail: a file that imports the station is reported
    fake = PACKAGE / "control" / "_layout_probe.py"
    try:
        fake.write_text("def f():\n    from drake_vic.sim.station import StationConfig\n"
                        "from ..experiment import run\n")
        found = _imported_modules(fake)
    finally:
        fake.unlink()
    assert "drake_vic.sim.station" in found
    assert "drake_vic.experiment.run" in found


# Drake-free modules: the controller's maths a reader checks against the paper, and the
# simulated cell's kinematics and table of surfaces.
DRAKE_FREE = [
    "drake_vic.control._afo_fast",
    "drake_vic.control._autonomy_regulator_fast",
    "drake_vic.control._periodic_dmp_fast",
    "drake_vic.control._tank_qp_fast",
    "drake_vic.control.afo_core",
    "drake_vic.control.autonomy_regulator_core",
    "drake_vic.control.fast_paths",
    "drake_vic.control.fdcc_core",
    "drake_vic.control.periodic_dmp_catch_up",
    "drake_vic.control.periodic_dmp_core",
    "drake_vic.control.periodic_dmp_equations",
    "drake_vic.control.periodic_dmp_filter",
    "drake_vic.control.periodic_dmp_phase_lock",
    "drake_vic.control.pose_math",
    "drake_vic.control.state_layout",
    "drake_vic.control.tank_qp_core",
    "drake_vic.control.wrench_conditioning",
    "drake_vic.sim.ft_reading",
    "drake_vic.sim.human",
    "drake_vic.sim.make_recordings",
    "drake_vic.sim.recording_periods",
    "drake_vic.sim.recording_files",
    "drake_vic.sim.recordings",
    "drake_vic.sim.surfaces",
    "drake_vic.sim.ur5e_kinematics",
]


@pytest.mark.parametrize("module", DRAKE_FREE)
def test_control_cores_import_without_pydrake(module):
    # a fresh interpreter in which importing pydrake fails
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name == 'pydrake' or name.startswith('pydrake.'):\n"
        "            raise ImportError('pydrake blocked by the test')\n"
        "sys.meta_path.insert(0, Block())\n"
        f"import {module}\n"
        "assert not any(m.startswith('pydrake') for m in sys.modules)\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """Each drake_vic module -> the drake_vic modules it imports (any import: at the top,
    inside a function, or for a type only)."""
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {name: {m for m in _imported_modules(path) if m in modules and m != name}
            for name, path in modules.items()}


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), sorted."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(found)


def test_the_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycles_among_the_package_modules():
    graph = _import_graph()
    assert "drake_vic.control.fdcc_core" in graph  # the graph is the package's
    assert "drake_vic.control.wrench_conditioning" in graph["drake_vic.control.fdcc_core"]
    assert _cycles(graph) == []
