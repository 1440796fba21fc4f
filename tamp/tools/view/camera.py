"""The viewer's cameras: the default view of a whole scene (:func:`fit_camera`) and the
direction a key pose's grasp is looked at from (:func:`key_view_direction`)."""

from __future__ import annotations

import numpy as np

from tamp.tools.view.model import ViewerCamera, point3

__all__ = [
    "KEY_VIEW_ELEVATION_DEG",
    "ARMS_CLEARANCE_DEG",
    "DEFAULT_VIEW",
    "key_view_direction",
    "fit_camera",
]

#: Elevation range (degrees above the horizon) of a key pose's view direction.
KEY_VIEW_ELEVATION_DEG = (25.0, 70.0)
#: Of several arms: the least angle (degrees) between a key pose's view direction and the
#: direction of any arm's base, both horizontal, seen from the hand.
ARMS_CLEARANCE_DEG = 60.0
#: The default view direction (world, towards the camera): from the front right, above.
DEFAULT_VIEW = (1.0, -0.75, 0.8)


def key_view_direction(
    T_world_tcp: np.ndarray,
    jaw_axis: np.ndarray,
    base_xy: np.ndarray,
    other_bases_xy: np.ndarray | None = None,
) -> tuple[float, float, float]:
    """The direction (unit, world, from the hand towards the camera) to look at a grasp from:
    across the jaw (along the normal of the plane of the approach and closing axes, so both
    fingers and what is between them show), leaning towards the fingertips (the hand behind
    the object, not in front of it), on the upper side, else the side away from the robot's
    base (the arm behind the hand); its elevation clamped to :data:`KEY_VIEW_ELEVATION_DEG`.

    With other arms about (``other_bases_xy``), the camera keeps clear of every arm: the first
    of that direction, the other side of the jaw and those two turned a quarter about the
    vertical whose horizontal part is at least :data:`ARMS_CLEARANCE_DEG` from the direction
    of every arm's base (seen from the hand), else the clearest of them.

    Args:
        T_world_tcp: ``(4, 4)`` the TCP (its z axis the approach axis).
        jaw_axis: ``(3,)`` the closing direction in the TCP frame.
        base_xy: ``(2,)`` the robot base's position (m, world).
        other_bases_xy: ``(k, 2)`` the other arms' bases (m, world), or None (one arm).
    """
    R = np.asarray(T_world_tcp, dtype=np.float64)[:3, :3]
    approach = R[:, 2]
    n = np.cross(approach, R @ np.asarray(jaw_axis, dtype=np.float64))
    n /= max(float(np.linalg.norm(n)), 1e-12)
    outward = np.r_[np.asarray(T_world_tcp)[:2, 3] - np.asarray(base_xy, dtype=np.float64), 0.0]
    outward /= max(float(np.linalg.norm(outward)), 1e-12)
    default = np.array(DEFAULT_VIEW) / np.linalg.norm(DEFAULT_VIEW)
    if float(n @ (np.array([0.0, 0.0, 1.0]) + 0.5 * outward + 0.2 * default)) < 0:
        n = -n  # the side above first (a camera below the table sees nothing), then outward
    v = _elevated(n + 0.4 * approach, default)
    if other_bases_xy is None or len(other_bases_xy) == 0:
        return point3(v)
    hand = np.asarray(T_world_tcp, dtype=np.float64)[:2, 3]
    bases = np.vstack([np.asarray(base_xy, dtype=np.float64)[None], other_bases_xy]) - hand
    bases /= np.maximum(np.linalg.norm(bases, axis=1), 1e-12)[:, None]
    other = _elevated(-n + 0.4 * approach, default)
    quarter = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    candidates: list[np.ndarray] = [
        v,
        other,
        quarter @ v,
        quarter.T @ v,
        quarter @ other,
        quarter.T @ other,
    ]

    def clearance(c: np.ndarray) -> float:
        h = c[:2] / max(float(np.linalg.norm(c[:2])), 1e-12)
        return float(np.degrees(np.arccos(np.clip(bases @ h, -1.0, 1.0))).min())

    scores = [clearance(c) for c in candidates]
    clear = [i for i, sc in enumerate(scores) if sc >= ARMS_CLEARANCE_DEG]
    return point3(candidates[clear[0] if clear else int(np.argmax(scores))])


def _elevated(d: np.ndarray, default: np.ndarray) -> np.ndarray:
    """The unit direction of ``d`` ``(3,)`` with its elevation clamped to
    :data:`KEY_VIEW_ELEVATION_DEG` (straight up or down: ``default``'s horizontal part)."""
    horizontal = np.r_[d[:2], 0.0]
    if np.linalg.norm(horizontal) < 1e-6:
        horizontal = np.r_[default[:2], 0.0]
    horizontal /= np.linalg.norm(horizontal)
    el = np.degrees(np.arcsin(np.clip(d[2] / np.linalg.norm(d), -1.0, 1.0)))
    el = np.radians(np.clip(el, *KEY_VIEW_ELEVATION_DEG))
    return horizontal * np.cos(el) + np.array([0.0, 0.0, np.sin(el)])


def fit_camera(points: np.ndarray, fov_deg: float = 40.0) -> ViewerCamera:
    """A camera from the front right, above, that sees ``points`` ``(n, 3)`` (their bounding
    sphere fits the vertical field of view; the page refits it to its canvas)."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    target = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 0.2)
    direction = np.array(DEFAULT_VIEW)
    direction /= np.linalg.norm(direction)
    dist = radius / np.sin(np.radians(fov_deg) / 2.0)
    pos = target + dist * direction
    return ViewerCamera(
        point3(pos),
        point3(target),
        fov_deg,
        (point3(lo), point3(hi)),
    )
