"""One object of a scene reoriented from its start to its goal: regrasp planning, motions and
validation (``tamp reorient`` and the planning service's ``POST /reorient``).

The scene's other objects stay where they start and are obstacles for the regrasp planner
and the motion planner; only the named object is moved to its goal. The plan has the layout of
:mod:`tamp.core.plan_io` with one action ``reorient <name>`` plus the top-level ``object``,
``regrasps`` and ``keyposes`` of a one-action plan.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field

from lowlevel.errors import LowLevelError, MidLevelError
from lowlevel.trajectory import ActionTrajectory
from midlevel.dual_regrasp import DualPlan
from midlevel.regrasp_search import RegraspFailure, RegraspPlan
from tamp.checks.validate import ValidationReport, validate_plan
from tamp.core.arms_motion import ArmsTrajectory
from tamp.core.motion import plan_action_motion
from tamp.core.plan import Plan, PlanAction, describe_world
from tamp.core.plan_io import plan_json
from tamp.core.reorient_arms import plan_object_with_arms
from tamp.core.scene import Scene, load_scene
from tamp.core.task_checks import build_checked_world
from tamp.core.world import World

__all__ = ["ReorientOutcome", "reorient_object"]


@dataclass(frozen=True)
class ReorientOutcome:
    """What :func:`reorient_object` planned.

    Attributes:
        object_name: the object moved.
        plan_json: the plan file's content (a JSON-ready dict, absolute file references),
            :func:`tamp.core.plan_io.plan_json` of ``plan``.
        result: the mid-level :class:`~midlevel.regrasp_search.RegraspPlan` (key poses, path,
            graph); with several arms, the :class:`~midlevel.dual_regrasp.DualPlan`.
        trajectory: the :class:`~lowlevel.trajectory.ActionTrajectory` (several arms: the
            :class:`~tamp.core.arms_motion.ArmsTrajectory`), or None without motion.
        validation: the validator's :class:`~tamp.checks.validate.ValidationReport` of ``plan``, or
            None without motion (key poses alone are not validated here).
        seconds: seconds of planning (regrasp and motion), validation excluded.
        world: the :class:`~tamp.core.world.World` used (for pictures and the viewer).
        plan: the :class:`~tamp.core.plan.Plan`: one action ``reorient <name>``.
    """

    object_name: str
    plan_json: dict
    result: RegraspPlan | DualPlan
    trajectory: ActionTrajectory | ArmsTrajectory | None
    validation: ValidationReport | None
    seconds: float
    world: World | None = field(default=None, repr=False, compare=False)
    plan: Plan | None = field(default=None, repr=False, compare=False)

    @property
    def regrasps(self) -> int:
        """Regrasps on the way (with several arms: handovers and table regrasps)."""
        r = self.result
        if isinstance(r, DualPlan):
            return r.handovers + r.table_regrasps
        return int(r.regrasps)

    @property
    def path(self) -> tuple[str, ...]:
        """The regrasp graph's path (with several arms: the steps, each naming its arm)."""
        r = self.result
        if isinstance(r, DualPlan):
            return tuple(str(step) for step in r.steps)
        return tuple(r.path.nodes)

    def summary_line(self) -> str:
        """``<object>: N regrasp(s), K key poses, path a -> b (S s)`` (with several arms:
        ``N handover(s), M table regrasp(s)`` and the steps)."""
        r = self.result
        if isinstance(r, DualPlan):
            return (
                f"{self.object_name}: {r.handovers} handover(s), {r.table_regrasps} table "
                f"regrasp(s), {len(r.keyposes)} key poses, arms {', '.join(r.arms_used)}; "
                f"{'; '.join(self.path)} ({self.seconds:.2f} s)"
            )
        return (
            f"{self.object_name}: {r.regrasps} regrasp(s), {len(r.keyposes)} key poses, "
            f"path {' -> '.join(r.path.nodes)} ({self.seconds:.2f} s)"
        )

    def validation_line(self) -> str | None:
        """``trajectory: N waypoints; validation: ...``, or None without motion."""
        if self.validation is None or self.trajectory is None:
            return None
        first = self.validation.summary().splitlines()[0]
        return f"trajectory: {len(self.trajectory)} waypoints; validation: {first}"

    def check(self) -> None:
        """Raise when the planned motion fails validation.

        Raises:
            LowLevelError: naming the object and the first violation.
        """
        if self.validation is not None and not self.validation.ok:
            raise LowLevelError(
                f"reorient {self.object_name}: the planned motion fails validation: "
                f"{self.validation.violations[0].line()}"
            )

    def summary(self) -> dict:
        """A JSON-ready summary: object, regrasps, key poses, path, waypoints, validity."""
        return {
            "object": self.object_name,
            "regrasps": self.regrasps,
            "keyposes": len(self.result.keyposes),
            "path": list(self.path),
            "waypoints": None if self.trajectory is None else len(self.trajectory),
            "valid": None if self.validation is None else bool(self.validation.ok),
            "validation": None if self.validation is None else self.validation.summary(),
            "seconds": self.seconds,
        }


