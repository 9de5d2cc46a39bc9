"""Recorded hand motions (Drake-free): one period of timed TCP poses, read from a file,
checked, closed and replayed periodically by the simulated operator (``shape: recorded``).

**The file.** A CSV (lines starting with ``#`` are comments) or an ``.npz`` of ``t`` [s],
``x, y, z`` [m] and the TCP orientation's unit quaternion, its columns named by a header in
any order and the common spellings, or in the order ``t, x, y, z`` and the quaternion as
``quaternion`` (``wxyz`` | ``xyzw``) states (:mod:`drake_vic.sim.recording_files`).
Time must increase strictly; every quaternion must have unit norm within
:data:`QUATERNION_TOLERANCE` (it is normalised after the check; its sign may flip from row
to row, it is made continuous). The file holds **one period** of a closed curve: the last
pose must be within :data:`CLOSURE_TOLERANCE_M` and :data:`CLOSURE_TOLERANCE_DEG` of the
first; that remaining gap is spread linearly over the period (``p(t) + (t - t_0)/T_rec
(p_0 - p_last)``, the rotation likewise), so the replay never jumps. The recording's own
period ``T_rec = t_last - t_0``. A file that holds several periods (a person recorded
wiping for a while: its poses repeat, :func:`repetition`) is refused with their number and
length; ``python -m drake_vic.sim.recordings cut FILE ONE_PERIOD.csv [--cycle K]`` writes one
period of it (:func:`cut_period`: the start and end, about a period apart, that close best);
``python -m drake_vic.sim.recordings check FILE [--frame fit]`` reports a file.

**A file in any frame** (``frame: fit``): its poses are first placed in the frame ``R`` of
their mean plane and tool axis (:func:`~drake_vic.sim.recording_files.fit_plane`; the fit
kept as ``Recording.fit``), refused when a sample is more than :data:`NORMAL_TOLERANCE_M`
off that plane or its tool more than :data:`TILT_LIMIT_DEG` from its inward normal.

**Its frame** (``frame: surface``, the default). The poses are given in the recording's frame
``R``: its x and y span the surface, its z is the surface normal pointing *out of* the
surface, and the TCP orientation is the TCP frame's in ``R`` (a tool pressed straight into
the surface is ``R_x(pi)``: ``(qw, qx, qy, qz) = (0, 1, 0, 0)``). Placed on a surface, ``R``
is the surface frame ``S`` (origin at the centre of the top face, z out of it) turned by
``yaw_deg`` about its normal, with the recording's **mean position** (the mean of its
samples, all three coordinates) at ``center`` on the face: ``p_S = (c_x, c_y, 0) +
R_z(yaw) (p_R - mean p_R)``, ``R_ST = R_z(yaw) R_RT``. (So ``R``'s mean height lands on the
surface: a recording made on a table at some height needs no offset, only its axes aligned
with the table's.) The hand then aims ``press_depth`` below each point along the normal, as
for the other shapes. A path that leaves its surface is refused: its placed samples outside
the face, more than :data:`NORMAL_TOLERANCE_M` off the mean plane, or the TCP z axis more
than :data:`TILT_LIMIT_DEG` from pointing into the surface.

Between samples the replay interpolates the position with a periodic cubic spline and the
rotation along the shortest arc (constant angular velocity from sample to sample).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from drake_vic.config_util import ConfigError
from drake_vic.control.pose_math import (
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
    quat_to_rotation_rows,
)
from drake_vic.sim.recording_files import (
    COLUMNS,
    FRAMES,
    QUATERNION_ORDERS,
    PlaneFit,
    fit_plane,
    read_columns,
)
from drake_vic.sim.recording_files import bad as _bad
from drake_vic.sim.recording_periods import (
    REPEAT_THRESHOLD,
    cut_period,
    repetition,
    sign_continuous,
)

__all__ = [
    "CLOSURE_TOLERANCE_DEG",
    "CLOSURE_TOLERANCE_M",
    "COLUMNS",
    "FRAMES",
    "NORMAL_TOLERANCE_M",
    "PlaneFit",
    "QUATERNION_ORDERS",
    "QUATERNION_TOLERANCE",
    "TILT_LIMIT_DEG",
    "REPEAT_THRESHOLD",
    "Recording",
    "checked_samples",
    "cut_period",
    "fit_plane",
    "load_recording",
    "repetition",
    "save_recording",
    "tool_angles_deg",
]

QUATERNION_TOLERANCE = 1e-3  # | |q| - 1 | allowed: a file written with 4 decimals passes
CLOSURE_TOLERANCE_M = 0.01  # m, last-to-first gap spread over the period (a person's 1 cm)
CLOSURE_TOLERANCE_DEG = 5.0  # deg, the same for the rotation
# m: a point further off the mean plane lifts the sponge off (the hand aims 1.5 cm below
# the surface by default) or presses with over 15 N (the hand's 400 N/m times 3.5 cm)
NORMAL_TOLERANCE_M = 0.02
TILT_LIMIT_DEG = 45.0  # deg, TCP z from the inward normal (the tilt shape's own limit)


@dataclass(frozen=True, eq=False)
class Recording:
    """One period of TCP poses in the recording frame ``R``, closed and continuous.

    ``t`` shape (n,) [s] from 0 (the first sample) to ``period``; ``p`` shape (n, 3) [m],
    ``q`` shape (n, 4) (unit, sign-continuous), ``p[-1] == p[0]`` and ``q[-1] == q[0]``
    after the closure correction; ``source`` the file; ``fit`` how a file in another frame
    was placed (``frame: fit``, :class:`~drake_vic.sim.recording_files.PlaneFit`), else
    ``None``.
    """

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    source: str
    fit: PlaneFit | None = None  # frame fit: the placement (the file's poses were in B)
    _replay: "_Replay" = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "_replay", _Replay(self.t, self.p, self.q))

    @property
    def period(self) -> float:
        """The recording's own period [s]."""
        return float(self.t[-1])

    @property
    def mean_position(self) -> np.ndarray:
        """Mean of the samples (the last, equal to the first, not counted twice) [m], R."""
        return self.p[:-1].mean(axis=0)

    def pose(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        """``(p_R, R_RT)``: position [m] and TCP rotation in ``R`` at the fraction ``s`` of
        the period (any real: wraps)."""
        return self._replay(s)


class _Replay:
    """The interpolants of one recording, built once."""

    def __init__(self, t: np.ndarray, p: np.ndarray, q: np.ndarray):
        from scipy.interpolate import CubicSpline

        self.t = t
        self.T = float(t[-1])
        # the spline's per-interval cubic coefficients, shape (n - 1, 4, 3), highest first
        self.c = np.ascontiguousarray(
            np.moveaxis(CubicSpline(t, p, bc_type="periodic").c, 1, 0))
        # per interval: the half-angle rotation vector (earlier sample's TCP frame) to the next
        self.q = q
        self.r = np.array([quat_log(quat_multiply(quat_conjugate(q[i]), q[i + 1]))
                           for i in range(len(t) - 1)])
        self.q_rows, self.r_rows = q.tolist(), self.r.tolist()  # as floats, for the replay

    def __call__(self, s: float) -> tuple[np.ndarray, np.ndarray]:
        tr = (s - math.floor(s)) * self.T
        i = min(int(np.searchsorted(self.t, tr, side="right")) - 1, len(self.t) - 2)
        dt = tr - float(self.t[i])
        c3, c2, c1, c0 = self.c[i]
        p = ((c3 * dt + c2) * dt + c1) * dt + c0  # the cubic of interval i (Horner)
        h = dt / (float(self.t[i + 1]) - float(self.t[i]))
        # q_i exp(h r_i), the shortest arc at a constant rate, in floats (quat_exp's map)
        rx, ry, rz = self.r_rows[i]
        n = math.sqrt(rx * rx + ry * ry + rz * rz) * h
        k = math.sin(n) / n * h if n > 1e-12 else h
        bw, bx, by, bz = math.cos(n), k * rx, k * ry, k * rz
        aw, ax, ay, az = self.q_rows[i]
        q = (aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
             aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw)
        return p, np.array(quat_to_rotation_rows(*q))


def load_recording(path: str | Path, where: str = "recording", shown: str | None = None, *,
                   quaternion: str = "wxyz", frame: str = "surface") -> Recording:
    """Read and check a recording (module docstring); ``quaternion`` the order of a
    header-less file's quaternion (:data:`QUATERNION_ORDERS`), ``frame`` whether its poses are
    in the surface's frame already (``surface``) or placed by their mean plane (``fit``);
    errors are one-line :class:`ConfigError` naming ``{where}.recording``, the file and what
    is allowed."""
    if quaternion not in QUATERNION_ORDERS:
        raise ConfigError(f"{where}.quaternion = {quaternion!r}: expected one of "
                          f"{QUATERNION_ORDERS}")
    if frame not in FRAMES:
        raise ConfigError(f"{where}.frame = {frame!r}: expected one of {FRAMES}")
    path = Path(path)
    shown = str(path) if shown is None else shown
    try:
        stat = path.stat()
        stamp = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        stamp = None
    return _load_cached(str(path.resolve()) if stamp else str(path), stamp, where, shown,
                        quaternion, frame)


def checked_samples(path: str | Path, where: str = "recording", shown: str | None = None,
                    quaternion: str = "wxyz"):
    """The file's samples ``(t, p, q)`` after the checks of every sample (the columns, their
    lengths, finite values, strictly increasing time, unit quaternions; :class:`ConfigError`
    naming ``{where}.recording``), ``q`` normalised and sign-continuous."""
    path = Path(path)
    shown = str(path) if shown is None else shown
    cols = read_columns(path, where, shown, quaternion)
    n = len(cols["t"])
    if any(len(cols[c]) != n for c in COLUMNS):
        raise _bad(where, shown, "columns of different lengths")
    if n < 4:
        raise _bad(where, shown, f"{n} samples: expected at least 4 (one period)")
    for c in COLUMNS:
        bad = np.flatnonzero(~np.isfinite(cols[c]))
        if bad.size:
            raise _bad(where, shown, f"sample {bad[0]}: {c} = {cols[c][bad[0]]}: expected a "
                       "finite number")
    t = cols["t"]
    dt = np.diff(t)
    bad = np.flatnonzero(~(dt > 0.0))
    if bad.size:
        i = int(bad[0]) + 1
        raise _bad(where, shown, f"time not increasing at sample {i} (t = {t[i]} s after "
                   f"{t[i - 1]} s): expected strictly increasing t")
    p = np.column_stack([cols["x"], cols["y"], cols["z"]])
    q = np.column_stack([cols["qw"], cols["qx"], cols["qy"], cols["qz"]])
    norms = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUATERNION_TOLERANCE)
    if bad.size:
        i = int(bad[0])
        raise _bad(where, shown, f"sample {i}: quaternion {q[i].tolist()} has norm "
                   f"{norms[i]:.6g}: expected a unit quaternion (norm within "
                   f"{QUATERNION_TOLERANCE} of 1)")
    return t, p, sign_continuous(q / norms[:, None])


