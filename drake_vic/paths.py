"""Where the shipped model files live (every model ships in ``models/``; nothing is
downloaded at run time)."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["models_dir", "model_path"]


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
