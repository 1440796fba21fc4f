"""Ray casting and point queries on closed triangle meshes, batched over numpy arrays.

:func:`first_ray_hits` finds the nearest triangle along many rays (all pairs in numpy, or
manifold3d's bounding-volume hierarchy for large meshes); :func:`points_inside` tells which
points lie inside a closed mesh (winding numbers); :func:`_on_surface` tells which points lie
near an open surface. The grasp planner (:mod:`midlevel.grasps`) and its hand-collision test
(:mod:`midlevel.hand_collision`) use them.
"""

from __future__ import annotations

import hashlib
import math

import manifold3d as m3
import numpy as np
from scipy.spatial import ConvexHull, QhullError, cKDTree

__all__ = ["BVH_MIN_PAIRS", "first_ray_hits", "points_inside"]


#: Rays x triangles above which :func:`first_ray_hits` goes through a bounding-volume
#: hierarchy (manifold3d's ray casting) instead of the batched all-pairs numpy test, and poses
#: x vertices above which the hand screening uses a simplified mesh
#: (:func:`~midlevel.hand_collision.screening_points`); the catalogue objects stay below it.
BVH_MIN_PAIRS = 1 << 20


#: ``(Manifold, face map, digest)`` of a closed mesh (see :func:`_mesh_bvh`)
_MeshBVH = tuple[m3.Manifold, np.ndarray, str]
#: mesh digest -> (Manifold, face map, digest), or None for a mesh manifold3d refuses
_BVH_CACHE: dict[str, _MeshBVH | None] = {}


def _mesh_bvh(vertices: np.ndarray, faces: np.ndarray) -> _MeshBVH | None:
    """``(manifold, face_map, digest)`` for the closed mesh ``(vertices, faces)``, or ``None``
    when manifold3d refuses it (not manifold). ``face_map`` ``(m,)`` int maps manifold3d's
    triangle index to the index in ``faces``. The last few meshes are kept (a mesh is queried by the
    ray pairing and then by the hand-collision containment test)."""
    V = np.array(vertices, dtype=np.float64, order="C")  # writable copies for manifold3d
    F = np.array(faces, dtype=np.int64, order="C")
    key = hashlib.sha1(V.tobytes() + F.tobytes()).hexdigest()
    if key in _BVH_CACHE:
        return _BVH_CACHE[key]
    solid = m3.Manifold(
        m3.Mesh64(
            vert_properties=V,
            tri_verts=F.astype(np.uint64),
            face_id=np.arange(len(F), dtype=np.uint32),
        )
    )
    if solid.status() != m3.Error.NoError or solid.num_tri() != len(F):
        entry = None
    else:
        entry = (solid, np.asarray(solid.to_mesh64().face_id, dtype=np.int64), key)
    while len(_BVH_CACHE) >= 4:
        _BVH_CACHE.pop(next(iter(_BVH_CACHE)))
    _BVH_CACHE[key] = entry
    return entry


