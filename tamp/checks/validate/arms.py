"""Validation of plans of several arms (a plan with ``arms``): every arm rebuilt from its own
block, its key poses and trajectory checked as a single arm's are, with every other arm where
it is at that moment, and the object handed from hand to hand.

Every arm is a :class:`~tamp.checks.validate.robot.ReplayRobot` (its URDF, base pose, gripper
and disabled pairs) in a :class:`~tamp.checks.validate.scene.ReplayScene` of its own (the
table, the obstacles and the objects); the scenes share the objects' poses. At every checked
state each arm stands at its configuration of the moment (at its ``home``, jaws open, before
its first key pose; still while the others move):

* each arm against the world, the resting objects and itself (the single-arm rules of
  :mod:`tamp.checks.validate`: kinds ``collision``, ``self-collision``);
* ``arm-collision``: every link (and gripper part) of one arm against every one of another,
  hands included;
* the object: held by one or more hands it moves with them (its pose in each hand fixed when
  that hand closes); every arm that does not hold it sees it as an obstacle at its pose of the
  moment, except that arm's hand within :data:`~tamp.checks.validate.tolerances.CONTACT_WINDOW`
  of its ``grasp``, ``place`` or ``handover`` key poses (the pads close on and open off it
  there); held, it must not touch the world, the other objects, nor any arm outside the hands
  that hold it (``object-collision``);
* ``handover``: two hands that hold the object at once must hold it at the same pose (within
  the pose tolerances), a hand closing on the object another holds must close at its grasp
  there, a ``handover`` key pose that takes the object needs another hand that holds it, and
  a hand that lets go at a handover needs another that still holds it;
* the object never floats: it moves only with a hand that holds it (``object-teleport``,
  checked between key poses too), and when the last hand lets go it must rest stably where it
  is (``object-collision``, ``unstable-release``, as for one arm).

Key poses (``keyposes[k].arm``) are checked with their arm's robot: FK of ``q`` at
``tcp_pose``, the held object at ``tcp_pose @ grasp`` (the grasp of the transfer, the holding
run of that arm the key pose is in; ``grasps[t].arm`` names it), the jaw at the grasp width.
Without ``arm_trajectories`` only the key-pose states are checked (``motion_checked=False``;
the motion between far key poses of several arms is the motion planner's, and a straight
joint-space move there means nothing); with them, every arm's waypoints on the one time base: joint and jaw limits, speeds (``arm-speed``, ``finger-speed``) per arm, the key
poses at their waypoints with the other arms where their last key poses left them, and the
dense replay at ``resolution`` (the finest step any arm needs in each interval). Every
violation about an arm names it (:attr:`~tamp.checks.validate.report.Violation.arm`).

Not checked: the ``transfer`` entries of the per-arm trajectories (the transfers are derived
from the holding flags), and an object held across the end of one action into the next.
"""

from __future__ import annotations

from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

from tamp.checks.validate.action_checks import ActionChecks
from tamp.checks.validate.arm_plan import (
    ArmKeys,
    ArmState,
    ArmWaypoints,
    arm_coarse_waypoints,
    arm_trajectory_waypoints,
    dense_arm_states,
    parse_arm_keyposes,
)
from tamp.checks.validate.geometry import invert, pose_error
from tamp.checks.validate.grasp import grasp_contact_problem
from tamp.checks.validate.report import ArmCollector, Collector, PlanFormatError
from tamp.checks.validate.robot import ReplayRobot
from tamp.checks.validate.scene import ReplayScene
from tamp.checks.validate.stability import release_problem
from tamp.checks.validate.timing import check_speeds, check_times
from tamp.checks.validate.tolerances import (
    CONTACT_WINDOW,
    Q_MATCH_TOL,
    RESTING_DEPTH,
    SUPPORT_TOL,
    WIDTH_CONSTANT_TOL,
)
from tamp.formats import PlanAction, PlanHeader, PlanRobot

__all__ = ["CONTACT_KINDS", "ArmActionChecks", "load_arms"]

#: Key-pose kinds near which a hand may touch the object it does not hold.
CONTACT_KINDS = ("grasp", "place", "handover")


