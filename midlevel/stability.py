"""When a resting pose holds: the tipping criterion and the surface noise of a mesh.

An object resting on a support tips over an edge of its support polygon when it is turned
about that edge until its centre of mass is above it. With ``m`` the margin (the distance from
the centre of mass's projection to the nearest edge) and ``h`` the height of the centre of
mass above the support, that takes a turn of :func:`tip_angle` ``atan(m / h)`` and lifts the
centre of mass by :func:`tip_height` ``sqrt(m^2 + h^2) - h`` (the energy to tip, divided by
the weight). Both are relative to the object's proportions, not its size: a margin of 3 mm
holds a 6 mm thick spanner on its edge badly (2.3 degrees) and a 20 mm cube well.

A pose *holds* when its tipping angle is at least :data:`MIN_TIP_ANGLE`: a release that is
off by the physics check's own tolerance (5 degrees) still falls back. The placement planner
(:mod:`midlevel.placements`) lists every statically stable pose and marks those that hold
by this rule and by a drop in MuJoCo (:mod:`midlevel.droptest`); the start and goal checks
(``tamp.core.task_checks``) use the same rule for goals.

Scanned and printed surfaces are rough: the convex hull of a noisy face is a cluster of hull
facets whose normals scatter by a few degrees. The placement planner takes the hull facets
within :data:`CLUSTER_ANGLE` of a larger one as one support, measured on their merged support
polygon: an object rocks between them by less than that, which is no tipping.

For the placement planner, :func:`_tip_angles` measures the tipping angles of supports on
their own hull facets and :func:`_judge` marks which placements hold (the tipping angle, then
the drop test).
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING, overload

import numpy as np

from midlevel.hull_facets import _plane_bases, _support_points
from midlevel.polygons import convex_polygons_2d, polygon_margins

if TYPE_CHECKING:
    from midlevel.placements import Placement, PlacementParams

__all__ = [
    "MIN_TIP_ANGLE",
    "CLUSTER_ANGLE",
    "tip_angle",
    "tip_height",
    "required_margin",
]

#: Smallest tipping angle (radians, 5 degrees) of a pose that holds.
MIN_TIP_ANGLE = float(np.radians(5.0))
#: Hull facets of a noisy face are one support when their normals lie within this angle
#: (radians, 4 degrees, below :data:`MIN_TIP_ANGLE`: rocking within one support is never
#: counted as a margin against tipping, so a rough sphere still holds nowhere).
CLUSTER_ANGLE = float(np.radians(4.0))


@overload
def tip_angle(margin: float, height: float) -> float: ...
@overload
def tip_angle(margin: np.ndarray, height: np.ndarray | float) -> np.ndarray: ...
@overload
def tip_angle(margin: float, height: np.ndarray) -> np.ndarray: ...
def tip_angle(margin: np.ndarray | float, height: np.ndarray | float) -> np.ndarray | float:
    """Radians the pose must turn about the nearest support edge before it tips:
    ``atan2(margin, height)`` of the margin (m, negative outside the polygon) and the centre
    of mass's height above the support (m), elementwise."""
    return np.arctan2(np.asarray(margin, dtype=np.float64), np.asarray(height, dtype=np.float64))


@overload
def tip_height(margin: float, height: float) -> float: ...
@overload
def tip_height(margin: np.ndarray, height: np.ndarray | float) -> np.ndarray: ...
@overload
def tip_height(margin: float, height: np.ndarray) -> np.ndarray: ...
def tip_height(margin: np.ndarray | float, height: np.ndarray | float) -> np.ndarray | float:
    """Metres the centre of mass rises before the pose tips (the energy to tip over the
    weight): ``sqrt(margin^2 + height^2) - height`` for a margin >= 0, else 0, elementwise."""
    m = np.maximum(np.asarray(margin, dtype=np.float64), 0.0)
    h = np.asarray(height, dtype=np.float64)
    return np.hypot(m, h) - h


@overload
def required_margin(height: float, min_angle: float = ...) -> float: ...
@overload
def required_margin(height: np.ndarray, min_angle: float = ...) -> np.ndarray: ...
def required_margin(
    height: np.ndarray | float, min_angle: float = MIN_TIP_ANGLE
) -> np.ndarray | float:
    """The margin (m) a pose whose centre of mass is ``height`` m above its support needs to
    hold: ``height * tan(min_angle)``, elementwise."""
    return np.asarray(height, dtype=np.float64) * np.tan(float(min_angle))


