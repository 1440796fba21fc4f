"""The online search of a regrasp query and its outcome (paper Alg. 1, part 1).

:func:`search_regrasp` builds the :class:`~midlevel.regrasp_graph.RegraspGraph` of a query's
start, goal and regrasp nodes and searches it; the outcome is a :class:`RegraspPlan` (the key
poses, once the path is expanded, :func:`midlevel.keyposes.expand_path`) or an
:class:`RegraspFailure` saying which stage failed, which checks removed the grasps and which movable
obstacles were in the way.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from midlevel.keyposes import KeyPose
from midlevel.regrasp_graph import GraphPath, NodeGrasps, RegraspGraph

__all__ = ["RegraspPlan", "RegraspFailure", "search_regrasp"]


@dataclass(frozen=True)
class RegraspFailure:
    """Why no regrasp plan exists; a semantic attachment upstream learns from it.

    Attributes:
        stage: ``"start"`` (no grasp survives at the start pose), ``"goal"`` (none at the
            goal) or ``"graph"`` (grasps exist at both, but no sequence of placements joins
            them).
        reason: one readable line.
        removed: check -> number of grasps it removed at the failing pose (see module doc).
        blockers: the query's ``movable`` obstacles whose presence removed candidates at the
            failing poses (every pose searched, for ``"graph"``); empty when none did. The
            failure may persist without them: a caller that learns from it (the attachment
            loop) re-checks without them.
    """

    stage: str
    reason: str
    removed: dict[str, int] = field(default_factory=dict)
    blockers: tuple[str, ...] = ()

    ok = False

    def __str__(self) -> str:
        return self.reason


@dataclass(frozen=True, eq=False)
class RegraspPlan:
    """A regrasp plan: the key poses of Alg. 1 from home to home.

    Attributes:
        object_name: the object reoriented.
        keyposes: the key poses in execution order.
        path: the first-layer path and the grasp of every transfer.
        grasps_in_object: ``(t, 4, 4)`` float, ``T_object_tcp`` of each transfer's grasp.
        grasp_widths: ``(t,)`` float, jaw width of each transfer's grasp, metres.
        timings: seconds spent per stage (``ik_init``, ``ik_regrasp``, ``ik_goal``, ``search``).
        graph: the regrasp graph that was searched (for pictures).
    """

    object_name: str
    keyposes: tuple[KeyPose, ...]
    path: GraphPath
    grasps_in_object: np.ndarray
    grasp_widths: np.ndarray
    timings: dict[str, float]
    graph: RegraspGraph | None = None

    ok = True

    @property
    def regrasps(self) -> int:
        return self.path.regrasps


def _blockers(nodes: Sequence[NodeGrasps], movable: Sequence[str]) -> tuple[str, ...]:
    """The ``movable`` obstacles whose presence removed candidates at ``nodes``.

    A hand collision names its body (``collision:<name>``); a robot collision does not, so when
    one removed candidates every movable obstacle is named (it may have been any of them).
    """
    if not movable:
        return ()
    if any(n.removed.get("robot-collision", 0) > 0 for n in nodes):
        return tuple(sorted(movable))
    hit = {m for n in nodes for m in movable if n.removed.get(f"collision:{m}", 0) > 0}
    return tuple(sorted(hit))


def _why(name: str, node: NodeGrasps, where: str) -> str:
    """One line: no grasp of object ``name`` survives at ``node`` (``where``), and which checks
    removed them."""
    parts = [f"{k} ({v} grasps)" for k, v in node.removed.items() if v]
    detail = ", ".join(parts) if parts else "no grasp to test"
    return f"{name}: no grasp at {where} survives: {detail}"


def search_regrasp(
    name: str,
    start: NodeGrasps,
    goal: NodeGrasps,
    regrasp: Sequence[NodeGrasps],
    present: Sequence[str],
    fragility: Sequence[float],
    transfer_costs: np.ndarray,
    q_home: np.ndarray,
) -> tuple[RegraspGraph, GraphPath] | RegraspFailure:
    """The regrasp graph of a query for object ``name`` and its cheapest path from ``start``
    to ``goal`` through the ``regrasp`` nodes, or why there is none.

    Args:
        name: the object's name (for the reasons).
        start, goal: the query's start and goal nodes.
        regrasp: the nodes at the regrasp spots (the empty ones are left out of the graph).
        present: the query's movable obstacles present in its scene (the candidates for
            :attr:`RegraspFailure.blockers`).
        fragility: every placement's :attr:`~midlevel.placements.Placement.fragility`.
        transfer_costs: ``(n,)`` radians added to a transfer with each grasp (robustness).
        q_home: the robot's home configuration, where the path starts and ends.

    Returns:
        ``(graph, path)``, or an :class:`RegraspFailure` of stage ``"goal"`` or ``"start"`` (no
        grasp survives there) or ``"graph"`` (no path joins them).
    """
    if len(goal) == 0:
        return RegraspFailure(
            "goal",
            _why(name, goal, "the goal pose"),
            dict(goal.removed),
            _blockers([goal], present),
        )
    if len(start) == 0:
        return RegraspFailure(
            "start",
            _why(name, start, "the start pose"),
            dict(start.removed),
            _blockers([start], present),
        )
    graph = RegraspGraph([start, goal, *[n for n in regrasp if len(n)]], fragility, transfer_costs)
    path = graph.search(q_home)
    if path is None:
        removed: dict[str, int] = {}
        for node in (start, goal, *regrasp):
            for k, v in node.removed.items():
                removed[k] = removed.get(k, 0) + v
        return RegraspFailure(
            "graph",
            f"{name}: {len(start)} grasps survive at the start and {len(goal)} at "
            f"the goal, but no sequence of the {len(regrasp)} regrasp placements connects them",
            removed,
            _blockers([start, goal, *regrasp], present),
        )
    return graph, path
