"""Reading an action of a plan of several arms (``arms``) into the arrays the replay uses:
its key poses with their arms and transfers, and its waypoints on one time base (the
``arm_trajectories``, or the key poses themselves), with the consistency checks the format
models cannot make alone.

Conventions (:class:`~tamp.formats.PlanKeyPose` ``arm``): a key pose moves its arm only; the
other arms stay where their last key pose (or the previous action) left them, at their
``home`` with the jaws open before their first. A transfer is a run of key poses of one arm
that hold the object; the plan's ``grasps`` are the transfers' grasps in the order the runs
start, each naming its arm.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from lowlevel.errors import InputError
from tamp.checks.validate.plan import (
    KeyPose,
    Waypoints,
    check_gripper_segment,
    check_jaw_constant,
    parse_grasps,
    transfer_runs,
)
from tamp.checks.validate.report import PlanFormatError
from tamp.checks.validate.robot import ReplayRobot
from tamp.checks.validate.tolerances import JAW_RESOLUTION, MAX_REPLAY_STATES, Q_MATCH_TOL
from tamp.formats import PlanAction, PlanTrajectory

__all__ = [
    "ArmState",
    "ArmKeys",
    "ArmWaypoints",
    "parse_arm_keyposes",
    "arm_coarse_waypoints",
    "arm_trajectory_waypoints",
    "dense_arm_states",
]


@dataclass(frozen=True, eq=False)
class ArmState:
    """Where an arm is: joints ``q`` ``(n,)`` rad and jaw ``width`` (m)."""

    q: np.ndarray
    width: float


@dataclass(frozen=True, eq=False)
class ArmKeys:
    """The key poses of one action of a plan of several arms.

    Attributes:
        keys: every key pose, in execution order (each the state of its own arm).
        arm: ``(n_keys,)`` the arm of every key pose.
        transfer: ``(n_keys,)`` int, the transfer a holding key pose belongs to (-1 else).
        transfer_arm: the arm of every transfer.
        grasps: ``(T_object_tcp (4, 4), width m)`` of every transfer.
    """

    keys: list[KeyPose]
    arm: list[str]
    transfer: np.ndarray
    transfer_arm: list[str]
    grasps: list[tuple[np.ndarray, float]]

    def of(self, arm: str) -> list[int]:
        """The indices of ``arm``'s key poses, in order."""
        return [k for k, a in enumerate(self.arm) if a == arm]

    def label(self, k: int) -> str:
        return f"keypose {k} ({self.keys[k].kind}, {self.arm[k]})"


def parse_arm_keyposes(
    action: PlanAction, robots: Mapping[str, ReplayRobot], where: str = ""
) -> ArmKeys:
    """The key poses of ``action``, each checked to name an arm of ``robots`` and to give
    that arm's joint count; the transfers and their grasps, each checked to name the arm of
    its holding run.

    Raises:
        PlanFormatError: a key pose or grasp without an arm or naming an arm not in
            ``arms``, a wrong joint count, or transfers that do not match the grasps.
    """
    known = ", ".join(robots)
    keys: list[KeyPose] = []
    arms: list[str] = []
    for k, kp in enumerate(action.keyposes):
        if kp.arm is None:
            raise PlanFormatError(
                f"{where}keyposes[{k}].arm: a plan of several arms names the arm of every "
                f"key pose ({known})"
            )
        if kp.arm not in robots:
            raise PlanFormatError(f"{where}keyposes[{k}].arm: arm {kp.arm!r} not in arms ({known})")
        n = robots[kp.arm].n_arm
        if len(kp.q) != n:
            raise PlanFormatError(
                f"{where}keyposes[{k}].q: expected {n} joint values (arm {kp.arm}), got {len(kp.q)}"
            )
        keys.append(
            KeyPose(
                kp.kind,
                np.array(kp.q, dtype=np.float64),
                kp.gripper_width,
                np.array(kp.object_pose, dtype=np.float64),
                np.array(kp.tcp_pose, dtype=np.float64),
                kp.holding,
            )
        )
        arms.append(kp.arm)
    transfer = np.full(len(keys), -1, dtype=np.int64)
    transfer_arm: list[str] = []
    current: dict[str, int] = {}
    for k, (key, arm) in enumerate(zip(keys, arms, strict=True)):
        if not key.holding:
            current.pop(arm, None)
            continue
        if arm not in current:
            current[arm] = len(transfer_arm)
            transfer_arm.append(arm)
        transfer[k] = current[arm]
    grasps = parse_grasps(action)
    if len(transfer_arm) != len(grasps):
        raise PlanFormatError(
            f"{where}grasps: {len(transfer_arm)} transfer(s) (holding runs of key poses of "
            f"one arm) but {len(grasps)} grasp(s)"
        )
    for t, g in enumerate(action.grasps):
        if g.arm is None:
            raise PlanFormatError(
                f"{where}grasps[{t}].arm: a plan of several arms names the arm of every grasp"
            )
        if g.arm not in robots:
            raise PlanFormatError(f"{where}grasps[{t}].arm: arm {g.arm!r} not in arms ({known})")
        if g.arm != transfer_arm[t]:
            first = int(np.flatnonzero(transfer == t)[0])
            raise PlanFormatError(
                f"{where}grasps[{t}].arm: {g.arm}, but transfer {t} (from key pose {first}) "
                f"is held by {transfer_arm[t]}"
            )
    return ArmKeys(keys, arms, transfer, transfer_arm, grasps)


