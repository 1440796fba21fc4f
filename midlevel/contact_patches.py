"""Contact sampling for the grasp planner: surface samples and the patches a finger pad covers.

:func:`sample_surface` draws the candidate contacts; :func:`patch_normals` gives the mean
normal of the patch a pad resting on a contact covers; :func:`_patch_samples` cuts the surface
into the pieces those means (and the pads' seat points, :class:`~midlevel.seating.SeatCloud`)
are computed from.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from midlevel.seating import SeatCloud

__all__ = [
    "sample_surface",
    "patch_normals",
    "PATCH_NORMAL_CONE",
    "PATCH_SAMPLE_FRACTION",
    "MAX_PATCH_SAMPLES",
    "PATCH_DEPTH",
]


#: rad, surface normals more than this from a contact's own triangle normal are not part of
#: its patch (the other side of an edge, a wall across a slot).
PATCH_NORMAL_CONE = math.radians(55.0)


#: m, the surface more than this in front of or behind the plane of a contact's triangle is not
#: part of its patch (the pad does not reach it: a surface curving away, a step).
PATCH_DEPTH = 2e-3


#: Size of the pieces the surface is cut into for the patch normals' quadrature, as a fraction
#: of the patch radius (a patch averages about a hundred of them).
PATCH_SAMPLE_FRACTION = 1.0 / 3.0


#: About the largest number of those pieces (they grow on very large objects).
MAX_PATCH_SAMPLES = 200_000


#: Side of the cells that pool the triangles smaller than a piece (a finely tessellated mesh),
#: as a fraction of the piece size.
_POOL_FRACTION = 0.7


#: Side of the cells that pool the surface pieces into seat points (each cell's outermost
#: corner), as a fraction of the pad's footprint radius.
_SEAT_CELL = 0.4


#: Meshes of up to this many vertices give all of them to the seat points.
_SEAT_VERTICES = 20_000


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, count: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted uniform random points on a triangle mesh.

    Args:
        vertices: ``(n, 3)`` float; faces: ``(m, 3)`` int.
        count: number of points.
        seed: seed of the ``numpy`` generator.

    Returns:
        points ``(count, 3)`` float and the index ``(count,)`` int of the face of each.
    """
    tri = vertices[faces]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    face = rng.choice(len(faces), size=count, p=areas / areas.sum())
    r1, r2 = rng.random((2, count))
    s1 = np.sqrt(r1)
    a, b, c = (1.0 - s1), s1 * (1.0 - r2), s1 * r2
    t = tri[face]
    points = a[:, None] * t[:, 0] + b[:, None] * t[:, 1] + c[:, None] * t[:, 2]
    return points, face


def patch_normals(
    points: np.ndarray,
    triangle_normals: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    radius: float,
    samples: tuple | None = None,
) -> np.ndarray:
    """Outward unit normals ``(n, 3)`` of the surface patches of radius ``radius`` (m) around
    surface ``points`` ``(n, 3)``.

    A point's patch normal is the area-weighted mean normal of the surface within ``radius`` of
    it whose normal lies within :data:`PATCH_NORMAL_CONE` of its own triangle's normal
    (``triangle_normals`` ``(n, 3)``) and which lies within :data:`PATCH_DEPTH` of the plane of
    that triangle through the point (the surface a pad resting there can touch). The integral
    is a quadrature over the mesh cut into pieces about ``PATCH_SAMPLE_FRACTION * radius``
    across (:func:`_patch_samples`; deterministic). A point whose patch holds no piece keeps its
    triangle normal; ``radius == 0`` gives the triangle normals. ``samples`` reuses
    :func:`_patch_samples` ``(vertices, faces, radius)``.
    """
    own = np.asarray(triangle_normals, dtype=np.float64).reshape(-1, 3)
    if radius <= 0 or len(own) == 0:
        return own.copy()

    _, Ws, Ns, tree, _ = _patch_samples(vertices, faces, radius) if samples is None else samples
    pairs = cKDTree(np.asarray(points, dtype=np.float64).reshape(-1, 3)).sparse_distance_matrix(
        tree, radius, output_type="ndarray"
    )
    owner = pairs["i"].astype(np.int64)
    Nn = Ns[pairs["j"]]
    keep = np.einsum("ij,ij->i", Nn, own[owner]) >= math.cos(PATCH_NORMAL_CONE)
    rel = tree.data[pairs["j"]] - np.asarray(points, dtype=np.float64).reshape(-1, 3)[owner]
    keep &= np.abs(np.einsum("ij,ij->i", rel, own[owner])) <= PATCH_DEPTH
    o, m = owner[keep], Nn[keep] * Ws[pairs["j"][keep], None]
    n = len(own)
    acc = np.stack([np.bincount(o, weights=m[:, c], minlength=n) for c in range(3)], axis=1)
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(norm > 1e-12, acc / np.maximum(norm, 1e-300), own)


