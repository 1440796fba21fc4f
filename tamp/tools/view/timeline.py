"""The viewer's time line: each action's trajectory (``trajectory.times``, seconds) sampled at
``fps`` frames per second, plus one sample exactly at every key pose; actions follow each other
with a pause of :data:`ACTION_PAUSE_S`. Between two waypoints the joints and the jaw move
linearly (as the validator replays them). A plan without a trajectory is shown key pose to key
pose (one joint-space line each, :data:`KEYPOSE_STEP_S` apart).

A plan of several arms (:func:`arms_timeline`) has one time base: every arm's trajectory has
the same waypoint times, and a key pose is sampled exactly where its arm arrives at it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError

if TYPE_CHECKING:
    from tamp.formats import PlanFile

__all__ = [
    "FPS",
    "KEYPOSE_STEP_S",
    "ACTION_PAUSE_S",
    "Samples",
    "Timeline",
    "plan_timeline",
    "ArmsTimeline",
    "arms_timeline",
]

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
    t = _waypoint_times(tr.times, [Q], [W])
    return (
        t,
        Q,
        W,
        np.array(tr.transfer, dtype=np.int64),
        np.array(tr.keypose, dtype=np.int64),
    )


def _waypoint_times(times, Qs: list[np.ndarray], Ws: list[np.ndarray]) -> np.ndarray:
    """The waypoint times ``(m,)`` (s, from 0, non-decreasing): ``times`` when given, else
    spaced by the motion of every arm's joints ``Qs`` (each ``(m, n)``) and jaw ``Ws`` (each
    ``(m,)``): 1 rad or 5 cm of jaw per second, at least 0.2 s a step."""
    if times is not None:
        t = np.array(times, dtype=np.float64)
    else:
        step = np.max(
            [
                np.maximum(np.abs(np.diff(Q, axis=0)).max(axis=1), 20.0 * np.abs(np.diff(W)))
                for Q, W in zip(Qs, Ws, strict=True)
            ],
            axis=0,
        )
        t = np.concatenate([[0.0], np.cumsum(np.maximum(step, 0.2))])
    return np.maximum.accumulate(t - t[0])


def _sample(action, fps: float) -> Samples:
    """The samples of one action: a grid at ``fps`` plus every key pose waypoint exactly."""
    t_w, Q_w, W_w, tr_w, kp_w = _waypoints(action)
    t_all, row = _sample_rows(t_w, np.flatnonzero(kp_w >= 0), fps)
    Q, W, transfer = _interpolate(t_w, t_all, row, Q_w, W_w, tr_w)
    keypose = np.where(row >= 0, kp_w[np.maximum(row, 0)], -1).astype(np.int64)
    return Samples(t_all, Q, W, transfer, keypose)


def _sample_rows(t_w: np.ndarray, key_rows: np.ndarray, fps: float) -> tuple[np.ndarray, ...]:
    """The sample times ``(n,)`` (s) of waypoints at times ``t_w`` ``(m,)``: a grid at ``fps``
    plus the waypoints ``key_rows`` and the last one exactly, and per sample the waypoint it is
    exactly at ``(n,)`` (-1 for a grid sample)."""
    grid = np.arange(0.0, t_w[-1], 1.0 / fps) if t_w[-1] > 0 else np.zeros(0)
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
    return t_all[keep], row[keep]


def _interpolate(
    t_w: np.ndarray,
    t_all: np.ndarray,
    row: np.ndarray,
    Q_w: np.ndarray,
    W_w: np.ndarray,
    tr_w: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Joints ``(n, j)``, jaw ``(n,)`` and transfer index ``(n,)`` at the samples ``t_all``
    (``row``: the waypoint a sample is exactly at, or -1) of the waypoints ``t_w``, ``Q_w``,
    ``W_w``, ``tr_w``: linear between two waypoints, not holding between two of different
    transfers."""
    n = len(t_all)
    Q = np.empty((n, Q_w.shape[1]))
    W = np.empty(n)
    transfer = np.empty(n, dtype=np.int64)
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
    return Q, W, transfer


@dataclass(frozen=True, eq=False)
class ArmsTimeline:
    """The samples of a plan of several arms, on its one time base.

    Attributes:
        arms: the arms' names, in the plan's order.
        times: ``(s,)`` plan time of every sample (s); each action's waypoints sampled at
            ``fps`` plus every key pose exactly, actions :data:`ACTION_PAUSE_S` apart.
        Q: arm -> ``(s, n)`` joints (radians).
        W: arm -> ``(s,)`` jaw width (m).
        transfer: arm -> ``(s,)`` the index into the action's grasps of the grasp that arm
            holds the object with, -1 when it does not hold.
        keys: ``(sample, action, key pose index)`` of every key pose, in time order (the
            sample where its arm arrives at it).
        starts: the first sample of every action (and the total number of samples last).
    """

    arms: tuple[str, ...]
    times: np.ndarray
    Q: dict[str, np.ndarray]
    W: dict[str, np.ndarray]
    transfer: dict[str, np.ndarray]
    keys: list[tuple[int, int, int]]
    starts: np.ndarray


