"""A library of taught tasks (the paper's second future work: keep what was learned).

Not in the paper, whose DMP forgets a task as it learns the next (the forgetting factor
``lambda`` of ``eq:dmpupdate`` lets the old weights fade). A :class:`Task` is what the
controller learned of one demonstration, enough to run it again and to recognize it:

- the DMP's forcing weights ``w`` and RLS covariances ``P`` (6, N), its goal ``g`` (7) and
  the period ``T_d`` it ran at: the periodic DMP of ``eq:singledmp`` + ``eq:quaterniondmp``
  is the same motion at any ``Omega`` (``dy/dphi = z``, ``dz/dphi = alpha (beta (g - y) -
  z) + f(phi)``), so ``(w, g)`` and a phase are the task, ``T_d`` how fast it was shown;
- its *learned cycle*: the limit cycle of that DMP sampled at ``M`` phases ``phi_k = 2 pi k
  / M`` (positions, base frame, and the mean TCP z axis), from the weights alone
  (:func:`learned_cycle`): what the recognizer compares a person's motion with, and the
  reference of the task's phase (index ``k`` is phase ``phi_k``);
- what it was taught on and when (metadata: the surface, the run, the time, how often it
  was updated).

A task is two files, ``<name>.<digest>.npz`` (the arrays) and ``<name>.<digest>.json``
(the metadata and :data:`TASK_FORMAT`), readable with numpy and json alone, named by the
first 12 hex digits of the sha256 of their content. A :class:`TaskLibrary` is a folder of
tasks and a manifest ``library.json`` listing each task's files and digest. Writing a task
never overwrites another's files; the manifest, replaced last (``os.replace``), is the one
point where the new library becomes the library, and the files it no longer lists are
removed after it: a reader sees the old library or the new one, never half of one, and a
file changed since it was written is refused on load (its digest). Two runs writing the
same folder at once: the last one's library wins. :meth:`TaskLibrary.digest` is a run's
record of what it was given.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import math
import os
import re
from pathlib import Path

import numpy as np

from drake_vic.config_util import ConfigError
from drake_vic.control import pose_math as pm
from drake_vic.control.periodic_dmp_core import DMPConfig
from drake_vic.control.periodic_dmp_equations import (
    dmp_integrate,
    forcing_term,
    periodic_kernels,
)

__all__ = ["CYCLE_SAMPLES", "TASK_FORMAT", "Task", "TaskLibrary", "check_compatible",
           "check_task_name", "dmp_metadata", "learned_cycle", "tool_axis_of"]

TASK_FORMAT = 1  # the file format's version, in each task's JSON
CYCLE_SAMPLES = 64  # M, phases of the learned cycle (5.6 deg of phase apart)
MANIFEST = "library.json"
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$")
_TASK_FILE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*\.[0-9a-f]{12}\.(npz|json)$")
_TWO_PI = 2.0 * math.pi


@dataclasses.dataclass
class Task:
    """One taught task (module docstring). Arrays in the base frame of the robot."""

    name: str
    weights: np.ndarray  # (6, N) w of eq:dmpupdate, rows x, y, z, r_x, r_y, r_z
    covariance: np.ndarray  # (6, N) P of eq:dmpupdate
    goal: np.ndarray  # (7,) g = (p [m], q_wxyz)
    period: float  # T_d it ran at [s]
    cycle: np.ndarray  # (M, 3) learned positions at phi_k = 2 pi k / M [m]
    tool_axis: np.ndarray  # (3,) mean TCP z axis over the learned cycle, unit
    metadata: dict = dataclasses.field(default_factory=dict)  # surface, run, time, updates

    def __post_init__(self) -> None:
        check_task_name(self.name)
        self.weights = np.asarray(self.weights, dtype=float)
        self.covariance = np.asarray(self.covariance, dtype=float)
        self.goal = np.asarray(self.goal, dtype=float)
        self.cycle = np.asarray(self.cycle, dtype=float)
        self.tool_axis = np.asarray(self.tool_axis, dtype=float)
        n = self.weights.shape[-1] if self.weights.ndim == 2 else -1
        for field, value, shape in (("weights", self.weights, (6, n)),
                                    ("covariance", self.covariance, (6, n)),
                                    ("goal", self.goal, (7,)),
                                    ("cycle", self.cycle, (self.cycle.shape[0], 3)),
                                    ("tool_axis", self.tool_axis, (3,))):
            if value.shape != shape or n < 1 or not np.all(np.isfinite(value)):
                raise ConfigError(f"task {self.name!r}: {field} of shape {value.shape}: "
                                  f"expected finite numbers of shape {shape} (N >= 1)")
        q = self.goal[3:]
        if abs(float(np.linalg.norm(q)) - 1.0) > 1e-6:
            raise ConfigError(f"task {self.name!r}: goal quaternion of norm "
                              f"{float(np.linalg.norm(q)):.6g}: expected a unit quaternion")
        if not (isinstance(self.period, (int, float)) and math.isfinite(self.period)
                and self.period > 0.0):
            raise ConfigError(f"task {self.name!r}: period = {self.period!r}: expected > 0 [s]")
        if self.cycle.shape[0] < 8:
            raise ConfigError(f"task {self.name!r}: cycle of {self.cycle.shape[0]} phases: "
                              "expected at least 8")

    @property
    def num_kernels(self) -> int:
        return int(self.weights.shape[1])

    def files(self) -> tuple[bytes, bytes]:
        """The content of ``<name>.npz`` and ``<name>.json``."""
        buffer = io.BytesIO()
        np.savez(buffer, weights=self.weights, covariance=self.covariance, goal=self.goal,
                 period=np.array(self.period), cycle=self.cycle, tool_axis=self.tool_axis)
        meta = json.dumps({"format": TASK_FORMAT, "name": self.name,
                           "num_kernels": self.num_kernels, "period_s": self.period,
                           "cycle_samples": int(self.cycle.shape[0]),
                           **self.metadata}, indent=2, sort_keys=True).encode() + b"\n"
        return buffer.getvalue(), meta

    def digest(self) -> str:
        """sha256 (hex) of the task's two files."""
        arrays, meta = self.files()
        return hashlib.sha256(arrays + meta).hexdigest()

    def save(self, folder: str | Path) -> dict:
        """Write ``<name>.<digest>.npz`` and ``.json`` into ``folder`` (each by
        ``os.replace``); returns the manifest's entry (name, digest, files)."""
        folder = Path(folder)
        arrays, meta = self.files()
        digest = hashlib.sha256(arrays + meta).hexdigest()
        files = [f"{self.name}.{digest[:12]}.npz", f"{self.name}.{digest[:12]}.json"]
        _write_atomic(folder / files[0], arrays)
        _write_atomic(folder / files[1], meta)
        return {"name": self.name, "digest": digest, "files": files}

    @classmethod
    def load(cls, folder: str | Path, entry: dict) -> "Task":
        """Read the task of a manifest ``entry`` from ``folder`` (ConfigError naming the
        file on a fault, or when its content is not the digest the manifest holds)."""
        folder = Path(folder)
        try:
            name, digest = str(entry["name"]), str(entry["digest"])
            array_file, meta_file = (folder / str(f) for f in entry["files"])
        except (KeyError, TypeError, ValueError) as e:
            raise ConfigError(f"{folder / MANIFEST}: a task entry {entry!r}: expected name, "
                              f"digest and its two files ({type(e).__name__}: {e})") from None
        try:
            raw_arrays, raw_meta = array_file.read_bytes(), meta_file.read_bytes()
        except OSError as e:
            raise ConfigError(f"task {name!r} in {folder}: {e}") from None
        if hashlib.sha256(raw_arrays + raw_meta).hexdigest() != digest:
            raise ConfigError(f"{array_file}: its content is not what {MANIFEST} lists "
                              "(changed since it was written)")
        try:
            meta = json.loads(raw_meta)
            with np.load(io.BytesIO(raw_arrays)) as data:
                arrays = {k: data[k] for k in data.files}
        except (OSError, ValueError) as e:
            raise ConfigError(f"task {name!r} in {folder}: {e}") from None
        if meta.get("format") != TASK_FORMAT:
            raise ConfigError(f"{meta_file}: format = {meta.get('format')!r}: expected "
                              f"{TASK_FORMAT}")
        missing = {"weights", "covariance", "goal", "period", "cycle",
                   "tool_axis"} - set(arrays)
        if missing:
            raise ConfigError(f"{array_file}: missing arrays {sorted(missing)}")
        metadata = {k: v for k, v in meta.items()
                    if k not in ("format", "name", "num_kernels", "period_s",
                                 "cycle_samples")}
        try:
            task = cls(name=name, weights=arrays["weights"], covariance=arrays["covariance"],
                       goal=arrays["goal"], period=float(np.asarray(arrays["period"]).item()),
                       cycle=arrays["cycle"], tool_axis=arrays["tool_axis"],
                       metadata=metadata)
        except (TypeError, ValueError) as e:
            raise ConfigError(f"{array_file}: {e}") from None
        return task


