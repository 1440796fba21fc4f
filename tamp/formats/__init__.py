"""The file formats of the project, each defined once: scene TOML files, plan JSON files and
the geometry declarations of plain PDDL domains (``geometry.toml``).

Every format is a tree of typed, strict models (pydantic v2): unknown keys are errors that name
the key path and the nearest valid key, wrong types and shapes name the path and the expected
type, and a pose that is not a rigid transform names the pose and what is wrong with it. Every
such problem is one :class:`~lowlevel.errors.InputError` line, e.g.::

    scene.toml: objects.item_1.backwards: unknown key (did you mean 'backward'?)
    scene.toml: planner.omega: expected a finite number, got inf

Scene loading (:func:`tamp.core.scene.load_scene`), plan writing (:func:`tamp.core.plan_io.write_plan`)
and plan reading (:func:`tamp.core.plan_io.read_plan`, :func:`tamp.checks.validate.validate_plan`) go
through these models; ``tamp schema scene|plan`` prints their JSON Schemas.

Versions: a scene file may say ``format = "reorient-scene/1"`` (:data:`SCENE_FORMAT`; absent
means the current version); a plan file must say ``"format": "reorient-plan/5"``
(:data:`PLAN_FORMAT`). Any other version is an error naming the versions.

References in plans (robot URDFs, mesh files) are portable (:func:`portable_reference`,
:func:`resolve_reference`): a catalogue name (``"puzzle_l"``), a package URL into the installed
example-robot-data share folder
(``package://example-robot-data/robots/panda_description/urdf/panda.urdf``) or a path relative
to the plan file's folder.

This module is pure parsing: it depends on numpy, pydantic and :mod:`lowlevel.errors` only, so
the validator reads plans without the planners' models.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    ValidationError,
    field_validator,
    model_validator,
)
from pydantic_core import PydanticCustomError

from lowlevel.errors import InputError
from tamp.formats.paths import PACKAGE_SCHEME as _PACKAGE
from tamp.formats.paths import example_robot_data_share
from tamp.formats.paths import resolve_reference as _resolve

__all__ = [
    "StrictModel",
    "PlacementGoalTable",
    "SCENE_FORMAT",
    "PLAN_FORMAT",
    "PLAN_FORMATS_KNOWN",
    "KEYPOSE_KIND_NAMES",
    "SEGMENT_KIND_NAMES",
    "MESH_SUFFIXES",
    "RIGID_TOL",
    "PoseTable",
    "RobotSection",
    "PlannerSection",
    "ObstacleEntry",
    "RegraspEntry",
    "GraspRegionEntry",
    "ObjectEntry",
    "SceneFile",
    "GEOMETRY_FORMAT",
    "GeometricActionEntry",
    "GeometryFile",
    "parse_geometry",
    "geometry_schema",
    "PlanMesh",
    "PlanGripperPart",
    "PlanGripper",
    "PlanRobot",
    "PlanObstacle",
    "PlanWorld",
    "PlanObject",
    "PlanGrasp",
    "PlanKeyPose",
    "PlanSegment",
    "PlanTrajectory",
    "PlanAction",
    "PlanLearnedFact",
    "PlanPddl",
    "PlanHeader",
    "PlanFile",
    "parse_scene",
    "parse_plan",
    "parse_plan_header",
    "parse_plan_action",
    "check_plan_version",
    "scene_schema",
    "plan_schema",
    "format_validation_error",
    "rigid_problem",
    "example_robot_data_share",
    "portable_reference",
    "resolve_reference",
    "is_mesh_file",
]

#: The scene file version this code reads (``format = ...`` in a scene; optional).
SCENE_FORMAT = "reorient-scene/1"
#: The geometry declaration version this code reads (``format = ...``; optional).
GEOMETRY_FORMAT = "reorient-geometry/1"
#: The plan file version this code writes and reads.
PLAN_FORMAT = "reorient-plan/5"
#: Plan versions that existed; only :data:`PLAN_FORMAT` is read.
PLAN_FORMATS_KNOWN = (
    "reorient-plan/1",
    "reorient-plan/2",
    "reorient-plan/3",
    "reorient-plan/4",
    PLAN_FORMAT,
)
#: Key-pose kinds (the values of :class:`midlevel.keyposes.KeyPoseKind`).
KEYPOSE_KIND_NAMES = (
    "home", "pregrasp", "grasp", "lift", "lower", "place", "release", "hold", "use"
)  # fmt: skip
#: Trajectory segment (motion primitive) kinds (the values of
#: :class:`lowlevel.trajectory.SegmentKind`).
SEGMENT_KIND_NAMES = ("cartesian", "free", "gripper")
#: File suffixes that make a mesh reference a file (anything else is a catalogue name).
MESH_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".glb")
#: Largest deviation of ``R^T R`` from the identity, and of the last row from ``[0, 0, 0, 1]``,
#: accepted in a pose matrix (dimensionless).
RIGID_TOL = 1e-5

_ERD = "example-robot-data"

# --------------------------------------------------------------------------------------------
# field types
# --------------------------------------------------------------------------------------------
Number = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(allow_inf_nan=False, gt=0)]
NonNegative = Annotated[float, Field(allow_inf_nan=False, ge=0)]


def _exactly(n: int):
    """A before-validator: a list must have exactly ``n`` entries."""

    def check(v: Any) -> Any:
        if isinstance(v, list) and len(v) != n:
            raise PydanticCustomError(
                "length", "expected exactly {n} values, got {m}", {"n": n, "m": len(v)}
            )
        return v

    return BeforeValidator(check)


Vec2 = Annotated[list[Number], Field(min_length=2, max_length=2), _exactly(2)]
Vec3 = Annotated[list[Number], Field(min_length=3, max_length=3), _exactly(3)]
Row4 = Annotated[list[Number], Field(min_length=4, max_length=4), _exactly(4)]
Matrix4 = Annotated[
    list[Row4],
    Field(min_length=4, max_length=4, description="row-major 4x4 rigid transform (metres)"),
    _exactly(4),
]
Name = Annotated[str, Field(min_length=1)]
KeyPoseKindName = Literal[
    "home", "pregrasp", "grasp", "lift", "lower", "place", "release", "hold", "use"
]
SegmentKindName = Literal["cartesian", "free", "gripper"]


def rigid_problem(T: np.ndarray, tol: float = RIGID_TOL) -> str:
    """Why the ``(4, 4)`` float matrix ``T`` is not a rigid transform ('' when it is)."""
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        return f"expected a 4x4 matrix, got shape {T.shape}"
    if not np.all(np.isfinite(T)):
        return "contains NaN or inf"
    if np.max(np.abs(T[3] - [0.0, 0.0, 0.0, 1.0])) > tol:
        return f"last row must be [0, 0, 0, 1], got {T[3].tolist()}"
    R = T[:3, :3]
    dev = float(np.max(np.abs(R.T @ R - np.eye(3))))
    if dev > tol:
        scales = np.linalg.svd(R, compute_uv=False)
        if np.max(np.abs(scales - 1.0)) > tol:
            what = "scale" if np.ptp(scales) <= tol else "scale or skew"
            return (
                f"rotation part has {what} (singular values "
                f"{', '.join(f'{s:.4g}' for s in scales)}, expected 1)"
            )
        return f"rotation part is not orthonormal (R^T R deviates from I by {dev:.3g})"
    if np.linalg.det(R) < 0:
        return "rotation part is a reflection (determinant -1)"
    return ""


def _rigid(rows: list[list[float]]) -> list[list[float]]:
    problem = rigid_problem(np.array(rows, dtype=np.float64))
    if problem:
        raise PydanticCustomError(
            "not_rigid", "not a rigid transform: {problem}", {"problem": problem}
        )
    return rows


#: A rigid 4x4 pose matrix (validated by :func:`rigid_problem`).
Pose4 = Annotated[Matrix4, AfterValidator(_rigid)]


# --------------------------------------------------------------------------------------------
# strict base model: unknown keys named with the nearest valid key
# --------------------------------------------------------------------------------------------
class StrictModel(BaseModel):
    """Base of every file format's models: unknown keys are errors naming the nearest valid
    key, values are not coerced, models are frozen."""

    model_config = ConfigDict(extra="forbid", strict=True, populate_by_name=False, frozen=True)

    @model_validator(mode="before")
    @classmethod
    def _known_keys(cls, data: Any) -> Any:
        if isinstance(data, Mapping):
            known = [f.alias or n for n, f in cls.model_fields.items()]
            for key in data:
                if key not in known:
                    close = difflib.get_close_matches(str(key), known, n=1, cutoff=0.6)
                    hint = (
                        f"did you mean {close[0]!r}?"
                        if close
                        else f"valid keys: {', '.join(known)}"
                    )
                    raise PydanticCustomError(
                        "unknown_key", "unknown key ({hint})", {"key": str(key), "hint": hint}
                    )
        return data


# --------------------------------------------------------------------------------------------
# scene files
# --------------------------------------------------------------------------------------------
class PoseTable(StrictModel):
    """A scene pose: ``{ xyz = [x, y, z], rpy = [roll, pitch, yaw] }`` (metres, radians,
    ``R = Rz(yaw) Ry(pitch) Rx(roll)``, both optional) or ``{ matrix = [[...] x 4] }``."""

    xyz: Vec3 | None = Field(None, description="position, metres")
    rpy: Vec3 | None = Field(None, description="roll, pitch, yaw, radians")
    matrix: Pose4 | None = Field(None, description="row-major 4x4 rigid transform")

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
    yaw: Number = Field(0.0, description="turn about the vertical, radians")
    on: Name | None = Field(
        None, description="obstacle the object is lowered onto; default: the table"
    )


#: Tags of the two forms of a goal (dropped from error locations).
_GOAL_TAGS = ("goal-pose", "goal-placement")


def _goal_form(value: Any) -> str:
    return _GOAL_TAGS[1] if isinstance(value, Mapping) and "placement" in value else _GOAL_TAGS[0]


#: A goal: a pose table, or a placement table when it has a ``placement`` key.
GoalTable = Annotated[
    Annotated[PoseTable, Tag(_GOAL_TAGS[0])] | Annotated[PlacementGoalTable, Tag(_GOAL_TAGS[1])],
    Discriminator(_goal_form),
]


class RobotSection(StrictModel):
    """``[robot]``: a shipped configuration by ``name``, or any ``urdf`` with its ``tcp_frame``."""

    name: Name = Field("panda", description="shipped configuration: 'panda' or 'ur5'")
    urdf: Name | None = Field(None, description="URDF path relative to the scene file")
    tcp_frame: Name | None = None
    gripper: Name | None = Field(
        None, description="gripper model ('panda', 'robotiq85'); default: the robot's own hand"
    )
    base: PoseTable | None = None
    home: list[Number] | None = Field(None, description="home joint angles, radians")


class PlannerSection(StrictModel):
    """``[planner]``: mid-level parameters."""

    mu: Positive = Field(0.3, description="friction coefficient")
    omega: Positive = Field(0.05, description="length of the motion primitives, metres")
    seed: Annotated[int, Field(ge=0)] = 0
    robust_grasp_weight: NonNegative = Field(
        2.0,
        description="radians of arm motion the regrasp graph adds to a transfer per unit of "
        "a grasp's non-robustness (1 - its closure probability under pose noise); 0: motion "
        "alone chooses the grasps",
    )
    min_margin: NonNegative | None = Field(
        None,
        description="metres the centre of mass must project inside a placement's support "
        "polygon; default a thousandth of the object's radius (midlevel.placements)",
    )


class ObstacleEntry(StrictModel):
    """``[[obstacles]]``: a static mesh in the world."""

    name: Name | None = None
    mesh: Name = Field(description="catalogue name or mesh file relative to the scene file")
    pose: PoseTable = PoseTable()
    scale: Positive = Field(1.0, description="uniform mesh scale (0.001 for millimetres)")


class RegraspEntry(StrictModel):
    """``[[regrasp]]``: a table spot where intermediate placements may be made."""

    xy: Vec2 = Field(description="position on the table, metres")
    yaw: Number = Field(0.0, description="radians")


class GraspRegionEntry(StrictModel):
    """``grasp_region``: a box in the object frame; the grasp that reaches the goal must have
    its TCP point (between the finger pads) inside it (a functional grasp, e.g. a handle)."""

    lower: Vec3 = Field(description="lowest corner, metres, object frame")
    upper: Vec3 = Field(description="highest corner, metres, object frame")
    axis: Vec3 | None = Field(
        None,
        description="closing direction of the fingers, object frame, either sign (e.g. "
        "across a handle); default: any",
    )
    max_angle_deg: Annotated[float, Field(gt=0.0, le=90.0)] = Field(
        20.0, description="how far the closing direction may tilt from axis, degrees"
    )
    applies: Literal["goal", "everywhere"] = Field(
        "goal",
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

    mesh: Name | None = Field(None, description="catalogue name or mesh file; default: NAME")
    start: PoseTable
    goal: GoalTable | None = Field(
        None,
        description="a pose ({ xyz, rpy } or { matrix }) or a stable placement "
        "({ placement = K, xy = [x, y], yaw, on })",
    )
    backward: Vec3 = Field(
        [0.0, 0.0, 1.0], description="retraction direction at the goal (non-zero)"
    )
    scale: Positive = Field(1.0, description="uniform mesh scale (0.001 for millimetres)")
    goal_kind: Literal["place", "hold"] = Field(
        "place",
        description="place: released at the goal (must rest stably); hold: kept in the hand "
        "at the goal (a tool at its working pose): the plan ends there, no release, no retreat",
    )
    grasp_region: GraspRegionEntry | None = Field(
        None,
        description="where the hand must hold the object at its goal; default: the "
        "catalogue's functional region for a held goal (the drill's handle), else anywhere",
    )
    use: Vec3 | None = Field(
        None,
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
        None, description=f"file format version; absent means {SCENE_FORMAT!r}"
    )
    robot: RobotSection = RobotSection()
    planner: PlannerSection = PlannerSection()
    obstacles: list[ObstacleEntry] = []
    regrasp: list[RegraspEntry] = []
    objects: dict[Name, ObjectEntry] = {}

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


# --------------------------------------------------------------------------------------------
# geometry declarations (geometry.toml beside a plain PDDL domain, read by tamp.core.compile)
# --------------------------------------------------------------------------------------------
class GeometricActionEntry(StrictModel):
    """``[actions.NAME]``: a geometric action of the domain."""

    object: Name = Field(
        description="the action's parameter naming the scene object it moves, e.g. '?o'; its "
        "goal is that object's goal in scene.toml"
    )
    kind: Literal["place", "insert", "hold"] = Field(
        description="place: released at its goal, lowered from above; insert: released at its "
        "goal, moved in along the object's backward direction (an assembly); hold: kept in the "
        "hand at its goal (the scene's goal_kind = 'hold')"
    )


class GeometryFile(StrictModel):
    """A geometry declaration (TOML): which actions of a plain PDDL domain are geometric."""

    model_config = ConfigDict(title="reorient-tamp geometry declaration")

    format: Literal["reorient-geometry/1"] | None = Field(
        None, description=f"file format version; absent means {GEOMETRY_FORMAT!r}"
    )
    actions: dict[Name, GeometricActionEntry] = Field(
        min_length=1, description="the geometric actions, by their name in the domain"
    )

    @model_validator(mode="before")
    @classmethod
    def _version(cls, data: Any) -> Any:
        if isinstance(data, Mapping) and "format" in data and data["format"] != GEOMETRY_FORMAT:
            raise PydanticCustomError(
                "version",
                "{text}",
                {
                    "text": f"unknown geometry format {data['format']!r} "
                    f"(this version reads {GEOMETRY_FORMAT!r})"
                },
            )
        return data


# --------------------------------------------------------------------------------------------
# plan files
# --------------------------------------------------------------------------------------------
class PlanMesh(StrictModel):
    """A triangle mesh written into the plan, so that checkers rebuild the geometry from the
    file alone: ``vertices`` ``(n, 3)`` metres in the body's own frame (scale applied),
    ``faces`` ``(m, 3)`` vertex indices, outward winding."""

    vertices: Annotated[list[Vec3], Field(min_length=4)]
    faces: Annotated[
        list[Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=3, max_length=3)]],
        Field(min_length=4),
    ]

    @model_validator(mode="after")
    def _indices(self):
        n = len(self.vertices)
        for i, face in enumerate(self.faces):
            if max(face) >= n:
                raise PydanticCustomError(
                    "index",
                    "faces[{i}] refers to vertex {v}, but there are {n} vertices",
                    {"i": i, "v": max(face), "n": n},
                )
        return self

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(vertices (n, 3) float, faces (m, 3) int)``."""
        return np.asarray(self.vertices, dtype=np.float64), np.asarray(self.faces, dtype=np.int64)


