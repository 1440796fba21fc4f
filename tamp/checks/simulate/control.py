"""Executing a plan's trajectories in the physics engine.

Each action's trajectory is followed in time: at every simulation step the arm's reference is
the waypoints interpolated in time (``trajectory.times``, seconds from the action's start) by a
smooth progress along the planned joint-space polyline (:func:`path_reference`): the path is
exactly the straight joint lines the planners checked, every waypoint is reached at its
planned time, and the velocity is continuous (the arm comes to rest at every corner). The plans' times change the joint velocities abruptly from one piece to the next
(no acceleration limit); followed literally, such a step flings a held object out of the
hand within one simulation step, which no robot controller would command. The arm joints are position-controlled
with unlimited stiffness: at every step their positions and velocities are set to the
reference (and the joint servos hold them there during the step), so contact forces do not
deflect the arm and the plan's timing is executed as written, however abrupt. A finite-gain
servo would lag the plans' velocity steps by centimetres and test the controller instead of
the plan. The jaw command follows the planned ``gripper_width`` interpolated in time between
waypoints (the plan's jaw steps are timed like its arm motions), except between two holding
waypoints, where it is the gripper's ``min_width`` so that the fingers squeeze with their
force limit (unless the plan keeps the jaws fully open there, at ``max_width``: a hand open
that wide grips nothing, whatever the plan's ``holding`` says). The finger commands move at most at the
finger speed limit (the URDF's, else the plan's ``max_width_speed``, else
:data:`~tamp.checks.simulate.model.FINGER_SPEED`), and never lead fingers that an object stops by
more than the squeeze needs (:data:`SQUEEZE_FACTOR`): a command wound down to the closed
width would keep the jaws shut for a third of a second after the plan opens them.

Before the first action the robot holds its first configuration for :data:`PREROLL_S` while the
objects settle on their supports; after each action it holds its last one for
:data:`SETTLE_S`, and on for up to :data:`SETTLE_MAX_S` while an object still moves, so that a
released object comes to rest (or has fallen) before it is measured. With a release tilt
(:func:`run_plan`), each released object is set turning towards the nearest edge of what it
rests on (its contacts gathered over a few steps after the release key pose): the knife-edge
test of a release.

A plan of several arms (``arms``, one trajectory per arm on one time base in each action's
``arm_trajectories``) is executed the same way, every arm following its own trajectory with
its own jaws at every step of the shared clock.

The state is sampled (every arm's TCP pose, every object's pose, its support from MuJoCo's contacts and
its speed) at every waypoint time, at the start of each action and at its end (after
settling). The arm is not deflected by contacts, so a robot
that drives into the table or an obstacle penetrates it: the deepest penetration of any robot
geom (gripper included) into the table or an obstacle, or of one arm into another, is
recorded per action.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from lowlevel.errors import InputError
from tamp.checks.simulate.model import FINGER_FORCE_N, FINGER_KP, SimArm, SimModel, import_mujoco
from tamp.formats import PlanAction, PlanFile, PlanTrajectory

__all__ = [
    "PREROLL_S",
    "SETTLE_S",
    "SETTLE_MAX_S",
    "REST_SPEED",
    "REST_SPIN",
    "SQUEEZE_FACTOR",
    "Sample",
    "Support",
    "ActionRun",
    "action_trajectories",
    "check_trajectories",
    "CORNER_DEG",
    "path_reference",
    "run_plan",
]

#: How far (times the force limit's servo error) the finger command may lead fingers that an
#: object stops: enough to squeeze at the force limit, no wind-up beyond.
SQUEEZE_FACTOR = 2.0
#: Seconds the robot holds still before the first action (objects settle).
PREROLL_S = 0.3
#: Seconds the robot holds still after each action (released objects settle) ...
SETTLE_S = 0.5
#: ... and up to this many more while an object still moves faster than
#: :data:`REST_SPEED` / :data:`REST_SPIN` (one that topples slowly from a knife edge is
#: measured where it falls, not on its way).
SETTLE_MAX_S = 3.0
#: Steps over which a released object's contacts are gathered before it is tilted.
_TILT_PROBE_STEPS = 10
#: An object slower than this (m/s) and turning slower than :data:`REST_SPIN` is at rest.
REST_SPEED = 2e-3
#: rad/s (about 1 degree per second).
REST_SPIN = 0.02
#: A waypoint where the joint-space direction turns by more than this (degrees) is a corner:
#: the reference comes to rest there (at the waypoint's planned time).
CORNER_DEG = 10.0


@dataclass(frozen=True)
class Sample:
    """The simulated state at ``time`` (s since the simulation began): ``tcp`` ``(4, 4)`` (the
    first arm's), ``tcps`` (arm name -> ``(4, 4)``, every arm's) and ``objects`` (name ->
    ``(4, 4)``) world poses; ``support``: name -> :class:`Support` of
    each object resting on something other than the robot (sampled at release key poses
    only; absent when it touches nothing else); ``speed``: name -> ``(m/s, rad/s)`` of each
    object's centre of mass and rotation."""

    time: float
    tcp: np.ndarray
    objects: dict[str, np.ndarray]
    support: dict[str, Support] = field(default_factory=dict)
    speed: dict[str, tuple[float, float]] = field(default_factory=dict)
    tcps: dict[str, np.ndarray] = field(default_factory=dict)


