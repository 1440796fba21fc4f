"""The plan: one typed object from the tiers to the file.

A :class:`Plan` is what the three tiers made of a task, in the objects they made it of: the
robot and gripper as planned (:class:`RobotDescription`, :class:`GripperDescription`), the
table, obstacles and objects with the geometry the planners used (:class:`Mesh`), and one
:class:`PlanAction` per geometric action, holding the mid-level's key poses
(:class:`~midlevel.keyposes.KeyPose`) and grasps and the low level's
:class:`~lowlevel.trajectory.ActionTrajectory`. The plan file is this object written, and
reading the file gives it back: :mod:`tamp.core.plan_io` is the one module that turns these
objects into JSON and back (its :func:`~tamp.core.plan_io.plan_json` and
:func:`~tamp.core.plan_io.plan_from_json`).

Frames and units: poses are ``(4, 4)`` float homogeneous transforms named after their frames
(``T_world_base``: the base in the world), lengths in metres, angles in radians.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import TYPE_CHECKING, Literal, TypedDict, Unpack

import numpy as np

from lowlevel.trajectory import ActionTrajectory
from midlevel.dual_keyposes import arm_transfers
from midlevel.gripper import JAW_AXIS
from midlevel.keyposes import KeyPose
from tamp.formats import portable_reference

if TYPE_CHECKING:
    from lowlevel.robot import Robot
    from midlevel.dual_regrasp import DualPlan
    from midlevel.gripper import Gripper
    from midlevel.regrasp_search import RegraspPlan
    from tamp.core.robot_setup import RobotSetup
    from tamp.core.scene import RobotSpec
    from tamp.core.world import World

__all__ = [
    "Mesh",
    "GripperPart",
    "GripperDescription",
    "RobotDescription",
    "ObstacleDescription",
    "ObjectDescription",
    "PlanAction",
    "PlanFact",
    "PlanRecord",
    "Plan",
    "mesh_reference",
    "describe_gripper",
    "describe_robot",
    "describe_world",
]


def _frozen(value, dtype=np.float64) -> np.ndarray:
    arr = np.array(value, dtype=dtype)
    arr.setflags(write=False)
    return arr


def _frozen_or_none(value, dtype=np.float64) -> np.ndarray | None:
    return None if value is None else _frozen(value, dtype)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh as planned: ``vertices`` ``(n, 3)`` float, metres in the body's own
    frame (scale applied), ``faces`` ``(m, 3)`` int vertex indices, outward winding."""

    vertices: np.ndarray
    faces: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "vertices", _frozen(self.vertices))
        object.__setattr__(self, "faces", _frozen(self.faces, np.int64))


@dataclass(frozen=True, eq=False)
class GripperPart:
    """One rigid part of the gripper: at jaw width ``w`` (m) its pose in the TCP frame is
    ``T_tcp_part_closed`` moved by ``finger_sign * w / 2`` along the jaw axis (0: fixed)."""

    name: str
    finger_sign: int
    T_tcp_part_closed: np.ndarray
    geometry: Mesh

    def __post_init__(self) -> None:
        object.__setattr__(self, "finger_sign", int(self.finger_sign))
        object.__setattr__(self, "T_tcp_part_closed", _frozen(self.T_tcp_part_closed))


@dataclass(frozen=True, eq=False)
class GripperDescription:
    """The parallel-jaw gripper as the planners modelled it.

    Attributes:
        name: the gripper's name.
        in_urdf: the hand is part of the robot's URDF (its fingers are jaw joints);
            otherwise it is mounted on ``flange_frame`` at ``T_flange_tcp``.
        min_width, max_width: the jaw opening's range, metres.
        jaw_axis: ``(3,)`` float, the closing direction in the TCP frame (unit).
        finger_length, pad_width: the pads' size, metres.
        flange_frame: the URDF frame a mounted gripper sits on (None in the URDF).
        T_flange_tcp: ``(4, 4)`` float, the TCP in the flange frame (None in the URDF).
        max_width_speed: fastest jaw width change of a mounted gripper, m/s (None: the
            URDF's jaw joint limits).
        parts: the gripper's rigid parts with their geometry.
    """

    name: str
    in_urdf: bool
    min_width: float
    max_width: float
    jaw_axis: np.ndarray
    finger_length: float
    pad_width: float
    flange_frame: str | None
    T_flange_tcp: np.ndarray | None
    max_width_speed: float | None
    parts: tuple[GripperPart, ...]

    def __post_init__(self) -> None:
        for attr in ("min_width", "max_width", "finger_length", "pad_width"):
            object.__setattr__(self, attr, float(getattr(self, attr)))
        if self.max_width_speed is not None:
            object.__setattr__(self, "max_width_speed", float(self.max_width_speed))
        object.__setattr__(self, "jaw_axis", _frozen(self.jaw_axis))
        object.__setattr__(self, "T_flange_tcp", _frozen_or_none(self.T_flange_tcp))
        object.__setattr__(self, "parts", tuple(self.parts))


