"""The formula paths of a demonstration in the surface's path plane, one place for all.

At the path phase angle ``wt`` [rad] (one period per ``2 pi``), a shape of size ``a``
(and ``b``, the figure-eight's width) [m] is at ``(x, y)`` along the path's direction and
across it::

    line, tilt   (a/2 sin wt, 0)               a stroke of length a
    circle       (a sin wt, a (1 - cos wt))    diameter 2a, through the start
    figure8      (a sin wt, b/2 sin 2wt)       length 2a, width b

(``tilt`` also rocks the tool about the path direction: the operator's part.)
"""

from __future__ import annotations

import math

__all__ = ["FORMULA_SHAPES", "shape_offset"]

FORMULA_SHAPES = ("line", "circle", "figure8", "tilt")


def shape_offset(shape: str, a: float, b: float, wt: float) -> tuple[float, float]:
    """``(x, y)`` [m] of the formula ``shape`` (module docstring) at ``wt`` [rad]."""
    if shape == "line" or shape == "tilt":
        return 0.5 * a * math.sin(wt), 0.0
    if shape == "circle":
        return a * math.sin(wt), a * (1.0 - math.cos(wt))
    if shape == "figure8":
        return a * math.sin(wt), 0.5 * b * math.sin(2.0 * wt)
    raise ValueError(f"shape: expected one of {FORMULA_SHAPES}, got {shape!r}")
