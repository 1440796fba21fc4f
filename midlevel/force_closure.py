"""Force closure of seated pad pairs: the closure test, the axis refinement and robustness.

Two seated contacts (:class:`~midlevel.seating.Seats`) close in two-contact force closure when
the line between them lies inside the friction cone of both rest planes
(:func:`_closure_angles`), and the pads rest on an area (:func:`_rests`).
:func:`_refine_axes` turns a jaw line to the mean of its rest planes' normals;
:func:`closure_probability` is the probability that a grasp still closes under object pose
noise (its robustness).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from midlevel.contact_patches import PATCH_DEPTH
from midlevel.seating import MIN_SPREAD_FRACTION, SeatCloud, Seats, plane_axes, seat_pads

if TYPE_CHECKING:
    from midlevel.grasps import GraspParams
    from midlevel.gripper import Gripper

__all__ = ["closure_probability"]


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
