"""The validator's own robot, built from the plan's ``robot`` block alone.

* Kinematics: pinocchio from the plan's URDF (``robot.urdf``, a package URL or a path relative
  to the plan), the arm joints by name (``robot.joint_names``), the TCP frame
  (``robot.tcp_frame``).
* Collision geometry: the URDF's collision meshes; self-collision pairs are all pairs minus the
  SRDF's disabled ones (the SRDF of a ROS description package, ``<pkg>/srdf/<urdf stem>.srdf``,
  when it exists), minus rigidly connected and parent/child links.
* Gripper (``robot.gripper``): when ``in_urdf``, its fingers are the URDF's jaw joints (the
  prismatic joints that are not arm joints), set to half the jaw width of the moment; the
  plan's parts give the finger pads for the grasp checks. Otherwise every part of
  ``robot.gripper.parts`` (fingers included) is mounted on ``flange_frame`` at
  ``T_flange_tcp``, the fingers moved with the jaw width (:meth:`ReplayRobot.finger_placements`).
* Limits: arm joint positions and velocities from the URDF; jaw width from the jaw joints
  (twice their limits) or the gripper's ``min_width``/``max_width``; jaw width speed from the
  jaw joints (twice their velocity limit), or ``robot.gripper.max_width_speed``, or
  :data:`~tamp.checks.validate.tolerances.DEFAULT_WIDTH_SPEED`.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from pydantic import ValidationError

from lowlevel.errors import InputError
from tamp.checks.validate.geometry import bvh, se3
from tamp.checks.validate.report import PlanFormatError
from tamp.checks.validate.tolerances import DEFAULT_WIDTH_SPEED
from tamp.formats import (
    PlanGripper,
    PlanRobot,
    example_robot_data_share,
    format_validation_error,
    resolve_reference,
)
from tamp.formats.paths import find_package

__all__ = [
    "GripperPart",
    "ReplayGripper",
    "ReplayRobot",
    "load_plan_robot",
    "robot_block",
    "urdf_package_dirs",
]


@dataclass(frozen=True, eq=False)
class GripperPart:
    """One rigid gripper part as the plan states it.

    Attributes:
        name: part name.
        vertices: ``(n, 3)`` float, metres, in the part frame.
        faces: ``(m, 3)`` int.
        T_tcp_part_closed: ``(4, 4)`` float, the part's pose in the TCP frame at width 0.
        finger_sign: ``0`` fixed, ``±1`` moves by ``±width / 2`` along the jaw axis.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    T_tcp_part_closed: np.ndarray
    finger_sign: int


