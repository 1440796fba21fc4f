"""The plan file (JSON): robot and gripper, world, objects, and per action its grasps, key poses
and trajectory, with the meshes written in so that checkers rebuild the geometry from the file
alone. :func:`check_plan_version` refuses other versions, :func:`parse_plan` (or
:func:`parse_plan_header` and :func:`parse_plan_action`, one action at a time) validates one,
:func:`plan_schema` is its JSON Schema."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import ConfigDict, Field, field_validator, model_validator
from pydantic_core import PydanticCustomError

from lowlevel.errors import InputError
from tamp.formats.common import (
    Name,
    NonNegative,
    Number,
    Pose4,
    Positive,
    StrictModel,
    Vec3,
    json_schema,
    validate_model,
)

__all__ = [
    "PLAN_FORMAT",
    "PLAN_FORMATS_KNOWN",
    "KEYPOSE_KIND_NAMES",
    "SEGMENT_KIND_NAMES",
    "KeyPoseKindName",
    "SegmentKindName",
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
    "check_plan_version",
    "parse_plan_header",
    "parse_plan_action",
    "parse_plan",
    "plan_schema",
]

#: The plan file version this code writes and reads.
PLAN_FORMAT = "reorient-plan/6"
#: Plan versions that existed; only :data:`PLAN_FORMAT` is read.
PLAN_FORMATS_KNOWN = (
    "reorient-plan/1",
    "reorient-plan/2",
    "reorient-plan/3",
    "reorient-plan/4",
    "reorient-plan/5",
    PLAN_FORMAT,
)
#: Key-pose kinds (the values of :class:`midlevel.keyposes.KeyPoseKind`).
KEYPOSE_KIND_NAMES = (
    "home", "pregrasp", "grasp", "lift", "lower", "place", "release", "hold", "use", "handover"
)  # fmt: skip
#: Trajectory segment (motion primitive) kinds (the values of
#: :class:`lowlevel.trajectory.SegmentKind`).
SEGMENT_KIND_NAMES = ("cartesian", "free", "gripper")
KeyPoseKindName = Literal[
    "home", "pregrasp", "grasp", "lift", "lower", "place", "release", "hold", "use", "handover"
]
SegmentKindName = Literal["cartesian", "free", "gripper"]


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
    srdf: str | None = Field(
        None,
        description="the SRDF whose disabled collision pairs the planner skipped (package URL "
        "or path relative to the plan); null: none, or the description package's "
        "srdf/<urdf stem>.srdf for a shipped configuration",
    )
    disabled_collisions: list[Annotated[list[Name], Field(min_length=2, max_length=2)]] = Field(
        [],
        description="link pairs (URDF links or gripper parts) the planner never checked "
        "against each other besides the SRDF's and adjacent ones: a collision matrix computed "
        "for a URDF without SRDF",
    )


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
    arm: Name | None = Field(None, description="several arms: the arm holding with this grasp")


class PlanKeyPose(StrictModel):
    kind: KeyPoseKindName
    q: Annotated[list[Number], Field(min_length=1)] = Field(description="arm joints, radians")
    gripper_width: NonNegative = Field(description="metres")
    object_pose: Pose4
    tcp_pose: Pose4
    holding: bool
    node: str = ""
    grasp: int = -1
    arm: Name | None = Field(
        None,
        description="several arms: the arm this key pose moves (q, tcp_pose, gripper_width "
        "and holding are that arm's; the other arms stay as their last key pose left them, "
        "at home before their first)",
    )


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
    arm_trajectories: dict[Name, PlanTrajectory] | None = Field(
        None,
        description="several arms: one trajectory per arm on one time base (the same number "
        "of waypoints and the same times; an arm that does not move repeats its "
        "configuration), instead of trajectory",
    )

    @model_validator(mode="after")
    def _one_time_base(self):
        if self.arm_trajectories is None:
            return self
        if self.trajectory is not None:
            raise PydanticCustomError(
                "arm_trajectories",
                "give trajectory (one arm) or arm_trajectories (several), not both",
                {},
            )
        lengths = {name: len(t.q) for name, t in self.arm_trajectories.items()}
        if len(set(lengths.values())) > 1:
            raise PydanticCustomError(
                "arm_trajectories",
                "every arm's trajectory needs the same waypoints (one time base), got {n}",
                {"n": lengths},
            )
        times = [t.times for t in self.arm_trajectories.values()]
        if any(t != times[0] for t in times):
            raise PydanticCustomError(
                "arm_trajectories",
                "every arm's trajectory needs the same times (one time base)",
                {},
            )
        return self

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

    format: Literal["reorient-plan/6"]
    robot: PlanRobot
    arms: dict[Name, PlanRobot] | None = Field(
        None,
        description="several arms: every arm by name (robot is the first one); key poses, "
        "grasps and trajectories name theirs",
    )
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

    @model_validator(mode="after")
    def _arms_named(self):
        arms = self.arms or {}
        if self.arms is not None and len(arms) < 2:
            raise PydanticCustomError("arms", "arms: a plan of several arms names at least two", {})
        for i, a in enumerate(self.actions):
            named = [k.arm for k in a.keyposes] + [g.arm for g in a.grasps]
            if a.arm_trajectories is not None:
                named += list(a.arm_trajectories)
            if not arms:
                if any(n is not None for n in named) or a.arm_trajectories is not None:
                    raise PydanticCustomError(
                        "arms",
                        "actions[{i}] names arms, but the plan has no arms block",
                        {"i": i},
                    )
                continue
            unknown = sorted({str(n) for n in named if n not in arms})
            if unknown:
                raise PydanticCustomError(
                    "arms",
                    "actions[{i}]: arm(s) {names} not in arms ({known})",
                    {"i": i, "names": ", ".join(unknown), "known": ", ".join(arms)},
                )
            if a.trajectory is not None:
                raise PydanticCustomError(
                    "arms", "actions[{i}]: a plan of several arms gives arm_trajectories", {"i": i}
                )
        return self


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
    return validate_model(PlanHeader, data, label, "json")


def parse_plan_action(data: object, index: int, label: str = "plan") -> PlanAction:
    """Action ``index`` of a plan; errors name ``actions[index]...``."""
    return validate_model(PlanAction, data, label, "json", prefix=("actions", index))


def parse_plan(data: object, label: str = "plan") -> PlanFile:
    """A whole plan file."""
    check_plan_version(data, label)
    return validate_model(PlanFile, data, label, "json")


def plan_schema() -> dict:
    """The JSON Schema of plan files (:data:`PLAN_FORMAT`)."""
    return json_schema(PlanFile, PLAN_FORMAT)