class PlanGripperPart(StrictModel):
    """One rigid part of the gripper. Its pose in the TCP frame at jaw width ``w`` (m) is
    ``T_tcp_part_closed`` translated by ``finger_sign * w / 2`` along the gripper's
    ``jaw_axis`` (``finger_sign`` 0: the part does not move)."""

    name: Name
    finger_sign: Literal[-1, 0, 1] = 0
    T_tcp_part_closed: Pose4
    geometry: PlanMesh


class PlanGripper(StrictModel):
    """``robot.gripper``: the parallel-jaw gripper as the planners modelled it.

    ``in_urdf``: the hand is part of the robot's URDF (the Panda's; its fingers are the jaw
    joints); otherwise it is mounted on ``flange_frame`` at ``T_flange_tcp`` and ``parts`` are
    its whole collision geometry. ``parts`` always describe the finger pads that touch the
    object.
    """

    name: Name
    in_urdf: bool
    min_width: NonNegative = Field(description="smallest jaw opening, metres")
    max_width: Positive = Field(description="stroke: the fully open jaw distance, metres")
    jaw_axis: Vec3 = Field(description="closing direction in the TCP frame (unit)")
    finger_length: Positive = Field(description="pad length along the approach axis, metres")
    pad_width: Positive = Field(description="pad width across the approach axis, metres")
    flange_frame: Name | None = Field(None, description="URDF frame the gripper is mounted on")
    T_flange_tcp: Pose4 | None = Field(None, description="the TCP in the flange frame")
    parts: Annotated[list[PlanGripperPart], Field(min_length=1)]
    max_width_speed: Positive | None = Field(
        None,
        description="fastest jaw width change, m/s (optional; for a gripper in the URDF the "
        "jaw joints' velocity limit is used)",
    )

    @field_validator("jaw_axis")
    @classmethod
    def _unit(cls, v):
        norm = float(np.linalg.norm(v))
        if abs(norm - 1.0) > 1e-6:
            raise PydanticCustomError(
                "unit_vector", "expected a unit vector, got length {n}", {"n": f"{norm:.6g}"}
            )
        return v

    @model_validator(mode="after")
    def _mount(self):
        if not self.in_urdf and (self.flange_frame is None or self.T_flange_tcp is None):
            raise PydanticCustomError(
                "mount", "a gripper not in the URDF needs flange_frame and T_flange_tcp", {}
            )
        if self.min_width > self.max_width:
            raise PydanticCustomError("widths", "min_width is larger than max_width", {})
        return self


