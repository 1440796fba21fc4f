"""Pads that seat: where a finite finger pad comes to rest when it closes on a surface.

A finger pad is a patch, not a point. Closing along the jaw axis on a rough, scanned or
coarsely faceted surface, it first touches the points that stand out furthest towards it and
sinks into them by up to its compliance (:data:`~midlevel.gripper.PAD_COMPLIANCE`):

* the *footprint* of a pad is the disc of radius ``r`` (inscribed in the pad rectangle) about
  the jaw axis, perpendicular to it;
* the *height* of a surface point under the footprint is how far it stands out towards the pad
  (along the pad's outward direction ``u``); the pad plane comes to rest at the largest height;
* the *resting points* are the surface points under the footprint within the compliance ``c``
  of the pad plane: the points the pad touches once it has sunk in (the local convex hull of
  the surface in the footprint, as the compliant pad takes it);
* the *rest plane* is the least-squares plane of the resting points, heights over the
  footprint; its outward normal is the contact normal (when the resting points span less than
  :data:`MIN_SPREAD_FRACTION` of ``r`` across, a line or a point, the mean surface normal of
  the footprint instead) and the angle between it and ``u`` its *tilt*;
* the contact is where the jaw axis meets the pad plane (the centre of pressure of a pad
  pressed along the axis; the rest plane passes within the compliance of it);
* the *spread* is the square root of the smaller principal variance of the resting points
  across the footprint (metres): ``r / 2`` for a pad resting on a whole flat disc, ``0`` on a
  ridge or a single point.

The surface is represented by the *seat points* of the patch quadrature
(:func:`midlevel.contact_patches._patch_samples`): for every pool of surface pieces, its outermost
corner along the pool's normal (the peaks of a scan are its vertices), with the pool's mean
normal and area. :func:`seat_pads` is batched over pads: one k-d tree query, then array
reductions over the (pad, point) pairs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

__all__ = [
    "SEAT_REACH",
    "MIN_SPREAD_FRACTION",
    "SeatCloud",
    "Seats",
    "seat_pads",
    "plane_axes",
]

#: m, how far out of the first contact (towards the pad) the pad finds points to rest on: the
#: surface standing out further under the footprint (a step, a wall) is left to the hand
#: collision test, which then rejects the grasp.
SEAT_REACH = 4e-3
#: The rest plane is fitted when the resting points spread at least this fraction of the
#: footprint radius across (``sqrt`` of the smaller principal variance); below it they lie on
#: a line or at a point and the mean surface normal under the pad is the contact normal.
MIN_SPREAD_FRACTION = 0.1
#: Seat points whose pool normal turns more than this from the pad's outward direction (the
#: back of a thin wall reaching into the footprint) are not under the pad.
_FACING_COS = math.cos(math.radians(100.0))
#: Pool normals within this angle of ``u`` make the mean surface normal of the fallback.
_PATCH_COS = math.cos(math.radians(55.0))


@dataclass(frozen=True, eq=False)
class SeatCloud:
    """The surface as the seating sees it (see the module docstring).

    Attributes:
        points: ``(s, 3)`` float, the outermost corner of each pool (metres).
        normals: ``(s, 3)`` float, unit mean normals of the pools.
        areas: ``(s,)`` float, m², the area of each pool.
        spacing: m, the size of the pieces (a seat point lies within about this of its pool).
        tree: ``scipy.spatial.cKDTree`` of ``points``.
    """

    points: np.ndarray
    normals: np.ndarray
    areas: np.ndarray
    spacing: float
    tree: object


@dataclass(frozen=True, eq=False)
class Seats:
    """Where ``k`` pads come to rest (see the module docstring); all arrays have ``k`` rows.

    Attributes:
        height: ``(k,)`` m, the pad plane's distance from the query origin along ``u``.
        normal: ``(k, 3)`` outward unit contact normals (rest plane, or the fallback).
        contact: ``(k, 3)`` where the jaw axis meets the pad plane.
        count: ``(k,)`` int, resting points (``0``: nothing under the pad).
        spread: ``(k,)`` m.
        tilt: ``(k,)`` rad, angle between ``normal`` and ``u``.
        centroid: ``(k, 3)`` the centroid of the resting points, on the pad plane.
    """

    height: np.ndarray
    normal: np.ndarray
    contact: np.ndarray
    count: np.ndarray
    spread: np.ndarray
    tilt: np.ndarray
    centroid: np.ndarray


def plane_axes(u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal axes ``(k, 3)`` x2 perpendicular to the unit vectors ``u`` ``(k, 3)``."""
    ref = np.where(np.abs(u[:, :1]) < 0.9, np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    e1 = np.cross(u, ref)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(u, e1)


def _sums(owner: np.ndarray, k: int, *values: np.ndarray) -> list[np.ndarray]:
    return [np.bincount(owner, weights=v, minlength=k) for v in values]


def seat_pads(
    origins: np.ndarray,
    outward: np.ndarray,
    cloud: SeatCloud,
    radius: float,
    compliance: float,
    reach_out: float = SEAT_REACH,
    reach_in: float | None = None,
    floor: float | None = 0.0,
) -> Seats:
    """Seat ``k`` pads on the surface of ``cloud``.

    Args:
        origins: ``(k, 3)`` float, a point of each pad's jaw line near the surface (the first
            contact), metres.
        outward: ``(k, 3)`` float, unit directions from the object towards each pad (the
            pad closes along ``-outward``).
        cloud: the seat points (:class:`SeatCloud`).
        radius: m, the footprint radius.
        compliance: m, how deep the pad sinks into what stands out.
        reach_out: m, points standing further out of ``origins`` are not seen.
        reach_in: m, points further in are not seen (default ``compliance``).
        floor: m, the lowest height of the pad plane: ``0`` when ``origins`` are surface
            points themselves (the first contacts); ``None`` when they need not be (the pad
            plane is then at the outermost seat point, and a pad with none rests nowhere).

    Returns:
        :class:`Seats`; a pad with no seat point in its footprint has ``count == 0`` and rests
        at height ``floor`` (or 0) on the origin, its normal ``outward``.
    """
    O = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
    u = np.asarray(outward, dtype=np.float64).reshape(-1, 3)
    k = len(O)
    reach_in = compliance if reach_in is None else reach_in
    empty = Seats(
        np.zeros(k), u.copy(), O.copy(), np.zeros(k, dtype=np.int64), np.zeros(k), np.zeros(k),
        O.copy(),
    )  # fmt: skip
    if k == 0 or len(cloud.points) == 0:
        return empty
    reach = math.hypot(radius, max(reach_out, reach_in))
    pairs = cKDTree(O).sparse_distance_matrix(cloud.tree, reach, output_type="ndarray")
    i = pairs["i"].astype(np.int64)
    j = pairs["j"].astype(np.int64)
    # heights along u, and the squared distance across it from the sphere query's distance
    h = np.einsum("ij,ij->i", cloud.points[j], u[i]) - np.einsum("ij,ij->i", O, u)[i]
    under = (pairs["v"] ** 2 - h * h <= radius * radius) & (h >= -reach_in) & (h <= reach_out)
    i, j, h = i[under], j[under], h[under]
    facing = np.einsum("ij,ij->i", cloud.normals[j], u[i])
    under = facing >= _FACING_COS
    i, j, h, facing = i[under], j[under], h[under], facing[under]
    # the pad plane: the outermost point under the footprint (at least ``floor``)
    top = np.full(k, -np.inf if floor is None else float(floor))
    np.maximum.at(top, i, h)
    top[~np.isfinite(top)] = 0.0  # nothing under the pad: count stays 0
    rest = h >= top[i] - compliance
    ir, jr, hr = i[rest], j[rest], h[rest]
    e1, e2 = plane_axes(u)
    lr = cloud.points[jr] - O[ir]
    x = np.einsum("ij,ij->i", lr, e1[ir])
    z = np.einsum("ij,ij->i", lr, e2[ir])
    n, sx, sz, sh, sxx, sxz, szz, sxh, szh = _sums(
        ir, k, np.ones(len(ir)), x, z, hr, x * x, x * z, z * z, x * hr, z * hr
    )
    count = n.astype(np.int64)
    m = np.maximum(n, 1.0)
    mx, mz, mh = sx / m, sz / m, sh / m
    cxx, cxz, czz = sxx / m - mx * mx, sxz / m - mx * mz, szz / m - mz * mz
    cxh, czh = sxh / m - mx * mh, szh / m - mz * mh
    # smaller principal variance of the resting points across the footprint
    half_tr = 0.5 * (cxx + czz)
    disc = np.sqrt(np.maximum(half_tr**2 - (cxx * czz - cxz**2), 0.0))
    spread = np.sqrt(np.maximum(half_tr - disc, 0.0))
    fitted = (count >= 3) & (spread >= MIN_SPREAD_FRACTION * radius)
    det = np.where(fitted, cxx * czz - cxz**2, 1.0)
    a = np.where(fitted, (czz * cxh - cxz * czh) / det, 0.0)
    b = np.where(fitted, (cxx * czh - cxz * cxh) / det, 0.0)
    normal = u - a[:, None] * e1 - b[:, None] * e2
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    # otherwise: the area-weighted mean normal of the pools under the footprint
    near = (facing >= _PATCH_COS) & ~fitted[i]
    if near.any():
        w = cloud.areas[j[near]]
        acc = np.stack(
            _sums(i[near], k, *(w * cloud.normals[j[near], c] for c in range(3))), axis=1
        )
        norm = np.linalg.norm(acc, axis=1, keepdims=True)
        mean_normal = np.where(norm > 1e-12, acc / np.maximum(norm, 1e-300), u)
        normal = np.where(fitted[:, None], normal, mean_normal)
    else:
        normal = np.where(fitted[:, None], normal, u)
    tilt = np.arccos(np.clip(np.einsum("ij,ij->i", normal, u), -1.0, 1.0))
    # the contact: where the jaw axis meets the pad plane
    contact = O + top[:, None] * u
    centroid = contact + mx[:, None] * e1 + mz[:, None] * e2
    return Seats(top, normal, contact, count, spread, tilt, centroid)