@lru_cache(maxsize=32)
def _load_cached(path: str, stamp, where: str, shown: str, quaternion: str,
                 frame: str) -> Recording:
    t, p, q = checked_samples(Path(path), where, shown, quaternion)
    n = len(t)
    fit = None
    if frame == "fit":
        fit = fit_plane(t, p, q)
        p, q = _placed(fit, p, q, where, shown)
    repeats = repetition(t, p, q)
    if repeats is not None:
        count, period = repeats
        raise _bad(where, shown, f"holds ~{count:.1f} periods of ~{period:.2f} s (its poses "
                   "repeat after that time): a recording is one period; cut one out with "
                   f"python -m drake_vic.sim.recordings cut {path} ONE_PERIOD.csv")
    # the closure: the gap from the last pose to the first, spread over the period
    gap_p = p[0] - p[-1]
    q_first = q[0] if float(q[-1] @ q[0]) >= 0.0 else -q[0]  # the shortest arc
    r_gap = 2.0 * quat_log(quat_multiply(quat_conjugate(q[-1]), q_first))  # last TCP frame
    gap_mm, gap_deg = 1e3 * float(np.linalg.norm(gap_p)), math.degrees(np.linalg.norm(r_gap))
    if gap_mm > 1e3 * CLOSURE_TOLERANCE_M or gap_deg > CLOSURE_TOLERANCE_DEG:
        raise _bad(where, shown, f"not a closed curve: the last pose is {gap_mm:.1f} mm and "
                   f"{gap_deg:.1f} deg from the first (expected within "
                   f"{1e3 * CLOSURE_TOLERANCE_M:g} mm and {CLOSURE_TOLERANCE_DEG:g} deg: a "
                   "recording holds one period)")
    t = t - t[0]
    frac = t / t[-1]
    p = p + frac[:, None] * gap_p
    p[-1] = p[0]
    q = np.array([quat_multiply(q[i], quat_exp(0.5 * frac[i] * r_gap)) for i in range(n)])
    q[-1] = q[0] if float(q[-1] @ q[0]) >= 0.0 else -q[0]
    return Recording(t=t, p=p, q=sign_continuous(q), source=shown, fit=fit)


