"""The robot of a scene: a shipped configuration, or any arm from its URDF with a gripper.

:func:`build_robot` turns a scene's :class:`~tamp.core.scene.RobotSpec` into the planners'
:class:`~lowlevel.robot.Robot` and :class:`~midlevel.gripper.Gripper`, and says where each
choice came from (:class:`RobotSetup`):

* a **shipped configuration** (``name = "panda"`` / ``"ur5"``) loads as it always has;
* an **arm by its URDF** (``urdf``, a path or a ``package://`` URL): the gripper (a catalogue
  model or its own URDF) is mounted on ``flange`` at ``T_flange_tcp`` (default: the gripper's
  own mount) and its TCP becomes the frame :data:`TOOL_TCP_FRAME`; a URDF that carries its hand
  names its ``tcp_frame`` instead. The arm joints are ``arm_joints``, else the SRDF's planning
  group, else the movable joints from the base link to the flange (continuous, mimic and fixed
  joints handled by :mod:`lowlevel`). Self-collision pairs are disabled by the SRDF, else by a
  collision matrix computed the way MoveIt's Setup Assistant does and cached by the URDF's
  content. The home configuration is ``home``, else the SRDF's ``home``/``default``/``ready``
  state, else a collision-free configuration found (and reported).

Every problem is reported before the mid-level runs, naming the robot file and the part: a
flange frame not in the URDF, an arm of fewer than :data:`MIN_ARM_JOINTS` joints, a home in
collision (the pair), a missing mesh or joint limit (:mod:`lowlevel.urdf_source`).
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from lowlevel.collision import CollisionScene
from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_collision import RobotCollisionChecker
from lowlevel.robot_home import check_home, find_home
from lowlevel.robot_loading import parse_srdf, srdf_groups
from lowlevel.robot_obstacles import add_robot_bodies
from lowlevel.robots import ROBOT_NAMES, load_robot
from lowlevel.tool import Tool, ToolPart
from lowlevel.urdf_source import JointLimits
from midlevel.cache import cached_collision_matrix
from midlevel.gripper import JAW_AXIS, Gripper, get_gripper
from midlevel.gripper_urdf import load_gripper_urdf
from tamp.core.scene import GripperUrdfSpec, RobotSpec
from tamp.formats.paths import package_resolver

__all__ = [
    "MIN_ARM_JOINTS",
    "TOOL_TCP_FRAME",
    "RobotSetup",
    "build_robot",
    "build_robots",
    "hand_tool",
]

#: The fewest arm joints that reach a 6-D goal pose (position and orientation).
MIN_ARM_JOINTS = 6
#: The TCP frame added to a URDF for a gripper mounted on its flange.
TOOL_TCP_FRAME = "tool_tcp"
#: The SRDF group states taken as the home configuration, in order.
_HOME_STATES = ("home", "default", "ready")
#: Seed of the home search of a robot given no home.
_HOME_SEED = 0


@dataclass(frozen=True)
class RobotSetup:
    """The scene's robot and gripper, and where their configuration came from.

    Attributes:
        robot: the planners' robot, at its base pose, its gripper mounted.
        gripper: the hand model of the grasp planner.
        home_source: where ``robot.q_home`` came from (``"scene"``, ``"srdf state 'home'"``,
            ``"shipped"``, or ``"found: ..."`` with how).
        collision_source: what disabled the self-collision pairs (``"srdf FILE"`` or
            ``"computed: ..."``).
        computed_pairs: the pairs the computed collision matrix disabled (empty with an SRDF),
            ``frozenset({link_a, link_b})`` each; the plan file states them.
    """

    robot: Robot
    gripper: Gripper
    home_source: str
    collision_source: str
    computed_pairs: frozenset[frozenset[str]] = frozenset()


def hand_tool(
    gripper: Gripper, T_flange_tcp: np.ndarray | None = None, flange_frame: str = "tool0"
) -> Tool:
    """A :class:`lowlevel.tool.Tool` holding every part of ``gripper``, its TCP at
    ``T_flange_tcp`` ``(4, 4)`` in ``flange_frame`` (default: the gripper's ``T_mount_tcp``):
    the rigid parts, and the fingers as parts sliding by ``finger_sign * width / 2`` along the
    gripper's jaw axis (:data:`midlevel.gripper.JAW_AXIS` in the TCP frame), so that the
    robot's collision model poses them at the jaw width of each configuration; widths are
    clipped to the gripper's stroke."""
    T_tcp = np.asarray(
        gripper.T_mount_tcp if T_flange_tcp is None else T_flange_tcp, dtype=np.float64
    )
    parts = tuple(
        ToolPart(p.name, p.vertices, p.faces, T_tcp @ p.T_tcp_part_closed, p.finger_sign)
        for p in gripper.parts
    )
    return Tool(
        parts,
        T_tcp,
        flange_frame=flange_frame,
        jaw_axis=T_tcp[:3, :3] @ JAW_AXIS,
        width_limits=(float(gripper.min_width), float(gripper.max_width)),
    )


def build_robot(
    spec: RobotSpec,
    *,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
    table: bool = True,
) -> RobotSetup:
    """The robot and gripper of ``spec`` (see the module docstring).

    Args:
        spec: the scene's ``[robot]``.
        cache_dir, use_cache: the result cache of the computed collision matrix.
        table: the home configuration must also clear the table (the plane ``z = 0``).

    Raises:
        InputError: naming the robot file and the part (flange, arm joints, home, meshes).
    """
    if spec.urdf is None:
        return _shipped_robot(spec)
    urdf = Path(spec.urdf)
    where = f"[robot] {urdf.name}"
    gripper = _gripper(spec)
    tool = None
    tcp_frame = spec.tcp_frame
    if tcp_frame is None:
        assert spec.flange is not None  # the scene schema requires flange or tcp_frame
        _check_part_names(urdf_links(urdf), gripper, where)
        tool = hand_tool(gripper, spec.T_flange_tcp, spec.flange)
        tcp_frame = TOOL_TCP_FRAME
    states: dict[str, dict[str, float]] = {}
    groups: dict[str, tuple[str, ...]] = {}
    if spec.srdf is not None:
        _, states = parse_srdf(spec.srdf)
        groups = srdf_groups(spec.srdf)
    robot = Robot.from_urdf(
        urdf,
        tcp_frame,
        arm_joints=spec.arm_joints or _group_joints(groups),
        srdf_path=spec.srdf,
        T_world_base=spec.T_world_base,
        tool=tool,
        resolve_package=package_resolver(urdf),
        joint_limits=_limits(spec),
        name=urdf.stem,
    )
    if robot.n_arm < MIN_ARM_JOINTS:
        raise InputError(
            f"{where}: the arm from the base to {tcp_frame!r} has {robot.n_arm} joints "
            f"({', '.join(robot.arm_joint_names)}); a 6-D goal pose needs at least "
            f"{MIN_ARM_JOINTS} (set flange or arm_joints)"
        )
    computed: frozenset[frozenset[str]] = frozenset()
    if spec.srdf is not None:
        collision_source = f"srdf {Path(spec.srdf).name}"
    else:
        matrix, hit = cached_collision_matrix(robot, cache_dir, use_cache)
        computed = frozenset(matrix.disabled_pairs)
        robot = robot.with_disabled_pairs(computed)
        collision_source = (
            f"computed: {len(computed)} pairs disabled over {matrix.samples} sampled "
            f"configurations (seed {matrix.seed}{', cached' if hit else ''})"
        )
    scene = _table_scene() if table else None
    home_source = _set_home(robot, spec, states, scene, where)
    return RobotSetup(robot, gripper, home_source, collision_source, computed)


def build_robots(
    specs: Sequence[RobotSpec],
    *,
    cache_dir: str | os.PathLike | None = None,
    use_cache: bool = True,
) -> dict[str, RobotSetup]:
    """Every arm of a scene (:func:`build_robot` each), by arm name, in order; several arms
    must not touch each other at their homes.

    Raises:
        InputError: an arm's own problem (naming it), or two arms whose homes collide (naming
            the arms and the links).
    """
    setups: dict[str, RobotSetup] = {}
    for spec in specs:
        try:
            setups[spec.arm] = build_robot(spec, cache_dir=cache_dir, use_cache=use_cache)
        except InputError as exc:
            if len(specs) == 1:
                raise
            raise InputError(f"arm {spec.arm!r}: {exc}") from None
    _check_homes_apart(setups)
    return setups


def _check_homes_apart(setups: Mapping[str, RobotSetup]) -> None:
    """Each arm at its home clear of every other arm at its home (jaws open)."""
    names = list(setups)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            ra, rb = setups[a].robot, setups[b].robot
            scene = CollisionScene()
            add_robot_bodies(scene, rb, rb.q_home, float(rb.width_limits[1]), b, skip_static=False)
            report = RobotCollisionChecker(ra, scene).check(ra.q_home, float(ra.width_limits[1]))
            pairs = [p for p in report.pairs if any(s.startswith(f"{b}/") for s in p)]
            if pairs:
                touching = "; ".join(f"{a}/{x} with {y}" for x, y in pairs[:4])
                raise InputError(
                    f"[[robots]]: arms {a!r} and {b!r} collide at their homes: {touching} "
                    "(move a base or give another home)"
                )


def urdf_links(urdf: str | os.PathLike) -> set[str]:
    """The link names of a URDF file."""
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise InputError(f"cannot read URDF {urdf}: {exc}") from None
    return {link.get("name", "") for link in root.iter("link")}


def _group_joints(groups: dict[str, tuple[str, ...]]) -> tuple[str, ...] | None:
    """The arm joints of the SRDF's largest joint-list group, or None (the chain)."""
    if not groups:
        return None
    return max(groups.values(), key=len)


def _shipped_robot(spec: RobotSpec) -> RobotSetup:
    """A shipped configuration by name, as it has always loaded."""
    if spec.name not in ROBOT_NAMES:
        raise InputError(f"[robot]: unknown robot {spec.name!r}; known: {', '.join(ROBOT_NAMES)}")
    assert isinstance(spec.gripper, str)  # the scene schema allows a gripper URDF only with urdf
    gripper = get_gripper(spec.gripper)
    if spec.name == "panda":
        robot = load_robot("panda", T_world_base=spec.T_world_base)
    else:
        robot = load_robot(spec.name, T_world_base=spec.T_world_base, tool=hand_tool(gripper))
    source = "shipped"
    if spec.home is not None:
        robot.q_home = _checked_home(robot, spec.home, f"[robot] {spec.name}")
        source = "scene"
    srdf = robot.srdf_path
    return RobotSetup(robot, gripper, source, f"srdf {srdf.name}" if srdf else "shipped")


def _gripper(spec: RobotSpec) -> Gripper:
    """The grasp planner's gripper: a catalogue model, or one from its own URDF."""
    g = spec.gripper
    if isinstance(g, GripperUrdfSpec):
        gripper = load_gripper_urdf(
            g.urdf,
            tcp_frame=g.tcp_frame,
            finger_joints=g.finger_joints,
            resolve_package=package_resolver(g.urdf),
            name=g.name,
        )
        # its parts are named after its links: prefixed with the gripper's name, they cannot
        # be taken for the arm's links (both often have a "base_link")
        parts = tuple(replace(p, name=f"{gripper.name}/{p.name}") for p in gripper.parts)
        return replace(gripper, parts=parts)
    return get_gripper(g)


def _check_part_names(robot_links: set[str], gripper: Gripper, where: str) -> None:
    """A gripper part named like a link of the arm would be taken for it in the collision
    checks and the plan: refused."""
    clash = sorted(robot_links & {p.name for p in gripper.parts})
    if clash:
        raise InputError(
            f"{where}: gripper {gripper.name!r} has parts named like links of the arm: "
            f"{', '.join(clash)}"
        )


def _limits(spec: RobotSpec) -> dict[str, JointLimits] | None:
    """The scene's per-joint limit overrides (None: the URDF's)."""
    return dict(spec.limits) or None


def _table_scene() -> CollisionScene:
    scene = CollisionScene()
    scene.add_halfspace("table")
    return scene


def _checked_home(robot: Robot, home: tuple[float, ...], where: str) -> np.ndarray:
    q = np.asarray(home, dtype=np.float64)
    if q.shape != (robot.n_arm,):
        raise InputError(
            f"{where}: home needs {robot.n_arm} joint values "
            f"({', '.join(robot.arm_joint_names)}), got {q.shape[0]}"
        )
    if not robot.within_limits(q):
        raise InputError(f"{where}: home is outside the joint limits")
    return q


def _set_home(
    robot: Robot,
    spec: RobotSpec,
    states: dict[str, dict[str, float]],
    scene: CollisionScene | None,
    where: str,
) -> str:
    """Set ``robot.q_home`` (the scene's, the SRDF's state, else found); check that it is
    collision-free; return where it came from."""
    names = robot.arm_joint_names
    if spec.home is not None:
        robot.q_home = _checked_home(robot, spec.home, where)
        source = "scene"
    else:
        state = next(
            (k for k in _HOME_STATES if k in states and all(n in states[k] for n in names)), None
        )
        if state is not None:
            robot.q_home = _checked_home(robot, tuple(states[state][n] for n in names), where)
            source = f"srdf state {state!r}"
        else:
            choice = find_home(robot, scene, seed=_HOME_SEED)
            robot.q_home = choice.q
            return (
                f"found: {choice.how}, collision-free, {choice.tried} "
                f"configurations tried (seed {choice.seed})"
            )
    try:
        check_home(robot, robot.q_home, scene)
    except InputError as exc:
        raise InputError(f"{where}: {exc} (home from the {source})") from None
    return source
