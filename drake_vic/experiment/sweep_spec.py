"""Sweep specs: a base scenario, and the parameters to draw for each run.

A spec is YAML, loaded with Drake's ``yaml_load_typed`` into :class:`SweepSpec`::

    name: robustness
    base: edge                 # a shipped scenario name, or a scenario file (relative to the spec)
    profile: default           # optional: overrides the base's profile
    seed: 7                    # with the run id, fixes every draw of the run
    samples: 200               # random draws; each is crossed with every grid cell
    duration: 3.0              # optional: cut every run to its first 3 s
    scenario:                  # optional: fixed changes to the base (Scenario fields; lists replace)
      pushes: [{after_demonstration: 0, start: 5.0}]
    parameters:                # applied in this order, so a later path refines an earlier one
      - {path: station.friction, distribution: "uniform(0.1, 0.5)"}
      - {path: controller.tank.K_am[2], distribution: "grid([400.0, 600.0])"}

Paths name a field of :class:`~drake_vic.experiment.scenario.Scenario` with dots and list
indices (``demonstrations[0].period``, ``station.friction``, ``controller.tank.K_am[2]``).
A path to a dataclass (``demonstrations[0]``) takes a mapping whose entries override its
fields. The path ``profile`` reloads the base with that controller profile. A recording
named in a ``choice``/``grid`` is relative to the spec file's folder (as in a scenario file).

A parameter with ``when: "PATH == VALUE"`` (or ``!=``) applies only to the samples whose scenario holds
VALUE at PATH when its turn comes (after the parameters before it), so a range can depend on
a drawn shape::

      - {path: "demonstrations[0]", distribution: "choice([{shape: line}, {shape: circle}])"}
      - {path: "demonstrations[0].size[0]", when: "demonstrations[0].shape == line",
         distribution: "uniform(0.03, 0.25)"}      # a line's length
      - {path: "demonstrations[0].size[0]", when: "demonstrations[0].shape == circle",
         distribution: "uniform(0.015, 0.06)"}     # a circle's radius

(random distributions only; a path may then be given once per condition; the draw is
seeded by the path and the condition, and is made for every sample, so adding a condition
does not change the other parameters' draws).

Distributions: ``uniform(a, b)``, ``loguniform(a, b)``, ``normal(mu, sigma)`` (clipped to
the field's allowed range), ``choice([...])`` and ``grid([...])``. A field's allowed range is
read from the scenario's own validation (:func:`drake_vic.config_util.recording_ranges`);
the bounds of ``uniform``/``loguniform``, the mean of ``normal`` and the numbers of
``choice``/``grid`` must lie in it. A sample that fails the scenario's validation for any
other reason (a path off its surface, ``K_am > K_max``) is not redrawn: its run is recorded
as rejected with the validation's message.

Runs: ``samples x (product of the grid sizes)`` runs, numbered ``run_id = sample *
n_cells + cell`` with the last grid varying fastest, so every grid cell sees the same random
draws (a paired comparison). A random parameter's draw depends only on the spec seed, the
sample index and its path (``numpy.random.SeedSequence([seed, sample, crc32(path)])``, with
a condition ``crc32("PATH when CONDITION")``); the
run's ``seed`` (also its ``station.seed``, the F/T noise seed) on the spec seed and the
sample. So :meth:`Sweep.sample` rebuilds any run from the spec and its id alone.
"""

# No ``from __future__ import annotations``: yaml_load_typed needs real field types.

import copy
import dataclasses
import difflib
import inspect
import math
import re
import types
import typing
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_vic.config_util import ConfigError, check_yaml, recording_ranges
from drake_vic.experiment.scenario import PROFILES, TASKS_IN_RUN, Scenario, load_scenario

__all__ = [
    "Condition",
    "Distribution",
    "Interval",
    "ParameterSpec",
    "Sample",
    "Sweep",
    "SweepSpec",
    "allowed_range",
    "load_sweep",
    "parse_condition",
    "parse_distribution",
    "parse_path",
    "sweep_names",
    "sweeps_dir",
]

DISTRIBUTIONS = ("uniform(a, b)", "loguniform(a, b)", "normal(mu, sigma)", "choice([...])",
                 "grid([...])")


