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
seeded object pose noise (:func:`~midlevel.force_closure.closure_probability`), which weights its quality.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from midlevel.contact_patches import _patch_samples, patch_normals, sample_surface
from midlevel.force_closure import (
    _closure_angles,
    _refine_axes,
    _rests,
    _take,
    closure_probability,
)
from midlevel.grasp_ranking import approach_frames, dedup_grasps, nominal_quality
from midlevel.gripper import HAND_CLEARANCE, PAD_COMPLIANCE
from midlevel.hand_collision import hand_collides, screening_points
from midlevel.mesh_queries import _on_surface, first_ray_hits
from midlevel.seating import SeatCloud, Seats, seat_pads

if TYPE_CHECKING:
    from midlevel.gripper import Gripper
    from midlevel.objects import ObjectModel

_log = logging.getLogger(__name__)

__all__ = [
    "Grasp",
    "GraspSet",
    "GRASP_ARRAYS",
    "GraspParams",
    "plan_grasps",
]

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

    def subset(self, indices: np.ndarray | Sequence[int]) -> GraspSet:
        idx = np.asarray(indices, dtype=np.int64)
        arrays = {name: getattr(self, name)[idx] for name in GRASP_ARRAYS}
        return GraspSet(**arrays, gripper=self.gripper, mu=self.mu)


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
            probability that it still closes, :func:`~midlevel.force_closure.closure_probability`); ``0`` skips it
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


def plan_grasps(obj: ObjectModel, gripper: Gripper, params: GraspParams | None = None) -> GraspSet:
    """Force-closure, collision-free parallel-jaw grasps of ``obj`` (paper IV-A).

    Steps, all batched over arrays:

    1. draw ``ceil(area / sample_spacing**2)`` (at most ``max_samples``) surface points with the
       seeded generator, area-weighted;
    2. take the patch normal ``n_p`` of each point (:func:`~midlevel.contact_patches.patch_normals`, over the disc of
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
       ``robust_samples`` seeded object poses (:func:`~midlevel.force_closure.closure_probability`), evaluated once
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
    radius = params.patch_radius_for(gripper)
    samples = _patch_samples(V, F, radius)
    cloud = samples[4]

    # 1-2: samples, patch normals and opposite sides
    P, axis, width0, n_hits = _jaw_lines(
        V, F, face_normals, count, samples, radius, gripper, params
    )
    # 3: seat both pads on the jaw line, then stroke and force closure between the seats
    axis, width, ang, seat = _closing_pairs(obj, P, axis, width0, cloud, radius, gripper, params)
    n_pairs = len(width)

    # 4: frames (the TCP midway between the pad planes on the jaw line) and quality
    y = axis
    centre = 0.5 * (seat[0].contact + seat[1].contact)
    R = approach_frames(y, params.n_rotations)  # (p, r, 3, 3)
    nominal = nominal_quality(
        ang, centre, y, seat[0].spread, seat[1].spread, obj.center_of_mass, V, radius, params
    )

    # 5: dedup (best first) then collision
    r = params.n_rotations
    pair, T, n_kept = _free_candidates(centre, R, nominal, width, V, F, gripper, params)

    # 6: robustness of the contact pairs kept, and the robust quality
    robust = _pair_robustness(pair, centre, y, width, cloud, radius, gripper, params)
    quality = nominal * robust
    sel = robust[pair] >= params.min_robustness
    pair, T = pair[sel], T[sel]

    out = _sorted_grasp_set(pair, T, width, seat, quality, robust, gripper, params)
    _log.debug(
        "plan_grasps %s/%s: %d samples, %d hits, %d force-closure pairs, %d candidates, "
        "%d after dedup, %d collision-free, %.3f s",
        obj.name, gripper.name, count, n_hits, n_pairs, n_pairs * r, n_kept,
        len(out), time.perf_counter() - t_start,
    )  # fmt: skip
    return out


def _jaw_lines(
    V: np.ndarray,
    F: np.ndarray,
    face_normals: np.ndarray,
    count: int,
    samples: tuple,
    radius: float,
    gripper: Gripper,
    params: GraspParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Steps 1-2 of :func:`plan_grasps`: ``count`` surface samples of the mesh ``(V, F)``
    (unit ``face_normals``; ``samples`` from :func:`~midlevel.contact_patches._patch_samples` with ``radius``), two jaw
    axes per sample (its triangle's normal and its patch normal, one when they are within 1
    degree), and a ray along ``-axis`` from each to the opposite side. Returns the samples
    ``P`` ``(k, 3)``, axes ``(k, 3)`` and ray lengths ``(k,)`` of the rays that hit within the
    stroke, and the number of those hits."""
    P, fp = sample_surface(V, F, count, params.seed)
    Np = patch_normals(P, face_normals[fp], V, F, radius, samples=samples)
    # two jaw axes per sample: the triangle's normal (pads flush with a large facet) and the
    # patch normal (pads on the mean plane of a rough patch); one axis when they are within 1 deg
    other = np.sum(Np * face_normals[fp], axis=1) < _SECOND_AXIS_COS
    P = np.concatenate([P, P[other]])
    axis = np.concatenate([face_normals[fp], Np[other]])
    w_lo = max(params.min_width, gripper.min_width)
    t_hit, fq = first_ray_hits(
        P, -axis, V[F], t_min=min(1e-6, 0.5 * w_lo) if w_lo > 0 else 1e-9, mesh=(V, F)
    )
    hit = fq >= 0
    hit[hit] = (t_hit[hit] >= w_lo) & (
        t_hit[hit] + params.finger_clearance <= gripper.max_width + 1e-12
    )
    return P[hit], axis[hit], t_hit[hit], int(hit.sum())


