"""Replay of one action: its key poses, its waypoints, and the dense motion with the held
object, the contact rules of :mod:`tamp.checks.validate` and the checks at every grasp and release."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from tamp.checks.validate.geometry import invert, pose_error
from tamp.checks.validate.grasp import grasp_contact_problem
from tamp.checks.validate.plan import KeyPose, Waypoints, densify, transfer_runs
from tamp.checks.validate.report import Collector, PlanFormatError
from tamp.checks.validate.robot import ReplayRobot
from tamp.checks.validate.scene import ReplayScene
from tamp.checks.validate.stability import release_problem
from tamp.checks.validate.tolerances import (
    CONTACT_WINDOW,
    Q_MATCH_TOL,
    RESTING_DEPTH,
    SUPPORT_TOL,
    WIDTH_CONSTANT_TOL,
)

__all__ = ["Replayer"]

Grasps = list[tuple[np.ndarray, float]]


def keypose_configuration(robot: ReplayRobot, kp: KeyPose) -> np.ndarray:
    """The pinocchio configuration ``(nq,)`` of a key pose (arm and jaw)."""
    return robot.full_configurations(kp.q[None], np.array([kp.width]))[0]


class Replayer:
    """Replays the actions of one plan in its :class:`ReplayScene` (object poses carry over
    from one action to the next); ``n_states`` counts the robot states checked."""

    def __init__(
        self, scene: ReplayScene, resolution: float, pos_tol: float, rot_tol: float
    ) -> None:
        self.scene = scene
        self.resolution = resolution
        self.pos_tol = pos_tol
        self.rot_tol = rot_tol
        self.n_states = 0

    def _far(self, e: tuple[float, float]) -> bool:
        return e[0] > self.pos_tol or e[1] > self.rot_tol

    # --- key poses ----------------------------------------------------------------------------
    def check_keyposes(self, c: Collector, keys: list[KeyPose], grasps: Grasps, obj: str) -> None:
        """FK vs ``tcp_pose``, the held object vs the grasp, widths, object jumps."""
        sc = self.scene
        robot = sc.robot
        Qf = robot.full_configurations(
            np.array([k.q for k in keys]), np.array([k.width for k in keys])
        )
        runs = transfer_runs([k.holding for k in keys])
        n_transfers = int(runs.max()) + 1 if np.any(runs >= 0) else 0
        if n_transfers != len(grasps):
            raise PlanFormatError(
                f"{n_transfers} transfer(s) (holding runs of key poses) but {len(grasps)} grasp(s)"
            )
        e_p, e_r = pose_error(keys[0].T_object, sc.T_rest[obj])
        if self._far((e_p, e_r)):
            c.add(
                "start",
                0,
                "start",
                f"{obj}: first key pose has the object {1000 * e_p:.1f} mm / {e_r:.3f} rad from "
                "its current pose",
            )
        for k, kp in enumerate(keys):
            seg = f"keypose {k} ({kp.kind})"
            e_p, e_r = pose_error(sc.tcp_pose(Qf[k]), kp.T_tcp)
            if self._far((e_p, e_r)):
                c.add(
                    seg, k, "keypose", f"tcp_pose is {1000 * e_p:.1f} mm / {e_r:.3f} rad from FK(q)"
                )
            if kp.holding:
                T_ot, w = grasps[runs[k]]
                e_p, e_r = pose_error(kp.T_tcp @ invert(T_ot), kp.T_object)
                if self._far((e_p, e_r)):
                    c.add(
                        seg,
                        k,
                        "keypose",
                        f"object_pose is {1000 * e_p:.1f} mm / {e_r:.3f} rad from tcp_pose @ "
                        f"grasp {runs[k]}",
                    )
                if abs(kp.width - w) > WIDTH_CONSTANT_TOL:
                    c.add(
                        seg,
                        k,
                        "grasp-width",
                        f"gripper_width {1000 * kp.width:.1f} mm differs from grasp {runs[k]}'s "
                        f"width {1000 * w:.1f} mm",
                    )
        for k in range(len(keys) - 1):
            a, b = keys[k], keys[k + 1]
            if a.holding and b.holding:
                e_p, e_r = pose_error(invert(a.T_tcp) @ a.T_object, invert(b.T_tcp) @ b.T_object)
                what = "moves in the hand"
            else:
                e_p, e_r = pose_error(a.T_object, b.T_object)
                what = "jumps while not held"
            if self._far((e_p, e_r)):
                c.add(
                    f"{k}->{k + 1} keyposes",
                    k + 1,
                    "object-teleport",
                    f"{obj} {what}: {1000 * e_p:.1f} mm / {e_r:.3f} rad",
                )

    # --- waypoints ----------------------------------------------------------------------------
    def check_waypoints(
        self, c: Collector, wp: Waypoints, keys: list[KeyPose], grasps: Grasps
    ) -> None:
        """Waypoints vs key poses, transfers, joint and jaw limits, constant grasp widths."""
        robot = self.scene.robot
        for k, i in enumerate(wp.kp_waypoint):
            seg = f"keypose {k} ({keys[k].kind})"
            dq = float(np.max(np.abs(wp.Q[i] - keys[k].q)))
            if dq > Q_MATCH_TOL:
                c.add(seg, int(i), "keypose", f"trajectory waypoint {i} is {dq:.2e} rad from the key pose's q")  # fmt: skip
            if bool(wp.H[i]) != keys[k].holding:
                c.add(
                    seg,
                    int(i),
                    "keypose",
                    f"trajectory waypoint {i} holding={bool(wp.H[i])} but the key pose says "
                    f"{keys[k].holding}",
                )
        runs = transfer_runs(wp.H)
        bad = np.flatnonzero(wp.H & (wp.transfer != runs))
        if len(bad):
            raise PlanFormatError(
                f"trajectory.transfer: waypoint {int(bad[0])} holds transfer "
                f"{int(wp.transfer[bad[0]])}, "
                f"expected {int(runs[bad[0]])} (one transfer per holding run)"
            )
        if np.any(runs >= len(grasps)):
            raise PlanFormatError("trajectory: more holding runs than grasps")
        # joint limits at the waypoints (the box of limits is convex: segments stay inside)
        lo, hi = robot.q_lower - 1e-9, robot.q_upper + 1e-9
        for i, j in zip(*np.nonzero((wp.Q < lo) | (wp.Q > hi)), strict=True):
            c.hit(
                wp.label(i),
                "joint-limit",
                f"{robot.joint_names[j]} = {wp.Q[i, j]:.4f} outside [{robot.q_lower[j]:.4f}, "
                f"{robot.q_upper[j]:.4f}]",
                int(i),
                int(i),
                0.0,
            )
        wlo, whi = robot.width_limits
        for i in np.flatnonzero((wp.W < wlo - 1e-6) | (wp.W > whi + 1e-6)):
            c.hit(
                wp.label(i),
                "joint-limit",
                f"jaw width {1000 * wp.W[i]:.1f} mm outside "
                f"[{1000 * wlo:.1f}, {1000 * whi:.1f}] mm",
                int(i),
                int(i),
                0.0,
            )
        for i in np.flatnonzero(wp.H):
            w = grasps[runs[i]][1]
            if abs(wp.W[i] - w) > WIDTH_CONSTANT_TOL:
                c.hit(
                    wp.label(i),
                    "grasp-width",
                    f"jaw width {1000 * wp.W[i]:.1f} mm while holding with grasp width "
                    f"{1000 * w:.1f} mm",
                    int(i),
                    int(i),
                    0.0,
                )

    # --- dense replay -------------------------------------------------------------------------
    def _contact_windows(self, wp: Waypoints, keys: list[KeyPose]):
        """Waypoint interval -> grasp / place key poses near it, and their TCP positions."""
        sc = self.scene
        windows: dict[int, list[int]] = {}
        kp_tcp = {}
        kp_w = wp.kp_waypoint
        for k, kp in enumerate(keys):
            if kp.kind not in ("grasp", "place"):
                continue
            kp_tcp[k] = sc.tcp_pose(keypose_configuration(sc.robot, kp))[:3, 3]
            lo = int(kp_w[k - 1]) if k > 0 else 0
            hi = int(kp_w[k + 1]) if k + 1 < len(keys) else len(wp.Q) - 1
            for i in range(lo, max(hi, lo + 1)):
                windows.setdefault(i, []).append(k)
        return windows, kp_tcp

    def replay(
        self, c: Collector, wp: Waypoints, keys: list[KeyPose], grasps: Grasps, obj: str
    ) -> None:
        """Check every dense state for collisions; the object follows the hand while held."""
        sc = self.scene
        robot = sc.robot
        model, data, gm, gd = sc.model, sc.data, sc.gm, sc.gd
        Q, W, interval, tpar, holding = densify(wp, self.resolution)
        Qf = robot.full_configurations(Q, W)
        S = len(Q)
        self.n_states += S
        runs = transfer_runs(wp.H)
        windows, kp_tcp = self._contact_windows(wp, keys)
        supports: dict[int, frozenset[int]] = {}
        T_tcp_object: np.ndarray | None = None
        T_world_object: np.ndarray | None = None
        was_holding = False
        last_hold_wp = -1
        tcp_id = robot.tcp_frame_id
        T_wb = sc.T_world_base
        kinds, names, pairs = sc.pair_kind, sc.names, sc.pairs
        fingers = robot.moving_fingers
        for s in range(S):
            i = int(interval[s])
            t = float(tpar[s])
            wpi = i if t < 1.0 else i + 1
            seg = wp.labels[i]
            hold = bool(holding[s])
            pin.forwardKinematics(model, data, Qf[s])
            M = pin.updateFramePlacement(model, data, tcp_id)
            T_tcp = T_wb @ np.asarray(M.homogeneous)
            if fingers:
                sc.set_width(float(W[s]))
            if hold and not was_holding:  # the hand closes on the object
                T_tcp_object = invert(T_tcp) @ sc.T_rest[obj]
                sc.set_hand(obj, T_tcp_object)
                self._check_grasp(c, wp, keys, grasps, obj, wpi, runs, T_tcp_object)
            elif was_holding and not hold:  # the hand lets go
                assert T_world_object is not None, "set at every state that holds"
                sc.set_rest(obj, T_world_object)
                self._check_release(c, keys, wp, obj, last_hold_wp, seg)
            if hold:
                T_world_object = T_tcp @ T_tcp_object
                last_hold_wp = wpi
            was_holding = hold
            window_kp = None
            for k in windows.get(i, ()):
                if np.linalg.norm(T_tcp[:3, 3] - kp_tcp[k]) <= CONTACT_WINDOW:
                    window_kp = k
                    break
            sup: frozenset[int] = frozenset()
            if hold and window_kp is not None:
                if window_kp not in supports:
                    q_k = keypose_configuration(robot, keys[window_kp])
                    T_o = sc.tcp_pose(q_k) @ T_tcp_object
                    supports[window_kp] = frozenset(
                        sc.geom_index_of_body(b)
                        for b in sc.resting_contacts(obj, T_o, -SUPPORT_TOL)
                    )
                sup = supports[window_kp]
            m = sc.mask(obj if hold else None, obj if window_kp is not None else None, sup)
            sc.apply(m)
            pin.updateGeometryPlacements(model, data, gm, gd)
            if not pin.computeCollisions(gm, gd, False):
                continue
            seen = set()
            for k in np.flatnonzero(m):
                if not gd.collisionResults[int(k)].isCollision():
                    continue
                a, b = pairs[k]
                key = f"{names[a]} vs {names[b]}"
                if key in seen:
                    continue
                seen.add(key)
                c.hit(seg, kinds[k], key, s, i, t)
        if was_holding:  # the trajectory ends holding the object
            assert T_world_object is not None, "set at every state that holds"
            sc.set_rest(obj, T_world_object)
            if not sc.objects[obj].hold:  # a held goal is never released
                self._check_release(c, keys, wp, obj, last_hold_wp, wp.labels[-1])

    def _check_grasp(self, c, wp, keys, grasps, obj, i, runs, T_tcp_object) -> None:
        """Where the hand closes vs the plan's grasp, and the pads on the object."""
        t = int(runs[i])
        T_ot_plan, _ = grasps[t]
        kp = int(wp.keypose[i])
        seg = f"keypose {kp} ({keys[kp].kind})" if kp >= 0 else wp.label(i)
        T_object_tcp = invert(T_tcp_object)
        e_p, e_r = pose_error(T_object_tcp, T_ot_plan)
        if self._far((e_p, e_r)):
            c.add(
                seg,
                i,
                "keypose",
                f"the hand closes {1000 * e_p:.1f} mm / {e_r:.3f} rad away from grasp {t} on {obj}",
            )
        o = self.scene.objects[obj]
        w = float(wp.W[i])
        problem = grasp_contact_problem(
            o.vertices, o.faces, T_object_tcp, self.scene.robot.gripper, w, obj
        )
        if problem:
            c.add(seg, i, "grasp-width", problem)

    def _check_release(self, c, keys, wp, obj, i, seg) -> None:
        """The released object neither sinks into its supports nor tips over (goals too)."""
        sc = self.scene
        T = sc.T_rest[obj]
        kp = int(wp.keypose[i]) if i >= 0 else -1
        where = f"keypose {kp} ({keys[kp].kind})" if kp >= 0 else seg
        for b in sc.resting_contacts(obj, T, RESTING_DEPTH):
            c.add(
                where,
                i,
                "object-collision",
                f"{obj} vs {b} (released, sinks more than {1000 * RESTING_DEPTH:.1f} mm)",
            )
        problem = release_problem(sc, obj, T)
        if problem:
            c.add(where, i, "unstable-release", f"{obj}: {problem}")
