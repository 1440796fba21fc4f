"""Plan files: what a plan JSON holds so that it can be replayed without the scene file.

The format (:data:`~tamp.formats.PLAN_FORMAT`, ``"reorient-plan/5"``) is defined once, as
typed models, in :mod:`tamp.formats` (``tamp schema plan`` prints its JSON Schema). Layout
(poses row-major 4x4, metres, radians)::

    {
      "format": "reorient-plan/5",
      "robot": {"name", "urdf", "tcp_frame", "base_pose", "joint_names", "home", "config",
                "gripper": {"name", "in_urdf", "min_width", "max_width", "jaw_axis",
                            "finger_length", "pad_width", "flange_frame", "T_flange_tcp",
                            "max_width_speed" (optional, m/s of jaw width),
                            "parts": [{"name", "finger_sign", "T_tcp_part_closed",
                                       "geometry"}]}},
      "world": {"table_z": 0.0, "friction": mu,
                "obstacles": [{"name", "mesh", "pose", "scale", "geometry"}]},
      "objects": {"<name>": {"mesh", "start_pose", "goal_pose", "scale", "geometry"}},
      "actions": [
        {"name": "<action>", "object": "<name>", "regrasps": int,
         "path": [...], "grasp_ids": [...], "grasps": [{"grasp": 4x4, "width": m}],
         "keyposes": [{"kind", "q", "gripper_width", "object_pose", "tcp_pose", "holding",
                       "node", "grasp"}],
         "trajectory": {"q", "gripper_width", "holding", "transfer", "keypose", "times",
                        "segments"},      # added by the low level when motion is planned
         "timings": {...}}
      ]
    }

References are portable: ``robot.urdf`` is a package URL into example-robot-data
(``package://example-robot-data/robots/panda_description/urdf/panda.urdf``) or a path
relative to the plan file, and every ``mesh`` is a catalogue name or a path relative to the
plan file (:func:`write_plan` turns absolute paths into relative ones).

Every body's geometry is written into the plan (``geometry``: ``vertices`` in metres in the
body's frame, ``faces``), and so is the gripper (its parts and how the fingers move with the
jaw width), so that a checker rebuilds robot, gripper and objects from the file alone, with
code of its own. ``world.friction`` is the friction coefficient the plan assumes.

Objects moved by an action must end at their ``goal_pose``; the others stay at their
``start_pose`` (obstacles for the robot), whatever their ``goal_pose``.

``tamp reorient`` writes one action; ``tamp solve`` one per symbolic action, plus
``symbolic_plan`` (every action of the accepted task plan, bookkeeping included), ``pddl``
(``domain`` and ``problem`` texts of the task as solved, learned objects and facts included,
so that any PDDL tool can replay ``symbolic_plan``), ``learned``, ``rounds`` and ``timings``. For the
convenience of single-object readers the top level of a one-action plan also repeats
``keyposes``, ``regrasps`` and ``object``.
"""

from __future__ import annotations

import copy
import json
import os
from collections.abc import Iterable
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError
from lowlevel.trajectory import ActionTrajectory
from tamp.formats import (
    PLAN_FORMAT,
    check_plan_version,
    is_mesh_file,
    parse_plan,
    portable_reference,
)

__all__ = [
    "PLAN_FORMAT",
    "world_json",
    "gripper_json",
    "mesh_json",
    "action_json",
    "write_plan",
    "read_plan",
    "mesh_spec",
    "portable_plan",
]


def mesh_spec(source: str) -> str:
    """The mesh reference of a plan for a model ``source``: a catalogue name, a package URL
    or (for a file elsewhere) its absolute path, made relative by :func:`write_plan`."""
    if source.startswith("catalogue:"):
        return source.removeprefix("catalogue:")
    return portable_reference(source, None)


def mesh_json(vertices: np.ndarray, faces: np.ndarray) -> dict:
    """A plan ``geometry`` entry from ``vertices`` ``(n, 3)`` (m) and ``faces`` ``(m, 3)``."""
    return {
        "vertices": np.asarray(vertices, dtype=np.float64).tolist(),
        "faces": np.asarray(faces, dtype=np.int64).tolist(),
    }


def gripper_json(gripper, robot) -> dict:
    """The plan's ``robot.gripper``: a :class:`~midlevel.gripper.Gripper` as mounted on
    ``robot`` (in its URDF when the robot has no separate tool)."""
    from midlevel.gripper import JAW_AXIS

    tool = getattr(robot, "tool", None)
    return {
        "name": gripper.name,
        "in_urdf": tool is None,
        "min_width": float(gripper.min_width),
        "max_width": float(gripper.max_width),
        "jaw_axis": [float(v) for v in JAW_AXIS],
        "finger_length": float(gripper.finger_length),
        "pad_width": float(gripper.pad_width),
        "flange_frame": None if tool is None else tool.flange_frame,
        "T_flange_tcp": None if tool is None else np.asarray(tool.T_flange_tcp).tolist(),
        # the jaw width's speed limit of a tool gripper (both fingers move); a hand in the URDF
        # has its jaw joints' velocity limits there
        "max_width_speed": (
            None if getattr(tool, "finger_speed", None) is None else 2.0 * float(tool.finger_speed)
        ),
        "parts": [
            {
                "name": part.name,
                "finger_sign": int(part.finger_sign),
                "T_tcp_part_closed": np.asarray(part.T_tcp_part_closed).tolist(),
                "geometry": mesh_json(part.vertices, part.faces),
            }
            for part in gripper.parts
        ],
    }


