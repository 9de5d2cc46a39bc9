"""Whether a recording holds one period or several (Drake-free): :func:`repetition` finds
the lag at which the whole pose repeats, :func:`cut_period` one period to keep."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["REPEAT_THRESHOLD", "cut_period", "repetition", "sign_continuous"]

# a file whose poses repeat (YIN's d' of the whole pose below this) at a lag of at most
# REPEAT_MAX_FRACTION of its motion's span holds several periods (repetition)
REPEAT_THRESHOLD = 0.3
REPEAT_MAX_FRACTION = 0.7
REST_DISTANCE_M = 0.002  # a pose within this of the first (last) one: a rest before (after)
REPEAT_SAMPLES = 1000  # the uniform resampling of a file for that test


def sign_continuous(q) -> np.ndarray:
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

    t, p, q = np.asarray(t, float), np.asarray(p, float), sign_continuous(q)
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
    t, p, q = np.asarray(t, float), np.asarray(p, float), sign_continuous(q)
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