@dataclass(frozen=True, eq=False)
class RobotDescription:
    """Which robot, where.

    Attributes:
        name: the robot's name.
        urdf: its URDF (a package URL, an absolute path, or a path relative to the plan
            file once read), or None for a shipped configuration only.
        tcp_frame: the URDF frame of the tool centre point.
        T_world_base: ``(4, 4)`` float, the robot's base in the world.
        joint_names: the arm's joints, in the order of every ``q``.
        q_home: ``(n,)`` float, the home configuration (radians), or None.
        gripper: the gripper as planned.
        config: the shipped configuration's name, or None for a robot given by its URDF.
        srdf: the SRDF whose disabled pairs the planner skipped (a package URL or path), or
            None.
        disabled_collisions: link pairs the planner skipped besides the SRDF's and adjacent
            ones (a computed collision matrix), ``frozenset({a, b})`` each.
    """

    name: str
    urdf: str | None
    tcp_frame: str
    T_world_base: np.ndarray
    joint_names: tuple[str, ...]
    q_home: np.ndarray | None
    gripper: GripperDescription
    config: str | None = None
    srdf: str | None = None
    disabled_collisions: frozenset[frozenset[str]] = frozenset()

    def __post_init__(self) -> None:
        object.__setattr__(self, "disabled_collisions", frozenset(self.disabled_collisions))
        object.__setattr__(self, "T_world_base", _frozen(self.T_world_base))
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "q_home", _frozen_or_none(self.q_home))


@dataclass(frozen=True, eq=False)
class ObstacleDescription:
    """A fixed obstacle: its mesh reference (catalogue name, package URL or path),
    ``T_world_obstacle`` ``(4, 4)`` float, scale and the geometry as planned."""

    name: str
    mesh: str
    T_world_obstacle: np.ndarray
    scale: float
    geometry: Mesh

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_world_obstacle", _frozen(self.T_world_obstacle))
        object.__setattr__(self, "scale", float(self.scale))


@dataclass(frozen=True, eq=False)
class ObjectDescription:
    """A movable object: mesh reference, start and goal poses (``(4, 4)`` float; no goal:
    the plan leaves it where it starts), scale, geometry as planned, the goal's kind
    (``"place"``: released there, ``"hold"``: kept in the hand) and the minimum margin of
    its releases (metres; None: the validator's default)."""

    mesh: str
    T_world_start: np.ndarray
    T_world_goal: np.ndarray | None
    scale: float
    geometry: Mesh
    goal_kind: Literal["place", "hold"] = "place"
    stability_margin: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_world_start", _frozen(self.T_world_start))
        object.__setattr__(self, "T_world_goal", _frozen_or_none(self.T_world_goal))
        object.__setattr__(self, "scale", float(self.scale))
        if self.stability_margin is not None:
            object.__setattr__(self, "stability_margin", float(self.stability_margin))