@dataclass(frozen=True, eq=False)
class ReplayGripper:
    """The plan's gripper (``robot.gripper``); lengths in metres, speeds in m/s of width.

    Attributes:
        name, in_urdf, min_width, max_width, finger_length, pad_width: as in the plan.
        jaw_axis: ``(3,)`` unit closing direction in the TCP frame (perpendicular to z).
        parts: every part.
        flange_frame: the URDF frame a gripper not in the URDF is mounted on (else None).
        T_flange_tcp: ``(4, 4)`` the TCP in that frame (else None).
        max_width_speed: the plan's jaw width speed limit, or None.
    """

    name: str
    in_urdf: bool
    min_width: float
    max_width: float
    jaw_axis: np.ndarray
    finger_length: float
    pad_width: float
    parts: tuple[GripperPart, ...]
    flange_frame: str | None
    T_flange_tcp: np.ndarray | None
    max_width_speed: float | None

    @classmethod
    def from_plan(cls, g: PlanGripper) -> ReplayGripper:
        axis = np.array(g.jaw_axis, dtype=np.float64)
        if abs(axis[2]) > 1e-6:
            raise PlanFormatError(
                "robot.gripper.jaw_axis: must be perpendicular to the approach axis (TCP z), "
                f"got {g.jaw_axis}"
            )
        parts = []
        for p in g.parts:
            v, f = p.geometry.arrays()
            parts.append(
                GripperPart(
                    p.name, v, f, np.array(p.T_tcp_part_closed, dtype=np.float64), p.finger_sign
                )
            )
        return cls(
            g.name,
            g.in_urdf,
            g.min_width,
            g.max_width,
            axis,
            g.finger_length,
            g.pad_width,
            tuple(parts),
            g.flange_frame,
            None if g.T_flange_tcp is None else np.array(g.T_flange_tcp, dtype=np.float64),
            g.max_width_speed,
        )

    def part_pose(self, part: GripperPart, width: float) -> np.ndarray:
        """``(4, 4)`` pose of ``part`` in the TCP frame at jaw ``width`` (m)."""
        T = np.array(part.T_tcp_part_closed)
        T[:3, 3] += part.finger_sign * width / 2.0 * self.jaw_axis
        return T

    def T_tcp_jaw(self) -> np.ndarray:
        """``(4, 4)`` the jaw frame in the TCP frame: a turn about TCP z that takes y to the
        jaw axis (pads across x, along z; the grasp checks work in this frame)."""
        a, b = float(self.jaw_axis[0]), float(self.jaw_axis[1])
        T = np.eye(4)
        T[:2, :2] = [[b, a], [-a, b]]
        return T


def urdf_package_dirs(urdf: Path) -> list[str]:
    """The folders pinocchio resolves ``urdf``'s ``package://NAME/...`` meshes from
    (``<folder>/NAME/...``): the example-robot-data share's parent, each package the URDF
    names where the plan's package URLs find it (ROS_PACKAGE_PATH, AMENT_PREFIX_PATH), and
    the folders above the URDF's own package."""
    share = example_robot_data_share()
    pkg = [str(p) for p in (share.parent if share else None, urdf.parent.parent) if p]
    pkg.append(str(urdf.parent.parent.parent))
    try:
        text = urdf.read_text()
    except OSError as exc:
        raise PlanFormatError(f"robot.urdf {urdf}: {exc}") from None
    for name in sorted(set(re.findall(r"package://([^/\"']+)/", text))):
        folder, _ = find_package(name)
        if folder is not None and folder.name == name:
            pkg.append(str(folder.parent))
    return pkg


def robot_block(spec: PlanRobot | dict) -> PlanRobot:
    """The typed ``robot`` block (a dict is validated; errors name ``robot...``)."""
    if isinstance(spec, PlanRobot):
        return spec
    try:
        return PlanRobot.model_validate(spec)
    except ValidationError as exc:
        raise PlanFormatError(
            format_validation_error(exc, "plan", "json", ("robot",)).removeprefix("plan: ")
        ) from None


def _plan_file(ref: str, base_dir: str | Path | None, field: str) -> Path:
    """The existing file a plan reference ``ref`` (key ``field``) names."""
    try:
        path = resolve_reference(ref, base_dir)
    except InputError as exc:
        raise PlanFormatError(f"{field}: {exc}") from None
    if not path.is_file():
        raise PlanFormatError(f"{field}: file not found: {path}")
    return path


def _urdf_path(spec: PlanRobot, base_dir: str | Path | None) -> Path:
    if not spec.urdf:
        raise PlanFormatError("robot.urdf: the plan names no URDF")
    return _plan_file(spec.urdf, base_dir, "robot.urdf")


def _spec_key(spec: PlanRobot, base_dir: str | Path | None) -> tuple:
    gripper = hashlib.sha1(spec.gripper.model_dump_json().encode()).hexdigest()
    urdf = str(_urdf_path(spec, base_dir))
    pairs = tuple(sorted(tuple(sorted(p)) for p in spec.disabled_collisions))
    return (urdf, spec.tcp_frame, tuple(spec.joint_names), gripper, spec.srdf, pairs)