@dataclass
class ParameterSpec:
    """One swept parameter."""

    path: str = ""  # dotted path into the scenario, e.g. demonstrations[0].period
    distribution: str = ""  # one of DISTRIBUTIONS, e.g. "uniform(3.0, 6.0)"
    # optional condition "PATH == VALUE" or "PATH != VALUE" (VALUE a YAML scalar), e.g.
    # "demonstrations[0].shape == circle": drawn for every sample, applied only to those
    # whose scenario has that value there when this parameter's turn comes (random
    # distributions only)
    when: str = ""


@dataclass
class SweepSpec:
    """The typed content of a sweep spec file (the ``scenario:`` overrides apart)."""

    name: str = "custom"
    description: str = ""
    base: str = "edge"  # shipped scenario name or scenario file (relative to the spec file)
    profile: str | None = None  # default | paper; None keeps the base's profile
    seed: int = 0  # with the sample index, fixes every draw
    samples: int = 1  # random draws, each crossed with every grid cell
    duration: float | None = None  # s: cut every run to its first `duration` s (None: whole)
    parameters: list[ParameterSpec] = field(default_factory=list)


# ------------------------------------------------------------------------------------
# dotted paths
# ------------------------------------------------------------------------------------

_PATH = re.compile(r"[A-Za-z_]\w*(?:\.[A-Za-z_]\w*|\[\d+\])*")
_TOKEN = re.compile(r"\.?([A-Za-z_]\w*)|\[(\d+)\]")


def parse_path(path: str) -> list[str | int]:
    """``"controller.tank.K_am[2]"`` -> ``["controller", "tank", "K_am", 2]``."""
    if not isinstance(path, str) or not _PATH.fullmatch(path):
        raise ConfigError(f"path = {path!r}: expected field names joined by '.' with list "
                          "indices in brackets, e.g. demonstrations[0].period")
    return [m.group(1) if m.group(1) else int(m.group(2)) for m in _TOKEN.finditer(path)]


def format_path(tokens: list[str | int]) -> str:
    out = ""
    for t in tokens:
        out += f"[{t}]" if isinstance(t, int) else (f".{t}" if out else t)
    return out


def _is_optional(tp) -> bool:
    return (typing.get_origin(tp) in (typing.Union, types.UnionType)
            and type(None) in typing.get_args(tp))


def _strip_optional(tp):
    if _is_optional(tp):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


def _type_name(tp) -> str:
    tp = _strip_optional(tp)
    return getattr(tp, "__name__", None) or str(tp)


@dataclass
class _Leaf:
    parent: object  # a dataclass instance or a list
    key: str | int
    type: object
    owners: list[tuple[object, int]]  # (dataclass instance, index of its first token) root first

    @property
    def value(self):
        return self.parent[self.key] if isinstance(self.key, int) else getattr(self.parent,
                                                                                self.key)

    def set(self, value) -> None:
        if isinstance(self.key, int):
            self.parent[self.key] = value
        else:
            setattr(self.parent, self.key, value)


def resolve(scenario: Scenario, tokens: list[str | int]) -> _Leaf:
    """The field a path names in ``scenario``; ConfigError naming the first wrong token."""
    obj, tp = scenario, Scenario
    owners: list[tuple[object, int]] = []
    parent, key = None, None
    for i, tok in enumerate(tokens):
        where = format_path(tokens[:i + 1])
        if isinstance(tok, str):
            if not dataclasses.is_dataclass(obj) or isinstance(obj, type):
                raise ConfigError(f"{where}: {format_path(tokens[:i])} is a "
                                  f"{_type_name(tp)}, it has no fields")
            owners.append((obj, i))
            fields = {f.name: f for f in dataclasses.fields(obj)}
            if tok not in fields:
                near = difflib.get_close_matches(tok, fields, n=3)
                hint = f" (did you mean {', '.join(near)}?)" if near else (
                    f" (fields: {', '.join(fields)})")
                raise ConfigError(f"{where}: {type(obj).__name__} has no field {tok!r}{hint}")
            parent, key = obj, tok
            tp = fields[tok].type
            obj = getattr(obj, tok)
        else:
            if not isinstance(obj, list):
                raise ConfigError(f"{where}: {format_path(tokens[:i])} is a "
                                  f"{_type_name(tp)}, not a list")
            if not tok < len(obj):
                raise ConfigError(f"{where}: index {tok} out of range, "
                                  f"{format_path(tokens[:i])} has {len(obj)} element(s)")
            parent, key = obj, tok
            args = typing.get_args(_strip_optional(tp))
            tp = args[0] if args else object
            obj = obj[tok]
    return _Leaf(parent, key, tp, owners)