@dataclass(frozen=True, eq=False)
class ArmWaypoints:
    """The waypoints of one action of several arms on one time base (``K`` of them).

    Attributes:
        arms: the arms, in the plan's order.
        per_arm: arm -> its :class:`~tamp.checks.validate.plan.Waypoints` (its ``keypose``
            and ``kp_waypoint`` index the action's key poses; ``kp_waypoint`` is -1 for the
            other arms' key poses; ``transfer`` holds the action's transfer indices).
        kp_waypoint: ``(n_keys,)`` the waypoint of every key pose (its arm's).
        labels: ``(K - 1,)`` the label of every interval (its segment and arm).
        times: ``(K,)`` seconds, or None.
    """

    arms: tuple[str, ...]
    per_arm: dict[str, Waypoints]
    kp_waypoint: np.ndarray
    labels: list[str]
    times: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.labels) + 1

    def label(self, i: int | np.integer) -> str:
        return self.labels[min(int(i), len(self.labels) - 1)]


def _action_transfers(H: np.ndarray, ak: ArmKeys, arm: str, where: str) -> np.ndarray:
    """``(K,)`` the action's transfer index of every holding waypoint of ``arm`` (its
    holding runs are its transfers, in order), -1 elsewhere.

    Raises:
        PlanFormatError: not as many holding runs as the arm's transfers.
    """
    mine = [t for t, a in enumerate(ak.transfer_arm) if a == arm]
    runs = transfer_runs(H)
    n = int(runs.max()) + 1 if np.any(runs >= 0) else 0
    if n != len(mine):
        raise PlanFormatError(
            f"{where}: {n} holding run(s) of {arm}, but {arm} has {len(mine)} transfer(s)"
        )
    lookup = np.array(mine + [-1], dtype=np.int64)
    return lookup[runs]


def arm_coarse_waypoints(
    ak: ArmKeys, start: Mapping[str, ArmState], order: tuple[str, ...]
) -> ArmWaypoints:
    """The key poses as waypoints: waypoint 0 has every arm at ``start`` (not holding),
    waypoint ``k + 1`` is key pose ``k`` (its arm moved there, the others still)."""
    n = len(ak.keys)
    labels = ["start -> keypose 0"] + [
        f"{k}->{k + 1} coarse ({ak.arm[k + 1]})" for k in range(n - 1)
    ]
    per_arm = {}
    for arm in order:
        q, w, h = start[arm].q, start[arm].width, False
        Q, W, H = [q], [w], [h]
        P = [-1]
        kp_w = np.full(n, -1, dtype=np.int64)
        for k, (kp, a) in enumerate(zip(ak.keys, ak.arm, strict=True)):
            if a == arm:
                q, w, h = kp.q, kp.width, kp.holding
                kp_w[k] = k + 1
            Q.append(q)
            W.append(w)
            H.append(h)
            P.append(k if a == arm else -1)
        Ha = np.array(H, dtype=bool)
        per_arm[arm] = Waypoints(
            np.array(Q),
            np.array(W, dtype=np.float64),
            Ha,
            _action_transfers(Ha, ak, arm, "keyposes"),
            np.array(P, dtype=np.int64),
            labels,
            kp_w,
        )
    return ArmWaypoints(order, per_arm, np.arange(1, n + 1), labels)


