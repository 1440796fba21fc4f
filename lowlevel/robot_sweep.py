"""Swept-distance bounds of a robot: how far any point of it can move along a joint motion.

These are the computations behind :meth:`lowlevel.robot.Robot.sweep_radii`,
:meth:`~lowlevel.robot.Robot.axis_radii` and :meth:`~lowlevel.robot.Robot.sweep_bounds`
(documented there); the robot keeps their caches. A motion planner splits every straight
joint-space piece so that no point moves more than a workspace step between checked states.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from lowlevel.robot_geometry import geometry_radius

if TYPE_CHECKING:
    from lowlevel.robot import Robot

__all__ = ["axis_geometry", "axis_radii", "sweep_bounds", "sweep_radii"]


def sweep_radii(robot: Robot, attached_radius: float = 0.0) -> np.ndarray:
    """:meth:`lowlevel.robot.Robot.sweep_radii`: ``(n_arm,)`` per-joint bounds of the distance
    from each arm joint's axis to anything it moves, at every configuration (cached per
    ``attached_radius`` on the robot)."""
    r_att = float(attached_radius)
    if not np.isfinite(r_att) or r_att < 0.0:
        raise InputError(f"attached_radius must be a finite length >= 0, got {attached_radius}")
    cache = robot._sweep_cache
    if r_att in cache:
        return cache[r_att]
    tree = robot.tree
    joints = tree.joints
    reach = _chain_reach(robot, r_att)
    out = np.array([reach[tree.position(j)] for j in robot._arm_ids])
    prismatic = ~np.array([joints[tree.position(j)].revolute for j in robot._arm_ids])
    out[prismatic] = 1.0
    # a mimic joint on the chain moves |multiplier| times as fast as its leader: what it moves
    # counts for the leader too
    for j, col, multiplier, _ in robot._arm_followers:
        pos = tree.position(j)
        if pos >= 0:
            out[col] += abs(multiplier) * (reach[pos] if joints[pos].revolute else 1.0)
    out.setflags(write=False)
    if len(cache) > 256:
        cache.clear()
    cache[r_att] = out
    return out


def _chain_reach(robot: Robot, r_att: float) -> np.ndarray:
    """Per joint of the tree: the largest chain length from its origin to a point it moves
    (along the joint placements, plus the travel of prismatic joints in between, plus the
    geometry's extent from its own joint; the TCP's body within ``r_att``)."""
    tree = robot.tree
    joints = tree.joints
    lo = robot.model.lowerPositionLimit
    hi = robot.model.upperPositionLimit
    step = np.empty(len(joints))  # distance a joint's origin adds going to its parent
    for m, jt in enumerate(joints):
        step[m] = float(np.linalg.norm(jt.t_parent))
        if not jt.revolute:
            iq = robot.model.joints[jt.index].idx_q
            step[m] += max(abs(float(lo[iq])), abs(float(hi[iq])))
    reach = np.zeros(len(joints))

    def climb(pos: int, acc: float) -> None:
        while pos >= 0:
            reach[pos] = max(reach[pos], acc)
            acc += step[pos]
            pos = joints[pos].parent

    half_open = robot.width_limits[1] / 2.0
    for g in robot.collision_geoms:
        pos = tree.position(g.joint_id)
        if pos < 0:
            continue
        climb(pos, geometry_radius(g) + float(np.linalg.norm(g.jaw_dir)) * half_open)
    climb(
        tree.position(robot.tcp_joint_id),
        float(np.linalg.norm(robot.M_joint_tcp[:3, 3])) + r_att,
    )
    return reach


def axis_geometry(robot: Robot) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per collision geometry: bounding-sphere centre in its frame ``(g, 3)`` and radius
    ``(g,)`` (plus the travel of a jaw joint or a sliding part), and which arm joints move
    it ``(n_arm, g)``; which arm joints move each other ``(n_arm, n_arm)``. Cached on the
    robot."""
    cached = robot.__dict__.get("_axis_geometry_cache")
    if cached is not None:
        return cached
    joints = robot.tree.joints
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    arm_pos = [robot.tree.position(j) for j in robot._arm_ids]

    def ancestors(pos: int) -> set[int]:
        out = set()
        while pos >= 0:
            out.add(pos)
            pos = joints[pos].parent
        return out

    centres, radii, beyond = [], [], []
    travel = robot.width_limits[1] / 2.0 - robot.width_limits[0] / 2.0
    for g in robot.collision_geoms:
        pos = robot.tree.position(g.joint_id)
        if g.kind == "mesh":
            V = g.vertices
            assert V is not None, "a mesh geometry carries its hull's vertices"
            c = (V.min(axis=0) + V.max(axis=0)) / 2.0
            rad = float(np.linalg.norm(V - c, axis=1).max())
        else:
            c = np.zeros(3)
            rad = geometry_radius(g) - float(np.linalg.norm(g.M_joint_geom[:3, 3]))
        if pos >= 0 and not joints[pos].revolute and g.joint_id not in robot._arm_ids:
            iq = robot.model.joints[g.joint_id].idx_q
            rad += float(hi[iq] - lo[iq])  # a jaw joint: posed at its lower limit below
        if np.any(g.jaw_dir):
            rad += travel
        centres.append(c)
        radii.append(rad)
        anc = ancestors(pos) if pos >= 0 else set()
        beyond.append([p in anc for p in arm_pos])
    arm_anc = [ancestors(p) for p in arm_pos]
    D = np.array([[arm_pos[i] in arm_anc[j] and i != j for j in range(len(arm_pos))]
                  for i in range(len(arm_pos))])  # fmt: skip
    cached = (
        np.array(centres).reshape(-1, 3),
        np.array(radii),
        np.array(beyond, dtype=bool).reshape(-1, len(arm_pos)).T,
        D,
    )
    robot.__dict__["_axis_geometry_cache"] = cached
    return cached


