"""``tamp grasps OBJECT``: plan force-closure grasps of an object and write them as JSON.

JSON layout::

    {"object": name, "gripper": name, "mu": float,
     "grasps": [{"pose_in_object": 4x4 row-major, "width": m,
                 "contacts": [[x, y, z], [x, y, z]], "normals": [[...], [...]],
                 "quality": float, "seat_points": [int, int], "seat_spread": [m, m],
                 "seat_tilt": [rad, rad], "robustness": float}, ...]}

(contacts where the pads rest, normals of their rest planes, resting points per pad, their
spread and the rest planes' tilt, and the probability that the grasp still closes under
object pose noise: :mod:`midlevel.seating`, :func:`midlevel.grasps.plan_grasps`.)
"""

from __future__ import annotations

import argparse

__all__ = ["register", "DEFAULT_GRIPPER"]

#: The gripper of ``tamp grasps`` / ``tamp placements`` when none is given: the hand of the
#: default robot (the Franka Panda), the gripper a scene file gets by default.
DEFAULT_GRIPPER = "panda"


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "grasps",
        help="plan the grasps of an object",
        description="Plan force-closure, collision-free parallel-jaw grasps of an object.",
    )
    parser.add_argument("object", metavar="OBJECT", help="catalogue name or STL/OBJ/PLY file")
    parser.add_argument(
        "--gripper",
        default=DEFAULT_GRIPPER,
        help=f"panda or robotiq85 (default: {DEFAULT_GRIPPER}, the hand of the default robot, "
        "as in scene files)",
    )
    parser.add_argument("--mu", type=float, default=0.3, help="friction coefficient (> 0)")
    parser.add_argument("--seed", type=int, default=0, help="surface sampling seed")
    parser.add_argument("--scale", type=float, default=1.0, help="mesh scale (0.001 for mm)")
    parser.add_argument("--json", metavar="FILE", help="write the grasps to FILE as JSON")
    parser.add_argument("--png", metavar="FILE", help="draw the grasps to FILE")
    parser.add_argument("--cache-dir", metavar="DIR", help="grasp cache directory")
    parser.add_argument("--no-cache", action="store_true", help="ignore and do not fill the cache")
    parser.set_defaults(action="tamp.tools.commands.run.grasps:run")
