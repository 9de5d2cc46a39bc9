"""drake_vic: a passivity-based variable impedance controller that learns periodic
interactive tasks (wiping, polishing) from a hands-on demonstration, as a Drake diagram.

Implements Dalle Vedove, Lamon, Fontanelli, Palopoli, Saveriano, "A Passivity-Based
Variable Impedance Controller for Incremental Learning of Periodic Interactive Tasks".

The public names are imported lazily so that ``import drake_vic`` stays cheap and a
Drake-free core can be used without loading pydrake.
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

# public name -> module that defines it. The package's folders show the architecture:
# control/ (paper Fig. 1, the controller), sim/ (the simulated cell), experiment/ (scenarios,
# the closed loop, its run and metrics), perf/ (benchmarks).
_EXPORTS = {
    # the five controller systems and their configurations
    "PeriodicDMP": "control.periodic_dmp",
    "DMPConfig": "control.periodic_dmp_core",
    "AFO": "control.afo",
    "AFOConfig": "control.afo_core",
    "AutonomyRegulator": "control.autonomy_regulator",
    "AutonomyConfig": "control.autonomy_regulator_core",
    "TankQP": "control.tank_qp",
    "TankQPConfig": "control.tank_qp_core",
    "FDCC": "control.fdcc",
    "FDCCConfig": "control.fdcc_core",
    # the controller as one unit, for any cell that offers a UR5e's ports
    "ControllerConfig": "control.controller",
    "add_controller": "control.controller",
    "controller_profile": "control.controller",
    # the simulated cell
    "StationConfig": "sim.station",
    "AddWipingStation": "sim.station",
    "MakeWipingStation": "sim.station",
    "SimulatedOperator": "sim.operator",
    # scenarios, the diagram, the run
    "Scenario": "experiment.scenario",
    "load_scenario": "experiment.scenario",
    "build_wiping_diagram": "experiment.diagram",
    "run_scenario": "experiment.run",
    "write_run": "experiment.run",
    "RunResult": "experiment.run",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'drake_vic' has no attribute {name!r}")
    value = getattr(importlib.import_module(f"drake_vic.{module}"), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
