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

:func:`plan_placements` chains them; :func:`placement_at` moves a placement on the table. The
2-D support polygons, their margins and inradii are :mod:`midlevel.polygons`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace
from itertools import chain

import numpy as np

from lowlevel.errors import InputError, MidLevelError
from lowlevel.transform import make_transform, rotation_about_axis
from midlevel.placement_grasps import (
    TABLE,
    AssociationReport,
    associate_grasps,
    associate_grasps_report,
)
from midlevel.polygons import (
    _convex_polygon_2d,
    _convex_polygons_2d,
    _padded_chunks,
    _polygon_margin,
    _polygon_margins,
    polygon_inradii,
    polygon_inradius,
)
from midlevel.stability import CLUSTER_ANGLE, MIN_TIP_ANGLE, tip_angle, tip_height

__all__ = [
    "Placement",
    "PlacementParams",
    "AssociationReport",
    "stable_placements",
    "associate_grasps",
    "associate_grasps_report",
    "plan_placements",
    "placement_at",
    "resting_margin",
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
            energy to tip on the support's own hull facets (:func:`_tip_angles`):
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

    def to_json(self) -> dict:
        return {
            "pose": self.T_world_object.tolist(),
            "margin": float(self.margin),
            "relative_margin": float(self.relative_margin),
            "fragility": float(self.fragility),
            "drop_probability": float(self.drop_probability),
            "com_height": float(self.com_height),
            "tip_angle_deg": float(np.degrees(self.tip_angle)),
            "holds": bool(self.holds),
            "why": self.why,
            "grasps": list(self.grasp_ids),
        }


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


def object_radius(vertices: np.ndarray, center_of_mass: Sequence[float]) -> float:
    """The object's size for the scaled defaults of :class:`PlacementParams`: the largest
    distance (m) from ``center_of_mass`` (3,) to one of ``vertices`` (n, 3), both in the
    object frame (independent of the frame's orientation)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    c = np.asarray(center_of_mass, dtype=np.float64).reshape(3)
    if len(v) == 0:
        raise InputError("object_radius needs at least one vertex")
    return float(np.sqrt(np.max(np.sum((v - c) ** 2, axis=1))))


# --- stable placements -----------------------------------------------------------------------
def _resting_poses(n: np.ndarray, offsets: np.ndarray, com: np.ndarray) -> np.ndarray:
    """``T_world_object`` ``(k, 4, 4)`` with the object's support planes ``n . x = offset``
    (``n`` ``(k, 3)`` unit, ``offsets`` ``(k,)``) on ``z = 0``, ``n`` pointing down, the centre
    of mass ``(3,)`` above the origin and the yaw fixed so that the object's x axis (its y axis
    when x is within ~25 degrees of ``n``) points along world +x once projected on the table."""
    axis = np.zeros_like(n)
    along_x = np.abs(n[:, 0]) < 0.9
    axis[along_x, 0] = 1.0
    axis[~along_x, 1] = 1.0
    x_w = axis - np.einsum("ij,ij->i", axis, n)[:, None] * n
    x_w /= np.sqrt(np.einsum("ij,ij->i", x_w, x_w))[:, None]
    z_w = -n
    R = np.stack([x_w, np.cross(z_w, x_w), z_w], axis=1)  # rows: world axes in object coordinates
    t = -R @ com
    t[:, 2] = offsets  # lowest point of the object: -max(n·v) + offset = 0
    return make_transform(R, t)


def _object_mesh(obj):
    mesh = getattr(obj, "mesh", None)
    if mesh is None or len(getattr(mesh, "faces", ())) == 0:
        raise InputError(
            f"object {getattr(obj, 'name', obj)!r} has no mesh to compute placements from"
        )
    return mesh


def _convex_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The convex hull of ``points`` ``(n, 3)`` as the triangles ``trimesh.convex.convex_hull``
    makes of it: ``(vertices (v, 3), faces (m, 3) int64, normals (m, 3), areas (m,))``.

    qhull (``QbB Pp Qt``, retried with ``QJ``) gives the triangles; the vertices are the points
    they use, in the points' order; triangles whose edge cross product is within trimesh's
    zero tolerance are dropped; each is wound so that its normal points out of the hull (the
    side of qhull's facet plane); normals and areas are computed the way trimesh computes
    them, so they are the same numbers."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        qhull = ConvexHull(points, qhull_options="QbB Pp Qt")
    except QhullError:
        qhull = ConvexHull(points, qhull_options="QJ")
    used = np.zeros(len(points), dtype=bool)
    used[qhull.simplices] = True
    faces = (np.cumsum(used) - 1)[qhull.simplices]
    vertices = points[used]
    crosses = _edge_crosses(vertices[faces])
    norms = np.sqrt(np.dot(crosses * crosses, [1.0, 1.0, 1.0]))
    valid = norms > 100.0 * np.finfo(np.float64).resolution
    faces, crosses, norms = faces[valid], crosses[valid], norms[valid]
    backwards = np.einsum("ij,ij->i", crosses, qhull.equations[valid, :3]) < 0.0
    normals = crosses * (norms**-1.0)[:, None]
    normals[backwards] *= -1.0
    faces[backwards] = faces[backwards, ::-1]
    crosses[backwards] = _edge_crosses(vertices[faces[backwards]])
    areas = np.sqrt((crosses**2).sum(axis=1)) / 2.0
    return vertices, faces, normals, areas


def _edge_crosses(triangles: np.ndarray) -> np.ndarray:
    """``(m, 3)`` cross products ``(b - a) x (c - b)`` of triangles ``(m, 3, 3)`` ``(a, b, c)``."""
    e = triangles[:, 1:] - triangles[:, :2]
    (x0, y0, z0), (x1, y1, z1) = e[:, 0].T, e[:, 1].T
    return np.stack([y0 * z1 - z0 * y1, z0 * x1 - x0 * z1, x0 * y1 - y0 * x1], axis=1)


def _facet_labels(normals: np.ndarray, areas: np.ndarray, tol: float) -> tuple[np.ndarray, int]:
    """Facet label ``(m,)`` int of every hull triangle and the number of facets: triangles are
    taken largest first and each unlabelled one seeds a facet of every unlabelled triangle
    whose unit normal ``(m, 3)`` lies within ``tol`` radians of its own; facets are numbered
    in the order of their seeds.

    The triangles are ranked largest first (ties by index), so that a seed claims only
    triangles ranked after it (those before are labelled already). When the close pairs are
    few enough to list (a grid bound on their number), they come from a k-d tree of the
    normals and the seeds are one pass over the ranks; otherwise (large flat facets of many
    equal normals) the candidates of a batch of possible seeds are queried at a time.
    """
    from scipy.spatial import cKDTree

    m = len(normals)
    cos_tol = np.cos(tol)
    radius = float(np.sqrt(max(0.0, 2.0 - 2.0 * cos_tol))) + 1e-9  # chord of the angle tol
    order = np.argsort(-areas, kind="stable")
    ranked = normals[order]
    tree = cKDTree(ranked, balanced_tree=False)
    own = np.einsum("ij,ij->i", ranked, ranked) >= cos_tol  # a zero normal seeds no triangle
    if _close_pair_bound(ranked, radius) <= _LISTED_PAIRS:
        pairs = tree.query_pairs(radius, output_type="ndarray")  # rank i < rank j
        a, b = pairs[:, 0], pairs[:, 1]
        x, y, z = ranked.T.copy()
        dots = (x[a] * x[b] + y[a] * y[b]) + z[a] * z[b]
        close = dots >= cos_tol
        # within rounding of the threshold, the products as einsum sums them decide
        unsure = np.flatnonzero(np.abs(dots - cos_tol) <= _DOT_ROUNDING)
        close[unsure] = np.einsum("ij,ij->i", ranked[a[unsure]], ranked[b[unsure]]) >= cos_tol
        first, later = np.divmod(np.sort(a[close].astype(np.int64) * m + b[close]), m)
        bounds = [0, *np.cumsum(np.bincount(first, minlength=m)).tolist()]
        later = later.tolist()  # the close triangles ranked after each, by rank
        label = [-1] * m
        n_facets = 0
        for t, is_own in enumerate(own.tolist()):
            if label[t] >= 0:
                continue
            if is_own:
                label[t] = n_facets
            for j in later[bounds[t] : bounds[t + 1]]:
                if label[j] < 0:
                    label[j] = n_facets
            n_facets += 1
        ranked_labels = np.array(label, dtype=np.int64)
    else:
        ranked_labels, n_facets = _greedy_facet_labels(tree, ranked, own, radius, cos_tol)
    labels = np.empty(m, dtype=np.int64)
    labels[order] = ranked_labels
    return labels, n_facets


#: Close pairs of normals, as bounded by :func:`_close_pair_bound`, up to which they are listed
#: at once (about 50 bytes each while listed, and the true number is far below the bound).
_LISTED_PAIRS = 1 << 24


def _close_pair_bound(points: np.ndarray, radius: float) -> int:
    """An upper bound on the number of pairs of ``points`` ``(m, 3)`` within ``radius``:
    ``27 sum n^2`` over grid cells of side ``radius`` (a close pair lies in one cell or two
    neighbouring ones). Cells are told apart by a hash, which can only merge them."""
    cells = np.floor(points / radius).astype(np.int64).astype(np.uint64)
    key = cells[:, 0] * np.uint64(0x9E3779B97F4A7C15)
    key = (key ^ cells[:, 1]) * np.uint64(0xBF58476D1CE4E5B9)
    key = (key ^ cells[:, 2]) * np.uint64(0x94D049BB133111EB)
    _, per_cell = np.unique(key, return_counts=True)
    return 27 * int(np.sum(per_cell.astype(np.int64) ** 2))


def _greedy_facet_labels(tree, ranked: np.ndarray, own: np.ndarray, radius: float,
                         cos_tol: float) -> tuple[np.ndarray, int]:  # fmt: skip
    """The labels ``(m,)`` of :func:`_facet_labels` by rank, and the number of facets, for
    normals ``ranked`` ``(m, 3)`` (in ``tree``) whose close pairs are too many to list: the
    k-d tree is queried for a batch of unlabelled triangles at a time (at most ~2 M
    neighbours), and each that is still unlabelled in turn seeds a facet."""
    m = len(ranked)
    labels = np.full(m, -1, dtype=np.int64)
    n_facets = 0
    at = 0
    while at < m:
        pos = at + np.flatnonzero(labels[at : at + 1024] < 0)
        if len(pos) == 0:
            at += 1024
            continue
        counts = tree.query_ball_point(ranked[pos], radius, return_length=True)
        pos = pos[: max(1, int(np.searchsorted(np.cumsum(counts), 1 << 21)))]
        lists = tree.query_ball_point(ranked[pos], radius)
        sizes = np.array([len(x) for x in lists], dtype=np.int64)
        near = np.concatenate([np.asarray(x, dtype=np.int64) for x in lists])
        seed_of = np.repeat(pos, sizes)
        keep = np.einsum("ij,ij->i", ranked[near], ranked[seed_of]) >= cos_tol
        sizes = np.add.reduceat(keep, np.cumsum(sizes) - sizes)
        near = near[keep]
        offsets = np.cumsum(sizes) - sizes
        for seed, lo, n in zip(pos.tolist(), offsets.tolist(), sizes.tolist(), strict=True):
            if labels[seed] >= 0:
                continue
            members = near[lo : lo + n]
            labels[members[labels[members] < 0]] = n_facets
            n_facets += 1
        at = int(pos[-1]) + 1
    return labels, n_facets


def stable_placements(obj, params: PlacementParams | None = None) -> list[Placement]:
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
    radius = object_radius(vertices, com)
    min_margin = params.min_margin_for(radius)
    robust_margin = params.robust_margin_for(radius)
    support_tol = params.support_tol_for(radius) + 1e-9 * radius  # rounding of n·v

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
        n_facets = len(N)
    # facets largest first; with distinct_angle, a facet within it of a stable facet already
    # kept is that resting pose (its drop probability goes to it), stable or not
    order = np.lexsort((np.arange(n_facets), -np.round(facet_area, 15)))
    order = order[usable[order]]
    facet_normals = N[order]
    some_triangle = np.empty(n_facets, dtype=np.int64)
    some_triangle[labels] = np.arange(len(labels))
    # one hull vertex on each facet plane: its height is a lower bound of the plane's offset
    lower = np.einsum("ij,ij->i", vertices[faces[some_triangle[order], 0]], facet_normals)
    support = _SupportPolygons(vertices, com, radius, support_tol)
    tol = tol[order]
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
    inradii = polygon_inradii(polygons, counts)
    solid_angles = omega[order[kept]]
    np.add.at(solid_angles, into, omega[order[merged]])  # in the order of the facets
    relative = np.where(
        inradii > 0, np.minimum(margins / np.where(inradii > 0, inradii, 1.0), 1.0), 1.0
    )
    fragility = np.maximum(0.0, 1.0 - margins / robust_margin)
    normals_kept = facet_normals[kept]
    if params.cluster_angle > params.coplanar_tol and len(kept) > 1:
        into = _same_face(vertices, faces, labels, order[kept], normals_kept, offsets,
                          tol[kept], 2.0 * params.cluster_angle, support_tol)  # fmt: skip
        own = into == np.arange(len(kept))
        if not own.all():
            np.add.at(solid_angles, into[~own], solid_angles[~own])
            normals_kept, offsets, margins, solid_angles, relative, fragility = (
                x[own] for x in (normals_kept, offsets, margins, solid_angles, relative, fragility)
            )
        supports = order[kept][own]
        # one face's supports are one polygon for the tipping angle
        relabel = np.arange(n_facets)
        relabel[order[kept]] = order[kept][into]
        labels = relabel[labels]
    else:
        supports = order[kept]
    tips = _tip_angles(vertices, faces, labels, supports, normals_kept, com)
    placements = _placements(
        normals_kept, offsets, margins, solid_angles, relative, fragility, com, tips
    )
    return _judge(obj, placements, params, vertices)


def _support_points(
    vertices: np.ndarray, faces: np.ndarray, labels: np.ndarray, supports: np.ndarray
) -> np.ndarray:
    """``(k, w, 3)`` the vertices of each support's own hull triangles (those of ``labels ==
    supports[i]``), padded with its first one."""
    k = len(supports)
    where = np.full(int(labels.max()) + 1, -1, dtype=np.int64)
    where[supports] = np.arange(k)
    owner = where[labels]
    sel = owner >= 0
    vid = faces[sel].ravel()
    owners = np.repeat(owner[sel], 3)
    by = np.argsort(owners, kind="stable")
    vid, owners = vid[by], owners[by]
    count = np.bincount(owners, minlength=k)
    width = int(count.max())
    cols = np.arange(len(vid)) - np.repeat(np.cumsum(count) - count, count)
    index = np.repeat(vid[np.cumsum(count) - count][:, None], width, axis=1)
    index[owners, cols] = vid
    return vertices[index]


def _own_margins(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    supports: np.ndarray,
    normals: np.ndarray,
    com: np.ndarray,
) -> np.ndarray:
    """``(k,)`` margins (m) of the centre of mass ``com`` in the supports' own polygons: the
    2-D hulls, on each support's plane (unit ``normals`` ``(k, 3)``), of the vertices of its
    own hull triangles (those of ``labels == supports[i]``)."""
    P = _support_points(vertices, faces, labels, supports)
    u, v = _plane_bases(normals)
    polygons, counts = _convex_polygons_2d(
        np.einsum("kwj,kj->kw", P, u), np.einsum("kwj,kj->kw", P, v)
    )
    com_2d = np.stack([u @ com, v @ com], axis=1)
    return _polygon_margins(polygons, counts, com_2d)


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
    polygons, counts = _convex_polygons_2d(A, B)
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
    inside = _polygon_margins(polygons, counts, c[:, :2]) >= 0.0
    angle = np.where(
        nearest > h, np.arccos(np.clip(h / np.where(nearest > h, nearest, 1.0), -1.0, 1.0)), 0.0
    )
    return np.where(inside & (counts >= 3), angle, 0.0)


def _same_face(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    supports: np.ndarray,
    normals: np.ndarray,
    offsets: np.ndarray,
    tols: np.ndarray,
    angle: float,
    support_tol: float,
) -> np.ndarray:
    """For each of ``k`` resting supports (their labels ``supports`` ``(k,)`` among the hull
    triangles' ``labels``, largest first; unit normals ``(k, 3)``, plane offsets and polygon
    tolerances ``(k,)``), the index of the earlier support it is one face with, else its own
    ``(k,)``: the earlier one is a rough face's cluster (its facets' vertices lie deeper
    than ``support_tol`` below its plane: noise), the two normals lie within ``angle`` and
    every vertex of the later support's triangles lies within 1.5 times that depth of the
    earlier one's plane (a rough face whose hull facets scatter by more than the cluster
    angle; a curved surface's neighbours are deeper, in proportion to the square of their
    distance)."""
    from scipy.spatial import cKDTree

    k = len(supports)
    into = np.arange(k)
    chord = 2.0 * np.sin(angle / 2.0) + 1e-12
    pairs = cKDTree(normals).query_pairs(chord, output_type="ndarray")
    if not len(pairs):
        return into
    pairs = np.sort(pairs, axis=1)  # earlier (larger) first
    where = np.full(int(labels.max()) + 1, -1, dtype=np.int64)
    where[supports] = np.arange(k)
    owner = where[labels]
    sel = owner >= 0
    vid = faces[sel].ravel()
    by = np.argsort(np.repeat(owner[sel], 3), kind="stable")
    vid = vid[by]
    count = np.bincount(np.repeat(owner[sel], 3), minlength=k)
    start = np.cumsum(count) - count
    i, j = pairs[:, 0], pairs[:, 1]
    n = count[j]
    pi = np.repeat(i, n)
    at = np.repeat(start[j] - (np.cumsum(n) - n), n) + np.arange(n.sum())
    depth = offsets[pi] - np.einsum("ij,ij->i", vertices[vid[at]], normals[pi])
    worst = np.maximum.reduceat(depth, np.cumsum(n) - n) if n.sum() else np.zeros(0)
    close = (worst <= 1.5 * tols[i]) & (tols[i] > support_tol * (1.0 + 1e-9))
    for a, b in sorted(zip(j[close].tolist(), i[close].tolist(), strict=True)):
        if into[a] == a and into[b] == b:  # the first earlier support that is itself one
            into[a] = b
    return into


def _judge(
    obj, placements: list[Placement], params: PlacementParams, hull: np.ndarray
) -> list[Placement]:
    """``placements`` with :attr:`Placement.holds` and :attr:`Placement.why` set: the
    tipping angle against ``params.min_tip_angle`` and, for those it passes, the drop test
    (all poses in one MuJoCo model of the object's convex hull ``hull`` ``(n, 3)``,
    :func:`midlevel.droptest.drop_test`)."""
    angles = np.array([p.tip_angle for p in placements])
    passing = np.flatnonzero(angles >= params.min_tip_angle)
    dropped = None
    if params.drop_test and len(passing):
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


def _cluster_facets(
    vertices: np.ndarray,
    faces: np.ndarray,
    labels: np.ndarray,
    N: np.ndarray,
    area: np.ndarray,
    omega: np.ndarray,
    usable: np.ndarray,
    support_tol: float,
    angle: float,
    com: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """The hull facets ``(f,)`` (unit normals ``N`` ``(f, 3)``, areas, solid angles, usable
    flags) grouped into supports: largest first, each facet not yet taken seeds a support of
    the facets not yet taken whose normals lie within ``angle`` of its own (the hull facets a
    rough face forms). Returns ``(labels (m,), N, area, omega, usable, tol)`` for the
    supports: the triangles' support labels, each support's resting normal, summed areas and
    solid angles, and the support-plane tolerance (m) of its polygon: ``support_tol`` for a
    single facet, else at least the depth of its facets' vertices below the resting plane
    (their merged support polygon).

    A support of several facets rests on the facet whose own polygon (its triangles'
    vertices, :func:`_own_margins`) holds the centre of mass ``com`` ``(3,)`` with the
    largest margin; on the largest facet when none holds it."""
    f = len(N)
    ids = np.flatnonzero(usable)
    sub, n_sub = _facet_labels(N[ids], area[ids], angle)
    cluster = np.empty(f, dtype=np.int64)
    cluster[ids] = sub
    rest = np.flatnonzero(~usable)
    cluster[rest] = n_sub + np.arange(len(rest))
    n = n_sub + len(rest)
    if n == f:
        return labels, N, area, omega, usable, np.full(f, support_tol)
    by_size = np.lexsort((np.arange(f), -area))
    seed = np.empty(n, dtype=np.int64)
    seed[cluster[by_size[::-1]]] = by_size[::-1]  # the first (largest) member of each
    members = np.bincount(cluster, minlength=n)
    shared = np.flatnonzero(usable & (members[cluster] > 1))
    if len(shared):
        own = _own_margins(vertices, faces, labels, shared, N[shared], com)
        # the member of the largest own margin, when it is >= 0
        best = np.lexsort((-own, cluster[shared]))
        first = np.r_[True, cluster[shared][best][1:] != cluster[shared][best][:-1]]
        pick = shared[best[first]]
        ok = own[best[first]] >= 0.0
        seed[cluster[pick[ok]]] = pick[ok]
    tri = cluster[labels]
    normal = N[seed]
    heights = np.einsum("mkj,mj->mk", vertices[faces], normal[tri])
    top, bottom = np.full(n, -np.inf), np.full(n, np.inf)
    np.maximum.at(top, tri, heights.max(axis=1))
    np.minimum.at(bottom, tri, heights.min(axis=1))
    tol = np.where(members > 1, np.maximum(support_tol, top - bottom), support_tol)
    return (
        tri,
        normal,
        np.bincount(cluster, weights=area, minlength=n),
        np.bincount(cluster, weights=omega, minlength=n),
        usable[seed],
        tol,
    )


def _resting_facets(
    normals: np.ndarray, cos: float, stable: Callable[[np.ndarray], np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Which facets are resting poses: ``(kept (k,), merged (j,), into (j,))``.

    The facets' unit normals ``(f, 3)`` are in the order they are taken (largest first). In
    turn, a facet whose normal has a dot product of at least ``cos`` with a kept facet's is
    merged into the kept facet of the largest dot product (the first kept of equal ones),
    else it is kept if it is stable. ``stable(positions (b,)) -> (b,) bool`` evaluates
    facets; it is called on batches of the next facets that would be evaluated if every facet
    not evaluated yet were stable (those an unstable one would have merged are evaluated in a
    later batch). Returns the positions of the kept facets and of the merged ones (ascending)
    and, for each merged facet, the index of its kept facet in ``kept``.

    The facets within the angle of each facet come from a k-d tree of the normals when the
    pairs are few enough to list; otherwise (a large ``distinct_angle``, so few kept facets)
    each facet is compared with every kept one.
    """
    f = len(normals)
    state = np.zeros(f, dtype=np.int8)  # 0 not evaluated, 1 stable, 2 unstable
    batch = 256

    def evaluate(candidates: np.ndarray) -> None:
        nonlocal batch
        state[candidates] = np.where(stable(np.asarray(candidates, dtype=np.int64)), 1, 2)
        batch = min(2 * batch, 4096)

    nothing = np.zeros(0, dtype=np.int64)
    if not cos <= 1.0:  # no merging: every facet is evaluated
        for at in range(0, f, 4096):
            evaluate(np.arange(at, min(at + 4096, f)))
        return np.flatnonzero(state == 1), nothing, nothing
    chord = float(np.sqrt(max(0.0, 2.0 - 2.0 * cos))) + 1e-9
    if _close_pair_bound(normals, chord) > _LISTED_PAIRS:
        return _resting_facets_by_products(normals, cos, state, evaluate, lambda: batch)
    from scipy.spatial import cKDTree

    pairs = cKDTree(normals, balanced_tree=False).query_pairs(chord, output_type="ndarray")
    a, b = np.divmod(np.sort(pairs[:, 0].astype(np.int64) * f + pairs[:, 1]), f)
    x, y, z = normals.T.copy()
    dots = (x[a] * x[b] + y[a] * y[b]) + z[a] * z[b]
    near = dots >= cos - _DOT_ROUNDING
    a, b, dots = a[near], b[near], dots[near]
    sure = dots >= cos + _DOT_ROUNDING
    # the facets after each within the angle, and those maybe within it (Python lists and
    # flags: the loop below reads them one at a time)
    within, maybe = b[sure].tolist(), b[~sure].tolist()
    within_at = [0, *np.cumsum(np.bincount(a[sure], minlength=f)).tolist()]
    maybe_at = [0, *np.cumsum(np.bincount(a[~sure], minlength=f)).tolist()]
    merged, doubtful = bytearray(f), bytearray(f)
    kept_normals = np.empty((f, 3))
    kept: list[int] = []
    for i in range(f):
        if merged[i]:
            continue
        if doubtful[i] and np.max(kept_normals[: len(kept)] @ normals[i]) >= cos:
            merged[i] = 1
            continue
        if state[i] == 0:
            # the next facets to evaluate if every facet not evaluated yet were stable
            ahead, then, known = [], bytearray(merged), state.tolist()
            for j in range(i, f):
                if then[j] or known[j] == 2:
                    continue
                if known[j] == 0:
                    ahead.append(j)
                    if len(ahead) == batch:
                        break
                for m in within[within_at[j] : within_at[j + 1]]:
                    then[m] = 1
            evaluate(ahead)
        if state[i] == 1:
            kept_normals[len(kept)] = normals[i]
            kept.append(i)
            for m in within[within_at[i] : within_at[i + 1]]:
                merged[m] = 1
            for m in maybe[maybe_at[i] : maybe_at[i + 1]]:
                doubtful[m] = 1
    merged = np.frombuffer(bytes(merged), dtype=np.uint8).astype(bool)
    kept = np.asarray(kept, dtype=np.int64)
    # each merged facet goes to the kept facet of the largest dot product, the first of equal
    is_kept = np.zeros(f, dtype=bool)
    is_kept[kept] = True
    pick = is_kept[a] & merged[b]
    a, b, dots = a[pick], b[pick], dots[pick]
    by_dot = np.lexsort((a, -dots, b))
    a, b, dots = a[by_dot], b[by_dot], dots[by_dot]
    first = np.ones(len(b), dtype=bool)
    first[1:] = b[1:] != b[:-1]
    top = np.flatnonzero(first)  # ascending merged positions
    runner_up = np.where(top + 1 < len(b), top + 1, top)
    tied = (b[runner_up] == b[top]) & (runner_up != top)
    tied &= dots[top] - dots[runner_up] <= 2.0 * _DOT_ROUNDING
    into = np.searchsorted(kept, a[top])
    for j in np.flatnonzero(tied | (dots[top] < cos + _DOT_ROUNDING)).tolist():
        into[j] = int(
            np.argmax(kept_normals[: np.searchsorted(kept, b[top[j]])] @ normals[b[top[j]]])
        )
    return kept, b[top], into


