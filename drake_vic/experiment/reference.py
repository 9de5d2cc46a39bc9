"""The scenario-file reference, generated from the dataclasses themselves: every field with
its default, its unit and meaning (the comment beside the field in the source) and the
range its validation allows (read with :func:`~drake_vic.config_util.recording_ranges`, so
the table cannot disagree with the checks), and a top view of the cell drawn from the
surfaces' real geometry.

    python -m drake_vic.experiment.reference   # rewrites README.md's tables, docs/reference/
"""

from __future__ import annotations

import dataclasses
import inspect
import io
import math
import sys
import tokenize
from pathlib import Path

from drake_vic.config_util import recording_ranges

__all__ = ["acceptance_table", "comments_of", "draw_cell", "field_table", "scenario_tables",
           "update_readme"]

ROOT = Path(__file__).resolve().parents[2]
BEGIN, END = "<!-- fields: begin (python -m drake_vic.experiment.reference) -->", \
    "<!-- fields: end -->"
ACCEPTANCE_BEGIN, ACCEPTANCE_END = \
    "<!-- acceptance: begin (python -m drake_vic.experiment.reference) -->", \
    "<!-- acceptance: end -->"


def comments_of(cls: type) -> dict[str, str]:
    """The comment of each field of the dataclass ``cls``: the one on its line(s), else the
    comment block just above it."""
    source = inspect.getsource(cls)
    tokens = list(tokenize.generate_tokens(io.StringIO(source).readline))
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, str] = {}
    above: list[str] = []
    current, depth, line_start = None, 0, True
    for tok in tokens:
        if tok.type == tokenize.COMMENT:
            text = tok.string.lstrip("#").strip()
            if current is not None:
                out[current] = (out.get(current, "") + " " + text).strip()
            else:
                above.append(text)
        elif tok.type == tokenize.NAME and line_start and depth == 0 and tok.string in names \
                and tok.start[1] == 4:
            current = tok.string
            if above:
                out[current] = " ".join(above)
            above = []
        elif tok.type == tokenize.OP and tok.string in "([{":
            depth += 1
        elif tok.type == tokenize.OP and tok.string in ")]}":
            depth -= 1
        elif tok.type == tokenize.NEWLINE:
            current, line_start = None, True
            continue
        elif tok.type == tokenize.NL and current is None and depth == 0:
            above = [] if not above else above
        line_start = tok.type in (tokenize.NL, tokenize.INDENT, tokenize.DEDENT)
    return out


def _brief(note: str, limit: int = 160) -> str:
    """A comment cut to its first sentence when long (the source holds the rest)."""
    note = note.replace("|", "\\|").replace("``", "`")
    if len(note) <= limit:
        return note
    cut = note.rfind(". ", 0, limit)
    return note[:cut + 1] if cut > 40 else note  # (never cut inside a sentence)


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _shown(value) -> str:
    if dataclasses.is_dataclass(value):
        return "(below)"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        if value and dataclasses.is_dataclass(value[0]):
            return f"{len(value)} item(s)" if value else "[]"
        return "[" + ", ".join(_shown(v) for v in value) + "]"
    if isinstance(value, str):
        return f'"{value}"'
    return str(value).lower() if isinstance(value, bool) else str(value)


def _interval(r) -> str:
    def num(x):
        return "∞" if x == math.inf else "−∞" if x == -math.inf else f"{x:g}"

    return f"{'(' if r.low_open or r.low == -math.inf else '['}{num(r.low)}, " \
           f"{num(r.high)}{')' if r.high_open or r.high == math.inf else ']'}"


def _ranges(validate, prefix: str = "") -> dict[str, str]:
    """Field name -> allowed interval, from the require_* calls ``validate()`` makes."""
    with recording_ranges() as records:
        validate()
    out: dict[str, str] = {}
    for r in records:
        name = r.name[len(prefix):] if r.name.startswith(prefix) else r.name
        name = name.split(" ")[0]
        if "." not in name and "[" not in name:
            out.setdefault(name, _interval(r))
    return out


def field_table(cls: type, validate=None, prefix: str = "", path: str = "") -> list[str]:
    """The markdown rows of one dataclass: field (its path in a scenario file), default,
    allowed range, unit and meaning. Fields holding other dataclasses have tables of
    their own and no row."""
    comments = comments_of(cls)
    ranges = _ranges(validate, prefix) if validate is not None else {}
    rows = []
    for f in dataclasses.fields(cls):
        default = _default(f)
        if dataclasses.is_dataclass(default) or (isinstance(default, list) and (
                f.name in NESTED_LISTS)):
            continue
        note = _brief(comments.get(f.name, ""))
        rows.append(f"| `{path}{f.name}` | {_shown(default)} | {ranges.get(f.name, '')} "
                    f"| {note} |")
    return rows


