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
import types
import typing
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
    "check_yaml",
    "one_line",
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
    data = check_yaml(schema, data, source, child_name=child_name)
    try:
        kwargs = {"child_name": child_name} if child_name else {}
        config = yaml_load_typed(schema=schema, data=data, **kwargs)
    except (RuntimeError, ValueError, TypeError, AssertionError) as e:
        raise ConfigError(f"{source}: {one_line(e)}") from None
    validate_config(config, source)
    return config


def resolve_field_types(cls: type) -> type:
    """Replace string annotations (``from __future__ import annotations``) of a dataclass
    and of the dataclasses it nests by the real types, which ``yaml_load_typed`` needs."""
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


# --- Checking a YAML text against a schema before ``yaml_load_typed`` --------------------
#
# Drake's loader reports a wrong type as "could not convert string to float: 'fast'" and a
# misspelt field as "The fields ['perod'] were unknown to the schema", without saying where.
# :func:`check_yaml` walks the YAML's node tree beside the dataclass schema first and raises
# one line naming the file and line, the field's full path (``demonstrations[0].period``),
# the value and what is allowed. What it does not understand (a union without a matching
# tag, a dict, an array) it leaves to Drake's loader.

_BOOL_WORDS = {"true", "false", "yes", "no", "on", "off", "y", "n"}
_FLOAT_WORDS = {".inf", "+.inf", "-.inf", ".nan"}


def _scalar_kind(tp: Any) -> str | None:
    return {float: "a number", int: "an integer", bool: "true or false", str: "a string"}.get(tp)


def _parses_as(tp: Any, text: str) -> bool:
    if tp is str:
        return True
    if tp is bool:
        return text.lower() in _BOOL_WORDS
    if tp is int:
        try:
            int(text, 0)
            return True
        except ValueError:
            return False
    try:  # float
        float(text)
        return True
    except ValueError:
        return text.lower() in _FLOAT_WORDS


def _field_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return None


def _shown(node: Any, text: str) -> str:
    """A node's value as the user wrote it, on one line (at most 40 characters)."""
    written = " ".join(text[node.start_mark.index:node.end_mark.index].split())
    return written if len(written) <= 40 else written[:37] + "..."


class _YamlChecker:
    """One walk of a YAML node tree beside a schema; collects the edits that make a bare
    number a one-element list (fields whose metadata says ``scalar_as_list``)."""

    def __init__(self, source: str, text: str):
        self.source = source
        self.text = text
        self.edits: list[tuple[int, int, str]] = []  # (start, end, replacement) in the text

    def fail(self, node: Any, message: str) -> None:
        line = node.start_mark.line + 1
        raise ConfigError(f"{self.source}:{line}: {message}")

    def check(self, node: Any, tp: Any, path: str, f: dataclasses.Field | None = None) -> None:
        import yaml

        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if origin in (typing.Union, types.UnionType):
            members = [a for a in args if a is not type(None)]
            if isinstance(node, yaml.ScalarNode) and node.tag.endswith(":null") \
                    and len(members) < len(args):
                return  # an Optional given null
            if len(members) == 1:
                return self.check(node, members[0], path, f)
            tagged = [m for m in members if isinstance(m, type)
                      and node.tag == f"!{m.__name__}"]
            if tagged:
                return self.check(node, tagged[0], path, f)
            classes = [m.__name__ for m in members if dataclasses.is_dataclass(m)]
            if classes and node.tag.startswith("!") and not node.tag.startswith("!!"):
                self.fail(node, f"{path}: unknown tag {node.tag}; allowed: "
                          + ", ".join(f"!{c}" for c in classes))
            if classes and len(classes) == len(members) and isinstance(node, yaml.MappingNode):
                return self.check_mapping(node, members[0], path)  # untagged: the first
            return  # other unions: Drake's loader decides
        if dataclasses.is_dataclass(tp):
            return self.check_mapping(node, tp, path)
        if origin is list:
            (item,) = args or (Any,)
            if isinstance(node, yaml.SequenceNode):
                for i, sub in enumerate(node.value):
                    self.check(sub, item, f"{path}[{i}]")
                return
            default = _field_default(f) if f is not None else None
            if isinstance(node, yaml.ScalarNode) and _scalar_kind(item) \
                    and _parses_as(item, node.value) and not node.tag.endswith(":null"):
                if f is not None and f.metadata.get("scalar_as_list"):
                    self.edits.append((node.start_mark.index, node.end_mark.index,
                                       f"[{node.value}]"))
                    return
                self.fail(node, f"{path} = {_shown(node, self.text)}: expected a list of "
                          f"{_scalar_kind(item)[2:]}s in brackets"
                          + (f" (default {default!r})" if default is not None else ""))
            if dataclasses.is_dataclass(item):  # a list of sections: one "- ..." each
                self.fail(node, f"{path} = {_shown(node, self.text)}: expected a list of "
                          f"{item.__name__} mappings, one per '- ' item")
            self.fail(node, f"{path} = {_shown(node, self.text)}: expected a list"
                      + (f" (default {default!r})" if default is not None else ""))
        kind = _scalar_kind(tp)
        if kind is None:
            return  # dict, numpy array, Any: Drake's loader decides
        if not isinstance(node, yaml.ScalarNode) or node.tag.endswith(":null") \
                or not _parses_as(tp, node.value):
            default = _field_default(f) if f is not None else None
            self.fail(node, f"{path} = {_shown(node, self.text)}: expected {kind}"
                      + (f" (default {default!r})" if default is not None else ""))

    def check_mapping(self, node: Any, schema: type, path: str) -> None:
        import difflib

        import yaml

        fields = {f.name: f for f in dataclasses.fields(schema)}
        where = path or "the top level"
        if not isinstance(node, yaml.MappingNode):
            self.fail(node, f"{where} = {_shown(node, self.text)}: expected a mapping of "
                      f"{schema.__name__} fields ({', '.join(fields)})")
        for key, value in node.value:
            name = key.value if isinstance(key, yaml.ScalarNode) else str(key)
            full = f"{path}.{name}" if path else name
            if name not in fields:
                near = difflib.get_close_matches(name, list(fields), n=1, cutoff=0.6)
                hint = f"did you mean {near[0]!r}? " if near else ""
                self.fail(key, f"{full}: unknown field; {hint}allowed: {', '.join(fields)}")
            self.check(value, fields[name].type, full, fields[name])


