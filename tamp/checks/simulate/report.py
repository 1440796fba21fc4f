"""What a simulated plan achieved, per action, against thresholds documented here.

For each action (see :func:`evaluate`):

* **held**, per transfer (a run of waypoints with the same ``transfer`` index, from the grasp
  key pose to the place key pose): at the lift key pose (the first key pose after the grasp)
  the grasp (the TCP pose in the object frame: the grasp centre on the object and the hand's
  orientation) is within :data:`HELD_MAX_MM` / :data:`HELD_MAX_DEG` of
  the planned one (``inv(object_pose) @ tcp_pose`` of the grasp key pose). An object the hand
  did not pick up stays behind and is off by the lift height.
* **slip**: the largest change of that grasp from the lift key pose to the place key pose (every waypoint between); at most :data:`SLIP_MAX_MM` / :data:`SLIP_MAX_DEG`.
* **release**: the object's pose at the release key pose (jaws open, hand retreated) against
  the planned ``object_pose`` of that key pose; at most :data:`RELEASE_MAX_MM` /
  :data:`RELEASE_MAX_DEG`. Regrasp spots count too.
* **rest**: a released object must stay put: its largest pose change from the planned
  release pose at every waypoint until it is grasped again (the next transfer's first
  waypoint) or, after its last release, until the action has settled; at most
  :data:`RELEASE_MAX_MM` / :data:`RELEASE_MAX_DEG`. An object that topples slowly from a
  knife edge is off by little at the release key pose and by far here. The report states the
  release's support: the margin of the centre of mass inside the convex hull of the
  object's contacts (table, obstacles, other objects) at the release key pose, and the
  tipping angle ``atan(margin / height)``.
* **at rest**: every object has come to rest (:data:`~tamp.checks.simulate.control.REST_SPEED`,
  :data:`~tamp.checks.simulate.control.REST_SPIN`) within
  :data:`~tamp.checks.simulate.control.SETTLE_MAX_S` after the action's settling time.
* **final**: the object's pose at the end of the action, after
  :data:`~tamp.checks.simulate.control.SETTLE_S`, against its ``goal_pose`` (the last key pose's
  object pose when the plan gives no goal); at most :data:`FINAL_MAX_MM` / :data:`FINAL_MAX_DEG`.
* **robot contact**: the deepest penetration of any robot or gripper geom into the table or an
  obstacle during the action (the arm is not deflected by contacts); at most
  :data:`ROBOT_PENETRATION_MAX_MM`.
* **drift**: every other object's pose change from the start to the end of the action (pushed,
  slid or tipped); at most :data:`DRIFT_MAX_MM` / :data:`DRIFT_MAX_DEG`.

A plan of several arms is judged the same way, every transfer with the TCP of the arm that
holds the object in it (its ``arm_trajectories`` entry), and besides:

* **never dropped**: at every waypoint where some arm plans to hold the object, at least one of
  those arms holds it (its grasp within :data:`HELD_MAX_MM` / :data:`HELD_MAX_DEG` of that
  transfer's planned grasp): during a handover, both hands plan to hold it and one must.
* a transfer that ends in a **handover** (the next transfer begins, in another hand, before
  this one's release) has no rest on a support: its release error is the object's pose, in
  the receiving hand, at the giver's release key pose against the planned one.

The lines and the JSON name the arm of every transfer (``by left``).

A pose error is a pair: the distance between the origins (mm) and the angle of the relative
rotation (degrees).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from tamp.checks.simulate.control import (
    REST_SPEED,
    REST_SPIN,
    SETTLE_MAX_S,
    SETTLE_S,
    ActionRun,
    Support,
)
from tamp.formats import PlanAction, PlanFile, PlanTrajectory

__all__ = [
    "HELD_MAX_MM",
    "HELD_MAX_DEG",
    "SLIP_MAX_MM",
    "SLIP_MAX_DEG",
    "RELEASE_MAX_MM",
    "RELEASE_MAX_DEG",
    "FINAL_MAX_MM",
    "FINAL_MAX_DEG",
    "DRIFT_MAX_MM",
    "DRIFT_MAX_DEG",
    "ROBOT_PENETRATION_MAX_MM",
    "PoseError",
    "TransferResult",
    "ActionResult",
    "SimulationReport",
    "pose_error",
    "evaluate",
]

#: Object pose in the hand at the lift key pose vs the planned grasp: mm, degrees.
HELD_MAX_MM, HELD_MAX_DEG = 10.0, 10.0
#: Change of the object pose in the hand during a transfer: mm, degrees.
SLIP_MAX_MM, SLIP_MAX_DEG = 3.0, 3.0
#: Object pose at the release key pose vs planned: mm, degrees.
RELEASE_MAX_MM, RELEASE_MAX_DEG = 5.0, 5.0
#: Settled object pose at the end of its action vs its goal: mm, degrees.
FINAL_MAX_MM, FINAL_MAX_DEG = 5.0, 5.0
#: Pose change of any other object during an action: mm, degrees.
DRIFT_MAX_MM, DRIFT_MAX_DEG = 5.0, 5.0
#: Deepest penetration of the robot (gripper included) into the table or an obstacle, mm.
ROBOT_PENETRATION_MAX_MM = 2.0


@dataclass(frozen=True)
class PoseError:
    """The difference of two poses: ``mm`` between the origins, ``deg`` of the relative
    rotation."""

    mm: float
    deg: float

    def exceeds(self, mm: float, deg: float) -> bool:
        return self.mm > mm or self.deg > deg

    def __str__(self) -> str:
        return f"{self.mm:.1f} mm / {self.deg:.1f} deg"


def pose_error(A: np.ndarray, B: np.ndarray) -> PoseError:
    """The :class:`PoseError` between the ``(4, 4)`` poses ``A`` and ``B``."""
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    d = float(np.linalg.norm(A[:3, 3] - B[:3, 3])) * 1000.0
    c = (np.trace(A[:3, :3].T @ B[:3, :3]) - 1.0) / 2.0
    return PoseError(d, float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0)))))


def _worst(errors: list[PoseError]) -> PoseError:
    if not errors:
        return PoseError(0.0, 0.0)
    return PoseError(max(e.mm for e in errors), max(e.deg for e in errors))


@dataclass(frozen=True)
class TransferResult:
    """One grasp-to-place transfer of an action (``index`` counts from 0).

    ``grasp``: pose in the hand at the lift key pose vs planned; ``held``: within
    :data:`HELD_MAX_MM` / :data:`HELD_MAX_DEG`; ``slip``: largest change in the hand until the
    place key pose; ``release``: pose at the release key pose vs planned. Several arms:
    ``arm`` holds the object in this transfer, and ``handed_to`` takes it from that hand (a
    handover; ``None``: released on a support).
    """

    index: int
    grasp: PoseError
    held: bool
    slip: PoseError
    release: PoseError | None
    rest: PoseError | None = None
    support: Support | None = None
    arm: str | None = None
    handed_to: str | None = None

    @property
    def release_margin_mm(self) -> float | None:
        """The release's support margin, mm (``None`` without a release on a support)."""
        return None if self.support is None else 1000.0 * self.support.margin

    @property
    def release_tip_deg(self) -> float | None:
        """The release's tipping angle, degrees (``None`` without a release on a support)."""
        return None if self.support is None else self.support.tip_deg