class PlanRobot(StrictModel):
    """``robot``: which robot, where; ``urdf`` is a package URL or a path relative to the plan."""

    name: Name
    urdf: str | None = None
    tcp_frame: Name
    base_pose: Pose4
    joint_names: Annotated[list[Name], Field(min_length=1)]
    home: list[Number] | None = None
    gripper: PlanGripper
    config: Name | None = Field(None, description="shipped configuration, or null for urdf")


class PlanObstacle(StrictModel):
    name: Name
    mesh: Name = Field(description="catalogue name, package URL or path relative to the plan")
    pose: Pose4
    scale: Positive = 1.0
    geometry: PlanMesh = Field(description="the mesh as planned, in the obstacle frame")


class PlanWorld(StrictModel):
    table_z: Number | None = Field(0.0, description="table height, metres; null: no table")
    friction: Positive = Field(description="friction coefficient the plan assumes (scene mu)")
    obstacles: list[PlanObstacle] = []


class PlanObject(StrictModel):
    """An object of the plan. An object with a ``goal_pose`` must end there, whatever the
    actions (``reorient-plan/5``: an empty action list reaches no goal); one without stays at
    ``start_pose`` unless an action moves it (an object a plan leaves alone has no goal in
    it)."""

    mesh: Name = Field(description="catalogue name, package URL or path relative to the plan")
    start_pose: Pose4
    goal_pose: Pose4 | None = Field(None, description="where the plan must leave the object")
    scale: Positive = 1.0
    geometry: PlanMesh = Field(description="the mesh as planned, in the object frame")
    goal_kind: Literal["place", "hold"] = Field(
        "place", description="place: released at the goal; hold: kept in the hand there"
    )
    stability_margin: NonNegative | None = Field(
        None,
        description="metres the centre of mass must project inside the support polygon at "
        "every release of this object (the planner's minimum margin); absent: 2 mm",
    )


