"""Scenarios: typed descriptions of a wiping experiment, loaded from YAML.

A scenario says which surfaces stand where (``station``), what the person demonstrates
(``demonstrations``: shape or recording, surface, centre, size, period, cycles, tilt, and how
human-like the timing is) and how long the robot then runs alone, which disturbances happen (``board_moves``, ``pushes``), the sensor
noise and the random seed (in ``station``), and the controller parameters (``profile`` plus
``controller`` overrides). Every field has a default; files are loaded with Drake's
``yaml_load_typed`` so unknown fields and wrong types are errors naming the file.

The timeline: ``standstill`` seconds with nobody touching the robot, then for each
demonstration the operator grasps, approaches the path for ``operator.approach_time``,
demonstrates ``cycles`` periods and releases; the robot then runs alone for
``autonomous_duration`` before the next grasp. With a human-like timing (``human``) the
demonstration lasts as long as its drawn periods, rests and pause add up to
(:class:`~drake_vic.sim.human.HandTiming`), and the release comes then.

A recording (``shape: recorded``, ``recording: <file>``) is a path relative to the scenario
file's folder (or absolute); :func:`load_scenario` makes it absolute. Its frame and its
placement on the surface are stated in :mod:`drake_vic.sim.recordings`.
"""

# No ``from __future__ import annotations``: yaml_load_typed needs real field types.

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_vic.config_util import (
    ConfigError,
    check_yaml,
    line_of,
    one_line,
    require_in_range,
    require_length,
    require_nonnegative,
    require_positive,
    resolve_field_types,
)
from drake_vic.experiment.clearance import check_clearance
from drake_vic.control.controller import PROFILES, ControllerConfig, controller_profile
from drake_vic.sim.fault_injection import SensorFaultConfig
from drake_vic.sim.human import HandTiming, HumanConfig
from drake_vic.sim.operator import SHAPES, HandSegment, OperatorConfig
from drake_vic.sim.path_shapes import shape_offset
from drake_vic.sim.recordings import (
    FRAMES,
    NORMAL_TOLERANCE_M,
    QUATERNION_ORDERS,
    TILT_LIMIT_DEG,
    Recording,
    checked_samples,
    fit_plane,
    load_recording,
    tool_angles_deg,
)
from drake_vic.sim.station import StationConfig, surface_top_frame
from drake_vic.sim.surfaces import SURFACE_HALF_EXTENTS, SURFACE_NAMES

__all__ = [
    "PROFILES",
    "BoardMoveConfig",
    "ControllerConfig",
    "DemonstrationConfig",
    "HumanConfig",
    "PushConfig",
    "Scenario",
    "Timeline",
    "build_timeline",
    "controller_profile",
    "load_scenario",
    "scenario_names",
    "scenarios_dir",
]



def _path_extent(d, size: float = 1.0) -> tuple[float, float, float, float]:
    """``(x_min, x_max, y_min, y_max)`` (m) of the hand path of ``d`` in its surface frame
    (``operator.hand_path_pose``'s formula shapes, sampled at 1 degree of phase), its size
    times ``size`` (the largest size factor of a human-like timing)."""
    a = float(d.size[0]) * size
    b = (float(d.size[1]) if len(d.size) > 1 else 0.0) * size
    ca, sa = math.cos(math.radians(d.direction_deg)), math.sin(math.radians(d.direction_deg))
    xs, ys = [], []
    for i in range(361):
        u, v = shape_offset(d.shape, a, b, math.radians(i))
        xs.append(d.center[0] + ca * u - sa * v)
        ys.append(d.center[1] + sa * u + ca * v)
    return min(xs), max(xs), min(ys), max(ys)


