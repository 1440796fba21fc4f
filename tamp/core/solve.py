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
from typing import Literal, Protocol

from lowlevel.errors import InputError, LowLevelError
from lowlevel.trajectory import ActionTrajectory
from tamp.core.attachment import LearnedFact
from tamp.core.compile import GEOMETRY_FILE
from tamp.core.pddl import GroundAction

__all__ = [
    "TaskFiles",
    "TaskMemory",
    "ActionResult",
    "TaskResult",
    "resolve_task",
    "solve_task",
    "TASK_FILES",
    "GEOMETRY_FILE",
]

#: File names of a task folder (and, for a plain domain, :data:`GEOMETRY_FILE`).
TASK_FILES = ("domain.pddl", "problem.pddl", "scene.toml")

#: An action whose trajectory fails validation is planned again with another motion seed
#: (``seed + 1000 * attempt``) at most this many times; then the task fails with a
#: LowLevelError naming the action and the violation, and no plan is returned or left written.
MOTION_RETRIES = 2

Event = Callable[[str], None]


@dataclass(frozen=True)
class TaskFiles:
    """The files of a task and its name (the folder name, or the problem file stem);
    ``geometry`` is the declaration of a plain domain's geometric actions, or None."""

    name: str
    domain: Path
    problem: Path
    scene: Path
    geometry: Path | None = None


def resolve_task(
    task: str | os.PathLike | TaskFiles | Sequence[str | os.PathLike],
) -> TaskFiles:
    """A :class:`TaskFiles` from a task folder, a ``(domain, problem, scene)`` triple, a
    ``(domain, problem, scene, geometry)`` quadruple or itself. A folder's or the domain's
    folder's ``geometry.toml`` is the task's declaration when it exists; a quadruple's
    ``geometry`` None says there is none (nothing is looked for beside the domain).

    Raises:
        InputError: the folder or a file does not exist.
    """
    if isinstance(task, TaskFiles):
        files = task
    elif isinstance(task, str | os.PathLike):
        folder = Path(task)
        if not folder.is_dir():
            raise InputError(
                f"task folder not found: {folder} (a task folder holds {', '.join(TASK_FILES)})"
            )
        missing = [f for f in TASK_FILES if not (folder / f).is_file()]
        if missing:
            raise InputError(f"task folder {folder} lacks {', '.join(missing)}")
        name = folder.resolve().name
        geometry = folder / GEOMETRY_FILE
        files = TaskFiles(
            name, *(folder / f for f in TASK_FILES), geometry if geometry.is_file() else None
        )
    else:
        parts = [None if x is None else Path(x) for x in task]
        if len(parts) not in (3, 4) or None in parts[:3]:
            raise InputError(
                "a task is a folder or three paths: domain, problem, scene (and a geometry "
                "declaration)"
            )
        d, p, s = parts[:3]
        g = parts[3] if len(parts) == 4 else d.parent / GEOMETRY_FILE
        files = TaskFiles(
            p.parent.resolve().name if p.stem == "problem" else p.stem,
            d, p, s, g if len(parts) == 4 or g.is_file() else None,
        )  # fmt: skip
    for label, path in (("domain", files.domain), ("problem", files.problem)):
        if not Path(path).is_file():
            raise InputError(f"PDDL {label} file not found: {path}")
    if not Path(files.scene).is_file():
        raise InputError(f"scene file not found: {files.scene}")
    if files.geometry is not None and not Path(files.geometry).is_file():
        raise InputError(f"geometry declaration not found: {files.geometry}")
    return files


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

    def load_problem(self, domain: Path, problem: Path) -> object: ...

    def build_world(
        self, scene: object, cache_dir: str | os.PathLike | None, use_cache: bool
    ) -> object: ...

    def validate(self, plan: dict, base_dir: Path | None, cache: object = None) -> object: ...


@dataclass(frozen=True)
class ActionResult:
    """One accepted geometric action.

    Attributes:
        action: the ground action, e.g. ``(pack puzzle_t slot_2)``.
        object_name: the object it moves (:attr:`~tamp.core.pddl.GroundAction.obj`).
        plan: the :class:`~midlevel.regrasp.RegraspPlan` (key poses, regrasps).
        trajectory: the action's :class:`~lowlevel.trajectory.ActionTrajectory`, or None
            when motion planning was skipped.
        midlevel_s: seconds of the mid-level query that produced ``plan``.
        motion_s: seconds of motion planning for this action.
    """

    action: GroundAction
    object_name: str
    plan: object
    trajectory: ActionTrajectory | None
    midlevel_s: float = 0.0
    motion_s: float = 0.0

    @property
    def regrasps(self) -> int:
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
        plan_json: the plan file's content (None when unsolvable).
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
    actions: tuple[ActionResult, ...]
    learned: tuple[LearnedFact, ...]
    rounds: int
    timings: dict
    per_object: dict[str, dict[str, float]]
    plan_json: dict | None
    validation: object | None
    report: str
    plan_path: Path | None = None
    files: TaskFiles | None = None
    world: object = field(default=None, repr=False, compare=False)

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
            "learned": [_fact_json(f) for f in self.learned],
            "timings": self.timings,
            "per_object": self.per_object,
            "plan_file": None if self.plan_path is None else str(self.plan_path),
            "validation": None if self.validation is None else self.validation.summary(),
            "report": self.report,
        }


