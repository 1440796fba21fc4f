"""The checks of the grasps at an object pose, for the regrasp solver (paper IV-C).

:class:`PoseChecker` turns object poses (:class:`PoseSpec`) into
:class:`~midlevel.regrasp_graph.NodeGrasps`: the grasps whose hand clears the scene, that have
an IK solution, whose straight primitives IK can track and at whose key configurations the
robot (holding the object where it does) is collision-free (see :mod:`midlevel.regrasp`).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, overload

import numpy as np

from lowlevel.collision import CollisionScene, collide_poses, geometry_local_aabb, mesh_geometry
from lowlevel.errors import MidLevelError
from lowlevel.ik import solve_ik, solve_ik_path
from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker, fcl_geometry
from lowlevel.transform import invert
from midlevel.placements import Placement, associate_grasps_report
from midlevel.regrasp_graph import NodeGrasps

if TYPE_CHECKING:
    from lowlevel.robot import Robot
    from midlevel.grasps import GraspSet
    from midlevel.gripper import Gripper
    from midlevel.objects import ObjectModel
    from midlevel.regrasp import RegraspParams

__all__ = ["PoseSpec", "PoseChecker", "scene_key"]


@dataclass(frozen=True, eq=False)
class PoseSpec:
    """One object pose to evaluate (the arguments of
    :meth:`~midlevel.regrasp.RegraspSolver.evaluate_pose`)."""

    name: str
    role: str
    T_world_object: np.ndarray
    backward: np.ndarray
    candidates: np.ndarray | None = None
    placement_index: int = -1
    position_index: int = -1
    release: bool = True
    use: np.ndarray | None = None


def scene_key(scene: CollisionScene) -> tuple:
    """A hashable key of ``scene``'s bodies: names, poses and geometry objects."""
    return tuple(
        (n, scene.body(n).T_world_body.tobytes(), id(scene.body(n).geometry)) for n in scene.names
    )