def _closing_pairs(
    obj: ObjectModel,
    P: np.ndarray,
    axis: np.ndarray,
    width0: np.ndarray,
    cloud: SeatCloud,
    radius: float,
    gripper: Gripper,
    params: GraspParams,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Seats]]:
    """Step 3 of :func:`plan_grasps`: both pads seated on each jaw line ``P - t axis``
    (``0 <= t <= width0``), refined once (:func:`~midlevel.force_closure._refine_axes`), kept
    where they close in force closure within the stroke (and, for a hull substitute, seat on
    the object's own surface). Returns the kept lines' axes ``(p, 3)``, widths ``(p,)``,
    closure angles ``(p,)`` and the two pads' :class:`~midlevel.seating.Seats`."""
    Q = P - width0[:, None] * axis
    c = params.pad_compliance
    w_lo = max(params.min_width, gripper.min_width)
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
    return axis[ok], width[ok], ang[ok], [_take(seat_p, ok), _take(seat_q, ok)]


def _free_candidates(
    centre: np.ndarray,
    R: np.ndarray,
    nominal: np.ndarray,
    width: np.ndarray,
    V: np.ndarray,
    F: np.ndarray,
    gripper: Gripper,
    params: GraspParams,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Step 5 of :func:`plan_grasps`: the candidates (each contact pair's ``centre`` ``(p, 3)``
    with its hand orientations ``R`` ``(p, r, 3, 3)``) without near-duplicates (best
    ``nominal`` quality first) and without those whose hand, closed at ``width``, touches the
    object ``(V, F)``. Returns each kept candidate's contact pair ``(k,)``, its TCP pose
    ``(k, 4, 4)`` and the number of candidates left after de-duplication."""
    n_pairs, r = len(centre), params.n_rotations
    q_flat = np.repeat(nominal, r)
    order = np.lexsort((np.arange(n_pairs * r), -q_flat))
    kept = dedup_grasps(centre, R, order, params.dedup_position_tol, params.dedup_angle_tol)
    pair = kept // r
    T = np.zeros((len(kept), 4, 4))
    T[:, :3, :3] = R.reshape(-1, 3, 3)[kept]
    T[:, :3, 3] = centre[pair]
    T[:, 3, 3] = 1.0
    strict = gripper.strict_parts(params.pad_compliance, params.hand_clearance)
    screen = screening_points(V, F, len(T))
    chunk = int(min(4096, max(1, (1 << 21) // len(screen[0]))))  # ~2**21 points per chunk
    collides = hand_collides(T, width[pair], V, F, gripper, chunk, parts=strict, screen=screen)
    sel = np.nonzero(~collides)[0]
    return pair[sel], T[sel], len(kept)


def _pair_robustness(
    pair: np.ndarray,
    centre: np.ndarray,
    y: np.ndarray,
    width: np.ndarray,
    cloud: SeatCloud,
    radius: float,
    gripper: Gripper,
    params: GraspParams,
) -> np.ndarray:
    """Step 6 of :func:`plan_grasps`: the robustness ``(p,)`` of every contact pair (1 for
    those no kept candidate ``pair`` uses): :func:`~midlevel.force_closure.closure_probability`
    once per cell of the grasp centres and jaw directions ``y``."""
    robust = np.ones(len(centre))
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
    return robust


def _sorted_grasp_set(
    pair: np.ndarray,
    T: np.ndarray,
    width: np.ndarray,
    seat: list[Seats],
    quality: np.ndarray,
    robust: np.ndarray,
    gripper: Gripper,
    params: GraspParams,
) -> GraspSet:
    """The :class:`GraspSet` of the kept candidates (contact pairs ``pair`` ``(k,)``, poses
    ``T`` ``(k, 4, 4)``), in the planner's deterministic order: quality descending, then the
    pose entries row by row."""
    flat = T[:, :3, :].reshape(len(T), 12)
    final = np.lexsort((*flat.T[::-1], -quality[pair]))
    pair, T = pair[final], T[final]
    return GraspSet(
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
