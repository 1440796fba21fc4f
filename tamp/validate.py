"""Independent replay and validation of plan files (``tamp validate PLAN.json``).

The validator re-derives everything a plan claims from the plan file alone: it builds its own
robot collision model (pinocchio ``GeometryModel`` from the URDF, coal for the queries), its own
world (table, obstacles, objects) and replays the robot motion densely. It shares no code with
the planners' collision model, IK or motion planners, so that a bug there cannot hide itself.

What is replayed
----------------
Actions run in order. Each action's ``trajectory`` (or, without one, its key poses joined by
straight joint-space segments: ``motion_checked=False``) is interpolated so that no joint moves
more than ``resolution`` rad between two checked states (and the jaw no more than 2 mm). The
object of an action moves with the hand between two consecutive waypoints exactly when both
are ``holding``; its pose in the hand is fixed when the hand closes (the pose where it rested,
seen from the TCP); when the hand opens it stays where it was put. Objects not involved rest
where they are and are obstacles for the robot and for the held object.

The plan is read through the typed models of :mod:`tamp.formats` (an unreadable plan or
action is a ``format`` violation naming the key path). Every object moved by an action must
end at its goal pose; an object that no action moves stays at its start pose (its goal, if
any, is not required: ``tamp reorient`` moves one object of a scene among the others).

Contact rules
-------------
* Robot links must not touch anything (zero-margin coal queries: touching is a collision):
  the table (a slab under ``z = table_z``), the obstacles, the resting objects, the held object
  (except the hand, below), and themselves (all link pairs minus the SRDF's disabled pairs,
  minus rigidly connected and parent/child links). Links fixed to the robot base are not
  tested against the table and the obstacles (a base stands on something).
* The hand (the jaw-driven links, the mounted tool's parts and the links fixed to the TCP's
  link) may touch the object of the action while it is held, and, when not holding, while the
  TCP is within :data:`CONTACT_WINDOW` (2 mm) of a ``grasp`` or ``place`` key pose of the
  action (the pads close on / open off the object there).
* The held object must not touch anything, except the bodies it rests on at a ``grasp`` or
  ``place`` key pose ("supports": the bodies the object would hit when lowered by
  :data:`SUPPORT_TOL`, 1 mm, at that key pose), and those only while the TCP is within
  :data:`CONTACT_WINDOW` of that key pose (on the way in and out of the cartesian segments).
* Resting objects (at the start, and every object just released) must not sink into the
  table, the obstacles or each other: they are tested lifted by :data:`RESTING_DEPTH`
  (0.5 mm), so resting contact and penetration up to 0.5 mm pass; for a pair of objects the
  test passes when lifting either one separates them (one rests on the other).
* Grasp width: at the start of every transfer the object's section between the finger pads
  (the part of the object inside ``|x| <= pad_width / 2``, ``|z| <= finger_length / 2`` of the
  TCP frame) must span the jaw width along ``y`` within :data:`WIDTH_MATCH_TOL` (3 mm), and
  no point of the fingers' own geometry, shrunk by :data:`FINGER_PENETRATION_TOL` (1 mm), may
  lie inside the object (crossing parity along lines of the jaw axis; material beyond a
  finger, as in a concave object, is allowed when the finger sits in a gap); the width must
  match the plan's grasp width and stay constant while holding (0.5 mm).
* Released objects (unless at their goal pose) must rest stably: either on the table (lowest
  point within :data:`SUPPORT_TOL` of ``table_z``) or on another body (one lies within
  :data:`SUPPORT_TOL` below the object), and in both cases the centre of mass must project
  inside the convex hull of the object's lowest points (its vertices within
  :data:`SUPPORT_TOL` of its lowest point) — a quasi-static check for flat supports.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError
from lowlevel.transform import invert, rotation_angle
from tamp.formats import (
    PlanAction,
    PlanObject,
    PlanRobot,
    PlanTrajectory,
    PlanWorld,
    check_plan_version,
    format_validation_error,
    is_mesh_file,
    parse_plan_action,
    parse_plan_header,
    resolve_reference,
)

__all__ = [
    "VIOLATION_KINDS",
    "Violation",
    "ValidationReport",
    "ReplayRobot",
    "load_plan_robot",
    "validate_plan",
    "CONTACT_WINDOW",
    "RESTING_DEPTH",
    "SUPPORT_TOL",
    "WIDTH_MATCH_TOL",
    "FINGER_PENETRATION_TOL",
    "MAX_REPLAY_STATES",
]

#: Violation kinds, in the order reports list them.
VIOLATION_KINDS = (
    "format",
    "start",
    "keypose",
    "joint-limit",
    "self-collision",
    "collision",
    "object-collision",
    "object-teleport",
    "grasp-width",
    "unstable-release",
    "goal",
)

CONTACT_WINDOW = (
    2e-3  #: m, TCP distance to a grasp / place key pose within which contact is allowed
)
RESTING_DEPTH = 5e-4  #: m, resting objects are tested lifted by this much
SUPPORT_TOL = 1e-3  #: m, support detection and lowest-point tolerance
WIDTH_MATCH_TOL = 3e-3  #: m, object extent between the pads vs the jaw width
FINGER_PENETRATION_TOL = 1e-3  #: m, how far the object may reach past a pad
WIDTH_CONSTANT_TOL = 5e-4  #: m, jaw width vs the grasp width while holding
JAW_RESOLUTION = 2e-3  #: m, largest jaw width change between two checked states
Q_MATCH_TOL = 1e-6  #: rad, trajectory waypoint vs its key pose, action end vs next start
#: Most robot states one action may be replayed with (each is a forward kinematics and a
#: collision query, ~200 bytes): a finer ``resolution`` is an input error.
MAX_REPLAY_STATES = 2_000_000
_TABLE_SIZE = (20.0, 20.0, 1.0)  # m, the table slab under z = table_z
_SHIPPED = ("panda", "ur5")
_PANDA_TCP_OFFSET = 0.1034  # m along panda_hand z, for descriptions without panda_hand_tcp


# --------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Violation:
    """One thing wrong with a plan.

    Attributes:
        action: index of the action (``-1`` for the plan as a whole).
        action_name: its name.
        segment: where: ``"3->4 free"`` (key pose 3 to 4, trajectory segment kind),
            ``"3->4 coarse"`` (key poses only), ``"keypose 3 (grasp)"``, ``"start"``, ``"end"``.
        index: trajectory waypoint index (for interpolated states: the waypoint the
            interpolation starts from; the detail gives the fraction), or key pose index.
        kind: one of :data:`VIOLATION_KINDS`.
        detail: what failed, naming the bodies involved.
    """

    action: int
    action_name: str
    segment: str
    index: int
    kind: str
    detail: str

    def line(self) -> str:
        """``action 0 (pick a) | 3->4 free | 57 | collision | panda_link6 vs table``."""
        who = f"action {self.action} ({self.action_name})" if self.action >= 0 else "plan"
        return f"{who} | {self.segment} | {self.index} | {self.kind} | {self.detail}"

    def to_json(self) -> dict:
        return {
            "action": self.action,
            "action_name": self.action_name,
            "segment": self.segment,
            "index": self.index,
            "kind": self.kind,
            "detail": self.detail,
        }


@dataclass(frozen=True)
class ValidationReport:
    """The result of :func:`validate_plan`.

    Attributes:
        ok: no violation.
        violations: every violation, grouped by action then kind.
        n_states_checked: robot states collision-checked (waypoints and interpolated states).
        motion_checked: every action had a trajectory (else its key poses were replayed as a
            coarse joint-space path).
        coarse_actions: indices of the actions replayed from their key poses only.
        elapsed_s: wall time of the validation, seconds.
    """

    ok: bool
    violations: tuple[Violation, ...]
    n_states_checked: int
    motion_checked: bool
    coarse_actions: tuple[int, ...] = ()
    elapsed_s: float = 0.0

    @property
    def states_per_second(self) -> float:
        return self.n_states_checked / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def kinds(self) -> set[str]:
        """The violation kinds present."""
        return {v.kind for v in self.violations}

    def summary(self) -> str:
        """A header line, then one line per violation (grouped by action, then kind)."""
        note = ""
        if not self.motion_checked:
            acts = ", ".join(str(a) for a in self.coarse_actions)
            note = f" (key poses only, no trajectory: action {acts}; motion_checked=False)"
        if self.ok:
            return f"valid: {self.n_states_checked} states checked{note}"
        head = (
            f"invalid: {len(self.violations)} violation(s), "
            f"{self.n_states_checked} states checked{note}"
        )
        return "\n".join([head, *(v.line() for v in self.violations)])

    def to_json(self) -> dict:
        return {
            "ok": self.ok,
            "n_states_checked": self.n_states_checked,
            "motion_checked": self.motion_checked,
            "coarse_actions": list(self.coarse_actions),
            "elapsed_s": self.elapsed_s,
            "violations": [v.to_json() for v in self.violations],
        }


class _FormatError(Exception):
    """A missing or malformed plan field (becomes a ``format`` violation)."""


# --------------------------------------------------------------------------------------------
# plan field parsing
# --------------------------------------------------------------------------------------------
def _pose(x: object) -> np.ndarray:
    """A ``(4, 4)`` float pose from a validated (rigid) plan matrix."""
    return np.array(x, dtype=np.float64)


def _robot_block(spec: PlanRobot | dict) -> PlanRobot:
    if isinstance(spec, PlanRobot):
        return spec
    from pydantic import ValidationError

    try:
        return PlanRobot.model_validate(spec)
    except ValidationError as exc:
        raise _FormatError(format_validation_error(exc, "plan", "json", ("robot",))) from None


def _shipped_urdf(config: str | None):
    """URDF and SRDF of a shipped configuration (``None`` for a custom URDF)."""
    from lowlevel.robot import example_robot_data_dir

    erd = example_robot_data_dir() / "robots"
    if config == "panda":
        d = erd / "panda_description"
        return d / "urdf" / "panda.urdf", d / "srdf" / "panda.srdf"
    if config == "ur5":
        d = erd / "ur_description"
        return (
            d / "urdf" / "ur5_joint_limited_robot.urdf",
            d / "srdf" / "ur5_joint_limited_robot.srdf",
        )
    return None


def _pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation error rad) between two poses."""
    return (
        float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3])),
        float(rotation_angle(T_a[:3, :3], T_b[:3, :3])),
    )