@dataclass(frozen=True)
class ActionResult:
    """The outcome of one action: its transfers, the final pose error of its object, the
    largest drift of any other object (``drift_object`` names it) and the failure lines.
    Several arms: ``arms`` names them, ``dropped_s`` is when (s from the action's start) the
    object was first in none of the hands that planned to hold it (``None``: never)."""

    index: int
    name: str
    object: str
    transfers: tuple[TransferResult, ...]
    final: PoseError
    drift: PoseError
    drift_object: str | None
    duration_s: float
    failures: tuple[str, ...] = ()
    robot_penetration_mm: float = 0.0
    robot_contact: str = ""
    arms: tuple[str, ...] = ()
    dropped_s: float | None = None

    @property
    def ok(self) -> bool:
        return not self.failures

    @property
    def dropped(self) -> bool:
        """Several arms: whether the object was, at some waypoint, in none of the hands that
        planned to hold it."""
        return self.dropped_s is not None

    @property
    def slip(self) -> PoseError:
        """The largest slip over the transfers."""
        return _worst([t.slip for t in self.transfers])

    @property
    def release(self) -> PoseError:
        """The largest release error over the transfers."""
        return _worst([t.release for t in self.transfers if t.release is not None])

    @property
    def rest(self) -> PoseError:
        """The largest motion of the object after a release, over the transfers."""
        return _worst([t.rest for t in self.transfers if t.rest is not None])

    def to_json(self) -> dict:
        out = {
            "index": self.index,
            "name": self.name,
            "object": self.object,
            "ok": self.ok,
            "transfers": [
                {
                    "index": t.index,
                    "held": t.held,
                    "grasp_mm": t.grasp.mm,
                    "grasp_deg": t.grasp.deg,
                    "slip_mm": t.slip.mm,
                    "slip_deg": t.slip.deg,
                    "release_mm": None if t.release is None else t.release.mm,
                    "release_deg": None if t.release is None else t.release.deg,
                    "rest_mm": None if t.rest is None else t.rest.mm,
                    "rest_deg": None if t.rest is None else t.rest.deg,
                    "release_margin_mm": _finite(t.release_margin_mm),
                    "release_tip_deg": _finite(t.release_tip_deg),
                    **({"arm": t.arm, "handed_to": t.handed_to} if self.arms else {}),
                }
                for t in self.transfers
            ],
            "final_mm": self.final.mm,
            "final_deg": self.final.deg,
            "drift_mm": self.drift.mm,
            "drift_deg": self.drift.deg,
            "drift_object": self.drift_object,
            "duration_s": self.duration_s,
            "robot_penetration_mm": self.robot_penetration_mm,
            "robot_contact": self.robot_contact,
            "failures": list(self.failures),
        }
        if self.arms:
            out["arms"] = list(self.arms)
            out["dropped"] = self.dropped
            out["dropped_s"] = self.dropped_s
        return out


