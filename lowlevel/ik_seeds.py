"""Seeds and restarts of the IK solver: the reference configurations, the restart schedule,
the seeds of each round, and the choice of the best solution per target.

Restart 0 starts from the reference configuration ``q_ref``; restarts 1.. from uniform random
configurations within the limits, drawn for every target whether it needs them or not (so a
target's result depends only on its own data, the seed and the batch size). Restarts run in
rounds (:func:`restart_rounds`); the successful solution closest to ``q_ref`` wins
(:class:`BestSolutions`). :func:`lowlevel.ik.solve_ik` runs them.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError

if TYPE_CHECKING:
    from lowlevel.ik import IKParams
    from lowlevel.robot import Robot

__all__ = [
    "BestSolutions",
    "reference_configurations",
    "restart_rounds",
    "round_seeds",
    "wrap_toward",
]


def reference_configurations(robot: Robot, q_ref: np.ndarray | None, n: int) -> np.ndarray:
    """``(n, n_arm)``: ``q_ref`` (``(n_arm,)`` or ``(n, n_arm)``) per target, default
    ``robot.q_home``; InputError when malformed."""
    if q_ref is None:
        return np.repeat(robot.q_home[None], n, axis=0)
    q = np.asarray(q_ref, dtype=np.float64)
    if q.shape == (robot.n_arm,):
        q = np.repeat(q[None], n, axis=0)
    if q.shape != (n, robot.n_arm):
        raise InputError(f"q_ref must be ({robot.n_arm},) or ({n}, {robot.n_arm}), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise InputError("q_ref contains NaN or inf")
    return q


def wrap_toward(
    robot: Robot, Q: np.ndarray, Q_ref: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Shift revolute joints by multiples of 2 pi towards ``Q_ref`` where limits allow."""
    span = robot.q_upper - robot.q_lower
    wide = span > 2 * math.pi
    if not np.any(wide):
        return Q
    k = np.round((Q_ref - Q) / (2 * math.pi))
    shifted = Q + 2 * math.pi * k
    use = wide[None, :] & (shifted >= lo) & (shifted <= hi)
    return np.where(use, shifted, Q)


_SCHEDULE = (1, 2, 4, 8)


def restart_rounds(params: IKParams) -> list[tuple[int, int]]:
    """Restart schedule ``[(first restart index, restarts in the round), ...]``.

    Exhaustive: one round with every restart. Otherwise 1, 2, 4, ... restarts per round for the
    targets still unsolved (parallel restarts keep the arrays long and the rounds few).
    """
    if params.exhaustive:
        return [(0, params.n_restarts)]
    out, first = [], 0
    for k in _SCHEDULE:
        if first >= params.n_restarts:
            break
        k = min(k, params.n_restarts - first)
        out.append((first, k))
        first += k
    while first < params.n_restarts:
        k = min(_SCHEDULE[-1], params.n_restarts - first)
        out.append((first, k))
        first += k
    return out


def round_seeds(
    rng: np.random.Generator,
    first: int,
    k: int,
    todo: np.ndarray,
    Q_ref: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The seeds of a round of ``k`` restarts from restart ``first`` for the targets ``todo``:
    ``(k * len(todo), n_arm)`` seeds (restart 0 from ``q_ref``, the others uniform within
    limits, drawn for all ``len(Q_ref)`` targets) and the target row of each seed."""
    n, d = Q_ref.shape
    n_rand = k - (1 if first == 0 else 0)
    rand = rng.uniform(lo, hi, size=(n_rand, n, d))[:, todo]
    parts = [np.clip(Q_ref[todo], lo, hi)[None]] if first == 0 else []
    seeds = np.concatenate(parts + [rand], axis=0).reshape(-1, d)
    return seeds, np.tile(todo, k)


class BestSolutions:
    """The best solution so far per target: successes first, then the closest to ``q_ref``;
    without a success, the smallest error (position plus rotation)."""

    def __init__(self, Q_ref: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> None:
        n = len(Q_ref)
        self.q = np.clip(Q_ref, lo, hi)
        self.pe = np.full(n, np.inf)
        self.re = np.full(n, np.inf)
        self.success = np.zeros(n, dtype=bool)
        self.dist = np.full(n, np.inf)

    def update(
        self,
        rows: np.ndarray,
        q: np.ndarray,
        pe: np.ndarray,
        re: np.ndarray,
        ok: np.ndarray,
        dist: np.ndarray,
    ) -> None:
        """Keep, per target, the best of a round's candidates (target ``rows``, solutions
        ``q``, errors ``pe``/``re``, success flags ``ok``, distances ``dist`` to ``q_ref``) when
        it beats the target's best so far."""
        # best candidate per target: successes first, then closest to q_ref / smallest error
        score = np.where(ok, dist, np.inf)
        fallback = pe + re
        order = np.lexsort((fallback, score, rows))
        first_of = np.ones(len(order), dtype=bool)
        first_of[1:] = rows[order][1:] != rows[order][:-1]
        pick = order[first_of]  # one candidate per target of the round, in ascending row order
        t_idx = rows[pick]
        ok_p, dist_p = ok[pick], dist[pick]
        success = self.success
        better = np.where(
            ok_p,
            ~success[t_idx] | (dist_p < self.dist[t_idx]),
            ~success[t_idx] & (fallback[pick] < self.pe[t_idx] + self.re[t_idx]),
        )
        idx = t_idx[better]
        sel = pick[better]
        self.q[idx] = q[sel]
        self.pe[idx] = pe[sel]
        self.re[idx] = re[sel]
        self.dist[idx] = np.where(ok[sel], dist[sel], np.inf)
        success[idx] |= ok[sel]