def world_json(world, goals: Iterable[str] | None = None) -> dict:
    """Robot, gripper, table, obstacles and objects of a :class:`~tamp.core.world.World`, each
    body with its geometry.

    ``goals`` names the objects whose goal poses the plan is to reach (default: every object
    with a goal); the others are written without one, so the validator expects them where
    they start (a plan that reorients one object of a scene leaves the others alone)."""
    wanted = None if goals is None else set(goals)
    robot = world.robot
    scene = world.scene
    config = scene.robot.name if scene.robot.urdf is None else None
    return {
        "format": PLAN_FORMAT,
        "robot": {
            "name": robot.name,
            "urdf": portable_reference(robot.urdf_path, None),
            "tcp_frame": robot.tcp_frame,
            "base_pose": np.asarray(robot.T_world_base).tolist(),
            "joint_names": list(robot.arm_joint_names),
            "home": [float(v) for v in robot.q_home],
            "gripper": gripper_json(world.gripper, robot),
            "config": config,
        },
        "world": {
            "table_z": 0.0,
            "friction": float(scene.planner.mu),
            "obstacles": [
                {
                    "name": o.name,
                    "mesh": mesh_spec(world.obstacle_models[o.name].source),
                    "pose": np.asarray(o.T_world_obstacle).tolist(),
                    "scale": float(o.scale),
                    "geometry": mesh_json(
                        world.obstacle_models[o.name].vertices, world.obstacle_models[o.name].faces
                    ),
                }
                for o in scene.obstacles
            ],
        },
        "objects": {
            name: {
                "mesh": mesh_spec(world.objects[name].source),
                "start_pose": np.asarray(o.T_world_start).tolist(),
                "goal_pose": None
                if o.T_world_goal is None or (wanted is not None and name not in wanted)
                else np.asarray(o.T_world_goal).tolist(),
                "scale": float(o.scale),
                "geometry": mesh_json(world.objects[name].vertices, world.objects[name].faces),
                "goal_kind": o.goal_kind,
                "stability_margin": float(world.release_margin(name)),
            }
            for name, o in scene.objects.items()
        },
    }


def action_json(
    name: str, object_name: str, plan, trajectory: ActionTrajectory | None = None
) -> dict:
    """One action of a plan from a :class:`~midlevel.regrasp_search.RegraspPlan` and, when motion
    was planned, its :class:`~lowlevel.trajectory.ActionTrajectory`."""
    body = plan.to_json()
    body.pop("object", None)
    out = {"name": name, "object": object_name, **body}
    if trajectory is not None:
        out["trajectory"] = trajectory.to_json()
    return out


def portable_plan(data: dict, plan_dir: str | os.PathLike) -> dict:
    """A copy of ``data`` whose absolute file references (a custom URDF, mesh files) are
    package URLs or paths relative to ``plan_dir``."""
    out = copy.copy(data)

    def rel(ref):
        if isinstance(ref, str) and Path(ref).is_absolute():
            return portable_reference(ref, plan_dir)
        return ref

    if isinstance(data.get("robot"), dict):
        out["robot"] = {**data["robot"], "urdf": rel(data["robot"].get("urdf"))}
    world = data.get("world")
    if isinstance(world, dict) and isinstance(world.get("obstacles"), list):
        out["world"] = {
            **world,
            "obstacles": [
                {**o, "mesh": rel(o["mesh"])} if is_mesh_file(str(o.get("mesh", ""))) else o
                for o in world["obstacles"]
            ],
        }
    if isinstance(data.get("objects"), dict):
        out["objects"] = {
            n: {**o, "mesh": rel(o["mesh"])} if is_mesh_file(str(o.get("mesh", ""))) else o
            for n, o in data["objects"].items()
        }
    return out


def write_plan(path: str | os.PathLike, data: dict) -> Path:
    """Check ``data`` against the plan format and write it to ``path`` (file references made
    relative to its folder).

    Raises:
        InputError: the plan does not match the format (names the key path), or the file
            cannot be written.
    """
    p = Path(path)
    parse_plan(data, "plan to write")
    out = portable_plan(data, p.parent.resolve() if p.parent.exists() else p.parent.absolute())
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(out, indent=1))
    except OSError as exc:
        raise InputError(f"cannot write the plan {p}: {exc.strerror}") from None
    return p


def read_plan(path: str | os.PathLike) -> dict:
    """The JSON content of a plan file of the current version (checked in full by
    :func:`tamp.checks.validate.validate_plan`; file references are relative to the file's folder).

    Raises:
        InputError: missing file, not JSON, not a plan, or a plan of another version.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"plan file not found: {p}")
    try:
        data = json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{p}: not a JSON plan ({exc})") from None
    check_plan_version(data, str(p))
    return data
