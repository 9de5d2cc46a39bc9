"""The simulated human operator who teaches the robot by hand (part of the simulated world).

The operator grasps the tool's handle at scheduled times, pulls it through a hand
spring-damper (human-like stiffness and damping, force and torque limits, smooth onset and
release) toward its own periodic hand path, and lets go. The controller never sees the
operator directly: only through the wrist F/T sensor, as on the real cell.

The hand path is given for the TCP (where the sponge touches the surface) and converted to a
handle target with the tool's fixed geometry ``X_TH`` (TCP to handle).

A segment's path is one of the formula shapes of :func:`hand_path_pose` or a recording
(``shape: recorded``, :mod:`drake_vic.sim.recordings`: its frame and how it is placed on the
surface are stated there). Its timing is an exact repetition at ``period``, or human-like
(``human``, :mod:`drake_vic.sim.human`: varying and drifting periods, varying size, rests at
the stroke ends, a hesitation), seeded and deterministic. A segment with neither (today's
scenarios) runs the original per-step code, bitwise unchanged.
"""

# No ``from __future__ import annotations``: yaml_load_typed needs real field types.

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem, ValueProducer

from drake_vic.config_util import ConfigError, require_nonnegative, require_positive
from drake_vic.control.pose_math import (
    quat_error_rotation_vector,
    quat_exp,
    quat_from_rotation_rows,
    quat_to_rotation,
    rotation_vector,
    rpy_to_rotation,
)
from drake_vic.sim.disturbances import min_jerk
from drake_vic.sim.human import HandTiming, HumanConfig
from drake_vic.sim.path_shapes import FORMULA_SHAPES, shape_offset
from drake_vic.sim.recordings import Recording, load_recording

__all__ = [
    "AUTONOMY_FELT",
    "AUTONOMY_LOST",
    "SHAPES",
    "HandSegment",
    "OperatorConfig",
    "SimulatedOperator",
    "hand_path_pose",
    "hand_timing",
    "segment_recording",
]

SHAPES = FORMULA_SHAPES + ("recorded",)

# A hand that lets go when the robot has taken over (``human.release_when_autonomous``):
# it feels the takeover when the robot's autonomy gamma reaches AUTONOMY_FELT (the metrics'
# "autonomous", 0.95), and keeps holding on if gamma falls below AUTONOMY_LOST before it
# has let go (the robot gave the task back; the person goes on teaching).
AUTONOMY_FELT = 0.95
AUTONOMY_LOST = 0.8


@dataclass
class OperatorConfig:
    """The hand of the simulated person."""

    stiffness: float = 400.0  # N/m, hand translational stiffness (arm of a relaxed person)
    damping: float = 40.0  # N s/m
    rotational_stiffness: float = 6.0  # N m/rad
    rotational_damping: float = 0.3  # N m s/rad
    force_limit: float = 40.0  # N, the most a person applies comfortably while wiping
    torque_limit: float = 3.0  # N m
    ramp_time: float = 0.5  # s, smooth onset of the grasp and of the release
    approach_time: float = 3.0  # s, hand moves from the grasp pose onto the path

    def validate(self) -> None:
        for name in ("stiffness", "rotational_stiffness", "force_limit", "torque_limit"):
            require_positive(f"operator.{name}", getattr(self, name))
        for name in ("damping", "rotational_damping", "ramp_time", "approach_time"):
            require_nonnegative(f"operator.{name}", getattr(self, name))


@dataclass
class HandSegment:
    """One grasp: approach from wherever the tool is, then ``cycles`` periods of a path.

    Times in seconds from the start of the run; poses in the world frame.
    """

    grasp_time: float = 0.0
    release_time: float = 0.0
    path_start_time: float = 0.0  # end of the approach, start of the periodic path
    shape: str = "line"
    # surface frame S: origin on the surface at the path centre, z out of the surface
    surface_xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    surface_rpy: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    size: list[float] = field(default_factory=lambda: [0.15, 0.0])  # m, see hand_path_pose
    direction_deg: float = 0.0  # in-plane direction of the path (about S z)
    period: float = 4.0  # s
    press_depth: float = 0.015  # m, hand target below the surface (the person presses)
    tilt_deg: float = 0.0  # tilt amplitude of the tool about the path direction
    yaw_deg: float = 0.0  # tool yaw about the surface normal (TCP x vs path frame x)
    # the number of demonstrated periods (for the human-like timing; 0: from the schedule)
    cycles: float = 0.0
    human: HumanConfig = field(default_factory=HumanConfig)  # the timing (off: exact)
    recording: str = ""  # shape "recorded": the recording file (absolute, or from the cwd)
    quaternion: str = "wxyz"  # shape "recorded": a header-less file's quaternion order
    frame: str = "surface"  # shape "recorded": surface | fit (drake_vic.sim.recordings)