def tool_angles_deg(q: np.ndarray) -> np.ndarray:
    """Each TCP z axis's angle [deg] from pointing into the surface (``-z``) for the unit
    quaternions ``q`` (n, 4), scalar first: ``acos(-R[2, 2])``, ``R[2, 2] = 1 - 2 (qx^2 +
    qy^2)``."""
    qx, qy = q[:, 1], q[:, 2]
    return np.degrees(np.arccos(np.clip(-(1.0 - 2.0 * (qx * qx + qy * qy)), -1.0, 1.0)))


def _placed(fit: PlaneFit, p, q, where: str, shown: str):
    """The poses placed by ``fit``, refused when the path is not planar within
    :data:`NORMAL_TOLERANCE_M` of the fitted plane or the tool turns more than
    :data:`TILT_LIMIT_DEG` from its inward normal."""
    if fit.max_m > NORMAL_TOLERANCE_M:
        raise _bad(where, shown, f"not planar: sample {fit.max_row} is {1e3 * fit.max_m:.1f}"
                   f" mm off the path's mean plane ({1e3 * fit.rms_m:.1f} mm RMS; the plane "
                   f"tilted {fit.tilt_deg:.1f} deg; expected within {1e3 * NORMAL_TOLERANCE_M:g}"
                   " mm of it)")
    p, q = fit.place(p, q)
    tilt = tool_angles_deg(q)
    if float(tilt.max()) > TILT_LIMIT_DEG:
        i = int(np.argmax(tilt))
        raise _bad(where, shown, f"the TCP z axis turns {tilt[i]:.1f} deg (sample {i}) from "
                   f"the inward normal of the path's mean plane (expected within "
                   f"{TILT_LIMIT_DEG:g} deg; its mean axis {fit.tool_deg:.1f} deg)")
    return p, sign_continuous(q)


