"""Mid-level tier: grasps, placements, motion primitives and the regrasp graph (paper IV).

Names are imported lazily, so ``import midlevel`` stays cheap.
"""

from importlib import import_module

__all__ = [
    "ObjectModel",
    "load_object",
    "catalogue",
    "Gripper",
    "GripperPart",
    "get_gripper",
    "load_gripper_urdf",
    "Grasp",
    "GraspSet",
    "GraspParams",
    "plan_grasps",
    "Placement",
    "PlacementParams",
    "stable_placements",
    "associate_grasps",
    "plan_placements",
    "placement_at",
    "KeyPose",
    "RegraspGraph",
    "RegraspParams",
    "RegraspSpot",
    "RegraspPlan",
    "RegraspSolver",
    "RegraspFailure",
    "HandoverNode",
    "handover_node",
    "handover_nodes",
    "sample_handover_poses",
    "DualCosts",
    "DualPlan",
    "DualStep",
    "plan_dual",
]

_WHERE = {
    "ObjectModel": "objects",
    "load_object": "objects",
    "catalogue": "objects",
    "Gripper": "gripper",
    "GripperPart": "gripper",
    "get_gripper": "gripper",
    "load_gripper_urdf": "gripper_urdf",
    "Grasp": "grasps",
    "GraspSet": "grasps",
    "GraspParams": "grasps",
    "plan_grasps": "grasps",
    "Placement": "placements",
    "PlacementParams": "placements",
    "stable_placements": "placements",
    "associate_grasps": "placements",
    "plan_placements": "placements",
    "placement_at": "resting_poses",
    "KeyPose": "keyposes",
    "RegraspGraph": "regrasp_graph",
    "RegraspParams": "regrasp",
    "RegraspSpot": "regrasp",
    "RegraspPlan": "regrasp_search",
    "RegraspSolver": "regrasp",
    "RegraspFailure": "regrasp_search",
    "HandoverNode": "handover",
    "handover_node": "handover",
    "handover_nodes": "handover",
    "sample_handover_poses": "handover",
    "DualCosts": "dual_regrasp",
    "DualPlan": "dual_regrasp",
    "DualStep": "dual_regrasp",
    "plan_dual": "dual_regrasp",
}


def __getattr__(name: str):
    if name in _WHERE:
        return getattr(import_module(f"midlevel.{_WHERE[name]}"), name)
    raise AttributeError(f"module 'midlevel' has no attribute {name!r}")


def __dir__():
    return sorted(__all__)