@dataclass(frozen=True)
class Support:
    """How an object rests, from its contacts with the table, obstacles and other objects:
    ``margin`` (m) from its centre of mass's vertical projection to the edge of the contacts'
    convex hull (positive inside, ``-inf`` when they span no area), ``com_height`` (m) of the
    centre of mass above the highest contact, ``edge`` ``(2,)`` the outward normal of the
    nearest hull edge (resting on an edge or a point: the horizontal direction from the centre
    of mass to it)."""

    margin: float
    com_height: float
    edge: np.ndarray

    @property
    def tip_deg(self) -> float:
        """Degrees the object must turn about the nearest edge to tip (``-inf`` without a
        hull)."""
        if not np.isfinite(self.margin):
            return -np.inf
        return float(np.degrees(np.arctan2(self.margin, max(self.com_height, 1e-9))))


@dataclass(frozen=True)
class ActionRun:
    """The samples of one action: at its start, at each waypoint (``waypoints[i]`` at
    ``times[i]``) and at its end after :data:`SETTLE_S`; ``duration`` is the plan's (s)."""

    index: int
    start: Sample
    waypoints: tuple[Sample, ...]
    end: Sample
    duration: float
    robot_penetration_mm: float = 0.0
    robot_contact: str = ""


def action_trajectories(plan: PlanFile, action: PlanAction) -> dict[str, PlanTrajectory]:
    """Arm name -> trajectory of ``action``: its ``arm_trajectories`` in a plan of several
    arms, else ``{robot name: trajectory}`` (empty without a trajectory)."""
    if action.arm_trajectories is not None:
        return dict(action.arm_trajectories)
    if action.trajectory is None:
        return {}
    return {plan.robot.name: action.trajectory}


def check_trajectories(plan: PlanFile, n_arm: int | Mapping[str, int]) -> None:
    """Raise :class:`InputError` unless every action has a timed trajectory the simulator can
    follow (times finite, starting at 0 or later and not decreasing, ``n_arm`` joints); a
    plan of several arms: one per arm (``n_arm``: arm name -> joints)."""
    if not plan.actions:
        raise InputError("actions: the plan has no actions")
    counts = n_arm if isinstance(n_arm, Mapping) else {plan.robot.name: n_arm}
    for i, a in enumerate(plan.actions):
        where = f"actions[{i}] ({a.name})"
        if plan.arms is not None and a.arm_trajectories is None and a.trajectory is not None:
            raise InputError(
                f"{where}: a plan of several arms needs arm_trajectories (one per arm), "
                "not one trajectory"
            )
        trajectories = action_trajectories(plan, a)
        if not trajectories:
            raise InputError(
                f"{where}: no trajectory (planned with --no-motion?); the simulator needs "
                "timed trajectories"
            )
        missing = [n for n in counts if n not in trajectories]
        if missing:
            raise InputError(f"{where}.arm_trajectories: no trajectory of arm {', '.join(missing)}")
        for name, t in trajectories.items():
            key = "trajectory" if a.arm_trajectories is None else f"arm_trajectories.{name}"
            if name not in counts:
                raise InputError(f"{where}.{key}: {name} is not an arm of the plan (arms)")
            joints = "robot.joint_names" if plan.arms is None else f"arms.{name}.joint_names"
            _check_trajectory(f"{where}.{key}", t, counts[name], joints)


