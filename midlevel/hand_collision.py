"""Hand-object collision of grasp candidates, batched over TCP poses and jaw widths.

:func:`hand_collides` screens the poses with bounding boxes (of the object in each TCP frame,
from :func:`screening_points`), sends the overlapping part poses through fcl and tests the
parts fcl clears for lying wholly inside the object (:func:`~midlevel.mesh_queries.points_inside`).
"""

from __future__ import annotations

import logging
from typing import TYPE_CHECKING

import fcl
import numpy as np

from lowlevel.collision import mesh_geometry
from midlevel.mesh_queries import BVH_MIN_PAIRS, _mesh_bvh, points_inside

if TYPE_CHECKING:
    from collections.abc import Sequence

    from midlevel.gripper import Gripper, GripperPart

_log = logging.getLogger(__name__)

__all__ = ["hand_collides", "screening_points"]


_SCREEN_CACHE: dict[str, tuple[np.ndarray, float]] = {}  # mesh digest -> screening points


def screening_points(
    vertices: np.ndarray, faces: np.ndarray, n_poses: int
) -> tuple[np.ndarray, float]:
    """Points ``(s, 3)`` and a margin (metres) whose bounding box in any frame, widened by the
    margin, holds the bounding box of the closed mesh ``(vertices, faces)`` in that frame.

    Below :data:`~midlevel.mesh_queries.BVH_MIN_PAIRS` poses x vertices (or when manifold3d refuses the mesh) these
    are the vertices themselves with no margin. Otherwise they are the vertices of the mesh
    simplified by manifold3d to a tolerance of 1/500 of its bounding-box diagonal (every
    surface moves by less than the tolerance, so the simplified mesh widened by it holds the
    original), and the margin is that tolerance.
    """
    V = np.asarray(vertices, dtype=np.float64)
    if n_poses * len(V) <= BVH_MIN_PAIRS:
        return V, 0.0
    bvh = _mesh_bvh(V, faces)
    if bvh is None:
        return V, 0.0
    key = bvh[2]
    if key not in _SCREEN_CACHE:
        tol = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0))) / 500.0
        simple = bvh[0].as_original().simplify(tol)  # original faces need not be kept
        points = np.asarray(simple.to_mesh64().vert_properties, dtype=np.float64)[:, :3]
        while len(_SCREEN_CACHE) >= 4:
            _SCREEN_CACHE.pop(next(iter(_SCREEN_CACHE)))
        _SCREEN_CACHE[key] = (points, tol) if 0 < len(points) < len(V) else (V, 0.0)
    return _SCREEN_CACHE[key]


def hand_collides(
    T_object_tcp: np.ndarray,
    widths: np.ndarray,
    obj_vertices: np.ndarray,
    obj_faces: np.ndarray,
    gripper: Gripper,
    chunk: int = 4096,
    parts: Sequence[GripperPart] | None = None,
    screen: tuple[np.ndarray, float] | None = None,
) -> np.ndarray:
    """Whether the hand at each TCP pose ``(n, 4, 4)`` and jaw width ``(n,)`` touches the object.

    ``parts`` are the hand's parts to test (default ``gripper.parts``; the planner passes
    :meth:`~midlevel.gripper.Gripper.strict_parts`, the hand minus its pad layers); each moves
    with its ``finger_sign`` like a part of ``gripper``. ``screen`` (optional): points
    ``(s, 3)`` and a margin (metres) such that the points' bounding box in any frame, widened
    by the margin, holds the object's (see :func:`screening_points`); the screening then uses
    them instead of every vertex.

    Batched screening first: the object's bounding box in each TCP frame (one matrix product
    over all poses) is compared with each part's bounding box in the TCP frame; a part whose
    box does not overlap is free. Only overlapping part poses go through fcl's narrow phase
    (boxes as solid primitives, other parts as BVH meshes), stopping at the first colliding
    part of a pose. fcl's mesh-mesh test reports crossing surfaces, not a part wholly inside
    the object (a finger closing on an inner face of a concave object, e.g. under a handle), so
    the poses fcl clears are also tested for containment: a convex part that crosses no surface
    is wholly inside exactly when its centre is, so the centres of the parts (convex boxes or
    hulls) go through one batched point-in-mesh test.
    """
    n = len(widths)
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out
    parts = tuple(gripper.parts if parts is None else parts)
    overlap = _box_overlaps(T_object_tcp, widths, obj_vertices, parts, chunk, screen)
    todo = np.nonzero(overlap.any(axis=1))[0]
    k = len(parts)
    signs = np.array([p.finger_sign for p in parts], dtype=np.float64)
    base = np.stack([p.T_tcp_part_closed for p in parts])  # (k, 4, 4)
    poses = np.broadcast_to(base, (len(todo), k, 4, 4)).copy()
    poses[..., 1, 3] += (widths[todo, None] / 2.0) * signs
    T_parts = T_object_tcp[todo, None] @ poses  # (t, k, 4, 4)
    calls = _narrow_phase(out, todo, overlap, T_parts, parts, obj_vertices, obj_faces)
    # containment: parts wholly inside the object (no surface crossing for fcl to see)
    free = todo[~out[todo]]
    if len(free):
        rows = np.searchsorted(todo, free)
        _contained(out, free, overlap[free], T_parts[rows], parts, obj_vertices, obj_faces)
    _log.debug("hand collision: %d poses, %d screened free, %d fcl calls", n, n - len(todo), calls)
    return out


