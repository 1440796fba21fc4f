"""Reading a plan's actions (through :mod:`tamp.formats`) into the arrays the replay uses,
with the consistency checks the format models cannot make alone (joint counts, segment
tiling, key pose indices), and the dense interpolation of the waypoints."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from lowlevel.errors import InputError
from tamp.checks.validate.report import PlanFormatError
from tamp.checks.validate.tolerances import JAW_RESOLUTION, MAX_REPLAY_STATES, Q_MATCH_TOL
from tamp.formats import PlanAction, PlanSegment, PlanTrajectory

__all__ = [
    "KeyPose",
    "Waypoints",
    "parse_keyposes",
    "parse_grasps",
    "transfer_runs",
    "check_gripper_segment",
    "check_jaw_constant",
    "coarse_waypoints",
    "trajectory_waypoints",
    "check_replay_size",
    "densify",
]


@dataclass(frozen=True, eq=False)
class KeyPose:
    """One key pose: kind, arm joints ``q`` (rad), jaw width (m), object and TCP poses
    (``(4, 4)``, world) and whether the object is held."""

    kind: str
    q: np.ndarray
    width: float
    T_object: np.ndarray
    T_tcp: np.ndarray
    holding: bool


@dataclass(frozen=True, eq=False)
class Waypoints:
    """The waypoints of one action (``K`` of them).

    Attributes:
        Q: ``(K, n)`` arm joints, radians.
        W: ``(K,)`` jaw widths, metres.
        H: ``(K,)`` bool, holding.
        transfer: ``(K,)`` int, transfer index (-1 when not holding).
        keypose: ``(K,)`` int, key pose index (-1 between key poses).
        labels: ``(K - 1,)`` segment label of every interval.
        kp_waypoint: ``(n_keyposes,)`` waypoint index of every key pose.
        times: ``(K,)`` seconds, or None (no time parameterisation).
    """

    Q: np.ndarray
    W: np.ndarray
    H: np.ndarray
    transfer: np.ndarray
    keypose: np.ndarray
    labels: list[str]
    kp_waypoint: np.ndarray
    times: np.ndarray | None = None

    def label(self, i: int | np.integer) -> str:
        """The segment label of waypoint ``i`` (its interval, or the last one)."""
        return self.labels[min(int(i), len(self.labels) - 1)]


def parse_keyposes(action: PlanAction, n_arm: int, where: str = "") -> list[KeyPose]:
    out = []
    for k, kp in enumerate(action.keyposes):
        if len(kp.q) != n_arm:
            raise PlanFormatError(
                f"{where}keyposes[{k}].q: expected {n_arm} joint values (the robot's arm), "
                f"got {len(kp.q)}"
            )
        out.append(
            KeyPose(
                kp.kind,
                np.array(kp.q, dtype=np.float64),
                kp.gripper_width,
                np.array(kp.object_pose, dtype=np.float64),
                np.array(kp.tcp_pose, dtype=np.float64),
                kp.holding,
            )
        )
    return out


def parse_grasps(action: PlanAction) -> list[tuple[np.ndarray, float]]:
    """``(T_object_tcp (4, 4), width m)`` of every grasp."""
    return [(np.array(g.grasp, dtype=np.float64), g.width) for g in action.grasps]


def transfer_runs(holding: Sequence[bool] | np.ndarray) -> np.ndarray:
    """Transfer index of every holding entry (consecutive holding runs), -1 elsewhere."""
    h = np.asarray(holding, dtype=bool)
    starts = h & ~np.concatenate([[False], h[:-1]])
    return np.where(h, np.cumsum(starts) - 1, -1).astype(np.int64)


def coarse_waypoints(keys: list[KeyPose]) -> Waypoints:
    """The key poses themselves as waypoints (no trajectory)."""
    H = np.array([k.holding for k in keys])
    n = len(keys)
    return Waypoints(
        np.array([k.q for k in keys]),
        np.array([k.width for k in keys]),
        H,
        transfer_runs(H),
        np.arange(n),
        [f"{i}->{i + 1} coarse" for i in range(n - 1)],
        np.arange(n),
    )


def trajectory_waypoints(
    traj: PlanTrajectory, keys: list[KeyPose], n_arm: int, where: str = ""
) -> Waypoints:
    """The waypoints of a trajectory; its segments must tile the waypoints in order, each
    joining consecutive key poses at the waypoints that carry them.

    Raises:
        PlanFormatError: wrong joint count, segments that do not tile the trajectory, key pose
            indices out of range or key poses without a waypoint.
    """
    Q = np.array(traj.q, dtype=np.float64)
    if Q.shape[1] != n_arm:
        raise PlanFormatError(
            f"{where}trajectory.q: expected {n_arm} joint values per waypoint (the robot's "
            f"arm), got {Q.shape[1]}"
        )
    P = np.array(traj.keypose, dtype=np.int64)
    bad = np.flatnonzero((P < -1) | (P >= len(keys)))
    if len(bad):
        i = int(bad[0])
        raise PlanFormatError(
            f"{where}trajectory.keypose[{i}] = {P[i]}: only {len(keys)} key poses"
        )
    W = np.array(traj.gripper_width, dtype=np.float64)
    labels = _segment_labels(traj, Q, W, P, len(keys), where)
    kp_w = np.full(len(keys), -1, dtype=np.int64)
    for i, k in enumerate(P):
        if k >= 0 and kp_w[k] < 0:
            kp_w[k] = i
    missing = np.flatnonzero(kp_w < 0)
    if len(missing):
        raise PlanFormatError(f"{where}trajectory: no waypoint for key pose(s) {missing.tolist()}")
    return Waypoints(
        Q,
        W,
        np.array(traj.holding, dtype=bool),
        np.array(traj.transfer, dtype=np.int64),
        P,
        labels,
        kp_w,
        None if traj.times is None else np.array(traj.times, dtype=np.float64),
    )


def _standing_waypoints(traj: PlanTrajectory, P: np.ndarray, K: int) -> dict[int, set[int]]:
    """Waypoint -> the key poses it stands for: those it carries (``P``, per waypoint), and
    at both ends of a gripper segment its key pose (the arm is there while only the jaws
    move)."""
    stands: dict[int, set[int]] = {}
    for i, k in enumerate(P):
        if k >= 0:
            stands.setdefault(i, set()).add(int(k))
    for s in traj.segments:
        if s.kind == "gripper" and 0 <= s.start <= s.end < K:
            for i in (s.start, s.end):
                stands.setdefault(i, set()).add(s.from_)
    return stands


def _segment_labels(
    traj: PlanTrajectory, Q: np.ndarray, W: np.ndarray, P: np.ndarray, n_keys: int, where: str
) -> list[str]:
    """The label of every waypoint interval (its segment's key poses and kind), once the
    segments are checked to tile the waypoints in order (:func:`_check_segment`).

    Raises:
        PlanFormatError: a segment out of place or inconsistent with its waypoints.
    """
    K = len(Q)
    labels = [f"waypoint {i}->{i + 1}" for i in range(K - 1)]
    stands = _standing_waypoints(traj, P, K)
    expect = 0
    for k, s in enumerate(traj.segments):
        what = f"{where}trajectory.segments[{k}]"
        a, b = s.start, s.end
        if not 0 <= a <= b < K:
            raise PlanFormatError(f"{what}: waypoints {a}..{b} outside 0..{K - 1}")
        if a != expect:
            raise PlanFormatError(
                f"{what}: starts at waypoint {a}, but the previous segment ends at {expect}"
            )
        _check_segment(s, what, Q, W, P, n_keys, stands)
        expect = b
        for i in range(a, b):
            labels[i] = f"{s.from_}->{s.to} {s.kind}"
    if traj.segments and expect != K - 1:
        raise PlanFormatError(
            f"{where}trajectory.segments: end at waypoint {expect}, the trajectory at {K - 1}"
        )
    return labels


def _check_segment(s, what: str, Q, W, P, n_keys: int, stands: dict[int, set[int]]) -> None:
    """A gripper segment stays at one key pose that one of its waypoints carries, with the
    arm still; any other joins consecutive key poses at waypoints that stand for them, with
    the jaw width constant.

    Raises:
        PlanFormatError: naming the segment (``what``) and the problem.
    """
    a, b = s.start, s.end
    if s.kind == "gripper":
        if s.to != s.from_ or s.to >= n_keys:
            raise PlanFormatError(
                f"{what}: a gripper segment stays at one key pose (from == to < "
                f"{n_keys}), got {s.from_}->{s.to}"
            )
        check_gripper_segment(s, what, Q, P)
        return
    if s.to != s.from_ + 1 or s.to >= n_keys:
        raise PlanFormatError(
            f"{what}: joins key poses {s.from_}->{s.to}; expected consecutive key "
            f"poses of the {n_keys}"
        )
    if s.from_ not in stands.get(a, ()) or s.to not in stands.get(b, ()):

        def at(i: int) -> str:
            return "/".join(str(k) for k in sorted(stands.get(i, ()))) or "none"

        raise PlanFormatError(
            f"{what}: joins key poses {s.from_}->{s.to}, but its waypoints {a} and {b} "
            f"stand for key poses {at(a)} and {at(b)}"
        )
    check_jaw_constant(s, what, W)


def check_gripper_segment(s: PlanSegment, what: str, Q: np.ndarray, P: np.ndarray) -> None:
    """A gripper segment ``s`` (waypoints ``Q`` ``(K, n)``, key pose markers ``P`` ``(K,)``):
    one of its waypoints carries its key pose, and the arm stands still.

    Raises:
        PlanFormatError: naming the segment (``what``) and the problem.
    """
    a, b = s.start, s.end
    if not np.any(P[a : b + 1] == s.from_):
        raise PlanFormatError(
            f"{what}: gripper segment at key pose {s.from_}, but none of its "
            f"waypoints {a}..{b} carries it"
        )
    moved = float(np.max(np.abs(Q[a : b + 1] - Q[a]))) if b > a else 0.0
    if moved > Q_MATCH_TOL:
        raise PlanFormatError(
            f"{what}: the arm moves {moved:.3g} rad during a jaw motion (the arm must "
            "stand still while the jaws open or close)"
        )


def check_jaw_constant(s: PlanSegment, what: str, W: np.ndarray) -> None:
    """A motion segment ``s`` keeps the jaw width ``W`` ``(K,)`` (m) constant.

    Raises:
        PlanFormatError: naming the segment (``what``) and the change.
    """
    a, b = s.start, s.end
    dw = float(np.max(np.abs(np.diff(W[a : b + 1])))) if b > a else 0.0
    if dw > 1e-9:
        raise PlanFormatError(
            f"{what}: the jaw width changes by {1000 * dw:.2f} mm during a {s.kind} "
            "motion (the jaws move in gripper segments of their own, with the arm still)"
        )


def _replay_steps(wp: Waypoints, resolution: float) -> np.ndarray:
    """``(K - 1,)`` float: the number of replay steps of every waypoint interval."""
    dq = np.max(np.abs(np.diff(wp.Q, axis=0)), axis=1)
    dw = np.abs(np.diff(wp.W))
    return np.maximum(1.0, np.maximum(np.ceil(dq / resolution), np.ceil(dw / JAW_RESOLUTION)))


def check_replay_size(wp: Waypoints, resolution: float, what: str = "the plan") -> int:
    """The number of states replaying ``wp`` at ``resolution`` (rad) takes.

    Raises:
        InputError: more than :data:`~tamp.checks.validate.tolerances.MAX_REPLAY_STATES`.
    """
    n = int(_replay_steps(wp, resolution).sum()) + 1
    if n > MAX_REPLAY_STATES:
        raise InputError(
            f"resolution {resolution:g} rad gives {n:,} replay states for {what}, above the "
            f"maximum of {MAX_REPLAY_STATES:,}; use a coarser resolution"
        )
    return n


def densify(wp: Waypoints, resolution: float) -> tuple[np.ndarray, ...]:
    """Dense states, no joint moving more than ``resolution`` (rad) nor the jaw more than
    :data:`~tamp.checks.validate.tolerances.JAW_RESOLUTION` between two: ``(Q (s, n), W (s,),
    interval (s,), t (s,), holding (s,))``."""
    n = _replay_steps(wp, resolution).astype(np.int64)
    interval = np.repeat(np.arange(len(n)), n)
    start = np.repeat(np.cumsum(n) - n, n)
    t = (np.arange(len(interval)) - start) / n[interval]
    interval = np.append(interval, len(n) - 1)
    t = np.append(t, 1.0)
    a, b = wp.Q[interval], wp.Q[interval + 1]
    Q = a + t[:, None] * (b - a)
    W = wp.W[interval] + t * (wp.W[interval + 1] - wp.W[interval])
    Hi, Hj = wp.H[interval], wp.H[interval + 1]
    holding = np.where(t == 0.0, Hi, np.where(t == 1.0, Hj, Hi & Hj))
    return Q, W, interval, t, holding