@dataclass(frozen=True, eq=False)
class PlanAction:
    """One geometric action of the plan.

    Attributes:
        name: the action as the task plan names it, e.g. ``(pack item_1 slot_1)``.
        object_name: the object it moves.
        regrasps: the regrasps on the way.
        path: the first-layer nodes of the regrasp graph from start to goal.
        grasp_ids: the grasp of every transfer (None when the file states none).
        grasps_in_object: ``(t, 4, 4)`` float, ``T_object_tcp`` of each transfer's grasp.
        grasp_widths: ``(t,)`` float, the jaw width of each transfer's grasp, metres.
        keyposes: the key poses in execution order (the mid-level's Alg. 1).
        trajectory: the low level's trajectory through them, or None (key poses only).
        timings: seconds per stage of planning it.
        grasp_arms: several arms: the arm of each transfer's grasp, else None.
        arm_trajectories: several arms: one trajectory per arm on one time base (instead of
            ``trajectory``), else None.
    """

    name: str
    object_name: str
    regrasps: int
    path: tuple[str, ...]
    grasp_ids: tuple[int, ...] | None
    grasps_in_object: np.ndarray
    grasp_widths: np.ndarray
    keyposes: tuple[KeyPose, ...]
    trajectory: ActionTrajectory | None = None
    timings: Mapping[str, float] | None = None
    grasp_arms: tuple[str, ...] | None = None
    arm_trajectories: Mapping[str, ActionTrajectory] | None = None

    def __post_init__(self) -> None:
        if self.grasp_arms is not None:
            object.__setattr__(self, "grasp_arms", tuple(self.grasp_arms))
        if self.arm_trajectories is not None:
            object.__setattr__(
                self, "arm_trajectories", MappingProxyType(dict(self.arm_trajectories))
            )
        object.__setattr__(self, "regrasps", int(self.regrasps))
        object.__setattr__(self, "path", tuple(self.path))
        if self.grasp_ids is not None:
            object.__setattr__(self, "grasp_ids", tuple(int(i) for i in self.grasp_ids))
        object.__setattr__(
            self, "grasps_in_object", _frozen(np.reshape(self.grasps_in_object, (-1, 4, 4)))
        )
        object.__setattr__(self, "grasp_widths", _frozen(self.grasp_widths))
        object.__setattr__(self, "keyposes", tuple(self.keyposes))
        if self.timings is not None:
            object.__setattr__(self, "timings", MappingProxyType(dict(self.timings)))

    @classmethod
    def from_regrasp_plan(
        cls,
        name: str,
        object_name: str,
        plan: RegraspPlan,
        trajectory: ActionTrajectory | None = None,
    ) -> PlanAction:
        """The action of a mid-level :class:`~midlevel.regrasp_search.RegraspPlan` and, when
        motion was planned, its trajectory."""
        return cls(
            name=name,
            object_name=object_name,
            regrasps=plan.regrasps,
            path=plan.path.nodes,
            grasp_ids=plan.path.grasp_ids,
            grasps_in_object=plan.grasps_in_object,
            grasp_widths=plan.grasp_widths,
            keyposes=plan.keyposes,
            trajectory=trajectory,
            timings=plan.timings,
        )

    @classmethod
    def from_dual_plan(
        cls,
        name: str,
        object_name: str,
        plan: DualPlan,
        trajectories: Mapping[str, ActionTrajectory] | None = None,
    ) -> PlanAction:
        """The action of a mid-level :class:`~midlevel.dual_regrasp.DualPlan` (several arms):
        its transfers' grasps each naming its arm, the steps as its path, and, when motion was
        planned, one trajectory per arm on one time base."""
        transfers = arm_transfers(plan.keyposes)
        return cls(
            name=name,
            object_name=object_name,
            regrasps=plan.handovers + plan.table_regrasps,
            path=tuple(str(s) for s in plan.steps),
            grasp_ids=tuple(plan.keyposes[t.keypose].grasp_id for t in transfers),
            grasps_in_object=np.array([t.T_object_tcp for t in transfers]).reshape(-1, 4, 4),
            grasp_widths=np.array([t.width for t in transfers], dtype=np.float64),
            keyposes=plan.keyposes,
            timings=dict(plan.timings),
            grasp_arms=tuple(t.arm for t in transfers),
            arm_trajectories=None if trajectories is None else dict(trajectories),
        )


@dataclass(frozen=True)
class PlanFact:
    """A fact the attachment loop learned: readable ``text``, its ``pddl`` and the task
    planning ``round`` it came from."""

    text: str
    pddl: str
    round: int


class PlanRecord(TypedDict, total=False):
    """The task's record of a :class:`Plan` (its fields of the same names)."""

    symbolic_plan: tuple[str, ...] | None
    pddl: tuple[str, str] | None
    learned: tuple[PlanFact, ...] | None
    rounds: int | None
    timings: Mapping[str, object] | None


@dataclass(frozen=True, eq=False)
class Plan:
    """A plan: robot, world, objects and actions, plus the task's record when the symbolic
    tier made it (``symbolic_plan``: every action of the accepted task plan, bookkeeping
    included; ``pddl``: the ``(domain, problem)`` texts as solved; ``learned``; ``rounds``).

    Attributes:
        robot: the robot and its gripper (with several arms: the first).
        arms: several arms: every arm by name, else None.
        table_z: the table's height, metres (None: no table).
        friction: the friction coefficient the plan assumes.
        obstacles: the fixed obstacles.
        objects: name -> object; an object with a goal must end there.
        actions: the geometric actions in order.
        symbolic_plan, pddl, learned, rounds: the task's record, or None.
        timings: seconds per tier (see :class:`~tamp.core.solve.TaskResult`), or None.
    """

    robot: RobotDescription
    friction: float
    objects: Mapping[str, ObjectDescription]
    actions: tuple[PlanAction, ...] = ()
    arms: Mapping[str, RobotDescription] | None = None
    table_z: float | None = 0.0
    obstacles: tuple[ObstacleDescription, ...] = ()
    symbolic_plan: tuple[str, ...] | None = None
    pddl: tuple[str, str] | None = None
    learned: tuple[PlanFact, ...] | None = None
    rounds: int | None = None
    timings: Mapping[str, object] | None = field(default=None)

    def __post_init__(self) -> None:
        object.__setattr__(self, "friction", float(self.friction))
        object.__setattr__(self, "objects", MappingProxyType(dict(self.objects)))
        object.__setattr__(self, "actions", tuple(self.actions))
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        if self.symbolic_plan is not None:
            object.__setattr__(self, "symbolic_plan", tuple(self.symbolic_plan))
        if self.learned is not None:
            object.__setattr__(self, "learned", tuple(self.learned))

    def with_actions(self, actions: Iterable[PlanAction], **record: Unpack[PlanRecord]) -> Plan:
        """This plan's world with ``actions`` (and the task's record fields in ``record``)."""
        return replace(self, actions=tuple(actions), **record)


