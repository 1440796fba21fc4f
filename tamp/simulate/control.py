"""Executing a plan's trajectories in the physics engine.

Each action's trajectory is followed in time: at every simulation step the arm's reference is
the waypoints interpolated in time (``trajectory.times``, seconds from the action's start) by a
shape-preserving cubic per joint (:func:`pchip_reference`): it passes through every waypoint
at its planned time, like the straight joint line between them, but with a continuous
velocity. The plans' times change the joint velocities abruptly from one piece to the next
(no acceleration limit); followed literally, such a step flings a held object out of the
hand within one simulation step, which no robot controller would command. The arm joints are position-controlled
with unlimited stiffness: at every step their positions and velocities are set to the
reference (and the joint servos hold them there during the step), so contact forces do not
deflect the arm and the plan's timing is executed as written, however abrupt. A finite-gain
servo would lag the plans' velocity steps by centimetres and test the controller instead of
the plan. The jaw command at time ``t`` is that
of the last waypoint at or before ``t`` (the gripper acts once the arm has reached a waypoint):
the planned ``gripper_width``, or, while the plan is holding, the gripper's ``min_width`` so
that the fingers squeeze with their force limit. The finger commands move at most at the
finger speed limit (the URDF's, else :data:`~tamp.simulate.model.FINGER_SPEED`).

Before the first action the robot holds its first configuration for :data:`PREROLL_S` while the
objects settle on their supports; after each action it holds its last one for
:data:`SETTLE_S`, so that a released object comes to rest before it is measured.

The state is sampled (TCP pose, every object's pose) at every waypoint time, at the start of
each action and at its end (after settling).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lowlevel.errors import InputError
from tamp.formats import PlanAction, PlanFile
from tamp.simulate.model import SimModel, import_mujoco

__all__ = [
    "PREROLL_S",
    "SETTLE_S",
    "Sample",
    "ActionRun",
    "check_trajectories",
    "pchip_reference",
    "run_plan",
]

#: Seconds the robot holds still before the first action (objects settle).
PREROLL_S = 0.3
#: Seconds the robot holds still after each action (released objects settle).
SETTLE_S = 0.5


@dataclass(frozen=True)
class Sample:
    """The simulated state at ``time`` (s since the simulation began): ``tcp`` ``(4, 4)`` and
    ``objects`` (name -> ``(4, 4)``) world poses."""

    time: float
    tcp: np.ndarray
    objects: dict[str, np.ndarray]


@dataclass(frozen=True)
class ActionRun:
    """The samples of one action: at its start, at each waypoint (``waypoints[i]`` at
    ``times[i]``) and at its end after :data:`SETTLE_S`; ``duration`` is the plan's (s)."""

    index: int
    start: Sample
    waypoints: tuple[Sample, ...]
    end: Sample
    duration: float


def check_trajectories(plan: PlanFile, n_arm: int) -> None:
    """Raise :class:`InputError` unless every action has a timed trajectory the simulator can
    follow (times finite, starting at 0 or later and not decreasing, ``n_arm`` joints)."""
    if not plan.actions:
        raise InputError("actions: the plan has no actions")
    for i, a in enumerate(plan.actions):
        where = f"actions[{i}] ({a.name})"
        t = a.trajectory
        if t is None:
            raise InputError(
                f"{where}: no trajectory (planned with --no-motion?); the simulator needs "
                "timed trajectories"
            )
        if t.times is None:
            raise InputError(
                f"{where}.trajectory.times: the plan has no times; the simulator needs a "
                "time-parameterised trajectory"
            )
        times = np.asarray(t.times, dtype=np.float64)
        if times[0] < 0 or np.any(np.diff(times) < 0):
            raise InputError(f"{where}.trajectory.times: times must start at >= 0 and not decrease")
        if len(t.q[0]) != n_arm:
            raise InputError(
                f"{where}.trajectory.q: {len(t.q[0])} joints per waypoint, the robot has "
                f"{n_arm} (robot.joint_names)"
            )