class PlanGrasp(StrictModel):
    grasp: Pose4 = Field(description="T_object_tcp")
    width: NonNegative = Field(description="jaw width, metres")


class PlanKeyPose(StrictModel):
    kind: KeyPoseKindName
    q: Annotated[list[Number], Field(min_length=1)] = Field(description="arm joints, radians")
    gripper_width: NonNegative = Field(description="metres")
    object_pose: Pose4
    tcp_pose: Pose4
    holding: bool
    node: str = ""
    grasp: int = -1


class PlanSegment(StrictModel):
    """One trajectory segment between key poses ``from`` and ``to`` (waypoints ``start`` to
    ``end``), with the planner's statistics."""

    from_: int = Field(alias="from", ge=0)
    to: int = Field(ge=0)
    kind: SegmentKindName
    start: int = Field(ge=0)
    end: int = Field(ge=0)
    planning_time_s: NonNegative | None = None
    method: str | None = None
    n_validity_checks: int | None = None
    length_before_simplify: NonNegative | None = None
    length_after_simplify: NonNegative | None = None


class PlanTrajectory(StrictModel):
    """Per waypoint: joints ``q`` (radians), jaw width (m), holding flag, transfer index (-1
    when not holding), key pose index (-1 between key poses), time (s, or null)."""

    q: Annotated[list[Annotated[list[Number], Field(min_length=1)]], Field(min_length=2)]
    gripper_width: list[NonNegative]
    holding: list[bool]
    transfer: list[int]
    keypose: list[int]
    times: list[Number] | None = None
    segments: list[PlanSegment]

    @model_validator(mode="after")
    def _lengths(self):
        k = len(self.q)
        n = len(self.q[0])
        for i, row in enumerate(self.q):
            if len(row) != n:
                raise PydanticCustomError(
                    "ragged",
                    "q[{i}] has {m} joints, q[0] has {n}",
                    {"i": i, "m": len(row), "n": n},
                )
        for key in ("gripper_width", "holding", "transfer", "keypose", "times"):
            v = getattr(self, key)
            if v is not None and len(v) != k:
                raise PydanticCustomError(
                    "length",
                    "{key}: expected {k} values (one per waypoint), got {m}",
                    {"key": key, "k": k, "m": len(v)},
                )
        return self