def _release_support(a: ActionResult) -> str:
    """`` (margin 5.0 mm, tips at 26.6 deg; rest 0.3 mm / 0.1 deg)`` of the action's least
    stable release, or nothing without one."""
    supports = [t.support for t in a.transfers if t.support is not None and t.rest is not None]
    if not supports:
        return ""
    support = min(supports, key=lambda s: s.margin)
    margin = "no support polygon" if not np.isfinite(support.margin) else (
        f"margin {1000 * support.margin:.1f} mm, tips at {support.tip_deg:.1f} deg"
    )  # fmt: skip
    return f" ({margin}; rest {a.rest})"


@dataclass(frozen=True)
class SimulationReport:
    """Every action's result, the plan's duration (s, the sum of the trajectories) and the
    wall-clock seconds the simulation took (model building included)."""

    actions: tuple[ActionResult, ...]
    plan_duration_s: float
    wall_s: float
    decomposition: dict[str, str] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return all(a.ok for a in self.actions)

    @property
    def failures(self) -> list[str]:
        return [f for a in self.actions for f in a.failures]

    def summary(self) -> str:
        """One line per action, then one per failure (or ``simulation: all N actions
        succeeded``)."""
        lines = []
        for a in self.actions:
            held = all(t.held for t in a.transfers)
            drift = f"{a.drift} ({a.drift_object})" if a.drift_object else str(a.drift)
            state = ("held" if held else "NOT HELD") if not a.arms else _hands(a)
            lines.append(
                f"action {a.index + 1} {a.name}: {a.object} "
                f"{state}, slip {a.slip}, release {a.release}"
                f"{_release_support(a)}, "
                f"final {a.final}, drift of others {drift}, "
                f"robot into world {a.robot_penetration_mm:.1f} mm"
            )
        bad = self.failures
        if bad:
            lines += [f"FAIL {f}" for f in bad]
        else:
            lines.append(
                f"simulation: all {len(self.actions)} action(s) succeeded "
                f"({self.plan_duration_s:.1f} s of plan in {self.wall_s:.1f} s)"
            )
        return "\n".join(lines)

    def to_json(self) -> dict:
        return {
            "ok": self.ok,
            "plan_duration_s": self.plan_duration_s,
            "wall_s": self.wall_s,
            "decomposition": dict(self.decomposition),
            "actions": [a.to_json() for a in self.actions],
        }


def _hands(a: ActionResult) -> str:
    """``held by left, handed over to right, never dropped`` (several arms): who held the
    object in each transfer, and whether it was dropped."""
    parts = []
    for t in a.transfers:
        parts.append(f"{'held' if t.held else 'NOT HELD'} by {t.arm}")
        if t.handed_to is not None:
            parts.append(f"handed over to {t.handed_to}")
    dropped = "never dropped" if a.dropped_s is None else f"DROPPED at {a.dropped_s:.2f} s"
    return ", ".join([*parts, dropped])


