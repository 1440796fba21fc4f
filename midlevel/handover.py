"""Handover poses for two arms: object poses in the air where one arm hands the object over to
the other (dual-arm regrasp; Wan, Harada, Kanehiro, "Preparatory Manipulation Planning using
Automatically Determined Single and Dual Arms").

Each arm is its own :class:`~midlevel.regrasp.RegraspSolver` (its robot at its base pose, its
gripper and grasps); the two share the object.

:func:`sample_handover_poses` draws candidate object poses in the arms' common workspace;
:func:`handover_node` keeps, at one pose, the grasp **pairs** ``(grasp of arm a, grasp of arm
b)`` with which the object can pass between them; :func:`handover_nodes` does both.

A pair ``(g, h)`` at pose ``T_world_object`` is valid when:

1. each grasp is usable there by its own arm in the static ``world`` (table, obstacles; no
   other arm): :meth:`~midlevel.regrasp.RegraspSolver.evaluate_pose` with role
   ``"handover"`` — the hand clears the world, IK exists, the straight pre-grasp primitive
   (open, ω back along the approach: the receiver's approach and the giver's release) and
   the retraction primitive (ω up) are IK-trackable, and the robot at the pre-grasp and the
   grasp clears the world and the object (the pad layer excepted, as everywhere);
2. *prefilter* (cheap, numpy): the two TCPs are at least ``min_tcp_distance`` apart (closer,
   the finger pads of the two hands would meet on the object); the survivors are ordered
   most opposed approach axes first (``z_a · z_b`` ascending), then the TCPs farthest apart,
   then the grasp ids, and that order is then spread over the grasps (rounds of a greedy
   matching: the first pairs use distinct grasps of both arms, so that the graph gets many
   grasps to connect with) — a deterministic order;
3. the two hands (gripper meshes at their grasp widths, posed from the grasps) are at least
   ``margin`` apart (fcl distance; bounding spheres skip the pairs surely apart);
4. the two arms clear each other (every collision geometry, the base included): arm a at its
   grasp against arm b at its grasp, and each arm's pre-grasp (jaws at the approach width)
   against the other at its grasp (batched :class:`~lowlevel.robot_collision.RobotCollisionChecker`
   queries with the other arm added by :func:`lowlevel.robot_obstacles.add_robot_bodies`).

The pre-grasp of a grasp is both the receiver's approach and the giver's release, so a pair
valid for a -> b is valid for b -> a: pairs are symmetric. The candidates are tested in the
order of step 2 until ``max_pairs`` are valid (or ``max_tests`` were tested).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import fcl
import numpy as np
from scipy.spatial.transform import Rotation

from lowlevel.collision import CollisionScene, fcl_transform
from lowlevel.errors import InputError
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.robot_obstacles import add_robot_bodies
from lowlevel.transform import make_transform
from midlevel.pose_checks import PoseSpec
from midlevel.regrasp_graph import NodeGrasps

if TYPE_CHECKING:
    from midlevel.gripper import Gripper
    from midlevel.regrasp import RegraspSolver

__all__ = [
    "HANDOVER_MARGIN",
    "HandoverNode",
    "common_world",
    "sample_handover_poses",
    "handover_node",
    "handover_nodes",
]

#: Default clearance between the two hands at a handover, metres.
HANDOVER_MARGIN = 0.01
_UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, eq=False)
class HandoverNode:
    """One handover pose and the grasp pairs valid there (arm a's grasp, arm b's grasp).

    Attributes:
        name: node name (``"h0"``...).
        arms: the names of arm a and arm b.
        T_world_object: ``(4, 4)`` float, the object pose in the air, metres.
        pairs: ``(m, 2)`` int, grasp ids ``(g_a, g_b)``, in the tested order (step 2 of the
            module doc); valid both ways (a -> b and b -> a).
        q_pregrasp_a, q_grasp_a, q_pregrasp_b, q_grasp_b: ``(m, n)`` float, each arm's
            pre-grasp (approach / release) and grasp configurations per pair, radians.
        node_a, node_b: each arm's :class:`~midlevel.regrasp_graph.NodeGrasps` at the pose
            (step 1: every grasp usable there by that arm alone).
        removed: pairs removed per check (``"tcp-distance"``, ``"hands"``, ``"arms"``) and
            those left untested (``"untested"``).
    """

    name: str
    arms: tuple[str, str]
    T_world_object: np.ndarray
    pairs: np.ndarray
    q_pregrasp_a: np.ndarray
    q_grasp_a: np.ndarray
    q_pregrasp_b: np.ndarray
    q_grasp_b: np.ndarray
    node_a: NodeGrasps
    node_b: NodeGrasps
    removed: dict[str, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.pairs)


def common_world(arm_a: RegraspSolver, arm_b: RegraspSolver) -> CollisionScene:
    """The bodies found in both arms' static worlds under the same name at the same pose (the
    table and the obstacles; each arm's world holds the *other* arm at home, which the two do
    not share)."""
    out = CollisionScene()
    for name in arm_a.scene.names:
        if name not in arm_b.scene:
            continue
        ba, bb = arm_a.scene.body(name), arm_b.scene.body(name)
        if np.allclose(ba.T_world_body, bb.T_world_body, atol=1e-12):
            out.add(name, ba.geometry, ba.T_world_body, ba.mesh)
    return out


def sample_handover_poses(
    arm_a: RegraspSolver,
    arm_b: RegraspSolver,
    n: int,
    seed: int,
    heights: tuple[float, float] = (0.25, 0.45),
    half_extents: tuple[float, float] = (0.10, 0.15),
) -> np.ndarray:
    """``(n, 4, 4)`` candidate object poses in the air between the two arms.

    The rule: the object's centre of mass is uniform in a box centred (in x, y) on the
    midpoint of the two robot bases, ``half_extents[0]`` m along the line joining the bases,
    ``half_extents[1]`` m across it, and ``heights`` m above the table (the lower bound raised
    to the object's radius about its centre of mass, so that no rotation reaches the table);
    the rotation is uniform on SO(3). Drawn with ``numpy.random.default_rng(seed)``.
    """
    if n < 0:
        raise InputError(f"the number of handover poses must be >= 0, got {n}")
    lo_z, hi_z = float(heights[0]), float(heights[1])
    obj = arm_a.obj
    com = np.asarray(obj.center_of_mass, dtype=np.float64)
    radius = float(np.linalg.norm(obj.vertices - com, axis=1).max())
    lo_z = max(lo_z, radius + 1e-3)
    if not hi_z >= lo_z:
        raise InputError(
            f"{obj.name}: handover heights {heights} m leave no room above the table for its "
            f"radius {radius:.3f} m"
        )
    pa = arm_a.robot.T_world_base[:3, 3]
    pb = arm_b.robot.T_world_base[:3, 3]
    mid = 0.5 * (pa + pb)
    along = pb[:2] - pa[:2]
    norm = float(np.linalg.norm(along))
    if norm < 1e-9:
        raise InputError("the two robot bases coincide: no handover workspace between them")
    u = np.array([along[0], along[1], 0.0]) / norm
    v = np.array([-u[1], u[0], 0.0])
    rng = np.random.default_rng(seed)
    s = rng.uniform(-1.0, 1.0, size=(n, 2)) * np.asarray(half_extents, dtype=np.float64)
    z = rng.uniform(lo_z, hi_z, size=n)
    R = Rotation.random(max(n, 1), random_state=rng).as_matrix().reshape(-1, 3, 3)[:n]
    p_com = mid[None, :2] + s[:, :1] * u[None, :2] + s[:, 1:] * v[None, :2]
    out = np.zeros((n, 4, 4))
    for i in range(n):
        c = np.array([p_com[i, 0], p_com[i, 1], z[i]])
        out[i] = make_transform(R[i], c - R[i] @ com)
    return out


def _hand_objects(gripper: Gripper, T_world_tcp: np.ndarray, width: float) -> list:
    """fcl objects of ``gripper``'s parts at jaw ``width`` (m) with its TCP at ``T_world_tcp``."""
    poses = T_world_tcp @ gripper.part_poses(width)
    return [
        fcl.CollisionObject(g, fcl_transform(T))
        for g, T in zip(gripper.part_geometries(), poses, strict=True)
    ]


def _hand_sphere(gripper: Gripper) -> tuple[np.ndarray, float]:
    """A sphere (centre in the TCP frame, radius, metres) holding the hand at any width."""
    pts = []
    for w in (gripper.min_width, gripper.max_width):
        for T, v in zip(gripper.part_poses(w), gripper.part_hull_vertices(), strict=True):
            pts.append(v @ T[:3, :3].T + T[:3, 3])
    P = np.concatenate(pts)
    c = 0.5 * (P.min(axis=0) + P.max(axis=0))
    return c, float(np.linalg.norm(P - c, axis=1).max())


def hands_distance(
    gripper_a: Gripper,
    T_world_tcp_a: np.ndarray,
    width_a: float,
    gripper_b: Gripper,
    T_world_tcp_b: np.ndarray,
    width_b: float,
) -> float:
    """The smallest fcl distance between the parts of two hands (metres; <= 0 in contact)."""
    objs_a = _hand_objects(gripper_a, T_world_tcp_a, width_a)
    objs_b = _hand_objects(gripper_b, T_world_tcp_b, width_b)
    best = np.inf
    for oa in objs_a:
        for ob in objs_b:
            d = fcl.distance(oa, ob, fcl.DistanceRequest(), fcl.DistanceResult())
            best = min(best, float(d))
    return best


def handover_node(
    arm_a: RegraspSolver,
    arm_b: RegraspSolver,
    T_world_object: np.ndarray,
    name: str,
    margin: float = HANDOVER_MARGIN,
    arms: tuple[str, str] = ("a", "b"),
    world: CollisionScene | None = None,
    max_pairs: int = 64,
    max_tests: int = 1024,
    min_tcp_distance: float = 0.05,
    nodes: tuple[NodeGrasps, NodeGrasps] | None = None,
) -> HandoverNode:
    """The grasp pairs valid for a handover at ``T_world_object`` ``(4, 4)`` (module doc).

    Args:
        arm_a, arm_b: the two arms' solvers (same object).
        T_world_object: the object pose in the air.
        name: the node's name.
        margin: the least distance between the two hands, metres.
        arms: the names of arm a and arm b.
        world: the static world without either arm (default: :func:`common_world`).
        max_pairs: keep at most this many valid pairs (the first in the tested order).
        max_tests: test at most this many candidate pairs exactly.
        min_tcp_distance: the prefilter's least TCP distance, metres.
        nodes: the arms' nodes at the pose when already evaluated in ``world`` (step 1).
    """
    T = np.asarray(T_world_object, dtype=np.float64)
    if not margin >= 0:
        raise InputError(f"the handover margin must be >= 0 m, got {margin}")
    world = common_world(arm_a, arm_b) if world is None else world
    if nodes is None:
        na = arm_a.evaluate_pose(name, "handover", T, _UP, scene=world)
        nb = arm_b.evaluate_pose(name, "handover", T, _UP, scene=world)
    else:
        na, nb = nodes
    removed: dict[str, int] = {}
    ia = np.repeat(np.arange(len(na)), len(nb))
    ib = np.tile(np.arange(len(nb)), len(na))
    pa, pb = na.T_world_tcp[ia, :3, 3], nb.T_world_tcp[ib, :3, 3]
    dist = np.linalg.norm(pa - pb, axis=1) if len(ia) else np.zeros(0)
    near = dist < min_tcp_distance
    removed["tcp-distance"] = int(near.sum())
    ia, ib, dist = ia[~near], ib[~near], dist[~near]
    za, zb = na.T_world_tcp[ia, :3, 2], nb.T_world_tcp[ib, :3, 2]
    dot = np.einsum("ij,ij->i", za, zb) if len(ia) else np.zeros(0)
    order = np.lexsort((nb.grasp_ids[ib], na.grasp_ids[ia], -np.round(dist, 9), np.round(dot, 9)))
    ia, ib = ia[order], ib[order]
    # spread the kept pairs over the grasps: a pair ranks by how many earlier candidates
    # share one of its grasps (the larger count), the order above breaking ties
    spread = _spread(ia, ib, max_tests)
    ia, ib = ia[spread], ib[spread]
    tested = min(len(ia), max_tests)
    keep: list[int] = []
    end = 0
    checks = _PairChecks(arm_a, arm_b, na, nb, world, margin)
    chunk = max(4 * max_pairs, 64)
    for s in range(0, tested, chunk):
        rows = np.arange(s, min(s + chunk, tested))
        end = int(rows[-1]) + 1
        ok = checks.hands(ia[rows], ib[rows])
        removed["hands"] = removed.get("hands", 0) + int((~ok).sum())
        rows = rows[ok]
        ok = checks.arms(ia[rows], ib[rows])
        removed["arms"] = removed.get("arms", 0) + int((~ok).sum())
        keep.extend(rows[ok].tolist())
        if len(keep) >= max_pairs:
            break
    removed["untested"] = len(ia) - end
    sel = np.asarray(keep[:max_pairs], dtype=np.int64)
    ia, ib = ia[sel], ib[sel]
    return HandoverNode(
        name=name,
        arms=(str(arms[0]), str(arms[1])),
        T_world_object=T,
        pairs=np.stack([na.grasp_ids[ia], nb.grasp_ids[ib]], axis=1).reshape(-1, 2),
        q_pregrasp_a=na.q_pregrasp[ia],
        q_grasp_a=na.q_grasp[ia],
        q_pregrasp_b=nb.q_pregrasp[ib],
        q_grasp_b=nb.q_grasp[ib],
        node_a=na,
        node_b=nb,
        removed=removed,
    )


def _spread(ia: np.ndarray, ib: np.ndarray, limit: int) -> np.ndarray:
    """A permutation of the candidate pairs ``(ia, ib)`` (each ``(k,)``, in order): rounds of
    a greedy matching — a pair is taken in a round when neither of its grasps was taken in
    that round yet — each round in the given order; past ``limit`` pairs the rest follow in
    the given order."""
    left = list(range(len(ia)))
    out: list[int] = []
    while left and len(out) < limit:
        used_a: set[int] = set()
        used_b: set[int] = set()
        rest = []
        for k in left:
            a, b = int(ia[k]), int(ib[k])
            if a in used_a or b in used_b:
                rest.append(k)
            else:
                used_a.add(a)
                used_b.add(b)
                out.append(k)
        left = rest
    taken = set(out)
    out += [k for k in range(len(ia)) if k not in taken]
    return np.asarray(out, dtype=np.int64)


class _PairChecks:
    """Steps 3-4 of the module doc for rows ``(ia, ib)`` of two arms' nodes at one pose."""

    def __init__(self, arm_a, arm_b, na: NodeGrasps, nb: NodeGrasps, world, margin: float):
        self.a, self.b, self.na, self.nb, self.margin = arm_a, arm_b, na, nb, float(margin)
        self.wa = np.asarray(arm_a.grasps.widths[na.grasp_ids], dtype=np.float64)
        self.wb = np.asarray(arm_b.grasps.widths[nb.grasp_ids], dtype=np.float64)
        self.sphere_a = _hand_sphere(arm_a.gripper)
        self.sphere_b = _hand_sphere(arm_b.gripper)
        # one scene per checked arm, holding the other arm (moved per group of rows)
        self.scene_a, self.scene_b = world.copy(), world.copy()
        self.check_a = RobotCollisionChecker(arm_a.robot, self.scene_a, self_collision=False)
        self.check_b = RobotCollisionChecker(arm_b.robot, self.scene_b, self_collision=False)

    def hands(self, ia: np.ndarray, ib: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: the hands at their grasp widths at least ``margin`` apart."""
        ca, ra = self.sphere_a
        cb, rb = self.sphere_b
        Ta, Tb = self.na.T_world_tcp[ia], self.nb.T_world_tcp[ib]
        wa_c = Ta[:, :3, :3] @ ca + Ta[:, :3, 3]
        wb_c = Tb[:, :3, :3] @ cb + Tb[:, :3, 3]
        ok = np.linalg.norm(wa_c - wb_c, axis=1) > ra + rb + self.margin
        for k in np.flatnonzero(~ok):
            d = hands_distance(
                self.a.gripper, Ta[k], float(self.wa[ia[k]]),
                self.b.gripper, Tb[k], float(self.wb[ib[k]]),
            )  # fmt: skip
            ok[k] = d >= self.margin
        return ok

    def arms(self, ia: np.ndarray, ib: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: arm a at its grasp and at its pre-grasp clear of arm b at its grasp,
        and arm b at its pre-grasp clear of arm a at its grasp (batched per fixed arm)."""
        ok = np.ones(len(ia), dtype=bool)
        na, nb = self.na, self.nb
        aw_a = self.a.approach_width(self.wa)
        aw_b = self.b.approach_width(self.wb)
        for j in np.unique(ib):
            rows = np.flatnonzero(ib == j)
            add_robot_bodies(
                self.scene_a, self.b.robot, nb.q_grasp[j], float(self.wb[j]), "__other__",
                skip_static=False,
            )  # fmt: skip
            r = ia[rows]
            good = self.check_a.is_valid_batch(na.q_grasp[r], self.wa[r])
            good[good] = self.check_a.is_valid_batch(na.q_pregrasp[r[good]], aw_a[r[good]])
            ok[rows] = good
        for i in np.unique(ia[ok]):
            rows = np.flatnonzero(ok & (ia == i))
            add_robot_bodies(
                self.scene_b, self.a.robot, na.q_grasp[i], float(self.wa[i]), "__other__",
                skip_static=False,
            )  # fmt: skip
            ok[rows] = self.check_b.is_valid_batch(nb.q_pregrasp[ib[rows]], aw_b[ib[rows]])
        return ok


def handover_nodes(
    arm_a: RegraspSolver,
    arm_b: RegraspSolver,
    n_poses: int,
    seed: int,
    margin: float = HANDOVER_MARGIN,
    arms: tuple[str, str] = ("a", "b"),
    world: CollisionScene | None = None,
    poses: Sequence[np.ndarray] | np.ndarray | None = None,
    max_pairs: int = 64,
) -> list[HandoverNode]:
    """The handover nodes ``h0, h1, ...`` (numbered by sampled pose) with at least one valid
    pair among ``n_poses`` poses of :func:`sample_handover_poses` (``seed``), or among the
    given ``poses`` ``(k, 4, 4)``; both arms' step-1 checks run in one IK batch each."""
    world = common_world(arm_a, arm_b) if world is None else world
    P = (
        sample_handover_poses(arm_a, arm_b, n_poses, seed)
        if poses is None
        else np.asarray(poses, dtype=np.float64).reshape(-1, 4, 4)
    )
    specs = [PoseSpec(f"h{i}", "handover", T, _UP) for i, T in enumerate(P)]
    nas = arm_a.evaluate_poses(specs, world) if specs else []
    nbs = arm_b.evaluate_poses(specs, world) if specs else []
    out = []
    for sp, na, nb in zip(specs, nas, nbs, strict=True):
        node = handover_node(
            arm_a, arm_b, sp.T_world_object, sp.name, margin, arms, world, max_pairs,
            nodes=(na, nb),
        )  # fmt: skip
        if len(node):
            out.append(node)
    return out