def pchip_reference(times: np.ndarray, Q: np.ndarray):
    """The arm reference through the waypoints ``Q`` ``(n, n_arm)`` (rad) at ``times``
    ``(n,)`` (s): a shape-preserving piecewise cubic (PCHIP, Fritsch-Carlson) per joint.

    It passes through every waypoint at its time, never overshoots a joint's neighbouring
    waypoint values, has zero velocity where a joint stops or turns and at both ends, and a
    continuous velocity everywhere, so the hand never jumps in speed. Returns
    ``f(t) -> (q (n_arm,), qd (n_arm,))``; outside ``[times[0], times[-1]]`` the end values.
    """
    t = np.asarray(times, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    h = np.diff(t)
    good = h > 1e-9
    delta = np.zeros((len(h), Q.shape[1]))
    delta[good] = np.diff(Q, axis=0)[good] / h[good, None]
    m = np.zeros_like(Q)
    for k in range(1, len(t) - 1):
        d0, d1 = delta[k - 1], delta[k]
        w1, w2 = 2 * h[k] + h[k - 1], h[k] + 2 * h[k - 1]
        same = (d0 * d1) > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            hm = (w1 + w2) / (w1 / d0 + w2 / d1)
        m[k] = np.where(same & good[k - 1] & good[k], hm, 0.0)

    def f(x: float) -> tuple[np.ndarray, np.ndarray]:
        if x <= t[0]:
            return Q[0].copy(), np.zeros(Q.shape[1])
        if x >= t[-1]:
            return Q[-1].copy(), np.zeros(Q.shape[1])
        i = int(np.searchsorted(t, x, side="right")) - 1
        hi = h[i]
        if hi <= 1e-9:
            return Q[i + 1].copy(), np.zeros(Q.shape[1])
        s = (x - t[i]) / hi
        h00, h10, h01, h11 = (
            2 * s**3 - 3 * s**2 + 1,
            s**3 - 2 * s**2 + s,
            -2 * s**3 + 3 * s**2,
            s**3 - s**2,
        )
        q = h00 * Q[i] + h10 * hi * m[i] + h01 * Q[i + 1] + h11 * hi * m[i + 1]
        d00, d10, d01, d11 = (
            6 * s**2 - 6 * s,
            3 * s**2 - 4 * s + 1,
            -6 * s**2 + 6 * s,
            3 * s**2 - 2 * s,
        )
        qd = (d00 * Q[i] + d01 * Q[i + 1]) / hi + d10 * m[i] + d11 * m[i + 1]
        return q, qd

    return f


def _pose(data, body: int) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = data.xmat[body].reshape(3, 3)
    T[:3, 3] = data.xpos[body]
    return T


def _object_pose(data, qadr: int) -> np.ndarray:
    mujoco = import_mujoco()
    q = data.qpos[qadr : qadr + 7]
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, q[3:7].copy())
    T = np.eye(4)
    T[:3, :3] = R.reshape(3, 3)
    T[:3, 3] = q[:3]
    return T


def _sample(sim: SimModel, data) -> Sample:
    return Sample(
        time=float(data.time),
        tcp=_pose(data, sim.tcp_body),
        # body poses of the same kinematics pass as the TCP (qpos is one step ahead)
        objects={n: _pose(data, b) for n, b in sim.object_bodies.items()},
    )


def _place_objects(sim: SimModel, data, plan: PlanFile) -> None:
    mujoco = import_mujoco()
    for name, obj in plan.objects.items():
        T = np.asarray(obj.start_pose, dtype=np.float64)
        a = sim.object_qpos[name]
        data.qpos[a : a + 3] = T[:3, 3]
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3]).ravel())
        data.qpos[a + 3 : a + 7] = q


