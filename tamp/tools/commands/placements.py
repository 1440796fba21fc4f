"""``tamp placements OBJECT``: stable placements of an object and the grasps accessible in each.

Grasps are planned (or read from the result cache) first, then associated with every stable
placement against the table ``z = 0`` and any ``--obstacle`` meshes. By default each placement
has the object's centre of mass above the world origin, so an obstacle at ``MESH@0.1,0,0``
stands 10 cm along +x of the object.

Each placement is listed with its index, the face it rests on, its orientation as a scene's
``rpy`` (roll, pitch, yaw in radians, ``R = Rz(yaw) Ry(pitch) Rx(roll)``), its margin and its
grasps; a scene goal can name it: ``goal = { placement = K, xy = [x, y], yaw = 0 }``.
"""

from __future__ import annotations

import argparse
import math

from lowlevel.errors import InputError
from tamp.tools.commands.common import help_text
from tamp.tools.commands.grasps import DEFAULT_GRIPPER

__all__ = ["register", "parse_obstacle"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "placements",
        help="stable placements of an object and their accessible grasps",
        description=help_text(__doc__),
    )
    p.add_argument("object", metavar="OBJECT", help="catalogue name or STL/OBJ/PLY file")
    p.add_argument(
        "--gripper",
        default=DEFAULT_GRIPPER,
        help=f"panda or robotiq85 (default: {DEFAULT_GRIPPER}, the hand of the default robot, "
        "as in scene files)",
    )
    p.add_argument("--mu", type=float, default=0.3, help="friction coefficient (default 0.3)")
    p.add_argument("--seed", type=int, default=0, help="random seed of the grasp planner")
    p.add_argument(
        "--scale", type=float, default=1.0, help="uniform scale of OBJECT (0.001 for mm)"
    )
    p.add_argument(
        "--obstacle",
        action="append",
        default=[],
        metavar="MESH@x,y,z",
        help="an obstacle mesh (catalogue name or file) with its origin at world x,y,z "
        "metres; repeatable",
    )
    p.add_argument("--json", metavar="FILE", help="write grasps and placements as JSON")
    p.add_argument("--png", metavar="FILE", help="draw the placements and their grasps")
    p.add_argument("--cache-dir", metavar="DIR", help="result cache directory")
    p.add_argument("--no-cache", action="store_true", help="neither read nor write the cache")
    p.set_defaults(action="tamp.tools.commands.run.placements:run")


def parse_obstacle(spec: str) -> tuple[str, tuple[float, float, float]]:
    """``"MESH@x,y,z"`` -> ``(MESH, (x, y, z))``; :class:`InputError` on bad syntax."""
    example = "e.g. --obstacle puzzle_l@0.1,0,0"
    mesh, sep, position = spec.rpartition("@")
    if not sep or not mesh:
        raise InputError(f"--obstacle {spec!r}: expected MESH@x,y,z ({example})")
    fields = position.split(",")
    try:
        xyz = tuple(float(f) for f in fields)
    except ValueError:
        xyz = ()
    if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
        raise InputError(
            f"--obstacle {spec!r}: the position must be three finite numbers x,y,z in metres "
            f"({example})"
        )
    return mesh, xyz
