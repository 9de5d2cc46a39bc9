"""Recordings as robots and people log them (Drake-free): the columns of a file named by
its header in any of the common spellings, or stated by their order; and the placement of
a motion logged in any frame, on a plane at any tilt, by its mean plane.

**Columns.** A CSV whose first row (after ``#`` comment lines) has a cell that is not a
number is a header: each column is found by its name, in any order, case and spaces
ignored, a unit ``[s]``/``[m]`` after it ignored, a dotted ROS-style name by its last two
parts (``pose.position.x`` is ``position_x``); :data:`ALIASES` lists the accepted names;
other columns are ignored. Without a header the file has exactly 8 columns: ``t, x, y, z``
and the quaternion in the order ``quaternion`` states (``wxyz``: ``qw, qx, qy, qz``, the
default; ``xyzw``: ``qx, qy, qz, qw``, as ROS, Eigen's coefficients and scipy write it).
An ``.npz`` names its arrays as a header does.

**Placement by the mean plane** (``frame: fit``). With time weights ``w_i`` (the trapezoid
rule: the mean over time, whatever the sampling), the mean position ``c`` and the positions'
covariance ``C = sum w_i (p_i - c)(p_i - c)^T / sum w_i``; the plane's normal ``n`` is the
eigenvector of ``C``'s least eigenvalue (the least-squares plane), its sign chosen so that the
tool's mean z axis ``m = sum w_i R_BT,i e_z / sum w_i`` points against it (into the surface).
A path along a line (``C``'s second eigenvalue below :data:`LINE_SPREAD_M` squared: any plane
through it fits) takes the plane through the line that is normal to ``m`` instead. The
in-plane rotation is fixed by keeping the projection of the base x axis onto the plane as
the recording frame's x (the base y axis's when base x is within :data:`AXIS_NEAR_NORMAL_DEG`
of the normal): ``R_BR = [x_R, n x x_R, n]``, and the poses become
``p_R = R_BR^T (p_B - c)``, ``R_RT = R_BR^T R_BT``. Reported: the plane's tilt from the base's
horizontal ``acos(n . e_z)`` [deg], the residuals ``(p_i - c) . n`` out of the plane (RMS over
time and max), and the tool's mean angle from the inward normal ``acos(-m . n / |m|)``.
"""

from __future__ import annotations

import csv
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_vic.config_util import ConfigError
from drake_vic.control.pose_math import quat_multiply, quat_to_rotation, rotation_to_quat

__all__ = [
    "ALIASES",
    "AXIS_NEAR_NORMAL_DEG",
    "COLUMNS",
    "FRAMES",
    "LINE_SPREAD_M",
    "QUATERNION_ORDERS",
    "PlaneFit",
    "fit_plane",
    "read_columns",
]

COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
QUATERNION_ORDERS = ("wxyz", "xyzw")  # a header-less file's last four columns
FRAMES = ("surface", "fit")  # the file's poses in the surface's frame, or placed by the fit
# the accepted header names of each column (normalised: lower case, "_" for " ", "-", ".")
ALIASES = {
    "t": ("t", "time", "timestamp", "stamp", "time_s", "t_s"),
    **{a: (a, f"p{a}", f"pos_{a}", f"position_{a}", f"tcp_{a}") for a in "xyz"},
    **{f"q{a}": (f"q{a}", f"q_{a}", f"quat_{a}", f"quaternion_{a}", f"orientation_{a}",
                 f"rot_{a}") for a in "wxyz"},
}
LINE_SPREAD_M = 0.005  # m: a path whose second spread (RMS) is below this is a line
AXIS_NEAR_NORMAL_DEG = 8.0  # deg: base x this close to the normal gives no in-plane x


def bad(where: str, path: str, problem: str) -> ConfigError:
    """The one-line error of a recording: ``{where}.recording = 'path': problem``."""
    return ConfigError(f"{where}.recording = {path!r}: {problem}")


