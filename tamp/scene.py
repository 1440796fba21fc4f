"""Scene files: the robot, the table, obstacles, objects with start/goal poses, regrasp spots.

A scene is a small TOML file. Every length is in metres, every angle in radians, every pose
is written either as ``{ xyz = [x, y, z], rpy = [roll, pitch, yaw] }`` (``rpy`` optional,
``R = Rz(yaw) Ry(pitch) Rx(roll)``) or as ``{ matrix = [[...], [...], [...], [...]] }``
(row-major 4x4). Mesh names are catalogue names (``tamp objects``) or paths relative to the
scene file. The table is the plane ``z = 0`` of the world frame::

    [robot]                      # optional; defaults shown
    name = "panda"               # a shipped configuration ("panda", "ur5") ...
    # urdf = "my_robot.urdf"     # ... or any URDF with its TCP frame
    # tcp_frame = "tool_tcp"
    gripper = "panda"            # gripper model used by the grasp planner
    base = { xyz = [0.0, 0.0, 0.0] }
    # home = [0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785]

    [planner]                    # optional; mid-level parameters
    mu = 0.3                     # friction coefficient
    omega = 0.05                 # length of the motion primitives, m
    seed = 0

    [[obstacles]]                # any number: static meshes in the world
    name = "box"
    mesh = "packing_box"
    pose = { xyz = [0.5, 0.25, 0.0] }

    [[regrasp]]                  # table spots where intermediate placements may be made
    xy = [0.45, -0.25]
    yaw = 0.0                    # optional

    [objects.puzzle_l]           # the objects, by name
    mesh = "puzzle_l"            # defaults to the object's name
    start = { xyz = [0.5, -0.1, 0.0], rpy = [0, 0, 0.3] }
    goal = { xyz = [0.5, 0.25, 0.005] }
    backward = [0, 0, 1]         # retraction direction at the goal (assembly direction)

The start pose must rest on the table (as a vision system would report it); the goal pose may
be anywhere (inside a box, an assembly pose).
"""

from __future__ import annotations

import os
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError
from lowlevel.transform import make_transform, rpy_to_matrix
from midlevel.regrasp import RegraspSpot

__all__ = [
    "PoseSpec",
    "RobotSpec",
    "ObstacleSpec",
    "ObjectSpec",
    "RegraspSpot",
    "PlannerSpec",
    "Scene",
    "load_scene",
    "parse_pose",
]


