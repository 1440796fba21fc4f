"""Independent replay and validation of plan files (``tamp validate PLAN.json``).

The validator re-derives everything a plan claims from the plan file alone, with code of its
own: the robot from the plan's URDF and gripper description (:mod:`tamp.checks.validate.robot`), the
table, obstacles and objects from their meshes in the file (:mod:`tamp.checks.validate.scene`), and it
replays the robot motion densely (pinocchio for the kinematics, coal for the collision
queries). It imports nothing of the planners (``midlevel``, ``tamp.core.world``, the motion
planners, the robot registry), so that a bug there cannot hide itself.

Modules: :mod:`~tamp.checks.validate.report` (violations, report), :mod:`~tamp.checks.validate.plan`
(reading actions through :mod:`tamp.formats`), :mod:`~tamp.checks.validate.robot`,
:mod:`~tamp.checks.validate.scene`, :mod:`~tamp.checks.validate.replay` (one action),
:mod:`~tamp.checks.validate.grasp`, :mod:`~tamp.checks.validate.stability`, :mod:`~tamp.checks.validate.timing`
(times, speeds, order), :mod:`~tamp.checks.validate.tolerances`, :mod:`~tamp.checks.validate.validator`
(:func:`validate_plan`); plans of several arms (``arms``): :mod:`~tamp.checks.validate.arm_plan`
(their actions read per arm) and :mod:`~tamp.checks.validate.arms` (their checks: every arm
with the others where they stand, arm against arm, handovers; kinds ``arm-collision`` and
``handover``; every violation names its arm, the report counts states per arm).

What is replayed
----------------
Actions run in order. Each action's ``trajectory`` (or, without one, its key poses joined by
straight joint-space segments: ``motion_checked=False``) is interpolated so that no joint moves
more than ``resolution`` rad between two checked states (and the jaw no more than 2 mm). The
object of an action moves with the hand between two consecutive waypoints exactly when both
are ``holding``; its pose in the hand is fixed when the hand closes (the pose where it rested,
seen from the TCP); when the hand opens it stays where it was put. Objects not involved rest
where they are and are obstacles for the robot and for the held object.

The plan is read through the typed models of :mod:`tamp.formats` (an unreadable plan or
action is a ``format`` violation naming the key path; so are non-finite numbers, wrong counts
and trajectory segments that do not join consecutive key poses). Every object with a goal pose
must end at it, whatever the actions (a plan with no actions reaches no goal); an object that
no action moves stays at its start pose (``tamp reorient`` moves one object of a scene and
writes a goal for that object only).

Executability
-------------
* ``times``: time stamps must strictly increase; ``arm-speed``: no arm joint faster than its
  URDF velocity limit; ``finger-speed``: the jaw width no faster than twice the URDF jaw
  joints' limit (or, for a gripper not in the URDF, ``robot.gripper.max_width_speed``, default
  :data:`DEFAULT_WIDTH_SPEED`); checked when the trajectory has times.
* ``order``: the geometric actions of ``symbolic_plan`` are the plan's actions, in order.

Contact rules
-------------
* Robot links must not touch anything (zero-margin coal queries: touching is a collision):
  the table (a slab under ``z = table_z``), the obstacles, the resting objects, the held object
  (except the hand, below), and themselves (all link pairs minus the SRDF's disabled pairs,
  minus rigidly connected and parent/child links). Links fixed to the robot base are not
  tested against the table and the obstacles (a base stands on something). A gripper not in
  the URDF is every part of the plan's gripper, its fingers at the jaw width of the moment.
* The hand (the jaw-driven links, the mounted gripper's parts and the links fixed to the TCP's
  link) may touch the object of the action while it is held, and, when not holding, while the
  TCP is within :data:`CONTACT_WINDOW` (2 mm) of a ``grasp`` or ``place`` key pose of the
  action (the pads close on / open off the object there).
* The held object must not touch anything, except the bodies it rests on at a ``grasp`` or
  ``place`` key pose ("supports": the bodies the object would hit when lowered by
  :data:`SUPPORT_TOL`, 1 mm, at that key pose), and those only while the TCP is within
  :data:`CONTACT_WINDOW` of that key pose (on the way in and out of the cartesian segments).
* Resting objects (at the start, and every object just released) must not sink into the
  table, the obstacles or each other: they are tested lifted by :data:`RESTING_DEPTH`
  (0.5 mm), so resting contact and penetration up to 0.5 mm pass; for a pair of objects the
  test passes when lifting either one separates them (one rests on the other).
* Grasp width: at the start of every transfer the object's section between the finger pads
  (the plan's ``pad_width`` across and ``finger_length`` along the approach axis) must span
  the jaw width within :data:`WIDTH_MATCH_TOL` (3 mm); the object may reach into a finger
  only through its pad, at most :data:`PAD_COMPLIANCE` (1 mm) behind the pad plane (the depth
  along the jaw axis of the object's deepest point inside the finger, computed exactly), and
  must not overlap the gripper's fixed parts (the pad contact model of
  :mod:`tamp.checks.validate.grasp`, the grasp planner's too); the width must match the plan's grasp
  width and stay constant while holding (0.5 mm).
* Every release, goals included, must be statically stable (:mod:`tamp.checks.validate.stability`):
  the centre of mass projects at least :data:`STABILITY_MARGIN` (2 mm) inside the convex hull
  of the contacts with the table, the obstacles and the other objects.
"""

from tamp.checks.validate.report import VIOLATION_KINDS, ValidationReport, Violation
from tamp.checks.validate.robot import ReplayRobot, load_plan_robot
from tamp.checks.validate.timing import BOOKKEEPING_ACTIONS
from tamp.checks.validate.tolerances import (
    CONTACT_TOL,
    CONTACT_WINDOW,
    DEFAULT_WIDTH_SPEED,
    FINGER_PENETRATION_TOL,
    MAX_REPLAY_STATES,
    PAD_COMPLIANCE,
    RESTING_DEPTH,
    STABILITY_MARGIN,
    SUPPORT_TOL,
    WIDTH_MATCH_TOL,
)
from tamp.checks.validate.validator import validate_plan

__all__ = [
    "VIOLATION_KINDS",
    "Violation",
    "ValidationReport",
    "ReplayRobot",
    "load_plan_robot",
    "validate_plan",
    "BOOKKEEPING_ACTIONS",
    "CONTACT_WINDOW",
    "CONTACT_TOL",
    "DEFAULT_WIDTH_SPEED",
    "RESTING_DEPTH",
    "STABILITY_MARGIN",
    "SUPPORT_TOL",
    "WIDTH_MATCH_TOL",
    "FINGER_PENETRATION_TOL",
    "PAD_COMPLIANCE",
    "MAX_REPLAY_STATES",
]
