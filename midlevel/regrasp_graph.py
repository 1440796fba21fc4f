"""The two-layer regrasp graph and its search (paper IV-C-3, Alg. 1).

Nodes of the **first layer** are object poses: the start pose, the goal pose and every
stable placement at every regrasp position on the table. Two nodes are joined when they
share at least one grasp that is collision-free and IK-feasible (with its motion
primitives) at both. The **second layer** holds the detail: one node per (pose, grasp) and
one edge per shared grasp.

Cost (documented contract)
--------------------------
An edge of the first layer is one *transfer*: pick the object up at ``u`` and put it down
at ``v`` without letting go. Its cost is the triple, compared lexicographically::

    c(u, v) = (1, (f(u) + f(v)) / 2, min_g || q_retract(u, g) - q_retract(v, g) ||_2)

over the grasps ``g`` shared by ``u`` and ``v`` (joint-space distance in radians between the
two retraction configurations, the motion the low level will plan while holding the
object). ``f`` is a node's fragility: the :attr:`~midlevel.placements.Placement.fragility`
of a regrasp node's placement (0 when its margin is at least the robust margin, towards 1 as
the margin shrinks), 0 at the start and the goal, which the plan cannot avoid. Along a path
the costs add up to ``(transfers, sum of f over the intermediate placements, motion)``, and
Dijkstra minimises that triple in order:

1. the fewest transfers (regrasps = transfers - 1) first;
2. among those, the least fragility: a fragile placement is used at an intermediate spot
   only when no path with as few regrasps avoids it (then the least fragile one), never
   when a robust one gives a path with the same number of regrasps, whatever the motion;
3. then the smallest transfer motion.

The grasps along the chosen path are then selected exactly, by dynamic programming over the
second layer, to minimise the whole arm motion: home -> first pre-grasp, every transfer,
every switch between the release pre-grasp and the next pre-grasp at an intermediate
placement, and the last pre-grasp -> home; a transfer with grasp ``g`` also costs
``grasp_cost[g]`` (radians of motion; the solver gives ``weight * (1 - robustness)``, so that
robust grasps are preferred where the path has a choice; also in the motion term of the first
layer's edges). ``GraphPath.cost`` reports
``REGRASP_COST * transfers + motion`` (``REGRASP_COST``, 100 rad, is the scalar ``weight``
of a first-layer edge besides its motion) and ``GraphPath.fragility`` the second term.
"""

from __future__ import annotations

import heapq
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import networkx as nx
import numpy as np

__all__ = [
    "REGRASP_COST",
    "NODE_ARRAY_FIELDS",
    "NodeGrasps",
    "GraphPath",
    "RegraspGraph",
    "build_regrasp_graph",
    "nodes_to_arrays",
    "nodes_from_arrays",
]

REGRASP_COST = 100.0

#: The array fields of :class:`NodeGrasps` (stored read-only; serialised by the cache).
NODE_ARRAY_FIELDS = (
    "T_world_object",
    "backward",
    "grasp_ids",
    "q_pregrasp",
    "q_grasp",
    "q_retract",
    "T_world_tcp",
)


@dataclass(frozen=True, eq=False)
class NodeGrasps:
    """The grasps usable at one object pose, with their key configurations.

    Attributes:
        name: node name (``"start"``, ``"goal"``, ``"p3@r1"``...).
        role: ``"start"``, ``"goal"`` or ``"regrasp"``.
        T_world_object: ``(4, 4)`` float, the object pose, metres.
        backward: ``(3,)`` float unit vector, retraction direction at this pose.
        grasp_ids: ``(k,)`` int, indices into the object's grasp set, ascending.
        q_pregrasp, q_grasp, q_retract: ``(k, n)`` float, joint configurations (radians).
        T_world_tcp: ``(k, 4, 4)`` float, TCP poses at the grasp key pose.
        removed: how many grasps each check removed, in check order (e.g.
            ``{"collision:table": 40, "ik": 12, "robot-collision": 3, "primitive": 5}``).
        placement_index: index of the stable placement for regrasp nodes, else ``-1``.
        position_index: index of the regrasp position for regrasp nodes, else ``-1``.
        q_use: ``(k, n)`` float, at a held goal with a use motion: the configuration at the
            end of the use motion (radians); else None.
    """

    name: str
    role: str
    T_world_object: np.ndarray
    backward: np.ndarray
    grasp_ids: np.ndarray
    q_pregrasp: np.ndarray
    q_grasp: np.ndarray
    q_retract: np.ndarray
    T_world_tcp: np.ndarray
    removed: dict[str, int] = field(default_factory=dict)
    placement_index: int = -1
    position_index: int = -1
    q_use: np.ndarray | None = None

    def __post_init__(self) -> None:
        for attr in NODE_ARRAY_FIELDS + ("q_use",):
            if getattr(self, attr) is None:
                continue
            arr = np.array(getattr(self, attr))
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)

    def __len__(self) -> int:
        return len(self.grasp_ids)

    def row(self, grasp_id: int) -> int:
        """Row of ``grasp_id`` in the per-grasp arrays."""
        i = int(np.searchsorted(self.grasp_ids, grasp_id))
        if i >= len(self.grasp_ids) or self.grasp_ids[i] != grasp_id:
            raise KeyError(f"grasp {grasp_id} is not feasible at node {self.name}")
        return i