def segment_recording(seg: HandSegment) -> Recording:
    """The loaded recording of a ``recorded`` segment, read as its options say."""
    return load_recording(seg.recording, quaternion=seg.quaternion, frame=seg.frame)


def hand_timing(seg: HandSegment) -> HandTiming | None:
    """The human-like timing of ``seg``, or ``None`` when it repeats exactly."""
    if not seg.human.active:
        return None
    cycles = seg.cycles or (seg.release_time - seg.path_start_time) / seg.period
    return HandTiming(seg.period, cycles, seg.human)


def hand_path_pose(seg: HandSegment, tau: float, *, timing: HandTiming | None = None,
                   recording: Recording | None = None) -> tuple[np.ndarray, np.ndarray]:
    """TCP target ``(p_W, R_W)`` at time ``tau`` (s) into the periodic path of ``seg``.

    The path phase: ``w tau`` with ``w = 2 pi / period`` for an exact repetition, else
    ``2 pi psi(tau)`` and the size factor ``A(tau)`` of the segment's
    :class:`~drake_vic.sim.human.HandTiming` (``timing``: that of ``hand_timing(seg)``,
    given to save building it; ``recording`` likewise the loaded ``seg.recording``).
    Below ``w tau`` stands for the phase, and every size is multiplied by ``A``.

    In the path frame P (the surface frame S turned by ``direction_deg`` about its z):
    * ``line``: ``x = (size[0]/2) sin(w tau)`` (back and forth, full length ``size[0]``);
    * ``circle``: radius ``size[0]``: ``(r sin(w tau), r (1 - cos(w tau)))``, starts at the centre;
    * ``figure8``: ``(a sin(w tau), (b/2) sin(2 w tau))`` with ``a, b = size``;
    * ``tilt``: a line like ``line`` with the tool rocking ``tilt_deg sin(w tau)`` about P x.
    The TCP z points into the surface (``-S z``), pressed ``press_depth`` below it.
    * ``recorded``: the recording's pose at the fraction ``w tau / 2 pi`` of its period,
      placed as :mod:`drake_vic.sim.recordings` states: turned by ``yaw_deg`` about the
      surface normal, path and tool together (``direction_deg`` is not used), its offsets
      from its mean times ``A``, pressed ``press_depth`` below the surface.
    """
    w = 2.0 * math.pi / seg.period
    timing = timing if timing is not None else hand_timing(seg)
    if timing is None:
        wt, size = w * tau, 1.0
    else:
        psi, size = timing(tau)
        wt = 2.0 * math.pi * psi
    if seg.shape == "recorded":
        rec = recording if recording is not None else segment_recording(seg)
        return _RecordedPlacement(seg, rec).pose(wt / (2.0 * math.pi), size)
    s = math.sin(wt)
    a = float(seg.size[0]) * size
    b = (float(seg.size[1]) if len(seg.size) > 1 else 0.0) * size
    if seg.shape not in FORMULA_SHAPES:
        raise ValueError(f"shape: expected one of {SHAPES}, got {seg.shape!r}")
    xy = shape_offset(seg.shape, a, b, wt)
    tilt = math.radians(seg.tilt_deg) * size * s if seg.shape == "tilt" else 0.0
    R_WS = rpy_to_rotation(seg.surface_rpy)
    R_SP = rpy_to_rotation((0.0, 0.0, math.radians(seg.direction_deg)))  # about S z
    R_WP = R_WS @ R_SP
    p_W = np.asarray(seg.surface_xyz, float) + R_WP @ np.array([xy[0], xy[1], -seg.press_depth])
    # TCP z = -S z (into the surface), TCP x along S x turned by yaw_deg (the tool's yaw does
    # not follow the path direction); the tilt rocks the tool about the path direction.
    R_tilt = R_SP @ rpy_to_rotation((tilt, 0.0, 0.0)) @ R_SP.T
    R_ST = (R_tilt @ rpy_to_rotation((math.pi, 0.0, 0.0))
            @ rpy_to_rotation((0.0, 0.0, -math.radians(seg.yaw_deg))))
    return p_W, R_WS @ R_ST


