"""When a resting pose holds: the tipping criterion and the surface noise of a mesh.

An object resting on a support tips over an edge of its support polygon when it is turned
about that edge until its centre of mass is above it. With ``m`` the margin (the distance from
the centre of mass's projection to the nearest edge) and ``h`` the height of the centre of
mass above the support, that takes a turn of :func:`tip_angle` ``atan(m / h)`` and lifts the
centre of mass by :func:`tip_height` ``sqrt(m^2 + h^2) - h`` (the energy to tip, divided by
the weight). Both are relative to the object's proportions, not its size: a margin of 3 mm
holds a 6 mm thick spanner on its edge badly (2.3 degrees) and a 20 mm cube well.

A pose *holds* when its tipping angle is at least :data:`MIN_TIP_ANGLE`: a release that is
off by the physics check's own tolerance (5 degrees) still falls back. The placement planner
(:mod:`midlevel.placements`) lists every statically stable pose and marks those that hold
by this rule and by a drop in MuJoCo (:mod:`midlevel.droptest`); the start and goal checks
(``tamp.core.task_checks``) use the same rule for goals.

Scanned and printed surfaces are rough: the convex hull of a noisy face is a cluster of hull
facets whose normals scatter by a few degrees. The placement planner takes the hull facets
within :data:`CLUSTER_ANGLE` of a larger one as one support, measured on their merged support
polygon: an object rocks between them by less than that, which is no tipping.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "MIN_TIP_ANGLE",
    "CLUSTER_ANGLE",
    "tip_angle",
    "tip_height",
    "required_margin",
]

#: Smallest tipping angle (radians, 5 degrees) of a pose that holds.
MIN_TIP_ANGLE = float(np.radians(5.0))
#: Hull facets of a noisy face are one support when their normals lie within this angle
#: (radians, 4 degrees, below :data:`MIN_TIP_ANGLE`: rocking within one support is never
#: counted as a margin against tipping, so a rough sphere still holds nowhere).
CLUSTER_ANGLE = float(np.radians(4.0))


def tip_angle(margin, height):
    """Radians the pose must turn about the nearest support edge before it tips:
    ``atan2(margin, height)`` of the margin (m, negative outside the polygon) and the centre
    of mass's height above the support (m), elementwise."""
    return np.arctan2(np.asarray(margin, dtype=np.float64), np.asarray(height, dtype=np.float64))


def tip_height(margin, height):
    """Metres the centre of mass rises before the pose tips (the energy to tip over the
    weight): ``sqrt(margin^2 + height^2) - height`` for a margin >= 0, else 0, elementwise."""
    m = np.maximum(np.asarray(margin, dtype=np.float64), 0.0)
    h = np.asarray(height, dtype=np.float64)
    return np.hypot(m, h) - h


def required_margin(height, min_angle: float = MIN_TIP_ANGLE):
    """The margin (m) a pose whose centre of mass is ``height`` m above its support needs to
    hold: ``height * tan(min_angle)``, elementwise."""
    return np.asarray(height, dtype=np.float64) * np.tan(float(min_angle))