def arm_trajectory_waypoints(
    trajs: Mapping[str, PlanTrajectory],
    ak: ArmKeys,
    robots: Mapping[str, ReplayRobot],
    where: str = "",
) -> ArmWaypoints:
    """The waypoints of ``arm_trajectories``: one per arm (every arm of the plan), on one
    time base; each arm's ``keypose`` entries name its own key poses (each has a waypoint,
    in order) and its segments join its consecutive key poses (a gripper segment stays at
    one, the arm still; the others keep the jaw width).

    Raises:
        PlanFormatError: an arm without a trajectory, a wrong joint count, key pose indices
            of another arm or out of range, key poses without a waypoint or out of order,
            segments out of place.
    """
    order = tuple(robots)
    missing = [a for a in order if a not in trajs]
    if missing:
        raise PlanFormatError(
            f"{where}arm_trajectories: no trajectory for {', '.join(missing)} (every arm "
            "needs one, on one time base)"
        )
    n_keys = len(ak.keys)
    parts: dict[str, tuple] = {}
    kp_waypoint = np.full(n_keys, -1, dtype=np.int64)
    K = len(trajs[order[0]].q)
    labels = [f"waypoint {i}->{i + 1}" for i in range(K - 1)]
    for arm in order:
        traj = trajs[arm]
        what = f"{where}arm_trajectories.{arm}"
        Q = np.array(traj.q, dtype=np.float64)
        if Q.shape[1] != robots[arm].n_arm:
            raise PlanFormatError(
                f"{what}.q: expected {robots[arm].n_arm} joint values per waypoint (arm "
                f"{arm}), got {Q.shape[1]}"
            )
        P = np.array(traj.keypose, dtype=np.int64)
        for i, k in enumerate(P):
            if k < -1 or k >= n_keys:
                raise PlanFormatError(f"{what}.keypose[{i}] = {k}: only {n_keys} key poses")
            if k >= 0 and ak.arm[k] != arm:
                raise PlanFormatError(
                    f"{what}.keypose[{i}] = {k}: key pose {k} is {ak.arm[k]}'s, not {arm}'s"
                )
        mine = ak.of(arm)
        kp_w = np.full(n_keys, -1, dtype=np.int64)
        for i, k in enumerate(P):
            if k >= 0 and kp_w[k] < 0:
                kp_w[k] = i
        lost = [k for k in mine if kp_w[k] < 0]
        if lost:
            raise PlanFormatError(f"{what}: no waypoint for key pose(s) {lost}")
        at = kp_w[mine]
        if np.any(np.diff(at) <= 0):
            raise PlanFormatError(
                f"{what}.keypose: {arm}'s key poses {mine} are at waypoints {at.tolist()}, "
                "not in order"
            )
        kp_waypoint[mine] = at
        W = np.array(traj.gripper_width, dtype=np.float64)
        H = np.array(traj.holding, dtype=bool)
        nxt = {a: b for a, b in zip(mine, mine[1:], strict=False)}
        for s_i, s in enumerate(traj.segments):
            _check_arm_segment(s, f"{what}.segments[{s_i}]", Q, W, P, kp_w, set(mine), nxt)
            for i in range(s.start, s.end):
                labels[i] = f"{s.from_}->{s.to} {s.kind} ({arm})"
        times = None if traj.times is None else np.array(traj.times, dtype=np.float64)
        parts[arm] = (Q, W, H, _action_transfers(H, ak, arm, f"{what}.holding"), P, kp_w, times)
    per_arm = {
        arm: Waypoints(Q, W, H, T, P, labels, kp_w, times)
        for arm, (Q, W, H, T, P, kp_w, times) in parts.items()
    }
    times = per_arm[order[0]].times
    return ArmWaypoints(order, per_arm, kp_waypoint, labels, times)