def run_plan(
    sim: SimModel,
    plan: PlanFile,
    on_step: Callable[[object, int, float], None] | None = None,
) -> list[ActionRun]:
    """Simulate every action of ``plan`` in order and return their samples.

    Args:
        sim: the model of ``plan`` (:func:`tamp.simulate.model.build_model`).
        plan: the plan.
        on_step: called after every step with ``(data, action index, action time s)``
            (recording; the action index is -1 during the pre-roll).

    Raises:
        InputError: an action without a timed trajectory (:func:`check_trajectories`).
    """
    mujoco = import_mujoco()
    check_trajectories(plan, len(sim.arm_qpos))
    model = sim.model
    data = mujoco.MjData(model)
    dt = float(model.opt.timestep)
    first = plan.actions[0].trajectory
    assert first is not None
    q0 = np.asarray(first.q[0], dtype=np.float64)
    w0 = float(first.gripper_width[0])
    data.qpos[sim.arm_qpos] = q0
    data.qpos[sim.finger_qpos] = w0 / 2
    _place_objects(sim, data, plan)
    mujoco.mj_forward(model, data)
    finger_cmd = w0 / 2
    lo, hi = sim.min_width / 2, sim.max_width / 2
    step_cmd = sim.finger_speed * dt

    def step(q_ref: np.ndarray, qd_ref: np.ndarray, finger_target: float) -> None:
        nonlocal finger_cmd
        finger_cmd += float(np.clip(finger_target - finger_cmd, -step_cmd, step_cmd))
        # the arm follows its reference exactly (a position controller of unlimited
        # stiffness); the servos hold it there during the step
        data.qpos[sim.arm_qpos] = q_ref
        data.qvel[sim.arm_dof] = qd_ref
        data.ctrl[sim.arm_pos_act] = q_ref
        data.ctrl[sim.arm_vel_act] = qd_ref
        data.ctrl[sim.finger_act] = finger_cmd
        mujoco.mj_step(model, data)

    zeros = np.zeros_like(q0)
    for k in range(int(round(PREROLL_S / dt))):
        step(q0, zeros, w0 / 2)
        if on_step is not None:
            on_step(data, -1, k * dt)

    runs: list[ActionRun] = []
    for index, action in enumerate(plan.actions):
        runs.append(_run_action(sim, data, action, index, step, dt, lo, hi, on_step))
    return runs


def _run_action(sim, data, action: PlanAction, index, step, dt, lo, hi, on_step) -> ActionRun:
    traj = action.trajectory
    assert traj is not None and traj.times is not None
    times = np.asarray(traj.times, dtype=np.float64)
    times = times - times[0]
    Q = np.asarray(traj.q, dtype=np.float64)
    widths = np.asarray(traj.gripper_width, dtype=np.float64)
    holding = np.asarray(traj.holding, dtype=bool)
    targets = np.where(holding, lo, np.clip(widths / 2, lo, hi))
    reference = pchip_reference(times, Q)
    start = _sample(sim, data)
    samples: list[Sample] = []
    n = len(times)
    duration = float(times[-1])
    n_steps = int(np.ceil(duration / dt)) + int(round(SETTLE_S / dt))
    next_wp = 0
    for k in range(n_steps + 1):
        t = k * dt
        while next_wp < n and times[next_wp] <= t + 1e-12:
            samples.append(_sample(sim, data))
            next_wp += 1
        if k == n_steps:
            break
        i = int(np.searchsorted(times, t, side="right")) - 1
        i = min(max(i, 0), n - 1)
        q_ref, qd_ref = reference(t)
        step(q_ref, qd_ref, float(targets[i]))
        if on_step is not None:
            on_step(data, index, t + dt)
    while len(samples) < n:  # waypoints at the very end
        samples.append(_sample(sim, data))
    return ActionRun(
        index=index,
        start=start,
        waypoints=tuple(samples),
        end=_sample(sim, data),
        duration=duration,
    )