@dataclass(frozen=True)
class GraphPath:
    """Result of the search: first-layer nodes and one grasp per transfer.

    Attributes:
        nodes: names of the first-layer nodes from start to goal.
        grasp_ids: the grasp used for each transfer ``nodes[i] -> nodes[i+1]``.
        cost: total cost (``REGRASP_COST`` per transfer plus joint motion, radians).
        motion: total joint-space motion of the key configurations, radians.
        fragility: sum of the fragilities of the intermediate placements (0 when all are
            robust), see the cost contract.
    """

    nodes: tuple[str, ...]
    grasp_ids: tuple[int, ...]
    cost: float
    motion: float
    fragility: float = 0.0

    @property
    def regrasps(self) -> int:
        return max(len(self.nodes) - 2, 0)


def _shared(a: NodeGrasps, b: NodeGrasps) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    common, ia, ib = np.intersect1d(
        a.grasp_ids, b.grasp_ids, assume_unique=True, return_indices=True
    )
    return common, ia, ib


class RegraspGraph:
    """The two layers over a list of :class:`NodeGrasps` (exactly one ``start`` and one ``goal``).

    Args:
        nodes: the first-layer nodes.
        fragility: per stable placement (indexed by :attr:`NodeGrasps.placement_index`), its
            :attr:`~midlevel.placements.Placement.fragility` in ``[0, 1]``; ``None``: every
            placement is robust. Start and goal nodes have fragility 0.
        grasp_cost: per grasp id, ``(n,)`` float >= 0, radians added to the motion of a
            transfer with that grasp; ``None``: none.

    Attributes:
        first: ``networkx.Graph`` of object poses; node attribute ``fragility``; edge
            attributes ``weight`` (``REGRASP_COST`` + motion), ``motion``, ``fragility``
            (the mean of the two nodes'), ``shared`` (number of shared grasps) and
            ``best_grasp``.
        second: ``networkx.Graph`` whose nodes are ``(pose name, grasp id)``; one edge per
            shared grasp between two poses, with attribute ``weight`` (transfer motion);
            built on first access.
    """

    def __init__(
        self,
        nodes: Sequence[NodeGrasps],
        fragility: Sequence[float] | None = None,
        grasp_cost: np.ndarray | Sequence[float] | None = None,
    ) -> None:
        self.nodes: dict[str, NodeGrasps] = {n.name: n for n in nodes}
        cost = None if grasp_cost is None else np.asarray(grasp_cost, dtype=np.float64).ravel()
        if cost is not None and not np.all(np.isfinite(cost) & (cost >= 0.0)):
            raise ValueError("grasp costs must be finite and >= 0")
        self.grasp_cost = cost
        roles = [n.role for n in nodes]
        if roles.count("start") != 1 or roles.count("goal") != 1:
            raise ValueError("a regrasp graph needs exactly one start and one goal node")
        self.start = next(n.name for n in nodes if n.role == "start")
        self.goal = next(n.name for n in nodes if n.role == "goal")
        frag = None if fragility is None else np.asarray(fragility, dtype=np.float64).reshape(-1)
        if frag is not None and not np.all((frag >= 0.0) & (frag <= 1.0)):
            raise ValueError("placement fragilities must lie in [0, 1]")
        self.fragility: dict[str, float] = {}
        for n in nodes:
            f = 0.0
            if n.role == "regrasp" and frag is not None and n.placement_index >= 0:
                if n.placement_index >= len(frag):
                    raise ValueError(
                        f"node {n.name}: placement {n.placement_index} has no fragility "
                        f"({len(frag)} given)"
                    )
                f = float(frag[n.placement_index])
            self.fragility[n.name] = f
        self.first = nx.Graph()
        self.second = nx.Graph()
        names = list(self.nodes)
        for name in names:
            node = self.nodes[name]
            self.first.add_node(
                name, role=node.role, grasps=len(node), fragility=self.fragility[name]
            )
            self.second.add_nodes_from(((name, int(g)) for g in node.grasp_ids), pose=name)
        for i, u in enumerate(names):
            for v in names[i + 1 :]:
                self._connect(u, v)

    def _connect(self, u: str, v: str) -> None:
        a, b = self.nodes[u], self.nodes[v]
        common, ia, ib = _shared(a, b)
        if len(common) == 0:
            return
        d = np.linalg.norm(a.q_retract[ia] - b.q_retract[ib], axis=1) + self._extra(common)
        best = int(np.argmin(d))
        self.first.add_edge(
            u,
            v,
            weight=REGRASP_COST + float(d[best]),
            motion=float(d[best]),
            fragility=0.5 * (self.fragility[u] + self.fragility[v]),
            shared=len(common),
            best_grasp=int(common[best]),
        )
        self.second.add_edges_from(
            ((u, int(g)), (v, int(g)), {"weight": float(w)}) for g, w in zip(common, d, strict=True)
        )

    def _extra(self, grasp_ids: np.ndarray) -> np.ndarray | float:
        """The grasp costs (rad) of ``grasp_ids``, or 0."""
        return 0.0 if self.grasp_cost is None else self.grasp_cost[grasp_ids]

    # --- search -------------------------------------------------------------------------------
    def search(self, q_home: np.ndarray) -> GraphPath | None:
        """Dijkstra on the first layer (lexicographic costs, see the cost contract), then the
        exact grasp choice along the path.

        Args:
            q_home: ``(n,)`` float, the robot's home configuration (both ends of the plan).

        Returns:
            The path, or ``None`` when the start and goal are not connected.
        """
        nodes = self._first_layer_path()
        if nodes is None:
            return None
        path = self._choose_grasps(nodes, np.asarray(q_home, dtype=np.float64))
        fragility = float(sum(self.fragility[n] for n in nodes[1:-1]))
        return GraphPath(path.nodes, path.grasp_ids, path.cost, path.motion, fragility)

    def _first_layer_path(self) -> tuple[str, ...] | None:
        """Dijkstra from start to goal minimising ``(transfers, fragility, motion)`` in
        lexicographic order (the sums of non-negative triples are ordered the same way, so
        the textbook algorithm applies); ties go to the node inserted first."""
        order = {name: i for i, name in enumerate(self.first.nodes)}
        best: dict[str, tuple[int, float, float]] = {self.start: (0, 0.0, 0.0)}
        parent: dict[str, str] = {}
        heap = [(0, 0.0, 0.0, order[self.start], self.start)]
        done: set[str] = set()
        while heap:
            t, f, m, _, u = heapq.heappop(heap)
            if u in done:
                continue
            done.add(u)
            if u == self.goal:
                break
            for v, e in self.first[u].items():
                if v in done:
                    continue
                cand = (t + 1, f + e["fragility"], m + e["motion"])
                if v not in best or cand < best[v]:
                    best[v] = cand
                    parent[v] = u
                    heapq.heappush(heap, (*cand, order[v], v))
        if self.goal not in done:
            return None
        path = [self.goal]
        while path[-1] != self.start:
            path.append(parent[path[-1]])
        return tuple(reversed(path))

    def _choose_grasps(self, nodes: tuple[str, ...], q_home: np.ndarray) -> GraphPath:
        """Viterbi over the transfers of ``nodes``: one shared grasp per transfer."""
        # Transfer i goes nodes[i] -> nodes[i+1] with a grasp in shared(i).
        options = []  # per transfer: (grasp ids, rows in u, rows in v, transfer cost)
        for u, v in zip(nodes[:-1], nodes[1:], strict=True):
            a, b = self.nodes[u], self.nodes[v]
            common, ia, ib = _shared(a, b)
            cost = np.linalg.norm(a.q_retract[ia] - b.q_retract[ib], axis=1)
            cost += np.linalg.norm(a.q_pregrasp[ia] - a.q_grasp[ia], axis=1)
            cost += np.linalg.norm(a.q_grasp[ia] - a.q_retract[ia], axis=1)
            cost += np.linalg.norm(b.q_retract[ib] - b.q_grasp[ib], axis=1)
            cost += np.linalg.norm(b.q_grasp[ib] - b.q_pregrasp[ib], axis=1)
            options.append((common, ia, ib, cost + self._extra(common)))
        first = self.nodes[nodes[0]]
        common, ia, _, cost = options[0]
        total = cost + np.linalg.norm(first.q_pregrasp[ia] - q_home, axis=1)
        back: list[np.ndarray] = []
        for k in range(1, len(options)):
            prev_common, _, prev_ib, _ = options[k - 1]
            common, ia, _, cost = options[k]
            w = self.nodes[nodes[k]]
            # switching at the intermediate placement: release pre-grasp -> next pre-grasp
            switch = np.linalg.norm(
                w.q_pregrasp[prev_ib][:, None, :] - w.q_pregrasp[ia][None, :, :], axis=2
            )
            cand = total[:, None] + switch  # (prev, next)
            arg = np.argmin(cand, axis=0)
            back.append(arg)
            total = cand[arg, np.arange(cand.shape[1])] + cost
        last = self.nodes[nodes[-1]]
        _, _, ib, _ = options[-1]
        total = total + np.linalg.norm(last.q_pregrasp[ib] - q_home, axis=1)
        j = int(np.argmin(total))
        motion = float(total[j])
        chosen = [j]
        for arg in reversed(back):
            chosen.append(int(arg[chosen[-1]]))
        chosen.reverse()
        grasp_ids = tuple(int(options[k][0][c]) for k, c in enumerate(chosen))
        transfers = len(nodes) - 1
        return GraphPath(nodes, grasp_ids, cost=REGRASP_COST * transfers + motion, motion=motion)