def accepted_names() -> str:
    """The accepted header names, for the errors: ``t: t|time|...; x: ...``."""
    return "; ".join(f"{c}: {'|'.join(names)}" for c, names in ALIASES.items())


def _normalised(name: str) -> str:
    s = name.strip().strip("\"'").strip().lower()
    s = re.sub(r"\s*[\[(](s|m)[\])]$", "", s)  # a unit after the name
    if "." in s:  # ROS-style pose.position.x: its last two parts
        s = "_".join(s.split(".")[-2:])
    return re.sub(r"[\s\-]+", "_", s)


_COLUMN_OF = {alias: c for c, names in ALIASES.items() for alias in names}


def _named(names: list[str], where: str, shown: str) -> dict[str, int]:
    """The index of each of :data:`COLUMNS` among the header ``names`` (errors: a column
    named twice, or missing, listing the accepted names)."""
    found: dict[str, int] = {}
    for j, name in enumerate(names):
        c = _COLUMN_OF.get(_normalised(name))
        if c is None:
            continue
        if c in found:
            raise bad(where, shown, f"columns {names[found[c]]!r} and {name!r} both name {c}"
                      " (expected one of each)")
        found[c] = j
    missing = [c for c in COLUMNS if c not in found]
    if missing:
        raise bad(where, shown, f"missing columns {missing} (expected {', '.join(COLUMNS)};"
                  f" found {', '.join(names) or 'none'}; accepted names: {accepted_names()};"
                  " or no header and 8 columns t, x, y, z and the quaternion in the order "
                  "quaternion: wxyz | xyzw states)")
    return found


def read_columns(path: Path, where: str, shown: str,
                 quaternion: str = "wxyz") -> dict[str, np.ndarray]:
    """The file's columns :data:`COLUMNS` as arrays (module docstring: a header, or the
    order ``quaternion``); one-line :class:`ConfigError` naming ``{where}.recording``."""
    if not path.is_file():
        raise bad(where, shown, "no such file (a path relative to the scenario file, or "
                  "absolute)")
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                cols = {k: np.asarray(data[k], float).ravel() for k in data.files}
        except (OSError, ValueError) as e:
            raise bad(where, shown, f"not a readable npz file ({e})") from None
        names = list(cols)
        return {c: cols[names[j]] for c, j in _named(names, where, shown).items()}
    if path.suffix.lower() != ".csv":
        raise bad(where, shown, "expected a .csv or .npz file")
    try:
        lines = [ln for ln in path.read_text().splitlines()
                 if ln.strip() and not ln.lstrip().startswith("#")]
    except (OSError, UnicodeDecodeError) as e:
        raise bad(where, shown, f"cannot read the file ({e})") from None
    if not lines:
        raise bad(where, shown, f"empty (expected a header row {', '.join(COLUMNS)} "
                  "and one row per sample)")
    rows = list(csv.reader(lines))
    if all(_is_number(cell) for cell in rows[0]):  # no header: the stated order
        order = ("t", "x", "y", "z") + tuple(f"q{a}" for a in quaternion)
        if len(rows[0]) != len(order):
            raise bad(where, shown, f"no header and {len(rows[0])} columns: expected 8 "
                      f"({', '.join(order)}, as quaternion: {quaternion} states) or a header"
                      f" naming the columns (accepted names: {accepted_names()})")
        names, index, first = list(order), {c: j for j, c in enumerate(order)}, 1
    else:
        names = [h.strip() for h in rows[0]]
        index = _named(names, where, shown)
        rows, first = rows[1:], 2
    cols = {}
    for c, j in index.items():
        values = []
        for i, row in enumerate(rows, start=first):
            try:
                values.append(float(row[j]))
            except (IndexError, ValueError):
                cell = row[j] if j < len(row) else ""
                raise bad(where, shown, f"row {i}, column {names[j]} = {cell!r}: expected a "
                          "number") from None
        cols[c] = np.array(values, float)
    return cols


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


