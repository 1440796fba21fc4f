"""Grasp checks: the object's section between the finger pads and the pad contact model,
computed on the plan's object mesh and the plan's gripper parts.

Everything here works in the *jaw frame*: the TCP frame turned about its z so that the jaw
axis is ``y`` (:meth:`~tamp.checks.validate.robot.ReplayGripper.T_tcp_jaw`); the pads span
``|x| <= pad_width / 2`` and ``|z| <= finger_length / 2``.

Pad contact model (the grasp planner's too): at the jaw width ``w`` the pad plane of the finger
with ``finger_sign`` ``s`` is ``y = s w / 2``, and the *depth* of a point is ``s y - w / 2``,
how far behind that plane (into the finger) it lies. The object may reach into a finger only
through its pad layer: the deepest point of the object inside the finger must lie at most
:data:`~tamp.checks.validate.tolerances.PAD_COMPLIANCE` (1 mm) deep. The other parts of the gripper
(palm, body) must not overlap the object (they are shrunk by
:data:`~tamp.checks.validate.tolerances.HAND_OVERLAP_TOL`, so that touching passes).

Both are computed exactly on the parts' convex hulls (the plan's parts are boxes and hulls):
the maximum of a linear function over the intersection of the object's solid with a convex
part is reached at a vertex of that intersection, and those vertices are object vertices
inside the part, object edges crossing the part's faces, part edges crossing the object's
triangles and part vertices inside the object (:func:`deepest_point`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError

from tamp.checks.validate.geometry import invert
from tamp.checks.validate.robot import ReplayGripper
from tamp.checks.validate.tolerances import HAND_OVERLAP_TOL, PAD_COMPLIANCE, WIDTH_MATCH_TOL

__all__ = [
    "jaw_lines",
    "pad_section",
    "ConvexPart",
    "convex_part",
    "deepest_point",
    "finger_penetration",
    "hand_overlaps",
    "grasp_contact_problem",
]


def jaw_lines(
    vertices: np.ndarray, faces: np.ndarray, T_object_jaw: np.ndarray, xz: np.ndarray
) -> list[np.ndarray]:
    """Sorted ``y`` of the crossings of the object's surface with the lines along the jaw axis
    through the points ``xz`` ``(g, 2)`` (jaw frame, metres); one array per line."""
    T = invert(T_object_jaw)
    P = np.asarray(vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    tri = P[np.asarray(faces)]  # (m, 3, 3)
    xz = np.asarray(xz, dtype=np.float64).reshape(-1, 2) + np.array([1.234e-7, 2.345e-7])
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    near = (lo[:, 0] <= xz[:, 0].max()) & (hi[:, 0] >= xz[:, 0].min())
    near &= (lo[:, 2] <= xz[:, 1].max()) & (hi[:, 2] >= xz[:, 1].min())
    tri = tri[near]
    if len(tri) == 0:
        return [np.zeros(0) for _ in range(len(xz))]
    a = tri[:, 0]
    e1 = tri[:, 1] - a
    e2 = tri[:, 2] - a
    den = e1[:, 0] * e2[:, 2] - e2[:, 0] * e1[:, 2]
    ok = np.abs(den) > 1e-14  # triangles seen edge-on along y cannot be hit by a y line
    a, e1, e2, den = a[ok], e1[ok], e2[ok], den[ok]
    dx = xz[:, :1] - a[None, :, 0]  # (g, m)
    dz = xz[:, 1:] - a[None, :, 2]
    u = (dx * e2[None, :, 2] - e2[None, :, 0] * dz) / den
    v = (e1[None, :, 0] * dz - dx * e1[None, :, 2]) / den
    hit = (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0)
    y = a[None, :, 1] + u * e1[None, :, 1] + v * e2[None, :, 1]
    return [np.sort(y[r][hit[r]]) for r in range(len(xz))]


def pad_section(
    vertices: np.ndarray,
    faces: np.ndarray,
    T_object_jaw: np.ndarray,
    pad_width: float,
    pad_length: float,
    n: int = 9,
) -> list[np.ndarray] | None:
    """Crossings of the object's surface with lines along the jaw axis through an ``n x n``
    grid of the pad rectangle, one sorted array per line that meets the object; ``None`` when
    none does."""
    hx, hz = pad_width / 2.0, pad_length / 2.0
    gx, gz = np.meshgrid(np.linspace(-hx, hx, n) * 0.999, np.linspace(-hz, hz, n) * 0.999)
    lines = jaw_lines(vertices, faces, T_object_jaw, np.stack([gx.ravel(), gz.ravel()], 1))
    lines = [ys for ys in lines if len(ys)]
    return lines or None


@dataclass(frozen=True, eq=False)
class ConvexPart:
    """A convex polytope (metres, one frame).

    Attributes:
        vertices: ``(k, 3)`` float corners.
        planes: ``(h, 4)`` float ``(n, c)`` with ``n . x + c <= 0`` inside, ``n`` unit.
        edges: ``(e, 2)`` int, pairs of ``vertices`` rows (the sides of a triangulation of the
            faces: every edge, and some segments inside faces).
    """

    vertices: np.ndarray
    planes: np.ndarray
    edges: np.ndarray


def _hull(points: np.ndarray) -> ConvexPart:
    hull = ConvexHull(points)
    keep = np.unique(hull.vertices)
    remap = np.full(len(points), -1, dtype=np.int64)
    remap[keep] = np.arange(len(keep))
    tri = remap[hull.simplices]
    edges = np.unique(
        np.sort(np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])), axis=0
    )
    planes = np.unique(np.round(hull.equations, 12), axis=0)
    return ConvexPart(points[keep], planes, edges)


def convex_part(points: np.ndarray, shrink: float = 0.0) -> ConvexPart | None:
    """The convex hull of ``points`` ``(n, 3)``, its faces moved ``shrink`` (m) inwards;
    ``None`` when nothing is left."""
    points = np.asarray(points, dtype=np.float64)
    part = _hull(points)
    if shrink <= 0.0:
        return part

    planes = part.planes.copy()
    planes[:, 3] += shrink
    inner = part.vertices.mean(axis=0)
    if np.max(planes[:, :3] @ inner + planes[:, 3]) >= 0.0:
        return None
    try:
        corners = HalfspaceIntersection(planes, inner).intersections
    except QhullError:
        return None
    return _hull(corners)


def _inside(points: np.ndarray, part: ConvexPart, eps: float = 1e-12) -> np.ndarray:
    return np.all(points @ part.planes[:, :3].T + part.planes[:, 3] <= eps, axis=-1)


def deepest_point(
    vertices: np.ndarray, faces: np.ndarray, part: ConvexPart, direction: np.ndarray
) -> float:
    """The maximum of ``direction . x`` (``direction`` ``(3,)``) over the points ``x`` of the
    closed object solid ``(vertices (n, 3), faces (m, 3))`` that lie in ``part`` (all in one
    frame, metres); ``-inf`` when they do not meet.

    Exact up to rounding: the maximum is reached at a vertex of the intersection, and every
    such vertex is among the candidates tested here (object vertices in the part, object
    edges through the part's face planes, part edges through object triangles, part corners
    inside the object by crossing parity along ``y``).
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    g = np.asarray(direction, dtype=np.float64)
    lo, hi = part.vertices.min(axis=0) - 1e-9, part.vertices.max(axis=0) + 1e-9
    tri = V[F]
    near = np.all((tri.max(axis=1) >= lo) & (tri.min(axis=1) <= hi), axis=1)
    best = -np.inf
    cand = []
    if near.any():
        Fn = F[near]
        # object vertices inside the part
        used = np.unique(Fn)
        P = V[used]
        cand.append(P[_inside(P, part)])
        # object edges through the part's face planes
        E = np.unique(
            np.sort(np.concatenate([Fn[:, [0, 1]], Fn[:, [1, 2]], Fn[:, [2, 0]]])), axis=0
        )
        a, b = V[E[:, 0]], V[E[:, 1]]
        n, c = part.planes[:, :3], part.planes[:, 3]
        ha = a @ n.T + c  # (e, h)
        hb = b @ n.T + c
        cross = (ha <= 0) != (hb <= 0)
        ei, hj = np.nonzero(cross)
        t = ha[ei, hj] / (ha[ei, hj] - hb[ei, hj])
        X = a[ei] + t[:, None] * (b[ei] - a[ei])
        cand.append(X[_inside(X, part, 1e-10)])
        # part edges through object triangles (Moller-Trumbore, segments)
        tn = tri[near]
        o = part.vertices[part.edges[:, 0]]
        d = part.vertices[part.edges[:, 1]] - o  # (k, 3), t in [0, 1]
        v0 = tn[:, 0]
        e1, e2 = tn[:, 1] - v0, tn[:, 2] - v0
        pvec = np.cross(d[:, None], e2[None])  # (k, m, 3)
        det = np.einsum("mi,kmi->km", e1, pvec)
        ok = np.abs(det) > 1e-20
        inv = np.divide(1.0, det, out=np.zeros_like(det), where=ok)
        tvec = o[:, None] - v0[None]
        u = np.einsum("kmi,kmi->km", tvec, pvec) * inv
        qvec = np.cross(tvec, e1[None])
        v = np.einsum("ki,kmi->km", d, qvec) * inv
        s = np.einsum("mi,kmi->km", e2, qvec) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (s >= 0) & (s <= 1)
        ki, _ = np.nonzero(hit)
        cand.append(o[ki] + s[hit][:, None] * d[ki])
    # part corners inside the object
    C = part.vertices
    lines = jaw_lines(V, F, np.eye(4), C[:, [0, 2]])
    inside = np.array([np.sum(ys > p[1]) % 2 == 1 for p, ys in zip(C, lines, strict=True)])
    cand.append(C[inside])
    pts = np.concatenate(cand)
    if len(pts):
        best = float(np.max(pts @ g))
    return best


