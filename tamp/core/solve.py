"""The three tiers end to end: task planning, regrasp planning, motion planning, validation.

:func:`solve_task` runs, for a task (a PDDL domain, a PDDL problem and the scene file that
gives the problem's objects their meshes, start and goal poses):

1. the attachment loop (:func:`tamp.core.attachment.solve_problem_with_attachments`): the task
   planner proposes an order, :class:`tamp.core.oracle.MidLevelOracle` checks every geometric
   action with the regrasp solver (objects already placed are obstacles), failures become
   learned facts and the task planner replans;
2. the low level: for every accepted action in order, joint trajectories through its key
   poses (:func:`tamp.core.motion.plan_action_motion`), with every other object where it is at
   that moment (placed objects at their goals, the others at their starts) as obstacles;
3. the plan file (:mod:`tamp.core.plan_io` layout plus ``symbolic_plan``, ``learned``, ``rounds``
   and ``timings``), written to ``out_dir/plan.json`` when asked;
4. the independent validator (:func:`tamp.checks.validate.validate_plan`) on that plan; with the
   result cache, a plan found valid before by the same validator code keeps its report
   (:mod:`tamp.core.verdicts`).

A task folder holds ``domain.pddl``, ``problem.pddl`` and ``scene.toml``, and for a plain
domain (one without the learning interface) ``geometry.toml``, the declaration of its
geometric actions (:mod:`tamp.core.compile` adds the interface from it); the PDDL object names of
the moved objects are the scene's object names.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal, Protocol, TypedDict

import tamp.core.motion as motion_tier
from lowlevel.collision import CollisionScene
from lowlevel.errors import InputError, LowLevelError
from lowlevel.trajectory import ActionTrajectory
from midlevel.cache import ResultCache
from midlevel.dual_regrasp import DualPlan
from midlevel.regrasp_search import RegraspPlan
from tamp.core.arms_motion import ArmsTrajectory
from tamp.core.attachment import AttachmentResult, LearnedFact, solve_problem_with_attachments
from tamp.core.compile import check_scene, compile_task, load_declaration
from tamp.core.learning import arm_objects, geometric_objects
from tamp.core.oracle import MIDLEVEL_STAGES, MidLevelOracle
from tamp.core.pddl import GroundAction, load_problem
from tamp.core.plan import Plan
from tamp.core.plan_io import learned_fact_json, plan_json, read_plan, solved_plan, write_plan
from tamp.core.reorient_arms import arms_motion
from tamp.core.scene import Scene, load_scene
from tamp.core.task import TaskFiles, resolve_task
from tamp.core.task_checks import build_checked_world
from tamp.core.verdicts import validate_cached
from tamp.core.world import World

if TYPE_CHECKING:  # pragma: no cover
    from unified_planning.model import Problem

    from tamp.checks.validate import ValidationReport

__all__ = [
    "TaskMemory",
    "SolvedAction",
    "TaskResult",
    "solve_task",
    "MOTION_RETRIES",
]

#: An action whose trajectory fails validation is planned again with another motion seed
#: (``seed + 1000 * attempt``) at most this many times; then the task fails with a
#: LowLevelError naming the action and the violation, and no plan is returned or left written.
MOTION_RETRIES = 2

Event = Callable[[str], None]


class TaskMemory(Protocol):
    """What a long-running process (the planning service's workers) keeps between tasks, in
    place of the three loads of :func:`solve_task`; each method must give what the plain
    function gives for the same inputs (and raise the same errors).

    * ``load_problem(domain, problem)``: :func:`tamp.core.pddl.load_problem` (the problem is not
      modified by solving: learned facts go to copies);
    * ``build_world(scene, cache_dir, use_cache)``: :func:`tamp.core.task_checks.build_checked_world`;
    * ``validate(plan, base_dir, cache)``: :func:`tamp.core.verdicts.validate_cached` (with
      ``cache`` None: :func:`tamp.checks.validate.validate_plan`).
    """

    def load_problem(self, domain: Path, problem: Path) -> Problem: ...

    def build_world(
        self, scene: Scene, cache_dir: str | os.PathLike | None, use_cache: bool
    ) -> World: ...

    def validate(
        self, plan: dict, base_dir: Path | None, cache: ResultCache | None = None
    ) -> ValidationReport: ...


@dataclass(frozen=True)
class SolvedAction:
    """One accepted geometric action.

    Attributes:
        action: the ground action, e.g. ``(pack puzzle_t slot_2)``.
        object_name: the object it moves (:attr:`~tamp.core.pddl.GroundAction.obj`).
        plan: the :class:`~midlevel.regrasp_search.RegraspPlan` (key poses, regrasps); with
            several arms the :class:`~midlevel.dual_regrasp.DualPlan`.
        trajectory: the action's :class:`~lowlevel.trajectory.ActionTrajectory` (several
            arms: the :class:`~tamp.core.arms_motion.ArmsTrajectory`), or None when motion
            planning was skipped.
        midlevel_s: seconds of the mid-level query that produced ``plan``.
        motion_s: seconds of motion planning for this action.
    """

    action: GroundAction
    object_name: str
    plan: RegraspPlan | DualPlan
    trajectory: ActionTrajectory | ArmsTrajectory | None
    midlevel_s: float = 0.0
    motion_s: float = 0.0

    @property
    def path_text(self) -> str:
        """The regrasp path (``start -> p3@s1 -> goal``; several arms: the steps)."""
        if isinstance(self.plan, DualPlan):
            return "; ".join(str(step) for step in self.plan.steps)
        return " -> ".join(self.plan.path.nodes)

    @property
    def regrasps(self) -> int:
        """Regrasps on the way (several arms: handovers and table regrasps)."""
        if isinstance(self.plan, DualPlan):
            return self.plan.handovers + self.plan.table_regrasps
        return int(self.plan.regrasps)


@dataclass(frozen=True)
class TaskResult:
    """Outcome of :func:`solve_task`.

    Attributes:
        task: the task's name.
        status: ``"solved"`` (every action planned down to motions), ``"unsolvable"``
            (the attachment loop proved that no order of the actions is geometrically
            feasible; see ``report``) or ``"undecided"`` (it ran out of rounds: not a proof).
        symbolic_plan: the accepted task plan, bookkeeping actions included.
        actions: the geometric actions with their regrasp plans and trajectories, in order.
        learned: the facts learned from geometric failures.
        rounds: task-planning calls made.
        timings: seconds per tier: ``symbolic_s``, ``midlevel_s`` (every query, rejected ones
            included), ``midlevel`` (the same split into ``grasps_s``, ``placements_s``,
            ``ik_init_s``, ``ik_regrasp_s``, ``ik_goal_s``, ``search_s``), ``motion_s``,
            ``validation_s``, ``total_s``.
        per_object: object -> seconds per mid-level stage (summed over its queries) plus
            ``motion_s``.
        plan: the :class:`~tamp.core.plan.Plan` (None when unsolvable).
        plan_json: the plan file's content, :func:`tamp.core.plan_io.plan_json` of ``plan``
            (file references absolute; None when unsolvable).
        validation: the validator's :class:`~tamp.checks.validate.ValidationReport` (None when
            unsolvable).
        report: readable summary of the attachment loop (a proof of failure when unsolvable).
        plan_path: where the plan was written, or None.
        files: the task's files.
        world: the :class:`~tamp.core.world.World` used (for pictures).
    """

    task: str
    status: Literal["solved", "unsolvable", "undecided"]
    symbolic_plan: tuple[GroundAction, ...]
    actions: tuple[SolvedAction, ...]
    learned: tuple[LearnedFact, ...]
    rounds: int
    timings: dict
    per_object: dict[str, dict[str, float]]
    plan_json: dict | None
    validation: ValidationReport | None
    report: str
    plan_path: Path | None = None
    plan: Plan | None = field(default=None, repr=False, compare=False)
    files: TaskFiles | None = None
    world: World | None = field(default=None, repr=False, compare=False)

    @property
    def ok(self) -> bool:
        """Solved and, when validated, valid."""
        return self.status == "solved" and (
            self.validation is None or bool(getattr(self.validation, "ok", False))
        )

    @property
    def order(self) -> tuple[str, ...]:
        """The moved objects in the order of the accepted plan."""
        return tuple(a.object_name for a in self.actions)

    def summary(self) -> dict:
        """A JSON-ready summary (what ``tamp solve --json`` prints)."""
        return {
            "task": self.task,
            "status": self.status,
            "valid": None if self.validation is None else bool(self.validation.ok),
            "rounds": self.rounds,
            "plan": [str(a.action) for a in self.actions],
            "symbolic_plan": [str(a) for a in self.symbolic_plan],
            "regrasps": {a.object_name: a.regrasps for a in self.actions},
            "learned": [learned_fact_json(f) for f in self.learned],
            "timings": self.timings,
            "per_object": self.per_object,
            "plan_file": None if self.plan_path is None else str(self.plan_path),
            "validation": None if self.validation is None else self.validation.summary(),
            "report": self.report,
        }


def solve_task(
    task: str | os.PathLike | TaskFiles | Sequence[str | os.PathLike | None],
    motion: bool = True,
    seed: int = 0,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    on_event: Event | None = None,
    out_dir: str | os.PathLike | None = None,
    max_rounds: int = 20,
    engine: str = "fast-downward",
    *,
    memory: TaskMemory | None = None,
) -> TaskResult:
    """Solve a task with all three tiers, write and validate its plan.

    Args:
        task: a task folder (``domain.pddl``, ``problem.pddl``, ``scene.toml``, optionally
            ``geometry.toml``), a ``(domain, problem, scene)`` triple of paths (a quadruple
            with the geometry declaration) or a :class:`TaskFiles` (see :func:`resolve_task`).
        motion: plan the joint trajectories (low level); without it the plan holds key poses
            only and the validator replays them as straight joint-space segments.
        seed: seed of the motion planner.
        cache_dir, use_cache: the grasp/placement result cache (see :mod:`midlevel.cache`).
        on_event: called with one progress line per step (tier, action, counts), or None.
        out_dir: write ``plan.json`` there (created if needed), or None.
        max_rounds: at most this many task-planning calls.
        engine: the task planner (a unified-planning engine name).
        memory: parsed problems, built worlds and validation reports kept from earlier tasks
            (:class:`TaskMemory`), or None to load, build and validate afresh.

    Returns:
        a :class:`TaskResult`; ``status`` is ``"unsolvable"`` when no order of the actions
        is geometrically feasible (``report`` says what was learned).

    Raises:
        InputError: missing files, bad scene, a bad geometry declaration (naming its key),
            PDDL objects missing from the scene, an unstable
            or overlapping start (:func:`tamp.core.task_checks.check_start_state`).
        SymbolicError: a PDDL error (naming the file and line), a planner failure.
        MidLevelError: the mid-level failed on an action (e.g. no grasp at all).
        LowLevelError: no motion for a segment of an accepted action, or no trajectory of an
            action that passes validation after :data:`MOTION_RETRIES` more seeds (named in
            the message, with the violation).
    """
    emit = on_event if on_event is not None else (lambda _msg: None)
    t_start = time.perf_counter()
    files = resolve_task(task)
    # looked up when called, so that a caller (or a test) may substitute the motion tier's entry
    plan_motion = motion_tier.plan_action_motion if motion else None
    problem, scene, world = _load(files, emit, memory, cache_dir, use_cache)
    oracle = MidLevelOracle(world, on_event=emit, movable=geometric_objects(problem))
    result_cache = ResultCache(cache_dir) if use_cache else None
    att = solve_problem_with_attachments(
        problem,
        oracle,
        max_rounds=max_rounds,
        engine=engine,
        on_event=lambda msg: emit(f"symbolic: {msg.strip()}"),
        result_cache=result_cache,
    )
    per_object = {name: dict(row) for name, row in oracle.object_timings().items()}
    timings = _tier_timings(att, oracle, per_object)
    record: _Record = {"task": files.name, "learned": att.learned, "rounds": att.rounds,
                       "timings": timings, "per_object": per_object, "report": att.report,
                       "files": files, "world": world}  # fmt: skip
    if att.status != "solved":
        timings["total_s"] = time.perf_counter() - t_start
        return TaskResult(status=att.status, symbolic_plan=(), actions=(), plan_json=None,
                          validation=None, **record)  # fmt: skip
    _check_held_goal(files, scene, att.plan)
    motions = _Motions(world, scene, plan_motion, seed, emit, timings)
    actions = motions.plan_all(att, oracle, per_object)
    plan, data, validation, plan_path = _write_and_validate(
        world, actions, att, timings, motions, out_dir, memory, result_cache, emit
    )
    timings["validation_s"] = motions.validation_s
    timings["total_s"] = time.perf_counter() - t_start
    data["timings"] = timings
    if plan_path is not None:
        write_plan(plan_path, data)  # the same plan, with the final timings
    return TaskResult(
        status="solved", symbolic_plan=att.symbolic_plan, actions=tuple(actions),
        plan_json=data, validation=validation, plan_path=plan_path, plan=plan, **record,
    )  # fmt: skip


class _Record(TypedDict):
    """The fields of a :class:`TaskResult` known once the attachment loop has run."""

    task: str
    learned: tuple[LearnedFact, ...]
    rounds: int
    timings: dict
    per_object: dict[str, dict[str, float]]
    report: str
    files: TaskFiles
    world: World


def _tier_timings(att: AttachmentResult, oracle: MidLevelOracle, per_object: dict) -> dict:
    """Seconds per tier so far: symbolic, mid-level (and its stages), with motion,
    validation and the total still to come."""
    midlevel_split = {
        k: float(sum(row.get(k, 0.0) for row in per_object.values())) for k in MIDLEVEL_STAGES
    }
    return {
        "symbolic_s": float(att.symbolic_time_s),
        "midlevel_s": oracle.total_seconds(),
        "midlevel": midlevel_split,
        "motion_s": 0.0,
        "validation_s": 0.0,
        "total_s": 0.0,
    }


def _load(
    files: TaskFiles,
    emit: Event,
    memory: TaskMemory | None,
    cache_dir: str | os.PathLike | None,
    use_cache: bool,
) -> tuple[Problem, Scene, World]:
    """The task's problem (compiled for a plain domain), scene and checked world.

    Raises:
        InputError: a bad scene or declaration, PDDL objects missing from the scene, an
            unstable or overlapping start.
    """
    compiled = None
    if files.geometry is not None:  # a plain domain: the compiler adds the learning interface
        compiled = compile_task(files.domain, files.problem, load_declaration(files.geometry))
        problem = compiled.problem
        for note in compiled.notes():
            emit(f"symbolic: {note}")
    elif memory is not None:
        problem = memory.load_problem(files.domain, files.problem)
    else:
        problem = load_problem(files.domain, files.problem)
    scene = load_scene(files.scene)
    if compiled is not None:
        check_scene(compiled, scene, files.scene)
    moved = geometric_objects(problem)
    missing = [o for o in moved if o not in scene.objects]
    if missing:
        raise InputError(
            f"{files.scene}: no [objects.<name>] entry for the PDDL objects {', '.join(missing)} "
            f"of {files.problem.name} (scene objects: {', '.join(sorted(scene.objects)) or 'none'})"
        )
    arms = arm_objects(problem)
    lacking = [a for a in arms if a not in scene.arm_names]
    if lacking:
        raise InputError(
            f"{files.problem.name} names the arm(s) {', '.join(lacking)}, which {files.scene} "
            f"lacks (its arms: {', '.join(scene.arm_names)}; [[robots]] entries' arm names)"
        )
    if memory is not None:
        world = memory.build_world(scene, cache_dir, use_cache)
    else:
        world = build_checked_world(scene, cache_dir=cache_dir, use_cache=use_cache)
    return problem, scene, world


def _check_held_goal(files: TaskFiles, scene: Scene, plan: Sequence[GroundAction]) -> None:
    """A held goal keeps the hand busy: it must be the task plan's last action.

    Raises:
        InputError: a held goal before the last action.
    """
    held = [i for i, a in enumerate(plan) if scene.object(a.obj).hold]
    if held and held != [len(plan) - 1]:
        names = ", ".join(plan[i].obj for i in held)
        raise InputError(
            f'{files.scene}: {names} has a held goal (goal_kind = "hold") but the task plan '
            f"{' '.join(str(a) for a in plan)} does not end with it: a held goal keeps the "
            "hand busy, so a task may hold one object only, as its last action"
        )


class _Motions:
    """The low level of a solved task: each accepted action's trajectory, with every other
    object where it is at that moment (placed objects at their goals, the others at their
    starts) as obstacles; an action is planned again with another seed when its trajectory
    fails validation."""

    def __init__(
        self,
        world: World,
        scene: Scene,
        plan_motion: Callable[..., ActionTrajectory] | None,
        seed: int,
        emit: Event,
        timings: dict,
    ) -> None:
        self.world = world
        self.scene = scene
        self.plan_motion = plan_motion
        self.seed = seed
        self.emit = emit
        self.timings = timings
        self.start_poses = {name: o.T_world_start for name, o in scene.objects.items()}
        self.retries: dict[int, int] = {}
        self.validation_s = 0.0

    def _others(self, actions: Sequence[SolvedAction], i: int, name: str) -> CollisionScene:
        """The collision scene of every object but ``name`` before action ``i``."""
        placed = dict(self.start_poses)
        for prev in actions[:i]:
            goal = self.scene.object(prev.object_name).T_world_goal
            assert goal is not None, "the oracle accepts only the actions of objects with goals"
            placed[prev.object_name] = goal
        return self.world.object_scene({n: T for n, T in placed.items() if n != name})

    def _plan(
        self,
        ground: GroundAction,
        name: str,
        plan: RegraspPlan | DualPlan,
        others: CollisionScene,
        seed: int,
    ) -> ActionTrajectory | ArmsTrajectory:
        assert self.plan_motion is not None, "motions are planned only with a motion tier"
        try:
            if isinstance(plan, DualPlan):
                return arms_motion(self.world, name, plan, others, seed)
            return self.plan_motion(self.world, name, plan, obstacles=others, seed=seed)
        except LowLevelError as exc:
            raise LowLevelError(f"motion planning for {ground} failed: {exc}") from exc

    def plan_all(
        self, att: AttachmentResult, oracle: MidLevelOracle, per_object: dict[str, dict[str, float]]
    ) -> list[SolvedAction]:
        """Every accepted action in plan order, with its trajectory when motion is planned."""
        actions: list[SolvedAction] = []
        for i, (ground, feasible) in enumerate(zip(att.plan, att.results, strict=True)):
            name = ground.obj
            plan = feasible.payload
            assert isinstance(plan, RegraspPlan | DualPlan), "the oracle accepts with a plan"
            query = oracle.query(ground, tuple(a.obj for a in att.plan[:i]))
            trajectory = None
            t0 = time.perf_counter()
            if self.plan_motion is not None:
                trajectory = self._plan(
                    ground, name, plan, self._others(actions, i, name), self.seed
                )
                n_segments = (
                    sum(len(t.segments) for t in trajectory.arms.values())
                    if isinstance(trajectory, ArmsTrajectory)
                    else len(trajectory.segments)
                )
                self.emit(
                    f"motion: {ground} ... {n_segments} segments, "
                    f"{len(trajectory)} waypoints ({time.perf_counter() - t0:.1f} s)"
                )
            elapsed = time.perf_counter() - t0
            self.timings["motion_s"] += elapsed
            per_object.setdefault(name, {k: 0.0 for k in MIDLEVEL_STAGES})["motion_s"] = elapsed
            actions.append(SolvedAction(ground, name, plan, trajectory, query.seconds, elapsed))
            self.retries[i] = 0
        return actions

    def replan_failing(
        self,
        actions: list[SolvedAction],
        validation: ValidationReport,
        plan_path: Path | None,
    ) -> None:
        """Plan the actions that fail ``validation`` again with the next seed.

        Raises:
            LowLevelError: an action failed :data:`MOTION_RETRIES` times already, or the
                violations name no action (the plan file is removed).
        """
        bad = sorted({v.action for v in validation.violations if v.action >= 0})
        first = next(iter(validation.violations), None)
        worst = next((i for i in bad if self.retries[i] >= MOTION_RETRIES), None)
        if not bad or worst is not None:
            i = bad[0] if worst is None else worst
            v = next((v for v in validation.violations if v.action == i), first)
            if plan_path is not None:
                plan_path.unlink(missing_ok=True)  # never leave an invalid plan behind
            tries = self.retries.get(i, 0) + 1
            raise LowLevelError(
                f"motion planning for {actions[i].action if bad else 'the plan'} gives no valid "
                f"trajectory ({tries} seed{'s' if tries > 1 else ''} tried): "
                f"{v.line() if v is not None else validation.summary().splitlines()[0]}"
            )
        for i in bad:
            self.retries[i] += 1
            a = actions[i]
            v = next(v for v in validation.violations if v.action == i)
            self.emit(
                f"motion: {a.action} fails validation ({v.segment}: {v.detail}); planning again"
            )
            t0 = time.perf_counter()
            others = self._others(actions, i, a.object_name)
            seed = self.seed + 1000 * self.retries[i]
            trajectory = self._plan(a.action, a.object_name, a.plan, others, seed)
            elapsed = time.perf_counter() - t0
            self.timings["motion_s"] += elapsed
            actions[i] = SolvedAction(
                a.action, a.object_name, a.plan, trajectory, a.midlevel_s, a.motion_s + elapsed
            )


def _write_and_validate(
    world: World,
    actions: list[SolvedAction],
    att: AttachmentResult,
    timings: dict,
    motions: _Motions,
    out_dir: str | os.PathLike | None,
    memory: TaskMemory | None,
    result_cache: ResultCache | None,
    emit: Event,
) -> tuple[Plan, dict, ValidationReport, Path | None]:
    """Write the plan (when ``out_dir`` is given), validate it as written and plan an invalid
    action's motion again until the plan is valid; ``(plan, its JSON, report, plan path)``."""
    plan_path = None
    while True:
        plan = solved_plan(world, actions, att, timings)
        data = plan_json(plan)
        if out_dir is not None:
            plan_path = write_plan(Path(out_dir) / "plan.json", data)
            emit(f"plan: wrote {plan_path}")
            replay = read_plan(plan_path)
            base_dir = plan_path.parent
        else:
            replay = json.loads(json.dumps(data))
            base_dir = None
        t0 = time.perf_counter()
        if memory is not None:
            validation = memory.validate(replay, base_dir, cache=result_cache)
        else:
            validation = validate_cached(replay, base_dir, result_cache)
        motions.validation_s += time.perf_counter() - t0
        kept = ", the verdict of the same plan kept in the cache" if validation.cached else ""
        emit(
            f"validation: {validation.summary().splitlines()[0]} "
            f"({time.perf_counter() - t0:.1f} s{kept})"
        )
        if validation.ok or motions.plan_motion is None:
            return plan, data, validation, plan_path
        motions.replan_failing(actions, validation, plan_path)
