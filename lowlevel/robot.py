"""A serial robot arm loaded from a URDF with pinocchio, with batched numpy kinematics.

The :class:`Robot` wraps a pinocchio model of the whole URDF tree and splits its joints in two:

* the **arm joints** (``arm_joint_names``): the planning configuration ``q`` of shape
  ``(n_arm,)``; by default every movable joint on the chain from the root to the TCP frame;
* the **jaw joints**: every other prismatic joint (the Panda's two finger joints). They are
  driven by one jaw width ``w`` (metres): each jaw joint is set to ``w / 2`` clipped to its
  limits, so that the finger pads sit ``w`` apart (a jaw joint mimicking another at
  ``multiplier * w / 2 + offset``). Other non-arm joints stay at their neutral value.

A URDF **mimic joint** is never an arm joint: its value follows its leader
(``multiplier * leader + offset``), an arm joint (also on the TCP chain, in FK and the
Jacobian), a jaw joint, or a joint at neutral. **Continuous joints** are revolute joints
limited to ``[-2π, 2π]`` (one angle each; :mod:`lowlevel.urdf_source`), listed in
``continuous_joint_names``.

A tool mounted on a flange frame (e.g. a parallel gripper on the UR5's ``tool0``) is given as
generic geometry, a :class:`lowlevel.tool.Tool`; the low-level tier does not know it is a
gripper. Its TCP is added as an operational frame. A tool part may slide with the jaw width (``ToolPart.jaw_sign``
``±1``: translated by ``jaw_sign * width / 2`` along ``Tool.jaw_axis``, a flange-frame
direction), so that a tool gripper's fingers are posed, and collision-checked, at the width
passed with each configuration, like the URDF jaw joints of the Panda.

Every pose of the robot (the TCP for IK, the collision geometries, link frames for pictures)
comes from one forward kinematics, :class:`lowlevel.kinematics.TreeKinematics`, built once from
pinocchio's joint placements and axes: ``Robot.chain`` (the root-to-TCP chain, batch axis last,
for IK) and ``Robot.tree`` (every joint, batch axis first, for collision and pictures).
Pinocchio is the reference for these kinematics in the tests.

Frames: ``T_world_base`` is the pose of the URDF root frame (the robot base) in the world. It
defaults to the identity; the scene is expected to place the robot (e.g. on a table top).

The class delegates to collaborators: :mod:`lowlevel.robot_loading` (URDF and SRDF loading),
:mod:`lowlevel.robot_geometry` (collision geometries), :mod:`lowlevel.robot_joints` (jaw joints)
and :mod:`lowlevel.robot_sweep` (swept-distance bounds).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, overload

import numpy as np

from lowlevel import robot_sweep
from lowlevel.errors import InputError
from lowlevel.kinematics import TreeKinematics, frame_id, jacobian_soa, se3_to_matrix
from lowlevel.robot_geometry import CollisionGeom
from lowlevel.robot_joints import (
    as_slice,
    jaw_affine,
    jaw_finger_speed,
    jaw_joint_ids,
    jaw_leader_ids,
    jaw_width_limits,
)
from lowlevel.robot_loading import DEFAULT_ACCELERATION, tcp_chain, urdf_robot_arguments
from lowlevel.tool import Tool
from lowlevel.urdf_source import JointLimits, MimicJoint, PackageResolver

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = ["Robot"]


class Robot:
    """A robot arm from a URDF: joint limits, home configuration, FK, link poses.

    Build with :meth:`from_urdf` or :func:`lowlevel.robots.load_robot`.

    Attributes:
        name: robot name.
        urdf_path, srdf_path: the description files (``srdf_path`` may be ``None``).
        tcp_frame: name of the TCP frame.
        arm_joint_names: the planning joints, in configuration order.
        jaw_joint_names: prismatic joints driven by the jaw width.
        q_lower, q_upper: ``(n_arm,)`` float joint limits (rad or m) from the URDF.
        velocity_limits: ``(n_arm,)`` float (rad/s or m/s) from the URDF (or overrides).
        acceleration_limits: ``(n_arm,)`` float (rad/s^2 or m/s^2): the overrides, else
            :data:`lowlevel.robot_loading.DEFAULT_ACCELERATION` (URDFs state none).
        continuous_joint_names: the URDF's continuous joints (made revolute, ``[-2π, 2π]``).
        mimic_joints: joint name -> :class:`lowlevel.urdf_source.MimicJoint` (leader,
            multiplier, offset) for the URDF's mimic joints.
        q_home: ``(n_arm,)`` float home configuration.
        width_limits: ``(min, max)`` jaw width in metres (``(0, 0)`` without jaw joints).
        tool: the mounted :class:`Tool` or ``None``.
        finger_speed: m/s, the speed limit of one finger (half the jaw width's rate): the
            smallest URDF velocity limit of the jaw joints, else the tool's ``finger_speed``
            when it has sliding parts, else ``None`` (no moving jaw).
        touch_links: link / tool part names an attached (held) body may touch.
        disabled_pairs: link pairs never checked for self-collision (SRDF, adjacency).
        model: the pinocchio model (whole tree, with the TCP frame).
    """

    def __init__(
        self,
        *,
        name: str,
        model: pin.Model,
        urdf_path: Path,
        srdf_path: Path | None,
        tcp_frame: str,
        arm_joint_ids: Sequence[int],
        q_home: np.ndarray,
        T_world_base: np.ndarray | None,
        tool: Tool | None,
        collision_geoms: Sequence[CollisionGeom],
        disabled_pairs: set[frozenset[str]],
        touch_links: Sequence[str],
        link_parents: dict[str, str | None],
        static_links: Sequence[str],
        acceleration_limits: np.ndarray | None = None,
        continuous_joint_names: Sequence[str] = (),
        mimic_joints: Mapping[str, MimicJoint] | None = None,
    ) -> None:
        self.name = name
        self.model = model
        self.urdf_path = Path(urdf_path)
        self.srdf_path = None if srdf_path is None else Path(srdf_path)
        self.tcp_frame = tcp_frame
        self._tcp_frame_id = frame_id(model, tcp_frame)
        self._arm_ids = tuple(int(j) for j in arm_joint_ids)
        self.arm_joint_names = tuple(model.names[j] for j in self._arm_ids)
        self._arm_idx_q = np.array([model.joints[j].idx_q for j in self._arm_ids], dtype=np.int64)
        self.q_lower = np.array(model.lowerPositionLimit[self._arm_idx_q], dtype=np.float64)
        self.q_upper = np.array(model.upperPositionLimit[self._arm_idx_q], dtype=np.float64)
        arm_idx_v = [model.joints[j].idx_v for j in self._arm_ids]
        self.velocity_limits = np.array(model.velocityLimit[arm_idx_v], dtype=np.float64)
        self.acceleration_limits = (
            np.full(len(self._arm_ids), DEFAULT_ACCELERATION)
            if acceleration_limits is None
            else np.array(acceleration_limits, dtype=np.float64).reshape(len(self._arm_ids))
        )
        self.continuous_joint_names = tuple(continuous_joint_names)
        self.mimic_joints: dict[str, MimicJoint] = dict(mimic_joints or {})
        self.q_home = np.array(q_home, dtype=np.float64)
        self.tool = tool
        self.collision_geoms = tuple(collision_geoms)
        self.disabled_pairs = frozenset(disabled_pairs)
        self.touch_links = tuple(touch_links)
        self.link_parents = dict(link_parents)
        self.static_links = tuple(static_links)
        for a in (
            self.q_lower,
            self.q_upper,
            self.velocity_limits,
            self.acceleration_limits,
            self.q_home,
        ):
            a.setflags(write=False)

        self._init_jaw(model, tool)
        self._init_chain(model, tcp_frame)
        self._init_configuration_maps(model)
        self._init_pose_attachments()
        self._sweep_cache: dict[float, np.ndarray] = {}  # attached radius -> sweep_radii
        self._T_world_base = np.eye(4)
        self._T_root: np.ndarray | None = None
        self.T_world_base = np.eye(4) if T_world_base is None else T_world_base

    def _init_jaw(self, model: pin.Model, tool: Tool | None) -> None:
        """The jaw joints, the jaw width's limits and finger speed, the sliding geometries."""
        # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
        import pinocchio as pin

        self._jaw_ids = jaw_joint_ids(model, self._arm_ids, self.mimic_joints)
        self.jaw_joint_names = tuple(model.names[j] for j in self._jaw_ids)
        leaders = jaw_leader_ids(model, self._jaw_ids, self.mimic_joints)
        self.width_limits = jaw_width_limits(model, leaders, tool)
        self.finger_speed: float | None = jaw_finger_speed(model, leaders, tool)
        self._jaw_affine = jaw_affine(model, self._jaw_ids, self.mimic_joints)
        # the rest configuration: neutral, with the mimic joints whose leader is neither an
        # arm nor a jaw joint at multiplier * neutral(leader) + offset
        q_rest = np.array(pin.neutral(model), dtype=np.float64)
        self._arm_followers: list[tuple[int, int, float, float]] = []  # (joint, col, m, c)
        for name, mj in self.mimic_joints.items():
            j, lead = int(model.getJointId(name)), int(model.getJointId(mj.leader))
            if j in self._jaw_ids:
                continue
            if lead in self._arm_ids:
                self._arm_followers.append((j, self._arm_ids.index(lead), mj.multiplier, mj.offset))
            else:
                iq = model.joints[j].idx_q
                q_rest[iq] = mj.multiplier * q_rest[model.joints[lead].idx_q] + mj.offset
        self._q_neutral = q_rest
        self._jaw_dir = np.array([g.jaw_dir for g in self.collision_geoms]).reshape(-1, 3)
        self._has_sliding = bool(np.any(self._jaw_dir))

    def _init_chain(self, model: pin.Model, tcp_frame: str) -> None:
        """The kinematics: the TCP chain (IK, batch axis last) and the whole tree (collision),
        and where the arm joints sit on the chain."""
        chain = tcp_chain(model, self._tcp_frame_id)
        missing = [model.names[a] for a in self._arm_ids if a not in chain]
        if missing:
            raise InputError(
                f"arm joints {missing} are not on the chain from the root to TCP frame {tcp_frame!r}"
            )
        self._chain_ids = tuple(chain)
        self.chain = TreeKinematics(model, chain)
        self.tree = TreeKinematics(model)
        frame = model.frames[self._tcp_frame_id]
        self._tcp_offset = self.chain.frame_offset(
            frame.parentJoint, se3_to_matrix(frame.placement)
        )
        # per chain joint: arm column (or -1 = fixed at its rest value)
        self._chain_arm_col = np.array(
            [self._arm_ids.index(j) if j in self._arm_ids else -1 for j in chain], dtype=np.int64
        )
        # chain joints following an arm joint: position on the chain, arm column, m, c
        follow = [
            (chain.index(j), k, m, c) for j, k, m, c in self._arm_followers if j in self._chain_ids
        ]
        self._chain_follow_rows = np.array([f[0] for f in follow], dtype=np.int64)
        self._chain_follow_cols = np.array([f[1] for f in follow], dtype=np.int64)
        self._chain_follow_m = np.array([f[2] for f in follow], dtype=np.float64)
        self._chain_follow_c = np.array([f[3] for f in follow], dtype=np.float64)
        self.chain_mimic_joint_names = tuple(model.names[chain[f[0]]] for f in follow)
        self._arm_chain_pos = tuple(self.chain.position(j) for j in self._arm_ids)
        self._chain_is_arm = self._arm_chain_pos == tuple(range(len(chain)))
        self._arm_revolute = np.array(
            [self.chain.joints[self.chain.position(j)].revolute for j in self._arm_ids]
        )
        self._arm_all_revolute = bool(np.all(self._arm_revolute))
        # revolute joints spanning a full turn behave as continuous joints in IK
        self._arm_wraps = self._arm_revolute & (self.q_upper - self.q_lower >= 2 * np.pi - 1e-6)
        self._chain_fixed = np.array(
            [self._q_neutral[model.joints[j].idx_q] for j in chain], dtype=np.float64
        )
        self._chain_arm_rows = np.flatnonzero(self._chain_arm_col >= 0)
        self._chain_arm_cols = self._chain_arm_col[self._chain_arm_rows]
        self._tcp_joint = int(frame.parentJoint)
        self._M_joint_tcp = se3_to_matrix(frame.placement)
        self._M_joint_tcp.setflags(write=False)

    def _init_configuration_maps(self, model: pin.Model) -> None:
        """Where the arm and jaw joints sit in pinocchio's configuration vector."""
        jaw_idx_q = np.array([model.joints[j].idx_q for j in self._jaw_ids], dtype=np.int64)
        self._jaw_q_slice = as_slice(jaw_idx_q) if len(jaw_idx_q) else None
        self._arm_q_slice = as_slice(self._arm_idx_q)
        # mimic joints following an arm joint: configuration index, arm column, m, c
        af = self._arm_followers
        self._follow_idx_q = np.array([model.joints[f[0]].idx_q for f in af], dtype=np.int64)
        self._follow_cols = np.array([f[1] for f in af], dtype=np.int64)
        self._follow_m = np.array([f[2] for f in af], dtype=np.float64)
        self._follow_c = np.array([f[3] for f in af], dtype=np.float64)
        self._q_neutral_row = self._q_neutral[None].copy()
        self._q_neutral_row.setflags(write=False)

    def _init_pose_attachments(self) -> None:
        """The collision geometries then the TCP, as attachments of the tree's frames."""
        self._pose_slots = np.array(
            [self.tree.slot(g.joint_id) for g in self.collision_geoms]
            + [self.tree.slot(self._tcp_joint)],
            dtype=np.int64,
        )
        self._pose_offsets = np.array(
            [g.M_joint_geom for g in self.collision_geoms] + [self._M_joint_tcp]
        )
        self._pose_offsets.setflags(write=False)

    # --- construction -----------------------------------------------------------------------
    @classmethod
    def from_urdf(
        cls,
        urdf_path: str | Path,
        tcp_frame: str,
        arm_joints: Sequence[str] | None = None,
        srdf_path: str | Path | None = None,
        T_world_base: np.ndarray | None = None,
        tool: Tool | None = None,
        package_dirs: Sequence[str | Path] | None = None,
        *,
        name: str | None = None,
        q_home: Sequence[float] | None = None,
        touch_links: Sequence[str] | None = None,
        joint_limits: Mapping[str, JointLimits] | None = None,
        resolve_package: PackageResolver | None = None,
    ) -> Robot:
        """Load a robot from a URDF file.

        Args:
            urdf_path: the URDF file (prepared by :func:`lowlevel.urdf_source.prepare_urdf`:
                continuous joints become revolute within ``[-2π, 2π]``, mimic joints follow
                their leaders, mesh files are resolved and checked).
            tcp_frame: name of an existing URDF frame, or (with ``tool``) of the TCP frame to
                add at ``flange @ tool.T_flange_tcp``.
            arm_joints: planning joint names (default: the movable joints on the root-to-TCP
                chain).
            srdf_path: optional SRDF: ``disable_collisions`` pairs and a ``group_state`` named
                ``home``, ``default`` or ``ready`` for ``q_home``.
            T_world_base: ``(4, 4)`` base pose in the world (default identity).
            tool: optional tool mounted on ``tool.flange_frame``.
            q_home: home configuration (default: SRDF state, else the middle of the limits
                clipped to the neutral configuration).
            touch_links: links an attached body may touch (default: the jaw-driven links, the
                tool parts, and the link carrying the TCP frame when it hangs below the last
                arm joint through a fixed joint, like the Panda hand).
            package_dirs: folders holding packages as ``<dir>/NAME`` for ``package://NAME/``
                mesh paths (the default resolver; ``example-robot-data`` is also found as the
                installed package's share folder).
            joint_limits: joint name -> :class:`lowlevel.urdf_source.JointLimits`, overrides
                of the URDF's position and velocity limits and of the default acceleration
                limit; an unknown joint name is an InputError.
            resolve_package: ``NAME -> root folder`` of a package (replaces the default
                resolver); raises InputError for an unknown package.
        """
        return cls(
            **urdf_robot_arguments(
                urdf_path,
                tcp_frame,
                arm_joints,
                srdf_path,
                T_world_base,
                tool,
                package_dirs,
                name=name,
                q_home=q_home,
                touch_links=touch_links,
                joint_limits=joint_limits,
                resolve_package=resolve_package,
            )
        )

    # --- properties -------------------------------------------------------------------------
    @property
    def n_arm(self) -> int:
        return len(self._arm_ids)

    @property
    def T_world_base(self) -> np.ndarray:
        """``(4, 4)`` float, read-only: the base (URDF root) pose in the world."""
        return self._T_world_base

    @T_world_base.setter
    def T_world_base(self, T: np.ndarray) -> None:
        T = np.array(T, dtype=np.float64)
        if T.shape != (4, 4):
            raise InputError(f"T_world_base must be a 4x4 matrix, got shape {T.shape}")
        R = T[:3, :3]
        if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
            raise InputError("T_world_base must be a rigid transform")
        T.setflags(write=False)
        self._T_world_base = T
        self._T_root = None if np.array_equal(T, np.eye(4)) else T  # for TreeKinematics.frames

    @property
    def link_names(self) -> tuple[str, ...]:
        """Names of the links (and tool parts) with collision geometry, in model order."""
        return tuple(dict.fromkeys(g.link for g in self.collision_geoms))

    def __repr__(self) -> str:
        return f"Robot({self.name!r}, n_arm={self.n_arm}, tcp_frame={self.tcp_frame!r})"

    # --- swept-distance bound ---------------------------------------------------------------
    def sweep_radii(self, attached_radius: float = 0.0) -> np.ndarray:
        """``(n_arm,)`` float, metres per radian (per metre for a prismatic arm joint): for
        each arm joint, an upper bound of the distance from its axis to any point it moves
        (the collision geometries beyond it, the sliding tool parts at any width, and a body
        held at the TCP within ``attached_radius`` metres of the TCP origin), valid at every
        configuration.

        The bound is the chain length: from the joint's origin along the joint placements to
        the geometry's joint (plus the travel of prismatic joints in between), plus the
        geometry's largest distance from that joint's origin. So between two configurations
        joined by a straight joint-space line, no point of the robot or of the held body moves
        more than ``sum_i radii[i] * |dq_i|`` (each joint's motion moves a point along an arc
        of radius at most ``radii[i]``): checking the line at states that many metres apart
        bounds the workspace step between checked states.
        """
        return robot_sweep.sweep_radii(self, attached_radius)

    #: Joint-space length (rad) of the sub-pieces :meth:`sweep_bounds` evaluates radii at.
    SWEEP_SUBPIECE = 0.25

    def axis_radii(self, Q: np.ndarray, attached_radius: float = 0.0) -> np.ndarray:
        """``(k, n_arm)`` float, metres: at each configuration of ``Q`` ``(k, n_arm)``, an upper
        bound of the distance from each arm joint's axis to anything it moves (bounding spheres
        of the collision geometries, at any jaw width, and a body within ``attached_radius`` of
        the TCP), never above :meth:`sweep_radii`."""
        return robot_sweep.axis_radii(self, Q, attached_radius)

    def sweep_bounds(self, waypoints: np.ndarray, attached_radius: float = 0.0) -> np.ndarray:
        """``(k - 1,)`` float, metres: for each straight joint-space piece of ``waypoints``
        ``(k, n_arm)``, an upper bound ``B`` such that when the piece is split into ``m`` equal
        parts no point of the robot (or of a body held within ``attached_radius`` of the TCP)
        moves more than ``B / m`` within a part. Tighter than ``sweep_radii @ |dq|``: each piece
        is cut into sub-pieces of at most :attr:`SWEEP_SUBPIECE` rad, where a joint's radius is
        at most the mean of its :meth:`axis_radii` at the sub-piece's ends plus half of what the
        joints beyond it move ``sum_j sweep_radii_j |dq_j|`` (the axis distance of a point only
        changes by the motion of the joints beyond)."""
        return robot_sweep.sweep_bounds(self, waypoints, attached_radius)

    # --- configurations ---------------------------------------------------------------------
    def check_q(self, q: np.ndarray, batch: bool = False) -> np.ndarray:
        """``q`` as a float array ``(n_arm,)`` (or ``(n, n_arm)`` with ``batch``); InputError if not."""
        q = np.asarray(q, dtype=np.float64)
        if batch:
            if q.ndim == 1:
                q = q[None, :]
            if q.ndim != 2 or q.shape[1] != self.n_arm:
                raise InputError(f"configurations must be (n, {self.n_arm}), got shape {q.shape}")
        elif q.shape != (self.n_arm,):
            raise InputError(f"a configuration must have shape ({self.n_arm},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise InputError("configuration contains NaN or inf")
        return q

    def within_limits(self, q: np.ndarray, tol: float = 0.0) -> bool | np.ndarray:
        """Whether ``q`` ``(n_arm,)`` (-> bool) or ``(n, n_arm)`` (-> ``(n,)`` bool) is within limits."""
        q = np.asarray(q, dtype=np.float64)
        ok = np.all((q >= self.q_lower - tol) & (q <= self.q_upper + tol), axis=-1)
        return bool(ok) if q.ndim == 1 else ok

    def clip(self, q: np.ndarray) -> np.ndarray:
        """``q`` clipped into the joint limits (same shape)."""
        return np.clip(q, self.q_lower, self.q_upper)

    @overload
    def half_width(self, width: float) -> np.float64: ...
    @overload
    def half_width(self, width: np.ndarray) -> np.ndarray: ...
    def half_width(self, width: float | np.ndarray) -> np.float64 | np.ndarray:
        """Half the jaw width clipped to ``width_limits / 2`` (metres), same shape as ``width``:
        the value of each jaw joint, and the slide of each sliding tool part."""
        lo, hi = self.width_limits[0] / 2.0, self.width_limits[1] / 2.0
        if isinstance(width, float | int):  # a plain number: no array overhead (hot path)
            return np.float64(min(max(width / 2.0, lo), hi))
        return np.clip(np.asarray(width, dtype=np.float64) / 2.0, lo, hi)

    def jaw_values(self, width: float | np.ndarray) -> np.ndarray:
        """``(n, n_jaw)`` jaw joint values (m) for widths ``(n,)``: each joint at width / 2
        clipped to the width limits, a mimicking jaw joint at ``multiplier * that + offset``."""
        w = np.atleast_1d(np.asarray(width, dtype=np.float64))
        if not self._jaw_ids:
            return np.zeros((len(w), 0))
        half = np.clip(w / 2.0, self.width_limits[0] / 2.0, self.width_limits[1] / 2.0)
        if self._jaw_affine is not None:
            return half[:, None] * self._jaw_affine[0] + self._jaw_affine[1]
        return np.repeat(half[:, None], len(self._jaw_ids), axis=1)

    def full_configuration(self, q: np.ndarray, width: float = 0.0) -> np.ndarray:
        """The pinocchio configuration ``(model.nq,)`` for arm ``q`` and jaw ``width``."""
        return self.model_configurations(self.check_q(q)[None], width)[0]

    def model_configurations(self, Q: np.ndarray, widths: float | np.ndarray = 0.0) -> np.ndarray:
        """``(n, model.nq)`` pinocchio configurations for arm configurations ``Q``
        ``(n, n_arm)`` (not validated) and jaw widths (m, scalar or ``(n,)``): the arm joints
        at ``Q``, the jaw joints at half the width (clipped; mimicking ones at ``multiplier *
        half + offset``), mimic joints following their leaders, the others at neutral."""
        Q = np.asarray(Q, dtype=np.float64)
        full = self._q_neutral_row.copy() if len(Q) == 1 else self._q_neutral_row.repeat(len(Q), 0)
        full[:, self._arm_q_slice] = Q
        if self._jaw_q_slice is not None:
            half = self.half_width(widths)
            if self._jaw_affine is not None:
                m, c = self._jaw_affine
                full[:, self._jaw_q_slice] = np.asarray(half)[..., None] * m + c
            else:
                full[:, self._jaw_q_slice] = np.asarray(half)[..., None] if np.ndim(half) else half
        if len(self._follow_idx_q):
            full[:, self._follow_idx_q] = Q[:, self._follow_cols] * self._follow_m + self._follow_c
        return full

    # --- kinematics -------------------------------------------------------------------------
    @property
    def tcp_joint_id(self) -> int:
        """The pinocchio joint the TCP frame is rigid with."""
        return self._tcp_joint

    @property
    def M_joint_tcp(self) -> np.ndarray:
        """``(4, 4)`` float, read-only: the TCP in the frame of joint :attr:`tcp_joint_id`."""
        return self._M_joint_tcp

    def joint_frames(self, Q: np.ndarray, widths: float | np.ndarray = 0.0) -> np.ndarray:
        """``(n, s, 3, 4)`` world joint frames ``[R | t]`` (:meth:`TreeKinematics.frames` of
        ``self.tree``; slot 0 the base) for finite configurations ``Q`` ``(n, n_arm)`` and jaw
        widths (m, scalar or ``(n,)``). ``Q`` is not validated (the collision checker's hot
        path validates it once)."""
        return self.tree.frames(self.model_configurations(Q, widths), self._T_root)

    def fk_soa(self, Qt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Batched chain kinematics with the batch axis last (used by IK).

        Args:
            Qt: ``(n_arm, n)`` float, configurations as columns.

        Returns:
            ``(C_tcp (3, 3, n), p_tcp (3, n), axes (n_arm, 3, n), origins (n_arm, 3, n))``:
            the TCP rotation columns (``C_tcp[i]`` = world direction of TCP axis ``i``), the
            TCP position, and each arm joint's world axis and origin.
        """
        n = Qt.shape[1]
        C, t = self._chain_frames_soa(Qt)
        C_last = C[-1].reshape(3, -1)
        off = self._tcp_offset
        C_tcp = (off[:3, :3].T @ C_last).reshape(3, 3, n)
        p_tcp = (off[:3, 3] @ C_last).reshape(3, n) + t[-1]
        pos = self._arm_chain_pos
        if self._chain_is_arm:
            return C_tcp, p_tcp, C[:, 2], t
        return C_tcp, p_tcp, C[list(pos), 2], t[list(pos)]

    def _chain_frames_soa(self, Qt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`TreeKinematics.forward_soa` of the TCP chain for arm configurations ``Qt``
        ``(n_arm, n)``: the arm joints at ``Qt``, mimic joints following theirs, the other
        chain joints at their rest values."""
        V = np.repeat(self._chain_fixed[:, None], Qt.shape[1], axis=1)
        V[self._chain_arm_rows] = Qt[self._chain_arm_cols]
        if len(self._chain_follow_rows):
            V[self._chain_follow_rows] = (
                Qt[self._chain_follow_cols] * self._chain_follow_m[:, None]
                + self._chain_follow_c[:, None]
            )
        T = self._T_world_base
        return self.chain.forward_soa(V, T[:3, :3], T[:3, 3])

    def fk_batch(self, Q: np.ndarray) -> np.ndarray:
        """``(n, 4, 4)`` float world TCP poses for configurations ``Q`` ``(n, n_arm)``."""
        Q = self.check_q(Q, batch=True)
        C, p, _, _ = self.fk_soa(np.ascontiguousarray(Q.T))
        out = np.zeros((len(Q), 4, 4))
        out[:, :3, :3] = C.transpose(2, 1, 0)
        out[:, :3, 3] = p.T
        out[:, 3, 3] = 1.0
        return out

    def fk(self, q: np.ndarray) -> np.ndarray:
        """``(4, 4)`` float world TCP pose for configuration ``q`` ``(n_arm,)``."""
        return self.fk_batch(self.check_q(q)[None])[0]

    def jacobian_batch(self, Q: np.ndarray) -> np.ndarray:
        """``(n, 6, n_arm)`` geometric TCP Jacobian (rows v, w; world-aligned axes at the TCP)."""
        Q = self.check_q(Q, batch=True)
        Qt = np.ascontiguousarray(Q.T)
        _, p, axes, origins = self.fk_soa(Qt)
        J = jacobian_soa(self._arm_revolute, p, axes, origins)
        rows = self._chain_follow_rows
        if len(rows):  # a mimic joint on the chain adds multiplier * its column to its leader's
            C, t = self._chain_frames_soa(Qt)
            rev = np.array([self.chain.joints[r].revolute for r in rows])
            J_f = jacobian_soa(rev, p, C[rows, 2], t[rows]) * self._chain_follow_m[:, None]
            for i, col in enumerate(self._chain_follow_cols):
                J[:, col] += J_f[:, i]
        return np.ascontiguousarray(J.transpose(2, 0, 1))

    def geom_poses(self, Q: np.ndarray, widths: float | np.ndarray = 0.0) -> np.ndarray:
        """``(n, g, 4, 4)`` world poses of every collision geometry (``collision_geoms`` order)."""
        return self.geom_and_tcp_poses(Q, widths)[0]

    def geom_and_tcp_poses(
        self, Q: np.ndarray, widths: float | np.ndarray = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """World poses of every collision geometry ``(n, g, 4, 4)`` and of the TCP ``(n, 4, 4)``
        for configurations ``Q`` ``(n, n_arm)`` and jaw widths (m, scalar or ``(n,)``)."""
        Q = self.check_q(Q, batch=True)
        n = len(Q)
        w = np.broadcast_to(np.asarray(widths, dtype=np.float64), (n,))
        F = self.joint_frames(Q, w)
        offsets = self._pose_offsets
        if self._has_sliding:
            offsets = np.repeat(offsets[None], n, axis=0)
            offsets[:, :-1, :3, 3] += self._jaw_dir * self.half_width(w)[:, None, None]
        P = self.tree.place(F, self._pose_slots, offsets)
        out = np.empty((n, len(self._pose_slots), 4, 4))
        out[..., :3, :] = P
        out[..., 3, :] = (0.0, 0.0, 0.0, 1.0)
        return out[:, :-1], out[:, -1]

    def link_poses(self, q: np.ndarray, width: float = 0.0) -> dict[str, np.ndarray]:
        """World pose ``(4, 4)`` of every link / tool part with collision geometry.

        For URDF links the pose is the link frame itself; for tool parts the part frame.
        """
        q = self.check_q(q)
        names, slots, offsets, jaw_dirs = self._link_attachments()
        F = self.joint_frames(q[None], width)
        offsets = offsets.copy()
        offsets[:, :3, 3] += jaw_dirs * float(self.half_width(width))
        P = self.tree.place(F, slots, offsets)[0]
        out: dict[str, np.ndarray] = {}
        for name, pose in zip(names, P, strict=True):
            T = np.eye(4)
            T[:3] = pose
            out[name] = T
        return out

    def _link_attachments(self) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
        """Names, frame slots ``(l,)``, joint-frame poses ``(l, 4, 4)`` (tool parts at jaw
        width 0) and slides per metre of half jaw width ``(l, 3)`` of the links and tool parts
        of :meth:`link_poses`."""
        cached = self.__dict__.get("_link_attachments_cache")
        if cached is not None:
            return cached
        # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
        import pinocchio as pin

        names, slots, offsets, dirs = [], [], [], []
        for f in self.model.frames:
            if f.type == pin.FrameType.BODY and f.name in self.link_names:
                names.append(f.name)
                slots.append(self.tree.slot(int(f.parentJoint)))
                offsets.append(se3_to_matrix(f.placement))
                dirs.append(np.zeros(3))
        if self.tool is not None:
            flange = self.model.frames[frame_id(self.model, self.tool.flange_frame)]
            M_flange = se3_to_matrix(flange.placement)
            for part in self.tool.parts:
                names.append(part.name)
                slots.append(self.tree.slot(int(flange.parentJoint)))
                offsets.append(M_flange @ part.T_flange_part)
                dirs.append(part.jaw_sign * (M_flange[:3, :3] @ self.tool.jaw_axis))
        cached = (
            tuple(names),
            np.array(slots, dtype=np.int64),
            np.array(offsets).reshape(-1, 4, 4),
            np.array(dirs).reshape(-1, 3),
        )
        self.__dict__["_link_attachments_cache"] = cached
        return cached

    # --- allowed self-collisions ------------------------------------------------------------
    @property
    def chain_joint_ids(self) -> tuple[int, ...]:
        """The pinocchio joint ids from the root to the TCP's joint, in order (arm joints and
        the fixed-at-neutral or mimic joints between them)."""
        return self._chain_ids

    def with_disabled_pairs(self, pairs: Iterable[Iterable[str]]) -> Robot:
        """A copy of this robot whose self-collision checks also skip ``pairs`` (each two link
        or tool part names with collision geometry, e.g. a computed
        :class:`lowlevel.collision_matrix.CollisionMatrix`'s ``disabled_pairs``).

        The collision checkers read ``disabled_pairs`` when they are built, so a new robot is
        returned rather than this one changed: the checkers already built for this robot stay
        consistent with it, and those built for the copy skip the new pairs. The copy shares
        the model, kinematics and geometries (none of them depends on the pairs).
        """
        known = set(self.link_names)
        added: set[frozenset[str]] = set()
        for p in pairs:
            pair = frozenset(p)
            unknown = sorted(pair - known)
            if len(pair) != 2 or unknown:
                what = f"unknown links {unknown}" if unknown else "not two distinct links"
                raise InputError(
                    f"robot {self.name!r} ({self.urdf_path.name}): cannot disable the "
                    f"collision pair {sorted(pair)}: {what} (links with geometry: "
                    f"{', '.join(self.link_names)})"
                )
            added.add(pair)
        other = object.__new__(type(self))
        other.__dict__.update(self.__dict__)
        other.disabled_pairs = self.disabled_pairs | added
        other._sweep_cache = {}
        return other
