"""Stable placements of an object on a table and the grasps accessible in each (paper IV-B).

The planner works in two steps:

1. :func:`stable_placements` merges the convex hull's nearly coplanar triangles into facets
   and keeps each facet on which the object can stand: its centre of mass projects inside the
   support polygon (the hull vertices within a small tolerance of the facet's plane) with a
   margin that scales with the object (:class:`PlacementParams`);
2. :func:`associate_grasps` poses every grasp of a :class:`~midlevel.grasps.GraspSet` in every
   placement and keeps those whose hand touches neither the table nor the obstacles of a
   :class:`~lowlevel.collision.CollisionScene`, in batched numpy with an fcl narrow phase only
   on the few candidates a broad phase cannot clear.

:func:`plan_placements` chains them; :func:`placement_at` moves a placement on the table.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from itertools import chain

import numpy as np

from lowlevel.errors import InputError, MidLevelError
from lowlevel.transform import make_transform, rotation_about_axis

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

#: The reason name under which the table plane ``z = 0`` is reported.
TABLE = "table"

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
    """

    T_world_object: np.ndarray
    margin: float
    grasp_ids: tuple[int, ...]
    drop_probability: float = 0.0
    facet_normal: np.ndarray | None = None
    relative_margin: float = 1.0
    fragility: float = 0.0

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
    """

    min_margin: float | None = None
    robust_margin: float | None = None
    coplanar_tol: float = 0.02
    support_tol: float | None = None
    distinct_angle: float = 0.05
    table: bool = True
    open_width_check: bool = True
    table_tolerance: float = 1e-6

    def __post_init__(self) -> None:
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
def _convex_polygon_2d(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull ``(k, 2)`` of ``(m, 2)`` points (monotone chain)."""
    pts = np.unique(np.round(points, 12), axis=0)  # lexicographic order, duplicates removed
    if len(pts) < 3:
        return pts
    if len(pts) > 16:  # many points (a tessellated support): qhull, counter-clockwise too
        from scipy.spatial import ConvexHull, QhullError

        try:
            return pts[ConvexHull(pts).vertices]
        except (QhullError, ValueError):  # collinear: the chain below handles it
            pass

    def half(seq: np.ndarray) -> list[np.ndarray]:
        chain: list[np.ndarray] = []
        for p in seq:
            while len(chain) >= 2:
                a, b = chain[-2], chain[-1]
                if (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) > 1e-18:
                    break
                chain.pop()
            chain.append(p)
        return chain

    lower = half(pts)
    upper = half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _polygon_margin(polygon: np.ndarray, point: np.ndarray) -> float:
    """Signed distance (positive inside) from ``point`` (2,) to the boundary of the convex CCW
    ``polygon`` (k, 2): the smallest distance to an edge's supporting line."""
    if len(polygon) < 3:
        return -np.inf
    edges = np.roll(polygon, -1, axis=0) - polygon
    lengths = np.linalg.norm(edges, axis=1)
    ok = lengths > 1e-15
    inward = np.stack([-edges[ok, 1], edges[ok, 0]], axis=1) / lengths[ok, None]
    return float(np.min(np.sum((point - polygon[ok]) * inward, axis=1)))


def polygon_inradius(polygon: np.ndarray) -> float:
    """The inradius (m) of the convex CCW polygon ``(k, 2)``: the largest distance any point
    inside it has to its boundary (the radius of its largest inscribed circle); 0 for fewer
    than three vertices. :func:`polygon_inradii` for one polygon."""
    polygon = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    return float(polygon_inradii(polygon, [len(polygon)])[0])