def build_regrasp_graph(
    nodes: Sequence[NodeGrasps],
    fragility: Sequence[float] | None = None,
    grasp_cost: Sequence[float] | None = None,
) -> RegraspGraph:
    """Build both layers of the regrasp graph over ``nodes`` (``fragility`` per placement,
    ``grasp_cost`` per grasp, see :class:`RegraspGraph`)."""
    return RegraspGraph(nodes, fragility, grasp_cost)


def nodes_to_arrays(nodes: Sequence[NodeGrasps]) -> dict[str, np.ndarray]:
    """``nodes`` as a flat dictionary of numpy arrays (for the persistent cache)."""
    out: dict[str, np.ndarray] = {"count": np.array([len(nodes)])}
    for i, n in enumerate(nodes):
        for attr in NODE_ARRAY_FIELDS:
            out[f"{i}/{attr}"] = np.asarray(getattr(n, attr))
        out[f"{i}/meta"] = np.array([n.name, n.role])
        out[f"{i}/index"] = np.array([n.placement_index, n.position_index])
        out[f"{i}/removed_keys"] = np.array(list(n.removed), dtype=str)
        out[f"{i}/removed_values"] = np.array(list(n.removed.values()), dtype=np.int64)
        if n.q_use is not None:
            out[f"{i}/q_use"] = np.asarray(n.q_use)
    return out


def nodes_from_arrays(arrays: Mapping[str, np.ndarray]) -> list[NodeGrasps]:
    """The nodes stored by :func:`nodes_to_arrays` (raises ``KeyError``, ``ValueError`` or
    ``IndexError`` on arrays it did not write)."""
    nodes = []
    for i in range(int(arrays["count"][0])):
        name, role = (str(v) for v in arrays[f"{i}/meta"])
        pi, si = (int(v) for v in arrays[f"{i}/index"])
        removed = dict(
            zip(
                (str(k) for k in arrays[f"{i}/removed_keys"]),
                (int(v) for v in arrays[f"{i}/removed_values"]),
                strict=True,
            )
        )
        fields = {attr: arrays[f"{i}/{attr}"] for attr in NODE_ARRAY_FIELDS}
        nodes.append(
            NodeGrasps(
                name=name,
                role=role,
                removed=removed,
                placement_index=pi,
                position_index=si,
                q_use=arrays[f"{i}/q_use"] if f"{i}/q_use" in arrays else None,
                **fields,
            )
        )
    return nodes
