"""``tamp simulate PLAN.json``: execute a plan in a physics engine (MuJoCo) and check it.

The robot, gripper, objects and obstacles are rebuilt from the plan file alone
(:mod:`tamp.checks.simulate`). One line per action (grasp held, slip in the hand, release error,
final error, drift of the other objects), then one line per failure.

Exit status: 0 every action succeeded, 1 a failure (the lines say which action, object and
numbers), 2 bad input (one ``error (input): ...`` line). ``--png FILE`` writes a strip of
the key frames (grasp, lift, regrasp placements, release, final; each zoomed on the object
and the hand and captioned, :mod:`tamp.checks.simulate.render`), ``--video FILE.gif`` an
animation; headless either way.
"""

from __future__ import annotations

import argparse

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "simulate",
        help="execute a plan in a physics engine (MuJoCo): grasps, slip, releases, drift",
        description="Execute a plan JSON in MuJoCo with robot, gripper and objects rebuilt "
        "from the file; report per action whether the grasp held, the slip in the hand, the "
        "release and final pose errors and the drift of every other object.",
    )
    p.add_argument("plan", metavar="PLAN.json", help="plan file written by reorient / solve")
    rec = p.add_mutually_exclusive_group()
    rec.add_argument("--video", metavar="FILE", help="record the run as an animated GIF")
    rec.add_argument(
        "--png",
        metavar="FILE",
        help="a strip of the key frames (grasp, lift, regrasp placements, release, final), "
        "each zoomed on the object and the hand and captioned with the action and its time",
    )
    p.add_argument(
        "--friction", type=float, metavar="MU", help="friction coefficient (default: the plan's)"
    )
    p.add_argument(
        "--release-tilt", type=float, default=0.0, metavar="DEG_PER_S",
        help="at every release set the object turning at this rate towards the nearest edge "
        "of its support (a knife-edge test; default 0)",
    )  # fmt: skip
    p.add_argument("--json", metavar="REPORT", help="also write the report as JSON")
    p.set_defaults(action="tamp.tools.commands.run.simulate:run")
