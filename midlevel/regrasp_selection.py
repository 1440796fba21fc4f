"""Which placements and grasps the regrasp graph uses (:class:`~midlevel.regrasp.RegraspSolver`).

:func:`select_placements` picks the placements for the regrasp spots (those that hold, most
robust first, spread over support directions); :func:`select_diverse` picks a diverse sample
of the grasps (best quality first, spread over TCP positions and approach axes).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from midlevel.grasps import GraspSet
    from midlevel.placements import Placement

__all__ = ["select_placements", "select_diverse"]


def select_placements(
    placements: Sequence[Placement], limit: int | None, min_angle: float = 0.35
) -> np.ndarray:
    """Up to ``limit`` placement indices (ascending) for the regrasp spots, among the
    placements that hold (:attr:`~midlevel.placements.Placement.holds`: one that does not is
    never a release): most robust first (fragility, then drop probability), skipping one
    whose support normal lies within ``min_angle`` (rad, 20 degrees) of one already chosen
    while others remain; the skipped fill the remaining places afterwards, in the same order.
    ``None``: all that hold."""
    holding = np.flatnonzero([bool(getattr(p, "holds", True)) for p in placements])
    if len(holding) < len(placements):
        among = select_placements([placements[i] for i in holding.tolist()], limit, min_angle)
        return holding[among]
    n = len(placements)
    if limit is None or n <= limit:
        return np.arange(n)
    frag = np.array([float(getattr(p, "fragility", 0.0)) for p in placements])
    drop = np.array([float(p.drop_probability) for p in placements])
    order = np.lexsort((np.arange(n), -np.round(drop, 12), np.round(frag, 12)))
    # the support direction in the object frame: the world's down axis seen from the object
    normals = np.array([-np.asarray(p.T_world_object)[2, :3] for p in placements])
    chosen: list[int] = []
    skipped: list[int] = []
    cos = np.cos(min_angle)
    for i in order.tolist():
        if len(chosen) == limit:
            break
        if chosen and float(np.max(normals[chosen] @ normals[i])) >= cos:
            skipped.append(i)
            continue
        chosen.append(i)
    chosen += skipped[: limit - len(chosen)]
    return np.sort(np.array(chosen, dtype=np.int64))


def select_diverse(
    grasps: GraspSet, limit: int | None, pos_tol: float = 0.008, angle_tol: float = 0.5
) -> np.ndarray:
    """Up to ``limit`` grasp indices (ascending), best quality first, spread out.

    Greedy in quality order: a grasp is skipped while an already chosen one lies within
    ``pos_tol`` metres (TCP position) and ``angle_tol`` radians (approach axis); skipped
    grasps fill the remaining places afterwards, again by quality.
    """
    n = len(grasps)
    order = np.lexsort((np.arange(n), -np.asarray(grasps.quality)))
    if limit is None or n <= limit:
        return np.arange(n)
    p = grasps.T_object_tcp[:, :3, 3]
    z = grasps.T_object_tcp[:, :3, 2]
    cos_tol = np.cos(angle_tol)
    chosen: list[int] = []
    near = np.zeros(n, dtype=bool)
    for i in order:
        if near[i]:
            continue
        chosen.append(int(i))
        if len(chosen) == limit:
            break
        close = np.linalg.norm(p - p[i], axis=1) < pos_tol
        close &= z @ z[i] > cos_tol
        near |= close
    if len(chosen) < limit:
        taken = set(chosen)
        chosen += [int(i) for i in order if int(i) not in taken][: limit - len(chosen)]
    return np.sort(np.asarray(chosen, dtype=np.int64))
