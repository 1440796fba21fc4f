"""The validator's tolerances and bounds, each documented with its unit."""

from __future__ import annotations

__all__ = [
    "CONTACT_WINDOW",
    "RESTING_DEPTH",
    "SUPPORT_TOL",
    "WIDTH_MATCH_TOL",
    "FINGER_PENETRATION_TOL",
    "PAD_COMPLIANCE",
    "HAND_OVERLAP_TOL",
    "WIDTH_CONSTANT_TOL",
    "JAW_RESOLUTION",
    "Q_MATCH_TOL",
    "MAX_REPLAY_STATES",
    "STABILITY_MARGIN",
    "CONTACT_TOL",
    "DEFAULT_WIDTH_SPEED",
    "SPEED_TOL",
    "TABLE_SIZE",
]

#: m, TCP distance to a grasp / place key pose within which hand-object contact is allowed.
CONTACT_WINDOW = 2e-3
#: m, resting objects are tested lifted by this much (resting contact is not a collision).
RESTING_DEPTH = 5e-4
#: m, how far a held object is lowered at a grasp / place key pose to find what it rests on.
SUPPORT_TOL = 1e-3
#: m, object extent between the pads vs the jaw width.
WIDTH_MATCH_TOL = 3e-3
#: m, how deep the object may reach into a finger through its pad at the start of a transfer:
#: the depth behind the pad plane (``y = ±width/2`` of the jaw frame), measured along the jaw
#: axis, of the deepest point of the object inside the finger (the pad contact model of
#: :mod:`tamp.checks.validate.grasp`; the grasp planner holds its grasps to the same 1 mm).
PAD_COMPLIANCE = 1e-3
#: m, former name of :data:`PAD_COMPLIANCE`.
FINGER_PENETRATION_TOL = PAD_COMPLIANCE
#: m, the hand's parts other than the pad layers are shrunk by this much on every side before
#: their overlap with the object is tested at a grasp (touching is not an overlap).
HAND_OVERLAP_TOL = 1e-6
#: m, jaw width vs the grasp width while holding.
WIDTH_CONSTANT_TOL = 5e-4
#: m, largest jaw width change between two checked states.
JAW_RESOLUTION = 2e-3
#: rad, trajectory waypoint vs its key pose, action end vs next start.
Q_MATCH_TOL = 1e-6
#: Most robot states one action may be replayed with (each is a forward kinematics and a
#: collision query, ~200 bytes): a finer ``resolution`` is an input error.
MAX_REPLAY_STATES = 2_000_000
#: m, how far inside its support polygon a released object's centre of mass must project
#: (the same margin as the planner's check of start and goal poses).
STABILITY_MARGIN = 2e-3
#: m, a vertex within this distance of a supporting surface (above or below it) is a contact.
CONTACT_TOL = 5e-4
#: m/s of jaw width, the finger speed limit of a gripper that is not in the URDF and whose
#: plan states no ``robot.gripper.max_width_speed``.
DEFAULT_WIDTH_SPEED = 0.1
#: Relative slack on velocity limits (time-parameterised plans run exactly at the limit).
SPEED_TOL = 1e-6
#: m, the table slab under ``z = table_z`` (x, y, thickness), centred under the robot base.
TABLE_SIZE = (20.0, 20.0, 1.0)