def _finite(x: float | None) -> float | None:
    """``x``, or ``None`` when it is missing or not finite (JSON has no infinity)."""
    return None if x is None or not np.isfinite(x) else float(x)


def _relative(T_tcp: np.ndarray, T_obj: np.ndarray) -> np.ndarray:
    """The TCP in the object frame: its origin is the grasp centre on the object, so a change
    measures how far the fingers moved on the object (not how far the object's origin, which
    may lie far from the fingers, swung)."""
    return np.linalg.solve(T_obj, T_tcp)


def _owners(plan: PlanFile, action: PlanAction) -> dict[int, tuple[str | None, PlanTrajectory]]:
    """Transfer index -> ``(arm, trajectory)`` holding the object in it: the arm that names
    it in its trajectory's ``transfer`` (``None`` in a plan of one arm)."""
    if action.arm_trajectories is None or plan.arms is None:
        traj = action.trajectory
        assert traj is not None, "only an action with a trajectory is simulated"
        return {int(c): (None, traj) for c in sorted(set(traj.transfer)) if c >= 0}
    out: dict[int, tuple[str | None, PlanTrajectory]] = {}
    for name, traj in action.arm_trajectories.items():
        for c in sorted(set(traj.transfer)):
            if c >= 0:
                out.setdefault(int(c), (name, traj))
    return dict(sorted(out.items()))


def _tcp(sample, arm: str | None) -> np.ndarray:
    """The TCP pose of ``arm`` in ``sample`` (the robot's in a plan of one arm)."""
    return sample.tcp if arm is None else sample.tcps[arm]


def _evaluate_action(plan: PlanFile, action: PlanAction, run: ActionRun) -> ActionResult:
    """The :class:`ActionResult` of ``action`` from its simulated samples ``run``: each
    transfer, the object's final pose against its goal, the robot's penetration, and whether
    the other objects come to rest where they were (several arms: and whether the object was
    dropped)."""
    name = action.object
    where = f"action {run.index + 1} {action.name}: {name}"
    owners = _owners(plan, action)
    failures: list[str] = []
    transfers: list[TransferResult] = []
    ids = list(owners)
    planned: dict[int, np.ndarray] = {}
    for c in ids:
        result, planned[c] = _evaluate_transfer(action, run, c, owners)
        regrasped = any(d > c for d in ids)
        failures += _transfer_failures(where, result, regrasped)
        transfers.append(result)
    dropped_s = None
    if plan.arms is not None and action.arm_trajectories is not None:
        drop = _first_drop(action, run, planned)
        if drop is not None:
            dropped_s, line = drop
            failures.append(f"{where}: {line}")
    goal = plan.objects[name].goal_pose
    goal_T = np.asarray(goal if goal is not None else action.keyposes[-1].object_pose)
    final = pose_error(run.end.objects[name], goal_T)
    if final.exceeds(FINAL_MAX_MM, FINAL_MAX_DEG):
        failures.append(
            f"{where}: final pose {final} off the goal after settling "
            f"(limit {FINAL_MAX_MM:g} mm / {FINAL_MAX_DEG:g} deg)"
        )
    failures += _robot_and_rest_failures(action, run)
    drift, drift_object, drift_failures = _drift(action, run)
    failures += drift_failures
    return ActionResult(
        index=run.index,
        name=action.name,
        object=name,
        transfers=tuple(transfers),
        final=final,
        drift=drift,
        drift_object=drift_object,
        duration_s=run.duration,
        failures=tuple(failures),
        robot_penetration_mm=run.robot_penetration_mm,
        robot_contact=run.robot_contact,
        arms=tuple(plan.arms) if plan.arms is not None else (),
        dropped_s=dropped_s,
    )


