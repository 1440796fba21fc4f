"""The collision model of :class:`lowlevel.robot_collision.RobotCollisionChecker`: its tables.

Built once per checker, per scene snapshot and per kind of attached body, and read by the
checker's broad and narrow phases:

* :class:`RobotTables`: every robot collision geometry as an attachment of the robot's joint
  frames (pose and box centre), its padded local box, its convex hull, and the self-collision
  pairs checked;
* :class:`SceneRows`: the scene's bodies, half-spaces first, with their world bounds, oriented
  boxes and the (link, body) pairs checked (:func:`scene_rows`);
* :class:`Layout`: the robot's tables extended by an attached body, and every candidate pair in
  the order the narrow phase tries them (:func:`build_layout`);
* :class:`Poses`: the world poses and bounds of one batch of configurations.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import fcl
import numpy as np

from lowlevel.collision import halfspace_parameters
from lowlevel.errors import InputError

if TYPE_CHECKING:
    from lowlevel.robot import Robot
    from lowlevel.robot_collision import AttachedBody
    from lowlevel.robot_geometry import CollisionGeom

__all__ = [
    "Layout",
    "Poses",
    "RobotTables",
    "SceneRows",
    "build_layout",
    "local_box",
    "pose_and_point",
    "robot_tables",
    "scene_rows",
]

#: ``(lo, hi)`` local bounds ``(3,), (3,)`` of an fcl geometry (the checker caches them).
LocalBoundsFn = Callable[[object], tuple[np.ndarray, np.ndarray]]


def local_box(g: CollisionGeom) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half extents ``(3,), (3,)`` of a geometry's bounds in its own frame."""
    if g.kind == "mesh":
        V = g.vertices
        assert V is not None, "a mesh geometry carries its hull's vertices"
        lo, hi = V.min(axis=0), V.max(axis=0)
        return (lo + hi) / 2.0, (hi - lo) / 2.0
    if g.kind == "box":
        return np.zeros(3), np.asarray(g.params, dtype=np.float64)
    if g.kind == "sphere":
        return np.zeros(3), np.full(3, g.params[0])
    r, h = g.params
    return np.zeros(3), np.array([r, r, h + (r if g.kind == "capsule" else 0.0)])


def pose_and_point(M: np.ndarray, point: np.ndarray) -> np.ndarray:
    """``(4, 6)``: pose ``M`` ``(4, 4)``, then the opposite of ``M @ (point, 1)`` (a point in
    its frame; placed by a joint frame ``F``: ``-(F @ (M @ (point, 1)))``) and the point."""
    out = np.empty((4, 6))
    out[:, :4] = M
    out[:, 5] = M @ np.append(point, 1.0)
    out[:, 4] = -out[:, 5]
    return out


@dataclass(frozen=True, eq=False)
class Layout:
    """Everything the checker needs about one attached body (or none) in one scene snapshot.

    Indices ``< n_geoms`` are geometries (the robot's, then the attached body's); index
    ``n_geoms + r`` is row ``r`` of the scene snapshot (its half-spaces, then its other
    bodies). Candidate pairs ``(pair_a, pair_b)``, ``pair_a`` a geometry and ``pair_b`` a
    geometry or a scene row, are listed in the order the narrow phase tries them: against
    half-spaces (the most likely to collide, pairs ``[0, n_hs)``), against the other scene
    bodies, then geometry pairs (the attached body's, then the robot's self pairs).
    """

    attached: AttachedBody | None
    snapshot: int  # the scene snapshot it was built for
    slots: np.ndarray  # (g,) int: frame slot of each geometry (TreeKinematics.slot)
    offsets: np.ndarray  # (g, 4, 6) in its joint frame: geometry pose, -box centre, centre
    jaw_dir: np.ndarray | None  # (g, 3) slide per metre of half jaw width; None: none slides
    h_local: np.ndarray  # (g, 3) padded box half extents
    h_col: np.ndarray  # (g, 3, 1) the same, as columns
    hulls: list  # (g,) convex mesh vertices (m, 3) in the geometry frame, None: not a mesh
    n_geoms: int
    attached_index: int  # geometry index of the attached body, -1 without one
    names: list  # (g + s,) names for reports
    objs: list  # (g + s,) fcl collision objects
    pair_a: np.ndarray  # (p,) int
    pair_b: np.ndarray  # (p,) int
    pair_ab: np.ndarray  # (2p,) int: pair_a, then the row of pair_b in _candidates' array
    pair_a_list: list  # the same, as Python ints (narrow phase)
    pair_b_list: list
    n_hs: int


