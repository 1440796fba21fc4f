"""Regrasp planning with several arms: single-arm and dual-arm sequences in one graph, the
search chooses (Wan, Harada, Kanehiro, "Preparatory Manipulation Planning using Automatically
Determined Single and Dual Arms"; the paper's "the graph search makes it possible to plan
dual-arm or multi-arm regrasps").

:func:`plan_dual` takes every arm as its own :class:`~midlevel.regrasp.RegraspSolver` (its
robot at its base, its gripper and grasps, its static world holding the other arms at home;
they share the object), gathers each arm's nodes at the start, the goal and the regrasp
placements, the handover nodes of every pair of arms (:func:`dual_handovers`,
:mod:`midlevel.handover`), searches the graph of :mod:`midlevel.dual_graph` (its nodes,
edges and :class:`~midlevel.dual_graph.DualCosts` are documented there) and expands the path
into key poses naming their arms (:func:`midlevel.dual_keyposes.expand_dual`).

Not done: the single-arm solver's second try with every grasp when the diverse sample fails,
queries with extra obstacles, held goals and grasp regions (the single-arm
:meth:`~midlevel.regrasp.RegraspSolver.reorient` has them).
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.errors import InputError
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.transform import is_rigid
from midlevel.dual_graph import DualCosts, DualGraph, DualStep, build_dual_graph
from midlevel.dual_keyposes import expand_dual
from midlevel.handover import HandoverNode, handover_nodes
from midlevel.keyposes import KeyPose
from midlevel.regrasp import UP
from midlevel.regrasp_graph import NodeGrasps
from midlevel.regrasp_search import RegraspFailure

if TYPE_CHECKING:
    from midlevel.objects import ObjectModel
    from midlevel.regrasp import RegraspSolver

__all__ = [
    "DualCosts",
    "DualStep",
    "DualPlan",
    "DualGraph",
    "build_dual_graph",
    "dual_handovers",
    "plan_dual",
]


@dataclass(frozen=True, eq=False)
class DualPlan:
    """A dual-arm regrasp plan.

    Attributes:
        object_name: the object.
        steps: the steps in execution order (transfers alternate with regrasps).
        cost: the path's total cost.
        breakdown: its parts: ``transfer``, ``table_regrasp``, ``handover``, ``fragility``
            (weighted as in :class:`DualCosts`), ``motion`` (weighted) and ``motion_rad``.
        keyposes: the key poses (:func:`midlevel.dual_keyposes.expand_dual`).
        timings: seconds per stage (``nodes``, ``handover``, ``graph``, ``search``).
        graph: the searched graph.
    """

    object_name: str
    steps: tuple[DualStep, ...]
    cost: float
    breakdown: dict[str, float]
    keyposes: tuple[KeyPose, ...]
    timings: dict[str, float] = field(default_factory=dict)
    graph: DualGraph | None = None

    ok = True

    @property
    def handovers(self) -> int:
        return sum(s.kind == "handover" for s in self.steps)

    @property
    def table_regrasps(self) -> int:
        return sum(s.kind == "table" for s in self.steps)

    @property
    def arms_used(self) -> tuple[str, ...]:
        return tuple(sorted({s.arm for s in self.steps if s.kind == "transfer"}))


def _check_pose(name: str, T: np.ndarray, label: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4) or not bool(is_rigid(T, atol=1e-5)):
        raise InputError(f"{name}: the {label} pose is not a rigid 4x4 transform")
    return T


def dual_handovers(
    arms: Mapping[str, RegraspSolver],
    handover_poses: int | np.ndarray | Sequence[HandoverNode],
    seed: int = 0,
) -> list[HandoverNode]:
    """The handover nodes of every pair of ``arms`` (names sorted): ``handover_poses`` sampled
    poses per pair (:func:`midlevel.handover.handover_nodes` with ``seed``), given poses
    ``(k, 4, 4)``, or the nodes themselves (returned as they are). Nodes are named
    ``h<i>:<arm a>-<arm b>``."""
    if isinstance(handover_poses, Sequence) and all(
        isinstance(h, HandoverNode) for h in handover_poses
    ):
        return list(handover_poses)
    out: list[HandoverNode] = []
    names = sorted(arms)
    for xa, xb in itertools.combinations(names, 2):
        if isinstance(handover_poses, int):
            found = handover_nodes(arms[xa], arms[xb], handover_poses, seed, arms=(xa, xb))
        else:
            P = np.asarray(handover_poses, dtype=np.float64)
            found = handover_nodes(arms[xa], arms[xb], 0, seed, arms=(xa, xb), poses=P)
        for h in found:
            out.append(_renamed(h, f"{h.name}:{xa}-{xb}"))
    return out


def _renamed(h: HandoverNode, name: str) -> HandoverNode:
    """``h`` and its arms' nodes under ``name``."""
    node_a, node_b = replace(h.node_a, name=name), replace(h.node_b, name=name)
    return replace(h, name=name, node_a=node_a, node_b=node_b)