def _first_drop(
    action: PlanAction, run: ActionRun, planned: dict[int, np.ndarray]
) -> tuple[float, str] | None:
    """The first waypoint where some arms plan to hold the object and none of them holds it
    (its grasp off that transfer's ``planned`` one beyond :data:`HELD_MAX_MM` /
    :data:`HELD_MAX_DEG`): ``(seconds from the action's start, failure line)``, or ``None``."""
    assert action.arm_trajectories is not None
    name = action.object
    for i, sample in enumerate(run.waypoints):
        holders = [
            (arm, int(traj.transfer[i]))
            for arm, traj in action.arm_trajectories.items()
            if traj.holding[i] and traj.transfer[i] >= 0 and int(traj.transfer[i]) in planned
        ]
        if not holders:
            continue
        errors = [
            (arm, pose_error(_relative(_tcp(sample, arm), sample.objects[name]), planned[c]))
            for arm, c in holders
        ]
        if all(e.exceeds(HELD_MAX_MM, HELD_MAX_DEG) for _, e in errors):
            t = sample.time - run.start.time
            off = ", ".join(f"{e} off {arm}'s planned grasp" for arm, e in errors)
            return t, (
                f"dropped at {t:.2f} s (waypoint {i}): in none of the hands that plan to hold "
                f"it ({off}; limit {HELD_MAX_MM:g} mm / {HELD_MAX_DEG:g} deg)"
            )
    return None


def _evaluate_transfer(
    action: PlanAction,
    run: ActionRun,
    c: int,
    owners: dict[int, tuple[str | None, PlanTrajectory]],
) -> tuple[TransferResult, np.ndarray]:
    """Transfer ``c`` of ``action`` (``owners``: every transfer of it, and its arm and
    trajectory): the grasp at the lift key pose against the planned one, the slip in the hand
    after it, and at the release (the first key pose of the arm after the transfer,
    preferring a ``release`` one) the pose against the planned one and how far the object
    moves until it is grasped again or has settled (not after a handover: another hand has
    it). Returns the result and the planned grasp (the TCP in the object frame,
    ``(4, 4)``)."""
    arm, traj = owners[c]
    name = action.object
    kinds = [k.kind for k in action.keyposes]
    wp_kp = list(traj.keypose)
    transfer = np.asarray(traj.transfer, dtype=int)
    wps = np.flatnonzero(transfer == c)
    first, last = int(wps[0]), int(wps[-1])
    kp_g = action.keyposes[wp_kp[first]] if wp_kp[first] >= 0 else None
    if kp_g is None:  # the transfer does not start at a key pose: use the state there
        planned = _relative(_tcp(run.waypoints[first], arm), run.waypoints[first].objects[name])
    else:
        planned = _relative(np.asarray(kp_g.tcp_pose), np.asarray(kp_g.object_pose))
    later = [i for i in wps[1:] if wp_kp[i] >= 0]
    lift = int(later[0]) if later else last
    at_lift = _relative(_tcp(run.waypoints[lift], arm), run.waypoints[lift].objects[name])
    grasp = pose_error(at_lift, planned)
    held = not grasp.exceeds(HELD_MAX_MM, HELD_MAX_DEG)
    slip = _worst(
        [
            pose_error(
                _relative(_tcp(run.waypoints[i], arm), run.waypoints[i].objects[name]), at_lift
            )
            for i in wps
            if i >= lift
        ]
    )
    # the release key pose: the first key pose after the transfer, preferring 'release'
    after = [i for i in range(last + 1, len(wp_kp)) if wp_kp[i] >= 0]
    rel_wp = next((i for i in after if kinds[wp_kp[i]] == "release"), None)
    if rel_wp is None and after:
        rel_wp = after[0]
    # where each later transfer takes the object (first waypoint, in its arm's trajectory)
    regrasp = [
        int(np.flatnonzero(np.asarray(t.transfer, dtype=int) == d)[0])
        for d, (_, t) in owners.items()
        if d > c
    ]
    handed_to = None
    nxt = next((d for d in owners if d > c), None)
    if nxt is not None and regrasp[0] <= last and owners[nxt][0] != arm:
        handed_to = owners[nxt][0]  # another hand takes it before this one lets go
    release = rest = support = None
    if rel_wp is not None:
        planned_obj = np.asarray(action.keyposes[wp_kp[rel_wp]].object_pose)
        release = pose_error(run.waypoints[rel_wp].objects[name], planned_obj)
        if handed_to is None:
            support = run.waypoints[rel_wp].support.get(name)
            # until the next transfer takes it, else to the settled end of the action
            until = regrasp[0] if regrasp else len(run.waypoints)
            states = [run.waypoints[i].objects[name] for i in range(rel_wp, until)]
            if not regrasp:
                states.append(run.end.objects[name])
            rest = _worst([pose_error(T, planned_obj) for T in states])
    result = TransferResult(c, grasp, held, slip, release, rest, support, arm, handed_to)
    return result, planned