@dataclass(slots=True)
class Poses:
    """World poses of one batch of ``n`` configurations: the geometries' rotations
    ``R (n, g, 3, 3)``, origins ``t (n, g, 3)``, box centres ``cw (n, g, 3)``, ``C (n, g, 3, 2)``
    the centres' opposites and the centres, world-axis box half extents ``H (n, g, 3, 1)``, and the
    layout they were computed for."""

    n: int
    R: np.ndarray
    t: np.ndarray
    cw: np.ndarray
    C: np.ndarray
    H: np.ndarray
    layout: Layout


@dataclass(frozen=True, eq=False)
class RobotTables:
    """The robot's collision geometries as the checker uses them, ``g`` geometries.

    Attributes:
        links: ``(g,)`` link (or tool part) name of each geometry.
        objs: ``(g,)`` fcl collision objects (posed by the narrow phase).
        h_local: ``(g, 3)`` half extents of each geometry's local box, padded.
        slots: ``(g,)`` int, frame slot of each geometry (``TreeKinematics.slot``).
        offsets: ``(g, 4, 6)`` in its joint frame: geometry pose, -box centre, box centre.
        hulls: ``(g,)`` convex mesh vertices ``(m, 3)`` in the geometry frame, None: not a mesh.
        jaw_dir: ``(g, 3)`` slide per metre of half jaw width, None when nothing slides.
        tcp_slot: frame slot of the TCP's joint (an attached body's).
        moving: ``(g,)`` bool, not fixed to the world.
        self_a, self_b: ``(p,)`` int, the self-collision geometry pairs checked.
        padding: metres added to every bound.
        self_collision: whether the robot (and an attached body) is checked against itself.
    """

    links: list
    objs: list
    h_local: np.ndarray
    slots: np.ndarray
    offsets: np.ndarray
    hulls: list
    jaw_dir: np.ndarray | None
    tcp_slot: int
    moving: np.ndarray
    self_a: np.ndarray
    self_b: np.ndarray
    padding: float
    self_collision: bool


def robot_tables(robot: Robot, objs: list, padding: float, self_collision: bool) -> RobotTables:
    """The :class:`RobotTables` of ``robot``'s collision geometries (``objs``: their fcl
    collision objects, in the same order)."""
    geoms = robot.collision_geoms
    links = [g.link for g in geoms]
    boxes = [local_box(g) for g in geoms]
    c_local = np.array([b[0] for b in boxes]).reshape(-1, 3)
    h_local = np.array([b[1] for b in boxes]).reshape(-1, 3) + padding
    # each geometry as an attachment of the robot's joint frames: its pose, then the centre
    # of its box, in the joint frame
    slots = np.array([robot.tree.slot(g.joint_id) for g in geoms], dtype=np.int64)
    offsets = np.array(
        [pose_and_point(g.M_joint_geom, c) for g, c in zip(geoms, c_local, strict=True)]
    ).reshape(-1, 4, 6)
    hulls = [np.ascontiguousarray(g.vertices) if g.kind == "mesh" else None for g in geoms]
    jaw_dir = np.array([g.jaw_dir for g in geoms]).reshape(-1, 3)
    static = set(robot.static_links)
    # self-collision geometry pairs
    pa, pb = [], []
    for i in range(len(geoms) if self_collision else 0):
        for j in range(i + 1, len(geoms)):
            la, lb = links[i], links[j]
            if la == lb or frozenset((la, lb)) in robot.disabled_pairs:
                continue
            if la in static and lb in static:
                continue
            pa.append(i)
            pb.append(j)
    return RobotTables(
        links=links,
        objs=objs,
        h_local=h_local,
        slots=slots,
        offsets=offsets,
        hulls=hulls,
        jaw_dir=jaw_dir if np.any(jaw_dir) else None,
        tcp_slot=robot.tree.slot(robot.tcp_joint_id),
        moving=np.array([lk not in static for lk in links]),
        self_a=np.array(pa, dtype=np.int64),
        self_b=np.array(pb, dtype=np.int64),
        padding=float(padding),
        self_collision=bool(self_collision),
    )


@dataclass(frozen=True, eq=False)
class SceneRows:
    """One snapshot of the scene's bodies: ``nh`` half-spaces, then ``nb`` other bodies.

    Attributes:
        hs_names, hs_objs: the half-spaces' names and fcl objects.
        hs_n, hs_d: ``(nh, 3)`` world normals and ``(nh,)`` offsets (``n . x <= d`` inside).
        hs_d_pad: ``hs_d`` plus the padding.
        hs_planes: per half-space ``(normal, offset, axis, sign)``: ``axis`` when the normal is
            ``sign * e_axis``, else -1.
        hs_general: some half-space's normal is not axis-aligned (the broad phase then takes
            the exact support of the oriented boxes).
        box_names, box_objs: the other bodies' names and fcl objects.
        box_c, box_R, box_h: ``(nb, 3)``, ``(nb, 3, 3)``, ``(nb, 3)``: their oriented boxes
            (padded half extents; infinite for an unbounded body).
        box_bounded: ``(nb,)`` bool, the body has a finite box.
        hs_check, box_check: ``(g, nh)``, ``(g, nb)`` bool, the (robot geometry, body) pairs
            checked: moving geometries, pairs not allowed.
        scene_Y: ``(3, 2, nh + nb, 1)``: ``[-lo, hi]`` world bounds per axis of every row.
    """

    hs_names: list
    hs_objs: list
    hs_n: np.ndarray
    hs_d: np.ndarray
    hs_d_pad: np.ndarray
    hs_planes: list
    hs_general: bool
    box_names: list
    box_objs: list
    box_c: np.ndarray
    box_R: np.ndarray
    box_h: np.ndarray
    box_bounded: np.ndarray
    hs_check: np.ndarray
    box_check: np.ndarray
    scene_Y: np.ndarray


