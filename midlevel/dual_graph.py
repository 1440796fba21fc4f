"""The graph of regrasp planning with several arms (:mod:`midlevel.dual_regrasp`):
single-arm and dual-arm sequences in one graph, the search chooses (Wan, Harada, Kanehiro,
"Preparatory Manipulation Planning using Automatically Determined Single and Dual Arms").

Every arm is its own :class:`~midlevel.regrasp.RegraspSolver` (its robot at its base, its
gripper and grasps, its static world holding the other arms at home); they share the object.

Graph
-----
Object-pose nodes: the start, the goal, every regrasp placement (each arm's own
:class:`~midlevel.regrasp_graph.NodeGrasps` at the same poses, as its solver builds them) and
every handover node (:mod:`midlevel.handover`, one set per pair of arms). The search runs on
the grasp level: a state is (pose node, arm, grasp), once as *arriving* (the arm holds the
object there, about to let go) and once as *departing* (the arm holds it there, about to carry
it away). Edges, all directed:

* **transfer** by arm ``x`` with grasp ``g``: departing ``(u, x, g)`` -> arriving
  ``(v, x, g)`` (``u`` not the goal, ``v`` not the start);
* **table regrasp** at a placement ``p``: arriving ``(p, x, g)`` -> departing ``(p, y, h)``:
  ``x`` puts the object down, ``y`` (the same arm with another grasp, or another arm) picks it
  up with any of its grasps usable there;
* **handover** at a handover node: arriving ``(h, x, g)`` -> departing ``(h, y, g')`` for every
  valid pair (both directions: pairs are symmetric);
* a source before every departing state at the start, a sink after every arriving state at
  the goal: either arm may pick the object up at the start and put it down at the goal.

Costs (:class:`DualCosts`), added up along a path and minimised by Dijkstra (one scalar, so
that handovers and table regrasps compete):

* ``transfer`` per transfer (the role of :data:`~midlevel.regrasp_graph.REGRASP_COST`), plus
  the robustness cost of its grasp (the solver's ``robust_weight * (1 - robustness)``, rad);
* ``table_regrasp`` per table regrasp, plus ``fragility`` times the placement's fragility;
* ``handover`` per handover;
* ``motion`` per radian of joint motion between key configurations: home -> pre-grasp ->
  grasp at a pick; grasp -> retraction (lift), retraction -> retraction (the carry), retraction
  -> grasp (lower) in a transfer; grasp -> pre-grasp -> home at a release; a handover node's
  carry configuration is the grasp itself (no lift in the air). At a table regrasp by one arm
  the motion is the single-arm one (release pre-grasp -> next pre-grasp); between two arms the
  releasing arm returns home and the picking arm comes from home.

A single-arm path therefore costs what the single-arm contract counts as motion, plus
``transfer`` per transfer and ``table_regrasp`` per regrasp (the single-arm search is
lexicographic, transfers first; here the weights decide, so plans of one arm may differ).

:class:`DualGraph` builds it and searches it (Dijkstra, ``scipy.sparse.csgraph``);
:func:`midlevel.dual_regrasp.plan_dual` gathers its nodes and expands the path into key poses
(:func:`midlevel.dual_keyposes.expand_dual`).
"""

from __future__ import annotations

import itertools
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from lowlevel.errors import InputError
from midlevel.handover import HandoverNode
from midlevel.regrasp_graph import REGRASP_COST, NodeGrasps

if TYPE_CHECKING:
    from midlevel.regrasp import RegraspSolver

__all__ = ["DualCosts", "DualStep", "DualGraph", "build_dual_graph"]


@dataclass(frozen=True)
class DualCosts:
    """Weights of the dual-arm regrasp graph (see the module doc).

    Attributes:
        transfer: per transfer (pick, carry, put down or hand over), like
            :data:`~midlevel.regrasp_graph.REGRASP_COST` (100).
        table_regrasp: per regrasp on the table (put down, pick up again), 20.
        handover: per handover between two arms in the air, 20.
        motion: per radian of joint motion, 1.
        fragility: per unit of fragility of a placement used for a table regrasp, 10.
    """

    transfer: float = REGRASP_COST
    table_regrasp: float = 20.0
    handover: float = 20.0
    motion: float = 1.0
    fragility: float = 10.0

    def __post_init__(self) -> None:
        for name in ("transfer", "table_regrasp", "handover", "motion", "fragility"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"dual regrasp cost {name} must be finite and >= 0, got {v}")