def polygon_inradii(vertices: np.ndarray, counts: Sequence[int]) -> np.ndarray:
    """The inradii ``(g,)`` (m) of ``g`` convex CCW polygons: polygon ``i`` is the next
    ``counts[i]`` rows of ``vertices`` ``(sum(counts), 2)``; 0 for a polygon of fewer than three
    vertices. Edges of length 1e-15 m or less are ignored, and so is an edge that turns from
    the previous one by 1e-12 rad or less (it lies on the same line, or rounding made the
    polygon not quite convex there).

    The inradius is the optimum of a linear programme over the centre and the radius
    (``inward_i . (x - p_i) >= r`` for every edge ``i``), reached where three edge lines are
    tight. The polygons of a batch, grouped by edge count and padded, are solved together:
    first by pivoting from three lines to three others (:func:`_pivoted_inradii`, which
    certifies its answer), then, for the few it does not settle, by shrinking the polygon
    (:func:`_shrink_padded`): the inradius is the time at which the polygon, its edges moved
    inwards at unit speed, shrinks to nothing, and the edge that vanishes first (when its
    two neighbours' moved lines meet on its own) is redundant for the rest of the shrinking,
    so it is dropped, until three are left that vanish together at the inradius (two of
    them, parallel, never do)."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 2)
    counts = np.asarray(counts, dtype=np.int64).reshape(-1)
    n_poly = len(counts)
    out = np.zeros(n_poly)
    if n_poly == 0 or len(v) == 0:
        return out
    owner = np.repeat(np.arange(n_poly), counts)
    starts = np.cumsum(counts) - counts
    following = np.arange(1, len(v) + 1)
    closed = counts > 0
    following[(starts + counts - 1)[closed]] = starts[closed]
    # lines relative to each polygon's vertex mean: inward_i . x = c_i
    mean = np.stack([np.bincount(owner, v[:, i], n_poly) for i in range(2)], axis=1)
    rel = v - (mean / np.maximum(counts, 1)[:, None])[owner]
    edges = rel[following] - rel
    lengths = np.sqrt(edges[:, 0] * edges[:, 0] + edges[:, 1] * edges[:, 1])
    ok = lengths > 1e-15
    ax, ay = -edges[ok, 1] / lengths[ok], edges[ok, 0] / lengths[ok]
    c = ax * rel[ok, 0] + ay * rel[ok, 1]
    owner = owner[ok]
    while True:  # an edge that does not turn left from the previous one lies on its line
        k = np.bincount(owner, minlength=n_poly)
        first = np.cumsum(k) - k
        previous = np.arange(-1, len(owner) - 1)
        opens = previous < first[owner]
        previous[opens] = (first + k - 1)[owner[opens]]
        px, py = ax[previous], ay[previous]
        sin, cos = px * ay - py * ax, px * ax + py * ay  # of the turn from the previous edge
        turning = (sin > 1e-12) | ((sin >= 0.0) & (cos < 0.0))
        if turning.all():
            break
        ax, ay, c, owner = ax[turning], ay[turning], c[turning], owner[turning]
    for chunk in _padded_chunks(k, 1 << 18):
        chunk = chunk[k[chunk] >= 3]
        if len(chunk):
            out[chunk] = _shrink_to_nothing(ax, ay, c, first[chunk], k[chunk])
    return out


def _padded_chunks(counts: np.ndarray, budget: int) -> list[np.ndarray]:
    """Indices ``(c,)`` of the groups sized ``counts`` ``(g,)``, by size, in chunks whose
    padded size (groups times the largest count) is at most ``budget`` (one group at least)."""
    order = np.argsort(counts, kind="stable")
    sizes = np.maximum(counts[order], 1)
    chunks, at = [], 0
    while at < len(order):
        padded = np.arange(1, len(order) - at + 1) * sizes[at:]
        end = at + max(1, int(np.searchsorted(padded, budget, side="right")))
        chunks.append(order[at:end])
        at = end
    return chunks


#: Edges up to which :func:`_shrink_padded` only drops one edge a round: the rounds of
#: small polygons cost less than finding the edges that could all be dropped at once.
_ROUNDS_ONLY = 48


def _shrink_to_nothing(
    ax: np.ndarray, ay: np.ndarray, c: np.ndarray, first: np.ndarray, k: np.ndarray
) -> np.ndarray:
    """The inradii ``(g,)`` of ``g`` polygons whose ``k`` ``(g,)`` (>= 3) edge lines
    ``inward . x = c`` (relative to the polygon's vertex mean) are rows ``first`` ``(g,)``
    onwards of ``ax, ay, c`` ``(e,)``, in CCW order: padded to the largest ``k``, pivoted,
    and shrunk where the pivots do not settle it (see :func:`polygon_inradii`)."""
    g = len(k)
    rows = np.repeat(np.arange(g), k)
    cols = np.arange(len(rows)) - np.repeat(np.cumsum(k) - k, k)
    src = np.repeat(first, k) + cols
    padded = [np.zeros((g, int(k.max()))) for _ in range(3)]
    for values, out in zip((ax, ay, c), padded, strict=True):
        out[rows, cols] = values[src]
    radius, solved = _pivoted_inradii(*padded, k)
    if solved.all():
        return radius
    rest = np.flatnonzero(~solved)
    radius[rest] = _shrink_padded([x[rest] for x in padded], k[rest])
    return radius


def _pivoted_inradii(
    X: np.ndarray, Y: np.ndarray, C: np.ndarray, k: np.ndarray, iterations: int = 32
) -> tuple[np.ndarray, np.ndarray]:
    """The inradii ``(g,)`` of the polygons whose edge lines ``inward . x = c`` are the first
    ``k[i]`` entries of the rows of ``X, Y, C`` ``(g, w)``, where they could be certified, and
    which ones ``(g,)`` bool.

    A dual simplex on the inradius linear programme: three edge lines whose inward normals
    positively span the plane bound the inradius by the radius of the circle tangent to all
    three, and that circle is inscribed when no edge line cuts it (within 1e-12 of its
    radius): then its radius is the inradius. Otherwise the line that cuts it deepest replaces
    one of the three: the one whose replacement's tangent circle the dropped line does not
    cut (the largest such circle), i.e. the optimum of those four lines, a smaller bound. It
    starts from the edge nearest the vertex mean and those whose normals turn about 120 and
    240 degrees from it. A polygon is left unsettled when its three lines do not bound the
    inradius (rounding), when no replacement fits or after ``iterations`` pivots."""
    g, w = X.shape
    live = np.arange(w)[None, :] < k[:, None]
    angle = np.arctan2(Y, X)
    j = np.argmin(np.where(live, -C, np.inf), axis=1)
    turn = np.mod(angle - angle[np.arange(g), j][:, None], 2.0 * np.pi)
    basis = np.stack([j] + [np.argmin(np.where(live, np.abs(turn - a), np.inf), axis=1)
                            for a in (2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0)], axis=1)  # fmt: skip
    radius, solved = np.zeros(g), np.zeros(g, dtype=bool)
    at = np.arange(g)  # the polygons still pivoting, and their lines
    lines = X, Y, C
    x, y, r = _tangent_circles(*lines, basis)
    for _ in range(iterations):
        na, nb = (np.take_along_axis(Z, basis, 1) for Z in lines[:2])
        cross = na * np.roll(nb, -1, axis=1) - nb * np.roll(na, -1, axis=1)
        bounded = np.all(cross >= 0.0, axis=1) | np.all(cross <= 0.0, axis=1)
        bounded &= np.any(cross != 0.0, axis=1) & np.isfinite(r)  # the three bound it
        slack = lines[0] * x[:, None] + lines[1] * y[:, None] - r[:, None] - lines[2]
        slack = np.where(live, slack, np.inf)
        cut = np.argmin(slack, axis=1)
        done = bounded & (slack[np.arange(len(at)), cut] >= -1e-12 * np.abs(r))
        radius[at[done]], solved[at[done]] = r[done], True
        keep = bounded & ~done
        if not keep.any():
            break
        at, lines, live = at[keep], tuple(Z[keep] for Z in lines), live[keep]
        basis, cut, bound = basis[keep], cut[keep], r[keep]
        rows = np.arange(len(at))
        best = np.full(len(at), -np.inf)
        x, y, r, old = x[keep], y[keep], r[keep], basis.copy()
        for out in range(3):  # the cutting line replaces basis[:, out]
            trial = old.copy()
            trial[:, out] = cut
            tx, ty, tr = _tangent_circles(*lines, trial)
            left = old[:, out]
            dropped = lines[0][rows, left] * tx + lines[1][rows, left] * ty - tr
            dropped -= lines[2][rows, left]
            fits = (dropped >= -1e-12 * np.abs(bound)) & (tr <= bound + 1e-12 * np.abs(bound))
            better = np.isfinite(tr) & fits & (tr > best)
            best[better] = tr[better]
            basis[better] = trial[better]
            x[better], y[better], r[better] = tx[better], ty[better], tr[better]
        r = np.where(np.isfinite(best), r, np.nan)  # no way down: left to the rounds
    return np.where(solved & (radius > 0.0), radius, 0.0), solved


def _tangent_circles(
    X: np.ndarray, Y: np.ndarray, C: np.ndarray, basis: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Centres ``(x, y)`` and radii ``r`` ``(g,)`` of the circles tangent to the three lines
    ``inward . p = c`` of columns ``basis`` ``(g, 3)`` of each row of ``X, Y, C`` ``(g, w)``
    (``inward . (x, y) - r = c`` for each, by Cramer's rule); ``nan`` when they are
    degenerate."""
    a, b, c = (np.take_along_axis(Z, basis, 1) for Z in (X, Y, C))
    (a1, a2, a3), (b1, b2, b3), (c1, c2, c3) = a.T, b.T, c.T
    # the system's matrix rows are (a_i, b_i, -1)
    det = a1 * (b3 - b2) - b1 * (a3 - a2) - (a2 * b3 - a3 * b2)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(np.abs(det) > 1e-15, 1.0 / det, np.nan)
        x = (c1 * (b3 - b2) - b1 * (c3 - c2) - (c2 * b3 - c3 * b2)) * inv
        y = (a1 * (c3 - c2) - c1 * (a3 - a2) - (a2 * c3 - a3 * c2)) * inv
        r = (a1 * (b2 * c3 - b3 * c2) - b1 * (a2 * c3 - a3 * c2) + c1 * (a2 * b3 - a3 * b2)) * inv
    return x, y, r


def _shrink_padded(padded: list[np.ndarray], k: np.ndarray) -> np.ndarray:
    """The inradii ``(g,)`` of padded polygons, rows of the three arrays ``(g, w)`` of
    ``padded`` (``ax, ay, c``) whose first ``k`` ``(g,)`` entries are the edge lines, by
    shrinking them (see :func:`polygon_inradii`).

    The polygons are flattened, so that an edge is the index ``polygon * width + column``;
    ``prv``/``nxt`` link each edge left to its neighbours. The distance from the vertex mean
    to the nearest edge line is a lower bound of the inradius: every edge that vanishes
    before it (with a margin for rounding) is redundant by then, so while the polygons have
    more than :data:`_ROUNDS_ONLY` edges all of them are dropped at once, as long as some
    are. At every stage the inradius lies between the smallest and the largest vanishing
    time of the edges left (the first edge to vanish does so before the polygon is gone,
    the last ones at that moment): a polygon whose edges all vanish together (a regular
    one) is done. The others drop their first edge to vanish, one a round, down to three."""
    g = len(k)
    while True:
        width = padded[0].shape[1]
        col = np.arange(width)[None, :]
        edge = np.arange(g)[:, None] * width + col
        live = col < k[:, None]
        nxt = np.where(col + 1 < k[:, None], edge + 1, edge - col).ravel()
        prv = np.where(col > 0, edge - 1, edge + k[:, None] - 1).ravel()
        lines = [x.ravel() for x in padded]
        T = np.full(g * width, np.inf)  # vanishing time of each edge left, inf for padding
        at = edge[live]
        T[at] = _vanishing_time(lines, at, prv[at], nxt[at])
        times = T.reshape(g, width)
        if width <= _ROUNDS_ONLY:
            break
        bound = np.where(live, -padded[2], np.inf).min(axis=1)
        early = live & (times < (bound * (1.0 - 1e-9))[:, None])
        early[k - early.sum(axis=1) < 3] = False
        if not early.any():
            break
        front = np.argsort(early | ~live, axis=1, kind="stable")
        k = k - early.sum(axis=1)
        padded = [np.take_along_axis(x, front, 1)[:, : int(k.max())] for x in padded]
    finite = np.where(np.isfinite(times), times, -np.inf).max(axis=1)
    done = np.isfinite(finite) & (finite - times.min(axis=1) <= 1e-13 * np.abs(finite))
    todo = np.flatnonzero(~done & (k > 3))
    for r in range(width - 3):
        todo = todo[k[todo] > r + 3]  # polygons with more than three edges left
        if len(todo) == 0:
            break
        i = todo * width + np.argmin(times[todo], axis=1)
        p, q = prv[i], nxt[i]
        nxt[p], prv[q] = q, p
        T[i] = np.inf
        pq = np.concatenate([p, q])
        T[pq] = _vanishing_time(lines, pq, prv[pq], nxt[pq])
    radius = times.min(axis=1)
    return np.where(np.isfinite(radius) & (radius > 0), radius, 0.0)


def _vanishing_time(
    lines: list[np.ndarray], i: np.ndarray, p: np.ndarray, q: np.ndarray
) -> np.ndarray:
    """``(n,)`` times at which edges ``i`` ``(n,)`` (indices into the three arrays of
    ``lines``: the lines ``inward . x = c``), between edges ``p`` and ``q``, shrink to a point
    as every line moves inwards at unit speed; ``inf`` when one never does (a neighbour turns
    by half a turn or more)."""
    X, Y, C = lines
    xi, yi, ci = X[i], Y[i], C[i]
    xp, yp, cp = X[p], Y[p], C[p]
    xq, yq, cq = X[q], Y[q], C[q]
    # with d = (yi, -xi) the direction of edge i: a point of line i is x = c_i inward_i + s d;
    # it meets the moved line of neighbour j at s_j(t) = (c_j + t - cos_j (c_i + t)) / sin_j
    sin_q = xq * yi - yq * xi  # inward_q . d = -sin(turn from i to q)
    sin_p = xp * yi - yp * xi  # inward_p . d = sin(turn from p to i)
    cos_q = xq * xi + yq * yi
    cos_p = xp * xi + yp * yi
    with np.errstate(divide="ignore", invalid="ignore"):
        length = (cq - cos_q * ci) / sin_q - (cp - cos_p * ci) / sin_p  # at t = 0
        shrink = (1.0 - cos_p) / sin_p - (1.0 - cos_q) / sin_q  # tan of the half turns
        t = length / shrink
    return np.where((sin_q < 0) & (sin_p > 0) & (shrink > 0), t, np.inf)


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
    evaluated: list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []

    def stable(pos: np.ndarray) -> np.ndarray:
        offsets, polygons, counts, margins = support(facet_normals[pos], lower[pos])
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
    return _placements(
        facet_normals[kept], offsets, margins, solid_angles, relative, fragility, com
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
        self, normals: np.ndarray, lower: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        b = len(normals)
        depth = lower - self.tol - normals @ self.com - 1e-9 * self.radius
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
                on = heights >= offsets[planes, None] - self.tol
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


def _convex_polygons_2d(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Counter-clockwise convex hulls, as :func:`_convex_polygon_2d` computes them, of the
    point sets ``X, Y`` ``(r, w)`` (one a row, repetitions allowed) rounded to 1e-12:
    ``(vertices (q, 2), counts (r,))``, hull ``i`` the next ``counts[i]`` rows (two for points
    on a line, the points themselves for fewer than three distinct ones).

    The points strictly inside an octagon of extreme points, then inside one turned by 22.5
    degrees, are dropped first (:func:`_outside_octagons`); the rest are rounded, sorted
    lexicographically and rid of exact duplicates. The lower chain holds no point above the
    line from the first point to the last, the upper one none below it (within 1e-18 of the
    cross product): each is the monotone chain (:func:`_lower_chains`) of those points, the
    upper one of them in reverse order."""
    r = len(X)
    X, Y, n = _compact(X, Y, _outside_octagons(X, Y))
    col = np.arange(X.shape[1])
    padding = col >= n[:, None]
    X, Y = np.where(padding, X[:, :1], X), np.where(padding, Y[:, :1], Y)
    c, s = np.cos(np.pi / 8), np.sin(np.pi / 8)  # and an octagon turned by half its angle
    X, Y, n = _compact(X, Y, _outside_octagons(c * X - s * Y, s * X + c * Y) & ~padding)
    X, Y = np.round(X, 12), np.round(Y, 12)
    col = np.arange(X.shape[1])
    X[col >= n[:, None]] = np.inf  # the padding sorts last
    lexicographic = np.lexsort((Y, X), axis=1)
    X, Y = np.take_along_axis(X, lexicographic, 1), np.take_along_axis(Y, lexicographic, 1)
    keep = col < n[:, None]
    keep[:, 1:] &= (X[:, 1:] != X[:, :-1]) | (Y[:, 1:] != Y[:, :-1])
    X, Y, n = _compact(X, Y, keep)
    col = np.arange(X.shape[1])
    padding = col >= n[:, None]
    X, Y = np.where(padding, X[:, :1], X), np.where(padding, Y[:, :1], Y)
    # the lower chain has no point above the line from the first point to the last, the
    # upper one none below it
    last = (n - 1)[:, None]
    dx, dy = np.take_along_axis(X, last, 1) - X[:, :1], np.take_along_axis(Y, last, 1) - Y[:, :1]
    side = dx * (Y - Y[:, :1]) - dy * (X - X[:, :1])
    XL, YL, n_lower = _compact(X, Y, (col < n[:, None]) & (side <= 1e-18))
    XU, YU, n_upper = _compact(X, Y, (col < n[:, None]) & (side >= -1e-18))
    width = max(XL.shape[1], XU.shape[1])
    col = np.arange(width)
    backwards = np.minimum(
        np.where(col < n_upper[:, None], n_upper[:, None] - 1 - col, col), XU.shape[1] - 1
    )
    X = np.zeros((2 * r, width))
    Y = np.zeros((2 * r, width))
    X[:r, : XL.shape[1]], Y[:r, : XL.shape[1]] = XL, YL
    X[r:], Y[r:] = np.take_along_axis(XU, backwards, 1), np.take_along_axis(YU, backwards, 1)
    X, Y, ends = _lower_chains(X, Y, np.concatenate([n_lower, n_upper]))
    # the lower chain then the upper one, each without its last point
    lower, upper = ends[:r], ends[r:]
    few = n < 3
    lower[few], upper[few] = n[few] + 1, 1
    take = np.concatenate([col < lower[:, None] - 1, col < upper[:, None] - 1], axis=1)
    X = np.concatenate([X[:r], X[r:]], axis=1)[take]
    Y = np.concatenate([Y[:r], Y[r:]], axis=1)[take]
    return np.stack([X, Y], axis=1), lower + upper - 2


def _outside_octagons(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """``(r, w)`` bool: which points of each row of ``X, Y`` ``(r, w)`` may be vertices of
    the row's convex hull, after rounding to 1e-12. The points extreme in the eight
    directions of the axes and diagonals span an octagon inside the hull; a point closer to
    the octagon's vertex mean than the mean is to any of its edges, by more than the rounding
    may move them, is strictly inside it, so it is not a vertex."""
    S, D = X + Y, X - Y
    corners = np.stack([X.argmax(1), S.argmax(1), Y.argmax(1), D.argmin(1), X.argmin(1),
                        S.argmin(1), Y.argmin(1), D.argmax(1)], axis=1)  # fmt: skip
    ox, oy = np.take_along_axis(X, corners, 1), np.take_along_axis(Y, corners, 1)
    cx, cy = ox.mean(axis=1, keepdims=True), oy.mean(axis=1, keepdims=True)
    ex, ey = np.roll(ox, -1, axis=1) - ox, np.roll(oy, -1, axis=1) - oy
    length = np.sqrt(ex * ex + ey * ey)
    with np.errstate(divide="ignore", invalid="ignore"):
        inset = np.where(length > 0, (ex * (cy - oy) - ey * (cx - ox)) / length, np.inf)
    inset = inset.min(axis=1, keepdims=True) * (1.0 - 1e-9) - 2e-12
    inset = np.where(np.isfinite(inset) & (inset > 0.0), inset, 0.0)
    return (X - cx) ** 2 + (Y - cy) ** 2 >= inset * inset


def _lower_chains(
    X: np.ndarray, Y: np.ndarray, n: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The lower convex chains of lexicographically sorted point sequences, row ``i`` of ``X,
    Y`` ``(r, w)`` holding ``n[i]`` points: ``(X, Y, counts (r,))``, each chain at the front
    of its row. The monotone chain of :func:`_convex_polygon_2d`, every row in step: each
    point is pushed on its row's stack after popping the points at which the stack would not
    turn left (cross product at most 1e-18)."""
    r, w = X.shape
    SX, SY = np.zeros((r, w)), np.zeros((r, w))
    size = np.zeros(r, dtype=np.int64)
    for j in range(w):
        rows = np.flatnonzero(n > j)
        at, px, py = rows, X[rows, j], Y[rows, j]
        while len(at):  # the rows that popped, again
            deep = size[at] >= 2
            at, px, py = at[deep], px[deep], py[deep]
            b = size[at] - 1
            ax, ay, bx, by = SX[at, b - 1], SY[at, b - 1], SX[at, b], SY[at, b]
            pop = (bx - ax) * (py - ay) - (by - ay) * (px - ax) <= 1e-18
            at, px, py = at[pop], px[pop], py[pop]
            size[at] -= 1
        SX[rows, size[rows]], SY[rows, size[rows]] = X[rows, j], Y[rows, j]
        size[rows] += 1
    return SX, SY, size


def _compact(
    X: np.ndarray, Y: np.ndarray, keep: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The entries of ``X, Y`` ``(r, w)`` where ``keep`` ``(r, w)``, moved to the front of
    their rows in order, the rows cut to the longest (what follows a row's entries is
    arbitrary): ``(X, Y, counts (r,))``."""
    counts = keep.sum(axis=1)
    front = np.argsort(~keep, axis=1, kind="stable")[:, : int(counts.max(initial=0))]
    return np.take_along_axis(X, front, 1), np.take_along_axis(Y, front, 1), counts


def _polygon_margins(polygons: np.ndarray, counts: np.ndarray, points: np.ndarray) -> np.ndarray:
    """:func:`_polygon_margin` of ``g`` polygons (polygon ``i`` the next ``counts[i]`` rows of
    ``polygons`` ``(q, 2)``, counter-clockwise) and points ``(g, 2)``: ``(g,)``."""
    g = len(counts)
    margins = np.full(g, -np.inf)
    owner = np.repeat(np.arange(g), counts)
    starts = np.cumsum(counts) - counts
    following = np.arange(1, len(polygons) + 1)
    closed = counts > 0
    following[(starts + counts - 1)[closed]] = starts[closed]
    edges = polygons[following] - polygons
    lengths = np.sqrt(edges[:, 0] * edges[:, 0] + edges[:, 1] * edges[:, 1])
    ok = lengths > 1e-15
    ix, iy = -edges[ok, 1] / lengths[ok], edges[ok, 0] / lengths[ok]
    owner = owner[ok]
    d = points[owner] - polygons[ok]
    dist = d[:, 0] * ix + d[:, 1] * iy
    has = np.bincount(owner, minlength=g) > 0
    if has.any():
        first = np.searchsorted(owner, np.flatnonzero(has))
        margins[has] = np.minimum.reduceat(dist, first)
    margins[counts < 3] = -np.inf
    return margins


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
) -> list[Placement]:
    """The placements of the kept facets, from their normals ``(k, 3)`` and their plane
    offsets, margins, solid angles, relative margins and fragilities ``(k,)`` (``com``: the
    centre of mass ``(3,)``), with drop probabilities from the solid angles, sorted (see
    :func:`stable_placements`)."""
    total = sum(solid_angles.tolist())
    k = len(normals)
    drop = solid_angles / total if total > 0 else np.full(k, 1.0 / k)
    poses = _resting_poses(normals, offsets, com)
    placements = [
        Placement(T_world_object=T, margin=m, grasp_ids=(), drop_probability=p, facet_normal=n,
                  relative_margin=r, fragility=f)
        for T, m, p, n, r, f in zip(poses, margins.tolist(), drop.tolist(), normals,
                                    relative.tolist(), fragility.tolist(), strict=True)
    ]  # fmt: skip
    keys = [
        (-round(p, 9), -round(m, 9), tuple(n))
        for p, m, n in zip(
            drop.tolist(), margins.tolist(), np.round(normals, 6).tolist(), strict=True
        )
    ]
    return [placements[i] for i in sorted(range(k), key=keys.__getitem__)]


# --- grasp association -----------------------------------------------------------------------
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
    grasps,
    gripper,
    obstacles=None,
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
    from lowlevel.collision import (
        collide_poses,
        geometry_local_aabb,
        halfspace_parameters,
    )
    from lowlevel.transform import invert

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

    hull_v = gripper.part_hull_vertices()
    boxes = [_local_box(V) for V in hull_v]  # the hull's box is the part's
    hits: dict[tuple[str, bool], np.ndarray] = {}

    def mark(reason: str, is_open: bool, mask: np.ndarray) -> None:
        key = (reason, is_open)
        hits[key] = hits.get(key, np.zeros((P, n), dtype=bool)) | mask

    # per part: the hull vertices nearest to its box's corners, which with the box bound the
    # hull's support from both sides
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)
    few = []
    for V, (c, h) in zip(hull_v, boxes, strict=True):
        corners = c + signs * h
        few.append(V[np.unique(np.argmin(np.linalg.norm(V[None] - corners[:, None], axis=2), 1))])

    def below(T: np.ndarray, j: int, normal: np.ndarray, offset: float) -> np.ndarray:
        """(P, n) bool: some vertex x of part ``j`` at poses ``T`` has normal·x <= offset
        (world frame). The hull's bounding box (whose support is at most the hull's) and a few
        of its vertices (at least) decide most poses; all the hull vertices the others."""
        R = T[..., :3, :3]
        # (P, n, 3): the normal in the part frame (as sums: stacked 3x3 products are slow)
        a = R[..., 0, :] * normal[0] + R[..., 1, :] * normal[1] + R[..., 2, :] * normal[2]
        base = T[..., 0, 3] * normal[0] + T[..., 1, 3] * normal[1] + T[..., 2, 3] * normal[2]
        c, h = boxes[j]
        box = a @ c - np.abs(a) @ h + base  # the box's lowest point
        out = np.matmul(a, few[j].T).min(axis=-1) + base <= offset
        idx = np.nonzero((box <= offset) & ~out)
        out[idx] = np.matmul(a[idx], hull_v[j].T).min(axis=-1) + base[idx] <= offset
        return out

    if table:
        up = np.array([0.0, 0.0, 1.0])
        for j, T, is_open in configs:
            mark(TABLE, is_open, below(T, j, up, -float(table_tolerance) - 1e-300))

    if obstacles is not None and n:
        part_geoms = gripper.part_geometries()
        # grasps the table removes are not tested against obstacle meshes (the costly part)
        skip = np.zeros((P, n), dtype=bool)
        for (reason, _), mask in hits.items():
            if reason == TABLE:
                skip |= mask
        for name in obstacles.names:
            body = obstacles.body(name)
            T_wb = np.asarray(body.T_world_body, dtype=np.float64)
            hs = halfspace_parameters(body.geometry)
            if hs is not None:
                n_w = T_wb[:3, :3] @ hs[0]
                d_w = hs[1] + n_w @ T_wb[:3, 3]
                for j, T, is_open in configs:
                    mark(name, is_open, below(T, j, n_w, d_w))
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
                mask = np.zeros((P, n), dtype=bool)
                mask[idx[0][found], idx[1][found]] = True
                mark(name, is_open, mask)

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
    grasps,
    gripper,
    obstacles=None,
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
