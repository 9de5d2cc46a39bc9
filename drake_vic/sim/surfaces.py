"""The cell's wipeable surfaces, one table (Drake-free): what scenarios name them, which
model of ``models/wiping_station.dmd.yaml`` each one is, the frame of that model welded to
the world at the surface's configured pose, and the extent of its top face.

A surface ``name`` has its pose in :class:`drake_vic.sim.station.StationConfig` as
``{name}_top_position`` [m] and ``{name}_rpy`` [rad]: the centre of its top face, z out of
the face, in world. The half-extents are the top faces of the model files' collision boxes
and the thicknesses the models' boxes (tests/experiment/test_scenario_surfaces.py reads them
back from the files).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["SURFACES", "SURFACE_HALF_EXTENTS", "SURFACE_NAMES", "Surface", "surface_by_name"]


@dataclass(frozen=True)
class Surface:
    """One surface of the cell."""

    name: str  # as scenarios (DemonstrationConfig.surface) and StationConfig's fields say
    model: str  # its model instance in the station's directives
    weld_frame: str  # the model's frame welded to the world at the top-face pose
    half_extents: tuple[float, float]  # [m] (x, y) of the top face in its own frame
    thickness: float  # [m] from the top face down to the model's bottom (its whole box)

    @property
    def position_field(self) -> str:
        """The StationConfig field of the top face's centre [m], world."""
        return f"{self.name}_top_position"

    @property
    def rpy_field(self) -> str:
        """The StationConfig field of the top face's roll-pitch-yaw [rad], world."""
        return f"{self.name}_rpy"

    @property
    def weld_child(self) -> str:
        """The welded frame's scoped name (``model::frame``), as the directives write it."""
        return f"{self.model}::{self.weld_frame}"


SURFACES = (
    # 1.0 x 1.2 m top (models/table.sdf), its straight edge along y at x = +0.5 m
    Surface("table", model="table", weld_frame="table_link", half_extents=(0.5, 0.6),
            thickness=0.04),
    # 0.4 x 0.3 m plywood (models/board.sdf); board_base is welded, the board itself rides
    # on three prismatic joints driven by the station's board_displacement input
    Surface("board", model="board", weld_frame="board_base", half_extents=(0.2, 0.15),
            thickness=0.018),
    # 0.45 m of 90 mm profile (models/tslot_profile.sdf): its sides reach y = +-0.045 m
    Surface("tslot", model="tslot_profile", weld_frame="tslot_link",
            half_extents=(0.225, 0.045), thickness=0.09),
)
SURFACE_NAMES = tuple(s.name for s in SURFACES)
SURFACE_HALF_EXTENTS = {s.name: s.half_extents for s in SURFACES}


def surface_by_name(name: str) -> Surface:
    """The surface called ``name``; raises ``ValueError`` naming the known ones."""
    for s in SURFACES:
        if s.name == name:
            return s
    raise ValueError(f"expected a surface name in {SURFACE_NAMES}, got {name!r}")