@dataclass(frozen=True)
class DualStep:
    """One step of a dual-arm plan.

    Attributes:
        kind: ``"transfer"`` (``arm`` carries the object from ``node`` to ``to_node`` with
            ``grasp_id``), ``"table"`` (a table regrasp at placement ``node``: ``arm`` puts
            it down with ``grasp_id``, ``to_arm`` picks it up with ``to_grasp_id``) or
            ``"handover"`` (at handover node ``node`` from ``arm`` with ``grasp_id`` to
            ``to_arm`` with ``to_grasp_id``).
    """

    kind: str
    arm: str
    node: str
    grasp_id: int
    to_node: str = ""
    to_arm: str = ""
    to_grasp_id: int = -1

    def __str__(self) -> str:
        if self.kind == "transfer":
            return f"{self.arm}: transfer {self.node} -> {self.to_node} with grasp {self.grasp_id}"
        what = "handover" if self.kind == "handover" else "table regrasp"
        return (
            f"{what} at {self.node}: {self.arm} (grasp {self.grasp_id}) -> "
            f"{self.to_arm} (grasp {self.to_grasp_id})"
        )


@dataclass(frozen=True, eq=False)
class _Entry:
    """A pose node seen by one arm: its grasps and key configurations (``(k, n)``)."""

    arm: str
    name: str
    kind: str  # "start", "goal", "regrasp" or "handover"
    T_world_object: np.ndarray
    grasp_ids: np.ndarray
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    q_carry: np.ndarray  # retraction; the grasp itself at a handover node
    fragility: float = 0.0


def _entry(arm: str, node: NodeGrasps, kind: str, fragility: float = 0.0, rows=None) -> _Entry:
    rows = np.arange(len(node)) if rows is None else np.asarray(rows, dtype=np.int64)
    carry = node.q_grasp if kind == "handover" else node.q_retract
    return _Entry(
        arm, node.name, kind, node.T_world_object, node.grasp_ids[rows],
        node.q_pregrasp[rows], node.q_grasp[rows], carry[rows], fragility,
    )  # fmt: skip


def _norm(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.asarray(a) - np.asarray(b), axis=-1)


