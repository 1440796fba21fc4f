"""Collision shapes and mass properties of the plan's meshes, for the physics engine.

MuJoCo collides a mesh geom by its convex hull, so a concave body (an L-shaped puzzle block,
the packing box with its walls, the drill) must be split into convex parts. Every mesh of a
plan goes through :func:`decompose`, which picks, in this order:

1. ``convex``: the mesh is its own convex hull (volume within :data:`CONVEX_REL_TOL`): one
   mesh geom.
2. ``boxes``: every face is perpendicular to an axis of the body frame (an orthogonal
   polyhedron, e.g. a union of cubes): an **exact** decomposition into boxes. The distinct
   vertex coordinates along x, y and z cut space into a grid; a cell is solid when its centre
   is inside the mesh (ray parity); solid cells are merged greedily into larger boxes. The
   union of the boxes is the mesh, up to rounding.
3. ``coacd``: anything else (the drill): CoACD approximate convex decomposition
   (`coacd` package, concavity threshold :data:`COACD_THRESHOLD`, fixed seed, so the parts
   are the same on every run), one geom per part: a box where the part fills its bounding
   box, else a mesh.

Mass properties come from the mesh itself (:func:`mass_properties`: a solid of uniform
density, exact for any closed mesh), not from the parts.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

import coacd
import numpy as np
import trimesh

from lowlevel.errors import InputError

__all__ = [
    "CONVEX_REL_TOL",
    "COACD_THRESHOLD",
    "COACD_SEED",
    "ConvexPart",
    "Decomposition",
    "MassProperties",
    "decompose",
    "mass_properties",
]

#: Relative volume difference below which a mesh counts as convex (dimensionless).
CONVEX_REL_TOL = 1e-6
#: CoACD concavity threshold (dimensionless; CoACD's default is 0.05, smaller is finer).
COACD_THRESHOLD = 0.03
#: Seed given to CoACD, so that a plan is always simulated with the same parts.
COACD_SEED = 1
_AXIS_TOL = 1e-6  # |normal component| within this of 1: the face is axis-aligned
_COORD_DECIMALS = 9  # vertex coordinates rounded to 1 nm to form the grid


@dataclass(frozen=True)
class ConvexPart:
    """One convex piece of a body, in the body frame (metres).

    ``kind`` ``"box"``: ``center`` ``(3,)`` and ``half_size`` ``(3,)`` of an axis-aligned box;
    ``"mesh"``: ``vertices`` ``(n, 3)`` of a convex point set.
    """

    kind: Literal["box", "mesh"]
    center: tuple[float, float, float] = (0.0, 0.0, 0.0)
    half_size: tuple[float, float, float] = (0.0, 0.0, 0.0)
    vertices: tuple[tuple[float, float, float], ...] = ()


@dataclass(frozen=True)
class Decomposition:
    """The convex parts of a mesh and the method that made them
    (``"convex"``, ``"boxes"`` or ``"coacd"``)."""

    method: Literal["convex", "boxes", "coacd"]
    parts: tuple[ConvexPart, ...]


@dataclass(frozen=True)
class MassProperties:
    """A uniform solid: ``mass`` (kg), ``center`` ``(3,)`` (m, body frame) and the inertia
    tensor about the centre ``inertia`` ``(3, 3)`` (kg m², body axes)."""

    mass: float
    center: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]


def _triple(v: Iterable[float]) -> tuple[float, float, float]:
    """The three numbers of ``v`` (a ``(3,)`` array) as a float triple."""
    x, y, z = (float(c) for c in v)
    return (x, y, z)


def _trimesh(vertices: np.ndarray, faces: np.ndarray, label: str):
    mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, int), process=False)
    if mesh.volume <= 0:
        raise InputError(
            f"{label}: the mesh encloses no volume ({mesh.volume:.3g} m^3; faces inward or open)"
        )
    return mesh


def mass_properties(
    vertices: np.ndarray, faces: np.ndarray, density: float, label: str = "mesh"
) -> MassProperties:
    """Mass, centre of mass and inertia of the closed mesh as a solid of ``density`` (kg/m³).

    Raises:
        InputError: the mesh encloses no volume.
    """
    mesh = _trimesh(vertices, faces, label)
    mesh.density = float(density)
    return MassProperties(
        mass=float(mesh.mass),
        center=_triple(mesh.center_mass),
        inertia=tuple(_triple(row) for row in mesh.moment_inertia),
    )


def decompose(vertices: np.ndarray, faces: np.ndarray, label: str = "mesh") -> Decomposition:
    """Convex parts of the closed triangle mesh ``vertices`` ``(n, 3)`` (m), ``faces``
    ``(m, 3)``: the mesh itself when convex, exact boxes when orthogonal, else CoACD.

    Raises:
        InputError: the mesh encloses no volume, or it needs CoACD and CoACD is missing.
    """
    mesh = _trimesh(vertices, faces, label)
    hull = mesh.convex_hull
    if abs(hull.volume - mesh.volume) <= CONVEX_REL_TOL * hull.volume:
        return Decomposition("convex", (_mesh_part(hull.vertices),))
    normals = mesh.face_normals
    if np.all(np.abs(np.abs(normals).max(axis=1) - 1.0) < _AXIS_TOL):
        return Decomposition("boxes", tuple(_boxes(mesh)))
    return Decomposition("coacd", tuple(_coacd(mesh)))


def _mesh_part(points: np.ndarray) -> ConvexPart:
    return ConvexPart("mesh", vertices=tuple(_triple(p) for p in points))


def _inside_z_parity(mesh, points: np.ndarray) -> np.ndarray:
    """Whether each point lies inside the orthogonal ``mesh``: the parity of the faces
    perpendicular to z crossed by a ray from the point towards +z."""
    tri = mesh.triangles
    horizontal = np.abs(np.abs(mesh.face_normals[:, 2]) - 1.0) < _AXIS_TOL
    tri = tri[horizontal]
    a, b, c = tri[:, 0, :2], tri[:, 1, :2], tri[:, 2, :2]
    z = tri[:, 0, 2]
    out = np.zeros(len(points), dtype=bool)
    for i, p in enumerate(points):
        v0, v1, v2 = c - a, b - a, p[:2] - a
        d00 = np.einsum("ij,ij->i", v0, v0)
        d01 = np.einsum("ij,ij->i", v0, v1)
        d11 = np.einsum("ij,ij->i", v1, v1)
        d20 = np.einsum("ij,ij->i", v2, v0)
        d21 = np.einsum("ij,ij->i", v2, v1)
        den = d00 * d11 - d01 * d01
        ok = np.abs(den) > 1e-30
        u = np.where(ok, (d11 * d20 - d01 * d21) / np.where(ok, den, 1.0), -1.0)
        v = np.where(ok, (d00 * d21 - d01 * d20) / np.where(ok, den, 1.0), -1.0)
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (z > p[2])
        out[i] = bool(np.count_nonzero(hit) % 2)
    return out


def _boxes(mesh) -> list[ConvexPart]:
    """The exact box decomposition of an orthogonal polyhedron (see the module docstring)."""
    grid = [np.unique(np.round(mesh.vertices[:, k], _COORD_DECIMALS)) for k in range(3)]
    centres = [0.5 * (g[1:] + g[:-1]) for g in grid]
    shape = tuple(len(c) for c in centres)
    # off-centre by a tiny irrational fraction of the cell so no ray grazes a triangle edge
    jitter = [np.diff(g) * f for g, f in zip(grid, (0.0, 1e-4 * np.pi, 1e-4 * np.e), strict=True)]
    X, Y, Z = np.meshgrid(*(c + j for c, j in zip(centres, jitter, strict=True)), indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    solid = _inside_z_parity(mesh, pts).reshape(shape)
    used = np.zeros(shape, dtype=bool)
    parts: list[ConvexPart] = []
    for i, j, k in np.argwhere(solid):
        if used[i, j, k]:
            continue
        i2 = i + 1
        while i2 < shape[0] and solid[i2, j, k] and not used[i2, j, k]:
            i2 += 1
        j2 = j + 1
        while j2 < shape[1] and np.all(solid[i:i2, j2, k] & ~used[i:i2, j2, k]):
            j2 += 1
        k2 = k + 1
        while k2 < shape[2] and np.all(solid[i:i2, j:j2, k2] & ~used[i:i2, j:j2, k2]):
            k2 += 1
        used[i:i2, j:j2, k:k2] = True
        lo = np.array([grid[0][i], grid[1][j], grid[2][k]])
        hi = np.array([grid[0][i2], grid[1][j2], grid[2][k2]])
        parts.append(
            ConvexPart(
                "box",
                center=_triple(0.5 * (lo + hi)),
                half_size=_triple(0.5 * (hi - lo)),
            )
        )
    return parts


def _coacd(mesh) -> list[ConvexPart]:
    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, int)),
        threshold=COACD_THRESHOLD,
        seed=COACD_SEED,
    )
    return [_part(np.asarray(v, dtype=np.float64)) for v, _ in parts]


def _part(points: np.ndarray) -> ConvexPart:
    """A convex part of ``points`` ``(n, 3)``: a box when their hull fills their axis-aligned
    bounding box (MuJoCo collides boxes exactly, with a contact at every corner of a face
    contact; a box given as a mesh gets approximate contact points and depths, enough to
    make an object held by such a part creep in the hand), else a mesh."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    size = hi - lo
    if np.all(size > 0):
        hull = trimesh.convex.convex_hull(points)
        if abs(float(np.prod(size)) - hull.volume) <= CONVEX_REL_TOL * float(np.prod(size)):
            return ConvexPart(
                "box",
                center=_triple(0.5 * (lo + hi)),
                half_size=_triple(0.5 * size),
            )
    return _mesh_part(points)