class PlanAction(StrictModel):
    """One action: the object it moves, its grasps, key poses and (optional) trajectory."""

    name: Name
    object: Name
    regrasps: Annotated[int, Field(ge=0)]
    path: list[str] = []
    grasp_ids: list[int] | None = None
    grasps: list[PlanGrasp]
    keyposes: Annotated[list[PlanKeyPose], Field(min_length=2)]
    trajectory: PlanTrajectory | None = None
    timings: dict[str, Number] | None = None


class PlanLearnedFact(StrictModel):
    text: str
    pddl: str
    round: int


class PlanPddl(StrictModel):
    """``pddl``: the task as solved, so that any PDDL tool replays ``symbolic_plan``: the
    domain and the problem with every learned object and fact written in."""

    domain: Annotated[str, Field(min_length=1)]
    problem: Annotated[str, Field(min_length=1)]


class PlanHeader(StrictModel):
    """Everything of a plan file but its actions (read once per plan by the validator)."""

    format: Literal["reorient-plan/5"]
    robot: PlanRobot
    world: PlanWorld
    objects: dict[Name, PlanObject]
    actions: list[Any]
    object: Name | None = Field(None, description="one-action plans: the action's object")
    regrasps: int | None = None
    keyposes: list[Any] | None = None
    symbolic_plan: list[str] | None = None
    pddl: PlanPddl | None = None
    learned: list[PlanLearnedFact] | None = None
    rounds: int | None = None
    timings: dict[str, Number | dict[str, Number]] | None = None


