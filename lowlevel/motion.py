"""Collision-free joint-space motions between two configurations, planned with OMPL.

This is the low-level motion component of the planner: the mid level hands over pairs of
adjacent key poses (joint vectors) and this module finds a free motion between them with
OMPL's RRTConnect. It is generic over the robot: a query is a validity callable
``is_valid(q) -> bool`` on ``(n,)`` float joint vectors plus per-joint bounds, and optionally
a batched one ``is_valid_batch(Q) -> (k,) bool`` on ``(k, n)`` float stacks (far cheaper per
state when the checker vectorises, as :class:`lowlevel.robot_collision.RobotCollisionChecker`
does). The batched callable is only ever asked whether *all* of its states are valid, so it
may stop at the first invalid state and leave the later entries ``False``.

Pipeline of :func:`plan_joint_motion`:

1. check the inputs (shapes, bounds) and both endpoints with ``is_valid``
   (an invalid endpoint raises, naming it);
2. **straight-line shortcut**: if the straight joint-space segment is valid when checked every
   ``resolution`` (coarse-to-fine order, so collisions are found early), it is returned as a
   two-waypoint path without building any OMPL object. Adjacent key poses are usually close
   and in free space, so this keeps the common case fast;
3. otherwise RRTConnect through ``ompl.geometric.SimpleSetup`` (:mod:`lowlevel.motion_ompl`).
   Its edges are checked by the motion validator of :mod:`lowlevel.motion_validity` (every ``resolution``, the same states OMPL's discrete
   validator checks): a few evenly spread states first, then the rest, each stage one
   ``is_valid_batch`` call (or ``is_valid`` state by state, coarse to fine, without one), so
   colliding edges fail fast and free ones cost one vectorised query;
4. optionally the path is simplified (:func:`shortcut_path`, :mod:`lowlevel.motion_shortcut`,
   deterministic): greedy vertex
   reduction, then ``MotionParams.shortcut_attempts`` seeded random shortcuts between points
   on the path, then vertex reduction again; every new straight piece is checked as in 3;
5. the simplified path is re-checked densely at ``resolution`` (the states of
   :func:`lowlevel.trajectory.densify`, independently of the checks of steps 3-4); if that
   fails, the unsimplified path is used (after the same recheck).

Swept-distance bound: with ``MotionParams.sweep_radii`` (per-joint bounds of the distance
from each joint's axis to anything it moves, :meth:`lowlevel.robot.Robot.sweep_radii`), every
straight piece of steps 2-5 is also split so that ``sum_j sweep_radii[j] * |dq_j|`` stays
below ``MotionParams.workspace_step`` (default :data:`WORKSPACE_STEP`, 5 mm) between checked
states: no point of the robot or of a held body then moves further than that between two
checks, so nothing thicker than it tunnels through a thin obstacle near full reach. With a
``sweep_bounds`` callable (configuration-dependent bounds, :meth:`lowlevel.robot.Robot.
sweep_bounds`, about 30 % tighter), every piece is split by it instead.

Timing: every validity query of steps 2-3 answers ``False`` once ``time_limit`` has elapsed
since the call started and the planner's termination condition fires at the same moment, so a
query ends at most one validity call after its budget ("no solution" is then a
:class:`MotionFailure`, not an exception). Step 4 has its own budget ``simplify_time`` (when it
runs out the path simplified so far is kept); the recheck of step 5 costs
``path_length / resolution`` state checks and is not cut short.

Determinism: OMPL's global seed is set from ``MotionParams.seed`` right before the planner is
built and the shortcuts draw from a numpy generator seeded with it too, so the same query with
the same seed gives the same waypoints, provided planning and simplification finish inside
their budgets (a budget that runs out cuts the search at a wall-clock-dependent point). The
simplifier's effort is a fixed number of attempts, not a time budget.

Parallelism: OMPL's ``solve`` holds the GIL, so work is spread over processes: ``tamp batch``
(:mod:`tamp.tools.batch`) runs whole tasks, one at a time per worker process.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import cast

import numpy as np

from lowlevel.errors import InputError, LowLevelError
from lowlevel.motion_ompl import solve_rrtconnect
from lowlevel.motion_shortcut import shortcut
from lowlevel.motion_validity import (
    BatchValidityFn,
    SegmentChecker,
    SweepBoundsFn,
    ValidityFn,
    recheck,
)
from lowlevel.trajectory import path_length

__all__ = [
    "JointPath",
    "MotionFailure",
    "MotionParams",
    "WORKSPACE_STEP",
    "plan_joint_motion",
    "shortcut_path",
]

#: Endpoints this far outside the joint bounds (radians / metres) are clipped onto them;
#: further out is an input error.
BOUNDS_TOLERANCE = 1e-9

#: Default bound (metres) on the distance any point of the robot (and of a held body) moves
#: between two checked states of a motion, when :attr:`MotionParams.sweep_radii` is given. A
#: body can pass through another between two checks only if it moves more than their two
#: thicknesses together; the thinnest finger handled (the Robotiq-85's) is 10 mm thick, so
#: 5 mm leaves a factor of two, and a motion cuts an obstacle's corner by at most half of it.
#: (The unweighted 0.02 rad joint step moved a Panda fingertip up to about 2 cm near full
#: reach.) 2 mm costs about twice the checks of 5 mm (see ``tamp bench motion``).
WORKSPACE_STEP = 0.005


@dataclass(frozen=True)
class MotionParams:
    """Settings of one motion query.

    Attributes:
        time_limit: wall-clock budget in seconds for the straight-line check and the planner
            together (> 0).
        seed: non-negative integer seeding OMPL's random number generator and the
            simplifier's shortcuts.
        resolution: the largest joint-space step (Euclidean norm over all joints, radians for
            revolute joints; hence also a bound on every single joint's step) between two
            consecutive validity checks along a motion (> 0). Between two checked points a
            motion may cut an obstacle's corner by up to ``resolution / 2`` in joint space
            (paths simplified taut around obstacles often do), and obstacles thinner than
            ``resolution`` may be crossed; pad the collision geometry by the workspace motion
            that ``resolution / 2`` of joint motion can cause to make validity continuous.
        simplify: simplify the planner's path (:func:`shortcut_path`).
        simplify_time: wall-clock budget in seconds for the simplifier (>= 0; 0 skips it). It
            only caps the work: the effort itself is fixed by ``shortcut_attempts``.
        range: RRTConnect's maximum extension length in joint space, or ``None`` for OMPL's
            default (a fifth of the bounds' diagonal).
        shortcut_attempts: random shortcuts the simplifier tries (>= 0).
        sweep_radii: optional ``(n,)`` per-joint bounds (metres per radian) of the distance
            from each joint's axis to anything it moves (:meth:`lowlevel.robot.Robot.
            sweep_radii`); with them every straight piece is also split so that
            ``sum_j sweep_radii[j] * |dq_j| <= workspace_step`` between checked states, which
            bounds the workspace distance any point travels between two checks.
        workspace_step: metres (> 0), see ``sweep_radii`` (default :data:`WORKSPACE_STEP`).
    """

    time_limit: float = 1.0
    seed: int = 0
    resolution: float = 0.02
    simplify: bool = True
    simplify_time: float = 0.5
    range: float | None = None
    shortcut_attempts: int = 15
    sweep_radii: tuple[float, ...] | None = None
    workspace_step: float = WORKSPACE_STEP

    def __post_init__(self) -> None:
        ws = self.workspace_step
        if not isinstance(ws, int | float) or not math.isfinite(ws) or ws <= 0:
            raise InputError(f"MotionParams.workspace_step must be a positive length, got {ws!r}")
        if self.sweep_radii is not None:
            r = np.asarray(self.sweep_radii, dtype=np.float64)
            if r.ndim != 1 or not np.all(np.isfinite(r)) or np.any(r < 0):
                raise InputError("MotionParams.sweep_radii must be finite values >= 0 per joint")
            object.__setattr__(self, "sweep_radii", tuple(float(x) for x in r))
        for name in ("time_limit", "resolution"):
            value = getattr(self, name)
            if not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
                raise InputError(f"MotionParams.{name} must be a positive number, got {value!r}")
        st = self.simplify_time
        if not isinstance(st, int | float) or not math.isfinite(st) or st < 0:
            raise InputError(f"MotionParams.simplify_time must be >= 0, got {st!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int | np.integer):
            raise InputError(f"MotionParams.seed must be an integer, got {self.seed!r}")
        if self.seed < 0:
            raise InputError(f"MotionParams.seed must be >= 0, got {self.seed}")
        if self.range is not None and (not math.isfinite(self.range) or self.range <= 0):
            raise InputError(f"MotionParams.range must be positive or None, got {self.range!r}")
        sa = self.shortcut_attempts
        if isinstance(sa, bool) or not isinstance(sa, int | np.integer) or sa < 0:
            raise InputError(f"MotionParams.shortcut_attempts must be an integer >= 0, got {sa!r}")


@dataclass(frozen=True, eq=False)
class JointPath:
    """A collision-free joint-space path found for one segment.

    Attributes:
        waypoints: ``(k, n)`` float, ``k >= 2``, read-only; starts at ``q_start`` and ends at
            ``q_goal``. Waypoints are sparse: consecutive ones may be far apart (use
            :func:`lowlevel.trajectory.densify`); every straight piece between them was checked
            at ``resolution``.
        planning_time_s: wall-clock seconds for the whole query (checks, planning,
            simplification, recheck).
        length_before_simplify: joint-space length of the planner's raw path.
        length_after_simplify: joint-space length of ``waypoints``.
        n_validity_checks: number of ``is_valid`` calls the query made.
        method: ``"straight"`` (shortcut of step 2), ``"rrtconnect"`` (unsimplified planner
            path) or ``"rrtconnect+simplify"``.
        label: the caller's segment label.
    """

    waypoints: np.ndarray
    planning_time_s: float
    length_before_simplify: float
    length_after_simplify: float
    n_validity_checks: int
    method: str = "rrtconnect"
    label: str = "segment"

    def __post_init__(self) -> None:
        q = np.array(self.waypoints, dtype=np.float64)
        if q.ndim != 2 or len(q) < 2:
            raise LowLevelError(f"a JointPath needs (k >= 2, n) waypoints, got shape {q.shape}")
        q.setflags(write=False)
        object.__setattr__(self, "waypoints", q)

    @property
    def ok(self) -> bool:
        return True


@dataclass(frozen=True)
class MotionFailure:
    """No motion was found for a segment within its budget (a result, not an exception).

    Attributes:
        reason: one-line explanation, naming the budget or the check that failed.
        segment: the caller's segment label.
        time_s: wall-clock seconds spent on the query.
        n_validity_checks: number of ``is_valid`` calls the query made.
    """

    reason: str
    segment: str
    time_s: float
    n_validity_checks: int = 0

    @property
    def ok(self) -> bool:
        return False

    def __str__(self) -> str:
        return f"motion for {self.segment!r} failed after {self.time_s:.3f} s: {self.reason}"


# --------------------------------------------------------------------------------------------
# input checking


def _vector(x, name: str, label: str, n: int | None = None) -> np.ndarray:
    try:
        v = np.array(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{label}: {name} is not a numeric vector ({exc})") from None
    if v.ndim != 1 or (n is not None and v.shape[0] != n) or v.shape[0] == 0:
        want = f"({n},)" if n is not None else "(n,)"
        raise InputError(f"{label}: {name} must have shape {want}, got {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{label}: {name} contains non-finite values {v.tolist()}")
    return v


def _endpoint(q, name: str, label: str, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
    v = _vector(q, name, label, len(lower))
    out = (v < lower - BOUNDS_TOLERANCE) | (v > upper + BOUNDS_TOLERANCE)
    if np.any(out):
        j = int(np.flatnonzero(out)[0])
        raise InputError(
            f"{label}: {name} is outside the joint bounds: joint {j} = {v[j]:.6g} not in "
            f"[{lower[j]:.6g}, {upper[j]:.6g}]"
        )
    return np.clip(v, lower, upper)


def _bounds(lower, upper, label: str) -> tuple[np.ndarray, np.ndarray]:
    lo = _vector(lower, "lower", label)
    hi = _vector(upper, "upper", label, len(lo))
    bad = lo > hi
    if np.any(bad):
        j = int(np.flatnonzero(bad)[0])
        raise InputError(f"{label}: joint {j} has lower bound {lo[j]:.6g} > upper {hi[j]:.6g}")
    return lo, hi


def shortcut_path(
    is_valid: ValidityFn,
    waypoints: np.ndarray,
    resolution: float,
    attempts: int = 15,
    seed: int = 0,
    is_valid_batch: BatchValidityFn | None = None,
    label: str = "path",
    sweep_radii: Sequence[float] | None = None,
    workspace_step: float = WORKSPACE_STEP,
) -> np.ndarray:
    """Shorten a valid path by straight shortcuts, deterministically for a seed.

    Greedy vertex reduction (from each kept vertex, the farthest later vertex reachable by a
    valid straight piece), then ``attempts`` shortcuts between two random points on the path
    (a ``numpy`` generator seeded with ``seed``), kept when valid and shorter, then vertex
    reduction again. Every new straight piece is checked every ``resolution`` (see
    :func:`plan_joint_motion`); the endpoints never move.

    Args:
        is_valid: validity of one ``(n,)`` float joint vector.
        waypoints: ``(k, n)`` float, a path valid every ``resolution``.
        resolution: joint-space distance between checked states (> 0).
        attempts: random shortcuts to try (>= 0).
        seed: seed of the shortcuts (>= 0).
        is_valid_batch: optional batched validity ``(m, n) -> (m,) bool``.
        label: name used in errors.
        sweep_radii, workspace_step: optional swept-distance bound of the checked pieces (see
            :class:`MotionParams`).

    Returns:
        ``(m, n)`` float64, ``2 <= m <= k`` + twice the accepted shortcuts; its length is at
        most the input's.

    Raises:
        InputError: malformed waypoints or settings.
        LowLevelError: a validity callable raised.
    """
    path = np.array(waypoints, dtype=np.float64)
    if path.ndim != 2 or len(path) < 2 or path.shape[1] == 0:
        raise InputError(f"{label}: waypoints must have shape (k >= 2, n), got {path.shape}")
    if not np.all(np.isfinite(path)):
        raise InputError(f"{label}: waypoints contain non-finite values")
    if not isinstance(resolution, int | float) or not math.isfinite(resolution) or resolution <= 0:
        raise InputError(f"{label}: resolution must be a positive number, got {resolution!r}")
    if isinstance(attempts, bool) or not isinstance(attempts, int | np.integer) or attempts < 0:
        raise InputError(f"{label}: attempts must be an integer >= 0, got {attempts!r}")
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InputError(f"{label}: seed must be an integer >= 0, got {seed!r}")
    n = path.shape[1]
    check = SegmentChecker(
        is_valid,
        np.full(n, -np.inf),
        np.full(n, np.inf),
        label,
        is_valid_batch,
        resolution,
        sweep_radii,
        workspace_step,
    )
    return shortcut(check, path, int(attempts), int(seed), ends_blocked=False)


# --------------------------------------------------------------------------------------------
# planning


def _endpoints_fixed(path: np.ndarray, q_start: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """``path`` with its first and last rows set exactly to the query's endpoints."""
    path = path.copy()
    path[0], path[-1] = q_start, q_goal
    return path


def _rrtconnect(
    check: SegmentChecker,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    params: MotionParams,
) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """Run RRTConnect (and the simplifier). Returns (raw path, simplified path or None, status)."""
    raw, status_name = solve_rrtconnect(check, q_start, q_goal, params)
    if raw is None:
        return None, None, status_name
    raw = _endpoints_fixed(raw, q_start, q_goal)
    if not params.simplify or params.simplify_time <= 0.0:
        return raw, None, status_name
    check.deadline = time.perf_counter() + params.simplify_time
    # the straight start -> goal piece was found blocked (or out of time) before planning
    simplified = shortcut(check, raw, params.shortcut_attempts, params.seed, ends_blocked=True)
    return raw, simplified, status_name


def plan_joint_motion(
    is_valid: ValidityFn,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    params: MotionParams | None = None,
    label: str = "segment",
    is_valid_batch: BatchValidityFn | None = None,
    sweep_bounds: SweepBoundsFn | None = None,
) -> JointPath | MotionFailure:
    """Plan a valid joint-space motion from ``q_start`` to ``q_goal``.

    Args:
        is_valid: ``is_valid(q) -> bool`` for a ``(n,)`` float joint vector (e.g. collision-free
            and within any extra limits). Called many times; should be fast.
        q_start, q_goal: ``(n,)`` float joint vectors inside the bounds (values within
            :data:`BOUNDS_TOLERANCE` outside are clipped onto them).
        lower, upper: ``(n,)`` float joint bounds, ``lower <= upper``.
        params: settings (``None``: :class:`MotionParams` defaults).
        label: name of the segment, repeated in errors and results.
        is_valid_batch: optional ``is_valid_batch(Q) -> (k,) bool`` for a ``(k, n)`` float
            stack, the same validity as ``is_valid``; when given, straight pieces (edges,
            shortcuts, the straight-line shortcut) and the dense recheck are checked with it.
            Only ``all()`` of its answer is used, so it may stop at the first invalid state.
            The result is the same as without it.
        sweep_bounds: optional ``sweep_bounds(P) -> (k - 1,)`` for a ``(k, n)`` path: per
            straight piece, a bound (metres) on the distance a point moves along it, tighter
            than ``params.sweep_radii`` (e.g. :meth:`lowlevel.robot.Robot.sweep_bounds`);
            every straight piece (straight line, edges, shortcuts, dense recheck) is then split
            by it, at most ``params.workspace_step`` of bound per part.

    Returns:
        A :class:`JointPath` or, if no motion was found within ``params.time_limit``, a
        :class:`MotionFailure` naming ``label``.

    Raises:
        InputError: malformed vectors or bounds, or an endpoint outside the bounds.
        LowLevelError: ``is_valid`` rejects ``q_start`` or ``q_goal``, or a validity callable
            raises or answers in the wrong shape.
    """
    result = _plan(
        is_valid, q_start, q_goal, lower, upper, params, label, True, is_valid_batch, sweep_bounds
    )
    return cast(JointPath | MotionFailure, result)  # never None when the planner may run


def _plan(
    is_valid: ValidityFn,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    params: MotionParams | None,
    label: str,
    use_planner: bool,
    is_valid_batch: BatchValidityFn | None = None,
    sweep_bounds: SweepBoundsFn | None = None,
) -> JointPath | MotionFailure | None:
    """:func:`plan_joint_motion`; with ``use_planner=False``, ``None`` where RRTConnect would run."""
    t0 = time.perf_counter()
    params = MotionParams() if params is None else params
    if not isinstance(params, MotionParams):
        raise InputError(f"{label}: params must be a MotionParams, got {type(params).__name__}")
    label = str(label)
    if is_valid_batch is not None and not callable(is_valid_batch):
        raise InputError(f"{label}: is_valid_batch must be callable or None")
    lower, upper = _bounds(lower, upper, label)
    q_start = _endpoint(q_start, "q_start", label, lower, upper)
    q_goal = _endpoint(q_goal, "q_goal", label, lower, upper)
    check = SegmentChecker(
        is_valid,
        lower,
        upper,
        label,
        is_valid_batch,
        params.resolution,
        params.sweep_radii,
        params.workspace_step,
        sweep_bounds,
    )

    for name, q in (("q_start", q_start), ("q_goal", q_goal)):
        if not check(q):
            raise LowLevelError(
                f"{label}: {name} is invalid (is_valid returned False) at q={q.tolist()}"
            )

    check.deadline = t0 + params.time_limit
    if check.segment_valid(q_start, q_goal, end=False):
        length = path_length(np.stack([q_start, q_goal]))
        return JointPath(
            np.stack([q_start, q_goal]),
            time.perf_counter() - t0,
            length,
            length,
            check.calls,
            method="straight",
            label=label,
        )

    def failure(reason: str) -> MotionFailure:
        return MotionFailure(reason, label, time.perf_counter() - t0, check.calls)

    if not use_planner:
        return None
    if time.perf_counter() >= check.deadline:
        return failure(f"time_limit {params.time_limit} s used up by the straight-line check")

    raw, simplified, status = _rrtconnect(check, q_start, q_goal, params)
    if raw is None:
        return failure(
            f"RRTConnect found no exact solution within time_limit {params.time_limit} s "
            f"(OMPL status {status})"
        )
    raw = _endpoints_fixed(raw, q_start, q_goal)
    length_raw = path_length(raw)

    if simplified is not None:
        simplified = _endpoints_fixed(simplified, q_start, q_goal)
        if recheck(check, simplified):
            return JointPath(
                simplified,
                time.perf_counter() - t0,
                length_raw,
                path_length(simplified),
                check.calls,
                method="rrtconnect+simplify",
                label=label,
            )
    if not recheck(check, raw):
        return failure("the planner's path failed the dense validity recheck")
    return JointPath(
        raw,
        time.perf_counter() - t0,
        length_raw,
        length_raw,
        check.calls,
        method="rrtconnect",
        label=label,
    )