# ------------------------------------------------------------------------------------
# allowed ranges, read from validation
# ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Interval:
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False

    def __contains__(self, x: float) -> bool:
        x = float(x)
        return ((x > self.low if self.low_open else x >= self.low)
                and (x < self.high if self.high_open else x <= self.high))

    def clip(self, x: float) -> float:
        x = min(max(float(x), self.low), self.high)
        if self.low_open and x <= self.low:
            x = math.nextafter(self.low, math.inf)
        if self.high_open and x >= self.high:
            x = math.nextafter(self.high, -math.inf)
        return x

    def intersect(self, low, high, low_open, high_open) -> "Interval":
        lo, lo_open = (low, low_open) if low > self.low else (
            (self.low, self.low_open or low_open) if low == self.low else (self.low,
                                                                            self.low_open))
        hi, hi_open = (high, high_open) if high < self.high else (
            (self.high, self.high_open or high_open) if high == self.high else (
                self.high, self.high_open))
        return Interval(lo, hi, lo_open, hi_open)

    def __str__(self) -> str:
        return (f"{'(' if self.low_open or self.low == -math.inf else '['}{self.low:g}, "
                f"{self.high:g}{')' if self.high_open or self.high == math.inf else ']'}")


def _validate(obj, where: str) -> None:
    params = [p for p in inspect.signature(obj.validate).parameters.values()
              if p.default is inspect.Parameter.empty]
    obj.validate(where) if params else obj.validate()


def allowed_range(scenario: Scenario, tokens: list[str | int]) -> Interval:
    """The interval the scenario's validation allows for the field at ``tokens`` (for a list
    element, the one allowed for each element of its list): the ``require_*`` checks of the
    nearest owner whose ``validate`` checks the field, named either relative to that owner
    (``friction`` in ``StationConfig.validate``) or by the whole path
    (``demonstrations[0].period``). Unbounded when no check names it."""
    field_tokens = list(tokens)
    while field_tokens and isinstance(field_tokens[-1], int):
        field_tokens.pop()  # K_am[2] is checked as K_am
    leaf = resolve(scenario, field_tokens)
    absolute = format_path(field_tokens)
    for owner, first in reversed(leaf.owners):
        if not callable(getattr(owner, "validate", None)):
            continue
        names = {format_path(field_tokens[first:]), absolute}
        with recording_ranges() as records:
            try:
                _validate(owner, format_path(field_tokens[:first]))
            except ConfigError:
                pass  # the checks made before the first failure are what can be read
        matching = [r for r in records if r.name in names]
        if matching:
            interval = Interval()
            for r in matching:
                interval = interval.intersect(r.low, r.high, r.low_open, r.high_open)
            return interval
    return Interval()


# ------------------------------------------------------------------------------------
# values and distributions
# ------------------------------------------------------------------------------------


def coerce(value, tp, where: str, current=None):
    """``value`` (from YAML) as the field type ``tp``; a mapping for a dataclass overrides
    the fields of ``current`` (a copy is returned)."""
    if value is None and _is_optional(tp):
        return None
    tp = _strip_optional(tp)
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        if not isinstance(value, dict):
            raise ConfigError(f"{where} = {value!r}: expected a mapping of {tp.__name__} "
                              "fields")
        out = copy.deepcopy(current) if current is not None else tp()
        fields = {f.name: f for f in dataclasses.fields(tp)}
        for k, v in value.items():
            if k not in fields:
                raise ConfigError(f"{where}.{k}: {tp.__name__} has no field {k!r} "
                                  f"(fields: {', '.join(fields)})")
            setattr(out, k, coerce(v, fields[k].type, f"{where}.{k}", getattr(out, k)))
        return out
    if origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"{where} = {value!r}: expected a list")
        (item,) = typing.get_args(tp) or (object,)
        return [coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value)]
    if tp is float:
        value = _number(value)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where} = {value!r}: expected a number")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not (isinstance(value, int) or (
                isinstance(value, float) and value.is_integer())):
            raise ConfigError(f"{where} = {value!r}: expected an integer")
        return int(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where} = {value!r}: expected true or false")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where} = {value!r}: expected a string")
        return value
    return value


