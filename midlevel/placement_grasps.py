"""The grasps accessible in each placement (paper IV-B): every grasp of a
:class:`~midlevel.grasps.GraspSet` posed in every placement, kept when its hand touches
neither the table nor the obstacles of a :class:`~lowlevel.collision.CollisionScene`, in
batched numpy with an fcl narrow phase only on the few candidates a broad phase cannot clear.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.collision import collide_poses, geometry_local_aabb, halfspace_parameters
from lowlevel.errors import InputError
from lowlevel.transform import invert

if TYPE_CHECKING:
    from lowlevel.collision import CollisionScene
    from midlevel.grasps import GraspSet
    from midlevel.gripper import Gripper
    from midlevel.placements import Placement

__all__ = ["TABLE", "AssociationReport", "associate_grasps", "associate_grasps_report"]

#: The reason name under which the table plane ``z = 0`` is reported.
TABLE = "table"


@dataclass(frozen=True)
class AssociationReport:
    """Why grasps were removed from one placement.

    Attributes:
        n_grasps: grasps tested.
        grasp_ids: the accessible grasps (ascending indices into the grasp set).
        removed_by: reason -> number of grasps whose hand collides with it, where a reason is
            :data:`TABLE` or an obstacle body name; a grasp blocked by several reasons counts
            under each. Reasons that removed nothing are absent.
        removed_open_only: reason -> how many of those collide only with the jaws fully open.
    """

    n_grasps: int
    grasp_ids: tuple[int, ...]
    removed_by: dict[str, int] = field(default_factory=dict)
    removed_open_only: dict[str, int] = field(default_factory=dict)

    @property
    def n_accessible(self) -> int:
        return len(self.grasp_ids)

    def summary(self) -> str:
        """One line, e.g. ``"12/96 grasps accessible; removed by block1: 84, table: 30"``."""
        head = f"{self.n_accessible}/{self.n_grasps} grasps accessible"
        if not self.removed_by:
            return head
        parts = [f"{k}: {v}" for k, v in sorted(self.removed_by.items(), key=lambda kv: -kv[1])]
        return f"{head}; removed by " + ", ".join(parts)


def _local_box(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre ``(3,)`` and half extents ``(3,)`` of the axis-aligned bounds of ``vertices``."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    return (lo + hi) / 2.0, (hi - lo) / 2.0


def associate_grasps_report(
    placements: Sequence[Placement],
    grasps: GraspSet,
    gripper: Gripper,
    obstacles: CollisionScene | None = None,
    table: bool = True,
    check_open: bool = True,
    table_tolerance: float = 1e-6,
) -> tuple[list[Placement], list[AssociationReport]]:
    """:func:`associate_grasps` plus, per placement, an :class:`AssociationReport` saying which
    reason (the table or which obstacle) removed how many grasps.

    Method, all batched over placements x grasps with numpy:

    * every gripper part is posed in the world, ``T_world_part = T_world_object @ T_object_tcp
      @ T_tcp_part(width)``, at the grasp's jaw width and, when ``check_open``, fully open
      (only the fingers move, so the fixed parts are tested once);
    * the table (and any half-space body of ``obstacles``) is tested exactly by the lowest
      point of each part along the plane normal: the minimum of a linear function over a mesh
      is reached at a vertex of its convex hull, so the hull vertices give the exact answer
      for convex and non-convex parts alike;
    * other obstacle bodies get a broad phase first: the part's local bounding box, expressed
      in the body's frame, is bounded by an axis-aligned box (centre ``R c + t``, half extents
      ``|R| h``) compared with the body's own (conservative); fcl's narrow phase (box primitives for box
      parts, BVH meshes otherwise) then runs only on the survivors.

    Attribution: the table is tested first and the grasps it removes are not tested against
    mesh or box obstacles; every obstacle is then tested on all the remaining grasps, so a
    grasp blocked by two obstacles counts under both in :attr:`AssociationReport.removed_by`
    (half-space bodies, being cheap, are tested on every grasp).

    Args:
        placements: placements (``T_world_object``), e.g. from :func:`stable_placements`.
        grasps: the object's :class:`~midlevel.grasps.GraspSet`.
        gripper: the :class:`~midlevel.gripper.Gripper` the grasps were planned for.
        obstacles: a :class:`~lowlevel.collision.CollisionScene` of obstacle bodies in the world,
            or ``None``. The object itself must not be one of them.
        table: test against the table plane ``z = 0`` (reported as :data:`TABLE`).
        check_open: also test the hand at ``gripper.max_width``.
        table_tolerance: metres; below the table means ``z < -table_tolerance``.

    Returns:
        ``(placements with grasp_ids filled, reports)``, both in the input order.
    """
    placements = list(placements)
    if not placements:
        return [], []
    if getattr(grasps, "gripper", gripper.name) != gripper.name:
        raise InputError(
            f"grasps were planned for gripper {grasps.gripper!r}, not {gripper.name!r}"
        )
    n = len(grasps)
    P = len(placements)
    T_wo = np.stack([p.T_world_object for p in placements])  # (P, 4, 4)
    T_wt = np.matmul(T_wo[:, None], grasps.T_object_tcp[None])  # (P, n, 4, 4)
    configs = _part_configurations(T_wt, grasps, gripper, check_open)
    lowest = _LowestPoints(gripper.part_hull_vertices())
    hits: dict[tuple[str, bool], np.ndarray] = {}
    if table:
        up = np.array([0.0, 0.0, 1.0])
        for j, T, is_open in configs:
            _mark(hits, TABLE, is_open, lowest.below(T, j, up, -float(table_tolerance) - 1e-300))
    if obstacles is not None and n:
        _obstacle_hits(hits, obstacles, configs, lowest, gripper.part_geometries(), (P, n))
    return _association_reports(placements, hits, n)


def _part_configurations(
    T_wt: np.ndarray, grasps, gripper, check_open: bool
) -> list[tuple[int, np.ndarray, bool]]:
    """Every gripper part posed in the world at the grasps' TCP poses ``T_wt``
    ``(P, n, 4, 4)``: ``(part index, (P, n, 4, 4) poses, open?)``, at each grasp's jaw width
    and, with ``check_open``, the fingers fully open (the fixed parts do not move)."""
    n = len(grasps)
    parts = gripper.parts
    closed = gripper.part_poses(np.asarray(grasps.widths)) if n else np.zeros((0, len(parts), 4, 4))
    configs: list[tuple[int, np.ndarray, bool]] = []  # (part index, (P, n, 4, 4), open?)
    for j in range(len(parts)):
        configs.append((j, np.matmul(T_wt, closed[None, :, j]), False))
    if check_open:
        opened = gripper.part_poses(float(gripper.max_width))
        for j, part in enumerate(parts):
            if part.finger_sign != 0:
                configs.append((j, np.matmul(T_wt, opened[j]), True))
    return configs


def _mark(hits: dict[tuple[str, bool], np.ndarray], reason: str, is_open: bool,
          mask: np.ndarray) -> None:  # fmt: skip
    """Adds the (placement, grasp) pairs ``mask`` to those ``reason`` removes (open or not)."""
    key = (reason, is_open)
    hits[key] = hits.get(key, np.zeros(mask.shape, dtype=bool)) | mask


class _LowestPoints:
    """The lowest points of the gripper parts along a direction, from their convex hulls'
    vertices ``hull_v`` (one ``(h, 3)`` array per part, part frame)."""

    def __init__(self, hull_v: Sequence[np.ndarray]) -> None:
        self.hull_v = hull_v
        self.boxes = [_local_box(V) for V in hull_v]  # the hull's box is the part's
        # per part: the hull vertices nearest to its box's corners, which with the box bound
        # the hull's support from both sides
        signs = np.array(
            [[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float
        )
        self.few = []
        for V, (c, h) in zip(hull_v, self.boxes, strict=True):
            corners = c + signs * h
            nearest = np.argmin(np.linalg.norm(V[None] - corners[:, None], axis=2), 1)
            self.few.append(V[np.unique(nearest)])

    def below(self, T: np.ndarray, j: int, normal: np.ndarray, offset: float) -> np.ndarray:
        """(P, n) bool: some vertex x of part ``j`` at poses ``T`` has normal·x <= offset
        (world frame). The hull's bounding box (whose support is at most the hull's) and a few
        of its vertices (at least) decide most poses; all the hull vertices the others."""
        R = T[..., :3, :3]
        # (P, n, 3): the normal in the part frame (as sums: stacked 3x3 products are slow)
        a = R[..., 0, :] * normal[0] + R[..., 1, :] * normal[1] + R[..., 2, :] * normal[2]
        base = T[..., 0, 3] * normal[0] + T[..., 1, 3] * normal[1] + T[..., 2, 3] * normal[2]
        c, h = self.boxes[j]
        box = a @ c - np.abs(a) @ h + base  # the box's lowest point
        out = np.matmul(a, self.few[j].T).min(axis=-1) + base <= offset
        idx = np.nonzero((box <= offset) & ~out)
        out[idx] = np.matmul(a[idx], self.hull_v[j].T).min(axis=-1) + base[idx] <= offset
        return out


def _obstacle_hits(
    hits: dict[tuple[str, bool], np.ndarray],
    obstacles,
    configs: list[tuple[int, np.ndarray, bool]],
    lowest: _LowestPoints,
    part_geoms: Sequence,
    shape: tuple[int, int],
) -> None:
    """Adds to ``hits`` the (placement, grasp) pairs each body of ``obstacles`` removes (see
    :func:`associate_grasps_report`): a half-space by the parts' lowest points, another body by
    a box test then fcl (not for the pairs the table, or that body, already removes)."""

    # grasps the table removes are not tested against obstacle meshes (the costly part)
    skip = np.zeros(shape, dtype=bool)
    for (reason, _), mask in hits.items():
        if reason == TABLE:
            skip |= mask
    boxes = lowest.boxes
    for name in obstacles.names:
        body = obstacles.body(name)
        T_wb = np.asarray(body.T_world_body, dtype=np.float64)
        hs = halfspace_parameters(body.geometry)
        if hs is not None:
            n_w = T_wb[:3, :3] @ hs[0]
            d_w = hs[1] + n_w @ T_wb[:3, 3]
            for j, T, is_open in configs:
                _mark(hits, name, is_open, lowest.below(T, j, n_w, d_w))
            continue
        lo, hi = geometry_local_aabb(body.geometry)
        pad = 1e-7 + 1e-9 * float(np.max(np.abs(np.concatenate([lo, hi]))))
        T_bw = invert(T_wb)
        for j, T, is_open in configs:
            # the part's local box in the body frame: centre and half extents |R| h
            R_bp = np.matmul(T_bw[:3, :3], T[..., :3, :3])  # (P, n, 3, 3)
            center = np.matmul(R_bp, boxes[j][0]) + (T[..., :3, 3] @ T_bw[:3, :3].T)
            center += T_bw[:3, 3]
            half = np.matmul(np.abs(R_bp), boxes[j][1])
            cand = np.all(center + half >= lo - pad, axis=-1)
            cand &= np.all(center - half <= hi + pad, axis=-1)
            cand &= ~skip
            for key in ((name, False), (name, True)):
                if key in hits:  # already blocked by this body: nothing to learn
                    cand &= ~hits[key]
            idx = np.nonzero(cand)
            if len(idx[0]) == 0:
                continue
            found = collide_poses(part_geoms[j], T[idx], body.geometry, T_wb)
            mask = np.zeros(shape, dtype=bool)
            mask[idx[0][found], idx[1][found]] = True
            _mark(hits, name, is_open, mask)


def _association_reports(
    placements: list[Placement], hits: dict[tuple[str, bool], np.ndarray], n: int
) -> tuple[list[Placement], list[AssociationReport]]:
    """The ``placements`` with the grasps (of ``n``) that no reason of ``hits`` removes, and
    their :class:`AssociationReport`."""
    P = len(placements)
    removed = np.zeros((P, n), dtype=bool)
    for mask in hits.values():
        removed |= mask
    reasons = sorted({r for r, _ in hits})
    out, reports = [], []
    for p, placement in enumerate(placements):
        ids = tuple(int(i) for i in np.flatnonzero(~removed[p]))
        by, open_only = {}, {}
        for r in reasons:
            c = hits.get((r, False), np.zeros((P, n), dtype=bool))[p]
            o = hits.get((r, True), np.zeros((P, n), dtype=bool))[p]
            if (c | o).any():
                by[r] = int((c | o).sum())
            if (o & ~c).any():
                open_only[r] = int((o & ~c).sum())
        out.append(replace(placement, grasp_ids=ids))
        reports.append(AssociationReport(n, ids, by, open_only))
    return out, reports


def associate_grasps(
    placements: Sequence[Placement],
    grasps: GraspSet,
    gripper: Gripper,
    obstacles: CollisionScene | None = None,
    table: bool = True,
    check_open: bool = True,
    table_tolerance: float = 1e-6,
) -> list[Placement]:
    """The same placements with ``grasp_ids`` set to the grasps whose hand touches neither the
    table (``z < -table_tolerance``) nor any obstacle body, at the grasp's jaw width and, when
    ``check_open``, fully open. See :func:`associate_grasps_report` for the method and for the
    reasons grasps were removed."""
    return associate_grasps_report(
        placements, grasps, gripper, obstacles, table, check_open, table_tolerance
    )[0]
