"""Grasp frames, quality and de-duplication for the grasp planner (:mod:`midlevel.grasps`).

:func:`approach_frames` turns each jaw axis into the hand orientations about it;
:func:`nominal_quality` scores the contact pairs; :func:`dedup_grasps` keeps the best of
near-duplicate grasps.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from scipy.sparse import coo_matrix
from scipy.spatial import cKDTree

if TYPE_CHECKING:
    from midlevel.grasps import GraspParams

__all__ = ["approach_frames", "dedup_grasps", "nominal_quality"]


def approach_frames(y: np.ndarray, n_rotations: int) -> np.ndarray:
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


def dedup_grasps(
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


def nominal_quality(
    ang: np.ndarray,
    centre: np.ndarray,
    y: np.ndarray,
    spread_a: np.ndarray,
    spread_b: np.ndarray,
    center_of_mass: np.ndarray,
    vertices: np.ndarray,
    radius: float,
    params: GraspParams,
) -> np.ndarray:
    """``(p,)`` nominal quality in ``[0, 1]`` of contact pairs (see
    :func:`~midlevel.grasps.plan_grasps`): the friction-cone margin of the closure angles
    ``ang`` ``(p,)`` and the centring of the jaw lines (``centre`` ``(p, 3)``, unit ``y``
    ``(p, 3)``) on the ``center_of_mass`` (relative to half the bounding-box diagonal of
    ``vertices``), weighted by ``params.com_weight``, times the seat term of the worse pad's
    spread (``spread_a``, ``spread_b`` ``(p,)``, metres, against the pad footprint
    ``radius``)."""
    V = vertices
    margin = 1.0 - ang / params.friction_angle
    rel = center_of_mass - centre
    lever = np.linalg.norm(rel - np.sum(rel * y, axis=1, keepdims=True) * y, axis=1)
    size = 0.5 * float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
    centring = 1.0 - np.minimum(1.0, lever / size)
    seated = np.minimum(1.0, np.minimum(spread_a, spread_b) / (0.5 * radius))
    nominal = (1 - params.com_weight) * margin + params.com_weight * centring
    return np.clip(nominal * (1.0 - params.seat_weight * (1.0 - seated)), 0.0, 1.0)
