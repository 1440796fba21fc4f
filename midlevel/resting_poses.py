"""Poses of an object resting on the table plane ``z = 0``.

:func:`_resting_poses` puts support planes of the object on the table (the poses of
:func:`~midlevel.placements.stable_placements`); :func:`placement_at` moves a placement on the
table; :func:`resting_margin` says how stably an object stands in a given pose.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from lowlevel.errors import InputError
from lowlevel.transform import make_transform, rotation_about_axis
from midlevel.polygons import convex_polygon_2d, polygon_margin

if TYPE_CHECKING:
    from midlevel.placements import Placement

__all__ = ["placement_at", "resting_margin"]


def _resting_poses(n: np.ndarray, offsets: np.ndarray, com: np.ndarray) -> np.ndarray:
    """``T_world_object`` ``(k, 4, 4)`` with the object's support planes ``n . x = offset``
    (``n`` ``(k, 3)`` unit, ``offsets`` ``(k,)``) on ``z = 0``, ``n`` pointing down, the centre
    of mass ``(3,)`` above the origin and the yaw fixed so that the object's x axis (its y axis
    when x is within ~25 degrees of ``n``) points along world +x once projected on the table."""
    axis = np.zeros_like(n)
    along_x = np.abs(n[:, 0]) < 0.9
    axis[along_x, 0] = 1.0
    axis[~along_x, 1] = 1.0
    x_w = axis - np.einsum("ij,ij->i", axis, n)[:, None] * n
    x_w /= np.sqrt(np.einsum("ij,ij->i", x_w, x_w))[:, None]
    z_w = -n
    R = np.stack([x_w, np.cross(z_w, x_w), z_w], axis=1)  # rows: world axes in object coordinates
    t = -R @ com
    t[:, 2] = offsets  # lowest point of the object: -max(n·v) + offset = 0
    return make_transform(R, t)


def placement_at(
    placement: Placement,
    xy: Sequence[float],
    yaw: float,
    center_of_mass: np.ndarray | Sequence[float] | None = None,
) -> np.ndarray:
    """``T_world_object`` (4, 4) of ``placement`` moved on the table: rotated by ``yaw``
    (radians) about the vertical axis through the centre of mass, then translated so that the
    centre of mass is above ``xy`` (2,) metres. The height is unchanged.

    ``center_of_mass`` (3,) is the object-frame centre of mass; when omitted the placement is
    assumed to have it above the world origin, as every
    :func:`~midlevel.placements.stable_placements` result does.
    """
    target = np.asarray(xy, dtype=np.float64).reshape(-1)
    if target.shape != (2,) or not np.all(np.isfinite(target)) or not np.isfinite(yaw):
        raise InputError(f"placement_at needs a finite (2,) position and yaw, got {xy}, {yaw}")
    T = np.asarray(placement.T_world_object, dtype=np.float64)
    pivot = np.zeros(2)
    if center_of_mass is not None:
        com = np.asarray(center_of_mass, dtype=np.float64).reshape(3)
        pivot = (T[:3, :3] @ com + T[:3, 3])[:2]
    R = make_transform(rotation_about_axis((0.0, 0.0, 1.0), float(yaw)))
    to_origin = make_transform(None, [-pivot[0], -pivot[1], 0.0])
    to_target = make_transform(None, [target[0], target[1], 0.0])
    return to_target @ R @ to_origin @ T


def resting_margin(
    vertices: np.ndarray, T_world_object: np.ndarray, center_of_mass: Sequence[float],
    contact_tol: float = 1e-3,
) -> tuple[float, int]:  # fmt: skip
    """How stably an object stands on the table in the pose ``T_world_object`` (4, 4).

    The support polygon is the 2-D convex hull of the object's ``vertices`` (n, 3) (object
    frame, metres) that are within ``contact_tol`` metres of its lowest point; the margin is
    the signed distance from the vertical projection of ``center_of_mass`` (3,) (object frame)
    to that polygon's boundary, positive inside (as :attr:`~midlevel.placements.Placement.margin`).

    Returns:
        ``(margin, n_contacts)``: the margin in metres (``-inf`` when the contacts span no
        area: the object stands on a point or balances on an edge) and the number of distinct
        contact points.
    """
    T = np.asarray(T_world_object, dtype=np.float64)
    world = np.asarray(vertices, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
    contacts = world[world[:, 2] <= world[:, 2].min() + contact_tol, :2]
    com = T[:3, :3] @ np.asarray(center_of_mass, dtype=np.float64).reshape(3) + T[:3, 3]
    polygon = convex_polygon_2d(contacts)
    n_contacts = len(np.unique(np.round(contacts, 9), axis=0))
    if len(polygon) < 3:
        return -np.inf, n_contacts
    return polygon_margin(polygon, com[:2]), n_contacts