@dataclass
class DemonstrationConfig:
    """One demonstration by the operator and the autonomous run after it."""

    name: str = "edge"  # label of the phase in the log and the summary
    shape: str = "line"  # line | circle | figure8 | tilt | recorded
    surface: str = "table"  # table | board | tslot
    # m, from the surface's centre in its frame: a line's middle, a figure-eight's crossing,
    # a circle's start (it lies on the +y side of its direction), a recording's mean
    center: list[float] = field(default_factory=lambda: [0.0, 0.0])
    # m (line: length; circle: radius; figure8: a, b); a bare number is read as [number]
    size: list[float] = field(default_factory=lambda: [0.15, 0.0],
                              metadata={"scalar_as_list": True})
    direction_deg: float = 0.0  # deg, in-plane direction of the path
    yaw_deg: float = 0.0  # deg, tool yaw about the surface normal
    # s, the demonstrated period (the controller is not told); a recording is replayed at
    # this period (its time scaled), or at its own with period 0
    period: float = 4.0
    cycles: float = 5.0  # number of demonstrated periods
    press_depth: float = 0.015  # m, how far below the surface the hand aims (it presses)
    tilt_deg: float = 0.0  # deg, tilt amplitude (shape "tilt")
    autonomous_duration: float = 20.0  # s the robot runs alone after the release
    # shape "recorded": a CSV or npz of timed TCP poses, relative to this file or absolute;
    # its mean placed at center, turned by yaw_deg
    recording: str = ""
    # shape "recorded": the quaternion order of a header-less file (a header names its own)
    quaternion: str = "wxyz"  # wxyz | xyzw
    # shape "recorded": the file's poses are in the surface's frame (surface: x, y in it, z
    # out of it) or in any frame, placed by the path's mean plane and tool axis (fit)
    frame: str = "surface"  # surface | fit
    # how human-like the timing is: period and size variability, drift, dwell, hesitation
    human: HumanConfig = field(default_factory=HumanConfig)

    def load_recording(self, where: str = "demonstration") -> Recording:
        """The checked recording of a ``recorded`` demonstration (ConfigError naming
        ``{where}.recording``)."""
        return load_recording(self.recording, where, shown=self.recording,
                              quaternion=self.quaternion, frame=self.frame)

    def nominal_period(self) -> float:
        """The period the hand runs at [s] (the first cycle's, with a drift): ``period``, or
        a recording's own when ``period`` is 0."""
        if self.shape == "recorded" and self.period == 0.0:
            return self.load_recording().period
        return self.period

    def timing(self) -> HandTiming | None:
        """The human-like timing, or ``None`` when the hand repeats exactly."""
        if not self.human.active:
            return None
        return HandTiming(self.nominal_period(), self.cycles, self.human)

    def validate(self, where: str) -> None:
        if self.shape not in SHAPES:
            raise ConfigError(f"{where}.shape = {self.shape!r}: expected one of {SHAPES}")
        if self.surface not in SURFACE_NAMES:
            raise ConfigError(
                f"{where}.surface = {self.surface!r}: expected one of {SURFACE_NAMES}")
        require_length(f"{where}.center", self.center, 2)
        if len(self.size) not in (1, 2):
            raise ConfigError(f"{where}.size: expected 1 or 2 elements, got {len(self.size)}")
        require_in_range(f"{where}.size", list(self.size), 0.0, 0.4)
        require_in_range(f"{where}.center", list(self.center), -0.5, 0.5)
        if self.quaternion not in QUATERNION_ORDERS:
            raise ConfigError(f"{where}.quaternion = {self.quaternion!r}: expected one of "
                              f"{QUATERNION_ORDERS}")
        if self.frame not in FRAMES:
            raise ConfigError(f"{where}.frame = {self.frame!r}: expected one of {FRAMES}")
        if self.shape != "recorded" and self.recording:
            raise ConfigError(f"{where}.recording = {self.recording!r}: a recording is replayed "
                              f"only with shape: recorded (shape is {self.shape!r})")
        if self.shape != "recorded" and (self.quaternion, self.frame) != ("wxyz", "surface"):
            raise ConfigError(f"{where}.quaternion = {self.quaternion!r}, frame = "
                              f"{self.frame!r}: expected wxyz and surface (the defaults) for "
                              f"shape {self.shape} (they are a recording's)")
        if self.shape == "recorded":
            require_nonnegative(f"{where}.period", self.period)
        else:
            require_positive(f"{where}.period", self.period)
        require_positive(f"{where}.cycles", self.cycles)
        require_in_range(f"{where}.press_depth", self.press_depth, 0.0, 0.05)
        require_in_range(f"{where}.tilt_deg", self.tilt_deg, -45.0, 45.0)
        require_nonnegative(f"{where}.autonomous_duration", self.autonomous_duration)
        self.human.validate(f"{where}.human", self.cycles)
        timing = self.timing() if self.shape != "recorded" else None
        size = float(max(timing.A)) if timing is not None else 1.0
        hx, hy = SURFACE_HALF_EXTENTS[self.surface]
        if self.shape == "recorded":
            self._validate_recording(where, hx, hy)
            return
        # a demonstrated path must stay on its surface's top face
        x0, x1, y0, y1 = _path_extent(self, size)
        if x0 < -hx - 1e-9 or x1 > hx + 1e-9 or y0 < -hy - 1e-9 or y1 > hy + 1e-9:
            scaled = f", up to {size:.3f} x by human.amplitude_jitter" if size != 1.0 else ""
            raise ConfigError(
                f"{where}.center = {list(self.center)!r} (size {list(self.size)!r}{scaled}, "
                f"direction_deg {self.direction_deg}): the {self.shape} path spans "
                f"x [{x0:.3f}, {x1:.3f}] m, y [{y0:.3f}, {y1:.3f}] m, off the {self.surface}"
                f" (expected within x [{-hx}, {hx}] m, y [{-hy}, {hy}] m of its centre)")

    def _validate_recording(self, where: str, hx: float, hy: float) -> None:
        """A recording: readable and checked, not turned by direction_deg, no dwell (it has
        its own speed), and placed on its surface's face (drake_vic.sim.recordings)."""
        if not self.recording:
            raise ConfigError(f"{where}.recording = '': shape recorded needs a recording "
                              "file (CSV or npz of t, x, y, z, qw, qx, qy, qz)")
        rec = self.load_recording(where)
        if self.direction_deg != 0.0:
            raise ConfigError(
                f"{where}.direction_deg = {self.direction_deg}: expected 0 for a recording "
                "(yaw_deg turns it, path and tool together, about the surface normal)")
        if self.human.dwell != 0.0:
            raise ConfigError(f"{where}.human.dwell = {self.human.dwell}: expected 0 for a "
                              "recording (it carries its own speed profile)")
        timing = self.timing()
        size = float(max(timing.A)) if timing is not None else 1.0
        yaw = math.radians(self.yaw_deg)
        c, s = math.cos(yaw), math.sin(yaw)
        off = size * (rec.p - rec.mean_position)
        x = self.center[0] + c * off[:, 0] - s * off[:, 1]
        y = self.center[1] + s * off[:, 0] + c * off[:, 1]
        x0, x1, y0, y1 = float(x.min()), float(x.max()), float(y.min()), float(y.max())
        if x0 < -hx - 1e-9 or x1 > hx + 1e-9 or y0 < -hy - 1e-9 or y1 > hy + 1e-9:
            raise ConfigError(
                f"{where}.recording = {self.recording!r} (center {list(self.center)!r}, "
                f"yaw_deg {self.yaw_deg}): the path spans x [{x0:.3f}, {x1:.3f}] m, "
                f"y [{y0:.3f}, {y1:.3f}] m, off the {self.surface} (expected within "
                f"x [{-hx}, {hx}] m, y [{-hy}, {hy}] m of its centre)")
        z = off[:, 2]
        if float(np.max(np.abs(z))) > NORMAL_TOLERANCE_M:
            raise ConfigError(
                f"{where}.recording = {self.recording!r}: the path leaves the {self.surface}"
                f": z from {z.min():.3f} to {z.max():.3f} m about its mean (expected within "
                f"+-{NORMAL_TOLERANCE_M} m: the recording's z is the surface normal"
                f"{self._fit_hint()})")
        # the TCP z axis's angle from the inward normal -R z: acos(-R_RT[2, 2]) per sample
        tilt = float(tool_angles_deg(rec.q).max())
        if tilt > TILT_LIMIT_DEG:
            raise ConfigError(
                f"{where}.recording = {self.recording!r}: the TCP z axis turns "
                f"{tilt:.1f} deg away from the surface (expected within "
                f"{TILT_LIMIT_DEG} deg of pointing into it: qw, qx, qy, qz = 0, 1, 0, 0 points "
                f"straight in{self._fit_hint()})")

    def _fit_hint(self) -> str:
        """For a file in the surface frame that does not lie on it: frame fit, and the
        mean plane it would find."""
        if self.frame != "surface":
            return ""
        t, p, q = checked_samples(self.recording, quaternion=self.quaternion)
        return (f"; a file in another frame or plane: frame: fit would place it by its mean"
                f" plane, tilted {fit_plane(t, p, q).tilt_deg:.1f} deg from its x, y")


