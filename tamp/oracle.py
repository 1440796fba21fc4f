"""The mid-level tier as the geometric oracle of the attachment loop.

:class:`MidLevelOracle` answers :meth:`check(action, state) <MidLevelOracle.check>` for a
ground action that takes its first argument (the moved object) from its start pose to its goal
pose: the objects of ``state.placed`` stand at their goal poses and are obstacles (and the
``movable`` ones a failure may blame), and the object's
:class:`~midlevel.regrasp.RegraspSolver` plans the regrasp sequence. A
:class:`~midlevel.regrasp.RegraspPlan` becomes :class:`tamp.attachment.Feasible` (its payload),
a :class:`midlevel.regrasp.Infeasible` becomes :class:`tamp.attachment.Infeasible` with the same
reason, stage and blockers.

Objects that have not been moved yet are obstacles at their start poses (where a vision system
saw them), but never blamed: the symbolic state says nothing about moving them out of the way.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lowlevel.collision import mesh_geometry
from lowlevel.errors import InputError, MidLevelError
from tamp.attachment import Feasible, GeometricState, Infeasible
from tamp.pddl import GroundAction

__all__ = ["MidLevelOracle", "OracleCall", "MIDLEVEL_STAGES"]

#: Mid-level timing keys (seconds), in the order of the paper's Table I.
MIDLEVEL_STAGES = ("grasps_s", "placements_s", "ik_init_s", "ik_regrasp_s", "ik_goal_s", "search_s")


@dataclass(frozen=True)
class OracleCall:
    """One mid-level query.

    Attributes:
        action: the ground action checked.
        placed: the objects at their goals (obstacles), in placement order.
        result: the :class:`~midlevel.regrasp.RegraspPlan` or :class:`~midlevel.regrasp.Infeasible`.
        seconds: wall time of the query (grasp/placement planning included when it ran).
        timings: seconds per stage, keys of :data:`MIDLEVEL_STAGES` (the stages a failed query
            does not report are 0).
    """

    action: GroundAction
    placed: tuple[str, ...]
    result: object
    seconds: float
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return bool(getattr(self.result, "ok", False))


class MidLevelOracle:
    """Geometric oracle backed by the regrasp solvers of a :class:`~tamp.world.World`.

    Args:
        world: the runtime world of the task's scene file.
        on_event: called with one progress line per query (e.g.
            ``"mid-level: (pack puzzle_l slot_1) ... 1 regrasp, 14 key poses (0.4 s)"``), or None.

    Answers are cached: the same object with the same *set* of placed objects is planned once.
    """

    def __init__(self, world, on_event: Callable[[str], None] | None = None) -> None:
        self.world = world
        self.on_event = on_event
        self.calls: list[OracleCall] = []
        self._cache: dict[tuple[str, frozenset[str]], OracleCall] = {}
        self._geometry: dict[str, object] = {}

    # --- protocol -----------------------------------------------------------------------------
    def check(self, action: GroundAction, state: GeometricState) -> Feasible | Infeasible:
        """Plan ``action`` (its first argument moves to its goal) with ``state.placed`` placed."""
        call = self.query(action, tuple(state.placed))
        result = call.result
        if result.ok:
            return Feasible(result)
        return Infeasible(result.reason, tuple(result.blockers), result.stage)

    # --- queries ------------------------------------------------------------------------------
    def query(self, action: GroundAction, placed: tuple[str, ...]) -> OracleCall:
        """The cached or freshly computed :class:`OracleCall` for ``action`` after ``placed``."""
        if not action.args:
            raise InputError(f"geometric action {action} has no argument naming the moved object")
        name = action.args[0]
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
        unknown = [p for p in placed if p not in world.objects]
        if unknown:
            raise InputError(f"{action}: placed objects {unknown} are not in the scene file")
        key = (name, frozenset(placed))
        if key in self._cache:
            return self._cache[key]

        t0 = time.perf_counter()
        solver = world.solver(name)  # grasps and placements (planned or cached) on first use
        base = dict(world.timings.get(name, {}))
        first = not any(c.action.args[0] == name for c in self._cache.values())
        goals = {p: world.scene.object(p).T_world_goal for p in placed}
        # the other objects are obstacles too: placed ones at their goals (a failure may blame
        # them), the others where they still stand (the symbolic state cannot move them)
        waiting = {
            o: world.scene.object(o).T_world_start
            for o in world.objects
            if o != name and o not in goals
        }
        everything = {**goals, **waiting}
        obstacles = world.object_scene(everything) if everything else None
        result = self._goal_overlap(name, spec.T_world_goal, goals)
        if result is None:
            try:
                result = solver.reorient(
                    spec.T_world_start, spec.T_world_goal, spec.backward, obstacles, list(placed)
                )
            except MidLevelError as exc:
                raise MidLevelError(f"{action}: {exc}") from exc
        seconds = time.perf_counter() - t0
        timings = {k: 0.0 for k in MIDLEVEL_STAGES}
        if first:  # grasp and placement planning are paid once per object
            timings["grasps_s"] = float(base.get("grasps_s", 0.0))
            timings["placements_s"] = float(base.get("placements_s", 0.0))
        if result.ok:
            for k, v in result.timings.items():
                timings[f"{k}_s"] = float(v)
        call = OracleCall(action, tuple(placed), result, seconds, timings)
        self._cache[key] = call
        self.calls.append(call)
        if self.on_event is not None:
            self.on_event(_describe(call))
        return call

    def _goal_overlap(self, name: str, T_goal: np.ndarray, goals: dict[str, np.ndarray]):
        """An Infeasible when the goal pose overlaps a placed object (lifted by 1 mm), else None."""
        if not goals:
            return None
        from midlevel.regrasp import Infeasible as MidInfeasible

        obj = self.world.objects[name]
        if name not in self._geometry:
            self._geometry[name] = mesh_geometry(obj.vertices, obj.faces)
        lifted = np.array(T_goal, dtype=np.float64)
        lifted[2, 3] += 1e-3
        hits = self.world.object_scene(goals).colliding(self._geometry[name], lifted)
        if not hits:
            return None
        return MidInfeasible(
            "goal",
            f"{name}: the goal pose overlaps {', '.join(hits)} (already placed)",
            {f"collision:{h}": 1 for h in hits},
            tuple(hits),
        )

    # --- bookkeeping --------------------------------------------------------------------------
    def object_timings(self) -> dict[str, dict[str, float]]:
        """Object -> seconds per stage (:data:`MIDLEVEL_STAGES`), summed over its queries."""
        out: dict[str, dict[str, float]] = {}
        for call in self.calls:
            row = out.setdefault(call.action.args[0], {k: 0.0 for k in MIDLEVEL_STAGES})
            for k in MIDLEVEL_STAGES:
                row[k] += call.timings.get(k, 0.0)
        return out

    def total_seconds(self) -> float:
        """Wall time of every query made."""
        return float(sum(c.seconds for c in self.calls))


def _describe(call: OracleCall) -> str:
    r = call.result
    where = ", ".join(call.placed) if call.placed else "nothing"
    head = f"mid-level: {call.action} with {where} placed ..."
    if r.ok:
        n = r.regrasps
        return (
            f"{head} {n} regrasp{'s' if n != 1 else ''}, {len(r.keyposes)} key poses "
            f"({call.seconds:.1f} s)"
        )
    blame = f"; blocked by {', '.join(r.blockers)}" if r.blockers else ""
    return f"{head} infeasible at the {r.stage}{blame} ({call.seconds:.1f} s)"
