"""The regrasp sequence solver (paper IV-C): kinematics, motion primitives, graph, Alg. 1.

:class:`RegraspSolver` holds what does not depend on the start pose — the grasps, the stable
placements, the feasible grasps (with IK solutions and primitive checks) at every regrasp
spot, and at each goal — and reuses it across queries (the paper's offline part). A query
(:meth:`RegraspSolver.reorient`) then costs the start pose's own checks and the search (the
paper's online part).

Checks applied to every grasp at an object pose, cheapest first (each one's removals are
counted in :attr:`~midlevel.regrasp_graph.NodeGrasps.removed`):

1. ``collision:<body>`` — the hand, at the grasp width and fully open, collides with a scene
   body (batched, :func:`midlevel.placements.associate_grasps_report`);
2. ``ik`` — no IK solution at the grasp pose within the joint limits;
3. ``primitive`` — the straight TCP segment grasp -> pre-grasp (ω back along the approach
   axis) or grasp -> retraction (ω along ``backward``) cannot be tracked by IK without a
   configuration jump (checked at ``primitive_steps`` points);
4. ``robot-collision`` — the robot collides (links, self-collision, held object) at the
   pre-grasp and the grasp with the jaws at the approach width (the grasp width plus
   ``approach_margin``, at most fully open) or the retraction (object held) key pose.

The solver delegates: the checks to a :class:`~midlevel.pose_checks.PoseChecker`, the choice
of placements and grasps to :mod:`midlevel.regrasp_selection`, the search of a query's graph
(and its outcome, :class:`~midlevel.regrasp_search.RegraspPlan` or
:class:`~midlevel.regrasp_search.RegraspFailure`) to :mod:`midlevel.regrasp_search` and the
expansion of the path into key poses to :func:`midlevel.keyposes.expand_path`; it keeps the
nodes (in memory and in the persistent cache) and the queries.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, overload

import numpy as np

from lowlevel.collision import CollisionScene
from lowlevel.errors import InputError, MidLevelError
from lowlevel.ik import IKParams
from lowlevel.transform import is_rigid, make_transform
from midlevel.cache import make_key, obstacles_digest, regrasp_solver_key
from midlevel.keyposes import expand_path
from midlevel.placements import Placement
from midlevel.pose_checks import PoseChecker, PoseSpec, scene_key
from midlevel.regrasp_graph import NodeGrasps, nodes_from_arrays, nodes_to_arrays
from midlevel.regrasp_search import RegraspFailure, RegraspPlan, search_regrasp
from midlevel.regrasp_selection import select_diverse, select_placements
from midlevel.resting_poses import placement_at

if TYPE_CHECKING:
    from lowlevel.robot import Robot
    from midlevel.cache.disk import ResultCache
    from midlevel.grasps import GraspSet
    from midlevel.gripper import Gripper
    from midlevel.objects import ObjectModel
    from midlevel.regions import GraspRegion

__all__ = [
    "RegraspParams",
    "RegraspSpot",
    "RegraspSolver",
    "UP",
]

UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class RegraspParams:
    """Parameters of the regrasp sequence solver.

    Attributes:
        omega: length of the four motion primitives, metres (paper's ω).
        primitive_steps: points (ends included) at which IK continuity is checked along each
            primitive segment.
        max_joint_step: largest joint change between two of those points, radians; more is a
            configuration jump.
        approach_margin: the hand approaches and leaves the object with its jaws this much
            wider than the grasp width (at most fully open), metres.
        max_grasps: the regrasp graph uses at most this many grasps, chosen by
            :func:`~midlevel.regrasp_selection.select_diverse` (the grasp planner returns many near-equivalent grasps;
            ``None`` uses all). A query this subset cannot answer is asked again with every
            grasp, so that "infeasible" holds for all the planned grasps, not a sample.
        max_placements: the regrasp spots use at most this many of the object's stable
            placements, the most robust first, spread over support directions
            (:func:`~midlevel.regrasp_selection.select_placements`; a finely tessellated or noisy surface has hundreds);
            ``None`` uses all. Like the spots themselves, they are part of what a verdict of
            "infeasible" was checked against.
        robust_weight: radians of arm motion the regrasp graph adds to a transfer with a
            grasp of robustness ``r`` (:attr:`~midlevel.grasps.GraspSet.robustness`):
            ``robust_weight * (1 - r)``; robust grasps are preferred where the plan has a
            choice (``0``: motion alone decides).
        ik: IK parameters (defaults of :class:`lowlevel.ik.IKParams`).
    """

    omega: float = 0.05
    primitive_steps: int = 5
    max_joint_step: float = 0.25
    approach_margin: float = 0.02
    max_grasps: int | None = 300
    max_placements: int | None = 24
    robust_weight: float = 2.0
    ik: IKParams | None = None

    def __post_init__(self) -> None:
        if not self.omega > 0:
            raise InputError(f"omega must be > 0 m, got {self.omega}")
        if self.primitive_steps < 2:
            raise InputError("primitive_steps must be >= 2")
        if not (np.isfinite(self.robust_weight) and self.robust_weight >= 0):
            raise InputError(f"robust_weight must be >= 0 rad, got {self.robust_weight}")


@dataclass(frozen=True)
class RegraspSpot:
    """A table position ``xy`` (m) and ``yaw`` (rad) where intermediate placements may be made."""

    xy: tuple[float, float]
    yaw: float = 0.0


def _parts_key(parts: dict) -> tuple:
    """A hashable form of a node's cache-key parts (arrays by their bytes)."""
    return tuple(
        (k, v.tobytes() if isinstance(v, np.ndarray) else repr(v)) for k, v in sorted(parts.items())
    )


class RegraspSolver:
    """Regrasp planning for one object, one gripper and one robot in a static world.

    Args:
        obj: the :class:`~midlevel.objects.ObjectModel`.
        gripper: the :class:`~midlevel.gripper.Gripper` the grasps were planned for (the robot's
            hand).
        robot: the :class:`~lowlevel.robot.Robot`.
        grasps: the object's :class:`~midlevel.grasps.GraspSet`.
        placements: stable placements (from :func:`midlevel.placements.stable_placements`
            or :func:`~midlevel.placements.plan_placements`), centre of mass above the origin.
        scene: the static world: the table (a half-space body named ``"table"``) and the
            obstacles. Never contains the object itself.
        spots: regrasp spots on the table.
        params: solver parameters.
        cache: a :class:`~midlevel.cache.ResultCache` that keeps the offline part (the nodes at
            the regrasp spots and at goals) across processes, or ``None``.
        region: a :class:`~midlevel.regions.GraspRegion` that every grasp of every plan must
            lie in (a tool that may only ever be held by its handle), or ``None``.
    """

    def __init__(
        self,
        obj: ObjectModel,
        gripper: Gripper,
        robot: Robot,
        grasps: GraspSet,
        placements: Sequence[Placement],
        scene: CollisionScene,
        spots: Sequence[RegraspSpot] = (),
        params: RegraspParams | None = None,
        cache: ResultCache | None = None,
        region: GraspRegion | None = None,
    ) -> None:
        if len(grasps) == 0:
            raise MidLevelError(f"{obj.name}: the grasp planner found no grasp")
        self.obj = obj
        self.gripper = gripper
        self.robot = robot
        self.grasps = grasps
        self.placements = list(placements)
        self.scene = scene
        self.spots = tuple(spots)
        self.params = params or RegraspParams()
        self._checks = PoseChecker(obj, gripper, robot, grasps, self.params)
        if region is None:
            usable = np.arange(len(grasps))
        else:
            usable = np.flatnonzero(region.admits(grasps))
            if len(usable) == 0:
                raise MidLevelError(
                    f"{obj.name}: none of its {len(grasps)} grasps lies in its grasp region "
                    f"{region.lower.tolist()}..{region.upper.tolist()} (object frame, m)"
                )
        self.usable_ids = usable
        self.candidate_ids = usable[select_diverse(grasps.subset(usable), self.params.max_grasps)]
        self.spot_placements = select_placements(self.placements, self.params.max_placements)
        self._every: RegraspSolver | None = None
        self.cache = cache
        self._digest: str | None = None
        self._node_cache: dict[tuple, NodeGrasps] = {}
        self._regrasp_base: list[NodeGrasps] | None = None
        self._regrasp_cache: dict[tuple, list[NodeGrasps]] = {}

    # --- evaluation of one object pose ----------------------------------------------------------
    def evaluate_pose(
        self,
        name: str,
        role: str,
        T_world_object: np.ndarray,
        backward: np.ndarray = UP,
        scene: CollisionScene | None = None,
        candidates: np.ndarray | None = None,
        placement_index: int = -1,
        position_index: int = -1,
        release: bool = True,
        use: np.ndarray | None = None,
    ) -> NodeGrasps:
        """The grasps usable at ``T_world_object`` ``(4, 4)`` with their key configurations.

        The grasps tested are the diverse sample (:attr:`candidate_ids`) at regrasp spots and
        every usable grasp at the start and the goal (``role``); ``candidates`` restricts them
        (e.g. the placement's table-accessible ones); ``scene`` defaults to the solver's static
        world. Without ``release`` (a held
        goal: the hand never lets go there) the pre-grasp primitive is not needed: it is not
        checked, and ``q_pregrasp`` repeats ``q_grasp``. ``use`` ``(3,)`` (metres, world
        frame; only without ``release``) is a use motion at a held goal: the held object moves
        straight by it and back (a drill advancing along its bit); the straight move must be
        trackable by IK and the robot holding the object collision-free at its end
        (``q_use``), else the grasp is removed (``"use"``).
        """
        spec = PoseSpec(
            name, role, np.asarray(T_world_object, dtype=np.float64),
            np.asarray(backward, dtype=np.float64), candidates, placement_index, position_index,
            release, use,
        )  # fmt: skip
        return self.evaluate_poses([spec], scene)[0]

    def evaluate_poses(
        self, specs: Sequence[PoseSpec], scene: CollisionScene | None = None
    ) -> list[NodeGrasps]:
        """:meth:`evaluate_pose` for several object poses, with the IK of all of them in one
        batch (the hand and robot collision checks stay per pose;
        :meth:`~midlevel.pose_checks.PoseChecker.evaluate_poses`)."""
        scene = self.scene if scene is None else scene
        return self._checks.evaluate_poses(specs, scene, self.usable_ids, self.candidate_ids)

    @overload
    def approach_width(self, widths: float) -> float: ...
    @overload
    def approach_width(self, widths: np.ndarray) -> np.ndarray: ...
    def approach_width(self, widths: float | np.ndarray) -> float | np.ndarray:
        """Jaw width (m) while approaching or leaving a grasp of width ``widths`` (m): a
        float for a float, ``(n,)`` for ``(n,)`` widths."""
        return self._checks.approach_width(widths)

    # --- nodes ------------------------------------------------------------------------------
    # Every node is evaluated once in the static world (the solver's scene: table, obstacles)
    # -- IK, the straight primitives and the collision checks there, kept in memory and in the
    # persistent cache -- and then restricted, per query, by the bodies added to that world
    # (objects placed so far): the hand and the robot are checked against them alone. The
    # checks of a union of bodies are the checks of each, so the result is the same as
    # evaluating the node in the merged scene, without the IK.
    def restrict(
        self, node: NodeGrasps, obstacles: CollisionScene | None, release: bool = True
    ) -> NodeGrasps:
        """``node``, evaluated in the static world, without the grasps that the bodies of
        ``obstacles`` block: the hand at the grasp against them, and the robot at the node's
        key configurations (``release``: also at the pre-grasp; with a use motion, at its end
        too). ``removed`` adds their counts (``collision:<body>``, ``robot-collision``)."""
        return self._checks.restrict(node, obstacles, release)

    def regrasp_nodes(self, obstacles: CollisionScene | None = None) -> list[NodeGrasps]:
        """Every selected stable placement at every regrasp spot (evaluated once in the static
        world, cached), restricted by the bodies of ``obstacles``."""
        if self._regrasp_base is None:
            spots = [(s.xy[0], s.xy[1], s.yaw) for s in self.spots]
            stored = self._load("regrasp-nodes", self.scene, spots=spots)
            if stored is None:
                com = self.obj.center_of_mass
                specs = []
                for j, spot in enumerate(self.spots):
                    for i in self.spot_placements.tolist():
                        pl = self.placements[i]
                        T = placement_at(pl, spot.xy, spot.yaw, com)
                        cand = np.asarray(pl.grasp_ids, dtype=np.int64) if pl.grasp_ids else None
                        specs.append(PoseSpec(f"p{i}@s{j}", "regrasp", T, UP, cand, i, j))
                stored = self.evaluate_poses(specs) if specs else []
                self._store("regrasp-nodes", self.scene, stored, spots=spots)
            self._regrasp_base = stored
        if obstacles is None or len(obstacles) == 0:
            return self._regrasp_base
        key = scene_key(obstacles)
        if key not in self._regrasp_cache:
            if len(self._regrasp_cache) > 16:
                self._regrasp_cache.clear()
            merged, spots = self._merge(obstacles), [(s.xy[0], s.xy[1], s.yaw) for s in self.spots]
            nodes = self._load("regrasp-nodes", merged, spots=spots)
            if nodes is None:
                nodes = [self.restrict(n, obstacles) for n in self._regrasp_base]
                self._store("regrasp-nodes", merged, nodes, spots=spots)
            self._regrasp_cache[key] = nodes
        return self._regrasp_cache[key]

    def start_node(
        self, T_world_start: np.ndarray, obstacles: CollisionScene | None = None
    ) -> NodeGrasps:
        """The start pose's node (evaluated once per pose in the static world, cached),
        restricted by the bodies of ``obstacles``."""
        T = np.asarray(T_world_start, dtype=np.float64)
        return self._cached_node(
            "start-node", {"pose": T}, obstacles, True,
            lambda: self.evaluate_pose("start", "start", T, UP),
        )  # fmt: skip

    def _cached_node(self, kind: str, parts: dict, obstacles, release: bool, evaluate):
        """The node of ``kind`` and key ``parts``: evaluated (``evaluate()``) once in the
        static world, then restricted by ``obstacles``; both kept in memory and in the
        persistent cache (the restricted node under the merged scene)."""
        key = (kind, _parts_key(parts))
        if key not in self._node_cache:
            stored = self._load(kind, self.scene, **parts)
            if stored is None:
                stored = [evaluate()]
                self._store(kind, self.scene, stored, **parts)
            self._node_cache[key] = stored[0]
        base = self._node_cache[key]
        if obstacles is None or len(obstacles) == 0:
            return base
        rkey = (*key, scene_key(obstacles))
        if rkey not in self._node_cache:
            merged = self._merge(obstacles)
            stored = self._load(kind, merged, **parts)
            if stored is None:
                stored = [self.restrict(base, obstacles, release)]
                self._store(kind, merged, stored, **parts)
            if len(self._node_cache) > 256:
                self._node_cache.clear()
                self._node_cache[key] = base
            self._node_cache[rkey] = stored[0]
        return self._node_cache[rkey]

    def goal_node(
        self,
        T_world_goal: np.ndarray,
        backward: np.ndarray | Sequence[float] = UP,
        obstacles: CollisionScene | None = None,
        hold: bool = False,
        region: GraspRegion | None = None,
        use: np.ndarray | None = None,
    ) -> NodeGrasps:
        """The goal pose's node (evaluated once per goal pose, direction, kind, region and use
        motion in the static world, cached), restricted by the bodies of ``obstacles``; a
        ``hold`` goal keeps the object in the hand (no release there); a ``region``
        (:class:`~midlevel.regions.GraspRegion`) admits only the grasps inside it; ``use``
        ``(3,)`` (m, world frame) is the held goal's use motion."""
        T = np.asarray(T_world_goal, dtype=np.float64)
        b = np.asarray(backward, dtype=np.float64)
        rkey = None if region is None else region.key()
        ukey = None if use is None else tuple(np.asarray(use, dtype=np.float64).tolist())
        parts: dict[str, object] = {"pose": T, "backward": b}
        if hold:
            parts["hold"] = True
        if rkey is not None:
            parts["region"] = rkey
        if ukey is not None:
            parts["use"] = ukey
        cand = None if region is None else np.flatnonzero(region.admits(self.grasps))
        return self._cached_node(
            "goal-node", parts, obstacles, not hold,
            lambda: self.evaluate_pose("goal", "goal", T, b, None, cand, release=not hold, use=use),
        )  # fmt: skip

    # --- persistent cache of the offline part ---------------------------------------------------
    def _key(self, kind: str, scene: CollisionScene, **parts) -> str:

        if self._digest is None:
            self._digest = regrasp_solver_key(self)
        return make_key(kind, solver=self._digest, scene=obstacles_digest(scene), **parts)

    def _load(self, kind: str, scene: CollisionScene, **parts) -> list[NodeGrasps] | None:
        if self.cache is None:
            return None
        arrays = self.cache.get(self._key(kind, scene, **parts))
        if arrays is None:
            return None
        try:
            return nodes_from_arrays(arrays)
        except (KeyError, ValueError, IndexError):
            return None

    def _store(self, kind: str, scene: CollisionScene, nodes, **parts) -> None:
        if self.cache is not None:
            self.cache.put(self._key(kind, scene, **parts), nodes_to_arrays(nodes), kind=kind)

    # --- queries ------------------------------------------------------------------------------
    def reorient(
        self,
        T_world_start: np.ndarray,
        T_world_goal: np.ndarray,
        backward: Sequence[float] = (0.0, 0.0, 1.0),
        obstacles: CollisionScene | None = None,
        movable: Sequence[str] = (),
        hold: bool = False,
        goal_region: GraspRegion | None = None,
        use_in_object: Sequence[float] | None = None,
    ) -> RegraspPlan | RegraspFailure:
        """Plan the key poses that take the object from ``T_world_start`` to ``T_world_goal``.

        Args:
            T_world_start: ``(4, 4)`` float, the object's current pose, resting on the table.
            T_world_goal: ``(4, 4)`` float, the required pose (table, box, assembly...).
            backward: ``(3,)`` retraction direction at the goal (the assembly direction; up
                for packing).
            obstacles: extra bodies for this query (e.g. objects already placed), added to the
                static world.
            movable: names among ``obstacles`` that a higher-level planner could move or avoid
                (objects it placed, objects still at their starts); those that removed
                candidates are reported as
                :attr:`~midlevel.regrasp_search.RegraspFailure.blockers`.
            hold: the goal keeps the object in the hand (a tool at its working pose): the
                plan ends at a ``hold`` key pose after lowering it into the goal, with no
                release and no return home.
            goal_region: a :class:`~midlevel.regions.GraspRegion`: the grasp that reaches the
                goal must lie in it (a functional grasp of a tool), or None.
            use_in_object: ``(3,)`` metres, object frame, with ``hold``: a use motion at the
                goal, the held object moved straight by this displacement and back (a drill
                advancing along its bit); the plan then ends hold, use, hold.

        Returns:
            a :class:`~midlevel.regrasp_search.RegraspPlan`, or an
            :class:`~midlevel.regrasp_search.RegraspFailure` naming the stage and the checks
            (with every usable grasp: a query that the diverse subset of
            ``params.max_grasps`` cannot answer is asked again with all of them).
        """
        args = (T_world_start, T_world_goal, backward, obstacles, movable, hold, goal_region)
        result = self._reorient(*args, use_in_object)
        if not result.ok and len(self.candidate_ids) < len(self.usable_ids):
            every = self._with_every_grasp()
            return every._reorient(*args, use_in_object)
        return result

    def _with_every_grasp(self) -> RegraspSolver:
        """This solver over every usable grasp instead of the diverse sample (built once;
        shares the inputs, not the caches of nodes, which depend on the grasps tested)."""
        if self._every is None:
            every = copy.copy(self)
            every.candidate_ids = self.usable_ids
            every._digest = None
            every._node_cache, every._regrasp_cache = {}, {}
            every._checks = self._checks.copy()
            every._regrasp_base = None
            every._every = every
            self._every = every
        return self._every

    def _reorient(
        self,
        T_world_start,
        T_world_goal,
        backward,
        obstacles,
        movable,
        hold,
        goal_region,
        use_in_object,
    ) -> RegraspPlan | RegraspFailure:
        scene = self._merge(obstacles)
        T_s = self._check_pose(T_world_start, "start", scene)
        T_g = self._check_pose(T_world_goal, "goal", scene)
        timings: dict[str, float] = {}

        extra = obstacles if obstacles is not None and len(obstacles) else None
        t0 = time.perf_counter()
        regrasp = self.regrasp_nodes(extra)
        timings["ik_regrasp"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        use = None
        if use_in_object is not None:
            if not hold:
                raise InputError(f"{self.obj.name}: a use motion needs a held goal")
            use = T_g[:3, :3] @ np.asarray(use_in_object, dtype=np.float64)
        goal = self.goal_node(T_g, backward, extra, hold, goal_region, use)
        timings["ik_goal"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        start = self.start_node(T_s, extra)
        timings["ik_init"] = time.perf_counter() - t0

        present = [n for n in movable if obstacles is not None and n in obstacles]
        t0 = time.perf_counter()
        found = search_regrasp(
            self.obj.name, start, goal, regrasp, present,
            [p.fragility for p in self.placements],
            self.params.robust_weight * (1.0 - np.asarray(self.grasps.robustness)),
            self.robot.q_home,
        )  # fmt: skip
        if isinstance(found, RegraspFailure):
            return found
        graph, path = found
        plan = expand_path(
            graph, path, self.robot, self.gripper, self.grasps.widths,
            self._checks.T_tcp_object, self.approach_width, hold, use is not None,
        )  # fmt: skip
        timings["search"] = time.perf_counter() - t0
        return RegraspPlan(
            object_name=self.obj.name,
            keyposes=plan,
            path=path,
            grasps_in_object=self.grasps.T_object_tcp[list(path.grasp_ids)],
            grasp_widths=self.grasps.widths[list(path.grasp_ids)],
            timings=timings,
            graph=graph,
        )

    def place(
        self,
        T_world_start: np.ndarray,
        position: Sequence[float],
        rotation: np.ndarray,
        backward: Sequence[float] = (0.0, 0.0, 1.0),
        obstacles: CollisionScene | None = None,
        movable: Sequence[str] = (),
        hold: bool = False,
    ) -> RegraspPlan | RegraspFailure:
        """Place the object at ``position`` (3,) m with ``rotation`` (3, 3): the paper's
        interface function for a high-level planner."""
        T_goal = make_transform(np.asarray(rotation, dtype=np.float64), position)
        return self.reorient(T_world_start, T_goal, backward, obstacles, movable, hold)

    # --- helpers ------------------------------------------------------------------------------
    def _merge(self, obstacles: CollisionScene | None) -> CollisionScene:
        if obstacles is None or len(obstacles) == 0:
            return self.scene
        scene = self.scene.copy()
        for name in obstacles.names:
            b = obstacles.body(name)
            scene.add(name, b.geometry, b.T_world_body, b.mesh)
        return scene

    def _check_pose(self, T, label: str, scene: CollisionScene) -> np.ndarray:

        T = np.asarray(T, dtype=np.float64)
        if T.shape != (4, 4) or not bool(is_rigid(T, atol=1e-5)):
            raise InputError(f"{self.obj.name}: the {label} pose is not a rigid 4x4 transform")
        # lift by a millimetre so that resting contact is not a collision
        lifted = T.copy()
        lifted[2, 3] += 1e-3
        hits = scene.colliding(self._checks.object_geometry, lifted)
        if hits:
            raise InputError(f"{self.obj.name}: the {label} pose collides with {', '.join(hits)}")
        z_min = float((self.obj.vertices @ T[:3, :3].T + T[:3, 3])[:, 2].min())
        if z_min < -1e-4:
            raise InputError(
                f"{self.obj.name}: the {label} pose goes {-z_min * 1000:.1f} mm below the table"
            )
        if label == "start" and z_min > 1e-3:
            raise InputError(
                f"{self.obj.name}: the start pose floats {z_min * 1000:.1f} mm above the table "
                "(a start pose must rest on it)"
            )
        return T