@dataclass
class BoardMoveConfig:
    """Move the wooden board by ``displacement`` (world frame) over ``duration``."""

    after_demonstration: int = 0  # index of the demonstration whose autonomous phase it is in
    start: float = 5.0  # s after that demonstration's release
    duration: float = 3.0  # s, smooth (min-jerk) motion
    displacement: list[float] = field(default_factory=lambda: [0.0, 0.03, 0.0])  # m, world
    return_after: float = -1.0  # s after the motion ends to move back (< 0: stays)


@dataclass
class PushConfig:
    """A push on the tool's handle: a constant wrench (world frame) for ``duration``."""

    after_demonstration: int = 0
    start: float = 5.0  # s after that demonstration's release
    duration: float = 0.5  # s
    wrench: list[float] = field(default_factory=lambda: [0.0, 10.0, 0.0, 0.0, 0.0, 0.0])  # N, N m


@dataclass
class Scenario:
    """A complete experiment: world, demonstrations, disturbances, controller."""

    name: str = "custom"
    description: str = ""
    standstill: float = 3.0  # s with nobody touching the robot at the start
    demonstrations: list[DemonstrationConfig] = field(default_factory=lambda: [DemonstrationConfig()])
    board_moves: list[BoardMoveConfig] = field(default_factory=list)
    pushes: list[PushConfig] = field(default_factory=list)
    # F/T sensor faults injected between the sensor and the controller (drake_vic.sim.fault_injection)
    sensor_faults: list[SensorFaultConfig] = field(default_factory=list)
    profile: str = "default"  # default (tuned) | paper (the paper's Sec. III-A values)
    # the controller parameters of ``profile`` (load_scenario: then the file's overrides)
    controller: ControllerConfig = field(default_factory=lambda: controller_profile("default"))
    operator: OperatorConfig = field(default_factory=OperatorConfig)
    station: StationConfig = field(default_factory=StationConfig)
    # a task library, read and written back: a folder (relative to this file), "run" (in
    # the run's folder) or "" (none); drake-vic run --tasks DIR overrides it
    tasks: str = ""

    def validate(self) -> None:
        if self.profile not in PROFILES:
            raise ConfigError(f"profile = {self.profile!r}: expected one of {PROFILES}")
        require_nonnegative("standstill", self.standstill)
        if not self.demonstrations:
            raise ConfigError("demonstrations: expected at least one demonstration")
        for i, d in enumerate(self.demonstrations):
            d.validate(f"demonstrations[{i}]")
        n = len(self.demonstrations)
        for kind, items in (("board_moves", self.board_moves), ("pushes", self.pushes)):
            for i, m in enumerate(items):
                if not 0 <= m.after_demonstration < n:
                    raise ConfigError(
                        f"{kind}[{i}].after_demonstration = {m.after_demonstration}: "
                        f"expected in [0, {n - 1}]")
                require_nonnegative(f"{kind}[{i}].start", m.start)
                require_positive(f"{kind}[{i}].duration", m.duration)
        for i, m in enumerate(self.board_moves):
            require_length(f"board_moves[{i}].displacement", m.displacement, 3)
            require_in_range(f"board_moves[{i}].displacement", list(m.displacement), -0.1, 0.1)
        for i, p in enumerate(self.pushes):
            require_length(f"pushes[{i}].wrench", p.wrench, 6)
            require_in_range(f"pushes[{i}].wrench", list(p.wrench), -200.0, 200.0)
        for i, f in enumerate(self.sensor_faults):
            f.validate(f"sensor_faults[{i}]")
        self.controller.validate()
        self.operator.validate()
        if hasattr(self.station, "validate"):
            try:
                self.station.validate()
            except ConfigError as e:
                raise ConfigError(f"station.{e}") from None
        clearance_notes(self)  # the sponge clear of the cell's other objects