def plan_dual(
    obj: ObjectModel,
    arms: Mapping[str, RegraspSolver],
    T_world_start: np.ndarray,
    T_world_goal: np.ndarray,
    backward: Sequence[float] | np.ndarray = (0.0, 0.0, 1.0),
    costs: DualCosts | None = None,
    handover_poses: int | np.ndarray | Sequence[HandoverNode] = 8,
    seed: int = 0,
    allow_handover: bool = True,
    allow_table: bool = True,
    obstacles: CollisionScene | None = None,
    goal_arm: str | None = None,
) -> DualPlan | RegraspFailure:
    """Plan the steps and key poses that take ``obj`` from ``T_world_start`` to
    ``T_world_goal`` ``(4, 4)`` with any of ``arms`` (name -> solver, same object), by
    transfers, table regrasps (``allow_table``) and handovers (``allow_handover``;
    ``handover_poses``: the number sampled per pair of arms with ``seed``, the poses
    ``(k, 4, 4)``, or the :class:`~midlevel.handover.HandoverNode` list), minimising the
    :class:`DualCosts` (module doc). ``backward`` ``(3,)`` is the retraction direction at the
    goal. ``obstacles`` holds this query's extra bodies (objects already placed or still at
    their starts): every node's grasps and every handover pair are restricted by them.
    ``goal_arm`` names the arm that must put the object at its goal (None: any). Returns a
    :class:`DualPlan` or a
    :class:`~midlevel.regrasp_search.RegraspFailure` (stage ``"start"`` / ``"goal"``: no arm
    has a grasp there; ``"graph"``: no sequence joins them). A query the arms' diverse grasp
    subsets cannot answer is asked again with every usable grasp, as
    :meth:`midlevel.regrasp.RegraspSolver.reorient` does."""
    args = (T_world_start, T_world_goal, backward, costs, handover_poses, seed)
    if goal_arm is not None and goal_arm not in arms:
        raise InputError(
            f"{obj.name}: the goal arm {goal_arm!r} is not one of the arms ({', '.join(arms)})"
        )
    result = _plan_dual(obj, arms, *args, allow_handover, allow_table, obstacles, goal_arm)
    if isinstance(result, RegraspFailure) and any(
        len(s.candidate_ids) < len(s.usable_ids) for s in arms.values()
    ):
        # as the single-arm solver does: a query the diverse grasp subsets cannot answer is
        # asked again with every usable grasp of every arm
        every = {x: s._with_every_grasp() for x, s in arms.items()}
        return _plan_dual(obj, every, *args, allow_handover, allow_table, obstacles, goal_arm)
    return result


