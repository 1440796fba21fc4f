"""Small geometry of the validator's own: rigid transforms, coal meshes, mass properties and
planar convex hulls (metres, radians; poses are ``(4, 4)`` float matrices)."""

from __future__ import annotations

import coal
import numpy as np
import pinocchio as pin

__all__ = [
    "invert",
    "pose_error",
    "lift",
    "transform_points",
    "se3",
    "bvh",
    "center_of_mass",
    "convex_hull_2d",
    "hull_margin",
    "polygon_area",
]


def invert(T: np.ndarray) -> np.ndarray:
    """The inverse of the rigid transform ``T`` ``(4, 4)``."""
    T = np.asarray(T, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def pose_error(T_a: np.ndarray, T_b: np.ndarray) -> tuple[float, float]:
    """(position error m, rotation angle rad) between two poses."""
    R = np.asarray(T_a)[:3, :3].T @ np.asarray(T_b)[:3, :3]
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    return float(np.linalg.norm(np.asarray(T_a)[:3, 3] - np.asarray(T_b)[:3, 3])), float(
        np.arccos(c)
    )


def lift(T: np.ndarray, dz: float) -> np.ndarray:
    """``T`` moved by ``dz`` (m) along world z."""
    out = np.array(T, dtype=np.float64)
    out[2, 3] += dz
    return out


def transform_points(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """Points ``P`` ``(n, 3)`` mapped by ``T`` ``(4, 4)``."""
    return np.asarray(P, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def se3(T: np.ndarray) -> pin.SE3:
    """A pinocchio ``SE3`` of ``T``."""
    T = np.asarray(T, dtype=np.float64)
    return pin.SE3(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def bvh(vertices: np.ndarray, faces: np.ndarray) -> coal.BVHModelOBBRSS:
    """A coal triangle-mesh (``BVHModelOBBRSS``) of ``vertices`` (m) and ``faces``."""
    m = coal.BVHModelOBBRSS()
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int64)
    m.beginModel(len(f), len(v))
    m.addVertices(v)
    m.addTriangles(f)
    m.endModel()
    return m


def center_of_mass(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre of mass (m, ``(3,)``) and volume (m³) of the solid a closed triangle mesh bounds,
    uniform density (signed tetrahedra from the origin; either winding gives the same centre).
    The volume is 0 for a mesh that bounds nothing."""
    V = np.asarray(vertices, dtype=np.float64)
    tri = V[np.asarray(faces, dtype=np.int64)]
    ref = V.mean(axis=0)  # a reference point near the mesh keeps the sums well conditioned
    a, b, c = tri[:, 0] - ref, tri[:, 1] - ref, tri[:, 2] - ref
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    total = float(vol.sum())
    if abs(total) < 1e-15:
        return ref, 0.0
    centre = ref + (vol[:, None] * (a + b + c)).sum(axis=0) / (4.0 * total)
    return centre, abs(total)


def convex_hull_2d(points: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Counter-clockwise convex hull ``(h, 2)`` of planar points ``(m, 2)`` (monotone chain;
    collinear points dropped). Fewer than 3 rows: the points span no area."""
    pts = np.unique(np.round(np.asarray(points, dtype=np.float64).reshape(-1, 2), 9), axis=0)
    if len(pts) < 3:
        return pts

    def half(seq: np.ndarray) -> list[np.ndarray]:
        h: list[np.ndarray] = []
        for q in seq:
            while (
                len(h) >= 2
                and (
                    (h[-1][0] - h[-2][0]) * (q[1] - h[-2][1])
                    - (h[-1][1] - h[-2][1]) * (q[0] - h[-2][0])
                )
                <= tol
            ):
                h.pop()
            h.append(q)
        return h

    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def hull_margin(hull: np.ndarray, p: np.ndarray) -> float:
    """Signed distance (m) of the planar point ``p`` to the boundary of the counter-clockwise
    convex polygon ``hull`` ``(h >= 3, 2)``: positive inside, negative outside."""
    a = np.asarray(hull, dtype=np.float64)
    e = np.roll(a, -1, axis=0) - a
    n = np.maximum(np.linalg.norm(e, axis=1), 1e-15)
    d = np.asarray(p, dtype=np.float64) - a
    cross = e[:, 0] * d[:, 1] - e[:, 1] * d[:, 0]
    if np.all(cross >= 0.0):
        return float(np.min(cross / n))
    t = np.clip(np.einsum("ij,ij->i", d, e) / n**2, 0.0, 1.0)
    return -float(np.min(np.linalg.norm(d - t[:, None] * e, axis=1)))


def polygon_area(hull: np.ndarray) -> float:
    """Area (m²) of the planar polygon ``hull`` ``(h, 2)`` (0 for fewer than 3 points)."""
    if len(hull) < 3:
        return 0.0
    x, y = hull[:, 0], hull[:, 1]
    return 0.5 * abs(float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)))