@dataclass
class Phase:
    name: str
    start: float
    end: float
    kind: str  # standstill | teach | autonomous
    demonstration: int  # index, -1 for the standstill


@dataclass
class Timeline:
    """The scenario's schedule worked out in absolute times (s)."""

    phases: list[Phase]
    segments: list[HandSegment]
    releases: list[float]
    duration: float
    # per demonstration, the demonstrated period of each complete cycle [s], the hand's
    # own (a hesitation's pause is not part of it: HandTiming.cycle_periods)
    cycle_periods: list[list[float]] = field(default_factory=list)
    # per demonstration, the release as scheduled (when the drawn cycles are done) [s]; the
    # same as ``releases`` unless a hand let go earlier (:meth:`with_releases`)
    scheduled_releases: list[float] = field(default_factory=list)

    def demonstrated_period(self, i: int) -> float | None:
        """The mean demonstrated period of demonstration ``i``'s last three complete cycles
        [s] (fewer if it has fewer; the exact ``period`` when the hand repeats exactly;
        ``None`` without a complete cycle)."""
        periods = self.cycle_periods[i] if i < len(self.cycle_periods) else []
        if not periods:
            return None
        last = periods[-3:]
        if all(p == last[0] for p in last):
            return last[0]
        return sum(last) / len(last)

    def with_releases(self, releases: list[float]) -> "Timeline":
        """The timeline as run, given each demonstration's release as it happened (a hand
        that lets go when the robot takes over, ``human.release_when_autonomous``, does so
        before the scheduled release): its teach phase ends and its autonomous phase starts
        there (ending as scheduled), its segment's ``release_time`` is that time, and its
        ``cycle_periods`` are the cycles complete by then. Releases at the schedule (or
        after it) change nothing."""
        from drake_vic.sim.operator import hand_timing

        phases = [dataclasses.replace(p) for p in self.phases]
        segments, cycle_periods, actual = [], [], []
        for i, seg in enumerate(self.segments):
            scheduled = seg.release_time
            release = min(float(releases[i]), scheduled) if i < len(releases) else scheduled
            periods = list(self.cycle_periods[i]) if i < len(self.cycle_periods) else []
            if release < scheduled:
                tau = release - seg.path_start_time
                timing = hand_timing(seg)
                done = sum(1 for k in range(len(periods))
                           if (timing.time_of_phase(k + 1.0) if timing is not None
                               else (k + 1.0) * seg.period) <= tau + 1e-9)
                periods = periods[:done]
                seg = dataclasses.replace(seg, release_time=release)
                for p in phases:
                    if p.demonstration == i and p.kind == "teach":
                        p.end = release
                    elif p.demonstration == i and p.kind == "autonomous":
                        p.start = release
            segments.append(seg)
            cycle_periods.append(periods)
            actual.append(release)
        return Timeline(phases=phases, segments=segments, releases=actual,
                        duration=self.duration, cycle_periods=cycle_periods,
                        scheduled_releases=list(self.scheduled_releases)
                        or [seg.release_time for seg in self.segments])

    @property
    def phase_names(self) -> list[str]:
        return [p.name for p in self.phases]

    def phase_index(self, t: float) -> int:
        for i, p in enumerate(self.phases):
            if p.start <= t < p.end:
                return i
        return len(self.phases) - 1