def _plan_dual(
    obj: ObjectModel,
    arms: Mapping[str, RegraspSolver],
    T_world_start: np.ndarray,
    T_world_goal: np.ndarray,
    backward: Sequence[float] | np.ndarray,
    costs: DualCosts | None,
    handover_poses: int | np.ndarray | Sequence[HandoverNode],
    seed: int,
    allow_handover: bool,
    allow_table: bool,
    obstacles: CollisionScene | None,
    goal_arm: str | None,
) -> DualPlan | RegraspFailure:
    if not arms:
        raise InputError(f"{obj.name}: dual regrasp planning needs at least one arm")
    for x, solver in arms.items():
        if solver.obj is not obj and solver.obj.name != obj.name:
            raise InputError(f"arm {x}: its solver plans for {solver.obj.name}, not {obj.name}")
    costs = costs or DualCosts()
    T_s = _check_pose(obj.name, T_world_start, "start")
    T_g = _check_pose(obj.name, T_world_goal, "goal")
    b = np.asarray(backward, dtype=np.float64) if backward is not None else UP
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    nodes: dict[str, list[NodeGrasps]] = {}
    extra = obstacles if obstacles is not None and len(obstacles) else None
    for x, solver in arms.items():
        nodes[x] = [solver.start_node(T_s, extra), solver.goal_node(T_g, b, extra)]
        if allow_table:
            nodes[x] += list(solver.regrasp_nodes(extra))
    timings["nodes"] = time.perf_counter() - t0
    if not any(len(n[0]) for n in nodes.values()):
        return _failure(obj.name, "start", [n[0] for n in nodes.values()])
    if not any(len(n[1]) for n in nodes.values()):
        return _failure(obj.name, "goal", [n[1] for n in nodes.values()])
    t0 = time.perf_counter()
    handovers = (
        dual_handovers(arms, handover_poses, seed) if allow_handover and len(arms) > 1 else []
    )
    if extra is not None:
        handovers = [_without_blocked_pairs(h, arms, extra) for h in handovers]
        handovers = [h for h in handovers if len(h)]
    timings["handover"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    graph = DualGraph(arms, nodes, handovers, costs, None if goal_arm is None else (goal_arm,))
    timings["graph"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    found = graph.search()
    timings["search"] = time.perf_counter() - t0
    if found is None:
        return RegraspFailure(
            "graph",
            f"{obj.name}: grasps survive at the start and the goal, but no sequence of "
            f"transfers, table regrasps and {len(handovers)} handover poses by "
            f"{', '.join(sorted(arms))} connects them"
            + ("" if goal_arm is None else f" with {goal_arm} placing it at the goal")
            + (
                ""
                if handovers or not allow_handover or len(arms) < 2
                else " (no handover pose lies in the arms' common workspace)"
            ),
        )
    path, cost = found
    steps, breakdown = graph.steps(path)
    keys = expand_dual(graph, steps)
    return DualPlan(obj.name, steps, cost, breakdown, keys, timings, graph)


def _without_blocked_pairs(
    node: HandoverNode, arms: Mapping[str, RegraspSolver], obstacles: CollisionScene
) -> HandoverNode:
    """``node`` without the pairs whose arms touch a body of ``obstacles`` at their grasp or
    pre-grasp configurations (jaws at the grasp's width / open), or whose object does."""
    a, b = node.arms
    ra, rb = arms[a].robot, arms[b].robot
    if obstacles.colliding(
        mesh_geometry(arms[a].obj.vertices, arms[a].obj.faces), node.T_world_object
    ):
        return replace(node, pairs=node.pairs[:0], q_pregrasp_a=node.q_pregrasp_a[:0],
                       q_grasp_a=node.q_grasp_a[:0], q_pregrasp_b=node.q_pregrasp_b[:0],
                       q_grasp_b=node.q_grasp_b[:0])  # fmt: skip
    keep = np.ones(len(node), dtype=bool)
    for robot, Qs in ((ra, (node.q_grasp_a, node.q_pregrasp_a)),
                      (rb, (node.q_grasp_b, node.q_pregrasp_b))):  # fmt: skip
        checker = RobotCollisionChecker(robot, obstacles)
        open_width = float(robot.width_limits[1])
        for Q in Qs:
            keep &= checker.is_valid_batch(Q, open_width)
    return replace(
        node,
        pairs=node.pairs[keep],
        q_pregrasp_a=node.q_pregrasp_a[keep],
        q_grasp_a=node.q_grasp_a[keep],
        q_pregrasp_b=node.q_pregrasp_b[keep],
        q_grasp_b=node.q_grasp_b[keep],
        removed={**node.removed, "obstacles": int((~keep).sum())},
    )


def _failure(name: str, stage: str, nodes: Sequence[NodeGrasps]) -> RegraspFailure:
    removed: dict[str, int] = {}
    for n in nodes:
        for k, v in n.removed.items():
            removed[k] = removed.get(k, 0) + v
    where = "start" if stage == "start" else "goal"
    return RegraspFailure(stage, f"{name}: no arm has a grasp at the {where} pose", removed)
