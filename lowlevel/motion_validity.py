"""Validity checking of joint-space motions: states of straight pieces, checked in stages.

:class:`SegmentChecker` wraps a query's validity callables (``is_valid`` on one state,
optionally ``is_valid_batch`` on a stack): it counts the checked states, enforces the query's
deadline, turns the callables' exceptions into :class:`~lowlevel.errors.LowLevelError` naming
the segment, and checks straight pieces every ``resolution`` (and every ``workspace_step`` of
swept distance), their states ordered coarse to fine (:func:`coarse_to_fine`) and, with a
batched callable, in stages (:data:`STAGES`). It also provides OMPL's state validity callback
and motion validator. :func:`lowlevel.motion.plan_joint_motion` describes where it is used.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence

import numpy as np
from ompl import base as ob

from lowlevel.errors import InputError, LowLevelError
from lowlevel.trajectory import densify, step_counts

__all__ = [
    "BatchValidityFn",
    "STAGES",
    "SegmentChecker",
    "SweepBoundsFn",
    "ValidityFn",
    "coarse_to_fine",
    "path_is_valid",
    "recheck",
]

#: Validity of one ``(n,)`` float joint vector.
ValidityFn = Callable[[np.ndarray], bool]
#: Validity flags ``(k,)`` bool of a ``(k, n)`` float stack of joint vectors.
BatchValidityFn = Callable[[np.ndarray], np.ndarray]
#: Per straight piece of a ``(k, n)`` path, a bound ``(k - 1,)`` (metres) on how far a point
#: moves along it.
SweepBoundsFn = Callable[[np.ndarray], np.ndarray]

#: With a batched checker, the states of a straight piece (the end first, then coarse to
#: fine) are checked in stages: the first ``STAGES[0]`` states in one call, then up to
#: ``STAGES[1]`` states in all, and so on, the rest in a last call; each stage only if the
#: previous ones were valid, so a colliding piece usually costs only its first stages.
STAGES = (4, 24)


def _bit_reversed(k: np.ndarray, bits: int) -> np.ndarray:
    out = np.zeros_like(k)
    for b in range(bits):
        out |= ((k >> b) & 1) << (bits - 1 - b)
    return out


@functools.lru_cache(maxsize=1024)
def coarse_to_fine(m: int) -> np.ndarray:
    """Indices ``1 .. m - 1`` ordered coarse to fine: every prefix is spread evenly over
    ``[0, m]`` (the dyadic fractions 1/2, 1/4, 3/4, 1/8, ... of ``m``, rounded, repeats
    dropped). ``(m - 1,)`` int64, read-only (the result is cached).

    Checking the states of a straight piece in this order finds a collision after few checks.
    """
    m = int(m)
    if m <= 1:
        out = np.zeros(0, dtype=np.int64)
        out.setflags(write=False)
        return out
    bits = max(1, math.ceil(math.log2(m)))
    grid = 1 << bits  # >= m: the rounded grid hits every index
    k = _bit_reversed(np.arange(1, grid, dtype=np.int64), bits)
    idx = (2 * k * m + grid) // (2 * grid)  # round(k * m / grid), halves up
    idx = idx[(idx > 0) & (idx < m)]
    _, first = np.unique(idx, return_index=True)
    out = idx[np.sort(first)]
    out.setflags(write=False)
    return out


class SegmentChecker:
    """Wraps ``is_valid`` (and ``is_valid_batch``): counts checked states, enforces a deadline,
    turns exceptions into :class:`LowLevelError` naming the segment, checks straight pieces.

    Inside OMPL's callbacks nothing may raise into C++: the first error is kept in ``error``
    (re-raised by :meth:`raise_if_failed`) and every later query answers ``False``.
    """

    def __init__(
        self,
        is_valid: ValidityFn,
        lower: np.ndarray,
        upper: np.ndarray,
        label: str,
        is_valid_batch: BatchValidityFn | None,
        resolution: float,
        radii: Sequence[float] | None,
        workspace_step: float,
        sweep_bounds: SweepBoundsFn | None = None,
    ):
        self.sweep_bounds = sweep_bounds
        self.is_valid = is_valid
        self.is_valid_batch = is_valid_batch
        self.lower = lower
        self.upper = upper
        self.n = len(lower)
        self.label = label
        self.resolution = float(resolution)
        self.radii = None if radii is None else np.asarray(radii, dtype=np.float64)
        if self.radii is not None and self.radii.shape != (self.n,):
            raise InputError(
                f"{label}: sweep_radii must have {self.n} values, got {self.radii.shape[0]}"
            )
        self.workspace_step = float(workspace_step)
        self.calls = 0
        self.deadline = math.inf
        self.error: LowLevelError | None = None

    # --- single states and stacks ---------------------------------------------------------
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

    def all_valid(self, Q: np.ndarray) -> bool:
        """Whether every row of ``Q`` ``(k, n)`` is valid (rows in checking order; no deadline).

        One ``is_valid_batch`` call when there is one, else ``is_valid`` row by row up to the
        first invalid row.
        """
        if len(Q) == 0:
            return True
        if self.is_valid_batch is None:
            return all(self(q) for q in Q)
        self.calls += len(Q)
        try:
            ok = np.asarray(self.is_valid_batch(Q))
        except Exception as exc:
            raise LowLevelError(
                f"{self.label}: is_valid_batch raised {type(exc).__name__}: {exc} for "
                f"{len(Q)} states from q={Q[0].tolist()}"
            ) from exc
        if ok.shape != (len(Q),):
            raise LowLevelError(
                f"{self.label}: is_valid_batch must return ({len(Q)},) flags for a "
                f"({len(Q)}, {self.n}) stack, got shape {ok.shape}"
            )
        return bool(ok.all())

    # --- straight pieces --------------------------------------------------------------------
    def segment_valid(
        self, qa: np.ndarray, qb: np.ndarray, start: bool = False, end: bool = True
    ) -> bool:
        """Whether the straight piece ``qa -> qb`` is valid every ``resolution`` (and every
        ``workspace_step`` of swept distance with ``radii``).

        The states are ``qa + (qb - qa) * j / m`` with ``m`` from
        :func:`lowlevel.trajectory.step_counts` (those of :func:`lowlevel.trajectory.densify`,
        ``max(1, ceil(|qb - qa| / resolution))`` without radii): ``j = 1 .. m - 1``,
        plus ``j = 0`` if ``start`` and ``j = m`` if ``end``. Checked the end first, then coarse
        to fine; with a batched checker in stages (:data:`STAGES`). ``False`` once the deadline
        has passed. With a ``sweep_bounds`` callable, the piece is split by its bound
        (:meth:`tight_steps`).
        """
        if self.stopped():
            return False
        delta = qb - qa
        if self.sweep_bounds is None:
            m = self.steps(delta)
        else:
            m = int(self.tight_steps(np.stack([qa, qb]))[0])
        parts = [coarse_to_fine(m)]
        if start:
            parts.insert(0, np.zeros(1, dtype=np.int64))
        if end:
            parts.insert(0, np.full(1, m, dtype=np.int64))
        j = np.concatenate(parts) if len(parts) > 1 else parts[0]
        if len(j) == 0:
            return True
        states = qa + (j / m)[:, None] * delta
        if self.is_valid_batch is None:
            return all(self.timed(q) for q in states)
        done = 0
        for end_ in (*STAGES, len(states)):
            if end_ <= done:
                continue
            if done and self.stopped():
                return False
            if not self.all_valid(states[done:end_]):
                return False
            done = end_
            if done >= len(states):
                break
        return True

    def steps(self, delta: np.ndarray) -> int:
        """Parts the straight piece of joint displacement ``delta`` ``(n,)`` is split into."""
        if self.radii is None:
            return max(1, math.ceil(float(np.sqrt(delta @ delta)) / self.resolution))
        return int(step_counts(delta[None], self.resolution, self.radii, self.workspace_step)[0])

    def tight_steps(self, path: np.ndarray) -> np.ndarray:
        """``(k - 1,)`` int: parts each piece of ``path`` ``(k, n)`` is split into for a full
        check: by ``sweep_bounds`` when given (at most ``workspace_step`` of bound per part,
        and at most ``resolution`` of joint-space distance), else as :meth:`steps`."""
        delta = np.diff(path, axis=0)
        if self.sweep_bounds is None:
            return step_counts(delta, self.resolution, self.radii, self.workspace_step)
        try:
            bounds = np.asarray(self.sweep_bounds(path), dtype=np.float64)
        except Exception as exc:
            raise LowLevelError(
                f"{self.label}: sweep_bounds raised {type(exc).__name__}: {exc}"
            ) from exc
        if bounds.shape != (len(delta),) or not np.all(np.isfinite(bounds)):
            raise LowLevelError(
                f"{self.label}: sweep_bounds must return ({len(delta)},) finite bounds, "
                f"got shape {bounds.shape}"
            )
        parts = np.ceil(bounds / self.workspace_step - 1e-9)
        return np.maximum(step_counts(delta, self.resolution), parts).astype(np.int64)

    def densify(self, waypoints: np.ndarray) -> np.ndarray:
        """The states of ``waypoints`` checked by the dense recheck: every piece split into
        :meth:`tight_steps` equal parts (those of :func:`lowlevel.trajectory.densify` without
        radii and bounds)."""
        q = np.asarray(waypoints, dtype=np.float64)
        if len(q) < 2:
            return q.copy()
        parts = self.tight_steps(q)
        seg = np.repeat(np.arange(len(parts)), parts)
        frac = (np.arange(len(seg)) - (np.cumsum(parts) - parts)[seg]) / parts[seg]
        out = np.empty((len(seg) + 1, q.shape[1]))
        out[:-1] = q[seg] + frac[:, None] * (q[seg + 1] - q[seg])
        out[-1] = q[-1]
        return out

    # --- OMPL -------------------------------------------------------------------------------
    def ompl_callback(self, space: ob.StateSpace) -> Callable[[object], bool]:
        """The OMPL state-validity callback for states of ``space``.

        Bounds are checked with OMPL's own ``satisfiesBounds`` (a C++ call, far cheaper than
        numpy on 7 values).
        """
        n = self.n
        clock = time.perf_counter
        satisfies_bounds = space.satisfiesBounds

        def callback(state) -> bool:
            if self.error is not None or clock() >= self.deadline:
                return False
            if not satisfies_bounds(state):
                return False
            try:
                return self(np.array(state[0:n]))
            except LowLevelError as exc:
                self.error = exc
                return False

        return callback

    def ompl_motion_validator(self, si: ob.SpaceInformation) -> ob.MotionValidator:
        """An ``ompl.base.MotionValidator`` checking edges with :meth:`segment_valid`."""
        n = self.n
        edge_valid = self.edge_valid

        class _Validator(ob.MotionValidator):
            def checkMotion(self, s1, s2) -> bool:  # noqa: N802 - OMPL's name
                qa, qb = s1[0:n], s2[0:n]
                # keep no OMPL object in this frame: a kept error's traceback would hold it
                del self, s1, s2
                return edge_valid(qa, qb)

        return _Validator(si)

    def edge_valid(self, qa: list[float], qb: list[float]) -> bool:
        """The motion validator's answer for the edge ``qa -> qb``; never raises."""
        if self.error is not None:
            return False
        a, b = np.array(qa), np.array(qb)
        if np.any(b < self.lower) or np.any(b > self.upper):
            return False
        try:
            return self.segment_valid(a, b)
        except LowLevelError as exc:
            self.error = exc
            return False

    def stopped(self) -> bool:
        return self.error is not None or time.perf_counter() >= self.deadline

    def raise_if_failed(self) -> None:
        if self.error is not None:
            # forget it first: raised from here its traceback holds the OMPL objects, which
            # hold the callbacks, which hold this checker (a cycle through C++ never freed)
            exc, self.error = self.error, None
            raise exc


def path_is_valid(
    is_valid: ValidityFn,
    waypoints: np.ndarray,
    resolution: float,
    is_valid_batch: BatchValidityFn | None = None,
) -> bool:
    """Whether every point of ``densify(waypoints, resolution)`` satisfies ``is_valid``.

    Args:
        is_valid: validity of one ``(n,)`` float joint vector.
        waypoints: ``(k, n)`` float path.
        resolution: maximum joint-space distance between two checked points (> 0).
        is_valid_batch: optional batched validity ``(m, n) -> (m,) bool`` (the same validity);
            when given, all points are checked in one call.
    """
    states = densify(waypoints, resolution)
    if is_valid_batch is None:
        return all(bool(is_valid(q)) for q in states)
    return bool(np.asarray(is_valid_batch(states)).all())


def recheck(check: SegmentChecker, waypoints: np.ndarray) -> bool:
    """The dense recheck of :func:`lowlevel.motion.plan_joint_motion` (step 5: every state of
    :meth:`SegmentChecker.densify`), counted, errors named."""
    return check.all_valid(check.densify(waypoints))
