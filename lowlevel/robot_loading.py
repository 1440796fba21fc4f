"""Loading a robot from its description files: URDF (pinocchio model), SRDF, a mounted tool.

:func:`urdf_robot_arguments` does the work of :meth:`lowlevel.robot.Robot.from_urdf` in named
steps: prepare the URDF (:func:`lowlevel.urdf_source.prepare_urdf`: continuous joints made
revolute, mesh files resolved, limits checked and overridden, mimic joints recorded), build the
pinocchio model and collision geometry model from it, mount the tool
(adding its TCP as an operational frame), pick the arm joints on the root-to-TCP chain, read
the SRDF (disabled pairs, a home state), choose and check the home configuration, build the
collision geometries, disable the pairs that can never be checked meaningfully, and choose the
links a held body may touch. :func:`example_robot_data_dir` (the data folder of the
``example-robot-data`` package) is defined in :mod:`lowlevel.urdf_source` and named here too.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from lowlevel.kinematics import frame_id, se3_to_matrix
from lowlevel.robot_geometry import CollisionGeom, collision_geoms
from lowlevel.tool import Tool
from lowlevel.urdf_source import (
    JointLimits,
    MimicJoint,
    PackageResolver,
    PreparedUrdf,
    example_robot_data_dir,
    prepare_urdf,
)

if TYPE_CHECKING:
    import pinocchio as pin

__all__ = [
    "DEFAULT_ACCELERATION",
    "acceleration_limits",
    "build_models",
    "example_robot_data_dir",
    "parse_srdf",
    "srdf_groups",
    "tcp_chain",
    "urdf_robot_arguments",
]

#: rad/s^2 (m/s^2 for a prismatic joint): the acceleration limit of an arm joint when none is
#: given (URDFs state none); the time-parameterisation's default acceleration
#: (``tamp.core.motion``'s ``max_acceleration``). ``JointLimits.acceleration`` overrides it.
DEFAULT_ACCELERATION = 1.2


# --------------------------------------------------------------------------------------------
# data files
# --------------------------------------------------------------------------------------------
def _srdf_root(srdf_path: str | Path) -> ET.Element:
    """The root element of an SRDF file; InputError naming the file when it is missing or not
    XML."""
    path = Path(srdf_path)
    if not path.is_file():
        raise InputError(f"SRDF file not found: {path}")
    try:
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise InputError(f"SRDF file {path} is not valid XML: {exc}") from None


def srdf_groups(srdf_path: str | Path) -> dict[str, tuple[str, ...]]:
    """The SRDF's planning groups given as joint lists: group name -> joint names (groups
    given as chains or links are left out: the chain to the flange is the default anyway)."""
    out: dict[str, tuple[str, ...]] = {}
    for group in _srdf_root(srdf_path).iter("group"):
        joints = tuple(j.get("name", "") for j in group.findall("joint"))
        if joints:
            out[group.get("name", "")] = joints
    return out


def parse_srdf(srdf_path: str | Path) -> tuple[set[frozenset[str]], dict[str, dict[str, float]]]:
    """Disabled collision pairs and named joint states of an SRDF file.

    Returns ``(disabled, states)``: ``disabled`` is a set of ``frozenset({link_a, link_b})``;
    ``states`` maps a group_state name to ``{joint name: value}``.
    """
    root = _srdf_root(srdf_path)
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
# the robot's construction arguments from a URDF
# --------------------------------------------------------------------------------------------
def urdf_robot_arguments(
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
) -> dict:
    """The keyword arguments of :class:`lowlevel.robot.Robot` for a robot loaded from a URDF
    (the arguments are those of :meth:`lowlevel.robot.Robot.from_urdf`, documented there)."""
    urdf_path = Path(urdf_path)
    prepared = prepare_urdf(urdf_path, resolve_package, package_dirs, joint_limits)
    model, geom_model = build_models(prepared)
    tool_parent_joint, M_joint_flange = _mount_tool(model, tool, tcp_frame, urdf_path)
    tcp_id = _tcp_frame_id(model, tcp_frame, urdf_path)
    chain = tcp_chain(model, tcp_id)
    arm_ids = _arm_joint_ids(model, chain, arm_joints, tcp_frame, urdf_path, prepared.mimic_joints)

    disabled: set[frozenset[str]] = set()
    states: dict[str, dict[str, float]] = {}
    if srdf_path is not None:
        disabled, states = parse_srdf(srdf_path)
    q_home_arr = _home_configuration(model, arm_ids, states, q_home)

    geoms, link_parents, static = collision_geoms(
        model, geom_model, tool, tool_parent_joint, M_joint_flange
    )
    _disable_never_checked_pairs(disabled, geoms, link_parents)
    touch = _touch_links(model, geoms, arm_ids, tcp_id, tool, touch_links)
    return dict(
        name=name or model.name,
        model=model,
        urdf_path=urdf_path,
        srdf_path=None if srdf_path is None else Path(srdf_path),
        tcp_frame=tcp_frame,
        arm_joint_ids=arm_ids,
        q_home=q_home_arr,
        T_world_base=T_world_base,
        tool=tool,
        collision_geoms=geoms,
        disabled_pairs=disabled,
        touch_links=touch,
        link_parents=link_parents,
        static_links=static,
        acceleration_limits=acceleration_limits(model, arm_ids, prepared),
        continuous_joint_names=prepared.continuous_joints,
        mimic_joints=dict(prepared.mimic_joints),
    )


def build_models(prepared: PreparedUrdf) -> tuple[pin.Model, pin.GeometryModel]:
    """The pinocchio model of a prepared URDF (mimic joints as independent joints) and its
    collision geometry model; InputError naming the file when either fails."""
    # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
    import pinocchio as pin

    urdf_path = prepared.urdf_path
    try:
        model = pin.buildModelFromXML(prepared.xml)
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"cannot parse URDF {urdf_path}: {str(exc).splitlines()[0]}") from None
    try:
        geom_model = pin.buildGeomFromUrdfString(model, prepared.xml, pin.COLLISION)
    except (RuntimeError, ValueError) as exc:
        raise InputError(
            f"cannot load collision geometry of {urdf_path}: {str(exc).splitlines()[0]}"
        ) from None
    return model, geom_model


def _mount_tool(
    model: pin.Model, tool: Tool | None, tcp_frame: str, urdf_path: Path
) -> tuple[int | None, np.ndarray | None]:
    """Check the tool's flange frame and, when ``tcp_frame`` does not exist yet, add it to
    ``model`` at ``flange @ tool.T_flange_tcp``. Returns the flange's joint and the flange in
    that joint's frame ``(4, 4)`` (``(None, None)`` without a tool)."""
    if tool is None:
        return None, None
    # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
    import pinocchio as pin

    if not model.existFrame(tool.flange_frame):
        links = sorted({f.name for f in model.frames if f.type == pin.FrameType.BODY})
        raise InputError(
            f"tool flange frame {tool.flange_frame!r} not found in {urdf_path} "
            f"(links: {', '.join(links)})"
        )
    fid = frame_id(model, tool.flange_frame)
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
    return tool_parent_joint, M_joint_flange


