"""Low-level tier: poses, the collision scene, the robot model and kinematics, motion planning.

This package knows nothing of grasps, placements or PDDL. Names are imported lazily, so
``import lowlevel`` stays cheap (pinocchio and OMPL load on first use).
"""

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the lazily imported names, for type checkers
    from lowlevel.collision import CollisionScene
    from lowlevel.errors import (
        InputError,
        LowLevelError,
        MidLevelError,
        ReorientError,
        SymbolicError,
    )
    from lowlevel.ik import IKParams, IKResult, solve_ik, solve_ik_path
    from lowlevel.motion import JointPath, MotionFailure, MotionParams, plan_joint_motion
    from lowlevel.robot import Robot
    from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker
    from lowlevel.robots import load_robot
    from lowlevel.tool import Tool, ToolPart
    from lowlevel.trajectory import Trajectory, time_parameterize
    from lowlevel.transform import Pose
    from lowlevel.urdf_source import JointLimits, VisualMesh, prepare_urdf, visual_meshes

__all__ = [
    # errors
    "ReorientError",
    "InputError",
    "LowLevelError",
    "MidLevelError",
    "SymbolicError",
    # geometry
    "Pose",
    "CollisionScene",
    # robot
    "Robot",
    "Tool",
    "ToolPart",
    "load_robot",
    "JointLimits",
    "prepare_urdf",
    "visual_meshes",
    "VisualMesh",
    "RobotCollisionChecker",
    "AttachedBody",
    # kinematics
    "IKParams",
    "IKResult",
    "solve_ik",
    "solve_ik_path",
    # motion
    "MotionParams",
    "JointPath",
    "MotionFailure",
    "plan_joint_motion",
    "Trajectory",
    "time_parameterize",
]

_WHERE = {
    "ReorientError": "errors",
    "InputError": "errors",
    "LowLevelError": "errors",
    "MidLevelError": "errors",
    "SymbolicError": "errors",
    "Pose": "transform",
    "CollisionScene": "collision",
    "Robot": "robot",
    "Tool": "tool",
    "ToolPart": "tool",
    "load_robot": "robots",
    "JointLimits": "urdf_source",
    "prepare_urdf": "urdf_source",
    "visual_meshes": "urdf_source",
    "VisualMesh": "urdf_source",
    "RobotCollisionChecker": "robot_collision",
    "AttachedBody": "robot_collision",
    "IKParams": "ik",
    "IKResult": "ik",
    "solve_ik": "ik",
    "solve_ik_path": "ik",
    "MotionParams": "motion",
    "JointPath": "motion",
    "MotionFailure": "motion",
    "plan_joint_motion": "motion",
    "Trajectory": "trajectory",
    "time_parameterize": "trajectory",
}


def __getattr__(name: str) -> object:
    if name in _WHERE:
        return getattr(import_module(f"lowlevel.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'lowlevel' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
