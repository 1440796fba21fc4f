"""Warming a worker process up: what both the service's and the batch workers load once.

:func:`warm_up` imports the three tiers and unified-planning, loads the default robot and
gripper and parses a PDDL task once, so that a worker's first job is as fast as its next ones.
"""

from __future__ import annotations

import importlib
import time

from lowlevel.robots import load_robot
from tamp.core.pddl import DOMAINS_DIR, load_problem

__all__ = ["TIER_MODULES", "warm_up"]

#: The modules of the tiers a worker imports before its first job.
TIER_MODULES = (
    "unified_planning.shortcuts",
    "lowlevel.robot",
    "lowlevel.robot_collision",
    "lowlevel.motion",
    "lowlevel.robots",
    "midlevel.grasps",
    "midlevel.gripper",
    "midlevel.placements",
    "midlevel.regrasp",
    "tamp.core.pddl",
    "tamp.core.attachment",
    "tamp.core.motion",
    "tamp.core.plan_io",
    "tamp.core.reorient",
    "tamp.core.solve",
    "tamp.core.task_checks",
    "tamp.checks.validate",
)


def warm_up() -> float:
    """Import :data:`TIER_MODULES`, load the default robot and gripper and parse a PDDL task
    once; returns the seconds it took."""
    t0 = time.perf_counter()
    for name in TIER_MODULES:
        importlib.import_module(name)
    # heavy: fcl (tamp --help imports this module, via the service's settings; a worker before capping its memory)
    from midlevel.gripper import get_gripper

    load_robot("panda")
    get_gripper("panda")
    packing = DOMAINS_DIR / "packing"
    if (packing / "problem.pddl").is_file():
        load_problem(packing / "domain.pddl", packing / "problem.pddl")
    return time.perf_counter() - t0
