"""Writes the example grippers' mesh files (run it after changing a dimension here).

``parallel_gripper_85/meshes/palm.stl``: the palm of the example two-finger gripper, in
millimetres (its URDF scales it by 0.001): the convex hull of a 75 mm flange disc, 45 mm tall,
and the 45 x 120 x 20 mm finger-rail housing on top of it (z from 45 to 65 mm), the mount frame
at the centre of the disc's bottom face, ``+z`` towards the fingers.

Usage: ``python examples/robots/grippers/make_meshes.py`` (from any folder).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent

#: mm: flange disc radius and height, rail housing extents (x, y, z)
DISC_RADIUS, DISC_HEIGHT = 37.5, 45.0
RAIL = (45.0, 120.0, 20.0)


def palm_mesh() -> trimesh.Trimesh:
    """The palm, millimetres (see the module docstring)."""
    disc = trimesh.creation.cylinder(radius=DISC_RADIUS, height=DISC_HEIGHT, sections=48)
    disc.apply_translation([0.0, 0.0, DISC_HEIGHT / 2])
    rail = trimesh.creation.box(extents=RAIL)
    rail.apply_translation([0.0, 0.0, DISC_HEIGHT + RAIL[2] / 2])
    points = np.vstack([disc.vertices, rail.vertices])
    return trimesh.Trimesh(points).convex_hull


def main() -> None:
    out = HERE / "parallel_gripper_85" / "meshes" / "palm.stl"
    out.parent.mkdir(parents=True, exist_ok=True)
    palm_mesh().export(out)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
