"""A robot's home configuration: checking one (:func:`check_home`) and finding one
(:func:`find_home`) for a robot whose description names none.

A home is valid when it lies within the joint limits and is collision-free: against itself
(the robot's checked self-collision pairs, so apply a derived collision matrix first, see
:mod:`lowlevel.collision_matrix`) and against the given scene (e.g. the table half-space), the
jaw at its open width unless told otherwise.

:func:`find_home`'s rule: first a *ready pose*, the posture a tabletop arm waits in: the TCP
pointing straight down (its ``z`` axis along the world's ``-z``, its ``x`` along the base's
``x``), :data:`READY_HEIGHT` above the table and :data:`READY_DISTANCES` in front of the base
(along its ``x`` axis, in that order), both fractions of the arm's length (:func:`arm_length`:
a big arm waits farther out and higher), reached by IK from :data:`READY_SEEDS` seeded configurations:
of the valid solutions with the elbow up (their joint frames within
:data:`READY_ELBOW_SLACK` of the highest mean height above the table), the one nearest the
middle of the joint limits (a joint wider than a turn: its angle's offset from 0), which leaves
every joint room to move; else the neutral configuration (zeros) clipped into the joint limits when it is
valid and puts the TCP above the table (world ``z > min_tcp_height``, 0 by default: the table
top is the world's ``z = 0`` plane in this project's scenes); else, among ``samples``
configurations drawn uniformly within the limits by ``numpy.random.default_rng(seed)``
(:func:`lowlevel.collision_matrix.sample_configurations`), the valid one with the TCP above
the table nearest the middle of the limits (the smallest sum of squared joint offsets from the
middle, each in units of its joint's range).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lowlevel.collision import CollisionScene
from lowlevel.collision_matrix import sample_configurations
from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_collision import RobotCollisionChecker

__all__ = [
    "READY_DISTANCES",
    "READY_HEIGHT",
    "READY_SEEDS",
    "HomeChoice",
    "check_home",
    "find_home",
]

#: A ready pose's TCP in front of the base (along its x axis), in the order tried, as
#: fractions of the arm's length (:func:`arm_length`).
READY_DISTANCES = (0.3, 0.22, 0.38, 0.18, 0.45)
#: A ready pose's TCP above the table (world z), as a fraction of the arm's length.
READY_HEIGHT = 0.22
#: Metres of mean joint-frame height within which ready-pose solutions count as elbow up.
READY_ELBOW_SLACK = 0.05
#: IK seeds per ready-pose distance (drawn like the samples, from the same seed).
READY_SEEDS = 64


@dataclass(frozen=True)
class HomeChoice:
    """The outcome of :func:`find_home`.

    Attributes:
        q: ``(n_arm,)`` float, the home configuration.
        how: ``"ready pose, TCP down D m in front of the base"`` (a ready pose),
            ``"neutral"`` (the neutral configuration clipped into the limits) or
            ``"sampled"`` (the best of the sampled configurations).
        tried: configurations checked (the neutral one, then the samples when it failed).
        seed: seed of the sampler.
    """

    q: np.ndarray
    how: str
    tried: int
    seed: int

    def __post_init__(self) -> None:
        q = np.array(self.q, dtype=np.float64)
        q.setflags(write=False)
        object.__setattr__(self, "q", q)


def _where(robot: Robot) -> str:
    return f"robot {robot.name!r} ({robot.urdf_path.name})"


def _width(robot: Robot, width: float | None) -> float:
    return float(robot.width_limits[1] if width is None else width)


def check_home(
    robot: Robot,
    q: np.ndarray,
    scene: CollisionScene | None = None,
    width: float | None = None,
) -> None:
    """Raise :class:`InputError` naming the robot file and the colliding pairs (link names,
    or link and scene body) when ``q`` ``(n_arm,)`` is outside the joint limits, in
    self-collision or in collision with ``scene``, the jaw at ``width`` metres (default:
    open, ``robot.width_limits[1]``)."""
    try:
        q = robot.check_q(q)
    except InputError as exc:
        raise InputError(f"home configuration of {_where(robot)}: {exc}") from None
    if not robot.within_limits(q, tol=1e-9):
        out = [
            robot.arm_joint_names[i]
            for i in np.flatnonzero((q < robot.q_lower - 1e-9) | (q > robot.q_upper + 1e-9))
        ]
        raise InputError(
            f"home configuration of {_where(robot)} is outside the limits of {', '.join(out)}"
        )
    checker = RobotCollisionChecker(robot, CollisionScene() if scene is None else scene)
    report = checker.check(q, _width(robot, width))
    if report.in_collision:
        pairs = "; ".join(f"{a} with {b}" for a, b in report.pairs)
        raise InputError(f"home configuration of {_where(robot)} is in collision: {pairs}")


def _valid(
    robot: Robot,
    checker: RobotCollisionChecker,
    Q: np.ndarray,
    width: float,
    min_tcp_height: float | None,
) -> np.ndarray:
    """``(n,)`` bool: collision-free rows of ``Q`` ``(n, n_arm)`` with the TCP above
    ``min_tcp_height`` (world z, metres; ``None``: no height condition)."""
    ok = checker.is_valid_batch(Q, width)
    if min_tcp_height is not None and ok.any():
        z = robot.fk_batch(Q[ok])[:, 2, 3]
        ok[np.flatnonzero(ok)] = z > min_tcp_height
    return ok


def arm_length(robot: Robot) -> float:
    """Metres along the arm at its neutral configuration (clipped into the limits): the
    lengths of the segments joining its joints' origins in chain order, then the TCP (offsets
    across the arm count: an upper bound of its reach)."""
    q = robot.clip(np.zeros(robot.n_arm))
    frames = robot.joint_frames(q[None])[0]
    slots = [robot.tree.slot(j) for j in robot.chain_joint_ids]
    points = np.vstack([frames[slots, :, 3], robot.fk(q)[None, :3, 3]])
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def _offset_from_middle(robot: Robot, Q: np.ndarray) -> np.ndarray:
    """``(n,)`` sum of squared offsets of ``Q`` ``(n, n_arm)`` from the middle of the joint
    limits, each in units of its joint's range; a joint wider than a turn counts its angle's
    offset from 0 (wrapped to ``[-pi, pi]``) in units of a turn."""
    span = robot.q_upper - robot.q_lower
    wide = span > 2 * np.pi + 1e-9
    mid = np.where(wide, 0.0, (robot.q_lower + robot.q_upper) / 2.0)
    d = Q - mid
    d = np.where(wide, (d + np.pi) % (2 * np.pi) - np.pi, d)
    scale = np.where(wide, 2 * np.pi, np.where(span > 0, span, 1.0))
    return ((d / scale) ** 2).sum(axis=1)


def _ready_pose(
    robot: Robot,
    checker: RobotCollisionChecker,
    width: float,
    min_tcp_height: float | None,
    seed: int,
) -> HomeChoice | None:
    """The ready pose of the module docstring, or None when no distance has a valid one."""
    # cycle: lowlevel.ik imports the robot modules this module's importers load first
    from lowlevel.ik import IKParams, solve_ik

    T_base = robot.T_world_base
    x = T_base[:3, 0].copy()
    x[2] = 0.0
    if np.linalg.norm(x) < 1e-9:
        return None  # a base tipped onto its side has no "in front"
    x /= np.linalg.norm(x)
    z = np.array([0.0, 0.0, -1.0])
    target = np.eye(4)
    target[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    rng = np.random.default_rng(seed)
    seeds = sample_configurations(robot, READY_SEEDS, rng)
    tried = 0
    length = arm_length(robot)
    for fraction in READY_DISTANCES:
        d = fraction * length
        height = READY_HEIGHT * length
        target[:3, 3] = [T_base[0, 3] + d * x[0], T_base[1, 3] + d * x[1], height]
        targets = np.repeat(target[None], READY_SEEDS, axis=0)
        result = solve_ik(robot, targets, seeds, IKParams(n_restarts=1, seed=seed))
        Q = result.q[result.success]
        tried += READY_SEEDS
        if len(Q) == 0:
            continue
        Q = Q[_valid(robot, checker, Q, width, min_tcp_height)]
        if len(Q) == 0:
            continue
        # elbow up: the joint frames within READY_ELBOW_SLACK of the highest on average
        mean_z = robot.joint_frames(Q, width)[:, 1:, 2, 3].mean(axis=1)
        up = Q[mean_z >= mean_z.max() - READY_ELBOW_SLACK]
        # of those, the one nearest the middle of the limits: room to move in every joint
        q = up[int(np.argmin(_offset_from_middle(robot, up)))]
        return HomeChoice(
            q.copy(),
            f"ready pose, TCP down {d:.3f} m in front of the base, {height:.3f} m up",
            tried,
            seed,
        )
    return None


def find_home(
    robot: Robot,
    scene: CollisionScene | None = None,
    seed: int = 0,
    samples: int = 2000,
    *,
    width: float | None = None,
    min_tcp_height: float | None = 0.0,
    ready: bool = True,
) -> HomeChoice:
    """A valid home configuration of ``robot`` by the rule of the module docstring.

    Args:
        robot: the robot (its checked self-collision pairs apply).
        scene: bodies the home must not touch (e.g. the table half-space), default none.
        seed: seed of the sampler.
        samples: configurations drawn when the neutral one fails, >= 1.
        width: jaw width (m) of the check, default open.
        min_tcp_height: metres, the TCP's world z must exceed it (``None``: any height).
        ready: try the ready poses first (False: the neutral configuration, then samples).

    Raises:
        InputError: naming the robot file and how many configurations were tried, when none
            is valid.
    """
    if int(samples) != samples or samples < 1:
        raise InputError(f"{_where(robot)}: home samples must be a positive integer")
    w = _width(robot, width)
    checker = RobotCollisionChecker(robot, CollisionScene() if scene is None else scene)
    choice = _ready_pose(robot, checker, w, min_tcp_height, int(seed)) if ready else None
    if choice is not None:
        return choice
    n_ready = len(READY_DISTANCES) if ready else 0
    tried = n_ready * READY_SEEDS
    neutral = robot.clip(np.zeros(robot.n_arm))
    if _valid(robot, checker, neutral[None], w, min_tcp_height)[0]:
        return HomeChoice(neutral, "neutral", tried + 1, int(seed))
    Q = sample_configurations(robot, int(samples), np.random.default_rng(int(seed)))
    ok = _valid(robot, checker, Q, w, min_tcp_height)
    tried += 1 + len(Q)
    if not ok.any():
        above = "" if min_tcp_height is None else f" with the TCP above z = {min_tcp_height} m"
        raise InputError(
            f"no collision-free home configuration{above} of {_where(robot)} found: "
            f"{tried} configurations tried ({n_ready} ready poses, the neutral one and "
            f"{len(Q)} samples, seed {seed})"
        )
    lo, hi = Q.min(axis=0), Q.max(axis=0)  # the sampled span (the limits, a turn when wider)
    mid = (robot.q_lower + robot.q_upper) / 2.0
    finite = np.isfinite(mid) & (robot.q_upper - robot.q_lower <= 2 * np.pi)
    mid = np.where(finite, mid, (lo + hi) / 2.0)
    span = np.where(finite, robot.q_upper - robot.q_lower, hi - lo)
    span = np.where(span > 0, span, 1.0)
    cost = (((Q[ok] - mid) / span) ** 2).sum(axis=1)
    best = Q[ok][int(np.argmin(cost))]
    return HomeChoice(best, "sampled", tried, int(seed))