def _fact_json(fact: LearnedFact) -> dict:
    return {"text": fact.text, "pddl": fact.pddl, "round": fact.round}


def solve_task(
    task: str | os.PathLike | TaskFiles | Sequence[str | os.PathLike],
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
    from tamp.core.attachment import solve_problem_with_attachments
    from tamp.core.learning import geometric_objects
    from tamp.core.oracle import MIDLEVEL_STAGES, MidLevelOracle
    from tamp.core.pddl import load_problem
    from tamp.core.scene import load_scene
    from tamp.core.task_checks import build_checked_world

    emit = on_event if on_event is not None else (lambda _msg: None)
    t_start = time.perf_counter()
    files = resolve_task(task)
    from tamp.core.motion import plan_action_motion

    plan_motion = plan_action_motion if motion else None
    compiled = None
    if files.geometry is not None:  # a plain domain: the compiler adds the learning interface
        from tamp.core.compile import check_scene, compile_task, load_declaration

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
    if memory is not None:
        world = memory.build_world(scene, cache_dir, use_cache)
    else:
        world = build_checked_world(scene, cache_dir=cache_dir, use_cache=use_cache)
    oracle = MidLevelOracle(world, on_event=emit, movable=moved)
    result_cache = None
    if use_cache:
        from midlevel.cache import ResultCache

        result_cache = ResultCache(cache_dir)
    att = solve_problem_with_attachments(
        problem,
        oracle,
        max_rounds=max_rounds,
        engine=engine,
        on_event=lambda msg: emit(f"symbolic: {msg.strip()}"),
        result_cache=result_cache,
    )
    per_object = {name: dict(row) for name, row in oracle.object_timings().items()}
    midlevel_split = {
        k: float(sum(row.get(k, 0.0) for row in per_object.values())) for k in MIDLEVEL_STAGES
    }
    timings = {
        "symbolic_s": float(att.symbolic_time_s),
        "midlevel_s": oracle.total_seconds(),
        "midlevel": midlevel_split,
        "motion_s": 0.0,
        "validation_s": 0.0,
        "total_s": 0.0,
    }
    if att.status != "solved":
        timings["total_s"] = time.perf_counter() - t_start
        return TaskResult(
            task=files.name,
            status=att.status,
            symbolic_plan=(),
            actions=(),
            learned=att.learned,
            rounds=att.rounds,
            timings=timings,
            per_object=per_object,
            plan_json=None,
            validation=None,
            report=att.report,
            files=files,
            world=world,
        )

    held = [i for i, a in enumerate(att.plan) if scene.object(a.obj).hold]
    if held and held != [len(att.plan) - 1]:
        names = ", ".join(att.plan[i].obj for i in held)
        raise InputError(
            f'{files.scene}: {names} has a held goal (goal_kind = "hold") but the task plan '
            f"{' '.join(str(a) for a in att.plan)} does not end with it: a held goal keeps the "
            "hand busy, so a task may hold one object only, as its last action"
        )

    # --- low level: motions in plan order, every other object where it is ----------------------
    current = {name: o.T_world_start for name, o in scene.objects.items()}
    start_poses = dict(current)
    actions: list[ActionResult] = []
    for i, (ground, feasible) in enumerate(zip(att.plan, att.results, strict=True)):
        name = ground.obj
        plan = feasible.payload
        query = oracle.query(ground, tuple(a.obj for a in att.plan[:i]))
        trajectory = None
        t0 = time.perf_counter()
        if plan_motion is not None:
            others = world.object_scene({n: T for n, T in current.items() if n != name})
            try:
                trajectory = plan_motion(world, name, plan, obstacles=others, seed=seed)
            except LowLevelError as exc:
                raise LowLevelError(f"motion planning for {ground} failed: {exc}") from exc
            n_seg = len(trajectory.segments)
            n_q = len(trajectory)
            emit(
                f"motion: {ground} ... {n_seg} segments, {n_q} waypoints "
                f"({time.perf_counter() - t0:.1f} s)"
            )
        elapsed = time.perf_counter() - t0
        timings["motion_s"] += elapsed
        per_object.setdefault(name, {k: 0.0 for k in MIDLEVEL_STAGES})["motion_s"] = elapsed
        actions.append(ActionResult(ground, name, plan, trajectory, query.seconds, elapsed))
        current[name] = scene.object(name).T_world_goal

    # --- validation of the plan as written; an invalid action's motion is planned again ------
    from tamp.core.verdicts import validate_cached

    plan_path = None
    t_validation = 0.0
    retries = {i: 0 for i in range(len(actions))}
    while True:
        data = plan_json(world, actions, att, timings)
        if out_dir is not None:
            from tamp.core.plan_io import read_plan, write_plan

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
        t_validation += time.perf_counter() - t0
        kept = ", the verdict of the same plan kept in the cache" if validation.cached else ""
        emit(
            f"validation: {validation.summary().splitlines()[0]} "
            f"({time.perf_counter() - t0:.1f} s{kept})"
        )
        if validation.ok or plan_motion is None:
            break
        bad = sorted({v.action for v in validation.violations if v.action >= 0})
        first = next(iter(validation.violations), None)
        worst = next((i for i in bad if retries[i] >= MOTION_RETRIES), None)
        if not bad or worst is not None:
            i = bad[0] if worst is None else worst
            v = next((v for v in validation.violations if v.action == i), first)
            if plan_path is not None:
                plan_path.unlink(missing_ok=True)  # never leave an invalid plan behind
            tries = retries.get(i, 0) + 1
            raise LowLevelError(
                f"motion planning for {actions[i].action if bad else 'the plan'} gives no valid "
                f"trajectory ({tries} seed{'s' if tries > 1 else ''} tried): "
                f"{v.line() if v is not None else validation.summary().splitlines()[0]}"
            )
        for i in bad:  # plan the failing actions again with the next seed
            retries[i] += 1
            a = actions[i]
            placed = {n: T for n, T in start_poses.items()}
            for prev in actions[:i]:
                placed[prev.object_name] = scene.object(prev.object_name).T_world_goal
            others = world.object_scene({n: T for n, T in placed.items() if n != a.object_name})
            v = next(v for v in validation.violations if v.action == i)
            emit(f"motion: {a.action} fails validation ({v.segment}: {v.detail}); planning again")
            t0 = time.perf_counter()
            try:
                trajectory = plan_motion(
                    world, a.object_name, a.plan, obstacles=others, seed=seed + 1000 * retries[i]
                )
            except LowLevelError as exc:
                raise LowLevelError(f"motion planning for {a.action} failed: {exc}") from exc
            elapsed = time.perf_counter() - t0
            timings["motion_s"] += elapsed
            actions[i] = ActionResult(
                a.action, a.object_name, a.plan, trajectory, a.midlevel_s, a.motion_s + elapsed
            )
    timings["validation_s"] = t_validation
    timings["total_s"] = time.perf_counter() - t_start
    data["timings"] = timings
    if plan_path is not None:
        from tamp.core.plan_io import write_plan

        write_plan(plan_path, data)  # the same plan, with the final timings
    return TaskResult(
        task=files.name,
        status="solved",
        symbolic_plan=att.symbolic_plan,
        actions=tuple(actions),
        learned=att.learned,
        rounds=att.rounds,
        timings=timings,
        per_object=per_object,
        plan_json=data,
        validation=validation,
        report=att.report,
        plan_path=plan_path,
        files=files,
        world=world,
    )


def plan_json(world, actions: Sequence[ActionResult], att, timings: dict) -> dict:
    """The plan file of a solved task (layout of :mod:`tamp.core.plan_io` plus the task's record)."""
    from tamp.core.plan_io import action_json, world_json

    data = world_json(world)
    entries = []
    for a in actions:
        entries.append(action_json(str(a.action), a.object_name, a.plan, a.trajectory))
    data["actions"] = entries
    if len(entries) == 1:
        only = entries[0]
        data.update(object=only["object"], regrasps=only["regrasps"], keyposes=only["keyposes"])
    data["symbolic_plan"] = [str(g) for g in att.symbolic_plan]
    if att.problem is not None:  # the problem as solved: learned objects and facts included
        from tamp.core.pddl import problem_pddl

        domain, problem = problem_pddl(att.problem)
        data["pddl"] = {"domain": domain, "problem": problem}
    data["learned"] = [_fact_json(f) for f in att.learned]
    data["rounds"] = att.rounds
    data["timings"] = timings
    return data
