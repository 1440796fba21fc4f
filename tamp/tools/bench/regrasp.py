"""Regrasp solver run times per object (the paper's Table I): IK/CD at init, regrasp, goal.

For each object of the paper's three tasks (default: the puzzle pieces, the interlocking
assembly and the drill), on the default Panda with its hand, the table and two regrasp
spots, a start and a goal placement are chosen that share no feasible grasp (so the plan
needs at least one regrasp) and that the solver can join, where such a pair exists (see
:func:`make_task`). The goal is a stable placement on the table (turned over, in general), not the
task's assembly or packing pose.

Timed with :meth:`~midlevel.regrasp.RegraspSolver.reorient`, whose stage timings give the
columns:

* ``ik_init_s``: grasp filtering, IK and collision checks at the start pose;
* ``ik_regrasp_s``: the same for every stable placement at every regrasp spot;
* ``ik_goal_s``: the same at the goal pose;
* ``search_s``: building the regrasp graph, searching it and expanding the key poses;
* ``total_s``: the wall time of the query (solver construction included when cold).

``cache`` is ``"cold"`` for a new solver (nothing computed yet) and ``"warm"`` for a new start
pose on the same solver (regrasp spots and goal come from the solver's cache: the paper's
online part). Grasps and placements are planned (or read from the result cache) beforehand
and are not timed.
"""

from __future__ import annotations

import argparse
import os
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import CollisionScene
from lowlevel.errors import InputError, MidLevelError, ReorientError
from lowlevel.robots import load_robot
from midlevel.cache import cached_plan_grasps, cached_plan_placements
from midlevel.grasps import GraspParams
from midlevel.gripper import get_gripper
from midlevel.objects import catalogue, load_object
from midlevel.regrasp import RegraspParams, RegraspSolver, RegraspSpot
from midlevel.regrasp_search import RegraspFailure, RegraspPlan
from midlevel.resting_poses import placement_at
from tamp.tools.bench import write_rows

if TYPE_CHECKING:  # pragma: no cover
    from collections.abc import Sequence

    from lowlevel.robot import Robot
    from midlevel.grasps import GraspSet
    from midlevel.gripper import Gripper
    from midlevel.objects import ObjectModel
    from midlevel.placements import Placement

__all__ = [
    "PAPER_OBJECTS",
    "SPOTS",
    "RegraspTask",
    "bench_object",
    "make_task",
    "run",
]

#: The objects of the paper's three tasks: packing puzzle, assembly, drill.
PAPER_OBJECTS = (
    "puzzle_l",
    "puzzle_t",
    "puzzle_z",
    "interlock_base",
    "interlock_middle",
    "interlock_top",
    "drill",
)

#: Regrasp spots ``((x, y) m, yaw rad)``, as in ``examples/scenes/puzzle_flip.toml``.
SPOTS = (((0.45, -0.25), 0.0), ((0.45, 0.25), 0.5))

START_XY, START_YAW = (0.5, 0.0), 0.3
GOAL_XY, GOAL_YAW = (0.4, 0.2), 0.0
#: Warm queries try these start poses ``((x, y) m, yaw rad)`` in turn.
WARM_STARTS = (((0.55, -0.1), -0.5), ((0.5, 0.05), 1.0), ((0.45, -0.05), -1.2))

TARGET_COLD_S = 2.0
TARGET_WARM_S = 0.1


@dataclass
class RegraspTask:
    """A start and goal of one object, with everything a solver needs.

    Attributes:
        obj, gripper, robot, grasps, placements, scene, spots, params: the solver's inputs.
        start_placement, goal_placement: indices into ``placements``.
        T_world_start, T_world_goal: ``(4, 4)`` float object poses.
        shared_grasps: feasible grasps common to start and goal (0: a regrasp is needed).
    """

    obj: ObjectModel
    gripper: Gripper
    robot: Robot
    grasps: GraspSet
    placements: list[Placement]
    scene: CollisionScene
    spots: tuple[RegraspSpot, ...]
    params: RegraspParams
    start_placement: int
    goal_placement: int
    T_world_start: np.ndarray
    T_world_goal: np.ndarray
    shared_grasps: int

    def solver(self) -> RegraspSolver:
        """A new :class:`~midlevel.regrasp.RegraspSolver` (nothing cached)."""
        return RegraspSolver(
            self.obj,
            self.gripper,
            self.robot,
            self.grasps,
            self.placements,
            self.scene,
            self.spots,
            self.params,
        )

    def start_pose(self, xy: Sequence[float], yaw: float) -> np.ndarray:
        pl = self.placements[self.start_placement]
        return placement_at(pl, xy, yaw, self.obj.center_of_mass)


