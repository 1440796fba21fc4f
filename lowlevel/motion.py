"""Collision-free joint-space motions between two configurations, planned with OMPL.

This is the low-level motion component of the planner: the mid level hands over pairs of
adjacent key poses (joint vectors) and this module finds a free motion between them with
OMPL's RRTConnect. It is generic over the robot: a query is a validity callable
``is_valid(q) -> bool`` on ``(n,)`` float joint vectors plus per-joint bounds.

Pipeline of :func:`plan_joint_motion`:

1. check the inputs (shapes, bounds) and both endpoints with ``is_valid``
   (an invalid endpoint raises, naming it);
2. **straight-line shortcut**: if the straight joint-space segment is valid when checked every
   ``resolution`` (coarse-to-fine order, so collisions are found early), it is returned as a
   two-waypoint path without building any OMPL object. Adjacent key poses are usually close
   and in free space, so this keeps the common case fast;
3. otherwise RRTConnect through ``ompl.geometric.SimpleSetup``, with OMPL's discrete motion
   validator checking every ``resolution`` along each edge;
4. optionally OMPL's path simplifier (shortcutting, vertex reduction, B-spline smoothing);
5. the simplified path is re-checked densely at ``resolution`` with ``is_valid`` (independently
   of OMPL's motion validator); if that fails, the unsimplified path is used (after the same
   recheck).

Timing: every ``is_valid`` call of steps 2-3 answers ``False`` once ``time_limit`` has elapsed
since the call started and the planner's termination condition fires at the same moment, so a
query ends at most one ``is_valid`` call after its budget ("no solution" is then a
:class:`MotionFailure`, not an exception). Step 4 has its own budget ``simplify_time``; the
recheck of step 5 costs ``path_length / resolution`` validity calls and is not cut short.

Determinism: OMPL's global seed is set from ``MotionParams.seed`` right before the planner is
built, so the same query with the same seed gives the same waypoints, provided planning and
simplification finish inside their budgets (a budget that runs out cuts the search at a
wall-clock-dependent point).

Parallelism: OMPL's ``solve`` holds the GIL, so :func:`plan_motions_parallel` uses worker
processes; validity callables are then built in the workers from picklable factories
(:class:`MotionQuery`).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import pickle
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from typing import cast

import numpy as np

from lowlevel.errors import InputError, LowLevelError
from lowlevel.trajectory import densify, path_length

__all__ = [
    "JointPath",
    "MotionFailure",
    "MotionParams",
    "MotionQuery",
    "path_is_valid",
    "plan_joint_motion",
    "plan_motions_parallel",
]

ValidityFn = Callable[[np.ndarray], bool]

#: Endpoints this far outside the joint bounds (radians / metres) are clipped onto them;
#: further out is an input error.
BOUNDS_TOLERANCE = 1e-9


@dataclass(frozen=True)
class MotionParams:
    """Settings of one motion query.

    Attributes:
        time_limit: wall-clock budget in seconds for the straight-line check and the planner
            together (> 0).
        seed: non-negative integer seeding OMPL's random number generator.
        resolution: the largest joint-space step (Euclidean norm over all joints, radians for
            revolute joints; hence also a bound on every single joint's step) between two
            consecutive validity checks along a motion (> 0). Between two checked points a
            motion may cut an obstacle's corner by up to ``resolution / 2`` in joint space
            (paths simplified taut around obstacles often do), and obstacles thinner than
            ``resolution`` may be crossed; pad the collision geometry by the workspace motion
            that ``resolution / 2`` of joint motion can cause to make validity continuous.
        simplify: run OMPL's path simplifier on the planner's path.
        simplify_time: wall-clock budget in seconds for the simplifier (>= 0).
        range: RRTConnect's maximum extension length in joint space, or ``None`` for OMPL's
            default (a fifth of the bounds' diagonal).
    """

    time_limit: float = 1.0
    seed: int = 0
    resolution: float = 0.02
    simplify: bool = True
    simplify_time: float = 0.5
    range: float | None = None

    def __post_init__(self) -> None:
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

    def to_json(self) -> dict:
        return {
            "label": self.label,
            "method": self.method,
            "waypoints": self.waypoints.tolist(),
            "planning_time_s": self.planning_time_s,
            "length_before_simplify": self.length_before_simplify,
            "length_after_simplify": self.length_after_simplify,
            "n_validity_checks": self.n_validity_checks,
        }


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

    def to_json(self) -> dict:
        return {
            "label": self.segment,
            "reason": self.reason,
            "time_s": self.time_s,
            "n_validity_checks": self.n_validity_checks,
        }


@dataclass(frozen=True, eq=False)
class MotionQuery:
    """One segment for :func:`plan_motions_parallel`.

    Attributes:
        checker_factory: picklable zero-argument callable returning the validity function
            ``is_valid(q: (n,) float) -> bool`` (a module-level function or a
            ``functools.partial`` of one with picklable arguments); it is called in the worker
            process that plans the query.
        q_start, q_goal: ``(n,)`` float joint vectors.
        lower, upper: ``(n,)`` float joint bounds.
        params: planner settings (``None``: defaults).
        label: segment label reported in the result.
    """

    checker_factory: Callable[[], ValidityFn]
    q_start: np.ndarray
    q_goal: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    params: MotionParams | None = None
    label: str = "segment"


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


# --------------------------------------------------------------------------------------------
# the counted, deadline-aware validity wrapper


class _Checker:
    """Wraps ``is_valid``: counts calls, enforces bounds and a deadline, captures exceptions."""

    def __init__(self, is_valid: ValidityFn, lower: np.ndarray, upper: np.ndarray, label: str):
        self.is_valid = is_valid
        self.lower = lower
        self.upper = upper
        self.n = len(lower)
        self.label = label
        self.calls = 0
        self.deadline = math.inf
        self.error: BaseException | None = None
        self.error_q: np.ndarray | None = None

    def __call__(self, q: np.ndarray) -> bool:
        """Validity of ``q`` (no deadline); exceptions of ``is_valid`` become LowLevelError."""
        self.calls += 1
        try:
            return bool(self.is_valid(q))
        except Exception as exc:  # report which query and configuration broke the callable
            raise LowLevelError(
                f"{self.label}: is_valid raised {type(exc).__name__}: {exc} at q={q.tolist()}"
            ) from exc

    def timed(self, q: np.ndarray) -> bool:
        """As ``__call__`` but ``False`` once the deadline has passed."""
        if time.perf_counter() >= self.deadline:
            return False
        return self(q)

    def ompl_callback(self, space) -> Callable[[object], bool]:
        """The OMPL state-validity callback for states of ``space``.

        It never raises into C++: the first exception of ``is_valid`` is kept (and re-raised
        by :meth:`raise_if_failed`) and every later call answers ``False``. Bounds are checked
        with OMPL's own ``satisfiesBounds`` (a C++ call, far cheaper than numpy on 7 values).
        """
        n = self.n
        clock = time.perf_counter
        satisfies_bounds = space.satisfiesBounds
        is_valid = self.is_valid

        def callback(state) -> bool:
            if self.error is not None or clock() >= self.deadline:
                return False
            if not satisfies_bounds(state):
                return False
            q = np.array(state[0:n])
            self.calls += 1
            try:
                return bool(is_valid(q))
            except Exception as exc:
                self.error, self.error_q = exc, q
                return False

        return callback

    def stopped(self) -> bool:
        return self.error is not None or time.perf_counter() >= self.deadline

    def raise_if_failed(self) -> None:
        if self.error is not None:
            exc = self.error
            raise LowLevelError(
                f"{self.label}: is_valid raised {type(exc).__name__}: {exc} "
                f"at q={self.error_q.tolist()}"
            ) from exc


def _coarse_to_fine(m: int) -> np.ndarray:
    """Indices ``1 .. m - 1`` ordered so that coarse subdivisions come first (bisection order)."""
    idx = np.arange(1, m)
    lowbit = idx & -idx  # largest power of two dividing idx
    return idx[np.argsort(-lowbit, kind="stable")]


def _line_valid(check: Callable[[np.ndarray], bool], qa, qb, resolution: float) -> bool:
    """Whether the interior of segment ``qa -> qb`` is valid every ``resolution``."""
    pts = densify(np.stack([qa, qb]), resolution)
    return all(check(pts[i]) for i in _coarse_to_fine(len(pts) - 1))


def path_is_valid(is_valid: ValidityFn, waypoints: np.ndarray, resolution: float) -> bool:
    """Whether every point of ``densify(waypoints, resolution)`` satisfies ``is_valid``.

    Args:
        is_valid: validity of one ``(n,)`` float joint vector.
        waypoints: ``(k, n)`` float path.
        resolution: maximum joint-space distance between two checked points (> 0).
    """
    return all(bool(is_valid(q)) for q in densify(waypoints, resolution))


# --------------------------------------------------------------------------------------------
# planning


def _ompl_seed(seed: int) -> int:
    """OMPL needs a seed in ``[1, 2**32)``; map ``seed >= 0`` onto it injectively for 2**32 - 1."""
    return int(seed) % (2**32 - 1) + 1


def _rrtconnect(
    check: _Checker,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    params: MotionParams,
) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """Run RRTConnect (and the simplifier). Returns (raw path, simplified path or None, status)."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    n = len(q_start)
    previous_level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        # Seeding re-seeds OMPL's seed generator; every RNG created below (samplers, planner,
        # simplifier) draws its seed from it, so construction order fixes the random streams.
        ou.RNG.setSeed(_ompl_seed(params.seed))
        space = ob.RealVectorStateSpace(n)
        bounds = ob.RealVectorBounds(n)
        for j in range(n):
            bounds.setLow(j, float(check.lower[j]))
            bounds.setHigh(j, float(check.upper[j]))
        space.setBounds(bounds)
        ss = og.SimpleSetup(space)
        ss.setStateValidityChecker(check.ompl_callback(space))
        si = ss.getSpaceInformation()
        extent = space.getMaximumExtent()
        # OMPL's discrete motion validator checks every fraction * extent along an edge.
        si.setStateValidityCheckingResolution(min(1.0, params.resolution / max(extent, 1e-12)))
        start, goal = space.allocState(), space.allocState()
        start[0:n] = q_start.tolist()
        goal[0:n] = q_goal.tolist()
        ss.setStartAndGoalStates(start, goal)
        planner = og.RRTConnect(si)
        if params.range is not None:
            planner.setRange(float(params.range))
        ss.setPlanner(planner)
        status = ss.solve(ob.PlannerTerminationCondition(check.stopped))
        check.raise_if_failed()
        status_name = str(status.getStatus().name)
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION:
            return None, None, status_name

        path = og.PathGeometric(ss.getSolutionPath())
        raw = np.array([s[0:n] for s in path.getStates()], dtype=np.float64)
        if not params.simplify or params.simplify_time <= 0.0:
            return raw, None, status_name
        check.deadline = time.perf_counter() + params.simplify_time
        simplifier = ss.getPathSimplifier()
        simplifier.simplify(path, ob.PlannerTerminationCondition(check.stopped))
        check.raise_if_failed()
        simplified = np.array([s[0:n] for s in path.getStates()], dtype=np.float64)
        return raw, simplified, status_name
    finally:
        ou.setLogLevel(previous_level)


def _endpoints_fixed(path: np.ndarray, q_start: np.ndarray, q_goal: np.ndarray) -> np.ndarray:
    """``path`` with its first and last rows set exactly to the query's endpoints."""
    path = path.copy()
    path[0], path[-1] = q_start, q_goal
    return path


def plan_joint_motion(
    is_valid: ValidityFn,
    q_start: np.ndarray,
    q_goal: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    params: MotionParams | None = None,
    label: str = "segment",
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

    Returns:
        A :class:`JointPath` or, if no motion was found within ``params.time_limit``, a
        :class:`MotionFailure` naming ``label``.

    Raises:
        InputError: malformed vectors or bounds, or an endpoint outside the bounds.
        LowLevelError: ``is_valid`` rejects ``q_start`` or ``q_goal``, or raises.
    """
    result = _plan(is_valid, q_start, q_goal, lower, upper, params, label, use_planner=True)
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
) -> JointPath | MotionFailure | None:
    """:func:`plan_joint_motion`; with ``use_planner=False``, ``None`` where RRTConnect would run."""
    t0 = time.perf_counter()
    params = MotionParams() if params is None else params
    if not isinstance(params, MotionParams):
        raise InputError(f"{label}: params must be a MotionParams, got {type(params).__name__}")
    label = str(label)
    lower, upper = _bounds(lower, upper, label)
    q_start = _endpoint(q_start, "q_start", label, lower, upper)
    q_goal = _endpoint(q_goal, "q_goal", label, lower, upper)
    check = _Checker(is_valid, lower, upper, label)

    for name, q in (("q_start", q_start), ("q_goal", q_goal)):
        if not check(q):
            raise LowLevelError(
                f"{label}: {name} is invalid (is_valid returned False) at q={q.tolist()}"
            )

    check.deadline = t0 + params.time_limit
    if _line_valid(check.timed, q_start, q_goal, params.resolution):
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
        if path_is_valid(check, simplified, params.resolution):
            return JointPath(
                simplified,
                time.perf_counter() - t0,
                length_raw,
                path_length(simplified),
                check.calls,
                method="rrtconnect+simplify",
                label=label,
            )
    if not path_is_valid(check, raw, params.resolution):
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


# --------------------------------------------------------------------------------------------
# several segments in parallel


def _run_query(query: MotionQuery, is_valid: ValidityFn | None = None) -> JointPath | MotionFailure:
    if is_valid is None:
        is_valid = query.checker_factory()
    return plan_joint_motion(
        is_valid,
        query.q_start,
        query.q_goal,
        query.lower,
        query.upper,
        params=query.params,
        label=query.label,
    )


def _straight_only(query: MotionQuery, is_valid: ValidityFn) -> JointPath | None:
    """The query's result if the straight-line shortcut solves it (same result as planning)."""
    return _plan(
        is_valid,
        query.q_start,
        query.q_goal,
        query.lower,
        query.upper,
        query.params,
        query.label,
        use_planner=False,
    )


def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _mp_context():
    methods = multiprocessing.get_all_start_methods()
    return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")


@dataclass
class _FactoryCache:
    """Validity functions built in this process, one per factory object (per call only)."""

    built: dict[int, tuple[object, ValidityFn]] = field(default_factory=dict)

    def get(self, factory: Callable[[], ValidityFn]) -> ValidityFn:
        key = id(factory)
        if key not in self.built:
            self.built[key] = (factory, factory())  # keep the factory alive: ids stay unique
        return self.built[key][1]


def plan_motions_parallel(
    queries: Sequence[MotionQuery],
    n_workers: int | None = None,
) -> list[JointPath | MotionFailure]:
    """Plan several independent segments, in worker processes when that pays off.

    Each query is first tried with the straight-line shortcut in this process (its validity
    function built once per distinct factory object); the queries that need RRTConnect go to
    a process pool (``forkserver``, else ``spawn``) when there are at least two of them and at
    least two workers, and run here otherwise. A pool costs about 0.2 s to start plus one
    ``checker_factory()`` call per query in the workers.

    Worker processes import the factories' modules afresh, so the calling script must guard
    its entry point with ``if __name__ == "__main__":`` as usual for multiprocessing.

    Every query is planned exactly as :func:`plan_joint_motion` would plan it with its own
    seed, so results match a sequential run (up to timings, and provided the budgets are not
    exhausted).

    Args:
        queries: the segments.
        n_workers: maximum number of worker processes (``None``: the available cores).

    Returns:
        One :class:`JointPath` or :class:`MotionFailure` per query, in query order.

    Raises:
        InputError / LowLevelError: as :func:`plan_joint_motion`, for the first offending query
            in order (input errors are found before any worker starts); LowLevelError if a
            worker process dies.
    """
    queries = list(queries)
    for i, q in enumerate(queries):
        if not isinstance(q, MotionQuery):
            raise InputError(f"queries[{i}] must be a MotionQuery, got {type(q).__name__}")
    if n_workers is not None and (not isinstance(n_workers, int) or n_workers < 1):
        raise InputError(f"n_workers must be a positive integer or None, got {n_workers!r}")
    workers = _available_cores() if n_workers is None else n_workers

    cache = _FactoryCache()
    results: list[JointPath | MotionFailure | None] = [None] * len(queries)
    pending: list[int] = []
    for i, q in enumerate(queries):
        straight = _straight_only(q, cache.get(q.checker_factory))
        if straight is not None:
            results[i] = straight
        else:
            pending.append(i)

    workers = min(workers, len(pending))
    if workers < 2:
        for i in pending:
            results[i] = _run_query(queries[i], cache.get(queries[i].checker_factory))
        return results  # type: ignore[return-value]

    for i in pending:
        try:
            pickle.dumps(queries[i])
        except Exception as exc:
            raise InputError(
                f"{queries[i].label}: the query cannot be sent to a worker process (its "
                f"checker_factory must be a module-level function or a partial of one): {exc}"
            ) from None
    with ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context()) as pool:
        futures = {i: pool.submit(_run_query, queries[i]) for i in pending}
        for i in pending:
            try:
                results[i] = futures[i].result()
            except BrokenProcessPool as exc:
                raise LowLevelError(
                    f"{queries[i].label}: the worker process planning this segment died ({exc})"
                ) from None
    return results  # type: ignore[return-value]