def arms_timeline(plan: PlanFile, fps: float) -> ArmsTimeline:
    """The :class:`ArmsTimeline` of the parsed plan of several arms ``plan`` (``plan.arms``
    set) at ``fps`` samples per second. An action without ``arm_trajectories`` is shown key
    pose to key pose (:data:`KEYPOSE_STEP_S` apart), each moving its arm, the others staying
    as they were (at home before their first key pose).

    Raises:
        InputError: a key pose is at no waypoint of its arm's trajectory.
    """
    assert plan.arms is not None
    arms = tuple(plan.arms)
    state = {
        arm: (
            np.array(r.home or np.zeros(len(r.joint_names)), dtype=np.float64),
            float(r.gripper.max_width),
        )
        for arm, r in plan.arms.items()
    }
    times, keys, starts = [], [], [0]
    Q: dict[str, list[np.ndarray]] = {arm: [] for arm in arms}
    W: dict[str, list[np.ndarray]] = {arm: [] for arm in arms}
    transfer: dict[str, list[np.ndarray]] = {arm: [] for arm in arms}
    t0 = 0.0
    for ai, a in enumerate(plan.actions):
        t_w, Q_w, W_w, tr_w, key_rows = _arm_waypoints(a, ai, arms, state)
        t_all, row = _sample_rows(t_w, np.unique(key_rows), fps)
        for arm in arms:
            q, w, tr = _interpolate(t_w, t_all, row, Q_w[arm], W_w[arm], tr_w[arm])
            Q[arm].append(q)
            W[arm].append(w)
            transfer[arm].append(tr)
            state[arm] = (Q_w[arm][-1], float(W_w[arm][-1]))
        for s in np.flatnonzero(row >= 0):
            keys += [(starts[-1] + int(s), ai, int(k)) for k in np.flatnonzero(key_rows == row[s])]
        times.append(t_all + t0)
        t0 += float(t_all[-1]) + ACTION_PAUSE_S
        starts.append(starts[-1] + len(t_all))
    if not plan.actions:  # a scene without actions: the arms at home, one sample
        times = [np.zeros(1)]
        for arm in arms:
            Q[arm].append(state[arm][0][None])
            W[arm].append(np.array([state[arm][1]]))
            transfer[arm].append(np.array([-1], dtype=np.int64))
        starts.append(1)
    return ArmsTimeline(
        arms,
        np.concatenate(times),
        {arm: np.concatenate(v) for arm, v in Q.items()},
        {arm: np.concatenate(v) for arm, v in W.items()},
        {arm: np.concatenate(v) for arm, v in transfer.items()},
        keys,
        np.array(starts, dtype=np.int64),
    )


def _arm_waypoints(action, ai: int, arms: tuple[str, ...], state: dict) -> tuple:
    """``(t, Q, W, transfer, key_rows)`` of an action of several arms: the waypoint times
    ``(m,)``, per arm joints ``(m, n)``, jaw ``(m,)`` and transfer ``(m,)`` (index into the
    action's grasps, -1 not holding), and per key pose the waypoint ``(k,)`` where its arm
    arrives at it. ``state``: arm -> (joints, jaw) the arm was left in (an arm without a
    trajectory, or one not moved by a key pose, stays there)."""
    keys = action.keyposes
    arm_of = [k.arm or arms[0] for k in keys]
    trs = action.arm_trajectories
    if trs is None:  # key pose to key pose: each moves its own arm
        m = len(keys)
        cur = {arm: (state[arm][0], state[arm][1], False) for arm in arms}
        rows: dict[str, list] = {arm: [] for arm in arms}
        for k, arm in zip(keys, arm_of, strict=True):
            cur[arm] = (np.array(k.q, dtype=np.float64), float(k.gripper_width), k.holding)
            for name in arms:
                rows[name].append(cur[name])
        Q_w = {arm: np.array([r[0] for r in rows[arm]]) for arm in arms}
        W_w = {arm: np.array([r[1] for r in rows[arm]]) for arm in arms}
        tr_w = {}
        for arm in arms:
            mine = np.array([i for i, g in enumerate(action.grasps) if g.arm == arm] + [-1])
            runs = _transfer_runs([r[2] for r in rows[arm]])
            tr_w[arm] = np.where(runs >= 0, mine[np.minimum(runs, len(mine) - 1)], -1)
        t = KEYPOSE_STEP_S * np.arange(m, dtype=np.float64)
        return t, Q_w, W_w, tr_w, np.arange(m, dtype=np.int64)
    n = len(next(iter(trs.values())).q)
    Q_w, W_w, tr_w, kp_w = {}, {}, {}, {}
    for arm in arms:
        tr = trs.get(arm)
        if tr is None:  # not moved by this action
            Q_w[arm] = np.tile(state[arm][0], (n, 1))
            W_w[arm] = np.full(n, state[arm][1])
            tr_w[arm] = np.full(n, -1, dtype=np.int64)
            kp_w[arm] = np.full(n, -1, dtype=np.int64)
        else:
            Q_w[arm] = np.array(tr.q, dtype=np.float64)
            W_w[arm] = np.array(tr.gripper_width, dtype=np.float64)
            tr_w[arm] = np.array(tr.transfer, dtype=np.int64)
            kp_w[arm] = np.array(tr.keypose, dtype=np.int64)
    first = next(iter(trs.values()))
    t = _waypoint_times(first.times, [Q_w[a] for a in arms], [W_w[a] for a in arms])
    key_rows = np.empty(len(keys), dtype=np.int64)
    for k, (kp, arm) in enumerate(zip(keys, arm_of, strict=True)):
        at = np.flatnonzero(kp_w[arm] == k)
        if len(at) == 0:
            raise InputError(
                f"plan: actions[{ai}] key pose {k} ({arm}: {kp.kind}) is at no waypoint of "
                f"the {arm} arm's trajectory"
            )
        key_rows[k] = at[0]
    return t, Q_w, W_w, tr_w, key_rows
