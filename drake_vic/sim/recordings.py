"""Recorded hand motions (Drake-free): one period of timed TCP poses, read from a file,
checked, closed and replayed periodically by the simulated operator (``shape: recorded``).

**The file.** A CSV with a header row naming the columns (any order; extra columns are
ignored; lines starting with ``#`` are comments) or an ``.npz`` with one 1-D array per
column: ``t`` [s], ``x, y, z`` [m], ``qw, qx, qy, qz`` (the TCP orientation, scalar first).
Time must increase strictly; every quaternion must have unit norm within
:data:`QUATERNION_TOLERANCE` (it is normalised after the check; its sign may flip from row
to row, it is made continuous). The file holds **one period** of a closed curve: the last
pose must be within :data:`CLOSURE_TOLERANCE_M` and :data:`CLOSURE_TOLERANCE_DEG` of the
first; that remaining gap is spread linearly over the period (``p(t) + (t - t_0)/T_rec
(p_0 - p_last)``, the rotation likewise), so the replay never jumps. The recording's own
period ``T_rec = t_last - t_0``. A file that holds several periods (a person recorded
wiping for a while: its poses repeat, :func:`repetition`) is refused with their number and
length; ``python -m drake_vic.sim.recordings cut FILE ONE_PERIOD.csv [--cycle K]`` writes one
period of it (:func:`cut_period`: the start and end, about a period apart, that close best).

**Its frame (stated exactly, no plane fit).** The poses are given in the recording's frame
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

import csv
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

__all__ = [
    "CLOSURE_TOLERANCE_DEG",
    "CLOSURE_TOLERANCE_M",
    "COLUMNS",
    "NORMAL_TOLERANCE_M",
    "QUATERNION_TOLERANCE",
    "TILT_LIMIT_DEG",
    "REPEAT_THRESHOLD",
    "Recording",
    "cut_period",
    "load_recording",
    "repetition",
    "save_recording",
]

COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
QUATERNION_TOLERANCE = 1e-3  # | |q| - 1 | allowed: a file written with 4 decimals passes
CLOSURE_TOLERANCE_M = 0.01  # m, last-to-first gap spread over the period (a person's 1 cm)
CLOSURE_TOLERANCE_DEG = 5.0  # deg, the same for the rotation
# m: a point further off the mean plane lifts the sponge off (the hand aims 1.5 cm below
# the surface by default) or presses with over 15 N (the hand's 400 N/m times 3.5 cm)
NORMAL_TOLERANCE_M = 0.02
TILT_LIMIT_DEG = 45.0  # deg, TCP z from the inward normal (the tilt shape's own limit)
# a file whose poses repeat (YIN's d' of the whole pose below this) at a lag of at most
# REPEAT_MAX_FRACTION of its motion's span holds several periods (repetition)
REPEAT_THRESHOLD = 0.3
REPEAT_MAX_FRACTION = 0.7
REST_DISTANCE_M = 0.002  # a pose within this of the first (last) one: a rest before (after)
REPEAT_SAMPLES = 1000  # the uniform resampling of a file for that test


@dataclass(frozen=True, eq=False)
class Recording:
    """One period of TCP poses in the recording frame ``R``, closed and continuous.

    ``t`` shape (n,) [s] from 0 (the first sample) to ``period``; ``p`` shape (n, 3) [m],
    ``q`` shape (n, 4) (unit, sign-continuous), ``p[-1] == p[0]`` and ``q[-1] == q[0]``
    after the closure correction; ``source`` the file.
    """

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    source: str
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


def _bad(where: str, path: str, problem: str) -> ConfigError:
    return ConfigError(f"{where}.recording = {path!r}: {problem}")


def _read_columns(path: Path, where: str, shown: str) -> dict[str, np.ndarray]:
    if not path.is_file():
        raise _bad(where, shown, "no such file (a path relative to the scenario file, or "
                   "absolute)")
    if path.suffix.lower() == ".npz":
        try:
            with np.load(path, allow_pickle=False) as data:
                cols = {k: np.asarray(data[k], float).ravel() for k in data.files}
        except (OSError, ValueError) as e:
            raise _bad(where, shown, f"not a readable npz file ({e})") from None
    elif path.suffix.lower() == ".csv":
        try:
            lines = [ln for ln in path.read_text().splitlines()
                     if ln.strip() and not ln.lstrip().startswith("#")]
        except (OSError, UnicodeDecodeError) as e:
            raise _bad(where, shown, f"cannot read the file ({e})") from None
        if not lines:
            raise _bad(where, shown, f"empty (expected a header row {', '.join(COLUMNS)} "
                       "and one row per sample)")
        rows = list(csv.reader(lines))
        header = [h.strip() for h in rows[0]]
        cols = {}
        for j, name in enumerate(header):
            values = []
            for i, row in enumerate(rows[1:], start=2):
                try:
                    values.append(float(row[j]))
                except (IndexError, ValueError):
                    if name in COLUMNS:
                        cell = row[j] if j < len(row) else ""
                        raise _bad(where, shown, f"row {i}, column {name} = {cell!r}: "
                                   "expected a number") from None
                    values.append(math.nan)
            cols[name] = np.array(values, float)
    else:
        raise _bad(where, shown, "expected a .csv or .npz file")
    missing = [c for c in COLUMNS if c not in cols]
    if missing:
        raise _bad(where, shown, f"missing columns {missing} (expected {', '.join(COLUMNS)};"
                   f" found {', '.join(cols) or 'none'})")
    return {c: cols[c] for c in COLUMNS}


def load_recording(path: str | Path, where: str = "recording",
                   shown: str | None = None) -> Recording:
    """Read and check a recording (module docstring); errors are one-line
    :class:`ConfigError` naming ``{where}.recording``, the file and what is allowed."""
    path = Path(path)
    shown = str(path) if shown is None else shown
    try:
        stat = path.stat()
        stamp = (stat.st_mtime_ns, stat.st_size)
    except OSError:
        stamp = None
    return _load_cached(str(path.resolve()) if stamp else str(path), stamp, where, shown)


def _checked_samples(path: Path, where: str, shown: str):
    """The file's samples ``(t, p, q)`` after the checks of every sample (the columns, their
    lengths, finite values, strictly increasing time, unit quaternions; :class:`ConfigError`
    naming ``{where}.recording``), ``q`` normalised and sign-continuous."""
    cols = _read_columns(path, where, shown)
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
    return t, p, _sign_continuous(q / norms[:, None])


@lru_cache(maxsize=32)
def _load_cached(path: str, stamp, where: str, shown: str) -> Recording:
    t, p, q = _checked_samples(Path(path), where, shown)
    n = len(t)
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
    return Recording(t=t, p=p, q=_sign_continuous(q), source=shown)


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


def _sign_continuous(q) -> np.ndarray:
    """A copy of the quaternions ``q`` (n, 4), each sign flipped to the hemisphere of the
    one before it (q and -q are one rotation)."""
    q = np.array(q, float)
    for i in range(1, len(q)):
        if float(q[i] @ q[i - 1]) < 0.0:
            q[i] = -q[i]
    return q


def _features(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The pose features (n, 12): the position [m], and the rotation matrix's entries at the
    lever arm ``pose_math.ORIENTATION_LENGTH`` (a turn by a small angle ``a`` moves them by
    ~``sqrt(2) a`` in all, ``a`` for a turn about one axis in each of two columns; unlike the
    quaternion's, they do not change sign after a whole turn of the tool)."""
    from drake_vic.control.pose_math import ORIENTATION_LENGTH, quat_to_rotation_rows

    R = np.array([np.ravel(quat_to_rotation_rows(*qi)) for qi in np.asarray(q, float)])
    return np.column_stack([p, ORIENTATION_LENGTH * R])


