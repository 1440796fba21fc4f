"""What the object catalogue holds, without building a mesh: names, descriptions and sizes.

Listings (``tamp objects``) read this table instead of building every object, which needs the
mesh libraries; :mod:`midlevel.catalogue_meshes` builds the objects themselves and a test checks that
the sizes here are those of the built meshes.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

__all__ = ["CatalogueEntry", "CATALOGUE", "FixtureEntry", "FIXTURES"]


@dataclass(frozen=True)
class CatalogueEntry:
    """One catalogue object.

    Attributes:
        description: one line.
        extents: ``(x, y, z)`` side lengths of its axis-aligned bounding box, metres (object
            frame, 0.1 mm).
        volume: volume of the solid, cubic metres (four significant digits).
    """

    description: str
    extents: tuple[float, float, float]
    volume: float


#: Catalogue object name -> entry, in catalogue order.
CATALOGUE: Mapping[str, CatalogueEntry] = MappingProxyType(
    {
        "puzzle_l": CatalogueEntry(
            "L tetromino of 20 mm cubes, 60 x 40 x 20 mm (packing puzzle)",
            (0.06, 0.04, 0.02), 3.200e-5,
        ),
        "puzzle_t": CatalogueEntry(
            "T tetromino of 20 mm cubes, 60 x 40 x 20 mm (packing puzzle)",
            (0.06, 0.04, 0.02), 3.200e-5,
        ),
        "puzzle_z": CatalogueEntry(
            "Z tetromino of 20 mm cubes, 60 x 40 x 20 mm (packing puzzle)",
            (0.06, 0.04, 0.02), 3.200e-5,
        ),
        "interlock_base": CatalogueEntry(
            "assembly base, 60 x 40 x 20 mm, 21 mm slot along x on top",
            (0.06, 0.04, 0.02), 3.540e-5,
        ),
        "interlock_middle": CatalogueEntry(
            "assembly middle, tongue along x below, 21 mm slot along y on top",
            (0.06, 0.04, 0.0295), 5.100e-5,
        ),
        "interlock_top": CatalogueEntry(
            "assembly top, 60 x 40 x 15 mm with a tongue along y below",
            (0.06, 0.04, 0.0245), 4.360e-5,
        ),
        "capacitor": CatalogueEntry(
            "electrolytic-capacitor-like cylinder, 16 mm diameter, 23 mm tall",
            (0.016, 0.016, 0.023), 4.472e-6,
        ),
        "wrench": CatalogueEntry(
            "flat open-end/ring spanner, 160 mm long, 6 mm thick",
            (0.1587, 0.034, 0.006), 1.593e-5,
        ),
        "drill": CatalogueEntry(
            "toy drill standing on its battery: handle, motor body, chuck and bit",
            (0.175, 0.044, 0.142), 2.981e-4,
        ),
    }
)  # fmt: skip


@dataclass(frozen=True)
class FixtureEntry:
    """A fixture: an obstacle a scene names by name (``mesh = "packing_box"``), not a
    graspable object.

    Attributes:
        description: one line.
        extents: ``(x, y, z)`` outer side lengths, metres (its frame's origin at the centre of
            its bottom face).
        inside: ``(x, y, z)`` inner space of a container, metres: length, width, and the wall
            height above its floor; ``None`` for a solid fixture.
        floor: the floor's thickness (the height of the inner space's bottom), metres.
        volume: volume of the solid, cubic metres.
    """

    description: str
    extents: tuple[float, float, float]
    inside: tuple[float, float, float] | None
    floor: float
    volume: float


#: Fixture name -> entry.
FIXTURES: Mapping[str, FixtureEntry] = MappingProxyType(
    {
        "packing_box": FixtureEntry(
            "open-top box for the puzzle blocks, 5 mm walls and floor",
            (0.08, 0.15, 0.035), (0.07, 0.14, 0.03), 0.005, 1.260e-4,
        ),
    }
)  # fmt: skip