def load_arms(
    header: PlanHeader, robot: ReplayRobot | None, base_dir: str | Path | None
) -> dict[str, ReplayRobot]:
    """The replay robot of every arm of ``header.arms`` (arms of the same robot block share
    one; ``robot`` is used where it matches).

    Raises:
        PlanFormatError: fewer than two arms, ``robot`` not the first arm, an arm without
            ``home``, or an arm block the robot loader refuses (naming ``arms.NAME``).
    """
    arms = header.arms or {}
    if len(arms) < 2:
        raise PlanFormatError("arms: a plan of several arms names at least two")
    first = next(iter(arms))
    if header.robot.model_dump() != arms[first].model_dump():
        raise PlanFormatError(f"robot: a plan of several arms gives its first arm ({first}) there")
    built: list[ReplayRobot] = [robot] if robot is not None else []
    out: dict[str, ReplayRobot] = {}
    for name, spec in arms.items():
        if spec.home is None:
            raise PlanFormatError(f"arms.{name}.home: a plan of several arms gives every home")
        found = next((r for r in built if r.matches(spec, base_dir)), None)
        if found is None:
            try:
                found = ReplayRobot(spec, base_dir)
            except PlanFormatError as exc:
                raise PlanFormatError(f"arms.{name}: {exc}") from None
            built.append(found)
        if len(spec.home) != found.n_arm:
            raise PlanFormatError(
                f"arms.{name}.home: expected {found.n_arm} joint values, got {len(spec.home)}"
            )
        out[name] = found
    return out


class _ArmPairs:
    """Arm against arm: bounding spheres of every robot geometry, then coal on the pairs whose
    spheres meet."""

    def __init__(self, scenes: dict[str, ReplayScene]) -> None:
        self.scenes = scenes
        self.local: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for arm, sc in scenes.items():
            centers, radii = [], []
            for g in range(sc.n_robot):
                geo = sc.gm.geometryObjects[g].geometry
                geo.computeLocalAABB()
                centers.append(np.asarray(geo.aabb_center, dtype=np.float64))
                radii.append(float(geo.aabb_radius))
            self.local[arm] = (np.array(centers), np.array(radii))
        self.req = coal.CollisionRequest()
        names = list(scenes)
        self.pairs = [(a, b) for i, a in enumerate(names) for b in names[i + 1 :]]

    def placements(self, arm: str) -> np.ndarray:
        """``(g, 4, 4)`` world poses of ``arm``'s robot geometries (placements updated)."""
        sc = self.scenes[arm]
        M = np.array([sc.gd.oMg[g].homogeneous for g in range(sc.n_robot)])
        return np.einsum("ij,gjk->gik", sc.T_world_base, M)

    def hits(self, poses: dict[str, np.ndarray]) -> list[tuple[str, int, str, int]]:
        """``(arm a, geometry, arm b, geometry)`` of every pair of arms' geometries that
        touch, the arms at ``poses`` (:meth:`placements`)."""
        out = []
        for a, b in self.pairs:
            Pa, Pb = poses[a], poses[b]
            ca, ra = self.local[a]
            cb, rb = self.local[b]
            Ca = np.einsum("gij,gj->gi", Pa[:, :3, :3], ca) + Pa[:, :3, 3]
            Cb = np.einsum("gij,gj->gi", Pb[:, :3, :3], cb) + Pb[:, :3, 3]
            d = np.linalg.norm(Ca[:, None] - Cb[None], axis=-1)
            ga, gb = self.scenes[a].gm.geometryObjects, self.scenes[b].gm.geometryObjects
            for i, j in zip(*np.nonzero(d <= ra[:, None] + rb[None]), strict=True):
                res = coal.CollisionResult()
                Ta, Tb = Pa[i], Pb[j]
                if coal.collide(
                    ga[int(i)].geometry,
                    coal.Transform3s(np.ascontiguousarray(Ta[:3, :3]), Ta[:3, 3].copy()),
                    gb[int(j)].geometry,
                    coal.Transform3s(np.ascontiguousarray(Tb[:3, :3]), Tb[:3, 3].copy()),
                    self.req,
                    res,
                ):
                    out.append((a, int(i), b, int(j)))
        return out


