"""Joint-space paths and trajectories: length, densification, time stamps.

A *path* is a ``(k, n)`` float array of joint vectors (radians for revolute joints, metres for
prismatic ones) joined by straight joint-space segments. A :class:`Trajectory` adds, per
waypoint, the gripper opening, whether an object is held, and optionally time stamps.

Everything here is a pure function over arrays; nothing depends on a robot model.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import overload

import numpy as np

from lowlevel.errors import InputError

__all__ = [
    "Trajectory",
    "SegmentKind",
    "MotionSegment",
    "ActionTrajectory",
    "densify",
    "path_length",
    "segment_lengths",
    "step_counts",
    "time_parameterize",
    "time_parameterize_runs",
]


def _as_path(waypoints: np.ndarray, name: str = "waypoints") -> np.ndarray:
    """``waypoints`` as a ``(k, n)`` float64 array with ``k >= 1`` and finite entries."""
    q = np.asarray(waypoints, dtype=np.float64)
    if q.ndim != 2 or q.shape[0] < 1 or q.shape[1] < 1:
        raise InputError(f"{name} must be a non-empty (k, n) array, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError(f"{name} contains non-finite values")
    return q


def segment_lengths(waypoints: np.ndarray) -> np.ndarray:
    """Joint-space Euclidean length of each segment: ``(k - 1,)`` float for ``(k, n)`` input."""
    q = _as_path(waypoints)
    return np.linalg.norm(np.diff(q, axis=0), axis=1)


def path_length(waypoints: np.ndarray) -> float:
    """Joint-space Euclidean length of a ``(k, n)`` path (sum of its segment lengths)."""
    return float(segment_lengths(waypoints).sum())


def step_counts(
    delta: np.ndarray,
    resolution: float,
    radii: np.ndarray | None = None,
    workspace_step: float | None = None,
) -> np.ndarray:
    """``(k,)`` int: equal parts each joint displacement of ``delta`` ``(k, n)`` is split into.

    A displacement ``D`` (row of ``delta``) is split into
    ``max(1, ceil(|D| / resolution), ceil(sum_j radii_j |D_j| / workspace_step))`` parts: at
    most ``resolution`` of joint-space (Euclidean) distance per part and, with ``radii``
    (``(n,)`` metres per radian, e.g. :meth:`lowlevel.robot.Robot.sweep_radii`), at most
    ``workspace_step`` metres of swept-distance bound per part.
    """
    res = float(resolution)
    if not np.isfinite(res) or res <= 0.0:
        raise InputError(f"densify resolution must be a positive number, got {resolution!r}")
    d = np.linalg.norm(delta, axis=-1)
    parts = np.maximum(1.0, np.ceil(d / res))
    if radii is not None:
        r = np.asarray(radii, dtype=np.float64)
        ws = float(workspace_step) if workspace_step is not None else float("nan")
        if not np.isfinite(ws) or ws <= 0.0:
            raise InputError(f"workspace_step must be a positive length, got {workspace_step!r}")
        if r.shape != (delta.shape[-1],) or not np.all(np.isfinite(r)) or np.any(r < 0.0):
            raise InputError(
                f"radii must be ({delta.shape[-1]},) finite values >= 0, got shape {r.shape}"
            )
        parts = np.maximum(parts, np.ceil(np.abs(delta) @ r / ws - 1e-9))
    return parts.astype(np.int64)


def densify(
    waypoints: np.ndarray,
    resolution: float,
    radii: np.ndarray | None = None,
    workspace_step: float | None = None,
) -> np.ndarray:
    """Subdivide every segment so that consecutive points are at most ``resolution`` apart
    (and, with ``radii``, at most ``workspace_step`` apart in the swept-distance bound, see
    :func:`step_counts`).

    Args:
        waypoints: ``(k, n)`` float joint vectors.
        resolution: maximum joint-space Euclidean distance between consecutive output points
            (> 0).
        radii: optional ``(n,)`` per-joint sweep radii, metres per radian.
        workspace_step: metres, with ``radii``.

    Returns:
        ``(m, n)`` float64, ``m >= k``. Every input waypoint appears in the output, in order
        (so both endpoints are kept exactly); segment ``i`` is split into
        ``step_counts(...)[i]`` equal parts (``max(1, ceil(d_i / resolution))`` without
        ``radii``). Repeated input waypoints stay repeated.
    """
    q = _as_path(waypoints)
    res = float(resolution)
    if not np.isfinite(res) or res <= 0.0:
        raise InputError(f"densify resolution must be a positive number, got {resolution!r}")
    if len(q) == 1:
        return q.copy()
    delta = np.diff(q, axis=0)  # (k-1, n)
    parts = step_counts(delta, res, radii, workspace_step)  # (k-1,)
    seg = np.repeat(np.arange(len(parts)), parts)  # segment index of each output point
    first = np.cumsum(parts) - parts  # output index where each segment starts
    j = np.arange(len(seg)) - first[seg]  # step index within the segment
    frac = j / parts[seg]
    out = np.empty((len(seg) + 1, q.shape[1]))
    out[:-1] = q[seg] + frac[:, None] * delta[seg]
    out[-1] = q[-1]
    return out


@overload
def _check_limits(limits: None, n: int, name: str) -> None: ...
@overload
def _check_limits(limits: np.ndarray | float, n: int, name: str) -> np.ndarray: ...
def _check_limits(limits: np.ndarray | float | None, n: int, name: str) -> np.ndarray | None:
    if limits is None:
        return None
    arr = np.broadcast_to(np.asarray(limits, dtype=np.float64), (n,)).copy()
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0.0):
        raise InputError(f"{name} must be positive and finite per joint, got {arr.tolist()}")
    return arr


def time_parameterize(
    waypoints: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray | None = None,
    widths: np.ndarray | None = None,
    width_speed: float | None = None,
) -> np.ndarray:
    """Time stamps for a joint path under per-joint velocity (and acceleration) limits.

    Each segment ``q_i -> q_{i+1}`` (joint displacement ``D = |q_{i+1} - q_i|``, ``(n,)``) is
    executed along the straight joint-space line by one *synchronised* profile ``s(t)`` in
    ``[0, 1]`` shared by all joints, so joint ``j`` moves ``D_j s(t)``. The profile's limits are
    ``V = min_j v_max_j / D_j`` and ``A = min_j a_max_j / D_j`` (joints with ``D_j = 0`` do not
    constrain), so every joint respects its own limits.

    - ``a_max is None``: constant velocity, segment duration ``T = 1 / V = max_j D_j / v_max_j``.
      Velocity jumps at the waypoints.
    - ``a_max`` given: rest-to-rest time-optimal profile for unit distance, stopping at every
      waypoint: triangular ``T = 2 / sqrt(A)`` if ``V**2 >= A``, else trapezoidal
      ``T = 1 / V + V / A``.

    In both cases, linear interpolation between the returned stamps also respects ``v_max``
    (its velocity is the segment's average one, never above the profile's peak).

    With ``widths`` (the jaw width at each waypoint, metres) and ``width_speed`` (the largest
    rate of change of the width, m/s: twice a finger's speed limit for two symmetric fingers),
    the width is one more synchronised coordinate: no segment is shorter than
    ``|w_{i+1} - w_i| / width_speed`` (nor, with ``a_max``, than its rest-to-rest time under
    the acceleration ``width_speed`` per second).

    Args:
        waypoints: ``(k, n)`` float joint vectors.
        v_max: ``(n,)`` (or scalar) positive velocity limits, units per second.
        a_max: ``(n,)`` (or scalar) positive acceleration limits, units per second squared, or
            ``None``.
        widths: ``(k,)`` float jaw widths, metres, or ``None``.
        width_speed: positive jaw width rate limit, m/s (with ``widths``).

    Returns:
        ``(k,)`` float64 times in seconds, ``times[0] == 0``, non-decreasing (zero-length
        segments take zero time).
    """
    q = _as_path(waypoints)
    if widths is not None:
        w = np.asarray(widths, dtype=np.float64)
        if w.shape != (len(q),) or not np.all(np.isfinite(w)):
            raise InputError(f"widths must be ({len(q)},) finite values, got shape {w.shape}")
        ws = float(width_speed) if width_speed is not None else float("nan")
        if not np.isfinite(ws) or ws <= 0.0:
            raise InputError(f"width_speed must be a positive speed, got {width_speed!r}")
        q = np.hstack([q, w[:, None]])
        v_max = np.append(np.broadcast_to(np.asarray(v_max, float), (q.shape[1] - 1,)), ws)
        if a_max is not None:
            a_max = np.append(np.broadcast_to(np.asarray(a_max, float), (q.shape[1] - 1,)), ws)
    n = q.shape[1]
    v = _check_limits(v_max, n, "v_max")
    a = _check_limits(a_max, n, "a_max")
    D = np.abs(np.diff(q, axis=0))  # (k-1, n)
    # Inverse profile limits 1/V and 1/A per segment (0 for a zero-length segment).
    inv_V = np.max(D / v, axis=1, initial=0.0)
    if a is None:
        T = inv_V
    else:
        inv_A = np.max(D / a, axis=1, initial=0.0)
        # Triangular when the peak speed sqrt(A) stays below V, i.e. inv_A >= inv_V**2.
        triangular = inv_A >= inv_V**2
        T = np.where(triangular, 2.0 * np.sqrt(inv_A), 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            trap = inv_V + np.where(inv_V > 0.0, inv_A / inv_V, 0.0)
        T = np.where(triangular, T, trap)
    return np.concatenate([[0.0], np.cumsum(T)])


def _progress_times(u: np.ndarray, alpha: float) -> np.ndarray:
    """Times (s) at which a rest-to-rest trapezoidal profile of progress (speed at most 1,
    acceleration ``alpha`` 1/s) reaches the non-decreasing cumulative progress values ``u``
    (``u[0] == 0``, seconds of unit-speed motion)."""
    total = float(u[-1])
    if total <= 0.0:
        return np.zeros_like(u)
    ramp = 1.0 / alpha  # seconds to reach unit speed
    if total >= ramp:  # trapezoid: accelerate, cruise, decelerate
        u_ramp = 0.5 * alpha * ramp**2
        t_cruise_end = ramp + (total - 2.0 * u_ramp)
        out = np.empty_like(u)
        up = u <= u_ramp
        down = u >= total - u_ramp
        mid = ~up & ~down
        out[up] = np.sqrt(2.0 * u[up] / alpha)
        out[mid] = ramp + (u[mid] - u_ramp)
        out[down] = t_cruise_end + ramp - np.sqrt(np.maximum(2.0 * (total - u[down]) / alpha, 0))
        return out
    half = 0.5 * total  # triangle: accelerate to the middle, decelerate
    t_half = np.sqrt(2.0 * half / alpha)
    out = np.where(
        u <= half,
        np.sqrt(2.0 * u / alpha),
        2.0 * t_half - np.sqrt(np.maximum(2.0 * (total - u) / alpha, 0.0)),
    )
    return out


def time_parameterize_runs(
    waypoints: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    rests: np.ndarray,
    widths: np.ndarray | None = None,
    width_speed: float | None = None,
    dwell: np.ndarray | None = None,
) -> np.ndarray:
    """Time stamps for a path that comes to rest at the waypoints ``rests`` and moves
    smoothly in between.

    Between two consecutive rests (a *run*) every interval first gets its velocity-limited
    duration (:func:`time_parameterize` without ``a_max``: ``max_j D_j / v_max_j``, the jaw
    width included), which is the run's progress at unit speed. The run is then executed by
    one rest-to-rest trapezoidal profile of that progress, with progress acceleration
    ``alpha = min_j a_max_j / v_max_j``: on each straight interval joint ``j`` moves at most
    at ``v_max_j`` and accelerates at most at ``a_max_j``, and the path starts and stops at
    the rests without a velocity jump. Along a run, direction changes at waypoints are not
    limited (dense Cartesian waypoints bend little; free motions are shortcut polylines).

    Args:
        waypoints: ``(k, n)`` float joint vectors.
        v_max: ``(n,)`` (or scalar) positive velocity limits, units per second.
        a_max: ``(n,)`` (or scalar) positive acceleration limits, units per second squared.
        rests: indices of the waypoints where the motion stops (the first and last are
            added).
        widths, width_speed: the jaw width at each waypoint (m) and its rate limit (m/s),
            as in :func:`time_parameterize`.
        dwell: ``(k - 1,)`` float, the shortest duration of each interval (s), e.g. the time
            the fingers need to settle on the object after the jaws close; ``None``: none.
            An interval with a dwell should be a run of its own (rests at both ends).

    A run in which the arm does not move (the jaws only, or nothing) takes each interval at its
    own limit (the jaw speed, the dwell), without a progress profile.

    Returns:
        ``(k,)`` float64 times in seconds, ``times[0] == 0``, non-decreasing.
    """
    q = _as_path(waypoints)
    k = len(q)
    base = time_parameterize(q, v_max, None, widths, width_speed)
    T = np.diff(base)
    if dwell is not None:
        d = np.asarray(dwell, dtype=np.float64)
        if d.shape != (k - 1,) or not np.all(np.isfinite(d)) or np.any(d < 0.0):
            raise InputError(f"dwell must be ({k - 1},) non-negative seconds, got {d.shape}")
        T = np.maximum(T, d)
    n = q.shape[1]
    v = _check_limits(v_max, n, "v_max")
    a = _check_limits(a_max, n, "a_max")
    alpha = float(np.min(a / v))
    r = np.unique(np.concatenate([[0, k - 1], np.asarray(rests, dtype=np.int64)]))
    if r[0] < 0 or r[-1] > k - 1:
        raise InputError(f"rests must be waypoint indices in [0, {k - 1}]")
    times = np.zeros(k)
    for s, e in zip(r[:-1], r[1:], strict=True):
        u = np.concatenate([[0.0], np.cumsum(T[s:e])])
        if not np.any(np.diff(q[s : e + 1], axis=0)):
            local = u  # the arm is still (jaw motion, dwell): each interval at its own limit
        else:
            local = _progress_times(u, alpha)
        times[s : e + 1] = times[s] + local
    return times


def _frozen(a: np.ndarray, dtype) -> np.ndarray:
    arr = np.array(a, dtype=dtype)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Trajectory:
    """A robot trajectory: joint waypoints with gripper state and optional time stamps.

    Attributes:
        waypoints: ``(k, n)`` float joint vectors (radians / metres).
        gripper_width: ``(k,)`` float gripper opening at each waypoint (metres).
        holding: ``(k,)`` bool, whether an object is attached to the gripper at each waypoint.
        times: ``(k,)`` float non-decreasing seconds from the start, or ``None`` (untimed).
    """

    waypoints: np.ndarray
    gripper_width: np.ndarray
    holding: np.ndarray
    times: np.ndarray | None = None

    def __post_init__(self) -> None:
        q = _frozen(_as_path(self.waypoints), np.float64)
        k = len(q)
        width = _frozen(np.broadcast_to(np.asarray(self.gripper_width, float), (k,)), np.float64)
        holding = np.asarray(self.holding)
        if holding.dtype != np.bool_:
            raise InputError(f"Trajectory holding must be a bool array, got dtype {holding.dtype}")
        holding = _frozen(np.broadcast_to(holding, (k,)), np.bool_)
        if not np.all(np.isfinite(width)) or np.any(width < 0.0):
            raise InputError("Trajectory gripper_width must be finite and >= 0")
        object.__setattr__(self, "waypoints", q)
        object.__setattr__(self, "gripper_width", width)
        object.__setattr__(self, "holding", holding)
        if self.times is not None:
            t = np.asarray(self.times, dtype=np.float64)
            if t.shape != (k,):
                raise InputError(f"Trajectory times must have shape ({k},), got {t.shape}")
            if not np.all(np.isfinite(t)) or np.any(np.diff(t) < 0.0):
                raise InputError("Trajectory times must be finite and non-decreasing")
            object.__setattr__(self, "times", _frozen(t, np.float64))

    @classmethod
    def from_path(
        cls,
        waypoints: np.ndarray,
        gripper_width: float,
        holding: bool,
        times: np.ndarray | None = None,
    ) -> Trajectory:
        """A trajectory with a constant gripper opening and holding flag along ``waypoints``."""
        k = len(np.asarray(waypoints))
        return cls(waypoints, np.full(k, float(gripper_width)), np.full(k, bool(holding)), times)

    def __len__(self) -> int:
        return len(self.waypoints)

    @property
    def n_joints(self) -> int:
        return int(self.waypoints.shape[1])

    @property
    def duration(self) -> float | None:
        """Seconds from the first to the last waypoint, or ``None`` when untimed."""
        return None if self.times is None else float(self.times[-1] - self.times[0])


class SegmentKind(StrEnum):
    """How a trajectory segment moves: a straight Cartesian line of the TCP (``"cartesian"``,
    the pick and place primitives) or a joint-space motion (``"free"``) between two key
    poses, or only the jaws, with the arm still at one key pose (``"gripper"``)."""

    CARTESIAN = "cartesian"
    FREE = "free"
    GRIPPER = "gripper"


@dataclass(frozen=True)
class MotionSegment:
    """The waypoints of an :class:`ActionTrajectory` between two consecutive key poses, or of
    a jaw motion at one key pose.

    Attributes:
        from_keypose, to_keypose: key pose indices (``to_keypose == from_keypose + 1``; a
            ``gripper`` segment: both the key pose where the jaws move).
        kind: the motion primitive.
        start, end: first and last waypoint indices (``start < end``); segments tile the
            trajectory, each starting where the previous one ends.
        planning_time_s: seconds spent planning it.
        method: free segments: ``"straight"``, ``"rrtconnect"`` or ``"rrtconnect+simplify"``.
        n_validity_checks: free segments: states the planner checked.
        length_before_simplify, length_after_simplify: free segments: joint-space path
            lengths, radians.
    """

    from_keypose: int
    to_keypose: int
    kind: SegmentKind
    start: int
    end: int
    planning_time_s: float = 0.0
    method: str | None = None
    n_validity_checks: int | None = None
    length_before_simplify: float | None = None
    length_after_simplify: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", SegmentKind(self.kind))
        if not 0 <= self.start <= self.end:
            raise InputError(f"MotionSegment waypoints {self.start}..{self.end} are not ordered")


@dataclass(frozen=True, eq=False)
class ActionTrajectory:
    """The trajectory of one pick-and-place action through its key poses.

    Attributes:
        trajectory: the waypoints, jaw widths (m), holding flags and time stamps (s).
        transfer: ``(k,)`` int, index of the transfer (grasp) held at each waypoint, ``-1``
            when not holding.
        keypose: ``(k,)`` int, index of the key pose a waypoint is, ``-1`` between key poses.
        segments: one :class:`MotionSegment` per pair of consecutive key poses.
    """

    trajectory: Trajectory
    transfer: np.ndarray
    keypose: np.ndarray
    segments: tuple[MotionSegment, ...]

    def __post_init__(self) -> None:
        k = len(self.trajectory)
        for attr in ("transfer", "keypose"):
            arr = np.array(getattr(self, attr), dtype=np.int64)
            if arr.shape != (k,):
                raise InputError(f"ActionTrajectory {attr} must have shape ({k},), got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, attr, arr)
        object.__setattr__(self, "segments", tuple(self.segments))
        for s in self.segments:
            if s.end >= k:
                raise InputError(f"MotionSegment ends at waypoint {s.end} of {k}")

    def __len__(self) -> int:
        return len(self.trajectory)

    @property
    def q(self) -> np.ndarray:
        """``(k, n)`` float joint waypoints, radians."""
        return self.trajectory.waypoints

    @property
    def gripper_width(self) -> np.ndarray:
        """``(k,)`` float jaw widths, metres."""
        return self.trajectory.gripper_width

    @property
    def holding(self) -> np.ndarray:
        """``(k,)`` bool holding flags."""
        return self.trajectory.holding

    @property
    def times(self) -> np.ndarray | None:
        """``(k,)`` float seconds, or None."""
        return self.trajectory.times
