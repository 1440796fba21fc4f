"""Collision checking of a robot (plus an optional attached body) against a CollisionScene.

Robot geometry comes from the URDF's collision elements (through pinocchio's geometry
parser): primitive shapes stay primitives, every mesh is replaced by its **convex hull**
(faster and slightly conservative; the Panda's and UR5's collision meshes are near-convex
link shells), tool parts are convex hulls too. Narrow-phase tests are python-fcl calls.

Checked pairs:

* robot geometry vs scene bodies (links fixed to the world, e.g. the base standing on the
  table, are skipped: they do not depend on ``q``);
* robot link pairs for self-collision, except pairs disabled in the SRDF, parent/child
  links and links rigidly attached to each other;
* the attached body (a held object, rigid with the TCP) vs the scene (minus
  ``AttachedBody.allowed``) and vs the robot links not in its ``touch_links`` (by default the
  robot's ``touch_links``: fingers and hand, or the tool parts).

Speed: poses of all geometries come from batched numpy kinematics; a broad phase in numpy
(world AABBs of per-geometry oriented boxes for pairs, the exact support of the oriented box
against half-spaces) keeps only the pairs whose bounds overlap, and only those reach fcl.
``is_valid``/``is_valid_batch`` stop at the first colliding pair of a configuration.

The checker snapshots the scene's bodies lazily and refreshes when a body is added, removed
or moved.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import fcl
import numpy as np

from lowlevel.collision import (
    CollisionScene,
    geometry_local_aabb,
    halfspace_parameters,
    mesh_geometry,
)
from lowlevel.errors import InputError
from lowlevel.robot import Robot

__all__ = ["AttachedBody", "CollisionReport", "RobotCollisionChecker"]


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


def _fcl_geometry(g):
    if g.kind == "mesh":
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


def _local_box(g) -> tuple[np.ndarray, np.ndarray]:
    """Centre and half extents ``(3,), (3,)`` of a geometry's bounds in its own frame."""
    if g.kind == "mesh":
        lo, hi = g.vertices.min(axis=0), g.vertices.max(axis=0)
        return (lo + hi) / 2.0, (hi - lo) / 2.0
    if g.kind == "box":
        return np.zeros(3), np.asarray(g.params, dtype=np.float64)
    if g.kind == "sphere":
        return np.zeros(3), np.full(3, g.params[0])
    r, h = g.params
    return np.zeros(3), np.array([r, r, h + (r if g.kind == "capsule" else 0.0)])


def _transform(R: np.ndarray, t: np.ndarray) -> fcl.Transform:
    return fcl.Transform(R, t)