#: A bound on how much a dot product of unit 3-vectors differs between two ways of summing it
#: (about 18 units in the last place near 1). The close pairs are found with a cheaper sum;
#: closer than this to a threshold (or, merging a facet, to another kept facet's dot
#: product), the decision is taken on the dot product as einsum sums it (facet grouping) or
#: as the matrix product with all kept normals does (merging).
_DOT_ROUNDING = 4e-15


def _resting_facets_by_products(
    normals: np.ndarray,
    cos: float,
    state: np.ndarray,
    evaluate: Callable[[np.ndarray], None],
    batch: Callable[[], int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_resting_facets` comparing each facet with every kept one (``state`` ``(f,)``
    int8: 0 not evaluated, 1 stable, 2 unstable; ``evaluate(positions)`` fills it in;
    ``batch()``: how many facets to evaluate at a time)."""
    f = len(normals)
    kept_normals = np.empty((f, 3))
    kept, merged, into = [], [], []
    for i in range(f):
        n = len(kept)
        if n:
            dots = kept_normals[:n] @ normals[i]
            best = int(np.argmax(dots))
            if dots[best] >= cos:
                merged.append(i)
                into.append(best)
                continue
        if state[i] == 0:
            ahead = i + np.arange(min(4 * batch(), f - i))
            ahead = ahead[state[ahead] == 0]
            if n:
                ahead = ahead[np.max(normals[ahead] @ kept_normals[:n].T, axis=1) < cos]
            evaluate(ahead[: batch()])
        if state[i] == 1:
            kept_normals[n] = normals[i]
            kept.append(i)
    return tuple(np.asarray(x, dtype=np.int64) for x in (kept, merged, into))


class _SupportPolygons:
    """The support polygons of facet planes of a convex hull, batched.

    ``__call__(normals (b, 3), lower (b,))``: for planes of outward unit normal ``n`` whose
    offset ``max n.v`` over the hull vertices is at least ``lower``, returns ``(offsets (b,),
    polygons (q, 2), counts (b,), margins (b,))``: the offsets, the support polygons (the 2-D
    convex hulls, in each plane's :func:`_plane_bases` coordinates rounded to 1e-12 m, of the
    hull vertices within ``tol`` of the plane; polygon ``i`` is the next ``counts[i]`` rows,
    counter-clockwise) and the signed distances of the centre of mass's projection to their
    boundaries (``-inf`` for fewer than three vertices).

    The hull vertices near a plane come from a k-d tree: a vertex ``v`` of the support has
    ``(v - com) . n >= d`` with ``d = lower - tol - com . n`` and ``|v - com| <= R`` (the
    object radius), so for ``d >= 0`` it lies within ``sqrt(R^2 - d^2)`` of ``com + d n``
    (``|v - com - d n|^2 = |v - com|^2 - 2 d (v - com) . n + d^2 <= R^2 - d^2``); for ``d < 0``
    every vertex is a candidate. The plane's own top vertex is one of them.
    """

    def __init__(self, vertices: np.ndarray, com: np.ndarray, radius: float, tol: float):
        from scipy.spatial import cKDTree

        self.coordinates = vertices.T.copy()  # (3, v): gathers of single coordinates
        self.com, self.tol = com, tol
        self.radius = radius * (1.0 + 1e-9) + 1e-12  # bounds every |v - com|, rounding and all
        self.tree = cKDTree(vertices, balanced_tree=False)

    def __call__(
        self, normals: np.ndarray, lower: np.ndarray, tol: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        b = len(normals)
        tol = np.full(b, self.tol) if tol is None else np.asarray(tol, dtype=np.float64)
        depth = lower - tol - normals @ self.com - 1e-9 * self.radius
        reach = np.where(depth >= 0.0, np.sqrt(np.maximum(self.radius**2 - depth**2, 0.0)), np.inf)
        centres = self.com + np.maximum(depth, 0.0)[:, None] * normals
        u, v = _plane_bases(normals)
        offsets, counts = np.empty(b), np.zeros(b, dtype=np.int64)
        pieces, owners = [], []
        for group, sizes, near in self._candidates(centres, reach * (1.0 + 1e-9)):
            starts = np.cumsum(sizes) - sizes
            for chunk in _padded_chunks(sizes, 1 << 18):
                # candidates padded with each plane's first one
                k, planes = sizes[chunk], group[chunk]
                rows = np.repeat(np.arange(len(chunk)), k)
                cols = np.arange(len(rows)) - np.repeat(np.cumsum(k) - k, k)
                index = np.repeat(near[starts[chunk]][:, None], int(k.max()), axis=1)
                index[rows, cols] = near[np.repeat(starts[chunk], k) + cols]
                X, Y, Z = (x[index] for x in self.coordinates)
                n, e1, e2 = normals[planes, :, None], u[planes, :, None], v[planes, :, None]
                heights = (X * n[:, 0] + Y * n[:, 1]) + Z * n[:, 2]
                top = heights.argmax(axis=1)[:, None]
                offsets[planes] = np.take_along_axis(heights, top, 1)[:, 0]
                on = heights >= (offsets[planes] - tol[planes])[:, None]
                on[:, 1:] &= index[:, 1:] != index[:, :1]  # the padding too is a copy of the top
                flat = []
                for e in (e1, e2):  # in-plane coordinates; off the support the top vertex's
                    c = (X * e[:, 0] + Y * e[:, 1]) + Z * e[:, 2]
                    flat.append(np.where(on, c, np.take_along_axis(c, top, 1)))
                polygons, counts[planes] = _convex_polygons_2d(*flat)
                pieces.append(polygons)
                owners.append(np.repeat(planes, counts[planes]))
        polygons = np.concatenate(pieces)[np.argsort(np.concatenate(owners), kind="stable")]
        com_2d = np.stack([u @ self.com, v @ self.com], axis=1)
        return offsets, polygons, counts, _polygon_margins(polygons, counts, com_2d)

    def _candidates(
        self, centres: np.ndarray, reach: np.ndarray
    ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The hull vertices within ``reach`` ``(b,)`` of ``centres`` ``(b, 3)``, in groups
        ``(planes (g,), sizes (g,), vertex indices (sum(sizes),))`` of consecutive planes: the
        k-d tree is asked about so few planes at a time that its lists hold at most
        :data:`_CANDIDATES` vertices, and a group ends once it holds that many."""
        step = max(1, _CANDIDATES // self.coordinates.shape[1])
        group: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        held = 0
        for at in range(0, len(centres), step):
            found = self.tree.query_ball_point(
                centres[at : at + step], reach[at : at + step], return_sorted=False
            )
            sizes = np.fromiter(map(len, found), dtype=np.int64, count=len(found))
            near = np.fromiter(chain.from_iterable(found), dtype=np.int64, count=int(sizes.sum()))
            group.append((np.arange(at, at + len(found)), sizes, near))
            held += len(near)
            if held >= _CANDIDATES or at + step >= len(centres):
                yield tuple(np.concatenate(x) for x in zip(*group, strict=True))
                group, held = [], 0


#: Candidate support vertices held at a time (as Python lists from the k-d tree, then arrays).
_CANDIDATES = 1 << 21


def _plane_bases(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal in-plane axes ``u, v`` ``(b, 3)`` of the planes of unit normals ``n``
    ``(b, 3)``: ``u = n x e`` normalised, ``e`` the x axis (the y axis when ``|n_x| >= 0.9``),
    and ``v = n x u``."""
    helper = np.zeros_like(n)
    along_x = np.abs(n[:, 0]) < 0.9
    helper[along_x, 0] = 1.0
    helper[~along_x, 1] = 1.0
    u = np.cross(n, helper)
    u /= np.sqrt(np.einsum("ij,ij->i", u, u))[:, None]
    return u, np.cross(n, u)


def _triangle_solid_angles(vertices: np.ndarray, faces: np.ndarray, apex: np.ndarray) -> np.ndarray:
    """``(m,)`` solid angles (steradians) of the triangles ``faces`` ``(m, 3)`` of ``vertices``
    ``(v, 3)`` seen from ``apex`` (3,) (Van Oosterom-Strackee)."""
    a, b, c = (vertices[faces[:, i]] - apex for i in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    den = (
        la * lb * lc
        + np.einsum("ij,ij->i", a, b) * lc
        + np.einsum("ij,ij->i", a, c) * lb
        + np.einsum("ij,ij->i", b, c) * la
    )
    return 2.0 * np.arctan2(num, den)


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
    obj, grasps, gripper, obstacles=None, params: PlacementParams | None = None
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


def placement_at(
    placement: Placement,
    xy: Sequence[float],
    yaw: float,
    center_of_mass: Sequence[float] | None = None,
) -> np.ndarray:
    """``T_world_object`` (4, 4) of ``placement`` moved on the table: rotated by ``yaw``
    (radians) about the vertical axis through the centre of mass, then translated so that the
    centre of mass is above ``xy`` (2,) metres. The height is unchanged.

    ``center_of_mass`` (3,) is the object-frame centre of mass; when omitted the placement is
    assumed to have it above the world origin, as every :func:`stable_placements` result does.
    """
    target = np.asarray(xy, dtype=np.float64).reshape(-1)
    if target.shape != (2,) or not np.all(np.isfinite(target)) or not np.isfinite(yaw):
        raise InputError(f"placement_at needs a finite (2,) position and yaw, got {xy}, {yaw}")
    T = np.asarray(placement.T_world_object, dtype=np.float64)
    pivot = np.zeros(2)
    if center_of_mass is not None:
        com = np.asarray(center_of_mass, dtype=np.float64).reshape(3)
        pivot = (T[:3, :3] @ com + T[:3, 3])[:2]
    R = make_transform(rotation_about_axis((0.0, 0.0, 1.0), float(yaw)))
    to_origin = make_transform(None, [-pivot[0], -pivot[1], 0.0])
    to_target = make_transform(None, [target[0], target[1], 0.0])
    return to_target @ R @ to_origin @ T


def resting_margin(
    vertices: np.ndarray, T_world_object: np.ndarray, center_of_mass: Sequence[float],
    contact_tol: float = 1e-3,
) -> tuple[float, int]:  # fmt: skip
    """How stably an object stands on the table in the pose ``T_world_object`` (4, 4).

    The support polygon is the 2-D convex hull of the object's ``vertices`` (n, 3) (object
    frame, metres) that are within ``contact_tol`` metres of its lowest point; the margin is
    the signed distance from the vertical projection of ``center_of_mass`` (3,) (object frame)
    to that polygon's boundary, positive inside (as :attr:`Placement.margin`).

    Returns:
        ``(margin, n_contacts)``: the margin in metres (``-inf`` when the contacts span no
        area: the object stands on a point or balances on an edge) and the number of distinct
        contact points.
    """
    T = np.asarray(T_world_object, dtype=np.float64)
    world = np.asarray(vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    contacts = world[world[:, 2] <= world[:, 2].min() + contact_tol, :2]
    com = T[:3, :3] @ np.asarray(center_of_mass, dtype=np.float64).reshape(3) + T[:3, 3]
    polygon = _convex_polygon_2d(contacts)
    n_contacts = len(np.unique(np.round(contacts, 9), axis=0))
    if len(polygon) < 3:
        return -np.inf, n_contacts
    return _polygon_margin(polygon, com[:2]), n_contacts
