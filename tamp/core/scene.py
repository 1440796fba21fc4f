"""Scene files: the robot, the table, obstacles, objects with start/goal poses, regrasp spots.

A scene is a small TOML file. Every length is in metres, every angle in radians, every pose
is written either as ``{ xyz = [x, y, z], rpy = [roll, pitch, yaw] }`` (``rpy`` optional,
``R = Rz(yaw) Ry(pitch) Rx(roll)``) or as ``{ matrix = [[...], [...], [...], [...]] }``
(row-major 4x4). Mesh names are catalogue names (``tamp objects``) or paths relative to the
scene file. The table is the plane ``z = 0`` of the world frame::

    [robot]                      # optional; defaults shown
    name = "panda"               # a shipped configuration ("panda", "ur5") ...
    gripper = "panda"            # gripper model used by the grasp planner
    base = { xyz = [0.0, 0.0, 0.0] }
    # home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

    # ... or your own arm (instead of name; docs/own_robot.md):
    # urdf = "package://my_arm_description/urdf/arm.urdf"   # or a path
    # srdf = "arm.srdf"          # optional: else a collision matrix is computed
    # flange = "tool0"           # the frame the gripper mounts on ...
    # gripper = "robotiq85"      # ... a catalogue gripper, or { urdf = "hand.urdf" }
    # T_flange_tcp = { xyz = [0, 0, 0.15] }  # optional: else the gripper's own mount
    # tcp_frame = "hand_tcp"     # instead of flange: a URDF that carries its hand
    # arm_joints = ["j1", ...]   # optional: else the chain from the base to the flange
    # home = [...]               # optional: else the SRDF's, else one found and reported
    # limits.j1 = { velocity = 1.0, acceleration = 2.0 }   # overrides of the URDF's

    [planner]                    # optional; mid-level parameters
    mu = 0.3                     # friction coefficient
    omega = 0.05                 # length of the motion primitives, m
    seed = 0
    # min_margin = 0.002         # m, stable placements' margin (default: 1e-3 x object radius)
    # robust_grasp_weight = 2.0  # rad of motion per unit of a grasp's non-robustness

    [[obstacles]]                # any number: static meshes in the world
    name = "box"
    mesh = "packing_box"
    pose = { xyz = [0.5, 0.25, 0.0] }
    # scale = 0.001              # uniform mesh scale (a mesh file in millimetres)

    [[regrasp]]                  # table spots where intermediate placements may be made
    xy = [0.45, -0.25]
    yaw = 0.0                    # optional

    [objects.puzzle_l]           # the objects, by name
    mesh = "puzzle_l"            # defaults to the object's name
    start = { xyz = [0.5, -0.1, 0.0], rpy = [0, 0, 0.3] }
    goal = { xyz = [0.5, 0.25, 0.005] }
    # goal = { placement = 2, xy = [0.5, 0.25], yaw = 0.0, on = "box" }   # or a stable
                                 # placement (the index `tamp placements puzzle_l` lists)
                                 # with its centre of mass above xy, turned by yaw, on the
                                 # table or lowered onto the named obstacle
    backward = [0, 0, 1]         # retraction direction at the goal (assembly direction)
    # scale = 1.0                # uniform mesh scale (0.001 for a file in millimetres)
    # goal_kind = "place"        # "place": released, must rest stably; "hold": kept in the
                                 # hand at the goal (a tool at work): no release, no retreat
    # grasp_region = { lower = [x, y, z], upper = [x, y, z] }   # object frame, m: where the
                                 # goal's grasp must hold it (default for a held goal: the
                                 # catalogue's functional region, e.g. the drill's handle);
                                 # axis = [0, 1, 0] also fixes the fingers' closing direction
                                 # (within max_angle_deg = 20); applies = "everywhere"
                                 # restricts every grasp of the plan, not only the goal's
    # use = [0.01, 0, 0]         # held goal only: a use motion, the object moved straight by
                                 # this (m, object frame) and back

An optional top-level ``format = "reorient-scene/1"`` names the format version (absent: the
current one). The format is defined once, as typed models, in :mod:`tamp.formats`
(``tamp schema scene`` prints its JSON Schema): an unknown key anywhere, a wrong type or shape,
or a pose that is not a rigid transform is one :class:`~lowlevel.errors.InputError` naming the
file and the key path (``scene.toml: objects.a.backwards: unknown key (did you mean
'backward'?)``).

The start pose must rest on the table (as a vision system would report it); a ``place`` goal
may be anywhere it rests stably (inside a box, an assembly pose); a ``hold`` goal anywhere the
hand can hold the object.
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal

import numpy as np
from pydantic import ValidationError

from lowlevel.errors import InputError
from lowlevel.urdf_source import JointLimits
from midlevel.placements import PlacementParams
from midlevel.regrasp import RegraspSpot
from tamp.core.goals import placement_goal_pose
from tamp.formats import (
    PlacementGoalTable,
    PoseTable,
    RobotSection,
    SceneFile,
    format_validation_error,
    is_mesh_file,
    parse_scene,
)
from tamp.formats.paths import resolve_reference

__all__ = [
    "PoseSpec",
    "PlacementGoal",
    "RobotSpec",
    "DEFAULT_ARM",
    "GripperUrdfSpec",
    "ObstacleSpec",
    "ObjectSpec",
    "RegraspSpot",
    "PlannerSpec",
    "Scene",
    "load_scene",
    "scene_from_dict",
    "parse_pose",
]


def parse_pose(value: object, where: str) -> np.ndarray:
    """A ``(4, 4)`` float pose from a scene-file table (``xyz``/``rpy`` or ``matrix``).

    Raises:
        InputError: ``where: key: problem`` for an unknown key, a wrong shape or a matrix that
            is not a rigid transform.
    """
    try:
        return PoseTable.model_validate(value).transform()
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, where)) from None


@dataclass(frozen=True)
class PoseSpec:
    """A named pose read from a scene file (``(4, 4)`` float)."""

    T: np.ndarray


#: The name of a scene's single arm (a ``[robot]`` section).
DEFAULT_ARM = "arm"


@dataclass(frozen=True)
class GripperUrdfSpec:
    """A gripper given by its own URDF (a resolved path): the TCP link, finger joints, name
    (``None``: derived from the URDF)."""

    urdf: str
    tcp_frame: str | None = None
    finger_joints: tuple[str, ...] | None = None
    name: str | None = None


@dataclass(frozen=True)
class RobotSpec:
    """Which robot, where: a shipped configuration (``name``), or an arm by its ``urdf``
    (resolved path) with an optional ``srdf``, the ``flange`` frame its gripper mounts on at
    ``T_flange_tcp`` (``None``: the gripper's mount) or, for a URDF carrying its hand,
    ``tcp_frame``; ``arm_joints`` (``None``: the SRDF's group, else the chain to the flange),
    ``home`` (``None``: the SRDF's state, else found), per-joint ``limits``; ``arm`` names the
    arm (:data:`DEFAULT_ARM` for a scene's single ``[robot]``)."""

    name: str = "panda"
    urdf: str | None = None
    tcp_frame: str | None = None
    gripper: str | GripperUrdfSpec = "panda"
    T_world_base: np.ndarray = field(default_factory=lambda: np.eye(4))
    home: tuple[float, ...] | None = None
    srdf: str | None = None
    flange: str | None = None
    T_flange_tcp: np.ndarray | None = None
    arm_joints: tuple[str, ...] | None = None
    limits: Mapping[str, JointLimits] = field(default_factory=dict)
    arm: str = DEFAULT_ARM

    @property
    def gripper_name(self) -> str:
        """The gripper's catalogue name, or its URDF's file stem."""
        if isinstance(self.gripper, str):
            return self.gripper
        return self.gripper.name or Path(self.gripper.urdf).stem


@dataclass(frozen=True)
class ObstacleSpec:
    """A static mesh in the world: ``mesh`` is a catalogue name or a resolved file path,
    ``scale`` the uniform scale applied to it (e.g. ``0.001`` for a file in millimetres)."""

    name: str
    mesh: str
    T_world_obstacle: np.ndarray
    scale: float = 1.0


@dataclass(frozen=True)
class PlacementGoal:
    """A goal written as a stable placement (``goal = { placement = K, xy, yaw, on }``): the
    placement's index, where its centre of mass goes (metres), its turn about the vertical
    (radians) and the obstacle it rests on (``None``: the table). :attr:`ObjectSpec.T_world_goal`
    holds the pose it gives (:func:`tamp.core.goals.placement_goal_pose`)."""

    placement: int
    xy: tuple[float, float]
    yaw: float = 0.0
    on: str | None = None


@dataclass(frozen=True)
class ObjectSpec:
    """An object to reorient: its mesh (and uniform ``scale``), start pose, goal pose, goal
    retraction direction (unit vector), ``goal_kind`` (``"place"``: released at the goal;
    ``"hold"``: kept in the hand there, the plan ends holding it), ``grasp_region``
    (``(lower, upper, axis, max_angle)``: the corners in the object frame, metres, of the box
    the goal's grasp must lie in, the closing direction or None, and its tolerance in radians;
    or None; with ``grasp_region_everywhere`` every grasp of the plan must),
    ``use`` (a held goal's use motion: ``(3,)`` metres, object frame, or None) and
    ``goal_placement`` (the :class:`PlacementGoal` the goal pose was made from, or None)."""

    name: str
    mesh: str
    T_world_start: np.ndarray
    T_world_goal: np.ndarray | None
    backward: np.ndarray
    scale: float = 1.0
    goal_kind: Literal["place", "hold"] = "place"
    grasp_region: tuple | None = None
    grasp_region_everywhere: bool = False
    use: tuple[float, float, float] | None = None
    goal_placement: PlacementGoal | None = None

    @property
    def hold(self) -> bool:
        """Whether the goal keeps the object in the hand."""
        return self.goal_kind == "hold"


@dataclass(frozen=True)
class PlannerSpec:
    """Mid-level parameters of a scene: friction coefficient ``mu``, primitive length
    ``omega`` (m), ``seed``, the placements' ``min_margin`` (m, ``None``: scaled with
    each object, see :class:`~midlevel.placements.PlacementParams`) and the regrasp graph's
    preference for robust grasps ``robust_grasp_weight`` (rad, see
    :class:`~midlevel.regrasp.RegraspParams`); for several arms, the graph's costs of a
    handover and of a table regrasp (:class:`~midlevel.dual_graph.DualCosts`), whether handovers
    are allowed and how many handover poses are sampled per pair of arms."""

    mu: float = 0.3
    omega: float = 0.05
    seed: int = 0
    min_margin: float | None = None
    robust_grasp_weight: float = 2.0
    handover_cost: float = 20.0
    table_regrasp_cost: float = 20.0
    handovers: bool = True
    handover_poses: int = 8


@dataclass(frozen=True)
class Scene:
    """A parsed scene file: ``robot`` is its (first) arm, ``robots`` every arm (one for a
    ``[robot]`` section, each ``[[robots]]`` entry otherwise), in file order."""

    path: Path | None
    robot: RobotSpec
    planner: PlannerSpec
    obstacles: tuple[ObstacleSpec, ...]
    regrasp: tuple[RegraspSpot, ...]
    objects: dict[str, ObjectSpec]
    robots: tuple[RobotSpec, ...] = ()

    def __post_init__(self) -> None:
        if not self.robots:
            object.__setattr__(self, "robots", (self.robot,))

    @property
    def arm_names(self) -> tuple[str, ...]:
        """The arms' names, in file order."""
        return tuple(r.arm for r in self.robots)

    def object(self, name: str) -> ObjectSpec:
        try:
            return self.objects[name]
        except KeyError:
            known = ", ".join(sorted(self.objects)) or "none"
            raise InputError(f"scene has no object {name!r} (objects: {known})") from None


def _resolve_mesh(value: str, base: Path, field: str) -> str:
    """A mesh file reference (a package URL or a path relative to ``base``) as a path, or a
    catalogue name as it is."""
    if is_mesh_file(value):
        return str(resolve_reference(value, base, field=field))
    return value


def _placement_goal(
    name: str,
    mesh: str,
    scale: float,
    goal: PlacementGoal,
    obstacles: tuple[ObstacleSpec, ...],
    planner,
    label: str,
) -> np.ndarray:
    """The pose of a goal by placement (loads the object's mesh and the supporting
    obstacle's); errors name the file and ``objects.NAME.goal``."""
    # heavy: the mesh loader (trimesh, scipy, manifold3d), only for a goal by placement; parsing
    # a scene (tamp batch's main process, the viewer) needs none
    from midlevel.fixtures import load_fixture
    from midlevel.objects import MeshScaleError, load_object

    where = f"{label}: objects.{name}.goal"
    support = None
    if goal.on is not None:
        named = {o.name: o for o in obstacles}
        if goal.on not in named:
            known = ", ".join(named) or "none"
            raise InputError(
                f"{where}.on: no obstacle {goal.on!r} in the scene (obstacles: {known})"
            )
        o = named[goal.on]
        try:
            support = (o.name, load_fixture(o.mesh, o.scale), o.T_world_obstacle)
        except MeshScaleError:
            raise InputError(f"{where}.on: the mesh of obstacle {o.name} is mis-scaled") from None
    try:
        obj = load_object(mesh, scale=scale)
    except MeshScaleError as exc:
        raise exc.with_hint("set scale = {scale} in the scene entry") from None
    obj = replace(obj, name=name)
    params = PlacementParams(min_margin=planner.min_margin)
    try:
        return placement_goal_pose(obj, goal.placement, goal.xy, goal.yaw, params, support)
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None


def _robot_spec(r: RobotSection, base: Path, arm: str = DEFAULT_ARM) -> RobotSpec:
    """The :class:`RobotSpec` of ``[robot]`` or of one ``[[robots]]`` entry named ``arm``
    (file references resolved against ``base``)."""
    T_world_base = r.base.transform() if r.base is not None else np.eye(4)
    home = tuple(r.home) if r.home is not None else None
    if r.urdf is None:
        name = r.name or "panda"
        catalogue = r.gripper or ("panda" if name == "panda" else "robotiq85")
        if not isinstance(catalogue, str):
            raise InputError("[robot].gripper: a gripper URDF needs an arm given by urdf")
        return RobotSpec(
            name=name, gripper=catalogue, T_world_base=T_world_base, home=home, arm=arm
        )
    g = r.gripper
    assert g is not None  # the schema requires a gripper with a urdf
    gripper: str | GripperUrdfSpec = (
        g
        if isinstance(g, str)
        else GripperUrdfSpec(
            urdf=str(resolve_reference(g.urdf, base, field="robot.gripper.urdf")),
            tcp_frame=g.tcp_frame,
            finger_joints=None if g.finger_joints is None else tuple(g.finger_joints),
            name=g.name,
        )
    )
    urdf = resolve_reference(r.urdf, base, field="robot.urdf")
    return RobotSpec(
        name=urdf.stem,
        urdf=str(urdf),
        tcp_frame=r.tcp_frame,
        gripper=gripper,
        T_world_base=T_world_base,
        home=home,
        srdf=None if r.srdf is None else str(resolve_reference(r.srdf, base, field="robot.srdf")),
        flange=r.flange,
        T_flange_tcp=None if r.T_flange_tcp is None else r.T_flange_tcp.transform(),
        arm_joints=None if r.arm_joints is None else tuple(r.arm_joints),
        limits={
            j: JointLimits(e.lower, e.upper, e.velocity, e.acceleration)
            for j, e in r.limits.items()
        },
        arm=arm,
    )


def scene_from_model(model: SceneFile, path: Path | None = None) -> Scene:
    """A :class:`Scene` from a validated :class:`~tamp.formats.SceneFile` (paths relative to
    ``path``'s folder)."""
    base = path.parent if path is not None else Path.cwd()
    label = str(path) if path is not None else "scene"
    if model.robots:
        arms = tuple(_robot_spec(a, base, a.arm) for a in model.robots)
    else:
        arms = (_robot_spec(model.robot or RobotSection(), base),)
    robot = arms[0]
    p = model.planner
    planner = PlannerSpec(
        mu=p.mu,
        omega=p.omega,
        seed=p.seed,
        min_margin=p.min_margin,
        robust_grasp_weight=p.robust_grasp_weight,
        handover_cost=p.handover_cost,
        table_regrasp_cost=p.table_regrasp_cost,
        handovers=p.handovers,
        handover_poses=p.handover_poses,
    )
    obstacles = tuple(
        ObstacleSpec(
            name=o.name or f"obstacle{i + 1}",
            mesh=_resolve_mesh(o.mesh, base, f"obstacles[{i}].mesh"),
            T_world_obstacle=o.pose.transform(),
            scale=o.scale,
        )
        for i, o in enumerate(model.obstacles)
    )
    names = [o.name for o in obstacles]
    if len(set(names)) != len(names):
        raise InputError(f"{label}: obstacles: names must be unique, got {names}")
    spots = tuple(RegraspSpot(xy=(s.xy[0], s.xy[1]), yaw=s.yaw) for s in model.regrasp)
    objects: dict[str, ObjectSpec] = {}
    for name, o in model.objects.items():
        backward = np.array(o.backward, dtype=np.float64)
        mesh = _resolve_mesh(o.mesh or name, base, f"objects.{name}.mesh")
        by_placement = None
        T_goal: np.ndarray | None
        if isinstance(o.goal, PlacementGoalTable):
            g = o.goal
            by_placement = PlacementGoal(g.placement, (g.xy[0], g.xy[1]), g.yaw, g.on)
            T_goal = _placement_goal(name, mesh, o.scale, by_placement, obstacles, p, label)
        else:
            T_goal = o.goal.transform() if o.goal is not None else None
        objects[name] = ObjectSpec(
            name=name,
            mesh=mesh,
            T_world_start=o.start.transform(),
            T_world_goal=T_goal,
            backward=backward / np.linalg.norm(backward),
            scale=o.scale,
            goal_kind=o.goal_kind,
            grasp_region=None
            if o.grasp_region is None
            else (
                tuple(o.grasp_region.lower),
                tuple(o.grasp_region.upper),
                None if o.grasp_region.axis is None else tuple(o.grasp_region.axis),
                float(np.radians(o.grasp_region.max_angle_deg)),
            ),
            grasp_region_everywhere=o.grasp_region is not None
            and o.grasp_region.applies == "everywhere",
            use=None if o.use is None else (float(o.use[0]), float(o.use[1]), float(o.use[2])),
            goal_placement=by_placement,
        )
    return Scene(
        path=path,
        robot=robot,
        planner=planner,
        obstacles=obstacles,
        regrasp=spots,
        objects=objects,
        robots=arms,
    )


def scene_from_dict(data: object, path: Path | None = None) -> Scene:
    """Build a :class:`Scene` from parsed TOML ``data`` (paths relative to ``path``'s folder).

    Raises:
        InputError: the first problem, naming the file and the key path.
    """
    label = path.name if path is not None else "scene"
    return scene_from_model(parse_scene(data, label), path)


def load_scene(path: str | os.PathLike) -> Scene:
    """Read and validate a scene TOML file."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"scene file not found: {p}")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError(f"{p}: not a text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p}: TOML syntax error: {exc}") from None
    return scene_from_model(parse_scene(data, str(p)), p.resolve())