def _check_trajectory(where: str, t: PlanTrajectory, n_arm: int, joints: str) -> None:
    if t.times is None:
        raise InputError(
            f"{where}.times: the plan has no times; the simulator needs a "
            "time-parameterised trajectory"
        )
    times = np.asarray(t.times, dtype=np.float64)
    if times[0] < 0 or np.any(np.diff(times) < 0):
        raise InputError(f"{where}.times: times must start at >= 0 and not decrease")
    if len(t.q[0]) != n_arm:
        raise InputError(
            f"{where}.q: {len(t.q[0])} joints per waypoint, the robot has {n_arm} ({joints})"
        )


def path_reference(
    times: np.ndarray, Q: np.ndarray
) -> Callable[[float], tuple[np.ndarray, np.ndarray]]:
    """The arm reference through the waypoints ``Q`` ``(n, n_arm)`` (rad) at ``times``
    ``(n,)`` (s): exactly the planned polyline in joint space, timed by a smooth progress.

    The progress ``s(t)`` (waypoint index, fractional between waypoints) is a piecewise cubic
    Hermite with ``s(times[i]) = i``: every waypoint is reached at its planned time and the
    path between waypoints is the straight joint line the planners checked. Its rate is zero
    at both ends and at every corner of the polyline (the joint-space direction turns by more
    than :data:`CORNER_DEG`, or a piece has no length), and otherwise the shape-preserving
    (PCHIP) mean of the neighbouring rates, so the hand never jumps in speed. Returns
    ``f(t) -> (q (n_arm,), qd (n_arm,))``; outside ``[times[0], times[-1]]`` the end values.
    """
    t = np.asarray(times, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    n = len(t)
    h = np.diff(t)
    steps = np.diff(Q, axis=0)
    lengths = np.linalg.norm(steps, axis=1)
    rate = np.where(h > 1e-9, 1.0 / np.where(h > 1e-9, h, 1.0), 0.0)  # waypoints per second
    m = np.zeros(n)
    cos_corner = np.cos(np.radians(CORNER_DEG))
    for k in range(1, n - 1):
        if h[k - 1] <= 1e-9 or h[k] <= 1e-9 or lengths[k - 1] < 1e-12 or lengths[k] < 1e-12:
            continue
        c = float(steps[k - 1] @ steps[k]) / (lengths[k - 1] * lengths[k])
        if c < cos_corner:
            continue
        w1, w2 = 2 * h[k] + h[k - 1], h[k] + 2 * h[k - 1]
        m[k] = (w1 + w2) / (w1 / rate[k - 1] + w2 / rate[k])

    def f(x: float) -> tuple[np.ndarray, np.ndarray]:
        if x <= t[0]:
            return Q[0].copy(), np.zeros(Q.shape[1])
        if x >= t[-1]:
            return Q[-1].copy(), np.zeros(Q.shape[1])
        i = min(int(np.searchsorted(t, x, side="right")) - 1, n - 2)
        hi = h[i]
        if hi <= 1e-9:
            return Q[i + 1].copy(), np.zeros(Q.shape[1])
        u = (x - t[i]) / hi
        # progress within piece i: Hermite from 0 to 1 with end slopes m[i], m[i+1] (1/s)
        frac = (
            (-2 * u**3 + 3 * u**2)
            + (u**3 - 2 * u**2 + u) * hi * m[i]
            + (u**3 - u**2) * hi * m[i + 1]
        )
        dfrac = (
            (-6 * u**2 + 6 * u) / hi + (3 * u**2 - 4 * u + 1) * m[i] + (3 * u**2 - 2 * u) * m[i + 1]
        )
        frac = min(max(frac, 0.0), 1.0)
        return Q[i] + frac * steps[i], steps[i] * dfrac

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


def _sample(sim: SimModel, data, support: bool = False) -> Sample:
    """The state now; the objects' supports only with ``support`` (2-D hulls of the
    contacts: they cost more than the rest, and the report reads them at releases only)."""
    return Sample(
        time=float(data.time),
        tcp=_pose(data, sim.tcp_body),
        # body poses of the same kinematics pass as the TCP (qpos is one step ahead)
        objects={n: _pose(data, b) for n, b in sim.object_bodies.items()},
        support=_supports(sim, data) if support else {},
        speed=_speeds(sim, data),
        tcps={arm.name: _pose(data, arm.tcp_body) for arm in sim.arms},
    )


def _speeds(sim: SimModel, data) -> dict[str, tuple[float, float]]:
    """Name -> ``(m/s, rad/s)`` of every object (its free joint's velocity)."""
    out = {}
    for name, body in sim.object_bodies.items():
        dof = int(sim.model.body_dofadr[body])
        v = data.qvel[dof : dof + 6]
        out[name] = (float(np.linalg.norm(v[:3])), float(np.linalg.norm(v[3:])))
    return out


def _contact_points(sim: SimModel, data, body: int) -> np.ndarray:
    """``(k, 3)`` world points where object ``body`` touches something but the robot."""
    ncon = data.ncon
    if not ncon:
        return np.zeros((0, 3))
    g1, g2 = data.contact.geom1[:ncon], data.contact.geom2[:ncon]
    b1, b2 = sim.model.geom_bodyid[g1], sim.model.geom_bodyid[g2]
    mine = ((b1 == body) & ~sim.robot_geom[g2] & (b2 != body)) | (
        (b2 == body) & ~sim.robot_geom[g1] & (b1 != body)
    )
    return data.contact.pos[:ncon][mine].copy()


def _supports(sim: SimModel, data) -> dict[str, Support]:
    """Name -> :class:`Support` of every object touching something but the robot."""
    out = {}
    for name, body in sim.object_bodies.items():
        points = _contact_points(sim, data, body)
        if len(points):
            out[name] = _support(points, data.xipos[body])
    return out


def _support(points: np.ndarray, com: np.ndarray) -> Support:
    """:class:`Support` of contact ``points`` ``(k, 3)`` under the centre of mass ``com``."""
    height = float(com[2] - points[:, 2].max())
    xy = np.unique(np.round(points[:, :2], 9), axis=0)
    if len(xy) >= 3:
        try:
            eq = ConvexHull(xy).equations  # inside: n . x + c <= 0, n unit
        except (QhullError, ValueError):  # collinear
            eq = None
        if eq is not None:
            d = eq[:, :2] @ com[:2] + eq[:, 2]
            i = int(np.argmax(d))
            return Support(float(-d[i]), height, eq[i, :2].copy())
    # an edge or a point: no polygon; the nearest edge is the contacts' line, or the point
    c = com[:2]
    if len(xy) >= 2:
        a, b = xy[0], xy[np.argmax(np.linalg.norm(xy - xy[0], axis=1))]
        u = (b - a) / np.linalg.norm(b - a)
        foot = a + u * float((c - a) @ u)
    else:
        foot = xy[0]
    d = foot - c
    norm = float(np.linalg.norm(d))
    if norm < 1e-9 and len(xy) >= 2:  # on the line: either side
        d, norm = np.array([-u[1], u[0]]), 1.0
    return Support(-np.inf, height, d / norm if norm >= 1e-9 else np.zeros(2))


def _place_objects(sim: SimModel, data, plan: PlanFile) -> None:
    mujoco = import_mujoco()
    for name, obj in plan.objects.items():
        T = np.asarray(obj.start_pose, dtype=np.float64)
        a = sim.object_qpos[name]
        data.qpos[a : a + 3] = T[:3, 3]
        q = np.zeros(4)
        mujoco.mju_mat2Quat(q, np.ascontiguousarray(T[:3, :3]).ravel())
        data.qpos[a + 3 : a + 7] = q


class _Drive:
    """The controller of one arm: sets its joints to the reference and moves its finger
    command towards a target at the finger speed limit, never leading fingers that an
    object stops by more than the squeeze needs."""

    def __init__(self, arm: SimArm, data, dt: float, width: float) -> None:
        self.arm, self.data = arm, data
        self.finger_cmd = width / 2
        self.lo, self.hi = arm.min_width / 2, arm.max_width / 2
        self.step_cmd = arm.finger_speed * dt
        self.squeeze = SQUEEZE_FACTOR * FINGER_FORCE_N / FINGER_KP

    def apply(self, q_ref: np.ndarray, qd_ref: np.ndarray, finger_target: float) -> None:
        arm, data = self.arm, self.data
        # the command never runs ahead of fingers that an object stops: no deeper than what
        # squeezes with the force limit, and an opening starts where the fingers are (a real
        # gripper's motor is where its fingers are, not where it was told to go)
        at = float(data.qpos[arm.finger_qpos].mean())
        if finger_target > self.finger_cmd:
            self.finger_cmd = max(self.finger_cmd, at)
        self.finger_cmd = max(self.finger_cmd, at - self.squeeze)
        self.finger_cmd += float(
            np.clip(finger_target - self.finger_cmd, -self.step_cmd, self.step_cmd)
        )
        # the arm follows its reference exactly (a position controller of unlimited
        # stiffness); the servos hold it there during the step
        data.qpos[arm.arm_qpos] = q_ref
        data.qvel[arm.arm_dof] = qd_ref
        data.ctrl[arm.arm_pos_act] = q_ref
        data.ctrl[arm.arm_vel_act] = qd_ref
        data.ctrl[arm.finger_act] = self.finger_cmd


def run_plan(
    sim: SimModel,
    plan: PlanFile,
    on_step: Callable[[object, int, float], None] | None = None,
    release_tilt: float = 0.0,
) -> list[ActionRun]:
    """Simulate every action of ``plan`` in order and return their samples.

    Args:
        sim: the model of ``plan`` (:func:`tamp.checks.simulate.model.build_model`).
        plan: the plan (one arm, or several: every arm follows its own trajectory).
        on_step: called after every step with ``(data, action index, action time s)``
            (recording; the action index is -1 during the pre-roll).
        release_tilt: rad/s; at every release key pose (jaws open, hand retreated) the
            released object is set turning at this rate towards the nearest edge of what it
            rests on (a small tilt, as a hand that lets go unevenly gives): a knife-edge
            release tips, one that holds falls back. 0: no tilt.

    Raises:
        InputError: an action without a timed trajectory (:func:`check_trajectories`).
    """
    mujoco = import_mujoco()
    check_trajectories(plan, {arm.name: len(arm.arm_qpos) for arm in sim.arms})
    model = sim.model
    data = mujoco.MjData(model)
    dt = float(model.opt.timestep)
    first = action_trajectories(plan, plan.actions[0])
    drives: list[_Drive] = []
    q0s: list[np.ndarray] = []
    for arm in sim.arms:
        traj = first[arm.name]
        q0 = np.asarray(traj.q[0], dtype=np.float64)
        w0 = float(traj.gripper_width[0])
        data.qpos[arm.arm_qpos] = q0
        data.qpos[arm.finger_qpos] = w0 / 2
        drives.append(_Drive(arm, data, dt, w0))
        q0s.append(q0)
    _place_objects(sim, data, plan)
    mujoco.mj_forward(model, data)

    def step(refs: list[tuple[np.ndarray, np.ndarray, float]]) -> None:
        for drive, (q_ref, qd_ref, finger_target) in zip(drives, refs, strict=True):
            drive.apply(q_ref, qd_ref, finger_target)
        mujoco.mj_step(model, data)

    still = [(q0, np.zeros_like(q0), d.finger_cmd) for q0, d in zip(q0s, drives, strict=True)]
    for k in range(int(round(PREROLL_S / dt))):
        step(still)
        if on_step is not None:
            on_step(data, -1, k * dt)

    runs: list[ActionRun] = []
    for index, action in enumerate(plan.actions):
        trajectories = action_trajectories(plan, action)
        arms = [trajectories[arm.name] for arm in sim.arms]
        runs.append(
            _run_action(sim, data, action, arms, index, step, dt, drives, on_step, release_tilt)
        )
    return runs


def _moving(sim: SimModel, data) -> bool:
    """Whether some object moves faster than :data:`REST_SPEED` or :data:`REST_SPIN`."""
    return any(v > REST_SPEED or w > REST_SPIN for v, w in _speeds(sim, data).values())


def _tilt(sim: SimModel, data, name: str, support: Support | None, rate: float) -> None:
    """Set object ``name`` turning at ``rate`` rad/s about its centre of mass, its top
    towards the nearest edge of its ``support`` (nothing without one)."""
    if support is None or not np.any(support.edge) or rate <= 0.0:
        return
    body = sim.object_bodies[name]
    dof = int(sim.model.body_dofadr[body])
    d = np.array([support.edge[0], support.edge[1], 0.0])
    omega = rate * np.cross([0.0, 0.0, 1.0], d)  # the top moves along d
    R = data.xmat[body].reshape(3, 3)
    arm = data.xipos[body] - data.xpos[body]  # origin to centre of mass
    data.qvel[dof : dof + 3] = -np.cross(omega, arm)  # the centre of mass stays
    data.qvel[dof + 3 : dof + 6] = R.T @ omega  # body frame


class _ArmReference:
    """One arm's references in an action: joints along :func:`path_reference`, the jaw
    target (squeezing between two holding waypoints, else the planned width interpolated in
    time) and the waypoints where it is at a release key pose."""

    def __init__(
        self, traj: PlanTrajectory, times: np.ndarray, lo: float, hi: float, kinds: Sequence[str]
    ) -> None:
        Q = np.asarray(traj.q, dtype=np.float64)
        widths = np.asarray(traj.gripper_width, dtype=np.float64)
        holding = np.asarray(traj.holding, dtype=bool)
        self.times = times
        self.halves = np.clip(widths / 2, lo, hi)
        self.lo = lo
        # squeeze between two holding waypoints (a jaw kept fully open grips nothing); else
        # the planned width, interpolated in time
        closed = holding & (widths / 2 < hi - 1e-9)
        self.squeezing = np.r_[closed[:-1] & closed[1:], closed[-1]]
        self.reference = path_reference(times, Q)
        self.target = float(self.halves[0])
        self.releases = {
            i for i, kp in enumerate(traj.keypose) if kp >= 0 and kinds[kp] == "release"
        }

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray, float]:
        """``(q, qd, finger target)`` at ``t`` s from the action's start."""
        times, n = self.times, len(self.times)
        i = int(np.searchsorted(times, t, side="right")) - 1
        i = min(max(i, 0), n - 1)
        q_ref, qd_ref = self.reference(t)
        if self.squeezing[i]:
            self.target = self.lo
        elif i + 1 < n and times[i + 1] > times[i]:
            u = min((t - times[i]) / (times[i + 1] - times[i]), 1.0)
            self.target = float(self.halves[i] + u * (self.halves[i + 1] - self.halves[i]))
        else:
            self.target = float(self.halves[i])
        return q_ref, qd_ref, self.target


