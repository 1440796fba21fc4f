"""Collision checking of a robot (plus an optional attached body) against a CollisionScene.

Robot geometry comes from the URDF's collision elements (through pinocchio's geometry
parser): primitive shapes stay primitives, every mesh is replaced by its **convex hull**
(faster and slightly conservative; the Panda's and UR5's collision meshes are near-convex
link shells), tool parts are convex hulls too. Narrow-phase tests are python-fcl calls.

Tool parts with a ``jaw_sign`` (a tool gripper's fingers) slide with the jaw width passed with
each configuration, as the URDF jaw joints do.

Checked pairs:

* robot geometry vs scene bodies (links fixed to the world, e.g. the base standing on the
  table, are skipped: they do not depend on ``q``);
* robot link pairs for self-collision, except pairs disabled in the SRDF, parent/child
  links and links rigidly attached to each other;
* the attached body (a held object, rigid with the TCP) vs the scene (minus
  ``AttachedBody.allowed``) and vs the robot links not in its ``touch_links`` (by default the
  robot's ``touch_links``: fingers and hand, or the tool parts).

Speed: the poses of all geometries come from batched numpy kinematics of the robot's joint
tree (a fixed number of array operations per joint, whatever the batch size); every geometry
(and the attached body, and every bounded scene body) is bounded by an oriented box. The broad
phase, in numpy, keeps the pairs whose world-axis-aligned bounds overlap (the exact support of
the oriented box against half-spaces), then, when many candidates are left, the pairs whose
oriented boxes overlap (separating-axis test); only those reach fcl, half-space pairs first
(they are the most likely to collide). ``is_valid``/``is_valid_batch`` stop at the first
colliding pair of a configuration, and ``is_valid_batch(..., stop_at_first=True)`` at the first
colliding configuration.

The checker snapshots the scene's bodies lazily and refreshes when a body is added, removed
or moved.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import fcl
import numpy as np

from lowlevel.collision import (
    CollisionScene,
    geometry_local_aabb,
    halfspace_parameters,
    mesh_geometry,
)
from lowlevel.errors import InputError
from lowlevel.robot import Robot

__all__ = ["AttachedBody", "CollisionReport", "RobotCollisionChecker"]

#: Candidate pairs from the axis-aligned test above which the oriented-box test runs (below
#: it, the test costs more than the fcl calls it saves).
SAT_MIN_CANDIDATES = 16

# candidate kinds, in the order the narrow phase tries them: geometry (robot or attached) vs
# half-space, vs bounded scene body, geometry pairs (attached vs robot first, then self pairs)
_HS, _BOX, _PAIR = range(3)


@dataclass(frozen=True)
class AttachedBody:
    """A body rigidly attached to the TCP (a held object).

    Attributes:
        name: reported in collision pairs.
        geometry: an fcl geometry (e.g. from :func:`lowlevel.collision.mesh_geometry`).
        T_tcp_object: ``(4, 4)`` float, the body frame in the TCP frame.
        touch_links: robot links the body may touch (default: ``robot.touch_links``).
        allowed: scene body names the body may touch (e.g. the surface it rests on).
    """

    name: str
    geometry: object
    T_tcp_object: np.ndarray
    touch_links: tuple[str, ...] | None = None
    allowed: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        T = np.array(self.T_tcp_object, dtype=np.float64)
        if T.shape != (4, 4):
            raise InputError(f"attached body {self.name!r}: T_tcp_object must be 4x4")
        T.setflags(write=False)
        object.__setattr__(self, "T_tcp_object", T)
        if self.touch_links is not None:
            object.__setattr__(self, "touch_links", tuple(self.touch_links))
        object.__setattr__(self, "allowed", tuple(self.allowed))


@dataclass(frozen=True)
class CollisionReport:
    """Outcome of :meth:`RobotCollisionChecker.check`.

    Attributes:
        in_collision: whether any checked pair touches.
        pairs: sorted ``(body, other)`` name pairs in contact: ``(link, scene body)``,
            ``(link_a, link_b)`` with ``link_a < link_b``, ``(attached, link or scene body)``.
    """

    in_collision: bool
    pairs: tuple[tuple[str, str], ...]


def _fcl_geometry(g):
    if g.kind == "mesh":
        return mesh_geometry(g.vertices, g.faces)
    if g.kind == "box":
        return fcl.Box(*(2.0 * np.asarray(g.params)))
    if g.kind == "sphere":
        return fcl.Sphere(g.params[0])
    if g.kind == "cylinder":
        return fcl.Cylinder(g.params[0], 2.0 * g.params[1])
    if g.kind == "capsule":
        return fcl.Capsule(g.params[0], 2.0 * g.params[1])
    raise InputError(f"unsupported collision geometry kind {g.kind!r}")


def _local_box(g) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half extents ``(3,), (3,)`` of a geometry's bounds in its own frame."""
    if g.kind == "mesh":
        lo, hi = g.vertices.min(axis=0), g.vertices.max(axis=0)
        return (lo + hi) / 2.0, (hi - lo) / 2.0
    if g.kind == "box":
        return np.zeros(3), np.asarray(g.params, dtype=np.float64)
    if g.kind == "sphere":
        return np.zeros(3), np.full(3, g.params[0])
    r, h = g.params
    return np.zeros(3), np.array([r, r, h + (r if g.kind == "capsule" else 0.0)])


