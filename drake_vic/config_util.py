"""Typed configuration helpers: YAML loading with Drake's ``yaml_load_typed`` and checks.

Every module's configuration is a dataclass whose defaults are the paper's values. A
dataclass that can be checked defines ``validate(self) -> None`` raising
:class:`ConfigError` (a ``ValueError``) that names the field, the value and what is
allowed. :func:`load_config` loads YAML into such a dataclass and validates it, adding
the file name to any error.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple, Sequence, TypeVar

T = TypeVar("T")

__all__ = [
    "ConfigError",
    "load_config",
    "validate_config",
    "require_finite",
    "require_positive",
    "require_nonnegative",
    "require_in_range",
    "require_length",
    "require_elementwise_le",
    "CheckedRange",
    "recording_ranges",
]


class ConfigError(ValueError):
    """A configuration value outside what is allowed; the message names the field."""


class CheckedRange(NamedTuple):
    """The interval one ``require_*`` call allowed for the field ``name``."""

    name: str
    low: float
    high: float
    low_open: bool = False
    high_open: bool = False


_recorded: contextvars.ContextVar[list[CheckedRange] | None] = contextvars.ContextVar(
    "drake_vic_recorded_ranges", default=None)


@contextlib.contextmanager
def recording_ranges() -> Iterator[list[CheckedRange]]:
    """Collect the interval of every ``require_positive``, ``require_nonnegative`` and
    ``require_in_range`` call made inside the block (a sweep reads a field's allowed range
    from its own validation this way, so the two cannot disagree)."""
    records: list[CheckedRange] = []
    token = _recorded.set(records)
    try:
        yield records
    finally:
        _recorded.reset(token)


def _record(name: str, low: float, high: float, low_open: bool = False,
            high_open: bool = False) -> None:
    records = _recorded.get()
    if records is not None:
        records.append(CheckedRange(name, float(low), float(high), low_open, high_open))


def _where(name: str, source: str | None) -> str:
    return f"{source}: {name}" if source else name


def require_finite(name: str, value: Any) -> None:
    values = value if isinstance(value, (list, tuple)) else [value]
    for v in values:
        if not isinstance(v, (int, float)) or not math.isfinite(float(v)):
            raise ConfigError(f"{name} = {value!r}: expected finite number(s)")


def require_positive(name: str, value: Any) -> None:
    """``value`` (a number or a list of numbers) must be > 0."""
    _record(name, 0.0, math.inf, low_open=True)
    require_finite(name, value)
    values = value if isinstance(value, (list, tuple)) else [value]
    if any(float(v) <= 0.0 for v in values):
        raise ConfigError(f"{name} = {value!r}: expected > 0")


def require_nonnegative(name: str, value: Any) -> None:
    """``value`` (a number or a list of numbers) must be >= 0."""
    _record(name, 0.0, math.inf)
    require_finite(name, value)
    values = value if isinstance(value, (list, tuple)) else [value]
    if any(float(v) < 0.0 for v in values):
        raise ConfigError(f"{name} = {value!r}: expected >= 0")


def require_in_range(
    name: str,
    value: Any,
    low: float,
    high: float,
    *,
    low_open: bool = False,
    high_open: bool = False,
) -> None:
    """``value`` must lie in the interval given; brackets in the message show openness."""
    _record(name, low, high, low_open, high_open)
    require_finite(name, value)
    values = value if isinstance(value, (list, tuple)) else [value]
    for v in values:
        v = float(v)
        ok_low = v > low if low_open else v >= low
        ok_high = v < high if high_open else v <= high
        if not (ok_low and ok_high):
            lb = "(" if low_open else "["
            hb = ")" if high_open else "]"
            raise ConfigError(f"{name} = {value!r}: expected in {lb}{low}, {high}{hb}")


def require_length(name: str, value: Sequence, n: int) -> None:
    if len(value) != n:
        raise ConfigError(f"{name}: expected {n} elements, got {len(value)}")


def require_elementwise_le(name_low: str, low: Sequence, name_high: str, high: Sequence) -> None:
    """``low[i] <= high[i]`` for every i (e.g. ``K_min <= K_max``)."""
    for i, (a, b) in enumerate(zip(low, high)):
        if float(a) > float(b):
            raise ConfigError(
                f"{name_low}[{i}] = {a} > {name_high}[{i}] = {b}: expected {name_low} <= {name_high}"
            )


def validate_config(config: Any, source: str | None = None) -> None:
    """Call ``config.validate()`` (and that of nested dataclasses without one)."""
    try:
        if hasattr(config, "validate"):
            config.validate()
        elif dataclasses.is_dataclass(config):
            for f in dataclasses.fields(config):
                sub = getattr(config, f.name)
                if dataclasses.is_dataclass(sub):
                    validate_config(sub)
    except ConfigError as e:
        if source:
            raise ConfigError(f"{source}: {e}") from None
        raise


def load_config(schema: type[T], filename: str | Path | None = None, *, data: str | None = None,
                child_name: str | None = None) -> T:
    """Load YAML (a file or a string) into the dataclass ``schema`` and validate it.

    Unknown fields, wrong types and missing files raise :class:`ConfigError` naming the
    file; values out of range raise it naming the file and the field.
    """
    from pydrake.common.yaml import yaml_load_typed

    source = str(filename) if filename is not None else "<string>"
    if filename is not None:
        path = Path(filename)
        if not path.is_file():
            raise ConfigError(f"{source}: no such configuration file")
        data = path.read_text()
    if data is None:
        raise ConfigError("load_config: give a filename or data")
    resolve_field_types(schema)
    try:
        kwargs = {"child_name": child_name} if child_name else {}
        config = yaml_load_typed(schema=schema, data=data, **kwargs)
    except (RuntimeError, ValueError, TypeError, AssertionError) as e:
        raise ConfigError(f"{source}: {e or 'a field has the wrong type'}") from None
    validate_config(config, source)
    return config


def resolve_field_types(cls: type) -> type:
    """Replace string annotations (``from __future__ import annotations``) of a dataclass
    and of the dataclasses it nests by the real types, which ``yaml_load_typed`` needs."""
    import typing

    if not dataclasses.is_dataclass(cls) or getattr(cls, "_drake_vic_types_resolved", False):
        return cls
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        f.type = hints.get(f.name, f.type)
        for sub in typing.get_args(f.type) or (f.type,):
            if isinstance(sub, type) and dataclasses.is_dataclass(sub):
                resolve_field_types(sub)
    cls._drake_vic_types_resolved = True
    return cls