def _uniform_features(t: np.ndarray, p: np.ndarray, q: np.ndarray, m: int):
    """The pose features (:func:`_features`) linearly resampled at ``m`` uniform times over
    ``[t_0, t_last]``; returns ``(dt, F)``."""
    tu = np.linspace(t[0], t[-1], m)
    F = _features(p, q)
    return float(tu[1] - tu[0]), np.column_stack([np.interp(tu, t, c) for c in F.T])


def _motion_span(t: np.ndarray, F: np.ndarray) -> tuple[int, int] | None:
    """The rows ``(i0, i1)`` between which the pose features ``F`` move: ``i0`` the last
    row of a rest at the start (the last before the pose is first more than
    :data:`REST_DISTANCE_M` from the first row), ``i1`` likewise at the end; ``None`` for a
    standstill."""
    away = np.linalg.norm(F - F[0], axis=1) > REST_DISTANCE_M
    back = np.linalg.norm(F - F[-1], axis=1) > REST_DISTANCE_M
    if not away.any():
        return None
    i0 = max(0, int(np.argmax(away)) - 1)
    i1 = min(len(F) - 1, len(F) - int(np.argmax(back[::-1])))
    return (i0, i1) if i1 - i0 >= 3 else None


def repetition(t, p, q) -> tuple[float, float] | None:
    """``(count, period)`` when the timed poses (``t`` (n,) increasing, ``p`` (n, 3), ``q``
    (n, 4)) hold several periods of one motion, else ``None``: the first dip of YIN's
    cumulative mean normalised difference ``d'`` of the whole pose (de Cheveigne and
    Kawahara 2002; positions in metres, the quaternion at the lever arm of
    ``pose_math.pose_feature_scale``), resampled uniformly over the motion (a rest at the
    start or the end left out, :func:`_motion_span`), below :data:`REPEAT_THRESHOLD` at a
    lag of at most :data:`REPEAT_MAX_FRACTION` of the motion's span (so the lagged copy
    overlaps at least 30 % of it). ``period`` [s] is that lag, ``count`` the motion's span
    over it. One period of a closed curve does not repeat within itself (a figure-eight's
    ``y`` does, its pose does not), a file of two or more periods does."""
    from drake_vic.control.fundamental_period import (
        cumulative_mean_normalized,
        difference_function,
        first_dips,
    )

    t, p, q = np.asarray(t, float), np.asarray(p, float), _sign_continuous(q)
    span = _motion_span(t, _features(p, q))
    if span is None:
        return None  # a standstill
    i0, i1 = span
    t, p, q = t[i0:i1 + 1], p[i0:i1 + 1], q[i0:i1 + 1]
    dt, F = _uniform_features(t, p, q, REPEAT_SAMPLES)
    m = len(F)
    d = difference_function(F, 1 << (2 * m - 1).bit_length()).sum(axis=1, keepdims=True)
    lag_hi = int(REPEAT_MAX_FRACTION * (m - 1))
    found, lag = first_dips(cumulative_mean_normalized(d), 2, lag_hi, REPEAT_THRESHOLD)
    if not found[0]:
        return None
    period = float(lag[0]) * dt
    return (float(t[-1] - t[0]) / period, period)