# the 9 cross-product axes A_i x B_j of the separating-axis test, as index arrays
_I = np.repeat(np.arange(3), 3)
_J = np.tile(np.arange(3), 3)
_I1, _I2 = (_I + 1) % 3, (_I + 2) % 3
_J1, _J2 = (_J + 1) % 3, (_J + 2) % 3


def _obb_overlap(c1, R1, h1, c2, R2, h2) -> np.ndarray:
    """``(k,)`` bool: whether oriented boxes overlap (separating-axis test, 15 axes).

    Boxes are centres ``(k, 3)``, rotations ``(k, 3, 3)`` (columns: box axes in the world) and
    half extents ``(k, 3)``; an axis is separating only with a margin of ``1e-9`` (conservative).
    """
    R = np.matmul(R1.transpose(0, 2, 1), R2)  # B's axes in A's frame
    A = np.abs(R) + 1e-12
    t = np.einsum("kji,kj->ki", R1, c2 - c1)  # B's centre in A's frame
    sep = np.any(np.abs(t) > h1 + np.einsum("kij,kj->ki", A, h2) + 1e-9, axis=1)
    tb = np.einsum("ki,kij->kj", t, R)
    sep |= np.any(np.abs(tb) > np.einsum("ki,kij->kj", h1, A) + h2 + 1e-9, axis=1)
    lhs = np.abs(t[:, _I2] * R[:, _I1, _J] - t[:, _I1] * R[:, _I2, _J])
    rhs = (
        h1[:, _I1] * A[:, _I2, _J]
        + h1[:, _I2] * A[:, _I1, _J]
        + h2[:, _J1] * A[:, _I, _J2]
        + h2[:, _J2] * A[:, _I, _J1]
    )
    sep |= np.any(lhs > rhs + 1e-9, axis=1)
    return ~sep


@dataclass(frozen=True)
class _Offsets:
    """Constant offsets of the geometries and the TCP from the frames of one kinematics."""

    slot: np.ndarray  # (g,) int: frame slot of each geometry's joint
    R_jg: np.ndarray  # (g, 3, 3) geometry rotation in its joint frame
    t_jg: np.ndarray  # (g, 3) geometry origin in its joint frame
    c_jg: np.ndarray  # (g, 3) geometry box centre in its joint frame
    tcp_slot: int
    T_joint_tcp: np.ndarray  # (4, 4) TCP in its joint frame
    d_jg: np.ndarray  # (g, 3) slide of each geometry per metre of half jaw width (joint frame)

    @property
    def sliding(self) -> bool:
        """Whether any geometry slides with the jaw width (a tool gripper's fingers)."""
        return bool(np.any(self.d_jg))

    @classmethod
    def build(cls, slot, T_jg: np.ndarray, c_local: np.ndarray, tcp_slot: int, T_joint_tcp, d_jg):
        R_jg = np.ascontiguousarray(T_jg[:, :3, :3])
        t_jg = np.ascontiguousarray(T_jg[:, :3, 3])
        c_jg = np.einsum("gij,gj->gi", R_jg, c_local) + t_jg
        d = np.asarray(d_jg, dtype=np.float64).reshape(-1, 3)
        return cls(
            np.asarray(slot, dtype=np.int64), R_jg, t_jg, c_jg, int(tcp_slot), T_joint_tcp, d
        )

    def with_body(self, T_tcp_body: np.ndarray, c_local: np.ndarray) -> _Offsets:
        """These offsets plus one geometry fixed to the TCP (box centre ``c_local``)."""
        T = self.T_joint_tcp @ T_tcp_body
        R, t = T[:3, :3], T[:3, 3]
        return _Offsets(
            np.append(self.slot, self.tcp_slot),
            np.concatenate([self.R_jg, R[None]]),
            np.concatenate([self.t_jg, t[None]]),
            np.concatenate([self.c_jg, (R @ c_local + t)[None]]),
            self.tcp_slot,
            self.T_joint_tcp,
            np.concatenate([self.d_jg, np.zeros((1, 3))]),
        )