def reorient_object(
    scene: str | os.PathLike | Scene | object,
    object_name: str,
    motion: bool = True,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    t_start: float | None = None,
) -> ReorientOutcome:
    """Plan the key poses (and, with ``motion``, the trajectories) that take ``object_name``
    of ``scene`` from its start to its goal; validate the plan when motion is planned.

    Args:
        scene: a scene file path or a parsed :class:`~tamp.core.scene.Scene`.
        object_name: the object to move; the others are obstacles at their starts.
        motion: plan the joint trajectories and validate the plan.
        cache_dir, use_cache: the result cache (see :mod:`midlevel.cache`).
        t_start: :func:`time.perf_counter` origin of ``seconds`` (default: the call).

    Returns:
        a :class:`ReorientOutcome`; call :meth:`ReorientOutcome.check` to raise on a plan
        that fails validation.

    Raises:
        InputError: a missing or bad scene, an unknown object.
        MidLevelError: the object has no goal, or the regrasp planner found no plan.
        LowLevelError: no motion for a segment.
    """
    t0 = time.perf_counter() if t_start is None else t_start
    if isinstance(scene, Scene):
        parsed, shown = scene, str(scene.path) if scene.path is not None else "the scene"
    elif isinstance(scene, str | os.PathLike):
        parsed, shown = load_scene(scene), os.fspath(scene)
    else:
        raise TypeError(f"scene: a scene file path or a Scene, not {type(scene).__name__}")
    spec = parsed.object(object_name)
    if spec.T_world_goal is None:
        raise MidLevelError(f"object {object_name!r} has no goal pose in {shown}")
    world = build_checked_world(parsed, cache_dir=cache_dir, use_cache=use_cache)
    if len(world.arms) > 1:
        dual, arms_trajectory, plan = plan_object_with_arms(world, object_name, motion)
        data = plan_json(plan)
        seconds = time.perf_counter() - t0
        report = validate_plan(data) if motion else None
        return ReorientOutcome(
            object_name, data, dual, arms_trajectory, report, seconds, world, plan=plan
        )
    # the other objects stand at their starts: obstacles for the regrasp and motion planners
    others = {n: o.T_world_start for n, o in parsed.objects.items() if n != object_name}
    obstacles = world.object_scene(others) if others else None
    solver = world.solver(object_name)
    result = solver.reorient(
        spec.T_world_start,
        spec.T_world_goal,
        tuple(spec.backward),
        obstacles,
        hold=spec.hold,
        goal_region=world.goal_region(object_name),
        use_in_object=spec.use,
    )
    if isinstance(result, RegraspFailure):
        raise MidLevelError(f"reorient ({result.stage}): {result.reason}")
    trajectory = None
    if motion:
        trajectory = plan_action_motion(world, object_name, result, obstacles=obstacles)
    action = PlanAction.from_regrasp_plan(
        f"reorient {object_name}", object_name, result, trajectory
    )
    plan = describe_world(world, goals=[object_name]).with_actions([action])
    data = plan_json(plan)
    seconds = time.perf_counter() - t0
    report = validate_plan(data) if motion else None
    return ReorientOutcome(object_name, data, result, trajectory, report, seconds, world, plan=plan)
