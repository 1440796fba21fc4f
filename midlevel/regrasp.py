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
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.errors import InputError, MidLevelError
from lowlevel.ik import IKParams, solve_ik, solve_ik_path
from lowlevel.transform import invert, make_transform
from midlevel.keyposes import KeyPose
from midlevel.placements import Placement, associate_grasps_report, placement_at
from midlevel.regrasp_graph import NODE_ARRAY_FIELDS, GraphPath, NodeGrasps, RegraspGraph

__all__ = [
    "select_placements",
    "RegraspParams",
    "RegraspSpot",
    "RegraspPlan",
    "Infeasible",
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
            :func:`select_diverse` (the grasp planner returns many near-equivalent grasps;
            ``None`` uses all). A query this subset cannot answer is asked again with every
            grasp, so that "infeasible" holds for all the planned grasps, not a sample.
        max_placements: the regrasp spots use at most this many of the object's stable
            placements, the most robust first, spread over support directions
            (:func:`select_placements`; a finely tessellated or noisy surface has hundreds);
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


@dataclass(frozen=True)
class Infeasible:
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

    def to_json(self) -> dict:
        return {
            "stage": self.stage,
            "reason": self.reason,
            "removed": dict(self.removed),
            "blockers": list(self.blockers),
        }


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

    def to_json(self) -> dict:
        return {
            "object": self.object_name,
            "regrasps": self.regrasps,
            "path": list(self.path.nodes),
            "grasp_ids": list(self.path.grasp_ids),
            "grasps": [
                {"grasp": T.tolist(), "width": float(w)}
                for T, w in zip(self.grasps_in_object, self.grasp_widths, strict=True)
            ],
            "keyposes": [k.to_json() for k in self.keyposes],
            "timings": dict(self.timings),
        }


def select_placements(placements, limit: int | None, min_angle: float = 0.35) -> np.ndarray:
    """Up to ``limit`` placement indices (ascending) for the regrasp spots, among the
    placements that hold (:attr:`~midlevel.placements.Placement.holds`: one that does not is
    never a release): most robust first (fragility, then drop probability), skipping one
    whose support normal lies within ``min_angle`` (rad, 20 degrees) of one already chosen
    while others remain; the skipped fill the remaining places afterwards, in the same order.
    ``None``: all that hold."""
    holding = np.flatnonzero([bool(getattr(p, "holds", True)) for p in placements])
    if len(holding) < len(placements):
        chosen = select_placements([placements[i] for i in holding], limit, min_angle)
        return holding[chosen]
    n = len(placements)
    if limit is None or n <= limit:
        return np.arange(n)
    frag = np.array([float(getattr(p, "fragility", 0.0)) for p in placements])
    drop = np.array([float(p.drop_probability) for p in placements])
    order = np.lexsort((np.arange(n), -np.round(drop, 12), np.round(frag, 12)))
    # the support direction in the object frame: the world's down axis seen from the object
    normals = np.array([-np.asarray(p.T_world_object)[2, :3] for p in placements])
    chosen: list[int] = []
    skipped: list[int] = []
    cos = np.cos(min_angle)
    for i in order.tolist():
        if len(chosen) == limit:
            break
        if chosen and float(np.max(normals[chosen] @ normals[i])) >= cos:
            skipped.append(i)
            continue
        chosen.append(i)
    chosen += skipped[: limit - len(chosen)]
    return np.sort(np.array(chosen, dtype=np.int64))


def select_diverse(grasps, limit: int | None, pos_tol: float = 0.008, angle_tol: float = 0.5):
    """Up to ``limit`` grasp indices (ascending), best quality first, spread out.

    Greedy in quality order: a grasp is skipped while an already chosen one lies within
    ``pos_tol`` metres (TCP position) and ``angle_tol`` radians (approach axis); skipped
    grasps fill the remaining places afterwards, again by quality.
    """
    n = len(grasps)
    order = np.lexsort((np.arange(n), -np.asarray(grasps.quality)))
    if limit is None or n <= limit:
        return np.arange(n)
    p = grasps.T_object_tcp[:, :3, 3]
    z = grasps.T_object_tcp[:, :3, 2]
    cos_tol = np.cos(angle_tol)
    chosen: list[int] = []
    near = np.zeros(n, dtype=bool)
    for i in order:
        if near[i]:
            continue
        chosen.append(int(i))
        if len(chosen) == limit:
            break
        close = np.linalg.norm(p - p[i], axis=1) < pos_tol
        close &= z @ z[i] > cos_tol
        near |= close
    if len(chosen) < limit:
        taken = set(chosen)
        chosen += [int(i) for i in order if int(i) not in taken][: limit - len(chosen)]
    return np.sort(np.asarray(chosen, dtype=np.int64))


def _nodes_to_arrays(nodes: Sequence[NodeGrasps]) -> dict[str, np.ndarray]:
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


def _nodes_from_arrays(arrays) -> list[NodeGrasps]:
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


@dataclass(frozen=True, eq=False)
class _PoseSpec:
    """One object pose to evaluate (the arguments of :meth:`RegraspSolver.evaluate_pose`)."""

    name: str
    role: str
    T_world_object: np.ndarray
    backward: np.ndarray
    candidates: np.ndarray | None = None
    placement_index: int = -1
    position_index: int = -1
    release: bool = True
    use: np.ndarray | None = None


def _parts_key(parts: dict) -> tuple:
    """A hashable form of a node's cache-key parts (arrays by their bytes)."""
    return tuple(
        (k, v.tobytes() if isinstance(v, np.ndarray) else repr(v)) for k, v in sorted(parts.items())
    )


def _scene_key(scene: CollisionScene) -> tuple:
    return tuple(
        (n, scene.body(n).T_world_body.tobytes(), id(scene.body(n).geometry)) for n in scene.names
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
        obj,
        gripper,
        robot,
        grasps,
        placements: Sequence[Placement],
        scene: CollisionScene,
        spots: Sequence[RegraspSpot] = (),
        params: RegraspParams | None = None,
        cache=None,
        region=None,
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
        self._object_geometry = mesh_geometry(obj.vertices, obj.faces)
        self._T_tcp_object = invert(grasps.T_object_tcp)  # (n, 4, 4)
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
        self._checkers: dict[tuple, tuple] = {}
        self._regrasp_base: list[NodeGrasps] | None = None
        self._regrasp_cache: dict[tuple, list[NodeGrasps]] = {}
        self._robot_boxes: tuple[np.ndarray, np.ndarray] | None = None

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
        spec = _PoseSpec(
            name, role, np.asarray(T_world_object, dtype=np.float64),
            np.asarray(backward, dtype=np.float64), candidates, placement_index, position_index,
            release, use,
        )  # fmt: skip
        return self.evaluate_poses([spec], scene)[0]

    def evaluate_poses(
        self, specs: Sequence[_PoseSpec], scene: CollisionScene | None = None
    ) -> list[NodeGrasps]:
        """:meth:`evaluate_pose` for several object poses, with the IK of all of them in one
        batch (the hand and robot collision checks stay per pose)."""
        scene = self.scene if scene is None else scene
        p = self.params
        grasps = self.grasps
        n_arm = self.robot.n_arm
        steps = p.primitive_steps

        # 1. the hand against the table and the obstacles; at the start and the goal every
        # usable grasp is tested (a grasp that only they admit must not be lost to the sample)
        work = []
        for sp in specs:
            backward = sp.backward / np.linalg.norm(sp.backward)
            removed: dict[str, int] = {}
            ids0 = self.usable_ids if sp.role in ("start", "goal") else self.candidate_ids
            if sp.candidates is not None:
                ids0 = np.intersect1d(ids0, np.asarray(sp.candidates, dtype=np.int64))
            _, (report,) = associate_grasps_report(
                [Placement(sp.T_world_object, 0.0, ())], grasps.subset(ids0), self.gripper,
                obstacles=scene, table=False,
            )  # fmt: skip
            for reason, count in report.removed_by.items():
                removed[f"collision:{reason}"] = count
            ids = ids0[np.asarray(report.grasp_ids, dtype=np.int64)]
            work.append([sp, backward, removed, ids])

        # 2. IK at the grasp poses, every pose in one batch
        counts = [len(w[3]) for w in work]
        T_wt_all = np.concatenate(
            [np.matmul(w[0].T_world_object, grasps.T_object_tcp[w[3]]) for w in work]
        ).reshape(-1, 4, 4)
        ik = solve_ik(self.robot, T_wt_all, q_ref=self.robot.q_home, params=p.ik)
        # 3. the primitives: grasp -> pre-grasp (where the hand lets go) and grasp ->
        # retraction, tracked by IK, in one batch each
        ok = np.asarray(ik.success)
        back = np.concatenate(
            [np.repeat(w[1][None], c, 0) for w, c in zip(work, counts, strict=True)]
        )
        release = np.concatenate(
            [np.full(c, w[0].release) for w, c in zip(work, counts, strict=True)]
        )
        back = back.reshape(-1, 3)
        T_pre = T_wt_all.copy()
        T_pre[:, :3, 3] -= p.omega * T_wt_all[:, :3, 2]
        T_ret = T_wt_all.copy()
        T_ret[:, :3, 3] += p.omega * back
        Qr = np.zeros((len(T_wt_all), steps, n_arm))
        Qp = np.repeat(ik.q[:, None, :], steps, axis=1)
        ok_r = np.zeros(len(T_wt_all), dtype=bool)
        ok_p = np.ones(len(T_wt_all), dtype=bool)
        sel = np.flatnonzero(ok)
        if len(sel):
            Qr[sel], ok_r[sel] = solve_ik_path(
                self.robot, T_wt_all[sel], T_ret[sel], steps, ik.q[sel], p.max_joint_step, p.ik
            )
        sel = np.flatnonzero(ok & release)
        if len(sel):
            Qp[sel], ok_p[sel] = solve_ik_path(
                self.robot, T_wt_all[sel], T_pre[sel], steps, ik.q[sel], p.max_joint_step, p.ik
            )

        out = []
        start = 0
        for (sp, backward, removed, ids), c in zip(work, counts, strict=True):
            rows = slice(start, start + c)
            start += c
            s_ok = ok[rows]
            removed["ik"] = int((~s_ok).sum())
            ids_k, T_wt, q_grasp = ids[s_ok], T_wt_all[rows][s_ok], ik.q[rows][s_ok]
            keep = ok_p[rows][s_ok] & ok_r[rows][s_ok]
            removed["primitive"] = int((~keep).sum())
            ids_k, T_wt, q_grasp = ids_k[keep], T_wt[keep], q_grasp[keep]
            q_pre = Qp[rows][s_ok][keep, -1]
            q_ret = Qr[rows][s_ok][keep, -1]
            # 3b. the use motion at a held goal
            q_use = None
            if sp.use is not None:
                if sp.release:
                    raise MidLevelError("a use motion needs a held goal (release=False)")
                T_use = T_wt.copy()
                T_use[:, :3, 3] += np.asarray(sp.use, dtype=np.float64)
                if len(ids_k):
                    Qu, ok_u = solve_ik_path(
                        self.robot, T_wt, T_use, steps, q_grasp, p.max_joint_step, p.ik
                    )
                    keep = np.asarray(ok_u)
                else:
                    Qu, keep = np.zeros((0, steps, n_arm)), np.zeros(0, bool)
                removed["use"] = int((~keep).sum())
                ids_k, T_wt, q_grasp = ids_k[keep], T_wt[keep], q_grasp[keep]
                q_pre, q_ret, q_use = q_pre[keep], q_ret[keep], Qu[keep, -1]
            # 4. the robot at the key poses
            T_wo = sp.T_world_object
            keep = self._robot_free(T_wo, ids_k, q_pre, q_grasp, q_ret, scene, sp.release, q_use)
            removed["robot-collision"] = int((~keep).sum())
            out.append(
                NodeGrasps(
                    name=sp.name,
                    role=sp.role,
                    T_world_object=T_wo,
                    backward=backward,
                    grasp_ids=ids_k[keep],
                    q_pregrasp=q_pre[keep],
                    q_grasp=q_grasp[keep],
                    q_retract=q_ret[keep],
                    T_world_tcp=T_wt[keep],
                    removed=removed,
                    placement_index=sp.placement_index,
                    position_index=sp.position_index,
                    q_use=None if q_use is None else q_use[keep],
                )
            )
        return out

    def _robot_free(
        self, T_wo, ids, q_pre, q_grasp, q_ret, scene, release=True, q_use=None, extra=False
    ) -> np.ndarray:
        """(k,) bool: robot collision-free at pre-grasp (when the hand lets go there), at the
        grasp with the jaws open (against the world and the object) and closed on it (against
        the world), at the retraction and at the end of the use motion (``q_use``), holding
        the object. With ``extra``, ``scene`` holds only bodies added to a world where these
        checks passed: the robot is checked against them alone (not against itself or the
        object)."""
        from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker

        k = len(ids)
        if k == 0:
            return np.zeros(0, dtype=bool)
        widths = np.asarray(self.grasps.widths[ids], dtype=np.float64)
        approach_w = self.approach_width(widths)
        # one pair of checkers per scene: the world, and the world with the object resting
        # (for added bodies alone, one checker without self-collision for both)
        key = (extra, *_scene_key(scene))
        if key not in self._checkers:
            if len(self._checkers) > 16:
                self._checkers.clear()
            if extra:
                alone = RobotCollisionChecker(self.robot, scene, self_collision=False)
                self._checkers[key] = (None, alone, alone)
            else:
                with_object = scene.copy()
                with_object.add("__object__", self._object_geometry, T_wo)
                self._checkers[key] = (
                    with_object,
                    RobotCollisionChecker(self.robot, with_object),
                    RobotCollisionChecker(self.robot, scene),
                )
        with_object, checker_obj, checker = self._checkers[key]
        if with_object is not None:
            with_object.set_pose("__object__", T_wo)
        ok = checker_obj.is_valid_batch(q_pre, approach_w) if release else np.ones(k, bool)
        ok[ok] = checker_obj.is_valid_batch(q_grasp[ok], approach_w[ok])
        # closed on the object: the robot's own fingers (not only the hand model of the grasp
        # planner) clear everything but the object
        ok[ok] = checker.is_valid_batch(q_grasp[ok], widths[ok])
        # holding the object: the robot and the held object against the scene, each batched;
        # in the static world also the held object against the robot's own links, where their
        # boxes meet one attached-body query per grasp
        for Q in (q_ret, q_use) if q_use is not None else (q_ret,):
            ok[ok] = checker.is_valid_batch(Q[ok], widths[ok])
            ok[ok] = self._held_clear(ids[ok], Q[ok], scene)
            if extra:
                continue
            for i in np.flatnonzero(ok)[self._held_near_robot(ids[ok], Q[ok], widths[ok])]:
                held = AttachedBody(
                    self.obj.name, self._object_geometry, self._T_tcp_object[ids[i]]
                )
                ok[i] = checker.is_valid(Q[i], float(widths[i]), attached=held)
        return ok

    def _held_near_robot(self, ids: np.ndarray, Q: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: whether the box of the object held by grasps ``ids`` with the robot
        at ``Q`` ``(k, n_arm)`` and jaw ``widths`` ``(k,)`` meets the box of a robot geometry it
        may not touch (not of :attr:`~lowlevel.robot.Robot.touch_links`); elsewhere the held
        object clears the robot."""
        from lowlevel.collision import geometry_local_aabb

        robot = self.robot
        if len(ids) == 0:
            return np.zeros(0, dtype=bool)
        touch = set(robot.touch_links)
        geoms = [k for k, g in enumerate(robot.collision_geoms) if g.link not in touch]
        if not geoms:
            return np.zeros(len(ids), dtype=bool)
        if self._robot_boxes is None:
            boxes = []
            for g in robot.collision_geoms:
                if g.kind == "mesh":
                    boxes.append((g.vertices.min(axis=0), g.vertices.max(axis=0)))
                else:
                    from lowlevel.robot_collision import _fcl_geometry

                    boxes.append(geometry_local_aabb(_fcl_geometry(g)))
            self._robot_boxes = (
                np.array([b[0] for b in boxes], dtype=np.float64),
                np.array([b[1] for b in boxes], dtype=np.float64),
            )
        lo, hi = self._robot_boxes
        G, T_tcp = robot.geom_and_tcp_poses(Q, widths)  # (k, g, 4, 4), (k, 4, 4)
        corners = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), -1).reshape(8, 3)
        near = np.zeros(len(ids), dtype=bool)
        V = self.obj.vertices
        o_box = np.where(corners.astype(bool), V.max(axis=0), V.min(axis=0))  # (8, 3)
        T_wo = T_tcp @ self._T_tcp_object[ids]
        ow = o_box @ np.swapaxes(T_wo[:, :3, :3], 1, 2) + T_wo[:, None, :3, 3]  # (k, 8, 3)
        o_lo, o_hi = ow.min(axis=1), ow.max(axis=1)
        for k in geoms:
            c = np.where(corners.astype(bool), hi[k], lo[k])  # (8, 3)
            T = G[:, k]
            gw = c @ np.swapaxes(T[:, :3, :3], 1, 2) + T[:, None, :3, 3]
            near |= np.all((o_lo <= gw.max(axis=1)) & (o_hi >= gw.min(axis=1)), axis=1)
        return near

    def _held_clear(self, ids: np.ndarray, Q: np.ndarray, scene: CollisionScene) -> np.ndarray:
        """``(k,)`` bool: whether the object held by grasps ``ids`` ``(k,)`` with the robot at
        ``Q`` ``(k, n_arm)`` clears every body of ``scene``: bounding boxes first (the object's
        box corners in the world against each body's), fcl for the overlapping ones."""
        from lowlevel.collision import collide_poses, geometry_local_aabb

        ok = np.ones(len(ids), dtype=bool)
        if len(ids) == 0:
            return ok
        T_wo = self.robot.fk_batch(Q) @ self._T_tcp_object[ids]  # (k, 4, 4)
        V = self.obj.vertices
        lo, hi = V.min(axis=0), V.max(axis=0)
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                            for z in (lo[2], hi[2])])  # fmt: skip
        world = corners @ np.swapaxes(T_wo[:, :3, :3], 1, 2) + T_wo[:, None, :3, 3]  # (k, 8, 3)
        o_lo, o_hi = world.min(axis=1), world.max(axis=1)
        for name in scene.names:
            body = scene.body(name)
            b_lo, b_hi = geometry_local_aabb(body.geometry)
            if np.all(np.isfinite(b_lo)) and np.all(np.isfinite(b_hi)):
                box = np.array([[x, y, z] for x in (b_lo[0], b_hi[0]) for y in (b_lo[1], b_hi[1])
                                for z in (b_lo[2], b_hi[2])])  # fmt: skip
                T = body.T_world_body
                bw = box @ T[:3, :3].T + T[:3, 3]
                near = np.all((o_lo <= bw.max(axis=0)) & (o_hi >= bw.min(axis=0)), axis=1)
            else:  # unbounded (a half-space): every pose goes to fcl
                near = np.ones(len(ids), dtype=bool)
            idx = np.flatnonzero(near & ok)
            if len(idx):
                hit = collide_poses(
                    self._object_geometry, T_wo[idx], body.geometry, body.T_world_body
                )
                ok[idx[hit]] = False
        return ok

    def approach_width(self, widths):
        """Jaw width (m) while approaching or leaving a grasp of width ``widths`` (m)."""
        open_w = float(self.robot.width_limits[1] or self.gripper.max_width)
        return np.minimum(
            np.asarray(widths, dtype=np.float64) + self.params.approach_margin, open_w
        )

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
        if obstacles is None or len(obstacles) == 0 or len(node) == 0:
            return node
        removed = dict(node.removed)
        ids = node.grasp_ids
        _, (report,) = associate_grasps_report(
            [Placement(node.T_world_object, 0.0, ())],
            self.grasps.subset(ids),
            self.gripper,
            obstacles=obstacles,
            table=False,
        )
        for reason, count in report.removed_by.items():
            removed[f"collision:{reason}"] = removed.get(f"collision:{reason}", 0) + count
        rows = np.asarray(report.grasp_ids, dtype=np.int64)
        q_use = None if node.q_use is None else node.q_use[rows]
        free = self._robot_free(
            node.T_world_object, ids[rows], node.q_pregrasp[rows], node.q_grasp[rows],
            node.q_retract[rows], obstacles, release, q_use, extra=True,
        )  # fmt: skip
        removed["robot-collision"] = removed.get("robot-collision", 0) + int((~free).sum())
        rows = rows[free]
        return replace(
            node,
            grasp_ids=ids[rows],
            q_pregrasp=node.q_pregrasp[rows],
            q_grasp=node.q_grasp[rows],
            q_retract=node.q_retract[rows],
            T_world_tcp=node.T_world_tcp[rows],
            removed=removed,
            q_use=None if node.q_use is None else node.q_use[rows],
        )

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
                        specs.append(_PoseSpec(f"p{i}@s{j}", "regrasp", T, UP, cand, i, j))
                stored = self.evaluate_poses(specs) if specs else []
                self._store("regrasp-nodes", self.scene, stored, spots=spots)
            self._regrasp_base = stored
        if obstacles is None or len(obstacles) == 0:
            return self._regrasp_base
        key = _scene_key(obstacles)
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

    def start_node(self, T_world_start, obstacles: CollisionScene | None = None) -> NodeGrasps:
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
        rkey = (*key, _scene_key(obstacles))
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
        T_world_goal,
        backward=UP,
        obstacles: CollisionScene | None = None,
        hold: bool = False,
        region=None,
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
        parts = {"pose": T, "backward": b}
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
        from midlevel.cache import make_key, obstacles_digest, regrasp_solver_key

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
            return _nodes_from_arrays(arrays)
        except (KeyError, ValueError, IndexError):
            return None

    def _store(self, kind: str, scene: CollisionScene, nodes, **parts) -> None:
        if self.cache is not None:
            self.cache.put(self._key(kind, scene, **parts), _nodes_to_arrays(nodes), kind=kind)

    # --- queries ------------------------------------------------------------------------------
    def reorient(
        self,
        T_world_start: np.ndarray,
        T_world_goal: np.ndarray,
        backward: Sequence[float] = (0.0, 0.0, 1.0),
        obstacles: CollisionScene | None = None,
        movable: Sequence[str] = (),
        hold: bool = False,
        goal_region=None,
        use_in_object: Sequence[float] | None = None,
    ) -> RegraspPlan | Infeasible:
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
                candidates are reported as :attr:`Infeasible.blockers`.
            hold: the goal keeps the object in the hand (a tool at its working pose): the
                plan ends at a ``hold`` key pose after lowering it into the goal, with no
                release and no return home.
            goal_region: a :class:`~midlevel.regions.GraspRegion`: the grasp that reaches the
                goal must lie in it (a functional grasp of a tool), or None.
            use_in_object: ``(3,)`` metres, object frame, with ``hold``: a use motion at the
                goal, the held object moved straight by this displacement and back (a drill
                advancing along its bit); the plan then ends hold, use, hold.

        Returns:
            a :class:`RegraspPlan`, or an :class:`Infeasible` naming the stage and the checks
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
            import copy

            every = copy.copy(self)
            every.candidate_ids = self.usable_ids
            every._digest = None
            every._node_cache, every._regrasp_cache, every._checkers = {}, {}, {}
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
    ) -> RegraspPlan | Infeasible:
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
        if len(goal) == 0:
            return Infeasible(
                "goal",
                self._why(goal, "the goal pose"),
                dict(goal.removed),
                _blockers([goal], present),
            )
        if len(start) == 0:
            return Infeasible(
                "start",
                self._why(start, "the start pose"),
                dict(start.removed),
                _blockers([start], present),
            )
        t0 = time.perf_counter()
        graph = RegraspGraph(
            [start, goal, *[n for n in regrasp if len(n)]],
            [p.fragility for p in self.placements],
            self.params.robust_weight * (1.0 - np.asarray(self.grasps.robustness)),
        )
        path = graph.search(self.robot.q_home)
        if path is None:
            timings["search"] = time.perf_counter() - t0
            removed: dict[str, int] = {}
            for node in (start, goal, *regrasp):
                for k, v in node.removed.items():
                    removed[k] = removed.get(k, 0) + v
            return Infeasible(
                "graph",
                f"{self.obj.name}: {len(start)} grasps survive at the start and {len(goal)} at "
                f"the goal, but no sequence of the {len(regrasp)} regrasp placements connects them",
                removed,
                _blockers([start, goal, *regrasp], present),
            )
        plan = self._expand(graph, path, hold, use is not None)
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
    ) -> RegraspPlan | Infeasible:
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
        from lowlevel.transform import is_rigid

        T = np.asarray(T, dtype=np.float64)
        if T.shape != (4, 4) or not bool(is_rigid(T, atol=1e-5)):
            raise InputError(f"{self.obj.name}: the {label} pose is not a rigid 4x4 transform")
        # lift by a millimetre so that resting contact is not a collision
        lifted = T.copy()
        lifted[2, 3] += 1e-3
        hits = scene.colliding(self._object_geometry, lifted)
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

    def _why(self, node: NodeGrasps, where: str) -> str:
        parts = [f"{k} ({v} grasps)" for k, v in node.removed.items() if v]
        detail = ", ".join(parts) if parts else "no grasp to test"
        return f"{self.obj.name}: no grasp at {where} survives: {detail}"

    def _expand(
        self, graph: RegraspGraph, path: GraphPath, hold: bool = False, use: bool = False
    ) -> tuple[KeyPose, ...]:
        """Alg. 1, part 2: every transfer u -> v becomes pregrasp, grasp, lift at u and lower,
        place, release at v; the robot's home configuration starts and ends the plan. With
        ``hold`` the last transfer ends lower, hold at the goal, and the plan ends there (with
        ``use``: lower, hold, use, hold)."""
        robot = self.robot
        open_w = float(robot.width_limits[1] or self.gripper.max_width)
        first = graph.nodes[path.nodes[0]]
        q_home = np.asarray(robot.q_home, dtype=np.float64)
        keys = [
            KeyPose("home", q_home, open_w, first.T_world_object, robot.fk(q_home), False, "home")
        ]
        last_v = path.nodes[-1]
        for u, v, g in zip(path.nodes[:-1], path.nodes[1:], path.grasp_ids, strict=True):
            held_goal = hold and v == last_v
            a, b = graph.nodes[u], graph.nodes[v]
            ia, ib = a.row(g), b.row(g)
            w = float(self.grasps.widths[g])
            T_to = self._T_tcp_object[g]
            at_b = ("hold", "lower") if held_goal else ("release", "place", "lower")
            for node, i, kinds in (
                (a, ia, ("pregrasp", "grasp", "lift")),
                (b, ib, at_b),
            ):
                qs = {
                    "pregrasp": node.q_pregrasp[i],
                    "grasp": node.q_grasp[i],
                    "lift": node.q_retract[i],
                }
                qs["release"], qs["place"], qs["lower"] = qs["pregrasp"], qs["grasp"], qs["lift"]
                qs["hold"] = qs["grasp"]
                seq = kinds if node is a else kinds[::-1]
                for kind in seq:
                    q = qs[kind]
                    T_wt = robot.fk(q)
                    held = kind in ("grasp", "lift", "lower", "place", "hold")
                    if kind in ("lift", "lower"):
                        T_wo = T_wt @ T_to
                    else:
                        T_wo = node.T_world_object
                    width = w if held else float(self.approach_width(w))
                    keys.append(KeyPose(kind, q, width, T_wo, T_wt, held, node.name, int(g)))
                if held_goal and use and node is b:
                    q_use = np.asarray(b.q_use[ib], dtype=np.float64)
                    T_wt = robot.fk(q_use)
                    keys.append(KeyPose("use", q_use, w, T_wt @ T_to, T_wt, True, b.name, int(g)))
                    keys.append(keys[-2])
        if not hold:
            last = graph.nodes[path.nodes[-1]]
            keys.append(
                KeyPose(
                    "home", q_home, open_w, last.T_world_object, robot.fk(q_home), False, "home"
                )
            )
        return tuple(keys)
