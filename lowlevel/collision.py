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
]


def mesh_geometry(vertices: np.ndarray, faces: np.ndarray) -> fcl.BVHModel:
    """An fcl BVH (OBBRSS) from ``vertices`` ``(n, 3)`` float (metres) and ``faces`` ``(m, 3)`` int."""
    v = np.ascontiguousarray(vertices, dtype=np.float64)
    f = np.ascontiguousarray(faces, dtype=np.int32)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
        raise InputError("a collision mesh needs (n, 3) vertices and a non-empty (m, 3) face array")
    model = fcl.BVHModel()
    model.beginModel(len(v), len(f))
    model.addSubModel(v, f)
    model.endModel()
    return model


def box_geometry(extents: Sequence[float]) -> fcl.Box:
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


def collide_pair(geom_a, T_a: np.ndarray, geom_b, T_b: np.ndarray) -> bool:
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

    # --- editing -----------------------------------------------------------------------------
    def add(self, name: str, geometry, T_world_body: np.ndarray | None = None) -> None:
        """Add (or replace) a body built from an fcl geometry."""
        T = np.eye(4) if T_world_body is None else np.array(T_world_body, dtype=np.float64)
        obj = fcl.CollisionObject(geometry, fcl_transform(T))
        self._bodies[name] = Body(name, geometry, T, obj)

    def add_mesh(
        self,
        name: str,
        vertices: np.ndarray,
        faces: np.ndarray,
        T_world_body: np.ndarray | None = None,
    ) -> None:
        self.add(name, mesh_geometry(vertices, faces), T_world_body)

    def add_box(
        self, name: str, extents: Sequence[float], T_world_body: np.ndarray | None = None
    ) -> None:
        self.add(name, box_geometry(extents), T_world_body)

    def add_halfspace(
        self, name: str, normal: Sequence[float] = (0.0, 0.0, 1.0), offset: float = 0.0
    ) -> None:
        self.add(name, halfspace_geometry(normal, offset), np.eye(4))

    def remove(self, name: str) -> None:
        self._bodies.pop(name, None)

    def set_pose(self, name: str, T_world_body: np.ndarray) -> None:
        body = self._bodies[name]
        body.T_world_body = np.array(T_world_body, dtype=np.float64)
        body.obj.setTransform(fcl_transform(body.T_world_body))

    def copy(self, exclude: Iterable[str] = ()) -> CollisionScene:
        """A new scene sharing geometry (fcl geometries are immutable) minus ``exclude``."""
        skip = set(exclude)
        out = CollisionScene()
        for b in self._bodies.values():
            if b.name not in skip:
                out.add(b.name, b.geometry, b.T_world_body)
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
        self, geometry, T_world_geom: np.ndarray, ignore: Iterable[str] = ()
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

    def in_collision(self, geometry, T_world_geom: np.ndarray, ignore: Iterable[str] = ()) -> bool:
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
