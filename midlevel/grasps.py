"""Grasps of a parallel gripper on an object, and the antipodal grasp planner (paper IV-A).

:class:`Grasp` and :class:`GraspSet` hold grasps in the object frame; :func:`plan_grasps`
computes them from an :class:`~midlevel.objects.ObjectModel` and a
:class:`~midlevel.gripper.Gripper`: force-closure finger-contact pairs on opposite faces, several
hand rotations about each grasp axis, and no hand-object collision under the pad contact model
of :mod:`midlevel.gripper` (the object may reach :data:`~midlevel.gripper.PAD_COMPLIANCE` deep
into the fingers through their pads, and nowhere else into the hand).

A contact is a patch, not a point: a finger pad seats on the points of the surface that stand
out under it (:mod:`midlevel.seating`), and the friction-cone test and the reported normals
follow the plane it rests on rather than one triangle of a rough, scanned or coarsely faceted
mesh. Each grasp also carries its robustness, the probability that it still closes under
seeded object pose noise (:func:`closure_probability`), which weights its quality.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from midlevel.gripper import HAND_CLEARANCE, PAD_COMPLIANCE
from midlevel.seating import MIN_SPREAD_FRACTION, SeatCloud, Seats, plane_axes, seat_pads

if TYPE_CHECKING:
    from collections.abc import Sequence

    from midlevel.gripper import Gripper, GripperPart
    from midlevel.objects import ObjectModel

_log = logging.getLogger(__name__)

__all__ = [
    "points_inside",
    "patch_normals",
    "Grasp",
    "GraspSet",
    "GRASP_ARRAYS",
    "GraspParams",
    "plan_grasps",
    "closure_probability",
    "PATCH_NORMAL_CONE",
    "PATCH_SAMPLE_FRACTION",
    "MAX_PATCH_SAMPLES",
    "PATCH_DEPTH",
]

#: rad, surface normals more than this from a contact's own triangle normal are not part of
#: its patch (the other side of an edge, a wall across a slot).
PATCH_NORMAL_CONE = math.radians(55.0)
#: m, the surface more than this in front of or behind the plane of a contact's triangle is not
#: part of its patch (the pad does not reach it: a surface curving away, a step).
PATCH_DEPTH = 2e-3
#: Size of the pieces the surface is cut into for the patch normals' quadrature, as a fraction
#: of the patch radius (a patch averages about a hundred of them).
PATCH_SAMPLE_FRACTION = 1.0 / 3.0
#: About the largest number of those pieces (they grow on very large objects).
MAX_PATCH_SAMPLES = 200_000
#: Side of the cells that pool the triangles smaller than a piece (a finely tessellated mesh),
#: as a fraction of the piece size.
_POOL_FRACTION = 0.7
#: Side of the cells that pool the surface pieces into seat points (each cell's outermost
#: corner), as a fraction of the pad's footprint radius.
_SEAT_CELL = 0.4
#: Meshes of up to this many vertices give all of them to the seat points.
_SEAT_VERTICES = 20_000
#: A sample's patch normal gives a second jaw axis (beside its triangle's normal) when the two
#: differ by more than this angle (1 degree).
_SECOND_AXIS_COS = math.cos(math.radians(1.0))


def _frozen(arr, dtype=np.float64) -> np.ndarray:
    out = np.array(arr, dtype=dtype)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Grasp:
    """One force-closure grasp, expressed in the object frame.

    Attributes:
        T_object_tcp: ``(4, 4)`` float, the gripper TCP pose in the object frame (metres).
        width: jaw width at contact, metres: the distance between the two pad planes where
            the pads come to rest (:mod:`midlevel.seating`).
        contacts: ``(2, 3)`` float, the contacts in the object frame, where each pad rests:
            its pad plane on the jaw axis (:mod:`midlevel.seating`); row 0 touches the ``+y``
            finger, row 1 the ``-y`` finger.
        normals: ``(2, 3)`` float, outward unit contact normals: the normals of the rest
            planes.
        quality: score in ``[0, 1]``, higher is better (see the planner's docstring).
        seat_count: ``(2,)`` int, resting points of each pad.
        seat_spread: ``(2,)`` float, metres, how far the resting points spread across each
            pad (:mod:`midlevel.seating`).
        seat_tilt: ``(2,)`` float, radians, the tilt of each rest plane from the pad.
        robustness: the probability in ``[0, 1]`` that the grasp still closes under the
            planner's object pose noise.
    """

    T_object_tcp: np.ndarray
    width: float
    contacts: np.ndarray
    normals: np.ndarray
    quality: float
    seat_count: np.ndarray | None = None
    seat_spread: np.ndarray | None = None
    seat_tilt: np.ndarray | None = None
    robustness: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "T_object_tcp", _frozen(self.T_object_tcp))
        object.__setattr__(self, "contacts", _frozen(self.contacts))
        object.__setattr__(self, "normals", _frozen(self.normals))
        object.__setattr__(self, "width", float(self.width))
        object.__setattr__(self, "quality", float(self.quality))
        for name, dtype in (("seat_count", np.int64), ("seat_spread", None), ("seat_tilt", None)):
            value = getattr(self, name)
            object.__setattr__(
                self, name, _frozen(np.zeros(2) if value is None else value, dtype or np.float64)
            )
        object.__setattr__(self, "robustness", float(self.robustness))

    def to_json(self) -> dict:
        return {
            "pose_in_object": self.T_object_tcp.tolist(),
            "width": self.width,
            "contacts": self.contacts.tolist(),
            "normals": self.normals.tolist(),
            "quality": self.quality,
            "seat_points": self.seat_count.tolist(),
            "seat_spread": self.seat_spread.tolist(),
            "seat_tilt": self.seat_tilt.tolist(),
            "robustness": self.robustness,
        }


#: The per-grasp arrays of a :class:`GraspSet`, in order, with their per-grasp shapes.
GRASP_ARRAYS = {
    "T_object_tcp": (4, 4),
    "widths": (),
    "contacts": (2, 3),
    "normals": (2, 3),
    "quality": (),
    "seat_count": (2,),
    "seat_spread": (2,),
    "seat_tilt": (2,),
    "robustness": (),
}


@dataclass(frozen=True, eq=False)
class GraspSet:
    """``n`` grasps as batched arrays (the form every hot path uses).

    Attributes:
        T_object_tcp: ``(n, 4, 4)`` float.
        widths: ``(n,)`` float, metres.
        contacts: ``(n, 2, 3)`` float, object frame.
        normals: ``(n, 2, 3)`` float, outward unit contact (rest-plane) normals.
        quality: ``(n,)`` float in ``[0, 1]``.
        gripper: gripper name.
        mu: friction coefficient used.
        seat_count: ``(n, 2)`` int, resting points per pad (default zeros: not recorded).
        seat_spread: ``(n, 2)`` float, metres (default zeros).
        seat_tilt: ``(n, 2)`` float, radians (default zeros).
        robustness: ``(n,)`` float in ``[0, 1]``, closure probability under pose noise
            (default ones).
    """

    T_object_tcp: np.ndarray
    widths: np.ndarray
    contacts: np.ndarray
    normals: np.ndarray
    quality: np.ndarray
    gripper: str
    mu: float
    seat_count: np.ndarray | None = None
    seat_spread: np.ndarray | None = None
    seat_tilt: np.ndarray | None = None
    robustness: np.ndarray | None = None

    def __post_init__(self) -> None:
        n = len(self.widths)
        defaults = {"seat_count": 0, "seat_spread": 0.0, "seat_tilt": 0.0, "robustness": 1.0}
        for name, shape in GRASP_ARRAYS.items():
            value = getattr(self, name)
            if value is None:
                value = np.full((n, *shape), defaults[name])
            dtype = np.int64 if name == "seat_count" else np.float64
            object.__setattr__(self, name, _frozen(value, dtype).reshape(n, *shape))
        object.__setattr__(self, "mu", float(self.mu))

    def __len__(self) -> int:
        return len(self.widths)

    def __getitem__(self, i: int) -> Grasp:
        return Grasp(*(getattr(self, name)[i] for name in GRASP_ARRAYS))

    def __iter__(self):
        return (self[i] for i in range(len(self)))

    def subset(self, indices) -> GraspSet:
        idx = np.asarray(indices, dtype=np.int64)
        arrays = {name: getattr(self, name)[idx] for name in GRASP_ARRAYS}
        return GraspSet(**arrays, gripper=self.gripper, mu=self.mu)

    def to_json(self) -> list[dict]:
        return [g.to_json() for g in self]


# --------------------------------------------------------------------------------------------
# planner
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GraspParams:
    """Parameters of :func:`plan_grasps` (metres, radians).

    Attributes:
        mu: Coulomb friction coefficient at the finger contacts (> 0); the friction cone
            half-angle is ``arctan(mu)``.
        sample_spacing: mean distance between surface samples, metres; the planner draws
            ``ceil(area / sample_spacing**2)`` samples (capped by ``max_samples``).
        max_samples: upper bound on the number of surface samples.
        n_rotations: hand rotations about each grasp axis, evenly spaced over ``2 pi``.
        dedup_position_tol: two grasps whose TCPs are closer than this (metres) ...
        dedup_angle_tol: ... and whose orientations differ by less than this geodesic angle
            (radians) are duplicates; the better one is kept.
        finger_clearance: stroke margin, metres: grasps need
            ``width + finger_clearance <= max_width`` (the jaws open past the object to close
            on it).
        pad_compliance: metres, how deep the object may reach into the fingers through their
            pads at the grasp width (the pad contact model of :mod:`midlevel.gripper`; the plan
            validator allows :data:`~midlevel.gripper.PAD_COMPLIANCE`, so a larger value gives
            grasps it rejects).
        hand_clearance: metres the fixed parts of the hand (palm, body) keep from the object
            at a grasp (:data:`~midlevel.gripper.HAND_CLEARANCE`; the arm reaches a grasp
            within its IK tolerance).
        patch_radius: metres (> 0), radius of the pad's footprint, the disc on which it seats
            (:mod:`midlevel.seating`) and whose mean normal gives a jaw axis; ``None`` takes
            the disc inscribed in the pad, ``min(pad_width, finger_length) / 2``.
        min_width: smallest accepted grasp width, metres (also at least the gripper's
            ``min_width``); thinner features are not grasped.
        com_weight: weight in ``[0, 1]`` of the centre-of-mass term in the quality score.
        seat_weight: weight in ``[0, 1]`` of how well the pads seat (their resting points'
            spread) in the quality score.
        robust_samples: object poses drawn about each grasp for its robustness (the
            probability that it still closes, :func:`closure_probability`); ``0`` skips it
            (robustness 1).
        robust_translation: m, RMS length of the object's displacement in those poses.
        robust_rotation: rad, RMS angle of the object's rotation in those poses.
        min_robustness: grasps that close in a smaller fraction of those poses are dropped
            (a grasp on a knife edge: the pads seat only exactly where they were put).
        seed: seed of the surface sampling and of the pose noise; the same seed gives the
            same grasps.
    """

    mu: float = 0.3
    sample_spacing: float = 0.004
    max_samples: int = 1000
    n_rotations: int = 8
    dedup_position_tol: float = 0.003
    dedup_angle_tol: float = 0.2
    finger_clearance: float = 0.002
    pad_compliance: float = PAD_COMPLIANCE
    hand_clearance: float = HAND_CLEARANCE
    patch_radius: float | None = None
    min_width: float = 0.002
    com_weight: float = 0.5
    seat_weight: float = 0.3
    robust_samples: int = 4
    robust_translation: float = 0.002
    robust_rotation: float = math.radians(2.0)
    min_robustness: float = 0.1
    seed: int = 0

    def __post_init__(self) -> None:
        def check(name: str, ok: bool, what: str) -> None:
            if not ok:
                raise InputError(f"grasp parameter {name}={getattr(self, name)!r}: {what}")

        for name in ("mu", "sample_spacing", "dedup_position_tol", "dedup_angle_tol",
                     "finger_clearance", "pad_compliance", "hand_clearance", "min_width",
                     "com_weight", "seat_weight", "robust_translation", "robust_rotation", "min_robustness",
                     *(("patch_radius",) if self.patch_radius is not None else ())):  # fmt: skip
            try:
                ok = math.isfinite(float(getattr(self, name)))
            except (TypeError, ValueError):
                ok = False
            check(name, ok, "must be a finite number")
        for name in ("max_samples", "n_rotations", "robust_samples", "seed"):
            check(name, isinstance(getattr(self, name), int | np.integer), "must be an integer")
        check("mu", self.mu > 0, "friction coefficient must be > 0")
        check("sample_spacing", self.sample_spacing > 0, "must be > 0 metres")
        check("max_samples", int(self.max_samples) >= 1, "must be >= 1")
        check("n_rotations", int(self.n_rotations) >= 1, "must be >= 1")
        check("dedup_position_tol", self.dedup_position_tol >= 0, "must be >= 0 metres")
        check("dedup_angle_tol", self.dedup_angle_tol >= 0, "must be >= 0 radians")
        check("finger_clearance", self.finger_clearance >= 0, "must be >= 0 metres")
        check("pad_compliance", self.pad_compliance >= 0, "must be >= 0 metres")
        check("hand_clearance", self.hand_clearance >= 0, "must be >= 0 metres")
        if self.patch_radius is not None:
            check("patch_radius", self.patch_radius > 0, "must be > 0 metres")
        check("min_width", self.min_width >= 0, "must be >= 0 metres")
        check("com_weight", 0 <= self.com_weight <= 1, "must lie in [0, 1]")
        check("seat_weight", 0 <= self.seat_weight <= 1, "must lie in [0, 1]")
        check("robust_samples", int(self.robust_samples) >= 0, "must be >= 0")
        check("robust_translation", self.robust_translation >= 0, "must be >= 0 metres")
        check("robust_rotation", self.robust_rotation >= 0, "must be >= 0 radians")
        check("min_robustness", 0 <= self.min_robustness <= 1, "must lie in [0, 1]")

    @property
    def friction_angle(self) -> float:
        """Friction cone half-angle ``arctan(mu)``, radians."""
        return math.atan(self.mu)

    def patch_radius_for(self, gripper: Gripper) -> float:
        """The contact patch radius (m) used with ``gripper``."""
        if self.patch_radius is not None:
            return float(self.patch_radius)
        return 0.5 * min(float(gripper.pad_width), float(gripper.finger_length))


def sample_surface(
    vertices: np.ndarray, faces: np.ndarray, count: int, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """Area-weighted uniform random points on a triangle mesh.

    Args:
        vertices: ``(n, 3)`` float; faces: ``(m, 3)`` int.
        count: number of points.
        seed: seed of the ``numpy`` generator.

    Returns:
        points ``(count, 3)`` float and the index ``(count,)`` int of the face of each.
    """
    tri = vertices[faces]
    areas = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    rng = np.random.default_rng(seed)
    face = rng.choice(len(faces), size=count, p=areas / areas.sum())
    r1, r2 = rng.random((2, count))
    s1 = np.sqrt(r1)
    a, b, c = (1.0 - s1), s1 * (1.0 - r2), s1 * r2
    t = tri[face]
    points = a[:, None] * t[:, 0] + b[:, None] * t[:, 1] + c[:, None] * t[:, 2]
    return points, face


#: Rays x triangles above which :func:`first_ray_hits` goes through a bounding-volume
#: hierarchy (manifold3d's ray casting) instead of the batched all-pairs numpy test, and poses
#: x vertices above which the hand screening uses a simplified mesh
#: (:func:`_screening_points`); the catalogue objects stay below it.
BVH_MIN_PAIRS = 1 << 20

#: mesh digest -> (Manifold, face map, digest), or None for a mesh manifold3d refuses
_BVH_CACHE: dict[str, tuple[object, np.ndarray, str] | None] = {}


def _mesh_bvh(vertices: np.ndarray, faces: np.ndarray):
    """``(manifold, face_map, digest)`` for the closed mesh ``(vertices, faces)``, or ``None``
    when manifold3d refuses it (not manifold). ``face_map`` ``(m,)`` int maps manifold3d's
    triangle index to the index in ``faces``. The last few meshes are kept (a mesh is queried by the
    ray pairing and then by the hand-collision containment test)."""
    import hashlib

    import manifold3d as m3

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
    bvh, origins: np.ndarray, directions: np.ndarray, lengths: np.ndarray, t_min: float | None
) -> list[list[tuple[float, object]]]:
    """manifold3d's hits ``(distance in metres, RayHit)``, sorted by distance, of each ray
    ``origin + t * direction``, ``0 <= t <= length``. manifold3d tests every triangle of the
    segment's bounding box, so each ray goes in pieces of 1/16 of the box diagonal. With
    ``t_min`` given, a ray stops at its first piece with a hit beyond ``t_min``."""
    solid = bvh[0]
    piece = float(np.max(lengths)) / 16.0
    out: list[list[tuple[float, object]]] = [[] for _ in range(len(origins))]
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


def patch_normals(
    points: np.ndarray,
    triangle_normals: np.ndarray,
    vertices: np.ndarray,
    faces: np.ndarray,
    radius: float,
    samples: tuple | None = None,
) -> np.ndarray:
    """Outward unit normals ``(n, 3)`` of the surface patches of radius ``radius`` (m) around
    surface ``points`` ``(n, 3)``.

    A point's patch normal is the area-weighted mean normal of the surface within ``radius`` of
    it whose normal lies within :data:`PATCH_NORMAL_CONE` of its own triangle's normal
    (``triangle_normals`` ``(n, 3)``) and which lies within :data:`PATCH_DEPTH` of the plane of
    that triangle through the point (the surface a pad resting there can touch). The integral
    is a quadrature over the mesh cut into pieces about ``PATCH_SAMPLE_FRACTION * radius``
    across (:func:`_patch_samples`; deterministic). A point whose patch holds no piece keeps its
    triangle normal; ``radius == 0`` gives the triangle normals. ``samples`` reuses
    :func:`_patch_samples` ``(vertices, faces, radius)``.
    """
    own = np.asarray(triangle_normals, dtype=np.float64).reshape(-1, 3)
    if radius <= 0 or len(own) == 0:
        return own.copy()
    from scipy.spatial import cKDTree

    _, Ws, Ns, tree, _ = _patch_samples(vertices, faces, radius) if samples is None else samples
    pairs = cKDTree(np.asarray(points, dtype=np.float64).reshape(-1, 3)).sparse_distance_matrix(
        tree, radius, output_type="ndarray"
    )
    owner = pairs["i"].astype(np.int64)
    Nn = Ns[pairs["j"]]
    keep = np.einsum("ij,ij->i", Nn, own[owner]) >= math.cos(PATCH_NORMAL_CONE)
    rel = tree.data[pairs["j"]] - np.asarray(points, dtype=np.float64).reshape(-1, 3)[owner]
    keep &= np.abs(np.einsum("ij,ij->i", rel, own[owner])) <= PATCH_DEPTH
    o, m = owner[keep], Nn[keep] * Ws[pairs["j"][keep], None]
    n = len(own)
    acc = np.stack([np.bincount(o, weights=m[:, c], minlength=n) for c in range(3)], axis=1)
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    return np.where(norm > 1e-12, acc / np.maximum(norm, 1e-300), own)


def _bisect_pieces(tri: np.ndarray, spacing: float) -> np.ndarray:
    """Triangles ``(q, 3, 3)`` that tile the triangles ``tri`` ``(m, 3, 3)`` with no edge
    longer than ``spacing`` (m): each longer one is split at the midpoint of its longest edge
    until none is (well-shaped pieces, also of slivers)."""
    done = [tri[:0]]
    cur = tri
    while len(cur):
        edge = np.linalg.norm(cur - np.roll(cur, -1, axis=1), axis=2)  # edge i: corner i -> i+1
        longest = np.argmax(edge, axis=1)
        split = edge[np.arange(len(cur)), longest] > spacing
        done.append(cur[~split])
        c = cur[split]
        # corners rotated so that the longest edge runs from corner 0 to corner 1
        turn = (np.arange(3)[None, :] + longest[split, None]) % 3
        c = np.take_along_axis(c, turn[:, :, None], axis=1)
        mid = 0.5 * (c[:, 0] + c[:, 1])
        cur = np.concatenate(
            [np.stack([c[:, 0], mid, c[:, 2]], axis=1), np.stack([mid, c[:, 1], c[:, 2]], axis=1)]
        )
    return np.concatenate(done)


def _patch_samples(vertices: np.ndarray, faces: np.ndarray, radius: float):
    """The surface samples the patch normals of radius ``radius`` (m) average over: points
    ``(s, 3)``, the area ``(s,)`` (m²) each stands for, their unit normals ``(s, 3)``, a
    ``cKDTree`` of the points, and the :class:`~midlevel.seating.SeatCloud` of the same pools
    (each pool's outermost corner along its normal).

    Deterministic: triangles longer than ``spacing = PATCH_SAMPLE_FRACTION * radius`` (or
    more, so that at most about :data:`MAX_PATCH_SAMPLES` pieces are made) are cut by
    longest-edge bisection into pieces no longer than it; the pieces and the shorter triangles
    are pooled in cubic cells of side ``_POOL_FRACTION * spacing`` by the direction of their
    normal (cells of 0.25 per component), and a sample is the area-weighted centroid and mean
    normal of one pool. A finely tessellated mesh, or one of slivers, thus gives about as many
    samples as a coarse one of the same surface."""
    from scipy.spatial import cKDTree

    V = np.asarray(vertices, dtype=np.float64)
    tri = V[np.asarray(faces, dtype=np.int64)]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    tri_area = 0.5 * np.linalg.norm(cross, axis=1)
    keep = tri_area > 0
    tri, cross, tri_area = tri[keep], cross[keep], tri_area[keep]
    tri_n = cross / (2.0 * tri_area[:, None])
    edge = np.linalg.norm(tri - np.roll(tri, -1, axis=1), axis=2).max(axis=1)
    spacing = max(PATCH_SAMPLE_FRACTION * float(radius), 1e-9)
    # longest-edge bisection makes about 2 (edge / spacing)^2 pieces of a triangle
    while np.sum(np.maximum(1.0, 2.0 * (edge / spacing) ** 2)) > MAX_PATCH_SAMPLES:
        if spacing >= 1.0:
            break
        spacing *= 1.25
    small = edge <= spacing
    pieces = _bisect_pieces(tri[~small], spacing)
    p_cross = np.cross(pieces[:, 1] - pieces[:, 0], pieces[:, 2] - pieces[:, 0])
    p_area = 0.5 * np.linalg.norm(p_cross, axis=1)
    p_keep = p_area > 0
    centre = np.concatenate([tri[small].mean(axis=1), pieces[p_keep].mean(axis=1)])
    area = np.concatenate([tri_area[small], p_area[p_keep]])
    normal = np.concatenate([tri_n[small], p_cross[p_keep] / (2.0 * p_area[p_keep, None])])
    cell = np.floor((centre - centre.min(axis=0)) / (_POOL_FRACTION * spacing)).astype(np.int64)
    ncell = np.minimum(np.floor((normal + 1.0) / 0.25), 7).astype(np.int64)
    dims = cell.max(axis=0) + 1
    key = ((cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]) * 512
    key += ncell[:, 0] * 64 + ncell[:, 1] * 8 + ncell[:, 2]
    _, pool = np.unique(key, return_inverse=True)
    pool = pool.reshape(-1)
    n = int(pool.max()) + 1
    W = np.bincount(pool, weights=area, minlength=n)
    S = np.stack([np.bincount(pool, weights=area * centre[:, c], minlength=n) for c in range(3)], 1)
    N = np.stack([np.bincount(pool, weights=area * normal[:, c], minlength=n) for c in range(3)], 1)
    S /= W[:, None]
    N /= np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)
    return (
        S,
        W,
        N,
        cKDTree(S),
        _seat_cloud(
            np.concatenate([tri[small], pieces[p_keep]]), pool, S, W, N, _SEAT_CELL * radius,
            _seat_vertices(V, np.asarray(faces, dtype=np.int64)[keep], cross, ~small),
        ),
    )  # fmt: skip


def _seat_vertices(V: np.ndarray, F: np.ndarray, cross: np.ndarray, large: np.ndarray):
    """Mesh vertices for the seat points, with their area-weighted normals ``(e, 3)``: all of
    them up to :data:`_SEAT_VERTICES` (the peaks of a scan are its vertices; a pool keeps
    one), else the corners of the ``large`` triangles (those cut into pieces). ``F`` ``(m, 3)``
    and ``cross`` ``(m, 3)`` are the triangles of positive area and their edge cross
    products."""
    n = len(V)
    acc = np.stack(
        [sum(np.bincount(F[:, k], weights=cross[:, c], minlength=n) for k in range(3))
         for c in range(3)], axis=1,
    )  # fmt: skip
    used = np.unique(F if n <= _SEAT_VERTICES else F[large])
    return V[used], acc[used]


def _seat_cloud(
    pieces: np.ndarray,
    pool: np.ndarray,
    S: np.ndarray,
    W: np.ndarray,
    N: np.ndarray,
    cell: float,
    extra: tuple[np.ndarray, np.ndarray] | None = None,
) -> SeatCloud:
    """The :class:`~midlevel.seating.SeatCloud` of the surface pieces ``(q, 3, 3)`` pooled by
    :func:`_patch_samples` (``pool`` ``(q,)``; the pools' centroids ``S``, areas ``W`` and unit
    normals ``N``): the pools are pooled again in cubic cells of side ``cell`` (m) of their
    centroids; each cell gives its area-weighted mean normal, its area and its outermost piece
    corner along that normal. ``extra``: more points ``(e, 3)`` and their (not necessarily
    unit) normals, of no area (mesh vertices)."""
    from scipy.spatial import cKDTree

    corners = pieces.reshape(-1, 3)
    owner = np.repeat(pool, 3)
    # each pool's outermost corner along its normal, then each cell's outermost of those
    peak = corners[_first_max(np.einsum("ij,ij->i", corners, N[owner]), owner, len(S))]
    key = np.floor((S - S.min(axis=0)) / cell).astype(np.int64)
    dims = key.max(axis=0) + 1
    _, seat = np.unique(
        (key[:, 0] * dims[1] + key[:, 1]) * dims[2] + key[:, 2], return_inverse=True
    )
    seat = seat.reshape(-1)
    n = int(seat.max()) + 1
    A = np.bincount(seat, weights=W, minlength=n)
    M = np.stack([np.bincount(seat, weights=W * N[:, c], minlength=n) for c in range(3)], 1)
    M /= np.maximum(np.linalg.norm(M, axis=1, keepdims=True), 1e-300)
    points = peak[_first_max(np.einsum("ij,ij->i", peak, M[seat]), seat, n)]
    if extra is not None and len(extra[0]):
        en = extra[1] / np.maximum(np.linalg.norm(extra[1], axis=1, keepdims=True), 1e-300)
        points, M = np.concatenate([points, extra[0]]), np.concatenate([M, en])
        A = np.concatenate([A, np.zeros(len(en))])
    return SeatCloud(points, M, A, cell, cKDTree(points))


def _first_max(values: np.ndarray, owner: np.ndarray, n: int) -> np.ndarray:
    """``(n,)`` int: for each owner in ``range(n)`` (every one owning some of ``values``), the
    first index of its largest value."""
    top = np.full(n, -np.inf)
    np.maximum.at(top, owner, values)
    at = np.nonzero(values >= top[owner])[0]
    first = np.full(n, len(values), dtype=np.int64)
    np.minimum.at(first, owner[at], at)
    return first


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
            for t, h in hits:
                if t > t_min:
                    t_out[i], f_out[i] = t, bvh[1][h.face_id]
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


def _take(seats: Seats, mask: np.ndarray) -> Seats:
    """The rows ``mask`` of ``seats``."""
    return Seats(*(getattr(seats, f)[mask] for f in Seats.__dataclass_fields__))


def _refine_axes(
    P, axis, width, ang, seat_p, seat_q, cloud, radius: float, compliance: float, limit: float
):
    """The jaw lines ``P + t axis`` ``(k, 3)`` x2 with their seats (:func:`seat_pads`), widths
    ``(k,)`` and closure angles ``(k,)``, each turned about its centre to the mean of its two
    rest planes' normals, and seated again there; kept where both pads rest there and the
    grasp closes (angle <= ``limit`` rad) and did not, or closes with a smaller angle. Returns
    ``(P, axis, width, ang, seat_p, seat_q)``; ``P`` is a point of the line (the ``+axis``
    pad's contact)."""
    turned = seat_p.normal - seat_q.normal
    turned /= np.maximum(np.linalg.norm(turned, axis=1, keepdims=True), 1e-300)
    closes = _rests(seat_p, radius) & _rests(seat_q, radius) & (ang <= limit)
    moved = np.einsum("ij,ij->i", turned, axis) < math.cos(math.radians(0.25))
    moved &= (seat_p.count > 0) & (seat_q.count > 0)
    if not moved.any():
        return P, axis, width, ang, seat_p, seat_q
    idx = np.nonzero(moved)[0]
    t = turned[idx]
    centre = 0.5 * (seat_p.contact[idx] + seat_q.contact[idx])
    half = 0.5 * width[idx, None] * t
    depth = compliance + PATCH_DEPTH
    a = seat_pads(centre + half, t, cloud, radius, compliance, reach_in=depth, floor=None)
    b = seat_pads(centre - half, -t, cloud, radius, compliance, reach_in=depth, floor=None)
    ang2 = _closure_angles(a, b)
    rests = _rests(a, radius) & _rests(b, radius)
    better = rests & (ang2 <= limit) & (~closes[idx] | (ang2 < ang[idx]))
    if not better.any():
        return P, axis, width, ang, seat_p, seat_q
    rows = idx[better]
    P, axis, width, ang = P.copy(), axis.copy(), width.copy(), ang.copy()
    width[rows] = width[rows] + a.height[better] + b.height[better]
    axis[rows] = turned[rows]
    ang[rows] = ang2[better]
    seats = []
    for old, new in ((seat_p, a), (seat_q, b)):
        fields = {}
        for f in Seats.__dataclass_fields__:
            arr = getattr(old, f).copy()
            arr[rows] = getattr(new, f)[better]
            fields[f] = arr
        seats.append(Seats(**fields))
    P[rows] = seats[0].contact[rows]
    return P, axis, width, ang, seats[0], seats[1]


def _rests(seats: Seats, radius: float) -> np.ndarray:
    """``(k,)`` bool: the pads rest on an area of the surface (at least three resting points
    spreading :data:`~midlevel.seating.MIN_SPREAD_FRACTION` of the footprint ``radius`` m
    across, so that their rest plane is defined), not on an edge or a point."""
    return (seats.count >= 3) & (seats.spread >= MIN_SPREAD_FRACTION * radius)


def _closure_angles(a: Seats, b: Seats) -> np.ndarray:
    """``(k,)`` rad: the larger angle, over the two seated contacts, between the inward
    contact normal and the line towards the other contact (two-contact force closure holds
    when it is at most ``arctan(mu)``)."""
    line = b.contact - a.contact
    line /= np.maximum(np.linalg.norm(line, axis=1, keepdims=True), 1e-300)
    ang_a = np.arccos(np.clip(np.einsum("ij,ij->i", -a.normal, line), -1.0, 1.0))
    ang_b = np.arccos(np.clip(np.einsum("ij,ij->i", -b.normal, -line), -1.0, 1.0))
    return np.maximum(ang_a, ang_b)


def _rotations(rotvec: np.ndarray) -> np.ndarray:
    """``(n, 3, 3)`` rotation matrices of the rotation vectors ``(n, 3)`` (Rodrigues)."""
    angle = np.linalg.norm(rotvec, axis=1)
    k = rotvec / np.maximum(angle, 1e-300)[:, None]
    K = np.zeros((len(rotvec), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    K -= np.swapaxes(K, 1, 2)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def closure_probability(
    centres: np.ndarray,
    axes: np.ndarray,
    widths: np.ndarray,
    cloud: SeatCloud,
    radius: float,
    gripper: Gripper,
    params: GraspParams,
) -> np.ndarray:
    """``(p,)`` in ``[0, 1]``: the fraction of ``params.robust_samples`` seeded object poses,
    displaced about each grasp, in which its pads still seat and close in force closure.

    Each pose moves the object relative to the hand by a random rotation about the grasp
    centre (rotation vector Gaussian, RMS angle ``robust_rotation``) and a random translation
    across the jaw axis (Gaussian, RMS length ``robust_translation``; along the axis the jaws
    close until both pads touch, so that part moves nothing). In the object frame the jaw line
    moves instead; both pads are seated again on it (:func:`~midlevel.seating.seat_pads`) and
    the grasp still closes when both find points to rest on, the new width stays inside the
    stroke and the seated contacts are in two-contact force closure (``arctan(mu)``). Hand
    collision is not tested again (the planner keeps the fixed parts ``hand_clearance`` away).

    Args:
        centres: ``(p, 3)`` TCP positions in the object frame; axes: ``(p, 3)`` unit jaw axes
            (towards the ``+y`` pad); widths: ``(p,)`` jaw widths, metres.
    """
    k = int(params.robust_samples)
    p = len(centres)
    if k == 0 or p == 0:
        return np.ones(p)
    rng = np.random.default_rng([int(params.seed), 21])
    rotvec = rng.normal(0.0, params.robust_rotation / math.sqrt(3.0), (k * p, 3))
    shift = rng.normal(0.0, params.robust_translation / math.sqrt(2.0), (k * p, 2))
    y0 = np.tile(axes, (k, 1))
    e1, e2 = plane_axes(y0)
    y = np.einsum("nij,nj->ni", _rotations(rotvec), y0)
    c = np.tile(centres, (k, 1)) + shift[:, :1] * e1 + shift[:, 1:] * e2
    w0 = np.tile(widths, k)
    w_lo = max(params.min_width, gripper.min_width)
    phi = params.friction_angle
    half = 0.5 * w0[:, None] * y
    depth = params.pad_compliance + radius * math.tan(min(4.0 * params.robust_rotation, 1.0))
    comp = params.pad_compliance
    a = seat_pads(c + half, y, cloud, radius, comp, reach_in=depth, floor=None)
    b = seat_pads(c - half, -y, cloud, radius, comp, reach_in=depth, floor=None)
    width = w0 + a.height + b.height
    ok = _rests(a, radius) & _rests(b, radius) & (width >= w_lo)
    ok &= width + params.finger_clearance <= gripper.max_width + 1e-12
    ok &= _closure_angles(a, b) <= phi
    return ok.reshape(k, p).mean(axis=0)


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
    from scipy.spatial import cKDTree

    tri = np.asarray(surface.triangles, dtype=np.float64)
    centroid = tri.mean(axis=1)
    reach = float(np.max(np.linalg.norm(tri - centroid[:, None], axis=2))) + depth
    near = cKDTree(points).sparse_distance_matrix(cKDTree(centroid), reach, output_type="ndarray")
    i, j = near["i"].astype(np.int64), near["j"].astype(np.int64)
    close = _point_triangle_distances(points[i], tri[j]) <= depth + 1e-9
    out = np.zeros(len(points), dtype=bool)
    out[i[close]] = True
    return out


def _approach_frames(y: np.ndarray, n_rotations: int) -> np.ndarray:
    """Rotations ``(n, r, 3, 3)`` whose y column is ``y`` (n, 3) and whose z columns turn
    about it in ``r`` even steps, starting from the projection of ``-z`` (a top-down approach
    in the object frame), or of ``+x`` when ``y`` is within 8 degrees of vertical."""
    vertical = np.abs(y[:, 2]) > 0.99
    ref = np.where(vertical[:, None], np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0]))
    z0 = ref - np.sum(ref * y, axis=1, keepdims=True) * y
    z0 /= np.linalg.norm(z0, axis=1, keepdims=True)
    w0 = np.cross(y, z0)
    theta = 2.0 * np.pi * np.arange(n_rotations) / n_rotations
    z = np.cos(theta)[None, :, None] * z0[:, None] + np.sin(theta)[None, :, None] * w0[:, None]
    yy = np.broadcast_to(y[:, None], z.shape)
    x = np.cross(yy, z)
    return np.stack([x, yy, z], axis=-1)


def _dedup(
    centres: np.ndarray, R: np.ndarray, order: np.ndarray, pos_tol: float, ang_tol: float
) -> np.ndarray:
    """Greedy non-maximum suppression of near-duplicate grasps.

    Two candidates are duplicates when their centres are within ``pos_tol`` (m) and their
    orientations within the geodesic angle ``ang_tol`` (rad); the contact pairs to compare
    come from a k-d tree over centre and jaw axis, so that many grasps about one point (a
    sphere's) are not compared all with all.

    Args:
        centres: ``(p, 3)`` TCP positions of the contact pairs.
        R: ``(p, r, 3, 3)`` orientations of each pair's ``r`` rotations.
        order: ``(p * r,)`` flat candidate indices, best first.

    Returns:
        kept flat candidate indices ``(k,)``, in ``order``.
    """
    from scipy.sparse import coo_matrix
    from scipy.spatial import cKDTree

    p, r = R.shape[:2]
    total = p * r
    if total == 0:
        return order[:0]
    pairs = np.zeros((0, 2), dtype=np.int64)
    if pos_tol > 0:
        # a rotation by less than ang_tol turns the jaw axis y by less than ang_tol: pairs
        # within both bounds are close in (centre / pos_tol, y / chord) too (distance < sqrt 2)
        y = R[:, 0, :, 1]
        chord = max(2.0 * math.sin(min(ang_tol, math.pi) / 2.0), 1e-12)
        key = np.concatenate([centres / pos_tol, y / chord], axis=1)
        pairs = cKDTree(key).query_pairs(math.sqrt(2.0), output_type="ndarray").astype(np.int64)
        a, b = pairs[:, 0], pairs[:, 1]
        close = np.sum((centres[a] - centres[b]) ** 2, axis=1) <= pos_tol**2
        close &= np.sum((y[a] - y[b]) ** 2, axis=1) <= chord**2 * (1.0 + 1e-9)
        pairs = pairs[close]
    pairs = np.concatenate([pairs, np.repeat(np.arange(p)[:, None], 2, axis=1)])  # self pairs
    # rotation angle of every (rotation of i, rotation of j) combination
    cos_thr = 1.0 + 2.0 * math.cos(ang_tol)
    rows, cols = [], []
    chunk = max(1, (1 << 20) // (r * r))
    for lo in range(0, len(pairs), chunk):
        pi, pj = pairs[lo : lo + chunk, 0], pairs[lo : lo + chunk, 1]
        tr = np.einsum("aikl,ajkl->aij", R[pi], R[pj])  # trace(Ri^T Rj)
        hit = tr >= cos_thr - 1e-12
        a, ki, kj = np.nonzero(hit)
        ci, cj = pi[a] * r + ki, pj[a] * r + kj
        keep = ci != cj
        rows.append(ci[keep])
        cols.append(cj[keep])
    rows_a = np.concatenate(rows)
    cols_a = np.concatenate(cols)
    adj = coo_matrix(
        (np.ones(2 * len(rows_a), dtype=bool), (np.r_[rows_a, cols_a], np.r_[cols_a, rows_a])),
        shape=(total, total),
    ).tocsr()
    # a candidate with no duplicate is kept; the greedy pass runs over the others only
    has_dup = np.diff(adj.indptr) > 0
    keep = ~has_dup
    suppressed = bytearray(total)
    indptr, indices = adj.indptr.tolist(), adj.indices
    for c in order[has_dup[order]].tolist():
        if suppressed[c]:
            continue
        keep[c] = True
        for d in indices[indptr[c] : indptr[c + 1]].tolist():
            suppressed[d] = 1
    return order[keep[order]]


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
        from scipy.spatial import ConvexHull, QhullError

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


_SCREEN_CACHE: dict[str, tuple[np.ndarray, float]] = {}  # mesh digest -> screening points


def _screening_points(
    vertices: np.ndarray, faces: np.ndarray, n_poses: int
) -> tuple[np.ndarray, float]:
    """Points ``(s, 3)`` and a margin (metres) whose bounding box in any frame, widened by the
    margin, holds the bounding box of the closed mesh ``(vertices, faces)`` in that frame.

    Below :data:`BVH_MIN_PAIRS` poses x vertices (or when manifold3d refuses the mesh) these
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


def _hand_collides(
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
    by the margin, holds the object's (see :func:`_screening_points`); the screening then uses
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
    import fcl

    from lowlevel.collision import mesh_geometry

    n = len(widths)
    out = np.zeros(n, dtype=bool)
    if n == 0:
        return out
    parts = tuple(gripper.parts if parts is None else parts)
    k = len(parts)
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
    base = np.stack([p.T_tcp_part_closed for p in parts])  # (k, 4, 4)
    for i, part in enumerate(parts):
        T = part.T_tcp_part_closed
        v = part.vertices @ T[:3, :3].T + T[:3, 3]
        part_lo[i], part_hi[i] = v.min(axis=0), v.max(axis=0)
    shift_y = np.zeros((n, k, 3))
    shift_y[..., 1] = (widths[:, None] / 2.0) * signs
    lo = part_lo + shift_y
    hi = part_hi + shift_y
    overlap = np.all((lo <= obj_hi[:, None]) & (hi >= obj_lo[:, None]), axis=-1)  # (n, k)

    todo = np.nonzero(overlap.any(axis=1))[0]
    poses = np.broadcast_to(base, (len(todo), k, 4, 4)).copy()
    poses[..., 1, 3] += (widths[todo, None] / 2.0) * signs
    T_parts = T_object_tcp[todo, None] @ poses  # (t, k, 4, 4)
    # the object's BVH only when some pose needs it (building it costs ~4 us per triangle)
    obj = fcl.CollisionObject(mesh_geometry(obj_vertices, obj_faces)) if len(todo) else None
    request = fcl.CollisionRequest()
    probes = [
        fcl.CollisionObject(
            fcl.Box(*p.extents) if p.is_box else mesh_geometry(p.vertices, p.faces),
            fcl.Transform(),
        )
        for p in parts
    ]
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
    # containment: parts wholly inside the object (no surface crossing for fcl to see)
    free = todo[~out[todo]]
    if len(free):
        rows = np.searchsorted(todo, free)
        centres = np.array([p.vertices.mean(axis=0) for p in parts])  # (k, 3) part frames
        cand = overlap[free]  # (f, k): only parts whose box overlaps the object's
        T = T_parts[rows]  # (f, k, 4, 4)
        pts = np.einsum("fkij,kj->fki", T[..., :3, :3], centres) + T[..., :3, 3]
        fi, kj = np.nonzero(cand)
        if len(fi):
            inside = points_inside(pts[fi, kj], obj_vertices, obj_faces)
            out[free[fi[inside]]] = True
    _log.debug("hand collision: %d poses, %d screened free, %d fcl calls", n, n - len(todo), calls)
    return out


def plan_grasps(obj: ObjectModel, gripper: Gripper, params: GraspParams | None = None) -> GraspSet:
    """Force-closure, collision-free parallel-jaw grasps of ``obj`` (paper IV-A).

    Steps, all batched over arrays:

    1. draw ``ceil(area / sample_spacing**2)`` (at most ``max_samples``) surface points with the
       seeded generator, area-weighted;
    2. take the patch normal ``n_p`` of each point (:func:`patch_normals`, over the disc of
       ``patch_radius`` the pad covers) and cast a ray along ``-n_p`` and one along the inward
       normal of the point's triangle (when it differs); the first exit ``q`` is the opposite
       side;
    3. seat both pads on the jaw line through ``p`` and ``q`` (:mod:`midlevel.seating`): each
       pad plane comes to rest at the point standing out furthest under its footprint (the
       disc of ``patch_radius``), on the resting points within ``pad_compliance`` of it; the
       contact normal is the rest plane's normal. Once more with the axis turned to the mean
       of the two rest planes' normals, kept where that closes better. Keep lines whose pads
       both rest on an area (at least three resting points spreading a tenth of the footprint
       radius across, not an edge or a point) in two-contact force closure (the jaw axis
       inside the friction cone of both rest planes, ``<= arctan(mu)``), with
       ``max(min_width, gripper.min_width) <= width <= max_width - finger_clearance``, the
       width being the distance between the two pad planes; for an object planned on the
       convex hull of an open mesh (:attr:`ObjectModel.surface`), only pairs whose ray hits
       both lie within ``pad_compliance`` of the mesh itself;
    4. put the TCP midway between the pad planes on the jaw line, the jaw axis ``y`` towards
       the pad at ``p`` (the contacts sit at the centre of the pads, ``y = ±width/2``), and
       turn the approach ``z`` about ``y`` in ``n_rotations`` even steps;
    5. drop near-duplicates (greedy, best nominal quality first; ``dedup_position_tol`` and
       ``dedup_angle_tol``), then drop grasps whose hand, closed at ``width``, breaks the pad
       contact model (:mod:`midlevel.gripper`): any of
       :meth:`~midlevel.gripper.Gripper.strict_parts` (``pad_compliance``, the fixed parts
       grown by ``hand_clearance``) touching the object (fcl, and a containment test);
    6. the robustness of each kept contact pair: the probability that it still closes under
       ``robust_samples`` seeded object poses (:func:`closure_probability`), evaluated once
       per cell of ``dedup_position_tol`` of the grasp centres and an eighth per component of
       the jaw directions (the pairs of a cell, near-duplicate lines, share it); grasps below
       ``min_robustness`` are dropped.

    Quality (in ``[0, 1]``), the robust quality: ``robustness * nominal``, with
    ``nominal = ((1 - com_weight) * margin + com_weight * centring) *
    (1 - seat_weight * (1 - seat))`` where ``margin = 1 - max_tilt / arctan(mu)`` is the
    friction-cone margin of the worse rest plane, ``centring = 1 - min(1, d / r)`` with ``d``
    the distance from the centre of mass to the grasp axis (the lever arm of gravity about
    it) and ``r`` half the bounding-box diagonal, and ``seat = min(1, spread / (patch_radius /
    2))`` for the worse pad (1 for a pad resting on a whole flat disc).

    Grasps are sorted by quality (descending), then lexicographically by ``T_object_tcp``; the
    result is deterministic for a given ``params.seed``. An object with no valid grasp gives
    an empty :class:`GraspSet`.
    """
    params = GraspParams() if params is None else params
    t_start = time.perf_counter()
    V = np.asarray(obj.vertices, dtype=np.float64)
    F = np.asarray(obj.faces, dtype=np.int64)
    tri = V[F]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    area = float(0.5 * np.linalg.norm(cross, axis=1).sum())
    face_normals = cross / np.maximum(np.linalg.norm(cross, axis=1, keepdims=True), 1e-300)
    count = int(min(params.max_samples, max(1, math.ceil(area / params.sample_spacing**2))))

    # 1-2: samples, patch normals and opposite sides
    P, fp = sample_surface(V, F, count, params.seed)
    radius = params.patch_radius_for(gripper)
    samples = _patch_samples(V, F, radius)
    Np = patch_normals(P, face_normals[fp], V, F, radius, samples=samples)
    # two jaw axes per sample: the triangle's normal (pads flush with a large facet) and the
    # patch normal (pads on the mean plane of a rough patch); one axis when they are within 1 deg
    other = np.sum(Np * face_normals[fp], axis=1) < _SECOND_AXIS_COS
    P = np.concatenate([P, P[other]])
    axis = np.concatenate([face_normals[fp], Np[other]])
    Np = np.concatenate([Np, Np[other]])
    w_lo = max(params.min_width, gripper.min_width)
    t_hit, fq = first_ray_hits(
        P, -axis, tri, t_min=min(1e-6, 0.5 * w_lo) if w_lo > 0 else 1e-9, mesh=(V, F)
    )
    # 3: seat both pads on the jaw line, then stroke and force closure between the seats
    hit = fq >= 0
    hit[hit] = (t_hit[hit] >= w_lo) & (
        t_hit[hit] + params.finger_clearance <= gripper.max_width + 1e-12
    )
    P, axis, width0 = P[hit], axis[hit], t_hit[hit]
    Q = P - width0[:, None] * axis
    cloud = samples[4]
    c = params.pad_compliance
    seat_p = seat_pads(P, axis, cloud, radius, c)
    seat_q = seat_pads(Q, -axis, cloud, radius, c)
    width = width0 + seat_p.height + seat_q.height
    ang = _closure_angles(seat_p, seat_q)
    # one refinement: the jaw axis turned to the mean of the two rest planes' normals, the
    # pads seated again on that line
    P, axis, width, ang, seat_p, seat_q = _refine_axes(
        P, axis, width, ang, seat_p, seat_q, cloud, radius, c, params.friction_angle
    )
    ok = (ang <= params.friction_angle) & _rests(seat_p, radius) & _rests(seat_q, radius)
    ok &= (width >= w_lo) & (width + params.finger_clearance <= gripper.max_width + 1e-12)
    if obj.surface is not None:  # a hull substitute: the pads must seat on the surface itself
        contacts = np.concatenate([seat_p.contact, seat_q.contact])
        on = _on_surface(contacts, obj.surface, params.pad_compliance)
        ok &= on[: len(ok)] & on[len(ok) :]
    axis, width, ang = axis[ok], width[ok], ang[ok]
    seat = [_take(seat_p, ok), _take(seat_q, ok)]
    n_pairs = len(width)

    # 4: frames (the TCP midway between the pad planes on the jaw line) and quality
    y = axis
    centre = 0.5 * (seat[0].contact + seat[1].contact)
    R = _approach_frames(y, params.n_rotations)  # (p, r, 3, 3)
    margin = 1.0 - ang / params.friction_angle
    rel = obj.center_of_mass - centre
    lever = np.linalg.norm(rel - np.sum(rel * y, axis=1, keepdims=True) * y, axis=1)
    size = 0.5 * float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    centring = 1.0 - np.minimum(1.0, lever / size)
    seated = np.minimum(1.0, np.minimum(seat[0].spread, seat[1].spread) / (0.5 * radius))
    nominal = (1 - params.com_weight) * margin + params.com_weight * centring
    nominal = np.clip(nominal * (1.0 - params.seat_weight * (1.0 - seated)), 0.0, 1.0)

    # 5: dedup (best first) then collision
    r = params.n_rotations
    q_flat = np.repeat(nominal, r)
    order = np.lexsort((np.arange(n_pairs * r), -q_flat))
    kept = _dedup(centre, R, order, params.dedup_position_tol, params.dedup_angle_tol)
    pair = kept // r
    T = np.zeros((len(kept), 4, 4))
    T[:, :3, :3] = R.reshape(-1, 3, 3)[kept]
    T[:, :3, 3] = centre[pair]
    T[:, 3, 3] = 1.0
    strict = gripper.strict_parts(params.pad_compliance, params.hand_clearance)
    screen = _screening_points(V, F, len(T))
    chunk = int(min(4096, max(1, (1 << 21) // len(screen[0]))))  # ~2**21 points per chunk
    collides = _hand_collides(T, width[pair], V, F, gripper, chunk, parts=strict, screen=screen)
    sel = np.nonzero(~collides)[0]
    pair, T = pair[sel], T[sel]

    # 6: robustness of the contact pairs kept, and the robust quality
    robust = np.ones(n_pairs)
    used = np.unique(pair)
    if len(used):
        # once per cell of the grasp centres (dedup_position_tol, or 3 mm) and jaw directions
        # (an eighth per component): the pairs of a cell share the first one's robustness
        cell = params.dedup_position_tol if params.dedup_position_tol > 0 else 0.003
        key = np.concatenate([np.floor(centre[used] / cell), np.round(8.0 * y[used])], axis=1)
        _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
        reps = used[first]
        robust[used] = closure_probability(
            centre[reps], y[reps], width[reps], cloud, radius, gripper, params
        )[inverse.reshape(-1)]
    quality = nominal * robust
    sel = robust[pair] >= params.min_robustness
    pair, T = pair[sel], T[sel]

    # deterministic order: quality descending, then the pose entries row by row
    flat = T[:, :3, :].reshape(len(T), 12)
    final = np.lexsort((*flat.T[::-1], -quality[pair]))
    pair, T = pair[final], T[final]
    out = GraspSet(
        T_object_tcp=T,
        widths=width[pair],
        contacts=np.stack([seat[0].contact[pair], seat[1].contact[pair]], axis=1),
        normals=np.stack([seat[0].normal[pair], seat[1].normal[pair]], axis=1),
        quality=quality[pair],
        gripper=gripper.name,
        mu=params.mu,
        seat_count=np.stack([seat[0].count[pair], seat[1].count[pair]], axis=1),
        seat_spread=np.stack([seat[0].spread[pair], seat[1].spread[pair]], axis=1),
        seat_tilt=np.stack([seat[0].tilt[pair], seat[1].tilt[pair]], axis=1),
        robustness=robust[pair],
    )
    _log.debug(
        "plan_grasps %s/%s: %d samples, %d hits, %d force-closure pairs, %d candidates, "
        "%d after dedup, %d collision-free, %.3f s",
        obj.name, gripper.name, count, int(hit.sum()), n_pairs, n_pairs * r, len(kept),
        len(out), time.perf_counter() - t_start,
    )  # fmt: skip
    return out
