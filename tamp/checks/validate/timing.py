"""Whether a plan can be executed as timed and in the order the task planner chose.

* ``times``: a trajectory's time stamps (s) must strictly increase (their count is one per
  waypoint, checked by :mod:`tamp.formats`).
* ``arm-speed``: no arm joint may move faster than its URDF velocity limit (pinocchio
  ``model.velocityLimit``; a joint whose URDF states none, 0, is not checked) between two
  time-stamped waypoints.
* ``finger-speed``: the jaw width may not change faster than the gripper's limit
  (:attr:`~tamp.checks.validate.robot.ReplayRobot.width_speed_limit`: twice the URDF jaw joints'
  velocity limit, both fingers moving, or the plan's / the default limit for a gripper not in
  the URDF).
* ``order``: the geometric actions of ``symbolic_plan`` (every step but the bookkeeping
  actions :data:`BOOKKEEPING_ACTIONS`) must be the plan's actions, in the same order.

Speeds are the average over each waypoint interval, with a relative slack of
:data:`~tamp.checks.validate.tolerances.SPEED_TOL` (time-parameterised plans run at the limit).
"""

from __future__ import annotations

import numpy as np

from tamp.checks.validate.plan import Waypoints
from tamp.checks.validate.report import Collector
from tamp.checks.validate.robot import ReplayRobot
from tamp.checks.validate.tolerances import SPEED_TOL

__all__ = ["BOOKKEEPING_ACTIONS", "check_times", "check_speeds", "order_problem"]

#: Symbolic actions that move nothing (the learning interface of the PDDL domains, see
#: ``domains/*/domain.pddl``); every other step of ``symbolic_plan`` is a geometric action.
BOOKKEEPING_ACTIONS = ("satisfy", "defer", "release", "unblock")


def check_times(c: Collector, wp: Waypoints) -> bool:
    """Add a ``times`` violation when the time stamps do not strictly increase; whether the
    times are usable for the speed checks."""
    if wp.times is None:
        return False
    dt = np.diff(wp.times)
    bad = np.flatnonzero(dt <= 0.0)
    if len(bad) == 0:
        return True
    i = int(bad[0])
    more = f" ({len(bad)} intervals in all)" if len(bad) > 1 else ""
    c.add(
        wp.label(i),
        i,
        "times",
        f"times do not increase: waypoint {i} at {wp.times[i]:.6g} s, waypoint {i + 1} at "
        f"{wp.times[i + 1]:.6g} s{more}",
    )
    return False


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[(first, last)]`` index runs of the True entries of ``mask``."""
    idx = np.flatnonzero(mask)
    if len(idx) == 0:
        return []
    cut = np.flatnonzero(np.diff(idx) > 1)
    firsts = np.concatenate([[idx[0]], idx[cut + 1]])
    lasts = np.concatenate([idx[cut], [idx[-1]]])
    return list(zip(firsts.tolist(), lasts.tolist(), strict=True))


def check_speeds(c: Collector, wp: Waypoints, robot: ReplayRobot) -> None:
    """``arm-speed`` and ``finger-speed`` violations of a trajectory with increasing times:
    one per joint (or the jaw) and run of consecutive too-fast intervals."""
    assert wp.times is not None, "the speeds are checked once check_times found the times usable"
    dt = np.diff(wp.times)
    speed = np.abs(np.diff(wp.Q, axis=0)) / dt[:, None]  # (K - 1, n) rad/s
    limit = robot.velocity_limits
    checked = limit > 0.0
    over = (speed > limit * (1.0 + SPEED_TOL)) & checked
    for j in np.flatnonzero(over.any(axis=0)):
        for a, b in _runs(over[:, j]):
            peak = a + int(np.argmax(speed[a : b + 1, j]))
            n = b - a + 1
            c.add(
                wp.label(a),
                a,
                "arm-speed",
                f"{robot.joint_names[j]} moves at {speed[peak, j]:.3f} rad/s between waypoints "
                f"{peak} and {peak + 1}, above its URDF limit of {limit[j]:.3f} rad/s"
                + (f" ({n} intervals from waypoint {a})" if n > 1 else ""),
            )
    w_speed = np.abs(np.diff(wp.W)) / dt  # m/s of width
    w_limit = robot.width_speed_limit
    for a, b in _runs(w_speed > w_limit * (1.0 + SPEED_TOL)):
        peak = a + int(np.argmax(w_speed[a : b + 1]))
        n = b - a + 1
        c.add(
            wp.label(a),
            a,
            "finger-speed",
            f"the jaw width changes at {w_speed[peak]:.3f} m/s between waypoints {peak} and "
            f"{peak + 1} ({1000 * wp.W[peak]:.1f} -> {1000 * wp.W[peak + 1]:.1f} mm in "
            f"{1000 * dt[peak]:.1f} ms), above the limit of {w_limit:.3f} m/s "
            f"({robot.width_speed_source})"
            + (f"; {n} intervals from waypoint {a}" if n > 1 else ""),
        )


def _action_name(step: str) -> str:
    return step.strip().lstrip("(").split()[0].lower() if step.strip().lstrip("(") else ""


def order_problem(symbolic_plan: list[str], action_names: list[str]) -> str:
    """Why the geometric steps of ``symbolic_plan`` are not the plan's actions in order
    ('' when they are)."""
    geometric = [s for s in symbolic_plan if _action_name(s) not in BOOKKEEPING_ACTIONS]
    for i, (s, a) in enumerate(zip(geometric, action_names, strict=False)):
        if s != a:
            return (
                f"geometric step {i + 1} of symbolic_plan is {s} but action {i} of the plan is {a}"
            )
    if len(geometric) != len(action_names):
        return (
            f"symbolic_plan has {len(geometric)} geometric step(s) but the plan has "
            f"{len(action_names)} action(s)"
        )
    return ""