def _parts_in_jaw_frame(gripper: ReplayGripper, width: float):
    """``(part, vertices (n, 3) in the jaw frame)`` of every part at ``width`` (m)."""
    T_jaw_tcp = invert(gripper.T_tcp_jaw())
    for part in gripper.parts:
        T = T_jaw_tcp @ gripper.part_pose(part, width)
        yield part, np.asarray(part.vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def _object_in_jaw_frame(vertices: np.ndarray, T_object_jaw: np.ndarray) -> np.ndarray:
    T = invert(T_object_jaw)
    return np.asarray(vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def finger_penetration(
    vertices: np.ndarray,
    faces: np.ndarray,
    T_object_jaw: np.ndarray,
    gripper: ReplayGripper,
    width: float,
) -> float:
    """How deep (m) the object reaches into the plan's fingers at jaw ``width`` (m): the largest
    depth behind its pad plane (``finger_sign * y - width / 2``, jaw frame) of a point of the
    object solid inside a finger (its convex hull); ``0`` when no finger meets the object (a
    point in front of the pad plane has a negative depth)."""
    P = _object_in_jaw_frame(vertices, T_object_jaw)
    deepest = 0.0
    for part, C in _parts_in_jaw_frame(gripper, width):
        if part.finger_sign == 0:
            continue
        hull = convex_part(C)
        assert hull is not None, "a hull not shrunk is never empty"
        d = deepest_point(P, faces, hull, np.array([0.0, part.finger_sign, 0.0]))
        deepest = max(deepest, d - width / 2.0)
    return deepest


def hand_overlaps(
    vertices: np.ndarray,
    faces: np.ndarray,
    T_object_jaw: np.ndarray,
    gripper: ReplayGripper,
    width: float,
) -> list[str]:
    """Names of the plan's fixed gripper parts (``finger_sign == 0``) that overlap the object,
    each shrunk by :data:`~tamp.checks.validate.tolerances.HAND_OVERLAP_TOL` first."""
    P = _object_in_jaw_frame(vertices, T_object_jaw)
    out = []
    for part, C in _parts_in_jaw_frame(gripper, width):
        if part.finger_sign != 0:
            continue
        shrunk = convex_part(C, HAND_OVERLAP_TOL)
        if shrunk is not None and np.isfinite(deepest_point(P, faces, shrunk, np.ones(3))):
            out.append(part.name)
    return out


def grasp_contact_problem(
    vertices: np.ndarray,
    faces: np.ndarray,
    T_object_tcp: np.ndarray,
    gripper: ReplayGripper,
    width: float,
    obj: str,
) -> str:
    """Why the hand closed at ``width`` (m) with the TCP at ``T_object_tcp`` does not hold
    ``obj`` between its pads ('' when it does): nothing between the pads, the object deeper
    than :data:`~tamp.checks.validate.tolerances.PAD_COMPLIANCE` in a finger, a fixed part of the
    hand overlapping it, or pads that do not touch it (within :data:`WIDTH_MATCH_TOL`)."""
    T_object_jaw = T_object_tcp @ gripper.T_tcp_jaw()
    lines = pad_section(vertices, faces, T_object_jaw, gripper.pad_width, gripper.finger_length)
    if lines is None:
        return f"no part of {obj} lies between the finger pads"
    tol = PAD_COMPLIANCE
    pen = finger_penetration(vertices, faces, T_object_jaw, gripper, width)
    if pen > tol:
        return (
            f"fingers penetrate {obj} by {1000 * pen:.2f} mm, more than the "
            f"{1000 * tol:.1f} mm pad compliance (jaw width {1000 * width:.1f} mm)"
        )
    parts = hand_overlaps(vertices, faces, T_object_jaw, gripper, width)
    if parts:
        return f"the hand's {', '.join(parts)} overlaps {obj} at the grasp"
    between = np.concatenate([ys[np.abs(ys) <= width / 2.0 + tol] for ys in lines])
    if len(between) == 0:
        return f"no part of {obj} lies between the finger pads"
    y0, y1 = float(between.min()), float(between.max())
    extent = y1 - y0
    if extent < width - WIDTH_MATCH_TOL:
        return (
            f"{obj} spans {1000 * extent:.1f} mm between the pads but the jaw width is "
            f"{1000 * width:.1f} mm (the pads do not touch it)"
        )
    if min(y0 + width / 2.0, width / 2.0 - y1) > WIDTH_MATCH_TOL:
        return f"{obj} touches neither pad (jaw width {1000 * width:.1f} mm)"
    return ""