# --------------------------------------------------------------------------------------------
# a plan's world from the planners' world
# --------------------------------------------------------------------------------------------
def mesh_reference(source: str) -> str:
    """The mesh reference of a plan for a model ``source``: a catalogue name, a package URL
    or (for a file elsewhere) its absolute path, made relative when the plan is written."""
    if source.startswith("catalogue:"):
        return source.removeprefix("catalogue:")
    return portable_reference(source, None)


def describe_gripper(gripper: Gripper, robot: Robot) -> GripperDescription:
    """A :class:`~midlevel.gripper.Gripper` as mounted on ``robot`` (in its URDF when the
    robot has no separate tool)."""
    tool = getattr(robot, "tool", None)
    speed = getattr(tool, "finger_speed", None)
    return GripperDescription(
        name=gripper.name,
        in_urdf=tool is None,
        min_width=gripper.min_width,
        max_width=gripper.max_width,
        jaw_axis=JAW_AXIS,
        finger_length=gripper.finger_length,
        pad_width=gripper.pad_width,
        flange_frame=None if tool is None else tool.flange_frame,
        T_flange_tcp=None if tool is None else tool.T_flange_tcp,
        # both fingers move: the jaw width changes twice as fast as a finger (a hand in the
        # URDF has its jaw joints' velocity limits there)
        max_width_speed=None if speed is None else 2.0 * float(speed),
        parts=tuple(
            GripperPart(
                part.name, part.finger_sign, part.T_tcp_part_closed, Mesh(part.vertices, part.faces)
            )
            for part in gripper.parts
        ),  # fmt: skip
    )


def describe_robot(
    robot: Robot, gripper: Gripper, spec: RobotSpec, setup: RobotSetup | None
) -> RobotDescription:
    """The plan's description of one arm: its URDF (a package URL when it lies in a package),
    TCP, base, joints, home, gripper as mounted, SRDF and computed collision pairs."""
    return RobotDescription(
        name=robot.name,
        urdf=portable_reference(robot.urdf_path, None),
        tcp_frame=robot.tcp_frame,
        T_world_base=robot.T_world_base,
        joint_names=tuple(robot.arm_joint_names),
        q_home=robot.q_home,
        gripper=describe_gripper(gripper, robot),
        config=spec.name if spec.urdf is None else None,
        srdf=None if robot.srdf_path is None else portable_reference(robot.srdf_path, None),
        disabled_collisions=setup.computed_pairs if setup is not None else frozenset(),
    )


def describe_world(world: World, goals: Iterable[str] | None = None) -> Plan:
    """The plan of ``world`` with no actions yet: robot, gripper, table, obstacles and
    objects, each body with its geometry.

    ``goals`` names the objects whose goal poses the plan is to reach (default: every object
    with a goal); the others are written without one, so the validator expects them where
    they start (a plan that reorients one object of a scene leaves the others alone)."""
    wanted = None if goals is None else set(goals)
    scene = world.scene
    description = describe_robot(world.robot, world.gripper, scene.robot, world.robot_setup)
    arms = None
    if len(world.arms) > 1:
        specs = {r.arm: r for r in scene.robots}
        arms = {
            name: describe_robot(setup.robot, setup.gripper, specs[name], setup)
            for name, setup in world.arms.items()
        }
    obstacles = []
    for o in scene.obstacles:
        model = world.obstacle_models[o.name]
        obstacles.append(
            ObstacleDescription(
                o.name,
                mesh_reference(model.source),
                o.T_world_obstacle,
                o.scale,
                Mesh(model.vertices, model.faces),
            )  # fmt: skip
        )
    objects = {}
    for name, spec in scene.objects.items():
        model = world.objects[name]
        keep_goal = spec.T_world_goal is not None and (wanted is None or name in wanted)
        objects[name] = ObjectDescription(
            mesh=mesh_reference(model.source),
            T_world_start=spec.T_world_start,
            T_world_goal=spec.T_world_goal if keep_goal else None,
            scale=spec.scale,
            geometry=Mesh(model.vertices, model.faces),
            goal_kind=spec.goal_kind,
            stability_margin=world.release_margin(name),
        )
    return Plan(
        robot=description,
        friction=scene.planner.mu,
        objects=objects,
        table_z=0.0,
        obstacles=tuple(obstacles),
        arms=arms,
    )