def check_task_name(name: str) -> None:
    """A task's name is a file name: letters, digits, ``_ . -``, at most 64."""
    if not (isinstance(name, str) and _NAME.match(name)):
        raise ConfigError(f"task name {name!r}: expected letters, digits, '_', '.', '-' "
                          "(a file name; at most 64, not starting with a symbol)")


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_bytes(data)
    os.replace(tmp, path)


class TaskLibrary:
    """An ordered list of :class:`Task` with unique names, kept as a folder (module
    docstring). ``TaskLibrary.load(folder)`` of a folder without a manifest (or that does not
    exist) is an empty library, so a first run creates it."""

    def __init__(self, tasks=()):
        self.tasks: list[Task] = []
        for task in tasks:
            self.add(task)

    def __len__(self) -> int:
        return len(self.tasks)

    def __iter__(self):
        return iter(self.tasks)

    def names(self) -> list[str]:
        return [t.name for t in self.tasks]

    def add(self, task: Task) -> None:
        """Append ``task`` (a name already in the library is an error)."""
        if task.name in self.names():
            raise ConfigError(f"task name {task.name!r}: already in the library")
        self.tasks.append(task)

    def replace(self, index: int, task: Task) -> None:
        self.tasks[index] = task

    def unique_name(self, wanted: str) -> str:
        """``wanted`` (made a valid file name), or with ``-2``, ``-3`` ... if it is taken."""
        base = re.sub(r"[^A-Za-z0-9_.-]", "-", wanted or "task").lstrip("_.-")[:56] or "task"
        name, k = base, 2
        while name in self.names():
            name, k = f"{base}-{k}", k + 1
        return name

    def digest(self) -> str:
        """sha256 (hex) of the tasks' names and files, in order: what a run was given."""
        h = hashlib.sha256()
        for task in self.tasks:
            h.update(task.name.encode() + b"\0" + task.digest().encode())
        return h.hexdigest()

    def save(self, folder: str | Path) -> Path:
        """Write every task, then the manifest, into ``folder`` (created); then remove the
        task files the manifest no longer lists (module docstring)."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        entries = [t.save(folder) for t in self.tasks]
        manifest = {"format": TASK_FORMAT, "tasks": entries}
        _write_atomic(folder / MANIFEST,
                      (json.dumps(manifest, indent=2) + "\n").encode())
        kept = {f for e in entries for f in e["files"]}
        for path in folder.iterdir():
            if _TASK_FILE.match(path.name) and path.name not in kept:
                path.unlink()
        return folder

    @classmethod
    def load(cls, folder: str | Path) -> "TaskLibrary":
        """The library in ``folder`` as its manifest lists it (empty without one)."""
        folder = Path(folder)
        manifest_file = folder / MANIFEST
        if not manifest_file.exists():
            if folder.exists() and not folder.is_dir():
                raise ConfigError(f"tasks = {str(folder)!r}: expected a folder")
            return cls()
        try:
            manifest = json.loads(manifest_file.read_text())
        except ValueError as e:
            raise ConfigError(f"{manifest_file}: {e}") from None
        if not isinstance(manifest, dict) or manifest.get("format") != TASK_FORMAT:
            found = manifest.get("format") if isinstance(manifest, dict) else manifest
            raise ConfigError(f"{manifest_file}: format = {found!r}: expected a mapping with "
                              f"format {TASK_FORMAT}")
        entries = manifest.get("tasks", [])
        if not isinstance(entries, list):
            raise ConfigError(f"{manifest_file}: tasks = {entries!r}: expected a list")
        return cls(Task.load(folder, entry) for entry in entries)


def check_compatible(library: TaskLibrary, config: DMPConfig, where: str = "tasks") -> None:
    """Raise :class:`ConfigError` naming the task when a stored task's weights do not mean,
    to a DMP of ``config``, what they meant to the one that learned them: another number of
    kernels, or (recorded in its metadata ``dmp``) other gains or kernel widths."""
    for task in library:
        if task.num_kernels != config.num_kernels or task.cycle.shape[0] != CYCLE_SAMPLES:
            raise ConfigError(
                f"{where}: task {task.name!r} has {task.num_kernels} kernels and a cycle of "
                f"{task.cycle.shape[0]} phases: expected controller.dmp.num_kernels = "
                f"{config.num_kernels} and {CYCLE_SAMPLES}")
        taught = task.metadata.get("dmp") or {}
        for key, value in taught.items():
            if hasattr(config, key) and getattr(config, key) != value:
                raise ConfigError(
                    f"{where}: task {task.name!r} was learned with dmp.{key} = {value!r}; "
                    f"the controller has {getattr(config, key)!r} (its weights would be "
                    "another motion)")


def dmp_metadata(config: DMPConfig) -> dict:
    """What a task records of the DMP that learned it (:func:`check_compatible`)."""
    return {k: getattr(config, k) for k in ("alpha", "beta", "alpha_z", "beta_z",
                                            "num_kernels", "kernel_width_factor")}


def learned_cycle(weights: np.ndarray, goal: np.ndarray, config: DMPConfig,
                  samples: int = CYCLE_SAMPLES, steps_per_sample: int = 32,
                  warmup_cycles: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The limit cycle of the periodic DMP with ``weights`` (6, N) and goal ``g`` (7,):
    ``eq:singledmp`` + ``eq:quaterniondmp`` integrated in the phase (``h = dphi``, which is
    ``Omega dt``: the cycle does not depend on the period) from ``y = g`` at rest for
    ``warmup_cycles`` periods (the transient decays as ``exp(-alpha phi / 2)``: ~1e-30 after
    one), then sampled at ``phi_k = 2 pi k / samples``. Returns positions (M, 3) [m] and
    quaternions (M, 4) (w, x, y, z), base frame."""
    weights = np.asarray(weights, dtype=float)
    n = weights.shape[1]
    centers = _TWO_PI * np.arange(n) / n
    widths = np.full(n, config.kernel_width_factor * n)
    alpha = np.array([config.alpha] * 3 + [config.alpha_z] * 3)
    alpha_beta = alpha * np.array([config.beta] * 3 + [config.beta_z] * 3)
    g_p, g_q = np.array(goal[:3], float), pm.quat_normalize(np.array(goal[3:7], float))
    y, q, z_eta = g_p.copy(), g_q.copy(), np.zeros(6)
    product = np.array([1.0, 0.0, 0.0, 0.0])
    h = _TWO_PI / (samples * steps_per_sample)
    positions, quaternions = np.empty((samples, 3)), np.empty((samples, 4))
    phi = 0.0
    for k in range(warmup_cycles * samples * steps_per_sample + samples * steps_per_sample):
        sample = k - warmup_cycles * samples * steps_per_sample
        if sample >= 0 and sample % steps_per_sample == 0:
            positions[sample // steps_per_sample] = y
            quaternions[sample // steps_per_sample] = q
        f = forcing_term(weights, periodic_kernels(phi, centers, widths))
        dmp_integrate(y, q, z_eta, f, g_p, g_q, h, alpha, alpha_beta, goal_product=product)
        phi = math.fmod(phi + h, _TWO_PI)
    return positions, quaternions


def tool_axis_of(quaternions: np.ndarray) -> np.ndarray:
    """The mean TCP z axis (3,), unit, of quaternions (M, 4) (w, x, y, z)."""
    axes = np.array([pm.quat_to_rotation(q)[:, 2] for q in quaternions])
    mean = axes.mean(axis=0)
    return mean / np.linalg.norm(mean)
