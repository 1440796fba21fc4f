"""Collision checking of a robot (plus an optional attached body) against a CollisionScene.

Robot geometry comes from the URDF's collision elements (through pinocchio's geometry
parser): primitive shapes stay primitives, every mesh is replaced by its **convex hull**
(faster and slightly conservative; the Panda's and UR5's collision meshes are near-convex
link shells), tool parts are convex hulls too. Narrow-phase tests are python-fcl calls.

Tool parts with a ``jaw_sign`` (a tool gripper's fingers) slide with the jaw width passed with
each configuration, as the URDF jaw joints do.

Checked pairs:

* robot geometry vs scene bodies (links fixed to the world, e.g. the base standing on the
  table, are skipped: they do not depend on ``q``);
* robot link pairs for self-collision, except pairs disabled in the SRDF, parent/child
  links and links rigidly attached to each other;
* the attached body (a held object, rigid with the TCP) vs the scene (minus
  ``AttachedBody.allowed``) and vs the robot links not in its ``touch_links`` (by default the
  robot's ``touch_links``: fingers and hand, or the tool parts).

Speed: the poses of all geometries come from the robot's one forward kinematics
(:class:`lowlevel.kinematics.TreeKinematics`: pinocchio's C++ for a few configurations, numpy
for larger batches), as one matrix product of the joint frames with each geometry's offset and
box centre. Every geometry (and the attached body, and every bounded scene body) is bounded by
an oriented box. The broad phase, in numpy, keeps the pairs whose world-axis-aligned bounds
overlap (a half-space with an axis-aligned normal is the slab beyond its plane; a tilted one
takes the exact support of the oriented box), all pairs in one comparison, then, when many
candidates are left, the pairs whose oriented boxes overlap (separating-axis test). A robot
mesh against a half-space is decided by its lowest hull vertex (fcl only when it lies on the
plane to rounding); the other candidates reach fcl, half-space pairs first (they are the most
likely to collide). ``is_valid``/``is_valid_batch`` stop at the first colliding pair of a
configuration, and ``is_valid_batch(..., stop_at_first=True)`` at the first colliding
configuration; batches are processed :data:`BATCH_CHUNK` configurations at a time.

The checker snapshots the scene's bodies lazily and refreshes when a body is added, removed
or moved (``CollisionScene.revision``). The tables it builds (the robot's geometries, the scene
snapshot, the layout per attached body) are those of :mod:`lowlevel.robot_collision_model`;
this module holds the queries.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, replace
from typing import cast

import fcl
import numpy as np

from lowlevel.collision import CollisionScene, geometry_local_aabb, mesh_geometry
from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_collision_model import (
    Layout,
    Poses,
    RobotTables,
    SceneRows,
    build_layout,
    pose_and_point,
    robot_tables,
    scene_rows,
)
from lowlevel.robot_geometry import CollisionGeom

__all__ = ["AttachedBody", "CollisionReport", "RobotCollisionChecker", "fcl_geometry"]

#: Candidate pairs from the axis-aligned test above which the oriented-box test runs (below
#: it, the test costs more than the fcl calls it saves).
SAT_MIN_CANDIDATES = 16

#: Configurations whose poses, bounds and candidates are computed together in a batch (the
#: arrays of a chunk stay small enough to be cached and reused, and a batch stopped at its
#: first collision does not pose the configurations after it).
BATCH_CHUNK = 512

#: Metres: a robot mesh whose lowest vertex is farther than this from a half-space's plane
#: (outside or inside) is decided by the exact numpy test of its vertices; closer, by fcl.
#: (fcl tests a mesh against a half-space triangle by triangle, tens of microseconds for a
#: link's hull, and its verdict is the same test: some vertex on or beyond the plane.)
HALFSPACE_TOL = 1e-9


@dataclass(frozen=True)
class AttachedBody:
    """A body rigidly attached to the TCP (a held object).

    Attributes:
        name: reported in collision pairs.
        geometry: an fcl geometry (e.g. from :func:`lowlevel.collision.mesh_geometry`).
        T_tcp_object: ``(4, 4)`` float, the body frame in the TCP frame.
        touch_links: robot links the body may touch (default: ``robot.touch_links``).
        allowed: scene body names the body may touch (e.g. the surface it rests on).
    """

    name: str
    geometry: object
    T_tcp_object: np.ndarray
    touch_links: tuple[str, ...] | None = None
    allowed: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        T = np.array(self.T_tcp_object, dtype=np.float64)
        if T.shape != (4, 4):
            raise InputError(f"attached body {self.name!r}: T_tcp_object must be 4x4")
        T.setflags(write=False)
        object.__setattr__(self, "T_tcp_object", T)
        if self.touch_links is not None:
            object.__setattr__(self, "touch_links", tuple(self.touch_links))
        object.__setattr__(self, "allowed", tuple(self.allowed))


@dataclass(frozen=True)
class CollisionReport:
    """Outcome of :meth:`RobotCollisionChecker.check`.

    Attributes:
        in_collision: whether any checked pair touches.
        pairs: sorted ``(body, other)`` name pairs in contact: ``(link, scene body)``,
            ``(link_a, link_b)`` with ``link_a < link_b``, ``(attached, link or scene body)``.
    """

    in_collision: bool
    pairs: tuple[tuple[str, str], ...]


def fcl_geometry(g: CollisionGeom) -> fcl.CollisionGeometry:
    """The fcl geometry of one robot collision geometry (a mesh as its hull, a primitive as
    itself, in the geometry's frame)."""
    if g.kind == "mesh":
        assert g.vertices is not None and g.faces is not None, "a mesh carries its hull"
        return mesh_geometry(g.vertices, g.faces)
    if g.kind == "box":
        return fcl.Box(*(2.0 * np.asarray(g.params)))
    if g.kind == "sphere":
        return fcl.Sphere(g.params[0])
    if g.kind == "cylinder":
        return fcl.Cylinder(g.params[0], 2.0 * g.params[1])
    if g.kind == "capsule":
        return fcl.Capsule(g.params[0], 2.0 * g.params[1])
    raise InputError(f"unsupported collision geometry kind {g.kind!r}")


# the 9 cross-product axes A_i x B_j of the separating-axis test, as index arrays
_I = np.repeat(np.arange(3), 3)
_J = np.tile(np.arange(3), 3)
_I1, _I2 = (_I + 1) % 3, (_I + 2) % 3
_J1, _J2 = (_J + 1) % 3, (_J + 2) % 3


def _obb_overlap(c1, R1, h1, c2, R2, h2) -> np.ndarray:
    """``(k,)`` bool: whether oriented boxes overlap (separating-axis test, 15 axes).

    Boxes are centres ``(k, 3)``, rotations ``(k, 3, 3)`` (columns: box axes in the world) and
    half extents ``(k, 3)``; an axis is separating only with a margin of ``1e-9`` (conservative).
    """
    R = np.matmul(R1.transpose(0, 2, 1), R2)  # B's axes in A's frame
    A = np.abs(R) + 1e-12
    t = np.einsum("kji,kj->ki", R1, c2 - c1)  # B's centre in A's frame
    sep = np.any(np.abs(t) > h1 + np.einsum("kij,kj->ki", A, h2) + 1e-9, axis=1)
    tb = np.einsum("ki,kij->kj", t, R)
    sep |= np.any(np.abs(tb) > np.einsum("ki,kij->kj", h1, A) + h2 + 1e-9, axis=1)
    lhs = np.abs(t[:, _I2] * R[:, _I1, _J] - t[:, _I1] * R[:, _I2, _J])
    rhs = (
        h1[:, _I1] * A[:, _I2, _J]
        + h1[:, _I2] * A[:, _I1, _J]
        + h2[:, _J1] * A[:, _I, _J2]
        + h2[:, _J2] * A[:, _I, _J1]
    )
    sep |= np.any(lhs > rhs + 1e-9, axis=1)
    return ~sep


_NONE = (np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))


