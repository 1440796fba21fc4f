"""Static stability of a released object on what supports it.

At every release the object, at its released pose, must rest on the table (``world.table_z``),
the obstacles or the other objects (at their current poses) so that it stays there:

* contacts: the object's vertices within :data:`~tamp.checks.validate.tolerances.CONTACT_TOL` of a
  supporting surface below them (the table plane, or an upward-facing triangle of an obstacle
  or another object, met by the vertical line through the vertex), and the supports' vertices
  within that tolerance of a downward-facing triangle of the object above them, and the points
  where, seen from above, an edge of the object's underside crosses an edge of a support's top
  within that tolerance in height (an object that spans a support's edge);
* the object's centre of mass (uniform density, from its mesh), projected vertically, must lie
  inside the convex hull of the contacts' projections by at least the margin the plan states
  for the object (``objects.<name>.stability_margin``, the planner's minimum margin, which
  scales with the object), or :data:`~tamp.checks.validate.tolerances.STABILITY_MARGIN` (2 mm) when
  the plan states none.

The planner counts as a placement's support only the hull vertices within 0.4 mm of its plane
(less than :data:`~tamp.checks.validate.tolerances.CONTACT_TOL`), so at a planned placement the
contacts found here hold the planner's support polygon and the margin found here is at least
the planner's.

This is the quasi-static criterion for supports that are flat (or nearly so); contacts on
walls (an object leaning sideways) are not counted as support, which errs on the safe side.
"""

from __future__ import annotations

import numpy as np

from tamp.checks.validate.geometry import (
    convex_hull_2d,
    hull_margin,
    polygon_area,
    transform_points,
)
from tamp.checks.validate.scene import ReplayScene
from tamp.checks.validate.tolerances import CONTACT_TOL

__all__ = ["points_on_surfaces", "edge_crossings", "release_problem"]

_MIN_AREA = 1e-8  # m², a support polygon smaller than 0.1 x 0.1 mm is an edge or a point
_CHUNK = 2_000_000  # point x triangle pairs per batch


def _mm(metres: float) -> str:
    """A length for a message: ``"2.0 mm"``, ``"0.039 mm"`` below a millimetre. The precision
    follows the rounded value, so 0.99999 mm and 1.0 mm both read ``"1.0 mm"``."""
    mm = 1000.0 * float(metres)
    return f"{mm:.1f} mm" if round(abs(mm), 1) >= 1.0 else f"{mm:.3f} mm"


def _segment_distance(px, py, ax, ay, bx, by):
    """Planar distance of points ``(n, 1)`` to segments ``(1, m)``."""
    ex, ey = bx - ax, by - ay
    t = np.clip(((px - ax) * ex + (py - ay) * ey) / np.maximum(ex * ex + ey * ey, 1e-30), 0, 1)
    return np.hypot(px - ax - t * ex, py - ay - t * ey)


def points_on_surfaces(P: np.ndarray, tri: np.ndarray, facing: int, tol: float) -> np.ndarray:
    """``(n,)`` bool: which points ``P`` ``(n, 3)`` lie within ``tol`` (m) of one of the
    triangles ``tri`` ``(m, 3, 3)`` that face up (``facing=+1``) or down (``-1``): within
    ``tol`` of the triangle seen from above, and within ``tol`` of its plane vertically."""
    P = np.asarray(P, dtype=np.float64)
    out = np.zeros(len(P), dtype=bool)
    if len(P) == 0 or len(tri) == 0:
        return out
    a = tri[:, 0]
    e1, e2 = tri[:, 1] - a, tri[:, 2] - a
    nrm = np.cross(e1, e2)
    keep = nrm[:, 2] * facing > 1e-9 * np.linalg.norm(nrm, axis=1)
    lo, hi = tri.min(axis=1) - tol, tri.max(axis=1) + tol
    keep &= np.all(lo <= P.max(axis=0), axis=1) & np.all(hi >= P.min(axis=0), axis=1)
    if not keep.any():
        return out
    tri, a, e1, e2 = tri[keep], a[keep], e1[keep], e2[keep]
    lo, hi = lo[keep], hi[keep]
    den = e1[:, 0] * e2[:, 1] - e2[:, 0] * e1[:, 1]
    idx = np.flatnonzero(np.all(P >= lo.min(axis=0), axis=1) & np.all(P <= hi.max(axis=0), axis=1))
    step = max(1, _CHUNK // len(a))
    for s in range(0, len(idx), step):
        rows = idx[s : s + step]
        p = P[rows]
        px, py = p[:, None, 0], p[:, None, 1]
        dx, dy = px - a[None, :, 0], py - a[None, :, 1]
        u = (dx * e2[None, :, 1] - e2[None, :, 0] * dy) / den
        v = (e1[None, :, 0] * dy - dx * e1[None, :, 1]) / den
        inside = (u >= 0.0) & (v >= 0.0) & (u + v <= 1.0)
        edge = np.minimum.reduce(
            [
                _segment_distance(
                    px, py, *tri[None, :, k, :2].transpose(2, 0, 1),
                    *tri[None, :, (k + 1) % 3, :2].transpose(2, 0, 1),
                )
                for k in range(3)
            ]
        )  # fmt: skip
        near = inside | (edge <= tol)
        h = a[None, :, 2] + u * e1[None, :, 2] + v * e2[None, :, 2]  # the plane under the point
        out[rows] = np.any(near & (np.abs(p[:, None, 2] - h) <= tol), axis=1)
    return out


def _facing_edges(tri: np.ndarray, facing: int) -> np.ndarray:
    """``(e, 2, 3)`` the edges of the triangles that face up (``+1``) or down (``-1``)."""
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    t = tri[nrm[:, 2] * facing > 1e-9 * np.linalg.norm(nrm, axis=1)]
    return np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])


