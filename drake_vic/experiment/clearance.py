"""Does a demonstrated path keep the sponge clear of the cell's other objects? Checked when a
scenario loads: a path that reaches another object (the board's edge beside a table path,
the T-slot profile) is refused there, with the place it reaches it.

Why: a sponge wiping into the side of an 18 mm board rides up onto it or is pushed aside.
That wipes neither surface, and what the robot learns there is the obstacle, not the task.

The test, per demonstration, over the hand's whole path (the human timing's largest size,
``SAMPLES_PER_CYCLE`` poses per cycle): the sponge is its collision box in the station,
9 x 6 x 6 cm (``models/wiping_tool.sdf``: the 3 cm sponge and the 3 cm above it that it
reaches into, about the holder's height), turned with the tool and resting on the wiped
surface under the hand's TCP target (the hand aims ``press_depth`` below the surface, along
its normal; the sponge stops on it). Each other surface of the cell is the box of its model
(its top face and ``Surface.thickness``) at its configured pose (a board moved by
``board_moves`` is checked where it starts); one that lies wholly below the wiped surface's
plane (the table under the board) is not in the way. Two boxes overlap unless one of the 15
axes of the separating axis theorem (the 3 + 3 face normals and the 9 cross products of
their edges) separates them; the largest gap along them is how far apart they are, a lower
bound of their distance. Reaching more than ``TOUCH_TOLERANCE`` into an object is refused;
passing within ``REACH_MARGIN`` of one (how far a pressed sponge bulges and the TCP strays
from the hand's target) is said.
"""

from __future__ import annotations


import numpy as np

from drake_vic.config_util import ConfigError
from drake_vic.control.pose_math import rpy_to_rotation
from drake_vic.sim.surfaces import SURFACES

__all__ = ["REACH_MARGIN", "SAMPLES_PER_CYCLE", "SPONGE_HALF_SIZE", "TOUCH_TOLERANCE",
           "box_separation", "check_clearance", "path_clearance"]

SPONGE_HALF_SIZE = (0.045, 0.03, 0.03)  # m: the sponge's 9 x 6 x 6 cm collision box
REACH_MARGIN = 0.01  # m: a path passing nearer than this to an object is said
TOUCH_TOLERANCE = 0.001  # m: reaching further into an object than this is refused
SAMPLES_PER_CYCLE = 60


def box_separation(c_a, R_a, h_a, c_b, R_b, h_b) -> float:
    """How far apart two boxes are (centre ``c``, rotation ``R`` whose columns are the box's
    axes, half sizes ``h``) along the best of the 15 axes of the separating axis theorem
    [m]: > 0 separated (a lower bound of their distance), <= 0 overlapping."""
    R_a, R_b = np.asarray(R_a, float), np.asarray(R_b, float)
    d = np.asarray(c_b, float) - np.asarray(c_a, float)
    # the face normals, then the edges' cross products (parallel edges: a face normal above)
    cross = np.cross(R_a.T[:, None, :], R_b.T[None, :, :]).reshape(9, 3)
    norms = np.linalg.norm(cross, axis=1)
    axes = np.vstack([R_a.T, R_b.T, cross[norms > 1e-6] / norms[norms > 1e-6, None]])
    reach = np.abs(axes @ R_a) @ np.asarray(h_a, float) + np.abs(axes @ R_b) @ np.asarray(
        h_b, float)
    return float(np.max(np.abs(axes @ d) - reach))


def _object_boxes(station, wiped: str):
    """``(name, centre, R, half sizes)`` of every surface of the cell but ``wiped`` that
    rises above the wiped surface's plane (the table under the board is not in the way of a
    path on the board)."""
    from drake_vic.sim.station import surface_top_frame

    X_S = surface_top_frame(station, wiped)
    n_S, o_S = X_S.rotation().matrix()[:, 2], X_S.translation()
    boxes = []
    for s in SURFACES:
        if s.name == wiped:
            continue
        X = surface_top_frame(station, s.name)
        R = X.rotation().matrix()
        half = np.array([s.half_extents[0], s.half_extents[1], s.thickness / 2.0])
        centre = X.translation() - R[:, 2] * half[2]
        # its highest point above the wiped plane
        if np.dot(centre - o_S, n_S) + np.sum(half * np.abs(R.T @ n_S)) <= 1e-9:
            continue
        boxes.append((s.name, centre, R, half))
    return boxes