def axis_radii(robot: Robot, Q: np.ndarray, attached_radius: float = 0.0) -> np.ndarray:
    """:meth:`lowlevel.robot.Robot.axis_radii`: ``(k, n_arm)`` per-configuration bounds of
    the distance from each arm joint's axis to anything it moves."""
    Q = robot.check_q(Q, batch=True)
    if robot.chain_mimic_joint_names:
        # the axis distances below leave out the motion a mimic joint adds: the
        # configuration-free bound holds
        return np.repeat(sweep_radii(robot, attached_radius)[None], len(Q), axis=0)
    centres, radii, beyond, _ = axis_geometry(robot)
    G, T_tcp = robot.geom_and_tcp_poses(Q, robot.width_limits[0])
    _, _, axes, origins = robot.fk_soa(np.ascontiguousarray(Q.T))
    a = axes.transpose(2, 0, 1)  # (k, n_arm, 3)
    o = origins.transpose(2, 0, 1)
    cw = np.einsum("kgij,gj->kgi", G[..., :3, :3], centres) + G[..., :3, 3]  # (k, g, 3)
    d = cw[:, None] - o[:, :, None]  # (k, n_arm, g, 3)
    perp = d - np.einsum("kagi,kai->kag", d, a)[..., None] * a[:, :, None]
    dist = np.where(beyond[None], np.linalg.norm(perp, axis=-1) + radii, 0.0)
    out = dist.max(axis=2, initial=0.0)
    dt = T_tcp[:, None, :3, 3] - o
    perp_t = dt - np.einsum("kai,kai->ka", dt, a)[..., None] * a
    out = np.maximum(out, np.linalg.norm(perp_t, axis=-1) + float(attached_radius))
    return np.minimum(out, sweep_radii(robot, attached_radius))


def sweep_bounds(robot: Robot, waypoints: np.ndarray, attached_radius: float = 0.0) -> np.ndarray:
    """:meth:`lowlevel.robot.Robot.sweep_bounds`: ``(k - 1,)`` bounds (metres) of how far a
    point moves along each straight piece of ``waypoints``, from sub-pieces of at most
    ``robot.SWEEP_SUBPIECE`` rad."""
    P = robot.check_q(waypoints, batch=True)
    if len(P) < 2:
        return np.zeros(0)
    _, _, _, D = axis_geometry(robot)
    rbar = sweep_radii(robot, attached_radius)
    delta = np.diff(P, axis=0)
    n_sub = np.maximum(1, np.ceil(np.linalg.norm(delta, axis=1) / robot.SWEEP_SUBPIECE))
    n_sub = n_sub.astype(np.int64)
    piece = np.repeat(np.arange(len(delta)), n_sub + 1)
    first = np.cumsum(n_sub + 1) - (n_sub + 1)
    frac = (np.arange(len(piece)) - first[piece]) / n_sub[piece]
    pts = P[piece] + frac[:, None] * delta[piece]
    R = axis_radii(robot, pts, attached_radius)
    ends = np.ones(len(piece), dtype=bool)
    ends[first + n_sub] = False  # sub-piece starts: every point but each piece's last
    s0 = np.flatnonzero(ends)
    sub_piece = piece[s0]
    dsub = np.abs(delta[sub_piece]) / n_sub[sub_piece, None]  # (s, n_arm)
    S = (dsub * rbar) @ D.T.astype(np.float64)  # motion of the joints beyond each joint
    rho = np.minimum(rbar, 0.5 * (R[s0] + R[s0 + 1] + S))
    per = np.einsum("sj,sj->s", rho, np.abs(delta[sub_piece]))
    out = np.zeros(len(delta))
    np.maximum.at(out, sub_piece, per)
    return out