def cut_period(t, p, q, cycle: int | None = None) -> tuple[int, int]:
    """The sample rows ``(a, b)`` of one period of a recording that holds several
    (:func:`repetition`): ``a`` in the period ``cycle`` (0-based, counted from where the
    motion starts, a rest before it left out; default the middle one), ``b`` the sample
    0.8-1.2 periods later that returns closest to pose ``a``, the pair chosen so that the
    gap from ``b`` back to ``a`` (position [m], and the rotation at the lever arm, as in
    :func:`repetition`) is least. ``cycle`` may be any period that starts at least 0.8 of
    a period before the motion ends. Raises ``ValueError`` when the poses hold no
    repetition or ``cycle`` is not one of those periods."""
    t, p, q = np.asarray(t, float), np.asarray(p, float), _sign_continuous(q)
    repeats = repetition(t, p, q)
    if repeats is None:
        raise ValueError("the poses do not repeat: nothing to cut (one period already?)")
    count, period = repeats
    F = _features(p, q)
    i0, i1 = _motion_span(t, F)
    cycles = int(math.floor(count - 0.8 + 1e-9)) + 1  # those with room for their end
    cycle = cycles // 2 if cycle is None else int(cycle)
    if not 0 <= cycle < cycles:
        raise ValueError(f"cycle = {cycle}: expected 0 .. {cycles - 1} (the motion holds "
                         f"~{count:.2f} periods of ~{period:.2f} s)")
    t0 = t[i0] + cycle * period
    rows = np.arange(i0, i1 + 1)
    starts = rows[(t[rows] >= t0) & (t[rows] < t0 + period)]
    best = (math.inf, 0, 0)
    for a in starts:
        ends = rows[(t[rows] >= t[a] + 0.8 * period) & (t[rows] <= t[a] + 1.2 * period)]
        if ends.size == 0:
            continue
        gaps = np.linalg.norm(F[ends] - F[a], axis=1)
        j = int(np.argmin(gaps))
        if gaps[j] < best[0]:
            best = (float(gaps[j]), int(a), int(ends[j]))
    if best[0] == math.inf:
        raise ValueError(f"cycle = {cycle}: no end of it in the file")
    return best[1], best[2]


def main(argv: list[str] | None = None) -> int:
    """``python -m drake_vic.sim.recordings cut IN OUT [--cycle K]``: write one period of a
    recording that holds several (:func:`cut_period`) as a recording this module loads."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="python -m drake_vic.sim.recordings",
        description="Recorded hand motions: cut one period out of a recording of several.")
    sub = parser.add_subparsers(dest="command", required=True)
    cut = sub.add_parser(
        "cut", help="write one period of a recording of several",
        description="Find the period at which the whole pose repeats (a rest at the start "
        "or end left out) and write the samples of one period, from a start in period "
        "--cycle to the sample 0.8-1.2 periods later that returns closest to it (the pair "
        "that closes best), as a recording (t, x, y, z, qw, qx, qy, qz).")
    cut.add_argument("source", help=f"the recording: CSV or npz with the columns "
                     f"{', '.join(COLUMNS)}")  # fmt: skip
    cut.add_argument("out", help="the file to write (.csv or .npz)")
    cut.add_argument("--cycle", type=int, default=None,
                     help="which period, 0-based from where the motion starts (default the "
                     "middle one)")
    args = parser.parse_args(argv)
    path, out = Path(args.source), Path(args.out)
    if not path.is_file():
        parser.exit(2, f"error: {path}: no such file\n")
    if out.suffix.lower() not in (".csv", ".npz"):
        parser.exit(2, f"error: {out}: expected a .csv or .npz file to write\n")
    if not out.parent.is_dir():
        parser.exit(2, f"error: {out}: no such folder {out.parent}\n")
    if out.exists() and out.resolve() == path.resolve():
        parser.exit(2, f"error: {out}: the file to write is the recording to cut\n")
    try:
        t, p, q = _checked_samples(path, "source", str(path))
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


if __name__ == "__main__":
    raise SystemExit(main())