def _box_overlaps(
    T_object_tcp: np.ndarray,
    widths: np.ndarray,
    obj_vertices: np.ndarray,
    parts: Sequence[GripperPart],
    chunk: int,
    screen: tuple[np.ndarray, float] | None,
) -> np.ndarray:
    """``(n, k)`` bool: whether the object's bounding box in each TCP frame (from ``screen``,
    else every vertex; ``chunk`` poses at a time) overlaps the bounding box of each of the
    ``k`` ``parts`` at that pose's jaw width (see :func:`hand_collides`)."""
    n, k = len(widths), len(parts)
    # object bounding box in every TCP frame: (n, 3) lo / hi
    obj_lo = np.empty((n, 3))
    obj_hi = np.empty((n, 3))
    box_points, box_margin = (obj_vertices, 0.0) if screen is None else screen
    for a in range(0, n, chunk):
        R = T_object_tcp[a : a + chunk, :3, :3]
        t = T_object_tcp[a : a + chunk, :3, 3]
        m = len(R)
        local = (box_points @ R.transpose(1, 0, 2).reshape(3, 3 * m)).reshape(-1, m, 3)
        shift = np.einsum("nj,nji->ni", t, R)
        obj_lo[a : a + m] = local.min(axis=0) - shift - box_margin
        obj_hi[a : a + m] = local.max(axis=0) - shift + box_margin
    # part bounding boxes in the TCP frame at zero width; the fingers then move along y
    part_lo = np.empty((k, 3))
    part_hi = np.empty((k, 3))
    signs = np.array([p.finger_sign for p in parts], dtype=np.float64)
    for i, part in enumerate(parts):
        T = part.T_tcp_part_closed
        v = part.vertices @ T[:3, :3].T + T[:3, 3]
        part_lo[i], part_hi[i] = v.min(axis=0), v.max(axis=0)
    shift_y = np.zeros((n, k, 3))
    shift_y[..., 1] = (widths[:, None] / 2.0) * signs
    lo = part_lo + shift_y
    hi = part_hi + shift_y
    return np.all((lo <= obj_hi[:, None]) & (hi >= obj_lo[:, None]), axis=-1)  # (n, k)


def _part_geometry(part: GripperPart) -> fcl.CollisionGeometry:
    """The fcl geometry of ``part``: a box primitive for a box part, else its BVH mesh."""
    if part.is_box:
        assert part.extents is not None  # a box part has its extents
        return fcl.Box(*part.extents)
    return mesh_geometry(part.vertices, part.faces)


def _narrow_phase(
    out: np.ndarray,
    todo: np.ndarray,
    overlap: np.ndarray,
    T_parts: np.ndarray,
    parts: Sequence[GripperPart],
    obj_vertices: np.ndarray,
    obj_faces: np.ndarray,
) -> int:
    """fcl's collision test of the parts whose boxes overlap the object's (``overlap``
    ``(n, k)``) at the poses ``todo`` ``(t,)`` (their part poses ``T_parts`` ``(t, k, 4, 4)``,
    object frame), stopping at a pose's first colliding part; sets ``out`` for the poses that
    collide and returns the number of fcl calls."""
    k = len(parts)
    # the object's BVH only when some pose needs it (building it costs ~4 us per triangle)
    obj = fcl.CollisionObject(mesh_geometry(obj_vertices, obj_faces)) if len(todo) else None
    request = fcl.CollisionRequest()
    probes = [fcl.CollisionObject(_part_geometry(p), fcl.Transform()) for p in parts]
    # test first the parts that collided most so far (only the speed depends on the order)
    hits = [0] * k
    part_order = list(range(k))
    calls = 0
    R_parts = np.ascontiguousarray(T_parts[..., :3, :3])
    t_parts = np.ascontiguousarray(T_parts[..., :3, 3])
    transform, collide, result = fcl.Transform, fcl.collide, fcl.CollisionResult
    for row, (i, near) in enumerate(zip(todo.tolist(), overlap[todo].tolist(), strict=True)):
        if row % 128 == 0:
            part_order = sorted(range(k), key=lambda j: -hits[j])  # stable
        for j in part_order:
            if not near[j]:
                continue
            calls += 1
            probe = probes[j]
            probe.setTransform(transform(R_parts[row, j], t_parts[row, j]))
            if collide(probe, obj, request, result()) > 0:
                out[i] = True
                hits[j] += 1
                break
    return calls


def _contained(
    out: np.ndarray,
    free: np.ndarray,
    cand: np.ndarray,
    T: np.ndarray,
    parts: Sequence[GripperPart],
    obj_vertices: np.ndarray,
    obj_faces: np.ndarray,
) -> None:
    """Sets ``out`` for the poses ``free`` ``(f,)`` (cleared by fcl) at which a part whose box
    overlaps the object's (``cand`` ``(f, k)``; part poses ``T`` ``(f, k, 4, 4)``) lies wholly
    inside the object: its centre is inside (the parts are convex)."""
    centres = np.array([p.vertices.mean(axis=0) for p in parts])  # (k, 3) part frames
    pts = np.einsum("fkij,kj->fki", T[..., :3, :3], centres) + T[..., :3, 3]
    fi, kj = np.nonzero(cand)
    if len(fi):
        inside = points_inside(pts[fi, kj], obj_vertices, obj_faces)
        out[free[fi[inside]]] = True
