"""Object models: a small procedural catalogue and loading of user meshes.

Every catalogue object is built procedurally (extruded polygons and boolean unions with
``manifold3d``), so the same call always gives the same mesh, bit for bit.

Object frame of the catalogue objects: the origin is the centre of the bottom face of the
axis-aligned bounding box (``x``, ``y`` centred, ``z = 0`` at the lowest point), ``+z`` up.
A mesh loaded from a file keeps the frame of the file. The catalogue's meshes are built in
:mod:`midlevel.catalogue_meshes`, the fixtures (the packing box) in :mod:`midlevel.fixtures`.

Catalogue (sizes in metres):

* ``puzzle_l``, ``puzzle_t``, ``puzzle_z``: L, T and Z tetrominoes of 20 mm cubes, each
  60 x 40 x 20 mm, lying flat; :func:`~midlevel.fixtures.packing_box` holds the three side by side and
  :func:`~midlevel.fixtures.packing_slots` gives where each one goes.
* ``interlock_base``, ``interlock_middle``, ``interlock_top``: three 60 x 40 mm blocks that
  stack with tongue-and-slot joints (1 mm lateral clearance, 0.5 mm vertical clearance under
  each tongue); :func:`~midlevel.catalogue_meshes.assembly_layout` and
  :func:`~midlevel.catalogue_meshes.assembly_directions` describe the
  assembled state.
* ``capacitor``: an electrolytic-capacitor-like cylinder (16 mm diameter, 23 mm tall) with
  a narrower rubber seal at the bottom and a chamfered top.
* ``wrench``: a 6 mm thick flat spanner, 160 mm long, open jaw at ``+x`` and a hex ring at ``-x``.
* ``drill``: a toy drill standing on its battery: battery block, handle, motor body along ``x``,
  chuck and bit.
"""

from __future__ import annotations

import hashlib
import logging
import os
import warnings
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import manifold3d as m3
import numpy as np
import trimesh
from trimesh.grouping import group_rows

from lowlevel.errors import InputError
from midlevel.catalogue import CATALOGUE
from midlevel.catalogue_meshes import _CATALOGUE, _base_centred, _to_trimesh, _union

_log = logging.getLogger(__name__)

__all__ = [
    "ObjectModel",
    "MeshScaleError",
    "MeshRepairWarning",
    "load_object",
    "catalogue",
    "MESH_SUFFIXES",
]

#: File suffixes :func:`load_object` accepts.
MESH_SUFFIXES = (".stl", ".obj", ".ply")

_LARGE_EXTENT = 2.0  # metres; larger meshes are probably in millimetres
_SMALL_EXTENT = 0.005  # metres; smaller meshes are probably in metres scaled as millimetres
_FORMAT_NAMES = {".stl": "STL", ".obj": "OBJ", ".ply": "PLY"}