def check_yaml(schema: type, text: str, source: str, *, child_name: str | None = None,
               path: str = "") -> str:
    """Check the YAML ``text`` against the dataclass ``schema`` and return it ready for
    ``yaml_load_typed``: every unknown field, wrong type or wrong shape raises one-line
    :class:`ConfigError` ``"<source>:<line>: <field path> = <value>: expected ..."``
    (an unknown field with the allowed names and the closest one). A bare number given to
    a list field marked ``metadata={"scalar_as_list": True}`` is read as a one-element
    list (the returned text has it in brackets). ``path`` prefixes the field paths."""
    import yaml

    resolve_field_types(schema)
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError as e:
        where = getattr(e, "problem_mark", None)
        at = f":{where.line + 1}" if where is not None else ""
        problem = getattr(e, "problem", None) or one_line(e)
        raise ConfigError(f"{source}{at}: not valid YAML: {problem}") from None
    if root is None:
        return text
    checker = _YamlChecker(source, text)
    if child_name is not None:
        if not isinstance(root, yaml.MappingNode):
            checker.fail(root, f"expected a mapping with the key {child_name!r}")
        found = [v for k, v in root.value if getattr(k, "value", None) == child_name]
        if not found:
            return text
        root = found[0]
    if isinstance(root, yaml.ScalarNode) and root.tag.endswith(":null"):
        return text
    checker.check_mapping(root, schema, path)
    for start, end, new in sorted(checker.edits, reverse=True):
        text = text[:start] + new + text[end:]
    return text


def line_of(text: str, message: str) -> int | None:
    """The line of the YAML ``text`` that holds the field an error ``message`` starts with
    (``demonstrations[0].period = -1.0: ...`` -> the line of that ``period``), or the line of
    its nearest written parent; ``None`` if the text does not write it at all."""
    import re

    import yaml

    m = re.match(r"([A-Za-z_]\w*(?:\[\d+\])?(?:\.[A-Za-z_]\w*(?:\[\d+\])?)*)", message)
    if not m:
        return None
    try:
        node = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return None
    line = None
    for part in re.findall(r"([A-Za-z_]\w*)|\[(\d+)\]", m.group(1)):
        name, index = part
        if name and isinstance(node, yaml.MappingNode):
            hit = [(k, v) for k, v in node.value if getattr(k, "value", None) == name]
            if not hit:
                break
            line, node = hit[0][0].start_mark.line + 1, hit[0][1]
        elif index and isinstance(node, yaml.SequenceNode) and int(index) < len(node.value):
            node = node.value[int(index)]
            line = node.start_mark.line + 1
        else:
            break
    return line


def one_line(error: BaseException) -> str:
    """An exception's message on one line (Drake's loader errors may span several)."""
    text = " ".join(line.strip() for line in str(error).splitlines() if line.strip())
    return text or type(error).__name__