def scene_rows(
    bodies: Sequence,
    tables: RobotTables,
    allowed: set[tuple[str, str]],
    local_bounds: LocalBoundsFn,
) -> SceneRows:
    """The :class:`SceneRows` of the scene's ``bodies`` (``CollisionScene.body`` records) for
    the robot geometries of ``tables``; ``allowed``: ``(link, body)`` pairs never checked."""
    padding = tables.padding
    box_names, box_objs, box_lo, box_hi, box_c, box_R, box_h = [], [], [], [], [], [], []
    hs_names, hs_objs, hs_n, hs_d = [], [], [], []
    for b in bodies:
        hp = halfspace_parameters(b.geometry)
        T = b.T_world_body
        if hp is not None:
            n_local, d_local = hp
            n_w = T[:3, :3] @ n_local
            hs_names.append(b.name)
            hs_objs.append(b.obj)
            hs_n.append(n_w)
            hs_d.append(d_local + n_w @ T[:3, 3])
            continue
        lo, hi = local_bounds(b.geometry)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            lo_w, hi_w = np.full(3, -np.inf), np.full(3, np.inf)
            cw, hw = np.zeros(3), np.full(3, np.inf)
        else:
            c, h = (lo + hi) / 2.0, (hi - lo) / 2.0 + padding
            cw = T[:3, :3] @ c + T[:3, 3]
            hw = np.abs(T[:3, :3]) @ h
            lo_w, hi_w = cw - hw, cw + hw
            hw = h  # the oriented box: half extents along the body's own axes
        box_names.append(b.name)
        box_objs.append(b.obj)
        box_lo.append(lo_w)
        box_hi.append(hi_w)
        box_c.append(cw)
        box_R.append(np.array(T[:3, :3]))
        box_h.append(hw)
    hs_n_arr = np.array(hs_n).reshape(-1, 3)
    hs_d_arr = np.array(hs_d, dtype=np.float64)
    hs_d_pad = hs_d_arr + padding
    box_h_arr = np.array(box_h).reshape(-1, 3)
    scene_Y, hs_general = _scene_bounds(hs_n_arr, hs_d_pad, box_lo, box_hi)
    return SceneRows(
        hs_names=hs_names,
        hs_objs=hs_objs,
        hs_n=hs_n_arr,
        hs_d=hs_d_arr,
        hs_d_pad=hs_d_pad,
        hs_planes=_halfspace_planes(hs_n_arr, hs_d_arr),
        hs_general=hs_general,
        box_names=box_names,
        box_objs=box_objs,
        box_c=np.array(box_c).reshape(-1, 3),
        box_R=np.array(box_R).reshape(-1, 3, 3),
        box_h=box_h_arr,
        box_bounded=np.all(np.isfinite(box_h_arr), axis=1),
        hs_check=_checked_pairs(tables, hs_names, allowed),
        box_check=_checked_pairs(tables, box_names, allowed),
        scene_Y=scene_Y,
    )


def _halfspace_planes(hs_n: np.ndarray, hs_d: np.ndarray) -> list:
    """Per half-space: normal, offset, and (axis, sign) when the normal is +-e_axis, else -1."""
    planes = []
    for normal, d in zip(hs_n, hs_d, strict=True):
        axis = int(np.argmax(np.abs(normal)))
        sign = float(normal[axis])
        planes.append((normal, float(d), axis if abs(sign) == 1.0 else -1, sign))
    return planes


def _checked_pairs(tables: RobotTables, names: list, allowed: set[tuple[str, str]]) -> np.ndarray:
    """``(g, len(names))`` bool: the (link, scene body) pairs checked: moving geometries, not
    allowed."""
    links = tables.links
    return tables.moving[:, None] & ~np.array(
        [[(lk, nm) in allowed for nm in names] for lk in links], dtype=bool
    ).reshape(len(links), len(names))