class MeshScaleError(InputError):
    """A mesh whose size is implausible for a gripper: more than :data:`_LARGE_EXTENT` metres
    across (most likely a file in millimetres), or less than :data:`_SMALL_EXTENT` metres
    across (most likely a file in metres shrunk by a millimetre scale). The message ends with
    a hint that callers replace with the way to rescale that applies to them
    (:meth:`with_hint`: a command-line option, a scene-file key...); ``{scale}`` in a hint
    stands for the scale to use.

    Attributes:
        what: the file (or name) of the mesh.
        extent: its largest bounding-box side, metres (after ``scale``).
        scale: the scale the mesh was loaded with.
        too_small: whether the mesh is too small rather than too large.
        suggested: the scale that would give the mesh a plausible size (a thousandth of
            ``scale`` for a large mesh, a thousand times it for a small one), or ``None`` for
            a small mesh loaded unscaled (its unit is unknown).
    """

    def __init__(
        self, what: str, extent: float, hint: str = "load it with scale={scale}", scale=1.0
    ) -> None:
        self.what, self.extent, self.hint = what, float(extent), hint
        self.scale = float(scale)
        self.too_small = self.extent < _SMALL_EXTENT
        if not self.too_small:
            self.suggested: float | None = self.scale * 1e-3
        else:
            self.suggested = self.scale * 1e3 if self.scale < 1.0 else None
        value = "<metres per unit>" if self.suggested is None else f"{self.suggested:g}"
        text = hint.replace("{scale}", value)
        if not self.too_small:
            message = (
                f"{what}: the mesh is {self.extent:.1f} m across (more than {_LARGE_EXTENT:g} m);"
                f" if the file is in millimetres, {text}"
            )
        else:
            unit = (
                f"if the file is in metres (not scaled by {self.scale:g})"
                if self.suggested is not None
                else "if the file is not in metres"
            )
            message = (
                f"{what}: the mesh is {self.extent * 1e3:.2g} mm across (less than "
                f"{_SMALL_EXTENT * 1e3:g} mm), too small for a gripper; {unit}, {text}"
            )
        super().__init__(message)

    def with_hint(self, hint: str) -> MeshScaleError:
        """The same error with ``hint`` (e.g. ``"use --scale {scale}"``) as its last words."""
        return MeshScaleError(self.what, self.extent, hint, self.scale)


class MeshRepairWarning(UserWarning):
    """A loaded mesh was not a closed solid and was made one (holes closed, or replaced by its
    convex hull); the message says what was done."""


@dataclass(frozen=True, eq=False)
class ObjectModel:
    """A rigid object: a watertight triangle mesh in its own frame.

    Attributes:
        name: catalogue name, or the file stem for a loaded file.
        mesh: watertight ``trimesh.Trimesh``, metres, object frame, outward winding. Treat it
            as read-only.
        source: ``"catalogue:<name>"`` or the absolute path of the file it was loaded from.
        repair: what :func:`load_object` did to make the file's mesh a solid, ``""`` when
            nothing: ``"closed"`` (holes closed), ``"hull"`` (open beyond repair: the convex
            hull), ``"union"`` (overlapping parts merged), or several joined by ``"+"``.
        surface: ``None``, or, when ``mesh`` is a substitute for an open surface (``"hull"``),
            that surface (``trimesh.Trimesh``, object frame): the grasp planner keeps only
            grasps whose fingers meet it, not the hull's bridges over its holes.
    """

    name: str
    mesh: trimesh.Trimesh
    source: str
    repair: str = ""
    surface: trimesh.Trimesh | None = None

    @property
    def vertices(self) -> np.ndarray:
        """``(n, 3)`` float64 vertices, metres (read-only view)."""
        v = np.asarray(self.mesh.vertices, dtype=np.float64).view()
        v.setflags(write=False)
        return v

    @property
    def faces(self) -> np.ndarray:
        """``(m, 3)`` int64 triangle indices (read-only view)."""
        f = np.asarray(self.mesh.faces, dtype=np.int64).view()
        f.setflags(write=False)
        return f

    @cached_property
    def center_of_mass(self) -> np.ndarray:
        """``(3,)`` float centre of mass of the solid (uniform density), object frame, metres."""
        com = np.array(self.mesh.center_mass, dtype=np.float64)
        com.setflags(write=False)
        return com

    @cached_property
    def digest(self) -> str:
        """sha256 hex digest of the float64 vertex bytes followed by the int64 face bytes (then
        those of :attr:`surface`, when there is one)."""
        h = hashlib.sha256()
        for m in (self.mesh,) if self.surface is None else (self.mesh, self.surface):
            h.update(np.ascontiguousarray(m.vertices, dtype=np.float64).tobytes())
            h.update(np.ascontiguousarray(m.faces, dtype=np.int64).tobytes())
        return h.hexdigest()

    @property
    def extents(self) -> np.ndarray:
        """``(3,)`` float side lengths of the axis-aligned bounding box, metres."""
        return np.asarray(self.mesh.extents, dtype=np.float64)

    @property
    def volume(self) -> float:
        """Volume of the solid, cubic metres."""
        return float(self.mesh.volume)