class RobotCollisionChecker:
    """Collision queries of ``robot`` (+ an optional attached body) against ``scene``.

    Args:
        robot: the robot.
        scene: the static scene (table half-space or box, obstacles).
        padding: metres added to every broad-phase bound (does not change the fcl verdict).
        allowed: extra ``(robot link, scene body)`` pairs never checked.
    """

    def __init__(
        self,
        robot: Robot,
        scene: CollisionScene,
        padding: float = 1e-6,
        allowed: Iterable[tuple[str, str]] = (),
    ) -> None:
        self.robot = robot
        self.scene = scene
        self.padding = float(padding)
        geoms = robot.collision_geoms
        self._links = [g.link for g in geoms]
        self._geoms = [_fcl_geometry(g) for g in geoms]  # keep references (fcl)
        self._objs = [fcl.CollisionObject(geo, fcl.Transform()) for geo in self._geoms]
        boxes = [_local_box(g) for g in geoms]
        self._c_local = np.array([b[0] for b in boxes])  # (g, 3)
        self._h_local = np.array([b[1] for b in boxes]) + self.padding
        static = set(robot.static_links)
        self._moving = np.array([lk not in static for lk in self._links])
        self._allowed = {(a, b) for a, b in allowed}
        # self-collision geometry pairs
        pa, pb = [], []
        for i in range(len(geoms)):
            for j in range(i + 1, len(geoms)):
                la, lb = self._links[i], self._links[j]
                if la == lb or frozenset((la, lb)) in robot.disabled_pairs:
                    continue
                if la in static and lb in static:
                    continue
                pa.append(i)
                pb.append(j)
        self._self_a = np.array(pa, dtype=np.int64)
        self._self_b = np.array(pb, dtype=np.int64)
        self._scene_key: tuple | None = None
        self._attached_cache: dict[int, tuple] = {}
        # local bounds per attached geometry (several AttachedBody may share one geometry)
        self._geometry_bounds: dict[int, tuple] = {}

    # --- scene snapshot ---------------------------------------------------------------------
    def _sync_scene(self) -> None:
        names = self.scene.names
        bodies = [self.scene.body(nm) for nm in names]
        key = tuple((b.name, id(b.geometry), b.T_world_body.tobytes()) for b in bodies)
        if key == self._scene_key:
            return
        self._scene_key = key
        box_names, box_objs, box_lo, box_hi = [], [], [], []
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
            lo, hi = geometry_local_aabb(b.geometry)
            if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
                lo_w, hi_w = np.full(3, -np.inf), np.full(3, np.inf)
            else:
                c, h = (lo + hi) / 2.0, (hi - lo) / 2.0
                cw = T[:3, :3] @ c + T[:3, 3]
                hw = np.abs(T[:3, :3]) @ h
                lo_w, hi_w = cw - hw - self.padding, cw + hw + self.padding
            box_names.append(b.name)
            box_objs.append(b.obj)
            box_lo.append(lo_w)
            box_hi.append(hi_w)
        self._box_names, self._box_objs = box_names, box_objs
        self._box_lo = np.array(box_lo).reshape(-1, 3)
        self._box_hi = np.array(box_hi).reshape(-1, 3)
        self._hs_names, self._hs_objs = hs_names, hs_objs
        self._hs_n = np.array(hs_n).reshape(-1, 3)
        self._hs_d = np.array(hs_d, dtype=np.float64)
        # (link, scene body) pairs excluded
        self._box_skip = np.array(
            [[(lk, nm) in self._allowed for nm in box_names] for lk in self._links], dtype=bool
        ).reshape(len(self._links), len(box_names))
        self._hs_skip = np.array(
            [[(lk, nm) in self._allowed for nm in hs_names] for lk in self._links], dtype=bool
        ).reshape(len(self._links), len(hs_names))

    def _attached_info(self, attached: AttachedBody):
        key = id(attached)
        info = self._attached_cache.get(key)
        if info is not None and info[0] is attached and info[7] == self._scene_key:
            return info
        bounds = self._geometry_bounds.get(id(attached.geometry))
        if bounds is None or bounds[0] is not attached.geometry:
            if len(self._geometry_bounds) > 64:
                self._geometry_bounds.clear()
            bounds = (attached.geometry, *geometry_local_aabb(attached.geometry))
            self._geometry_bounds[id(attached.geometry)] = bounds
        lo, hi = bounds[1], bounds[2]
        if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
            raise InputError(f"attached body {attached.name!r} must be bounded")
        touch = set(
            self.robot.touch_links if attached.touch_links is None else attached.touch_links
        )
        unknown = touch - set(self._links)
        if unknown:
            raise InputError(
                f"attached body {attached.name!r}: unknown touch_links {sorted(unknown)}"
            )
        link_ok = np.array([lk not in touch for lk in self._links])
        allowed = set(attached.allowed)
        box_ok = np.array([nm not in allowed for nm in self._box_names], dtype=bool)
        hs_ok = np.array([nm not in allowed for nm in self._hs_names], dtype=bool)
        obj = fcl.CollisionObject(attached.geometry, fcl.Transform())
        info = (
            attached,
            (lo + hi) / 2.0,
            (hi - lo) / 2.0 + self.padding,
            link_ok,
            box_ok,
            hs_ok,
            obj,
            self._scene_key,
        )
        if len(self._attached_cache) > 64:
            self._attached_cache.clear()
        self._attached_cache[key] = info
        return info

    # --- broad phase ------------------------------------------------------------------------
    def _broad(self, Q: np.ndarray, widths, attached: AttachedBody | None):
        """Candidate pairs per configuration and the poses needed by the narrow phase."""
        robot = self.robot
        G, T_tcp = robot.geom_and_tcp_poses(Q, widths)  # (n, g, 4, 4), (n, 4, 4)
        R = np.ascontiguousarray(G[..., :3, :3])
        t = np.ascontiguousarray(G[..., :3, 3])
        cw = np.einsum("ngij,gj->ngi", R, self._c_local) + t
        hw = np.einsum("ngij,gj->ngi", np.abs(R), self._h_local)
        n = len(Q)
        cands: list[tuple[np.ndarray, np.ndarray, int]] = []  # (config idx, index, kind)
        # robot vs scene boxes (kind 0: index = g * n_box + b)
        nb = len(self._box_names)
        if nb:
            ov = np.all(
                (cw[:, :, None] - hw[:, :, None] <= self._box_hi[None, None])
                & (cw[:, :, None] + hw[:, :, None] >= self._box_lo[None, None]),
                axis=-1,
            )
            ov &= self._moving[None, :, None] & ~self._box_skip[None]
            ci, gi, bi = np.nonzero(ov)
            cands.append((ci, gi * nb + bi, 0))
        # robot vs half-spaces (kind 1): support of the oriented box along -normal
        nh = len(self._hs_names)
        if nh:
            proj = np.abs(np.einsum("ngij,hi->nghj", R, self._hs_n))  # |n·R_j|
            support = np.einsum("ngi,hi->ngh", cw, self._hs_n) - np.einsum(
                "nghj,gj->ngh", proj, self._h_local
            )
            ov = support <= self._hs_d[None, None] + self.padding
            ov &= self._moving[None, :, None] & ~self._hs_skip[None]
            ci, gi, hi_ = np.nonzero(ov)
            cands.append((ci, gi * nh + hi_, 1))
        # self pairs (kind 2)
        if len(self._self_a):
            a, b = self._self_a, self._self_b
            ov = np.all(np.abs(cw[:, a] - cw[:, b]) <= hw[:, a] + hw[:, b], axis=-1)
            ci, pi = np.nonzero(ov)
            cands.append((ci, pi, 2))
        att = None
        if attached is not None:
            info = self._attached_info(attached)
            _, c_obj, h_obj, link_ok, box_ok, hs_ok, obj, _ = info
            T_obj = T_tcp @ attached.T_tcp_object
            Ro = np.ascontiguousarray(T_obj[:, :3, :3])
            to = np.ascontiguousarray(T_obj[:, :3, 3])
            co = np.einsum("nij,j->ni", Ro, c_obj) + to
            ho = np.einsum("nij,j->ni", np.abs(Ro), h_obj)
            att = (attached, obj, Ro, to)
            if nb:  # kind 3: attached vs scene boxes
                ov = np.all(
                    (co[:, None] - ho[:, None] <= self._box_hi[None])
                    & (co[:, None] + ho[:, None] >= self._box_lo[None]),
                    axis=-1,
                )
                ov &= box_ok[None]
                ci, bi = np.nonzero(ov)
                cands.append((ci, bi, 3))
            if nh:  # kind 4: attached vs half-spaces
                sup = co @ self._hs_n.T - np.abs(np.einsum("nij,hi->nhj", Ro, self._hs_n)) @ h_obj
                ov = (sup <= self._hs_d[None] + self.padding) & hs_ok[None]
                ci, hi_ = np.nonzero(ov)
                cands.append((ci, hi_, 4))
            # kind 5: attached vs robot geometries
            ov = np.all(np.abs(cw - co[:, None]) <= hw + ho[:, None], axis=-1) & link_ok[None]
            ci, gi = np.nonzero(ov)
            cands.append((ci, gi, 5))
        if cands:
            conf = np.concatenate([c[0] for c in cands])
            idx = np.concatenate([c[1] for c in cands])
            kind = np.concatenate([np.full(len(c[0]), c[2], dtype=np.int64) for c in cands])
            order = np.argsort(conf, kind="stable")
            conf, idx, kind = conf[order], idx[order], kind[order]
        else:
            conf = idx = kind = np.zeros(0, dtype=np.int64)
        return n, R, t, att, conf, idx, kind

    # --- narrow phase -----------------------------------------------------------------------
    def _narrow(self, R, t, att, conf, idx, kind, first_only: bool):
        """Yield ``(config, pair names)`` for colliding candidates."""
        objs = self._objs
        nb, nh = len(self._box_names), len(self._hs_names)
        request = fcl.CollisionRequest()
        stamp = np.full(len(objs), -1, dtype=np.int64)
        att_stamp = -1
        skip_conf = -1
        for c, i, k in zip(conf.tolist(), idx.tolist(), kind.tolist(), strict=True):
            if c == skip_conf:
                continue
            if k == 0 or k == 1 or k == 5:
                g = i // nb if k == 0 else (i // nh if k == 1 else i)
                if stamp[g] != c:
                    objs[g].setTransform(_transform(R[c, g], t[c, g]))
                    stamp[g] = c
            if k == 0:
                other = self._box_objs[i % nb]
                o1 = objs[g]
                names = (self._links[g], self._box_names[i % nb])
            elif k == 1:
                other = self._hs_objs[i % nh]
                o1 = objs[g]
                names = (self._links[g], self._hs_names[i % nh])
            elif k == 2:
                a, b = int(self._self_a[i]), int(self._self_b[i])
                for g in (a, b):
                    if stamp[g] != c:
                        objs[g].setTransform(_transform(R[c, g], t[c, g]))
                        stamp[g] = c
                o1, other = objs[a], objs[b]
                la, lb = self._links[a], self._links[b]
                names = (la, lb) if la < lb else (lb, la)
            else:
                attached, aobj, Ro, to = att
                if att_stamp != c:
                    aobj.setTransform(_transform(Ro[c], to[c]))
                    att_stamp = c
                o1 = aobj
                if k == 3:
                    other = self._box_objs[i]
                    names = (attached.name, self._box_names[i])
                elif k == 4:
                    other = self._hs_objs[i]
                    names = (attached.name, self._hs_names[i])
                else:
                    other = objs[i]
                    names = (attached.name, self._links[i])
            if fcl.collide(o1, other, request, fcl.CollisionResult()) > 0:
                yield c, names
                if first_only:
                    skip_conf = c

    # --- public API -------------------------------------------------------------------------
    def _prepare(self, Q, widths, batch: bool):
        Q = self.robot.check_q(Q, batch=batch)
        Q2 = Q if batch else Q[None]
        w = np.asarray(widths, dtype=np.float64)
        if w.ndim > 1 or (w.ndim == 1 and len(w) != len(Q2)):
            raise InputError(f"widths must be a scalar or ({len(Q2)},), got shape {w.shape}")
        self._sync_scene()
        return Q2, w

    def check(
        self, q: np.ndarray, width: float = 0.0, attached: AttachedBody | None = None
    ) -> CollisionReport:
        """Every colliding pair at configuration ``q`` ``(n_arm,)`` and jaw ``width`` (m)."""
        Q, w = self._prepare(q, width, batch=False)
        _, R, t, att, conf, idx, kind = self._broad(Q, w, attached)
        pairs = sorted({names for _, names in self._narrow(R, t, att, conf, idx, kind, False)})
        return CollisionReport(in_collision=bool(pairs), pairs=tuple(pairs))

    def is_valid(
        self, q: np.ndarray, width: float = 0.0, attached: AttachedBody | None = None
    ) -> bool:
        """Whether ``q`` ``(n_arm,)`` is collision-free (stops at the first contact)."""
        Q, w = self._prepare(q, width, batch=False)
        _, R, t, att, conf, idx, kind = self._broad(Q, w, attached)
        return next(self._narrow(R, t, att, conf, idx, kind, True), None) is None

    def is_valid_batch(
        self,
        Q: np.ndarray,
        widths: float | np.ndarray = 0.0,
        attached: AttachedBody | None = None,
    ) -> np.ndarray:
        """``(n,)`` bool: collision-free flags of configurations ``Q`` ``(n, n_arm)``."""
        Q, w = self._prepare(Q, widths, batch=True)
        n, R, t, att, conf, idx, kind = self._broad(Q, w, attached)
        ok = np.ones(n, dtype=bool)
        for c, _ in self._narrow(R, t, att, conf, idx, kind, True):
            ok[c] = False
        return ok

    def colliding_links(self, q: np.ndarray, width: float = 0.0) -> list[str]:
        """Sorted robot links involved in any collision at ``q`` (convenience)."""
        rep = self.check(q, width)
        return sorted({a for a, _ in rep.pairs} | {b for _, b in rep.pairs if b in self._links})
