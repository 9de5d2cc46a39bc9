"""Where the shipped model files live (every model ships in ``models/``; nothing is
downloaded at run time)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["MODELS_PACKAGE", "add_models_package", "models_dir", "model_path"]

#: The package name of ``models/`` (its ``package.xml``): the station's directives refer to
#: the model files as ``package://drake_vic_models/<file>``.
MODELS_PACKAGE = "drake_vic_models"


def models_dir() -> Path:
    """The ``models/`` folder of this checkout (override with ``DRAKE_VIC_MODELS``)."""
    env = os.environ.get("DRAKE_VIC_MODELS")
    path = Path(env) if env else Path(__file__).resolve().parent.parent / "models"
    if not path.is_dir():
        raise FileNotFoundError(
            f"drake_vic models folder not found at {path}: install the package from its "
            "checkout with `pip install -e .` or set DRAKE_VIC_MODELS"
        )
    return path


def model_path(name: str) -> Path:
    """Absolute path of a shipped model file, e.g. ``model_path('ur5e.urdf')``."""
    path = models_dir() / name
    if not path.is_file():
        raise FileNotFoundError(f"model file {name!r} not found in {models_dir()}")
    return path


def add_models_package(parser) -> None:
    """Registers ``models/package.xml`` in the ``PackageMap`` of a Drake ``Parser``, so that
    ``package://drake_vic_models/...`` URIs resolve to the shipped model files."""
    parser.package_map().AddPackageXml(str(model_path("package.xml")))