def _tip_angles(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    supports: np.ndarray,
    normals: np.ndarray,
    com: np.ndarray,
) -> np.ndarray:
    """``(k,)`` tipping angles (rad) of the supports resting on their planes (unit
    ``normals`` ``(k, 3)``, the vertices of their own hull triangles, ``labels ==
    supports[i]``), from the energy to tip: to tip over an edge of the support's polygon the
    centre of mass must rise from its height ``h`` above the table to its distance ``r``
    from that edge, the line through the edge's two vertices, which lie as deep below the
    resting plane as they do (a rough face's merged facets are not all on the table). The
    angle is ``acos(h / r)`` of the edge of the smallest ``r``, 0 when ``r <= h`` (the object
    rolls from facet to facet with no energy to spare: a sphere). For a flat support it is
    ``atan(margin / h)``; a curved surface's neighbouring facets do not count: a tessellated
    cylinder's side has the tipping angle of one facet."""
    P = _support_points(vertices, faces, labels, supports)  # (k, w, 3)
    u, v = _plane_bases(normals)
    A, B = np.einsum("kwj,kj->kw", P, u), np.einsum("kwj,kj->kw", P, v)
    heights = np.einsum("kwj,kj->kw", P, normals)
    offset = heights.max(axis=1)
    depth = offset[:, None] - heights  # >= 0: how far above the table each vertex is
    polygons, counts = convex_polygons_2d(A, B)
    k = len(supports)
    owner = np.repeat(np.arange(k), counts)
    # each polygon vertex's depth: the shallowest support point at those coordinates
    keys = np.stack([np.repeat(np.arange(k), P.shape[1]).astype(np.float64),
                     np.round(A, 12).ravel(), np.round(B, 12).ravel()], axis=1)  # fmt: skip
    wanted = np.stack([owner.astype(np.float64), polygons[:, 0], polygons[:, 1]], axis=1)
    table = np.ascontiguousarray(keys).view(np.dtype((np.void, 24))).ravel()
    probe = np.ascontiguousarray(wanted).view(np.dtype((np.void, 24))).ravel()
    unique, inverse = np.unique(table, return_inverse=True)
    shallow = np.full(len(unique), np.inf)
    np.minimum.at(shallow, inverse.ravel(), depth.ravel())
    at = np.clip(np.searchsorted(unique, probe), 0, len(unique) - 1)
    found = unique[at] == probe
    d = np.where(found, shallow[at], 0.0)
    # the edges: each polygon vertex to the next of the same polygon
    starts = np.cumsum(counts) - counts
    following = np.arange(1, len(polygons) + 1)
    closed = counts > 0
    following[(starts + counts - 1)[closed]] = starts[closed]
    p3 = np.column_stack([polygons, d])
    q3 = p3[following]
    c = np.column_stack([u @ com, v @ com, offset - normals @ com])  # (k, 3), height above
    rel = c[owner] - p3
    edge = q3 - p3
    length = np.linalg.norm(edge, axis=1)
    ok = length > 1e-15
    along = np.einsum("ij,ij->i", rel, edge) / np.where(ok, length * length, 1.0)
    r = np.linalg.norm(rel - along[:, None] * edge, axis=1)
    r = np.where(ok, r, np.inf)
    nearest = np.full(k, np.inf)
    np.minimum.at(nearest, owner, r)
    h = c[:, 2]
    # the centre of mass's projection outside the polygon: no support to tip from
    inside = polygon_margins(polygons, counts, c[:, :2]) >= 0.0
    angle = np.where(
        nearest > h, np.arccos(np.clip(h / np.where(nearest > h, nearest, 1.0), -1.0, 1.0)), 0.0
    )
    return np.where(inside & (counts >= 3), angle, 0.0)


def _judge(
    obj, placements: list[Placement], params: PlacementParams, hull: np.ndarray
) -> list[Placement]:
    """``placements`` with :attr:`~midlevel.placements.Placement.holds` and
    :attr:`~midlevel.placements.Placement.why` set: the
    tipping angle against ``params.min_tip_angle`` and, for those it passes, the drop test
    (all poses in one MuJoCo model of the object's convex hull ``hull`` ``(n, 3)``,
    :func:`midlevel.droptest.drop_test`)."""
    angles = np.array([p.tip_angle for p in placements])
    passing = np.flatnonzero(angles >= params.min_tip_angle)
    dropped = None
    if params.drop_test and len(passing):
        # heavy: mujoco (the drop test), only when placements are drop-tested
        from midlevel.droptest import drop_test, mass_properties

        poses = np.stack([placements[i].T_world_object for i in passing])
        dropped = drop_test(hull, mass_properties(obj.mesh), poses)
    out = []
    need = np.degrees(params.min_tip_angle)
    for i, p in enumerate(placements):
        geometry = (
            f"tipping angle {np.degrees(p.tip_angle):.1f}° (margin "
            f"{1000 * np.tan(p.tip_angle) * p.com_height:.1f} mm, centre of mass "
            f"{1000 * p.com_height:.1f} mm high)"
        )
        if angles[i] < params.min_tip_angle:
            out.append(replace(p, holds=False, why=f"{geometry} below {need:g}°"))
            continue
        if dropped is None:
            out.append(replace(p, holds=True, why=geometry))
            continue
        j = int(np.searchsorted(passing, i))
        holds = bool(dropped.holds[j])
        why = f"{geometry}; dropped: {dropped.describe(j)}"
        out.append(replace(p, holds=holds, why=why, drop_shift=float(dropped.shift[j]),
                           drop_tilt=float(dropped.tilt[j])))  # fmt: skip
    return out
