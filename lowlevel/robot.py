"""A serial robot arm loaded from a URDF with pinocchio, with batched numpy kinematics.

The :class:`Robot` wraps a pinocchio model of the whole URDF tree and splits its joints in two:

* the **arm joints** (``arm_joint_names``): the planning configuration ``q`` of shape
  ``(n_arm,)``; by default every movable joint on the chain from the root to the TCP frame;
* the **jaw joints**: every other prismatic joint (the Panda's two finger joints). They are
  driven by one jaw width ``w`` (metres): each jaw joint is set to ``w / 2`` clipped to its
  limits, so that the finger pads sit ``w`` apart. Other non-arm joints stay at their neutral
  value.

A tool mounted on a flange frame (e.g. a parallel gripper on the UR5's ``tool0``) is given as
generic geometry, a :class:`Tool`; the low-level tier does not know it is a gripper. Its TCP is
added as an operational frame. A tool part may slide with the jaw width (``ToolPart.jaw_sign``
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
"""

from __future__ import annotations

import importlib.metadata
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError
from lowlevel.kinematics import TreeKinematics, se3_to_matrix

__all__ = [
    "DEFAULT_FINGER_SPEED",
    "Robot",
    "Tool",
    "ToolPart",
    "TreeKinematics",
    "jacobian_soa",
    "example_robot_data_dir",
    "parse_srdf",
]


# --------------------------------------------------------------------------------------------
# data files
# --------------------------------------------------------------------------------------------
def example_robot_data_dir() -> Path:
    """The installed ``example-robot-data`` share folder (holding ``robots/``).

    Located from the installed distribution's metadata, with the pinocchio package location as
    a fallback (both ship inside the same ``cmeel.prefix``).
    """
    candidates: list[Path] = []
    try:
        dist = importlib.metadata.distribution("example-robot-data")
        candidates.append(Path(dist.locate_file("cmeel.prefix/share/example-robot-data")))
    except importlib.metadata.PackageNotFoundError:
        pass
    try:
        import pinocchio

        prefix = Path(pinocchio.__file__).resolve().parents[4]  # .../cmeel.prefix
        candidates.append(prefix / "share" / "example-robot-data")
    except (ImportError, IndexError):
        pass
    for path in candidates:
        if (path / "robots").is_dir():
            return path.resolve()
    raise InputError(
        "the example-robot-data package is not installed (pip install example-robot-data)"
    )


def parse_srdf(srdf_path: str | Path) -> tuple[set[frozenset[str]], dict[str, dict[str, float]]]:
    """Disabled collision pairs and named joint states of an SRDF file.

    Returns ``(disabled, states)``: ``disabled`` is a set of ``frozenset({link_a, link_b})``;
    ``states`` maps a group_state name to ``{joint name: value}``.
    """
    path = Path(srdf_path)
    if not path.is_file():
        raise InputError(f"SRDF file not found: {path}")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"SRDF file {path} is not valid XML: {exc}") from None
    disabled = {
        frozenset((e.get("link1", ""), e.get("link2", ""))) for e in root.iter("disable_collisions")
    }
    states: dict[str, dict[str, float]] = {}
    for gs in root.iter("group_state"):
        states[gs.get("name", "")] = {
            j.get("name", ""): float(j.get("value", "0")) for j in gs.iter("joint")
        }
    return disabled, states


# --------------------------------------------------------------------------------------------
# tool geometry
# --------------------------------------------------------------------------------------------
#: Default finger speed of a tool gripper, m/s per finger (the jaw width changes twice as
#: fast): the Robotiq 2F-85 closes its 85 mm stroke at 20 to 150 mm/s, i.e. at most 75 mm/s
#: per finger. URDF jaw joints (the Panda's: 0.2 m/s) carry their own limit.
DEFAULT_FINGER_SPEED = 0.075