class RobotCollisionChecker:
    """Collision queries of ``robot`` (+ an optional attached body) against ``scene``.

    Args:
        robot: the robot.
        scene: the static scene (table half-space or box, obstacles).
        padding: metres added to every broad-phase bound (does not change the fcl verdict).
        allowed: extra ``(robot link, scene body)`` pairs never checked.
        self_collision: also check the robot against itself and an attached body against the
            robot (``False``: only against ``scene``, e.g. for bodies added to a world whose
            self-collisions were checked already).
    """

    def __init__(
        self,
        robot: Robot,
        scene: CollisionScene,
        padding: float = 1e-6,
        allowed: Iterable[tuple[str, str]] = (),
        self_collision: bool = True,
    ) -> None:
        self.robot = robot
        self._self_collision = bool(self_collision)
        self.scene = scene
        self.padding = float(padding)
        geoms = robot.collision_geoms
        self._geoms = [fcl_geometry(g) for g in geoms]  # keep references (fcl)
        objs = [fcl.CollisionObject(geo, fcl.Transform()) for geo in self._geoms]
        self._tables: RobotTables = robot_tables(robot, objs, self.padding, self._self_collision)
        self._links = self._tables.links
        self._self_a, self._self_b = self._tables.self_a, self._tables.self_b
        self._allowed = {(a, b) for a, b in allowed}
        self._rows: SceneRows | None = None  # the scene snapshot (the first query takes it)
        self._scene_key: tuple | None = None
        self._scene_seen: tuple | None = None  # (scene, revision) of the last snapshot check
        self._snapshot = 0
        self._layouts: dict[int, Layout] = {}
        # one layout per kind of attached body (name, geometry, touch links, allowed bodies):
        # bodies of the same kind differ only in their pose on the TCP
        self._attached_kinds: dict[tuple, Layout] = {}
        # local bounds per fcl geometry (scene bodies and attached bodies; a body that moves,
        # or several AttachedBody sharing one geometry, reuse them)
        self._geometry_bounds: dict[int, tuple] = {}
        self._request = fcl.CollisionRequest()

    # --- scene snapshot ---------------------------------------------------------------------
    def _sync_scene(self) -> None:
        scene = self.scene
        revision = getattr(scene, "revision", None)
        seen = self._scene_seen
        if revision is not None and seen is not None and seen[0] is scene and seen[1] == revision:
            return
        names = scene.names
        bodies = [scene.body(nm) for nm in names]
        key = tuple((b.name, id(b.geometry), b.T_world_body.tobytes()) for b in bodies)
        # the scene is held, so that its id is not reused while it is remembered
        self._scene_seen = None if revision is None else (scene, revision)
        if key == self._scene_key:
            return
        self._scene_key = key
        self._snapshot += 1
        self._rows = scene_rows(bodies, self._tables, self._allowed, self._local_bounds)

    def _layout(self, attached: AttachedBody | None) -> Layout:
        """The (cached) :class:`Layout` for ``attached`` in the current scene snapshot."""
        key = id(attached)
        layout = self._layouts.get(key)
        if layout is not None and layout.attached is attached and layout.snapshot == self._snapshot:
            return layout
        layout = self._attached_layout(attached) if attached is not None else None
        if layout is None:
            layout = self._build_layout(attached)
            if attached is not None:
                if len(self._attached_kinds) > 16:
                    self._attached_kinds.clear()
                self._attached_kinds[self._attached_kind(attached)] = layout
        if len(self._layouts) > 64:
            self._layouts.clear()
        self._layouts[key] = layout
        return layout

    @staticmethod
    def _attached_kind(attached: AttachedBody) -> tuple:
        return (attached.name, id(attached.geometry), attached.touch_links, attached.allowed)

    def _attached_layout(self, attached: AttachedBody) -> Layout | None:
        """The layout of a body of the same kind as ``attached`` (see ``_attached_kinds``) in
        the current snapshot, with ``attached``'s pose on the TCP; None when there is none."""
        base = self._attached_kinds.get(self._attached_kind(attached))
        if (
            base is None
            or base.snapshot != self._snapshot
            or base.attached is None
            or base.attached.geometry is not attached.geometry
        ):
            return None
        lo, hi = self._local_bounds(attached.geometry)
        offsets = base.offsets.copy()
        T_joint_body = self.robot.M_joint_tcp @ attached.T_tcp_object
        offsets[base.attached_index] = pose_and_point(T_joint_body, (lo + hi) / 2.0)
        return replace(base, attached=attached, offsets=offsets)

    def _local_bounds(self, geometry: fcl.CollisionGeometry) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` of ``geometry`` in its own frame, computed once per geometry."""
        bounds = self._geometry_bounds.get(id(geometry))
        if bounds is None or bounds[0] is not geometry:
            if len(self._geometry_bounds) > 64:
                self._geometry_bounds.clear()
            bounds = (geometry, *geometry_local_aabb(geometry))
            self._geometry_bounds[id(geometry)] = bounds
        return bounds[1], bounds[2]

    def _scene_rows(self) -> SceneRows:
        """The scene snapshot (taken by :meth:`_sync_scene`, which every query runs first)."""
        rows = self._rows
        assert rows is not None, "the scene snapshot is taken before any query"
        return rows

    def _build_layout(self, attached: AttachedBody | None) -> Layout:
        return build_layout(
            self.robot,
            self._tables,
            self._scene_rows(),
            self._snapshot,
            attached,
            self._local_bounds,
        )

    # --- broad phase ------------------------------------------------------------------------
    def _poses(self, Q: np.ndarray, widths: float | np.ndarray, L: Layout) -> Poses:
        """Geometry poses and bounds of layout ``L`` for configurations ``Q`` ``(n, n_arm)``
        (checked) and jaw widths (a float or ``(n,)``)."""
        robot = self.robot
        F = robot.joint_frames(Q, widths)
        offsets = L.offsets
        if L.jaw_dir is not None:  # tool parts sliding with the jaw: move pose and box centre
            half = robot.half_width(widths)
            if np.ndim(half):
                offsets = np.repeat(offsets[None], len(Q), axis=0)
                shift = L.jaw_dir * np.asarray(half)[:, None, None]  # (n, g, 3)
            else:
                offsets = offsets.copy()
                shift = L.jaw_dir * float(half)  # (g, 3)
            offsets[..., :3, 3] += shift  # the origin
            offsets[..., :3, 4] -= shift  # the box centre's opposite
            offsets[..., :3, 5] += shift  # the box centre
        G = robot.tree.place(F, L.slots, offsets)  # (n, g, 3, 6)
        R = G[..., :3]
        H = np.matmul(np.abs(R), L.h_col)
        return Poses(len(Q), R, G[..., 3], G[..., 5], G[..., 4:], H, L)

    def _candidates(self, P: Poses) -> tuple[np.ndarray, np.ndarray]:
        """Candidate pairs whose bounds overlap: ``(config indices, pair indices)``, by
        configuration, then in the layout's pair order.

        Bounds are compared as ``X_a <= Y_b`` on 6 components, ``X = [-hi, lo]`` and
        ``Y = [-lo, hi]`` per axis (``lo_b <= hi_a`` and ``lo_a <= hi_b``), i.e. ``C -+ H`` with
        ``C = [-c, c]``: one comparison for all pairs, laid out ``(6, pairs, batch)`` (numpy
        reduces the leading axis fastest, and large batches are contiguous runs)."""
        L = P.layout
        a = L.pair_a
        if not len(a):
            return _NONE
        n, g = P.n, L.n_geoms
        rows = self._scene_rows()
        # one array, gathered once: X of the geometries, then Y of the geometries and the scene
        W = np.empty((3, 2, 2 * g + rows.scene_Y.shape[2], n))
        C, H = P.C.transpose(2, 3, 1, 0), P.H.transpose(2, 3, 1, 0)
        np.subtract(C, H, out=W[:, :, :g])
        np.add(C, H, out=W[:, :, g : 2 * g])
        W[:, :, 2 * g :] = rows.scene_Y
        Z = W.reshape(6, -1, n).take(L.pair_ab, axis=1)  # (6, 2p, n)
        p = len(a)
        ov = cast(np.ndarray, (Z[:, :p] <= Z[:, p:]).all(axis=0))  # (p, n): an array, not a bool
        if rows.hs_general and L.n_hs:  # the exact support of the oriented box instead
            k = L.n_hs
            ga, h = a[:k], L.pair_b[:k] - g
            normal = rows.hs_n[h]  # (k, 3)
            proj = np.abs(np.einsum("npij,pi->npj", P.R[:, ga], normal))  # |n . R_j|
            support = np.einsum("npi,pi->np", P.cw[:, ga], normal) - np.einsum(
                "npj,pj->np", proj, L.h_local[ga]
            )
            ov[:k] = (support <= rows.hs_d_pad[h]).T
        ci, pi = ov.T.nonzero()
        return ci, pi

    def _oriented(self, ci: np.ndarray, pi: np.ndarray, P: Poses) -> np.ndarray:
        """``(k,)`` bool: which candidates (not against a half-space) have overlapping oriented
        boxes."""
        L = P.layout
        g = L.n_geoms
        rows = self._scene_rows()
        h, R, cw = L.h_local, P.R, P.cw
        a, b = L.pair_a[pi], L.pair_b[pi]
        keep = np.ones(len(pi), dtype=bool)
        pair = b < g
        if pair.any():
            c, u, v = ci[pair], a[pair], b[pair]
            keep[pair] = _obb_overlap(cw[c, u], R[c, u], h[u], cw[c, v], R[c, v], h[v])
        row = b - g - len(rows.hs_names)  # scene box rows
        box = ~pair
        box[box] = rows.box_bounded[row[box]]  # an unbounded scene body has no oriented box
        if box.any():
            c, u, r = ci[box], a[box], row[box]
            keep[box] = _obb_overlap(
                cw[c, u],
                R[c, u],
                h[u],
                rows.box_c[r],
                rows.box_R[r],
                rows.box_h[r],
            )
        return keep

    # --- narrow phase -----------------------------------------------------------------------
    def _collisions(
        self,
        Q: np.ndarray,
        widths: float | np.ndarray,
        attached: AttachedBody | None,
        first_only: bool,
        stop_at_first: bool = False,
    ) -> Iterator[tuple[int, tuple[str, str]]]:
        """Yield ``(config, pair names)`` for colliding pairs of configurations ``Q``
        ``(n, n_arm)`` (checked) at jaw widths (a float or ``(n,)``), configuration by
        configuration (in each, half-spaces first), :data:`BATCH_CHUNK` configurations at a
        time.

        ``first_only``: skip the rest of a configuration found colliding. ``stop_at_first``:
        stop at the first colliding configuration.
        """
        L = self._layout(attached)
        n = len(Q)
        for s in range(0, n, BATCH_CHUNK):
            e = min(n, s + BATCH_CHUNK)
            chunk = (
                (Q, widths)
                if e - s == n
                else (Q[s:e], widths if np.ndim(widths) == 0 else np.asarray(widths)[s:e])
            )
            P = self._poses(*chunk, L)
            for c, pair in self._narrow(P, first_only, stop_at_first):
                yield s + c, pair
                if stop_at_first:
                    return

    def _narrow(
        self, P: Poses, first_only: bool, stop_at_first: bool
    ) -> Iterator[tuple[int, tuple[str, str]]]:
        """:meth:`_collisions` of one chunk ``P``."""
        L = P.layout
        ci, pi = self._candidates(P)
        if len(pi) >= SAT_MIN_CANDIDATES and len(pi) - np.count_nonzero(pi < L.n_hs) >= (
            SAT_MIN_CANDIDATES
        ):
            test = pi >= L.n_hs
            keep = np.ones(len(pi), dtype=bool)
            keep[test] = self._oriented(ci[test], pi[test], P)
            ci, pi = ci[keep], pi[keep]
        objs, names, hulls = L.objs, L.names, L.hulls
        pa, pb = L.pair_a_list, L.pair_b_list
        g, att, n_hs = L.n_geoms, L.attached_index, L.n_hs
        planes = self._scene_rows().hs_planes
        request = self._request
        collide = fcl.collide
        result = fcl.CollisionResult
        R, t = P.R, P.t
        stamp = [-1] * g
        done = -1  # with first_only: the last configuration found colliding
        for c, p in zip(ci.tolist(), pi.tolist(), strict=True):
            if c == done:
                continue
            a = pa[p]
            b = pb[p]
            V = hulls[a] if p < n_hs else None
            if V is not None:  # a robot mesh against a half-space: its lowest vertex
                normal, d, axis, sign = planes[b - g]
                if axis < 0:
                    depth = float((V @ (normal @ R[c, a])).min() + normal @ t[c, a]) - d
                else:  # normal = sign * e_axis: heights along the axis, row `axis` of R
                    x = V @ R[c, a, axis]
                    low = float(x.min()) if sign > 0.0 else -float(x.max())
                    depth = low + sign * float(t[c, a, axis]) - d
                if depth > HALFSPACE_TOL:
                    continue
                if depth >= -HALFSPACE_TOL:
                    V = None  # on the plane, to rounding: fcl decides
            if V is None:
                if stamp[a] != c:
                    obj = objs[a]
                    obj.setRotation(R[c, a])
                    obj.setTranslation(t[c, a])
                    stamp[a] = c
                if b < g and stamp[b] != c:
                    obj = objs[b]
                    obj.setRotation(R[c, b])
                    obj.setTranslation(t[c, b])
                    stamp[b] = c
                if collide(objs[a], objs[b], request, result()) == 0:
                    continue
            if b >= g or a == att:  # against the scene, or the attached body first
                pair = (names[a], names[b])
            else:
                la, lb = names[a], names[b]
                pair = (la, lb) if la < lb else (lb, la)
            yield c, pair
            if stop_at_first:
                return
            if first_only:
                done = c

    # --- public API -------------------------------------------------------------------------
    def _prepare(
        self, Q: np.ndarray, widths: float | np.ndarray, batch: bool
    ) -> tuple[np.ndarray, float | np.ndarray]:
        Q = np.asarray(Q, dtype=np.float64)
        n_arm = self.robot.n_arm
        if batch:
            if Q.ndim == 1:
                Q = Q[None, :]
            if Q.ndim != 2 or Q.shape[1] != n_arm:
                raise InputError(f"configurations must be (n, {n_arm}), got shape {Q.shape}")
        elif Q.shape != (n_arm,):
            raise InputError(f"a configuration must have shape ({n_arm},), got {Q.shape}")
        else:
            Q = Q[None]
        if not math.isfinite(float(Q.ravel() @ Q.ravel())) and not np.isfinite(Q).all():
            raise InputError("configuration contains NaN or inf")
        w: float | np.ndarray
        if isinstance(widths, float | int):
            w = float(widths)
        else:
            w = np.asarray(widths, dtype=np.float64)
            if w.ndim > 1 or (w.ndim == 1 and len(w) != len(Q)):
                raise InputError(f"widths must be a scalar or ({len(Q)},), got shape {w.shape}")
            if w.ndim == 0:
                w = float(w)
        self._sync_scene()
        return Q, w

    def check(
        self, q: np.ndarray, width: float = 0.0, attached: AttachedBody | None = None
    ) -> CollisionReport:
        """Every colliding pair at configuration ``q`` ``(n_arm,)`` and jaw ``width`` (m)."""
        Q, w = self._prepare(q, width, batch=False)
        pairs = sorted({names for _, names in self._collisions(Q, w, attached, False)})
        return CollisionReport(in_collision=bool(pairs), pairs=tuple(pairs))

    def is_valid(
        self, q: np.ndarray, width: float = 0.0, attached: AttachedBody | None = None
    ) -> bool:
        """Whether ``q`` ``(n_arm,)`` is collision-free (stops at the first contact)."""
        Q, w = self._prepare(q, width, batch=False)
        return next(self._collisions(Q, w, attached, True, True), None) is None

    def is_valid_batch(
        self,
        Q: np.ndarray,
        widths: float | np.ndarray = 0.0,
        attached: AttachedBody | None = None,
        stop_at_first: bool = False,
    ) -> np.ndarray:
        """``(n,)`` bool: collision-free flags of configurations ``Q`` ``(n, n_arm)``.

        With ``stop_at_first``, rows after the first row (in row order) found in collision are
        reported ``False`` without being checked, which is enough to decide whether all rows
        are valid, and cheaper (order the rows coarse to fine to find collisions early).
        """
        Q, w = self._prepare(Q, widths, batch=True)
        ok = np.ones(len(Q), dtype=bool)
        for c, _ in self._collisions(Q, w, attached, True, stop_at_first):
            ok[c] = False
            if stop_at_first:
                ok[c:] = False
        return ok

    def colliding_links(self, q: np.ndarray, width: float = 0.0) -> list[str]:
        """Sorted robot links involved in any collision at ``q`` (convenience)."""
        rep = self.check(q, width)
        return sorted({a for a, _ in rep.pairs} | {b for _, b in rep.pairs if b in self._links})