class PlanFile(PlanHeader):
    """A plan file (JSON): robot, world, objects, actions."""

    model_config = ConfigDict(title="reorient-tamp plan file")

    actions: list[PlanAction]
    keyposes: list[PlanKeyPose] | None = Field(
        None, description="one-action plans: the action's key poses"
    )


# --------------------------------------------------------------------------------------------
# error messages
# --------------------------------------------------------------------------------------------
def _loc(parts: Sequence[object]) -> str:
    out = ""
    for p in parts:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


def _show(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        return f"an array of {len(value)}"
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _message(err: Mapping, style: str) -> tuple[list[object], str]:
    """The location and the one-line message of one pydantic error."""
    loc = [p for p in err.get("loc", ()) if not (isinstance(p, str) and p.startswith("function-"))]
    loc = [p for p in loc if p not in ("list[...]", *_GOAL_TAGS)]
    kind = err.get("type", "")
    got = err.get("input")
    ctx = err.get("ctx") or {}
    table = "table" if style == "toml" else "object"
    if kind == "unknown_key":
        return loc + [ctx.get("key", "?")], f"unknown key ({ctx.get('hint', '')})"
    if kind == "missing":
        return loc, "missing required key"
    if kind in ("float_type", "float_parsing"):
        return loc, f"expected a number, got {_show(got)}"
    if kind == "finite_number":
        return loc, f"expected a finite number, got {_show(got)}"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return loc, f"expected an integer, got {_show(got)}"
    if kind in ("string_type", "string_too_short"):
        return loc, (
            "expected a non-empty string" if kind == "string_too_short" else
            f"expected a string, got {_show(got)}"
        )  # fmt: skip
    if kind == "bool_type":
        return loc, f"expected true or false, got {_show(got)}"
    if kind in ("list_type", "tuple_type"):
        if style == "toml" and isinstance(got, Mapping) and loc and isinstance(loc[-1], str):
            name = loc[-1]
            return loc, (
                f"expected an array of tables: write [[{name}]] for each entry, not [{name}]"
            )
        return loc, f"expected an array, got {_show(got)}"
    if kind in ("too_short", "too_long"):
        lo, hi = ctx.get("min_length"), ctx.get("max_length")
        n = ctx.get("actual_length")
        if kind == "too_long" and n is None and isinstance(got, list | tuple):
            n = len(got)
        want = (
            f"exactly {hi}"
            if lo is not None and lo == hi
            else (f"at least {lo}" if kind == "too_short" else f"at most {hi}")
        )
        return loc, f"expected {want} values, got {n}"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return loc, f"expected a {table}, got {_show(got)}"
    if kind in ("greater_than", "greater_than_equal", "less_than", "less_than_equal"):
        op = {"greater_than": ">", "greater_than_equal": ">=", "less_than": "<"}.get(kind, "<=")
        bound = next(iter(ctx.values()), "?")
        return loc, f"must be {op} {bound:g}, got {_show(got)}" if isinstance(
            bound, int | float
        ) else f"must be {op} {bound}, got {_show(got)}"
    if kind == "literal_error":
        return loc, f"expected one of {ctx.get('expected', '?')}, got {_show(got)}"
    return loc, str(err.get("msg", kind))


def format_validation_error(
    exc: ValidationError, label: str, style: str = "toml", prefix: Sequence[object] = ()
) -> str:
    """One line for the first error of ``exc``: ``label: key.path: what is wrong``."""
    errors = exc.errors(include_url=False)
    loc, msg = _message(errors[0], style)
    where = _loc([*prefix, *loc])
    more = f" (and {len(errors) - 1} more problem(s))" if len(errors) > 1 else ""
    return f"{label}: {where}: {msg}{more}" if where else f"{label}: {msg}{more}"


def _validate(model: type[BaseModel], data: object, label: str, style: str, prefix=()):
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, label, style, prefix)) from None