class ReplayRobot:
    """The validator's robot model: pinocchio kinematics and a coal collision model.

    Build it with :func:`load_plan_robot`; it does not depend on the base pose, so one
    instance serves every plan of the same robot block.

    Attributes:
        spec_key: what identifies the robot (URDF, TCP frame, joints, gripper description).
        model: the pinocchio model (with the TCP frame).
        geom_model: the robot's collision geometry with its self-collision pairs.
        tcp_frame_id: the TCP frame's index in ``model.frames``.
        joint_names: the arm joints, in plan configuration order.
        q_lower, q_upper: ``(n,)`` float, arm joint limits, radians (or metres).
        velocity_limits: ``(n,)`` float, arm joint speed limits from the URDF (0: none given).
        width_limits: ``(lo, hi)`` jaw width limits, metres.
        width_speed_limit: fastest jaw width change, m/s.
        width_speed_source: where that limit comes from (for messages).
        geom_links: link (or gripper part) name of every geometry.
        geom_hand: ``(g,)`` bool, geometry belongs to the hand (may touch the grasped object).
        geom_static: ``(g,)`` bool, geometry fixed to the robot base.
        gripper: the plan's :class:`ReplayGripper`.
    """

    def __init__(self, spec: PlanRobot | dict, base_dir: str | Path | None = None) -> None:
        spec = robot_block(spec)
        self.gripper = g = ReplayGripper.from_plan(spec.gripper)
        urdf = _urdf_path(spec, base_dir)
        self.spec_key = _spec_key(spec, base_dir)
        model, geom = self._load_urdf(urdf)
        geom_links = [model.frames[go.parentFrame].name for go in geom.geometryObjects]
        tool_names = self._mount_gripper(model, geom, geom_links, spec.tcp_frame, urdf)
        self.tcp_frame_id = int(model.getFrameId(spec.tcp_frame))
        arm_ids = self._arm_joints(model, spec, urdf)
        jaw = self._jaw_joints(model, arm_ids) if g.in_urdf else []
        self._jaw_limits(model, jaw)
        self._q_neutral = np.array(pin.neutral(model), dtype=np.float64)
        self._hand_geometry(model, geom, geom_links, jaw, tool_names)
        self.n_self_pairs = self._self_collision_pairs(
            model, geom, geom_links, self._srdf(spec, urdf, base_dir), spec, tool_names
        )
        self.model = model
        self.geom_model = geom

    @staticmethod
    def _load_urdf(urdf: Path):
        """``(model, collision geometry)`` of the URDF file ``urdf`` (pinocchio), its
        ``package://`` meshes found where the plan's package URLs are (the example-robot-data
        share folder, ROS_PACKAGE_PATH, AMENT_PREFIX_PATH) or beside the URDF's package."""
        pkg = urdf_package_dirs(urdf)
        try:
            model = pin.buildModelFromUrdf(str(urdf))
            geom = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION, package_dirs=pkg)
        except (RuntimeError, ValueError) as exc:
            raise PlanFormatError(f"robot.urdf {urdf}: {str(exc).splitlines()[0]}") from None
        return model, geom

    def _mount_gripper(self, model, geom, geom_links: list[str], tcp_frame: str, urdf: Path):
        """The gripper's mount: the TCP frame on the flange (unless the URDF has it) and, for
        a gripper not in the URDF, its parts as geometry (their links appended to
        ``geom_links``, the sliding ones kept as fingers); the parts' names."""
        g = self.gripper
        self._fingers: list[tuple[int, np.ndarray, GripperPart]] = []
        tool_names: set[str] = set()
        if g.flange_frame is not None and not model.existFrame(g.flange_frame):
            raise PlanFormatError(
                f"robot.gripper.flange_frame: frame {g.flange_frame!r} not in {urdf.name}"
            )
        if g.flange_frame is not None and g.T_flange_tcp is not None:
            fid = int(model.getFrameId(g.flange_frame))
            fr = model.frames[fid]
            M_joint_tcp = np.asarray(fr.placement.homogeneous) @ g.T_flange_tcp
            if not model.existFrame(tcp_frame):
                model.addFrame(
                    pin.Frame(
                        tcp_frame, fr.parentJoint, fid, se3(M_joint_tcp), pin.FrameType.OP_FRAME
                    )
                )
            if not g.in_urdf:
                for part in g.parts:
                    go = pin.GeometryObject(
                        part.name,
                        int(fr.parentJoint),
                        fid,
                        se3(M_joint_tcp @ g.part_pose(part, 0.0)),
                        bvh(part.vertices, part.faces),
                    )
                    gid = int(geom.addGeometryObject(go))
                    geom_links.append(part.name)
                    tool_names.add(part.name)
                    if part.finger_sign != 0:
                        self._fingers.append((gid, M_joint_tcp, part))
        if not model.existFrame(tcp_frame):
            raise PlanFormatError(
                f"robot.tcp_frame: frame {tcp_frame!r} not in {urdf.name} (and robot.gripper "
                "gives no flange_frame and T_flange_tcp to place it)"
            )
        return tool_names

    def _arm_joints(self, model, spec: PlanRobot, urdf: Path) -> list[int]:
        """The arm's joint ids (``spec.joint_names``, one degree of freedom each), with their
        indices and position and velocity limits. A continuous (unbounded revolute) joint
        holds ``(cos θ, sin θ)`` in pinocchio's configuration and has no position limit; the
        plan states its angle θ."""
        arm_ids = []
        for n in spec.joint_names:
            if not model.existJointName(n):
                raise PlanFormatError(f"robot.joint_names: joint {n!r} not in {urdf.name}")
            j = int(model.getJointId(n))
            if model.joints[j].nv != 1 or model.joints[j].nq not in (1, 2):
                raise PlanFormatError(f"robot.joint_names: joint {n!r} is not a 1-dof joint")
            arm_ids.append(j)
        self.joint_names = tuple(spec.joint_names)
        self._arm_idx = np.array([model.joints[j].idx_q for j in arm_ids], dtype=np.int64)
        self._arm_unbounded = np.array([model.joints[j].nq == 2 for j in arm_ids], dtype=bool)
        arm_v = np.array([model.joints[j].idx_v for j in arm_ids], dtype=np.int64)
        lower = np.array(model.lowerPositionLimit[self._arm_idx], dtype=np.float64)
        upper = np.array(model.upperPositionLimit[self._arm_idx], dtype=np.float64)
        lower[self._arm_unbounded] = -np.inf
        upper[self._arm_unbounded] = np.inf
        self.q_lower, self.q_upper = lower, upper
        self.velocity_limits = np.array(model.velocityLimit[arm_v], dtype=np.float64)
        return arm_ids

    def _jaw_limits(self, model, jaw: list[int]) -> None:
        """The jaw width's limits and speed limit: from the URDF's jaw joints ``jaw`` (a
        gripper in the URDF; prismatic joints that are not arm joints), else from the plan's
        gripper block (or the default speed)."""
        g = self.gripper
        self._jaw_idx = np.array([model.joints[j].idx_q for j in jaw], dtype=np.int64)
        if jaw:
            lo = float(np.max(model.lowerPositionLimit[self._jaw_idx]))
            hi = float(np.min(model.upperPositionLimit[self._jaw_idx]))
            self.width_limits = (2.0 * lo, 2.0 * hi)
            jaw_v = np.array([model.joints[j].idx_v for j in jaw], dtype=np.int64)
            v = float(np.min(model.velocityLimit[jaw_v]))
            names = ", ".join(model.names[j] for j in jaw)
            self.width_speed_limit = 2.0 * v
            self.width_speed_source = f"2 x the URDF limit of {names}"
        else:
            self.width_limits = (g.min_width, g.max_width)
            if g.max_width_speed is not None:
                self.width_speed_limit = g.max_width_speed
                self.width_speed_source = "robot.gripper.max_width_speed"
            else:
                self.width_speed_limit = DEFAULT_WIDTH_SPEED
                self.width_speed_source = "the default for a gripper not in the URDF"

    def _hand_geometry(
        self, model, geom, geom_links: list[str], jaw: list[int], tool_names: set[str]
    ) -> None:
        """Which geometries are the hand's (jaw-driven links, gripper parts, bodies fixed to
        the TCP's link) and which are static (on the universe joint)."""
        hand_bodies = self._tcp_link_bodies(model, self.tcp_frame_id)
        jaw_set = set(jaw)

        def moved_by_jaw(joint: int) -> bool:
            while joint != 0:
                if joint in jaw_set:
                    return True
                joint = int(model.parents[joint])
            return False

        gos = geom.geometryObjects
        self.geom_links = tuple(geom_links)
        self.geom_hand = np.array(
            [
                moved_by_jaw(int(go.parentJoint))
                or geom_links[i] in hand_bodies
                or geom_links[i] in tool_names
                for i, go in enumerate(gos)
            ],
            dtype=bool,
        )
        self.geom_static = np.array([int(go.parentJoint) == 0 for go in gos], dtype=bool)

    @staticmethod
    def _srdf(spec: PlanRobot, urdf: Path, base_dir: str | Path | None) -> Path | None:
        """The SRDF the plan names, else the description package's ``srdf/<urdf stem>.srdf``
        when it exists, else None."""
        if spec.srdf is not None:
            return _plan_file(spec.srdf, base_dir, "robot.srdf")
        conventional = urdf.parent.parent / "srdf" / f"{urdf.stem}.srdf"
        return conventional if conventional.is_file() else None

    def _self_collision_pairs(
        self,
        model,
        geom,
        geom_links: list[str],
        srdf: Path | None,
        spec: PlanRobot,
        tool_names: set[str],
    ) -> int:
        """Set the self-collision pairs of ``geom``: all, minus the SRDF's, the plan's
        ``disabled_collisions``, rigidly connected and parent/child links; their number."""
        gos = geom.geometryObjects
        geom.addAllCollisionPairs()
        if srdf is not None:
            pin.removeCollisionPairs(model, geom, str(srdf))
        stated = {frozenset(p) for p in spec.disabled_collisions}
        parent_link = self._parent_links(
            model, set(geom_links), self.gripper.flange_frame, tool_names
        )
        keep = []
        for cp in geom.collisionPairs:
            a, b = gos[cp.first], gos[cp.second]
            la, lb = geom_links[cp.first], geom_links[cp.second]
            if la == lb or int(a.parentJoint) == int(b.parentJoint):
                continue
            if parent_link.get(la) == lb or parent_link.get(lb) == la:
                continue
            if frozenset((la, lb)) in stated:
                continue
            keep.append((int(cp.first), int(cp.second)))
        geom.removeAllCollisionPairs()
        for i, j in keep:
            geom.addCollisionPair(pin.CollisionPair(i, j))
        return len(keep)

    @staticmethod
    def _jaw_joints(model, arm_ids: list[int]) -> list[int]:
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        out = []
        for j in range(1, model.njoints):
            if j in arm_ids or model.joints[j].nq != 1:
                continue
            S = np.array(data.joints[j].S, dtype=np.float64).reshape(-1)
            if np.linalg.norm(S[:3]) > 0.5 and np.linalg.norm(S[3:]) < 1e-9:
                out.append(j)
        return out

    @staticmethod
    def _tcp_link_bodies(model, tcp_frame_id: int) -> set[str]:
        """The bodies rigidly attached to the TCP's link, up to its joint."""
        out = set()
        f = model.frames[tcp_frame_id]
        while True:
            if f.type == pin.FrameType.BODY:
                if model.frames[f.parentFrame].type == pin.FrameType.JOINT:
                    break
                out.add(f.name)
            elif f.type == pin.FrameType.JOINT or f.parentFrame == 0:
                break
            f = model.frames[f.parentFrame]
        return out

    @staticmethod
    def _parent_links(
        model, has_geom: set[str], flange_frame: str | None, tool_names: set[str]
    ) -> dict[str, str]:
        """Nearest ancestor link with geometry of every link (and gripper part) with geometry."""

        def up(fid: int) -> str | None:
            k = model.frames[fid].parentFrame
            while True:
                f = model.frames[k]
                if f.type == pin.FrameType.BODY and f.name in has_geom:
                    return f.name
                if k == 0 or f.parentFrame == k:
                    return None
                k = f.parentFrame

        out: dict[str, str] = {}
        for fid, f in enumerate(model.frames):
            if f.type == pin.FrameType.BODY and f.name in has_geom:
                p = up(fid)
                if p is not None:
                    out[f.name] = p
        if tool_names and flange_frame is not None:
            fid = model.getFrameId(flange_frame)
            f = model.frames[fid]
            flange = f.name if f.name in has_geom else up(fid)
            if flange is not None:
                for name in tool_names:
                    out[name] = flange
        return out

    @property
    def n_arm(self) -> int:
        return len(self.joint_names)

    @property
    def moving_fingers(self) -> bool:
        """Whether the gripper's fingers are geometry placed by :meth:`finger_placements`."""
        return bool(self._fingers)

    def clip_width(self, widths: np.ndarray | float) -> np.ndarray:
        """Jaw widths (m) clipped to :attr:`width_limits` (limits are checked separately)."""
        return np.clip(np.asarray(widths, dtype=np.float64), *self.width_limits)

    def full_configurations(self, Q: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """``(s, nq)`` pinocchio configurations: arm ``Q`` ``(s, n)``, jaw ``widths`` ``(s,)``."""
        out = np.repeat(self._q_neutral[None], len(Q), axis=0)
        Q = np.asarray(Q, dtype=np.float64)
        bounded = ~self._arm_unbounded
        out[:, self._arm_idx[bounded]] = Q[:, bounded]
        if self._arm_unbounded.any():
            theta = Q[:, self._arm_unbounded]
            out[:, self._arm_idx[self._arm_unbounded]] = np.cos(theta)
            out[:, self._arm_idx[self._arm_unbounded] + 1] = np.sin(theta)
        if len(self._jaw_idx):
            out[:, self._jaw_idx] = (self.clip_width(widths) / 2.0)[:, None]
        return out

    def finger_placements(self, width: float) -> list[tuple[int, pin.SE3]]:
        """``(geometry index, pinocchio SE3 in the parent joint)`` of every finger of a gripper
        not in the URDF at jaw ``width`` (m); empty for a gripper in the URDF."""
        w = float(self.clip_width(width))
        return [
            (gid, se3(M_joint_tcp @ self.gripper.part_pose(part, w)))
            for gid, M_joint_tcp, part in self._fingers
        ]

    def matches(self, spec: PlanRobot | dict, base_dir: str | Path | None = None) -> bool:
        """Whether this model was built for the plan robot block ``spec``."""
        try:
            return self.spec_key == _spec_key(robot_block(spec), base_dir)
        except PlanFormatError:
            return False


def load_plan_robot(spec: PlanRobot | dict, base_dir: str | Path | None = None) -> ReplayRobot:
    """The validator's robot model for a plan's ``"robot"`` block (see the module docstring);
    ``base_dir`` is the folder a relative ``robot.urdf`` is relative to (the plan's folder).

    Raises:
        InputError: a missing or unusable field (URDF, frame, joint, gripper description).
    """
    try:
        return ReplayRobot(spec, base_dir)
    except PlanFormatError as exc:
        raise InputError(str(exc)) from None