NESTED_LISTS = ("demonstrations", "board_moves", "pushes", "sensor_faults")


def scenario_tables() -> str:
    """The README's tables of every scenario, demonstration, human-timing, disturbance,
    fault, operator and station field."""
    from drake_vic.experiment.scenario import (
        BoardMoveConfig,
        DemonstrationConfig,
        PushConfig,
        Scenario,
    )
    from drake_vic.sim.fault_injection import SensorFaultConfig
    from drake_vic.sim.human import HumanConfig
    from drake_vic.sim.operator import OperatorConfig
    from drake_vic.sim.station import StationConfig

    whole = Scenario(board_moves=[BoardMoveConfig()], pushes=[PushConfig()],
                     sensor_faults=[SensorFaultConfig()])

    def scenario_ranges():
        whole.validate()

    head = ["| field | default | allowed | unit, meaning |", "| --- | --- | --- | --- |"]
    tables = [
        ("The scenario, its demonstrations (a list, in order) and their human-like timing "
         "(off by default):", [
             (Scenario, scenario_ranges, "", ""),
             (DemonstrationConfig, lambda: DemonstrationConfig().validate("d"), "d.",
              "demonstrations[].") ,
             (HumanConfig, lambda: HumanConfig().validate("h", 5.0), "h.",
              "demonstrations[].human."),
         ]),
        ("Disturbances and sensor faults (lists; `after_demonstration` is an index, "
         "`start` counts from that demonstration's release):", [
             (BoardMoveConfig, scenario_ranges, "board_moves[0].", "board_moves[]."),
             (PushConfig, scenario_ranges, "pushes[0].", "pushes[]."),
             (SensorFaultConfig, lambda: SensorFaultConfig().validate("f"), "f.",
              "sensor_faults[]."),
         ]),
        ("The simulated hand and the cell (world frame, z up, floor at 0):", [
             (OperatorConfig, lambda: OperatorConfig().validate(), "operator.", "operator."),
             (StationConfig, lambda: StationConfig().validate(), "", "station."),
         ]),
    ]
    lines = []
    for title, parts in tables:
        lines += [title, ""] + head
        for cls, validate, prefix, path in parts:
            lines += field_table(cls, validate, prefix, path)
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def controller_tables() -> str:
    """docs/reference/controller.md: every controller field, per module."""
    from drake_vic.experiment.scenario import controller_profile

    default, paper = controller_profile("default"), controller_profile("paper")
    lines = ["# Controller fields", "",
             "Generated by `python -m drake_vic.experiment.reference` from the config "
             "dataclasses (the comment beside each field, the range its `validate` allows). "
             "`paper` is the paper's Sec. III-A value, `default` the tuned profile's; a "
             "scenario's `controller:` block overrides them field by field.", ""]
    for f in dataclasses.fields(default):
        sub_d, sub_p = getattr(default, f.name), getattr(paper, f.name)
        if not dataclasses.is_dataclass(sub_d):
            lines += [f"`controller.{f.name}`: default {_shown(sub_d)}, paper {_shown(sub_p)}.",
                      ""]
            continue
        lines += _section_table(f"controller.{f.name}", sub_p, sub_d)
    return "\n".join(lines)


def _tag(value) -> str:
    return f"`!{type(value).__name__}`"


def _section_table(path: str, paper, default, columns=("paper", "default")) -> list[str]:
    """One config's table; a field holding a config of its own (a strategy, picked in a
    scenario file by its YAML tag) shows the tag and gets a table of its own after it, one
    per type the two profiles use."""
    comments = comments_of(type(default))
    ranges = _ranges(default.validate) if hasattr(default, "validate") else {}
    lines = [f"## `{path}` ({type(default).__name__})", "",
             f"| field | {columns[0]} | {columns[1]} | allowed | unit, meaning |",
             "| --- | --- | --- | --- | --- |"]
    nested = []
    for g in dataclasses.fields(default):
        p, d = getattr(paper, g.name), getattr(default, g.name)
        note = _brief(comments.get(g.name, ""), 200)
        if dataclasses.is_dataclass(d):
            lines.append(f"| `{g.name}` | {_tag(p)} | {_tag(d)} | | {note} |")
            nested.append((f"{path}.{g.name}", p, d))
            continue
        lines.append(f"| `{g.name}` | {_shown(p)} | {_shown(d)} | {ranges.get(g.name, '')} | "
                     f"{note} |")
    if not dataclasses.fields(default):
        lines = lines[:2] + ["(no fields)"]
    lines.append("")
    for sub, p, d in nested:
        if type(p) is type(d):
            lines += _section_table(sub, p, d, columns)
        else:  # each profile's own type, with its own values
            lines += _section_table(sub, p, p, ("paper", "paper"))
            lines += _section_table(sub, type(d)(), d, ("its own default", "default"))
    return lines


