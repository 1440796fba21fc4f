"""``tamp robot check SCENE_OR_URDF``: what the planners would make of a robot without an SRDF.

Prints the arm's joints with their limits (position, velocity), the TCP and flange frames,
the reach from the table, the self-collision matrix derived as MoveIt's Setup Assistant derives
it (:mod:`lowlevel.collision_matrix`: counts by reason and the list), whether the home
configuration is collision-free, and the collision meshes that could not be loaded (a URDF is
loaded tolerantly for this report: a collision mesh that does not load is left out and
listed). ``--json`` prints the same report as one JSON object.

The reach is the largest horizontal distance from the base origin of the TCP over the sampled
configurations (the matrix's sampler and seed) that are collision-free (self, with the derived
matrix, and against the table ``z <= 0``) and put the TCP between 0 and 0.3 m above the table.
"""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "robot",
        help="inspect a robot model (joints, reach, derived self-collision matrix)",
        description="Inspect a robot model: its joints, TCP, reach and derived self-collision "
        "matrix.",
    )
    sub = p.add_subparsers(dest="robot_command", metavar="SUBCOMMAND")
    check = sub.add_parser(
        "check",
        help="report a robot's joints, reach, derived collision matrix and unloadable meshes",
        description="Report a robot's arm joints and limits, TCP and flange frames, reach from "
        "the table, the self-collision matrix derived as MoveIt's Setup Assistant derives it "
        "(adjacent, default, always and never colliding pairs), whether its home "
        "configuration is collision-free, and the collision meshes that could not be loaded.",
    )
    check.add_argument(
        "model",
        metavar="SCENE_OR_URDF",
        help="a scene file (.toml: its robot) or a URDF file (.urdf)",
    )
    check.add_argument(
        "--tcp-frame",
        metavar="F",
        help="TCP frame of a URDF (default: the last link of the chain)",
    )
    check.add_argument(
        "--srdf",
        metavar="FILE",
        help="an SRDF of the robot: its home state and disabled pairs apply (reach, home "
        "check), and its pairs are compared with the derived matrix",
    )
    check.add_argument(
        "--samples",
        type=int,
        default=10_000,
        help="sampled configurations of the matrix's never-colliding phase and of the reach "
        "(default 10000, MoveIt's)",
    )
    check.add_argument("--seed", type=int, default=0, help="configuration sampling seed")
    check.add_argument("--json", action="store_true", help="print the report as JSON")
    check.add_argument("--cache-dir", metavar="DIR", help="result cache directory")
    check.add_argument("--no-cache", action="store_true", help="ignore and do not fill the cache")
    check.set_defaults(action="tamp.tools.commands.run.robot:run")
    p.set_defaults(show_help=p.print_help)
