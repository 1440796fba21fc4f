"""The world of one plan: robot, table, obstacles and objects in one pinocchio
``GeometryModel``, with the collision pairs grouped for the contact rules.

Every body comes from the plan file: obstacles and objects from their ``geometry`` (vertices in
metres in the body frame, faces), the table from ``world.table_z`` (a slab under it), the robot
from :class:`~tamp.checks.validate.robot.ReplayRobot`. Object centres of mass are computed here
(uniform density)."""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np
import pinocchio as pin

from tamp.checks.validate.geometry import bvh, center_of_mass, invert, lift, se3
from tamp.checks.validate.report import PlanFormatError
from tamp.checks.validate.robot import ReplayRobot
from tamp.checks.validate.tolerances import STABILITY_MARGIN, TABLE_SIZE
from tamp.formats import PlanObject, PlanWorld

__all__ = ["Body", "ObjectInfo", "ReplayScene"]


@dataclass(frozen=True, eq=False)
class Body:
    """A static body: its coal geometry and pose (``(4, 4)``, world); mesh bodies also keep
    their triangles in the world frame (``(m, 3, 3)`` metres; None for the table)."""

    name: str
    geometry: object
    T_world: np.ndarray
    triangles: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class ObjectInfo:
    """An object of the plan: mesh (body frame, metres), centre of mass, start and goal,
    whether the goal keeps it in the hand (``hold``: the plan ends holding it there) and the
    margin (m) its releases need (the plan's ``stability_margin``, else
    :data:`~tamp.checks.validate.tolerances.STABILITY_MARGIN`)."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    com: np.ndarray
    T_start: np.ndarray
    T_goal: np.ndarray | None
    geometry: object
    hold: bool = False
    stability_margin: float = STABILITY_MARGIN


def _environment(world: PlanWorld, T_world_base: np.ndarray, table_z: float | None) -> list[Body]:
    """The static bodies: the table (a box under the robot's base, its top at ``table_z``)
    and the obstacles."""
    env: list[Body] = []
    if table_z is not None:
        T = np.eye(4)
        T[:3, 3] = [T_world_base[0, 3], T_world_base[1, 3], table_z - TABLE_SIZE[2] / 2]
        env.append(Body("table", coal.Box(*TABLE_SIZE), T))
    for o in world.obstacles:
        v, f = o.geometry.arrays()
        T = np.array(o.pose, dtype=np.float64)
        tri = (v @ T[:3, :3].T + T[:3, 3])[f]
        env.append(Body(o.name, bvh(v, f), T, tri))
    return env


def _object_infos(objects: dict[str, PlanObject]) -> dict[str, ObjectInfo]:
    """The :class:`ObjectInfo` of every object of the plan.

    Raises:
        PlanFormatError: an object's mesh encloses no volume.
    """
    out: dict[str, ObjectInfo] = {}
    for name, o in objects.items():
        v, f = o.geometry.arrays()
        com, volume = center_of_mass(v, f)
        if volume <= 0.0:
            raise PlanFormatError(f"objects.{name}.geometry: the mesh encloses no volume")
        out[name] = ObjectInfo(
            name,
            v,
            f,
            com,
            np.array(o.start_pose, dtype=np.float64),
            None if o.goal_pose is None else np.array(o.goal_pose, dtype=np.float64),
            bvh(v, f),
            o.goal_kind == "hold",
            STABILITY_MARGIN if o.stability_margin is None else float(o.stability_margin),
        )
    return out


class ReplayScene:
    """Robot + world in one pinocchio GeometryModel, with pair groups for the contact rules.

    Pair roles: ``self`` (robot links), ``robot-env`` (moving links vs table and obstacles),
    ``robot-rest`` (links vs resting objects), ``held-env``, ``held-rest``, ``held-robot`` (an
    object in the hand vs the world, the other objects and the non-hand links).
    """

    def __init__(
        self,
        robot: ReplayRobot,
        T_world_base: np.ndarray,
        world: PlanWorld,
        objects: dict[str, PlanObject],
    ):
        self.robot = robot
        self.T_world_base = T_world_base
        self.T_base_world = invert(T_world_base)
        self.model = robot.model
        self.data = robot.model.createData()
        self.aux = robot.model.createData()
        gm = robot.geom_model.copy()
        self.table_z = None if world.table_z is None else float(world.table_z)
        self.friction = float(world.friction)
        self.env = _environment(world, T_world_base, self.table_z)
        self.objects = _object_infos(objects)
        n_robot = gm.ngeoms
        self.n_robot = n_robot
        self.names = list(robot.geom_links)
        tcp = self.model.frames[robot.tcp_frame_id]
        self.tcp_joint = int(tcp.parentJoint)
        self.M_joint_tcp = np.asarray(tcp.placement.homogeneous)
        self._add_geometries(gm)
        kinds, pair_obj, pair_role, pair_other = self._add_pairs(gm)
        self.gm = gm
        self.gd = gm.createData()
        self.pairs = [(int(cp.first), int(cp.second)) for cp in gm.collisionPairs]
        self.pair_kind = kinds
        self.pair_role = np.array(pair_role)
        self.pair_other = np.array(pair_other)
        self.n_pairs = len(kinds)
        self._po = np.array([p if p is not None else "" for p in pair_obj])
        self._hand_other = np.array(
            [o >= 0 and o < n_robot and bool(robot.geom_hand[o]) for o in self.pair_other]
        )
        self._active = np.ones(self.n_pairs, dtype=bool)
        self._mask_cache: dict[tuple, np.ndarray] = {}
        self._width: float | None = None
        self.T_rest = {name: o.T_start.copy() for name, o in self.objects.items()}
        self._coal = coal
        self._req = coal.CollisionRequest()

    def _add_geometries(self, gm) -> None:
        """Add to the geometry model ``gm`` (the robot's) the environment's bodies, every
        object at rest (at its start) and every object in the hand (on the TCP frame), with
        their names."""
        robot = self.robot
        self.env_ids = []
        for b in self.env:
            go = pin.GeometryObject(b.name, 0, 0, se3(self.T_base_world @ b.T_world), b.geometry)
            self.env_ids.append(gm.addGeometryObject(go))
            self.names.append(b.name)
        self.rest_ids: dict[str, int] = {}
        self.hand_ids: dict[str, int] = {}
        for name, o in self.objects.items():
            go = pin.GeometryObject(name, 0, 0, se3(self.T_base_world @ o.T_start), o.geometry)
            self.rest_ids[name] = gm.addGeometryObject(go)
            self.names.append(name)
        for name, o in self.objects.items():
            go = pin.GeometryObject(
                f"{name}@hand", self.tcp_joint, robot.tcp_frame_id, pin.SE3.Identity(), o.geometry
            )
            self.hand_ids[name] = gm.addGeometryObject(go)
            self.names.append(name)

    def _add_pairs(self, gm) -> tuple[list[str], list[str | None], list[str], list[int]]:
        """Add to ``gm`` (holding the robot's self-collision pairs) the pairs of the moving
        robot against the environment, the robot against the objects at rest, and each held
        object against the environment, the other objects and the robot outside the hand;
        per pair its kind, object, role and non-object geometry."""
        robot, n_robot = self.robot, self.n_robot
        n_self = len(gm.collisionPairs)
        kinds = ["self-collision"] * n_self
        pair_obj: list[str | None] = [None] * n_self  # object whose @rest / @hand geom is in it
        pair_role: list[str] = ["self"] * n_self
        pair_other: list[int] = [-1] * n_self  # the non-object geometry of the pair
        moving = np.flatnonzero(~robot.geom_static[:n_robot])

        def add(i: int, j: int, kind: str, obj: str | None, role: str, other: int) -> None:
            gm.addCollisionPair(pin.CollisionPair(i, j))
            kinds.append(kind)
            pair_obj.append(obj)
            pair_role.append(role)
            pair_other.append(other)

        for g in moving:
            for e in self.env_ids:
                add(int(g), e, "collision", None, "robot-env", e)
        for name, rid in self.rest_ids.items():
            for r in range(n_robot):
                add(r, rid, "collision", name, "robot-rest", r)
        for name, hid in self.hand_ids.items():
            for e in self.env_ids:
                add(hid, e, "object-collision", name, "held-env", e)
            for other, rid in self.rest_ids.items():
                if other != name:
                    add(hid, rid, "object-collision", name, "held-rest", rid)
            for r in range(n_robot):
                if not robot.geom_hand[r]:
                    add(hid, r, "object-collision", name, "held-robot", r)
        if len(gm.collisionPairs) != len(kinds):
            raise RuntimeError("collision pair bookkeeping is inconsistent")
        return kinds, pair_obj, pair_role, pair_other

    # --- pair activation and placements -----------------------------------------------------
    def mask(
        self, held: str | None, window_obj: str | None, supports: frozenset[int]
    ) -> np.ndarray:
        """Active pairs: the held object's pairs (minus its supports), the hand vs the object
        of the action inside a contact window."""
        key = (held, window_obj, supports)
        m = self._mask_cache.get(key)
        if m is not None:
            return m
        role = self.pair_role
        m = np.ones(self.n_pairs, dtype=bool)
        is_rest = role == "robot-rest"
        held_pairs = np.isin(role, ["held-env", "held-rest", "held-robot"])
        if held is None:
            m[held_pairs] = False
        else:
            m[held_pairs & (self._po != held)] = False
            m[is_rest & (self._po == held)] = False
            if supports:
                sup = held_pairs & (self._po == held) & np.isin(self.pair_other, list(supports))
                m[sup] = False
        if held is None and window_obj is not None:
            m[is_rest & (self._po == window_obj) & self._hand_other] = False
        self._mask_cache[key] = m
        return m

    def apply(self, m: np.ndarray) -> None:
        diff = np.flatnonzero(m != self._active)
        gd = self.gd
        for k in diff:
            if m[k]:
                gd.activateCollisionPair(int(k))
            else:
                gd.deactivateCollisionPair(int(k))
        self._active = m

    def set_width(self, width: float) -> None:
        """Place the fingers of a gripper not in the URDF at jaw ``width`` (m)."""
        if width == self._width:
            return
        self._width = width
        for gid, M in self.robot.finger_placements(width):
            self.gm.geometryObjects[gid].placement = M

    def set_rest(self, name: str, T_world: np.ndarray) -> None:
        self.T_rest[name] = np.array(T_world, dtype=np.float64)
        self.gm.geometryObjects[self.rest_ids[name]].placement = se3(self.T_base_world @ T_world)

    def set_hand(self, name: str, T_tcp_object: np.ndarray) -> None:
        self.gm.geometryObjects[self.hand_ids[name]].placement = se3(
            self.M_joint_tcp @ T_tcp_object
        )

    # --- queries ------------------------------------------------------------------------------
    def tcp_pose(self, q_full: np.ndarray) -> np.ndarray:
        """``(4, 4)`` world TCP pose of pinocchio configuration ``q_full`` (spare data)."""
        pin.forwardKinematics(self.model, self.aux, q_full)
        M = pin.updateFramePlacement(self.model, self.aux, self.robot.tcp_frame_id)
        return self.T_world_base @ np.asarray(M.homogeneous)

    def collide_object(
        self, name: str, T_world: np.ndarray, body_geom: coal.CollisionGeometry, T_body: np.ndarray
    ) -> bool:
        coal = self._coal
        o = self.objects[name]
        res = coal.CollisionResult()
        return (
            coal.collide(
                o.geometry,
                coal.Transform3s(np.ascontiguousarray(T_world[:3, :3]), T_world[:3, 3].copy()),
                body_geom,
                coal.Transform3s(np.ascontiguousarray(T_body[:3, :3]), T_body[:3, 3].copy()),
                self._req,
                res,
            )
            > 0
        )

    def resting_contacts(self, name: str, T_world: np.ndarray, dz: float) -> list[str]:
        """Bodies (environment, other resting objects) that object ``name`` at ``T_world``
        shifted by ``dz`` along world z collides with; for objects, ``dz > 0`` means the
        contact persists whichever of the two is lifted."""
        T = lift(T_world, dz)
        hits = [b.name for b in self.env if self.collide_object(name, T, b.geometry, b.T_world)]
        for other, Tb in self.T_rest.items():
            if other == name:
                continue
            g = self.objects[other].geometry
            if self.collide_object(name, T, g, Tb) and (
                dz <= 0 or self.collide_object(name, T_world, g, lift(Tb, dz))
            ):
                hits.append(other)
        return hits

    def geom_index_of_body(self, body: str) -> int:
        for b, gid in zip(self.env, self.env_ids, strict=True):
            if b.name == body:
                return gid
        return self.rest_ids[body]

    def support_meshes(self, name: str) -> list[tuple[str, np.ndarray]]:
        """``(body name, world triangles (m, 3, 3))`` of every mesh that may support object
        ``name``: the obstacles and the other objects at their current poses."""
        out = [(b.name, b.triangles) for b in self.env if b.triangles is not None]
        for other, T in self.T_rest.items():
            if other != name:
                o = self.objects[other]
                out.append((other, (o.vertices @ T[:3, :3].T + T[:3, 3])[o.faces]))
        return out