def _segment_lengths(origins: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``(n,)`` length, metres, of rays from ``origins`` ``(n, 3)`` that reaches past every
    corner of the box ``[lo, hi]``: a segment that long finds every hit a ray can have."""
    far = np.maximum(np.abs(origins - lo), np.abs(origins - hi))
    return 1.001 * np.linalg.norm(far, axis=1) + 1e-9


def _bvh_ray_hits(
    bvh: _MeshBVH,
    origins: np.ndarray,
    directions: np.ndarray,
    lengths: np.ndarray,
    t_min: float | None,
) -> list[list[tuple[float, m3.RayHit]]]:
    """manifold3d's hits ``(distance in metres, RayHit)``, sorted by distance, of each ray
    ``origin + t * direction``, ``0 <= t <= length``. manifold3d tests every triangle of the
    segment's bounding box, so each ray goes in pieces of 1/16 of the box diagonal. With
    ``t_min`` given, a ray stops at its first piece with a hit beyond ``t_min``."""
    solid = bvh[0]
    piece = float(np.max(lengths)) / 16.0
    out: list[list[tuple[float, m3.RayHit]]] = [[] for _ in range(len(origins))]
    todo = list(range(len(origins)))
    start = 0.0
    while todo:
        nxt = []
        for i in todo:
            o, d = origins[i], directions[i]
            end = min(start + piece, float(lengths[i]))
            a, b = o + start * d, o + end * d
            found = False
            for h in solid.ray_cast(tuple(a.tolist()), tuple(b.tolist())):
                t = start + h.distance * (end - start)
                out[i].append((t, h))
                found = found or (t_min is not None and t > t_min)
            if not found and end < lengths[i]:
                nxt.append(i)
        todo = nxt
        start += piece
    return out


def first_ray_hits(
    origins: np.ndarray,
    directions: np.ndarray,
    triangles: np.ndarray,
    t_min: float = 0.0,
    chunk_pairs: int = 1 << 20,
    mesh: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest ray-triangle hits (Moller-Trumbore, vectorised over rays x triangles).

    With more than :data:`BVH_MIN_PAIRS` rays x triangles and the closed mesh ``mesh`` the
    ``triangles`` come from, the rays go through manifold3d's bounding-volume hierarchy
    instead (the same hits to rounding; face indices are those of ``mesh``'s faces, the order
    of ``triangles``).

    Args:
        origins: ``(n, 3)`` float ray origins; directions: ``(n, 3)`` float unit directions.
        triangles: ``(m, 3, 3)`` float triangle corners.
        t_min: hits closer than this distance (metres) are ignored.
        chunk_pairs: rays are processed in chunks of about this many ray-triangle pairs.
        mesh: optional ``(vertices (k, 3) float, faces (m, 3) int)`` with
            ``vertices[faces] == triangles``.

    Returns:
        distance ``(n,)`` float (``inf`` for a miss) and face index ``(n,)`` int (``-1``).
    """
    origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
    triangles = np.asarray(triangles, dtype=np.float64)
    bvh = None
    if mesh is not None and len(origins) * len(triangles) > BVH_MIN_PAIRS:
        bvh = _mesh_bvh(*mesh)
    if bvh is not None:
        corners = triangles.reshape(-1, 3)
        lengths = _segment_lengths(origins, corners.min(axis=0), corners.max(axis=0))
        t_out = np.full(len(origins), np.inf)
        f_out = np.full(len(origins), -1, dtype=np.int64)
        for i, hits in enumerate(_bvh_ray_hits(bvh, origins, directions, lengths, t_min)):
            for distance, h in hits:
                if distance > t_min:
                    t_out[i], f_out[i] = distance, bvh[1][h.face_id]
                    break
        return t_out, f_out
    v0 = triangles[:, 0]
    e1 = triangles[:, 1] - v0
    e2 = triangles[:, 2] - v0
    n, m = len(origins), len(triangles)
    t_out = np.full(n, np.inf)
    f_out = np.full(n, -1, dtype=np.int64)
    step = max(1, chunk_pairs // max(m, 1))
    tol = 1e-9
    for lo in range(0, n, step):
        o = origins[lo : lo + step, None, :]
        d = directions[lo : lo + step, None, :]
        pvec = np.cross(d, e2)  # (r, m, 3)
        det = np.einsum("mk,rmk->rm", e1, pvec)
        ok = np.abs(det) > 1e-18
        inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
        tvec = o - v0
        u = np.einsum("rmk,rmk->rm", tvec, pvec) * inv
        qvec = np.cross(tvec, e1)
        v = np.einsum("rk,rmk->rm", d[:, 0], qvec) * inv
        t = np.einsum("mk,rmk->rm", e2, qvec) * inv
        ok &= (u >= -tol) & (v >= -tol) & (u + v <= 1.0 + tol) & (t > t_min)
        t = np.where(ok, t, np.inf)
        best = np.argmin(t, axis=1)
        tb = t[np.arange(len(t)), best]
        t_out[lo : lo + step] = tb
        f_out[lo : lo + step] = np.where(np.isfinite(tb), best, -1)
    return t_out, f_out


def _point_triangle_distances(points: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """``(n,)`` distance (m) from each point ``(n, 3)`` to its triangle ``(n, 3, 3)``: to the
    foot on the triangle's plane when it falls inside, else to the nearest edge."""
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    foot = points - np.einsum("ij,ij->i", points - a, n)[:, None] * n
    inside = np.ones(len(points), dtype=bool)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(v - u, foot - u), n) >= 0
    best = np.where(inside, np.linalg.norm(points - foot, axis=1), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        e = v - u
        s = np.einsum("ij,ij->i", points - u, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-300)
        closest = u + np.clip(s, 0.0, 1.0)[:, None] * e
        best = np.minimum(best, np.linalg.norm(points - closest, axis=1))
    return best


def _on_surface(points: np.ndarray, surface, depth: float) -> np.ndarray:
    """``(n,)`` bool: whether the open ``surface`` (``trimesh.Trimesh``) passes within ``depth``
    (m) of each contact ``points`` ``(n, 3)`` of the solid that stands for it (its convex
    hull), so that a pad which gives ``depth`` touches the surface there rather than a hull
    bridge over a hole. Candidate triangles come from a k-d tree of their centroids (those
    within ``depth`` plus the largest centroid-to-corner distance); the distances are exact."""
    tri = np.asarray(surface.triangles, dtype=np.float64)
    centroid = tri.mean(axis=1)
    reach = float(np.max(np.linalg.norm(tri - centroid[:, None], axis=2))) + depth
    near = cKDTree(points).sparse_distance_matrix(cKDTree(centroid), reach, output_type="ndarray")
    i, j = near["i"].astype(np.int64), near["j"].astype(np.int64)
    close = _point_triangle_distances(points[i], tri[j]) <= depth + 1e-9
    out = np.zeros(len(points), dtype=bool)
    out[i[close]] = True
    return out


def points_inside(
    points: np.ndarray, vertices: np.ndarray, faces: np.ndarray, chunk: int = 2_000_000
) -> np.ndarray:
    """``(p,)`` bool: which ``points`` ``(p, 3)`` lie inside the closed mesh ``(vertices, faces)``.

    The winding number of a closed, outward-oriented mesh is ``1`` inside and ``0`` outside. It
    is counted along a ray ``+z`` from each point inside the mesh's convex hull (the others
    are outside), batched through a grid of the triangles' shadows (:func:`_z_ray_winding`);
    for the few points whose ray passes through an edge or a vertex it is the sum of the signed
    solid angles of the triangles instead (Van Oosterom and Strackee's formula; ``4π`` inside).
    ``chunk`` bounds the points x triangles of that sum at once.
    """
    P_all = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    result = np.zeros(len(P_all), dtype=bool)
    # only points inside the mesh's bounding box can be inside the mesh
    lo, hi = V.min(axis=0), V.max(axis=0)
    in_box = np.all((P_all >= lo) & (P_all <= hi), axis=1)
    if np.count_nonzero(in_box) > 64:  # ... and only points inside its convex hull
        try:
            eq = ConvexHull(V).equations  # (h, 4): outward unit normal, offset
        except (QhullError, ValueError):  # flat: the box test alone
            eq = None
        if eq is not None:
            tol = 1e-9 * float(np.max(hi - lo))
            idx = np.nonzero(in_box)[0]
            in_box[idx] = np.all(P_all[idx] @ eq[:, :3].T + eq[:, 3] <= tol, axis=1)
    P = P_all[in_box]
    tri = V[F]  # (f, 3, 3)
    winding, unsure = _z_ray_winding(P, tri)
    out = winding != 0
    # the points whose ray meets an edge, a vertex or a triangle edge-on: solid angles
    idx = np.nonzero(unsure)[0]
    out[idx] = _solid_angle_inside(P[idx], tri, chunk)
    result[in_box] = out
    return result


def _z_ray_winding(points: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Winding numbers ``(p,)`` int of the closed, outward triangles ``tri`` ``(f, 3, 3)`` at
    ``points`` ``(p, 3)``, counted along the ray ``+z`` from each point (exits minus entries:
    ``1`` inside, ``0`` outside), and ``(p,)`` bool: the points whose count is not sure (the
    ray passes within a relative 1e-9 of a triangle's edge or vertex, starts on a triangle, or
    meets a triangle edge-on); their winding number is left at 0.

    The triangles' shadows on the xy plane go into a uniform grid of about ``f`` cells, so each
    point is tested against the few triangles whose shadow's box holds its cell."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    n = len(P)
    winding = np.zeros(n, dtype=np.int64)
    unsure = np.zeros(n, dtype=bool)
    if n == 0 or len(tri) == 0:
        return winding, unsure
    xy = tri[:, :, :2]
    lo, hi = xy.min(axis=1), xy.max(axis=1)  # (f, 2) shadow boxes
    g_lo, g_hi = lo.min(axis=0), hi.max(axis=0)
    scale = float(np.max(g_hi - g_lo)) or 1.0
    cells = max(1, int(math.sqrt(len(tri))))
    size = np.maximum((g_hi - g_lo) / cells, 1e-12 * scale)
    tol = 1e-9 * scale
    c_lo = np.clip(np.floor((lo - tol - g_lo) / size).astype(np.int64), 0, cells - 1)
    c_hi = np.clip(np.floor((hi + tol - g_lo) / size).astype(np.int64), 0, cells - 1)
    # (triangle, cell) pairs: every cell of each shadow box
    span = c_hi - c_lo + 1
    count = span[:, 0] * span[:, 1]
    t_of = np.repeat(np.arange(len(tri)), count)
    k = np.arange(len(t_of)) - np.repeat(np.cumsum(count) - count, count)
    cx = c_lo[t_of, 0] + k % span[t_of, 0]
    cy = c_lo[t_of, 1] + k // span[t_of, 0]
    cell = cx * cells + cy
    order = np.argsort(cell, kind="stable")
    cell_tris = t_of[order]
    start = np.searchsorted(cell[order], np.arange(cells * cells + 1))
    # the points' cells (points outside the grid meet no shadow)
    inside_grid = np.all((P[:, :2] >= g_lo - tol) & (P[:, :2] <= g_hi + tol), axis=1)
    pid_all = np.nonzero(inside_grid)[0]
    pc = np.clip(np.floor((P[pid_all, :2] - g_lo) / size).astype(np.int64), 0, cells - 1)
    pcell_all = pc[:, 0] * cells + pc[:, 1]
    per_all = start[pcell_all + 1] - start[pcell_all]
    # points in pieces of about 2**21 (point, triangle) pairs
    step = 1 << 21
    cuts = np.searchsorted(np.cumsum(per_all), np.arange(step, int(per_all.sum()), step))
    for lo_k, hi_k in zip(np.r_[0, cuts], np.r_[cuts, len(pid_all)], strict=True):
        pid, pcell, per = pid_all[lo_k:hi_k], pcell_all[lo_k:hi_k], per_all[lo_k:hi_k]
        i = np.repeat(pid, per)
        first = np.repeat(start[pcell], per)
        j = cell_tris[first + np.arange(len(i)) - np.repeat(np.cumsum(per) - per, per)]
        _count_crossings(P, tri, tol, i, j, winding, unsure)
    winding[unsure] = 0
    return winding, unsure


def _count_crossings(P, tri, tol, i, j, winding, unsure) -> None:
    """Add to ``winding`` the crossings of the rays ``+z`` from ``P[i]`` with the triangles
    ``tri[j]`` (shadows ``xy[j]``, boxes ``lo[j]``, ``hi[j]``), and set ``unsure`` for the points
    that pass within ``tol`` of a shadow's edge or start within ``tol`` of a triangle (see
    :func:`_z_ray_winding`)."""
    # 2-D edge functions of each point against its candidate shadows, and its distance to
    # the shadows' edges: a point within ``tol`` of one is not sure
    q = P[i, :2]
    corners = (tri[j, 0, :2], tri[j, 1, :2], tri[j, 2, :2])
    e = []
    doubt = np.zeros(len(i), dtype=bool)
    for u, v in ((corners[1], corners[2]), (corners[2], corners[0]), (corners[0], corners[1])):
        d = v - u
        r = q - u
        e.append(d[:, 0] * r[:, 1] - d[:, 1] * r[:, 0])
        s = np.clip(np.sum(r * d, axis=1) / np.maximum(np.sum(d * d, axis=1), 1e-300), 0.0, 1.0)
        doubt |= np.sum((r - s[:, None] * d) ** 2, axis=1) <= tol * tol
    e0, e1, e2 = e
    area = e0 + e1 + e2  # twice the signed shadow area
    # strictly inside the shadow (a triangle seen edge-on has no inside)
    hit = ~doubt & (((e0 > 0) & (e1 > 0) & (e2 > 0)) | ((e0 < 0) & (e1 < 0) & (e2 < 0)))
    # the height of the triangle's plane over the point, from the barycentric weights
    w = np.stack([e0, e1, e2], axis=1)[hit] / area[hit, None]
    z = np.einsum("ij,ij->i", w, tri[j[hit], :, 2])
    dz = z - P[i[hit], 2]
    above = dz > tol
    doubt[np.nonzero(hit)[0][np.abs(dz) <= tol]] = True
    # a triangle whose shadow turns counter-clockwise faces up (+z): the ray leaves there
    sign = np.where(area[hit] > 0, 1, -1)
    np.add.at(winding, i[hit][above], sign[above])
    unsure[i[doubt]] = True


def _solid_angle_inside(P: np.ndarray, tri: np.ndarray, chunk: int = 2_000_000) -> np.ndarray:
    """``(p,)`` bool: the generalised winding number of the triangles ``tri`` ``(f, 3, 3)`` at
    ``P`` ``(p, 3)`` is above one half (Van Oosterom and Strackee's solid angles, batched over
    points x triangles in chunks of about ``chunk`` pairs)."""
    out = np.zeros(len(P), dtype=bool)
    step = max(1, chunk // max(len(tri), 1))
    for s in range(0, len(P), step):
        d = tri[None] - P[s : s + step, None, None, :]  # (p, f, 3, 3)
        a, b, c = d[:, :, 0], d[:, :, 1], d[:, :, 2]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        num = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("pfi,pfi->pf", a, b) * lc
            + np.einsum("pfi,pfi->pf", a, c) * lb
            + np.einsum("pfi,pfi->pf", b, c) * la
        )
        winding = 2.0 * np.arctan2(num, den).sum(axis=1)
        out[s : s + step] = np.abs(winding) > 2.0 * np.pi
    return out