def catalogue() -> dict[str, str]:
    """Catalogue object names mapped to a one-line description."""

    return {name: entry.description for name, entry in CATALOGUE.items()}


# --------------------------------------------------------------------------------------------
# loading
# --------------------------------------------------------------------------------------------
def _is_flat(vertices: np.ndarray) -> bool:
    """Whether the points ``(n, 3)`` lie in one plane (or on a line), relative to their size."""
    centred = vertices - vertices.mean(axis=0)
    sv = np.linalg.svd(centred, compute_uv=False)
    return bool(len(sv) < 3 or sv[0] == 0.0 or sv[2] <= 1e-9 * sv[0])


#: A hole is closed when its boundary is nearly planar (every boundary vertex within this
#: share of the boundary's size of its best-fit plane) ...
_PLANAR_HOLE = 0.02
#: ... or small: at most this share of the mesh's bounding-box diagonal across.
_SMALL_HOLE = 0.1


def _boundary_loops(mesh: trimesh.Trimesh) -> list[np.ndarray] | None:
    """The holes of a consistently wound open mesh: each a loop ``(k,)`` int of vertex
    indices in the direction of the boundary edges' faces, or ``None`` when the boundary is
    not a set of simple loops (a vertex on two holes, an edge of three faces)."""
    counts = np.unique(mesh.edges_sorted, axis=0, return_counts=True)[1]
    if np.any(counts > 2):
        return None
    single = group_rows(mesh.edges_sorted, require_count=1)
    edges = mesh.edges[single]  # directed as in their faces
    nxt: dict[int, int] = {}
    for a, b in edges.tolist():
        if a in nxt:
            return None
        nxt[a] = b
    loops = []
    while nxt:
        start, loop = next(iter(nxt)), []
        v = start
        while True:
            loop.append(v)
            following = nxt.pop(v, None)
            if following is None:
                return None
            v = following
            if v == start:
                break
        if len(loop) < 3:
            return None
        loops.append(np.array(loop, dtype=np.int64))
    return loops


def _close_holes(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int] | None:
    """``mesh`` with every hole closed by a fan of triangles around the hole's centroid, and
    the number of holes; ``None`` when some hole is neither nearly planar nor small (see
    :data:`_PLANAR_HOLE`, :data:`_SMALL_HOLE`), its fan folds over (the hole is not
    star-shaped about its centroid) or the result is not a closed solid."""
    work = mesh.copy()
    trimesh.repair.fix_winding(work)
    loops = _boundary_loops(work)
    if not loops:
        return None
    V = np.asarray(work.vertices, dtype=np.float64)
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    new_v: list[np.ndarray] = []
    new_f: list[np.ndarray] = []
    for loop in loops:
        P = V[loop]
        c = P.mean(axis=0)
        _, _, vt = np.linalg.svd(P - c)
        size = float(np.linalg.norm(np.ptp(P, axis=0)))
        off_plane = float(np.max(np.abs((P - c) @ vt[2])))
        if off_plane > _PLANAR_HOLE * size and size > _SMALL_HOLE * diag:
            return None
        a, b = loop, np.roll(loop, -1)
        fan = np.stack([b, a, np.full(len(loop), len(V))], axis=1)  # against the boundary
        corners = np.vstack([V, c])[fan]
        normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        if np.any(normals @ normals.sum(axis=0) <= 0):  # a fold: not star-shaped
            return None
        fan[:, 2] = len(V) + len(new_v)  # the centroid's index in the closed mesh
        new_v.append(c)
        new_f.append(fan)
    closed = trimesh.Trimesh(
        np.vstack([V, np.array(new_v)]),
        np.vstack([np.asarray(work.faces, dtype=np.int64), *new_f]),
        process=False,
    )
    if not (closed.is_watertight and closed.is_winding_consistent):
        return None
    return closed, len(loops)