class PoseChecker:
    """The grasp checks at object poses for one object, gripper, robot and grasp set.

    Holds what the checks reuse across poses: the object's collision geometry, the object
    pose in every grasp's TCP frame, one pair of robot collision checkers per scene and the
    robot geometries' local bounding boxes.

    Args:
        obj: the :class:`~midlevel.objects.ObjectModel`.
        gripper: the :class:`~midlevel.gripper.Gripper` the grasps were planned for.
        robot: the :class:`~lowlevel.robot.Robot`.
        grasps: the object's :class:`~midlevel.grasps.GraspSet`.
        params: the :class:`~midlevel.regrasp.RegraspParams`.
    """

    def __init__(
        self,
        obj: ObjectModel,
        gripper: Gripper,
        robot: Robot,
        grasps: GraspSet,
        params: RegraspParams,
    ) -> None:
        self.obj = obj
        self.gripper = gripper
        self.robot = robot
        self.grasps = grasps
        self.params = params
        self.object_geometry = mesh_geometry(obj.vertices, obj.faces)
        self.T_tcp_object = invert(grasps.T_object_tcp)  # (n, 4, 4)
        self._checkers: dict[tuple, tuple] = {}
        self._robot_boxes: tuple[np.ndarray, np.ndarray] | None = None

    def copy(self) -> PoseChecker:
        """This checker with a cache of collision checkers of its own (empty)."""
        other = copy.copy(self)
        other._checkers = {}
        return other

    @overload
    def approach_width(self, widths: float) -> float: ...
    @overload
    def approach_width(self, widths: np.ndarray) -> np.ndarray: ...
    def approach_width(self, widths: float | np.ndarray) -> float | np.ndarray:
        """Jaw width (m) while approaching or leaving a grasp of width ``widths`` (m): a
        float for a float, ``(n,)`` for ``(n,)`` widths."""
        open_w = float(self.robot.width_limits[1] or self.gripper.max_width)
        return np.minimum(
            np.asarray(widths, dtype=np.float64) + self.params.approach_margin, open_w
        )

    def restrict(
        self, node: NodeGrasps, obstacles: CollisionScene | None, release: bool = True
    ) -> NodeGrasps:
        """``node``, evaluated in the static world, without the grasps that the bodies of
        ``obstacles`` block (see :meth:`midlevel.regrasp.RegraspSolver.restrict`)."""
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
        free = self.robot_free(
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

    def evaluate_poses(
        self,
        specs: Sequence[PoseSpec],
        scene: CollisionScene,
        usable_ids: np.ndarray,
        candidate_ids: np.ndarray,
    ) -> list[NodeGrasps]:
        """The node of each of ``specs`` in ``scene``, with the IK of all of them in one batch
        (the hand and robot collision checks stay per pose): the grasps tested are
        ``candidate_ids`` at regrasp spots and ``usable_ids`` at the start and the goal (see
        :meth:`midlevel.regrasp.RegraspSolver.evaluate_pose`)."""
        # 1. the hand against the table and the obstacles; at the start and the goal every
        # usable grasp is tested (a grasp that only they admit must not be lost to the sample)
        work = [self._hand_free(sp, scene, usable_ids, candidate_ids) for sp in specs]
        counts = [len(w[3]) for w in work]
        # 2-3. IK at the grasp poses and along the primitives, every pose in one batch
        T_wt_all, ik, ok, Qp, ok_p, Qr, ok_r = self._key_configurations(work, counts)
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
            configurations = (ids_k, T_wt, q_pre, q_grasp, q_ret)
            out.append(self._node(sp, backward, removed, configurations, scene))
        return out

    def _hand_free(
        self,
        sp: PoseSpec,
        scene: CollisionScene,
        usable_ids: np.ndarray,
        candidate_ids: np.ndarray,
    ) -> list:
        """Step 1 at ``sp``: ``[sp, backward (unit), removed, ids]``, the grasps to test whose
        hand (at the grasp width and fully open) clears every body of ``scene``, and the
        counts of those removed (``collision:<body>``)."""
        backward = sp.backward / np.linalg.norm(sp.backward)
        removed: dict[str, int] = {}
        ids0 = usable_ids if sp.role in ("start", "goal") else candidate_ids
        if sp.candidates is not None:
            ids0 = np.intersect1d(ids0, np.asarray(sp.candidates, dtype=np.int64))
        _, (report,) = associate_grasps_report(
            [Placement(sp.T_world_object, 0.0, ())], self.grasps.subset(ids0), self.gripper,
            obstacles=scene, table=False,
        )  # fmt: skip
        for reason, count in report.removed_by.items():
            removed[f"collision:{reason}"] = count
        ids = ids0[np.asarray(report.grasp_ids, dtype=np.int64)]
        return [sp, backward, removed, ids]

    def _key_configurations(self, work: list, counts: list[int]) -> tuple:
        """Steps 2-3 for every grasp of ``work`` (:meth:`_hand_free` rows, ``counts`` grasps
        each) in one batch: the TCP poses ``(n, 4, 4)``, the IK result and its success, and
        the IK paths of the primitives grasp -> pre-grasp (where the hand lets go) and grasp
        -> retraction with their success: ``(T_wt, ik, ok, Qp, ok_p, Qr, ok_r)``."""
        p = self.params
        grasps = self.grasps
        n_arm = self.robot.n_arm
        steps = p.primitive_steps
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
        return T_wt_all, ik, ok, Qp, ok_p, Qr, ok_r

    def _node(
        self,
        sp: PoseSpec,
        backward: np.ndarray,
        removed: dict[str, int],
        configurations: tuple,
        scene: CollisionScene,
    ) -> NodeGrasps:
        """Steps 3b-4 at ``sp``, the node of the grasps that passed the IK checks
        (``configurations``: their ids, TCP poses and pre-grasp, grasp and retraction
        configurations): the use motion at a held goal, then the robot at the key poses."""
        p = self.params
        ids_k, T_wt, q_pre, q_grasp, q_ret = configurations
        # 3b. the use motion at a held goal
        q_use = None
        if sp.use is not None:
            if sp.release:
                raise MidLevelError("a use motion needs a held goal (release=False)")
            T_use = T_wt.copy()
            T_use[:, :3, 3] += np.asarray(sp.use, dtype=np.float64)
            if len(ids_k):
                Qu, ok_u = solve_ik_path(
                    self.robot, T_wt, T_use, p.primitive_steps, q_grasp, p.max_joint_step, p.ik
                )
                keep = np.asarray(ok_u)
            else:
                Qu, keep = np.zeros((0, p.primitive_steps, self.robot.n_arm)), np.zeros(0, bool)
            removed["use"] = int((~keep).sum())
            ids_k, T_wt, q_grasp = ids_k[keep], T_wt[keep], q_grasp[keep]
            q_pre, q_ret, q_use = q_pre[keep], q_ret[keep], Qu[keep, -1]
        # 4. the robot at the key poses
        T_wo = sp.T_world_object
        keep = self.robot_free(T_wo, ids_k, q_pre, q_grasp, q_ret, scene, sp.release, q_use)
        removed["robot-collision"] = int((~keep).sum())
        return NodeGrasps(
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

    def robot_free(
        self,
        T_wo: np.ndarray,
        ids: np.ndarray,
        q_pre: np.ndarray,
        q_grasp: np.ndarray,
        q_ret: np.ndarray,
        scene: CollisionScene,
        release: bool = True,
        q_use: np.ndarray | None = None,
        extra: bool = False,
    ) -> np.ndarray:
        """(k,) bool: robot collision-free at pre-grasp (when the hand lets go there), at the
        grasp with the jaws open (against the world and the object) and closed on it (against
        the world), at the retraction and at the end of the use motion (``q_use``), holding
        the object. With ``extra``, ``scene`` holds only bodies added to a world where these
        checks passed: the robot is checked against them alone (not against itself or the
        object)."""

        k = len(ids)
        if k == 0:
            return np.zeros(0, dtype=bool)
        widths = np.asarray(self.grasps.widths[ids], dtype=np.float64)
        approach_w = self.approach_width(widths)
        # one pair of checkers per scene: the world, and the world with the object resting
        # (for added bodies alone, one checker without self-collision for both)
        key = (extra, *scene_key(scene))
        if key not in self._checkers:
            if len(self._checkers) > 16:
                self._checkers.clear()
            if extra:
                alone = RobotCollisionChecker(self.robot, scene, self_collision=False)
                self._checkers[key] = (None, alone, alone)
            else:
                with_object = scene.copy()
                with_object.add("__object__", self.object_geometry, T_wo)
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
                held = AttachedBody(self.obj.name, self.object_geometry, self.T_tcp_object[ids[i]])
                ok[i] = checker.is_valid(Q[i], float(widths[i]), attached=held)
        return ok

    def _held_near_robot(self, ids: np.ndarray, Q: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """``(k,)`` bool: whether the box of the object held by grasps ``ids`` with the robot
        at ``Q`` ``(k, n_arm)`` and jaw ``widths`` ``(k,)`` meets the box of a robot geometry it
        may not touch (not of :attr:`~lowlevel.robot.Robot.touch_links`); elsewhere the held
        object clears the robot."""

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
                    assert g.vertices is not None  # a mesh geometry has its hull vertices
                    boxes.append((g.vertices.min(axis=0), g.vertices.max(axis=0)))
                else:
                    boxes.append(geometry_local_aabb(fcl_geometry(g)))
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
        T_wo = T_tcp @ self.T_tcp_object[ids]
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

        ok = np.ones(len(ids), dtype=bool)
        if len(ids) == 0:
            return ok
        T_wo = self.robot.fk_batch(Q) @ self.T_tcp_object[ids]  # (k, 4, 4)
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
                    self.object_geometry, T_wo[idx], body.geometry, body.T_world_body
                )
                ok[idx[hit]] = False
        return ok