@dataclass(frozen=True)
class PlaneFit:
    """The placement of a recording by its mean plane (module docstring), in the frame the
    file's poses are in (``B``, a robot's base): ``center`` [m] and ``R_BR`` (its columns the
    fitted frame's x, y and the normal ``n`` out of the surface); ``tilt_deg`` the normal's
    angle from the base z axis, ``rms_m`` and ``max_m`` the residuals out of the plane,
    ``tool_deg`` the tool's mean z axis from the inward normal, ``line`` whether the path
    was a line (the plane then from the tool axis)."""

    center: np.ndarray
    R_BR: np.ndarray
    tilt_deg: float
    rms_m: float
    max_m: float
    max_row: int
    tool_deg: float
    line: bool

    def describe(self) -> str:
        """One line for the run's start and ``check``."""
        line = " (a line: the plane through it normal to the tool's mean axis)" if self.line \
            else ""
        return (f"the path's mean plane{line} tilted {self.tilt_deg:.1f} deg from the "
                f"file's horizontal (x, y), {1e3 * self.rms_m:.2f} mm RMS and "
                f"{1e3 * self.max_m:.2f} mm max out of it, the tool's mean axis "
                f"{self.tool_deg:.1f} deg from its normal")

    def place(self, p: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The poses in the fitted frame: ``R_BR^T (p - center)``, ``R_BR^T R_BT``."""
        q_RB = rotation_to_quat(self.R_BR.T)
        return (p - self.center) @ self.R_BR, np.array([quat_multiply(q_RB, qi) for qi in q])


def _time_weights(t: np.ndarray) -> np.ndarray:
    """The trapezoid rule's weights over ``t`` (the integral mean over time)."""
    w = np.zeros(len(t))
    dt = np.diff(t)
    w[:-1] += 0.5 * dt
    w[1:] += 0.5 * dt
    return w / w.sum()


def fit_plane(t: np.ndarray, p: np.ndarray, q: np.ndarray) -> PlaneFit:
    """The mean plane and tool axis of the timed poses ``t`` (n,), ``p`` (n, 3) and unit
    ``q`` (n, 4) (module docstring)."""
    w = _time_weights(np.asarray(t, float))
    p = np.asarray(p, float)
    center = w @ p
    d = p - center
    C = (d * w[:, None]).T @ d
    evals, evecs = np.linalg.eigh(C)  # ascending
    tool_z = np.array([quat_to_rotation(qi)[:, 2] for qi in q])
    m = w @ tool_z
    line = math.sqrt(max(float(evals[1]), 0.0)) < LINE_SPREAD_M
    if line:  # any plane through the line fits: the one normal to the tool's mean axis
        u = evecs[:, 2]
        n = m - (m @ u) * u
    else:
        n = evecs[:, 0]
    n = n / np.linalg.norm(n)
    if float(n @ m) > 0.0:  # the tool points into the surface: against the normal
        n = -n
    axis = np.array([1.0, 0.0, 0.0])
    if abs(float(n @ axis)) > math.cos(math.radians(AXIS_NEAR_NORMAL_DEG)):
        axis = np.array([0.0, 1.0, 0.0])
    x = axis - (axis @ n) * n
    x = x / np.linalg.norm(x)
    R_BR = np.column_stack([x, np.cross(n, x), n])
    r = d @ n
    cos_tool = -float(m @ n) / float(np.linalg.norm(m)) if np.linalg.norm(m) > 0 else -1.0
    return PlaneFit(
        center=center, R_BR=R_BR, tilt_deg=math.degrees(math.acos(np.clip(n[2], -1.0, 1.0))),
        rms_m=math.sqrt(float(w @ (r * r))), max_m=float(np.max(np.abs(r))),
        max_row=int(np.argmax(np.abs(r))),
        tool_deg=math.degrees(math.acos(np.clip(cos_tool, -1.0, 1.0))), line=line)