def _transfer_failures(where: str, t: TransferResult, regrasped: bool) -> list[str]:
    """The failure lines of transfer ``t`` (``regrasped``: a later transfer takes the object
    again after its release)."""
    failures: list[str] = []
    n = t.index + 1
    by = "" if t.arm is None else f" (by {t.arm})"
    if not t.held:
        failures.append(
            f"{where}: not held in transfer {n}{by}: the object is {t.grasp} off the planned "
            f"grasp at the lift key pose (limit {HELD_MAX_MM:g} mm / {HELD_MAX_DEG:g} deg)"
        )
    elif t.slip.exceeds(SLIP_MAX_MM, SLIP_MAX_DEG):
        failures.append(
            f"{where}: slip in the hand {t.slip} in transfer {n}{by} "
            f"(limit {SLIP_MAX_MM:g} mm / {SLIP_MAX_DEG:g} deg)"
        )
    if t.held and t.release is not None and t.release.exceeds(RELEASE_MAX_MM, RELEASE_MAX_DEG):
        failures.append(
            f"{where}: at release {n} the object is {t.release} off the planned pose "
            f"(limit {RELEASE_MAX_MM:g} mm / {RELEASE_MAX_DEG:g} deg)"
        )
    elif t.held and t.rest is not None and t.rest.exceeds(RELEASE_MAX_MM, RELEASE_MAX_DEG):
        support = t.support
        if support is None:
            on = "no contact recorded at the release key pose"
        elif not np.isfinite(support.margin):
            on = "no support polygon: it rested on an edge or a point"
        else:
            on = (
                f"a support margin of {1000 * support.margin:.1f} mm, tipping angle "
                f"{support.tip_deg:.1f} deg"
            )
        failures.append(
            f"{where}: after release {n} the object does not stay put: it moves {t.rest} "
            f"off the planned pose before it is "
            f"{'grasped again' if regrasped else 'settled'} (limit {RELEASE_MAX_MM:g} mm / "
            f"{RELEASE_MAX_DEG:g} deg; released with {on})"
        )
    return failures


def _robot_and_rest_failures(action: PlanAction, run: ActionRun) -> list[str]:
    """Failure lines of the robot driving into the world and of objects still moving at the
    end of the action."""
    failures: list[str] = []
    if run.robot_penetration_mm > ROBOT_PENETRATION_MAX_MM:
        failures.append(
            f"action {run.index + 1} {action.name}: the robot drives {run.robot_penetration_mm:.1f}"
            f" mm into the {run.robot_contact} (limit {ROBOT_PENETRATION_MAX_MM:g} mm)"
        )
    for other, (v, w) in run.end.speed.items():
        if v > REST_SPEED or w > REST_SPIN:
            failures.append(
                f"action {run.index + 1} {action.name}: {other} still moves at the end "
                f"({1000 * v:.0f} mm/s, {np.degrees(w):.0f} deg/s after "
                f"{SETTLE_S + SETTLE_MAX_S:g} s of settling)"
            )
    return failures


def _drift(action: PlanAction, run: ActionRun) -> tuple[PoseError, str | None, list[str]]:
    """The largest drift of an object the action does not move, that object, and a failure
    line for every such object that drifts beyond :data:`DRIFT_MAX_MM` / :data:`DRIFT_MAX_DEG`."""
    failures: list[str] = []
    drift, drift_object = PoseError(0.0, 0.0), None
    for other, T_end in run.end.objects.items():
        if other == action.object:
            continue
        e = pose_error(T_end, run.start.objects[other])
        if e.exceeds(DRIFT_MAX_MM, DRIFT_MAX_DEG):
            failures.append(
                f"action {run.index + 1} {action.name}: {other} (not moved by the action) "
                f"drifted {e} (limit {DRIFT_MAX_MM:g} mm / {DRIFT_MAX_DEG:g} deg)"
            )
        if drift_object is None or (e.mm, e.deg) > (drift.mm, drift.deg):
            drift, drift_object = e, other
    return drift, drift_object, failures


def evaluate(plan: PlanFile, runs: list[ActionRun]) -> list[ActionResult]:
    """The :class:`ActionResult` of every action of ``plan`` from its simulated samples."""
    return [_evaluate_action(plan, plan.actions[r.index], r) for r in runs]