def _bisect_pieces(tri: np.ndarray, spacing: float) -> np.ndarray:
    """Triangles ``(q, 3, 3)`` that tile the triangles ``tri`` ``(m, 3, 3)`` with no edge
    longer than ``spacing`` (m): each longer one is split at the midpoint of its longest edge
    until none is (well-shaped pieces, also of slivers)."""
    done = [tri[:0]]
    cur = tri
    while len(cur):
        edge = np.linalg.norm(cur - np.roll(cur, -1, axis=1), axis=2)  # edge i: corner i -> i+1
        longest = np.argmax(edge, axis=1)
        split = edge[np.arange(len(cur)), longest] > spacing
        done.append(cur[~split])
        c = cur[split]
        # corners rotated so that the longest edge runs from corner 0 to corner 1
        turn = (np.arange(3)[None, :] + longest[split, None]) % 3
        c = np.take_along_axis(c, turn[:, :, None], axis=1)
        mid = 0.5 * (c[:, 0] + c[:, 1])
        cur = np.concatenate(
            [np.stack([c[:, 0], mid, c[:, 2]], axis=1), np.stack([mid, c[:, 1], c[:, 2]], axis=1)]
        )
    return np.concatenate(done)


def _patch_samples(vertices: np.ndarray, faces: np.ndarray, radius: float):
    """The surface samples the patch normals of radius ``radius`` (m) average over: points
    ``(s, 3)``, the area ``(s,)`` (m²) each stands for, their unit normals ``(s, 3)``, a
    ``cKDTree`` of the points, and the :class:`~midlevel.seating.SeatCloud` of the same pools
    (each pool's outermost corner along its normal).

    Deterministic: triangles longer than ``spacing = PATCH_SAMPLE_FRACTION * radius`` (or
    more, so that at most about :data:`MAX_PATCH_SAMPLES` pieces are made) are cut by
    longest-edge bisection into pieces no longer than it; the pieces and the shorter triangles
    are pooled in cubic cells of side ``_POOL_FRACTION * spacing`` by the direction of their
    normal (cells of 0.25 per component), and a sample is the area-weighted centroid and mean
    normal of one pool. A finely tessellated mesh, or one of slivers, thus gives about as many
    samples as a coarse one of the same surface."""
    V = np.asarray(vertices, dtype=np.float64)
    tri = V[np.asarray(faces, dtype=np.int64)]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    tri_area = 0.5 * np.linalg.norm(cross, axis=1)
    keep = tri_area > 0
    tri, cross, tri_area = tri[keep], cross[keep], tri_area[keep]
    tri_n = cross / (2.0 * tri_area[:, None])
    edge = np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2).max(axis=1)
    spacing = max(PATCH_SAMPLE_FRACTION * float(radius), 1e-9)
    # longest-edge bisection makes about 2 (edge / spacing)^2 pieces of a triangle
    while np.sum(np.maximum(1.0, 2.0 * (edge / spacing) ** 2)) > MAX_PATCH_SAMPLES:
        if spacing >= 1.0:
            break
        spacing *= 1.25
    small = edge <= spacing
    pieces = _bisect_pieces(tri[~small], spacing)
    p_cross = np.cross(pieces[:, 1] - pieces[:, 0], pieces[:, 2] - pieces[:, 0])
    p_area = 0.5 * np.linalg.norm(p_cross, axis=1)
    p_keep = p_area > 0
    centre = np.concatenate([tri[small].mean(axis=1), pieces[p_keep].mean(axis=1)])
    area = np.concatenate([tri_area[small], p_area[p_keep]])
    normal = np.concatenate([tri_n[small], p_cross[p_keep] / (2.0 * p_area[p_keep, None])])
    cell = np.floor((centre - centre.min(axis=0)) / (_POOL_FRACTION * spacing)).astype(np.int64)
    ncell = np.minimum(np.floor((normal + 1.0) / 0.25), 7).astype(np.int64)
    dims = cell.max(axis=0) + 1
    key = ((cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]) * 512
    key += ncell[:, 0] * 64 + ncell[:, 1] * 8 + ncell[:, 2]
    _, pool = np.unique(key, return_inverse=True)
    pool = pool.reshape(-1)
    n = int(pool.max()) + 1
    W = np.bincount(pool, weights=area, minlength=n)
    # float sums (numpy's stubs type bincount's result as int, whatever its weights)
    S: np.ndarray = np.stack(
        [np.bincount(pool, weights=area * centre[:, c], minlength=n) for c in range(3)], 1
    )
    N: np.ndarray = np.stack(
        [np.bincount(pool, weights=area * normal[:, c], minlength=n) for c in range(3)], 1
    )
    S /= W[:, None]
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)
    return (
        S,
        W,
        N,
        cKDTree(S),
        _seat_cloud(
            np.concatenate([tri[small], pieces[p_keep]]), pool, S, W, N, _SEAT_CELL * radius,
            _seat_vertices(V, np.asarray(faces, dtype=np.int64)[keep], cross, ~small),
        ),
    )  # fmt: skip