class _RecordedPlacement:
    """A recording placed on the segment's surface (:mod:`drake_vic.sim.recordings`):
    ``p_W = p_S0 - d S_z + size R_WR (p_R - mean)`` and ``R_WT = R_WR R_RT`` with
    ``R_WR = R_WS R_z(yaw)``, ``p_S0`` the path centre on the surface, ``d`` the press
    depth."""

    def __init__(self, seg: HandSegment, rec: Recording):
        self.rec = rec
        R_WS = rpy_to_rotation(seg.surface_rpy)
        self.R_WR = R_WS @ rpy_to_rotation((0.0, 0.0, math.radians(seg.yaw_deg)))
        self.p0 = np.asarray(seg.surface_xyz, float) - seg.press_depth * R_WS[:, 2]
        self.mean = rec.mean_position

    def pose(self, psi: float, size: float) -> tuple[np.ndarray, np.ndarray]:
        """The TCP target at path phase ``psi`` [cycles], the offsets times ``size``."""
        p_R, R_RT = self.rec.pose(psi)
        return self.p0 + size * (self.R_WR @ (p_R - self.mean)), self.R_WR @ R_RT


class _PathConstants:
    """The constant matrices of :func:`hand_path_pose` for one segment, computed once.

    ``R_W = A @ R_x(tilt) @ M`` with ``A = R_WS R_SP`` (= ``R_WP``) and
    ``M = R_SP^T R_x(pi) R_z(-yaw)`` (``R_tilt = R_SP R_x R_SP^T`` regrouped), and
    ``p_W = p0 + x A[:, 0] + y A[:, 1]`` with ``p0 = surface_xyz - press_depth A[:, 2]``.
    """

    __slots__ = ("shape", "w", "a", "b", "tilt", "A", "M", "R_fixed", "p0", "ax", "ay",
                 "floats")

    def __init__(self, seg: HandSegment):
        if seg.shape not in FORMULA_SHAPES:
            raise ValueError(f"shape: expected one of {FORMULA_SHAPES}, got {seg.shape!r}")
        self.shape = seg.shape
        self.w = 2.0 * math.pi / seg.period
        self.a = float(seg.size[0])
        self.b = float(seg.size[1]) if len(seg.size) > 1 else 0.0
        self.tilt = math.radians(seg.tilt_deg) if seg.shape == "tilt" else 0.0
        R_WS = rpy_to_rotation(seg.surface_rpy)
        R_SP = rpy_to_rotation((0.0, 0.0, math.radians(seg.direction_deg)))
        self.A = R_WS @ R_SP
        self.M = (R_SP.T @ rpy_to_rotation((math.pi, 0.0, 0.0))
                  @ rpy_to_rotation((0.0, 0.0, -math.radians(seg.yaw_deg))))
        self.R_fixed = self.A @ self.M  # the rotation without tilt
        self.p0 = np.asarray(seg.surface_xyz, float) - seg.press_depth * self.A[:, 2]
        self.ax, self.ay = self.A[:, 0].copy(), self.A[:, 1].copy()
        # p0, ax, ay as nine floats (for the per-step position in floats)
        self.floats = tuple(self.p0.tolist() + self.ax.tolist() + self.ay.tolist())


