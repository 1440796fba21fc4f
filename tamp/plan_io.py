"""Plan files: what a plan JSON holds so that it can be replayed without the scene file.

Layout (poses row-major 4x4, metres, radians)::

    {
      "format": "reorient-plan/1",
      "robot": {"name", "urdf", "tcp_frame", "base_pose", "joint_names", "gripper"},
      "world": {"table_z": 0.0, "obstacles": [{"name", "mesh", "pose"}]},
      "objects": {"<name>": {"mesh", "start_pose", "goal_pose"}},
      "actions": [
        {"name": "<action>", "object": "<name>", "regrasps": int,
         "path": [...], "grasps": [{"grasp": 4x4, "width": m}],
         "keyposes": [{"kind", "q", "gripper_width", "object_pose", "tcp_pose", "holding",
                       "node", "grasp"}],
         "trajectory": {"q", "gripper_width", "holding", "transfer", "keypose", "times",
                        "segments"}}      # added by the low level when motion is planned
      ]
    }

``tamp reorient`` writes one action; ``tamp solve`` one per symbolic action. For the
convenience of single-object readers the top level of a one-action plan also repeats
``keyposes``, ``regrasps`` and ``object``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from lowlevel.errors import InputError

__all__ = ["PLAN_FORMAT", "world_json", "action_json", "write_plan", "read_plan", "mesh_spec"]

PLAN_FORMAT = "reorient-plan/1"


def mesh_spec(source: str) -> str:
    """The mesh reference stored in a plan: a catalogue name or an absolute file path."""
    return source.removeprefix("catalogue:")


def world_json(world) -> dict:
    """Robot, table, obstacles and objects of a :class:`~tamp.world.World`."""
    robot = world.robot
    scene = world.scene
    return {
        "format": PLAN_FORMAT,
        "robot": {
            "name": robot.name,
            "urdf": str(robot.urdf_path),
            "tcp_frame": robot.tcp_frame,
            "base_pose": np.asarray(robot.T_world_base).tolist(),
            "joint_names": list(robot.arm_joint_names),
            "home": [float(v) for v in robot.q_home],
            "gripper": world.gripper.name,
            "config": scene.robot.name if scene.robot.urdf is None else None,
        },
        "world": {
            "table_z": 0.0,
            "obstacles": [
                {
                    "name": o.name,
                    "mesh": mesh_spec(world.obstacle_models[o.name].source),
                    "pose": np.asarray(o.T_world_obstacle).tolist(),
                }
                for o in scene.obstacles
            ],
        },
        "objects": {
            name: {
                "mesh": mesh_spec(world.objects[name].source),
                "start_pose": np.asarray(o.T_world_start).tolist(),
                "goal_pose": None
                if o.T_world_goal is None
                else np.asarray(o.T_world_goal).tolist(),
            }
            for name, o in scene.objects.items()
        },
    }


def action_json(name: str, object_name: str, plan) -> dict:
    """One action of a plan from a :class:`~midlevel.regrasp.RegraspPlan`."""
    body = plan.to_json()
    body.pop("object", None)
    return {"name": name, "object": object_name, **body}


def write_plan(path: str | os.PathLike, data: dict) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(data, indent=1))
    return p


def read_plan(path: str | os.PathLike) -> dict:
    p = Path(path)
    if not p.is_file():
        raise InputError(f"plan file not found: {p}")
    try:
        data = json.loads(p.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{p}: not a JSON plan ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != PLAN_FORMAT:
        raise InputError(f"{p}: not a plan file (expected format {PLAN_FORMAT!r})")
    return data