def _run_action(
    sim: SimModel,
    data,
    action: PlanAction,
    trajectories: list[PlanTrajectory],
    index: int,
    step,
    dt: float,
    drives: list[_Drive],
    on_step,
    release_tilt: float = 0.0,
) -> ActionRun:
    """Simulate ``action``, every arm of ``sim.arms`` following its trajectory of
    ``trajectories`` (in the same order, one time base), then let it settle."""
    first = trajectories[0]
    assert first.times is not None
    times = np.asarray(first.times, dtype=np.float64)
    times = times - times[0]
    kinds = [k.kind for k in action.keyposes]
    refs = [
        _ArmReference(traj, times, drive.lo, drive.hi, kinds)
        for traj, drive in zip(trajectories, drives, strict=True)
    ]
    releases = set().union(*(r.releases for r in refs))
    start = _sample(sim, data)
    samples: list[Sample] = []
    worst: list = [0.0, ""]
    n = len(times)
    duration = float(times[-1])
    n_steps = int(np.ceil(duration / dt)) + int(round(SETTLE_S / dt))
    next_wp = 0
    body = sim.object_bodies[action.object]
    probe: list[np.ndarray] = []  # contacts gathered after a release, before the tilt
    probing = 0
    geom_arm = sim.geom_arm
    for k in range(n_steps + 1):
        t = k * dt
        while next_wp < n and times[next_wp] <= t + 1e-12:
            samples.append(_sample(sim, data, support=next_wp in releases))
            if next_wp in releases and release_tilt > 0:
                probe, probing = [], _TILT_PROBE_STEPS
            next_wp += 1
        if probing:  # MuJoCo's contacts flicker on an edge: those of a few steps, together
            probe.append(_contact_points(sim, data, body))
            probing -= 1
            if not probing:
                points = np.concatenate(probe)
                if len(points):
                    _tilt(sim, data, action.object, _support(points, data.xipos[body]),
                          release_tilt)  # fmt: skip
        if k == n_steps:
            break
        step([r.at(t) for r in refs])
        ncon = data.ncon
        if ncon:
            g1, g2 = data.contact.geom1[:ncon], data.contact.geom2[:ncon]
            a1, a2 = geom_arm[g1], geom_arm[g2]
            hit = (
                (sim.robot_geom[g1] & sim.world_geom[g2])
                | (sim.robot_geom[g2] & sim.world_geom[g1])
                | ((a1 >= 0) & (a2 >= 0) & (a1 != a2))  # one arm into another
            )
            if hit.any():
                dist = np.where(hit, data.contact.dist[:ncon], np.inf)
                c = int(np.argmin(dist))
                if -dist[c] * 1000.0 > worst[0]:
                    worst[0] = float(-dist[c] * 1000.0)
                    worst[1] = _contact_names(sim, int(g1[c]), int(g2[c]))
        if on_step is not None:
            on_step(data, index, t + dt)
    # settled? else on (the arms still) until the objects are at rest, or SETTLE_MAX_S
    ends = []
    for r in refs:
        q_end, _ = r.reference(duration)
        ends.append((q_end, np.zeros_like(q_end), r.target))
    extra, t = 0, n_steps * dt
    while extra * dt < SETTLE_MAX_S and _moving(sim, data):
        for _ in range(25):
            step(ends)
            extra += 1
            if on_step is not None:
                on_step(data, index, t + extra * dt)
    while len(samples) < n:  # waypoints at the very end
        samples.append(_sample(sim, data))
    return ActionRun(
        index=index,
        start=start,
        waypoints=tuple(samples),
        end=_sample(sim, data),
        duration=duration,
        robot_penetration_mm=worst[0],
        robot_contact=worst[1],
    )


def _contact_names(sim: SimModel, g1: int, g2: int) -> str:
    model = sim.model

    def name(g: int) -> str:
        body = model.body(int(model.geom_bodyid[g])).name
        return "table" if body == "world" else body.removeprefix("obstacle/")

    a, b = (g1, g2) if sim.robot_geom[g1] else (g2, g1)
    return f"{name(a)} vs {name(b)}"