def _hand_path_pose_fast(c: _PathConstants, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hand_path_pose` from the segment's precomputed constants (equal to rounding:
    the products are grouped differently). ``R`` may be ``c.R_fixed`` itself: read only."""
    p = np.array(_hand_path_position(c, tau))
    if c.shape != "tilt":
        return p, c.R_fixed
    return p, c.A @ rpy_to_rotation((c.tilt * math.sin(c.w * tau), 0.0, 0.0)) @ c.M


def _hand_path_pose_phase(c: _PathConstants, wt: float,
                          size: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hand_path_pose` of a formula shape at the path phase angle ``wt`` [rad] with
    the size factor ``size`` (a human-like timing's), from the segment's constants (equal
    to rounding)."""
    s = math.sin(wt)
    # (0.5 c.b) size = 0.5 (c.b size) exactly: the halving is exact
    x, y = shape_offset(c.shape, c.a * size, c.b * size, wt)
    p = c.p0 + x * c.ax + y * c.ay
    if c.shape != "tilt":
        return p, c.R_fixed
    return p, c.A @ rpy_to_rotation((c.tilt * size * s, 0.0, 0.0)) @ c.M


def _hand_path_position(c: _PathConstants, tau: float) -> tuple[float, float, float]:
    """The position of :func:`_hand_path_pose_fast`, ``p0 + x ax (+ y ay)``, as three
    floats."""
    x, y = shape_offset(c.shape, c.a, c.b, c.w * tau)
    p0x, p0y, p0z, axx, axy, axz, ayx, ayy, ayz = c.floats
    px, py, pz = p0x + x * axx, p0y + x * axy, p0z + x * axz
    if y != 0.0:
        px, py, pz = px + y * ayx, py + y * ayy, pz + y * ayz
    return px, py, pz


class SimulatedOperator(LeafSystem):
    """A person's hand that grasps the tool's handle and demonstrates periodic paths.

    .. pydrake_system::

        name: SimulatedOperator
        input_ports:
        - handle_pose
        - handle_twist
        - perceived_autonomy
        output_ports:
        - operator_wrench
        - grasping
        - hand_target
        - segment

    Inputs: ``handle_pose`` [7] (world frame, p in m, q_wxyz) and ``handle_twist`` [6]
    (world frame, (v, w)) of the tool's handle, ground truth from the simulated world;
    ``perceived_autonomy`` [1], the robot's autonomy gamma as the person feels it, read only
    by segments whose hand lets go when the robot takes over
    (``human.release_when_autonomous``; it may stay unconnected otherwise).
    Outputs: ``operator_wrench`` [6] ((f, tau) in N, N m, world frame, applied at the handle
    origin), ``grasping`` [1] (the grasp weight in [0, 1]: 0 free, 1 full grasp, ramps
    between), ``hand_target`` [7] (the TCP target of the hand, world frame), ``segment``
    [1] (index of the active grasp segment, -1 when none).

    State: the handle pose at the moment of each grasp (the approach starts from it) and,
    per segment, the time the hand lets go when it does so before ``release_time`` (+inf
    until then; :meth:`release_times`), discrete state updated at ``time_step``.

    A hand that lets go when the robot takes over: once it has felt the robot compliant in
    this grasp (``perceived_autonomy`` < AUTONOMY_LOST, from the grasp on: a robot still
    autonomous when grasped is not a takeover), at the first update at or after the path
    start at which ``perceived_autonomy`` >= AUTONOMY_FELT the release is set
    ``human.release_delay`` seconds later, capped at ``release_time``; if gamma falls below
    AUTONOMY_LOST before that, the person holds on and waits for the next takeover.
    """

    def __init__(self, segments: list[HandSegment], *, config: OperatorConfig | None = None,
                 X_TH: np.ndarray | None = None, time_step: float = 0.002):
        super().__init__()
        self._config = config or OperatorConfig()
        self._config.validate()
        for i, seg in enumerate(segments):
            if seg.shape not in SHAPES:
                raise ConfigError(f"segment {i}: shape = {seg.shape!r}: expected one of {SHAPES}")
            if not seg.grasp_time <= seg.path_start_time <= seg.release_time:
                raise ConfigError(f"segment {i}: expected grasp <= path start <= release")
            require_positive(f"segment {i}: period", seg.period)
            if seg.shape == "recorded" and not seg.recording:
                raise ConfigError(f"segment {i}: shape recorded needs a recording file")
        self._segments = list(segments)
        # per segment, the constant matrices of its hand path (the fast hand_path_pose) for
        # an exactly repeated formula shape; None for a human-like timing or a recording,
        # whose path is hand_path_pose with the timing and the recording built once here
        self._paths = [None if seg.shape == "recorded" or seg.human.active
                       else _PathConstants(seg) for seg in self._segments]
        self._timings = [hand_timing(seg) for seg in self._segments]
        # the others' constants: a formula shape's (timed by the human-like timing) or a
        # recording's placement
        self._general = [
            None if path is not None
            else _RecordedPlacement(seg, segment_recording(seg))
            if seg.shape == "recorded" else _PathConstants(seg)
            for seg, path in zip(self._segments, self._paths)]
        # X_TH: pose of the handle in the TCP frame, 4x4; its inverse, for the grasp pose
        self._X_TH = np.eye(4) if X_TH is None else np.asarray(X_TH, float)
        self._X_HT = np.linalg.inv(self._X_TH)
        self._R_TH = self._X_TH[:3, :3].copy()
        self._p_TH = self._X_TH[:3, 3].copy()
        # on an untilted path the handle target's rotation is constant: its quaternion,
        # and the handle origin's offset from the TCP target, per segment
        self._handle_fixed = [None if c is None else
                              (tuple((c.R_fixed @ self._p_TH).tolist()),
                               quat_from_rotation_rows((c.R_fixed @ self._R_TH).tolist()))
                              for c in self._paths]
        self._dt = time_step
        self._pose_in = self.DeclareVectorInputPort("handle_pose", 7)
        self._twist_in = self.DeclareVectorInputPort("handle_twist", 6)
        self._autonomy_in = self.DeclareVectorInputPort("perceived_autonomy", 1)
        # the segments whose hand lets go when the robot takes over
        self._release_early = [seg.human.release_when_autonomous for seg in self._segments]
        # per segment: grasp-time TCP position (3) and rotation (9), grasped (1), and the
        # early release (1): NaN until the person has felt the robot compliant in this
        # grasp (gamma < AUTONOMY_LOST), then +inf, then the time it lets go
        n = max(len(self._segments), 1)
        self._n_state = n
        self._grasp_state = self.DeclareDiscreteState(
            np.concatenate([np.zeros(13 * n), np.full(n, np.nan)]))
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=time_step, offset_sec=0.0, update=self._update)
        # the TCP quaternion of each untilted segment's (constant) target rotation
        self._tcp_fixed = [None if c is None else quat_from_rotation_rows(c.R_fixed.tolist())
                           for c in self._paths]
        # grasp weight and the hand's targets computed once per step (a cache entry of
        # time and the grasp poses; no inputs, so grasping and hand_target need none)
        self._hand = self.DeclareCacheEntry(
            "hand [grasp weight 1, TCP target 7, handle target 7], world",
            ValueProducer(allocate=AbstractValue.Make(np.zeros(15)).Clone,
                          calc=self._calc_hand),
            prerequisites_of_calc={self.time_ticket(), self.xd_ticket()})
        ticket = {self._hand.ticket()}
        # not perceived_autonomy: it is read only in the update (no feedthrough)
        self.DeclareVectorOutputPort(
            "operator_wrench", 6, self._calc_wrench,
            prerequisites_of_calc={self._hand.ticket(), self._pose_in.ticket(),
                                   self._twist_in.ticket()})
        self.DeclareVectorOutputPort("grasping", 1, self._copy(0, 1),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("hand_target", 7, self._copy(1, 8),
                                     prerequisites_of_calc=ticket)
        self.DeclareVectorOutputPort("segment", 1, self._calc_segment,
                                     prerequisites_of_calc={self.time_ticket(),
                                                            self.xd_ticket()})
        self._scheduled = [seg.release_time for seg in self._segments]

    # --- schedule -------------------------------------------------------------------
    def release_times(self, context) -> list[float]:
        """Each segment's release [s]: its ``release_time``, or earlier where the hand has
        let go (by the context's time) when the robot took over. ``context``: the
        operator's."""
        if not any(self._release_early):
            return list(self._scheduled)
        x = context.get_discrete_state(self._grasp_state).value()
        now = context.get_time()
        return [r if r <= now else s for r, s in zip(self._releases(x), self._scheduled)]

    def _releases(self, x: np.ndarray) -> list[float]:
        early = x[13 * self._n_state:]
        return [min(r, float(early[i])) if math.isfinite(early[i]) else r
                for i, r in enumerate(self._scheduled)]

    def _releases_of(self, context) -> list[float]:
        if not any(self._release_early):
            return self._scheduled
        return self._releases(context.get_discrete_state(self._grasp_state).value())

    def _active(self, t: float, releases: list[float]) -> int:
        r = self._config.ramp_time
        for i, seg in enumerate(self._segments):
            if seg.grasp_time <= t < releases[i] + r:
                return i
        return -1

    def _weight(self, i: int, t: float, release: float) -> float:
        """Grasp weight: smooth 0 -> 1 after the grasp, 1 -> 0 after the release."""
        if i < 0:
            return 0.0
        seg, r = self._segments[i], self._config.ramp_time
        if r <= 0.0:
            return 1.0 if seg.grasp_time <= t < release else 0.0
        w_on = min_jerk((t - seg.grasp_time) / r)
        w_off = 1.0 - min_jerk((t - release) / r)
        return min(w_on, w_off)


    def _tcp_from_handle(self, X_WH: np.ndarray) -> np.ndarray:
        return X_WH @ self._X_HT

    def _target_tcp(self, context, i: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """TCP target ``(p, R)`` of the hand (``R`` read only)."""
        seg = self._segments[i]
        if self._paths[i] is None:
            p_path, R_path = self._general_pose(i, max(t - seg.path_start_time, 0.0))
        else:
            p_path, R_path = _hand_path_pose_fast(
                self._paths[i], max(t - seg.path_start_time, 0.0))
        if t >= seg.path_start_time:
            return p_path, R_path
        x = context.get_discrete_state(self._grasp_state).value()
        if not x[12 * len(self._segments) + i] > 0.5:
            return p_path, R_path
        # approach: min-jerk blend from the grasp pose onto the path start
        p0 = x[12 * i: 12 * i + 3]
        R0 = x[12 * i + 3: 12 * i + 12].reshape(3, 3)
        span = max(seg.path_start_time - seg.grasp_time, 1e-9)
        s = min_jerk((t - seg.grasp_time) / span)
        p = (1.0 - s) * p0 + s * p_path
        # the rotation: the fraction s of the one turn from R0 onto R_path, Exp(s Log)
        rv = rotation_vector(R_path @ R0.T)
        return p, quat_to_rotation(quat_exp(0.5 * s * rv)) @ R0

    def _general_pose(self, i: int, tau: float) -> tuple[np.ndarray, np.ndarray]:
        """:func:`hand_path_pose` of a human-timed or recorded segment from its constants
        (``R`` read only)."""
        timing, general = self._timings[i], self._general[i]
        if timing is None:  # a recording repeated exactly
            psi, size = tau / self._segments[i].period, 1.0
        else:
            psi, size = timing(tau)
        if isinstance(general, _RecordedPlacement):
            return general.pose(psi, size)
        return _hand_path_pose_phase(general, 2.0 * math.pi * psi, size)

    # --- callbacks -----------------------------------------------------------------
    def _update(self, context, discrete_state):
        """Record the handle pose at the first sample of each grasp."""
        t = context.get_time()
        x = discrete_state.get_mutable_vector(self._grasp_state).get_mutable_value()
        n = len(self._segments)
        for i, seg in enumerate(self._segments):
            if self._release_early[i]:
                self._update_release(context, x, i, t)
            if x[12 * n + i] < 0.5 and t >= seg.grasp_time - 1e-9:
                pose = self._pose_in.Eval(context)
                X_WH = np.eye(4)
                X_WH[:3, :3] = quat_to_rotation(pose[3:7])
                X_WH[:3, 3] = pose[:3]
                X_WT = self._tcp_from_handle(X_WH)
                x[12 * i: 12 * i + 3] = X_WT[:3, 3]
                x[12 * i + 3: 12 * i + 12] = X_WT[:3, :3].ravel()
                x[12 * n + i] = 1.0

    def _update_release(self, context, x: np.ndarray, i: int, t: float) -> None:
        """The hand that lets go when the robot takes over (class docstring)."""
        seg = self._segments[i]
        j = 13 * self._n_state + i
        if not seg.grasp_time - 1e-9 <= t < seg.release_time or x[j] <= t:
            return  # not grasped, or let go already
        if not self._autonomy_in.HasValue(context):
            raise ConfigError(
                f"segment {i}: human.release_when_autonomous needs the operator's "
                "perceived_autonomy input connected (the robot's autonomy gamma)")
        gamma = float(self._autonomy_in.Eval(context)[0])
        if gamma < AUTONOMY_LOST:
            x[j] = math.inf  # compliant: armed (or the robot gave it back before the release)
        elif x[j] == math.inf and gamma >= AUTONOMY_FELT and t >= seg.path_start_time:
            x[j] = min(t + seg.human.release_delay, seg.release_time)

    def _copy(self, start: int, stop: int):
        entry = self._hand

        def calc(context, output):
            output.SetFromVector(entry.Eval(context)[start:stop])

        return calc

    def _calc_hand(self, context, value):
        """Grasp weight, TCP target of the hand and its handle target (world)."""
        out = value.get_mutable_value()
        t = context.get_time()
        releases = self._releases_of(context)
        i = self._active(t, releases)
        if i < 0:
            out[0] = 0.0
            out[1:15] = np.nan
            return
        seg = self._segments[i]
        path = self._paths[i]
        if t >= seg.path_start_time and path is not None and path.shape != "tilt":
            # on an untilted path: constant rotations; the positions in floats
            p_WT = _hand_path_position(self._paths[i], t - seg.path_start_time)
            q_WT = self._tcp_fixed[i]
            (ox, oy, oz), q_WHt = self._handle_fixed[i]
            p_WHt = (p_WT[0] + ox, p_WT[1] + oy, p_WT[2] + oz)
        else:
            p_WT, R_WT = self._target_tcp(context, i, t)
            q_WT = quat_from_rotation_rows(R_WT.tolist())
            p_WHt = p_WT + R_WT @ self._p_TH
            q_WHt = quat_from_rotation_rows((R_WT @ self._R_TH).tolist())
        out[:] = ((self._weight(i, t, releases[i]),) + tuple(p_WT) + tuple(q_WT) + tuple(p_WHt)
                  + tuple(q_WHt))

    def _calc_wrench(self, context, output):
        """Spring-damper of the hand toward its handle target, force/torque limited,
        weighted by the grasp."""
        hand = self._hand.Eval(context).tolist()
        w = hand[0]
        if w <= 0.0:
            output.get_mutable_value()[:] = 0.0
            return
        cfg = self._config
        hx, hy, hz = hand[8:11]  # handle target
        px, py, pz, qw, qx, qy, qz = self._pose_in.Eval(context).tolist()
        vx, vy, vz, wx, wy, wz = self._twist_in.Eval(context).tolist()
        k, d = cfg.stiffness, cfg.damping
        f = [k * (hx - px) - d * vx, k * (hy - py) - d * vy, k * (hz - pz) - d * vz]
        k, d = cfg.rotational_stiffness, cfg.rotational_damping
        rx, ry, rz = quat_error_rotation_vector(hand[11:15], (qw, qx, qy, qz))
        tau = [k * rx - d * wx, k * ry - d * wy, k * rz - d * wz]
        # the limits: numpy's dot (its rounding) decides whenever the float sum is within
        # 1e-12 of a limit, so the result is the same bits as the array form
        for v, limit in ((f, cfg.force_limit), (tau, cfg.torque_limit)):
            if not v[0] * v[0] + v[1] * v[1] + v[2] * v[2] <= limit * limit * (1.0 - 1e-12):
                a = np.array(v)
                n = math.sqrt(float(a @ a))
                if n > limit:
                    a *= limit / n
                    v[:] = a.tolist()
        output.get_mutable_value()[:] = (w * f[0], w * f[1], w * f[2],
                                         w * tau[0], w * tau[1], w * tau[2])

    def _calc_segment(self, context, output):
        output.SetAtIndex(0, float(self._active(context.get_time(),
                                                self._releases_of(context))))


def segment_replace(seg: HandSegment, **changes) -> HandSegment:
    return dataclasses.replace(seg, **changes)