def save_recording(path: str | Path, t, p, q, *, comment: str = "") -> Path:
    """Write a recording (``t`` (n,), ``p`` (n, 3), ``q`` (n, 4)) as CSV or npz by the
    suffix of ``path``."""
    path = Path(path)
    t, p, q = np.asarray(t, float), np.asarray(p, float), np.asarray(q, float)
    cols = dict(zip(COLUMNS, [t, *p.T, *q.T]))
    if path.suffix.lower() == ".npz":
        np.savez(path, **cols)
        return path
    lines = [f"# {ln}" for ln in comment.splitlines()]
    lines.append(",".join(COLUMNS))
    for i in range(len(t)):
        lines.append(",".join(f"{cols[c][i]:.6f}" if c == "t" else f"{cols[c][i]:.7f}"
                              for c in COLUMNS))
    path.write_text("\n".join(lines) + "\n")
    return path


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="python -m drake_vic.sim.recordings",
        description="Recorded hand motions: cut one period out of a recording of several; "
        "check a recording.")
    sub = parser.add_subparsers(dest="command", required=True)
    cut = sub.add_parser(
        "cut", help="write one period of a recording of several",
        description="Find the period at which the whole pose repeats (a rest at the start "
        "or end left out) and write the samples of one period, from a start in period "
        "--cycle to the sample 0.8-1.2 periods later that returns closest to it (the pair "
        "that closes best), as a recording (t, x, y, z, qw, qx, qy, qz, in the file's "
        "frame).")
    cut.add_argument("source", help=f"the recording: CSV or npz with the columns "
                     f"{', '.join(COLUMNS)} (a header names them, any order)")  # fmt: skip
    cut.add_argument("out", help="the file to write (.csv or .npz)")
    cut.add_argument("--cycle", type=int, default=None,
                     help="which period, 0-based from where the motion starts (default the "
                     "middle one)")
    check = sub.add_parser(
        "check", help="read a recording and report it",
        description="Read a recording as a scenario would (quaternion, frame) and report "
        "its samples, period, closure and the mean plane of its path (tilt, residual).")
    check.add_argument("source", help="the recording (.csv or .npz)")
    check.add_argument("--frame", choices=FRAMES, default="surface",
                       help="surface: the file is in the surface's frame; fit: placed by its "
                       "mean plane (default surface)")
    for p in (cut, check):
        p.add_argument("--quaternion", choices=QUATERNION_ORDERS, default="wxyz",
                       help="a header-less file's quaternion order (default wxyz)")
    return parser