class _TreePoses:
    """Batched world poses of a robot's collision geometries and TCP (batch first).

    Small batches (``n <= PINOCCHIO_MAX``) use pinocchio's C++ forward kinematics state by
    state; larger ones evaluate the joint tree of ``robot.tree`` (z-aligned joint frames) in
    numpy with a fixed number of array operations per joint. Jaw joints follow the jaw width.
    """

    #: Largest batch whose joint frames come from pinocchio (one C++ call per state).
    PINOCCHIO_MAX = 6

    def __init__(self, robot: Robot, c_local: np.ndarray) -> None:
        import pinocchio as pin

        model = robot.model
        tree = robot.tree
        joints = tree.joints
        self.robot = robot
        self.model = model
        self.data = model.createData()
        self.n_joints = len(joints)
        self.parent = [jt.parent for jt in joints]
        self.revolute = [jt.revolute for jt in joints]
        self.rev_index = np.flatnonzero(self.revolute)
        self.rev_slot = {int(m): k for k, m in enumerate(self.rev_index)}
        self.R_parent = np.array([jt.R_parent for jt in joints]).reshape(-1, 3, 3)
        self.t_parent = np.array([jt.t_parent for jt in joints]).reshape(-1, 3)
        self.neutral = np.asarray(pin.neutral(model), dtype=np.float64)
        self.v_fixed = np.array([self.neutral[model.joints[j].idx_q] for j in tree.joint_ids])
        arm_ids = [model.getJointId(nm) for nm in robot.arm_joint_names]
        jaw_ids = [model.getJointId(nm) for nm in robot.jaw_joint_names]
        self.arm_pos = np.array([tree.position(j) for j in arm_ids], dtype=np.int64)
        self.jaw_pos = np.array([tree.position(j) for j in jaw_ids], dtype=np.int64)
        self.arm_iq = np.array([model.joints[j].idx_q for j in arm_ids], dtype=np.int64)
        self.jaw_iq = np.array([model.joints[j].idx_q for j in jaw_ids], dtype=np.int64)
        self.forward_kinematics = pin.forwardKinematics
        self.half_lo, self.half_hi = robot.width_limits[0] / 2.0, robot.width_limits[1] / 2.0
        geoms = robot.collision_geoms
        frame = model.frames[model.getFrameId(robot.tcp_frame)]
        tcp_joint = int(frame.parentJoint)
        M_tcp = np.array(frame.placement.homogeneous, dtype=np.float64)
        base = self.n_joints  # numpy slot of the robot base (geometries fixed to the root)

        def slot(joint_id: int) -> int:
            pos = tree.position(joint_id)
            return base if pos < 0 else pos

        tree_offsets = _Offsets.build(
            [slot(g.joint_id) for g in geoms],
            np.array([g.T_joint_geom for g in geoms]).reshape(-1, 4, 4),
            c_local,
            slot(tcp_joint),
            tree.frame_offset(tcp_joint, M_tcp),
            [g.jaw_dir_tree for g in geoms],
        )
        # pinocchio frames: slot = joint id (0: the universe, i.e. the robot base)
        pin_offsets = _Offsets.build(
            [g.joint_id for g in geoms],
            np.array([g.M_joint_geom for g in geoms]).reshape(-1, 4, 4),
            c_local,
            tcp_joint,
            M_tcp,
            [g.jaw_dir_pin for g in geoms],
        )
        self.offsets = {"tree": tree_offsets, "pinocchio": pin_offsets}

    def jaw_half(self, widths: np.ndarray) -> np.ndarray:
        """``(n,)`` value of every jaw joint: half the width, clipped to the jaw limits."""
        return np.clip(widths * 0.5, self.half_lo, self.half_hi)

    def frames(self, Q: np.ndarray, widths: np.ndarray):
        """Joint frames ``R (n, s, 3, 3)``, ``t (n, s, 3)`` for arm configurations
        ``Q (n, n_arm)`` and jaw widths ``(n,)``, and the name of the matching offsets
        (``"pinocchio"`` or ``"tree"``)."""
        if len(Q) <= self.PINOCCHIO_MAX:
            return self._frames_pinocchio(Q, widths)
        return self._frames_tree(Q, widths)

    def _frames_pinocchio(self, Q: np.ndarray, widths: np.ndarray):
        n = len(Q)
        full = np.empty((n, len(self.neutral)))
        full[:] = self.neutral
        full[:, self.arm_iq] = Q
        if len(self.jaw_iq):
            full[:, self.jaw_iq] = self.jaw_half(widths)[:, None]
        fk, model, data = self.forward_kinematics, self.model, self.data
        M = np.empty((n, model.njoints, 4, 4))
        for i in range(n):
            fk(model, data, full[i])
            M[i] = [o.homogeneous for o in data.oMi]
        T = self.robot.T_world_base
        R = np.matmul(T[:3, :3], M[..., :3, :3])
        t = M[..., :3, 3] @ T[:3, :3].T + T[:3, 3]
        return R, t, "pinocchio"

    def _frames_tree(self, Q: np.ndarray, widths: np.ndarray):
        n = len(Q)
        J = self.n_joints
        V = np.empty((n, J))
        V[:] = self.v_fixed
        V[:, self.arm_pos] = Q
        if len(self.jaw_pos):
            V[:, self.jaw_pos] = self.jaw_half(widths)[:, None]
        T = self.robot.T_world_base
        R = np.empty((n, J + 1, 3, 3))
        t = np.empty((n, J + 1, 3))
        R[:, J] = T[:3, :3]
        t[:, J] = T[:3, 3]
        Vr = V[:, self.rev_index]
        c, s = np.cos(Vr), np.sin(Vr)
        Z = np.zeros((n, len(self.rev_index), 3, 3))
        Z[..., 0, 0] = c
        Z[..., 0, 1] = -s
        Z[..., 1, 0] = s
        Z[..., 1, 1] = c
        Z[..., 2, 2] = 1.0
        A = np.matmul(self.R_parent[self.rev_index], Z)  # R_parent @ Rz(v), every revolute joint
        for m in range(J):
            p = self.parent[m]
            if p < 0:
                p = J
            Rp = R[:, p]
            if self.revolute[m]:
                np.matmul(Rp, A[:, self.rev_slot[m]], out=R[:, m])
                np.add(Rp @ self.t_parent[m], t[:, p], out=t[:, m])
            else:  # prismatic along the joint frame's z
                np.matmul(Rp, self.R_parent[m], out=R[:, m])
                np.add(Rp @ self.t_parent[m], t[:, p], out=t[:, m])
                t[:, m] += R[:, m, :, 2] * V[:, m, None]
        return R, t, "tree"

    def geoms(self, R: np.ndarray, t: np.ndarray, off: _Offsets, widths: np.ndarray):
        """Geometry rotations ``(n, g, 3, 3)``, origins ``(n, g, 3)``, box centres ``(n, g, 3)``
        (parts sliding with the jaw moved by half of ``widths`` ``(n,)``, clipped)."""
        Rj = R[:, off.slot]
        tj = t[:, off.slot]
        Rg = np.matmul(Rj, off.R_jg)
        tg = np.einsum("ngij,gj->ngi", Rj, off.t_jg) + tj
        cg = np.einsum("ngij,gj->ngi", Rj, off.c_jg) + tj
        if off.sliding:
            shift = np.einsum("ngij,gj->ngi", Rj, off.d_jg) * self.jaw_half(widths)[:, None, None]
            tg += shift
            cg += shift
        return Rg, tg, cg


