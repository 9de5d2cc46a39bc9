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

# public name -> module that defines it
_EXPORTS = {
    # the five controller systems and their configurations
    "PeriodicDMP": "periodic_dmp",
    "DMPConfig": "periodic_dmp",
    "AFO": "frequency_oscillator",
    "AFOConfig": "frequency_oscillator",
    "AutonomyRegulator": "autonomy",
    "AutonomyConfig": "autonomy",
    "TankQP": "energy_tank",
    "TankQPConfig": "energy_tank",
    "FDCC": "fdcc",
    "FDCCConfig": "fdcc",
    # the simulated cell
    "StationConfig": "station",
    "AddWipingStation": "station",
    "SimulatedOperator": "operator",
    # scenarios, the diagram, the run
    "Scenario": "scenario",
    "load_scenario": "scenario",
    "ControllerConfig": "scenario",
    "build_wiping_diagram": "diagram",
    "run_scenario": "run",
    "RunResult": "run",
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
