"""The entry point :func:`validate_plan`: read the plan, build the scene, replay every action,
check the goals."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError
from tamp.checks.validate.geometry import pose_error
from tamp.checks.validate.plan import (
    check_replay_size,
    coarse_waypoints,
    parse_grasps,
    parse_keyposes,
    trajectory_waypoints,
)
from tamp.checks.validate.replay import Replayer
from tamp.checks.validate.report import (
    Collector,
    PlanFormatError,
    ValidationReport,
    Violation,
    sort_violations,
)
from tamp.checks.validate.robot import ReplayRobot
from tamp.checks.validate.scene import ReplayScene
from tamp.checks.validate.timing import check_speeds, check_times, order_problem
from tamp.checks.validate.tolerances import Q_MATCH_TOL, RESTING_DEPTH
from tamp.formats import check_plan_version, parse_plan_action, parse_plan_header

__all__ = ["validate_plan"]


def _start_overlaps(scene: ReplayScene) -> Collector:
    c = Collector(-1, "plan")
    for name in scene.objects:
        for b in scene.resting_contacts(name, scene.T_rest[name], RESTING_DEPTH):
            if b in scene.objects and b < name:
                continue  # each pair once
            c.add(
                "start",
                0,
                "object-collision",
                f"{name} vs {b} (at the start, sinks more than {1000 * RESTING_DEPTH:.1f} mm)",
            )
    return c


def validate_plan(
    plan: dict,
    resolution: float = 0.005,
    pos_tol: float = 1e-3,
    rot_tol: float = 1e-2,
    *,
    robot: ReplayRobot | None = None,
    base_dir: str | Path | None = None,
) -> ValidationReport:
    """Replay a plan independently of the planners and list everything wrong with it.

    Args:
        plan: a plan as read from JSON (see :mod:`tamp.core.plan_io` and :mod:`tamp.formats`).
        resolution: largest joint step, radians, between two collision-checked states
            (positive, finite; an action needing more than
            :data:`~tamp.checks.validate.MAX_REPLAY_STATES` states at this resolution is an input
            error).
        pos_tol, rot_tol: pose tolerances (m, rad) for key poses, grasps, starts and goals.
        robot: a prebuilt :class:`~tamp.checks.validate.ReplayRobot` for this plan's robot (rebuilt
            when it does not match the plan's robot block).
        base_dir: the folder a relative ``robot.urdf`` is relative to (the plan file's folder;
            default: the current folder).

    Returns:
        The :class:`~tamp.checks.validate.ValidationReport`; see :mod:`tamp.checks.validate` for the rules.

    Raises:
        InputError: a resolution that is not a positive finite number, or one that gives more
            than :data:`~tamp.checks.validate.MAX_REPLAY_STATES` states.
    """
    if not isinstance(resolution, int | float) or not (
        math.isfinite(resolution) and resolution > 0
    ):
        raise InputError(
            f"resolution must be a positive finite number of radians, got {resolution}"
        )
    t0 = time.perf_counter()
    violations: list[Violation] = []

    def report(n_states: int, motion: bool, coarse: list[int]) -> ValidationReport:
        vs = sort_violations(violations)
        return ValidationReport(
            not vs, vs, n_states, motion, tuple(coarse), time.perf_counter() - t0
        )

    def fail(msg: str) -> ValidationReport:
        violations.append(Violation(-1, "plan", "plan", 0, "format", msg))
        return report(0, False, [])

    if not isinstance(plan, dict):
        return fail("the plan is not a JSON object")
    try:
        check_plan_version(plan)
        header = parse_plan_header(plan)
    except InputError as exc:
        return fail(str(exc).removeprefix("plan: "))
    try:
        spec = header.robot
        T_world_base = np.array(spec.base_pose, dtype=np.float64)
        if robot is None or not robot.matches(spec, base_dir):
            robot = ReplayRobot(spec, base_dir)
        scene = ReplayScene(robot, T_world_base, header.world, header.objects)
    except PlanFormatError as exc:
        return fail(str(exc))
    actions = header.actions

    replayer = Replayer(scene, resolution, pos_tol, rot_tol)
    violations += _start_overlaps(scene).out
    coarse: list[int] = []
    unknown: set[str] = set()  # objects whose pose is unknown after an unreadable action
    moved: set[str] = set()  # objects an action moves (the others stay at their starts)
    names: list[str] = []
    q_prev = None
    for a, raw in enumerate(actions):
        name = str(raw.get("name", f"action {a}")) if isinstance(raw, dict) else f"action {a}"
        names.append(name)
        c = Collector(a, name)
        obj = raw.get("object") if isinstance(raw, dict) else None
        obj = obj if isinstance(obj, str) else None
        where = f"actions[{a}]."
        try:
            try:
                action = parse_plan_action(raw, a)
            except InputError as exc:
                raise PlanFormatError(str(exc).removeprefix("plan: ")) from None
            obj = action.object
            if obj not in scene.objects:
                raise PlanFormatError(
                    f"{where}object: {obj!r} is not among the plan's objects "
                    f"({', '.join(scene.objects) or 'none'})"
                )
            moved.add(obj)
            keys = parse_keyposes(action, robot.n_arm, where)
            grasps = parse_grasps(action)
            replayer.check_keyposes(c, keys, grasps, obj)
            if action.trajectory is None:
                coarse.append(a)
                wp = coarse_waypoints(keys)
            else:
                wp = trajectory_waypoints(action.trajectory, keys, robot.n_arm, where)
            check_replay_size(wp, resolution, f"action {a} ({name})")
            if q_prev is not None:
                dq = float(np.max(np.abs(wp.Q[0] - q_prev)))
                if dq > Q_MATCH_TOL:
                    c.add(
                        "start",
                        0,
                        "start",
                        f"the robot starts {dq:.3g} rad away from where the previous action ended",
                    )
            q_prev = wp.Q[-1]
            if check_times(c, wp):
                check_speeds(c, wp, robot)
            replayer.check_waypoints(c, wp, keys, grasps)
            replayer.replay(c, wp, keys, grasps, obj)
        except PlanFormatError as exc:
            c.add("plan", 0, "format", str(exc))
            unknown.add(obj if obj is not None else "")
            if obj is None or obj not in scene.objects:
                unknown.update(scene.objects)
        c.flush()
        violations += c.out

    if header.symbolic_plan is not None:
        problem = order_problem(header.symbolic_plan, names)
        if problem:
            violations.append(Violation(-1, "plan", "symbolic_plan", 0, "order", problem))

    for name, o in scene.objects.items():
        # every object with a goal pose must end there, whatever the actions (none included)
        if o.T_goal is None or name in unknown:
            continue
        e_p, e_r = pose_error(scene.T_rest[name], o.T_goal)
        if e_p > pos_tol or e_r > rot_tol:
            violations.append(
                Violation(
                    -1,
                    "plan",
                    "end",
                    len(actions),
                    "goal",
                    f"{name} ends {1000 * e_p:.1f} mm / {e_r:.3f} rad from its goal pose"
                    + ("" if name in moved else " (no action moves it: it stays at its start)"),
                )
            )
    return report(replayer.n_states, not coarse, coarse)