def _check_arm_segment(s, what: str, Q, W, P, kp_w, mine: set[int], nxt: dict[int, int]) -> None:
    """A gripper segment stays at one key pose of the arm (one of its waypoints carries it),
    the arm still; any other joins consecutive key poses of the arm, from a waypoint that
    stands for the first to one that stands for the second, the jaw width constant.

    Raises:
        PlanFormatError: naming the segment (``what``) and the problem.
    """
    K = len(Q)
    a, b = s.start, s.end
    if not 0 <= a <= b < K:
        raise PlanFormatError(f"{what}: waypoints {a}..{b} outside 0..{K - 1}")
    if s.kind == "gripper":
        if s.to != s.from_ or s.from_ not in mine:
            raise PlanFormatError(
                f"{what}: a gripper segment stays at one key pose of its arm, got {s.from_}->{s.to}"
            )
        check_gripper_segment(s, what, Q, P)
        return
    if s.from_ not in mine or nxt.get(s.from_) != s.to:
        raise PlanFormatError(
            f"{what}: joins key poses {s.from_}->{s.to}; expected consecutive key poses of its arm"
        )
    dq_a = float(np.max(np.abs(Q[a] - Q[kp_w[s.from_]])))
    dq_b = float(np.max(np.abs(Q[b] - Q[kp_w[s.to]])))
    if dq_a > Q_MATCH_TOL or dq_b > Q_MATCH_TOL:
        raise PlanFormatError(
            f"{what}: joins key poses {s.from_}->{s.to}, but its waypoints {a} and {b} are "
            f"{max(dq_a, dq_b):.3g} rad from them"
        )
    check_jaw_constant(s, what, W)


def dense_arm_states(
    wp: ArmWaypoints, resolution: float, what: str = "the plan", interpolate: bool = True
) -> tuple[dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], np.ndarray, np.ndarray]:
    """Dense states on the one time base: every interval cut so that no joint of any arm
    moves more than ``resolution`` (rad) nor any jaw more than
    :data:`~tamp.checks.validate.tolerances.JAW_RESOLUTION` between two states; every arm
    interpolated linearly (an arm that does not move stays). Without ``interpolate``, the
    waypoints themselves. Returns ``({arm: (Q (s, n), W (s,), holding (s,))}, interval (s,),
    t (s,))``.

    Raises:
        InputError: more than :data:`~tamp.checks.validate.tolerances.MAX_REPLAY_STATES` states.
    """
    steps = np.ones(wp.n - 1)
    for w in wp.per_arm.values() if interpolate else ():
        dq = np.max(np.abs(np.diff(w.Q, axis=0)), axis=1)
        dw = np.abs(np.diff(w.W))
        steps = np.maximum(
            steps, np.maximum(np.ceil(dq / resolution), np.ceil(dw / JAW_RESOLUTION))
        )
    n = steps.astype(np.int64)
    total = int(n.sum()) + 1
    if total > MAX_REPLAY_STATES:
        raise InputError(
            f"resolution {resolution:g} rad gives {total:,} replay states for {what}, above "
            f"the maximum of {MAX_REPLAY_STATES:,}; use a coarser resolution"
        )
    interval = np.repeat(np.arange(len(n)), n)
    start = np.repeat(np.cumsum(n) - n, n)
    t = (np.arange(len(interval)) - start) / n[interval]
    interval = np.append(interval, len(n) - 1)
    t = np.append(t, 1.0)
    out = {}
    for arm, w in wp.per_arm.items():
        a, b = w.Q[interval], w.Q[interval + 1]
        Q = a + t[:, None] * (b - a)
        W = w.W[interval] + t * (w.W[interval + 1] - w.W[interval])
        Hi, Hj = w.H[interval], w.H[interval + 1]
        out[arm] = (Q, W, np.where(t == 0.0, Hi, np.where(t == 1.0, Hj, Hi & Hj)))
    return out, interval, t