def _seat_vertices(V: np.ndarray, F: np.ndarray, cross: np.ndarray, large: np.ndarray):
    """Mesh vertices for the seat points, with their area-weighted normals ``(e, 3)``: all of
    them up to :data:`_SEAT_VERTICES` (the peaks of a scan are its vertices; a pool keeps
    one), else the corners of the ``large`` triangles (those cut into pieces). ``F`` ``(m, 3)``
    and ``cross`` ``(m, 3)`` are the triangles of positive area and their edge cross
    products."""
    n = len(V)
    acc = np.stack(
        [sum(np.bincount(F[:, k], weights=cross[:, c], minlength=n) for k in range(3))
         for c in range(3)], axis=1,
    )  # fmt: skip
    used = np.unique(F if n <= _SEAT_VERTICES else F[large])
    return V[used], acc[used]


def _seat_cloud(
    pieces: np.ndarray,
    pool: np.ndarray,
    S: np.ndarray,
    W: np.ndarray,
    N: np.ndarray,
    cell: float,
    extra: tuple[np.ndarray, np.ndarray] | None = None,
) -> SeatCloud:
    """The :class:`~midlevel.seating.SeatCloud` of the surface pieces ``(q, 3, 3)`` pooled by
    :func:`_patch_samples` (``pool`` ``(q,)``; the pools' centroids ``S``, areas ``W`` and unit
    normals ``N``): the pools are pooled again in cubic cells of side ``cell`` (m) of their
    centroids; each cell gives its area-weighted mean normal, its area and its outermost piece
    corner along that normal. ``extra``: more points ``(e, 3)`` and their (not necessarily
    unit) normals, of no area (mesh vertices)."""
    corners = pieces.reshape(-1, 3)
    owner = np.repeat(pool, 3)
    # each pool's outermost corner along its normal, then each cell's outermost of those
    peak = corners[_first_max(np.einsum("ij,ij->i", corners, N[owner]), owner, len(S))]
    key = np.floor((S - S.min(axis=0)) / cell).astype(np.int64)
    dims = key.max(axis=0) + 1
    _, seat = np.unique(
        (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2], return_inverse=True
    )
    seat = seat.reshape(-1)
    n = int(seat.max()) + 1
    A = np.bincount(seat, weights=W, minlength=n)
    M: np.ndarray = np.stack(  # float sums (see _patch_samples)
        [np.bincount(seat, weights=W * N[:, c], minlength=n) for c in range(3)], 1
    )
    M /= np.maximum(np.linalg.norm(M, axis=1, keepdims=True), 1e-300)
    points = peak[_first_max(np.einsum("ij,ij->i", peak, M[seat]), seat, n)]
    if extra is not None and len(extra[0]):
        en = extra[1] / np.maximum(np.linalg.norm(extra[1], axis=1, keepdims=True), 1e-300)
        points, M = np.concatenate([points, extra[0]]), np.concatenate([M, en])
        A = np.concatenate([A, np.zeros(len(en))])
    return SeatCloud(points, M, A, cell, cKDTree(points))


def _first_max(values: np.ndarray, owner: np.ndarray, n: int) -> np.ndarray:
    """``(n,)`` int: for each owner in ``range(n)`` (every one owning some of ``values``), the
    first index of its largest value."""
    top = np.full(n, -np.inf)
    np.maximum.at(top, owner, values)
    at = np.nonzero(values >= top[owner])[0]
    first = np.full(n, len(values), dtype=np.int64)
    np.minimum.at(first, owner[at], at)
    return first
