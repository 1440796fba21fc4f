"""The motion of one segment between two consecutive key poses of an action: a straight
Cartesian primitive of the TCP, IK-tracked (:func:`plan_cartesian_segment`), or a free
joint-space motion, the straight joint line first and OMPL when it collides
(:func:`plan_free_segment`), each checked against the world of the action
(:class:`ActionCheckers`). :mod:`tamp.core.motion` joins the segments into the action's
trajectory; its docstring describes the checks."""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import CollisionScene
from lowlevel.errors import LowLevelError
from lowlevel.ik import solve_ik, solve_ik_path
from lowlevel.motion import JointPath, MotionFailure, MotionParams, plan_joint_motion
from lowlevel.motion_validity import coarse_to_fine
from lowlevel.robot_collision import AttachedBody, RobotCollisionChecker
from lowlevel.trajectory import step_counts
from lowlevel.transform import interpolate_poses, invert

if TYPE_CHECKING:  # pragma: no cover
    import fcl

    from lowlevel.robot import Robot
    from midlevel.keyposes import KeyPose
    from tamp.core.motion import MotionSettings

__all__ = ["ActionCheckers", "plan_cartesian_segment", "plan_free_segment"]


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


class ActionCheckers:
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
        refined = _refine(robot, np.array(Q), T0, T1, max_step)
        if refined is None:
            continue
        Q = refined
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


def plan_cartesian_segment(
    robot: Robot,
    checkers: ActionCheckers,
    geometry: fcl.CollisionGeometry,
    vertices: np.ndarray,
    a: KeyPose,
    b: KeyPose,
    T_object_tcp: np.ndarray,
    s: MotionSettings,
    name: str,
) -> tuple[np.ndarray, np.ndarray]:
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
        groups: tuple[tuple[np.ndarray, AttachedBody | None], ...] = (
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


def plan_free_segment(
    robot: Robot,
    checkers: ActionCheckers,
    geometry: fcl.CollisionGeometry,
    vertices: np.ndarray,
    a: KeyPose,
    b: KeyPose,
    grasps_in_object: np.ndarray,
    transfer: int,
    held: bool,
    s: MotionSettings,
    k: int,
    name: str,
) -> tuple[np.ndarray, np.ndarray, dict]:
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
    result: JointPath | MotionFailure | None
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


#: Version of what :func:`plan_keypose_motion` returns for the same inputs: part of the key of
#: every cached trajectory (with the mid-level's algorithm versions, which cover the IK and
