"""The convex hull of an object and the support polygons of its facets (placement planner).

:func:`_convex_hull` computes the hull as trimesh would; :class:`_SupportPolygons` gives, in
batches, the support polygon of each facet plane (the hull vertices near it) and the margin of
the centre of mass in it; :func:`_cluster_facets` and :func:`_same_face` merge the hull facets
a rough face forms into one support; :func:`_triangle_solid_angles` gives the solid angles the
drop probabilities come from.

Everything here is a step of :func:`~midlevel.placements.stable_placements` (no public names).
"""

from __future__ import annotations

from collections.abc import Iterator
from itertools import chain

import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

from midlevel.facet_grouping import _facet_labels
from midlevel.polygons import _padded_chunks, convex_polygons_2d, polygon_margins

__all__: list[str] = []


def _convex_hull(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The convex hull of ``points`` ``(n, 3)`` as the triangles ``trimesh.convex.convex_hull``
    makes of it: ``(vertices (v, 3), faces (m, 3) int64, normals (m, 3), areas (m,))``.

    qhull (``QbB Pp Qt``, retried with ``QJ``) gives the triangles; the vertices are the points
    they use, in the points' order; triangles whose edge cross product is within trimesh's
    zero tolerance are dropped; each is wound so that its normal points out of the hull (the
    side of qhull's facet plane); normals and areas are computed the way trimesh computes
    them, so they are the same numbers."""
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
    polygons, counts = convex_polygons_2d(
        np.einsum("kwj,kj->kw", P, u), np.einsum("kwj,kj->kw", P, v)
    )
    com_2d = np.stack([u @ com, v @ com], axis=1)
    return polygon_margins(polygons, counts, com_2d)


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
                polygons, counts[planes] = convex_polygons_2d(*flat)
                pieces.append(polygons)
                owners.append(np.repeat(planes, counts[planes]))
        polygons = np.concatenate(pieces)[np.argsort(np.concatenate(owners), kind="stable")]
        com_2d = np.stack([u @ self.com, v @ self.com], axis=1)
        return offsets, polygons, counts, polygon_margins(polygons, counts, com_2d)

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
                planes, counts, indices = (np.concatenate(x) for x in zip(*group, strict=True))
                yield planes, counts, indices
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
