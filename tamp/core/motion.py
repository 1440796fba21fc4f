"""Low-level motion for a regrasp plan: OMPL between key poses, straight Cartesian primitives.

For every pair of consecutive key poses of a :class:`~midlevel.regrasp_search.RegraspPlan` (each
segment planned by :mod:`tamp.core.segments`, joined here into the action's trajectory):

* **Cartesian segments** — the four primitives (pregrasp -> grasp, grasp -> lift,
  lower -> place, place -> release): the TCP moves along the straight line between the two
  key poses; IK is tracked every ``cartesian_step`` metres
  (:func:`lowlevel.ik.solve_ik_path`), the joint path must be continuous and end at the next
  key pose's configuration, and every waypoint is collision-checked. The object may touch the
  bodies it rests on only while the TCP is within ``contact_distance`` of the grasp/place key
  pose; nothing else may touch.
* **Free segments** — everything else (home -> pregrasp, lift -> lower while holding the
  object, release -> next pregrasp, release -> home): OMPL RRTConnect in joint space
  (:func:`lowlevel.motion.plan_joint_motion`), with a validity checker covering joint limits,
  the robot's links against the table, the obstacles and the other objects, self-collision,
  and the held object (attached at its grasp) or the resting object (as an obstacle). The
  straight joint line is tried first, its states (every ``resolution``) checked in one
  batched collision query; only when it collides does the sampling planner run, with the
  batched checker (:meth:`~lowlevel.robot_collision.RobotCollisionChecker.is_valid_batch`,
  stopping at the first colliding state) for its edges, shortcuts and dense recheck.

Swept distance: every check above is made at states close enough that no point of the robot
or of the held object moves more than ``MotionSettings.workspace_step`` (5 mm) between two of
them (:meth:`lowlevel.robot.Robot.sweep_radii`, with the held object's reach from the TCP);
between Cartesian waypoints the joint interpolation is checked the same way.

The jaws: when the width changes between two key poses, the change is a segment of its own
(:attr:`~lowlevel.trajectory.SegmentKind.GRIPPER`, ``from == to``) with the arm still at a
key pose: closing after the arm has arrived (at a grasp, followed by a repeated waypoint while
the fingers settle on the object: ``grip_settle``), opening before it leaves (at a place pose,
followed by the same settling wait). The motion between is planned and checked at the larger
width, and the time stamps respect the finger speed limit
(:attr:`lowlevel.robot.Robot.finger_speed`).

The result is a :class:`~lowlevel.trajectory.ActionTrajectory` (written as the action's
``"trajectory"`` of the plan file, see :mod:`tamp.formats`), time-parameterised with the
URDF's joint velocity limits and the jaw width's rate limit. Each of its
:class:`~lowlevel.trajectory.MotionSegment` s holds the key pose indices, the primitive
(:class:`~lowlevel.trajectory.SegmentKind`), the waypoint indices and the planning time;
free segments add the planner's ``method`` (``"straight"``, ``"rrtconnect"``,
``"rrtconnect+simplify"``), ``n_validity_checks``, ``length_before_simplify`` and
``length_after_simplify`` (joint-space path lengths, rad).

Determinism: the sampling planner and the path simplifier's shortcuts are seeded per segment
(``seed`` plus the segment index); the simplifier's effort is a fixed number of attempts and
its budget (the planning budget again) only a cap that a loaded machine does not reach, so the
same inputs and seed give the same trajectory.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.motion import WORKSPACE_STEP
from lowlevel.trajectory import (
    ActionTrajectory,
    MotionSegment,
    SegmentKind,
    Trajectory,
    time_parameterize_runs,
)
from midlevel.cache import ResultCache, make_key, obstacles_digest, robot_digest
from midlevel.keyposes import KeyPose, KeyPoseKind
from tamp.core.segments import ActionCheckers, plan_cartesian_segment, plan_free_segment

if TYPE_CHECKING:  # pragma: no cover
    from lowlevel.robot import Robot
    from midlevel.regrasp_search import RegraspPlan
    from tamp.core.world import World

__all__ = ["MotionSettings", "CARTESIAN_PAIRS", "plan_action_motion", "plan_keypose_motion"]

#: Consecutive key-pose kinds joined by a straight Cartesian move of the TCP.
CARTESIAN_PAIRS = frozenset(
    {
        (KeyPoseKind.PREGRASP, KeyPoseKind.GRASP),
        (KeyPoseKind.GRASP, KeyPoseKind.LIFT),
        (KeyPoseKind.LOWER, KeyPoseKind.PLACE),
        (KeyPoseKind.PLACE, KeyPoseKind.RELEASE),
        (KeyPoseKind.LOWER, KeyPoseKind.HOLD),
        (KeyPoseKind.HOLD, KeyPoseKind.USE),
        (KeyPoseKind.USE, KeyPoseKind.HOLD),
        # a handover (plans of several arms): the receiver's approach, the giver's release
        (KeyPoseKind.PREGRASP, KeyPoseKind.HANDOVER),
        (KeyPoseKind.HANDOVER, KeyPoseKind.RELEASE),
    }
)


@dataclass(frozen=True)
class MotionSettings:
    """Parameters of the low-level tier.

    Attributes:
        resolution: joint-space distance (rad) between two validity checks along a free
            motion.
        time_limit: OMPL budget per free segment, seconds (for planning; the path
            simplifier gets the same budget again).
        seed: seed of the sampling planner (with the segment index added per segment).
        cartesian_step: TCP distance between IK waypoints along a primitive, metres.
        max_joint_step: largest joint change between two Cartesian waypoints, radians.
        contact_distance: the object may touch its support while the TCP is within this
            distance of the grasp/place key pose, metres.
        workspace_step: metres; every motion (free edges, shortcuts, dense rechecks, the
            straight joint line, and the joint interpolation between Cartesian waypoints) is
            checked at states close enough that no point of the robot or of the held object
            moves more than this between two checks (bounded with
            :meth:`lowlevel.robot.Robot.sweep_radii`).
        max_acceleration: rad/s^2 (m/s^2 for prismatic joints), every arm joint's
            acceleration limit in the time-parameterisation (URDFs state none): the arm starts
            and stops smoothly at every key pose and around every jaw motion.
        grip_settle: seconds the arm stays still after the jaws close on the object (before
            the lift) and after they open (before the retreat), so that the fingers have
            settled.
    """

    resolution: float = 0.02
    time_limit: float = 2.0
    seed: int = 0
    cartesian_step: float = 0.005
    max_joint_step: float = 0.1
    contact_distance: float = 0.002
    workspace_step: float = WORKSPACE_STEP
    max_acceleration: float = 1.2
    grip_settle: float = 0.2


def plan_keypose_motion(
    robot: Robot,
    scene: CollisionScene,
    object_vertices: np.ndarray,
    object_faces: np.ndarray,
    keyposes: Sequence[KeyPose],
    grasps_in_object: np.ndarray,
    settings: MotionSettings | None = None,
    label: str = "action",
) -> ActionTrajectory:
    """Trajectory through ``keyposes`` (a sequence of :class:`~midlevel.keyposes.KeyPose`).

    Args:
        robot: the :class:`~lowlevel.robot.Robot`.
        scene: the world without the moved object (table, obstacles, other objects).
        object_vertices, object_faces: the moved object's mesh, ``(n, 3)`` float and
            ``(m, 3)`` int, object frame.
        keyposes: the plan's key poses, home to home.
        grasps_in_object: ``(t, 4, 4)`` float, ``T_object_tcp`` of each transfer.
        settings: low-level parameters.
        label: prefix of segment names in errors.

    Returns:
        the :class:`~lowlevel.trajectory.ActionTrajectory` through every key pose.

    Raises:
        LowLevelError: a segment has no valid motion (the message names it and why).
    """
    s = settings or MotionSettings()
    geometry = mesh_geometry(object_vertices, object_faces)
    s = settings or MotionSettings()
    geometry = mesh_geometry(object_vertices, object_faces)
    checkers = ActionCheckers(robot, scene, geometry, keyposes[0].T_world_object)
    out = _TrajectoryBuilder()
    transfer = -1
    out.push(keyposes[0].q, keyposes[0].gripper_width, False, -1, 0)
    for k in range(len(keyposes) - 1):
        a, b = keyposes[k], keyposes[k + 1]
        if a.kind == KeyPoseKind.PREGRASP:
            transfer += 1
        held = a.holding and b.holding
        name = f"{label} {k}->{k + 1} ({a.kind} -> {b.kind})"
        start_index = out.last
        t0 = time.perf_counter()
        path, kind, stats = _plan_segment(
            robot, checkers, geometry, object_vertices, a, b, grasps_in_object, transfer, held,
            s, k, name,
        )  # fmt: skip
        out.add_segment(k, a, b, path, kind, stats, transfer, held, start_index, t0)
    return out.build(robot, s)


def _plan_segment(
    robot,
    checkers: ActionCheckers,
    geometry,
    vertices: np.ndarray,
    a,
    b,
    grasps_in_object: np.ndarray,
    transfer: int,
    held: bool,
    s: MotionSettings,
    k: int,
    name: str,
) -> tuple[np.ndarray, SegmentKind, dict]:
    """The joint path from key pose ``a`` to ``b`` (segment ``k``, transfer ``transfer``), its
    primitive and the planner's statistics: a straight Cartesian move for the pairs of
    :data:`CARTESIAN_PAIRS`, else a free motion."""
    if (a.kind, b.kind) in CARTESIAN_PAIRS:
        path, _ = plan_cartesian_segment(
            robot, checkers, geometry, vertices, a, b, grasps_in_object[transfer], s, name
        )
        return path, SegmentKind.CARTESIAN, {}
    path, _, stats = plan_free_segment(
        robot, checkers, geometry, vertices, a, b, grasps_in_object, transfer, held, s, k, name
    )
    return path, SegmentKind.FREE, stats


class _TrajectoryBuilder:
    """The waypoints of one action's trajectory as its segments are planned: per waypoint the
    joints, jaw width, holding flag, transfer index (-1 when not holding) and key pose index
    (-1 between key poses), and the :class:`~lowlevel.trajectory.MotionSegment` s."""

    def __init__(self) -> None:
        self.Q: list[np.ndarray] = []
        self.W: list[float] = []
        self.H: list[bool] = []
        self.X: list[int] = []
        self.K: list[int] = []
        self.segments: list[MotionSegment] = []

    @property
    def last(self) -> int:
        """Index of the last waypoint."""
        return len(self.Q) - 1

    def push(self, q, w, held, transfer, key) -> None:
        """Append one waypoint."""
        self.Q.append(np.asarray(q, dtype=np.float64))
        self.W.append(float(w))
        self.H.append(bool(held))
        self.X.append(int(transfer))
        self.K.append(int(key))

    def add_segment(
        self, k: int, a, b, path: np.ndarray, kind: SegmentKind, stats: dict, transfer: int,
        held: bool, start_index: int, t0: float,
    ) -> None:  # fmt: skip
        """Append the motion ``path`` from key pose ``k`` (``a``) to ``k + 1`` (``b``),
        planned from ``t0`` (``time.perf_counter``) on, with the jaw motions around it: the
        jaws open at ``a`` before the arm moves, close at ``b`` after it has arrived, and the
        arm moves with them at the larger width."""
        w_a, w_b = float(a.gripper_width), float(b.gripper_width)
        opens, closes = w_b > w_a + 1e-12, w_b < w_a - 1e-12
        if opens:
            start_index = self._open_jaws(k, path[0], w_b)
        w_move = max(w_a, w_b)
        for i in range(1, len(path)):
            last = i == len(path) - 1
            arrive = last and not closes
            holding = b.holding if arrive else held
            self.push(
                path[i], w_move, holding, transfer if holding else -1, k + 1 if arrive else -1
            )
        self.segments.append(
            MotionSegment(k, k + 1, kind, start_index, self.last, time.perf_counter() - t0, **stats)
        )
        if closes:
            self._close_jaws(k + 1, path[-1], w_b, a.holding, b.holding, transfer)

    def _open_jaws(self, k: int, q: np.ndarray, width: float) -> int:
        """The jaws open to ``width`` at key pose ``k`` (the arm at ``q``) before the arm
        moves, then the fingers settle; the index of the last waypoint."""
        g0 = self.last
        self.push(q, width, False, -1, -1)
        self.push(q, width, False, -1, -1)
        self.segments.append(MotionSegment(k, k, SegmentKind.GRIPPER, g0, self.last))
        return self.last

    def _close_jaws(
        self, k: int, q: np.ndarray, width: float, was_holding: bool, holding: bool, transfer: int
    ) -> None:
        """The jaws close to ``width`` at key pose ``k`` (the arm at ``q``) after the arm has
        arrived; on an object (``holding`` and not ``was_holding``), the fingers settle before
        the arm moves on."""
        g0 = self.last
        self.push(q, width, holding, transfer if holding else -1, k)
        if holding and not was_holding:
            self.push(q, width, True, transfer, -1)
        self.segments.append(MotionSegment(k, k, SegmentKind.GRIPPER, g0, self.last))

    def build(self, robot, s: MotionSettings) -> ActionTrajectory:
        """The time-parameterised trajectory (:func:`_timing`)."""
        q_arr = np.array(self.Q)
        w_arr = np.array(self.W)
        times = _timing(robot, q_arr, w_arr, np.array(self.K), s)
        return ActionTrajectory(
            Trajectory(q_arr, w_arr, np.array(self.H, dtype=bool), times),
            np.array(self.X, dtype=np.int64),
            np.array(self.K, dtype=np.int64),
            tuple(self.segments),
        )


def _timing(
    robot, Q: np.ndarray, W: np.ndarray, keypose: np.ndarray, s: MotionSettings
) -> np.ndarray:
    """Time stamps ``(k,)`` (s) of waypoints ``Q`` ``(k, n)`` with jaw widths ``W`` ``(k,)``:
    velocity limits from the URDF, ``s.max_acceleration``, the finger speed limit; the arm
    rests at every key pose and around every jaw motion; an interval where nothing moves (a
    repeated waypoint) lasts ``s.grip_settle``."""
    arm_still = np.all(np.abs(np.diff(Q, axis=0)) <= 1e-12, axis=1)
    jaw_still = np.abs(np.diff(W)) <= 1e-12
    still = np.flatnonzero(arm_still)
    rests = np.concatenate([np.flatnonzero(keypose >= 0), still, still + 1])
    dwell = np.where(arm_still & jaw_still, float(s.grip_settle), 0.0)
    width_speed = None if robot.finger_speed is None else 2.0 * robot.finger_speed
    return time_parameterize_runs(
        Q,
        robot.velocity_limits,
        np.full(Q.shape[1], float(s.max_acceleration)),
        rests,
        widths=W if width_speed is not None else None,
        width_speed=width_speed,
        dwell=dwell,
    )


_SEGMENT_KINDS = tuple(SegmentKind)


def _trajectory_arrays(t: ActionTrajectory) -> dict[str, np.ndarray]:
    """An :class:`~lowlevel.trajectory.ActionTrajectory` as arrays for the result cache."""
    tr = t.trajectory
    seg = t.segments

    def opt(v, none):
        return none if v is None else v

    return {
        "waypoints": tr.waypoints,
        "gripper_width": tr.gripper_width,
        "holding": tr.holding,
        "times": np.zeros(0) if tr.times is None else tr.times,
        "has_times": np.array(tr.times is not None),
        "transfer": t.transfer,
        "keypose": t.keypose,
        "seg_int": np.array(
            [
                [
                    s.from_keypose,
                    s.to_keypose,
                    _SEGMENT_KINDS.index(s.kind),
                    s.start,
                    s.end,
                    opt(s.n_validity_checks, -1),
                ]
                for s in seg
            ],
            dtype=np.int64,
        ).reshape(-1, 6),  # fmt: skip
        "seg_float": np.array(
            [
                [
                    s.planning_time_s,
                    opt(s.length_before_simplify, np.nan),
                    opt(s.length_after_simplify, np.nan),
                ]
                for s in seg
            ],
            dtype=np.float64,
        ).reshape(-1, 3),  # fmt: skip
        "seg_method": np.array([opt(s.method, "") for s in seg], dtype=str),
    }


def _trajectory_from_arrays(a) -> ActionTrajectory:
    segments = []
    for row, (pt, lb, la), method in zip(
        a["seg_int"], a["seg_float"], a["seg_method"], strict=True
    ):
        segments.append(
            MotionSegment(
                from_keypose=int(row[0]),
                to_keypose=int(row[1]),
                kind=_SEGMENT_KINDS[int(row[2])],
                start=int(row[3]),
                end=int(row[4]),
                planning_time_s=float(pt),
                method=str(method) or None,
                n_validity_checks=None if row[5] < 0 else int(row[5]),
                length_before_simplify=None if np.isnan(lb) else float(lb),
                length_after_simplify=None if np.isnan(la) else float(la),
            )  # fmt: skip
        )
    trajectory = Trajectory(
        a["waypoints"], a["gripper_width"], a["holding"],
        a["times"] if bool(a["has_times"]) else None,
    )  # fmt: skip
    return ActionTrajectory(trajectory, a["transfer"], a["keypose"], tuple(segments))


def plan_action_motion(
    world: World,
    object_name: str,
    plan: RegraspPlan,
    obstacles: CollisionScene | None = None,
    seed: int = 0,
    settings: MotionSettings | None = None,
) -> ActionTrajectory:
    """:func:`plan_keypose_motion` for one object of a :class:`~tamp.core.world.World`.

    ``obstacles`` holds the other objects at their current poses (added to the world's
    static scene). With the world's result cache, the trajectory is kept under a key of
    everything it depends on (robot, scene with every body's pose and shape, object mesh, key
    poses, grasps, settings, the version of kind ``"motion"`` of
    :data:`midlevel.cache.ALGORITHM_VERSIONS`) and read back when the same motion is
    asked again (the planner is deterministic for its seed, so the answer is the same).
    """
    scene = world.collision.merged(obstacles)
    settings = settings or MotionSettings(seed=seed)
    obj = world.objects[object_name]
    cache = key = None
    if getattr(world, "use_cache", False):
        cache = ResultCache(world.cache_dir)
        key = make_key(
            "motion",
            robot=robot_digest(world.robot),
            scene=obstacles_digest(scene),
            object=obj.digest,
            keyposes=list(plan.keyposes),
            grasps=np.asarray(plan.grasps_in_object, dtype=np.float64),
            settings=settings,
        )
        arrays = cache.get(key)
        if arrays is not None:
            try:
                return _trajectory_from_arrays(arrays)
            except (KeyError, ValueError, IndexError, TypeError):
                pass  # an entry of another layout: plan again and replace it
    trajectory = plan_keypose_motion(
        world.robot,
        scene,
        obj.vertices,
        obj.faces,
        plan.keyposes,
        plan.grasps_in_object,
        settings,
        label=object_name,
    )
    if cache is not None and key is not None:
        cache.put(key, _trajectory_arrays(trajectory), kind="motion")
    return trajectory
