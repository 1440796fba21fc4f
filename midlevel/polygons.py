"""Convex support polygons in the plane: 2-D convex hulls (one or a padded batch), signed
distances of points to their boundaries and their inradii (largest inscribed circles), all
batched numpy for the placement planner (:mod:`midlevel.placements`) and the start and goal
checks.

Polygons are counter-clockwise ``(k, 2)`` arrays (metres); a batch of ``g`` polygons is one
``(sum(counts), 2)`` array and ``counts`` ``(g,)``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = [
    "convex_polygon_2d",
    "polygon_margin",
    "polygon_margins",
    "convex_polygons_2d",
    "polygon_inradius",
    "polygon_inradii",
]


def convex_polygon_2d(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull ``(k, 2)`` of ``(m, 2)`` points (monotone chain)."""
    pts = np.unique(np.round(points, 12), axis=0)  # lexicographic order, duplicates removed
    if len(pts) < 3:
        return pts
    if len(pts) > 16:  # many points (a tessellated support): qhull, counter-clockwise too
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


def polygon_margin(polygon: np.ndarray, point: np.ndarray) -> float:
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


def polygon_inradii(vertices: np.ndarray, counts: np.ndarray | Sequence[int]) -> np.ndarray:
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
    sizes = np.asarray(counts, dtype=np.int64).reshape(-1)
    n_poly = len(sizes)
    out = np.zeros(n_poly)
    if n_poly == 0 or len(v) == 0:
        return out
    owner = np.repeat(np.arange(n_poly), sizes)
    starts = np.cumsum(sizes) - sizes
    following = np.arange(1, len(v) + 1)
    closed = sizes > 0
    following[(starts + sizes - 1)[closed]] = starts[closed]
    # lines relative to each polygon's vertex mean: inward_i . x = c_i
    mean = np.stack([np.bincount(owner, v[:, i], n_poly) for i in range(2)], axis=1)
    rel = v - (mean / np.maximum(sizes, 1)[:, None])[owner]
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
    X, Y, C = padded
    radius, solved = _pivoted_inradii(X, Y, C, k)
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


def convex_polygons_2d(X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Counter-clockwise convex hulls, as :func:`convex_polygon_2d` computes them, of the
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
    of its row. The monotone chain of :func:`convex_polygon_2d`, every row in step: each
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


def polygon_margins(polygons: np.ndarray, counts: np.ndarray, points: np.ndarray) -> np.ndarray:
    """:func:`polygon_margin` of ``g`` polygons (polygon ``i`` the next ``counts[i]`` rows of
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


#: Public names of the helpers the placement planner and the checks share.
convex_polygon_2d = convex_polygon_2d
polygon_margin = polygon_margin
polygon_margins = polygon_margins
convex_polygons_2d = convex_polygons_2d