@dataclass(frozen=True)
class _Poses:
    """World poses of one batch: geometries (the robot's, then the attached body's)
    ``R (n, g, 3, 3)``, ``t (n, g, 3)``, their box centres and world-axis half extents
    ``(n, g, 3)``, and the layout they were computed for."""

    n: int
    R: np.ndarray
    t: np.ndarray
    cw: np.ndarray
    hw: np.ndarray
    layout: _Layout


@dataclass(frozen=True, eq=False)
class _Layout:
    """Everything the checker needs about one attached body (or none) in one scene snapshot:
    the geometries checked (the robot's, then the attached body's), their offsets and local
    box half extents, which scene bodies each is checked against, and the pairs checked."""

    attached: AttachedBody | None
    scene_key: tuple
    offsets: dict  # "tree" / "pinocchio" -> _Offsets
    h_local: np.ndarray  # (g, 3)
    names: list  # (g,) geometry names for reports
    objs: list  # (g,) fcl collision objects
    hs_check: np.ndarray  # (g, n_halfspaces) bool
    box_check: np.ndarray  # (g, n_boxes) bool
    pair_a: np.ndarray  # (p,) int
    pair_b: np.ndarray  # (p,) int


_NONE = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))


class RobotCollisionChecker:
    """Collision queries of ``robot`` (+ an optional attached body) against ``scene``.

    Args:
        robot: the robot.
        scene: the static scene (table half-space or box, obstacles).
        padding: metres added to every broad-phase bound (does not change the fcl verdict).
        allowed: extra ``(robot link, scene body)`` pairs never checked.
        self_collision: also check the robot against itself and an attached body against the
            robot (``False``: only against ``scene``, e.g. for bodies added to a world whose
            self-collisions were checked already).
    """

    def __init__(
        self,
        robot: Robot,
        scene: CollisionScene,
        padding: float = 1e-6,
        allowed: Iterable[tuple[str, str]] = (),
        self_collision: bool = True,
    ) -> None:
        self.robot = robot
        self._self_collision = bool(self_collision)
        self.scene = scene
        self.padding = float(padding)
        geoms = robot.collision_geoms
        self._links = [g.link for g in geoms]
        self._geoms = [_fcl_geometry(g) for g in geoms]  # keep references (fcl)
        self._objs = [fcl.CollisionObject(geo, fcl.Transform()) for geo in self._geoms]
        boxes = [_local_box(g) for g in geoms]
        self._c_local = np.array([b[0] for b in boxes])  # (g, 3)
        self._h_local = np.array([b[1] for b in boxes]) + self.padding
        self._kin = _TreePoses(robot, self._c_local)
        static = set(robot.static_links)
        self._moving = np.array([lk not in static for lk in self._links])
        self._allowed = {(a, b) for a, b in allowed}
        # self-collision geometry pairs
        pa, pb = [], []
        for i in range(len(geoms) if self._self_collision else 0):
            for j in range(i + 1, len(geoms)):
                la, lb = self._links[i], self._links[j]
                if la == lb or frozenset((la, lb)) in robot.disabled_pairs:
                    continue
                if la in static and lb in static:
                    continue
                pa.append(i)
                pb.append(j)
        self._self_a = np.array(pa, dtype=np.int64)
        self._self_b = np.array(pb, dtype=np.int64)
        self._scene_key: tuple | None = None
        self._layouts: dict[int, _Layout] = {}
        # local bounds per fcl geometry (scene bodies and attached bodies; a body that moves,
        # or several AttachedBody sharing one geometry, reuse them)
        self._geometry_bounds: dict[int, tuple] = {}
        self._request = fcl.CollisionRequest()

    # --- scene snapshot ---------------------------------------------------------------------
    def _sync_scene(self) -> None:
        names = self.scene.names
        bodies = [self.scene.body(nm) for nm in names]
        key = tuple((b.name, id(b.geometry), b.T_world_body.tobytes()) for b in bodies)
        if key == self._scene_key:
            return
        self._scene_key = key
        box_names, box_objs, box_lo, box_hi, box_c, box_R, box_h = [], [], [], [], [], [], []
        hs_names, hs_objs, hs_n, hs_d = [], [], [], []
        for b in bodies:
            hp = halfspace_parameters(b.geometry)
            T = b.T_world_body
            if hp is not None:
                n_local, d_local = hp
                n_w = T[:3, :3] @ n_local
                hs_names.append(b.name)
                hs_objs.append(b.obj)
                hs_n.append(n_w)
                hs_d.append(d_local + n_w @ T[:3, 3])
                continue
            lo, hi = self._local_bounds(b.geometry)
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                lo_w, hi_w = np.full(3, -np.inf), np.full(3, np.inf)
                cw, hw = np.zeros(3), np.full(3, np.inf)
            else:
                c, h = (lo + hi) / 2.0, (hi - lo) / 2.0 + self.padding
                cw = T[:3, :3] @ c + T[:3, 3]
                hw = np.abs(T[:3, :3]) @ h
                lo_w, hi_w = cw - hw, cw + hw
                hw = h  # the oriented box: half extents along the body's own axes
            box_names.append(b.name)
            box_objs.append(b.obj)
            box_lo.append(lo_w)
            box_hi.append(hi_w)
            box_c.append(cw)
            box_R.append(np.array(T[:3, :3]))
            box_h.append(hw)
        self._box_names, self._box_objs = box_names, box_objs
        self._box_lo = np.array(box_lo).reshape(-1, 3)
        self._box_hi = np.array(box_hi).reshape(-1, 3)
        self._box_c = np.array(box_c).reshape(-1, 3)
        self._box_R = np.array(box_R).reshape(-1, 3, 3)
        self._box_h = np.array(box_h).reshape(-1, 3)
        self._box_bounded = np.all(np.isfinite(self._box_h), axis=1)
        self._hs_names, self._hs_objs = hs_names, hs_objs
        self._hs_n = np.array(hs_n).reshape(-1, 3)
        self._hs_d = np.array(hs_d, dtype=np.float64)
        # (link, scene body) pairs checked: moving geometries, not allowed
        moving = self._moving[:, None]
        self._box_check = moving & ~np.array(
            [[(lk, nm) in self._allowed for nm in box_names] for lk in self._links], dtype=bool
        ).reshape(len(self._links), len(box_names))
        self._hs_check = moving & ~np.array(
            [[(lk, nm) in self._allowed for nm in hs_names] for lk in self._links], dtype=bool
        ).reshape(len(self._links), len(hs_names))
        self._hs_d_pad = self._hs_d + self.padding
        # half-spaces with axis-aligned normals (a table): the support of a geometry's oriented
        # box along the normal is then its world box's extent along that axis
        axis = np.argmax(np.abs(self._hs_n), axis=1) if len(hs_n) else np.zeros(0, np.int64)
        aligned = len(hs_n) and np.all(np.abs(self._hs_n[np.arange(len(hs_n)), axis]) == 1.0)
        self._hs_axis = (axis, self._hs_n[np.arange(len(hs_n)), axis]) if aligned else None

    def _layout(self, attached: AttachedBody | None) -> _Layout:
        """The (cached) :class:`_Layout` for ``attached`` in the current scene snapshot."""
        key = id(attached)
        layout = self._layouts.get(key)
        if (
            layout is not None
            and layout.attached is attached
            and layout.scene_key == self._scene_key
        ):
            return layout
        kin = self._kin
        links = self._links
        if attached is None:
            layout = _Layout(
                None,
                self._scene_key,
                kin.offsets,
                self._h_local,
                list(links),
                list(self._objs),
                self._hs_check,
                self._box_check,
                self._self_a,
                self._self_b,
            )
        else:
            layout = self._attached_layout(attached)
        if len(self._layouts) > 64:
            self._layouts.clear()
        self._layouts[key] = layout
        return layout

    def _local_bounds(self, geometry) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` of ``geometry`` in its own frame, computed once per geometry."""
        bounds = self._geometry_bounds.get(id(geometry))
        if bounds is None or bounds[0] is not geometry:
            if len(self._geometry_bounds) > 64:
                self._geometry_bounds.clear()
            bounds = (geometry, *geometry_local_aabb(geometry))
            self._geometry_bounds[id(geometry)] = bounds
        return bounds[1], bounds[2]

    def _attached_layout(self, attached: AttachedBody) -> _Layout:
        lo, hi = self._local_bounds(attached.geometry)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise InputError(f"attached body {attached.name!r} must be bounded")
        touch = set(
            self.robot.touch_links if attached.touch_links is None else attached.touch_links
        )
        unknown = touch - set(self._links)
        if unknown:
            raise InputError(
                f"attached body {attached.name!r}: unknown touch_links {sorted(unknown)}"
            )
        allowed = set(attached.allowed)
        hs_ok = np.array([nm not in allowed for nm in self._hs_names], dtype=bool)
        box_ok = np.array([nm not in allowed for nm in self._box_names], dtype=bool)
        c_obj = (lo + hi) / 2.0
        offsets = {
            k: off.with_body(attached.T_tcp_object, c_obj) for k, off in self._kin.offsets.items()
        }
        G = len(self._links)
        others = np.array(
            [g for g in range(G) if self._links[g] not in touch and self._self_collision],
            dtype=np.int64,
        )
        return _Layout(
            attached,
            self._scene_key,
            offsets,
            np.vstack([self._h_local, (hi - lo) / 2.0 + self.padding]),
            [*self._links, attached.name],
            [*self._objs, fcl.CollisionObject(attached.geometry, fcl.Transform())],
            np.vstack([self._hs_check, hs_ok[None]]),
            np.vstack([self._box_check, box_ok[None]]),
            np.concatenate([np.full(len(others), G, dtype=np.int64), self._self_a]),
            np.concatenate([others, self._self_b]),
        )

    # --- broad phase ------------------------------------------------------------------------
    def _poses(self, Q: np.ndarray, widths: np.ndarray, attached: AttachedBody | None) -> _Poses:
        layout = self._layout(attached)
        Rf, tf, convention = self._kin.frames(Q, widths)
        R, t, cw = self._kin.geoms(Rf, tf, layout.offsets[convention], widths)
        hw = np.einsum("ngij,gj->ngi", np.abs(R), layout.h_local)
        return _Poses(len(Q), R, t, cw, hw, layout)

    def _candidates(self, kind: int, P: _Poses, m: int) -> tuple[np.ndarray, np.ndarray]:
        """Pairs of ``kind`` whose bounds overlap, among the first ``m`` configurations:
        ``(config indices, pair indices)`` (``g * nh + h`` for geometry vs half-space,
        ``g * nb + b`` for geometry vs box, the layout's pair index for pairs)."""
        L = P.layout
        full = m == P.n
        cw = P.cw if full else P.cw[:m]
        if kind == _HS:
            nh = len(self._hs_names)
            if not nh:
                return _NONE
            if self._hs_axis is not None:
                axis, sign = self._hs_axis
                hw = P.hw if full else P.hw[:m]
                support = cw[..., axis] * sign - hw[..., axis]
            else:
                R = P.R if full else P.R[:m]
                proj = np.abs(np.einsum("ngij,hi->nghj", R, self._hs_n))  # |n·R_j|
                support = np.einsum("ngi,hi->ngh", cw, self._hs_n) - np.einsum(
                    "nghj,gj->ngh", proj, L.h_local
                )
            ci, gi, hi = np.nonzero((support <= self._hs_d_pad) & L.hs_check)
            return ci, gi * nh + hi
        hw = P.hw if full else P.hw[:m]
        if kind == _BOX:
            nb = len(self._box_names)
            if not nb:
                return _NONE
            ov = np.all(
                ((cw - hw)[:, :, None] <= self._box_hi) & ((cw + hw)[:, :, None] >= self._box_lo),
                axis=-1,
            )
            ci, gi, bi = np.nonzero(ov & L.box_check)
            return ci, gi * nb + bi
        a, b = L.pair_a, L.pair_b
        if not len(a):
            return _NONE
        ov = np.all(np.abs(cw[:, a] - cw[:, b]) <= hw[:, a] + hw[:, b], axis=-1)
        return np.nonzero(ov)

    def _oriented(self, kind: int, ci: np.ndarray, i: np.ndarray, P: _Poses) -> np.ndarray:
        """``(k,)`` bool: which candidates (box or pair kind) have overlapping oriented boxes."""
        h, R, cw = P.layout.h_local, P.R, P.cw
        if kind == _PAIR:
            a, b = P.layout.pair_a[i], P.layout.pair_b[i]
            return _obb_overlap(cw[ci, a], R[ci, a], h[a], cw[ci, b], R[ci, b], h[b])
        nb = len(self._box_names)
        g, b = i // nb, i % nb
        bounded = self._box_bounded[b]
        keep = ~bounded  # an unbounded scene body has no oriented box
        if bounded.any():
            c, g, b = ci[bounded], g[bounded], b[bounded]
            keep[bounded] = _obb_overlap(
                cw[c, g], R[c, g], h[g], self._box_c[b], self._box_R[b], self._box_h[b]
            )
        return keep

    # --- narrow phase -----------------------------------------------------------------------
    def _collisions(self, P: _Poses, first_only: bool, stop_at_first: bool = False):
        """Yield ``(config, pair names)`` for colliding pairs, kind by kind (half-spaces first).

        ``first_only``: skip the configurations already found colliding. ``stop_at_first``:
        skip every configuration after the first colliding one found so far, and compute the
        bounds of the later kinds for the configurations before it only.
        """
        L = P.layout
        objs, names = L.objs, L.names
        nb, nh = len(self._box_names), len(self._hs_names)
        request = self._request
        collide = fcl.collide
        result = fcl.CollisionResult
        Transform = fcl.Transform
        R, t = P.R, P.t
        stamp = [-1] * len(objs)
        hit = np.zeros(P.n, dtype=bool) if first_only else None
        limit = P.n  # with stop_at_first: configurations >= limit are not checked any more
        G = len(self._links)
        for kind in (_HS, _BOX, _PAIR):
            if limit == 0:
                return
            ci, i = self._candidates(kind, P, limit)
            if len(ci) >= SAT_MIN_CANDIDATES and kind != _HS:
                keep = self._oriented(kind, ci, i, P)
                ci, i = ci[keep], i[keep]
            if kind == _PAIR:
                a_all, b_all = L.pair_a[i].tolist(), L.pair_b[i].tolist()
            else:
                n_other = nh if kind == _HS else nb
                a_all, b_all = (i // n_other).tolist(), (i % n_other).tolist()
                scene_objs = self._hs_objs if kind == _HS else self._box_objs
                scene_names = self._hs_names if kind == _HS else self._box_names
            for c, a, b in zip(ci.tolist(), a_all, b_all, strict=True):
                if c >= limit or (first_only and hit[c]):
                    continue
                if stamp[a] != c:
                    objs[a].setTransform(Transform(R[c, a], t[c, a]))
                    stamp[a] = c
                if kind == _PAIR:
                    if stamp[b] != c:
                        objs[b].setTransform(Transform(R[c, b], t[c, b]))
                        stamp[b] = c
                    other = objs[b]
                    if a == G:  # the attached body first
                        pair = (names[a], names[b])
                    else:
                        la, lb = names[a], names[b]
                        pair = (la, lb) if la < lb else (lb, la)
                else:
                    other = scene_objs[b]
                    pair = (names[a], scene_names[b])
                if collide(objs[a], other, request, result()) > 0:
                    yield c, pair
                    if first_only:
                        hit[c] = True
                    if stop_at_first:
                        limit = c

    # --- public API -------------------------------------------------------------------------
    def _prepare(self, Q, widths, batch: bool):
        Q = np.asarray(Q, dtype=np.float64)
        n_arm = self.robot.n_arm
        if batch:
            if Q.ndim == 1:
                Q = Q[None, :]
            if Q.ndim != 2 or Q.shape[1] != n_arm:
                raise InputError(f"configurations must be (n, {n_arm}), got shape {Q.shape}")
        elif Q.shape != (n_arm,):
            raise InputError(f"a configuration must have shape ({n_arm},), got {Q.shape}")
        else:
            Q = Q[None]
        if not np.isfinite(Q).all():
            raise InputError("configuration contains NaN or inf")
        w = np.asarray(widths, dtype=np.float64)
        if w.ndim > 1 or (w.ndim == 1 and len(w) != len(Q)):
            raise InputError(f"widths must be a scalar or ({len(Q)},), got shape {w.shape}")
        self._sync_scene()
        return Q, (np.full(len(Q), float(w)) if w.ndim == 0 else w)

    def check(
        self, q: np.ndarray, width: float = 0.0, attached: AttachedBody | None = None
    ) -> CollisionReport:
        """Every colliding pair at configuration ``q`` ``(n_arm,)`` and jaw ``width`` (m)."""
        Q, w = self._prepare(q, width, batch=False)
        P = self._poses(Q, w, attached)
        pairs = sorted({names for _, names in self._collisions(P, False)})
        return CollisionReport(in_collision=bool(pairs), pairs=tuple(pairs))

    def is_valid(
        self, q: np.ndarray, width: float = 0.0, attached: AttachedBody | None = None
    ) -> bool:
        """Whether ``q`` ``(n_arm,)`` is collision-free (stops at the first contact)."""
        Q, w = self._prepare(q, width, batch=False)
        return next(self._collisions(self._poses(Q, w, attached), True), None) is None

    def is_valid_batch(
        self,
        Q: np.ndarray,
        widths: float | np.ndarray = 0.0,
        attached: AttachedBody | None = None,
        stop_at_first: bool = False,
    ) -> np.ndarray:
        """``(n,)`` bool: collision-free flags of configurations ``Q`` ``(n, n_arm)``.

        With ``stop_at_first``, rows after the first row (in row order) found in collision are
        reported ``False`` without being checked, which is enough to decide whether all rows
        are valid, and cheaper (order the rows coarse to fine to find collisions early).
        """
        Q, w = self._prepare(Q, widths, batch=True)
        P = self._poses(Q, w, attached)
        ok = np.ones(P.n, dtype=bool)
        first = P.n
        for c, _ in self._collisions(P, True, stop_at_first):
            ok[c] = False
            first = min(first, c)
        if stop_at_first:
            ok[first:] = False
        return ok

    def colliding_links(self, q: np.ndarray, width: float = 0.0) -> list[str]:
        """Sorted robot links involved in any collision at ``q`` (convenience)."""
        rep = self.check(q, width)
        return sorted({a for a, _ in rep.pairs} | {b for _, b in rep.pairs if b in self._links})
