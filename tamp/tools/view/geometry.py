"""Triangle meshes for the viewer: pinocchio / coal geometries as arrays, and a cheap,
deterministic decimation (vertex clustering) that keeps a page of a whole robot small."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import trimesh

if TYPE_CHECKING:
    import coal

__all__ = ["coal_mesh", "cluster_vertices", "box_mesh", "transform_points"]

_BOX_FACES = np.array(
    [
        [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
        [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
    ],
    dtype=np.int64,
)  # fmt: skip
_CORNERS = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float)


def transform_points(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    """``(n, 3)`` points ``P`` moved by the ``(4, 4)`` pose ``T``."""
    return np.asarray(P, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]


def box_mesh(half_extents: npt.ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """A box centred on the origin: ``(vertices (8, 3) float, faces (12, 3) int)``, metres."""
    return _CORNERS * np.asarray(half_extents, dtype=float), _BOX_FACES.copy()


def coal_mesh(
    geometry: coal.CollisionGeometry, scale: npt.ArrayLike = (1.0, 1.0, 1.0)
) -> tuple[np.ndarray, np.ndarray] | None:
    """Vertices ``(n, 3)`` (m, geometry frame, ``scale`` applied) and faces ``(m, 3)`` of a
    coal collision geometry (mesh, box, sphere, cylinder, capsule, convex), or None for a
    kind without a surface (e.g. a half-space)."""
    kind = type(geometry).__name__
    if kind.startswith("BVHModel"):
        V = np.array(geometry.vertices(), dtype=np.float64).reshape(-1, 3)
        F = np.array(
            [
                [t[0], t[1], t[2]]
                for t in (geometry.tri_indices(i) for i in range(geometry.num_tris))
            ],
            dtype=np.int64,
        ).reshape(-1, 3)
        return V * np.asarray(scale, dtype=float), F
    if kind == "Box":
        return box_mesh(np.asarray(geometry.halfSide, dtype=float))

    if kind == "Sphere":
        m = trimesh.creation.icosphere(subdivisions=2, radius=float(geometry.radius))
    elif kind == "Cylinder":
        m = trimesh.creation.cylinder(
            radius=float(geometry.radius), height=2.0 * float(geometry.halfLength), sections=24
        )
    elif kind == "Capsule":
        m = trimesh.creation.capsule(
            height=2.0 * float(geometry.halfLength), radius=float(geometry.radius), count=[16, 16]
        )
    elif kind.startswith("Convex"):
        pts = np.array(geometry.points(), dtype=np.float64).reshape(-1, 3)
        m = trimesh.convex.convex_hull(pts)
    else:
        return None
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)


def cluster_vertices(
    vertices: np.ndarray, faces: np.ndarray, cell: float
) -> tuple[np.ndarray, np.ndarray]:
    """Decimate a mesh by vertex clustering: every vertex moves to the mean of the vertices in
    its cubic cell of side ``cell`` (m); triangles that collapse are dropped. Deterministic;
    meant for display (the collision models are untouched).

    Args:
        vertices: ``(n, 3)`` float, metres.
        faces: ``(m, 3)`` int.
        cell: cell side, metres (<= 0 returns the mesh as it is).

    Returns:
        ``(vertices (k, 3) float, faces (l, 3) int)``.
    """
    V = np.asarray(vertices, dtype=np.float64)
    F = np.asarray(faces, dtype=np.int64)
    if cell <= 0 or len(V) == 0:
        return V, F
    keys = np.floor(V / cell).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    sums = np.zeros((len(counts), 3))
    np.add.at(sums, inverse, V)
    out_v = sums / counts[:, None]
    G = inverse[F]
    keep = (G[:, 0] != G[:, 1]) & (G[:, 1] != G[:, 2]) & (G[:, 0] != G[:, 2])
    G = G[keep]
    if len(G):  # drop duplicate triangles (same three cells, same winding up to rotation)
        r = np.argmin(G, axis=1)
        rolled = np.take_along_axis(G, (np.arange(3)[None, :] + r[:, None]) % 3, axis=1)
        _, first = np.unique(rolled, axis=0, return_index=True)
        G = G[np.sort(first)]
    used = np.unique(G)
    remap = np.full(len(out_v), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    return out_v[used], remap[G]