class ArmActionChecks(ActionChecks):
    """The checks of the actions of a plan of several arms, one after the other (the same
    interface as the single-arm checks of :mod:`tamp.checks.validate.validator`): the action
    names, the actions without trajectories (``coarse``), the objects an action moves, those
    whose pose is unknown after an unreadable action, the states checked (``n_states``, and
    per arm the states in which it moves, ``moving``), and where every arm stands."""

    def __init__(
        self,
        header: PlanHeader,
        robots: dict[str, ReplayRobot],
        resolution: float,
        pos_tol: float,
        rot_tol: float,
    ) -> None:
        arms = header.arms or {}
        self.order = tuple(robots)
        self.robots = robots
        self.specs: dict[str, PlanRobot] = dict(arms)
        self.scenes = {
            arm: ReplayScene(
                robots[arm],
                np.array(arms[arm].base_pose, dtype=np.float64),
                header.world,
                header.objects,
            )
            for arm in self.order
        }
        self.scene = self.scenes[self.order[0]]
        self.resolution = resolution
        self.pos_tol = pos_tol
        self.rot_tol = rot_tol
        self.state = {
            arm: ArmState(
                np.array(arms[arm].home, dtype=np.float64), float(robots[arm].width_limits[1])
            )
            for arm in self.order
        }
        self.pairs = _ArmPairs(self.scenes)
        super().__init__()
        self.n_states = 0
        self.moving = dict.fromkeys(self.order, 0)

    def _far(self, e: tuple[float, float]) -> bool:
        return e[0] > self.pos_tol or e[1] > self.rot_tol

    def set_rest(self, name: str, T_world: np.ndarray) -> None:
        """Object ``name`` at rest at ``T_world`` in every arm's scene."""
        for sc in self.scenes.values():
            sc.set_rest(name, T_world)

    # --- one action ---------------------------------------------------------------------------
    def _replay(self, c: Collector, a: int, action: PlanAction, name: str) -> None:
        where = f"actions[{a}]."
        obj = action.object
        if obj not in self.scene.objects:
            raise PlanFormatError(
                f"{where}object: {obj!r} is not among the plan's objects "
                f"({', '.join(self.scene.objects) or 'none'})"
            )
        if action.trajectory is not None:
            raise PlanFormatError(
                f"{where}trajectory: a plan of several arms gives arm_trajectories"
            )
        self.moved.add(obj)
        ak = parse_arm_keyposes(action, self.robots, where)
        if action.arm_trajectories is None:
            self.coarse.append(a)
            wp = arm_coarse_waypoints(ak, self.state, self.order)
        else:
            wp = arm_trajectory_waypoints(action.arm_trajectories, ak, self.robots, where)
        self.check_keyposes(c, ak, obj)
        self.check_waypoints(c, wp, ak)
        self.replay(c, wp, ak, obj, f"action {a} ({name})", action.arm_trajectories is not None)
        for arm, w in wp.per_arm.items():
            self.state[arm] = ArmState(w.Q[-1].copy(), float(w.W[-1]))

    # --- key poses ----------------------------------------------------------------------------
    def _tcp(self, arm: str, q: np.ndarray, width: float) -> np.ndarray:
        sc = self.scenes[arm]
        return sc.tcp_pose(sc.robot.full_configurations(q[None], np.array([width]))[0])

    def check_keyposes(self, c: Collector, ak: ArmKeys, obj: str) -> None:
        """FK vs ``tcp_pose`` with each key pose's arm, the held object vs the grasp, widths,
        and the object's continuity from key pose to key pose (module doc)."""
        T_cur = self.scene.T_rest[obj]
        e = pose_error(ak.keys[0].T_object, T_cur)
        if self._far(e):
            c.add(
                "start",
                0,
                "start",
                f"{obj}: first key pose has the object {1000 * e[0]:.1f} mm / {e[1]:.3f} rad "
                "from its current pose",
                ak.arm[0],
            )
        holding = dict.fromkeys(self.order, False)
        last_tcp = {arm: self._tcp(arm, s.q, s.width) for arm, s in self.state.items()}
        last_kind = dict.fromkeys(self.order, "home")
        for k, kp in enumerate(ak.keys):
            arm = ak.arm[k]
            seg = ak.label(k)
            e = pose_error(self._tcp(arm, kp.q, kp.width), kp.T_tcp)
            if self._far(e):
                c.add(
                    seg,
                    k,
                    "keypose",
                    f"tcp_pose is {1000 * e[0]:.1f} mm / {e[1]:.3f} rad from FK(q) of {arm}",
                    arm,
                )
            t = int(ak.transfer[k])
            if kp.holding:
                T_ot, w = ak.grasps[t]
                e = pose_error(kp.T_tcp @ invert(T_ot), kp.T_object)
                if self._far(e):
                    c.add(
                        seg,
                        k,
                        "keypose",
                        f"object_pose is {1000 * e[0]:.1f} mm / {e[1]:.3f} rad from {arm}'s "
                        f"tcp_pose @ grasp {t}",
                        arm,
                    )
                if abs(kp.width - w) > WIDTH_CONSTANT_TOL:
                    c.add(
                        seg,
                        k,
                        "grasp-width",
                        f"{arm}'s gripper_width {1000 * kp.width:.1f} mm differs from grasp "
                        f"{t}'s width {1000 * w:.1f} mm",
                        arm,
                    )
            was = holding[arm]
            others = [b for b in self.order if b != arm and holding[b]]
            if was and kp.holding:
                e = pose_error(invert(last_tcp[arm]) @ T_cur, invert(kp.T_tcp) @ kp.T_object)
                if self._far(e):
                    c.add(
                        seg,
                        k,
                        "object-teleport",
                        f"{obj} moves in {arm}'s hand: {1000 * e[0]:.1f} mm / {e[1]:.3f} rad",
                        arm,
                    )
                e = pose_error(kp.T_object, T_cur)
                for b in others:
                    if self._far(e):
                        c.add(
                            seg,
                            k,
                            "handover",
                            f"{obj} moves {1000 * e[0]:.1f} mm / {e[1]:.3f} rad with {arm}'s "
                            f"hand while {b} holds it too",
                            arm,
                        )
            else:
                e = pose_error(kp.T_object, T_cur)
                if self._far(e):
                    who = f"held by {', '.join(others)}" if others else "no hand holds it"
                    c.add(
                        seg,
                        k,
                        "object-teleport",
                        f"{obj} moves {1000 * e[0]:.1f} mm / {e[1]:.3f} rad at a key pose of "
                        f"{arm}, which does not hold it before ({who})",
                        arm,
                    )
                if kp.holding and others:  # a hand closes on the object another one holds
                    e = pose_error(kp.T_tcp @ invert(ak.grasps[t][0]), T_cur)
                    if self._far(e):
                        c.add(
                            seg,
                            k,
                            "handover",
                            f"{arm}'s grasp {t} takes {obj} {1000 * e[0]:.1f} mm / "
                            f"{e[1]:.3f} rad from where {', '.join(others)} holds it",
                            arm,
                        )
                elif kp.holding and kp.kind == "handover":
                    c.add(
                        seg,
                        k,
                        "handover",
                        f"{arm} takes {obj} at a handover, but no other hand holds it",
                        arm,
                    )
            if was and not kp.holding and not others and last_kind[arm] == "handover":
                c.add(
                    seg,
                    k,
                    "handover",
                    f"{arm} lets go of {obj} at a handover, but no other hand holds it",
                    arm,
                )
            T_cur = kp.T_object
            holding[arm] = kp.holding
            last_tcp[arm] = kp.T_tcp
            last_kind[arm] = kp.kind

    # --- waypoints ----------------------------------------------------------------------------
    def check_waypoints(self, c: Collector, wp: ArmWaypoints, ak: ArmKeys) -> None:
        """Per arm: its key poses at their waypoints (holding as they say), the other arms
        where their last key poses left them there, the start where the previous action (or
        home) left it, joint and jaw limits, constant grasp widths, times and speeds."""
        latest = {arm: self.state[arm].q for arm in self.order}
        reported: set[str] = set()
        for k, kp in enumerate(ak.keys):
            arm = ak.arm[k]
            w = wp.per_arm[arm]
            i = int(wp.kp_waypoint[k])
            seg = ak.label(k)
            dq = float(np.max(np.abs(w.Q[i] - kp.q)))
            if dq > Q_MATCH_TOL:
                c.add(seg, i, "keypose", f"{arm}'s waypoint {i} is {dq:.2e} rad from the key pose's q", arm)  # fmt: skip
            if bool(w.H[i]) != kp.holding:
                c.add(
                    seg,
                    i,
                    "keypose",
                    f"{arm}'s waypoint {i} holding={bool(w.H[i])} but the key pose says "
                    f"{kp.holding}",
                    arm,
                )
            latest[arm] = kp.q
            for b in self.order:
                if b == arm or b in reported:
                    continue
                dq = float(np.max(np.abs(wp.per_arm[b].Q[i] - latest[b])))
                if dq > Q_MATCH_TOL:
                    reported.add(b)
                    c.add(
                        seg,
                        i,
                        "keypose",
                        f"at key pose {k} (waypoint {i}) {b} is {dq:.2e} rad from where its "
                        "last key pose left it",
                        b,
                    )
        for arm in self.order:
            w = wp.per_arm[arm]
            robot = self.robots[arm]
            dq = float(np.max(np.abs(w.Q[0] - self.state[arm].q)))
            if dq > Q_MATCH_TOL:
                c.add(
                    "start",
                    0,
                    "start",
                    f"{arm} starts {dq:.3g} rad away from where it stands (its home, or where "
                    "the previous action left it)",
                    arm,
                )
            lo, hi = robot.q_lower - 1e-9, robot.q_upper + 1e-9
            for r, j in zip(*np.nonzero((w.Q < lo) | (w.Q > hi)), strict=True):
                c.hit(
                    wp.label(r),
                    "joint-limit",
                    f"{arm}: {robot.joint_names[j]} = {w.Q[r, j]:.4f} outside "
                    f"[{robot.q_lower[j]:.4f}, {robot.q_upper[j]:.4f}]",
                    int(r),
                    int(r),
                    0.0,
                    arm,
                )
            wlo, whi = robot.width_limits
            for r in np.flatnonzero((w.W < wlo - 1e-6) | (w.W > whi + 1e-6)):
                c.hit(
                    wp.label(r),
                    "joint-limit",
                    f"{arm}: jaw width {1000 * w.W[r]:.1f} mm outside "
                    f"[{1000 * wlo:.1f}, {1000 * whi:.1f}] mm",
                    int(r),
                    int(r),
                    0.0,
                    arm,
                )
            for r in np.flatnonzero(w.H):
                g = ak.grasps[int(w.transfer[r])][1]
                if abs(w.W[r] - g) > WIDTH_CONSTANT_TOL:
                    c.hit(
                        wp.label(r),
                        "grasp-width",
                        f"{arm}: jaw width {1000 * w.W[r]:.1f} mm while holding with grasp "
                        f"width {1000 * g:.1f} mm",
                        int(r),
                        int(r),
                        0.0,
                        arm,
                    )
        first = wp.per_arm[self.order[0]]
        if check_times(c, first):
            for arm in self.order:
                check_speeds(ArmCollector(c, arm), wp.per_arm[arm], self.robots[arm])

    # --- dense replay -------------------------------------------------------------------------
    def _windows(self, wp: ArmWaypoints, ak: ArmKeys):
        """Per arm: waypoint interval -> its grasp / place / handover key poses near it, and
        their TCP positions."""
        out = {}
        for arm in self.order:
            mine = ak.of(arm)
            windows: dict[int, list[int]] = {}
            kp_tcp = {}
            for j, k in enumerate(mine):
                kp = ak.keys[k]
                if kp.kind not in CONTACT_KINDS:
                    continue
                kp_tcp[k] = self._tcp(arm, kp.q, kp.width)[:3, 3]
                lo = int(wp.kp_waypoint[mine[j - 1]]) if j > 0 else 0
                hi = int(wp.kp_waypoint[mine[j + 1]]) if j + 1 < len(mine) else wp.n - 1
                for i in range(lo, max(hi, lo + 1)):
                    windows.setdefault(i, []).append(k)
            out[arm] = (windows, kp_tcp)
        return out

    def replay(
        self, c: Collector, wp: ArmWaypoints, ak: ArmKeys, obj: str, what: str, interpolate: bool
    ) -> None:
        """Check every dense state of every arm (module doc; only the waypoints without
        ``interpolate``); the object follows the hands that hold it."""
        dense, interval, tpar = dense_arm_states(wp, self.resolution, what, interpolate)
        S = len(interval)
        self.n_states += S
        order = self.order
        Qf = {arm: self.robots[arm].full_configurations(Q, W) for arm, (Q, W, _) in dense.items()}
        H = {arm: h for arm, (_, _, h) in dense.items()}
        Wd = {arm: W for arm, (_, W, _) in dense.items()}
        mover = {}
        at_wp = np.where(tpar == 1.0, interval + 1, np.where(tpar == 0.0, interval, -1))
        for arm, w in wp.per_arm.items():
            mover[arm] = (np.max(np.abs(np.diff(w.Q, axis=0)), axis=1) > 0) | (np.diff(w.W) != 0)
            Q, W, _ = dense[arm]
            # the states this arm moves into, and those at its key poses
            moved = np.concatenate(
                [[False], (np.max(np.abs(np.diff(Q, axis=0)), axis=1) > 0) | (np.diff(W) != 0)]
            )
            moved |= (at_wp >= 0) & (w.keypose[np.maximum(at_wp, 0)] >= 0)
            self.moving[arm] += int(np.sum(moved))
        windows = self._windows(wp, ak)
        supports: dict[tuple[str, int], frozenset[int]] = {}
        T_to: dict[str, np.ndarray] = {}
        T_obj = self.scene.T_rest[obj].copy()
        was = dict.fromkeys(order, False)
        last_hold_wp = dict.fromkeys(order, -1)
        key_at = {int(w): k for k, w in enumerate(wp.kp_waypoint)}
        for s in range(S):
            i = int(interval[s])
            t = float(tpar[s])
            wpi = i if t < 1.0 else i + 1
            seg = wp.labels[i]
            if not interpolate:  # a key-pose state: named by its key pose
                seg = ak.label(key_at[wpi]) if wpi in key_at else "start"
            moving = next((a for a in order if mover[a][i]), None)
            T_tcp = {}
            for arm in order:
                sc = self.scenes[arm]
                pin.forwardKinematics(sc.model, sc.data, Qf[arm][s])
                M = pin.updateFramePlacement(sc.model, sc.data, sc.robot.tcp_frame_id)
                T_tcp[arm] = sc.T_world_base @ np.asarray(M.homogeneous)
                if sc.robot.moving_fingers:
                    sc.set_width(float(Wd[arm][s]))
            hold = {arm: bool(H[arm][s]) for arm in order}
            cont = [a for a in order if hold[a] and was[a]]
            if cont:
                T_obj = T_tcp[cont[0]] @ T_to[cont[0]]
                for b in cont[1:]:
                    e = pose_error(T_tcp[b] @ T_to[b], T_obj)
                    if self._far(e):  # named after the hand that moves (else the second)
                        who = moving if moving in cont else b
                        c.hit(seg, "handover", f"{obj} held apart by {cont[0]} and {b}", s, i, t, who)  # fmt: skip
            for arm in order:
                if hold[arm] and not was[arm]:  # this hand closes on the object
                    T_to[arm] = invert(T_tcp[arm]) @ T_obj
                    self.scenes[arm].set_hand(obj, T_to[arm])
                    self._check_grasp(c, wp, ak, arm, obj, wpi, T_to[arm], Wd[arm][s], cont)
            let_go = [a for a in order if was[a] and not hold[a]]
            if let_go and not any(hold.values()):  # the last hand lets go
                self.set_rest(obj, T_obj)
                self._check_release(c, wp, ak, let_go[0], obj, last_hold_wp[let_go[0]], seg)
            for arm in order:
                if hold[arm]:
                    last_hold_wp[arm] = wpi
                elif any(hold.values()):  # another hand carries it: an obstacle for this arm
                    self.scenes[arm].set_rest(obj, T_obj)
            was = hold
            seen: set[str] = set()
            for arm in order:
                self._collisions(c, arm, obj, hold[arm], T_tcp[arm], T_to.get(arm), windows[arm], supports, ak, seg, s, i, t, seen)  # fmt: skip
            poses = {arm: self.pairs.placements(arm) for arm in order}
            for a, ga, b, gb in self.pairs.hits(poses):
                la, lb = self.scenes[a].names[ga], self.scenes[b].names[gb]
                key = f"{a}/{la} vs {b}/{lb}"
                if key not in seen:
                    seen.add(key)
                    c.hit(seg, "arm-collision", key, s, i, t, moving or a)
        if any(was.values()):  # the trajectory ends holding the object
            self.set_rest(obj, T_obj)
            if not self.scene.objects[obj].hold:
                arm = next(a for a in order if was[a])
                self._check_release(c, wp, ak, arm, obj, last_hold_wp[arm], wp.labels[-1])

    def _collisions(self, c, arm, obj, hold, T_tcp, T_to, windows, supports, ak, seg, s, i, t, seen) -> None:  # fmt: skip
        """The collision pairs of ``arm``'s scene at this state (module doc)."""
        sc = self.scenes[arm]
        win, kp_tcp = windows
        window_kp = None
        for k in win.get(i, ()):
            if np.linalg.norm(T_tcp[:3, 3] - kp_tcp[k]) <= CONTACT_WINDOW:
                window_kp = k
                break
        sup: frozenset[int] = frozenset()
        if hold and window_kp is not None:
            at = (arm, window_kp)
            if at not in supports:
                kp = ak.keys[window_kp]
                T_o = self._tcp(arm, kp.q, kp.width) @ T_to
                supports[at] = frozenset(
                    sc.geom_index_of_body(b) for b in sc.resting_contacts(obj, T_o, -SUPPORT_TOL)
                )
            sup = supports[at]
        m = sc.mask(obj if hold else None, obj if window_kp is not None else None, sup)
        sc.apply(m)
        pin.updateGeometryPlacements(sc.model, sc.data, sc.gm, sc.gd)
        if not pin.computeCollisions(sc.gm, sc.gd, False):
            return
        for k in np.flatnonzero(m):
            if not sc.gd.collisionResults[int(k)].isCollision():
                continue
            a, b = sc.pairs[k]
            key = f"{arm}: {sc.names[a]} vs {sc.names[b]}"
            if key in seen:
                continue
            seen.add(key)
            c.hit(seg, sc.pair_kind[k], key, s, i, t, arm)

    def _where(self, wp: ArmWaypoints, ak: ArmKeys, arm: str, i: int, seg: str) -> str:
        kp = int(wp.per_arm[arm].keypose[i]) if i >= 0 else -1
        return ak.label(kp) if kp >= 0 else seg

    def _check_grasp(self, c, wp, ak, arm, obj, i, T_to, width, others) -> None:
        """Where ``arm``'s hand closes vs its grasp, and its pads on the object; when other
        hands hold the object (a handover) a hand closing off its grasp is a ``handover``
        violation."""
        t = int(wp.per_arm[arm].transfer[i])
        T_ot_plan = ak.grasps[t][0]
        seg = self._where(wp, ak, arm, i, wp.label(i))
        T_object_tcp = invert(T_to)
        e = pose_error(T_object_tcp, T_ot_plan)
        if self._far(e):
            held = f", where {', '.join(others)} holds it" if others else ""
            c.add(
                seg,
                i,
                "handover" if others else "keypose",
                f"{arm}'s hand closes {1000 * e[0]:.1f} mm / {e[1]:.3f} rad away from grasp "
                f"{t} on {obj}{held}",
                arm,
            )
        o = self.scene.objects[obj]
        problem = grasp_contact_problem(
            o.vertices, o.faces, T_object_tcp, self.robots[arm].gripper, float(width), obj
        )
        if problem:
            c.add(seg, i, "grasp-width", f"{arm}: {problem}", arm)

    def _check_release(self, c, wp, ak, arm, obj, i, seg) -> None:
        """The object the last hand (``arm``'s) let go of neither sinks into its supports
        nor tips over."""
        sc = self.scenes[arm]
        T = sc.T_rest[obj]
        where = self._where(wp, ak, arm, i, seg)
        for b in sc.resting_contacts(obj, T, RESTING_DEPTH):
            c.add(
                where,
                i,
                "object-collision",
                f"{obj} vs {b} (released by {arm}, sinks more than {1000 * RESTING_DEPTH:.1f} mm)",
                arm,
            )
        problem = release_problem(sc, obj, T)
        if problem:
            c.add(where, i, "unstable-release", f"{obj} (released by {arm}): {problem}", arm)