# --------------------------------------------------------------------------------------------
# entry points
# --------------------------------------------------------------------------------------------
def parse_scene(data: object, label: str = "scene") -> SceneFile:
    """Validate parsed TOML ``data`` as a scene file; ``label`` names the file in errors.

    Raises:
        InputError: one line naming the file, the key path and the problem.
    """
    return _validate(SceneFile, data, label, "toml")


def parse_geometry(data: object, label: str = "geometry.toml") -> GeometryFile:
    """Validate parsed TOML ``data`` as a geometry declaration; ``label`` names the file.

    Raises:
        InputError: one line naming the file, the key path and the problem.
    """
    return _validate(GeometryFile, data, label, "toml")


def check_plan_version(data: object, label: str = "plan") -> None:
    """Raise :class:`InputError` unless ``data`` is a JSON object of :data:`PLAN_FORMAT`."""
    if not isinstance(data, Mapping):
        raise InputError(f"{label}: not a plan file (expected a JSON object)")
    got = data.get("format")
    if got == PLAN_FORMAT:
        return
    if got in PLAN_FORMATS_KNOWN:
        raise InputError(
            f"{label}: plan format {got!r} is no longer read (this version reads "
            f"{PLAN_FORMAT!r}); plan the task again to write it in the current format"
        )
    if got is None:
        raise InputError(f"{label}: not a plan file (no 'format' key; expected {PLAN_FORMAT!r})")
    raise InputError(
        f"{label}: not a plan file of a known version: format {got!r} (this version reads "
        f"{PLAN_FORMAT!r})"
    )