def build_timeline(scenario: Scenario) -> Timeline:
    """Absolute times of every grasp, release and phase, and the operator's segments."""
    approach = scenario.operator.approach_time
    t = scenario.standstill
    phases = [Phase("standstill", 0.0, t, "standstill", -1)]
    segments: list[HandSegment] = []
    releases: list[float] = []
    cycle_periods: list[list[float]] = []
    for i, d in enumerate(scenario.demonstrations):
        X_WS = surface_top_frame(scenario.station, d.surface)
        R_WS = X_WS.rotation().matrix()
        center = X_WS.translation() + R_WS @ [d.center[0], d.center[1], 0.0]
        rpy = X_WS.rotation().ToRollPitchYaw().vector()
        grasp = t
        path_start = grasp + approach
        period = d.nominal_period()
        timing = d.timing()
        if timing is None:  # the exact repetition
            release = path_start + d.cycles * period
            cycle_periods.append([period] * int(math.floor(d.cycles + 1e-9)))
        else:  # as long as the drawn periods, the rests and the pause add up to
            release = path_start + timing.duration
            cycle_periods.append(timing.cycle_periods())
        segments.append(HandSegment(
            grasp_time=grasp, release_time=release, path_start_time=path_start,
            shape=d.shape, surface_xyz=list(center), surface_rpy=list(rpy),
            size=list(d.size), direction_deg=d.direction_deg, period=period,
            press_depth=d.press_depth, tilt_deg=d.tilt_deg, yaw_deg=d.yaw_deg,
            cycles=d.cycles, human=dataclasses.replace(d.human), recording=d.recording,
            quaternion=d.quaternion, frame=d.frame))
        phases.append(Phase(f"teach:{d.name}", grasp, release, "teach", i))
        end = release + d.autonomous_duration
        phases.append(Phase(f"auto:{d.name}", release, end, "autonomous", i))
        releases.append(release)
        t = end
    return Timeline(phases=phases, segments=segments, releases=releases, duration=t,
                    cycle_periods=cycle_periods, scheduled_releases=list(releases))


