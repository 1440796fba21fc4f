"""The viewer's time line: each action's trajectory (``trajectory.times``, seconds) sampled at
``fps`` frames per second, plus one sample exactly at every key pose; actions follow each other
with a pause of :data:`ACTION_PAUSE_S`. Between two waypoints the joints and the jaw move
linearly (as the validator replays them). A plan without a trajectory is shown key pose to key
pose (one joint-space line each, :data:`KEYPOSE_STEP_S` apart)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from tamp.formats import PlanFile

__all__ = ["FPS", "KEYPOSE_STEP_S", "ACTION_PAUSE_S", "Samples", "Timeline", "plan_timeline"]

#: Animation samples per second of plan time.
FPS = 30.0
#: Seconds between two key poses of a plan without a trajectory.
KEYPOSE_STEP_S = 1.5
#: Seconds the robot rests between two actions.
ACTION_PAUSE_S = 0.5


@dataclass(frozen=True, eq=False)
class Samples:
    """The samples of one action: times (s, from the action's start), arm ``Q`` ``(s, n)``,
    jaw ``W`` ``(s,)``, transfer index ``(s,)`` (-1 not holding), key pose index ``(s,)``."""

    t: np.ndarray
    Q: np.ndarray
    W: np.ndarray
    transfer: np.ndarray
    keypose: np.ndarray


@dataclass(frozen=True, eq=False)
class Timeline:
    """The samples of a whole plan: one :class:`Samples` block per action (one sample of the
    robot at home for a plan without actions), the plan time of every sample ``(s,)`` (s), the
    arm ``Q`` ``(s, n)`` and jaw ``W`` ``(s,)`` of all blocks, and ``starts``, the first sample of
    every block (and the total number of samples last)."""

    blocks: list[Samples]
    times: np.ndarray
    Q: np.ndarray
    W: np.ndarray
    starts: np.ndarray


def plan_timeline(plan: PlanFile, fps: float) -> Timeline:
    """The :class:`Timeline` of the parsed plan ``plan`` at ``fps`` samples per second."""
    blocks: list[Samples] = []
    offsets: list[float] = []
    t0 = 0.0
    for a in plan.actions:
        smp = _sample(a, fps)
        offsets.append(t0)
        blocks.append(smp)
        t0 += float(smp.t[-1]) + ACTION_PAUSE_S
    if not blocks:  # a scene without actions: the robot at home, one sample
        home = np.array(plan.robot.home or np.zeros(len(plan.robot.joint_names)), dtype=float)
        w = float(plan.robot.gripper.max_width)
        blocks = [Samples(np.zeros(1), home[None], np.array([w]), np.array([-1]), np.array([-1]))]
        offsets = [0.0]
    times = np.concatenate([blk.t + off for blk, off in zip(blocks, offsets, strict=True)])
    Q = np.concatenate([blk.Q for blk in blocks])
    W = np.concatenate([blk.W for blk in blocks])
    starts = np.cumsum([0] + [len(blk.t) for blk in blocks])
    return Timeline(blocks, times, Q, W, starts)


def _transfer_runs(holding) -> np.ndarray:
    """Per waypoint the index of the transfer it belongs to (a run of holding), -1 when not
    holding."""
    h = np.asarray(holding, dtype=bool)
    starts = h & ~np.concatenate([[False], h[:-1]])
    return np.where(h, np.cumsum(starts) - 1, -1).astype(np.int64)


def _waypoints(action) -> tuple[np.ndarray, ...]:
    """``(t, Q, W, transfer, keypose)`` of an action's waypoints (its key poses without a
    trajectory, one :data:`KEYPOSE_STEP_S` apart; a trajectory without times is spaced by
    its joint motion)."""
    tr = action.trajectory
    if tr is None:
        keys = action.keyposes
        Q = np.array([k.q for k in keys], dtype=np.float64)
        W = np.array([k.gripper_width for k in keys], dtype=np.float64)
        transfer = _transfer_runs([k.holding for k in keys])
        t = KEYPOSE_STEP_S * np.arange(len(keys), dtype=np.float64)
        return t, Q, W, transfer, np.arange(len(keys), dtype=np.int64)
    Q = np.array(tr.q, dtype=np.float64)
    W = np.array(tr.gripper_width, dtype=np.float64)
    if tr.times is not None:
        t = np.array(tr.times, dtype=np.float64)
    else:  # untimed: 1 rad or 5 cm of jaw per second, at least 0.2 s a step
        step = np.maximum(np.abs(np.diff(Q, axis=0)).max(axis=1), 20.0 * np.abs(np.diff(W)))
        t = np.concatenate([[0.0], np.cumsum(np.maximum(step, 0.2))])
    t = np.maximum.accumulate(t - t[0])
    return (
        t,
        Q,
        W,
        np.array(tr.transfer, dtype=np.int64),
        np.array(tr.keypose, dtype=np.int64),
    )


def _sample(action, fps: float) -> Samples:
    """The samples of one action: a grid at ``fps`` plus every key pose waypoint exactly."""
    t_w, Q_w, W_w, tr_w, kp_w = _waypoints(action)
    grid = np.arange(0.0, t_w[-1], 1.0 / fps) if t_w[-1] > 0 else np.zeros(0)
    key_rows = np.flatnonzero(kp_w >= 0)
    # samples: the grid, plus every key pose waypoint exactly (its row index kept)
    t_all = np.concatenate([grid, t_w[key_rows], [t_w[-1]]])
    row = np.concatenate([np.full(len(grid), -1), key_rows, [len(t_w) - 1]])
    order = np.lexsort((row, t_all))
    t_all, row = t_all[order], row[order]
    # drop grid samples closer than a tenth of a frame to an exact one
    exact_t = t_all[row >= 0]
    near = np.min(np.abs(t_all[:, None] - exact_t[None, :]), axis=1) < 0.1 / fps
    keep = (row >= 0) | ~near
    t_all, row = t_all[keep], row[keep]
    # drop repeated exact rows (the last waypoint is often a key pose too)
    _, first = np.unique(np.where(row >= 0, row, -1 - np.arange(len(row))), return_index=True)
    keep = np.sort(first)
    t_all, row = t_all[keep], row[keep]

    n = len(t_all)
    Q = np.empty((n, Q_w.shape[1]))
    W = np.empty(n)
    transfer = np.empty(n, dtype=np.int64)
    keypose = np.full(n, -1, dtype=np.int64)
    for s in range(n):
        if row[s] >= 0:
            i, f = int(row[s]), 0.0
        else:
            i = int(np.clip(np.searchsorted(t_w, t_all[s], side="right") - 1, 0, len(t_w) - 2))
            dt = t_w[i + 1] - t_w[i]
            f = 0.0 if dt <= 0 else float(np.clip((t_all[s] - t_w[i]) / dt, 0.0, 1.0))
        j = min(i + 1, len(t_w) - 1)
        Q[s] = Q_w[i] + f * (Q_w[j] - Q_w[i])
        W[s] = W_w[i] + f * (W_w[j] - W_w[i])
        transfer[s] = tr_w[i] if (f == 0.0 or tr_w[i] == tr_w[j]) else -1
        if row[s] >= 0:
            keypose[s] = kp_w[i]
    return Samples(t_all, Q, W, transfer, keypose)
