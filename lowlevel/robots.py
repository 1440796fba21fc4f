"""Shipped robot configurations from the ``example-robot-data`` package.

* ``"panda"``: Franka Emika Panda with its hand (``panda.urdf``: link meshes, box-shaped
  fingers), TCP frame ``panda_hand_tcp`` (0.1034 m along the hand's ``z``), SRDF
  ``panda.srdf`` (disabled pairs, ``default`` home state). The jaw width drives the two finger
  joints.
* ``"ur5"``: Universal Robots UR5 (``ur5_joint_limited_robot.urdf``, joints within ±π) with
  SRDF ``ur5_joint_limited_robot.srdf``. A tool given as :class:`~lowlevel.tool.Tool` is
  mounted at ``tool0`` and its TCP becomes frame ``tool_tcp``; without a tool the TCP is
  ``tool0``. Home: ``[0, -π/2, π/2, -π/2, -π/2, 0]`` (flange pointing down).

Both bases default to the world origin (identity ``T_world_base``); the scene places the
robot, e.g. ``load_robot("panda", T_world_base=make_transform(None, [0, 0, 0.0]))``.
"""

from __future__ import annotations

import math

import numpy as np

from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_loading import example_robot_data_dir
from lowlevel.tool import Tool

__all__ = ["ROBOT_NAMES", "load_robot"]

ROBOT_NAMES = ("panda", "ur5")

_PANDA_TCP_OFFSET = 0.1034  # m along panda_hand z (franka_description's hand TCP)


def load_robot(
    name: str = "panda",
    T_world_base: np.ndarray | None = None,
    tool: Tool | None = None,
) -> Robot:
    """Load a shipped robot configuration by name (``"panda"`` or ``"ur5"``)."""
    root = example_robot_data_dir() / "robots"
    if name == "panda":
        if tool is not None:
            raise InputError("the panda configuration has its hand in the URDF; tool must be None")
        d = root / "panda_description"
        urdf = d / "urdf" / "panda.urdf"
        hand_tcp = None
        if "panda_hand_tcp" not in urdf.read_text():
            # older descriptions lack the TCP link: add it as a frame on the hand
            T = np.eye(4)
            T[2, 3] = _PANDA_TCP_OFFSET
            hand_tcp = Tool((), T, flange_frame="panda_hand")
        return Robot.from_urdf(
            urdf,
            "panda_hand_tcp",
            arm_joints=[f"panda_joint{i}" for i in range(1, 8)],
            srdf_path=d / "srdf" / "panda.srdf",
            T_world_base=T_world_base,
            tool=hand_tcp,
            name="panda",
        )
    if name == "ur5":
        d = root / "ur_description"
        return Robot.from_urdf(
            d / "urdf" / "ur5_joint_limited_robot.urdf",
            "tool_tcp" if tool is not None else "tool0",
            arm_joints=[
                "shoulder_pan_joint",
                "shoulder_lift_joint",
                "elbow_joint",
                "wrist_1_joint",
                "wrist_2_joint",
                "wrist_3_joint",
            ],
            srdf_path=d / "srdf" / "ur5_joint_limited_robot.srdf",
            T_world_base=T_world_base,
            tool=tool,
            name="ur5",
            q_home=[0.0, -math.pi / 2, math.pi / 2, -math.pi / 2, -math.pi / 2, 0.0],
        )
    raise InputError(f"unknown robot {name!r}; known robots: {', '.join(ROBOT_NAMES)}")
