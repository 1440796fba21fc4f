"""Low-level tier: poses, the collision scene, the robot model and kinematics, motion planning.

This package knows nothing of grasps, placements or PDDL.
"""

from lowlevel.collision import CollisionScene
from lowlevel.errors import (
    InputError,
    LowLevelError,
    MidLevelError,
    ReorientError,
    SymbolicError,
)
from lowlevel.transform import Pose

__all__ = [
    "CollisionScene",
    "InputError",
    "LowLevelError",
    "MidLevelError",
    "Pose",
    "ReorientError",
    "SymbolicError",
]