def make_task(
    name: str,
    robot: Robot | None = None,
    max_grasps: int | None = 300,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    max_tries: int = 20,
) -> RegraspTask:
    """Plan (or read) the grasps and placements of ``name`` and choose its start and goal.

    Start placements at :data:`START_XY` and goal placements at :data:`GOAL_XY` are paired;
    the first pair without a common feasible grasp that a scratch solver can solve (at most
    ``max_tries`` tried) is chosen, else the first pair with feasible grasps at both.

    Raises:
        MidLevelError: no pair of placements with feasible grasps at both.
    """
    obj = load_object(name)
    gripper = get_gripper("panda")
    robot = load_robot("panda") if robot is None else robot
    grasps, _ = cached_plan_grasps(obj, gripper, GraspParams(), cache_dir, use_cache)
    placements, _ = cached_plan_placements(obj, grasps, gripper, None, None, cache_dir, use_cache)
    scene = CollisionScene()
    scene.add_halfspace("table")
    spots = tuple(RegraspSpot(xy, yaw) for xy, yaw in SPOTS)
    params = RegraspParams(max_grasps=max_grasps)
    scratch = RegraspSolver(obj, gripper, robot, grasps, placements, scene, spots, params)
    com = obj.center_of_mass

    def node(i, xy, yaw, role):
        T = placement_at(placements[i], xy, yaw, com)
        return T, scratch.evaluate_pose(role, role, T)

    starts = [node(i, START_XY, START_YAW, "start") for i in range(len(placements))]
    goals = [node(j, GOAL_XY, GOAL_YAW, "goal") for j in range(len(placements))]
    pairs = [
        (len(np.intersect1d(s.grasp_ids, g.grasp_ids)), i, j)
        for i, (_, s) in enumerate(starts)
        for j, (_, g) in enumerate(goals)
        if len(s) and len(g)
    ]
    if not pairs:
        raise MidLevelError(f"{name}: no pair of placements has feasible grasps at both")
    # pairs that share no grasp first (in placement order); the first one the scratch solver
    # solves is taken (else the first pair, whose failure the benchmark then reports)
    pairs.sort(key=lambda p: (p[0] > 0, p[1], p[2]))
    shared, i, j = pairs[0]
    for p in pairs[:max_tries]:
        if scratch.reorient(starts[p[1]][0], goals[p[2]][0]).ok:
            shared, i, j = p
            break
    T_s, T_g = starts[i][0], goals[j][0]
    return RegraspTask(
        obj, gripper, robot, grasps, placements, scene, spots, params, i, j, T_s, T_g, shared
    )


def _row(task: RegraspTask, cache: str, plan: RegraspPlan | RegraspFailure, total_s: float) -> dict:
    t = plan.timings if isinstance(plan, RegraspPlan) else {}
    row = {
        "object": task.obj.name,
        "cache": cache,
        "ik_init_s": t.get("ik_init"),
        "ik_regrasp_s": t.get("ik_regrasp"),
        "ik_goal_s": t.get("ik_goal"),
        "search_s": t.get("search"),
        "total_s": total_s,
        "regrasps": plan.regrasps if isinstance(plan, RegraspPlan) else None,
        "start_placement": task.start_placement,
        "goal_placement": task.goal_placement,
        "shared_grasps": task.shared_grasps,
    }
    if isinstance(plan, RegraspFailure):
        row["error"] = plan.reason
    return row


def bench_object(task: RegraspTask) -> list[dict]:
    """Two rows for ``task``: a cold query (new solver) and a warm one (new start pose)."""
    t0 = time.perf_counter()
    solver = task.solver()
    plan = solver.reorient(task.T_world_start, task.T_world_goal)
    rows = [_row(task, "cold", plan, time.perf_counter() - t0)]
    if not plan.ok:
        return rows
    warm = None
    for xy, yaw in WARM_STARTS:
        T = task.start_pose(xy, yaw)
        try:
            t0 = time.perf_counter()
            result = solver.reorient(T, task.T_world_goal)
            dt = time.perf_counter() - t0
        except InputError:  # the start pose touches something: try the next one
            continue
        warm = _row(task, "warm", result, dt)
        if result.ok:
            break
    if warm is not None:
        rows.append(warm)
    return rows


def _fmt(v, spec=".3f") -> str:
    return "-" if v is None else format(v, spec)


def print_table(rows: list[dict]) -> None:
    head = (
        f"{'object':<17} {'cache':<5} {'ik_init':>8} {'ik_regrasp':>10} {'ik_goal':>8} "
        f"{'search':>7} {'total':>7} {'regrasps':>8}"
    )
    print(head)
    print("-" * len(head))
    for r in rows:
        if "total_s" not in r:
            print(f"{r['object']:<17} error: {r['error']}")
            continue
        print(
            f"{r['object']:<17} {r['cache']:<5} {_fmt(r['ik_init_s']):>8} "
            f"{_fmt(r['ik_regrasp_s']):>10} {_fmt(r['ik_goal_s']):>8} {_fmt(r['search_s']):>7} "
            f"{_fmt(r['total_s']):>7} {_fmt(r['regrasps'], 'd'):>8}"
            + (f"  ({r['error']})" if "error" in r else "")
        )


def run(args: argparse.Namespace) -> int:
    names = list(args.objects or PAPER_OBJECTS)
    unknown = [n for n in names if n not in catalogue()]
    if unknown:
        raise InputError(f"unknown objects {unknown}; see `tamp objects`")
    if args.max_grasps is not None and args.max_grasps < 1:
        raise InputError("--max-grasps must be positive")
    robot = load_robot("panda")
    rows: list[dict] = []
    for name in names:
        try:
            task = make_task(name, robot, args.max_grasps, args.cache_dir, not args.no_cache)
            rows.extend(bench_object(task))
        except ReorientError as exc:
            rows.append({"object": name, "error": str(exc)})
    print_table(rows)
    cold = [r for r in rows if r.get("cache") == "cold" and r.get("regrasps") is not None]
    warm = [r for r in rows if r.get("cache") == "warm" and r.get("regrasps") is not None]
    if cold:
        n_ok = sum(r["total_s"] < TARGET_COLD_S for r in cold)
        print(f"cold: {n_ok}/{len(cold)} objects under the {TARGET_COLD_S:g} s target")
    if warm:
        n_ok = sum(r["total_s"] < TARGET_WARM_S for r in warm)
        print(f"warm: {n_ok}/{len(warm)} objects under the {TARGET_WARM_S * 1000:g} ms target")
    write_rows(args.json, rows)
    return 0 if all("error" not in r for r in rows) else 1
