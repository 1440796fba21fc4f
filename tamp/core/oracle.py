"""The mid-level tier as the geometric oracle of the attachment loop.

:class:`MidLevelOracle` answers :meth:`check(action, state) <MidLevelOracle.check>` for a
ground action that takes its moved object (:attr:`~tamp.core.pddl.GroundAction.obj`, the shipped
domains' first argument) from its start pose to its goal
pose. The objects of ``state.placed`` stand at their goal poses, those of ``state.waiting`` at
their start poses (where a vision system saw them); both are obstacles, and both may be blamed
for a failure: a placed object that removed candidates ("place it later") and an object not yet
moved that is in the way ("move it first"). The object's
:class:`~midlevel.regrasp.RegraspSolver` plans the regrasp sequence. A
:class:`~midlevel.regrasp_search.RegraspPlan` becomes :class:`tamp.core.attachment.Feasible` (its payload),
a :class:`midlevel.regrasp_search.RegraspFailure` becomes :class:`tamp.core.attachment.Infeasible` with the same
reason, stage and blockers. A goal or start pose that overlaps a movable object is infeasible
with that object as the blocker; overlap with a static obstacle is an input error.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.errors import InputError, MidLevelError
from midlevel.dual_regrasp import DualPlan
from midlevel.regrasp_search import RegraspFailure, RegraspPlan
from tamp.core.attachment import Feasible, GeometricState, Infeasible
from tamp.core.pddl import GroundAction
from tamp.core.reorient_arms import plan_with_arms

if TYPE_CHECKING:  # pragma: no cover
    import fcl

    from tamp.core.world import World

__all__ = ["MidLevelOracle", "OracleCall", "MIDLEVEL_STAGES"]

#: Mid-level timing keys (seconds), in the order of the paper's Table I.
MIDLEVEL_STAGES = ("grasps_s", "placements_s", "ik_init_s", "ik_regrasp_s", "ik_goal_s", "search_s")


@dataclass(frozen=True)
class OracleCall:
    """One mid-level query.

    Attributes:
        action: the ground action checked.
        placed: the objects at their goals (obstacles), in placement order.
        waiting: the objects at their starts (obstacles), sorted.
        result: the :class:`~midlevel.regrasp_search.RegraspPlan` or :class:`~midlevel.regrasp_search.RegraspFailure`.
        seconds: wall time of the query (grasp/placement planning included when it ran).
        timings: seconds per stage, keys of :data:`MIDLEVEL_STAGES` (the stages a failed query
            does not report are 0).
    """

    action: GroundAction
    placed: tuple[str, ...]
    result: RegraspPlan | DualPlan | RegraspFailure
    seconds: float
    timings: dict[str, float] = field(default_factory=dict)
    waiting: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return bool(self.result.ok)


class MidLevelOracle:
    """Geometric oracle backed by the regrasp solvers of a :class:`~tamp.core.world.World`.

    Args:
        world: the runtime world of the task's scene file.
        on_event: called with one progress line per query (e.g.
            ``"mid-level: (pack puzzle_l slot_1) ... 1 regrasp, 14 key poses (0.4 s)"``), or None.
        movable: the objects the task planner moves (the PDDL's movable objects); the other
            objects of the scene always stand at their starts and are never blamed. ``None``:
            every object of the scene.

    Answers are cached: the same object with the same *sets* of placed and waiting objects is
    planned once.
    """

    def __init__(
        self,
        world: World,
        on_event: Callable[[str], None] | None = None,
        movable: Sequence[str] | None = None,
    ) -> None:
        self.world = world
        self.on_event = on_event
        self.movable = tuple(sorted(world.objects if movable is None else movable))
        self.calls: list[OracleCall] = []
        self._cache: dict[tuple[str, frozenset[str], frozenset[str]], OracleCall] = {}
        self._geometry: dict[str, fcl.BVHModel] = {}

    # --- protocol -----------------------------------------------------------------------------
    def check(self, action: GroundAction, state: GeometricState) -> Feasible | Infeasible:
        """Plan ``action`` (its moved object goes to its goal) in ``state``."""
        call = self.query(action, tuple(state.placed), tuple(state.waiting))
        result = call.result
        if isinstance(result, RegraspPlan | DualPlan):
            return Feasible(result)
        return Infeasible(result.reason, tuple(result.blockers), result.stage)

    # --- queries ------------------------------------------------------------------------------
    def query(
        self,
        action: GroundAction,
        placed: tuple[str, ...],
        waiting: tuple[str, ...] | None = None,
    ) -> OracleCall:
        """The cached or freshly computed :class:`OracleCall` for ``action``.

        Args:
            action: the ground action; :attr:`~tamp.core.pddl.GroundAction.obj` is the moved object.
            placed: objects at their goal poses, in placement order.
            waiting: movable objects at their start poses; ``None`` means every other movable
                object (the world as it stands after ``placed``). Movable objects in neither
                are left out of the world.
        """
        if not action.args:
            raise InputError(f"geometric action {action} has no argument naming the moved object")
        name = action.obj
        world = self.world
        if name not in world.objects:
            known = ", ".join(sorted(world.objects)) or "none"
            raise InputError(
                f"{action}: the scene file has no object {name!r} (objects: {known}); "
                "the PDDL object names must be the scene's object names"
            )
        spec = world.scene.object(name)
        if spec.T_world_goal is None:
            raise InputError(f"{action}: object {name!r} has no goal pose in the scene file")
        if waiting is None:
            waiting = tuple(o for o in self.movable if o != name and o not in placed)
        waiting = tuple(sorted(waiting))
        unknown = [p for p in (*placed, *waiting) if p not in self.movable]
        if unknown:
            raise InputError(f"{action}: objects {unknown} are not movable objects of the scene")
        if name in placed or name in waiting or set(placed) & set(waiting):
            raise InputError(
                f"{action}: an object cannot be in two places (state {placed}, {waiting})"
            )
        key = (name, frozenset(placed), frozenset(waiting))
        if key in self._cache:
            return self._cache[key]

        t0 = time.perf_counter()
        # grasps and placements (planned or cached) on first use
        solver = world.solver(name, world.scene.robot.arm if len(world.arms) > 1 else None)
        base = dict(world.timings.get(name, {}))
        first = not any(c.action.obj == name for c in self._cache.values())
        # the other objects are obstacles: placed ones at their goals, the others where they
        # still stand; a failure may blame either kind
        goals: dict[str, np.ndarray] = {}
        for p in placed:
            T_goal = world.scene.object(p).T_world_goal
            if T_goal is None:
                raise InputError(
                    f"{action}: placed object {p!r} has no goal pose in the scene file"
                )
            goals[p] = T_goal
        starts = {o: world.scene.object(o).T_world_start for o in waiting}
        everything = {**goals, **starts}
        fixed = {  # scene objects the task planner never moves
            o: world.scene.object(o).T_world_start
            for o in world.objects
            if o != name and o not in self.movable
        }
        present = {**everything, **fixed}
        obstacles = world.object_scene(present) if present else None
        result: RegraspPlan | DualPlan | RegraspFailure | None
        result = self._overlap(name, "goal", spec.T_world_goal, obstacles, everything)
        if result is None:
            result = self._overlap(name, "start", spec.T_world_start, obstacles, everything)
        if result is None and len(world.arms) > 1:
            if spec.hold or spec.use is not None:
                raise MidLevelError(f"{action}: a held goal is planned for one arm only")
            # learned knowledge is keyed on the moved object (tamp.core.learning): the task's
            # actions do not choose the arm, the dual-arm planner does
            result = plan_with_arms(world, name, obstacles)
        if result is None:
            try:
                result = solver.reorient(
                    spec.T_world_start,
                    spec.T_world_goal,
                    tuple(spec.backward),
                    obstacles,
                    list(everything),
                    hold=spec.hold,
                    goal_region=world.goal_region(name),
                    use_in_object=spec.use,
                )
            except MidLevelError as exc:
                raise MidLevelError(f"{action}: {exc}") from exc
        seconds = time.perf_counter() - t0
        timings = {k: 0.0 for k in MIDLEVEL_STAGES}
        if first:  # grasp and placement planning are paid once per object
            timings["grasps_s"] = float(base.get("grasps_s", 0.0))
            timings["placements_s"] = float(base.get("placements_s", 0.0))
        if isinstance(result, RegraspPlan | DualPlan):
            for k, v in result.timings.items():
                timings[f"{k}_s"] = float(v)
        call = OracleCall(action, tuple(placed), result, seconds, timings, waiting)
        self._cache[key] = call
        self.calls.append(call)
        if self.on_event is not None:
            self.on_event(_describe(call))
        return call

    def _overlap(
        self,
        name: str,
        label: str,
        T: np.ndarray,
        obstacles: CollisionScene | None,
        movable: Mapping[str, np.ndarray],
    ) -> RegraspFailure | None:
        """An Infeasible when the ``label`` pose ``T`` lifted by 1 mm (resting contact is not
        overlap) overlaps a ``movable`` body of the query's ``obstacles`` scene, else None."""
        if not movable:
            return None

        obj = self.world.objects[name]
        if name not in self._geometry:
            self._geometry[name] = mesh_geometry(obj.vertices, obj.faces)
        assert obstacles is not None, "the movable bodies stand in the query's obstacles"
        lifted = np.array(T, dtype=np.float64)
        lifted[2, 3] += 1e-3
        hits = sorted(h for h in obstacles.colliding(self._geometry[name], lifted) if h in movable)
        if not hits:
            return None
        return RegraspFailure(
            label,
            f"{name}: the {label} pose overlaps {', '.join(hits)} where "
            + ("they stand" if len(hits) > 1 else "it stands"),
            {f"collision:{h}": 1 for h in hits},
            tuple(hits),
        )

    # --- bookkeeping --------------------------------------------------------------------------
    def object_timings(self) -> dict[str, dict[str, float]]:
        """Object -> seconds per stage (:data:`MIDLEVEL_STAGES`), summed over its queries."""
        out: dict[str, dict[str, float]] = {}
        for call in self.calls:
            row = out.setdefault(call.action.obj, {k: 0.0 for k in MIDLEVEL_STAGES})
            for k in MIDLEVEL_STAGES:
                row[k] += call.timings.get(k, 0.0)
        return out

    def total_seconds(self) -> float:
        """Wall time of every query made."""
        return float(sum(c.seconds for c in self.calls))


def _describe(call: OracleCall) -> str:
    r = call.result
    where = ", ".join(call.placed) if call.placed else "nothing"
    still = ", ".join(call.waiting) if call.waiting else "nothing"
    head = f"mid-level: {call.action} with {where} placed, {still} at the start ..."
    if isinstance(r, DualPlan):
        return (
            f"{head} {r.handovers} handover(s), {r.table_regrasps} table regrasp(s), "
            f"{len(r.keyposes)} key poses, arms {', '.join(r.arms_used)} ({call.seconds:.1f} s)"
        )
    if isinstance(r, RegraspPlan):
        n = r.regrasps
        return (
            f"{head} {n} regrasp{'s' if n != 1 else ''}, {len(r.keyposes)} key poses "
            f"({call.seconds:.1f} s)"
        )
    blame = f"; blocked by {', '.join(r.blockers)}" if r.blockers else ""
    return f"{head} infeasible at the {r.stage}{blame} ({call.seconds:.1f} s)"
