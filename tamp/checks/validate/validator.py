"""The entry point :func:`validate_plan`: read the plan, build the scene, replay every action,
check the goals."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError
from tamp.checks.validate.action_checks import ActionChecks
from tamp.checks.validate.arms import ArmActionChecks, load_arms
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
from tamp.formats import PlanAction, check_plan_version, parse_plan_header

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

    def report(
        n_states: int, motion: bool, coarse: list[int], per_arm: dict[str, int] | None = None
    ) -> ValidationReport:
        vs = sort_violations(violations)
        return ValidationReport(
            not vs, vs, n_states, motion, tuple(coarse), time.perf_counter() - t0, False, per_arm
        )

    checks: _ActionChecks | ArmActionChecks
    try:
        header, robot, scene = _open_plan(plan, robot, base_dir)
        if header.arms is not None:  # a plan of several arms (tamp.checks.validate.arms)
            robots = load_arms(header, robot, base_dir)
            checks = ArmActionChecks(header, robots, resolution, pos_tol, rot_tol)
            scene = checks.scene
        else:
            checks = _ActionChecks(Replayer(scene, resolution, pos_tol, rot_tol), robot, resolution)
    except PlanFormatError as exc:
        violations.append(Violation(-1, "plan", "plan", 0, "format", str(exc)))
        return report(0, False, [])
    actions = header.actions
    violations += _start_overlaps(scene).out
    for a, raw in enumerate(actions):
        violations += checks.check(a, raw)
    if header.symbolic_plan is not None:
        problem = order_problem(header.symbolic_plan, checks.names)
        if problem:
            violations.append(Violation(-1, "plan", "symbolic_plan", 0, "order", problem))
    violations += _goal_violations(scene, checks, len(actions), pos_tol, rot_tol)
    if isinstance(checks, ArmActionChecks):
        return report(checks.n_states, not checks.coarse, checks.coarse, dict(checks.moving))
    return report(checks.replayer.n_states, not checks.coarse, checks.coarse)


def _open_plan(plan, robot: ReplayRobot | None, base_dir):
    """``(header, robot, scene)`` of ``plan``: its parsed header (actions unparsed), the
    replay robot (``robot`` when it matches the plan's) and the replay scene.

    Raises:
        PlanFormatError: not a plan of the current version, or a header that does not parse.
    """
    if not isinstance(plan, dict):
        raise PlanFormatError("the plan is not a JSON object")
    try:
        check_plan_version(plan)
        header = parse_plan_header(plan)
    except InputError as exc:
        raise PlanFormatError(str(exc).removeprefix("plan: ")) from None
    spec = header.robot
    T_world_base = np.array(spec.base_pose, dtype=np.float64)
    if robot is None or not robot.matches(spec, base_dir):
        robot = ReplayRobot(spec, base_dir)
    scene = ReplayScene(robot, T_world_base, header.world, header.objects)
    return header, robot, scene


class _ActionChecks(ActionChecks):
    """The checks of a plan's actions, one after the other, and what they leave: the action
    names, the actions without a trajectory (``coarse``), the objects an action moves, those
    whose pose is unknown after an unreadable action, and the configuration the last one
    ended at."""

    def __init__(self, replayer: Replayer, robot: ReplayRobot, resolution: float) -> None:
        self.replayer = replayer
        self.scene = replayer.scene
        self.robot = robot
        self.resolution = resolution
        super().__init__()
        self.q_prev = None

    def _replay(self, c: Collector, a: int, action: PlanAction, name: str) -> None:
        """Check the parsed action ``a``: its object, key poses, waypoints, times, speeds, and
        its replay.

        Raises:
            PlanFormatError: a field of the action is missing, malformed or inconsistent.
        """
        where = f"actions[{a}]."
        obj = action.object
        scene, robot = self.scene, self.robot
        if obj not in scene.objects:
            raise PlanFormatError(
                f"{where}object: {obj!r} is not among the plan's objects "
                f"({', '.join(scene.objects) or 'none'})"
            )
        self.moved.add(obj)
        keys = parse_keyposes(action, robot.n_arm, where)
        grasps = parse_grasps(action)
        self.replayer.check_keyposes(c, keys, grasps, obj)
        if action.trajectory is None:
            self.coarse.append(a)
            wp = coarse_waypoints(keys)
        else:
            wp = trajectory_waypoints(action.trajectory, keys, robot.n_arm, where)
        check_replay_size(wp, self.resolution, f"action {a} ({name})")
        if self.q_prev is not None:
            dq = float(np.max(np.abs(wp.Q[0] - self.q_prev)))
            if dq > Q_MATCH_TOL:
                c.add(
                    "start",
                    0,
                    "start",
                    f"the robot starts {dq:.3g} rad away from where the previous action ended",
                )
        self.q_prev = wp.Q[-1]
        if check_times(c, wp):
            check_speeds(c, wp, robot)
        self.replayer.check_waypoints(c, wp, keys, grasps)
        self.replayer.replay(c, wp, keys, grasps, obj)


def _goal_violations(
    scene: ReplayScene,
    checks: _ActionChecks | ArmActionChecks,
    n_actions: int,
    pos_tol: float,
    rot_tol: float,
) -> list[Violation]:
    """Every object with a goal pose must end there, whatever the actions (none included)."""
    out: list[Violation] = []
    for name, o in scene.objects.items():
        if o.T_goal is None or name in checks.unknown:
            continue
        e_p, e_r = pose_error(scene.T_rest[name], o.T_goal)
        if e_p > pos_tol or e_r > rot_tol:
            out.append(
                Violation(
                    -1,
                    "plan",
                    "end",
                    n_actions,
                    "goal",
                    f"{name} ends {1000 * e_p:.1f} mm / {e_r:.3f} rad from its goal pose"
                    + (
                        ""
                        if name in checks.moved
                        else " (no action moves it: it stays at its start)"
                    ),
                )
            )
    return out
