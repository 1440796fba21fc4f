"""``tamp validate PLAN.json``: replay a plan independently of the planners and check it.

Prints ``valid: N states checked`` and returns 0, or prints every violation (one per line:
action, segment, index, kind, detail) and returns 1. A missing or non-plan file is an input
error (exit status 2), and so is a ``--resolution`` that is not a positive finite number or
that would replay an action with more than :data:`tamp.checks.validate.MAX_REPLAY_STATES` states.
"""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "validate",
        help="check a plan file by replaying it (collisions, limits, grasps, goals)",
        description="Replay a plan JSON densely with a robot, gripper and world rebuilt from "
        "the file alone and list every violation: times that do not increase, joint limits, "
        "arm and finger speeds above the URDF limits, self and world collisions (every gripper "
        "part), held-object collisions, teleporting objects, grasp widths, releases (goals "
        "included) that are not statically stable, missed goals, a symbolic order that "
        "differs from the actions'.",
    )
    parser.add_argument("plan", metavar="PLAN.json", help="plan file written by reorient / solve")
    parser.add_argument(
        "--resolution",
        type=float,
        default=0.005,
        help="largest joint step between checked states, radians (default 0.005; at most "
        "2,000,000 states per action)",
    )
    parser.add_argument("--json", metavar="REPORT", help="also write the report as JSON")
    parser.set_defaults(action="tamp.tools.commands.run.validate:run")