def _scene_bounds(
    hs_n: np.ndarray, hs_d_pad: np.ndarray, box_lo: list, box_hi: list
) -> tuple[np.ndarray, bool]:
    """World bounds of the scene rows (half-spaces, then the other bodies), ``(3, 2, s, 1)``:
    ``[-lo, hi]`` per axis, and whether some half-space is not axis-aligned.

    A half-space with an axis-aligned normal (a table) is the slab beyond its plane, and
    overlaps a geometry's oriented box exactly when the box's world bounds reach the plane;
    other half-spaces take the exact support of the oriented box (``SceneRows.hs_general``).
    """
    nh = len(hs_n)
    hs_lo, hs_hi = np.full((nh, 3), -np.inf), np.full((nh, 3), np.inf)
    aligned = True
    for h in range(nh):
        axis = int(np.argmax(np.abs(hs_n[h])))
        sign = hs_n[h, axis]
        if abs(sign) != 1.0:
            aligned = False
        elif sign > 0:  # x_axis <= d
            hs_hi[h, axis] = hs_d_pad[h]
        else:  # -x_axis <= d
            hs_lo[h, axis] = -hs_d_pad[h]
    scene_lo = np.vstack([hs_lo, np.array(box_lo).reshape(-1, 3)])
    scene_hi = np.vstack([hs_hi, np.array(box_hi).reshape(-1, 3)])
    return np.stack([-scene_lo.T, scene_hi.T], axis=1)[..., None], not aligned


def build_layout(
    robot: Robot,
    tables: RobotTables,
    rows: SceneRows,
    snapshot: int,
    attached: AttachedBody | None,
    local_bounds: LocalBoundsFn,
) -> Layout:
    """The :class:`Layout` of the robot's geometries plus ``attached`` (or none) in the scene
    snapshot ``rows`` (number ``snapshot``)."""
    G = len(tables.links)
    slots, offsets, jaw_dir = tables.slots, tables.offsets, tables.jaw_dir
    h_local, names, objs = tables.h_local, list(tables.links), list(tables.objs)
    hulls = list(tables.hulls)
    hs_check, box_check = rows.hs_check, rows.box_check
    pair_a, pair_b = tables.self_a, tables.self_b
    attached_index = -1
    if attached is not None:
        lo, hi = local_bounds(attached.geometry)
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise InputError(f"attached body {attached.name!r} must be bounded")
        touch = set(robot.touch_links if attached.touch_links is None else attached.touch_links)
        unknown = touch - set(tables.links)
        if unknown:
            raise InputError(
                f"attached body {attached.name!r}: unknown touch_links {sorted(unknown)}"
            )
        allowed = set(attached.allowed)
        hs_ok = np.array([nm not in allowed for nm in rows.hs_names], dtype=bool)
        box_ok = np.array([nm not in allowed for nm in rows.box_names], dtype=bool)
        T_joint_body = robot.M_joint_tcp @ attached.T_tcp_object
        attached_index = G
        slots = np.append(slots, tables.tcp_slot)
        offsets = np.concatenate([offsets, pose_and_point(T_joint_body, (lo + hi) / 2.0)[None]])
        if jaw_dir is not None:
            jaw_dir = np.vstack([jaw_dir, np.zeros((1, 3))])
        h_local = np.vstack([h_local, (hi - lo) / 2.0 + tables.padding])
        hulls.append(None)  # an fcl geometry: its vertices are not known here
        names.append(attached.name)
        objs.append(fcl.CollisionObject(attached.geometry, fcl.Transform()))
        hs_check = np.vstack([hs_check, hs_ok[None]])
        box_check = np.vstack([box_check, box_ok[None]])
        others = np.array(
            [g for g in range(G) if tables.links[g] not in touch and tables.self_collision],
            dtype=np.int64,
        )
        pair_a = np.concatenate([np.full(len(others), G, dtype=np.int64), pair_a])
        pair_b = np.concatenate([others, pair_b])
    g = len(names)
    nh = len(rows.hs_names)
    hs_g, hs_h = np.nonzero(hs_check)
    box_g, box_b = np.nonzero(box_check)
    a = np.concatenate([hs_g, box_g, pair_a]).astype(np.int64)
    b = np.concatenate([g + hs_h, g + nh + box_b, pair_b]).astype(np.int64)
    return Layout(
        attached=attached,
        snapshot=snapshot,
        slots=slots,
        offsets=offsets,
        jaw_dir=jaw_dir,
        h_local=h_local,
        h_col=np.ascontiguousarray(h_local[:, :, None]),
        hulls=hulls,
        n_geoms=g,
        attached_index=attached_index,
        names=[*names, *rows.hs_names, *rows.box_names],
        objs=[*objs, *rows.hs_objs, *rows.box_objs],
        pair_a=a,
        pair_b=b,
        pair_ab=np.concatenate([a, g + b]),
        pair_a_list=a.tolist(),
        pair_b_list=b.tolist(),
        n_hs=len(hs_g),
    )