def parse_pose(value: object, where: str) -> np.ndarray:
    """A ``(4, 4)`` float pose from a scene-file table (``xyz``/``rpy`` or ``matrix``)."""
    if not isinstance(value, Mapping):
        raise InputError(f"{where}: a pose must be a table like {{ xyz = [x, y, z] }}")
    unknown = set(value) - {"xyz", "rpy", "matrix"}
    if unknown:
        raise InputError(f"{where}: unknown pose keys {sorted(unknown)} (use xyz, rpy or matrix)")
    try:
        if "matrix" in value:
            T = np.array(value["matrix"], dtype=np.float64)
            if T.shape != (4, 4):
                raise InputError(f"{where}: matrix must be 4x4")
            from lowlevel.transform import is_rigid

            if not bool(is_rigid(T, atol=1e-5)):
                raise InputError(f"{where}: matrix is not a rigid transform")
            return T
        xyz = np.array(value.get("xyz", [0.0, 0.0, 0.0]), dtype=np.float64)
        rpy = np.array(value.get("rpy", [0.0, 0.0, 0.0]), dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{where}: pose values must be numbers ({exc})") from None
    if xyz.shape != (3,) or rpy.shape != (3,) or not np.all(np.isfinite(np.r_[xyz, rpy])):
        raise InputError(f"{where}: xyz and rpy must be three finite numbers each")
    return make_transform(rpy_to_matrix(*rpy), xyz)


@dataclass(frozen=True)
class PoseSpec:
    """A named pose read from a scene file (``(4, 4)`` float)."""

    T: np.ndarray


@dataclass(frozen=True)
class RobotSpec:
    """Which robot, where. ``urdf``/``tcp_frame`` override the shipped configuration."""

    name: str = "panda"
    urdf: str | None = None
    tcp_frame: str | None = None
    gripper: str = "panda"
    T_world_base: np.ndarray = field(default_factory=lambda: np.eye(4))
    home: tuple[float, ...] | None = None


@dataclass(frozen=True)
class ObstacleSpec:
    """A static mesh in the world: ``mesh`` is a catalogue name or a resolved file path."""

    name: str
    mesh: str
    T_world_obstacle: np.ndarray


@dataclass(frozen=True)
class ObjectSpec:
    """An object to reorient: its mesh, start pose, goal pose and goal retraction direction."""

    name: str
    mesh: str
    T_world_start: np.ndarray
    T_world_goal: np.ndarray | None
    backward: np.ndarray


@dataclass(frozen=True)
class PlannerSpec:
    """Mid-level parameters of a scene."""

    mu: float = 0.3
    omega: float = 0.05
    seed: int = 0


@dataclass(frozen=True)
class Scene:
    """A parsed scene file."""

    path: Path | None
    robot: RobotSpec
    planner: PlannerSpec
    obstacles: tuple[ObstacleSpec, ...]
    regrasp: tuple[RegraspSpot, ...]
    objects: dict[str, ObjectSpec]

    def object(self, name: str) -> ObjectSpec:
        try:
            return self.objects[name]
        except KeyError:
            known = ", ".join(sorted(self.objects)) or "none"
            raise InputError(f"scene has no object {name!r} (objects: {known})") from None


def _resolve_mesh(value: object, base: Path, where: str) -> str:
    if not isinstance(value, str) or not value:
        raise InputError(f"{where}: mesh must be a catalogue name or a file path")
    if any(value.lower().endswith(ext) for ext in (".stl", ".obj", ".ply", ".off", ".glb")):
        p = Path(value)
        return str(p if p.is_absolute() else (base / p).resolve())
    return value


def _vec3(value: object, where: str) -> np.ndarray:
    try:
        v = np.array(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{where}: expected three numbers") from None
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.linalg.norm(v) < 1e-9:
        raise InputError(f"{where}: expected a non-zero vector of three numbers")
    return v / np.linalg.norm(v)


def scene_from_dict(data: Mapping, path: Path | None = None) -> Scene:
    """Build a :class:`Scene` from parsed TOML ``data`` (paths relative to ``path``'s folder)."""
    base = path.parent if path is not None else Path.cwd()
    label = str(path) if path is not None else "scene"
    known = {"robot", "planner", "obstacles", "regrasp", "objects", "table"}
    unknown = set(data) - known
    if unknown:
        raise InputError(f"{label}: unknown sections {sorted(unknown)}")

    r = dict(data.get("robot", {}))
    robot = RobotSpec(
        name=str(r.get("name", "panda")),
        urdf=str((base / r["urdf"]).resolve()) if "urdf" in r else None,
        tcp_frame=r.get("tcp_frame"),
        gripper=str(
            r.get("gripper", "panda" if r.get("name", "panda") == "panda" else "robotiq85")
        ),
        T_world_base=parse_pose(r["base"], f"{label} [robot].base") if "base" in r else np.eye(4),
        home=tuple(float(v) for v in r["home"]) if "home" in r else None,
    )
    p = dict(data.get("planner", {}))
    try:
        planner = PlannerSpec(
            mu=float(p.get("mu", 0.3)),
            omega=float(p.get("omega", 0.05)),
            seed=int(p.get("seed", 0)),
        )
    except (TypeError, ValueError) as exc:
        raise InputError(f"{label} [planner]: {exc}") from None
    if planner.mu <= 0:
        raise InputError(f"{label} [planner]: mu must be > 0, got {planner.mu}")
    if planner.omega <= 0:
        raise InputError(f"{label} [planner]: omega must be > 0, got {planner.omega}")

    obstacles = []
    for i, o in enumerate(data.get("obstacles", [])):
        where = f"{label} [[obstacles]] #{i + 1}"
        if "mesh" not in o:
            raise InputError(f"{where}: missing mesh")
        obstacles.append(
            ObstacleSpec(
                name=str(o.get("name", f"obstacle{i + 1}")),
                mesh=_resolve_mesh(o["mesh"], base, where),
                T_world_obstacle=parse_pose(o.get("pose", {}), f"{where}.pose"),
            )
        )
    names = [o.name for o in obstacles]
    if len(set(names)) != len(names):
        raise InputError(f"{label}: obstacle names must be unique, got {names}")

    spots = []
    for i, s in enumerate(data.get("regrasp", [])):
        where = f"{label} [[regrasp]] #{i + 1}"
        try:
            xy = tuple(float(v) for v in s["xy"])
            yaw = float(s.get("yaw", 0.0))
        except (KeyError, TypeError, ValueError):
            raise InputError(f"{where}: needs xy = [x, y] and an optional yaw") from None
        if len(xy) != 2:
            raise InputError(f"{where}: xy must have two numbers")
        spots.append(RegraspSpot(xy=xy, yaw=yaw))  # type: ignore[arg-type]

    objects: dict[str, ObjectSpec] = {}
    for name, o in dict(data.get("objects", {})).items():
        where = f"{label} [objects.{name}]"
        if "start" not in o:
            raise InputError(f"{where}: missing start pose")
        objects[name] = ObjectSpec(
            name=name,
            mesh=_resolve_mesh(o.get("mesh", name), base, where),
            T_world_start=parse_pose(o["start"], f"{where}.start"),
            T_world_goal=parse_pose(o["goal"], f"{where}.goal") if "goal" in o else None,
            backward=_vec3(o.get("backward", [0.0, 0.0, 1.0]), f"{where}.backward"),
        )
    return Scene(
        path=path,
        robot=robot,
        planner=planner,
        obstacles=tuple(obstacles),
        regrasp=tuple(spots),
        objects=objects,
    )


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
    return scene_from_dict(data, p.resolve())