def _union_parts(mesh: trimesh.Trimesh, what: str) -> trimesh.Trimesh | None:
    """The boolean union (manifold3d) of the closed parts of ``mesh`` when some of their
    bounding boxes overlap, so that overlapping volume counts once; ``None`` when there is
    nothing to merge, a part is inside out (a cavity) or manifold3d refuses a part."""
    if mesh.body_count < 2:
        return None
    parts = mesh.split(only_watertight=False)
    lo = np.array([p.bounds[0] for p in parts])
    hi = np.array([p.bounds[1] for p in parts])
    overlap = np.all((lo[:, None] <= hi[None]) & (hi[:, None] >= lo[None]), axis=-1)
    if not np.any(overlap & ~np.eye(len(parts), dtype=bool)):
        return None
    with np.errstate(divide="ignore", invalid="ignore"):
        if any(not (p.is_watertight and p.volume > 0) for p in parts):
            return None
    solids = []
    for p in parts:
        solid = m3.Manifold(
            m3.Mesh64(
                vert_properties=np.array(p.vertices, dtype=np.float64),
                tri_verts=np.array(p.faces, dtype=np.uint64),
            )
        )
        if solid.status() != m3.Error.NoError:
            _log.debug("%s: manifold3d refuses a part (%s); parts not merged", what, solid.status())
            return None
        solids.append(solid)
    return _to_trimesh(_union(solids))


def _validate(
    mesh: trimesh.Trimesh, what: str
) -> tuple[trimesh.Trimesh, str, trimesh.Trimesh | None]:
    """The solid of a loaded mesh, what was done to it (see :attr:`ObjectModel.repair`) and,
    for a convex-hull substitute, the open surface it stands for (:attr:`ObjectModel.surface`).

    An open mesh has its holes closed (:func:`_close_holes`) or, beyond that, is replaced by
    its convex hull, with one :class:`MeshRepairWarning` either way; overlapping closed parts
    are merged (:func:`_union_parts`).
    """
    v = np.asarray(mesh.vertices, dtype=np.float64)
    if len(v) == 0 or len(mesh.faces) == 0:
        raise InputError(f"{what}: the mesh has no triangles")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{what}: the mesh has NaN or infinite vertex coordinates")
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    if len(mesh.faces) == 0:
        raise InputError(f"{what}: every triangle of the mesh is degenerate")
    # flat before watertight: a sheet is not a solid whether or not its edges are closed
    if _is_flat(np.asarray(mesh.vertices, dtype=np.float64)):
        raise InputError(
            f"{what}: the mesh has no volume (all its vertices lie in one plane); an object "
            "must be a closed solid"
        )
    done = []
    surface = None
    if not mesh.is_watertight:
        n_open = len(trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1))
        closed = _close_holes(mesh)
        if closed is not None:
            mesh, n_holes = closed
            done.append("closed")
            warnings.warn(
                f"{what}: the mesh is open ({n_holes} hole{'s' * (n_holes > 1)}, {n_open} open "
                "edges); closed the holes with flat fans of triangles",
                MeshRepairWarning,
                stacklevel=3,
            )
        else:
            try:
                hull = mesh.convex_hull
            except Exception as exc:  # qhull refuses degenerate input
                raise InputError(
                    f"{what}: the mesh is open ({n_open} open edges) and neither its holes nor "
                    f"its convex hull can be closed ({type(exc).__name__})"
                ) from None
            surface = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
            mesh = trimesh.Trimesh(hull.vertices, hull.faces, process=True)
            done.append("hull")
            warnings.warn(
                f"{what}: the mesh is open ({n_open} open edges) and its holes are too large or "
                "irregular to close; planning on its convex hull instead (placements and "
                "collisions see the hull, not the concave parts of the surface; grasps are "
                "kept only where the fingers meet the surface itself)",
                MeshRepairWarning,
                stacklevel=3,
            )
    elif not mesh.is_winding_consistent:
        trimesh.repair.fix_winding(mesh)
    with np.errstate(divide="ignore", invalid="ignore"):
        volume = float(mesh.volume)
    if volume < 0:  # consistently inward winding: flip it
        mesh.invert()
        volume = -volume
    union = _union_parts(mesh, what)
    if union is not None:
        mesh, volume = union, float(union.volume)
        done.append("union")
    scale = float(np.max(mesh.extents))
    if not volume > 1e-9 * scale**3:
        raise InputError(f"{what}: the mesh has no volume (it encloses {volume:.3g} m^3)")
    return mesh, "+".join(done), surface


