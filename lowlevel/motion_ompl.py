"""OMPL set-up of a motion query: RRTConnect in a real vector space, checked by our validator.

:func:`solve_rrtconnect` builds ``ompl.geometric.SimpleSetup`` over the query's joint bounds
with the :class:`lowlevel.motion_validity.SegmentChecker`'s state validity callback and motion
validator, seeds OMPL's random number generator, runs RRTConnect until the checker's deadline
and returns the raw solution path. :func:`lowlevel.motion.plan_joint_motion` runs it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from lowlevel.motion_validity import SegmentChecker

if TYPE_CHECKING:
    from lowlevel.motion import MotionParams

__all__ = ["solve_rrtconnect"]


def _ompl_seed(seed: int) -> int:
    """OMPL needs a seed in ``[1, 2**32)``; map ``seed >= 0`` onto it injectively for 2**32 - 1."""
    return int(seed) % (2**32 - 1) + 1


def solve_rrtconnect(
    check: SegmentChecker,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    params: MotionParams,
) -> tuple[np.ndarray | None, str]:
    """Run RRTConnect from ``q_start`` to ``q_goal`` (``(n,)`` float) within ``check``'s
    bounds and deadline. Returns ``(raw path (k, n) or None, OMPL status name)``: the path of
    an exact solution (its endpoints as OMPL returns them), ``None`` otherwise.

    Raises:
        LowLevelError: a validity callable raised inside OMPL's callbacks.
    """
    n = len(q_start)
    previous_level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        # Seeding re-seeds OMPL's seed generator; every RNG created below (samplers, planner)
        # draws its seed from it, so construction order fixes the random streams.
        ou.RNG.setSeed(_ompl_seed(params.seed))
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for j in range(n):
            bounds.setLow(j, float(check.lower[j]))
            bounds.setHigh(j, float(check.upper[j]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(check.ompl_callback(space))
        si = ss.getSpaceInformation()
        extent = space.getMaximumExtent()
        si.setStateValidityCheckingResolution(min(1.0, params.resolution / max(extent, 1e-12)))
        si.setMotionValidator(check.ompl_motion_validator(si))
        start, goal = space.allocState(), space.allocState()
        start[0:n] = q_start.tolist()
        goal[0:n] = q_goal.tolist()
        ss.setStartAndGoalStates(start, goal)
        planner = og.RRTConnect(si)
        if params.range is not None:
            planner.setRange(float(params.range))
        ss.setPlanner(planner)
        status = ss.solve(ob.PlannerTerminationCondition(check.stopped))
        check.raise_if_failed()
        status_name = str(status.getStatus().name)
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION:
            return None, status_name
        path = ss.getSolutionPath()
        raw = np.array([s[0:n] for s in path.getStates()], dtype=np.float64)
    finally:
        ou.setLogLevel(previous_level)
    return raw, status_name
