"""Motion of several arms through a dual-arm plan's key poses: one arm moves at a time while
the others hold still, on one time base.

The key poses of a plan of several arms (:func:`midlevel.dual_regrasp.plan_dual`) each name
the arm they move. They fall into *blocks*: maximal runs of consecutive key poses of one arm.
Each block is planned by the single-arm planner (:func:`tamp.core.motion.plan_keypose_motion`)
with that arm's robot, from the configuration its previous key pose left it in (its home
before its first), in a world holding the other arms frozen where they are (their links, their
hands at their widths: :func:`lowlevel.robot_obstacles.add_robot_bodies`); the moved object is
the action's object (held by the moving arm, or resting where it is: on the table, or in the
other hand during a handover). A handover's approach (``pregrasp -> handover``) and the giver's
release (``handover -> release``) are straight Cartesian moves, like a grasp's approach and a
place's release.

The blocks are then laid end to end: every arm has one waypoint per instant (an arm that does
not move repeats its configuration, width and holding flag), and the times add up
(:class:`ArmsTrajectory`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from lowlevel.collision import CollisionScene
from lowlevel.robot import Robot
from lowlevel.robot_obstacles import add_robot_bodies
from lowlevel.trajectory import ActionTrajectory, MotionSegment, Trajectory
from midlevel.dual_keyposes import ArmTransfer, arm_transfers
from midlevel.keyposes import KeyPose, KeyPoseKind
from tamp.core.motion import MotionSettings, plan_keypose_motion

__all__ = ["ArmsTrajectory", "plan_arms_motion"]


@dataclass(frozen=True, eq=False)
class ArmsTrajectory:
    """One trajectory per arm on one time base.

    Attributes:
        arms: arm name -> its :class:`~lowlevel.trajectory.ActionTrajectory` (every arm with
            the same number of waypoints and the same times; ``keypose`` indexes the action's
            key poses, ``transfer`` the action's transfers (:func:`arm_transfers`)).
        transfers: the action's transfers in order.
    """

    arms: Mapping[str, ActionTrajectory]
    transfers: tuple[ArmTransfer, ...]

    def __len__(self) -> int:
        return len(next(iter(self.arms.values())))


def _blocks(keyposes: Sequence[KeyPose]) -> list[list[int]]:
    """Maximal runs of consecutive key poses of one arm (their indices)."""
    blocks: list[list[int]] = []
    for k, kp in enumerate(keyposes):
        if blocks and keyposes[blocks[-1][-1]].arm == kp.arm:
            blocks[-1].append(k)
        else:
            blocks.append([k])
    return blocks


def _home_keypose(robot: Robot, arm: str, first: KeyPose) -> KeyPose:
    """The arm at home before its first key pose (jaws open), the object where it is then."""
    return KeyPose(
        KeyPoseKind.HOME,
        robot.q_home,
        float(robot.width_limits[1]),
        first.T_world_object,
        robot.fk(robot.q_home),
        False,
        node="",
        grasp_id=-1,
        arm=arm,
    )


def plan_arms_motion(
    robots: Mapping[str, Robot],
    scene: CollisionScene,
    object_vertices: np.ndarray,
    object_faces: np.ndarray,
    keyposes: Sequence[KeyPose],
    settings: MotionSettings | None = None,
    label: str = "action",
) -> ArmsTrajectory:
    """The trajectories of every arm through ``keyposes`` (see the module docstring).

    Args:
        robots: arm name -> robot, at its base pose (every key pose's arm among them).
        scene: the world without the arms and the moved object (table, obstacles, other
            objects).
        object_vertices, object_faces: the moved object's mesh, object frame.
        keyposes: the key poses, each naming its arm.
        settings: low-level parameters.
        label: prefix of segment names in errors.

    Raises:
        LowLevelError: a segment has no valid motion (the message names the arm and why).
    """
    s = settings or MotionSettings()
    transfers = arm_transfers(keyposes)
    current: dict[str, KeyPose] = {}  # each arm's state: its last key pose (home before)
    current_index: dict[str, int] = {}  # ... and its index (-1: not one of the plan's)
    for arm, robot in robots.items():
        if any(kp.arm == arm for kp in keyposes):
            current[arm] = _home_keypose(robot, arm, keyposes[0])
            current_index[arm] = -1
    rows: dict[str, dict[str, list]] = {a: {k: [] for k in "QWHXK"} for a in current}
    segments: dict[str, list[MotionSegment]] = {a: [] for a in current}
    # the first instant: every arm at home
    times: list[float] = [0.0]
    for a, r in rows.items():
        kp = current[a]
        for key, value in zip("QWHXK", (kp.q, float(kp.gripper_width), False, -1, -1), strict=True):
            r[key].append(value)
    t_offset = 0.0
    for block in _blocks(keyposes):
        arm = keyposes[block[0]].arm
        robot = robots[arm]
        world = scene.copy()
        for other, kp in current.items():
            if other != arm:
                add_robot_bodies(world, robots[other], kp.q, kp.gripper_width, other)
        if current_index[arm] < 0 and _same(current[arm], keyposes[block[0]]):
            # the arm's first key pose is its home: the block starts there
            local = [keyposes[k] for k in block]
            global_index = list(block)
        else:
            local = [current[arm], *(keyposes[k] for k in block)]
            global_index = [current_index[arm], *block]
        grasps, local_transfer = _block_grasps(transfers, arm, global_index, local)
        if len(local) == 1:  # the arm is already there (its home): the instant before is it
            rows[arm]["K"][-1] = global_index[0]
            current[arm], current_index[arm] = keyposes[block[-1]], block[-1]
            continue
        traj = plan_keypose_motion(
            robot, world, object_vertices, object_faces, local, grasps, s,
            label=f"{label} [{arm}]",
        )  # fmt: skip
        first = 1  # a block's first waypoint is the state before: the last one so far
        if traj.keypose[0] >= 0 and global_index[int(traj.keypose[0])] >= 0:
            rows[arm]["K"][-1] = global_index[int(traj.keypose[0])]
        tr = traj.trajectory
        assert tr.times is not None, "the single-arm planner times its trajectories"
        base = len(times)
        for i in range(first, len(traj)):
            times.append(t_offset + float(tr.times[i]))
            for a, r in rows.items():
                if a == arm:
                    k = int(traj.keypose[i])
                    x = int(traj.transfer[i])
                    r["Q"].append(tr.waypoints[i])
                    r["W"].append(float(tr.gripper_width[i]))
                    r["H"].append(bool(tr.holding[i]))
                    holds = bool(tr.holding[i])
                    r["X"].append(local_transfer[x] if x >= 0 or holds and x == -1 else -1)
                    r["K"].append(global_index[k] if k >= 0 else -1)
                else:
                    kp = current[a]
                    r["Q"].append(kp.q)
                    r["W"].append(float(kp.gripper_width))
                    r["H"].append(bool(kp.holding))
                    r["X"].append(
                        _held_transfer(transfers, a, current_index[a]) if kp.holding else -1
                    )
                    r["K"].append(-1)
        for seg in traj.segments:
            start = base + seg.start - first
            end = base + seg.end - first
            segments[arm].append(
                MotionSegment(
                    global_index[seg.from_keypose],
                    global_index[seg.to_keypose],
                    seg.kind,
                    start,
                    end,
                    seg.planning_time_s,
                    seg.method,
                    seg.n_validity_checks,
                    seg.length_before_simplify,
                    seg.length_after_simplify,
                )  # fmt: skip
            )
        t_offset = times[-1]
        current[arm] = keyposes[block[-1]]
        current_index[arm] = block[-1]
    out = {}
    T = np.array(times)
    for a, r in rows.items():
        trajectory = Trajectory(np.array(r["Q"]), np.array(r["W"]), np.array(r["H"], bool), T)
        out[a] = ActionTrajectory(
            trajectory, np.array(r["X"]), np.array(r["K"]), tuple(segments[a])
        )
    return ArmsTrajectory(out, transfers)


def _block_grasps(
    transfers: Sequence[ArmTransfer], arm: str, global_index: list[int], local: list[KeyPose]
) -> tuple[np.ndarray, dict[int, int]]:
    """The grasps the single-arm planner indexes in one block of ``arm``, and block transfer
    index -> the action's transfer index. The planner counts a transfer at each ``pregrasp``
    (from -1): the block's own transfers come first (0, 1, ...), and the transfer held when the
    block starts (after a handover, or a lift in an earlier block) last, so that index -1 is
    it."""
    inside = [
        t for t, tr in enumerate(transfers) if tr.arm == arm and tr.keypose in global_index[1:]
    ]
    held = _held_transfer(transfers, arm, global_index[0]) if local[0].holding else -1
    order = inside + ([held] if held >= 0 else [])
    if not order:
        return np.eye(4)[None], {}
    mapping = dict(enumerate(inside))
    if held >= 0:
        mapping[-1] = held
    return np.array([transfers[t].T_object_tcp for t in order]), mapping


def _same(a: KeyPose, b: KeyPose) -> bool:
    """Whether two key poses leave the arm in the same state (configuration, jaw, holding)."""
    return (
        bool(np.allclose(a.q, b.q, atol=1e-12))
        and abs(a.gripper_width - b.gripper_width) <= 1e-12
        and a.holding == b.holding
    )


def _held_transfer(transfers: Sequence[ArmTransfer], arm: str, keypose: int) -> int:
    """The transfer an arm holds that stands still at its key pose ``keypose``: the last one it
    began there or before, -1 for none."""
    mine = [t for t, tr in enumerate(transfers) if tr.arm == arm and tr.keypose <= keypose]
    return mine[-1] if mine else -1
