"""``tamp reorient SCENE --object NAME``: the mid-level regrasp planner on one object.

The scene's other objects stay where they start and are obstacles for the regrasp planner
and the motion planner; only the named object is moved to its goal.
"""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reorient",
        help="plan the key poses that reorient one object of a scene from its start to its goal",
        description="Regrasp planning (grasps, placements, IK, the two-layer graph, Alg. 1) "
        "for one object of a scene file.",
    )
    p.add_argument("scene", help="scene TOML file")
    p.add_argument("--object", required=True, help="name of the object in the scene")
    p.add_argument("--json", metavar="FILE", help="write the plan as JSON")
    p.add_argument("--png", metavar="FILE", help="draw the two-layer regrasp graph")
    p.add_argument(
        "--view", action="store_true",
        help="open the 3-D viewer on the plan (served on localhost until Ctrl-C; tamp view)",
    )  # fmt: skip
    p.add_argument("--cache-dir", metavar="DIR", help="result cache folder")
    p.add_argument("--no-cache", action="store_true", help="do not read or write the cache")
    p.add_argument(
        "--motion", action=argparse.BooleanOptionalAction, default=True,
        help="plan the trajectories between key poses (low-level tier; default on) and "
        "validate the result",
    )  # fmt: skip
    p.set_defaults(action="tamp.tools.commands.run.reorient:run")
