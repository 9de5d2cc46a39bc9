"""The table of the cell's surfaces: every surface has its pose fields in StationConfig,
names are unique, and an unknown name is an error naming the known ones."""

import dataclasses

import pytest

from drake_vic.sim.station import StationConfig
from drake_vic.sim.surfaces import SURFACE_HALF_EXTENTS, SURFACE_NAMES, SURFACES, surface_by_name


def test_every_surface_has_its_pose_in_the_station_config():
    fields = {f.name for f in dataclasses.fields(StationConfig)}
    for s in SURFACES:
        assert s.position_field in fields and s.rpy_field in fields, s.name
    assert SURFACE_NAMES == ("table", "board", "tslot")
    assert len(set(SURFACE_NAMES)) == len(SURFACES)
    assert set(SURFACE_HALF_EXTENTS) == set(SURFACE_NAMES)


def test_surface_by_name():
    assert surface_by_name("tslot").weld_child == "tslot_profile::tslot_link"
    with pytest.raises(ValueError, match="'table', 'board', 'tslot'.*'floor'"):
        surface_by_name("floor")