def _tcp_frame_id(model: pin.Model, tcp_frame: str, urdf_path: Path) -> int:
    """The frame id of ``tcp_frame``; InputError listing the links when it does not exist."""
    # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
    import pinocchio as pin

    if not model.existFrame(tcp_frame):
        frames = sorted({f.name for f in model.frames if f.type == pin.FrameType.BODY})
        raise InputError(
            f"TCP frame {tcp_frame!r} not found in {urdf_path.name} (links: {', '.join(frames)})"
        )
    return frame_id(model, tcp_frame)


def tcp_chain(model: pin.Model, tcp_frame_id: int) -> list[int]:
    """The pinocchio joints from the root to the joint carrying frame ``tcp_frame_id``."""
    chain: list[int] = []
    j = int(model.frames[tcp_frame_id].parentJoint)
    while j != 0:
        chain.append(j)
        j = int(model.parents[j])
    chain.reverse()
    return chain


def _arm_joint_ids(
    model: pin.Model,
    chain: list[int],
    arm_joints: Sequence[str] | None,
    tcp_frame: str,
    urdf_path: Path,
    mimic_joints: Mapping[str, MimicJoint],
) -> list[int]:
    """The planning joints: ``arm_joints`` by name, else the movable joints of ``chain`` that
    do not mimic another joint."""
    if arm_joints is None:
        arm_ids = [
            j for j in chain if model.joints[j].nv > 0 and model.names[j] not in mimic_joints
        ]
    else:
        arm_ids = []
        for jn in arm_joints:
            if not model.existJointName(jn):
                raise InputError(f"arm joint {jn!r} not found in {urdf_path.name}")
            if jn in mimic_joints:
                raise InputError(
                    f"arm joint {jn!r} of {urdf_path.name} mimics joint "
                    f"{mimic_joints[jn].leader!r}; it cannot be a planning joint"
                )
            arm_ids.append(int(model.getJointId(jn)))
    if not arm_ids:
        raise InputError(f"no movable joint between the root and TCP frame {tcp_frame!r}")
    return arm_ids