def main(argv: list[str] | None = None) -> int:
    """``cut IN OUT [--cycle K] [--quaternion O]``: write one period of a recording that
    holds several (:func:`~drake_vic.sim.recordings.cut_period`) as a recording the loader
    reads; ``check IN [--frame F] [--quaternion O]``: report it."""
    parser = _parser()
    args = parser.parse_args(argv)
    path = Path(args.source)
    if not path.is_file():
        parser.exit(2, f"error: {path}: no such file\n")
    if args.command == "check":
        return _check(parser, path, args.frame, args.quaternion)
    out = Path(args.out)
    if out.suffix.lower() not in (".csv", ".npz"):
        parser.exit(2, f"error: {out}: expected a .csv or .npz file to write\n")
    if not out.parent.is_dir():
        parser.exit(2, f"error: {out}: no such folder {out.parent}\n")
    if out.exists() and out.resolve() == path.resolve():
        parser.exit(2, f"error: {out}: the file to write is the recording to cut\n")
    try:
        t, p, q = checked_samples(path, "source", str(path), args.quaternion)
    except ConfigError as e:
        parser.exit(2, f"error: {e}\n")
    try:
        a, b = cut_period(t, p, q, args.cycle)
    except ValueError as e:
        parser.exit(2, f"error: {path}: {e}\n")
    count, period = repetition(t, p, q)
    # written beside OUT first, checked as a recording (not yet on a surface), then moved
    tmp = out.with_name(f".{out.stem}.cutting{out.suffix}")
    save_recording(tmp, t[a:b + 1] - t[a], p[a:b + 1], q[a:b + 1],
                   comment=f"one period cut from {path.name} (rows {a}-{b} of its samples, "
                           f"t {t[a]:.3f}-{t[b]:.3f} s; it held ~{count:.1f} periods of "
                           f"~{period:.2f} s)\nby python -m drake_vic.sim.recordings cut")  # fmt: skip
    try:
        rec = load_recording(tmp, "cut")
    except ConfigError as e:
        tmp.unlink()
        parser.exit(2, f"error: {path}: the period cut (rows {a}-{b}) is not a recording "
                    f"this module loads, nothing written: {e}\n")
    tmp.replace(out)
    print(f"wrote {out}: one period of {rec.period:.3f} s, rows {a}-{b} of {path.name} "
          f"(~{count:.1f} periods averaging ~{period:.2f} s in it; a scenario with period: 0 "
          f"replays it at {rec.period:.3f} s)")
    return 0


def _check(parser, path: Path, frame: str, quaternion: str) -> int:
    """Print what the loader reads from ``path`` and how it places it; exit 2 with the
    loader's one-line error when it refuses the file."""
    try:
        t, p, q = checked_samples(path, "source", str(path), quaternion)
        fit = fit_plane(t, p, q)
        print(f"{path}: {len(t)} samples over {t[-1] - t[0]:.3f} s")
        print(f"  {fit.describe()}")
        rec = load_recording(path, "source", str(path), quaternion=quaternion, frame=frame)
    except ConfigError as e:
        parser.exit(2, f"error: {e}\n")
    span = 1e3 * (rec.p.max(axis=0) - rec.p.min(axis=0))
    z = "out of the surface" if frame == "fit" else "z"
    print(f"  frame {frame}: one period of {rec.period:.3f} s, spanning "
          f"{span[0]:.0f} x {span[1]:.0f} mm in x, y and {span[2]:.1f} mm {z}; the TCP z "
          f"axis within {float(tool_angles_deg(rec.q).max()):.1f} deg of pointing into the surface")
    return 0



if __name__ == "__main__":
    raise SystemExit(main())