@dataclass(frozen=True)
class ToolPart:
    """One rigid part of a tool: a triangle mesh posed in the flange frame.

    Attributes:
        name: unique part name (reported in collisions).
        vertices: ``(n, 3)`` float, metres, in the part frame.
        faces: ``(m, 3)`` int.
        T_flange_part: ``(4, 4)`` float, the part frame in the flange frame at jaw width 0.
        jaw_sign: ``0`` for a part rigid with the flange; ``+1`` / ``-1`` for a part that
            translates by ``jaw_sign * width / 2`` (metres) along the tool's ``jaw_axis``.
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    T_flange_part: np.ndarray
    jaw_sign: int = 0

    def __post_init__(self) -> None:
        if self.jaw_sign not in (-1, 0, 1):
            raise InputError(f"tool part {self.name!r}: jaw_sign must be -1, 0 or +1")
        v = np.array(self.vertices, dtype=np.float64)
        f = np.array(self.faces, dtype=np.int64)
        T = np.array(self.T_flange_part, dtype=np.float64)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 4:
            raise InputError(f"tool part {self.name!r}: vertices must be (n>=4, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            raise InputError(f"tool part {self.name!r}: faces must be (m, 3), got {f.shape}")
        if T.shape != (4, 4):
            raise InputError(f"tool part {self.name!r}: T_flange_part must be 4x4")
        for a in (v, f, T):
            a.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)
        object.__setattr__(self, "T_flange_part", T)


@dataclass(frozen=True)
class Tool:
    """A rigid tool on a flange frame: collision parts plus the TCP pose.

    Attributes:
        parts: the collision parts.
        T_flange_tcp: ``(4, 4)`` float, the TCP in the flange frame.
        flange_frame: name of the URDF frame the tool is mounted on.
        jaw_axis: ``(3,)`` unit direction in the flange frame along which parts with
            ``jaw_sign != 0`` slide; default: the TCP's ``y`` axis (the project's jaw axis).
        width_limits: ``(min, max)`` jaw width, metres, when the tool has sliding parts and
            the URDF has no jaw joints; widths are clipped to it.
        finger_speed: m/s, the largest speed of one sliding part (a finger) along the jaw
            axis, i.e. half the jaw width's rate; default :data:`DEFAULT_FINGER_SPEED`.
    """

    parts: tuple[ToolPart, ...]
    T_flange_tcp: np.ndarray
    flange_frame: str = "tool0"
    jaw_axis: np.ndarray | None = None
    width_limits: tuple[float, float] = (0.0, 0.0)
    finger_speed: float = DEFAULT_FINGER_SPEED

    def __post_init__(self) -> None:
        parts = tuple(p if isinstance(p, ToolPart) else ToolPart(*p) for p in self.parts)
        T = np.array(self.T_flange_tcp, dtype=np.float64)
        if T.shape != (4, 4):
            raise InputError("tool T_flange_tcp must be a 4x4 matrix")
        T.setflags(write=False)
        axis = T[:3, 1] if self.jaw_axis is None else np.array(self.jaw_axis, dtype=np.float64)
        if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
            raise InputError("tool jaw_axis must be a non-zero 3-vector")
        axis = axis / np.linalg.norm(axis)
        axis.setflags(write=False)
        lo, hi = (float(x) for x in self.width_limits)
        if not (np.isfinite(lo) and np.isfinite(hi) and 0.0 <= lo <= hi):
            raise InputError(f"tool width_limits must be 0 <= min <= max, got {(lo, hi)}")
        object.__setattr__(self, "jaw_axis", axis)
        object.__setattr__(self, "width_limits", (lo, hi))
        fs = float(self.finger_speed)
        if not np.isfinite(fs) or fs <= 0.0:
            raise InputError(f"tool finger_speed must be a positive speed, got {self.finger_speed}")
        object.__setattr__(self, "finger_speed", fs)
        names = [p.name for p in parts]
        if len(set(names)) != len(names):
            raise InputError(f"tool part names must be unique, got {names}")
        object.__setattr__(self, "parts", parts)
        object.__setattr__(self, "T_flange_tcp", T)


# --------------------------------------------------------------------------------------------
# the robot
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _CollisionGeom:
    """One collision geometry of the robot, posed in pinocchio's frame of its joint."""

    link: str
    joint_id: int
    M_joint_geom: np.ndarray  # (4, 4) the geometry frame in its joint's frame (oMi)
    kind: str  # "mesh", "box", "sphere", "cylinder", "capsule"
    params: tuple = field(default=())  # box half sides / radius, half length
    vertices: np.ndarray | None = None  # convex-hull vertices for meshes (geometry frame)
    faces: np.ndarray | None = None
    # tool parts sliding with the jaw: the translation per metre of half width, in the joint
    # frame; zero for rigid geometries
    jaw_dir: np.ndarray = field(default_factory=lambda: np.zeros(3))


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
        velocity_limits: ``(n_arm,)`` float (rad/s or m/s) from the URDF.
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
        model,
        urdf_path: Path,
        srdf_path: Path | None,
        tcp_frame: str,
        arm_joint_ids: Sequence[int],
        q_home: np.ndarray,
        T_world_base: np.ndarray,
        tool: Tool | None,
        collision_geoms: Sequence[_CollisionGeom],
        disabled_pairs: set[frozenset[str]],
        touch_links: Sequence[str],
        link_parents: dict[str, str | None],
        static_links: Sequence[str],
    ) -> None:
        import pinocchio as pin

        self.name = name
        self.model = model
        self.urdf_path = Path(urdf_path)
        self.srdf_path = None if srdf_path is None else Path(srdf_path)
        self.tcp_frame = tcp_frame
        self._tcp_frame_id = model.getFrameId(tcp_frame)
        self._arm_ids = tuple(int(j) for j in arm_joint_ids)
        self.arm_joint_names = tuple(model.names[j] for j in self._arm_ids)
        self._arm_idx_q = np.array([model.joints[j].idx_q for j in self._arm_ids], dtype=np.int64)
        self.q_lower = np.array(model.lowerPositionLimit[self._arm_idx_q], dtype=np.float64)
        self.q_upper = np.array(model.upperPositionLimit[self._arm_idx_q], dtype=np.float64)
        self.velocity_limits = np.array(model.velocityLimit[self._arm_idx_q], dtype=np.float64)
        self.q_home = np.array(q_home, dtype=np.float64)
        self.tool = tool
        self.collision_geoms = tuple(collision_geoms)
        self.disabled_pairs = frozenset(disabled_pairs)
        self.touch_links = tuple(touch_links)
        self.link_parents = dict(link_parents)
        self.static_links = tuple(static_links)
        for a in (self.q_lower, self.q_upper, self.velocity_limits, self.q_home):
            a.setflags(write=False)

        # jaw joints: movable, prismatic, not in the arm
        self._q_neutral = np.array(pin.neutral(model), dtype=np.float64)
        jaw: list[int] = []
        for j in range(1, model.njoints):
            if j in self._arm_ids:
                continue
            S = np.array(model.joints[j].createData().S, dtype=np.float64).reshape(-1)
            if model.joints[j].nq == 1 and S.size == 6 and np.linalg.norm(S[:3]) > 0.5:
                jaw.append(j)
        self._jaw_ids = tuple(jaw)
        self.jaw_joint_names = tuple(model.names[j] for j in jaw)
        if jaw:
            iq = [model.joints[j].idx_q for j in jaw]
            lo = float(np.max(model.lowerPositionLimit[iq]))
            hi = float(np.min(model.upperPositionLimit[iq]))
            self.width_limits = (2.0 * lo, 2.0 * hi)
        elif tool is not None and any(p.jaw_sign for p in tool.parts):
            self.width_limits = tuple(tool.width_limits)
        else:
            self.width_limits = (0.0, 0.0)
        if jaw:
            iv = [model.joints[j].idx_v for j in jaw]
            limit = float(np.min(model.velocityLimit[iv]))
            self.finger_speed: float | None = (
                limit if np.isfinite(limit) and limit > 0.0 else DEFAULT_FINGER_SPEED
            )
        elif tool is not None and any(p.jaw_sign for p in tool.parts):
            self.finger_speed = float(tool.finger_speed)
        else:
            self.finger_speed = None
        self._jaw_dir = np.array([g.jaw_dir for g in self.collision_geoms]).reshape(-1, 3)
        self._has_sliding = bool(np.any(self._jaw_dir))

        # kinematics: the TCP chain (IK, batch axis last) and the whole tree (collision)
        chain: list[int] = []
        j = int(model.frames[self._tcp_frame_id].parentJoint)
        while j != 0:
            chain.append(j)
            j = int(model.parents[j])
        chain.reverse()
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
        # per chain joint: arm column (or -1 = fixed at neutral)
        self._chain_arm_col = np.array(
            [self._arm_ids.index(j) if j in self._arm_ids else -1 for j in chain], dtype=np.int64
        )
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
        # model configurations: arm and jaw joints' idx_q (a slice when contiguous)
        jaw_idx_q = np.array([model.joints[j].idx_q for j in self._jaw_ids], dtype=np.int64)
        self._jaw_q_slice = _as_slice(jaw_idx_q) if len(jaw_idx_q) else None
        self._arm_q_slice = _as_slice(self._arm_idx_q)
        self._q_neutral_row = self._q_neutral[None].copy()
        self._q_neutral_row.setflags(write=False)
        # collision geometries then the TCP, as attachments of the tree's frames
        self._pose_slots = np.array(
            [self.tree.slot(g.joint_id) for g in self.collision_geoms]
            + [self.tree.slot(self._tcp_joint)],
            dtype=np.int64,
        )
        self._pose_offsets = np.array(
            [g.M_joint_geom for g in self.collision_geoms] + [self._M_joint_tcp]
        )
        self._pose_offsets.setflags(write=False)
        self._sweep_cache: dict[float, np.ndarray] = {}  # attached radius -> sweep_radii
        self._T_world_base = np.eye(4)
        self._T_root: np.ndarray | None = None
        self.T_world_base = np.eye(4) if T_world_base is None else T_world_base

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
    ) -> Robot:
        """Load a robot from a URDF file.

        Args:
            urdf_path: the URDF file; ``package://`` mesh paths are resolved from
                ``package_dirs`` (default: the example-robot-data share folder's parent).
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
        """
        import pinocchio as pin

        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise InputError(f"URDF file not found: {urdf_path}")
        if package_dirs is None:
            package_dirs = [example_robot_data_dir().parent]
        pkg = [str(p) for p in package_dirs]
        try:
            model = pin.buildModelFromUrdf(str(urdf_path))
        except (RuntimeError, ValueError) as exc:
            raise InputError(f"cannot parse URDF {urdf_path}: {str(exc).splitlines()[0]}") from None
        try:
            geom_model = pin.buildGeomFromUrdf(
                model, str(urdf_path), pin.COLLISION, package_dirs=pkg
            )
        except (RuntimeError, ValueError) as exc:
            raise InputError(
                f"cannot load collision geometry of {urdf_path}: {str(exc).splitlines()[0]}"
            ) from None

        tool_parent_joint = None
        M_joint_flange = None
        if tool is not None:
            if not model.existFrame(tool.flange_frame):
                raise InputError(
                    f"tool flange frame {tool.flange_frame!r} not found in {urdf_path}"
                )
            fid = model.getFrameId(tool.flange_frame)
            fr = model.frames[fid]
            tool_parent_joint = int(fr.parentJoint)
            M_joint_flange = se3_to_matrix(fr.placement)
            if not model.existFrame(tcp_frame):
                M_tcp = M_joint_flange @ np.asarray(tool.T_flange_tcp)
                model.addFrame(
                    pin.Frame(
                        tcp_frame,
                        tool_parent_joint,
                        fid,
                        pin.SE3(M_tcp[:3, :3].copy(), M_tcp[:3, 3].copy()),
                        pin.FrameType.OP_FRAME,
                    )
                )
        if not model.existFrame(tcp_frame):
            frames = sorted({f.name for f in model.frames if f.type == pin.FrameType.BODY})
            raise InputError(
                f"TCP frame {tcp_frame!r} not found in {urdf_path.name} (links: {', '.join(frames)})"
            )
        tcp_id = model.getFrameId(tcp_frame)

        # arm joints
        chain: list[int] = []
        j = int(model.frames[tcp_id].parentJoint)
        while j != 0:
            chain.append(j)
            j = int(model.parents[j])
        chain.reverse()
        if arm_joints is None:
            arm_ids = [j for j in chain if model.joints[j].nv > 0]
        else:
            arm_ids = []
            for jn in arm_joints:
                if not model.existJointName(jn):
                    raise InputError(f"arm joint {jn!r} not found in {urdf_path.name}")
                arm_ids.append(int(model.getJointId(jn)))
        if not arm_ids:
            raise InputError(f"no movable joint between the root and TCP frame {tcp_frame!r}")

        # SRDF
        disabled: set[frozenset[str]] = set()
        states: dict[str, dict[str, float]] = {}
        if srdf_path is not None:
            disabled, states = parse_srdf(srdf_path)
        names = [model.names[j] for j in arm_ids]
        idx_q = [model.joints[j].idx_q for j in arm_ids]
        lo = np.array(model.lowerPositionLimit[idx_q])
        hi = np.array(model.upperPositionLimit[idx_q])
        if q_home is None:
            state = next((states[k] for k in ("home", "default", "ready") if k in states), None)
            if state is not None and all(n in state for n in names):
                q_home = [state[n] for n in names]
            else:
                q_home = np.clip(np.array(pin.neutral(model))[idx_q], lo, hi)
        q_home = np.array(q_home, dtype=np.float64)
        if q_home.shape != (len(arm_ids),):
            raise InputError(f"q_home must have {len(arm_ids)} values, got shape {q_home.shape}")
        if np.any(q_home < lo - 1e-9) or np.any(q_home > hi + 1e-9):
            raise InputError(f"q_home {q_home.tolist()} is outside the joint limits")

        geoms, link_parents, static = _collision_geoms(
            model, geom_model, tool, tool_parent_joint, M_joint_flange
        )
        # rigidly connected links and parent/child links are never checked against each other
        link_joint = {g.link: g.joint_id for g in geoms}
        links = sorted(link_joint)
        for a in links:
            p = link_parents.get(a)
            if p is not None:
                disabled.add(frozenset((a, p)))
            for b in links:
                if a < b and link_joint[a] == link_joint[b]:
                    disabled.add(frozenset((a, b)))

        if touch_links is None:
            touch = _default_touch_links(model, geoms, arm_ids, tcp_id, tool)
        else:
            unknown = [t for t in touch_links if t not in link_joint]
            if unknown:
                raise InputError(f"touch_links {unknown} have no collision geometry")
            touch = tuple(touch_links)
        return cls(
            name=name or model.name,
            model=model,
            urdf_path=urdf_path,
            srdf_path=None if srdf_path is None else Path(srdf_path),
            tcp_frame=tcp_frame,
            arm_joint_ids=arm_ids,
            q_home=q_home,
            T_world_base=T_world_base,
            tool=tool,
            collision_geoms=geoms,
            disabled_pairs=disabled,
            touch_links=touch,
            link_parents=link_parents,
            static_links=static,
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
        r_att = float(attached_radius)
        if not np.isfinite(r_att) or r_att < 0.0:
            raise InputError(f"attached_radius must be a finite length >= 0, got {attached_radius}")
        cache = self._sweep_cache
        if r_att in cache:
            return cache[r_att]
        joints = self.tree.joints
        lo = self.model.lowerPositionLimit
        hi = self.model.upperPositionLimit
        step = np.empty(len(joints))  # distance a joint's origin adds going to its parent
        for m, jt in enumerate(joints):
            step[m] = float(np.linalg.norm(jt.t_parent))
            if not jt.revolute:
                iq = self.model.joints[jt.index].idx_q
                step[m] += max(abs(float(lo[iq])), abs(float(hi[iq])))
        reach = np.zeros(len(joints))

        def climb(pos: int, acc: float) -> None:
            while pos >= 0:
                reach[pos] = max(reach[pos], acc)
                acc += step[pos]
                pos = joints[pos].parent

        half_open = self.width_limits[1] / 2.0
        for g in self.collision_geoms:
            pos = self.tree.position(g.joint_id)
            if pos < 0:
                continue
            climb(pos, _geometry_radius(g) + float(np.linalg.norm(g.jaw_dir)) * half_open)
        climb(
            self.tree.position(self._tcp_joint),
            float(np.linalg.norm(self._M_joint_tcp[:3, 3])) + r_att,
        )
        out = np.array([reach[self.tree.position(j)] for j in self._arm_ids])
        prismatic = ~np.array([joints[self.tree.position(j)].revolute for j in self._arm_ids])
        out[prismatic] = 1.0
        out.setflags(write=False)
        if len(cache) > 256:
            cache.clear()
        cache[r_att] = out
        return out

    #: Joint-space length (rad) of the sub-pieces :meth:`sweep_bounds` evaluates radii at.
    SWEEP_SUBPIECE = 0.25

    def _axis_geometry(self):
        """Per collision geometry: bounding-sphere centre in its frame ``(g, 3)`` and radius
        ``(g,)`` (plus the travel of a jaw joint or a sliding part), and which arm joints move
        it ``(n_arm, g)``; which arm joints move each other ``(n_arm, n_arm)``."""
        cached = self.__dict__.get("_axis_geometry_cache")
        if cached is not None:
            return cached
        joints = self.tree.joints
        lo, hi = self.model.lowerPositionLimit, self.model.upperPositionLimit
        arm_pos = [self.tree.position(j) for j in self._arm_ids]

        def ancestors(pos: int) -> set[int]:
            out = set()
            while pos >= 0:
                out.add(pos)
                pos = joints[pos].parent
            return out

        centres, radii, beyond = [], [], []
        travel = self.width_limits[1] / 2.0 - self.width_limits[0] / 2.0
        for g in self.collision_geoms:
            pos = self.tree.position(g.joint_id)
            if g.kind == "mesh":
                c = (g.vertices.min(axis=0) + g.vertices.max(axis=0)) / 2.0
                rad = float(np.linalg.norm(g.vertices - c, axis=1).max())
            else:
                c = np.zeros(3)
                rad = _geometry_radius(g) - float(np.linalg.norm(g.M_joint_geom[:3, 3]))
            if pos >= 0 and not joints[pos].revolute and g.joint_id not in self._arm_ids:
                iq = self.model.joints[g.joint_id].idx_q
                rad += float(hi[iq] - lo[iq])  # a jaw joint: posed at its lower limit below
            if np.any(g.jaw_dir):
                rad += travel
            centres.append(c)
            radii.append(rad)
            anc = ancestors(pos) if pos >= 0 else set()
            beyond.append([p in anc for p in arm_pos])
        arm_anc = [ancestors(p) for p in arm_pos]
        D = np.array([[arm_pos[i] in arm_anc[j] and i != j for j in range(len(arm_pos))]
                      for i in range(len(arm_pos))])  # fmt: skip
        cached = (
            np.array(centres).reshape(-1, 3),
            np.array(radii),
            np.array(beyond, dtype=bool).reshape(-1, len(arm_pos)).T,
            D,
        )
        self.__dict__["_axis_geometry_cache"] = cached
        return cached

    def axis_radii(self, Q: np.ndarray, attached_radius: float = 0.0) -> np.ndarray:
        """``(k, n_arm)`` float, metres: at each configuration of ``Q`` ``(k, n_arm)``, an upper
        bound of the distance from each arm joint's axis to anything it moves (bounding spheres
        of the collision geometries, at any jaw width, and a body within ``attached_radius`` of
        the TCP), never above :meth:`sweep_radii`."""
        Q = self.check_q(Q, batch=True)
        centres, radii, beyond, _ = self._axis_geometry()
        G, T_tcp = self.geom_and_tcp_poses(Q, self.width_limits[0])
        _, _, axes, origins = self.fk_soa(np.ascontiguousarray(Q.T))
        a = axes.transpose(2, 0, 1)  # (k, n_arm, 3)
        o = origins.transpose(2, 0, 1)
        cw = np.einsum("kgij,gj->kgi", G[..., :3, :3], centres) + G[..., :3, 3]  # (k, g, 3)
        d = cw[:, None] - o[:, :, None]  # (k, n_arm, g, 3)
        perp = d - np.einsum("kagi,kai->kag", d, a)[..., None] * a[:, :, None]
        dist = np.where(beyond[None], np.linalg.norm(perp, axis=-1) + radii, 0.0)
        out = dist.max(axis=2, initial=0.0)
        dt = T_tcp[:, None, :3, 3] - o
        perp_t = dt - np.einsum("kai,kai->ka", dt, a)[..., None] * a
        out = np.maximum(out, np.linalg.norm(perp_t, axis=-1) + float(attached_radius))
        return np.minimum(out, self.sweep_radii(attached_radius))

    def sweep_bounds(self, waypoints: np.ndarray, attached_radius: float = 0.0) -> np.ndarray:
        """``(k - 1,)`` float, metres: for each straight joint-space piece of ``waypoints``
        ``(k, n_arm)``, an upper bound ``B`` such that when the piece is split into ``m`` equal
        parts no point of the robot (or of a body held within ``attached_radius`` of the TCP)
        moves more than ``B / m`` within a part. Tighter than ``sweep_radii @ |dq|``: each piece
        is cut into sub-pieces of at most :attr:`SWEEP_SUBPIECE` rad, where a joint's radius is
        at most the mean of its :meth:`axis_radii` at the sub-piece's ends plus half of what the
        joints beyond it move ``sum_j sweep_radii_j |dq_j|`` (the axis distance of a point only
        changes by the motion of the joints beyond)."""
        P = self.check_q(waypoints, batch=True)
        if len(P) < 2:
            return np.zeros(0)
        _, _, _, D = self._axis_geometry()
        rbar = self.sweep_radii(attached_radius)
        delta = np.diff(P, axis=0)
        n_sub = np.maximum(1, np.ceil(np.linalg.norm(delta, axis=1) / self.SWEEP_SUBPIECE))
        n_sub = n_sub.astype(np.int64)
        piece = np.repeat(np.arange(len(delta)), n_sub + 1)
        first = np.cumsum(n_sub + 1) - (n_sub + 1)
        frac = (np.arange(len(piece)) - first[piece]) / n_sub[piece]
        pts = P[piece] + frac[:, None] * delta[piece]
        R = self.axis_radii(pts, attached_radius)
        ends = np.ones(len(piece), dtype=bool)
        ends[first + n_sub] = False  # sub-piece starts: every point but each piece's last
        s0 = np.flatnonzero(ends)
        sub_piece = piece[s0]
        dsub = np.abs(delta[sub_piece]) / n_sub[sub_piece, None]  # (s, n_arm)
        S = (dsub * rbar) @ D.T.astype(np.float64)  # motion of the joints beyond each joint
        rho = np.minimum(rbar, 0.5 * (R[s0] + R[s0 + 1] + S))
        per = np.einsum("sj,sj->s", rho, np.abs(delta[sub_piece]))
        out = np.zeros(len(delta))
        np.maximum.at(out, sub_piece, per)
        return out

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

    def half_width(self, width: float | np.ndarray) -> np.ndarray:
        """Half the jaw width clipped to ``width_limits / 2`` (metres), same shape as ``width``:
        the value of each jaw joint, and the slide of each sliding tool part."""
        lo, hi = self.width_limits[0] / 2.0, self.width_limits[1] / 2.0
        if isinstance(width, float | int):  # a plain number: no array overhead (hot path)
            return np.float64(min(max(width / 2.0, lo), hi))
        return np.clip(np.asarray(width, dtype=np.float64) / 2.0, lo, hi)

    def jaw_values(self, width: float | np.ndarray) -> np.ndarray:
        """``(n, n_jaw)`` jaw joint values for widths ``(n,)`` (each joint at width / 2, clipped)."""
        w = np.atleast_1d(np.asarray(width, dtype=np.float64))
        if not self._jaw_ids:
            return np.zeros((len(w), 0))
        half = np.clip(w / 2.0, self.width_limits[0] / 2.0, self.width_limits[1] / 2.0)
        return np.repeat(half[:, None], len(self._jaw_ids), axis=1)

    def full_configuration(self, q: np.ndarray, width: float = 0.0) -> np.ndarray:
        """The pinocchio configuration ``(model.nq,)`` for arm ``q`` and jaw ``width``."""
        return self.model_configurations(self.check_q(q)[None], width)[0]

    def model_configurations(self, Q: np.ndarray, widths: float | np.ndarray = 0.0) -> np.ndarray:
        """``(n, model.nq)`` pinocchio configurations for arm configurations ``Q``
        ``(n, n_arm)`` (not validated) and jaw widths (m, scalar or ``(n,)``): the arm joints
        at ``Q``, the jaw joints at half the width (clipped), the others at neutral."""
        Q = np.asarray(Q, dtype=np.float64)
        full = self._q_neutral_row.copy() if len(Q) == 1 else self._q_neutral_row.repeat(len(Q), 0)
        full[:, self._arm_q_slice] = Q
        if self._jaw_q_slice is not None:
            half = self.half_width(widths)
            full[:, self._jaw_q_slice] = half[..., None] if np.ndim(half) else half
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
        V = np.repeat(self._chain_fixed[:, None], n, axis=1)
        V[self._chain_arm_rows] = Qt[self._chain_arm_cols]
        T = self._T_world_base
        C, t = self.chain.forward_soa(V, T[:3, :3], T[:3, 3])
        C_last = C[-1].reshape(3, -1)
        off = self._tcp_offset
        C_tcp = (off[:3, :3].T @ C_last).reshape(3, 3, n)
        p_tcp = (off[:3, 3] @ C_last).reshape(3, n) + t[-1]
        pos = self._arm_chain_pos
        if self._chain_is_arm:
            return C_tcp, p_tcp, C[:, 2], t
        return C_tcp, p_tcp, C[list(pos), 2], t[list(pos)]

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
        _, p, axes, origins = self.fk_soa(np.ascontiguousarray(Q.T))
        return np.ascontiguousarray(
            jacobian_soa(self._arm_revolute, p, axes, origins).transpose(2, 0, 1)
        )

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
        import pinocchio as pin

        names, slots, offsets, dirs = [], [], [], []
        for f in self.model.frames:
            if f.type == pin.FrameType.BODY and f.name in self.link_names:
                names.append(f.name)
                slots.append(self.tree.slot(int(f.parentJoint)))
                offsets.append(se3_to_matrix(f.placement))
                dirs.append(np.zeros(3))
        if self.tool is not None:
            flange = self.model.frames[self.model.getFrameId(self.tool.flange_frame)]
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


def _as_slice(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` ``(k,)`` int as a slice when it is a run of consecutive indices (cheaper)."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


def _geometry_radius(g: _CollisionGeom) -> float:
    """Largest distance (m) from a geometry's joint origin to a point of the geometry."""
    T = g.M_joint_geom
    if g.kind == "mesh":
        return float(np.linalg.norm(g.vertices @ T[:3, :3].T + T[:3, 3], axis=1).max())
    p = np.asarray(g.params, dtype=np.float64)
    if g.kind == "box":
        extent = float(np.linalg.norm(p))
    elif g.kind == "sphere":
        extent = float(p[0])
    elif g.kind == "cylinder":
        extent = float(np.hypot(p[0], p[1]))
    else:  # capsule
        extent = float(p[0] + p[1])
    return float(np.linalg.norm(T[:3, 3])) + extent


def jacobian_soa(
    revolute: np.ndarray, p_tcp: np.ndarray, axes: np.ndarray, origins: np.ndarray
) -> np.ndarray:
    """``(6, d, n)`` world-aligned geometric Jacobian at the TCP, batch axis last.

    Args:
        revolute: ``(d,)`` bool, revolute (else prismatic) joints.
        p_tcp: ``(3, n)`` TCP positions; axes, origins: ``(d, 3, n)`` joint axes and origins.
    """
    d, _, n = axes.shape
    J = np.empty((6, d, n))
    r = p_tcp[None] - origins
    ax, ay, az = axes[:, 0], axes[:, 1], axes[:, 2]
    rx, ry, rz = r[:, 0], r[:, 1], r[:, 2]
    np.subtract(ay * rz, az * ry, out=J[0])
    np.subtract(az * rx, ax * rz, out=J[1])
    np.subtract(ax * ry, ay * rx, out=J[2])
    J[3:] = axes.transpose(1, 0, 2)
    if not np.all(revolute):
        pr = ~np.asarray(revolute)
        J[:3, pr] = axes[pr].transpose(1, 0, 2)
        J[3:, pr] = 0.0
    return J


# --------------------------------------------------------------------------------------------
# collision geometry from the URDF
# --------------------------------------------------------------------------------------------
def _collision_geoms(model, geom_model, tool, tool_joint, M_joint_flange):
    """Collision geometries, geometric parent link of every link, static links."""
    import coal
    import pinocchio as pin
    import trimesh

    geoms: list[_CollisionGeom] = []
    for go in geom_model.geometryObjects:
        link = model.frames[go.parentFrame].name
        j = int(go.parentJoint)
        M = se3_to_matrix(go.placement)
        shape = go.geometry
        scale = np.array(go.meshScale, dtype=np.float64)
        if isinstance(shape, coal.Box):
            kind, params = "box", tuple(np.array(shape.halfSide, dtype=np.float64))
        elif isinstance(shape, coal.Sphere):
            kind, params = "sphere", (float(shape.radius),)
        elif isinstance(shape, coal.Capsule):
            kind, params = "capsule", (float(shape.radius), float(shape.halfLength))
        elif isinstance(shape, coal.Cylinder):
            kind, params = "cylinder", (float(shape.radius), float(shape.halfLength))
        elif go.meshPath and Path(go.meshPath).is_file():
            kind, params = "mesh", ()
        else:
            raise InputError(
                f"collision geometry {go.name!r} of link {link!r}: unsupported shape "
                f"{type(shape).__name__}"
            )
        verts = faces = None
        if kind == "mesh":
            try:
                mesh = trimesh.load(go.meshPath, force="mesh")
            except Exception as exc:  # trimesh raises many types on broken files
                raise InputError(f"cannot load collision mesh {go.meshPath}: {exc}") from None
            hull = trimesh.Trimesh(mesh.vertices * scale, mesh.faces).convex_hull
            verts = np.array(hull.vertices, dtype=np.float64)
            faces = np.array(hull.faces, dtype=np.int64)
        geoms.append(_CollisionGeom(link, j, M, kind, params, verts, faces))
    if tool is not None:
        for part in tool.parts:
            hull = trimesh.Trimesh(part.vertices, part.faces).convex_hull
            M = M_joint_flange @ part.T_flange_part
            d_pin = part.jaw_sign * (M_joint_flange[:3, :3] @ tool.jaw_axis)
            geoms.append(
                _CollisionGeom(
                    part.name,
                    tool_joint,
                    M,
                    "mesh",
                    (),
                    np.array(hull.vertices, dtype=np.float64),
                    np.array(hull.faces, dtype=np.int64),
                    d_pin,
                )
            )

    has_geom = {g.link for g in geoms}

    def parent_link(fid: int) -> str | None:
        f = model.frames[model.frames[fid].parentFrame]
        k = model.frames[fid].parentFrame
        while True:
            if f.type == pin.FrameType.BODY and f.name in has_geom:
                return f.name
            if k == 0 or f.parentFrame == k:
                return None
            k = f.parentFrame
            f = model.frames[k]

    parents: dict[str, str | None] = {}
    for fid, f in enumerate(model.frames):
        if f.type == pin.FrameType.BODY and f.name in has_geom:
            parents[f.name] = parent_link(fid)
    if tool is not None:
        flange_parent = None
        fid = model.getFrameId(tool.flange_frame)
        f = model.frames[fid]
        flange_parent = f.name if f.name in has_geom else parent_link(fid)
        for part in tool.parts:
            parents[part.name] = flange_parent
    static = tuple(sorted({g.link for g in geoms if g.joint_id == 0}))
    return geoms, parents, static


def _default_touch_links(model, geoms, arm_ids, tcp_id, tool) -> tuple[str, ...]:
    import pinocchio as pin

    arm = set(arm_ids)
    touch: list[str] = []
    for g in geoms:
        j = g.joint_id
        if j != 0 and j not in arm and g.link not in touch:
            touch.append(g.link)  # moved by a non-arm (jaw) joint
    if tool is not None:
        touch += [p.name for p in tool.parts if p.name not in touch]
    has_geom = {g.link for g in geoms}
    # the link carrying the TCP frame, when a fixed joint separates it from the arm joint
    fid = tcp_id
    while fid != 0:
        f = model.frames[fid]
        if f.type == pin.FrameType.JOINT:
            break
        if f.type == pin.FrameType.BODY and f.name in has_geom:
            parent = model.frames[f.parentFrame]
            if parent.type == pin.FrameType.FIXED_JOINT and f.name not in touch:
                touch.append(f.name)
            break
        fid = f.parentFrame
    return tuple(touch)
