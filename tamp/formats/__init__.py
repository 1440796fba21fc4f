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

The package is pure parsing: it depends on numpy, pydantic and :mod:`lowlevel.errors` only, so
the validator reads plans without the planners' models. Its modules: :mod:`~tamp.formats.common`
(the strict base model, field types, rigid-transform checks, error messages),
:mod:`~tamp.formats.scene`, :mod:`~tamp.formats.geometry`, :mod:`~tamp.formats.plan`,
:mod:`~tamp.formats.references` (portable file references) and :mod:`~tamp.formats.paths` (the one
resolver of file references and the service's file access). The names below are its public
interface: import them from :mod:`tamp.formats`.
"""

from __future__ import annotations

from tamp.formats.common import RIGID_TOL, StrictModel, format_validation_error, rigid_problem
from tamp.formats.geometry import (
    GEOMETRY_FORMAT,
    GeometricActionEntry,
    GeometryFile,
    geometry_schema,
    parse_geometry,
)
from tamp.formats.paths import example_robot_data_share
from tamp.formats.plan import (
    KEYPOSE_KIND_NAMES,
    PLAN_FORMAT,
    PLAN_FORMATS_KNOWN,
    SEGMENT_KIND_NAMES,
    PlanAction,
    PlanFile,
    PlanGrasp,
    PlanGripper,
    PlanGripperPart,
    PlanHeader,
    PlanKeyPose,
    PlanLearnedFact,
    PlanMesh,
    PlanObject,
    PlanObstacle,
    PlanPddl,
    PlanRobot,
    PlanSegment,
    PlanTrajectory,
    PlanWorld,
    check_plan_version,
    parse_plan,
    parse_plan_action,
    parse_plan_header,
    plan_schema,
)
from tamp.formats.references import (
    MESH_SUFFIXES,
    is_mesh_file,
    portable_reference,
    resolve_reference,
)
from tamp.formats.scene import (
    SCENE_FORMAT,
    ArmEntry,
    GraspRegionEntry,
    GripperUrdfEntry,
    JointLimitEntry,
    ObjectEntry,
    ObstacleEntry,
    PlacementGoalTable,
    PlannerSection,
    PoseTable,
    RegraspEntry,
    RobotSection,
    SceneFile,
    parse_scene,
    scene_schema,
)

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
    "GripperUrdfEntry",
    "JointLimitEntry",
    "ArmEntry",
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