def parse_plan_header(data: object, label: str = "plan") -> PlanHeader:
    """The version, robot, world and objects of a plan (its actions unparsed)."""
    check_plan_version(data, label)
    return _validate(PlanHeader, data, label, "json")


def parse_plan_action(data: object, index: int, label: str = "plan") -> PlanAction:
    """Action ``index`` of a plan; errors name ``actions[index]...``."""
    return _validate(PlanAction, data, label, "json", prefix=("actions", index))


def parse_plan(data: object, label: str = "plan") -> PlanFile:
    """A whole plan file."""
    check_plan_version(data, label)
    return _validate(PlanFile, data, label, "json")


def _schema(model: type[BaseModel], version: str) -> dict:
    out = model.model_json_schema(by_alias=True)
    out["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    out["$id"] = f"urn:reorient-tamp:{version}"
    return out


def scene_schema() -> dict:
    """The JSON Schema of scene files (:data:`SCENE_FORMAT`)."""
    return _schema(SceneFile, SCENE_FORMAT)


def plan_schema() -> dict:
    """The JSON Schema of plan files (:data:`PLAN_FORMAT`)."""
    return _schema(PlanFile, PLAN_FORMAT)


def geometry_schema() -> dict:
    """The JSON Schema of geometry declarations (:data:`GEOMETRY_FORMAT`)."""
    return _schema(GeometryFile, GEOMETRY_FORMAT)


# --------------------------------------------------------------------------------------------
# portable references
# --------------------------------------------------------------------------------------------
def is_mesh_file(ref: str) -> bool:
    """Whether a mesh reference names a file (by its suffix) rather than a catalogue entry."""
    return ref.lower().endswith(MESH_SUFFIXES)


def portable_reference(path: str | os.PathLike, base_dir: str | os.PathLike | None) -> str:
    """How a plan stores the file ``path``: a package URL when it lies in the
    example-robot-data share folder, else a path relative to ``base_dir`` (the plan's folder),
    or the absolute path when ``base_dir`` is None."""
    p = Path(path)
    if str(path).startswith(_PACKAGE):
        return str(path)
    p = p.resolve()
    share = example_robot_data_share()
    if share is not None and p.is_relative_to(share):
        return f"{_PACKAGE}{_ERD}/{p.relative_to(share).as_posix()}"
    if base_dir is None:
        return str(p)
    return Path(os.path.relpath(p, Path(base_dir).resolve())).as_posix()


def resolve_reference(
    ref: str, base_dir: str | os.PathLike | None, field: str = "file reference"
) -> Path:
    """The file a plan reference names: a package URL, or a path relative to ``base_dir``
    (:func:`tamp.formats.paths.resolve_reference`, the one resolver of the CLI, the service and plan
    files: checked against the process's file access, none in the CLI).

    Raises:
        InputError: an unknown package, example-robot-data not installed, a package URL that
            leaves its package, or (:class:`~tamp.formats.paths.AccessDenied`) a file outside the
            service's roots.
    """
    return _resolve(ref, base_dir, field=field)