def path_clearance(segment, surface: str, station) -> dict[str, tuple[float, np.ndarray]]:
    """Per other object of the cell in the way of ``segment`` (a
    :class:`~drake_vic.sim.operator.HandSegment` on ``surface``): the smallest separation of
    the sponge's box from it over the hand's path [m] (<= 0: they overlap) and the sponge's
    point on the surface there [m, world]."""
    from drake_vic.sim.operator import hand_path_pose, hand_timing, segment_recording

    timing = hand_timing(segment)
    recording = segment_recording(segment) if segment.shape == "recorded" else None
    cycles = segment.cycles or 1.0
    duration = timing.duration if timing is not None else cycles * segment.period
    n = max(int(np.ceil(cycles * SAMPLES_PER_CYCLE)), SAMPLES_PER_CYCLE)
    half = np.array(SPONGE_HALF_SIZE)
    half[2] -= 1e-3  # clear of the wiped surface it rests on
    nearest: dict[str, tuple[float, np.ndarray]] = {}
    objects = _object_boxes(station, surface)
    n_S = rpy_to_rotation(segment.surface_rpy)[:, 2]  # out of the wiped surface
    for tau in np.linspace(0.0, duration, n, endpoint=False):
        p, R = hand_path_pose(segment, float(tau), timing=timing, recording=recording)
        on_surface = p + segment.press_depth * n_S  # the hand aims press_depth below it
        centre = on_surface - SPONGE_HALF_SIZE[2] * R[:, 2]  # TCP z: into the surface
        for name, c_o, R_o, h_o in objects:
            gap = box_separation(centre, R, half, c_o, R_o, h_o)
            if name not in nearest or gap < nearest[name][0]:
                nearest[name] = (gap, on_surface)
    return nearest


def check_clearance(demonstrations, segments, station) -> list[str]:
    """Raise :class:`ConfigError` naming the first demonstration (a scenario's
    ``DemonstrationConfig`` with its ``HandSegment``) whose sponge reaches into another
    object of the cell; return a note per demonstration and object it passes within
    ``REACH_MARGIN`` of (accepted, and said in the run's summary)."""
    notes = []
    for i, (d, seg) in enumerate(zip(demonstrations, segments)):
        for name, (gap, p) in path_clearance(seg, d.surface, station).items():
            # where, in the surface frame of d.center (its origin at the surface's centre)
            R_WS = rpy_to_rotation(seg.surface_rpy)
            x, y, _ = R_WS.T @ (p - np.asarray(seg.surface_xyz)) + np.r_[d.center, 0.0]
            where = (f"the sponge's centre at [{x:.3f}, {y:.3f}] m on the {d.surface} "
                     f"([{p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}] m, world)")
            if gap < -TOUCH_TOLERANCE:
                remedy = ("move it (center, yaw_deg)" if d.shape == "recorded"
                          else "move the path or make it smaller")
                raise ConfigError(
                    f"demonstrations[{i}].center = {list(d.center)!r} (size {list(d.size)!r}, "
                    f"shape {d.shape}, on the {d.surface}): the sponge runs into the {name}, "
                    f"overlapping it by {-1000 * gap:.1f} mm with {where}: it would wipe into "
                    f"it; {remedy}")
            if gap < REACH_MARGIN:
                notes.append(f"demonstrations[{i}] ({d.name}): the sponge passes "
                             f"{max(gap, 0.0) * 1000:.0f} mm from the {name}, {where}")
    return notes
