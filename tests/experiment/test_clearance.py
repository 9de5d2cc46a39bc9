"""A demonstrated path keeps the sponge clear of the cell's other objects: the separating-axis
distance by hand, and paths refused, said or accepted at load."""

import math

import numpy as np
import pytest

from drake_vic.config_util import ConfigError
from drake_vic.experiment.clearance import box_separation
from drake_vic.experiment.scenario import clearance_notes, load_scenario

I3 = np.eye(3)


def _rot_z(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def test_box_separation_by_hand():
    h = [0.5, 0.5, 0.5]
    # two unit cubes 1.3 apart along x: 0.3 between their faces; 0.8 apart: 0.2 overlap
    assert box_separation([0, 0, 0], I3, h, [1.3, 0, 0], I3, h) == pytest.approx(0.3)
    assert box_separation([0, 0, 0], I3, h, [0.8, 0, 0], I3, h) == pytest.approx(-0.2)
    # diagonally apart by (1.3, 1.3): the gap along x (or y) is 0.3, a lower bound of the
    # true distance 0.3 sqrt 2 between the nearest edges
    assert box_separation([0, 0, 0], I3, h, [1.3, 1.3, 0], I3, h) == pytest.approx(0.3)
    # the cube turned 45 deg about z reaches 0.5 sqrt 2 along x: to a face at x = 1.0
    # (a box centred at 1.5) the gap is 1 - 0.5 sqrt 2
    gap = box_separation([0, 0, 0], _rot_z(math.pi / 4), h, [1.5, 0, 0], I3, h)
    assert gap == pytest.approx(1.0 - 0.5 * math.sqrt(2.0))
    # only an edge-edge axis separates these: the cube turned 45 deg about x has its top
    # edge along x at 0.5 sqrt 2; the one turned 45 deg about y, centred 1.5 higher, its
    # bottom edge along y at 1.5 - 0.5 sqrt 2: the crossing edges are 1.5 - sqrt 2 apart
    # (every face normal reads them overlapping)
    c = math.cos(math.pi / 4)
    R_x = np.array([[1.0, 0.0, 0.0], [0.0, c, -c], [0.0, c, c]])
    R_y = np.array([[c, 0.0, c], [0.0, 1.0, 0.0], [-c, 0.0, c]])
    assert box_separation([0, 0, 0], R_x, h, [0, 0, 1.5], R_y, h) == pytest.approx(
        1.5 - math.sqrt(2.0))


def test_a_table_path_into_the_board_is_refused(tmp_path):
    # the board's near side is at world y = 0.18 - 0.15 = 0.03 over x 0.18..0.58; a 25 cm
    # line along y at world x 0.35 (table [0.2, 0]) sweeps the sponge (3 cm either side) up
    # to y 0.155: into the board
    f = tmp_path / "s.yaml"
    f.write_text("demonstrations:\n  - {shape: line, center: [0.2, 0.0], size: [0.25], "
                 "direction_deg: 90.0}\n")
    with pytest.raises(ConfigError, match=r"runs into the board") as info:
        load_scenario(f)
    assert "demonstrations[0].center" in str(info.value)


def test_a_table_path_into_the_tslot_is_refused(tmp_path):
    # the T-slot lies at world y -0.245..-0.155 over x 0.155..0.605: table [0.2, -0.2] is on it
    f = tmp_path / "s.yaml"
    f.write_text("demonstrations:\n  - {shape: circle, center: [0.2, -0.18], size: [0.02]}\n")
    with pytest.raises(ConfigError, match=r"runs into the tslot"):
        load_scenario(f)


def test_what_lies_below_the_wiped_plane_is_not_in_the_way(tmp_path):
    from drake_vic.experiment.clearance import _object_boxes
    from drake_vic.sim.station import StationConfig

    station = StationConfig()
    assert [b[0] for b in _object_boxes(station, "table")] == ["board", "tslot"]
    assert [b[0] for b in _object_boxes(station, "board")] == ["tslot"]  # the table: below
    # a tool rocked 40 deg about y on the board: its 9 cm box's ends dip 0.045 sin 40 = 29 mm
    # below the board's top, 11 mm into where the table's box is (18 mm lower); the board
    # is in the way there, not the table: accepted, nothing to say
    f = tmp_path / "s.yaml"
    f.write_text("demonstrations:\n  - {shape: tilt, surface: board, size: [0.1], "
                 "direction_deg: 90.0, tilt_deg: 40.0}\n")
    assert clearance_notes(load_scenario(f)) == []


@pytest.mark.parametrize("y, refused", [(-0.0595, False), (-0.058, True)])
def test_the_refusal_starts_1_mm_into_an_object(tmp_path, y, refused):
    # paper-wiping's edge line (12 cm along y, world y = table y) with its sponge's side at
    # y + 0.06 + 0.03 against the board's side at 0.03: 0.5 mm into it (within the 1 mm
    # tolerance: said, 0 mm), or 2 mm (refused); along x and z it overlaps more (5, 17 mm)
    f = tmp_path / "s.yaml"
    f.write_text(f"demonstrations:\n  - {{shape: line, center: [0.47, {y}], size: [0.12], "
                 "direction_deg: 90.0}\n")
    if refused:
        with pytest.raises(ConfigError, match=r"runs into the board, overlapping it by 2\.0 mm"):
            load_scenario(f)
    else:
        notes = clearance_notes(load_scenario(f))
        assert any("passes 0 mm from the board" in n for n in notes), notes


def test_a_path_grazing_an_object_is_accepted_and_said():
    # paper-wiping's edge: the line's end at world y = -0.06 + 0.06 = 0, the sponge's side
    # 3 cm further, at the board's side y = 0.03 (its corner, x 0.58, within the sponge's
    # x 0.575..0.665): 0 mm; its other end at y -0.12 - 0.03 = -0.15, 5 mm from the T-slot
    notes = clearance_notes(load_scenario("paper-wiping"))
    assert len(notes) == 2
    assert "passes 0 mm from the board" in notes[0]
    assert "passes 5 mm from the tslot" in notes[1]


@pytest.mark.parametrize("name", ["people-line", "people-slow-loop", "people-kidney",
                                  "people-figure8", "people-circle", "people-tilt"])
def test_the_people_scenarios_keep_clear(name):
    assert clearance_notes(load_scenario(name)) == []