def acceleration_limits(
    model: pin.Model, arm_ids: Sequence[int], prepared: PreparedUrdf
) -> np.ndarray:
    """``(n_arm,)`` float, rad/s^2 (m/s^2): the arm joints' acceleration limits, the
    overrides of ``prepared`` where given, else :data:`DEFAULT_ACCELERATION`."""
    over = prepared.acceleration_overrides
    return np.array(
        [over.get(model.names[j], DEFAULT_ACCELERATION) for j in arm_ids], dtype=np.float64
    )


def _home_configuration(
    model: pin.Model,
    arm_ids: list[int],
    states: dict[str, dict[str, float]],
    q_home: Sequence[float] | np.ndarray | None,
) -> np.ndarray:
    """``(n_arm,)`` home configuration: ``q_home``, else the SRDF state named ``home``,
    ``default`` or ``ready``, else the neutral configuration clipped into the limits; checked
    against the shape and the joint limits."""
    # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
    import pinocchio as pin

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
    q = np.array(q_home, dtype=np.float64)
    if q.shape != (len(arm_ids),):
        raise InputError(f"q_home must have {len(arm_ids)} values, got shape {q.shape}")
    if np.any(q < lo - 1e-9) or np.any(q > hi + 1e-9):
        raise InputError(f"q_home {q.tolist()} is outside the joint limits")
    return q


def _disable_never_checked_pairs(
    disabled: set[frozenset[str]],
    geoms: list[CollisionGeom],
    link_parents: dict[str, str | None],
) -> None:
    """Add to ``disabled`` the parent/child link pairs and the rigidly connected link pairs
    (those are never checked against each other)."""
    link_joint = {g.link: g.joint_id for g in geoms}
    links = sorted(link_joint)
    for a in links:
        p = link_parents.get(a)
        if p is not None:
            disabled.add(frozenset((a, p)))
        for b in links:
            if a < b and link_joint[a] == link_joint[b]:
                disabled.add(frozenset((a, b)))


def _touch_links(
    model: pin.Model,
    geoms: list[CollisionGeom],
    arm_ids: list[int],
    tcp_id: int,
    tool: Tool | None,
    touch_links: Sequence[str] | None,
) -> tuple[str, ...]:
    """``touch_links`` checked against the links with geometry, or the default ones."""
    if touch_links is None:
        return _default_touch_links(model, geoms, arm_ids, tcp_id, tool)
    known = {g.link for g in geoms}
    unknown = [t for t in touch_links if t not in known]
    if unknown:
        raise InputError(f"touch_links {unknown} have no collision geometry")
    return tuple(touch_links)


def _default_touch_links(
    model: pin.Model,
    geoms: list[CollisionGeom],
    arm_ids: list[int],
    tcp_id: int,
    tool: Tool | None,
) -> tuple[str, ...]:
    """The jaw-driven links, the tool parts, and the link carrying the TCP frame when a fixed
    joint separates it from the last arm joint (like the Panda hand)."""
    # heavy: pinocchio (tamp --help imports this module, via tamp.tools.workers.warm)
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
