"""The scene file (TOML): robot, planner parameters, obstacles, regrasp spots and the objects
to reorient with their start poses and goals (a pose or a stable placement); :func:`parse_scene`
validates one, :func:`scene_schema` is its JSON Schema."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import ConfigDict, Discriminator, Field, Tag, field_validator, model_validator
from pydantic_core import PydanticCustomError

from tamp.formats.common import (
    GOAL_TAGS,
    Name,
    NonNegative,
    Number,
    Pose4,
    Positive,
    StrictModel,
    Vec2,
    Vec3,
    json_schema,
    validate_model,
)

__all__ = [
    "SCENE_FORMAT",
    "PoseTable",
    "PlacementGoalTable",
    "GoalTable",
    "JointLimitEntry",
    "GripperUrdfEntry",
    "RobotSection",
    "ArmEntry",
    "PlannerSection",
    "ObstacleEntry",
    "RegraspEntry",
    "GraspRegionEntry",
    "ObjectEntry",
    "SceneFile",
    "parse_scene",
    "scene_schema",
]

#: The scene file version this code reads (``format = ...`` in a scene; optional).
SCENE_FORMAT = "reorient-scene/1"


class PoseTable(StrictModel):
    """A scene pose: ``{ xyz = [x, y, z], rpy = [roll, pitch, yaw] }`` (metres, radians,
    ``R = Rz(yaw) Ry(pitch) Rx(roll)``, both optional) or ``{ matrix = [[...] x 4] }``."""

    xyz: Vec3 | None = Field(default=None, description="position, metres")
    rpy: Vec3 | None = Field(default=None, description="roll, pitch, yaw, radians")
    matrix: Pose4 | None = Field(default=None, description="row-major 4x4 rigid transform")

    @model_validator(mode="after")
    def _one_form(self):
        if self.matrix is not None and (self.xyz is not None or self.rpy is not None):
            raise PydanticCustomError("pose_form", "give either matrix or xyz/rpy, not both", {})
        return self

    def transform(self) -> np.ndarray:
        """The ``(4, 4)`` float pose."""
        if self.matrix is not None:
            return np.array(self.matrix, dtype=np.float64)
        roll, pitch, yaw = self.rpy or (0.0, 0.0, 0.0)
        cr, sr, cp, sp, cy, sy = (
            math.cos(roll),
            math.sin(roll),
            math.cos(pitch),
            math.sin(pitch),
            math.cos(yaw),
            math.sin(yaw),
        )
        T = np.eye(4)
        T[:3, :3] = [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
        T[:3, 3] = self.xyz or (0.0, 0.0, 0.0)
        return T


class PlacementGoalTable(StrictModel):
    """A goal by stable placement: ``{ placement = K, xy = [x, y], yaw = θ, on = NAME }``.

    Placement ``K`` of the object (the index ``tamp placements OBJECT`` lists, with the
    scene's ``[planner] min_margin``), turned by ``yaw`` about the vertical through its centre
    of mass, with the centre of mass above ``xy``, resting on the table or, with ``on``,
    lowered from above onto the named obstacle (the floor of a box, the top of a block)."""

    placement: Annotated[int, Field(ge=0)] = Field(
        description="index of the placement, as `tamp placements OBJECT` lists them"
    )
    xy: Vec2 = Field(description="where the centre of mass goes, metres")
    yaw: Number = Field(default=0.0, description="turn about the vertical, radians")
    on: Name | None = Field(
        default=None, description="obstacle the object is lowered onto; default: the table"
    )


#: Keys only a goal by placement has (a pose has xyz, rpy or matrix).
_PLACEMENT_KEYS = ("placement", "xy", "on")


def _goal_form(value: Any) -> str:
    placement = isinstance(value, Mapping) and any(k in value for k in _PLACEMENT_KEYS)
    return GOAL_TAGS[1] if placement else GOAL_TAGS[0]


#: A goal: a pose table, or a placement table when it has a ``placement`` key.
GoalTable = Annotated[
    Annotated[PoseTable, Tag(GOAL_TAGS[0])] | Annotated[PlacementGoalTable, Tag(GOAL_TAGS[1])],
    Discriminator(_goal_form),
]


class JointLimitEntry(StrictModel):
    """``[robot.limits.JOINT]``: a joint's limits overriding the URDF's (each optional)."""

    lower: Number | None = Field(default=None, description="position, rad or m")
    upper: Number | None = Field(default=None, description="position, rad or m")
    velocity: Positive | None = Field(default=None, description="rad/s or m/s")
    acceleration: Positive | None = Field(default=None, description="rad/s^2 or m/s^2")

    @model_validator(mode="after")
    def _ordered(self):
        if self.lower is not None and self.upper is not None and self.lower >= self.upper:
            raise PydanticCustomError("limits", "lower must be below upper", {})
        return self


class GripperUrdfEntry(StrictModel):
    """``gripper = { urdf = ... }``: a parallel-jaw gripper given by its own URDF (its root
    link mounts on the arm's flange; prismatic finger joints, or one mimicking the other)."""

    urdf: Name = Field(description="gripper URDF: path relative to the scene file, or package URL")
    tcp_frame: Name | None = Field(
        default=None, description="the gripper's TCP link; default: between the finger pads"
    )
    finger_joints: list[Name] | None = Field(
        default=None, description="the prismatic finger joints; default: every prismatic joint"
    )
    name: Name | None = None


class RobotSection(StrictModel):
    """``[robot]``: a shipped configuration by ``name``, or any arm by ``urdf``.

    With ``urdf``, the gripper is mounted on ``flange`` (at ``T_flange_tcp``, default the
    gripper's own mount); a URDF that carries its hand gives ``tcp_frame`` instead."""

    name: Name | None = Field(
        default=None, description="shipped configuration: 'panda' (default) or 'ur5'"
    )
    urdf: Name | None = Field(
        default=None, description="URDF: path relative to the scene file, or package URL"
    )
    srdf: Name | None = Field(
        default=None,
        description="SRDF (disabled collision pairs, planning group, home state); default: "
        "a collision matrix computed from the URDF",
    )
    tcp_frame: Name | None = Field(
        default=None, description="TCP frame of a URDF that carries its own hand"
    )
    flange: Name | None = Field(default=None, description="URDF frame the gripper mounts on")
    T_flange_tcp: PoseTable | None = Field(
        default=None, description="the TCP in the flange frame; default: the gripper's mount"
    )
    gripper: Name | GripperUrdfEntry | None = Field(
        default=None,
        description="gripper model ('panda', 'robotiq85') or { urdf = ... }; default: the "
        "robot's own hand",
    )
    arm_joints: Annotated[list[Name], Field(min_length=1)] | None = Field(
        default=None,
        description="the planning joints; default: the SRDF's group, else the chain from the "
        "base link to the flange",
    )
    base: PoseTable | None = None
    home: list[Number] | None = Field(
        default=None,
        description="home joint values (rad or m); default: the SRDF's home state, else a "
        "collision-free configuration found and reported",
    )
    limits: dict[Name, JointLimitEntry] = Field(
        default={}, description="per joint, limits overriding the URDF's"
    )

    @model_validator(mode="after")
    def _one_robot(self):
        if self.urdf is None:
            for key in ("srdf", "tcp_frame", "flange", "T_flange_tcp", "arm_joints"):
                if getattr(self, key) is not None:
                    raise PydanticCustomError(
                        "robot", "{key} needs urdf (a shipped robot has its own)", {"key": key}
                    )
            if self.limits:
                raise PydanticCustomError("robot", "limits needs urdf", {})
            return self
        if self.name is not None:
            raise PydanticCustomError(
                "robot", "give name (a shipped robot) or urdf (your own), not both", {}
            )
        if self.tcp_frame is None and self.flange is None:
            raise PydanticCustomError(
                "robot",
                "a urdf needs flange (the frame the gripper mounts on) or tcp_frame (the TCP "
                "of a URDF that carries its hand)",
                {},
            )
        if self.tcp_frame is not None and self.flange is not None:
            raise PydanticCustomError(
                "robot",
                "give flange (a gripper mounted on it) or tcp_frame (a hand in the URDF), not both",
                {},
            )
        if self.tcp_frame is not None and self.T_flange_tcp is not None:
            raise PydanticCustomError("robot", "T_flange_tcp needs flange, not tcp_frame", {})
        if self.gripper is None:
            raise PydanticCustomError(
                "robot", "a urdf needs gripper (a catalogue name or { urdf = ... })", {}
            )
        return self


class ArmEntry(RobotSection):
    """``[[robots]]``: one arm of a scene with several, named ``arm`` (the name actions and
    plans give it), described as ``[robot]`` describes a single one (a shipped ``name``, or a
    ``urdf`` with its ``flange`` and ``gripper``), with its own ``base`` and ``home``."""

    arm: Name = Field(description="the arm's name, e.g. 'left' (actions and plans name it)")


class PlannerSection(StrictModel):
    """``[planner]``: mid-level parameters."""

    mu: Positive = Field(default=0.3, description="friction coefficient")
    omega: Positive = Field(default=0.05, description="length of the motion primitives, metres")
    seed: Annotated[int, Field(ge=0)] = 0
    robust_grasp_weight: NonNegative = Field(
        default=2.0,
        description="radians of arm motion the regrasp graph adds to a transfer per unit of "
        "a grasp's non-robustness (1 - its closure probability under pose noise); 0: motion "
        "alone chooses the grasps",
    )
    min_margin: NonNegative | None = Field(
        default=None,
        description="metres the centre of mass must project inside a placement's support "
        "polygon; default a thousandth of the object's radius (midlevel.placements)",
    )
    handover_cost: NonNegative = Field(
        default=20.0,
        description="several arms: the regrasp graph's cost of a handover between two arms "
        "(a transfer costs 100, a radian of motion 1)",
    )
    table_regrasp_cost: NonNegative = Field(
        default=20.0,
        description="several arms: the cost of a regrasp on the table (put down, picked up)",
    )
    handovers: bool = Field(
        default=True, description="several arms: whether the arms may hand the object over"
    )
    handover_poses: Annotated[int, Field(ge=1, le=64)] = Field(
        default=8, description="several arms: handover poses sampled per pair of arms"
    )


class ObstacleEntry(StrictModel):
    """``[[obstacles]]``: a static mesh in the world."""

    name: Name | None = None
    mesh: Name = Field(description="catalogue name or mesh file relative to the scene file")
    pose: PoseTable = PoseTable()
    scale: Positive = Field(default=1.0, description="uniform mesh scale (0.001 for millimetres)")


class RegraspEntry(StrictModel):
    """``[[regrasp]]``: a table spot where intermediate placements may be made."""

    xy: Vec2 = Field(description="position on the table, metres")
    yaw: Number = Field(default=0.0, description="radians")


class GraspRegionEntry(StrictModel):
    """``grasp_region``: a box in the object frame; the grasp that reaches the goal must have
    its TCP point (between the finger pads) inside it (a functional grasp, e.g. a handle)."""

    lower: Vec3 = Field(description="lowest corner, metres, object frame")
    upper: Vec3 = Field(description="highest corner, metres, object frame")
    axis: Vec3 | None = Field(
        default=None,
        description="closing direction of the fingers, object frame, either sign (e.g. "
        "across a handle); default: any",
    )
    max_angle_deg: Annotated[float, Field(gt=0.0, le=90.0)] = Field(
        default=20.0, description="how far the closing direction may tilt from axis, degrees"
    )
    applies: Literal["goal", "everywhere"] = Field(
        default="goal",
        description="goal: only the grasp that reaches the goal must lie in the box; "
        "everywhere: every grasp of the plan (regrasps included)",
    )

    @model_validator(mode="after")
    def _ordered(self):
        if any(lo >= hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise PydanticCustomError("box", "lower must be below upper on every axis", {})
        if self.axis is not None and all(abs(v) < 1e-9 for v in self.axis):
            raise PydanticCustomError("axis", "axis must not be zero", {})
        return self


class ObjectEntry(StrictModel):
    """``[objects.NAME]``: an object to reorient."""

    mesh: Name | None = Field(
        default=None, description="catalogue name or mesh file; default: NAME"
    )
    start: PoseTable
    goal: GoalTable | None = Field(
        default=None,
        description="a pose ({ xyz, rpy } or { matrix }) or a stable placement "
        "({ placement = K, xy = [x, y], yaw, on })",
    )
    backward: Vec3 = Field(
        default=[0.0, 0.0, 1.0], description="retraction direction at the goal (non-zero)"
    )
    scale: Positive = Field(default=1.0, description="uniform mesh scale (0.001 for millimetres)")
    goal_kind: Literal["place", "hold"] = Field(
        default="place",
        description="place: released at the goal (must rest stably); hold: kept in the hand "
        "at the goal (a tool at its working pose): the plan ends there, no release, no retreat",
    )
    grasp_region: GraspRegionEntry | None = Field(
        default=None,
        description="where the hand must hold the object at its goal; default: the "
        "catalogue's functional region for a held goal (the drill's handle), else anywhere",
    )
    use: Vec3 | None = Field(
        default=None,
        description="with goal_kind = 'hold': a use motion at the goal, the held object moved "
        "straight by this displacement (metres, object frame) and back (e.g. a drill advancing "
        "10 mm along its bit)",
    )

    @model_validator(mode="after")
    def _use_needs_hold(self):
        if self.use is not None:
            if self.goal_kind != "hold":
                raise PydanticCustomError(
                    "use", "a use motion needs goal_kind = 'hold' (the tool stays in the hand)", {}
                )
            n = math.sqrt(sum(v * v for v in self.use))
            if not 1e-4 <= n <= 0.1:
                raise PydanticCustomError(
                    "use",
                    "the use motion must move between 0.1 mm and 100 mm, got {n} m",
                    {"n": f"{n:.3g}"},
                )
        return self

    @field_validator("backward")
    @classmethod
    def _non_zero(cls, v):
        if float(np.linalg.norm(v)) < 1e-9:
            raise PydanticCustomError("zero_vector", "expected a non-zero direction", {})
        return v


class SceneFile(StrictModel):
    """A scene file (TOML)."""

    model_config = ConfigDict(title="reorient-tamp scene file")

    format: Literal["reorient-scene/1"] | None = Field(
        default=None, description=f"file format version; absent means {SCENE_FORMAT!r}"
    )
    robot: RobotSection | None = Field(default=None, description="the robot (one arm)")
    robots: list[ArmEntry] = Field(
        default=[], description="several arms, each named by its arm key (instead of robot)"
    )
    planner: PlannerSection = PlannerSection()
    obstacles: list[ObstacleEntry] = []
    regrasp: list[RegraspEntry] = []
    objects: dict[Name, ObjectEntry] = {}

    @model_validator(mode="after")
    def _arms(self):
        if self.robot is not None and self.robots:
            raise PydanticCustomError(
                "robots", "give [robot] (one arm) or [[robots]] (several), not both", {}
            )
        names = [a.arm for a in self.robots]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise PydanticCustomError(
                "robots", "arm names must differ: {names} given twice", {"names": ", ".join(twice)}
            )
        return self

    @model_validator(mode="before")
    @classmethod
    def _version(cls, data: Any) -> Any:
        if isinstance(data, Mapping) and "format" in data and data["format"] != SCENE_FORMAT:
            raise PydanticCustomError(
                "version",
                "{text}",
                {
                    "text": f"unknown scene format {data['format']!r} "
                    f"(this version reads {SCENE_FORMAT!r})"
                },
            )
        return data


def parse_scene(data: object, label: str = "scene") -> SceneFile:
    """Validate parsed TOML ``data`` as a scene file; ``label`` names the file in errors.

    Raises:
        InputError: one line naming the file, the key path and the problem.
    """
    return validate_model(SceneFile, data, label, "toml")


def scene_schema() -> dict:
    """The JSON Schema of scene files (:data:`SCENE_FORMAT`)."""
    return json_schema(SceneFile, SCENE_FORMAT)
