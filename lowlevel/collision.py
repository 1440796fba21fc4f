"""A named collision scene around python-fcl.

Bodies are triangle meshes (``fcl.BVHModel``), boxes or half-spaces, each with a world pose.
The scene answers "which scene bodies does this geometry, at this pose, touch?" with fcl's
narrow phase (fcl's own bounding-volume hierarchies make each test cheap).

Helpers for building fcl geometry from arrays live here too, so that higher tiers never
touch fcl directly.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import fcl
import numpy as np

from lowlevel.errors import InputError

__all__ = [
    "Body",
    "CollisionScene",
    "mesh_geometry",
    "box_geometry",
    "halfspace_geometry",
    "fcl_transform",
    "collide_pair",
    "collide_poses",
    "geometry_support",
    "geometry_local_aabb",
    "halfspace_parameters",
]


class _MeshModel(fcl.BVHModel):
    """An fcl BVH that keeps the vertices it was built from (``mesh_vertices``, ``(n, 3)``
    float, read-only), so that its support function is exact and cheap."""

    mesh_vertices: np.ndarray


def mesh_geometry(vertices: np.ndarray, faces: np.ndarray) -> fcl.BVHModel:
    """An fcl BVH (OBBRSS) from ``vertices`` ``(n, 3)`` float (metres) and ``faces`` ``(m, 3)`` int."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise InputError("a collision mesh needs (n, 3) vertices and a non-empty (m, 3) face array")
    model = _MeshModel()
    model.beginModel(len(v), len(f))
    model.addSubModel(v, f)
    model.endModel()
    used = v[np.unique(f)]  # the vertices of the faces: the extent of the mesh
    used.setflags(write=False)
    model.mesh_vertices = used
    return model


def box_geometry(extents: Sequence[float] | np.ndarray) -> fcl.Box:
    """An fcl box centred on its frame's origin with full side lengths ``extents`` (metres)."""
    x, y, z = (float(e) for e in extents)
    if min(x, y, z) <= 0:
        raise InputError(f"box extents must be positive, got {extents}")
    return fcl.Box(x, y, z)


def halfspace_geometry(
    normal: Sequence[float] = (0.0, 0.0, 1.0), offset: float = 0.0
) -> fcl.Halfspace:
    """The half-space ``{x : n·x <= offset}`` (solid below the plane for the default normal)."""
    n = np.asarray(normal, dtype=np.float64)
    return fcl.Halfspace(n / np.linalg.norm(n), float(offset))


def fcl_transform(T: np.ndarray) -> fcl.Transform:
    """An fcl transform from a ``(4, 4)`` float matrix."""
    T = np.asarray(T, dtype=np.float64)
    return fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


def collide_pair(
    geom_a: fcl.CollisionGeometry, T_a: np.ndarray, geom_b: fcl.CollisionGeometry, T_b: np.ndarray
) -> bool:
    """Narrow-phase test between two fcl geometries at world poses ``T_a`` and ``T_b``."""
    oa = fcl.CollisionObject(geom_a, fcl_transform(T_a))
    ob = fcl.CollisionObject(geom_b, fcl_transform(T_b))
    return fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()) > 0


@dataclass(eq=False)
class Body:
    """One named body of a :class:`CollisionScene`."""

    name: str
    geometry: object
    T_world_body: np.ndarray
    obj: fcl.CollisionObject = field(repr=False)
    #: ``(vertices (n, 3), faces (m, 3))`` in the body frame for mesh bodies, else ``None``.
    mesh: tuple[np.ndarray, np.ndarray] | None = field(default=None, repr=False)


