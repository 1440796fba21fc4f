"""Stable placements of an object on a table and the grasps accessible in each (paper IV-B).

The planner works in two steps:

1. :func:`stable_placements` merges the convex hull's nearly coplanar triangles into facets
   (and, on rough surfaces, the facets within a few degrees of a larger one into one support)
   and keeps each support on which the object can stand: its centre of mass projects inside
   the support polygon (the hull vertices within a small tolerance of the plane) with a
   margin that scales with the object (:class:`PlacementParams`). Each placement states
   whether it *holds*: its tipping angle (:mod:`midlevel.stability`) and a drop on a plane in
   MuJoCo (:mod:`midlevel.droptest`); those that do not are listed, never released on;
2. :func:`associate_grasps` (:mod:`midlevel.placement_grasps`) poses every grasp of a
   :class:`~midlevel.grasps.GraspSet` in every placement and keeps those whose hand touches
   neither the table nor the obstacles of a :class:`~lowlevel.collision.CollisionScene`.

:func:`plan_placements` chains them; :func:`~midlevel.resting_poses.placement_at` moves a placement on the table. The
2-D support polygons, their margins and inradii are :mod:`midlevel.polygons`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError, MidLevelError
from midlevel.facet_grouping import _facet_labels, _resting_facets
from midlevel.hull_facets import (
    _cluster_facets,
    _convex_hull,
    _same_face,
    _SupportPolygons,
    _triangle_solid_angles,
)
from midlevel.placement_grasps import (
    TABLE,
    AssociationReport,
    associate_grasps,
    associate_grasps_report,
)
from midlevel.polygons import polygon_inradii, polygon_inradius
from midlevel.resting_poses import _resting_poses
from midlevel.stability import (
    CLUSTER_ANGLE,
    MIN_TIP_ANGLE,
    _judge,
    _tip_angles,
    tip_angle,
    tip_height,
)

if TYPE_CHECKING:
    import trimesh

    from lowlevel.collision import CollisionScene
    from midlevel.grasps import GraspSet
    from midlevel.gripper import Gripper
    from midlevel.objects import ObjectModel

__all__ = [
    "Placement",
    "PlacementParams",
    "AssociationReport",
    "stable_placements",
    "associate_grasps",
    "associate_grasps_report",
    "plan_placements",
    "object_radius",
    "polygon_inradius",
    "polygon_inradii",
    "MIN_MARGIN_FRACTION",
    "ROBUST_MARGIN_FRACTION",
    "SUPPORT_TOL_FRACTION",
    "MAX_SUPPORT_TOL",
    "TABLE",
]

#: Default :attr:`PlacementParams.min_margin` as a fraction of the object's radius
#: (:func:`object_radius`): 40 um for a 40 mm radius. A placement is statically stable when
#: its centre of mass projects inside the support polygon; this floor only absorbs rounding.
MIN_MARGIN_FRACTION = 1e-3
#: Default :attr:`PlacementParams.robust_margin` as a fraction of the object's radius: a margin
#: of 5 % of the radius (1.7 mm for a 40 mm cube) or more makes a placement robust.
ROBUST_MARGIN_FRACTION = 0.05
#: Default :attr:`PlacementParams.support_tol` as a fraction of the object's radius ...
SUPPORT_TOL_FRACTION = 5e-3
#: ... at most this many metres, below the validator's 0.5 mm contact tolerance, so that
#: every vertex the planner counts as a contact is one for the release check too.
MAX_SUPPORT_TOL = 4e-4


@dataclass(frozen=True, eq=False)
class Placement:
    """A stable resting pose of the object on the table plane ``z = 0``.

    Attributes:
        T_world_object: ``(4, 4)`` float, the object pose in the world (metres); by default the
            centre of mass is above the world origin and the support facet lies on ``z = 0``.
        margin: distance (metres) from the centre of mass's projection to the nearest edge of
            the support polygon; larger is more stable.
        grasp_ids: indices into the object's :class:`~midlevel.grasps.GraspSet` of the grasps
            that are accessible (collision-free) in this placement, ascending.
        drop_probability: probability that the object, dropped from a random orientation,
            comes to rest in this placement (quasi-static estimate), in ``[0, 1]``.
        facet_normal: ``(3,)`` float, outward normal of the support facet in the object frame.
        relative_margin: ``margin`` divided by the support polygon's inradius (the largest
            margin any point of the polygon has), in ``(0, 1]``: 1 when the centre of mass
            projects on the polygon's most central point, near 0 close to an edge.
        fragility: ``max(0, 1 - margin / robust_margin)`` in ``[0, 1)``: 0 for a robust
            placement (``margin >= PlacementParams.robust_margin``), towards 1 as the margin
            shrinks; the regrasp graph avoids fragile intermediate placements.
        com_height: metres from the support plane to the centre of mass.
        tip_angle: radians the pose must turn about the nearest support edge to tip, from the
            energy to tip on the support's own hull facets (:func:`~midlevel.stability._tip_angles`):
            ``atan2(margin, com_height)`` for a flat support, less where its facets lie
            deeper than the table (a rough face's merged facets), 0 on a round surface (a
            sphere rolls; a tessellated cylinder's side has one facet's angle, however many
            neighbours its margin counts).
        holds: whether the pose holds: its tipping angle is at least
            :attr:`PlacementParams.min_tip_angle` and, dropped on a plane from it in MuJoCo
            (:mod:`midlevel.droptest`), it stays put. A placement that does not hold is listed
            but never used for a release.
        why: one phrase saying why it holds or not (the tipping angle, margin and height,
            and the drop test's outcome).
        drop_shift, drop_tilt: metres and radians the pose moved in the drop test; ``nan``
            when it was not dropped (its tipping angle already fails, or no drop test).
    """

    T_world_object: np.ndarray
    margin: float
    grasp_ids: tuple[int, ...]
    drop_probability: float = 0.0
    facet_normal: np.ndarray | None = None
    relative_margin: float = 1.0
    fragility: float = 0.0
    com_height: float = float("nan")
    tip_angle: float = float("nan")
    holds: bool = True
    why: str = ""
    drop_shift: float = float("nan")
    drop_tilt: float = float("nan")

    @property
    def tip_height(self) -> float:
        """Metres the centre of mass rises before the pose tips (the energy to tip over the
        weight, :func:`midlevel.stability.tip_height`)."""
        return float(tip_height(self.margin, self.com_height))

    def __post_init__(self) -> None:
        T = np.array(self.T_world_object, dtype=np.float64)
        T.setflags(write=False)
        object.__setattr__(self, "T_world_object", T)
        object.__setattr__(self, "grasp_ids", tuple(int(i) for i in self.grasp_ids))
        if self.facet_normal is not None:
            n = np.array(self.facet_normal, dtype=np.float64)
            n.setflags(write=False)
            object.__setattr__(self, "facet_normal", n)


# --- parameters ------------------------------------------------------------------------------
@dataclass(frozen=True)
class PlacementParams:
    """Parameters of the placement planner (every field enters the cache key).

    Lengths left at ``None`` scale with the object: they are fractions of its radius ``R``
    (:func:`object_radius`, the largest distance from the centre of mass to a hull vertex),
    so the same shape at any size gets the same placements.

    Attributes:
        min_margin: metres; a facet is a stable support when the centre of mass projects
            inside its support polygon at least this far from the nearest edge. ``None``
            (default): ``MIN_MARGIN_FRACTION * R`` (1e-3 R, 40 um at R = 40 mm), i.e. every
            statically stable placement is returned, with its margin.
        robust_margin: metres; a placement with at least this margin is robust
            (:attr:`Placement.fragility` 0). ``None`` (default): ``ROBUST_MARGIN_FRACTION * R``
            (0.05 R, 1.7 mm for a 40 mm cube).
        coplanar_tol: radians; convex-hull triangles whose outward normals lie within this
            angle of a facet's seed triangle (the largest unassigned one) join that facet
            (default 0.02 rad, about 1.1 degrees: scanned faces split by 0.6-1.2 degrees are
            one face).
        support_tol: metres; the support polygon of a facet is the convex hull of every hull
            vertex within this distance of the facet's plane, so the nearly coplanar facets of
            a finely tessellated curved surface support together. ``None`` (default):
            ``min(SUPPORT_TOL_FRACTION * R, MAX_SUPPORT_TOL)`` (0.005 R, at most 0.4 mm:
            exact in proportion up to R = 80 mm, objects about 16 cm long).
        distinct_angle: radians; two stable placements whose support normals lie within this
            angle are one resting pose for planning: only the more robust (larger margin) is
            kept. A finely tessellated curved surface (a cylinder's side, a sphere) has a stable
            facet every few tenths of a degree; without this it would give thousands of
            placements that differ by less than the table's own flatness. Default 0.05 rad
            (about 3 degrees); 0 keeps every facet.
        table: reject grasps whose hand reaches below the table plane ``z = 0``.
        open_width_check: also test the hand fully open (``gripper.max_width``): a grasp is
            kept only when the hand is collision-free at its jaw width *and* fully open, the
            way it approaches and leaves.
        table_tolerance: metres; a hand point is below the table when ``z < -table_tolerance``
            (so fingertips exactly on the table surface are accepted).
        min_tip_angle: radians; a placement holds only when its tipping angle
            (:attr:`Placement.tip_angle`) is at least this (default
            :data:`~midlevel.stability.MIN_TIP_ANGLE`, 5 degrees).
        cluster_angle: radians; hull facets whose normals lie within this angle of a larger
            facet's are one support with it (the facets a rough face's hull forms), its
            support polygon their merged one (default :data:`~midlevel.stability.CLUSTER_ANGLE`,
            4 degrees; at most ``coplanar_tol`` turns it off).
        drop_test: confirm each placement whose tipping angle holds by dropping it on a plane
            in MuJoCo (:mod:`midlevel.droptest`); off, the tipping angle alone decides.
    """

    min_margin: float | None = None
    robust_margin: float | None = None
    coplanar_tol: float = 0.02
    support_tol: float | None = None
    distinct_angle: float = 0.05
    table: bool = True
    open_width_check: bool = True
    table_tolerance: float = 1e-6
    min_tip_angle: float = MIN_TIP_ANGLE
    cluster_angle: float = CLUSTER_ANGLE
    drop_test: bool = True

    def __post_init__(self) -> None:
        for name in ("min_tip_angle", "cluster_angle"):
            value = getattr(self, name)
            if not (0.0 <= value < np.pi / 2):
                raise InputError(f"PlacementParams.{name} must be in [0, pi/2) rad, got {value}")
        for name in ("min_margin", "robust_margin", "support_tol"):
            value = getattr(self, name)
            if value is not None and not (np.isfinite(value) and value >= 0.0):
                raise InputError(f"PlacementParams.{name} must be >= 0 m or None, got {value}")
        if self.robust_margin is not None and self.robust_margin <= 0.0:
            raise InputError(
                f"PlacementParams.robust_margin must be > 0 m, got {self.robust_margin}"
            )
        if not (0.0 <= self.distinct_angle < np.pi / 2):
            raise InputError(
                "PlacementParams.distinct_angle must be in [0, pi/2) rad, got "
                f"{self.distinct_angle}"
            )
        if not (0.0 <= self.coplanar_tol < np.pi / 2):
            raise InputError(
                f"PlacementParams.coplanar_tol must be in [0, pi/2) rad, got {self.coplanar_tol}"
            )
        if not (self.table_tolerance >= 0.0):
            raise InputError(
                f"PlacementParams.table_tolerance must be >= 0 m, got {self.table_tolerance}"
            )

    def min_margin_for(self, radius: float) -> float:
        """The minimum margin (m) for an object of radius ``radius`` (m, :func:`object_radius`)."""
        if self.min_margin is not None:
            return float(self.min_margin)
        return MIN_MARGIN_FRACTION * float(radius)

    def robust_margin_for(self, radius: float) -> float:
        """The robust margin (m) for an object of radius ``radius`` (m)."""
        if self.robust_margin is not None:
            return float(self.robust_margin)
        return ROBUST_MARGIN_FRACTION * float(radius)

    def support_tol_for(self, radius: float) -> float:
        """The support-plane tolerance (m) for an object of radius ``radius`` (m)."""
        if self.support_tol is not None:
            return float(self.support_tol)
        return min(SUPPORT_TOL_FRACTION * float(radius), MAX_SUPPORT_TOL)


def object_radius(vertices: np.ndarray, center_of_mass: np.ndarray | Sequence[float]) -> float:
    """The object's size for the scaled defaults of :class:`PlacementParams`: the largest
    distance (m) from ``center_of_mass`` (3,) to one of ``vertices`` (n, 3), both in the
    object frame (independent of the frame's orientation)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(center_of_mass, dtype=np.float64).reshape(3)
    if len(v) == 0:
        raise InputError("object_radius needs at least one vertex")
    return float(np.sqrt(np.max(np.sum((v - c) ** 2, axis=1))))


# --- stable placements -----------------------------------------------------------------------
def _object_mesh(obj: ObjectModel) -> trimesh.Trimesh:
    mesh = getattr(obj, "mesh", None)
    if mesh is None or len(getattr(mesh, "faces", ())) == 0:
        raise InputError(
            f"object {getattr(obj, 'name', obj)!r} has no mesh to compute placements from"
        )
    return mesh


def stable_placements(obj: ObjectModel, params: PlacementParams | None = None) -> list[Placement]:
    """The statically stable resting poses of ``obj`` on a horizontal table (paper IV-B).

    The convex hull's triangles are merged into facets: triangles are taken largest first and
    each unassigned one seeds a facet that collects every unassigned triangle whose normal is
    within ``params.coplanar_tol`` of the seed's (on a convex hull, equal normals mean the same
    face, so no adjacency test is needed). A facet's plane has the area-weighted mean normal
    ``n`` and touches the hull (offset ``max n·v`` over the hull vertices), so in the placement
    no vertex is below ``z = 0``. Its support polygon is the 2-D convex hull, projected on that
    plane, of every hull vertex within the support tolerance of it
    (:meth:`PlacementParams.support_tol_for`): what stands on the table when the facet is put
    down, including the neighbouring facets of a finely tessellated curved surface. The facet
    is stable when the centre of mass projects inside the polygon with
    ``margin >= min_margin`` (:meth:`PlacementParams.min_margin_for`, by default a thousandth
    of the object's radius, so every statically stable placement is returned); each placement
    states its margin in metres, relative to the polygon's inradius, and its fragility
    (relative to :meth:`PlacementParams.robust_margin_for`).

    ``drop_probability`` is a quasi-static estimate: the solid angle the facet's own triangles
    subtend at the centre of mass (the share of drop directions whose ray from the centre of
    mass exits through that facet), normalised over the stable facets so that they sum to 1.
    Facets are taken largest first; one whose normal lies within
    :attr:`PlacementParams.distinct_angle` of a stable facet already taken is that resting pose
    (a finely tessellated curved surface), whether it is stable or not: its solid angle goes
    to that placement (to the one whose normal is closest when there are several).

    Each placement has the support facet on ``z = 0``, the centre of mass straight above the
    world origin and the yaw fixed so that the object's x axis, projected on the table, points
    along world +x (its y axis when x is within about 25 degrees of the facet normal).
    Placements are sorted by drop probability, then margin (both descending), then by the
    facet normal, with values rounded so that the order is reproducible.

    Args:
        obj: an :class:`~midlevel.objects.ObjectModel` (``mesh``, ``center_of_mass``).
        params: planner parameters, defaults to :class:`PlacementParams()`.

    Returns:
        The stable placements with empty ``grasp_ids``.

    Raises:
        InputError: the object has no usable mesh (e.g. flat, so it has no convex hull).
        MidLevelError: no facet of the hull is stable.
    """
    params = PlacementParams() if params is None else params
    vertices, faces, normals, areas, com = _object_hull(obj)
    radius = object_radius(vertices, com)
    min_margin = params.min_margin_for(radius)
    robust_margin = params.robust_margin_for(radius)
    support_tol = params.support_tol_for(radius) + 1e-9 * radius  # rounding of n·v

    labels, N, facet_area, omega, usable, tol = _supports(
        vertices, faces, normals, areas, com, support_tol, params
    )
    n_facets = len(N)
    # facets largest first; with distinct_angle, a facet within it of a stable facet already
    # kept is that resting pose (its drop probability goes to it), stable or not
    order = np.lexsort((np.arange(n_facets), -np.round(facet_area, 15)))
    order = order[usable[order]]
    facet_normals = N[order]
    tol = tol[order]
    kept, merged, into, offsets, polygons, counts, margins = _resting_supports(
        obj, vertices, faces, labels, n_facets, order, facet_normals, tol, com, radius,
        support_tol, min_margin, params,
    )  # fmt: skip
    inradii = polygon_inradii(polygons, counts)
    solid_angles = omega[order[kept]]
    np.add.at(solid_angles, into, omega[order[merged]])  # in the order of the facets
    relative = np.where(
        inradii > 0, np.minimum(margins / np.where(inradii > 0, inradii, 1.0), 1.0), 1.0
    )
    fragility = np.maximum(0.0, 1.0 - margins / robust_margin)
    normals_kept = facet_normals[kept]
    supports = order[kept]
    if params.cluster_angle > params.coplanar_tol and len(kept) > 1:
        columns: tuple[np.ndarray, ...] = (
            normals_kept,
            offsets,
            margins,
            solid_angles,
            relative,
            fragility,
        )
        supports, labels, columns = _merge_same_faces(
            vertices, faces, labels, n_facets, supports, tol[kept], columns, support_tol, params
        )
        normals_kept, offsets, margins, solid_angles, relative, fragility = columns
    tips = _tip_angles(vertices, faces, labels, supports, normals_kept, com)
    placements = _placements(
        normals_kept, offsets, margins, solid_angles, relative, fragility, com, tips
    )
    return _judge(obj, placements, params, vertices)


def _object_hull(
    obj: ObjectModel,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The convex hull of ``obj``'s mesh (:func:`~midlevel.hull_facets._convex_hull`:
    vertices, faces, unit normals, areas) and its centre of mass ``(3,)``.

    Raises:
        InputError: no mesh, no convex hull (flat or degenerate), or a centre of mass that
            is not finite.
    """
    mesh = _object_mesh(obj)
    try:
        vertices, faces, normals, areas = _convex_hull(np.asarray(mesh.vertices, dtype=np.float64))
    except Exception as exc:  # qhull refuses flat or degenerate input
        raise InputError(
            f"object {getattr(obj, 'name', '?')!r}: cannot compute its convex hull ({exc})"
        ) from None
    if len(faces) < 4:
        raise InputError(f"object {getattr(obj, 'name', '?')!r}: degenerate convex hull")
    com = np.asarray(obj.center_of_mass, dtype=np.float64).reshape(3)
    if not np.all(np.isfinite(com)):
        raise InputError(f"object {getattr(obj, 'name', '?')!r}: its centre of mass is not finite")
    return vertices, faces, normals, areas, com


def _supports(
    vertices: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray,
    areas: np.ndarray,
    com: np.ndarray,
    support_tol: float,
    params: PlacementParams,
) -> tuple[np.ndarray, ...]:
    """The supports of the hull ``(vertices, faces)`` (triangle unit ``normals`` and
    ``areas``): its nearly coplanar triangles merged into facets (``params.coplanar_tol``),
    then a rough face's facets into one support (``params.cluster_angle``,
    :func:`~midlevel.hull_facets._cluster_facets`). Returns ``(labels (m,), N (f, 3),
    area (f,), omega (f,), usable (f,), tol (f,))``: each triangle's support, each support's
    resting normal, area, solid angle at the centre of mass ``com``, whether its normal is
    defined, and its support-plane tolerance (m)."""
    labels, n_facets = _facet_labels(normals, areas, params.coplanar_tol)
    # facet planes (area-weighted mean normals), areas and solid angles at the centre of mass
    # (sums over their triangles, Van Oosterom-Strackee per triangle, in one batch)
    weighted = areas[:, None] * normals
    N = np.stack([np.bincount(labels, weighted[:, i], n_facets) for i in range(3)], axis=1)
    lengths = np.linalg.norm(N, axis=1)
    usable = lengths >= 1e-15
    N[usable] /= lengths[usable, None]
    facet_area = np.bincount(labels, weights=areas, minlength=n_facets)
    omega = np.bincount(labels, weights=_triangle_solid_angles(vertices, faces, com),
                        minlength=n_facets)  # fmt: skip
    tol = np.full(n_facets, support_tol)
    if params.cluster_angle > params.coplanar_tol and n_facets > 1:
        labels, N, facet_area, omega, usable, tol = _cluster_facets(
            vertices, faces, labels, N, facet_area, omega, usable, support_tol,
            params.cluster_angle, com,
        )  # fmt: skip
    return labels, N, facet_area, omega, usable, tol


def _resting_supports(
    obj,
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    n_facets: int,
    order: np.ndarray,
    facet_normals: np.ndarray,
    tol: np.ndarray,
    com: np.ndarray,
    radius: float,
    support_tol: float,
    min_margin: float,
    params: PlacementParams,
) -> tuple[np.ndarray, ...]:
    """Of the ``n_facets`` supports of the triangles' ``labels``, those of ``order`` (largest first; their unit ``facet_normals`` and polygon
    tolerances ``tol``, in that order) that are distinct resting poses
    (:func:`~midlevel.facet_grouping._resting_facets`): stable, with a support polygon
    holding the centre of mass ``com`` with ``margin >= min_margin``, and not within
    ``params.distinct_angle`` of one kept before. Returns ``(kept, merged, into, offsets,
    polygons, counts, margins)``: the positions of the kept and the merged supports, the kept
    one each merged one goes to, and the kept supports' plane offsets, support polygons
    (:func:`~midlevel.polygons.polygon_inradii` layout) and margins.

    Raises:
        MidLevelError: no support is stable.
    """
    some_triangle = np.empty(n_facets, dtype=np.int64)
    some_triangle[labels] = np.arange(len(labels))
    # one hull vertex on each facet plane: its height is a lower bound of the plane's offset
    lower = np.einsum("ij,ij->i", vertices[faces[some_triangle[order], 0]], facet_normals)
    support = _SupportPolygons(vertices, com, radius, support_tol)
    evaluated: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def stable(pos: np.ndarray) -> np.ndarray:
        offsets, polygons, counts, margins = support(facet_normals[pos], lower[pos], tol[pos])
        evaluated.append((pos, offsets, polygons, counts, margins))
        return margins >= min_margin

    cos = np.cos(params.distinct_angle) if params.distinct_angle > 0 else np.inf
    kept, merged, into = _resting_facets(facet_normals, cos, stable)
    if not len(kept):
        raise MidLevelError(
            f"object {getattr(obj, 'name', '?')!r}: no stable placement (no convex-hull facet "
            f"holds the centre of mass with margin >= {min_margin:g} m)"
        )
    # what was evaluated (each facet once, batches not in order), for the kept facets in order
    pos, offsets, polygons, counts, margins = (
        np.concatenate(x) for x in zip(*evaluated, strict=True)
    )
    take = np.argsort(pos)[np.searchsorted(np.sort(pos), kept)]
    first = (np.cumsum(counts) - counts)[take]
    offsets, margins, counts = offsets[take], margins[take], counts[take]
    polygons = polygons[
        np.repeat(first - (np.cumsum(counts) - counts), counts) + np.arange(counts.sum())
    ]
    return kept, merged, into, offsets, polygons, counts, margins


def _merge_same_faces(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    n_facets: int,
    supports: np.ndarray,
    tols: np.ndarray,
    columns: tuple[np.ndarray, ...],
    support_tol: float,
    params: PlacementParams,
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
    """The kept ``supports`` (among ``n_facets``; their polygon tolerances ``tols``) with those that are one rough
    face with an earlier one (:func:`~midlevel.hull_facets._same_face`) merged into it: its
    solid angle (``columns[3]``) added to that one's. ``columns`` are the kept supports'
    ``(normals, offsets, margins, solid_angles, relative, fragility)``. Returns the remaining
    supports, the triangle ``labels`` with one face's supports relabelled as one (one polygon
    for the tipping angle) and the remaining rows of ``columns``."""
    normals_kept, offsets = columns[0], columns[1]
    into = _same_face(vertices, faces, labels, supports, normals_kept, offsets,
                      tols, 2.0 * params.cluster_angle, support_tol)  # fmt: skip
    own = into == np.arange(len(supports))
    if not own.all():
        solid_angles = columns[3]
        np.add.at(solid_angles, into[~own], solid_angles[~own])
        columns = tuple(x[own] for x in columns)
    # one face's supports are one polygon for the tipping angle
    relabel = np.arange(n_facets)
    relabel[supports] = supports[into]
    return supports[own], relabel[labels], columns


def _placements(
    normals: np.ndarray,
    offsets: np.ndarray,
    margins: np.ndarray,
    solid_angles: np.ndarray,
    relative: np.ndarray,
    fragility: np.ndarray,
    com: np.ndarray,
    tips: np.ndarray | None = None,
) -> list[Placement]:
    """The placements of the kept facets, from their normals ``(k, 3)`` and their plane
    offsets, margins, solid angles, relative margins and fragilities ``(k,)`` (``com``: the
    centre of mass ``(3,)``), with drop probabilities from the solid angles, sorted (see
    :func:`stable_placements`)."""
    total = sum(solid_angles.tolist())
    k = len(normals)
    drop = solid_angles / total if total > 0 else np.full(k, 1.0 / k)
    poses = _resting_poses(normals, offsets, com)
    heights = offsets - normals @ com
    angles = tip_angle(margins, heights)
    if tips is not None:  # the energy to tip, on the supports' own facets (at most the above)
        angles = np.minimum(angles, tips)
    placements = [
        Placement(T_world_object=T, margin=m, grasp_ids=(), drop_probability=p, facet_normal=n,
                  relative_margin=r, fragility=f, com_height=h, tip_angle=a)
        for T, m, p, n, r, f, h, a in zip(poses, margins.tolist(), drop.tolist(), normals,
                                          relative.tolist(), fragility.tolist(), heights.tolist(),
                                          angles.tolist(), strict=True)
    ]  # fmt: skip
    keys = [
        (-round(p, 9), -round(m, 9), tuple(n))
        for p, m, n in zip(
            drop.tolist(), margins.tolist(), np.round(normals, 6).tolist(), strict=True
        )
    ]
    return [placements[i] for i in sorted(range(k), key=keys.__getitem__)]


def plan_placements(
    obj: ObjectModel,
    grasps: GraspSet,
    gripper: Gripper,
    obstacles: CollisionScene | None = None,
    params: PlacementParams | None = None,
) -> list[Placement]:
    """:func:`stable_placements` followed by :func:`associate_grasps` (paper IV-B)."""
    params = PlacementParams() if params is None else params
    return associate_grasps(
        stable_placements(obj, params),
        grasps,
        gripper,
        obstacles,
        table=params.table,
        check_open=params.open_width_check,
        table_tolerance=params.table_tolerance,
    )