class DualGraph:
    """The grasp-level graph of a dual-arm query (module doc) and its search.

    Args:
        arms: arm name -> solver.
        nodes: arm name -> its pose nodes (exactly one start and one goal among them).
        handovers: the handover nodes (their :attr:`~midlevel.handover.HandoverNode.arms`
            name arms of ``arms``).
        costs: the weights.
    """

    SOURCE, SINK = 0, 1

    def __init__(
        self,
        arms: Mapping[str, RegraspSolver],
        nodes: Mapping[str, Sequence[NodeGrasps]],
        handovers: Sequence[HandoverNode],
        costs: DualCosts,
        goal_arms: Collection[str] | None = None,
    ) -> None:
        self.arms = dict(arms)
        self.costs = costs
        self.goal_arms = None if goal_arms is None else frozenset(goal_arms)
        self.handovers = {h.name: h for h in handovers}
        self.entries: list[_Entry] = []
        for x, solver in self.arms.items():
            frag = [p.fragility for p in solver.placements]
            for node in nodes[x]:
                f = frag[node.placement_index] if node.role == "regrasp" else 0.0
                if len(node):
                    self.entries.append(_entry(x, node, node.role, float(f)))
        for h in handovers:
            for side, x in enumerate(h.arms):
                node = h.node_a if side == 0 else h.node_b
                rows = np.flatnonzero(np.isin(node.grasp_ids, h.pairs[:, side]))
                self.entries.append(_entry(x, node, "handover", 0.0, rows))
        self.index = {(e.arm, e.name): i for i, e in enumerate(self.entries)}
        # state ids: 0 source, 1 sink, then per entry an arriving and a departing block
        self.arrive, self.depart = [], []
        n = 2
        for e in self.entries:
            self.arrive.append(n)
            self.depart.append(n + len(e.grasp_ids))
            n += 2 * len(e.grasp_ids)
        self.hubs: dict[tuple[str, str], int] = {}
        for e in self.entries:
            if e.kind == "regrasp":
                self.hubs[(e.arm, e.name)] = n
                n += 1
        self.n_states = n
        # edges: source, target, constant cost part (by kind), motion (rad), label
        self._rows: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._const: list[np.ndarray] = []
        self._motion: list[np.ndarray] = []
        self._kind: list[np.ndarray] = []
        self._build()
        rows, cols = np.concatenate(self._rows), np.concatenate(self._cols)
        const, motion = np.concatenate(self._const), np.concatenate(self._motion)
        self.edge_kind = np.concatenate(self._kind)
        self.edge_const, self.edge_motion = const, motion
        weight = const + costs.motion * motion + 1e-9  # explicit zeros would vanish
        self.matrix = csr_matrix((weight, (rows, cols)), shape=(n, n))
        self.edge_of = {
            (int(r), int(c)): k for k, (r, c) in enumerate(zip(rows, cols, strict=True))
        }
        self.state_of = np.full((n, 3), -1, dtype=np.int64)  # entry, row, 0 arrive / 1 depart
        for i, e in enumerate(self.entries):
            k = len(e.grasp_ids)
            self.state_of[self.arrive[i] : self.arrive[i] + k] = np.c_[
                np.full(k, i), np.arange(k), np.zeros(k, np.int64)
            ]
            self.state_of[self.depart[i] : self.depart[i] + k] = np.c_[
                np.full(k, i), np.arange(k), np.ones(k, np.int64)
            ]

    @property
    def n_edges(self) -> int:
        return len(self.edge_kind)

    # --- construction ---------------------------------------------------------------------
    def _add(self, r, c, const, motion, kind: int) -> None:
        r, c = np.atleast_1d(np.asarray(r, np.int64)), np.atleast_1d(np.asarray(c, np.int64))
        self._rows.append(r)
        self._cols.append(c)
        self._const.append(np.broadcast_to(np.asarray(const, np.float64), r.shape).copy())
        self._motion.append(np.broadcast_to(np.asarray(motion, np.float64), r.shape).copy())
        self._kind.append(np.full(r.shape, kind, dtype=np.int8))

    KINDS = ("end", "transfer", "table", "handover", "hub")

    def _build(self) -> None:
        for i, e in enumerate(self.entries):
            home = self.arms[e.arm].robot.q_home
            k = np.arange(len(e.grasp_ids))
            pick = _norm(home, e.q_pregrasp) + _norm(e.q_pregrasp, e.q_grasp)
            if e.kind == "start":
                self._add(np.full(len(k), self.SOURCE), self.depart[i] + k, 0.0, pick, 0)
            if e.kind == "goal" and (self.goal_arms is None or e.arm in self.goal_arms):
                self._add(self.arrive[i] + k, np.full(len(k), self.SINK), 0.0, pick, 0)
            if e.kind == "regrasp":
                self._table_edges(i, e, pick)
        self._transfer_edges()
        for h in self.handovers.values():
            self._handover_edges(h)

    def _transfer_edges(self) -> None:
        c = self.costs
        for x, solver in self.arms.items():
            robust = solver.params.robust_weight * (1.0 - np.asarray(solver.grasps.robustness))
            ids = [i for i, e in enumerate(self.entries) if e.arm == x]
            if not ids:
                continue
            ent = np.concatenate([np.full(len(self.entries[i].grasp_ids), i) for i in ids])
            row = np.concatenate([np.arange(len(self.entries[i].grasp_ids)) for i in ids])
            gid = np.concatenate([self.entries[i].grasp_ids for i in ids])
            carry = np.concatenate([self.entries[i].q_carry for i in ids])
            prim = np.concatenate(
                [_norm(self.entries[i].q_grasp, self.entries[i].q_carry) for i in ids]
            )
            kind = np.array([self.entries[i].kind for i in ent])
            order = np.argsort(gid, kind="stable")
            bounds = np.flatnonzero(np.diff(gid[order])) + 1
            for grp in np.split(order, bounds):
                if len(grp) < 2:
                    continue
                u, v = np.repeat(grp, len(grp)), np.tile(grp, len(grp))
                sel = (u != v) & (kind[u] != "goal") & (kind[v] != "start")
                u, v = u[sel], v[sel]
                if len(u) == 0:
                    continue
                motion = prim[u] + _norm(carry[u], carry[v]) + prim[v] + robust[gid[u]]
                src = np.array([self.depart[j] for j in ent[u]]) + row[u]
                dst = np.array([self.arrive[j] for j in ent[v]]) + row[v]
                self._add(src, dst, c.transfer, motion, 1)

    def _table_edges(self, i: int, e: _Entry, pick: np.ndarray) -> None:
        c = self.costs
        const = c.table_regrasp + c.fragility * e.fragility
        k = len(e.grasp_ids)
        # one arm: release pre-grasp -> next pre-grasp (another grasp)
        down = _norm(e.q_grasp, e.q_pregrasp)
        switch = _norm(e.q_pregrasp[:, None], e.q_pregrasp[None, :])
        a, b = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
        sel = a != b
        a, b = a[sel], b[sel]
        self._add(
            self.arrive[i] + a, self.depart[i] + b, const, down[a] + switch[a, b] + down[b], 2
        )
        # another arm: the releasing arm goes home (into the hub of (arm, placement)), the
        # picking one comes from home
        hub = self.hubs[(e.arm, e.name)]
        home = self.arms[e.arm].robot.q_home
        self._add(
            self.arrive[i] + np.arange(k),
            np.full(k, hub),
            const,
            down + _norm(e.q_pregrasp, home),
            2,
        )
        for y in self.arms:
            j = self.index.get((y, e.name))
            if y == e.arm or j is None:
                continue
            other = self.entries[j]
            home_y = self.arms[y].robot.q_home
            m = _norm(home_y, other.q_pregrasp) + _norm(other.q_pregrasp, other.q_grasp)
            n = len(other.grasp_ids)
            self._add(np.full(n, hub), self.depart[j] + np.arange(n), 0.0, m, 4)

    def _handover_edges(self, h: HandoverNode) -> None:
        c = self.costs
        xa, xb = h.arms
        ia, ib = self.index[(xa, h.name)], self.index[(xb, h.name)]
        ea, eb = self.entries[ia], self.entries[ib]
        ra = np.searchsorted(ea.grasp_ids, h.pairs[:, 0])
        rb = np.searchsorted(eb.grasp_ids, h.pairs[:, 1])
        ha, hb = self.arms[xa].robot.q_home, self.arms[xb].robot.q_home
        # the receiver comes from home to its grasp, the giver opens and goes home
        in_a = _norm(ha, h.q_pregrasp_a) + _norm(h.q_pregrasp_a, h.q_grasp_a)
        in_b = _norm(hb, h.q_pregrasp_b) + _norm(h.q_pregrasp_b, h.q_grasp_b)
        self._add(self.arrive[ia] + ra, self.depart[ib] + rb, c.handover, in_a + in_b, 3)
        self._add(self.arrive[ib] + rb, self.depart[ia] + ra, c.handover, in_a + in_b, 3)

    # --- search -----------------------------------------------------------------------------
    def search(self) -> tuple[list[int], float] | None:
        """The cheapest state path source -> sink and its cost, or ``None``."""
        dist, pred = dijkstra(self.matrix, indices=self.SOURCE, return_predecessors=True)
        if not np.isfinite(dist[self.SINK]):
            return None
        path = [self.SINK]
        while path[-1] != self.SOURCE:
            path.append(int(pred[path[-1]]))
        return path[::-1], float(dist[self.SINK])

    def steps(self, path: Sequence[int]) -> tuple[tuple[DualStep, ...], dict[str, float]]:
        """The steps of a state path and its cost breakdown."""
        c = self.costs
        out: list[DualStep] = []
        br = {"transfer": 0.0, "table_regrasp": 0.0, "handover": 0.0, "fragility": 0.0}
        motion = 0.0
        for s, t in itertools.pairwise(path):
            k = self.edge_of[(s, t)]
            motion += float(self.edge_motion[k])
            kind = self.KINDS[int(self.edge_kind[k])]
            const = float(self.edge_const[k])
            if kind == "transfer":
                br["transfer"] += const
                (ei, ri, _), (ej, rj, _) = self.state_of[s], self.state_of[t]
                a, b = self.entries[ei], self.entries[ej]
                out.append(DualStep("transfer", a.arm, a.name, int(a.grasp_ids[ri]), b.name))
            elif kind in ("table", "handover"):
                if kind == "handover":
                    br["handover"] += const
                else:
                    br["table_regrasp"] += c.table_regrasp
                    br["fragility"] += const - c.table_regrasp
                ei, ri, _ = self.state_of[s]
                a = self.entries[ei]
                if t in self.hubs.values():  # the picking arm follows the hub
                    out.append(DualStep("table", a.arm, a.name, int(a.grasp_ids[ri])))
                    continue
                ej, rj, _ = self.state_of[t]
                b = self.entries[ej]
                out.append(
                    DualStep(kind, a.arm, a.name, int(a.grasp_ids[ri]), a.name, b.arm,
                             int(b.grasp_ids[rj]))
                )  # fmt: skip
            elif kind == "hub":
                ej, rj, _ = self.state_of[t]
                b = self.entries[ej]
                last = out[-1]
                out[-1] = DualStep(
                    "table", last.arm, last.node, last.grasp_id, last.node, b.arm,
                    int(b.grasp_ids[rj]),
                )  # fmt: skip
        br["motion"] = c.motion * motion
        br["motion_rad"] = motion
        return tuple(out), br


def build_dual_graph(
    arms: Mapping[str, RegraspSolver],
    nodes: Mapping[str, Sequence[NodeGrasps]],
    handovers: Sequence[HandoverNode] = (),
    costs: DualCosts | None = None,
) -> DualGraph:
    """The :class:`DualGraph` over each arm's pose ``nodes`` and the ``handovers``."""
    return DualGraph(arms, nodes, handovers, costs or DualCosts())