def draw_cell(path: Path) -> None:
    """A top view of the cell: the surfaces' top faces at their default poses (the
    half-extents of drake_vic.sim.surfaces, turned by their yaw), each with its own frame
    (where a demonstration's ``center`` is measured from), the robot's base above."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    from drake_vic.sim.station import StationConfig
    from drake_vic.sim.surfaces import SURFACES

    station = StationConfig()
    fig = Figure(figsize=(7.0, 7.4))
    FigureCanvasAgg(fig)
    ax = fig.subplots()
    colours = {"table": "#d9c7a7", "board": "#b08850", "tslot": "#9aa3ad"}
    for s in SURFACES:
        x0, y0, z0 = getattr(station, s.position_field)
        yaw = getattr(station, s.rpy_field)[2]
        hx, hy = s.half_extents
        c, si = math.cos(yaw), math.sin(yaw)
        corners = [(x0 + c * u - si * v, y0 + si * u + c * v)
                   for u, v in ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))]
        ax.add_patch(Polygon(corners, closed=True, fc=colours.get(s.name, "#ccc"),
                             ec="k", lw=1.0, alpha=0.9 if s.name != "table" else 0.6))
        ax.annotate("", (x0 + 0.08 * c, y0 + 0.08 * si), (x0, y0),
                    arrowprops=dict(arrowstyle="->", color="r", lw=1.2))
        ax.annotate("", (x0 - 0.08 * si, y0 + 0.08 * c), (x0, y0),
                    arrowprops=dict(arrowstyle="->", color="g", lw=1.2))
        label = (f"{s.name}: centre ({x0:.2f}, {y0:.2f}) m, top z {z0:.3f} m\n"
                 f"center x in [{-hx:g}, {hx:g}], y in [{-hy:g}, {hy:g}] m")
        where = {"table": (x0 - hx + 0.02, y0 + hy - 0.09), "board": (x0 - hx, y0 + hy + 0.02),
                 "tslot": (x0 - hx, y0 - hy - 0.09)}.get(s.name, (x0, y0))
        ax.text(*where, label, fontsize=7.5)
    bx, by, bz = station.base_position
    ax.plot([bx], [by], "k+", ms=14, mew=2)
    ax.text(bx + 0.02, by - 0.05, f"UR5e base (ceiling, z {bz:.2f} m)", fontsize=7.5)
    ax.set_aspect("equal")
    ax.set_xlim(-0.45, 0.75)
    ax.set_ylim(-0.7, 0.7)
    ax.set_xlabel("world x [m]")
    ax.set_ylabel("world y [m]")
    ax.grid(alpha=0.3)
    ax.set_title("The cell from above (default StationConfig): each surface's frame, "
                 "x red, y green", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


_WHERE = {"teach": "each demonstration", "grasp": "each grasp but the first",
          "auto": "each phase alone (γ ≥ 0.95)"}


def acceptance_table() -> str:
    """The acceptance bounds (drake_vic.experiment.acceptance.ACCEPTANCE) as a table."""
    from drake_vic.experiment.acceptance import ACCEPTANCE

    lines = ["| figure | bound | judged on | `summary.json` key |", "| --- | --- | --- | --- |"]
    for c in ACCEPTANCE:
        lines.append(f"| {c.label} | {c.test} | {_WHERE[c.phase]} | `{c.column}` |")
    return "\n".join(lines) + "\n"


def update_readme(readme: Path = ROOT / "README.md") -> bool:
    """Put :func:`scenario_tables` and :func:`acceptance_table` between the README's
    markers; True if it changed."""
    text = readme.read_text()
    new = text
    for (begin, end), table in (((BEGIN, END), scenario_tables()),
                                ((ACCEPTANCE_BEGIN, ACCEPTANCE_END), acceptance_table())):
        start, stop = new.index(begin) + len(begin), new.index(end)
        new = new[:start] + "\n" + table + new[stop:]
    if new != text:
        readme.write_text(new)
    return new != text


def main() -> int:
    update_readme()
    ref = ROOT / "docs" / "reference"
    ref.mkdir(parents=True, exist_ok=True)
    (ref / "controller.md").write_text(controller_tables())
    draw_cell(ROOT / "docs" / "cell-top-view.png")
    print(f"wrote README.md's field and acceptance tables, {ref / 'controller.md'}, "
          "docs/cell-top-view.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