class CollisionScene:
    """Named static bodies (table, obstacles, placed objects) with broad- and narrow-phase queries.

    >>> scene = CollisionScene()
    >>> scene.add_halfspace("table")                    # z <= 0 is solid
    >>> scene.add_box("block", [0.05, 0.05, 0.05], np.eye(4))
    >>> scene.colliding(box_geometry([0.1, 0.1, 0.1]), np.eye(4))
    ['block', 'table']
    """

    def __init__(self) -> None:
        self._bodies: dict[str, Body] = {}
        self._revision = 0

    @property
    def revision(self) -> int:
        """A counter increased by every edit (a body added, replaced, removed or moved), so
        that users holding a snapshot of the scene know when to refresh it."""
        return self._revision

    # --- editing -----------------------------------------------------------------------------
    def add(
        self,
        name: str,
        geometry: fcl.CollisionGeometry,
        T_world_body: np.ndarray | None = None,
        mesh: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """Add (or replace) a body built from an fcl geometry (``mesh``: its triangles, kept
        for pictures and fingerprints when the geometry is a BVH)."""
        T = np.eye(4) if T_world_body is None else np.array(T_world_body, dtype=np.float64)
        obj = fcl.CollisionObject(geometry, fcl_transform(T))
        if mesh is not None:
            v = np.array(mesh[0], dtype=np.float64)
            f = np.array(mesh[1], dtype=np.int64)
            v.setflags(write=False)
            f.setflags(write=False)
            mesh = (v, f)
        self._bodies[name] = Body(name, geometry, T, obj, mesh)
        self._revision += 1

    def add_mesh(
        self,
        name: str,
        vertices: np.ndarray,
        faces: np.ndarray,
        T_world_body: np.ndarray | None = None,
    ) -> None:
        self.add(name, mesh_geometry(vertices, faces), T_world_body, mesh=(vertices, faces))

    def add_box(
        self, name: str, extents: Sequence[float], T_world_body: np.ndarray | None = None
    ) -> None:
        self.add(name, box_geometry(extents), T_world_body)

    def add_halfspace(
        self, name: str, normal: Sequence[float] = (0.0, 0.0, 1.0), offset: float = 0.0
    ) -> None:
        self.add(name, halfspace_geometry(normal, offset), np.eye(4))

    def remove(self, name: str) -> None:
        if self._bodies.pop(name, None) is not None:
            self._revision += 1

    def set_pose(self, name: str, T_world_body: np.ndarray) -> None:
        body = self._bodies[name]
        body.T_world_body = np.array(T_world_body, dtype=np.float64)
        body.obj.setTransform(fcl_transform(body.T_world_body))
        self._revision += 1

    def copy(self, exclude: Iterable[str] = ()) -> CollisionScene:
        """A new scene sharing geometry (fcl geometries are immutable) minus ``exclude``."""
        skip = set(exclude)
        out = CollisionScene()
        for b in self._bodies.values():
            if b.name not in skip:
                out.add(b.name, b.geometry, b.T_world_body, b.mesh)
        return out

    def merged(self, other: CollisionScene | None) -> CollisionScene:
        """This scene, or when ``other`` has bodies a copy of it with them added (a query's
        extra bodies on a static world; a body of ``other`` replaces one of the same name)."""
        if other is None or not len(other):
            return self
        out = self.copy()
        for b in other._bodies.values():
            out.add(b.name, b.geometry, b.T_world_body, b.mesh)
        return out

    @property
    def names(self) -> list[str]:
        return sorted(self._bodies)

    def body(self, name: str) -> Body:
        return self._bodies[name]

    def __contains__(self, name: str) -> bool:
        return name in self._bodies

    def __len__(self) -> int:
        return len(self._bodies)

    # --- queries -----------------------------------------------------------------------------
    def colliding(
        self, geometry: fcl.CollisionGeometry, T_world_geom: np.ndarray, ignore: Iterable[str] = ()
    ) -> list[str]:
        """Sorted names of scene bodies that ``geometry`` at ``T_world_geom`` (4, 4) touches."""
        skip = set(ignore)
        probe = fcl.CollisionObject(geometry, fcl_transform(T_world_geom))
        hits: list[str] = []
        for b in self._bodies.values():
            if b.name in skip:
                continue
            if fcl.collide(probe, b.obj, fcl.CollisionRequest(), fcl.CollisionResult()) > 0:
                hits.append(b.name)
        return sorted(hits)

    def in_collision(
        self, geometry: fcl.CollisionGeometry, T_world_geom: np.ndarray, ignore: Iterable[str] = ()
    ) -> bool:
        """Whether ``geometry`` at ``T_world_geom`` touches any scene body."""
        skip = set(ignore)
        probe = fcl.CollisionObject(geometry, fcl_transform(T_world_geom))
        request = fcl.CollisionRequest()
        for b in self._bodies.values():
            if b.name in skip:
                continue
            if fcl.collide(probe, b.obj, request, fcl.CollisionResult()) > 0:
                return True
        return False


# --- geometry extents (appended helpers) ----------------------------------------------------
def geometry_support(geometry: fcl.CollisionGeometry, directions: np.ndarray) -> np.ndarray:
    """Support function ``h(d) = max_{x in geometry} d·x`` in the geometry's own frame.

    Args:
        geometry: an fcl geometry (``Box``, ``Sphere``, ``Halfspace``, ``BVHModel``, ...).
        directions: ``(m, 3)`` float unit directions.

    Returns:
        ``(m,)`` float, metres; ``+inf`` where the geometry is unbounded along a direction.
        Boxes, spheres, half-spaces and the meshes of :func:`mesh_geometry` are exact; other
        geometries are measured with fcl queries (a distance estimate verified by exact
        collision tests, a few per direction): an upper bound, typically within 1e-9 m.
    """
    d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    if isinstance(geometry, fcl.Box):
        return np.abs(d) @ (np.asarray(geometry.side, dtype=np.float64) / 2.0)
    if isinstance(geometry, fcl.Sphere):
        return np.full(len(d), float(geometry.radius))
    if isinstance(geometry, fcl.Halfspace):  # {x : n·x <= off}: bounded only along +n
        n = np.asarray(geometry.n, dtype=np.float64)
        out = np.full(len(d), np.inf)
        along = np.abs(d @ n - 1.0) < 1e-12
        out[along] = float(geometry.d)
        return out
    vertices = getattr(geometry, "mesh_vertices", None)
    if vertices is not None:  # a mesh of mesh_geometry: its vertices, exactly
        return (vertices @ d.T).max(axis=0)
    return np.array([_support_by_probe(geometry, di) for di in d])


def _support_by_probe(
    geometry: fcl.CollisionGeometry, direction: np.ndarray, tol: float = 1e-9
) -> float:
    """``max d·x`` over a bounded fcl geometry: an estimate from one fcl distance query to a
    probe box beyond the geometry, then *verified* with exact fcl collision tests against the
    half-space ``{x : d·x >= s}`` (``s`` is raised until nothing reaches it), so the result
    is an upper bound, typically within ``tol`` metres."""
    d = np.asarray(direction, dtype=np.float64)
    body = fcl.CollisionObject(geometry, fcl.Transform())
    geometry.computeLocalAABB()
    c = float(d @ np.asarray(geometry.aabb_center, dtype=np.float64))
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, d)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(d, x), d], axis=1)
    center = np.asarray(geometry.aabb_center, dtype=np.float64)
    gap = 1.0
    estimate = c + gap
    while gap < 1e6:
        side = 100.0 * gap
        box = fcl.CollisionObject(
            fcl.Box(side, side, side), fcl.Transform(R, center + d * (gap + side / 2.0))
        )
        dist = fcl.distance(body, box, fcl.DistanceRequest(), fcl.DistanceResult())
        if dist > 0:
            estimate = c + gap - dist
            break
        gap *= 10.0
    else:
        return float("inf")

    def reaches(s: float) -> bool:  # does the geometry reach the half-space d·x >= s?
        probe = fcl.CollisionObject(fcl.Halfspace(-d, -s), fcl.Transform())
        return fcl.collide(body, probe, fcl.CollisionRequest(), fcl.CollisionResult()) > 0

    pad = tol
    while reaches(estimate + pad):
        pad *= 10.0
        if pad > 1e6:
            return float("inf")
    return estimate + pad


