"""Fixtures: obstacles a scene names by name instead of a mesh file (the packing box).

:func:`packing_box` builds the box that holds the three puzzle blocks and
:func:`packing_slots` says where each block goes in it; :func:`load_fixture` loads an obstacle
mesh, a fixture by its name or any file :func:`~midlevel.objects.load_object` loads. The
fixtures' names and sizes are listed in :data:`midlevel.catalogue.FIXTURES`.
"""

from __future__ import annotations

import os

import numpy as np

from lowlevel.transform import make_transform
from midlevel.catalogue_meshes import _BLOCK_Y, _box, _to_trimesh
from midlevel.objects import ObjectModel, load_object

__all__ = ["packing_box", "packing_slots", "load_fixture"]


# packing fixture
_WALL = 0.005


_BOX_INNER = np.array([0.070, 0.140, 0.030])  # inner x, y, wall height above the floor


def packing_box() -> ObjectModel:
    """An open-top container (5 mm walls and floor) holding the three puzzle blocks.

    Inner space 70 x 140 mm, walls 30 mm above the 5 mm floor; frame origin at the centre of
    its bottom face. A fixture, not a graspable catalogue object.
    """
    outer = _BOX_INNER + np.array([2 * _WALL, 2 * _WALL, _WALL])
    shell = _box((-outer[0] / 2, -outer[1] / 2, 0.0), (outer[0] / 2, outer[1] / 2, outer[2]))
    cavity = _box(
        (-_BOX_INNER[0] / 2, -_BOX_INNER[1] / 2, _WALL),
        (_BOX_INNER[0] / 2, _BOX_INNER[1] / 2, outer[2] + 0.01),
    )
    mesh = _to_trimesh(shell - cavity)
    return ObjectModel("packing_box", mesh, "catalogue:packing_box")


def packing_slots() -> dict[str, np.ndarray]:
    """Pose ``T_box_block`` ``(4, 4)`` float of each puzzle block packed in :func:`packing_box`.

    The blocks lie flat on the floor, side by side along the box's ``y`` axis, with 5 mm gaps
    between them and to the walls.
    """
    pitch = _BLOCK_Y + 0.005
    ys = {"puzzle_l": -pitch, "puzzle_t": 0.0, "puzzle_z": pitch}
    return {name: make_transform(None, [0.0, y, _WALL]) for name, y in ys.items()}


def load_fixture(spec: str | os.PathLike, scale: float = 1.0) -> ObjectModel:
    """An obstacle mesh: the :func:`packing_box` fixture by its name ``"packing_box"``, or
    anything :func:`~midlevel.objects.load_object` loads, scaled uniformly by ``scale``."""
    if os.fspath(spec) == "packing_box":
        box = packing_box()
        if scale == 1.0:
            return box
        mesh = box.mesh.copy()
        mesh.apply_scale(scale)
        return ObjectModel(box.name, mesh, box.source)
    return load_object(spec, scale=scale)