def clearance_notes(scenario: Scenario) -> list[str]:
    """The demonstrations whose sponge passes near another object of the cell, in words;
    raises :class:`ConfigError` for one that runs into it (:mod:`.clearance`)."""
    return check_clearance(scenario.demonstrations, build_timeline(scenario).segments,
                           scenario.station)


resolve_field_types(Scenario)


TASKS_IN_RUN = "run"  # Scenario.tasks: a library in the run's folder


def scenarios_dir() -> Path:
    return Path(__file__).resolve().parent / "scenarios"


def scenario_names() -> list[str]:
    return sorted(p.stem for p in scenarios_dir().glob("*.yaml"))


def _profile_of(text: str, source: str) -> str:
    """The file's ``profile`` (``default`` if it names none), read from the YAML node tree:
    composing needs no constructors, so a tagged section (``!FundamentalSelector``) is fine."""
    import yaml  # PyYAML ships with drake's dependencies

    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as e:
        raise ConfigError(f"{source}: not valid YAML: {one_line(e)}") from None
    if root is None:
        return "default"
    if not isinstance(root, yaml.MappingNode):
        raise ConfigError(f"{source}: expected a mapping of scenario fields at the top level")
    found = [v for k, v in root.value if getattr(k, "value", None) == "profile"]
    profile = found[0].value if found and isinstance(found[0], yaml.ScalarNode) else "default"
    if profile not in PROFILES:
        raise ConfigError(f"{source}: profile = {profile!r}: expected one of {PROFILES}")
    return profile


def load_scenario(name_or_file: str | Path, *, profile: str | None = None) -> Scenario:
    """Load a shipped scenario by name (``paper-wiping``, ``edge``, ...) or a YAML file.

    ``profile`` overrides the file's ``profile``. The controller defaults come from the
    profile; the file's ``controller:`` entries override them field by field.
    """
    from pydrake.common.yaml import yaml_load_typed

    path = Path(name_or_file)
    if not path.suffix and not path.exists():
        path = scenarios_dir() / f"{name_or_file}.yaml"
        if not path.is_file():
            raise ConfigError(
                f"scenario {name_or_file!r}: not a file and not a shipped scenario "
                f"(shipped: {', '.join(scenario_names())})")
    if not path.is_file():
        raise ConfigError(f"{path}: no such scenario file")
    source = str(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(f"{source}: cannot read the scenario file: {e}") from None
    text = check_yaml(Scenario, text, source)
    chosen = profile or _profile_of(text, source)
    defaults = Scenario(profile=chosen, controller=controller_profile(chosen))
    try:
        scenario = yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except (RuntimeError, ValueError, TypeError, AssertionError) as e:
        raise ConfigError(f"{source}: {one_line(e)}") from None
    if profile is not None and scenario.profile != profile:
        scenario = dataclasses.replace(scenario, profile=profile)
    if scenario.tasks not in ("", TASKS_IN_RUN) and not Path(scenario.tasks).is_absolute():
        scenario.tasks = str((path.resolve().parent / scenario.tasks).resolve())
    for d in scenario.demonstrations:  # a recording's path is relative to the file
        if d.shape == "recorded" and d.recording and not Path(d.recording).is_absolute():
            d.recording = str((path.resolve().parent / d.recording).resolve())
    try:
        scenario.validate()
    except ConfigError as e:
        line = line_of(text, str(e))
        raise ConfigError(f"{source}{f':{line}' if line else ''}: {e}") from None
    return scenario


def scenario_duration(scenario: Scenario) -> float:
    return build_timeline(scenario).duration
