"""Low-level motion for a regrasp plan: OMPL between key poses, straight Cartesian primitives.

For every pair of consecutive key poses of a :class:`~midlevel.regrasp_search.RegraspPlan`:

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
from dataclasses import dataclass

import numpy as np

from lowlevel.collision import CollisionScene, mesh_geometry
from lowlevel.errors import LowLevelError
from lowlevel.ik import solve_ik, solve_ik_path
from lowlevel.motion import (
    WORKSPACE_STEP,
    JointPath,
    MotionParams,
    plan_joint_motion,
)
from lowlevel.motion_validity import coarse_to_fine
from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker
from lowlevel.trajectory import (
    ActionTrajectory,
    MotionSegment,
    SegmentKind,
    Trajectory,
    step_counts,
    time_parameterize_runs,
)
from lowlevel.transform import invert
from midlevel.keyposes import KeyPoseKind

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


def _radius_about_tcp(vertices: np.ndarray, T_object_tcp: np.ndarray) -> float:
    """Largest distance (m) from the TCP origin to a vertex of an object held at
    ``T_object_tcp`` ``(4, 4)``."""
    T_tcp_object = invert(T_object_tcp)
    pts = np.asarray(vertices, dtype=np.float64) @ T_tcp_object[:3, :3].T + T_tcp_object[:3, 3]
    return float(np.linalg.norm(pts, axis=1).max())


def _support_bodies(scene: CollisionScene, geometry, T_world_object: np.ndarray) -> tuple[str, ...]:
    """Scene bodies the object touches where it rests (probed 0.5 mm lower)."""
    probe = np.array(T_world_object, dtype=np.float64)
    probe[2, 3] -= 5e-4
    return tuple(scene.colliding(geometry, probe))


def plan_keypose_motion(
    robot,
    scene: CollisionScene,
    object_vertices: np.ndarray,
    object_faces: np.ndarray,
    keyposes,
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
    checkers = _Checkers(robot, scene, geometry, keyposes[0].T_world_object)
    Q: list[np.ndarray] = []
    W: list[float] = []
    H: list[bool] = []
    X: list[int] = []
    K: list[int] = []
    segments: list[MotionSegment] = []

    def push(q, w, held, transfer, key):
        Q.append(np.asarray(q, dtype=np.float64))
        W.append(float(w))
        H.append(bool(held))
        X.append(int(transfer))
        K.append(int(key))

    transfer = -1
    push(keyposes[0].q, keyposes[0].gripper_width, False, -1, 0)
    for k in range(len(keyposes) - 1):
        a, b = keyposes[k], keyposes[k + 1]
        if a.kind == KeyPoseKind.PREGRASP:
            transfer += 1
        held = a.holding and b.holding
        name = f"{label} {k}->{k + 1} ({a.kind} -> {b.kind})"
        start_index = len(Q) - 1
        t0 = time.perf_counter()
        if (a.kind, b.kind) in CARTESIAN_PAIRS:
            path, widths = _cartesian(
                robot,
                checkers,
                geometry,
                object_vertices,
                a,
                b,
                grasps_in_object[transfer],
                s,
                name,
            )
            kind, stats = SegmentKind.CARTESIAN, {}
        else:
            path, widths, stats = _free(
                robot,
                checkers,
                geometry,
                object_vertices,
                a,
                b,
                grasps_in_object,
                transfer,
                held,
                s,
                k,
                name,
            )
            kind = SegmentKind.FREE
        w_a, w_b = float(a.gripper_width), float(b.gripper_width)
        opens, closes = w_b > w_a + 1e-12, w_b < w_a - 1e-12
        if opens:
            # the jaws open at key pose a before the arm moves, then the fingers settle
            g0 = len(Q) - 1
            push(path[0], w_b, False, -1, -1)
            push(path[0], w_b, False, -1, -1)
            segments.append(MotionSegment(k, k, SegmentKind.GRIPPER, g0, len(Q) - 1))
            start_index = len(Q) - 1
        # the arm moves with the jaws at the larger width (open before, closing after)
        w_move = max(w_a, w_b)
        for i in range(1, len(path)):
            last = i == len(path) - 1
            arrive = last and not closes
            holding = b.holding if arrive else held
            push(path[i], w_move, holding, transfer if holding else -1, k + 1 if arrive else -1)
        segments.append(
            MotionSegment(
                k, k + 1, kind, start_index, len(Q) - 1, time.perf_counter() - t0, **stats
            )
        )
        if closes:
            # the jaws close at key pose b after the arm has arrived; on an object, the
            # fingers settle before the arm moves on
            g0 = len(Q) - 1
            push(path[-1], w_b, b.holding, transfer if b.holding else -1, k + 1)
            if b.holding and not a.holding:
                push(path[-1], w_b, True, transfer, -1)
            segments.append(MotionSegment(k + 1, k + 1, SegmentKind.GRIPPER, g0, len(Q) - 1))
    q_arr = np.array(Q)
    w_arr = np.array(W)
    times = _timing(robot, q_arr, w_arr, np.array(K), s)
    return ActionTrajectory(
        Trajectory(q_arr, w_arr, np.array(H, dtype=bool), times),
        np.array(X, dtype=np.int64),
        np.array(K, dtype=np.int64),
        tuple(segments),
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


class _Checkers:
    """The collision checkers of one action, built once: the world alone (the robot holding
    the object, or not near it) and the world with the object resting where it is."""

    def __init__(self, robot, scene: CollisionScene, geometry, T_world_object: np.ndarray):
        self.scene = scene
        self.free = RobotCollisionChecker(robot, scene)
        self._with_object = scene.copy()
        self._with_object.add("object", geometry, T_world_object)
        self._resting = RobotCollisionChecker(robot, self._with_object)

    def resting(self, T_world_object: np.ndarray) -> RobotCollisionChecker:
        """The checker of the world with the object at ``T_world_object`` ``(4, 4)``."""
        self._with_object.set_pose("object", T_world_object)
        return self._resting


def _track_line(robot, q_a, q_b, T_a, T_b, n: int, max_step: float) -> np.ndarray | None:
    """``(m, n_arm)`` joint path of the straight TCP line ``T_a -> T_b`` from ``q_a`` to ``q_b``,
    or ``None`` when IK tracking jumps.

    Tracked from ``q_a`` first, then from ``q_b`` backwards (the mid-level tracks the primitives
    from the grasp or place pose outwards, in fewer, longer steps). A redundant arm may drift
    in its null space along the line and reach the far key pose's TCP at a configuration a
    little away from the key configuration: the path then ends with a self-motion, the TCP
    held at the far key pose while the joints move to the key configuration in steps of at
    most ``max_step`` (rad) (:func:`_self_motion`), as long as a tracked end within 0.05 rad
    is not available.
    """
    best = None
    for forward in (True, False):
        q0, q1 = (q_a, q_b) if forward else (q_b, q_a)
        T0, T1 = (T_a, T_b) if forward else (T_b, T_a)
        Q, ok = solve_ik_path(robot, T0, T1, n, q0, _COARSE * max_step)
        if not ok:
            continue
        Q = _refine(robot, np.array(Q), T0, T1, max_step)
        if Q is None:
            continue
        Q[0] = q0
        gap = float(np.max(np.abs(Q[-1] - q1)))
        if gap <= 0.05:
            Q[-1] = q1
            return Q if forward else Q[::-1].copy()
        if best is None:
            bridge = _self_motion(robot, Q[-1], q1, T1, max_step)
            if bridge is not None:
                Q = np.vstack([Q, bridge])
                best = Q if forward else Q[::-1].copy()
    return best


#: A tracked step may first be up to this many times ``max_joint_step``; such a step is then
#: refined (:func:`_refine`) and kept only if it shrinks like a smooth motion.
_COARSE = 4.0


def _refine(robot, Q: np.ndarray, T0, T1, max_step: float) -> np.ndarray | None:
    """The IK path ``Q`` ``(n, n_arm)`` of the line ``T0 -> T1`` with every step larger than
    ``max_step`` (rad) tracked again in finer steps between its two line points, or ``None``
    when a step does not shrink below ``max_step`` (a branch switch, not a fast but smooth
    stretch near a joint limit or a singularity). The mid-level tracks the same line in
    fewer, longer steps, so a steep stretch it accepts must not fail here for the
    discretisation alone."""
    from lowlevel.transform import interpolate_poses

    n = len(Q)
    steps = np.max(np.abs(np.diff(Q, axis=0)), axis=1)
    if np.all(steps <= max_step):
        return Q
    s = np.linspace(0.0, 1.0, n)
    out = [Q[:1]]
    for i in range(n - 1):
        if steps[i] <= max_step:
            out.append(Q[i + 1 : i + 2])
            continue
        k = int(np.ceil(2.0 * steps[i] / max_step)) + 1
        Ta, Tb = interpolate_poses(T0[None], T1[None], np.array([s[i], s[i + 1]]))[0]
        sub, ok = solve_ik_path(robot, Ta, Tb, k, Q[i], max_step)
        sub = np.asarray(sub)
        if not ok or np.max(np.abs(sub[-1] - Q[i + 1])) > max_step:
            return None
        out.append(sub[1:-1])
        out.append(Q[i + 1 : i + 2])
    return np.vstack(out)


def _self_motion(robot, q_from, q_to, T_world_tcp, max_step: float) -> np.ndarray | None:
    """``(k, n_arm)`` configurations from (not including) ``q_from`` to (including) ``q_to``,
    both at the TCP pose ``T_world_tcp`` ``(4, 4)``, that keep the TCP there: the joint line
    between them in steps of at most 0.05 rad, each step projected back onto the pose by IK
    seeded at it; ``None`` when a projection fails or the projected path jumps by more than
    ``max_step`` (rad) (the two configurations are on different branches)."""
    gap = float(np.max(np.abs(q_to - q_from)))
    if gap <= max_step and gap <= 0.05:
        return np.asarray(q_to, dtype=np.float64)[None].copy()
    k = int(np.ceil(gap / 0.05))
    u = np.linspace(0.0, 1.0, k + 1)[1:-1, None]
    seeds = q_from + u * (q_to - q_from)
    res = solve_ik(robot, np.repeat(np.asarray(T_world_tcp)[None], len(seeds), axis=0), seeds)
    if not np.all(res.success):
        return None
    Q = np.vstack([res.q, np.asarray(q_to, dtype=np.float64)[None]])
    steps = np.max(np.abs(np.diff(np.vstack([q_from[None], Q]), axis=0)), axis=1)
    if np.any(steps > max_step):
        return None
    return Q


def _cartesian(
    robot,
    checkers: _Checkers,
    geometry,
    vertices: np.ndarray,
    a,
    b,
    T_object_tcp,
    s: MotionSettings,
    name: str,
):
    """Straight TCP line from key pose ``a`` to ``b``: IK-tracked, continuous, checked."""
    T_a, T_b = robot.fk(a.q), robot.fk(b.q)
    dist = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
    n = max(2, int(np.ceil(dist / s.cartesian_step)) + 1)
    Q = _track_line(robot, a.q, b.q, T_a, T_b, n, s.max_joint_step)
    if Q is None:
        raise LowLevelError(f"{name}: the straight Cartesian move has a configuration jump")
    n = len(Q)
    held = a.holding and b.holding
    width = b.gripper_width if held else max(a.gripper_width, b.gripper_width)
    widths = np.full(n, width)
    widths[0], widths[-1] = a.gripper_width, b.gripper_width
    held_radius = _radius_about_tcp(vertices, T_object_tcp) if held else 0.0
    # the states checked: the waypoints and, between two, enough joint-interpolated states that
    # no point moves more than workspace_step between checks (the width of the waypoint after)
    parts = np.maximum(
        step_counts(np.diff(Q, axis=0), s.resolution),
        np.ceil(robot.sweep_bounds(Q, held_radius) / s.workspace_step - 1e-9).astype(np.int64),
    )
    seg = np.repeat(np.arange(n - 1), parts)
    frac = (np.arange(len(seg)) - (np.cumsum(parts) - parts)[seg]) / parts[seg]
    dense = Q[seg] + frac[:, None] * (Q[seg + 1] - Q[seg])
    dense_w = np.where(frac == 0.0, widths[seg], np.maximum(widths[seg], widths[seg + 1]))
    dense_wp = np.where(frac == 0.0, seg, seg + 1)  # waypoint reported for each state
    keep = np.arange(len(seg)) > 0  # the first key pose is checked as the previous end
    dense, dense_w, dense_wp = dense[keep], dense_w[keep], dense_wp[keep]
    if not held:  # both ends with the jaws at the motion's width (they open / close there)
        dense = np.vstack([Q[:1], dense, Q[-1:]])
        dense_w = np.concatenate([[width], dense_w, [width]])
        dense_wp = np.concatenate([[0], dense_wp, [n - 1]])
    if held:
        # the object may touch what it rests on only near the grasp/place key pose
        rest = a if a.kind in ("grasp", "place") else b
        support = _support_bodies(checkers.scene, geometry, rest.T_world_object)
        T_tcp_object = invert(T_object_tcp)
        d = np.linalg.norm(robot.fk_batch(dense)[:, :3, 3] - robot.fk(rest.q)[:3, 3], axis=1)
        near = d <= s.contact_distance
        checker = checkers.free
        groups = (
            (np.flatnonzero(near), AttachedBody("object", geometry, T_tcp_object, allowed=support)),
            (np.flatnonzero(~near), AttachedBody("object", geometry, T_tcp_object)),
        )
    else:
        checker = checkers.resting(a.T_world_object)
        groups = ((np.arange(len(dense)), None),)
    bad = []
    for idx, body in groups:
        if len(idx):
            ok = checker.is_valid_batch(dense[idx], dense_w[idx], attached=body)
            if not ok.all():
                bad.append((int(idx[np.flatnonzero(~ok)[0]]), body))
    if bad:
        i, body = min(bad, key=lambda item: item[0])
        rep = checker.check(dense[i], dense_w[i], attached=body)
        raise LowLevelError(f"{name}: collision at waypoint {int(dense_wp[i])}: {_pairs(rep)}")
    return Q, widths


def _free(
    robot,
    checkers: _Checkers,
    geometry,
    vertices,
    a,
    b,
    grasps_in_object,
    transfer,
    held,
    s,
    k,
    name,
):
    """Joint-space motion from ``a`` to ``b`` with OMPL (straight line first).

    Returns the ``(k, n)`` waypoints, their ``(k,)`` jaw widths and the segment's statistics.
    """
    if held:
        body = AttachedBody("object", geometry, invert(grasps_in_object[transfer]))
        width = a.gripper_width
        checker = checkers.free
        r_held = _radius_about_tcp(vertices, grasps_in_object[transfer])
    else:
        body = None
        width = max(a.gripper_width, b.gripper_width)
        checker = checkers.resting(a.T_world_object)
        r_held = 0.0
    radii = robot.sweep_radii(r_held)

    def sweep_bounds(P):
        return robot.sweep_bounds(P, r_held)

    def is_valid(q):
        return checker.is_valid(q, width, attached=body)

    def is_valid_batch(Q):  # only all() is used: stop at the first colliding state
        return checker.is_valid_batch(Q, width, attached=body, stop_at_first=True)

    t0 = time.perf_counter()
    result = _straight(robot, checker, a.q, b.q, width, body, s, r_held, name, t0)
    if result is None:
        params = MotionParams(
            time_limit=s.time_limit,
            seed=s.seed + k,
            resolution=s.resolution,
            simplify_time=s.time_limit,
            sweep_radii=tuple(radii),
            workspace_step=s.workspace_step,
        )
        result = plan_joint_motion(
            is_valid,
            a.q,
            b.q,
            robot.q_lower,
            robot.q_upper,
            params,
            label=name,
            is_valid_batch=is_valid_batch,
            sweep_bounds=sweep_bounds,
        )
    if not isinstance(result, JointPath):
        raise LowLevelError(f"{name}: no collision-free motion ({result.reason})")
    path = np.array(result.waypoints)
    widths = np.full(len(path), width)
    widths[0], widths[-1] = a.gripper_width, b.gripper_width
    stats = {
        "method": result.method,
        "n_validity_checks": int(result.n_validity_checks),
        "length_before_simplify": float(result.length_before_simplify),
        "length_after_simplify": float(result.length_after_simplify),
    }
    return path, widths, stats


def _straight(robot, checker, q_a, q_b, width, body, s, r_held, name, t0) -> JointPath | None:
    """The straight joint-space segment ``q_a -> q_b`` if every state on it, checked every
    ``s.resolution`` and every ``s.workspace_step`` of swept distance
    (:meth:`~lowlevel.robot.Robot.sweep_bounds` with a held body reaching ``r_held`` from the
    TCP; ends included), is within the limits and collision-free: one
    ``is_valid_batch`` call over the states in coarse-to-fine order, stopping at the first
    collision. ``None`` otherwise (the planner then takes over and reports invalid ends).
    Gives the same path as the planner's own straight-line shortcut."""
    ends = np.stack([q_a, q_b])
    m = max(
        int(step_counts(np.diff(ends, axis=0), s.resolution)[0]),
        int(np.ceil(robot.sweep_bounds(ends, r_held)[0] / s.workspace_step - 1e-9)),
    )
    line = q_a + (np.arange(m + 1) / m)[:, None] * (q_b - q_a)
    line[-1] = q_b
    if not np.all(robot.within_limits(line)):
        return None
    m = len(line) - 1
    order = np.concatenate(([0, m], coarse_to_fine(m)))
    if not checker.is_valid_batch(line[order], width, attached=body, stop_at_first=True).all():
        return None
    length = float(np.linalg.norm(np.asarray(q_b) - np.asarray(q_a)))
    return JointPath(
        line[[0, -1]],
        time.perf_counter() - t0,
        length,
        length,
        len(line),
        method="straight",
        label=name,
    )


def _pairs(report) -> str:
    return ", ".join(f"{x} vs {y}" for x, y in report.pairs) or "unknown bodies"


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
    world,
    object_name: str,
    plan,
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
    scene = world.collision
    if obstacles is not None and len(obstacles):
        scene = scene.copy()
        for name in obstacles.names:
            body = obstacles.body(name)
            scene.add(name, body.geometry, body.T_world_body, body.mesh)
    settings = settings or MotionSettings(seed=seed)
    obj = world.objects[object_name]
    cache = key = None
    if getattr(world, "use_cache", False):
        from midlevel.cache import ResultCache, make_key, obstacles_digest, robot_digest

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
    if cache is not None:
        cache.put(key, _trajectory_arrays(trajectory), kind="motion")
    return trajectory