@dataclass
class Distribution:
    """A parsed distribution: ``kind`` and its arguments (``values`` for choice/grid)."""

    kind: str  # uniform | loguniform | normal | choice | grid
    args: tuple = ()
    values: list = field(default_factory=list)

    @property
    def random(self) -> bool:
        return self.kind != "grid"

    def draw(self, rng: np.random.Generator, interval: Interval):
        if self.kind == "uniform":
            return float(rng.uniform(*self.args))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(self.args[0]), math.log(self.args[1]))))
        if self.kind == "normal":
            return interval.clip(float(rng.normal(*self.args)))
        if self.kind == "choice":
            return copy.deepcopy(self.values[int(rng.integers(len(self.values)))])
        raise ValueError(f"{self.kind} is not drawn")


_FLOAT = re.compile(r"[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _number(v):
    """YAML 1.1 (PyYAML) reads ``1.5e3`` as a string; a number is meant."""
    return float(v) if isinstance(v, str) and _FLOAT.fullmatch(v.strip()) else v


_CALL = re.compile(r"\s*(\w+)\s*\((.*)\)\s*", re.DOTALL)


def parse_distribution(text: str) -> Distribution:
    """``"uniform(0.1, 0.5)"`` -> ``Distribution("uniform", (0.1, 0.5))``; the arguments
    are YAML flow values (``choice([line, circle])``, ``choice([{shape: line}, ...])``)."""
    import yaml

    m = _CALL.fullmatch(text or "")
    if not m:
        raise ConfigError(f"{text!r}: expected one of {', '.join(DISTRIBUTIONS)}")
    kind, inner = m.group(1), m.group(2)
    kinds = [d.split("(")[0] for d in DISTRIBUTIONS]
    if kind not in kinds:
        raise ConfigError(f"{text!r}: unknown distribution {kind!r}, expected one of "
                          f"{', '.join(DISTRIBUTIONS)}")
    try:
        args = yaml.safe_load(f"[{inner}]")
    except yaml.YAMLError as e:
        raise ConfigError(f"{text!r}: arguments are not valid YAML ({str(e).splitlines()[0]})"
                          ) from None
    if kind in ("choice", "grid"):
        if len(args) != 1 or not isinstance(args[0], list) or not args[0]:
            raise ConfigError(f"{text!r}: expected {kind}([v1, v2, ...]) with a non-empty list")
        return Distribution(kind, values=args[0])
    args = [_number(a) for a in args]
    if len(args) != 2 or not all(isinstance(a, (int, float)) and not isinstance(a, bool)
                                 and math.isfinite(a) for a in args):
        raise ConfigError(f"{text!r}: expected {kind} with 2 finite numbers")
    a, b = float(args[0]), float(args[1])
    if kind == "normal" and not b > 0:
        raise ConfigError(f"{text!r}: expected sigma > 0")
    if kind in ("uniform", "loguniform") and not a < b:
        raise ConfigError(f"{text!r}: expected a < b")
    if kind == "loguniform" and not a > 0:
        raise ConfigError(f"{text!r}: expected 0 < a < b")
    return Distribution(kind, (a, b))


# ------------------------------------------------------------------------------------
# the loaded sweep
# ------------------------------------------------------------------------------------


@dataclass
class Parameter:
    path: str
    tokens: list
    distribution: Distribution
    type: object
    interval: Interval
    when: "Condition | None" = None  # applied only where it holds (ParameterSpec.when)

    @property
    def key(self) -> str:
        """What the draw is seeded by: the path (and the condition, if any)."""
        return self.path if self.when is None else f"{self.path} when {self.when.text}"

    def columns(self, scenario: Scenario) -> dict:
        """Row columns: the value the run used at this path, read back from its scenario
        (after clipping, and after later paths refined it); a mapping for a dataclass path
        gives one column per entry (``demonstrations[0].shape``, ...)."""
        if self.path == "profile":
            return {"profile": scenario.profile}
        values = self.distribution.values
        keys = sorted({k for v in values if isinstance(v, dict) for k in v})
        if not keys:
            return {self.path: copy.deepcopy(resolve(scenario, self.tokens).value)}
        return {f"{self.path}.{k}": copy.deepcopy(resolve(scenario, self.tokens + [k]).value)
                for k in keys}


@dataclass(frozen=True)
class Condition:
    """``PATH == VALUE`` (or ``!=``) of :attr:`ParameterSpec.when`."""

    text: str
    tokens: tuple
    value: object
    equal: bool = True  # "==" (or "!=")

    def holds(self, scenario: Scenario) -> bool:
        try:
            value = resolve(scenario, list(self.tokens)).value
        except ConfigError:  # (the path missing after an earlier mapping)
            return False
        return (value == self.value) == self.equal


def parse_condition(text: str) -> Condition:
    """``"demonstrations[0].shape == circle"`` (or ``!=``) -> a :class:`Condition` (VALUE as
    YAML reads it: ``0.5`` a number, ``circle`` a string)."""
    import yaml

    m = re.fullmatch(r"\s*([^\s=!]+)\s*(==|!=)\s*(.*?)\s*", text)
    if not m or not m.group(3):
        raise ConfigError(f"{text!r}: expected PATH == VALUE or PATH != VALUE, e.g. "
                          "demonstrations[0].shape == circle")
    tokens = parse_path(m.group(1))
    try:
        value = yaml.safe_load(m.group(3))
    except yaml.YAMLError:
        value = None
    if isinstance(value, (dict, list)) or value is None:
        raise ConfigError(f"{text!r}: the value {m.group(3)!r} is not a YAML scalar")
    return Condition(text.strip(), tuple(tokens), value, m.group(2) == "==")


@dataclass
class Sample:
    """One run of a sweep: its id, the draw it belongs to, and its scenario."""

    run_id: int
    sample: int
    seed: int
    values: dict  # path -> value (as in the spec: a mapping for a dataclass path)
    scenario: Scenario
    rejected: str = ""  # the validation's message when the scenario is invalid

    def columns(self, sweep: "Sweep") -> dict:
        """``{column: value}`` of every swept parameter, as the run used it."""
        out = {}
        for p in sweep.parameters:
            try:
                out.update(p.columns(self.scenario))
            except ConfigError:  # not in this run's scenario (it is rejected, see above)
                out[p.path] = None
        return out


@dataclass
class Sweep:
    """A loaded spec: its bases (one per profile used), parameters, and the run count."""

    spec: SweepSpec
    source: str
    bases: dict  # profile -> Scenario (base + the spec's scenario overrides)
    parameters: list[Parameter]
    overrides_yaml: str = ""

    @property
    def grid(self) -> list[Parameter]:
        return [p for p in self.parameters if p.distribution.kind == "grid"]

    @property
    def n_cells(self) -> int:
        return int(np.prod([len(p.distribution.values) for p in self.grid], dtype=int))

    @property
    def n_runs(self) -> int:
        return self.spec.samples * self.n_cells

    def run_ids(self) -> range:
        return range(self.n_runs)

    @property
    def default_profile(self) -> str:
        return next(iter(self.bases))

    def sample(self, run_id: int) -> Sample:
        """The run ``run_id``'s draw and scenario, rebuilt from the spec alone."""
        if not 0 <= run_id < self.n_runs:
            raise ConfigError(f"run id {run_id}: expected in [0, {self.n_runs - 1}]")
        sample, cell = divmod(run_id, self.n_cells)
        grid_values = {}
        for p in reversed(self.grid):  # the last grid varies fastest
            cell, k = divmod(cell, len(p.distribution.values))
            grid_values[p.path] = p.distribution.values[k]
        seed = int(np.random.SeedSequence([self.spec.seed, sample]).generate_state(1)[0] >> 1)
        drawn = []  # every parameter's value, in order (a conditioned one's too)
        for p in self.parameters:
            if p.distribution.random:
                rng = np.random.default_rng(np.random.SeedSequence(
                    [self.spec.seed, sample, zlib.crc32(p.key.encode())]))
                v = p.distribution.draw(rng, p.interval)
                if p.type is int and isinstance(v, float):
                    v = int(round(v))
                drawn.append(v)
            else:
                drawn.append(copy.deepcopy(grid_values[p.path]))
        values = {p.path: v for p, v in zip(self.parameters, drawn) if p.when is None}
        profile = values.get("profile", self.default_profile)
        scenario = copy.deepcopy(self.bases[profile])
        scenario.station.seed = seed
        rejected = ""
        try:
            for p, v in zip(self.parameters, drawn):
                if p.path == "profile":
                    continue
                if p.when is not None:
                    if not p.when.holds(scenario):
                        continue
                    values[p.path] = v
                # (a path may be missing after an earlier mapping, e.g. size[1] of a line)
                leaf = resolve(scenario, p.tokens)
                leaf.set(coerce(v, leaf.type, p.path, leaf.value))
            scenario.validate()
        except ConfigError as e:
            rejected = str(e)
        return Sample(run_id, sample, seed, values, scenario, rejected)


def sweeps_dir() -> Path:
    return Path(__file__).resolve().parent / "sweeps"


def sweep_names() -> list[str]:
    return sorted(p.stem for p in sweeps_dir().glob("*.yaml"))


def _spec_path(name_or_file) -> Path:
    path = Path(name_or_file)
    if not path.suffix and not path.exists():
        path = sweeps_dir() / f"{name_or_file}.yaml"
        if not path.is_file():
            raise ConfigError(f"sweep {name_or_file!r}: not a file and not a shipped sweep spec "
                              f"(shipped: {', '.join(sweep_names())})")
    if not path.is_file():
        raise ConfigError(f"{path}: no such sweep spec file")
    return path


def _values_before(base: Scenario, parameters: list, tokens: list):
    """The values the field at ``tokens`` can have when a parameter after ``parameters``
    comes: the base's and those the earlier ``choice``/``grid`` parameters set there (their
    values, or an entry of their mappings); ``None`` when a number drawn sets it (any
    value)."""
    values = [resolve(base, tokens).value]
    for q in parameters:
        n = len(q.tokens)
        if q.tokens == tokens:
            if q.distribution.kind not in ("choice", "grid"):
                return None
            values += list(q.distribution.values)
        elif q.tokens == tokens[:n] and len(tokens) == n + 1 and isinstance(tokens[n], str):
            values += [v[tokens[n]] for v in q.distribution.values
                       if isinstance(v, dict) and tokens[n] in v]
    return values


def _resolve_recordings(dist: Distribution, tokens: list, folder: Path) -> None:
    """A recording named in a ``choice``/``grid`` (a mapping's ``recording``, or the values of
    a path ending in ``recording``) is relative to the spec file's folder, as in a
    scenario file: made absolute here, in place."""
    def absolute(v):
        return v if not v or Path(v).is_absolute() else str((folder / v).resolve())

    for i, v in enumerate(dist.values):
        if isinstance(v, dict) and isinstance(v.get("recording"), str):
            v["recording"] = absolute(v["recording"])
        elif tokens and tokens[-1] == "recording" and isinstance(v, str):
            dist.values[i] = absolute(v)


def _check_keys(raw: dict, allowed, where: str) -> None:
    for k in raw:
        if k not in allowed:
            near = difflib.get_close_matches(str(k), allowed, n=1)
            hint = f" (did you mean {near[0]}?)" if near else f" (expected: {', '.join(allowed)})"
            raise ConfigError(f"{where}{k}: unknown field{hint}")


def _spec_error(source: str, msg: str) -> ConfigError:
    """A :class:`ConfigError` whose one line starts with the spec file."""
    return ConfigError(f"{source}: {msg}")


def _read_spec_yaml(path: Path) -> tuple[str, dict]:
    """The spec's text (its scenario overrides checked by line) and its mapping of known keys."""
    import yaml

    source = str(path)
    try:
        text = path.read_text()
        # the scenario overrides' fields, types and shapes, by line (a bare size read as [size])
        text = check_yaml(Scenario, text, source, child_name="scenario", path="scenario")
        raw = yaml.safe_load(text) or {}
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as e:
        raise ConfigError(f"{source}: cannot read the sweep spec: "
                          f"{' '.join(line.strip() for line in str(e).splitlines())}"
                          ) from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{source}: expected a mapping of sweep spec fields at the top level")
    spec_fields = [f.name for f in dataclasses.fields(SweepSpec)]
    try:
        _check_keys(raw, spec_fields + ["scenario"], "")
        for i, p in enumerate(raw.get("parameters") or []):
            if not isinstance(p, dict):
                raise ConfigError(f"parameters[{i}] = {p!r}: expected a mapping with path and "
                                  "distribution")
            _check_keys(p, ["path", "distribution", "when"], f"parameters[{i}].")
    except ConfigError as e:
        raise ConfigError(f"{source}: {e}") from None
    return text, raw


def _typed_spec(text: str, source: str, samples: int | None,
                duration: float | None) -> SweepSpec:
    """The spec as a :class:`SweepSpec`, checked, ``samples`` and ``duration`` overriding."""
    from pydrake.common.yaml import yaml_load_typed

    try:
        spec = yaml_load_typed(schema=SweepSpec, data=text, allow_yaml_with_no_schema=True)
    except (RuntimeError, ValueError, TypeError, AssertionError) as e:
        raise ConfigError(f"{source}: {e or 'a field has the wrong type'}") from None
    if samples is not None:
        spec.samples = samples
    if duration is not None:
        spec.duration = duration
    if not (isinstance(spec.samples, int) and spec.samples >= 1):
        raise _spec_error(source, f"samples = {spec.samples!r}: expected an integer >= 1")
    if not (isinstance(spec.seed, int) and spec.seed >= 0):
        raise _spec_error(source, f"seed = {spec.seed!r}: expected an integer >= 0")
    if spec.duration is not None and not (math.isfinite(spec.duration) and spec.duration > 0):
        raise _spec_error(source, f"duration = {spec.duration!r}: expected > 0 (s) or null")
    if spec.profile is not None and spec.profile not in PROFILES:
        raise _spec_error(source, f"profile = {spec.profile!r}: expected one of {PROFILES}")
    return spec


def _overrides_yaml(raw: dict, source: str) -> str:
    """The spec's ``scenario:`` overrides as YAML under a ``scenario`` key ("" for none)."""
    import yaml

    overrides = raw.get("scenario")
    if overrides is not None and not isinstance(overrides, dict):
        raise _spec_error(source, f"scenario = {overrides!r}: expected a mapping of Scenario "
                          "fields")
    return yaml.safe_dump({"scenario": overrides}) if overrides else ""


def _load_base(spec: SweepSpec, base: str, overrides_yaml: str, profile: str | None,
               source: str) -> Scenario:
    """The base in ``profile`` (``None``: its own) with the spec's overrides, validated."""
    from pydrake.common.yaml import yaml_load_typed

    try:
        scenario = load_scenario(base, profile=profile)
    except ConfigError as e:
        raise _spec_error(source, f"base = {spec.base!r}: {e}")
    if overrides_yaml:
        try:
            scenario = yaml_load_typed(schema=Scenario, data=overrides_yaml,
                                       child_name="scenario", defaults=scenario)
        except (RuntimeError, ValueError, TypeError, AssertionError) as e:
            raise _spec_error(source, f"scenario: {e or 'a field has the wrong type'}")
    if scenario.profile != (profile or scenario.profile):
        scenario = dataclasses.replace(scenario, profile=profile)
    if scenario.tasks not in ("", TASKS_IN_RUN) and not Path(scenario.tasks).is_absolute():
        # a task library the spec names is relative to the spec's folder (read, never written)
        scenario.tasks = str((Path(source).resolve().parent / scenario.tasks).resolve())
    if scenario.tasks not in ("", TASKS_IN_RUN) and not (Path(scenario.tasks)
                                                         / "library.json").is_file():
        raise _spec_error(source, f"tasks = {scenario.tasks!r}: no task library there (a "
                          "sweep reads one; it never makes one)")
    try:
        scenario.validate()
    except ConfigError as e:
        raise _spec_error(source, f"scenario (the base {spec.base!r} with the spec's "
                          f"overrides): {e}")
    return scenario


def _parse_when(where: str, p: ParameterSpec, first: Scenario, parameters: list,
                source: str) -> Condition | None:
    """A parameter's ``when``, its value one the base or an earlier choice/grid puts there."""
    if not p.when:
        return None
    try:
        when = parse_condition(p.when)
        resolve(first, list(when.tokens))
    except ConfigError as e:
        raise _spec_error(source, f"{where}.when = {e}")
    known = _values_before(first, parameters, list(when.tokens))
    if known is not None and when.value not in known:
        raise _spec_error(source, f"{where}.when = {p.when!r}: {when.value!r} is never there "
                          "(the base and the parameters before it give "
                          f"{', '.join(sorted(set(map(repr, known))))})")
    return when


def _check_profile_values(where: str, p: ParameterSpec, dist: Distribution,
                          source: str) -> None:
    """The ``profile`` path takes a ``choice``/``grid`` of the shipped profiles only."""
    if dist.kind not in ("choice", "grid") or any(v not in PROFILES for v in dist.values):
        raise _spec_error(source, f"{where}.distribution = {p.distribution!r}: profile takes "
                          f"choice or grid of {list(PROFILES)}")


def _check_values_allowed(where: str, p: ParameterSpec, dist: Distribution, leaf: _Leaf,
                          interval: Interval, source: str) -> None:
    """A distribution's bounds, mean or values checked against the field's type and range."""
    numeric = _strip_optional(leaf.type) in (float, int)
    if dist.kind in ("uniform", "loguniform", "normal"):
        if not numeric:
            raise _spec_error(source, f"{where}.distribution = {p.distribution!r}: {dist.kind} "
                              f"needs a number, {p.path} is a {_type_name(leaf.type)}")
        ends = dist.args if dist.kind != "normal" else dist.args[:1]
        bad = [a for a in ends if a not in interval]
        if bad:
            what = "mean" if dist.kind == "normal" else "bounds"
            raise _spec_error(source, f"{where}.distribution = {p.distribution!r}: {what} "
                              f"outside what {p.path} allows, {interval}")
        return
    for k, v in enumerate(dist.values):
        try:
            value = coerce(v, leaf.type, f"{p.path}", leaf.value)
        except ConfigError as e:
            raise _spec_error(source, f"{where}.distribution = {dist.kind} value {k}: {e}")
        if numeric and value not in interval:
            raise _spec_error(source, f"{where}.distribution = {p.distribution!r}: {v!r} is "
                              f"outside what {p.path} allows, {interval}")


def _check_parameter(i: int, p: ParameterSpec, first: Scenario, parameters: list, seen: set,
                     folder: Path, source: str) -> Parameter:
    """The ``i``-th parameter checked against the base and the ``parameters`` before it."""
    # (``seen``: the ``(path, when)`` before it, this one's added; a recording it names is
    # made absolute from ``folder``)
    where = f"parameters[{i}]"
    when = _parse_when(where, p, first, parameters, source)
    if (p.path, p.when) in seen:
        raise _spec_error(source, f"{where}.path = {p.path!r}: given twice"
                          + (f" with when {p.when!r}" if p.when else ""))
    seen.add((p.path, p.when))
    try:
        tokens = parse_path(p.path)
    except ConfigError as e:
        raise _spec_error(source, f"{where}.{e}")
    try:
        dist = parse_distribution(p.distribution)
    except ConfigError as e:
        raise _spec_error(source, f"{where}.distribution = {e}")
    if when is not None and not dist.random:
        raise _spec_error(source, f"{where}.when = {p.when!r}: only with a random distribution "
                          "(a grid's cells would be skipped)")
    if when is not None and p.path == "profile":
        raise _spec_error(source, f"{where}.when = {p.when!r}: the profile is not conditioned")
    _resolve_recordings(dist, tokens, folder)
    if p.path == "profile":
        _check_profile_values(where, p, dist, source)
        return Parameter(p.path, tokens, dist, str, Interval())
    try:
        leaf = resolve(first, tokens)
    except ConfigError as e:
        raise _spec_error(source, f"{where}.path = {p.path!r}: {e}")
    interval = allowed_range(first, tokens)
    _check_values_allowed(where, p, dist, leaf, interval, source)
    return Parameter(p.path, tokens, dist, _strip_optional(leaf.type), interval, when)


def load_sweep(name_or_file: str | Path, *, samples: int | None = None,
               duration: float | None = None) -> Sweep:
    """Load a shipped spec by name (``robustness``, ``quick``) or a spec file and check every
    parameter against the base scenario. ``samples`` and ``duration`` override the spec's
    (the draws of the first samples do not depend on how many there are). Errors are
    :class:`ConfigError` with one line naming the file, the field, the value and what is
    allowed."""
    path = _spec_path(name_or_file)
    source = str(path)
    text, raw = _read_spec_yaml(path)
    spec = _typed_spec(text, source, samples, duration)
    base = spec.base
    if Path(base).suffix and not Path(base).is_absolute():
        base = str(path.parent / base)
    overrides_yaml = _overrides_yaml(raw, source)
    first = _load_base(spec, base, overrides_yaml, spec.profile, source)
    bases = {first.profile: first}
    parameters: list[Parameter] = []
    seen = set()
    for i, p in enumerate(spec.parameters):
        parameter = _check_parameter(i, p, first, parameters, seen, path.parent, source)
        if parameter.path == "profile":
            for v in parameter.distribution.values:
                bases.setdefault(v, _load_base(spec, base, overrides_yaml, v, source))
        parameters.append(parameter)
    # the profile from the parameters comes first in the sampled scenario: put it first
    parameters.sort(key=lambda q: q.path != "profile")
    return Sweep(spec, source, bases, parameters, overrides_yaml)