def load_object(spec: str | os.PathLike, scale: float = 1.0) -> ObjectModel:
    """An object from the catalogue (by name) or from an STL/OBJ/PLY file.

    Args:
        spec: a catalogue name (see :func:`catalogue`) or a path to a mesh file.
        scale: uniform scale applied to the mesh (e.g. ``0.001`` for a file in millimetres).

    Raises:
        InputError: unknown name, missing/unreadable file, or a mesh that is flat, not
            watertight, has zero volume or non-finite vertices.
        MeshScaleError: (an :class:`InputError`) the mesh is more than 2 m across, most likely
            a file in millimetres.
    """
    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise InputError(f"scale must be a number, got {scale!r}") from None
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"scale must be a positive finite number, got {scale}")
    text = os.fspath(spec)
    if text in _CATALOGUE:
        mesh = _base_centred(_CATALOGUE[text]())
        if scale != 1.0:
            mesh.apply_scale(scale)
        return ObjectModel(text, mesh, f"catalogue:{text}")
    path = Path(text).expanduser()
    if path.suffix.lower() not in MESH_SUFFIXES:
        if path.exists():
            raise InputError(
                f"{text}: unsupported mesh format {path.suffix or '(none)'!r}; "
                f"use one of {', '.join(MESH_SUFFIXES)}"
            )
        raise InputError(
            f"unknown object {text!r}; known objects: {', '.join(_CATALOGUE)} "
            f"(or give a path to an {'/'.join(s[1:] for s in MESH_SUFFIXES)} file)"
        )
    if not path.is_file():
        raise InputError(f"object file not found: {text}")
    fmt = _FORMAT_NAMES[path.suffix.lower()]
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for broken files
        # binary garbage sends trimesh's text decoder after an optional package
        # (charset_normalizer): that is a broken file too, not a missing dependency
        detail = "" if isinstance(exc, ImportError) else f" ({type(exc).__name__}: {exc})"
        raise InputError(f"cannot read mesh file {text}: not a valid {fmt} file{detail}") from None
    if not isinstance(loaded, trimesh.Trimesh):
        raise InputError(f"cannot read mesh file {text}: not a valid {fmt} file (no triangle mesh)")
    if len(loaded.faces) == 0:
        raise InputError(f"cannot read mesh file {text}: not a valid {fmt} file (no triangles)")
    mesh = trimesh.Trimesh(
        np.asarray(loaded.vertices, dtype=np.float64),
        np.asarray(loaded.faces, dtype=np.int64),
        process=False,
    )
    if scale != 1.0 and np.all(np.isfinite(mesh.vertices)):
        mesh.apply_scale(scale)
    extent = float(np.max(np.ptp(mesh.vertices, axis=0))) if len(mesh.vertices) else 0.0
    if extent > _LARGE_EXTENT or 0.0 < extent < _SMALL_EXTENT:  # before any repair work
        raise MeshScaleError(text, extent, scale=scale)
    mesh, repair, surface = _validate(mesh, text)
    return ObjectModel(path.stem, mesh, str(path.resolve()), repair, surface)