def edge_crossings(support: np.ndarray, obj: np.ndarray, tol: float) -> np.ndarray:
    """``(k, 2)`` where, seen from above, an edge of an upward-facing triangle of ``support``
    ``(m, 3, 3)`` crosses an edge of a downward-facing triangle of ``obj`` ``(n, 3, 3)`` with
    both edges within ``tol`` (m) of each other in height there (the corners of a contact
    patch that are vertices of neither body)."""
    A, B = _facing_edges(support, +1), _facing_edges(obj, -1)
    if len(A) == 0 or len(B) == 0:
        return np.zeros((0, 2))
    lo, hi = B.min(axis=(0, 1)) - tol, B.max(axis=(0, 1)) + tol
    A = A[np.all(A.max(axis=1) >= lo, axis=1) & np.all(A.min(axis=1) <= hi, axis=1)]
    if len(A) == 0:
        return np.zeros((0, 2))
    out = []
    step = max(1, _CHUNK // len(B))
    for s in range(0, len(A), step):
        a = A[s : s + step]
        p, r = a[:, None, 0], (a[:, 1] - a[:, 0])[:, None]  # (na, 1, 3)
        q, d = B[None, :, 0], (B[:, 1] - B[:, 0])[None]  # (1, nb, 3)
        den = r[..., 0] * d[..., 1] - r[..., 1] * d[..., 0]
        w = q - p
        par = np.abs(den) <= 1e-15  # parallel edges: no single crossing
        den = np.where(par, 1.0, den)
        t = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / den
        u = (w[..., 0] * r[..., 1] - w[..., 1] * r[..., 0]) / den
        ok = ~par & (t >= 0) & (t <= 1) & (u >= 0) & (u <= 1)
        za = p[..., 2] + t * r[..., 2]
        zb = q[..., 2] + u * d[..., 2]
        ok &= np.abs(za - zb) <= tol
        ia, ib = np.nonzero(ok)
        out.append(p[ia, 0, :2] + t[ia, ib, None] * r[ia, 0, :2])
    return np.concatenate(out) if out else np.zeros((0, 2))


def release_problem(scene: ReplayScene, name: str, T: np.ndarray) -> str:
    """Why object ``name`` released at ``T`` (world, ``(4, 4)``) does not rest stably ('' when
    it does); see the module docstring."""
    o = scene.objects[name]
    V = transform_points(T, o.vertices)
    com = T[:3, :3] @ o.com + T[:3, 3]
    pts: list[np.ndarray] = []
    supports: list[str] = []
    if scene.table_z is not None:
        on_table = V[:, 2] <= scene.table_z + CONTACT_TOL
        if on_table.any():
            pts.append(V[on_table, :2])
            supports.append("table")
    tri_obj = V[o.faces]
    for body, tri in scene.support_meshes(name):
        mine = V[points_on_surfaces(V, tri, +1, CONTACT_TOL)]
        W = np.unique(tri.reshape(-1, 3), axis=0)
        theirs = W[points_on_surfaces(W, tri_obj, -1, CONTACT_TOL)]
        cross = edge_crossings(tri, tri_obj, CONTACT_TOL)
        if len(mine) or len(theirs) or len(cross):
            pts += [mine[:, :2], theirs[:, :2], cross]
            supports.append(body)
    if not supports:
        if scene.table_z is None:
            return "released with nothing under it"
        h = float(V[:, 2].min()) - scene.table_z
        return (
            f"released with its lowest point {1000 * h:.1f} mm above the table and nothing under it"
        )
    on = ", ".join(supports)
    hull = convex_hull_2d(np.vstack(pts))
    if len(hull) < 3 or polygon_area(hull) < _MIN_AREA:
        return f"rests on an edge or a point of {on} (its contacts span no area)"
    margin = hull_margin(hull, com[:2])
    required = o.stability_margin
    if margin >= required:
        return ""
    need = f"at least {_mm(required)} inside"
    if margin < 0.0:
        where = f"{_mm(-margin)} outside"
    else:
        where = f"only {_mm(margin)} inside"
    return f"centre of mass {where} its support polygon on {on} (must be {need})"