def geometry_local_aabb(geometry: fcl.CollisionGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds ``(lo (3,), hi (3,))`` of an fcl geometry in its own frame, metres
    (``±inf`` where unbounded). See :func:`geometry_support`."""
    axes = np.vstack([np.eye(3), -np.eye(3)])
    h = geometry_support(geometry, axes)
    return -h[3:], h[:3]


def halfspace_parameters(geometry: fcl.CollisionGeometry) -> tuple[np.ndarray, float] | None:
    """``(normal (3,), offset)`` of an fcl half-space ``{x : normal·x <= offset}`` (in its own
    frame), or ``None`` when ``geometry`` is not a half-space."""
    if isinstance(geometry, fcl.Halfspace):
        return np.asarray(geometry.n, dtype=np.float64).copy(), float(geometry.d)
    return None


def collide_poses(
    geom_a: fcl.CollisionGeometry,
    T_world_a: np.ndarray,
    geom_b: fcl.CollisionGeometry,
    T_world_b: np.ndarray,
) -> np.ndarray:
    """Narrow-phase tests of ``geom_a`` at each of the poses ``T_world_a`` ``(m, 4, 4)`` against
    ``geom_b`` at ``T_world_b`` ``(4, 4)``; returns ``(m,)`` bool. Meant for the few candidates
    a broad phase leaves: one fcl call per pose, fcl objects reused."""
    T_a = np.asarray(T_world_a, dtype=np.float64).reshape(-1, 4, 4)
    probe = fcl.CollisionObject(geom_a, fcl.Transform())
    other = fcl.CollisionObject(geom_b, fcl_transform(T_world_b))
    request = fcl.CollisionRequest()
    out = np.zeros(len(T_a), dtype=bool)
    for i, T in enumerate(T_a):
        probe.setTransform(fcl.Transform(np.ascontiguousarray(T[:3, :3]), T[:3, 3].copy()))
        out[i] = fcl.collide(probe, other, request, fcl.CollisionResult()) > 0
    return out