def _lift(T: np.ndarray, dz: float) -> np.ndarray:
    out = np.array(T, dtype=np.float64)
    out[2, 3] += dz
    return out


# --------------------------------------------------------------------------------------------
# the robot
# --------------------------------------------------------------------------------------------
def _se3(T: np.ndarray):
    import pinocchio as pin

    T = np.asarray(T, dtype=np.float64)
    return pin.SE3(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def _bvh(vertices: np.ndarray, faces: np.ndarray):
    import coal

    m = coal.BVHModelOBBRSS()
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    m.beginModel(len(f), len(v))
    m.addVertices(v)
    m.addTriangles(f)
    m.endModel()
    return m


class ReplayRobot:
    """The validator's own robot model: pinocchio kinematics and a coal collision model.

    Build it with :func:`load_plan_robot` from a plan's ``"robot"`` block; it does not depend
    on the base pose, so one instance serves every plan of the same robot.

    Attributes:
        spec_key: what identifies the robot (configuration, URDF, TCP frame, joints, gripper).
        model: the pinocchio model (with the TCP frame).
        geom_model: the robot's collision geometry with its self-collision pairs.
        tcp_frame_id: the TCP frame's index in ``model.frames``.
        joint_names: the arm joints, in plan configuration order.
        q_lower, q_upper: ``(n,)`` float, arm joint limits.
        width_limits: ``(lo, hi)`` jaw width limits, metres.
        geom_links: link (or tool part) name of every geometry.
        geom_hand: ``(g,)`` bool, geometry belongs to the hand (may touch the grasped object).
        geom_static: ``(g,)`` bool, geometry fixed to the robot base.
        gripper: the :class:`~midlevel.gripper.Gripper` named by the plan (pad dimensions).
    """

    def __init__(self, spec: PlanRobot | dict, base_dir: str | Path | None = None) -> None:
        import pinocchio as pin

        from lowlevel.robot import example_robot_data_dir
        from midlevel.gripper import get_gripper

        spec = _robot_block(spec)
        config = spec.config
        gripper_name = spec.gripper.name
        names = list(spec.joint_names)
        tcp_frame = spec.tcp_frame
        try:
            self.gripper = get_gripper(gripper_name)
        except InputError as exc:
            raise _FormatError(f"robot.gripper: {exc}") from None
        erd = example_robot_data_dir()
        srdf = None
        tool = None
        if config in _SHIPPED:
            urdf, srdf = _shipped_urdf(config)
            if config == "ur5":
                from tamp.world import gripper_tool

                tool = gripper_tool(self.gripper)
        elif config is None:
            urdf = _urdf_path(spec, base_dir)
            if not urdf.is_file():
                raise _FormatError(f"robot.urdf: file not found: {urdf}")
        else:
            raise _FormatError(f"robot.config: unknown configuration {config!r}")
        self.spec_key = (config, str(urdf), tcp_frame, tuple(names), gripper_name)
        pkg = [str(erd.parent), str(urdf.parent.parent), str(urdf.parent.parent.parent)]
        try:
            model = pin.buildModelFromUrdf(str(urdf))
            geom = pin.buildGeomFromUrdf(model, str(urdf), pin.COLLISION, package_dirs=pkg)
        except (RuntimeError, ValueError) as exc:
            raise _FormatError(f"robot.urdf {urdf}: {str(exc).splitlines()[0]}") from None
        geom_links = [model.frames[go.parentFrame].name for go in geom.geometryObjects]

        # the TCP frame (added for the shipped configurations when the URDF lacks it)
        if config == "panda" and not model.existFrame(tcp_frame):
            fid = model.getFrameId("panda_hand")
            T = np.eye(4)
            T[2, 3] = _PANDA_TCP_OFFSET
            fr = model.frames[fid]
            M = np.asarray(fr.placement.homogeneous) @ T
            model.addFrame(
                pin.Frame(tcp_frame, fr.parentJoint, fid, _se3(M), pin.FrameType.OP_FRAME)
            )
        if tool is not None:
            fid = model.getFrameId(tool.flange_frame)
            fr = model.frames[fid]
            M_joint_flange = np.asarray(fr.placement.homogeneous)
            if not model.existFrame(tcp_frame):
                M = M_joint_flange @ np.asarray(tool.T_flange_tcp)
                model.addFrame(
                    pin.Frame(tcp_frame, fr.parentJoint, fid, _se3(M), pin.FrameType.OP_FRAME)
                )
            for part in tool.parts:
                go = pin.GeometryObject(
                    part.name,
                    int(fr.parentJoint),
                    int(fid),
                    _se3(M_joint_flange @ np.asarray(part.T_flange_part)),
                    _bvh(part.vertices, part.faces),
                )
                geom.addGeometryObject(go)
                geom_links.append(part.name)
        if not model.existFrame(tcp_frame):
            raise _FormatError(f"robot.tcp_frame: frame {tcp_frame!r} not in {urdf.name}")
        self.tcp_frame_id = int(model.getFrameId(tcp_frame))

        # arm and jaw joints
        arm_ids = []
        for n in names:
            if not model.existJointName(n):
                raise _FormatError(f"robot.joint_names: joint {n!r} not in {urdf.name}")
            j = int(model.getJointId(n))
            if model.joints[j].nq != 1:
                raise _FormatError(f"robot.joint_names: joint {n!r} is not a 1-dof joint")
            arm_ids.append(j)
        self.joint_names = tuple(names)
        self._arm_idx = np.array([model.joints[j].idx_q for j in arm_ids], dtype=np.int64)
        self.q_lower = np.array(model.lowerPositionLimit[self._arm_idx], dtype=np.float64)
        self.q_upper = np.array(model.upperPositionLimit[self._arm_idx], dtype=np.float64)
        data = model.createData()
        pin.forwardKinematics(model, data, pin.neutral(model))
        jaw = []
        for j in range(1, model.njoints):
            if j in arm_ids or model.joints[j].nq != 1:
                continue
            S = np.array(data.joints[j].S, dtype=np.float64).reshape(-1)
            if np.linalg.norm(S[:3]) > 0.5 and np.linalg.norm(S[3:]) < 1e-9:
                jaw.append(j)
        self._jaw_idx = np.array([model.joints[j].idx_q for j in jaw], dtype=np.int64)
        if jaw:
            lo = float(np.max(model.lowerPositionLimit[self._jaw_idx]))
            hi = float(np.min(model.upperPositionLimit[self._jaw_idx]))
            self.width_limits = (2.0 * lo, 2.0 * hi)
        else:
            self.width_limits = (self.gripper.min_width, self.gripper.max_width)
        self._q_neutral = np.array(pin.neutral(model), dtype=np.float64)

        # hand geometry: jaw-driven links, tool parts, bodies fixed to the TCP's link
        jaw_set = set(jaw)

        def moved_by_jaw(joint: int) -> bool:
            while joint != 0:
                if joint in jaw_set:
                    return True
                joint = int(model.parents[joint])
            return False

        hand_bodies = set()
        f = model.frames[self.tcp_frame_id]
        while True:
            if f.type == pin.FrameType.BODY:
                if model.frames[f.parentFrame].type == pin.FrameType.JOINT:
                    break
                hand_bodies.add(f.name)
            elif f.type == pin.FrameType.JOINT or f.parentFrame == 0:
                break
            f = model.frames[f.parentFrame]
        gos = geom.geometryObjects
        tool_names = {p.name for p in tool.parts} if tool is not None else set()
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

        # self-collision pairs: all, minus SRDF, rigidly connected and parent/child links
        geom.addAllCollisionPairs()
        if srdf is not None and srdf.is_file():
            pin.removeCollisionPairs(model, geom, str(srdf))
        parent_link = self._parent_links(model, set(geom_links), tool, tool_names)
        keep = []
        for cp in geom.collisionPairs:
            a, b = gos[cp.first], gos[cp.second]
            la, lb = geom_links[cp.first], geom_links[cp.second]
            if la == lb or int(a.parentJoint) == int(b.parentJoint):
                continue
            if parent_link.get(la) == lb or parent_link.get(lb) == la:
                continue
            keep.append((int(cp.first), int(cp.second)))
        geom.removeAllCollisionPairs()
        for i, j in keep:
            geom.addCollisionPair(pin.CollisionPair(i, j))
        self.model = model
        self.geom_model = geom
        self.n_self_pairs = len(keep)

    @staticmethod
    def _parent_links(model, has_geom: set[str], tool, tool_names: set[str]) -> dict[str, str]:
        """Nearest ancestor link with geometry of every link with geometry."""
        import pinocchio as pin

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
        if tool is not None:
            fid = model.getFrameId(tool.flange_frame)
            f = model.frames[fid]
            flange = f.name if f.name in has_geom else up(fid)
            for name in tool_names:
                if flange is not None:
                    out[name] = flange
        return out

    @property
    def n_arm(self) -> int:
        return len(self.joint_names)

    def full_configurations(self, Q: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """``(s, nq)`` pinocchio configurations: arm ``Q`` ``(s, n)``, jaw ``widths`` ``(s,)``."""
        out = np.repeat(self._q_neutral[None], len(Q), axis=0)
        out[:, self._arm_idx] = Q
        if len(self._jaw_idx):
            half = np.clip(
                np.asarray(widths) / 2.0, self.width_limits[0] / 2, self.width_limits[1] / 2
            )
            out[:, self._jaw_idx] = half[:, None]
        return out

    def matches(self, spec: PlanRobot | dict, base_dir: str | Path | None = None) -> bool:
        """Whether this model was built for the plan robot block ``spec``."""
        try:
            return self.spec_key == _spec_key(_robot_block(spec), base_dir)
        except (_FormatError, InputError):
            return False


def _urdf_path(spec: PlanRobot, base_dir: str | Path | None) -> Path:
    if not spec.urdf:
        raise _FormatError("robot.urdf: a robot without a shipped config needs a urdf")
    try:
        return resolve_reference(spec.urdf, base_dir)
    except InputError as exc:
        raise _FormatError(f"robot.urdf: {exc}") from None


def _spec_key(spec: PlanRobot, base_dir: str | Path | None = None) -> tuple:
    shipped = _shipped_urdf(spec.config)
    urdf = shipped[0] if shipped is not None else _urdf_path(spec, base_dir)
    return (spec.config, str(urdf), spec.tcp_frame, tuple(spec.joint_names), spec.gripper.name)


def load_plan_robot(spec: PlanRobot | dict, base_dir: str | Path | None = None) -> ReplayRobot:
    """The validator's robot model for a plan's ``"robot"`` block.

    ``config`` ``"panda"`` / ``"ur5"`` use the example-robot-data descriptions (the UR5 with
    the tool built by :func:`tamp.world.gripper_tool` from the plan's gripper on ``tool0``);
    ``config`` ``null`` loads ``urdf`` (a package URL, or a path relative to ``base_dir``, the
    plan's folder; no SRDF: only rigid and parent/child pairs are skipped).

    Raises:
        InputError: a missing or unusable field (unknown configuration, URDF or frame).
    """
    try:
        return ReplayRobot(spec, base_dir)
    except _FormatError as exc:
        raise InputError(str(exc)) from None


# --------------------------------------------------------------------------------------------
# the world of one plan
# --------------------------------------------------------------------------------------------
@dataclass
class _Body:
    name: str
    geometry: object  # coal geometry
    T_world: np.ndarray  # (4, 4) geometry frame in the world


def _load_mesh(ref: str, scale: float, what: str, base_dir: str | Path | None):
    """The mesh a plan names: a catalogue name, the packing box fixture, or a file (package
    URL or path relative to ``base_dir``), scaled uniformly by ``scale``."""
    from midlevel.objects import load_object, packing_box

    try:
        if ref == "packing_box":
            box = packing_box()
            if scale != 1.0:
                box.mesh.apply_scale(scale)
            return box
        if is_mesh_file(ref):
            ref = str(resolve_reference(ref, base_dir))
        return load_object(ref, scale=scale)
    except InputError as exc:
        raise _FormatError(f"{what}: {exc}") from None


@dataclass
class _ObjectInfo:
    name: str
    vertices: np.ndarray
    faces: np.ndarray
    com: np.ndarray
    T_start: np.ndarray
    T_goal: np.ndarray | None
    geometry: object = None


class _Scene:
    """Robot + world in one pinocchio GeometryModel, with pair groups for the contact rules."""

    def __init__(
        self,
        robot: ReplayRobot,
        T_world_base: np.ndarray,
        world: PlanWorld,
        objects: dict[str, PlanObject],
        base_dir: str | Path | None = None,
    ):
        import coal
        import pinocchio as pin

        self.robot = robot
        self.T_world_base = T_world_base
        self.T_base_world = invert(T_world_base)
        self.model = robot.model
        self.data = robot.model.createData()
        self.aux = robot.model.createData()
        gm = robot.geom_model.copy()
        self.table_z = world.table_z
        self.env: list[_Body] = []
        if self.table_z is not None:
            self.table_z = float(self.table_z)
            T = np.eye(4)
            T[:3, 3] = [T_world_base[0, 3], T_world_base[1, 3], self.table_z - _TABLE_SIZE[2] / 2]
            self.env.append(_Body("table", coal.Box(*_TABLE_SIZE), T))
        for k, o in enumerate(world.obstacles):
            what = f"world.obstacles[{k}] ({o.name})"
            mesh = _load_mesh(o.mesh, o.scale, what, base_dir)
            self.env.append(_Body(o.name, _bvh(mesh.vertices, mesh.faces), _pose(o.pose)))
        self.objects: dict[str, _ObjectInfo] = {}
        for name, o in objects.items():
            mesh = _load_mesh(o.mesh, o.scale, f"objects.{name}", base_dir)
            self.objects[name] = _ObjectInfo(
                name,
                np.asarray(mesh.vertices, dtype=np.float64),
                np.asarray(mesh.faces, dtype=np.int64),
                np.asarray(mesh.center_of_mass, dtype=np.float64),
                _pose(o.start_pose),
                None if o.goal_pose is None else _pose(o.goal_pose),
                _bvh(mesh.vertices, mesh.faces),
            )
        n_robot = gm.ngeoms
        self.n_robot = n_robot
        self.names = list(robot.geom_links)
        tcp = self.model.frames[robot.tcp_frame_id]
        self.tcp_joint = int(tcp.parentJoint)
        self.M_joint_tcp = np.asarray(tcp.placement.homogeneous)
        self.env_ids = []
        for b in self.env:
            go = pin.GeometryObject(b.name, 0, 0, _se3(self.T_base_world @ b.T_world), b.geometry)
            self.env_ids.append(gm.addGeometryObject(go))
            self.names.append(b.name)
        self.rest_ids: dict[str, int] = {}
        self.hand_ids: dict[str, int] = {}
        for name, o in self.objects.items():
            go = pin.GeometryObject(name, 0, 0, _se3(self.T_base_world @ o.T_start), o.geometry)
            self.rest_ids[name] = gm.addGeometryObject(go)
            self.names.append(name)
        for name, o in self.objects.items():
            go = pin.GeometryObject(
                f"{name}@hand", self.tcp_joint, robot.tcp_frame_id, pin.SE3.Identity(), o.geometry
            )
            self.hand_ids[name] = gm.addGeometryObject(go)
            self.names.append(name)
        n_self = len(gm.collisionPairs)
        # per pair (index into gm.collisionPairs): violation kind, the object whose @rest or
        # @hand geometry is in it, its role, and the other geometry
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

        for r in moving:
            for e in self.env_ids:
                add(int(r), e, "collision", None, "robot-env", e)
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
        self.T_rest = {name: o.T_start.copy() for name, o in self.objects.items()}
        self._coal = coal
        self._req = coal.CollisionRequest()

    # --- pair activation ----------------------------------------------------------------------
    def mask(
        self, held: str | None, window_obj: str | None, supports: frozenset[int]
    ) -> np.ndarray:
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

    def set_rest(self, name: str, T_world: np.ndarray) -> None:
        self.T_rest[name] = np.array(T_world, dtype=np.float64)
        self.gm.geometryObjects[self.rest_ids[name]].placement = _se3(self.T_base_world @ T_world)

    def set_hand(self, name: str, T_tcp_object: np.ndarray) -> None:
        self.gm.geometryObjects[self.hand_ids[name]].placement = _se3(
            self.M_joint_tcp @ T_tcp_object
        )

    # --- queries ------------------------------------------------------------------------------
    def tcp_pose(self, q_full: np.ndarray) -> np.ndarray:
        """``(4, 4)`` world TCP pose of pinocchio configuration ``q_full`` (spare data)."""
        import pinocchio as pin

        pin.forwardKinematics(self.model, self.aux, q_full)
        M = pin.updateFramePlacement(self.model, self.aux, self.robot.tcp_frame_id)
        return self.T_world_base @ np.asarray(M.homogeneous)

    def collide_object(self, name: str, T_world: np.ndarray, body_geom, T_body: np.ndarray) -> bool:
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
        T = _lift(T_world, dz)
        hits = [b.name for b in self.env if self.collide_object(name, T, b.geometry, b.T_world)]
        for other, Tb in self.T_rest.items():
            if other == name:
                continue
            g = self.objects[other].geometry
            if self.collide_object(name, T, g, Tb) and (
                dz <= 0 or self.collide_object(name, T_world, g, _lift(Tb, dz))
            ):
                hits.append(other)
        return hits

    def geom_index_of_body(self, body: str) -> int:
        for b, gid in zip(self.env, self.env_ids, strict=True):
            if b.name == body:
                return gid
        return self.rest_ids[body]


# --------------------------------------------------------------------------------------------
# grasp width and stability
# --------------------------------------------------------------------------------------------
def _jaw_lines(
    vertices: np.ndarray, faces: np.ndarray, T_object_tcp: np.ndarray, xz: np.ndarray
) -> list[np.ndarray]:
    """Sorted ``y`` of the crossings of the object's surface with the lines along the TCP jaw
    axis through the points ``xz`` ``(g, 2)`` (TCP frame); one array per line."""
    T = invert(T_object_tcp)
    P = np.asarray(vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    tri = P[np.asarray(faces)]  # (m, 3, 3)
    xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2) + np.array([1.234e-7, 2.345e-7])
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    near = (lo[:, 0] <= xz[:, 0].max()) & (hi[:, 0] >= xz[:, 0].min())
    near &= (lo[:, 2] <= xz[:, 1].max()) & (hi[:, 2] >= xz[:, 1].min())
    tri = tri[near]
    if len(tri) == 0:
        return [np.zeros(0) for _ in range(len(xz))]
    a = tri[:, 0]
    e1 = tri[:, 1] - a
    e2 = tri[:, 2] - a
    den = e1[:, 0] * e2[:, 2] - e2[:, 0] * e1[:, 2]
    ok = np.abs(den) > 1e-14  # triangles seen edge-on along y cannot be hit by a y line
    a, e1, e2, den = a[ok], e1[ok], e2[ok], den[ok]
    dx = xz[:, :1] - a[None, :, 0]  # (g, m)
    dz = xz[:, 1:] - a[None, :, 2]
    u = (dx * e2[None, :, 2] - e2[None, :, 0] * dz) / den
    v = (e1[None, :, 0] * dz - dx * e1[None, :, 2]) / den
    hit = (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0)
    y = a[None, :, 1] + u * e1[None, :, 1] + v * e2[None, :, 1]
    return [np.sort(y[r][hit[r]]) for r in range(len(xz))]


def _pad_section(
    vertices: np.ndarray,
    faces: np.ndarray,
    T_object_tcp: np.ndarray,
    pad_width: float,
    pad_length: float,
    n: int = 9,
) -> list[np.ndarray] | None:
    """Crossings of the object's surface with lines along the jaw axis through an ``n x n``
    grid of the pad rectangle (``|x| <= pad_width / 2``, ``|z| <= pad_length / 2``), one sorted
    array per line that meets the object; ``None`` when none does."""
    hx, hz = pad_width / 2.0, pad_length / 2.0
    gx, gz = np.meshgrid(np.linspace(-hx, hx, n) * 0.999, np.linspace(-hz, hz, n) * 0.999)
    lines = _jaw_lines(vertices, faces, T_object_tcp, np.stack([gx.ravel(), gz.ravel()], 1))
    lines = [ys for ys in lines if len(ys)]
    return lines or None


def _finger_penetration(vertices, faces, T_object_tcp, gripper, width: float, tol: float) -> float:
    """How deep (m) the fingers, at ``width``, reach into the object: sample points of each
    finger (its vertices and face centres, pulled ``tol`` towards the finger's centre) that lie
    inside the object (crossing parity along the jaw axis), as their depth below the surface."""
    deepest = 0.0
    poses = gripper.part_poses(width)
    for part, T in zip(gripper.parts, poses, strict=True):
        if part.finger_sign == 0:
            continue
        V = np.asarray(part.vertices, dtype=np.float64)
        pts = np.vstack([V, V[np.asarray(part.faces)].mean(axis=1)])
        c = V.mean(axis=0)
        d = c - pts
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        pts = pts + np.where(norm > tol, d / np.maximum(norm, 1e-12) * tol, d)
        pts = pts @ T[:3, :3].T + T[:3, 3]  # TCP frame
        for p, ys in zip(
            pts, _jaw_lines(vertices, faces, T_object_tcp, pts[:, [0, 2]]), strict=True
        ):
            above = ys[ys > p[1]]
            if len(above) % 2 == 1:
                below = ys[ys < p[1]]
                depth = min(above.min() - p[1], p[1] - below.max() if len(below) else np.inf)
                deepest = max(deepest, float(depth) + tol)
    return deepest


def _cross2(a: np.ndarray, b: np.ndarray) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def _point_in_hull(points: np.ndarray, p: np.ndarray, tol: float = 1e-6) -> tuple[bool, float]:
    """Whether 2-D point ``p`` lies in the convex hull of ``points`` ``(m, 2)``; the hull area."""
    pts = np.unique(np.round(points, 9), axis=0)
    if len(pts) < 3:
        return False, 0.0
    pts = pts[np.lexsort((pts[:, 1], pts[:, 0]))]

    def half(seq):
        h: list[np.ndarray] = []
        for q in seq:
            while len(h) >= 2 and _cross2(h[-1] - h[-2], q - h[-2]) <= 1e-15:
                h.pop()
            h.append(q)
        return h

    lower, upper = half(pts), half(pts[::-1])
    hull = np.array(lower[:-1] + upper[:-1])
    if len(hull) < 3:
        return False, 0.0
    e = np.roll(hull, -1, axis=0) - hull
    area = 0.5 * float(
        np.sum(hull[:, 0] * np.roll(hull[:, 1], -1) - np.roll(hull[:, 0], -1) * hull[:, 1])
    )
    cross = e[:, 0] * (p[1] - hull[:, 1]) - e[:, 1] * (p[0] - hull[:, 0])
    lengths = np.linalg.norm(e, axis=1)
    return bool(np.all(cross / np.maximum(lengths, 1e-15) >= -tol)), area


# --------------------------------------------------------------------------------------------
# replay of one action
# --------------------------------------------------------------------------------------------
@dataclass
class _KeyPose:
    kind: str
    q: np.ndarray
    width: float
    T_object: np.ndarray
    T_tcp: np.ndarray
    holding: bool


@dataclass
class _Collector:
    action: int
    name: str
    out: list[Violation] = field(default_factory=list)
    # dense hits: (segment, kind, detail key) -> list of (state, waypoint, t)
    runs: dict[tuple[str, str, str], list[tuple[int, int, float]]] = field(default_factory=dict)

    def add(self, segment: str, index: int, kind: str, detail: str) -> None:
        self.out.append(Violation(self.action, self.name, segment, int(index), kind, detail))

    def hit(self, segment: str, kind: str, key: str, state: int, waypoint: int, t: float) -> None:
        self.runs.setdefault((segment, kind, key), []).append((state, waypoint, t))

    def flush(self) -> None:
        """One violation per (segment, kind, bodies): where it starts, how many states."""
        for (segment, kind, key), hits in self.runs.items():
            _, w0, t0 = hits[0]
            _, w1, t1 = hits[-1]
            where = f"at waypoint {w0}" if t0 == 0.0 else f"{t0:.2f} of the way from waypoint {w0}"
            if len(hits) > 1:
                where += f"; {len(hits)} states up to waypoint {w1 + (t1 > 0.0)}"
            self.add(segment, w0, kind, f"{key} ({where})")
        self.runs.clear()


def _parse_keyposes(action: PlanAction, n_arm: int, where: str = "") -> list[_KeyPose]:
    out = []
    for k, kp in enumerate(action.keyposes):
        if len(kp.q) != n_arm:
            raise _FormatError(
                f"{where}keyposes[{k}].q: expected {n_arm} joint values (the robot's arm), "
                f"got {len(kp.q)}"
            )
        out.append(
            _KeyPose(
                kp.kind,
                np.array(kp.q, dtype=np.float64),
                kp.gripper_width,
                _pose(kp.object_pose),
                _pose(kp.tcp_pose),
                kp.holding,
            )
        )
    return out


def _parse_grasps(action: PlanAction) -> list[tuple[np.ndarray, float]]:
    return [(_pose(g.grasp), g.width) for g in action.grasps]


@dataclass
class _Waypoints:
    Q: np.ndarray  # (K, n)
    W: np.ndarray  # (K,)
    H: np.ndarray  # (K,) bool
    transfer: np.ndarray  # (K,) int
    keypose: np.ndarray  # (K,) int
    labels: list[str]  # (K - 1,) segment label of every interval
    kp_waypoint: np.ndarray  # (n_keyposes,) waypoint index of every key pose


def _transfer_runs(holding: Sequence[bool]) -> np.ndarray:
    """Transfer index of every holding entry (consecutive holding runs), -1 elsewhere."""
    out = np.full(len(holding), -1, dtype=np.int64)
    t = -1
    prev = False
    for i, h in enumerate(holding):
        if h and not prev:
            t += 1
        if h:
            out[i] = t
        prev = bool(h)
    return out


def _coarse(keys: list[_KeyPose]) -> _Waypoints:
    H = np.array([k.holding for k in keys])
    n = len(keys)
    return _Waypoints(
        np.array([k.q for k in keys]),
        np.array([k.width for k in keys]),
        H,
        _transfer_runs(H),
        np.arange(n),
        [f"{i}->{i + 1} coarse" for i in range(n - 1)],
        np.arange(n),
    )


def _trajectory(
    traj: PlanTrajectory, keys: list[_KeyPose], n_arm: int, where: str = ""
) -> _Waypoints:
    Q = np.array(traj.q, dtype=np.float64)
    K = len(Q)
    if Q.shape[1] != n_arm:
        raise _FormatError(
            f"{where}trajectory.q: expected {n_arm} joint values per waypoint (the robot's "
            f"arm), got {Q.shape[1]}"
        )
    W = np.array(traj.gripper_width, dtype=np.float64)
    H = np.array(traj.holding, dtype=bool)
    T = np.array(traj.transfer, dtype=np.int64)
    P = np.array(traj.keypose, dtype=np.int64)
    labels = [f"waypoint {i}->{i + 1}" for i in range(K - 1)]
    for k, s in enumerate(traj.segments):
        what = f"{where}trajectory.segments[{k}]"
        a, b = s.start, s.end
        if not 0 <= a <= b < K:
            raise _FormatError(f"{what}: waypoints {a}..{b} outside 0..{K - 1}")
        label = f"{s.from_}->{s.to} {s.kind}"
        for i in range(a, b):
            labels[i] = label
    kp_w = np.full(len(keys), -1, dtype=np.int64)
    for i, k in enumerate(P):
        if k >= 0:
            if k >= len(keys):
                raise _FormatError(
                    f"{where}trajectory.keypose[{i}] = {k}: only {len(keys)} key poses"
                )
            if kp_w[k] < 0:
                kp_w[k] = i
    missing = np.flatnonzero(kp_w < 0)
    if len(missing):
        raise _FormatError(f"trajectory: no waypoint for key pose(s) {missing.tolist()}")
    return _Waypoints(Q, W, H, T, P, labels, kp_w)


def _replay_steps(wp: _Waypoints, resolution: float) -> np.ndarray:
    """``(K - 1,)`` float: the number of replay steps of every waypoint interval."""
    dq = np.max(np.abs(np.diff(wp.Q, axis=0)), axis=1)
    dw = np.abs(np.diff(wp.W))
    return np.maximum(1.0, np.maximum(np.ceil(dq / resolution), np.ceil(dw / JAW_RESOLUTION)))


def check_replay_size(wp: _Waypoints, resolution: float, what: str = "the plan") -> int:
    """The number of states replaying ``wp`` at ``resolution`` (rad) takes.

    Raises:
        InputError: more than :data:`MAX_REPLAY_STATES`.
    """
    n = int(_replay_steps(wp, resolution).sum()) + 1
    if n > MAX_REPLAY_STATES:
        raise InputError(
            f"resolution {resolution:g} rad gives {n:,} replay states for {what}, above the "
            f"maximum of {MAX_REPLAY_STATES:,}; use a coarser resolution"
        )
    return n


def _densify(wp: _Waypoints, resolution: float) -> tuple[np.ndarray, ...]:
    """Dense states: ``(Q (s, n), W (s,), interval (s,), t (s,), holding (s,))``."""
    n = _replay_steps(wp, resolution).astype(np.int64)
    interval = np.repeat(np.arange(len(n)), n)
    start = np.repeat(np.cumsum(n) - n, n)
    t = (np.arange(len(interval)) - start) / n[interval]
    interval = np.append(interval, len(n) - 1)
    t = np.append(t, 1.0)
    a, b = wp.Q[interval], wp.Q[interval + 1]
    Q = a + t[:, None] * (b - a)
    W = wp.W[interval] + t * (wp.W[interval + 1] - wp.W[interval])
    Hi, Hj = wp.H[interval], wp.H[interval + 1]
    holding = np.where(t == 0.0, Hi, np.where(t == 1.0, Hj, Hi & Hj))
    return Q, W, interval, t, holding


def _keypose_configuration(robot: ReplayRobot, kp: _KeyPose) -> np.ndarray:
    """The pinocchio configuration ``(nq,)`` of a key pose (arm and jaw)."""
    return robot.full_configurations(kp.q[None], np.array([kp.width]))[0]


class _Replayer:
    def __init__(self, scene: _Scene, resolution: float, pos_tol: float, rot_tol: float) -> None:
        self.scene = scene
        self.resolution = resolution
        self.pos_tol = pos_tol
        self.rot_tol = rot_tol
        self.n_states = 0

    # --- key poses ----------------------------------------------------------------------------
    def check_keyposes(self, c: _Collector, keys, grasps, obj: str) -> None:
        sc = self.scene
        robot = sc.robot
        Qf = robot.full_configurations(
            np.array([k.q for k in keys]), np.array([k.width for k in keys])
        )
        runs = _transfer_runs([k.holding for k in keys])
        n_transfers = int(runs.max()) + 1 if np.any(runs >= 0) else 0
        if n_transfers != len(grasps):
            raise _FormatError(
                f"{n_transfers} transfer(s) (holding runs of key poses) but {len(grasps)} grasp(s)"
            )
        e_p, e_r = _pose_error(keys[0].T_object, sc.T_rest[obj])
        if e_p > self.pos_tol or e_r > self.rot_tol:
            c.add(
                "start",
                0,
                "start",
                f"{obj}: first key pose has the object {1000 * e_p:.1f} mm / {e_r:.3f} rad from "
                "its current pose",
            )
        for k, kp in enumerate(keys):
            seg = f"keypose {k} ({kp.kind})"
            T_fk = sc.tcp_pose(Qf[k])
            e_p, e_r = _pose_error(T_fk, kp.T_tcp)
            if e_p > self.pos_tol or e_r > self.rot_tol:
                c.add(
                    seg,
                    k,
                    "keypose",
                    f"tcp_pose is {1000 * e_p:.1f} mm / {e_r:.3f} rad from FK(q)",
                )
            if kp.holding:
                T_ot, w = grasps[runs[k]]
                e_p, e_r = _pose_error(kp.T_tcp @ invert(T_ot), kp.T_object)
                if e_p > self.pos_tol or e_r > self.rot_tol:
                    c.add(
                        seg,
                        k,
                        "keypose",
                        f"object_pose is {1000 * e_p:.1f} mm / {e_r:.3f} rad from tcp_pose @ "
                        f"grasp {runs[k]}",
                    )
                if abs(kp.width - w) > WIDTH_CONSTANT_TOL:
                    c.add(
                        seg,
                        k,
                        "grasp-width",
                        f"gripper_width {1000 * kp.width:.1f} mm differs from grasp {runs[k]}'s "
                        f"width {1000 * w:.1f} mm",
                    )
        for k in range(len(keys) - 1):
            a, b = keys[k], keys[k + 1]
            seg = f"{k}->{k + 1} keyposes"
            if a.holding and b.holding:
                e_p, e_r = _pose_error(invert(a.T_tcp) @ a.T_object, invert(b.T_tcp) @ b.T_object)
                what = "moves in the hand"
            else:
                e_p, e_r = _pose_error(a.T_object, b.T_object)
                what = "jumps while not held"
            if e_p > self.pos_tol or e_r > self.rot_tol:
                c.add(
                    seg,
                    k + 1,
                    "object-teleport",
                    f"{obj} {what}: {1000 * e_p:.1f} mm / {e_r:.3f} rad",
                )

    def check_waypoints(self, c: _Collector, wp: _Waypoints, keys, grasps) -> None:
        robot = self.scene.robot
        for k, i in enumerate(wp.kp_waypoint):
            dq = float(np.max(np.abs(wp.Q[i] - keys[k].q)))
            if dq > Q_MATCH_TOL:
                c.add(
                    f"keypose {k} ({keys[k].kind})",
                    int(i),
                    "keypose",
                    f"trajectory waypoint {i} is {dq:.2e} rad from the key pose's q",
                )
            if bool(wp.H[i]) != keys[k].holding:
                c.add(
                    f"keypose {k} ({keys[k].kind})",
                    int(i),
                    "keypose",
                    f"trajectory waypoint {i} holding={bool(wp.H[i])} but the key pose says "
                    f"{keys[k].holding}",
                )
        runs = _transfer_runs(wp.H)
        bad = np.flatnonzero(wp.H & (wp.transfer != runs))
        if len(bad):
            raise _FormatError(
                f"trajectory.transfer: waypoint {int(bad[0])} holds transfer "
                f"{int(wp.transfer[bad[0]])}, "
                f"expected {int(runs[bad[0]])} (one transfer per holding run)"
            )
        if np.any(runs >= len(grasps)):
            raise _FormatError("trajectory: more holding runs than grasps")
        # joint limits at the waypoints (the box of limits is convex: segments stay inside)
        lo, hi = robot.q_lower - 1e-9, robot.q_upper + 1e-9
        for i, j in zip(*np.nonzero((wp.Q < lo) | (wp.Q > hi)), strict=True):
            seg = wp.labels[min(i, len(wp.labels) - 1)]
            c.hit(
                seg,
                "joint-limit",
                f"{robot.joint_names[j]} = {wp.Q[i, j]:.4f} outside [{robot.q_lower[j]:.4f}, "
                f"{robot.q_upper[j]:.4f}]",
                int(i),
                int(i),
                0.0,
            )
        wlo, whi = robot.width_limits
        for i in np.flatnonzero((wp.W < wlo - 1e-6) | (wp.W > whi + 1e-6)):
            seg = wp.labels[min(i, len(wp.labels) - 1)]
            c.hit(
                seg,
                "joint-limit",
                f"jaw width {1000 * wp.W[i]:.1f} mm outside "
                f"[{1000 * wlo:.1f}, {1000 * whi:.1f}] mm",
                int(i),
                int(i),
                0.0,
            )
        for i in np.flatnonzero(wp.H):
            w = grasps[runs[i]][1]
            if abs(wp.W[i] - w) > WIDTH_CONSTANT_TOL:
                c.hit(
                    wp.labels[min(i, len(wp.labels) - 1)],
                    "grasp-width",
                    f"jaw width {1000 * wp.W[i]:.1f} mm while holding with grasp width "
                    f"{1000 * w:.1f} mm",
                    int(i),
                    int(i),
                    0.0,
                )

    # --- dense replay -------------------------------------------------------------------------
    def replay(self, c: _Collector, wp: _Waypoints, keys, grasps, obj: str) -> None:
        import pinocchio as pin

        sc = self.scene
        robot = sc.robot
        model, data, gm, gd = sc.model, sc.data, sc.gm, sc.gd
        Q, W, interval, tpar, holding = _densify(wp, self.resolution)
        Qf = robot.full_configurations(Q, W)
        S = len(Q)
        self.n_states += S
        runs = _transfer_runs(wp.H)
        # grasp / place key poses near every interval: (kp index, TCP position)
        windows: dict[int, list[int]] = {}
        kp_tcp = {}
        kp_w = wp.kp_waypoint
        for k, kp in enumerate(keys):
            if kp.kind not in ("grasp", "place"):
                continue
            kp_tcp[k] = sc.tcp_pose(_keypose_configuration(robot, kp))[:3, 3]
            lo = int(kp_w[k - 1]) if k > 0 else 0
            hi = int(kp_w[k + 1]) if k + 1 < len(keys) else len(wp.Q) - 1
            for i in range(lo, max(hi, lo + 1)):
                windows.setdefault(i, []).append(k)
        supports: dict[int, frozenset[int]] = {}
        T_tcp_object = None
        T_world_object = None
        was_holding = False
        last_hold_wp = -1
        tcp_id = robot.tcp_frame_id
        T_wb = sc.T_world_base
        kinds = sc.pair_kind
        names = sc.names
        pairs = sc.pairs
        for s in range(S):
            i = int(interval[s])
            t = float(tpar[s])
            wpi = i if t < 1.0 else i + 1
            seg = wp.labels[i]
            hold = bool(holding[s])
            pin.forwardKinematics(model, data, Qf[s])
            M = pin.updateFramePlacement(model, data, tcp_id)
            T_tcp = T_wb @ np.asarray(M.homogeneous)
            if hold and not was_holding:  # the hand closes on the object
                T_tcp_object = invert(T_tcp) @ sc.T_rest[obj]
                sc.set_hand(obj, T_tcp_object)
                self._check_grasp(c, wp, keys, grasps, obj, wpi, runs, T_tcp_object)
            elif was_holding and not hold:  # the hand lets go
                sc.set_rest(obj, T_world_object)
                self._check_release(c, keys, wp, obj, last_hold_wp, seg)
            if hold:
                T_world_object = T_tcp @ T_tcp_object
                last_hold_wp = wpi
            was_holding = hold
            window_kp = None
            for k in windows.get(i, ()):
                if np.linalg.norm(T_tcp[:3, 3] - kp_tcp[k]) <= CONTACT_WINDOW:
                    window_kp = k
                    break
            sup: frozenset[int] = frozenset()
            if hold and window_kp is not None:
                if window_kp not in supports:
                    q_k = _keypose_configuration(robot, keys[window_kp])
                    T_o = sc.tcp_pose(q_k) @ T_tcp_object
                    supports[window_kp] = frozenset(
                        sc.geom_index_of_body(b)
                        for b in sc.resting_contacts(obj, T_o, -SUPPORT_TOL)
                    )
                sup = supports[window_kp]
            m = sc.mask(obj if hold else None, obj if window_kp is not None else None, sup)
            sc.apply(m)
            pin.updateGeometryPlacements(model, data, gm, gd)
            if not pin.computeCollisions(gm, gd, False):
                continue
            seen = set()
            for k in np.flatnonzero(m):
                if not gd.collisionResults[int(k)].isCollision():
                    continue
                a, b = pairs[k]
                key = f"{names[a]} vs {names[b]}"
                if key in seen:
                    continue
                seen.add(key)
                c.hit(seg, kinds[k], key, s, i, t)
        if was_holding:
            sc.set_rest(obj, T_world_object)
            self._check_release(c, keys, wp, obj, last_hold_wp, wp.labels[-1])

    def _check_grasp(self, c, wp, keys, grasps, obj, i, runs, T_tcp_object) -> None:
        sc = self.scene
        t = int(runs[i])
        T_ot_plan, w_plan = grasps[t]
        kp = int(wp.keypose[i])
        seg = (
            f"keypose {kp} ({keys[kp].kind})" if kp >= 0 else wp.labels[min(i, len(wp.labels) - 1)]
        )
        T_object_tcp = invert(T_tcp_object)
        e_p, e_r = _pose_error(T_object_tcp, T_ot_plan)
        if e_p > self.pos_tol or e_r > self.rot_tol:
            c.add(
                seg,
                i,
                "keypose",
                f"the hand closes {1000 * e_p:.1f} mm / {e_r:.3f} rad away from grasp {t} on {obj}",
            )
        g = sc.robot.gripper
        w = float(wp.W[i])
        o = sc.objects[obj]
        lines = _pad_section(o.vertices, o.faces, T_object_tcp, g.pad_width, g.finger_length)
        if lines is None:
            c.add(seg, i, "grasp-width", f"no part of {obj} lies between the finger pads")
            return
        # penetration: points of the real finger geometry inside the object
        tol = FINGER_PENETRATION_TOL
        pen = _finger_penetration(o.vertices, o.faces, T_object_tcp, g, w, tol)
        if pen > 0.0:
            c.add(
                seg,
                i,
                "grasp-width",
                f"fingers penetrate {obj} by {1000 * pen:.1f} mm (jaw width {1000 * w:.1f} mm)",
            )
            return
        # contact: the surface between the pads reaches both pads
        between = np.concatenate([ys[np.abs(ys) <= w / 2.0 + tol] for ys in lines])
        if len(between) == 0:
            c.add(seg, i, "grasp-width", f"no part of {obj} lies between the finger pads")
            return
        y0, y1 = float(between.min()), float(between.max())
        extent = y1 - y0
        if extent < w - WIDTH_MATCH_TOL:
            c.add(
                seg,
                i,
                "grasp-width",
                f"{obj} spans {1000 * extent:.1f} mm between the pads but the jaw width is "
                f"{1000 * w:.1f} mm (the pads do not touch it)",
            )
        elif min(y0 + w / 2.0, w / 2.0 - y1) > WIDTH_MATCH_TOL:
            c.add(seg, i, "grasp-width", f"{obj} touches neither pad (jaw width {1000 * w:.1f} mm)")

    def _check_release(self, c, keys, wp, obj, i, seg) -> None:
        sc = self.scene
        T = sc.T_rest[obj]
        kp = int(wp.keypose[i]) if i >= 0 else -1
        where = f"keypose {kp} ({keys[kp].kind})" if kp >= 0 else seg
        for b in sc.resting_contacts(obj, T, RESTING_DEPTH):
            c.add(
                where,
                i,
                "object-collision",
                f"{obj} vs {b} (released, sinks more than {1000 * RESTING_DEPTH:.1f} mm)",
            )
        o = sc.objects[obj]
        if o.T_goal is not None:
            e_p, e_r = _pose_error(T, o.T_goal)
            if e_p <= self.pos_tol and e_r <= self.rot_tol:
                return
        problem = _instability(sc, obj, T)
        if problem:
            c.add(where, i, "unstable-release", f"{obj}: {problem}")


def _instability(sc: _Scene, obj: str, T: np.ndarray) -> str:
    """Why object ``obj`` at ``T`` does not rest stably ('' when it does)."""
    o = sc.objects[obj]
    V = o.vertices @ T[:3, :3].T + T[:3, 3]
    com = T[:3, :3] @ o.com + T[:3, 3]
    zmin = float(V[:, 2].min())
    on_table = sc.table_z is not None and abs(zmin - sc.table_z) <= SUPPORT_TOL
    if not on_table:
        below = sc.resting_contacts(obj, T, -SUPPORT_TOL)
        if not below:
            h = zmin - (sc.table_z if sc.table_z is not None else 0.0)
            return (
                f"released with its lowest point {1000 * h:.1f} mm above the table "
                "and nothing under it"
            )
    low = V[V[:, 2] <= zmin + SUPPORT_TOL, :2]
    inside, area = _point_in_hull(low, com[:2])
    if area <= 1e-8:
        return "rests on an edge or a point (no support polygon)"
    if not inside:
        return "centre of mass outside its support polygon"
    return ""


# --------------------------------------------------------------------------------------------
# entry point
# --------------------------------------------------------------------------------------------
def validate_plan(
    plan: dict,
    resolution: float = 0.005,
    pos_tol: float = 1e-3,
    rot_tol: float = 1e-2,
    *,
    robot: ReplayRobot | None = None,
    base_dir: str | Path | None = None,
) -> ValidationReport:
    """Replay a plan independently of the planners and list everything wrong with it.

    Args:
        plan: a plan as read from JSON (see :mod:`tamp.plan_io` and :mod:`tamp.formats`).
        resolution: largest joint step, radians, between two collision-checked states
            (positive, finite; an action needing more than :data:`MAX_REPLAY_STATES` states
            at this resolution is an input error).
        pos_tol, rot_tol: pose tolerances (m, rad) for key poses, grasps, starts and goals.
        robot: a prebuilt :class:`ReplayRobot` for this plan's robot (rebuilt when it does not
            match the plan's robot block).
        base_dir: the folder file references of the plan are relative to (the plan file's
            folder; default: the current folder).

    Returns:
        The :class:`ValidationReport`; see the module docstring for the contact rules.

    Raises:
        InputError: a resolution that is not a positive finite number, or one that gives more
            than :data:`MAX_REPLAY_STATES` states.
    """
    if not isinstance(resolution, int | float) or not (
        math.isfinite(resolution) and resolution > 0
    ):
        raise InputError(
            f"resolution must be a positive finite number of radians, got {resolution}"
        )
    t0 = time.perf_counter()
    violations: list[Violation] = []

    def report(n_states: int, motion: bool, coarse: Sequence[int]) -> ValidationReport:
        order = {k: i for i, k in enumerate(VIOLATION_KINDS)}
        vs = sorted(violations, key=lambda v: (v.action, order.get(v.kind, 99), v.index))
        return ValidationReport(
            not vs, tuple(vs), n_states, motion, tuple(coarse), time.perf_counter() - t0
        )

    def fail(msg: str, action: int = -1, name: str = "plan") -> ValidationReport:
        violations.append(Violation(action, name, "plan", 0, "format", msg))
        return report(0, False, ())

    if not isinstance(plan, dict):
        return fail("the plan is not a JSON object")
    try:
        check_plan_version(plan)
        header = parse_plan_header(plan)
    except InputError as exc:
        return fail(str(exc).removeprefix("plan: "))
    try:
        spec = header.robot
        T_world_base = _pose(spec.base_pose)
        if robot is None or not robot.matches(spec, base_dir):
            robot = ReplayRobot(spec, base_dir)
        scene = _Scene(robot, T_world_base, header.world, header.objects, base_dir)
        actions = header.actions
    except _FormatError as exc:
        return fail(str(exc))

    replayer = _Replayer(scene, resolution, pos_tol, rot_tol)
    start = _Collector(-1, "plan")
    for name in scene.objects:
        for b in scene.resting_contacts(name, scene.T_rest[name], RESTING_DEPTH):
            if b in scene.objects and b < name:
                continue  # each pair once
            start.add(
                "start",
                0,
                "object-collision",
                f"{name} vs {b} (at the start, sinks more than {1000 * RESTING_DEPTH:.1f} mm)",
            )
    violations += start.out
    coarse: list[int] = []
    unknown: set[str] = set()  # objects whose pose is unknown after an unreadable action
    moved: set[str] = set()  # objects an action moves (they must reach their goals)
    q_prev = None
    for a, raw in enumerate(actions):
        name = str(raw.get("name", f"action {a}")) if isinstance(raw, dict) else f"action {a}"
        c = _Collector(a, name)
        obj = raw.get("object") if isinstance(raw, dict) else None
        obj = obj if isinstance(obj, str) else None
        where = f"actions[{a}]."
        try:
            try:
                action = parse_plan_action(raw, a)
            except InputError as exc:
                raise _FormatError(str(exc).removeprefix("plan: ")) from None
            obj = action.object
            if obj not in scene.objects:
                raise _FormatError(
                    f"{where}object: {obj!r} is not among the plan's objects "
                    f"({', '.join(scene.objects) or 'none'})"
                )
            moved.add(obj)
            keys = _parse_keyposes(action, robot.n_arm, where)
            grasps = _parse_grasps(action)
            replayer.check_keyposes(c, keys, grasps, obj)
            if action.trajectory is None:
                coarse.append(a)
                wp = _coarse(keys)
            else:
                wp = _trajectory(action.trajectory, keys, robot.n_arm, where)
            check_replay_size(wp, resolution, f"action {a} ({name})")
            if q_prev is not None:
                dq = float(np.max(np.abs(wp.Q[0] - q_prev)))
                if dq > Q_MATCH_TOL:
                    c.add(
                        "start",
                        0,
                        "start",
                        f"the robot starts {dq:.3g} rad away from where the previous action ended",
                    )
            q_prev = wp.Q[-1]
            replayer.check_waypoints(c, wp, keys, grasps)
            replayer.replay(c, wp, keys, grasps, obj)
        except _FormatError as exc:
            c.add("plan", 0, "format", str(exc))
            unknown.add(obj if obj is not None else "")
            if obj is None or obj not in scene.objects:
                unknown.update(scene.objects)
        c.flush()
        violations += c.out

    for name, o in scene.objects.items():
        # objects no action moves stay at their starts: only moved objects need their goals
        if o.T_goal is None or name in unknown or name not in moved:
            continue
        e_p, e_r = _pose_error(scene.T_rest[name], o.T_goal)
        if e_p > pos_tol or e_r > rot_tol:
            violations.append(
                Violation(
                    -1,
                    "plan",
                    "end",
                    len(actions),
                    "goal",
                    f"{name} ends {1000 * e_p:.1f} mm / {e_r:.3f} rad from its goal pose",
                )
            )
    return report(replayer.n_states, not coarse, coarse)
